"""Reports: tables from a fixture of results (marks, means, paired tests), formats, plots."""

from __future__ import annotations

import csv
import math
import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from searchtrack.experiments.report import build_report, load_results, write_report
from searchtrack.experiments.spec import build_sweep
from searchtrack.experiments.stats import paired_test, rank_marks, ratio_interval
from searchtrack.experiments.sweep import run_sweep
from tests.experiments.helpers import FIXTURES, store_from_csv
from tests.helpers import cli

CSV = FIXTURES / "results_small.csv"
META = {
    "kind": "missions",
    "name": "fixture",
    "reference": "ours",
    "methods": ["ours", "random", "central-kf"],
    "envs": ["open", "city1"],
    "factors": [],
}


@pytest.fixture
def folder(tmp_path):
    store_from_csv(CSV, tmp_path, META).close()
    return tmp_path


@pytest.fixture(scope="module")
def rows() -> pd.DataFrame:
    df = pd.read_csv(CSV)
    return df[df["status"] == "ok"]


def _table(report, name):
    return next(t for _, tables in report.sections for t in tables if t.name == name)


def test_mission_time_table_is_the_papers_layout(folder, rows):
    report = build_report(load_results(folder))
    table = _table(report, "mission_time_open")
    assert table.index == ["agents", "targets"]
    assert table.columns == ["ours", "random", "central-kf"]
    assert [idx for idx, _ in table.rows] == [["2", "2"], ["4", "5"], ["mean", "of cells"]]
    # Cells are mean ± std (n − 1) of the fixture's runs.
    sub = rows[(rows["env"] == "open") & (rows["agents"] == 2) & (rows["method"] == "random")]
    text = table.rows[0][1][1].text
    assert text == f"{sub['mission_time_s'].mean():.1f} ± {sub['mission_time_s'].std():.1f}"
    # Best and second best per row: ours, then central-kf; in (4, 5) central-kf wins.
    assert [c.mark for c in table.rows[0][1]] == ["best", "", "second"]
    assert [c.mark for c in table.rows[1][1]] == ["second", "", "best"]
    # The city1 sub-table exists separately.
    assert _table(report, "mission_time_city1").columns == ["ours", "random", "central-kf"]


def test_paired_t_tests_match_scipy_on_common_seeds(folder, rows):
    report = build_report(load_results(folder))
    raw = _table(report, "ttest_city1").raw
    got = raw[(raw["agents"] == 4) & (raw["method"] == "random")].iloc[0]
    cell = rows[(rows["env"] == "city1") & (rows["agents"] == 4)]
    ours = cell[cell["method"] == "ours"].set_index(["position_set", "rep"])["mission_time_s"]
    rand = cell[cell["method"] == "random"].set_index(["position_set", "rep"])["mission_time_s"]
    expected = stats.ttest_rel(ours.sort_index(), rand.loc[ours.sort_index().index])
    assert got["n"] == 6
    assert got["p"] == pytest.approx(expected.pvalue)
    assert got["t"] == pytest.approx(expected.statistic)
    assert got["mean_diff"] == pytest.approx((ours - rand).mean())


def test_summary_says_where_ours_wins_and_loses(folder):
    report = build_report(load_results(folder))
    text = "\n".join(report.summary)
    assert "open: ours has the lowest mean mission time in 1 of 2 cells (second in 1)" in text
    assert "city1: ours has the lowest mean mission time in 2 of 2 cells" in text
    assert "open: ours is never significantly slower than another method in a cell." in text
    assert (
        "open: ours is slower, not significantly, in 1 comparison(s) by 18.1 s: (4, 5) to" in text
    )
    assert "city1: ours is never slower than another method on average in a cell." in text
    assert "1 failed" in report.info[0]
    assert any("ConfigError: boom" in f for f in report.failures)


def test_a_sweep_not_run_to_the_end_reports_the_cells_it_has(tmp_path):
    df = pd.read_csv(CSV)
    # The reference's runs of one cell are missing (a sweep stopped before they ran).
    gone = (df["method"] == "ours") & (df["env"] == "open") & (df["agents"] == 4)
    partial = tmp_path / "partial.csv"
    df[~gone].to_csv(partial, index=False)
    store_from_csv(partial, tmp_path / "store", META).close()
    report = build_report(load_results(tmp_path / "store"))
    text = "\n".join(report.summary)
    assert "open: ours has the lowest mean mission time in 1 of 2 cells" in text
    assert "(4, 5) to" not in text  # no comparison where ours has no runs


def test_the_mean_of_cells_takes_the_cells_every_method_has(tmp_path):
    df = pd.read_csv(CSV)
    # random clears nothing in one cell: no tracking time there. Its mean of cells must not
    # be taken over its other cells alone, nor the others' over all of theirs.
    gone = (df["method"] == "random") & (df["env"] == "open") & (df["agents"] == 4)
    df.loc[gone, "mean_tracking_time_s"] = np.nan
    path = tmp_path / "nan.csv"
    df.to_csv(path, index=False)
    store_from_csv(path, tmp_path / "store", META).close()
    report = build_report(load_results(tmp_path / "store"))
    table = _table(report, "mean_tracking_time_open")
    label, cells = table.rows[-1]
    assert label == ["mean", "of 1 cell"]
    kept = df[(df["env"] == "open") & (df["agents"] == 2)]
    for col, cell in zip(table.columns, cells, strict=True):
        want = kept[kept["method"] == col]["mean_tracking_time_s"].mean()
        if np.isfinite(want):
            assert cell.text.startswith(f"{want:.1f}")
    # Mission time has every cell: the row keeps its name.
    assert _table(report, "mission_time_open").rows[-1][0] == ["mean", "of cells"]


def test_losses_are_split_into_significant_and_not():
    from searchtrack.experiments.report import _losses_summary

    lines = _losses_summary(
        "open",
        "ours",
        [
            ("(8, 2) to swarm", 20.04, 0.003),
            ("(2, 2) to random", 1.2, 0.6),
            ("(4, 4) to x", 5.0, math.nan),
        ],
    )
    assert lines == [
        "open: ours is significantly slower (paired t-test, p < 0.05) in (8, 2) to swarm by 20.0 s "
        "(p=0.003).",
        "open: ours is slower, not significantly, in 2 comparison(s) by 1.2–5.0 s, 1 with too few "
        "pairs for a test: (2, 2) to random; (4, 4) to x.",
    ]


@pytest.mark.parametrize("fmt", ["md", "latex", "csv"])
def test_report_formats_through_the_cli(fmt, folder, capsys):
    code, out, err = cli(["report", folder, "--format", fmt, "--no-figures"], capsys)
    assert code == 0, err
    assert "ours has the lowest mean mission time" in out
    target = folder / "report"
    if fmt == "md":
        md = (target / "report.md").read_text()
        assert "| agents | targets | ours | random | central-kf |" in md
        # The best cell in bold, the second best in italics, and paired tests.
        assert re.search(r"\| \*\*\d+\.\d ± \d+\.\d\*\* \|", md)
        assert re.search(r"\| _\d+\.\d ± \d+\.\d_ \|", md)
        assert "p=" in md
    elif fmt == "latex":
        tex = (target / "report.tex").read_text()
        assert r"\textbf{" in tex and r"\underline{" in tex and r"$\pm$" in tex
        assert r"\begin{tabular}" in tex
    else:
        with open(target / "mission_time_open.csv") as fh:
            recs = list(csv.DictReader(fh))
        assert {r["method"] for r in recs} == {"ours", "random", "central-kf"}
        assert all(not math.isnan(float(r["mean"])) for r in recs)
        assert (target / "ttest_open.csv").is_file()
        assert (target / "failed_runs.csv").is_file()
    assert (target / "summary.txt").read_text().strip()


def test_figures_are_written(folder):
    _, written = write_report(folder, "md")
    names = {p.name for p in written}
    assert {"mission_time_open.png", "mission_time_box_city1.png", "metrics_open.png"} <= names
    assert all(p.stat().st_size > 1000 for p in written if p.suffix == ".png")


def test_rank_marks_and_degenerate_pairs():
    assert rank_marks({"a": 1.0, "b": 2.0, "c": 3.0}, True) == {"a": "best", "b": "second", "c": ""}
    assert rank_marks({"a": 1.0, "b": 2.0}, False) == {"a": "second", "b": "best"}
    assert rank_marks({"a": 5.0, "b": 5.0, "c": 7.0}, True) == {
        "a": "best",
        "b": "best",
        "c": "second",
    }
    assert rank_marks({"a": math.nan, "b": 1.0}, True) == {"a": "", "b": "best"}
    # Both methods at the cap in every run: no difference, p = 1 (scipy would give NaN).
    cap = np.full(5, 300.0)
    assert (paired_test(cap, cap).t, paired_test(cap, cap).p) == (0.0, 1.0)


def _tiny_robustness_sweep(folder, name: str, **overrides) -> None:
    """Run a tiny sweep over the message loss (p_cf 0.5 and 0.9, nearest-frontier, 1 target,
    3 s cap) into ``folder``; ``overrides`` replace its grid's entries."""
    grid = {
        "name": name,
        "envs": ["open", "city1"],
        "agents": [1, 2],
        "targets": [1],
        "position_sets": 1,
        "reps": 2,
        "methods": ["nearest-frontier"],
        "scenario": {"cap_s": 3.0},
        "factors": [{"label": "p_cf", "key": "comm.loss_prob", "values": [0.5, 0.9]}],
    }
    run_sweep(build_sweep({**grid, **overrides}, name), folder, workers=1, progress=False)


def test_robustness_report_from_a_tiny_sweep(tmp_path):
    _tiny_robustness_sweep(tmp_path, "tiny-robustness")
    report, written = write_report(tmp_path, "md")
    # One table per env and method: curves are never pooled across maps.
    for env in ("open", "city1"):
        table = _table(report, f"robustness_mission_time_{env}_nearest-frontier")
        assert [idx for idx, _ in table.rows] == [
            ["nominal", ""],
            ["p_cf", "0.5"],
            ["p_cf", "0.9"],
        ]
        assert table.columns == ["1 agents, 1 targets", "2 agents, 1 targets"]
        assert set(table.raw["env"]) == {env} and set(table.raw["n"]) == {2}
    assert "robustness.png" in {p.name for p in written}
    (wall,) = [x for x in report.info if x.startswith("wall time:")]
    assert wall.endswith(" s for 24 runs over 1 invocation(s) on this process"), wall
    lines = [x for x in report.summary if x.startswith("robustness")]
    assert [x.split(":")[0] for x in lines] == [
        "robustness (nearest-frontier on open)",
        "robustness (nearest-frontier on city1)",
    ]
    assert all(" at p_cf=0.9, mission time 1 agents × 1 targets " in x for x in lines)
    assert all("largest increase over nominal" in x for x in lines)
    assert all("(nominal " in x and "nan" not in x for x in lines)


def test_robustness_tables_keep_levels_that_are_whole_numbers(tmp_path):
    # With only numeric levels the level column is read as floats (the nominal rows hold
    # None), so the level 1 is stored as 1.0; its rows must still be found.
    _tiny_robustness_sweep(
        tmp_path,
        "tiny-whole-levels",
        envs=["open"],
        agents=[2],
        reps=1,
        factors=[
            {"label": "p_cf", "key": "comm.loss_prob", "values": [0.5]},
            {"label": "lossy", "key": "faults.lossy_agents", "values": [1, 2]},
        ],
    )
    report, _ = write_report(tmp_path, "md", figures=False)
    table = _table(report, "robustness_mission_time_open_nearest-frontier")
    assert [idx for idx, _ in table.rows] == [
        ["nominal", ""],
        ["p_cf", "0.5"],
        ["lossy", "1"],
        ["lossy", "2"],
    ]


def test_robustness_summary_without_nominal_runs_compares_with_nothing(tmp_path):
    _tiny_robustness_sweep(
        tmp_path, "tiny-levels-only", envs=["open"], agents=[1], reps=1, nominal=False
    )
    report, _ = write_report(tmp_path, "md", figures=False)
    (line,) = [x for x in report.summary if x.startswith("robustness")]
    assert " at p_cf=0.9, mission time 1 agents × 1 targets " in line
    assert "nominal" not in line and "nan" not in line


def test_predictor_and_lstm_vs_kf_sweeps_report(tmp_path):
    spec = build_sweep(
        {"kind": "predictors", "test_sets": ["hotel"], "predictors": ["cv"], "max_windows": 30},
        "p",
    )
    run_sweep(spec, tmp_path / "p", workers=1, progress=False)
    report, _ = write_report(tmp_path / "p", "csv", figures=False)
    assert report.summary == [report.summary[0]] and "hotel: lowest ADE" in report.summary[0]
    table = _table(report, "predictors")
    assert table.raw["n_windows"].tolist() == [30, 30]


def _tiny_sweep_report(folder, name: str, targets: int, reps: int):
    """The md report of a small sweep (open, 2 agents, nearest-frontier and random, 40 s cap)
    run into ``folder``."""
    spec = build_sweep(
        {
            "name": name,
            "envs": ["open"],
            "agents": [2],
            "targets": [targets],
            "position_sets": 1,
            "reps": reps,
            "methods": ["nearest-frontier", "random"],
            "scenario": {"cap_s": 40.0},
        },
        name,
    )
    run_sweep(spec, folder, workers=1, progress=False)
    report, _ = write_report(folder, "md", figures=False)
    return report


def test_mean_clear_time_has_its_tables_tests_and_summary(tmp_path):
    """The clear time (uncleared targets at the cap) is reported beside mission time, with its
    own paired tests, so cells where every mission hits the cap still separate methods."""
    report = _tiny_sweep_report(tmp_path, "tiny-clear", targets=3, reps=3)
    results = load_results(tmp_path)
    df = results.frame
    table = _table(report, "mean_clear_time_open")
    assert table.columns == ["nearest-frontier", "random"]
    nf = df[df["method"] == "nearest-frontier"]["mean_clear_time_s"].astype(float)
    assert table.rows[0][1][0].text.startswith(f"{nf.mean():.1f} ± ")
    tests = _table(report, "ttest_mean_clear_time_open")
    assert "clear time" in tests.title
    a = df[df["method"] == "nearest-frontier"].sort_values("rep")["mean_clear_time_s"]
    b = df[df["method"] == "random"].sort_values("rep")["mean_clear_time_s"]
    raw = tests.raw[(tests.raw["agents"] == 2) & (tests.raw["method"] == "random")]
    assert float(raw["mean_diff"].iloc[0]) == pytest.approx(float((a.values - b.values).mean()))
    assert any(
        line.startswith("open, clear time: nearest-frontier has the lowest")
        for line in report.summary
    )


def _km_median(d: np.ndarray, event: np.ndarray) -> float:
    """Product-limit estimate by hand: events before censorings at equal times."""
    order = np.lexsort((~event, d))
    d, event = d[order], event[order]
    surv, at_risk = 1.0, len(d)
    for t in np.unique(d):
        here = d == t
        deaths = int((here & event).sum())
        if deaths:
            surv *= 1.0 - deaths / at_risk
            if surv <= 0.5:
                return float(t)
        at_risk -= int(here.sum())
    return math.inf


def test_tracking_median_is_kaplan_meiers_with_uncleared_targets_censored():
    from searchtrack.experiments.stats import tracking_durations, tracking_median

    d, ok = tracking_durations([1.0, 2.0, None, 4.0, 0.0], [3.0, None, None, 7.0, 1.0], 10.0)
    assert d.tolist() == [2.0, 8.0, 3.0, 1.0]  # the undetected target is left out
    assert ok.tolist() == [True, False, True, True]
    # By hand: S(1) = 3/4, S(2) = 3/4 · 2/3 = 1/2 → median 2; the mean over cleared is 2.
    assert tracking_median(d, ok) == 2.0
    rng = np.random.default_rng(0)
    for _ in range(50):
        d = np.round(rng.exponential(10.0, 25), 1)
        ok = rng.random(25) < 0.7
        assert tracking_median(d, ok) == _km_median(d, ok)
    # Censoring matters: the long uncleared durations keep the estimate up, where leaving
    # them out (the mean tracking time's way) does not.
    d = np.array([1.0, 2.0, 3.0, 50.0, 60.0, 70.0, 80.0])
    ok = np.array([True, True, True, False, False, False, False])
    assert tracking_median(d, ok) == math.inf
    assert tracking_median(d[ok], ok[ok]) == 2.0
    assert math.isnan(tracking_median(np.zeros(0), np.zeros(0, bool)))


def test_report_has_the_censored_tracking_median_per_cell(tmp_path):
    report = _tiny_sweep_report(tmp_path, "tiny-track", targets=4, reps=4)
    df = load_results(tmp_path).frame
    table = _table(report, "tracking_median_open")
    assert table.columns == ["nearest-frontier", "random"]
    censored = 0
    for i, m in enumerate(table.columns):
        runs = df[df["method"] == m]
        d, ok = [], []
        for first, clear, end in zip(
            runs["target_first_detection_s"],
            runs["target_clear_s"],
            runs["sim_time_s"],
            strict=True,
        ):
            for f, c in zip(first, clear, strict=True):
                if f is not None:
                    d.append((c if c is not None else end) - f)
                    ok.append(c is not None)
        censored += ok.count(False)
        want = _km_median(np.array(d), np.array(ok))
        text = table.rows[0][1][i].text
        assert text == (f"{want:.1f}" if math.isfinite(want) else ">")
    assert censored > 0  # the fixture has the case the table is for


def test_ratio_interval_pairs_the_runs():
    rng = np.random.default_rng(3)
    ref = rng.uniform(50.0, 250.0, 200)  # runs that differ widely, as missions do
    # The same runs 10 % longer: pairing leaves no doubt about the ratio.
    lo, hi = ratio_interval(1.1 * ref, ref)
    assert lo == pytest.approx(1.1, abs=1e-12) and hi == pytest.approx(1.1, abs=1e-12)
    # Independent noise on top: an interval around the point ratio that narrows with more runs.
    noisy = 1.1 * ref + rng.normal(0.0, 20.0, ref.size)
    lo, hi = ratio_interval(noisy, ref)
    assert lo < noisy.mean() / ref.mean() < hi
    lo_few, hi_few = ratio_interval(noisy[:50], ref[:50])
    assert hi_few - lo_few > hi - lo
    assert ratio_interval(noisy, ref) == (lo, hi)  # the draws depend on the seed alone
    with pytest.raises(ValueError, match="paired"):
        ratio_interval(noisy, ref[:10])
