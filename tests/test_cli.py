"""The command line, in process: bad input ends in one line and exit code 2; good runs report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import bad_input, cli, without_wall

RUN = ["run", "--env", "open", "--agents", "2", "--targets", "1", "--seed", "1", "--cap-s", "20"]
METRIC_KEYS = {
    "mission_time_s",
    "completed",
    "tracked_ratio",
    "mean_tracking_time_s",
    "target_first_detection_s",
    "target_clear_s",
    "mean_distance_m",
    "sim_time_s",
    "wall_time_s",
    "real_time_factor",
    "steps",
    "method",
    "env",
    "seed",
    "agents",
    "targets",
}


def run_json(argv: list[str], capsys) -> dict:
    code, out, err = cli([*argv, "--json"], capsys)
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1, out
    metrics = json.loads(lines[0])
    assert isinstance(metrics, dict)
    return metrics


def write_movingai(path: Path, rows: list[str]) -> Path:
    path.write_text(
        f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows) + "\n"
    )
    return path


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--env", "atlantis"], "atlantis"),
        (["--method", "telepathy"], "telepathy"),
        (["--frobnicate", "3"], "--frobnicate"),
        (["--p-cf", "1.5"], "--p-cf (comm.loss_prob): "),
        (["--p-ef", "-0.1"], "--p-ef (reporters.loss_prob): "),
        (["--false-positive", "2"], "--false-positive (sensor.false_positive_prob): "),
        (["--p-cf", "0.5", "--set", "comm.loss_prob=2"], "options: comm.loss_prob: "),
        (["--set", "agents.speed_mps=-1"], "agents.speed_mps"),
        (["--set", "targets.speed_mps=0.5"], "allow_fast"),
        (["--set", "agents.speeed=1"], "agents.speeed"),
        (["--cap-s", "abc"], "--cap-s"),
        (["--cap-s", "-5"], "--cap-s"),
        (["--agents", "0"], "--agents (agents.count): "),
        (["--agents", "two"], "--agents"),
        (["--set", "noequals"], "noequals"),
    ],
)
def test_bad_options_give_one_line_and_exit_2(capsys, extra, needle):
    argv = ["run", "--env", "open", "--cap-s", "5", *extra]
    if extra[0] == "--env":
        argv = ["run", "--cap-s", "5", *extra]
    line = bad_input(argv, capsys)
    assert needle in line


def test_target_faster_than_agents_via_set(capsys):
    line = bad_input(
        ["run", "--env", "open", "--set", "agents.speed_mps=0.3", "--set", "targets.speed_mps=0.3"],
        capsys,
    )
    assert "speed" in line and "allow_fast" in line


def test_scenario_file_with_unknown_key(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('[map]\nenv = "open"\n[agents]\nspeeed = 0.3\n')
    line = bad_input(["run", "--scenario", path], capsys)
    assert "agents.speeed" in line
    assert str(path) in line


def test_scenario_file_with_wrong_type(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('[map]\nenv = "open"\n[agents]\ncount = "many"\n')
    line = bad_input(["run", "--scenario", path], capsys)
    assert "agents.count" in line
    assert str(path) in line


def test_scenario_file_that_is_not_toml(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text("[agents\ncount = 3\n")
    assert str(path) in bad_input(["run", "--scenario", path], capsys)


def test_missing_scenario_file(tmp_path, capsys):
    path = tmp_path / "nope.toml"
    assert str(path) in bad_input(["run", "--scenario", path], capsys)


def test_malformed_map_file_names_the_line(tmp_path, capsys):
    path = tmp_path / "broken.map"
    path.write_text("type octile\nheight 3\nwidth 4\nmap\n....\n..?.\n....\n")
    line = bad_input(["run", "--map", path, "--cap-s", "5"], capsys)
    assert f"{path}:6:" in line


def test_map_row_of_wrong_length_names_the_line(tmp_path, capsys):
    path = tmp_path / "short.map"
    path.write_text("type octile\nheight 3\nwidth 4\nmap\n....\n....\n...\n")
    assert f"{path}:7:" in bad_input(["run", "--map", path, "--cap-s", "5"], capsys)


def test_nonexistent_map(tmp_path, capsys):
    path = tmp_path / "missing.map"
    assert str(path) in bad_input(["run", "--map", path, "--cap-s", "5"], capsys)


def test_env_and_map_together(tmp_path, capsys):
    path = write_movingai(tmp_path / "m.map", ["." * 10] * 10)
    assert "--map" in bad_input(["run", "--env", "open", "--map", path], capsys)


def test_too_many_agents_for_a_tiny_map(tmp_path, capsys):
    path = write_movingai(tmp_path / "tiny.map", ["...", "...", "..."])
    line = bad_input(
        ["run", "--map", path, "--resolution", "0.4", "--agents", "20", "--cap-s", "5"], capsys
    )
    assert "20 agents" in line


def test_conflicting_set_keys_are_bad_input(capsys):
    bad_input(["run", "--env", "open", "--set", "agents=3", "--set", "agents.count=2"], capsys)


def test_map_option_is_relative_to_the_working_directory_with_a_scenario(
    tmp_path, capsys, monkeypatch
):
    write_movingai(tmp_path / "here.map", ["." * 30] * 30)
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "s.toml").write_text(
        "cap_s = 5\n[agents]\ncount = 1\n[targets]\ncount = 1\n"
    )
    monkeypatch.chdir(tmp_path)
    metrics = run_json(["run", "--scenario", "configs/s.toml", "--map", "here.map"], capsys)
    assert metrics["env"] == "here"


# ---------------------------------------------------------------------- good paths
def test_run_json_prints_one_object_with_the_metrics(capsys):
    m = run_json(RUN, capsys)
    assert METRIC_KEYS <= set(m)
    assert m["agents"] == 2
    assert m["targets"] == 1
    assert m["seed"] == 1
    assert m["env"] == "open"
    assert m["method"] == "nearest-frontier"
    assert m["sim_time_s"] <= 20.0 + 1e-9
    assert m["steps"] == round(m["sim_time_s"] / 0.2)
    assert 0.0 <= m["tracked_ratio"] <= 1.0
    assert m["mission_time_s"] <= 20.0 + 1e-9
    if not m["completed"]:
        assert m["mission_time_s"] == 20.0
    assert m["mean_distance_m"] > 0.0  # agents searched
    assert m["mean_distance_m"] <= 0.4 * m["sim_time_s"] + 1e-6  # never faster than s_a
    assert m["wall_time_s"] > 0.0
    assert m["real_time_factor"] == pytest.approx(m["sim_time_s"] / m["wall_time_s"])


def test_run_without_json_prints_a_table(capsys):
    code, out, err = cli(RUN, capsys)
    assert code == 0, err
    assert "mission time" in out and "nearest-frontier" in out


def test_run_twice_gives_identical_metrics(capsys):
    first = run_json(RUN, capsys)
    second = run_json(RUN, capsys)
    assert without_wall(first) == without_wall(second)
    # Another seed is another mission (within 60 s the agents' paths part).
    longer = [*RUN[:-2], "--cap-s", "60"]
    one, two = run_json(longer, capsys), run_json([*longer, "--seed", "2"], capsys)
    assert (one["seed"], two["seed"]) == (1, 2)
    assert abs(one["mean_distance_m"] - two["mean_distance_m"]) > 1e-3


def test_render_writes_a_png(tmp_path, capsys):
    out_png = tmp_path / "out.png"
    m = run_json([*RUN, "--render", out_png], capsys)  # stdout stays one JSON object
    assert m["env"] == "open"
    data = out_png.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n")
    assert len(data) > 1000


def test_maps_json_lists_builtin_envs(capsys):
    code, out, err = cli(["maps", "--json"], capsys)
    assert code == 0, err
    rows = {r["name"]: r for r in json.loads(out)}
    assert {"open", "city1", "city2"} <= set(rows)
    assert rows["open"]["width_m"] == pytest.approx(50.0)
    assert rows["open"]["height_m"] == pytest.approx(50.0)
    assert rows["open"]["obstacle_share"] == 0.0
    for name, share in (("city1", 17768 / 65536), ("city2", 16829 / 65536)):
        assert rows[name]["width_m"] == pytest.approx(102.4)
        assert rows[name]["height_m"] == pytest.approx(102.4)
        assert rows[name]["obstacle_share"] == pytest.approx(share, abs=1e-4)
        assert rows[name]["in_experiments"] is True
    assert rows["berlin1"]["in_experiments"] is False


def test_maps_table(capsys):
    code, out, _ = cli(["maps"], capsys)
    assert code == 0
    assert "city1" in out and "102.4" in out


def test_scenario_file_equals_the_equivalent_flags(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(
        'seed = 1\ncap_s = 20\n[map]\nenv = "open"\n[agents]\ncount = 2\n[targets]\ncount = 1\n'
    )
    from_file = run_json(["run", "--scenario", path], capsys)
    from_flags = run_json(RUN, capsys)
    assert without_wall(from_file) == without_wall(from_flags)


def test_flags_override_the_scenario_file(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(
        'seed = 5\ncap_s = 20\n[map]\nenv = "city1"\n[agents]\ncount = 4\n[targets]\ncount = 3\n'
    )
    m = run_json(["run", "--scenario", path, *RUN[1:]], capsys)
    assert without_wall(m) == without_wall(run_json(RUN, capsys))


def test_scenario_map_file_relative_to_the_scenario(tmp_path, capsys, monkeypatch):
    sub = tmp_path / "configs"
    sub.mkdir()
    write_movingai(sub / "yard.map", ["." * 40] * 40)
    (sub / "s.toml").write_text(
        'cap_s = 5\n[map]\nfile = "yard.map"\nresolution_m = 0.5\n[agents]\ncount = 1\n'
        "[targets]\ncount = 1\n"
    )
    monkeypatch.chdir(tmp_path)
    m = run_json(["run", "--scenario", "configs/s.toml"], capsys)
    assert m["env"] == "yard"


def test_run_on_a_map_file(tmp_path, capsys):
    path = write_movingai(tmp_path / "yard.map", ["." * 40] * 20 + ["@" * 20 + "." * 20] * 20)
    m = run_json(
        [
            "run",
            "--map",
            path,
            "--resolution",
            "0.5",
            "--agents",
            "2",
            "--targets",
            "1",
            "--cap-s",
            "4",
        ],
        capsys,
    )
    assert m["env"] == "yard"
    assert m["agents"] == 2 and m["targets"] == 1
    # Either all targets were cleared before the cap, or the mission ran to the cap.
    assert m["sim_time_s"] == pytest.approx(m["mission_time_s"])
    assert m["completed"] or m["sim_time_s"] == pytest.approx(4.0)


def test_no_arguments_prints_help(capsys):
    code, out, _ = cli([], capsys)
    assert code == 0
    assert "run" in out and "maps" in out


def test_env_flag_replaces_a_generated_map(tmp_path, capsys):
    scenario = tmp_path / "gen.toml"
    scenario.write_text('[map]\ngenerator = "office"\ngenerator_seed = 3\n')
    base = ["run", "--scenario", scenario, "--agents", "2", "--targets", "1", "--cap-s", "5"]
    generated = run_json(base, capsys)
    assert generated["env"] == "office-3"
    opened = run_json([*base, "--env", "open"], capsys)
    assert opened["env"] == "open"
    assert opened["map_fingerprint"] != generated["map_fingerprint"]
