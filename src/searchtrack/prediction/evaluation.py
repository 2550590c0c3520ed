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
from pathlib import Path

import numpy as np

from searchtrack.errors import ConfigError
from searchtrack.prediction.base import DT_S, FUTURE_STEPS, PAST_STEPS, Predictor
from searchtrack.prediction.datasets import (
    DRIFT_TEST_SETS,
    PEDESTRIAN_TEST_SETS,
    dataset_timed_windows,
    read_eth_ucy_timed,
    subsample_index,
    timed_windows,
)
from searchtrack.prediction.gaussian_process import KERNELS
from searchtrack.prediction.registry import CV_VARIANTS, load_predictor
from searchtrack.prediction.training import evaluate_on

DEFAULT_MAX_WINDOWS = 500
"""Windows per test set scored by default (seeded subsample)."""
GP_NAMES = tuple(f"gp-{k}" for k in KERNELS)

_LSTMS = ("lstm", "lstm-all", "lstm-track", "lstm-ade", "lstm-online")
DEFAULT_PLAN: dict[str, tuple[str, ...]] = {
    **{
        name: (*_LSTMS, "linear-online", "cv", *CV_VARIANTS, *GP_NAMES)
        for name in PEDESTRIAN_TEST_SETS
    },
    **{name: ("lstm-drift", "cv", *GP_NAMES) for name in DRIFT_TEST_SETS},
}
"""Test set → predictors scored on it: each LSTM on the test sets of its own domain; on
pedestrians also the scene's own linear maps (``linear-online``) and the constant-velocity
variants (last step, last 3 and 6 points)."""


def tracked_windows(
    windows: np.ndarray,
    noise_m: float,
    miss_prob: float,
    seed: int | Sequence[int] = 0,
    process_noise: float = 0.5,
    speed_sigma_mps: float = 1.5,
    whole: bool = False,
) -> np.ndarray:
    """``windows`` with each observed part replaced by what a Kalman track of it holds.

    As in a mission, the predictor then sees track estimates, not true positions: each observed
    point is measured with Gaussian noise of ``noise_m`` [m] per axis, or missed with
    probability ``miss_prob`` (never the first: it starts the track); a constant-velocity
    Kalman filter (:mod:`searchtrack.belief.tracks`, white-acceleration density
    ``process_noise`` [m²/s³], initial speed std ``speed_sigma_mps``) runs over them, and its
    position estimate at every step is the history. The future part is left as it was, unless
    ``whole``: then the filter runs on through it too (what a watcher learns the future was),
    with the observed part as without ``whole``.
    """
    from searchtrack.belief.tracks import cv_matrices, kalman_update

    if not (noise_m > 0 and 0 <= miss_prob < 1):
        raise ValueError("noise_m must be positive and miss_prob in [0, 1)")
    rng = np.random.default_rng(seed)
    past = windows[:, :PAST_STEPS]
    n = len(windows)
    z = past + rng.normal(0.0, noise_m, past.shape)
    seen = rng.random((n, PAST_STEPS)) >= miss_prob
    seen[:, 0] = True
    f, q = cv_matrices(DT_S, process_noise)
    x = np.zeros((n, 4))
    x[:, :2] = z[:, 0]
    p = np.zeros((n, 4, 4))
    p[:, 0, 0] = p[:, 1, 1] = noise_m**2
    p[:, 2, 2] = p[:, 3, 3] = speed_sigma_mps**2
    r_var = np.full(n, noise_m**2)
    out = windows.copy()
    out[:, 0] = x[:, :2]
    if whole:  # drawn after the observed part's draws, which stay as they were
        after = windows[:, PAST_STEPS:]
        z = np.concatenate([z, after + rng.normal(0.0, noise_m, after.shape)], axis=1)
        seen = np.concatenate([seen, rng.random(after.shape[:2]) >= miss_prob], axis=1)
    for k in range(1, z.shape[1]):
        x = x @ f.T
        p = f @ p @ f.T + q
        m = seen[:, k]
        if m.any():
            x[m], p[m] = kalman_update(x[m], p[m], z[m, k], r_var[m])
        out[:, k] = x[:, :2]
    return out


def evaluate_online(
    predictor: Predictor,
    scored: np.ndarray,
    scored_end: np.ndarray,
    watched: np.ndarray,
    watched_end: np.ndarray,
) -> dict[str, float]:
    """ADE/FDE summary of a predictor that learns online, as it would do watching the scene.

    Time runs in steps of DT_S. Each window of ``scored`` is predicted at its last observed point
    ``scored_end``; before that, the predictor observes every window of ``watched`` whose future
    had ended by then (``watched_end`` + FUTURE_STEPS ≤ the time of prediction). ``watched`` is
    what the watcher knows of the scene (every window, or its tracks' estimates of them);
    ``scored`` are the windows scored, against their true futures. The predictor starts from
    :meth:`reset`.
    """
    from searchtrack.prediction.metrics import summarise

    if not predictor.learns_online:
        raise ValueError(f"{predictor.name} does not learn online")
    predictor.reset()  # type: ignore[attr-defined]
    done = np.asarray(watched_end, dtype=np.int64) + FUTURE_STEPS
    order = np.argsort(done, kind="stable")
    done_sorted = done[order]
    ends = np.asarray(scored_end, dtype=np.int64)
    by_time = np.argsort(ends, kind="stable")
    times, first = np.unique(ends[by_time], return_index=True)
    predicted = np.empty((len(scored), FUTURE_STEPS, 2))
    learned = 0
    for t, lo, hi in zip(times, first, [*first[1:], len(by_time)], strict=True):
        upto = int(np.searchsorted(done_sorted, t, side="right"))
        if upto > learned:
            predictor.observe(watched[order[learned:upto]])  # type: ignore[attr-defined]
            learned = upto
        rows = by_time[lo:hi]
        predicted[rows] = predictor.predict(scored[rows, :PAST_STEPS])
    return summarise(predicted, scored[:, PAST_STEPS:])


def evaluate_in_scene(
    predictor: Predictor,
    scored: np.ndarray,
    scored_end: np.ndarray,
    watched: np.ndarray,
    watched_end: np.ndarray,
) -> dict[str, float]:
    """ADE/FDE summary of ``predictor`` on the windows ``scored`` of one scene: a predictor
    that learns online watching the scene as it goes (:func:`evaluate_online`, same
    arguments), any other on those windows alone (:func:`evaluate_on`)."""
    if not predictor.learns_online:
        return evaluate_on(predictor, scored)
    return evaluate_online(predictor, scored, scored_end, watched, watched_end)


def evaluate_predictors(
    plan: Mapping[str, Sequence[str]] | None = None,
    max_windows: int | None = DEFAULT_MAX_WINDOWS,
    seed: int = 0,
    track_noise_m: float | None = None,
    track_miss_prob: float = 0.2,
    scene_files: Mapping[str, Path] | None = None,
) -> dict[str, dict[str, dict[str, float]]]:
    """ADE/FDE mean and std [m] of each predictor on each test set.

    Args:
        plan: test set → predictor names (default :data:`DEFAULT_PLAN`); a test set may also
            be a name of ``scene_files``.
        max_windows: windows per test set (seeded subsample), None for all.
        seed: seed of the subsample (and of the measurement noise).
        track_noise_m: if given, the histories are Kalman track estimates from measurements
            with this noise [m] and ``track_miss_prob`` misses (:func:`tracked_windows`);
            errors are still against the true future.
        scene_files: name → an ETH/UCY-format file (``frame ped_id x y``, 0.4 s, frames 10
            apart; :func:`~searchtrack.prediction.datasets.read_eth_ucy_file`) scored as a test
            set of that name — a scene no shipped predictor has seen.

    Returns:
        ``{test_set: {predictor: {"ade_mean", "ade_std", "fde_mean", "fde_std"}}}``.
    """
    plan = dict(DEFAULT_PLAN if plan is None else plan)
    files = dict(scene_files or {})
    # Every window of each test set, with the time of its last observed point, and the
    # generator of its subsample.
    scenes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    rngs: dict[str, np.random.Generator] = {}
    for k, name in enumerate(s for s in plan if s not in files):
        scenes[name] = dataset_timed_windows(name)
        rngs[name] = np.random.default_rng([seed, k])
    for k, (name, path) in enumerate(files.items()):
        try:
            tracks = read_eth_ucy_timed(path)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        scenes[name] = timed_windows(tracks)
        if len(scenes[name][0]) == 0:
            raise ConfigError(f"{path}: no track of at least 5 s (25 points at 0.2 s) to score")
        rngs[name] = np.random.default_rng([seed, len(plan) + k])
    results: dict[str, dict[str, dict[str, float]]] = {}
    for k, (test_set, (every, ends)) in enumerate(scenes.items()):
        idx = subsample_index(len(every), max_windows, rngs[test_set])
        idx = np.arange(len(every)) if idx is None else idx
        predictors = {name: load_predictor(name) for name in plan[test_set]}
        scored, watched = every[idx], every  # what a watcher knows: every window as it was
        if track_noise_m is not None:
            scored = tracked_windows(scored, track_noise_m, track_miss_prob, seed + k)
            if any(p.learns_online for p in predictors.values()):
                # ... or its tracks' estimates of them, futures included
                watched = tracked_windows(
                    every, track_noise_m, track_miss_prob, [seed, k, 1], whole=True
                )
        results[test_set] = {
            name: evaluate_in_scene(p, scored, ends[idx], watched, ends)
            for name, p in predictors.items()
        }
    return results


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
