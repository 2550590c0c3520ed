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
from searchtrack.methods.independent import IndependentMethod
from searchtrack.methods.messages import GoalAssignment
from searchtrack.methods.random_frontier import RandomFrontierMethod
from searchtrack.planning.evaluation import BeliefArrays, ExploreEvaluator
from searchtrack.planning.frontiers import frontier_mask
from searchtrack.sim.engine import Mission
from searchtrack.world.visibility import segments_clear
from tests.helpers import record_messages, without_wall

NAMES = ["random", "independent", "central-kf"]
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


def spied(method_cls, check):
    """A ``method_cls`` whose agents call ``check(agent, view, inbox, cmd)`` after each of
    their decisions (``agent``: the agent's policy, its state as the decision left it)."""
    agent_cls = type(method_cls().agent())

    class SpyAgent(agent_cls):
        def decide(self, view, inbox):
            cmd = super().decide(view, inbox)
            check(self, view, inbox, cmd)
            return cmd

    class SpyMethod(method_cls):
        def agent(self):
            return SpyAgent(self.params)

    return SpyMethod()


def goal_log(mission):
    """The random agents' goals so far, as (time, agent, cell), in decision order."""
    return sorted((t, a, g) for a, pol in enumerate(mission.agents) for t, g in pol.goal_log)


# ---------------------------------------------------------------------------- registry


def method_class(name):
    """The class documented as ``name`` (central-kf imported on use: it is converted apart)."""
    if name == "central-kf":
        from searchtrack.methods.central_kf import CentralKFMethod

        return CentralKFMethod
    return {"random": RandomFrontierMethod, "independent": IndependentMethod}[name]


#: name -> (sharing, time_varying)
ATTRIBUTES = {"random": (True, None), "independent": (False, None), "central-kf": (True, False)}
#: The baselines that have no HQ part.
AGENTS_ONLY = {"random", "independent"}


@pytest.mark.parametrize("name", NAMES)
def test_registered_with_the_documented_class_attributes(name):
    cls = method_class(name)
    assert name in method_names()
    m = make_method(name)
    assert type(m) is cls and m.name == name
    sharing, time_varying = ATTRIBUTES[name]
    assert cls.sharing is sharing and cls.time_varying is time_varying
    if name in AGENTS_ONLY:
        assert m.hq() is None
    with pytest.raises(ConfigError, match="nope"):
        make_method(name, {"nope": 1})
    if name == "independent":
        assert make_method("independent", {"lead_s": 0.5}).params.lead_s == 0.5


@pytest.mark.parametrize("name", NAMES)
def test_completes_a_small_open_mission(name):
    r = Mission(scenario(name=name)).run(record=False)
    assert r.metrics["completed"], r.metrics
    assert r.metrics["mission_time_s"] < 300.0


# ---------------------------------------------------------------------------- random


def test_random_goals_are_random_frontier_cells_of_the_own_belief():
    seen: dict[int, int] = {}
    nearest = []
    checked = [0]

    def check(agent, view, inbox, cmd):
        a = view.index
        for t, goal in agent.goal_log[seen.get(a, 0) :]:
            assert t == view.t
            p = view.belief.search()
            assert frontier_mask(p, mission.geometry.neighbours, agent.u)[goal]
            assert cmd is not None and cmd.path is not None
            assert np.allclose(cmd.path[-1], mission.geometry.cell_xy[goal])
            # Was it the nearest frontier cell? (a random walk should rarely pick it)
            front = np.flatnonzero(frontier_mask(p, mission.geometry.neighbours, agent.u))
            d = np.hypot(*(mission.geometry.cell_xy[front] - view.pose).T)
            nearest.append(goal == front[np.argmin(d)])
            checked[0] += 1
        seen[a] = len(agent.goal_log)

    mission = Mission(
        scenario(agents=3, cap_s=80.0, name="random"), spied(RandomFrontierMethod, check)
    )
    while not mission.done:
        mission.step()
    goals = goal_log(mission)
    assert len(goals) >= 6 and checked[0] == len(goals)
    assert len({a for _, a, _ in goals}) == 3  # every agent drew goals
    assert np.mean(nearest) < 0.5
    # Draws depend on the method's stream: another method seed gives other goals.
    other = Mission(
        scenario(agents=3, cap_s=80.0, name="random", seed=OPEN_SEED + 1, positions_seed=OPEN_SEED)
    )
    other.run(record=False)
    assert [g for *_, g in goal_log(other)[:6]] != [g for *_, g in goals[:6]]


def test_random_tracker_heads_for_the_last_measured_position_not_a_prediction():
    checked = [0]

    def check(agent, view, inbox, cmd):
        if cmd is None or cmd.velocity is None:
            return
        v, label = cmd.velocity, agent.target
        if label is None or not np.any(v):
            return
        t_meas, spot = agent.last_known[label]
        # The engine's own record of the agent's track: last measured at t_meas.
        tracks = mission.perception.tracks
        assert tracks.t_update[view.index, tracks.slot_of[label]] == t_meas
        d = spot - view.pose
        assert np.allclose(v / np.hypot(*v), d / np.hypot(*d), atol=1e-9)
        checked[0] += 1

    mission = Mission(scenario(name="random"), spied(RandomFrontierMethod, check))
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
    synced = []

    def check(agent, view, inbox, cmd):
        synced.append(view.synced)
        assert list(inbox) == []  # no messages reach an agent
        assert len(view.belief.hypotheses()) == 0  # reports never reach an agent
        assert view.belief.team_tracks() == []

    mission = Mission(
        scenario(cap_s=60.0, name="independent", targets=3), spied(IndependentMethod, check)
    )
    mission.run(record=False)
    p = mission.perception
    assert mission.radio.total_sent == 0
    assert len(synced) == 2 * mission.step_index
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
    checked = [0]

    def check(agent, view, inbox, cmd):
        if cmd is None or cmd.velocity is None:
            return
        v = cmd.velocity
        if agent.target is None or not np.any(v):
            return
        tr = {t.label: t for t in view.belief.tracks()}[agent.target]
        d = tr.position + tr.x[2:] * agent.params.lead_s - view.pose
        assert np.allclose(v / np.hypot(*v), d / np.hypot(*d), atol=1e-9)
        checked[0] += 1

    mission = Mission(scenario(name="independent"), spied(IndependentMethod, check))
    assert mission.run(record=False).metrics["completed"]
    assert checked[0] > 10


# ---------------------------------------------------------------------------- central-kf


def central_kf_mission(**changes) -> Mission:
    """A ``central-kf`` mission whose HQ and agents record what they were handed."""
    mission = Mission(scenario(name="central-kf", agents=3, seed=4, **changes))
    record_messages(mission)
    return mission


def test_central_kf_belief_never_relaxes():
    def run(name):
        mission = Mission(scenario(name=name, cap_s=120.0, targets=3))
        g = mission.perception.grid  # engine side, read while stepping
        hq = g.n_rows - 1
        while not mission.done:
            if mission.step_index == 100:  # t = 20 s
                snap = (g.values(hq, mission.t), g.t_last[hq].copy())
            mission.step()
        p_then, t_then = snap
        same = (g.t_last[hq] == t_then) & (t_then > 0)  # seen by then, not since
        p_now = g.values(hq, mission.t)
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
    assert m0.hq.assign_log == m1.hq.assign_log
    assert sum(len(w) for _, w in m0.hq.assign_log) > 50


def test_central_kf_first_assignment_maximises_explore_minus_travel():
    mission = Mission(scenario(name="central-kf", agents=3, cap_s=3.0, seed=4))
    hq = mission.hq
    calls = []
    greedy = hq._greedy

    def spy(agents, belief, goals, t):
        before = BeliefArrays(
            belief.p_last.copy(), belief.t_last.copy(), belief.rate_per_s, belief.freeze_t
        )
        state = (hq.hq_pose.copy(), hq.hq_goal.copy())
        out = greedy(agents, belief, goals, t)
        calls.append((list(agents), before, goals.copy(), t, state, out))
        return out

    hq._greedy = spy
    mission.run(record=False)
    agents, belief, goals, t, (pose, current), out = calls[0]
    assert len(out) == len(agents) == 3 and len(set(out.values())) == 3  # distinct goals
    ev = ExploreEvaluator(mission.geometry, hq.graph, mission.team, mission.scenario.belief.clamp)
    p = hq.params
    best = (-np.inf, -1, -1)
    for a in agents:
        gp = ev.paths(a, belief, pose[a], goals, t)
        for i in np.flatnonzero(gp.explore >= p.min_gain_nats):
            u = gp.explore[i] - p.travel_cost_per_s * gp.travel_s[i]  # explore only, w = 1
            if gp.goals[i] == current[a]:
                u += p.hysteresis * abs(u)
            best = max(best, (float(u), a, int(gp.goals[i])))
    assert out[best[1]] == best[2]


def test_central_kf_status_and_assignments_travel_as_messages():
    """Without losses: at every HQ tick HQ reads one status from each agent (its pose, its goal
    before deciding, whether it tracks) and each assignment reaches its agent, which takes it."""
    mission = central_kf_mission(cap_s=60.0)
    hq, agents = mission.hq, mission.agents
    taken = 0
    while not mission.done:
        views = mission.views
        goals = [pol.goal for pol in agents]
        due = views[0].hq_due
        mission.step()
        if not due:
            assert all(pol.log[-1][1] == [] for pol in agents)
            continue
        t, inbox, out = hq.ticks[-1]
        assert sorted(m.sender for m in inbox) == [0, 1, 2]
        for m in inbox:
            a = m.sender
            np.testing.assert_array_equal(m.pose, views[a].pose)
            assert m.goal == goals[a]
            assert m.tracking == (agents[a].target is not None)  # what it did with that view
            assert not m.tracking or a not in {g.receiver for g in out}
        sent = {m.receiver: m.cell for m in out}
        if out:
            assert hq.assign_log[-1] == (t, sent)
        for a, pol in enumerate(agents):
            got = [m.cell for m in pol.log[-1][1] if isinstance(m, GoalAssignment)]
            assert got == ([sent[a]] if a in sent else [])
            if got and pol.target is None:  # the state it decided into
                assert pol.goal == got[0]
                taken += 1
    assert len(hq.ticks) > 10 and taken > 20


def test_central_kf_runs_blind_when_every_message_is_lost():
    mission = central_kf_mission(cap_s=60.0, comm={"loss_prob": 1.0})
    r = mission.run(record=False)
    steps = r.metrics["steps"]
    assert mission.done and steps > 150  # it ran (here: until its own tracks cleared all)
    hq = mission.hq
    assert len(hq.ticks) > 10
    assert all(inbox == [] for _, inbox, _ in hq.ticks)  # no status reached HQ
    np.testing.assert_array_equal(hq.hq_pose, mission.ctx.start)  # HQ knows only the launch
    assert not hq.hq_tracking.any()
    for pol in mission.agents:
        assert len(pol.log) == steps
        assert all(inbox == [] for _, inbox, _ in pol.log)  # no assignment reached an agent
    assert r.comm["by_kind"]["kf-status"][:2] == (3 * len(hq.ticks), 0)
    assert r.metrics["mean_distance_m"] > 10.0  # the agents searched on their own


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
