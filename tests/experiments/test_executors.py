"""Executors: the local pool and Ray give the same results as running in process."""

from __future__ import annotations

import importlib.util
import os
import signal

import pytest

from searchtrack.errors import ConfigError
from searchtrack.experiments.executors import LocalExecutor, make_executor
from searchtrack.experiments.spec import load_sweep
from searchtrack.experiments.store import ResultStore
from searchtrack.experiments.sweep import expand, run_sweep
from searchtrack.experiments.worker import run_chunk
from tests.experiments.helpers import FIXTURES
from tests.helpers import without_wall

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
    from tests.helpers import bad_input

    line = bad_input(
        ["sweep", TINY, "--out", tmp_path, "--backend", "ray", "--ray-address", "127.0.0.1:9"],
        capsys,
    )
    assert "cannot reach a Ray cluster at 127.0.0.1:9" in line


@pytest.fixture
def ray_head(tmp_path):
    """A separate Ray head (`ray start --head --block`) with token authentication, 2 CPUs."""
    import secrets
    import shutil
    import socket
    import subprocess
    import time

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    token = secrets.token_hex(32)
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": token}
    ray_cli = shutil.which("ray") or "ray"
    head = subprocess.Popen(
        [
            ray_cli,
            "start",
            "--head",
            "--block",
            f"--port={port}",
            "--node-ip-address=127.0.0.1",
            "--num-cpus=2",
            "--include-dashboard=false",
            "--disable-usage-stats",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or head.poll() is not None:
                    pytest.fail("the Ray head did not start")
                time.sleep(0.5)
        yield f"127.0.0.1:{port}", token
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)


@pytest.mark.slow
@pytest.mark.skipif(not HAS_RAY, reason="ray is not installed (pip install 'searchtrack[ray]')")
def test_attaching_to_a_running_ray_cluster(ray_head, inline_results, tmp_path, monkeypatch):
    import subprocess
    import sys

    address, token = ray_head
    # With the token: the cluster's 2 CPUs run the sweep, with the same results as in process.
    monkeypatch.setenv("RAY_AUTH_MODE", "token")
    monkeypatch.setenv("RAY_AUTH_TOKEN", token)
    out = tmp_path / "attached"
    summary = run_sweep(load_sweep(TINY), out, backend="ray", ray_address=address, progress=False)
    assert summary.backend == f"Ray (cluster {address}, 2 CPUs)"
    assert _metrics(out) == inline_results
    # Without it (a fresh process: Ray reads the token once): exit 2 and a line on what to set.
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")}
    env["HOME"] = str(tmp_path)  # no ~/.ray/auth_token either
    argv = ["sweep", str(TINY), "--out", str(tmp_path / "refused"), "--no-progress"]
    refused = subprocess.run(
        [sys.executable, "-m", "searchtrack", *argv, "--backend", "ray", "--ray-address", address],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert refused.returncode == 2
    last = refused.stderr.strip().splitlines()[-1]
    assert last.startswith(f"error: cannot start Ray at {address}")
    assert "RAY_AUTH_MODE=token" in last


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
