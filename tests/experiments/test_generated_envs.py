"""Generated maps in sweeps: ``{generator = ..., seeds = [...]}`` entries, run keys that name the
map by its grid, labels that say which map ran, reports per kind; and the run keys of the
presets that existed before, unchanged."""

from __future__ import annotations

import hashlib
from collections import Counter
from pathlib import Path

import pytest

from searchtrack.experiments.spec import PRESETS, load_sweep, sweep_toml
from searchtrack.experiments.sweep import expand, run_sweep
from searchtrack.world.generators import generate
from tests.helpers import bad_input

OFFICE = (
    '{generator = "office", seeds = [0, 1], params = {width_m = 24.0, height_m = 16.0, rooms = 4}}'
)
CAVE = '{generator = "cave", seeds = [5, 6], params = {width_m = 24.0, height_m = 16.0}}'
SWEEP = f"""
name = "made"
envs = ["open", {OFFICE}, {CAVE}]
agents = [2]
targets = [1]
position_sets = 1
reps = 2
methods = ["nearest-frontier", "random"]
[scenario]
cap_s = 8
"""


@pytest.fixture
def sweep_file(tmp_path: Path) -> Path:
    path = tmp_path / "made.toml"
    path.write_text(SWEEP)
    return path


def test_an_entry_expands_into_one_env_per_seed(sweep_file):
    spec = load_sweep(sweep_file)
    runs = expand(spec)
    envs = Counter(r.labels["env"] for r in runs)
    assert len(envs) == 5 and all(n == 4 for n in envs.values())
    office = [r for r in runs if r.labels.get("map_kind") == "office"]
    assert {r.labels["env"] for r in office} == {
        generate("office", s, {"width_m": 24.0, "height_m": 16.0, "rooms": 4}).map.name
        for s in (0, 1)
    }
    # Results say which map ran: the hash of its grid, for every env.
    for r in runs:
        assert len(r.labels["map_fingerprint"]) == 16
    assert len({r.labels["map_fingerprint"] for r in runs}) == 5
    assert "map_kind" not in next(r for r in runs if r.labels["env"] == "open").labels
    # The sweep written beside the results loads back to the same sweep.
    again = sweep_file.with_name("again.toml")
    again.write_text(sweep_toml(spec))
    assert load_sweep(again) == spec


def test_run_keys_name_the_map_by_recipe_and_grid(sweep_file, tmp_path):
    runs = expand(load_sweep(sweep_file))
    assert len({r.key for r in runs}) == len(runs)
    # Spelling out a default is the same map and the same runs.
    spelled = tmp_path / "spelled.toml"
    spelled.write_text(SWEEP.replace("rooms = 4}", "rooms = 4, clutter = 0.1}"))
    assert [r.key for r in expand(load_sweep(spelled))] == [r.key for r in runs]
    # Another parameter is another map.
    other = tmp_path / "other.toml"
    other.write_text(SWEEP.replace("rooms = 4}", "rooms = 5}"))
    office = {r.key for r in runs if r.labels.get("map_kind") == "office"}
    assert not office & {r.key for r in expand(load_sweep(other))}


def test_a_changed_generator_changes_the_keys(sweep_file, monkeypatch):
    import searchtrack.sim.world as world

    runs = expand(load_sweep(sweep_file))
    made = [r.key for r in runs if "map_kind" in r.labels]
    real = world.scenario_map

    def shifted(scenario):
        grid = real(scenario)
        if scenario.map.generator is None:
            return grid
        from searchtrack.world.grid import OccupancyMap

        return OccupancyMap(~grid.occupied, grid.resolution_m)  # another grid, same recipe

    monkeypatch.setattr(world, "scenario_map", shifted)
    again = expand(load_sweep(sweep_file))
    assert not set(made) & {r.key for r in again if "map_kind" in r.labels}
    assert [r.key for r in again if "map_kind" not in r.labels] == [
        r.key for r in runs if "map_kind" not in r.labels
    ]


def test_a_sweep_on_generated_maps_runs_and_reports_per_kind(sweep_file, tmp_path, capsys):
    from searchtrack.experiments.report import write_report
    from searchtrack.experiments.store import ResultStore

    out = tmp_path / "out"
    summary = run_sweep(load_sweep(sweep_file), out, workers=1, progress=False)
    assert summary.failed == 0 and summary.ran == 20
    with ResultStore(out, create=False) as store:
        rows = store.rows()
    for row in rows:
        assert row["metrics"]["map_fingerprint"] == row["labels"]["map_fingerprint"]
    report, _ = write_report(out, "md", figures=False)
    titles = [t.title for _, tables in report.sections for t in tables]
    assert "Mission time [s], open" in titles
    assert "Mission time [s], office (2 maps)" in titles
    assert "Mission time [s], cave (2 maps)" in titles
    assert "Mission time [s], generated (4 maps)" in titles
    assert not any("office-0" in t for t in titles if t.startswith("Mission time [s],"))
    tests = next(t for t in titles if t.startswith("Paired t-tests") and "generated" in t)
    assert tests
    per_map = next(
        t for _, tables in report.sections for t in tables if t.title.endswith("each office map")
    )
    offices = {
        r["labels"]["map_fingerprint"] for r in rows if r["labels"].get("map_kind") == "office"
    }
    assert len(offices) == 2
    assert {idx[1] for idx, _ in per_map.rows} == offices
    assert any(line.startswith("generated (4 maps):") for line in report.summary)
    # Pooled over maps, the paired tests pair runs on the same map.
    text = (out / "report" / "report.md").read_text()
    assert "pairs share map, seeds and positions" in text
    assert "(the runs of 2 maps pooled)" in text


def test_filter_by_map_kind(sweep_file, tmp_path, capsys):
    from tests.helpers import cli

    code, out, err = cli(
        ["sweep", sweep_file, "--out", tmp_path / "o", "--filter", "map_kind=cave", "--dry-run"],
        capsys,
    )
    assert code == 0, err
    assert "8 selected" in out + err


@pytest.mark.parametrize(
    ("entry", "needle"),
    [
        ('{generator = "ofice", seeds = [0]}', "envs.0: unknown map generator 'ofice'"),
        ('{generator = "office"}', "envs.0.seeds: Field required"),
        ('{generator = "office", seeds = [1, 1]}', "seeds: 1 is listed twice"),
        ('{generator = "office", seeds = [-1]}', "envs.0.seeds.0"),
        ('{generator = "office", seeds = [1], parms = {}}', "unknown key 'envs.0.parms'"),
        ('{generator = "office", seeds = [1], params = {rooms = 0}}', "params.rooms"),
        ('{generator = "office", seeds = [1], params = {rooms = 900}}', "at most"),
    ],
)
def test_bad_generated_entries_are_one_line(entry, needle, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(f"envs = [{entry}]\nmethods = ['random']\n")
    line = bad_input(["sweep", path, "--out", tmp_path / "o", "--dry-run"], capsys)
    assert str(path) in line and needle in line, line


def test_the_generalisation_preset_adds_generated_maps_of_every_kind():
    runs = expand(load_sweep("generalisation"))
    kinds = Counter(r.labels.get("map_kind", "dev") for r in runs)
    assert kinds == {"dev": 576, "office": 576, "warehouse": 576, "city": 576, "cave": 576}
    seeds = {r.labels["env"].split("-")[1] for r in runs if "map_kind" in r.labels}
    assert all(int(s) >= 1000 for s in seeds)  # apart from every development and test seed


#: SHA-256 (16 hex digits) of the sorted run keys of presets as they were before generated
#: maps existed: results stored then must still count.
PRESET_KEYS = {
    "comparative": (5130, "4128691cf6b8c209"),
    "generalisation": (576, "d80111766433255f"),  # its runs on the four dev maps
    "robustness": (540, "fe0324481cae628e"),
    "smoke": (16, "d6885564a41da95a"),
}


@pytest.mark.parametrize("name", list(PRESET_KEYS))
def test_run_keys_of_existing_presets_are_unchanged(name):
    assert name in PRESETS
    keys = sorted(r.key for r in expand(load_sweep(name)) if "map_kind" not in r.labels)
    digest = hashlib.sha256("".join(keys).encode()).hexdigest()[:16]
    assert (len(keys), digest) == PRESET_KEYS[name]
