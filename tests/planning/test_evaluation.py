"""Shared pieces of the baselines: which track to follow, where to aim, how to get there."""

import numpy as np
import pytest

from searchtrack.methods.base import Track
from searchtrack.planning.evaluation import (
    approach_velocity,
    lead_point,
    path_toward,
    pick_track,
)
from searchtrack.world.builtin import load_env
from searchtrack.world.planner import path_length, planner_for


def track(label: int, xy, v=(0.0, 0.0), var: float = 1.0) -> Track:
    return Track(label, np.array([*xy, *v], dtype=float), np.eye(4) * var)


def test_pick_track_keeps_the_current_one_else_the_closest_to_clearing():
    tracks = [track(0, (1, 1), var=4.0), track(1, (2, 2), var=1.0), track(2, (3, 3), var=0.5)]
    # The current target is kept while usable, even when another is more certain.
    assert pick_track(tracks, frozenset(), 0, 300.0).label == 0
    # Otherwise the smallest trace; cleared ones and lost ones (trace above the limit) are skipped.
    assert pick_track(tracks, frozenset(), None, 300.0).label == 2
    assert pick_track(tracks, frozenset({2}), 2, 300.0).label == 1
    assert pick_track(tracks, frozenset(), 0, 3.0).label == 2  # 0's trace 8 > 3: lost
    assert pick_track(tracks, frozenset({0, 1, 2}), None, 300.0) is None
    assert pick_track([], frozenset(), None, 300.0) is None


@pytest.fixture(scope="module")
def city():
    return planner_for(load_env("city2"), 0.2)


def test_lead_point_is_the_prediction_or_the_position_when_that_is_blocked(city):
    nodes = city.node_xy[city.main_nodes]
    here, there = nodes[0], nodes[len(nodes) // 2]
    tr = track(0, here, v=tuple((there - here) / 2.0))
    np.testing.assert_array_equal(lead_point(city, tr, 2.0), here + tr.x[2:] * 2.0)
    # Aimed into an obstacle: the position now.
    rng = np.random.default_rng(1)
    x0, x1, y0, y1 = city.map.extent_m
    while True:
        wall = rng.uniform([x0, y0], [x1, y1])
        if not city.is_free(wall[None])[0]:
            break
    tr = track(0, here, v=tuple(wall - here))
    np.testing.assert_array_equal(lead_point(city, tr, 1.0), here)


def test_lead_point_with_a_speed_bound_leads_by_the_capped_velocity_only(city):
    nodes = city.node_xy[city.main_nodes]
    here = nodes[0]
    # A noisy estimate: 3 m/s where targets move at most 0.2 m/s; free space either way.
    free = [
        d
        for d in ((1, 0), (0, 1), (-1, 0), (0, -1))
        if city.is_free((here + 0.3 * np.array(d))[None])[0]
    ]
    assert free
    tr = track(0, here, v=(3.0 * free[0][0], 3.0 * free[0][1]))
    v = tr.x[2:]
    got = lead_point(city, tr, 1.5, max_speed_mps=0.2)
    np.testing.assert_allclose(got, here + v / np.hypot(*v) * 0.2 * 1.5)
    # A velocity within the bound is left as it is.
    slow = track(0, here, v=tuple(v / np.hypot(*v) * 0.1))
    np.testing.assert_array_equal(
        lead_point(city, slow, 1.5, max_speed_mps=0.2), lead_point(city, slow, 1.5)
    )


def blocked_pairs(city, seed: int, jitter_m: float = 0.0, tries: int = 200):
    """Seeded pairs of main planner nodes (the first moved by up to ``jitter_m``, as an agent off
    its cell centre is) whose straight line is blocked: the case for a grid path."""
    nodes = city.node_xy[city.main_nodes]
    rng = np.random.default_rng(seed)
    for _ in range(tries):
        a, b = nodes[rng.integers(len(nodes), size=2)]
        if jitter_m:
            a = a + rng.uniform(-jitter_m, jitter_m, size=2)
        if city.is_free(a[None])[0] and not city.segment_free(a[None], b[None])[0]:
            yield a, b


def test_path_toward_goes_round_obstacles_within_its_detour_limit(city):
    checked = 0
    for a, b in blocked_pairs(city, 0):
        path = path_toward(city, a, b)
        straight = float(np.hypot(*(b - a)))
        if len(path):
            np.testing.assert_array_equal(path[0], a)
            assert np.hypot(*(path[-1] - b)) <= city.map.resolution_m
            assert path_length(path) <= 3.0 * straight + 10.0 + 2 * city.map.resolution_m
            assert city.segment_free(path[:-1], path[1:]).all()
            checked += 1
        assert approach_velocity(city, a, b, 1.0, 0.5, 0.2) is None
    assert checked > 10


def test_a_shortcut_path_leaves_out_the_start_cells_centre_and_stays_in_free_space(city):
    shortened = 0
    for a, b in blocked_pairs(city, 3, jitter_m=0.09):
        plain, short = path_toward(city, a, b, shortcut=False), path_toward(city, a, b)
        if not len(plain):
            assert not len(short)
            continue
        np.testing.assert_array_equal(short[0], a)
        np.testing.assert_array_equal(short[-1], plain[-1])
        # The shortcut path is the plain one from some waypoint on, reached in a straight line.
        tail = plain[len(plain) - len(short) + 1 :]
        np.testing.assert_array_equal(short[1:], tail)
        assert city.segment_free(short[:-1], short[1:]).all()
        assert path_length(short) <= path_length(plain) + 1e-9
        # The plain path goes first to the centre of the agent's own cell; a shortcut skips it.
        np.testing.assert_array_equal(plain[1], city.node_xy[city.node_at(a)])
        if len(short) < len(plain):
            shortened += 1
            assert not np.array_equal(short[1], plain[1])
        else:
            np.testing.assert_array_equal(short, plain)  # no waypoint in line of free space
    assert shortened > 10


def test_regains_equal_a_full_re_evaluation_after_assume_seen():
    """Only candidates that see a changed cell are evaluated again; the others' J_explore
    cannot change, so the result is the full re-evaluation's, bit for bit."""
    from searchtrack.belief.search_grid import BeliefArrays
    from searchtrack.planning.evaluation import ExploreEvaluator
    from searchtrack.sensing.sensor import TeamParams
    from searchtrack.world.planner import cell_graph_for
    from searchtrack.world.visibility import geometry_for

    grid_map = load_env("city2")
    geo = geometry_for(grid_map, 1.0, 8.0, True)
    graph = cell_graph_for(planner_for(grid_map, 0.2), geo)
    team = TeamParams(np.array([5.0, 8.0]), np.array([0.1, 0.2]), np.ones(2), 0.05, 0.0, 1.0)
    ev = ExploreEvaluator(geo, graph, team, (0.1, 0.9))
    rng = np.random.default_rng(7)
    p = np.where(rng.random(geo.n_cells) < 0.4, 0.1 + 0.3 * rng.random(geo.n_cells), 0.5)
    belief = BeliefArrays(p, 10.0 * rng.random(geo.n_cells), 1.0 / 90.0, np.inf)
    goals = rng.choice(geo.n_cells, 40, replace=False)
    pose = geo.cell_xy[goals[0]]
    paths = [ev.paths(a, belief, pose, goals, 12.0) for a in (0, 1)]
    assert all(gp is not None for gp in paths)
    cells, _ = paths[0].samples(int(np.argmax(paths[0].explore)))
    changed = np.zeros(geo.n_cells, dtype=bool)
    changed[ev.assume_seen(0, belief, cells, 12.0)] = True
    assert 0 < changed.sum() < geo.n_cells
    gp = paths[1]
    full = ev.gains(1, belief, gp.cells, gp.times, gp.ptr)
    part = ev.regains(1, belief, gp, gp.explore, changed)
    np.testing.assert_array_equal(part, full)
    assert not np.array_equal(full, gp.explore)  # something did change


def test_cells_seen_is_the_union_of_the_footprints():
    from searchtrack.planning.information import cells_seen
    from searchtrack.world.visibility import geometry_for

    geo = geometry_for(load_env("city2"), 1.0, 8.0, True)
    rng = np.random.default_rng(11)
    cut = geo.fp_ptr[1:] - geo.fp_ptr[:-1]
    cut = np.minimum(cut, rng.integers(0, cut.max() + 1, size=cut.size))  # varied ranges
    stamp, epoch = np.zeros(geo.n_cells, dtype=np.int64), 0
    for size in (1, 3, 16, 40, 16):  # the stamp reused from call to call
        cells = rng.integers(geo.n_cells, size=size)
        cells[-1] = cells[0]  # a repeat
        want = np.unique(
            np.concatenate([geo.fp_cells[geo.fp_ptr[c] : geo.fp_ptr[c] + cut[c]] for c in cells])
        )
        got, new_epoch = cells_seen(geo.fp_ptr, geo.fp_cells, cut, cells, stamp, epoch)
        np.testing.assert_array_equal(got, want)
        assert got.dtype == want.dtype and new_epoch == epoch + 1
        epoch = new_epoch
    empty = np.zeros(geo.n_cells, dtype=np.int64)
    got, _ = cells_seen(geo.fp_ptr, geo.fp_cells, empty, np.array([0, 5]), stamp, epoch)
    assert got.size == 0
