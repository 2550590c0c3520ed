"""The information/frontier baselines ``random``, ``independent`` and ``central-kf`` (SPEC 10).

Each is checked at mission level for the mechanism that defines its class: random frontier goals
of the agent's own belief, no exchange at all between independent agents, a static belief and an
explore-only team utility at HQ for central-kf; and, for all three, completion, determinism and
collision-free motion.
"""

import numpy as np
import pytest

from searchtrack import Scenario
from searchtrack.errors import ConfigError
from searchtrack.methods import make_method, method_names
from searchtrack.methods.central_kf import CentralKFMethod
from searchtrack.methods.independent import IndependentMethod
from searchtrack.methods.random_frontier import RandomFrontierMethod
from searchtrack.planning.evaluation import BeliefArrays, ExploreEvaluator
from searchtrack.planning.frontiers import frontier_mask
from searchtrack.sim.engine import Mission
from searchtrack.world.visibility import segments_clear
from tests.helpers import without_wall

NAMES = ["random", "independent", "central-kf"]
CLASSES = {
    "random": RandomFrontierMethod,
    "independent": IndependentMethod,
    "central-kf": CentralKFMethod,
}
#: A seed on which every baseline completes the small open mission.
OPEN_SEED = 2


def scenario(env="open", agents=2, targets=2, cap_s=300.0, seed=OPEN_SEED, name="random", **extra):
    spec = {
        "map": {"env": env},
        "agents": {"count": agents},
        "targets": {"count": targets},
        "cap_s": cap_s,
        "seed": seed,
        "method": {"name": name},
    }
    spec.update(extra)
    return Scenario.build(spec)


def wrap_act(method, check):
    """Call ``check(view, cmds)`` after every decision of ``method``."""
    act = method.act

    def wrapped(view):
        cmds = act(view)
        check(view, cmds)
        return cmds

    method.act = wrapped


# ---------------------------------------------------------------------------- registry


def test_registered_with_the_documented_class_attributes():
    for name in NAMES:
        assert name in method_names()
        m = make_method(name)
        assert type(m) is CLASSES[name] and m.name == name
    assert IndependentMethod.sharing is False
    assert RandomFrontierMethod.sharing is True and CentralKFMethod.sharing is True
    assert CentralKFMethod.time_varying is False
    assert RandomFrontierMethod.time_varying is None and IndependentMethod.time_varying is None
    with pytest.raises(ConfigError, match="nope"):
        make_method("central-kf", {"nope": 1})
    assert make_method("independent", {"lead_s": 0.5}).params.lead_s == 0.5


@pytest.mark.parametrize("name", NAMES)
def test_completes_a_small_open_mission(name):
    r = Mission(scenario(name=name)).run(record=False)
    assert r.metrics["completed"], r.metrics
    assert r.metrics["mission_time_s"] < 300.0


# ---------------------------------------------------------------------------- random


def test_random_goals_are_random_frontier_cells_of_the_own_belief():
    mission = Mission(scenario(agents=3, cap_s=80.0, name="random"))
    meth = mission.method
    seen = [0]
    nearest = []

    def check(view, cmds):
        for t, a, goal in meth.goal_log[seen[0] :]:
            assert t == view.t
            p = view.belief(a).search()
            assert frontier_mask(p, mission.geometry.neighbours, meth.u)[goal]
            assert a in cmds.paths
            assert np.allclose(cmds.paths[a][-1], mission.geometry.cell_xy[goal])
            # Was it the nearest frontier cell? (a random walk should rarely pick it)
            front = np.flatnonzero(frontier_mask(p, mission.geometry.neighbours, meth.u))
            d = np.hypot(*(mission.geometry.cell_xy[front] - view.pose[a]).T)
            nearest.append(goal == front[np.argmin(d)])
        seen[0] = len(meth.goal_log)

    mission.method.reset = _after(mission.method.reset, lambda: wrap_act(meth, check))
    mission.run(record=False)
    assert len(meth.goal_log) >= 6
    assert np.mean(nearest) < 0.5
    # Draws depend on the method's stream: another method seed gives other goals.
    other = Mission(
        scenario(agents=3, cap_s=80.0, name="random", seed=OPEN_SEED + 1, positions_seed=OPEN_SEED)
    )
    other.run(record=False)
    assert [g for *_, g in other.method.goal_log[:6]] != [g for *_, g in meth.goal_log[:6]]


def test_random_tracker_heads_for_the_last_measured_position_not_a_prediction():
    mission = Mission(scenario(name="random"))
    meth = mission.method
    checked = [0]

    def check(view, cmds):
        for a, v in cmds.velocities.items():
            label = meth.target[a]
            if label is None or not np.any(v):
                continue
            t_meas, spot = meth.last_known[a][label]
            slot = view.perception.tracks.slot_of[label]
            assert view.perception.tracks.t_update[a, slot] == t_meas
            d = spot - view.pose[a]
            assert np.allclose(v / np.hypot(*v), d / np.hypot(*d), atol=1e-9)
            checked[0] += 1

    mission.method.reset = _after(mission.method.reset, lambda: wrap_act(meth, check))
    r = mission.run(record=False)
    assert r.metrics["completed"]
    assert checked[0] > 10


def _after(fn, then):
    def wrapped(*args, **kwargs):
        out = fn(*args, **kwargs)
        then()
        return out

    return wrapped


# ---------------------------------------------------------------------------- independent


def test_independent_agents_exchange_nothing():
    mission = Mission(scenario(cap_s=60.0, name="independent", targets=3))
    synced = []

    def check(view, cmds):
        synced.append(bool(view.synced.any()))
        for a in range(view.n_agents):
            assert len(view.belief(a).hypotheses()) == 0  # reports never reach an agent
            assert view.belief(a).team_tracks() == []

    mission.method.reset = _after(mission.method.reset, lambda: wrap_act(mission.method, check))
    mission.run(record=False)
    p = mission.perception
    assert mission.channel.sent == 0
    assert not any(synced)
    hq = p.hq
    assert np.all(p.grid.p_last[hq] == 0.5) and np.all(p.grid.t_last[hq] == 0.0)
    seen = p.grid.t_last[: p.n] > 0
    assert seen.any(axis=1).all()
    # Each agent knows only what it saw itself: its beliefs differ from the other's, and cells
    # only the other has seen are still at the prior in its own belief.
    assert not np.array_equal(p.grid.p_last[0], p.grid.p_last[1])
    only_other = seen[1] & ~seen[0]
    assert only_other.any()
    assert np.all(p.grid.p_last[0, only_other] == 0.5)


def test_independent_tracker_follows_the_constant_velocity_prediction():
    mission = Mission(scenario(name="independent"))
    meth = mission.method
    lead = meth.params.lead_s
    checked = [0]

    def check(view, cmds):
        for a, v in cmds.velocities.items():
            if meth.target[a] is None or not np.any(v):
                continue
            tr = {t.label: t for t in view.belief(a).tracks()}[meth.target[a]]
            d = tr.position + tr.x[2:] * lead - view.pose[a]
            assert np.allclose(v / np.hypot(*v), d / np.hypot(*d), atol=1e-9)
            checked[0] += 1

    mission.method.reset = _after(mission.method.reset, lambda: wrap_act(meth, check))
    assert mission.run(record=False).metrics["completed"]
    assert checked[0] > 10


# ---------------------------------------------------------------------------- central-kf


def test_central_kf_belief_never_relaxes():
    snap = {}

    def run(name):
        mission = Mission(scenario(name=name, cap_s=120.0, targets=3))

        def check(view, cmds):
            if view.step == 100:  # t = 20 s
                g = view.perception.grid
                snap[name] = (g.values(g.n_rows - 1, view.t), g.t_last[g.n_rows - 1].copy())

        mission.method.reset = _after(mission.method.reset, lambda: wrap_act(mission.method, check))
        r = mission.run(record=False)
        g = mission.perception.grid
        p_then, t_then = snap[name]
        same = (g.t_last[g.n_rows - 1] == t_then) & (t_then > 0)  # seen by then, not since
        p_now = g.values(g.n_rows - 1, r.metrics["sim_time_s"])
        return g, same, p_then, p_now

    g, same, p_then, p_now = run("central-kf")
    assert g.rate_per_s == 0.0
    assert (p_then[same] < 0.4).sum() > 20  # explored cells among them
    assert np.array_equal(p_now[same], p_then[same])
    # The same check on a time-varying method shows what it rules out.
    g, same, p_then, p_now = run("nearest-frontier")
    assert g.rate_per_s > 0.0 and same.any()
    assert np.all(p_now[same] > p_then[same])


def test_central_kf_search_ignores_third_party_reports():
    """w = 1 in search: third-party reports, which feed J_exploit in the proposed method, change
    nothing in HQ's assignments or the team's motion."""

    def run(reporters):
        sc = scenario(
            name="central-kf",
            agents=3,
            cap_s=60.0,
            seed=4,
            reporters={"count": reporters, "mean_period_s": 2.0},
        )
        mission = Mission(sc)
        return mission, mission.run()

    m0, r0 = run(0)
    m1, r1 = run(4)
    assert len(m1.reports) > 20 and len(m0.reports) == 0
    assert np.isfinite(r0.first_detection_s).any()  # tracking happened too
    assert np.array_equal(r0.agent_xy, r1.agent_xy)
    assert m0.method.assign_log == m1.method.assign_log
    assert sum(len(w) for _, w in m0.method.assign_log) > 50


def test_central_kf_first_assignment_maximises_explore_minus_travel():
    mission = Mission(scenario(name="central-kf", agents=3, cap_s=3.0, seed=4))
    meth = mission.method
    calls = []
    greedy = meth._greedy

    def spy(agents, belief, goals, t):
        before = BeliefArrays(
            belief.p_last.copy(), belief.t_last.copy(), belief.rate_per_s, belief.freeze_t
        )
        state = (meth.hq_pose.copy(), meth.hq_goal.copy())
        out = greedy(agents, belief, goals, t)
        calls.append((list(agents), before, goals.copy(), t, state, out))
        return out

    mission.method.reset = _after(mission.method.reset, lambda: setattr(meth, "_greedy", spy))
    mission.run(record=False)
    agents, belief, goals, t, (pose, current), out = calls[0]
    assert len(out) == len(agents) == 3 and len(set(out.values())) == 3  # distinct goals
    ev = ExploreEvaluator(mission.geometry, meth.graph, mission.team, mission.scenario.belief.clamp)
    p = meth.params
    best = (-np.inf, -1, -1)
    for a in agents:
        gp = ev.paths(a, belief, pose[a], goals, t)
        for i in np.flatnonzero(gp.explore >= p.min_gain_nats):
            u = gp.explore[i] - p.travel_cost_per_s * gp.travel_s[i]  # explore only, w = 1
            if gp.goals[i] == current[a]:
                u += p.hysteresis * abs(u)
            best = max(best, (float(u), a, int(gp.goals[i])))
    assert out[best[1]] == best[2]


# ---------------------------------------------------------------------------- all three


@pytest.mark.parametrize("name", NAMES)
def test_deterministic_and_collision_free_on_city2(name):
    sc = scenario(env="city2", agents=3, targets=3, cap_s=60.0, name=name, seed=1)
    r1 = Mission(sc).run()
    r2 = Mission(sc).run()
    assert np.array_equal(r1.agent_xy, r2.agent_xy)
    m1, m2 = without_wall(r1.metrics), without_wall(r2.metrics)
    assert m1 == m2
    grid = r1.map
    xy = r1.agent_xy.reshape(-1, 2)
    assert grid.is_free(xy, grid.occupied).all()
    a = r1.agent_xy[:-1].reshape(-1, 2)
    b = r1.agent_xy[1:].reshape(-1, 2)
    moved = np.any(a != b, axis=1)
    assert moved.sum() > 100
    assert segments_clear(grid, grid.occupied, a[moved], b[moved]).all()
