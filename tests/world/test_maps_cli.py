"""``searchtrack maps``: the list (default and ``list``), ``generate`` and ``show``, in process;
bad input ends in one line and exit code 2."""

from __future__ import annotations

import json

import pytest

from searchtrack.world.loaders import load_map
from tests.helpers import bad_input, cli


def test_maps_lists_the_builtin_envs_by_default_and_with_list(capsys):
    code, default, _ = cli(["maps", "--json"], capsys)
    assert code == 0
    code, listed, _ = cli(["maps", "list", "--json"], capsys)
    assert code == 0
    assert json.loads(default) == json.loads(listed)
    assert "room" in {r["name"] for r in json.loads(listed)}


def test_generate_writes_a_movingai_map_and_prints_its_statistics(tmp_path, capsys):
    out = tmp_path / "office7.map"
    argv = ["maps", "generate", "office", "--seed", "7", "--size", "50x40", "--out", out]
    code, text, err = cli(argv, capsys)
    assert code == 0, err
    grid = load_map(out, 0.4)
    assert grid.shape == (100, 125)
    assert f"fingerprint {grid.fingerprint()}" in text  # the file holds the map described
    for needle in ("office-7: 50 x 40 m", "free area", "obstacles", "mean corridor width"):
        assert needle in text
    assert "rooms                16" in text
    assert "yes: one free component for a robot of radius 0.2 m" in text
    assert "--resolution 0.4" in text


def test_generate_as_ros_map_and_json(tmp_path, capsys):
    out = tmp_path / "maps" / "cave.yaml"
    argv = ["maps", "generate", "cave", "--seed", "2", "--fill", "0.5", "--size", "30x20"]
    code, text, err = cli([*argv, "--format", "ros", "--out", out, "--json"], capsys)
    assert code == 0, err
    row = json.loads(text)
    assert row["name"] == "cave-2-" + row["name"].split("-")[2]  # non-default: hashed label
    assert row["params"]["fill"] == 0.5 and row["components"] == 1
    assert (tmp_path / "maps" / "cave.pgm").is_file()
    assert load_map(out).fingerprint() == row["fingerprint"]
    assert row["files"] == [str(out), str(out.with_suffix(".pgm"))]


def test_generate_is_the_same_map_every_time(capsys):
    argv = ["maps", "generate", "warehouse", "--seed", "3", "--json"]
    first = json.loads(cli(argv, capsys)[1])
    assert json.loads(cli(argv, capsys)[1])["fingerprint"] == first["fingerprint"]
    other = json.loads(cli([*argv[:-2], "4", "--json"], capsys)[1])
    assert other["fingerprint"] != first["fingerprint"]


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["office", "--clutter", "0.9"], "clutter"),
        (["office", "--door-m", "0.3"], "wider than the robot"),
        (["office", "--rooms", "500", "--size", "20x20"], "at most"),
        (["cave", "--rooms", "3"], "--rooms does not apply to the cave generator"),
        (["office", "--size", "50"], "--size expects WIDTHxHEIGHT"),
        (["office", "--size", "3x3"], "width_m"),
        (["volcano"], "unknown map generator 'volcano'"),
        (["office", "--out", "x.txt"], "unknown extension '.txt'"),
        (["office", "--format", "ros", "--out", "x.map"], "unknown extension '.map'"),
        (["office", "--format", "png"], "--format 'png'"),
        (["office", "--format", "ros"], "--format needs --out"),
        (["office", "--seed", "-1"], "--seed"),
    ],
)
def test_generate_refuses_bad_input_in_one_line(extra, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = bad_input(["maps", "generate", *extra], capsys)
    assert needle in line, line
    assert not list(tmp_path.iterdir())  # nothing written


def test_show_draws_generated_builtin_and_file_maps(tmp_path, capsys):
    for argv in (
        ["office", "--seed", "1", "--rooms", "6"],
        ["room"],
        ["warehouse"],  # the built-in environment
        ["warehouse", "--seed", "2"],  # the generator
    ):
        out = tmp_path / f"{'_'.join(argv)}.png"
        code, text, err = cli(["maps", "show", *argv, "--out", out], capsys)
        assert code == 0, err
        assert out.read_bytes().startswith(b"\x89PNG")
        assert text.strip() == f"picture written to {out}"
    cli(["maps", "generate", "city", "--out", tmp_path / "c.map"], capsys)
    code, _, err = cli(["maps", "show", tmp_path / "c.map", "--out", tmp_path], capsys)
    assert code == 0, err
    assert (tmp_path / "map.png").is_file()  # a folder gets map.png


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["nowhere"], "unknown map 'nowhere'"),
        (["room", "--seed", "3"], "--seed: only for generated maps"),
        (["room", "--resolution", "0.2"], "--resolution applies"),
        (["missing.map"], "no such map file"),
        (["office", "--fill", "0.5"], "--fill does not apply to the office generator"),
    ],
)
def test_show_refuses_bad_input_in_one_line(argv, needle, capsys, tmp_path):
    line = bad_input(["maps", "show", *argv, "--out", tmp_path / "m.png"], capsys)
    assert needle in line, line
    assert not (tmp_path / "m.png").exists()


def test_show_checks_the_picture_path_first(capsys, tmp_path):
    line = bad_input(["maps", "show", "office", "--out", tmp_path / "m.xyz"], capsys)
    assert "unknown extension '.xyz'" in line


def test_run_on_a_generated_map_from_a_scenario_file(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(
        'seed = 1\ncap_s = 10\n[map]\ngenerator = "office"\ngenerator_seed = 7\n'
        "[agents]\ncount = 2\n[targets]\ncount = 1\n"
    )
    code, out, err = cli(["run", "--scenario", path, "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["env"] == "office-7"


def test_run_refuses_a_generated_map_too_small_for_the_team(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(
        '[map]\ngenerator = "office"\nparams = {width_m = 8.0, height_m = 8.0, rooms = 1}\n'
        "[agents]\ncount = 200\n[targets]\ncount = 5\n"
    )
    line = bad_input(["run", "--scenario", path], capsys)
    assert "do not fit in the free space" in line


def test_run_refuses_bad_generator_parameters_naming_the_file(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('[map]\ngenerator = "cave"\nparams = {fill = 0.95}\n')
    line = bad_input(["run", "--scenario", path], capsys)
    assert str(path) in line and "params.fill" in line
