"""Issue 13 on the sweep side: damaged or foreign stores, unwritable folders, dry runs that check
what real runs check, maps checked when the sweep loads, filters that select nothing, SIGTERM,
and reports that depend on the stored results alone."""

from __future__ import annotations

import hashlib
import os
import random
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from searchtrack.errors import FileFormatError
from searchtrack.experiments.spec import load_sweep
from searchtrack.experiments.store import DB_NAME, SCHEMA_VERSION, ResultStore
from searchtrack.experiments.sweep import expand, run_sweep
from tests.experiments.helpers import FIXTURES, store_from_csv
from tests.helpers import bad_input, cli

TINY = FIXTURES / "tiny.toml"
RESUME = FIXTURES / "resume.toml"


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _finished_store(folder) -> None:
    """A real store of the tiny sweep (one cell) in ``folder``."""
    run_sweep(load_sweep(TINY), folder, workers=1, progress=False, filters=["agents=1", "rep=0"])


# ---------------------------------------------------------------------- 3: damaged stores
def _random_bytes(path, source):
    path.write_bytes(random.Random(0).randbytes(5000))


def _truncated(path, source):
    path.write_bytes(source.read_bytes()[:3000])


def _execute(path, sql: str) -> None:
    db = sqlite3.connect(path)
    db.execute(sql)
    db.commit()
    db.close()  # the last connection folds the write-ahead log into the file


def _foreign_schema(path, source):
    _execute(path, "CREATE TABLE runs (a, b)")


def _newer_schema(path, source):
    path.write_bytes(source.read_bytes())
    _execute(path, "UPDATE meta SET value = '99' WHERE key = 'schema'")


def _bad_json(path, source):
    path.write_bytes(source.read_bytes())
    _execute(path, "UPDATE runs SET labels = 'not json'")


DAMAGE = {
    "random bytes": (_random_bytes, "not an SQLite database"),
    "truncated copy": (_truncated, "truncated"),
    "another schema": (_foreign_schema, "not a searchtrack results store"),
    "newer schema": (_newer_schema, "newer searchtrack"),
}


@pytest.fixture(scope="module")
def good_store(tmp_path_factory):
    folder = tmp_path_factory.mktemp("good")
    _finished_store(folder)
    _execute(folder / DB_NAME, "PRAGMA wal_checkpoint(TRUNCATE)")  # one file, as copied
    return folder / DB_NAME


@pytest.mark.parametrize("case", list(DAMAGE))
@pytest.mark.parametrize("command", ["sweep", "dry-run", "report"])
def test_a_damaged_store_is_refused_in_one_line_and_left_as_it_is(
    case, command, good_store, tmp_path, capsys
):
    damage, needle = DAMAGE[case]
    folder = tmp_path / "out"
    folder.mkdir()
    db = folder / DB_NAME
    damage(db, good_store)
    before = _digest(db)
    argv = {
        "sweep": ["sweep", TINY, "--out", folder, "--workers", "1", "--no-progress"],
        "dry-run": ["sweep", TINY, "--out", folder, "--dry-run"],
        "report": ["report", folder],
    }[command]
    line = bad_input(argv, capsys)
    assert str(db) in line and needle in line, line
    assert _digest(db) == before
    assert not (folder / "sweep.toml").exists() and not (folder / "report").exists()


def test_stored_text_that_is_not_json_is_one_line(good_store, tmp_path, capsys):
    _bad_json(tmp_path / DB_NAME, good_store)
    line = bad_input(["report", tmp_path], capsys)
    assert "labels is not a JSON object" in line


def test_a_version_1_store_is_read_and_upgraded_when_written(good_store, tmp_path):
    db = tmp_path / DB_NAME
    db.write_bytes(good_store.read_bytes())
    _execute(db, "ALTER TABLE invocations DROP COLUMN ended")
    _execute(db, "UPDATE meta SET value = '1' WHERE key = 'schema'")
    with ResultStore(tmp_path, create=False) as store:
        assert store.get_meta("schema") == "1" and store.rows()
    with ResultStore(tmp_path) as store:
        assert store.get_meta("schema") == str(SCHEMA_VERSION)
        assert "ended" in store.invocations()[0]


def test_the_store_file_check_reads_only_the_header(tmp_path):
    (tmp_path / DB_NAME).mkdir()
    with pytest.raises(FileFormatError, match="is a folder"):
        ResultStore(tmp_path)


# ---------------------------------------------------------------------- 4, 7: options
@pytest.mark.parametrize("dry_run", [False, True])
@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--out", "/proc/xx"], "cannot write in /proc"),
        (["--out", "FILE"], "is a file, not a folder"),
        (["--out", "FILE/below"], "is a file, not a folder"),
        (["--out", "OUT", "--workers", "0"], "--workers"),
        (["--out", "OUT", "--run-timeout", "-1"], "run timeout must be positive"),
        (["--out", "OUT", "--backend", "foo"], "unknown backend 'foo'"),
        (["--out", "OUT", "--ray-address", "x:1"], "--backend ray"),
    ],
)
def test_options_are_checked_alike_with_and_without_dry_run(
    dry_run, extra, needle, tmp_path, capsys
):
    (tmp_path / "FILE").write_text("")
    subs = {"FILE": tmp_path / "FILE", "FILE/below": tmp_path / "FILE" / "below"}
    subs["OUT"] = tmp_path / "out"
    argv = ["sweep", TINY, *(subs.get(a, a) for a in extra), "--no-progress"]
    line = bad_input([*argv, "--dry-run"] if dry_run else argv, capsys)
    assert needle in line, line
    assert not (tmp_path / "out").exists()


def test_a_dry_run_refuses_a_folder_of_another_sweep(tmp_path, capsys):
    _finished_store(tmp_path)
    other = tmp_path / "other.toml"
    other.write_text(TINY.read_text().replace("cap_s = 4.0", "cap_s = 5.0"))
    line = bad_input(["sweep", other, "--out", tmp_path, "--dry-run"], capsys)
    assert "different sweep configuration" in line


# ---------------------------------------------------------------------- 8: maps in envs
def test_a_malformed_map_in_envs_is_refused_when_the_sweep_loads(tmp_path, capsys):
    bad_map = tmp_path / "broken.map"
    bad_map.write_text("type octile\nheight 3\nwidth 3\nmap\n...\n")
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'envs = ["open", "{bad_map.name}"]\nmethods = ["random"]\n')
    for extra in (["--dry-run"], ["--workers", "1", "--no-progress"]):
        line = bad_input(["sweep", sweep, "--out", tmp_path / "out", *extra], capsys)
        assert str(sweep) in line and f"{bad_map}:" in line and "grid rows" in line, line
    assert not (tmp_path / "out").exists()


def test_a_factor_level_that_cannot_fit_is_refused_when_the_sweep_loads(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        'methods = ["random"]\n[[factors]]\nlabel = "res"\nkey = "belief.resolution_m"\n'
        "values = [0.5, 0.001]\n"
    )
    line = bad_input(["sweep", sweep, "--out", tmp_path / "out", "--dry-run"], capsys)
    assert "belief.resolution_m = 0.001" in line and "would need about" in line


def test_a_factor_level_that_is_the_nominal_mission_is_refused(tmp_path, capsys):
    # p_cf = 0 is the nominal mission again: both would share a key, and the store would
    # keep one of them.
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        'methods = ["random"]\n[[factors]]\nlabel = "p_cf"\nkey = "comm.loss_prob"\n'
        "values = [0.0, 0.5]\n"
    )
    needle = "method 'random', nominal; method 'random', p_cf = 0.0"
    out = tmp_path / "out"
    line = bad_input(["sweep", sweep, "--out", out, "--dry-run"], capsys)
    assert "two runs of the sweep are the same mission" in line and needle in line
    assert not (out / "results.sqlite").exists()


# ---------------------------------------------------------------------- 9: filters, SIGTERM
@pytest.mark.parametrize("dry_run", [False, True])
@pytest.mark.parametrize(
    ("flt", "needle"),
    [
        ("env=mars", "no run has env mars (its env values: open)"),
        ("env!=mars", "no run has env mars"),
        ("agents=1,3", "no run has agents 3 (its agents values: 1, 2)"),
        ("factor=p_cf", "its runs have no factor"),
    ],
)
def test_a_filter_value_no_run_has_is_named(dry_run, flt, needle, tmp_path, capsys):
    argv = ["sweep", TINY, "--out", tmp_path / "out", "--filter", flt, "--no-progress"]
    line = bad_input([*argv, "--dry-run"] if dry_run else argv, capsys)
    assert f"--filter {flt}" in line and needle in line, line


def test_filters_that_keep_nothing_together_say_so(tmp_path, capsys):
    argv = ["sweep", "smoke", "--out", tmp_path, "--filter", "targets=1", "--filter", "targets!=1"]
    assert "select no run" in bad_input([*argv, "--dry-run"], capsys)


def _stored(out) -> int:
    try:
        with sqlite3.connect(out / DB_NAME, timeout=5) as db:
            return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def test_sigterm_stops_a_sweep_like_sigint_and_the_log_says_so(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "searchtrack.cli", "sweep", RESUME, "--out", out]
    cmd += ["--workers", "2", "--no-progress"]
    proc = subprocess.Popen([str(c) for c in cmd], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while _stored(out) < 3 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep ended before it could be stopped"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    lines = err.decode().splitlines()
    assert len(lines) == 1, err  # no traceback, no leaked-semaphore warning
    assert lines[0].startswith("interrupted (SIGTERM): ") and "run the same command" in lines[0]
    with ResultStore(out) as store:
        rows, (inv,) = store.rows(), store.invocations()
    expected = {r.key for r in expand(load_sweep(RESUME))}
    assert 3 <= len(rows) < len(expected) and {r["key"] for r in rows} <= expected
    assert inv["ended"] == "interrupted (SIGTERM)" and inv["finished_at"] is not None
    assert inv["ran"] == len(rows) and f"{len(rows)} of {len(expected)} runs" in lines[0]
    # The pool's workers are stopped, not left to finish their chunks.
    pids = {int(r["worker"].rsplit(":", 1)[1]) for r in rows}
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_a_completed_invocation_is_logged_as_completed(tmp_path):
    _finished_store(tmp_path)
    with ResultStore(tmp_path) as store:
        (inv,) = store.invocations()
    assert inv["ended"] == "completed" and inv["ran"] == 4


# ---------------------------------------------------------------------- 10: report order
def test_a_report_does_not_depend_on_the_order_runs_finished(tmp_path, capsys):
    import csv

    meta = {
        "kind": "missions",
        "name": "fixture",
        "reference": "ours",
        "methods": ["ours", "random", "central-kf"],
        "envs": ["open", "city1"],
        "factors": [],
    }
    source = FIXTURES / "results_small.csv"
    with open(source, newline="") as fh:
        records = list(csv.DictReader(fh))
    outputs = []
    for order in ("as is", "reversed", "shuffled"):
        rows = list(records)
        if order == "reversed":
            rows.reverse()
        elif order == "shuffled":
            random.Random(1).shuffle(rows)
        fixture = tmp_path / f"{order}.csv"
        with open(fixture, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(records[0]))
            writer.writeheader()
            writer.writerows(rows)
        folder = tmp_path / order.replace(" ", "_")
        store = store_from_csv(fixture, folder, meta)
        # Runs finish in this order (the store lists them by finishing time).
        for i, rec in enumerate(rows):
            store.db.execute("UPDATE runs SET finished_at = ? WHERE key = ?", (i, rec["key"]))
        store.close()
        code, _, err = cli(["report", folder, "--format", "csv", "--no-figures"], capsys)
        assert code == 0, err
        outputs.append({p.name: p.read_bytes() for p in sorted((folder / "report").iterdir())})
    assert outputs[0] == outputs[1] == outputs[2]
    assert any(name.startswith("ttest_") for name in outputs[0])
