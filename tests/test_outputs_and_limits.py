"""Issue 13 on the `run` side: output paths checked before the mission, the printed path the real
one, files that are not text, sizes that cannot fit, and SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from searchtrack.errors import ConfigError
from searchtrack.files import check_output_dir, check_output_file, read_text
from searchtrack.scenario import (
    MEMORY_BUDGET_ENV,
    Scenario,
    check_memory,
    memory_budget_bytes,
    mission_memory,
)
from tests.helpers import bad_input, cli

RUN = ["run", "--env", "open", "--agents", "2", "--targets", "1", "--seed", "1", "--cap-s", "20"]


@pytest.fixture
def no_mission(monkeypatch):
    """Make any mission started by `run` fail the test: the path must be refused first."""

    def refuse(*args, **kwargs):
        raise AssertionError("the mission ran before its output path was checked")

    monkeypatch.setattr("searchtrack.sim.engine.run_mission", refuse)


# ---------------------------------------------------------------------- 1: bad --render
@pytest.mark.parametrize(
    ("render", "needle"),
    [
        ("/proc/x.png", "cannot write in /proc"),
        ("x.xyz", "unknown extension '.xyz'"),
        ("noext", "no extension"),
        ("FILE/x.png", "is a file, not a folder"),
    ],
)
def test_a_bad_render_path_is_refused_before_the_mission(
    render, needle, tmp_path, capsys, no_mission, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "FILE").write_text("")
    line = bad_input([*RUN, "--render", render], capsys)
    assert needle in line and "--render" in line, line


# ---------------------------------------------------------------------- 2: folder as --render
def test_a_render_folder_gets_mission_png_and_the_real_path_is_printed(tmp_path, capsys):
    folder = tmp_path / "pictures"
    folder.mkdir()
    code, out, err = cli([*RUN, "--render", folder], capsys)
    assert code == 0, err
    written = folder / "mission.png"
    assert written.read_bytes().startswith(b"\x89PNG")
    assert f"picture written to {written}" in out
    assert not (tmp_path / "pictures.png").exists()


def test_check_output_file_and_dir(tmp_path):
    assert check_output_file(tmp_path / "a.PNG", "--x", (".png",)) == tmp_path / "a.PNG"
    assert check_output_file(tmp_path, "--x", (".png",), "d.png") == tmp_path / "d.png"
    with pytest.raises(ConfigError, match="is a folder"):
        check_output_file(tmp_path, "--x", (".png",))
    assert check_output_dir(tmp_path / "new" / "deeper", "--out") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # a check creates nothing
    (tmp_path / "f").write_text("")
    with pytest.raises(ConfigError, match="is a file"):
        check_output_dir(tmp_path / "f", "--out")
    with pytest.raises(ConfigError, match="cannot write in /proc"):
        check_output_dir("/proc/nowhere", "--out")
    assert list(tmp_path.iterdir()) == [tmp_path / "f"]  # no probe file left behind


# ---------------------------------------------------------------------- 5: not UTF-8
def test_a_scenario_file_that_is_not_utf8_is_one_line(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_bytes(b"seed = 1\n# \xff\xfe\n")
    line = bad_input(["run", "--scenario", path], capsys)
    assert str(path) in line and "not a UTF-8 text file" in line and "0xff" in line
    with pytest.raises(ConfigError, match="is a folder"):
        read_text(tmp_path, "scenario file")


# ---------------------------------------------------------------------- 6: memory budget
@pytest.mark.parametrize(
    ("setting", "part"),
    [
        ("belief.resolution_m=0.001", "footprints"),
        ("agents.range_m=1e6", "footprints"),
    ],
)
def test_a_mission_that_cannot_fit_is_refused_with_its_size(setting, part, capsys):
    line = bad_input([*RUN, "--set", setting], capsys)
    assert "would need about" in line and "TiB" in line and part in line, line
    assert MEMORY_BUDGET_ENV in line


def test_a_long_cap_counts_its_recording(capsys):
    line = bad_input([*RUN[:-2], "--cap-s", "1e9"], capsys)
    assert "recording" in line and "cap_s / dt_s" in line, line


def test_the_budget_is_stated_and_settable(monkeypatch):
    sc = Scenario.build({"map": {"env": "open"}, "cap_s": 60.0})
    parts = mission_memory(sc, (125, 125), (50.0, 50.0))
    assert 2**20 < sum(parts.values()) < 2**30  # a normal mission: a few hundred MiB
    monkeypatch.setenv(MEMORY_BUDGET_ENV, "0.01")
    assert memory_budget_bytes() == pytest.approx(0.01 * 2**30)
    with pytest.raises(ConfigError, match=r"budget is 10 MiB"):
        check_memory(sc, (125, 125), (50.0, 50.0), "here")
    monkeypatch.setenv(MEMORY_BUDGET_ENV, "lots")
    with pytest.raises(ConfigError, match=MEMORY_BUDGET_ENV):
        memory_budget_bytes()
    monkeypatch.delenv(MEMORY_BUDGET_ENV)
    assert 0 < memory_budget_bytes() <= os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


# ---------------------------------------------------------------------- 9: SIGTERM in `run`
def _wait_until_sigterm_is_caught(proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    """Wait until ``proc`` has its SIGTERM handler installed (Linux: the caught-signal mask in
    /proc), or has ended (the caller then reports its output); else a fixed 4 s. On a loaded
    machine the imports alone can take longer than that, and a SIGTERM before the handler ends
    the process with the default action (−15)."""
    status = Path(f"/proc/{proc.pid}/status")
    if not status.exists():
        time.sleep(4.0)
        return
    bit = 1 << (signal.SIGTERM - 1)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        caught = next(
            (ln for ln in status.read_text().splitlines() if ln.startswith("SigCgt:")), ""
        )
        if caught and int(caught.split()[1], 16) & bit:
            time.sleep(1.0)  # well into the run
            return
        time.sleep(0.1)
    if proc.poll() is None:
        raise AssertionError("the run never installed its SIGTERM handler")


def test_sigterm_ends_a_run_like_sigint_with_exit_143(tmp_path):
    # Nothing is ever cleared, so the mission runs to its long cap unless stopped.
    cmd = [sys.executable, "-m", "searchtrack.cli", *RUN[:-2], "--cap-s", "1e5"]
    cmd += ["--set", "tracking.clear_trace_m2=1e-9", "--render", tmp_path / "p.png"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [str(c) for c in cmd], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env
    )
    try:
        _wait_until_sigterm_is_caught(proc)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert b"Traceback" not in err
    assert not (tmp_path / "p.png").exists()
