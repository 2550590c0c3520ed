"""The coverage geometry and the two baselines built on forces and coverage (SPEC 10.4-10.5)."""

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from searchtrack import Scenario
from searchtrack.methods.exhaustive import ExhaustiveMethod
from searchtrack.methods.swarm import (
    PositionReport,
    PositionTable,
)
from searchtrack.planning.coverage import (
    coverage_path,
    lawnmower_lanes,
    sample_polyline,
    sweep,
    voronoi_partition,
)
from searchtrack.sim.engine import Mission
from searchtrack.world.builtin import load_env
from searchtrack.world.planner import planner_for
from searchtrack.world.visibility import geometry_for
from tests.helpers import record_messages


def _starts(planner, n, seed):
    return planner.sample_free(np.random.default_rng(seed), n, 1.0)


@pytest.fixture(scope="module")
def city():
    planner = planner_for(load_env("city2"), 0.2)
    return planner, geometry_for(planner.map, 1.0, 8.0, True)


def test_voronoi_cells_cover_the_free_space_without_overlap(city):
    planner, _ = city
    starts = _starts(planner, 4, seed=5)
    owner = voronoi_partition(planner, starts)
    # The main component of the grid graph (``planner.in_main`` is 8-connected on the raw grid
    # and holds a few nodes reachable only by corner cutting, which the graph forbids).
    _, label = connected_components(planner.graph, directed=False)
    in_main = label == label[planner.node_at(starts[0])]
    main = np.flatnonzero(in_main)
    # Every free node of the main component has exactly one owner, one of the agents.
    assert owner.shape == (planner.n_nodes,)
    assert np.all((owner[main] >= 0) & (owner[main] < 4))
    assert np.all(owner[~in_main] == -1)
    assert set(np.unique(owner[main])) == {0, 1, 2, 3}
    # The owner is the geodesically nearest start (up to ties).
    dist = np.stack([planner.distances(planner.node_at(s)) for s in starts])
    mine = dist[owner[main], main]
    assert np.all(mine <= dist[:, main].min(axis=0) + 1e-9)
    # Each cell is connected on the grid.
    for a in range(4):
        nodes = np.flatnonzero(owner == a)
        sub = planner.graph[nodes][:, nodes]
        assert connected_components(sub, directed=False)[0] == 1


def test_lanes_run_along_the_longer_axis_and_sweep_back_and_forth():
    planner = planner_for(load_env("open"), 0.2)
    xy = planner.node_xy
    box = (xy[:, 0] >= 10) & (xy[:, 0] <= 40) & (xy[:, 1] >= 5) & (xy[:, 1] <= 17)  # 30 x 12 m
    lanes = lawnmower_lanes(planner, np.flatnonzero(box), spacing_m=5.0)
    assert len(lanes) == 3  # ceil(12 / 5)
    ys = [lane[0][0, 1] for lane in lanes]
    for lane in lanes:
        assert len(lane) == 1
        (run,) = lane
        assert run[0, 1] == run[1, 1]  # along x, the longer side
        assert run[0, 0] < 10.5 and run[1, 0] > 39.5
    gaps = np.diff(ys)
    assert np.all(gaps <= 5.0) and ys[0] - 5.0 <= 2.5 and 17.0 - ys[-1] <= 2.5
    runs = sweep(lanes)
    assert runs[0][0, 0] < runs[0][1, 0] and runs[1][0, 0] > runs[1][1, 0]  # back and forth
    assert sweep(lanes, reverse=True, flip=True)[0][0, 1] == ys[-1]


@pytest.mark.parametrize("env", ["open", "city2"])
def test_lawnmower_path_covers_its_cell_in_free_space(env, city):
    planner = planner_for(load_env(env), 0.2)
    geometry = city[1] if env == "city2" else None
    starts = _starts(planner, 3, seed=2)
    owner = voronoi_partition(planner, starts)
    for a, range_m in enumerate((5.0, 6.5, 8.0)):
        nodes = np.flatnonzero(owner == a)
        path = coverage_path(planner, nodes, 1.5 * range_m, range_m, starts[a], geometry)
        np.testing.assert_array_equal(path[0], starts[a])
        samples = sample_polyline(path, 0.1)
        # Every free node of the cell is within the sensor range of some point of the path ...
        d, _ = cKDTree(samples).query(planner.node_xy[nodes])
        assert d.max() <= range_m
        # ... and the path keeps to free space.
        assert planner.is_free(samples).all()
        assert planner.segment_free(path[:-1], path[1:]).all()


def _recorded(mission: Mission) -> list:
    """Step the mission, keeping each step's time, agents' modes, tour progress and poses."""
    log = []
    while not mission.done:
        t, pose = mission.t, np.array([v.pose for v in mission.views])
        mission.step()
        agents = mission.agents
        log.append((t, [ag.mode for ag in agents], np.array([ag.done_m for ag in agents]), pose))
    return log


def test_exhaustive_resumes_its_tour_where_it_left_after_a_clear():
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 2},
            "targets": {"count": 2},
            "cap_s": 160.0,
            "seed": 3,  # agent 1 meets a target 40 m into its tour, at about 100 s
        }
    )
    mission = Mission(sc, ExhaustiveMethod())
    log = _recorded(mission)
    r = mission.result()
    modes = np.array([row[1] for row in log])
    done = np.array([row[2] for row in log])
    pose = np.array([row[3] for row in log])
    a = 1
    track = modes[:, a] == "track"
    first = int(np.flatnonzero(track)[0])
    last = first + int(np.flatnonzero(~track[first:])[0]) - 1  # last step of the spell
    t_resume = log[last + 1][0]
    assert np.nanmin(np.abs(r.clear_s - t_resume)) < 1e-9  # the spell ended with a clear
    left = done[first, a]
    assert left > 20.0  # it was well into its tour ...
    np.testing.assert_array_equal(done[first : last + 2, a], left)  # ... kept while tracking
    # Back on its tour where it left it (the tour point at arc length ``left``) ...
    tour, arc = mission.agents[a].tour, mission.agents[a].arc
    j = int(np.searchsorted(arc, left, side="right")) - 1
    p = tour[j] + (left - arc[j]) / (arc[j + 1] - arc[j]) * (tour[j + 1] - tour[j])
    back = last + 1 + int(np.flatnonzero(done[last + 1 :, a] > left)[0])
    assert np.hypot(*(pose[back, a] - p)) <= 1.5
    # ... and on along it, never starting over.
    assert done[-1, a] > left + 10.0
    assert np.all(np.diff(done[last:, a]) >= 0.0)


def test_swarm_spreads_out_but_stays_a_group():
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 4},
            "targets": {"count": 5},
            "cap_s": 60.0,
            "seed": 3,
            "method": {"name": "swarm"},
        }
    )
    r = Mission(sc).run()
    assert r.times[-1] == pytest.approx(60.0)
    xy = r.agent_xy[-1]
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))[np.triu_indices(4, 1)]
    assert d.min() >= 2.0  # spacing kept
    assert d.max() <= 40.0  # not scattered over the whole map
    assert np.ptp(xy, axis=0).max() >= 8.0  # not all in one spot
    assert r.metrics["mean_distance_m"] >= 15.0  # they move


def test_swarm_does_not_get_stuck_on_a_city_map():
    sc = Scenario.build(
        {
            "map": {"env": "city2"},
            "agents": {"count": 4},
            "targets": {"count": 5},
            "cap_s": 90.0,
            "seed": 1,
            "method": {"name": "swarm"},
        }
    )
    mission = Mission(sc)
    r = mission.run()
    assert mission.planner.is_free(r.agent_xy.reshape(-1, 2)).all()
    # Over every 20 s window each agent gets at least a metre away from where it was.
    w = round(20.0 / sc.dt_s)
    win = np.lib.stride_tricks.sliding_window_view(r.agent_xy, w, axis=0)  # (T-w+1, n, 2, w)
    reach = np.hypot(*(win - win[..., :1]).transpose(2, 0, 1, 3)).max(axis=-1)
    assert reach.min() >= 1.0


def _swarm_scenario(**extra):
    spec = {
        "map": {"env": "open"},
        "agents": {"count": 3},
        "targets": {"count": 2},
        "cap_s": 30.0,
        "seed": 3,
        "method": {"name": "swarm"},
    }
    spec.update(extra)
    return Scenario.build(spec)


def test_swarm_relays_positions_through_hq():
    """At every HQ tick each agent reports its pose and last commanded velocity, and HQ sends
    the table of them back to everyone the same step; no table between ticks."""
    mission = Mission(_swarm_scenario())
    record_messages(mission)
    hq, agents, n = mission.hq, mission.agents, 3
    ticks = 0
    while not mission.done:
        views = mission.views
        last_v = [pol.last_v.copy() for pol in agents]
        due = views[0].hq_due
        mission.step()
        if not due:
            assert all(pol.log[-1][1] == [] for pol in agents)
            continue
        ticks += 1
        t, inbox, out = hq.ticks[-1]
        assert t == views[0].t
        assert sorted(m.sender for m in inbox) == list(range(n))
        for m in inbox:
            assert isinstance(m, PositionReport)
            np.testing.assert_array_equal(m.pose, views[m.sender].pose)
            np.testing.assert_array_equal(m.velocity, last_v[m.sender])
        assert [m.receiver for m in out] == list(range(n))
        for pol in agents:
            (table,) = pol.log[-1][1]
            assert isinstance(table, PositionTable) and table.t == t
            for m in inbox:
                np.testing.assert_array_equal(table.positions[m.sender], m.pose)
                np.testing.assert_array_equal(table.velocities[m.sender], m.velocity)
            np.testing.assert_array_equal(pol.known[0], table.positions)  # now in use
    assert ticks == len(hq.ticks) > 10


def test_swarm_runs_blind_when_every_message_is_lost():
    mission = Mission(_swarm_scenario(comm={"loss_prob": 1.0}))
    record_messages(mission)
    r = mission.run()
    assert r.metrics["steps"] == 150  # ran to the cap
    hq = mission.hq
    assert len(hq.ticks) > 10
    assert all(inbox == [] for _, inbox, _ in hq.ticks)  # no report reached HQ
    assert all(len(out) == 3 for _, _, out in hq.ticks)  # it sent its (stale) table anyway
    for pol in mission.agents:
        assert len(pol.log) == 150
        assert all(tables == [] for _, tables, _ in pol.log)  # no table reached an agent
        pos, vel, t = pol.known  # the launch positions, never updated
        np.testing.assert_array_equal(pos, mission.ctx.start)
        assert not vel.any() and t == 0.0
    assert r.comm["by_kind"]["position-report"][1] == 0
    assert r.comm["by_kind"]["position-table"][1] == 0
    assert r.metrics["mean_distance_m"] > 5.0  # the agents still moved on their own forces


def test_nearest_tour_segment_equals_the_array_expressions_bit_for_bit():
    from searchtrack.methods.exhaustive import _nearest_on_segments

    rng = np.random.default_rng(0)
    for trial in range(2000):
        tour = np.cumsum(rng.normal(size=(int(rng.integers(2, 30)), 2)), axis=0)
        if trial % 7 == 0 and len(tour) > 5:
            tour[3:5] = tour[2]  # zero-length segments
        pose = rng.normal(size=2) * 3
        if trial % 11 == 0:  # ties
            tour, pose = np.round(tour), np.round(pose)
        lo = int(rng.integers(0, len(tour) - 1))
        hi = int(rng.integers(lo + 2, len(tour) + 1))
        a0, b0 = tour[lo : hi - 1], tour[lo + 1 : hi]
        d = b0 - a0
        seg = np.hypot(d[:, 0], d[:, 1])
        f = np.clip(((pose - a0) * d).sum(axis=1) / np.maximum(seg, 1e-12) ** 2, 0.0, 1.0)
        gap = np.hypot(*(a0 + f[:, None] * d - pose).T)
        i = int(np.argmin(gap))
        got = _nearest_on_segments(tour, lo, hi, float(pose[0]), float(pose[1]))
        assert got == (i, f[i], seg[i], gap[i])
