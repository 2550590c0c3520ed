"""Reports of a sweep folder: paper-style tables, paired t-tests, plots and a summary.

:func:`write_report` reads ``DIR/results.sqlite`` and writes into ``DIR/report/``:

- tables as Markdown (``report.md``), LaTeX (``report.tex``) or CSV (one file per table, raw
  numbers): for mission sweeps, mean ± std of mission time per cell, one sub-table per env with
  rows agents × targets and columns methods (the paper's Table 2 layout), best in bold and
  second best in italics (underlined in LaTeX), plus a "mean of cells" row; the same for the
  tracked ratio, mean tracking time and mean distance; paired t-tests of the reference method
  against each other method per cell and pooled per env; for robustness sweeps, mission time per
  factor level and team; for ``lstm-vs-kf`` the tracking times of both arms; for
  ``predictors`` ADE/FDE per test set;
- figures as PNG: per env, grouped bars of mission time per cell and method, a box plot of
  mission times per method, and bars of tracked ratio, tracking time and distance; the
  robustness curves (mission time against each factor, one line per team); bars of the other
  kinds;
- ``summary.txt``: a few lines on where the reference method wins and where it loses.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from searchtrack.errors import ConfigError, FileFormatError
from searchtrack.experiments.stats import (
    METRICS,
    PAIR,
    cell_summary,
    format_p,
    mean_over_cells,
    paired_tests,
    rank_marks,
    tracking_durations,
    tracking_median,
    welch_test,
)
from searchtrack.experiments.sweep import FILTER_KEYS

FORMATS = ("md", "latex", "csv")
REPORT_DIR = "report"
CSV_FLOAT_FORMAT = "%.12g"
"""Numbers in CSV tables: 12 significant digits, so that the last bits of a sum (which depend
on how it was computed) never show."""
SIGNIFICANCE = 0.05
"""Level below which a paired difference counts as significant in the summary."""


@dataclass
class Cell:
    """One table cell: text and mark (``best``, ``second`` or empty)."""

    text: str
    mark: str = ""


@dataclass
class Table:
    """A table for people (cells with marks) and its numbers (``raw``, written as CSV)."""

    name: str  # file stem
    title: str
    index: list[str]  # headers of the index columns
    columns: list[str]
    rows: list[tuple[list[str], list[Cell]]]
    raw: pd.DataFrame
    note: str = ""


@dataclass
class Report:
    """Everything a report holds before it is written in one format."""

    title: str
    summary: list[str]
    sections: list[tuple[str, list[Table]]]
    figures: list[Path] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    info: list[str] = field(default_factory=list)


# ---------------------------------------------------------------------------------- loading
@dataclass
class Results:
    """A sweep folder's runs and configuration."""

    frame: pd.DataFrame  # successful runs
    failed: pd.DataFrame  # failed runs (labels and error)
    meta: dict[str, Any]


def _sort_key(value: Any) -> tuple[int, float, str]:
    """Order of label values: missing first, then numbers by value, then text."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return (0, 0.0, "")
    if isinstance(value, int | float | np.number):
        return (1, float(value), "")
    return (2, 0.0, str(value))


def _canonical_order(df: pd.DataFrame, meta: dict[str, Any]) -> pd.DataFrame:
    """The runs sorted by their labels (then key): the order in which they finished, which
    depends on the executor, must not change a report. Envs and methods come in the sweep's
    order, other labels by value."""
    cols = [c for c in (*FILTER_KEYS, "key") if c in df]
    if df.empty or not cols:
        return df
    preferred = {
        col: {v: i for i, v in enumerate(meta.get(name) or [])}
        for col, name in (("env", "envs"), ("method", "methods"))
    }

    def key(value: Any, col: str) -> tuple[int, tuple[int, float, str]]:
        rank = preferred.get(col, {}).get(value)
        return (0, (rank, 0.0, "")) if rank is not None else (1, _sort_key(value))

    rows = list(df[cols].itertuples(index=False, name=None))
    order = sorted(
        range(len(rows)), key=lambda i: [key(v, c) for v, c in zip(rows[i], cols, strict=True)]
    )
    return df.iloc[order].reset_index(drop=True)


def load_results(folder: str | Path) -> Results:
    """Read a sweep folder's store; the runs come in an order fixed by their labels alone."""
    from searchtrack.experiments.store import ResultStore

    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: no such folder")
    with ResultStore(folder, create=False) as store:
        df = store.frame()
        meta: dict[str, Any] = {
            k: store.get_meta(k)
            for k in ("name", "kind", "version", "reference", "methods", "envs", "factors")
        }
        meta["invocations"] = store.invocations()
    for k in ("methods", "envs", "factors"):
        try:
            meta[k] = json.loads(meta[k]) if meta.get(k) else None
        except ValueError:
            raise FileFormatError(f"{store.path}: meta {k!r} is not JSON") from None
    df = _canonical_order(df, meta)
    if df.empty:
        raise ConfigError(f"{folder}: the store holds no runs yet")
    ok = df[df["status"] == "ok"].reset_index(drop=True)
    failed = df[df["status"] == "failed"].reset_index(drop=True)
    if not meta.get("kind"):
        meta["kind"] = str(df["kind"].iloc[0])
    return Results(ok, failed, meta)


def _wall_time_line(invocations: list[dict[str, Any]]) -> str:
    """How long the sweep's invocations took, and on what (empty when none finished)."""
    done = [i for i in invocations if i.get("wall_time_s") is not None and i.get("ran")]
    if not done:
        return ""
    wall = sum(float(i["wall_time_s"]) for i in done)
    ran = sum(int(i["ran"]) for i in done)
    backends = ", ".join(dict.fromkeys(str(i.get("backend") or "?") for i in done))
    # Interrupted invocations record their end; only a killed one (SIGKILL) cannot.
    unfinished = len(invocations) - len([i for i in invocations if i.get("finished_at")])
    more = f"; {unfinished} invocation(s) killed, not counted" if unfinished else ""
    span = f"{wall:.1f} s" if wall < 120 else f"{wall / 60:.1f} min"
    return f"wall time: {span} for {ran} runs over {len(done)} invocation(s) on {backends}{more}"


# ---------------------------------------------------------------------------------- building
def build_report(results: Results) -> Report:
    """The tables, summary and (not yet drawn) figures of ``results``."""
    kind = results.meta["kind"]
    name = results.meta.get("name") or kind
    if kind == "missions":
        report = _missions_report(results)
    elif kind == "lstm-vs-kf":
        report = _lstm_vs_kf_report(results)
    elif kind == "predictors":
        report = _predictors_report(results)
    else:
        raise ConfigError(f"unknown sweep kind {kind!r} in the store")
    report.title = f"searchtrack sweep '{name}'"
    n_ok, n_failed = len(results.frame), len(results.failed)
    report.info.insert(
        0,
        f"{n_ok + n_failed} runs stored: {n_ok} ok, {n_failed} failed; "
        f"searchtrack version {results.meta.get('version') or '?'}",
    )
    versions = (results.meta.get("version") or "").split(",")
    if len(versions) > 1:
        report.info.append(
            f"warning: the runs come from {len(versions)} code versions ({', '.join(versions)}); "
            "results of different versions may not be comparable"
        )
    if "run_cpu_time_s" in results.frame and n_ok:
        cpu = pd.to_numeric(results.frame["run_cpu_time_s"], errors="coerce").dropna()
        if len(cpu):
            report.info.append(
                f"compute: {cpu.sum() / 3600:.2f} CPU-hours, {cpu.mean():.2f} s CPU per run"
            )
    wall = _wall_time_line(results.meta.get("invocations") or [])
    if wall:
        report.info.append(wall)
    for _, row in results.failed.head(20).iterrows():
        labels = ", ".join(
            f"{k}={row[k]}"
            for k in ("env", "agents", "targets", "position_set", "rep", "method", "case", "arm")
            if k in row and pd.notna(row[k])
        )
        report.failures.append(f"{labels}: {row['error']}")
    return report


def _slug(name: str) -> str:
    """A file-name-safe version of a table name."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-")


def _order(values: list[Any], preferred: list[Any] | None) -> list[Any]:
    preferred = [v for v in (preferred or []) if v in values]
    return preferred + [v for v in values if v not in preferred]


def _fmt(mean: float, std: float, metric) -> str:
    if mean is None or not math.isfinite(mean):
        return "–"
    d, s = metric.digits, metric.scale
    if std is None or not math.isfinite(std):
        return f"{mean * s:.{d}f}"
    return f"{mean * s:.{d}f} ± {std * s:.{d}f}"


def _nominal(df: pd.DataFrame) -> pd.DataFrame:
    if "factor" not in df:
        return df
    return df[df["factor"].isna() | (df["factor"] == "nominal")]


def _with_map_groups(df: pd.DataFrame) -> pd.DataFrame:
    """Runs on generated maps (a ``map_kind`` label) pooled by kind: their ``env`` becomes the
    kind's group, ``office (4 maps)``, and a column ``map`` keeps the map they ran on; with
    several kinds, all of them once more as ``generated (N maps)``. Other runs are left as
    they are."""
    if "map_kind" not in df or df["map_kind"].isna().all():
        return df
    fixed = df[df["map_kind"].isna()]
    made = df[df["map_kind"].notna()]
    parts = [fixed]
    kinds = list(dict.fromkeys(made["map_kind"]))
    for kind in kinds:
        sub = made[made["map_kind"] == kind]
        parts.append(sub.assign(map=sub["env"], env=f"{kind} ({_maps(sub)})"))
    if len(kinds) > 1:
        parts.append(made.assign(map=made["env"], env=f"generated ({_maps(made)})"))
    return pd.concat(parts, ignore_index=True)


def _maps(sub: pd.DataFrame) -> str:
    n = int(sub["env"].nunique())
    return f"{n} map{'s' if n != 1 else ''}"


def _pairing(sub: pd.DataFrame) -> tuple[str, ...]:
    """What pairs runs of two methods in ``sub``: their seeds, and the map where a group
    pools several."""
    if "map" in sub and sub["map"].notna().any():
        return ("map", *PAIR)
    return PAIR


def _pooled_maps(sub: pd.DataFrame) -> int:
    """How many maps a group pools (0 for an env that is one map)."""
    return int(sub["map"].nunique()) if "map" in sub and sub["map"].notna().any() else 0


def _metric_table(df: pd.DataFrame, env: str, methods: list[str], key: str) -> Table:
    metric = METRICS[key]
    sub = df[df["env"] == env]
    stats = cell_summary(sub, key)
    cols = [m for m in methods if m in set(sub["method"])]
    cells = sorted({(int(a), int(t)) for a, t in zip(sub["agents"], sub["targets"], strict=True)})
    rows, raw = [], []
    lookup = {(int(r.agents), int(r.targets), r.method): r for r in stats.itertuples()}

    for a, t in cells:
        found = {m: lookup.get((a, t, m)) for m in cols}
        means = {m: float(r.mean) if r is not None else math.nan for m, r in found.items()}
        marks = rank_marks(means, metric.lower_is_better)
        row_cells = []
        for m in cols:
            r = found[m]
            mean = means[m]
            std = float(r.std) if r is not None else math.nan
            n = int(r.n) if r is not None else 0
            row_cells.append(Cell(_fmt(mean, std, metric), marks[m]))
            raw.append(
                {
                    "env": env,
                    "agents": a,
                    "targets": t,
                    "method": m,
                    "mean": mean,
                    "std": std,
                    "n": n,
                    "mark": marks[m],
                }
            )
        rows.append(([str(a), str(t)], row_cells))
    # The paper's per-env figure: the mean over the cells of the cell means (the cells every
    # column has).
    over, n_common = mean_over_cells(stats, cols)
    avg = {m: float(over[m]) for m in cols}
    marks = rank_marks(avg, metric.lower_is_better)
    of = "of cells" if n_common == len(cells) else f"of {n_common} cell{'s' * (n_common != 1)}"
    rows.append((["mean", of], [Cell(_fmt(avg[m], math.nan, metric), marks[m]) for m in cols]))
    for m in cols:
        raw.append(
            {
                "env": env,
                "agents": "all",
                "targets": "all",
                "method": m,
                "mean": avg[m],
                "std": math.nan,
                "n": n_common if math.isfinite(avg[m]) else 0,
                "mark": marks[m],
            }
        )
    ns = stats[stats["env"] == env]["n"] if "env" in stats else stats["n"]
    n_text = (
        f"{int(ns.min())}"
        if len(ns) and ns.min() == ns.max()
        else (f"{int(ns.min())}–{int(ns.max())}" if len(ns) else "0")
    )
    unit = f" [{metric.unit}]"
    better = {True: "lower is better", False: "higher is better", None: ""}[metric.lower_is_better]
    note = f"mean ± std over {n_text} runs per cell"
    if _pooled_maps(sub):
        note += f" (the runs of {_maps(sub.assign(env=sub['map']))} pooled)"
    if better:
        note += f"; {better}; best in bold, second best in {{second}}"
    return Table(
        _slug(f"{key.removesuffix('_s').removesuffix('_m')}_{env}"),
        f"{metric.title}{unit}, {env}",
        ["agents", "targets"],
        cols,
        rows,
        pd.DataFrame(raw),
        note,
    )


TRACKING_MEDIAN_TITLE = "Median tracking time, uncleared targets censored"


def _tracking_median_table(df: pd.DataFrame, env: str, methods: list[str]) -> Table | None:
    """Per cell and method, the Kaplan–Meier median tracking time over the detected targets of
    all the cell's runs, a target never cleared censored at the end of its mission
    (:func:`~searchtrack.experiments.stats.tracking_median`). None without the per-target
    times (runs stored before they were recorded)."""
    if "target_first_detection_s" not in df or "target_clear_s" not in df:
        return None
    sub = df[(df["env"] == env) & df["target_first_detection_s"].map(lambda v: isinstance(v, list))]
    if sub.empty:
        return None
    cols = [m for m in methods if m in set(sub["method"])]
    cells = sorted({(int(a), int(t)) for a, t in zip(sub["agents"], sub["targets"], strict=True)})
    median: dict[tuple[int, int, str], float] = {}
    for (a, t, m), g in sub.groupby(["agents", "targets", "method"], sort=False):
        parts = [
            tracking_durations(f, c, float(e))
            for f, c, e in zip(
                g["target_first_detection_s"], g["target_clear_s"], g["sim_time_s"], strict=True
            )
        ]
        d = np.concatenate([p[0] for p in parts])
        ok = np.concatenate([p[1] for p in parts])
        median[(int(a), int(t), str(m))] = tracking_median(d, ok)
    rows, raw = [], []
    for a, t in cells:
        vals = {m: median.get((a, t, m), math.nan) for m in cols}
        marks = rank_marks(vals, True)
        rows.append(([str(a), str(t)], [Cell(_median_text(vals[m]), marks[m]) for m in cols]))
        raw += [
            {"env": env, "agents": a, "targets": t, "method": m, "median": vals[m]} for m in cols
        ]
    # Mean over the cells where every method's median is finite, so that each column averages
    # the same cells.
    common = [c for c in cells if all(math.isfinite(median.get((*c, m), math.nan)) for m in cols)]
    avg = {
        m: float(np.mean([median[(*c, m)] for c in common])) if common else math.nan for m in cols
    }
    marks = rank_marks(avg, True)
    rows.append((["mean", "of cells"], [Cell(_median_text(avg[m]), marks[m]) for m in cols]))
    raw += [
        {"env": env, "agents": "all", "targets": "all", "method": m, "median": avg[m]} for m in cols
    ]
    return Table(
        _slug(f"tracking_median_{env}"),
        f"Median tracking time [s], uncleared targets censored, {env}",
        ["agents", "targets"],
        cols,
        rows,
        pd.DataFrame(raw),
        "Kaplan–Meier median of the time from first detection to cleared over the detected "
        "targets of all runs of the cell; a target never cleared counts as still uncleared at "
        "the end of its mission (right-censored) instead of being left out, as the mean "
        "tracking time leaves it out; '>': more than half of them were never cleared; the mean "
        f"is over the {len(common)} of {len(cells)} cells with every median; lower is better; "
        "best in bold, second best in {second}",
    )


def _median_text(v: float) -> str:
    if math.isnan(v):
        return "–"
    return f"{v:.1f}" if math.isfinite(v) else ">"


#: Metrics with paired t-tests in mission reports (the clear time still separates methods
#: where missions sit at the cap).
TESTED = ("mission_time_s", "mean_clear_time_s")


def _ttest_table(
    df: pd.DataFrame, env: str, methods: list[str], reference: str, key: str = "mission_time_s"
) -> Table | None:
    sub = df[df["env"] == env]
    if reference not in set(sub["method"]) or key not in sub:
        return None
    pair = _pairing(sub)
    tests = paired_tests(sub, reference, metric=key, pair_on=pair)
    pooled = paired_tests(
        sub, reference, metric=key, by=("env",), pair_on=("agents", "targets", *pair)
    )
    others = [m for m in methods if m in set(tests["method"])]
    if not others:
        return None
    rows = []
    lookup = {(int(r.agents), int(r.targets), r.method): r for r in tests.itertuples()}
    for a, t in sorted(
        {(int(a), int(t)) for a, t in zip(tests["agents"], tests["targets"], strict=True)}
    ):
        row = []
        for m in others:
            r = lookup.get((a, t, m))
            row.append(_test_cell(r))
        rows.append(([str(a), str(t)], row))
    plookup = {r.method: r for r in pooled.itertuples()}
    rows.append((["all", "cells"], [_test_cell(plookup.get(m)) for m in others]))
    raw = pd.concat(
        [tests, pooled.assign(agents="all", targets="all")[tests.columns]], ignore_index=True
    )
    what = METRICS[key].title.split(" (")[0].lower()
    return Table(
        _slug(
            f"ttest_{env}" if key == "mission_time_s" else f"ttest_{key.removesuffix('_s')}_{env}"
        ),
        f"Paired t-tests of {what}, {reference} against each method, {env}",
        ["agents", "targets"],
        others,
        rows,
        raw,
        f"mean difference {reference} − method [s] and two-sided p-value of the paired t-test "
        f"(pairs share {'map, ' if len(pair) > len(PAIR) else ''}seeds and positions); "
        f"negative: {reference} is faster; bold: "
        f"{reference} significantly faster (p < {SIGNIFICANCE}), {{second}}: significantly slower",
    )


def _p_text(p: float) -> str:
    """``p=0.012`` or ``p<1e-4``."""
    text = format_p(p)
    return f"p{text}" if text.startswith("<") else f"p={text}"


def _test_cell(r) -> Cell:
    if r is None:
        return Cell("–")
    mark = ""
    if r.p < SIGNIFICANCE:
        mark = "best" if r.mean_diff < 0 else "second"
    return Cell(f"{r.mean_diff:+.1f} ({_p_text(r.p)})", mark)


def _missions_report(results: Results) -> Report:
    df = results.frame
    if df.empty:
        return Report("", ["no successful runs yet"], [])
    meta = results.meta
    methods = _order(list(dict.fromkeys(df["method"])), meta.get("methods"))
    reference = meta.get("reference") or methods[0]
    nominal = _with_map_groups(_nominal(df))
    envs = _order(list(dict.fromkeys(nominal["env"])), meta.get("envs"))
    sections: list[tuple[str, list[Table]]] = []
    for key in METRICS:
        if key not in nominal:
            continue
        tables = [
            _metric_table(nominal, env, methods, key)
            for env in envs
            if (nominal["env"] == env).any()
        ]
        sections.append((METRICS[key].title, tables))
    censored = [t for env in envs if (t := _tracking_median_table(nominal, env, methods))]
    if censored:
        sections.append((TRACKING_MEDIAN_TITLE, censored))
    if len(methods) > 1:
        ttests = [
            t
            for key in TESTED
            for env in envs
            if (t := _ttest_table(nominal, env, methods, reference, key))
        ]
        if ttests:
            sections.append(("Paired t-tests", ttests))
    per_map = [t for key in TESTED for t in _map_tables(_nominal(df), methods, key)]
    if per_map:
        sections.append(("Generated maps, map by map", per_map))
    summary = _missions_summary(nominal, envs, methods, reference)
    if "mean_clear_time_s" in nominal:
        summary += _missions_summary(nominal, envs, methods, reference, "mean_clear_time_s")
    report = Report("", summary, sections)
    factors = meta.get("factors") or []
    if "factor" in df and df["factor"].notna().any():
        report.sections.append(("Robustness", _robustness_tables(df, factors)))
        report.summary += _robustness_summary(df, factors)
    return report


def _map_tables(df: pd.DataFrame, methods: list[str], key: str) -> list[Table]:
    """Per kind of generated map, ``key`` on each of its maps: mean ± std over every run on the
    map (all cells), one row per map with the fingerprint of its grid."""
    if "map_kind" not in df or key not in df or df["map_kind"].isna().all():
        return []
    metric = METRICS[key]
    made = df[df["map_kind"].notna()]
    tables = []
    for kind in dict.fromkeys(made["map_kind"]):
        sub = made[made["map_kind"] == kind]
        cols = [m for m in methods if m in set(sub["method"])]
        rows, raw = [], []
        for name in dict.fromkeys(sub["env"]):
            part = sub[sub["env"] == name]
            prints = part["map_fingerprint"].dropna().tolist() if "map_fingerprint" in part else []
            fingerprint = str(prints[0]) if prints else "–"
            values = {
                m: pd.to_numeric(part[part["method"] == m][key], errors="coerce").dropna()
                for m in cols
            }
            means = {m: float(v.mean()) if len(v) else math.nan for m, v in values.items()}
            marks = rank_marks(means, metric.lower_is_better)
            cells = []
            for m in cols:
                v = values[m]
                std = float(v.std()) if len(v) > 1 else math.nan
                cells.append(Cell(_fmt(means[m], std, metric), marks[m]))
                raw.append(
                    {
                        "kind": kind,
                        "map": name,
                        "map_fingerprint": fingerprint,
                        "method": m,
                        "mean": means[m],
                        "std": std,
                        "n": len(v),
                        "mark": marks[m],
                    }
                )
            rows.append(([str(name), fingerprint], cells))
        better = "lower is better; best in bold, second best in {second}"
        tables.append(
            Table(
                _slug(f"{key.removesuffix('_s')}_per_map_{kind}"),
                f"{metric.title} [{metric.unit}] on each {kind} map",
                ["map", "fingerprint"],
                cols,
                rows,
                pd.DataFrame(raw),
                f"mean ± std over every run on the map (all agents × targets cells); {better}",
            )
        )
    return tables


def _missions_summary(
    df: pd.DataFrame, envs: list[str], methods: list[str], ref: str, key: str = "mission_time_s"
) -> list[str]:
    what = METRICS[key].title.split(" (")[0].lower()
    what = what if what.startswith("mean") else f"mean {what}"
    lines = []
    for env in envs:
        sub = df[df["env"] == env]
        label = env if key == "mission_time_s" else f"{env}, {what[5:]}"
        present = [m for m in methods if m in set(sub["method"])]
        if ref not in present:
            if key == "mission_time_s":
                lines.append(
                    f"{env}: no results of the reference method {ref} (nothing to compare)."
                )
            continue
        if len(present) < 2:
            continue
        stats = cell_summary(sub, key)
        tests = paired_tests(sub, ref, metric=key, pair_on=_pairing(sub))
        cells = sorted(
            {(int(a), int(t)) for a, t in zip(stats["agents"], stats["targets"], strict=True)}
        )
        best = second = 0
        losses = []
        for a, t in cells:
            row = stats[(stats["agents"] == a) & (stats["targets"] == t)]
            means = dict(zip(row["method"], row["mean"], strict=True))
            marks = rank_marks(means, True)
            best += marks.get(ref) == "best"
            second += marks.get(ref) == "second"
            if ref not in means:
                continue  # a sweep not run to the end: no run of the reference here yet
            for m, v in means.items():
                if m != ref and v < means[ref] - 1e-9:
                    tr = tests[
                        (tests["agents"] == a) & (tests["targets"] == t) & (tests["method"] == m)
                    ]
                    p = float(tr["p"].iloc[0]) if len(tr) else math.nan
                    losses.append((f"({a}, {t}) to {m}", means[ref] - v, p))
        avg, _ = mean_over_cells(stats, present)  # as the table's mean of cells
        ratios = {m: avg[m] / avg[ref] for m in present if m != ref and avg[ref] > 0}
        lo, hi = (min(ratios.values()), max(ratios.values())) if ratios else (math.nan, math.nan)
        sig_wins = {
            m: int(
                (
                    (tests["method"] == m) & (tests["p"] < SIGNIFICANCE) & (tests["mean_diff"] < 0)
                ).sum()
            )
            for m in present
            if m != ref
        }
        others_avg = ", ".join(f"{m} {avg[m]:.1f}" for m in present if m != ref)
        lines.append(
            f"{label}: {ref} has the lowest {what} in {best} of {len(cells)} cells "
            f"(second in {second}); mean over cells {avg[ref]:.1f} s against {others_avg} s "
            f"(others take {lo:.2f}–{hi:.2f}× as long)."
        )
        lines.append(
            f"{label}: significantly faster (paired t-test, p < {SIGNIFICANCE}) than "
            + ", ".join(f"{m} in {k}/{len(cells)} cells" for m, k in sig_wins.items())
            + "."
        )
        lines += _losses_summary(label, ref, losses)
    return lines


def _losses_summary(env: str, ref: str, losses: list[tuple[str, float, float]]) -> list[str]:
    """Lines on the cells where ``ref`` is slower on average: significant losses one by one
    (gap and p), the others as one list with the range of their gaps."""
    if not losses:
        return [f"{env}: {ref} is never slower than another method on average in a cell."]
    lines = []
    significant = [(w, gap, p) for w, gap, p in losses if p < SIGNIFICANCE]
    if significant:
        lines.append(
            f"{env}: {ref} is significantly slower (paired t-test, p < {SIGNIFICANCE}) in "
            + "; ".join(f"{w} by {gap:.1f} s ({_p_text(p)})" for w, gap, p in significant)
            + "."
        )
    else:
        lines.append(f"{env}: {ref} is never significantly slower than another method in a cell.")
    rest = [(w, gap, p) for w, gap, p in losses if not p < SIGNIFICANCE]
    if rest:
        gaps = [gap for _, gap, _ in rest]
        untested = sum(not math.isfinite(p) for _, _, p in rest)
        note = f", {untested} with too few pairs for a test" if untested else ""
        span = f"{min(gaps):.1f}" if len(gaps) == 1 else f"{min(gaps):.1f}–{max(gaps):.1f}"
        lines.append(
            f"{env}: {ref} is slower, not significantly, in {len(rest)} comparison(s) by "
            f"{span} s{note}: " + "; ".join(w for w, _, _ in rest) + "."
        )
    return lines


def _robustness_tables(df: pd.DataFrame, factors: list[dict[str, Any]]) -> list[Table]:
    tables = []
    rob = df[df["factor"].notna()].copy()
    teams = sorted({(int(a), int(t)) for a, t in zip(rob["agents"], rob["targets"], strict=True)})
    team_cols = [f"{a} agents, {t} targets" for a, t in teams]
    for env, method, sub in _robust_groups(rob):
        for key in ("mission_time_s", "tracked_ratio"):
            metric = METRICS[key]
            rows, raw = [], []
            levels = (
                [("nominal", None)] + [(f["label"], v) for f in factors for v in f["values"]]
                if factors
                else list(dict.fromkeys(zip(sub["factor"], sub["level"], strict=True)))
            )
            for factor, level in levels:
                if factor == "nominal":
                    part = sub[sub["factor"] == "nominal"]
                else:
                    part = sub[(sub["factor"] == factor) & _is_level(sub["level"], level)]
                if part.empty:
                    continue
                row = []
                for a, t in teams:
                    vals = pd.to_numeric(
                        part[(part["agents"] == a) & (part["targets"] == t)][key], errors="coerce"
                    ).dropna()
                    mean = float(vals.mean()) if len(vals) else math.nan
                    std = float(vals.std()) if len(vals) > 1 else math.nan
                    row.append(Cell(_fmt(mean, std, metric)))
                    raw.append(
                        {
                            "env": env,
                            "method": method,
                            "factor": factor,
                            "level": level,
                            "agents": a,
                            "targets": t,
                            "mean": mean,
                            "std": std,
                            "n": len(vals),
                        }
                    )
                rows.append(([factor, "" if level is None else str(level)], row))
            tables.append(
                Table(
                    _slug(f"robustness_{key.removesuffix('_s')}_{env}_{method}"),
                    f"{metric.title} [{metric.unit}] under faults, {method} on {env}",
                    ["factor", "level"],
                    team_cols,
                    rows,
                    pd.DataFrame(raw),
                    "mean ± std per team; nominal: no fault",
                )
            )
    return tables


def _robust_groups(rob: pd.DataFrame):
    """(env, method, rows) of a robustness sweep: curves are never pooled across them."""
    for env in dict.fromkeys(rob["env"]):
        for method in dict.fromkeys(rob[rob["env"] == env]["method"]):
            yield env, method, rob[(rob["env"] == env) & (rob["method"] == method)]


def _is_level(column: pd.Series, level: Any) -> pd.Series:
    """Which rows of a ``level`` column hold ``level``: numbers compared as numbers (a column
    of numbers with the nominal rows' None is read as floats, so 1 is stored as 1.0), names
    as text."""
    if isinstance(level, int | float) and not isinstance(level, bool):
        return pd.to_numeric(column, errors="coerce") == float(level)
    return column.astype(str) == str(level)


def _level(value: Any) -> str:
    """A factor level as text (numbers without trailing zeros)."""
    return f"{value:g}" if isinstance(value, int | float) else str(value)


def _robustness_summary(df: pd.DataFrame, factors: list[dict[str, Any]]) -> list[str]:
    """Per factor (and env and method, when there are several): the mission time at its highest
    level against nominal, per team, and the largest increase over nominal at any level."""
    rob = df[df["factor"].notna()]
    teams = ["agents", "targets"]
    groups = list(_robust_groups(rob))
    lines = []
    for env, method, sub in groups:
        where = f" ({method} on {env})" if len(groups) > 1 else ""
        nominal = sub[sub["factor"] == "nominal"].groupby(teams)["mission_time_s"].mean()
        for f in dict.fromkeys(sub["factor"]):
            if f == "nominal":
                continue
            means = sub[sub["factor"] == f].groupby([*teams, "level"])["mission_time_s"].mean()
            if means.empty:
                continue
            top = max(means.index.get_level_values("level"))
            at_top = []
            for (a, t, level), value in means.items():
                if level == top:
                    base = nominal.get((a, t), math.nan)
                    # A sweep without nominal runs has nothing to compare with.
                    versus = "" if math.isnan(base) else f" (nominal {base:.1f})"
                    at_top.append(f"{a} agents × {t} targets {value:.1f} s{versus}")
            line = f"robustness{where}: at {f}={_level(top)}, mission time " + ", ".join(at_top)
            rise = pd.Series(
                {k: v - nominal.get(k[:2], math.nan) for k, v in means.items()}, dtype=float
            ).dropna()
            if not rise.empty:
                (a, t, level), gap = rise.idxmax(), rise.max()
                line += (
                    f"; largest increase over nominal {gap:+.1f} s ({a} agents × {t} targets, "
                    f"{f}={_level(level)})"
                )
            lines.append(line + ".")
    return lines


def _lstm_vs_kf_report(results: Results) -> Report:
    df = results.frame
    metric = METRICS["mission_time_s"]
    rows, raw, lines = [], [], []
    for case in dict.fromkeys(df["case"]):
        sub = df[df["case"] == case]
        lstm = sub[sub["arm"] == "lstm"].set_index("rep")["tracking_time_s"].astype(float)
        kf = sub[sub["arm"] == "kf"].set_index("rep")["tracking_time_s"].astype(float)
        common = lstm.index.intersection(kf.index)
        from searchtrack.experiments.stats import paired_test

        pt = paired_test(lstm.loc[common].to_numpy(), kf.loc[common].to_numpy())
        wt, wp = (
            welch_test(lstm.to_numpy(), kf.to_numpy())
            if len(lstm) > 1 and len(kf) > 1
            else (math.nan, math.nan)
        )
        marks = rank_marks({"lstm": lstm.mean(), "kf": kf.mean()}, True)
        cleared = {
            arm: int(sub[sub["arm"] == arm]["cleared"].astype(bool).sum()) for arm in ("lstm", "kf")
        }
        rows.append(
            (
                [case],
                [
                    Cell(_fmt(lstm.mean(), lstm.std(), metric), marks["lstm"]),
                    Cell(_fmt(kf.mean(), kf.std(), metric), marks["kf"]),
                    Cell(f"{pt.mean_diff:+.2f}"),
                    Cell(f"{pt.t:.2f}"),
                    Cell(format_p(pt.p)),
                    Cell(f"{wt:.2f}"),
                    Cell(format_p(wp)),
                    Cell(f"{cleared['lstm']} / {cleared['kf']}"),
                    Cell(str(len(common))),
                ],
            )
        )
        raw.append(
            {
                "case": case,
                "lstm_mean_s": lstm.mean(),
                "lstm_std_s": lstm.std(),
                "kf_mean_s": kf.mean(),
                "kf_std_s": kf.std(),
                "mean_diff_s": pt.mean_diff,
                "paired_t": pt.t,
                "paired_p": pt.p,
                "welch_t": wt,
                "welch_p": wp,
                "lstm_cleared": cleared["lstm"],
                "kf_cleared": cleared["kf"],
                "pairs": len(common),
            }
        )
        verdict = "faster" if pt.mean_diff < 0 else "slower"
        sig = "significant" if pt.p < SIGNIFICANCE else "not significant"
        lines.append(
            f"{case}: tracking with the LSTM is {verdict} than with the KF by "
            f"{abs(pt.mean_diff):.2f} s on average "
            f"(paired t = {pt.t:.2f}, p = {format_p(pt.p)}, {sig})."
        )
    table = Table(
        "lstm_vs_kf",
        "Tracking time [s]: LSTM against KF prediction",
        ["case"],
        ["LSTM", "KF", "Δ LSTM − KF", "paired t", "p", "Welch t", "p (Welch)", "cleared", "pairs"],
        rows,
        pd.DataFrame(raw),
        "mean ± std; runs never cleared count as the cap; pairs share their seed",
    )
    return Report("", lines, [("LSTM vs KF", [table])])


def _predictors_report(results: Results) -> Report:
    df = results.frame
    preds = list(dict.fromkeys(df["predictor"]))
    rows, raw, lines = [], [], []
    for test_set in dict.fromkeys(df["test_set"]):
        sub = df[df["test_set"] == test_set].set_index("predictor")
        for metric in ("ade", "fde"):
            means = {
                p: float(sub.loc[p, f"{metric}_mean"]) if p in sub.index else math.nan
                for p in preds
            }
            marks = rank_marks(means, True)
            cells = []
            for p in preds:
                if p not in sub.index:
                    cells.append(Cell("–"))
                    continue
                m, s = float(sub.loc[p, f"{metric}_mean"]), float(sub.loc[p, f"{metric}_std"])
                cells.append(Cell(f"{m:.3f} ± {s:.3f}", marks[p]))
                raw.append(
                    {
                        "test_set": test_set,
                        "metric": metric.upper(),
                        "predictor": p,
                        "mean_m": m,
                        "std_m": s,
                        "n_windows": int(sub.loc[p, "n_windows"]),
                        "mark": marks[p],
                    }
                )
            rows.append(([test_set, metric.upper()], cells))
            if metric == "ade":
                best = min((p for p in preds if math.isfinite(means[p])), key=means.__getitem__)
                lines.append(f"{test_set}: lowest ADE {means[best]:.3f} m by {best}.")
    table = Table(
        "predictors",
        "Displacement error [m] on held-out windows",
        ["test set", "metric"],
        preds,
        rows,
        pd.DataFrame(raw),
        "mean ± std over windows (ADE: mean L2 over the 15 predicted points, FDE: last point); "
        "best in bold, second in {second}",
    )
    return Report("", lines, [("Predictors", [table])])


# ---------------------------------------------------------------------------------- figures
def draw_figures(results: Results, folder: Path) -> list[Path]:
    """Write the PNG figures of ``results`` into ``folder``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kind = results.meta["kind"]
    df = results.frame
    out: list[Path] = []
    if df.empty:
        return out
    folder.mkdir(parents=True, exist_ok=True)

    def save(fig, name: str) -> None:
        path = folder / f"{name}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        out.append(path)

    if kind == "missions":
        meta = results.meta
        nominal = _with_map_groups(_nominal(df))
        methods = _order(list(dict.fromkeys(df["method"])), meta.get("methods"))
        for env in _order(list(dict.fromkeys(nominal["env"])), meta.get("envs")):
            sub = nominal[nominal["env"] == env]
            cols = [m for m in methods if m in set(sub["method"])]
            cells = sorted(
                {(int(a), int(t)) for a, t in zip(sub["agents"], sub["targets"], strict=True)}
            )
            fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(cells) * max(1, len(cols)) / 3), 4))
            _grouped_bars(ax, sub, cells, cols, "mission_time_s")
            ax.set_ylabel("mission time [s]")
            ax.set_title(f"Mission time per cell, {env} (mean ± std)")
            save(fig, f"mission_time_{_slug(env)}")
            fig, ax = plt.subplots(figsize=(max(5, 0.9 * len(cols)), 4))
            data = [pd.to_numeric(sub[sub["method"] == m]["mission_time_s"]).dropna() for m in cols]
            ax.boxplot(data, tick_labels=cols)
            ax.set_ylabel("mission time [s]")
            ax.set_title(f"Mission time over all cells, {env}")
            ax.tick_params(axis="x", rotation=30)
            save(fig, f"mission_time_box_{_slug(env)}")
            fig, axes = plt.subplots(1, 3, figsize=(15, 4))
            for ax, key in zip(
                axes, ("tracked_ratio", "mean_tracking_time_s", "mean_distance_m"), strict=True
            ):
                _grouped_bars(ax, sub, cells, cols, key)
                m = METRICS[key]
                ax.set_title(f"{m.title} [{m.unit}], {env}")
            save(fig, f"metrics_{_slug(env)}")
        if "factor" in df and df["factor"].notna().any():
            fig = _robustness_figure(df, meta.get("factors") or [], plt)
            if fig is not None:
                save(fig, "robustness")
    elif kind == "lstm-vs-kf":
        cases = list(dict.fromkeys(df["case"]))
        fig, ax = plt.subplots(figsize=(6, 4))
        x = np.arange(len(cases))
        for i, arm in enumerate(("lstm", "kf")):
            vals = [
                df[(df["case"] == c) & (df["arm"] == arm)]["tracking_time_s"].astype(float)
                for c in cases
            ]
            ax.bar(
                x + (i - 0.5) * 0.38,
                [v.mean() for v in vals],
                0.38,
                yerr=[v.std() for v in vals],
                capsize=3,
                label=arm.upper(),
            )
        ax.set_xticks(x, cases)
        ax.set_ylabel("tracking time [s]")
        ax.set_title("Tracking time, LSTM vs KF (mean ± std)")
        ax.legend()
        save(fig, "lstm_vs_kf")
    elif kind == "predictors":
        sets = list(dict.fromkeys(df["test_set"]))
        fig, axes = plt.subplots(1, len(sets), figsize=(4.5 * len(sets), 4), squeeze=False)
        for ax, s in zip(axes[0], sets, strict=True):
            sub = df[df["test_set"] == s]
            ax.bar(
                sub["predictor"],
                sub["ade_mean"].astype(float),
                yerr=sub["ade_std"].astype(float),
                capsize=3,
            )
            ax.set_title(f"ADE [m], {s}")
            ax.tick_params(axis="x", rotation=45)
        save(fig, "predictors")
    return out


def _grouped_bars(ax, sub: pd.DataFrame, cells, cols, key: str) -> None:
    metric = METRICS[key]
    x = np.arange(len(cells))
    width = 0.8 / max(1, len(cols))
    for i, m in enumerate(cols):
        means, stds = [], []
        for a, t in cells:
            v = pd.to_numeric(
                sub[(sub["method"] == m) & (sub["agents"] == a) & (sub["targets"] == t)][key],
                errors="coerce",
            ).dropna()
            means.append(v.mean() * metric.scale if len(v) else np.nan)
            stds.append(v.std() * metric.scale if len(v) > 1 else 0.0)
        # Error bars (± std) clipped to the metric's range: no time below 0, no ratio above 100 %.
        mean, std = np.array(means), np.array(stds)
        top = 100.0 if key == "tracked_ratio" else np.inf
        yerr = [np.minimum(std, np.maximum(mean, 0.0)), np.minimum(std, top - mean)]
        ax.bar(x + (i - (len(cols) - 1) / 2) * width, means, width, yerr=yerr, capsize=2, label=m)
    ax.set_xticks(x, [f"{a}×{t}" for a, t in cells])
    ax.set_xlabel("agents × targets")
    ax.legend(fontsize="small")


def _robustness_figure(df: pd.DataFrame, factors: list[dict[str, Any]], plt):
    rob = df[df["factor"].notna()]
    names = [f["label"] for f in factors] or [
        f for f in dict.fromkeys(rob["factor"]) if f != "nominal"
    ]
    if not names:
        return None
    nominal_value = {f["label"]: f.get("nominal") for f in factors}
    fig, axes = plt.subplots(1, len(names), figsize=(4.5 * len(names), 4), squeeze=False)
    groups = list(_robust_groups(rob))
    for env, method, sub in groups:
        teams = sorted(
            {(int(a), int(t)) for a, t in zip(sub["agents"], sub["targets"], strict=True)}
        )
        for ax, name in zip(axes[0], names, strict=True):
            for a, t in teams:
                team = sub[(sub["agents"] == a) & (sub["targets"] == t)]
                part = team[team["factor"] == name]
                base = team[team["factor"] == "nominal"]["mission_time_s"].astype(float)
                nv = nominal_value.get(name)
                numeric = pd.to_numeric(part["level"], errors="coerce")
                label = f"{a} agents, {t} targets" + (
                    f" ({method}, {env})" if len(groups) > 1 else ""
                )
                if numeric.notna().all():
                    g = part.groupby(numeric)["mission_time_s"].agg(["mean", "std"])
                    if len(base) and isinstance(nv, int | float) and not isinstance(nv, bool):
                        g.loc[float(nv)] = [base.mean(), base.std()]
                    g = g.sort_index()
                    x: Any = g.index
                else:
                    # Levels that are names (a channel model, say): nominal first, then each.
                    g = part.groupby(part["level"].astype(str), sort=False)["mission_time_s"].agg(
                        ["mean", "std"]
                    )
                    if len(base):
                        nominal_row = pd.DataFrame(
                            {"mean": [base.mean()], "std": [base.std()]},
                            index=[f"{nv} (nominal)" if nv is not None else "nominal"],
                        )
                        g = pd.concat([nominal_row, g])
                    x = np.arange(len(g))
                    ax.set_xticks(x, [str(i) for i in g.index])
                ax.errorbar(
                    x, g["mean"], yerr=g["std"].fillna(0), marker="o", capsize=3, label=label
                )
            ax.set_xlabel(name)
            ax.set_ylabel("mission time [s]")
            ax.set_title(f"Mission time vs {name}")
    axes[0][0].legend(fontsize="small")
    return fig


# ---------------------------------------------------------------------------------- writing
def _md_table(t: Table) -> str:
    def cell(c: Cell) -> str:
        text = c.text.replace("|", "\\|")
        return f"**{text}**" if c.mark == "best" else f"_{text}_" if c.mark == "second" else text

    head = [*t.index, *t.columns]
    lines = [
        f"**{t.title}**",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join([":--"] * len(t.index) + ["--:"] * len(t.columns)) + "|",
    ]
    for idx, cells in t.rows:
        lines.append("| " + " | ".join([*idx, *(cell(c) for c in cells)]) + " |")
    if t.note:
        lines += ["", f"_{t.note.format(second='italics')}_"]
    return "\n".join(lines)


_LATEX_ESCAPE = {"&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#", "$": r"\$", "{": r"\{", "}": r"\}"}


def _tex(text: str) -> str:
    out = "".join(_LATEX_ESCAPE.get(ch, ch) for ch in text)
    return (
        out.replace("±", r"$\pm$")
        .replace("–", "--")
        .replace("−", "$-$")
        .replace("×", r"$\times$")
        .replace("Δ", r"$\Delta$")
        .replace("<", r"$<$")
    )


def _latex_table(t: Table) -> str:
    def cell(c: Cell) -> str:
        text = _tex(c.text)
        return (
            rf"\textbf{{{text}}}"
            if c.mark == "best"
            else (rf"\underline{{{text}}}" if c.mark == "second" else text)
        )

    spec = "l" * len(t.index) + "r" * len(t.columns)
    lines = [
        r"\begin{table}[ht]",
        r"\centering",
        rf"\caption{{{_tex(t.title)}. {_tex(t.note.format(second='underlined'))}.}}",
        rf"\label{{tab:{t.name.replace('_', '-')}}}",
        rf"\begin{{tabular}}{{{spec}}}",
        r"\hline",
        " & ".join(_tex(h) for h in [*t.index, *t.columns]) + r" \\",
        r"\hline",
    ]
    for idx, cells in t.rows:
        lines.append(" & ".join([*(_tex(i) for i in idx), *(cell(c) for c in cells)]) + r" \\")
    lines += [r"\hline", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines)


def render(report: Report, fmt: str) -> str:
    """The report as one Markdown or LaTeX document."""
    if fmt == "md":
        parts = [f"# {report.title}", ""]
        parts += [f"- {line}" for line in report.info]
        parts += ["", "## Summary", ""] + [f"- {line}" for line in report.summary]
        for title, tables in report.sections:
            parts += ["", f"## {title}"]
            for t in tables:
                parts += ["", _md_table(t)]
        if report.figures:
            parts += ["", "## Figures", ""]
            parts += [f"![{p.stem}]({p.name})" for p in report.figures]
        if report.failures:
            parts += ["", "## Failed runs", ""] + [f"- {f}" for f in report.failures]
        return "\n".join(parts) + "\n"
    if fmt == "latex":
        parts = [
            f"% {report.title}: generated by searchtrack report",
            rf"\section*{{{_tex(report.title)}}}",
        ]
        parts += (
            [r"\begin{itemize}"]
            + [rf"\item {_tex(s)}" for s in report.summary]
            + [r"\end{itemize}"]
        )
        for title, tables in report.sections:
            parts += [rf"\subsection*{{{_tex(title)}}}"] + [_latex_table(t) for t in tables]
        for p in report.figures:
            parts += [
                r"\begin{figure}[ht]\centering",
                rf"\includegraphics[width=\linewidth]{{{p.name}}}",
                rf"\caption{{{_tex(p.stem)}}}\end{{figure}}",
            ]
        return "\n".join(parts) + "\n"
    raise ConfigError(f"unknown report format {fmt!r}; known: {', '.join(FORMATS)}")


def write_report(
    folder: str | Path, fmt: str = "md", out: str | Path | None = None, figures: bool = True
) -> tuple[Report, list[Path]]:
    """Build and write the report of a sweep folder; returns the report and the files written.

    Args:
        folder: the sweep's output folder.
        fmt: ``md``, ``latex`` or ``csv``.
        out: where to write (default ``folder/report``).
        figures: draw the PNG figures.
    """
    from searchtrack.files import check_output_dir

    if fmt not in FORMATS:
        raise ConfigError(f"unknown report format {fmt!r}; known: {', '.join(FORMATS)}")
    results = load_results(folder)
    target = check_output_dir(out if out is not None else Path(folder) / REPORT_DIR, "--out")
    report = build_report(results)
    target.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if figures:
        report.figures = draw_figures(results, target)
        written += report.figures
    if fmt == "csv":
        for _, tables in report.sections:
            for t in tables:
                path = target / f"{t.name}.csv"
                t.raw.to_csv(path, index=False, float_format=CSV_FLOAT_FORMAT)
                written.append(path)
        if not results.failed.empty:
            path = target / "failed_runs.csv"
            cols = [c for c in ("key", *FILTER_KEYS, "error") if c in results.failed]
            results.failed[cols].to_csv(path, index=False, float_format=CSV_FLOAT_FORMAT)
            written.append(path)
    else:
        path = target / ("report.md" if fmt == "md" else "report.tex")
        path.write_text(render(report, fmt))
        written.append(path)
    summary = target / "summary.txt"
    summary.write_text("\n".join(report.info + report.summary) + "\n")
    written.append(summary)
    return report, written
