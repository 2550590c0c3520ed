"""Offline comparison of predictors on held-out windows (the paper's Table 4).

Every predictor of a test set is scored on the same windows: all of the set's windows, or a
seeded subsample of ``max_windows`` of them. The default cap, :data:`DEFAULT_MAX_WINDOWS`, exists
because the GP baselines fit 2 GPs per window (tens of milliseconds each): with 500 windows the
five GPs take about 5 minutes per test set on one core (measured: 9 CPU-minutes for hotel and
synthetic-test together), the LSTM and constant velocity well under a second.
``max_windows=None`` scores every window (hotel alone has 4872).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from searchtrack.prediction.datasets import DRIFT_TEST_SETS, PEDESTRIAN_TEST_SETS
from searchtrack.prediction.gaussian_process import KERNELS
from searchtrack.prediction.registry import CV_VARIANTS, load_predictor
from searchtrack.prediction.training import evaluate_on, held_out_windows

DEFAULT_MAX_WINDOWS = 500
"""Windows per test set scored by default (seeded subsample)."""
GP_NAMES = tuple(f"gp-{k}" for k in KERNELS)

DEFAULT_PLAN: dict[str, tuple[str, ...]] = {
    **{name: ("lstm", "cv", *CV_VARIANTS, *GP_NAMES) for name in PEDESTRIAN_TEST_SETS},
    **{name: ("lstm-drift", "cv", *GP_NAMES) for name in DRIFT_TEST_SETS},
}
"""Test set → predictors scored on it: each LSTM on the test sets of its own domain; on
pedestrians also the constant-velocity variants (last step, last 3 and 6 points)."""


def evaluate_predictors(
    plan: Mapping[str, Sequence[str]] | None = None,
    max_windows: int | None = DEFAULT_MAX_WINDOWS,
    seed: int = 0,
) -> dict[str, dict[str, dict[str, float]]]:
    """ADE/FDE mean and std [m] of each predictor on each test set.

    Args:
        plan: test set → predictor names (default :data:`DEFAULT_PLAN`).
        max_windows: windows per test set (seeded subsample), None for all.
        seed: seed of the subsample.

    Returns:
        ``{test_set: {predictor: {"ade_mean", "ade_std", "fde_mean", "fde_std"}}}``.
    """
    plan = dict(DEFAULT_PLAN if plan is None else plan)
    windows = held_out_windows(tuple(plan), max_windows, seed)
    return {
        test_set: {name: evaluate_on(load_predictor(name), windows[test_set]) for name in names}
        for test_set, names in plan.items()
    }


def results_table(results: dict[str, dict[str, dict[str, float]]], test_set: str):
    """A rich table of one test set: rows ADE/FDE mean and std, one column per predictor."""
    from rich.table import Table

    scores = results[test_set]
    names = list(scores)

    def lowest(key: str) -> str:
        return min(names, key=lambda n: scores[n][key])

    best = {key: lowest(key) for key in ("ade_mean", "fde_mean")}
    # Enough decimals for two significant digits of the smallest mean (drift errors are mm).
    smallest = min(scores[n][k] for n in names for k in ("ade_mean", "fde_mean"))
    decimals = max(3, 1 - math.floor(math.log10(smallest))) if smallest > 0 else 3
    table = Table(title=f"{test_set}: displacement error \\[m] (ADE = mean L2)")
    table.add_column("metric")
    table.add_column("")
    for name in names:
        table.add_column(name, justify="right")
    for metric in ("ade", "fde"):
        for stat in ("mean", "std"):
            key = f"{metric}_{stat}"
            cells = [f"{scores[n][key]:.{decimals}f}" for n in names]
            cells = [
                f"[bold green]{c}[/]" if best.get(key) == n else c
                for c, n in zip(cells, names, strict=True)
            ]
            table.add_row(metric.upper() if stat == "mean" else "", stat, *cells)
    return table
