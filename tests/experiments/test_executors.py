"""Executors: the local pool and Ray give the same results as running in process."""

from __future__ import annotations

import importlib.util

import pytest

from searchtrack.errors import ConfigError
from searchtrack.experiments.executors import LocalExecutor, make_executor
from searchtrack.experiments.spec import load_sweep
from searchtrack.experiments.store import ResultStore
from searchtrack.experiments.sweep import expand, run_sweep
from searchtrack.experiments.worker import run_chunk
from tests.experiments.helpers import FIXTURES, without_wall

TINY = FIXTURES / "tiny.toml"
HAS_RAY = importlib.util.find_spec("ray") is not None


def _metrics(out) -> dict[str, dict]:
    with ResultStore(out) as store:
        rows = store.rows()
    assert all(r["status"] == "ok" for r in rows)
    return {r["key"]: without_wall(r["metrics"]) for r in rows}


@pytest.fixture(scope="module")
def inline_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("inline")
    run_sweep(load_sweep(TINY), out, workers=1, progress=False)
    return _metrics(out)


def test_local_pool_matches_in_process(inline_results, tmp_path):
    out = tmp_path / "pool"
    summary = run_sweep(load_sweep(TINY), out, workers=2, backend="local", progress=False)
    assert summary.backend == "2 local processes"
    assert _metrics(out) == inline_results


@pytest.mark.skipif(not HAS_RAY, reason="ray is not installed (pip install 'searchtrack[ray]')")
def test_ray_on_a_local_two_cpu_instance_matches_local(inline_results, tmp_path):
    out = tmp_path / "ray"
    summary = run_sweep(load_sweep(TINY), out, workers=2, backend="ray", progress=False)
    assert "Ray (local, 2 CPUs)" in summary.backend
    assert _metrics(out) == inline_results
    with ResultStore(out) as store:
        workers = {r["worker"] for r in store.rows()}
    assert len(workers) >= 1


@pytest.mark.skipif(not HAS_RAY, reason="ray is not installed (pip install 'searchtrack[ray]')")
def test_an_unreachable_ray_address_is_one_clear_error(tmp_path, capsys):
    from tests.experiments.helpers import bad_input

    line = bad_input(
        ["sweep", TINY, "--out", tmp_path, "--backend", "ray", "--ray-address", "127.0.0.1:9"],
        capsys,
    )
    assert "cannot reach a Ray cluster at 127.0.0.1:9" in line


def test_ray_missing_is_one_clear_error(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ConfigError, match=r"pip install 'searchtrack\[ray\]'"):
        make_executor("ray", 2)


def test_a_dead_worker_is_reported_not_fatal():
    executor = LocalExecutor(1)
    try:
        chunk = [{"key": "k", "kind": "missions", "payload": {"scenario": "seed = 0\n"}}]
        executor.submit(chunk)
        # Kill the worker under the chunk: the executor hands the chunk back as lost.
        import os
        import signal
        import time

        deadline = time.monotonic() + 30
        while not executor._pool._processes and time.monotonic() < deadline:
            time.sleep(0.05)
        for pid in list(executor._pool._processes):
            os.kill(pid, signal.SIGKILL)
        done = []
        while not done and time.monotonic() < deadline:
            done = executor.completed(timeout_s=1.0)
        (lost, result), *_ = done
        assert lost == chunk and ("died" in str(result) or "broke" in str(result))
        # The pool is replaced and runs again.
        run = expand(load_sweep(TINY))[0].task()
        executor.submit([run])
        done = []
        while not done and time.monotonic() < deadline:
            done = executor.completed(timeout_s=1.0)
        assert done[0][1][0]["status"] == "ok"
    finally:
        executor.close(cancel=True)


def test_a_raising_run_comes_back_failed_with_its_error():
    (res,) = run_chunk([{"key": "k", "kind": "missions", "payload": {"scenario": "agents = 3\n"}}])
    assert res["status"] == "failed" and "agents" in res["error"]
    assert res["traceback"] is None or "Traceback" in res["traceback"]


def test_a_lstm_vs_kf_run_is_the_studys_own_run():
    from searchtrack.experiments.lstm_vs_kf import run_case

    (res,) = run_chunk(
        [
            {
                "key": "k",
                "kind": "lstm-vs-kf",
                "payload": {"case": "crossing", "arm": "kf", "predictor": "cv", "seed": 4},
            }
        ]
    )
    assert res["status"] == "ok", res["error"]
    study = run_case("crossing", runs=1, seed0=4)
    assert res["metrics"]["tracking_time_s"] == float(study.kf_s[0])
