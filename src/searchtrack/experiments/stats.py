"""Statistics of sweep results: per-cell summaries, rankings and paired t-tests.

Results come as a pandas DataFrame with one row per successful run (see
:meth:`searchtrack.experiments.store.ResultStore.frame`). Runs of different methods on the same
``(position_set, rep)`` of a cell share their seeds (common random numbers), so methods are
compared with the *paired* t-test on the per-run differences d_i = x_ref,i − x_other,i:
t = mean(d) / (std(d) / sqrt(n)), n − 1 degrees of freedom (``scipy.stats.ttest_rel``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

CELL = ("env", "agents", "targets")
"""A cell of the grid."""
PAIR = ("position_set", "rep")
"""What identifies one run of a cell across methods (its seeds)."""


@dataclass(frozen=True)
class Metric:
    """A reported metric: column, title, unit, and which direction is better."""

    column: str
    title: str
    unit: str
    lower_is_better: bool | None  # None: no "best" is marked
    scale: float = 1.0  # display factor (tracked ratio in %)
    digits: int = 1


METRICS = {
    "mission_time_s": Metric("mission_time_s", "Mission time", "s", True, digits=1),
    "mean_clear_time_s": Metric(
        "mean_clear_time_s", "Mean clear time (uncleared at the cap)", "s", True, digits=1
    ),
    "tracked_ratio": Metric("tracked_ratio", "Tracked ratio", "%", False, 100.0, digits=1),
    "mean_tracking_time_s": Metric(
        "mean_tracking_time_s", "Mean tracking time", "s", True, digits=1
    ),
    "mean_distance_m": Metric("mean_distance_m", "Mean distance per agent", "m", None, digits=1),
}


def cell_summary(
    df: pd.DataFrame, metric: str, by: Sequence[str] = (*CELL, "method")
) -> pd.DataFrame:
    """Mean, std (n − 1) and count of ``metric`` per group (NaN values are left out)."""
    values = pd.to_numeric(df[metric], errors="coerce")
    grouped = values.groupby([df[k] for k in by], sort=False, dropna=False)
    out = grouped.agg(["mean", "std", "count"]).rename(columns={"count": "n"})
    return out.reset_index()


def mean_over_cells(stats: pd.DataFrame, methods: Sequence[str]) -> tuple[pd.Series, int]:
    """The mean over cells of each method's cell means (``stats`` as :func:`cell_summary`
    gives them for one environment), over the cells every method with any value has: a
    method that cleared nothing in a hard cell has no tracking time there, and over its easy
    cells alone it would look best. A method with no value anywhere gets NaN. Returns the
    means (indexed by ``methods``) and the number of cells they are taken over."""
    wide = stats.pivot_table(
        index=["agents", "targets"], columns="method", values="mean", dropna=False
    ).reindex(columns=list(methods))
    common = wide.loc[:, wide.notna().any()].dropna()
    return common.mean().reindex(list(methods)), len(common)


def rank_marks(means: dict[str, float], lower_is_better: bool | None) -> dict[str, str]:
    """``best`` / ``second`` per column of one row (ties share a mark; NaN never marked)."""
    marks = {k: "" for k in means}
    if lower_is_better is None:
        return marks
    finite = sorted(
        {round(v, 9) for v in means.values() if v is not None and math.isfinite(v)},
        reverse=not lower_is_better,
    )
    for k, v in means.items():
        if v is None or not math.isfinite(v):
            continue
        if finite and round(v, 9) == finite[0]:
            marks[k] = "best"
        elif len(finite) > 1 and round(v, 9) == finite[1]:
            marks[k] = "second"
    return marks


@dataclass(frozen=True)
class PairedTest:
    """Paired t-test of the reference against one other method."""

    n: int
    ref_mean: float
    other_mean: float
    mean_diff: float  # reference − other
    t: float
    p: float


def paired_test(ref: np.ndarray, other: np.ndarray) -> PairedTest:
    """Paired t-test on matched arrays.

    When every difference is the same (for instance both methods hit the time cap in every
    run) the t statistic is undefined; the test is then reported as t = 0, p = 1 for equal
    values and t = ±inf, p = 0 for a constant non-zero difference.
    """
    from scipy import stats

    ref, other = np.asarray(ref, float), np.asarray(other, float)
    n = len(ref)
    d = ref - other
    if n < 2:
        return PairedTest(n, _mean(ref), _mean(other), _mean(d), math.nan, math.nan)
    if np.allclose(d, d[0], rtol=0.0, atol=1e-12):
        if abs(d[0]) <= 1e-12:
            t, p = 0.0, 1.0
        else:
            t, p = math.copysign(math.inf, d[0]), 0.0
    else:
        res = stats.ttest_rel(ref, other)
        t, p = float(res.statistic), float(res.pvalue)
    return PairedTest(n, float(ref.mean()), float(other.mean()), float(d.mean()), t, p)


def _mean(a: np.ndarray) -> float:
    return float(a.mean()) if len(a) else math.nan


def paired_tests(
    df: pd.DataFrame,
    reference: str,
    metric: str = "mission_time_s",
    by: Sequence[str] = CELL,
    pair_on: Sequence[str] = PAIR,
) -> pd.DataFrame:
    """Paired t-tests of ``reference`` against every other method, per group ``by``.

    Runs are matched on ``pair_on`` (their common seeds); unmatched runs are left out.
    Columns: the ``by`` keys, method, n, ref_mean, other_mean, mean_diff, t, p.
    """
    rows = []
    data = df[[*by, *pair_on, "method", metric]].copy()
    data[metric] = pd.to_numeric(data[metric], errors="coerce")
    data = data.dropna(subset=[metric])
    groups = data.groupby(list(by), sort=False) if by else [((), data)]
    for key, group in groups:
        key = key if isinstance(key, tuple) else (key,)
        ref = group[group["method"] == reference].set_index(list(pair_on))[metric]
        for method in group["method"].unique():
            if method == reference:
                continue
            other = group[group["method"] == method].set_index(list(pair_on))[metric]
            common = ref.index.intersection(other.index)
            if len(common) == 0:
                continue
            test = paired_test(ref.loc[common].to_numpy(), other.loc[common].to_numpy())
            rows.append({**dict(zip(by, key, strict=True)), "method": method, **test.__dict__})
    return pd.DataFrame(rows, columns=[*by, "method", *PairedTest.__dataclass_fields__])


def welch_test(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Welch's t-test (unequal variances): (t, p)."""
    from scipy import stats

    res = stats.ttest_ind(np.asarray(a, float), np.asarray(b, float), equal_var=False)
    return float(res.statistic), float(res.pvalue)


def format_p(p: float) -> str:
    """A p-value for tables: three significant digits, ``<1e-4`` below that."""
    if p is None or not math.isfinite(p):
        return "–"
    if p < 1e-4:
        return "<1e-4"
    return f"{p:.3g}" if p < 0.01 else f"{p:.3f}"


def tracking_durations(
    first_detection_s: Sequence[float | None],
    clear_s: Sequence[float | None],
    end_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One mission's tracking durations [s] of its detected targets and whether each ended in
    a clear (False: the target was never cleared, so its duration is censored at ``end_s``, the
    end of the mission). Targets never detected are left out."""
    first = np.array([np.nan if v is None else v for v in first_detection_s], dtype=float)
    clear = np.array([np.nan if v is None else v for v in clear_s], dtype=float)
    seen = np.isfinite(first)
    cleared = np.isfinite(clear[seen])
    return np.where(cleared, clear[seen], end_s) - first[seen], cleared


def ratio_interval(
    values: np.ndarray, reference: np.ndarray, resamples: int = 4000, seed: int = 0
) -> tuple[float, float]:
    """95 % paired bootstrap interval of mean(values) / mean(reference).

    ``values[i]`` and ``reference[i]`` are the same run under two conditions (common seeds):
    runs are drawn again with replacement, the same draw for both, ``resamples`` times. The
    draws depend only on ``seed`` and the number of runs, so intervals computed for several
    rows against one reference use the same draws.
    """
    x, ref = np.asarray(values, dtype=float), np.asarray(reference, dtype=float)
    if x.shape != ref.shape or x.ndim != 1 or x.size == 0:
        raise ValueError("values and reference must be paired runs: two 1-D arrays, same size")
    draws = np.random.default_rng(seed).integers(0, x.size, (resamples, x.size))
    ratios = x[draws].mean(axis=1) / ref[draws].mean(axis=1)
    lo, hi = np.percentile(ratios, [2.5, 97.5])
    return float(lo), float(hi)


def tracking_median(durations: np.ndarray, cleared: np.ndarray) -> float:
    """Kaplan–Meier median of tracking durations with the uncleared ones right-censored: the
    first duration at which the estimated share of targets still uncleared is at most one half.

    Unlike the mean over cleared targets it does not leave out the targets found and never
    cleared. inf when that share never falls to one half (more than half of the targets stayed
    uncleared for as long as they were watched), NaN without durations.
    """
    from scipy import stats

    d = np.asarray(durations, dtype=float)
    ok = np.asarray(cleared, dtype=bool)
    if d.size == 0:
        return math.nan
    if not ok.any():
        return math.inf
    sf = stats.ecdf(stats.CensoredData(uncensored=d[ok], right=d[~ok])).sf
    below = np.flatnonzero(sf.probabilities <= 0.5)
    return float(sf.quantiles[below[0]]) if below.size else math.inf
