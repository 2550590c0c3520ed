"""Executing runs, on whichever process or machine an executor sends them to.

A run travels as a plain dict (``key``, ``kind``, ``payload``) so that any executor can ship it;
:func:`run_chunk` executes a list of them and returns one result dict per run. A run that raises
is returned as failed with its error text; it never stops the chunk. Everything here is
deterministic in the payload: the same payload gives the same metrics (apart from wall time) in
any process (SPEC §11).
"""

from __future__ import annotations

import os
import socket
import threading
import time
import traceback
from collections.abc import Callable
from functools import cache
from typing import Any

WALL_KEYS = ("wall_time_s", "real_time_factor")
"""Metrics that measure the machine, not the mission (they differ between identical runs)."""

_prepared = False


def prepare_process() -> None:
    """One BLAS/OpenMP thread per process: a sweep's parallelism is its processes."""
    global _prepared
    if _prepared:
        return
    _prepared = True
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)
    except Exception:  # threadpoolctl missing or a library it cannot control: not fatal
        pass


def init_local_worker() -> None:
    """Initialiser of local pool workers: thread limits, and exit when the sweep dies.

    A pool worker whose parent was killed (SIGKILL cannot be caught, so the pool never shuts
    down) would otherwise finish its task and linger; it watches its parent and leaves.
    """
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    prepare_process()
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(0)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


def run_chunk(runs: list[dict[str, Any]], prepare: bool = True) -> list[dict[str, Any]]:
    """Execute ``runs`` one after another; one result dict per run, in order.

    ``prepare`` limits this process to one BLAS thread for good (worker processes); the
    in-process executor limits it only while the chunk runs.
    """
    if prepare:
        prepare_process()
    return [run_one(run) for run in runs]


def run_one(run: dict[str, Any]) -> dict[str, Any]:
    """Execute one run; failures are caught and returned with their error text.

    A mission that runs past ``run["wall_limit_s"]`` (when given) stops and fails with
    ``WallTimeExceeded``; the limit is not part of the payload, so it never changes a run's key.
    """
    from searchtrack.errors import SearchtrackError

    t0, cpu0 = time.perf_counter(), time.process_time()
    result: dict[str, Any] = {"key": run["key"], "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        metrics = _EXECUTE[run["kind"]](run["payload"], run.get("wall_limit_s"))
        result.update(status="ok", metrics=metrics, error=None, traceback=None)
    except Exception as exc:
        if isinstance(exc, SearchtrackError):
            error = str(exc)
        else:
            error = f"{type(exc).__name__}: {exc}"
        result.update(
            status="failed",
            metrics=None,
            error=error.splitlines()[0] if error else type(exc).__name__,
            traceback=traceback.format_exc(),
        )
    result["wall_time_s"] = time.perf_counter() - t0
    # CPU time does not grow when other processes share the cores: the better basis for
    # estimating how long a sweep takes on an idle machine.
    result["cpu_time_s"] = time.process_time() - cpu0
    return result


# ---------------------------------------------------------------------------------- kinds
def _mission(payload: dict[str, Any], wall_limit_s: float | None) -> dict[str, Any]:
    import tomllib

    from searchtrack.scenario import Scenario
    from searchtrack.sim.engine import Mission

    scenario = Scenario.build(tomllib.loads(payload["scenario"]), "run")
    result = Mission(scenario).run(record=False, wall_limit_s=wall_limit_s)
    metrics = dict(result.metrics)
    # Which map ran, beside its name: the hash of the grid.
    metrics.setdefault("map_fingerprint", result.map.fingerprint())
    return metrics


def _lstm_vs_kf(payload: dict[str, Any], wall_limit_s: float | None) -> dict[str, Any]:
    """One arm of one case of the tracking study, as in :func:`lstm_vs_kf.run_case`."""
    import math

    from searchtrack.experiments import lstm_vs_kf as lk
    from searchtrack.methods.hybrid import HybridParams
    from searchtrack.scenario import Scenario
    from searchtrack.sim.engine import Mission
    from searchtrack.targets.motion import ReplayMotion
    from searchtrack.world.builtin import load_env
    from searchtrack.world.planner import planner_for

    seed = int(payload["seed"])
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 1, "range_m": lk.RANGE_M},
            "targets": {"count": 1},
            "reporters": {"count": 0},
            "cap_s": lk.CAP_S,
            "seed": seed,
        }
    )
    agent, target, paths = lk._placement(payload["case"], seed, sc.targets.speed_mps)
    method = lk.TrackOnlyMethod(HybridParams(predictor=payload["predictor"], third_party=False))
    planner = planner_for(load_env("open"), sc.agents.radius_m)
    motion = ReplayMotion(planner, paths, sc.targets.speed_mps * 1.001, sc.dt_s)
    mission = Mission(
        sc, method, agent_start=agent[None], target_start=target[None], target_motion=motion
    )
    r = mission.run(record=False, wall_limit_s=wall_limit_s)
    first, clear = float(r.first_detection_s[0]), float(r.clear_s[0])
    cleared = math.isfinite(first) and math.isfinite(clear)
    return {
        "tracking_time_s": clear - first if cleared else lk.CAP_S,
        "cleared": cleared,
        "first_detection_s": first if math.isfinite(first) else None,
        "mission_time_s": r.metrics["mission_time_s"],
        "sim_time_s": r.metrics["sim_time_s"],
        "wall_time_s": r.metrics["wall_time_s"],
    }


@cache
def _windows(test_set: str, max_windows: int, seed: int, index: int):
    """Every window of ``test_set``, the time of each one's last observed point, and the
    indices of the scored subsample."""
    import numpy as np

    from searchtrack.prediction.datasets import dataset_timed_windows, subsample_index

    every, ends = dataset_timed_windows(test_set)
    # The same subsample as eval-predictors: generator [seed, position of the set in the plan].
    rng = np.random.default_rng([seed, index])
    idx = subsample_index(len(every), max_windows or None, rng)
    return every, ends, np.arange(len(every)) if idx is None else idx


def _predictor(payload: dict[str, Any], wall_limit_s: float | None) -> dict[str, Any]:
    del wall_limit_s  # an evaluation over fixed windows: it always ends
    from searchtrack.prediction.evaluation import evaluate_in_scene
    from searchtrack.prediction.registry import load_predictor

    every, ends, idx = _windows(
        payload["test_set"], int(payload["max_windows"]), int(payload["seed"]), payload["index"]
    )
    predictor = load_predictor(payload["predictor"])
    t0 = time.perf_counter()
    # As eval-predictors scores it (one that learns online watching the whole scene).
    scores = dict(evaluate_in_scene(predictor, every[idx], ends[idx], every, ends))
    scores["n_windows"] = len(idx)
    scores["wall_time_s"] = time.perf_counter() - t0
    return scores


_EXECUTE: dict[str, Callable[[dict[str, Any], float | None], dict[str, Any]]] = {
    "missions": _mission,
    "lstm-vs-kf": _lstm_vs_kf,
    "predictors": _predictor,
}
