"""Sweep expansion, seeding (common random numbers), filters, the store, failures, resumption."""

from __future__ import annotations

import sqlite3
import tomllib
from collections import defaultdict

import pytest

from searchtrack.errors import ConfigError
from searchtrack.experiments.spec import build_sweep, load_sweep
from searchtrack.experiments.store import ResultStore
from searchtrack.experiments.sweep import (
    MAX_CHUNK,
    chunk_size,
    derive_seed,
    expand,
    parse_filters,
    run_sweep,
    select,
)
from searchtrack.scenario import Scenario
from searchtrack.sim.engine import WALL_CHECK_STEPS
from tests.experiments.helpers import FIXTURES
from tests.helpers import cli

TINY = FIXTURES / "tiny.toml"

GRID = {
    "name": "grid",
    "envs": ["open", "city1"],
    "agents": [2, 4],
    "targets": [2, 5],
    "position_sets": 3,
    "reps": 4,
    "methods": ["ours", "random", {"name": "swarm", "envs": ["open"]}],
}


def scenario_of(run) -> Scenario:
    return Scenario.build(tomllib.loads(run.payload["scenario"]))


def test_same_config_gives_the_same_runs_keys_and_seeds():
    a = expand(build_sweep(GRID, "a"))
    b = expand(build_sweep(dict(GRID), "b"))
    assert [(r.key, r.labels) for r in a] == [(r.key, r.labels) for r in b]
    assert len({r.key for r in a}) == len(a) == (4 * 3 * 4) * (3 + 2)
    # The root seed changes every seed.
    c = expand(build_sweep({**GRID, "seed": 1}, "c"))
    assert not {r.labels["seed"] for r in a} & {r.labels["seed"] for r in c}


def test_position_sets_are_shared_by_methods_and_reps_seeds_by_methods():
    runs = expand(build_sweep(GRID, "grid"))
    by_cell = defaultdict(list)
    for r in runs:
        by_cell[(r.labels["env"], r.labels["agents"], r.labels["targets"])].append(r)
    all_pos, all_seeds = set(), set()
    for cell_runs in by_cell.values():
        pos = defaultdict(set)
        seeds = defaultdict(set)
        for r in cell_runs:
            k, rep = r.labels["position_set"], r.labels["rep"]
            pos[k].add(r.labels["positions_seed"])
            seeds[(k, rep)].add(r.labels["seed"])
            sc = scenario_of(r)
            assert sc.seed == r.labels["seed"]
            assert sc.positions_seed == r.labels["positions_seed"]
            assert sc.method.name == r.labels["method_name"]
        # One positions seed per position set, whatever the method or rep ...
        assert all(len(v) == 1 for v in pos.values())
        # ... and one seed per (position set, rep), whatever the method.
        assert all(len(v) == 1 for v in seeds.values())
        # Position sets differ, reps differ.
        assert len({next(iter(v)) for v in pos.values()}) == 3
        assert len({next(iter(v)) for v in seeds.values()}) == 3 * 4
        all_pos |= {next(iter(v)) for v in pos.values()}
        all_seeds |= {next(iter(v)) for v in seeds.values()}
    # Cells do not share draws either.
    assert len(all_pos) == 3 * len(by_cell)
    assert len(all_seeds) == 12 * len(by_cell)


def test_paired_runs_start_from_the_same_positions():
    from searchtrack.sim.engine import Mission

    runs = expand(load_sweep(TINY))
    first = [r for r in runs if r.labels["position_set"] == 0 and r.labels["agents"] == 2]
    starts = {}
    for r in first:
        m = Mission(scenario_of(r))
        starts.setdefault(r.labels["rep"], []).append(m.agent_xy.tolist())
    # Same position set: identical agent starts for both methods and both reps.
    flat = [s for v in starts.values() for s in v]
    assert all(s == flat[0] for s in flat)


def test_seed_derivation_is_stable():
    # Fixed values: results in stores depend on them (never change the scheme silently).
    assert derive_seed(0, "positions", "open", 2, 2, 0) == 2642678514
    assert derive_seed(0, "run", "open", 2, 2, 0, 0) == 2853564296
    assert derive_seed("x") == 3446008364
    assert derive_seed(0, "run", "open", 2, 2, 0, 0) != derive_seed(0, "run", "open", 2, 2, 0, 1)
    assert 0 <= derive_seed("x") < 2**32


def test_factors_vary_one_at_a_time_on_common_seeds():
    spec = load_sweep("robustness")
    runs = expand(spec)
    levels = {(r.labels["factor"], r.labels.get("level")) for r in runs}
    assert ("nominal", None) in levels and ("p_cf", 0.8) in levels and ("beta", 0.05) in levels
    cell = [r for r in runs if r.labels["agents"] == 4 and r.labels["rep"] == 3]
    assert len({r.labels["seed"] for r in cell}) == 1  # every level faces the same draws
    p = next(r for r in cell if r.labels["factor"] == "p_cf" and r.labels["level"] == 0.4)
    assert scenario_of(p).comm.loss_prob == 0.4
    assert scenario_of(p).reporters.loss_prob == 0.0


def test_filters():
    runs = expand(load_sweep("comparative"))
    sl = select(runs, parse_filters(["env=open", "agents=2"]))
    assert len(sl) == 3 * 3 * 10 * 7
    sl = select(
        runs, parse_filters(["env=city1,city2", "method!=hybrid,hybrid-plus,random", "rep=0"])
    )
    assert {r.labels["method"] for r in sl} == {"independent", "central-kf", "exhaustive"}
    assert {r.labels["env"] for r in sl} == {"city1", "city2"}
    assert len(sl) == 2 * 9 * 3 * 1 * 3
    with pytest.raises(ConfigError, match="unknown key"):
        parse_filters(["planet=mars"])


def test_chunk_size():
    assert chunk_size(None, 100, 2) == 1  # nothing known yet: one run per task
    assert chunk_size(0.1, 1000, 2) == 10  # ~1 s per task
    assert chunk_size(5.0, 1000, 2) == 1
    assert chunk_size(0.001, 10_000, 2) == MAX_CHUNK
    assert chunk_size(0.1, 12, 2) == 3  # the tail is spread over the workers


def test_inline_sweep_stores_every_run_and_resumes(tmp_path):
    spec = load_sweep(TINY)
    out = tmp_path / "tiny"
    summary = run_sweep(spec, out, workers=1, progress=False)
    assert (summary.ran, summary.failed, summary.total) == (16, 0, 16)
    with ResultStore(out) as store:
        assert store.finished_keys() == {r.key for r in expand(spec)}
        rows = store.rows()
        assert store.get_meta("version").startswith("0.1.0")
        assert "tiny" in store.get_meta("sweep_toml")
    assert all(r["status"] == "ok" and r["metrics"]["steps"] > 0 for r in rows)
    # Beside the results: the exact sweep (loadable again) and the version.
    assert load_sweep(out / "sweep.toml") == spec
    assert '"searchtrack_version": "0.1.0' in (out / "meta.json").read_text()
    # A second invocation runs nothing; more reps run only the new ones.
    assert run_sweep(spec, out, workers=1, progress=False).ran == 0
    more = run_sweep(load_sweep(TINY, reps=3), out, workers=1, progress=False)
    assert (more.already, more.ran) == (16, 8)


def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    # 12 agents and a target do not fit on the 3.2 m map: those runs fail at the start.
    spec = build_sweep(
        {
            "name": "cramped",
            "envs": ["cramped.map"],
            "agents": [1, 12],
            "targets": [1],
            "position_sets": 1,
            "reps": 2,
            "methods": ["random"],
            "scenario": {"cap_s": 2.0},
        },
        "cramped",
        FIXTURES,
    )
    summary = run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert (summary.ran, summary.failed) == (4, 2)
    with ResultStore(tmp_path / "out") as store:
        rows = store.rows()
    failed = [r for r in rows if r["status"] == "failed"]
    assert {r["labels"]["agents"] for r in failed} == {12}
    assert all("do not fit" in r["error"] for r in failed)
    assert all(r["status"] == "ok" for r in rows if r["labels"]["agents"] == 1)
    # Failed runs count as finished, unless asked to retry them.
    assert run_sweep(spec, tmp_path / "out", workers=1, progress=False).ran == 0
    again = run_sweep(spec, tmp_path / "out", workers=1, progress=False, retry_failed=True)
    assert (again.ran, again.failed) == (2, 2)


def test_a_run_past_its_wall_time_limit_fails_and_can_be_retried(tmp_path):
    # A limit no mission can meet: every run that reaches the first check (step 50 of at most
    # 60) stops there and is stored as failed.
    longer = tmp_path / "longer.toml"
    longer.write_text(TINY.read_text().replace("cap_s = 4.0", "cap_s = 12.0"))
    spec = load_sweep(longer)
    out = tmp_path / "out"
    summary = run_sweep(spec, out, workers=1, progress=False, run_timeout_s=1e-9, filters=["rep=0"])
    assert summary.ran == 8 and summary.failed >= 4
    with ResultStore(out) as store:
        rows = store.rows()
    for r in rows:
        if r["status"] == "failed":
            assert "WallTimeExceeded" in r["error"]
        else:  # finished before the check
            assert r["metrics"]["steps"] < WALL_CHECK_STEPS
    # The limit is not part of a run's identity: retried without it, the same keys succeed.
    again = run_sweep(spec, out, workers=1, progress=False, retry_failed=True, filters=["rep=0"])
    assert (again.ran, again.failed) == (summary.failed, 0)
    with ResultStore(out) as store:
        assert {r["key"] for r in store.rows()} == {r["key"] for r in rows}
        assert all(r["status"] == "ok" for r in store.rows())


def test_cli_sweep_exits_1_when_runs_failed_and_2_on_a_bad_timeout(tmp_path, capsys):
    import inspect

    from searchtrack.experiments.cli import sweep_cmd
    from searchtrack.experiments.sweep import RUN_TIMEOUT_S

    longer = tmp_path / "longer.toml"
    longer.write_text(TINY.read_text().replace("cap_s = 4.0", "cap_s = 12.0"))
    args = ["sweep", longer, "--out", tmp_path / "out", "--workers", "1", "--no-progress"]
    code, text, err = cli([*args, "--filter", "rep=0", "--run-timeout", "1e-9"], capsys)
    assert code == 1
    assert " failed;" in text and "run(s) failed" in err and "--retry-failed" in err
    assert "Traceback" not in err
    code, _, err = cli([*args, "--run-timeout", "-5"], capsys)
    assert code == 2 and "run timeout must be positive" in err
    # The command's default limit is the library's.
    assert inspect.signature(sweep_cmd).parameters["run_timeout"].default == RUN_TIMEOUT_S


def test_another_config_in_the_same_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    run_sweep(load_sweep(TINY), out, workers=1, progress=False, filters=["rep=0", "agents=1"])
    other = tmp_path / "other.toml"
    other.write_text(TINY.read_text().replace("cap_s = 4.0", "cap_s = 5.0"))
    code, _, err = cli(["sweep", other, "--out", out, "--workers", "1"], capsys)
    assert code == 2 and "different sweep configuration" in err


def test_a_folder_in_use_is_refused(tmp_path):
    from searchtrack.experiments.sweep import _Lock

    out = tmp_path / "out"
    out.mkdir()
    lock = _Lock(out)
    try:
        with pytest.raises(ConfigError, match="in use"):
            run_sweep(load_sweep(TINY), out, workers=1, progress=False)
    finally:
        lock.release()


def test_the_store_is_wal_and_rows_are_atomic(tmp_path):
    with ResultStore(tmp_path) as store:
        mode = store.db.execute("PRAGMA journal_mode").fetchone()[0]
        assert mode == "wal"
        row = {"key": "k", "kind": "missions", "status": "ok", "labels": {}, "payload": {}}
        with pytest.raises(sqlite3.IntegrityError):
            store.add([row, {**row, "key": "k2", "status": "bogus"}], "v")
        assert store.finished_keys() == set()  # the whole batch was rolled back
        store.add([row], "v")
        assert store.finished_keys() == {"k"}


def test_cli_sweep_dry_run_and_summary(tmp_path, capsys):
    out = tmp_path / "out"
    code, text, _ = cli(
        [
            "sweep",
            "comparative",
            "--out",
            out,
            "--dry-run",
            "--filter",
            "env=open",
            "--filter",
            "agents=2",
        ],
        capsys,
    )
    assert code == 0 and "5130 runs, 630 selected, 0 stored, 630 to run" in text
    assert not out.exists()
    code, text, err = cli(
        ["sweep", TINY, "--out", out, "--workers", "1", "--no-progress", "--filter", "agents=1"],
        capsys,
    )
    assert code == 0, err
    assert "8 runs" in text and "8 of 8 done" in text


def test_after_a_worker_dies_only_the_run_that_kills_it_is_recorded_failed(tmp_path, monkeypatch):
    from searchtrack.experiments import executors
    from searchtrack.experiments.worker import run_chunk

    spec = load_sweep("smoke")
    killer = expand(spec)[5].key

    class Killing(executors.Executor):
        """Runs chunks in this process; a chunk holding ``killer`` loses its worker."""

        description = "a worker that dies"

        def __init__(self) -> None:
            self.chunks: list[list] = []
            self.sizes: list[int] = []

        def submit(self, chunk):
            self.chunks.append(chunk)
            self.sizes.append(len(chunk))

        def pending(self):
            return len(self.chunks)

        def completed(self, timeout_s):
            if not self.chunks:
                return []
            chunk = self.chunks.pop(0)
            if any(task["key"] == killer for task in chunk):
                return [(chunk, executors.WorkerDied("worker died"))]
            return [(chunk, run_chunk(chunk, prepare=False))]

    fake = Killing()
    out = tmp_path / "s"
    # A first invocation leaves a wall-time estimate, so the second one sends several runs
    # per chunk: the killer's first chunk takes others down with it.
    run_sweep(spec, out, workers=1, filters=["method=random"], progress=False)
    monkeypatch.setattr(executors, "make_executor", lambda *a, **k: fake)
    summary = run_sweep(spec, out, workers=1, progress=False)
    assert max(fake.sizes) > 1
    assert summary.failed == 1
    with ResultStore(out, create=False) as store:
        failed = [r for r in store.rows() if r["status"] == "failed"]
        assert len(store.rows()) == len(expand(spec))
    assert [r["key"] for r in failed] == [killer]
    assert "twice" in failed[0]["error"]
