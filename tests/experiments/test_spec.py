"""Sweep files and presets: the grids of SPEC §12, and malformed files rejected clearly."""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import pytest

from searchtrack.errors import ConfigError, UnknownNameError
from searchtrack.experiments.spec import PRESETS, MissionSweep, load_sweep, sweep_toml
from searchtrack.experiments.sweep import expand
from tests.experiments.helpers import FIXTURES
from tests.helpers import bad_input


def test_comparative_preset_is_the_papers_grid():
    runs = expand(load_sweep("comparative"))
    per_method = Counter(r.labels["method"] for r in runs)
    # 3 envs x 9 cells x 3 position sets x 10 reps = 810 per method; swarm on open only.
    assert per_method == {
        "hybrid-plus": 810,
        "hybrid": 810,
        "random": 810,
        "independent": 810,
        "central-kf": 810,
        "exhaustive": 810,
        "swarm": 270,
    }
    assert {r.labels["env"] for r in runs if r.labels["method"] == "swarm"} == {"open"}
    assert len({r.key for r in runs}) == len(runs)


@pytest.mark.parametrize(
    ("name", "count"),
    [
        ("ablation", 20 * 405),
        ("ablation-paper", 5 * 405),
        ("generalisation", (4 + 4 * 4) * 4 * 6 * 6),  # 4 dev maps, 4 generated of 4 kinds
        ("robustness", 3 * 18 * 10),
        ("lstm-vs-kf", 300),
        ("smoke", 16),
    ],
)
def test_preset_sizes(name, count):
    assert len(expand(load_sweep(name))) == count


def test_aquatic_replays_drift_tracks_with_the_drift_lstm(tmp_path):
    runs = expand(load_sweep("aquatic"), tmp_path)
    assert len(runs) == 9 * 10 * 6  # 90 per method, as in the paper
    assert (tmp_path / "drift_experiment.npz").is_file()
    ours = next(r for r in runs if r.labels["method"] == "hybrid")
    toml = ours.payload["scenario"]
    assert 'motion = "replay"' in toml and "drift_experiment.npz" in toml
    assert 'predictor = "lstm-drift"' in toml
    # The key names the tracks by content, not by folder.
    again = expand(load_sweep("aquatic"), tmp_path / "elsewhere")
    assert [r.key for r in again] == [r.key for r in runs]


def test_every_preset_round_trips_through_its_toml(tmp_path):
    for name in PRESETS:
        spec = load_sweep(name)
        path = tmp_path / f"{name}.toml"
        path.write_text(sweep_toml(spec))
        assert load_sweep(path) == spec, name


def test_reps_override():
    assert load_sweep("smoke", reps=5).reps == 5
    with pytest.raises(ConfigError, match="--reps"):
        load_sweep("predictors", reps=3)


def test_unknown_preset_names_the_known_ones():
    with pytest.raises(UnknownNameError, match="comparative"):
        load_sweep("comparitive")


BAD_FILES = {
    "unknown top-level key": ("envs = ['open']\nmethods = ['random']\nrepz = 3\n", "repz"),
    "unknown key in a method": ("methods = [{name = 'random', parms = {}}]\n", "parms"),
    "unknown scenario key": ("methods = ['random']\n[scenario]\nagents = {cnt = 2}\n", "cnt"),
    "wrong type": ("methods = ['random']\nagents = 'four'\n", "agents"),
    "boolean as a count": ("methods = ['random']\nreps = true\n", "reps"),
    "unknown method": ("methods = ['ours', 'teleport']\n", "teleport"),
    "unknown env": ("envs = ['mars']\nmethods = ['random']\n", "mars"),
    "bad method params": ("methods = [{name = 'ours', params = {w_search = 7}}]\n", "w_search"),
    "grid-owned override": ("methods = ['random']\n[scenario]\nagents = {count = 3}\n", "count"),
    "unknown factor key": (
        "methods = ['ours']\n[[factors]]\nlabel = 'x'\nkey = 'comm.los'\nvalues = [0.1]\n",
        "comm.los",
    ),
    "bad factor level": (
        "methods = ['ours']\n[[factors]]\nlabel = 'p'\nkey = 'comm.loss_prob'\nvalues = [2.0]\n",
        "loss_prob",
    ),
    "duplicate label": ("methods = ['random', {name = 'ours', label = 'random'}]\n", "random"),
    "unknown kind": ("kind = 'dance'\n", "dance"),
    "unknown case": ("kind = 'lstm-vs-kf'\ncases = ['sideways']\n", "sideways"),
    "not TOML": ("methods = [\n", "TOML"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_malformed_sweep_files_are_rejected_in_one_line(case, tmp_path, capsys):
    text, word = BAD_FILES[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    line = bad_input(["sweep", path, "--out", tmp_path / "out", "--workers", "1"], capsys)
    assert str(path) in line, line
    assert word in line, line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("argv", "word"),
    [
        (["sweep", "nonesuch", "--out", "OUT"], "unknown preset 'nonesuch'"),
        (["sweep", "missing.toml", "--out", "OUT"], "no such sweep file"),
        (["sweep", "smoke", "--out", "OUT", "--filter", "colour=red"], "colour"),
        (["sweep", "smoke", "--out", "OUT", "--filter", "env=mars"], "matches no run"),
        (["sweep", "smoke", "--out", "OUT", "--filter", "env"], "KEY=VALUE"),
        (["sweep", "smoke", "--out", "OUT", "--backend", "slurm"], "slurm"),
        (["sweep", "smoke", "--out", "OUT", "--workers", "0"], "--workers"),
        (["sweep", "smoke", "--out", "OUT", "--ray-address", "x:1"], "--backend ray"),
        (["sweep", "smoke", "--out", "OUT", "--reps", "0"], "--reps"),
        (["report", "NOWHERE"], "no such folder"),
        (["report", str(FIXTURES), "--format", "docx"], "docx"),
    ],
)
def test_bad_sweep_and_report_arguments(argv, word, tmp_path, capsys):
    argv = [str(tmp_path / "o") if a == "OUT" else a for a in argv]
    argv = [str(tmp_path / "nowhere") if a == "NOWHERE" else a for a in argv]
    line = bad_input(argv, capsys)
    assert word in line, line


def test_example_sweep_file_loads_and_names_every_key():
    example = Path(__file__).parents[2] / "examples" / "sweep.toml"
    spec = load_sweep(example)
    assert isinstance(spec, MissionSweep) and spec.name == "example"
    runs = expand(spec)
    assert len(runs) == 120  # the count its header states
    assert {r.labels["env"] for r in runs if r.labels["method"] == "swarm (open only)"} == {"open"}
    # Every field of a mission sweep appears in the file, set or commented out.
    text = example.read_text()
    for field in MissionSweep.model_fields:
        assert re.search(rf"^(#? ?{field} =|\[{field}\])", text, re.M), field
