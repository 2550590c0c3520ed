"""The typed scenario: SPEC §2 defaults, TOML round trip, and rejection of bad input."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from searchtrack.errors import ConfigError
from searchtrack.scenario import Scenario


def write(tmp_path: Path, text: str, name: str = "scenario.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def config_error(data: dict) -> str:
    with pytest.raises(ConfigError) as exc:
        Scenario.build(data, "test.toml")
    msg = str(exc.value)
    assert msg.startswith("test.toml: ")
    assert "\n" not in msg
    return msg


# ---------------------------------------------------------------------- defaults (SPEC §2)
def test_defaults_match_the_spec_table():
    s = Scenario()
    assert s.dt_s == 0.2
    assert s.cap_s == 300.0
    assert s.targets.speed_mps == 0.2
    assert s.agents.speed_mps == 0.4
    assert s.agents.range_m == (5.0, 8.0)
    assert s.agents.miss_prob == (0.08, 0.2)
    assert s.sensor.false_positive_prob == 0.0
    assert s.agents.noise_at_1m_m == (0.7, 1.3)
    assert s.reporters.count == 2
    assert s.reporters.mean_period_s == 10.0
    assert s.reporters.noise_m == (0.5, 1.0)
    assert s.belief.clamp == (0.1, 0.9)
    assert s.tracking.process_noise == 0.02
    assert s.belief.relax_rate_per_s == pytest.approx(1.0 / 90.0)
    assert s.tracking.clear_trace_m2 == 2.0


def test_other_defaults_from_the_spec_text():
    s = Scenario()
    assert s.agents.localization_sigma_m == 0.05  # §5
    assert s.agents.radius_m == 0.2  # §3
    assert s.agents.min_separation_m == 0.5  # §5
    assert s.comm.loss_prob == 0.0  # §5 p_cf
    assert s.reporters.loss_prob == 0.0  # §5 p_ef
    assert s.sensor.occlusion is True  # §3
    assert s.belief.resolution_m == 1.0  # §6.1
    assert s.belief.unknown_threshold == 0.1  # §8
    assert s.belief.time_varying is True
    assert s.hq_period_s == 1.0  # §9
    assert s.targets.motion == "random_waypoint"  # §4
    assert s.targets.known_count is True


def test_scenario_is_immutable():
    s = Scenario()
    with pytest.raises(ValidationError):
        s.seed = 4  # type: ignore[misc]
    with pytest.raises(ValidationError):
        s.agents.count = 9  # type: ignore[misc]


def test_replace_changes_nested_fields_and_validates():
    s = Scenario().replace(agents={"count": 8}, seed=3)
    assert s.agents.count == 8 and s.seed == 3
    assert s.agents.speed_mps == 0.4  # untouched siblings keep their values
    assert Scenario().agents.count == 4
    with pytest.raises(ConfigError, match=r"agents\.speed_mps"):
        Scenario().replace(agents={"speed_mps": -1.0})


def test_a_single_number_fixes_a_range():
    s = Scenario.build({"agents": {"range_m": 6, "miss_prob": 0.1}})
    assert s.agents.range_m == (6.0, 6.0)
    assert s.agents.miss_prob == (0.1, 0.1)


# ---------------------------------------------------------------------- TOML round trip
ROUND_TRIP = {
    "defaults": {},
    "custom": {
        "seed": 11,
        "positions_seed": 4,
        "cap_s": 120.5,
        "map": {"file": "/data/maps/street.map", "resolution_m": 0.25},
        "agents": {"count": 8, "range_m": [4.0, 6.5], "speed_mps": 0.5},
        "targets": {"count": 3, "speed_mps": 0.3, "known_count": False},
        "sensor": {"false_positive_prob": 0.03, "occlusion": False},
        "reporters": {"count": 3, "unreliable": 1, "unreliable_prob": 0.25, "noise_m": 0.7},
        "comm": {"loss_prob": 0.4},
        "belief": {"resolution_m": 0.5, "fusion": "average", "relax_rate_per_s": 1.0 / 90.0},
        "method": {"name": "nearest-frontier", "params": {"w": 0.3, "names": ["a", "b"]}},
    },
    "builtin env": {"map": {"env": "open"}, "targets": {"speed_mps": 0.4, "allow_fast": True}},
}


@pytest.mark.parametrize("case", list(ROUND_TRIP))
def test_toml_round_trip(tmp_path, case):
    original = Scenario.build(ROUND_TRIP[case])
    path = write(tmp_path, original.to_toml())
    again = Scenario.from_toml(path)
    assert again == original
    assert again.to_toml() == original.to_toml()


def test_toml_round_trip_without_a_cap(tmp_path):
    original = Scenario.build({"cap_s": None})
    assert original.cap_s is None
    again = Scenario.from_toml(write(tmp_path, original.to_toml()))
    assert again.cap_s is None


def test_from_toml_reads_nested_tables(tmp_path):
    path = write(
        tmp_path,
        'seed = 7\ncap_s = 60\n[map]\nenv = "city1"\n[agents]\ncount = 3\nrange_m = [5.0, 6.0]\n'
        "[comm]\nloss_prob = 0.2\n",
    )
    s = Scenario.from_toml(path)
    assert (s.seed, s.cap_s, s.map.env, s.agents.count) == (7, 60.0, "city1", 3)
    assert s.agents.range_m == (5.0, 6.0)
    assert s.comm.loss_prob == 0.2
    assert s.targets.count == 5  # default where the file says nothing


def test_overrides_win_over_the_file(tmp_path):
    path = write(tmp_path, "seed = 7\n[agents]\ncount = 3\nspeed_mps = 0.5\n")
    s = Scenario.from_toml(path, overrides={"agents": {"count": 6}, "seed": 1})
    assert (s.seed, s.agents.count, s.agents.speed_mps) == (1, 6, 0.5)


@pytest.mark.parametrize("value", ['"none"', '"None"', '"inf"', '"no"'])
def test_cap_none_means_no_cap(tmp_path, value):
    assert Scenario.from_toml(write(tmp_path, f"cap_s = {value}\n")).cap_s is None


def test_cap_none_in_code():
    assert Scenario.build({"cap_s": "none"}).cap_s is None
    assert Scenario.build({"cap_s": None}).cap_s is None


def test_map_file_is_resolved_relative_to_the_scenario_file(tmp_path):
    sub = tmp_path / "configs"
    sub.mkdir()
    path = write(sub, '[map]\nfile = "maps/street.map"\nresolution_m = 0.5\n')
    s = Scenario.from_toml(path)
    assert s.map.file == sub / "maps" / "street.map"
    assert s.map.env is None
    assert s.map.resolution_m == 0.5
    assert s.map.label == "street"


def test_absolute_map_file_is_kept(tmp_path):
    target = tmp_path / "elsewhere" / "a.map"
    path = write(tmp_path, f'[map]\nfile = "{target}"\n')
    assert Scenario.from_toml(path).map.file == target


def test_replay_file_is_resolved_relative_to_the_scenario_file(tmp_path):
    path = write(tmp_path, '[targets]\nmotion = "replay"\nreplay_file = "tracks/drift.npz"\n')
    assert Scenario.from_toml(path).targets.replay_file == tmp_path / "tracks" / "drift.npz"


def test_map_defaults_to_city2_and_env_file_exclusive():
    assert Scenario().map.env == "city2"
    msg = config_error({"map": {"env": "open", "file": "x.map"}})
    assert "map" in msg


# ---------------------------------------------------------------------- rejected input
@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("bogus = 1\n", "bogus"),
        ("[agents]\nspeeed = 0.3\n", "agents.speeed"),
        ("[belief]\nclamp_low = 0.1\n", "belief.clamp_low"),
        ("[mapp]\nenv = 'open'\n", "mapp"),
    ],
)
def test_unknown_key_is_rejected_naming_key_and_file(tmp_path, text, key):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        Scenario.from_toml(path)
    msg = str(exc.value)
    assert f"'{key}'" in msg
    assert "unknown key" in msg
    assert str(path) in msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"agents": {"count": "many"}}, "agents.count"),
        ({"agents": {"count": 2.5}}, "agents.count"),
        ({"agents": {"range_m": "far"}}, "agents.range_m"),
        ({"agents": {"range_m": [1.0, 2.0, 3.0]}}, "agents.range_m"),
        ({"sensor": {"occlusion": "maybe"}}, "sensor.occlusion"),
        ({"seed": "seven"}, "seed"),
        ({"cap_s": "abc"}, "cap_s"),
        ({"map": "open"}, "map"),
        ({"belief": {"fusion": "median"}}, "belief.fusion"),
        ({"targets": {"motion": "teleport"}}, "targets.motion"),
    ],
)
def test_wrong_type_is_rejected_naming_the_field(data, field):
    msg = config_error(data)
    assert f"test.toml: {field}:" in msg


def test_wrong_type_in_a_file_names_file_and_field(tmp_path):
    path = write(tmp_path, '[targets]\ncount = "five"\n')
    with pytest.raises(ConfigError) as exc:
        Scenario.from_toml(path)
    assert str(exc.value).startswith(f"{path}: targets.count:")


def test_boolean_is_not_a_count():
    config_error({"agents": {"count": True}})


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"comm": {"loss_prob": 1.5}}, "comm.loss_prob"),
        ({"comm": {"loss_prob": -0.1}}, "comm.loss_prob"),
        ({"reporters": {"loss_prob": 2}}, "reporters.loss_prob"),
        ({"reporters": {"unreliable_prob": -0.5}}, "reporters.unreliable_prob"),
        ({"sensor": {"false_positive_prob": 1.01}}, "sensor.false_positive_prob"),
        ({"agents": {"miss_prob": [0.1, 1.2]}}, "agents.miss_prob"),
        ({"agents": {"miss_prob": -0.1}}, "agents.miss_prob"),
    ],
)
def test_probabilities_outside_unit_interval(data, field):
    assert f"test.toml: {field}:" in config_error(data)


@pytest.mark.parametrize("field", ["comm.loss_prob", "sensor.false_positive_prob"])
@pytest.mark.parametrize("value", [0.0, 1.0])
def test_probability_bounds_are_inclusive(field, value):
    section, key = field.split(".")
    s = Scenario.build({section: {key: value}})
    assert getattr(getattr(s, section), key) == value


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"agents": {"speed_mps": -1.0}}, "agents.speed_mps"),
        ({"agents": {"speed_mps": 0.0}}, "agents.speed_mps"),
        ({"targets": {"speed_mps": -0.1}}, "targets.speed_mps"),
        ({"agents": {"range_m": [-1.0, 5.0]}}, "agents.range_m"),
        ({"agents": {"range_m": 0.0}}, "agents.range_m"),
        ({"agents": {"noise_at_1m_m": [-0.5, 1.0]}}, "agents.noise_at_1m_m"),
        ({"reporters": {"noise_m": [-0.5, 1.0]}}, "reporters.noise_m"),
        ({"agents": {"radius_m": -0.2}}, "agents.radius_m"),
        ({"dt_s": 0}, "dt_s"),
        ({"cap_s": -5}, "cap_s"),
        ({"seed": -1}, "seed"),
        ({"agents": {"count": 0}}, "agents.count"),
    ],
)
def test_negative_or_zero_quantities(data, field):
    assert f"test.toml: {field}:" in config_error(data)


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"agents": {"range_m": [8.0, 5.0]}}, "agents.range_m"),
        ({"agents": {"miss_prob": [0.2, 0.08]}}, "agents.miss_prob"),
        ({"reporters": {"noise_m": [1.0, 0.5]}}, "reporters.noise_m"),
    ],
)
def test_range_low_above_high(data, field):
    msg = config_error(data)
    assert f"test.toml: {field}:" in msg
    assert "low" in msg and "high" in msg


@pytest.mark.parametrize("target_speed", [0.4, 0.5, 2.0])
def test_target_not_slower_than_agents_is_rejected(target_speed):
    msg = config_error({"targets": {"speed_mps": target_speed}})
    assert "allow_fast" in msg
    assert "speed" in msg


@pytest.mark.parametrize(("period", "ok"), [(0.05, False), (0.19, False), (0.2, True), (1.0, True)])
def test_a_reporter_period_below_the_step_is_refused(period, ok):
    # A reporter reports at most once per step, so a shorter mean period would silently
    # be cut to dt_s (at 0.05 s, a quarter of the reports).
    data = {"reporters": {"mean_period_s": period}}
    if ok:
        assert Scenario.build(data).reporters.mean_period_s == period
    else:
        assert "reporters.mean_period_s" in config_error(data) and "dt_s" in config_error(data)


@pytest.mark.parametrize(("cap", "ok"), [(0.05, False), (0.19, False), (0.2, True), (0.7, True)])
def test_a_cap_below_one_step_is_refused(cap, ok):
    # A mission runs round(cap_s / dt_s) steps: below one step there would be none to run.
    data = {"cap_s": cap}
    if ok:
        assert Scenario.build(data).cap_s == cap
    else:
        assert "cap_s" in config_error(data) and "dt_s" in config_error(data)


def test_allow_fast_permits_fast_targets():
    s = Scenario.build({"targets": {"speed_mps": 0.5, "allow_fast": True}})
    assert s.targets.speed_mps == 0.5
    # Just below the agents' speed is fine without the flag.
    assert Scenario.build({"targets": {"speed_mps": 0.39}}).targets.speed_mps == 0.39


def test_speed_check_uses_both_sections(tmp_path):
    path = write(tmp_path, "[agents]\nspeed_mps = 0.3\n[targets]\nspeed_mps = 0.3\n")
    with pytest.raises(ConfigError, match="allow_fast"):
        Scenario.from_toml(path)


def test_other_cross_field_rules():
    assert "unreliable" in config_error({"reporters": {"count": 1, "unreliable": 2}})
    assert "replay_file" in config_error({"targets": {"motion": "replay"}})
    assert "confirm_hits" in config_error({"tracking": {"confirm_hits": 6, "confirm_window": 5}})
    assert "belief.clamp" in config_error({"belief": {"clamp": [0.6, 0.9]}})


def test_unreadable_and_malformed_toml_files(tmp_path):
    missing = tmp_path / "missing.toml"
    with pytest.raises(ConfigError) as exc:
        Scenario.from_toml(missing)
    assert str(missing) in str(exc.value) and "\n" not in str(exc.value)
    bad = write(tmp_path, "seed = = 3\n", "bad.toml")
    with pytest.raises(ConfigError) as exc:
        Scenario.from_toml(bad)
    assert str(bad) in str(exc.value) and "\n" not in str(exc.value)


def test_radio_and_fault_keys_are_validated_and_round_trip():

    from searchtrack.errors import ConfigError

    sc = Scenario.build(
        {
            "agents": {"count": 3},
            "comm": {"model": "range", "close_m": 4.0, "far_m": 12.0},
            "faults": {
                "breakdown": [{"agent": 2, "at_s": 60}],
                "publisher_loss": {"agent": 1, "prob": 0.5},  # one table: a list of one
                "broken_agents": 1,
                "lossy_agents": 2,
                "lossy_prob": 0.25,
            },
        }
    )
    assert sc.faults.breakdowns() == [(60.0, 0), (60.0, 2)]
    assert sc.faults.publisher_losses(3).tolist() == [0.25, 0.5, 0.0]
    assert Scenario.build(tomllib.loads(sc.to_toml())) == sc
    for bad, what in (
        ({"comm": {"model": "mesh"}}, "unknown channel model 'mesh'"),
        ({"comm": {"close_m": 9.0, "far_m": 3.0}}, "far_m"),
        ({"faults": {"breakdown": [{"agent": 3, "at_s": 1}]}}, "agent 3 does not exist"),
        ({"faults": {"broken_agents": 3}}, "at least one"),
        ({"faults": {"lossy_agents": 4}}, "exceeds"),
        ({"faults": {"publisher_loss": {"agent": 0, "prob": 2}}}, "prob"),
        ({"targets": {"motion": "teleport"}}, "unknown motion model 'teleport'"),
        ({"sensor": {"model": "lidar"}}, "unknown sensor model 'lidar'"),
    ):
        with pytest.raises(ConfigError, match=what):
            Scenario.build({"agents": {"count": 3}, **bad})


def test_method_params_are_written_so_that_they_read_back_equal():
    sc = Scenario.build(
        {
            "method": {
                "name": "hybrid-plus",
                "params": {
                    "lead_max_s": np.float64(1.5),  # numpy scalars become Python numbers
                    "count": np.int64(3),
                    "radii": (np.float32(0.5), 2.0),  # tuples become lists
                    "cap": float("inf"),
                    "odd key": 'say "hi"\n',
                },
            }
        }
    )
    assert sc.method.params["count"] == 3 and type(sc.method.params["count"]) is int
    assert Scenario.build(tomllib.loads(sc.to_toml())) == sc
    for bad, what in (
        ({"x": None}, "'x' is null"),
        ({"x": {"y": [1.0, math.nan]}}, "'x.y[1]' is NaN"),
    ):
        with pytest.raises(ConfigError, match=re.escape(what)):
            Scenario.build({"method": {"params": bad}})


def test_a_belief_grid_finer_than_the_map_is_refused():
    # A belief cell is free by the map cell centres it holds: at 0.3 m on a 0.4 m map most
    # would hold none and count as obstacles.
    from searchtrack.errors import ConfigError
    from searchtrack.sim.engine import Mission

    with pytest.raises(ConfigError, match=r"belief.resolution_m \(0.3 m\) is finer than"):
        Mission(Scenario.build({"map": {"env": "open"}, "belief": {"resolution_m": 0.3}}))
    Mission(Scenario.build({"map": {"env": "open"}, "belief": {"resolution_m": 0.4}}))
