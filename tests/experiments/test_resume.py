"""A sweep killed with SIGKILL loses nothing it committed, and a re-run completes it exactly."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time

from searchtrack.experiments.spec import load_sweep
from searchtrack.experiments.store import DB_NAME, ResultStore
from searchtrack.experiments.sweep import expand, run_sweep
from tests.experiments.helpers import FIXTURES
from tests.helpers import without_wall

RESUME = FIXTURES / "resume.toml"


def _stored(out) -> int:
    try:
        with sqlite3.connect(out / DB_NAME, timeout=5) as db:
            return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    except sqlite3.OperationalError:  # not created yet
        return 0


def rows_of(out) -> list[dict]:
    with ResultStore(out) as store:
        return store.rows()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by its dead parent's reaper) counts as gone.
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


def test_sigkill_then_rerun_loses_and_duplicates_nothing(tmp_path):
    spec = load_sweep(RESUME)
    expected = {r.key for r in expand(spec)}
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "searchtrack.cli",
        "sweep",
        str(RESUME),
        "--out",
        str(out),
        "--workers",
        "2",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while _stored(out) < 3 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL

    with ResultStore(out) as store:
        before = {r["key"]: r["finished_at"] for r in store.rows()}
    assert 3 <= len(before) < len(expected), "killed partway"
    assert set(before) <= expected

    # The pool's workers leave once their parent is gone.
    pids = {int(r["worker"].rsplit(":", 1)[1]) for r in rows_of(out)}
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids), "orphaned workers still running"

    # Re-running the same command finishes the sweep; committed runs are not run again.
    summary = run_sweep(spec, out, workers=1, progress=False)
    assert summary.already == len(before)
    assert summary.ran == len(expected) - len(before)
    with ResultStore(out) as store:
        rows = store.rows()
    keys = [r["key"] for r in rows]
    assert len(keys) == len(set(keys)) == len(expected)
    assert set(keys) == expected
    assert all(r["status"] == "ok" for r in rows)
    assert all(r["finished_at"] == before[r["key"]] for r in rows if r["key"] in before)

    # The same keys and the same metrics as a sweep that was never interrupted.
    clean = tmp_path / "clean"
    run_sweep(spec, clean, workers=1, progress=False)
    with ResultStore(clean) as store:
        reference = {r["key"]: without_wall(r["metrics"]) for r in store.rows()}
    assert reference == {r["key"]: without_wall(r["metrics"]) for r in rows}


def test_stored_since_tells_a_chunk_stored_now_from_one_stored_before(tmp_path):
    """What an interrupted sweep asks to count the chunk it was storing."""
    row = {"key": "k", "kind": "missions", "status": "ok", "labels": {}, "payload": {}}
    with ResultStore(tmp_path / "out") as store:
        assert not store.stored_since("k", 0.0)
        store.add([row], "v")
        t = time.time()
        assert store.stored_since("k", 0.0) and not store.stored_since("k", t + 1.0)
        store.add([row], "v")  # stored again (a re-run replaces it)
        assert store.stored_since("k", t)
