"""Generated maps: one seed makes one map; every map is connected for its robot and every place
it should reach is reachable, over many seeds and parameters; bad parameters are refused in one
line; maps go into scenarios, files and the disk cache by their content."""

from __future__ import annotations

import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from searchtrack.errors import ConfigError, SearchtrackError
from searchtrack.scenario import Scenario
from searchtrack.world.generators import (
    GENERATORS,
    GeneratedMap,
    generate,
    generated_label,
    generated_map,
    generator_params,
)
from searchtrack.world.generators.base import keeps_connected
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.map_stats import map_stats, mean_corridor_width
from searchtrack.world.planner import GridPlanner, free_components

KINDS = list(GENERATORS)
SETTINGS = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
#: What a generator may answer for parameters whose layout does not fit its map.
NO_ROOM = ("do not fit", "no room", "open for this seed")


def assert_sound(made: GeneratedMap) -> None:
    """Connected for its robot, built connected (nothing filled by the last pass), every
    region the generator says the robot must reach reachable, enough free space."""
    labels = free_components(made.map, made.params.robot_radius_m)
    assert labels.max() == 0, f"{made.map.name}: {labels.max() + 1} free components"
    assert made.filled_cells == 0, f"{made.map.name}: {made.filled_cells} cells cut off"
    assert len(made.regions) > 0
    for r0, r1, c0, c1 in made.regions:
        assert (labels[r0:r1, c0:c1] == 0).any(), f"{made.map.name}: {(r0, r1, c0, c1)} cut off"
    assert (~made.map.occupied).mean() >= 0.1


def assert_sound_or_no_room(kind: str, seed: int, params: dict) -> None:
    try:
        made = generate(kind, seed, params)
    except ConfigError as exc:
        assert "\n" not in str(exc)
        assert any(why in str(exc) for why in NO_ROOM), str(exc)
        return
    assert_sound(made)


# ---------------------------------------------------------------------- determinism
@pytest.mark.parametrize("kind", KINDS)
def test_the_same_seed_gives_the_same_map_and_another_seed_another(kind):
    a, b, c = generate(kind, 3).map, generate(kind, 3).map, generate(kind, 4).map
    assert np.array_equal(a.occupied, b.occupied)
    assert a.fingerprint() == b.fingerprint()
    assert a.fingerprint() != c.fingerprint()
    assert a.name == f"{kind}-3"


def test_generators_neither_use_nor_move_the_global_random_state():
    # The legacy global generator is used on purpose: generators must not touch it.
    np.random.seed(1)  # noqa: NPY002
    random.seed(1)
    state = np.random.get_state()[1].copy()  # noqa: NPY002
    first = {k: generate(k, 5).map.fingerprint() for k in KINDS}
    assert np.array_equal(np.random.get_state()[1], state)  # noqa: NPY002
    np.random.seed(2)  # noqa: NPY002
    random.seed(2)
    assert {k: generate(k, 5).map.fingerprint() for k in KINDS} == first


def test_more_clutter_keeps_the_rooms_where_they_were():
    bare = generate("office", 9, {"clutter": 0.0}).map.occupied
    full = generate("office", 9, {"clutter": 0.3}).map.occupied
    assert (full | bare).sum() == full.sum()  # every wall is still there ...
    assert full.sum() > bare.sum()  # ... with furniture added


# ---------------------------------------------------------------------- soundness
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(6))
def test_default_maps_are_sound(kind, seed):
    assert_sound(generate(kind, seed))


radius = st.sampled_from([0.0, 0.2, 0.3, 0.45])
resolution = st.sampled_from([0.25, 0.4, 0.5])
side = st.floats(14.0, 36.0)
seed = st.integers(0, 999)  # development and tests use seeds below 1000: presets use others


def frame(w: float, h: float, res: float, r: float) -> dict[str, float]:
    """The parameters every generator has: size, resolution, robot radius."""
    return {"width_m": w, "height_m": h, "resolution_m": res, "robot_radius_m": r}


def wider_than(r: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(2 * r + 0.05, max(hi, 2 * r + 0.1))


@SETTINGS
@given(st.data(), seed, radius, resolution, side, side)
def test_office_maps_are_sound(data, seed, r, res, w, h):
    params = {
        **frame(w, h, res, r),
        "rooms": data.draw(st.integers(1, 24)),
        "corridor_m": data.draw(wider_than(r, 4.0)),
        "door_m": data.draw(wider_than(r, 2.0)),
        "wall_m": data.draw(st.floats(0.1, 0.8)),
        "clutter": data.draw(st.floats(0.0, 0.4)),
    }
    assert_sound_or_no_room("office", seed, params)


@SETTINGS
@given(st.data(), seed, radius, resolution, side, side)
def test_warehouse_maps_are_sound(data, seed, r, res, w, h):
    params = {
        **frame(w, h, res, r),
        "aisle_m": data.draw(wider_than(r, 4.0)),
        "shelf_depth_m": data.draw(st.floats(0.3, 3.0)),
        "shelf_length_m": data.draw(st.floats(2.0, 20.0)),
        "cross_aisle_m": data.draw(wider_than(r, 5.0)),
        "margin_m": data.draw(wider_than(r, 6.0)),
        "gaps": data.draw(st.floats(0.0, 0.9)),
        "clutter": data.draw(st.floats(0.0, 0.4)),
    }
    assert_sound_or_no_room("warehouse", seed, params)


def test_a_dock_filled_with_pallets_is_cleared_again():
    # Found by the property test above: pallets filled a one-lane dock from end to end, so the
    # hall stayed connected but the dock could not be reached.
    params = {
        **frame(17.0, 31.0, 0.5, 0.45),
        "aisle_m": 2.0,
        "shelf_depth_m": 1.5,
        "shelf_length_m": 2.0,
        "cross_aisle_m": 3.0,
        "margin_m": 1.0,
        "gaps": 0.5,
        "clutter": 0.375,
    }
    assert_sound_or_no_room("warehouse", 8, params)


@SETTINGS
@given(st.data(), seed, radius, resolution, side, side)
def test_city_maps_are_sound(data, seed, r, res, w, h):
    params = {
        **frame(w, h, res, r),
        "block_m": data.draw(st.floats(4.0, 30.0)),
        "street_m": data.draw(wider_than(r, 8.0)),
        "alley_m": data.draw(wider_than(r, 3.0)),
        "park_share": data.draw(st.floats(0.0, 1.0)),
        "clutter": data.draw(st.floats(0.0, 0.2)),
    }
    assert_sound_or_no_room("city", seed, params)


@SETTINGS
@given(st.data(), seed, radius, resolution, side, side)
def test_cave_maps_are_sound(data, seed, r, res, w, h):
    params = {
        **frame(w, h, res, r),
        "fill": data.draw(st.floats(0.3, 0.6)),
        "smoothing": data.draw(st.integers(0, 8)),
        "feature_m": data.draw(st.floats(res, 3.0)),
        "passage_m": data.draw(wider_than(r, 3.0)),
        "min_cavern_m2": data.draw(st.floats(0.0, 20.0)),
    }
    assert_sound_or_no_room("cave", seed, params)


def test_doors_and_corridors_let_the_robot_through_for_every_radius():
    # A robot as wide as the passages allow: the map stays one component, rooms reachable.
    for r in (0.25, 0.35, 0.45, 0.6):
        made = generate(
            "office", 2, {"robot_radius_m": r, "door_m": 2 * r + 0.01, "corridor_m": 2 * r + 0.5}
        )
        assert_sound(made)
        doors = [b for b in made.regions if (b[1] - b[0]) * (b[3] - b[2]) < 40]
        assert doors


# ---------------------------------------------------------------------- bad parameters
@pytest.mark.parametrize(
    ("kind", "params", "needle"),
    [
        ("office", {"clutter": 0.9}, "clutter"),
        ("office", {"rooms": 0}, "rooms"),
        ("office", {"rooms": 2.5}, "rooms"),
        ("office", {"door_m": 0.3}, "wider than the robot"),
        ("office", {"corridor_m": 0.8, "robot_radius_m": 0.5}, "corridor_m"),
        ("office", {"windows": 3}, "unknown parameter 'windows'"),
        ("office", {"rooms": 400, "width_m": 20.0, "height_m": 20.0}, "at most"),
        ("office", {"width_m": 2.0}, "width_m"),
        ("office", {"width_m": 900.0, "resolution_m": 0.05}, "at most 4096"),
        ("warehouse", {"aisle_m": 0.2}, "aisle_m"),
        ("warehouse", {"margin_m": 9.0, "width_m": 16.0, "height_m": 12.0}, "no room"),
        ("city", {"street_m": -1.0}, "street_m"),
        ("city", {"park_share": 1.5}, "park_share"),
        ("cave", {"fill": 0.9}, "fill"),
        ("cave", {"feature_m": 0.1}, "feature_m"),
        ("cave", {"smoothing": -1}, "smoothing"),
        ("volcano", {}, "volcano"),
    ],
)
def test_out_of_range_parameters_are_one_clear_line(kind, params, needle):
    with pytest.raises(SearchtrackError) as info:
        generate(kind, 0, params)
    message = str(info.value)
    assert needle in message and "\n" not in message, message


def test_parameters_are_completed_and_labels_are_short():
    full = generator_params("office", {"rooms": 8})
    assert full["rooms"] == 8 and full["corridor_m"] == 2.0 and full["resolution_m"] == 0.4
    assert generated_label("office", 7) == "office-7"
    assert generated_label("office", 7, {"rooms": 16}) == "office-7"  # the default, spelled
    other = generated_label("office", 7, {"rooms": 8})
    assert other.startswith("office-7-") and other == generated_label("office", 7, full)
    assert generate("office", 7, {"rooms": 8}).map.name == other


# ---------------------------------------------------------------------- pieces
def test_keeps_connected_refuses_a_box_that_cuts_or_closes_in():
    occ = np.ones((20, 40), dtype=bool)
    occ[8:12, 1:39] = False  # a corridor 4 cells wide
    occ[2:18, 18:22] = False  # crossed by another
    assert keeps_connected(occ, (8, 12, 5, 7), 0.4, 0.2) is False  # blocks the corridor
    assert keeps_connected(occ, (8, 10, 5, 7), 0.4, 0.2) is True  # leaves half of it
    assert keeps_connected(occ, (8, 12, 30, 32), 0.4, 0.0) is False
    # Half a corridor is too narrow for a robot of 0.45 m (2 cells of 0.4 m).
    assert keeps_connected(occ, (8, 10, 5, 7), 0.4, 0.45) is False
    # A box that closes in a pocket against the corridor's end wall.
    assert keeps_connected(occ, (8, 12, 36, 37), 0.4, 0.0) is False


def test_free_components_are_the_planners_components():
    for made in (generate("cave", 1), generate("office", 3, {"clutter": 0.3})):
        for r in (0.2, 0.35, 0.5):
            labels = free_components(made.map, r)
            planner = GridPlanner(made.map, r)
            cells = planner.node_cells
            main = labels[cells[:, 0], cells[:, 1]] == 0
            assert np.array_equal(main, planner.in_main)
            assert ((labels >= 0) == ~made.map.inflated(r)).all()


@pytest.mark.parametrize("cells", [1, 2, 3, 5, 8])
def test_mean_corridor_width_is_exact_for_a_straight_corridor(cells):
    occ = np.ones((30, 200), dtype=bool)
    occ[10 : 10 + cells, 5:195] = False
    width = mean_corridor_width(OccupancyMap(occ, 0.4))
    # Exact along the corridor; its two square ends are a few per cent narrower.
    assert width == pytest.approx(cells * 0.4, rel=0.03)
    assert width <= cells * 0.4 + 1e-9


def test_map_stats_of_a_generated_map():
    made = generate("office", 7)
    stats = map_stats(made.map, 0.2)
    res2 = made.map.resolution_m**2
    assert stats.free_area_m2 == pytest.approx((~made.map.occupied).sum() * res2)
    assert stats.obstacle_share == pytest.approx(made.map.obstacle_fraction)
    assert stats.components == 1
    assert stats.reachable_area_m2 == pytest.approx(stats.free_area_m2)
    # Rooms several metres across, corridors of 2 m, furniture: between the two.
    assert 2.0 < stats.mean_corridor_width_m < 8.0
    assert made.features["rooms"] == 16


# ---------------------------------------------------------------------- scenarios and files
def test_a_scenario_rebuilds_its_generated_map_and_repeats_through_its_toml():
    import tomllib

    from searchtrack.sim.world import scenario_map

    sc = Scenario.build(
        {"map": {"generator": "office", "generator_seed": 7, "params": {"rooms": 8}}}
    )
    assert sc.map.params is not None and sc.map.params["corridor_m"] == 2.0  # completed
    assert Scenario.build(tomllib.loads(sc.to_toml())) == sc
    grid = scenario_map(sc)
    assert grid is generated_map("office", 7, {"rooms": 8})  # built once per process
    assert grid.fingerprint() == generate("office", 7, {"rooms": 8}).map.fingerprint()
    assert sc.map.label == grid.name
    assert Scenario.build({"map": {"generator": "cave"}}).map.label == "cave-0"


@pytest.mark.parametrize(
    ("section", "needle"),
    [
        ({"generator": "office", "params": {"roms": 3}}, "params: unknown parameter 'roms'"),
        ({"generator": "office", "params": {"clutter": 2}}, "params.clutter"),
        ({"generator": "ofice"}, "unknown map generator 'ofice'"),
        ({"generator": "office", "env": "open"}, "give one of"),
        ({"generator": "office", "resolution_m": 0.2}, "params.resolution_m"),
        ({"generator_seed": 3}, "set map.generator"),
        ({"env": "open", "params": {"rooms": 3}}, "set map.generator"),
    ],
)
def test_bad_generated_map_sections_are_refused(section, needle):
    with pytest.raises(ConfigError, match=r"s\.toml") as info:
        Scenario.build({"map": section}, "s.toml")
    assert needle in str(info.value)


def test_a_robot_larger_than_the_map_was_made_for_is_refused():
    with pytest.raises(ConfigError, match="robot_radius_m"):
        Scenario.build({"map": {"generator": "office"}, "agents": {"radius_m": 0.3}})
    sc = Scenario.build(
        {
            "map": {"generator": "office", "params": {"robot_radius_m": 0.3}},
            "agents": {"radius_m": 0.3},
        }
    )
    assert sc.agents.radius_m == 0.3


def test_a_generated_map_too_small_for_the_team_is_refused():
    from searchtrack.sim.engine import Mission

    tiny = {"generator": "office", "params": {"width_m": 8.0, "height_m": 8.0, "rooms": 1}}
    sc = Scenario.build({"map": tiny, "agents": {"count": 200}, "targets": {"count": 5}})
    with pytest.raises(ConfigError, match="do not fit in the free space"):
        Mission(sc).reset(seed=0)


def test_written_maps_load_back_to_the_same_grid(tmp_path):
    from searchtrack.world.loaders import load_map
    from searchtrack.world.writers import save_movingai, save_ros

    grid = generate("city", 2, {"resolution_m": 0.25, "width_m": 30.0, "height_m": 20.0}).map
    assert load_map(save_movingai(grid, tmp_path / "c.map"), 0.25).fingerprint() == (
        grid.fingerprint()
    )
    yaml, pgm = save_ros(grid, tmp_path / "c.yaml")
    assert pgm.read_bytes().startswith(b"P5")
    assert load_map(yaml).fingerprint() == grid.fingerprint()


def test_the_disk_cache_keys_generated_maps_by_their_grid():
    from searchtrack.world.cache import entry_name

    a, b = generate("warehouse", 4).map, generate("warehouse", 4).map
    renamed = OccupancyMap(a.occupied.copy(), a.resolution_m, name="elsewhere")
    names = {entry_name("planner", m, {"radius_m": 0.2}) for m in (a, b, renamed)}
    assert len(names) == 1
    assert entry_name("planner", generate("warehouse", 5).map, {"radius_m": 0.2}) not in names
