"""The paper's method (``hybrid``), its ablations and our ``hybrid-plus`` (SPEC 8–10).

Missions use ``hybrid-no-lstm`` (constant-velocity predictor) so that they run without the shipped
LSTM weights; ``hybrid`` itself is exercised too when :func:`load_predictor` can load them.
"""

import numpy as np
import pytest

from searchtrack import Scenario, run_mission
from searchtrack.methods import make_method, method_names
from searchtrack.methods.hybrid import HybridMethod, HybridParams
from searchtrack.methods.messages import GoalAssignment, PlanTable, TrackAssignment
from searchtrack.sim.engine import Mission
from tests.helpers import record_messages

NAMES = ["hybrid", "hybrid-no-tr", "hybrid-no-tv", "hybrid-lstm-only", "hybrid-no-lstm"]
#: What each ablation changes: parameter overrides and the class's ``time_varying``.
ABLATIONS = {
    "hybrid": ({}, None),
    "hybrid-no-tr": ({"third_party": False}, None),
    "hybrid-no-tv": ({}, False),
    "hybrid-lstm-only": ({"third_party": False}, False),
    "hybrid-no-lstm": ({"predictor": "cv"}, None),
}


def lstm_available() -> bool:
    from searchtrack.prediction import load_predictor

    try:
        load_predictor("lstm")
    except Exception:  # weights not shipped yet
        return False
    return True


def open_scenario(**changes):
    base = {
        "map": {"env": "open"},
        "agents": {"count": 2},
        "targets": {"count": 2},
        "cap_s": 300.0,
        "method": {"name": "hybrid-no-lstm"},
    }
    return Scenario.build(base).replace(**changes) if changes else Scenario.build(base)


# ---------------------------------------------------------------------------- registry


def test_all_five_names_are_registered_as_hybrid():
    names = method_names()
    for name in NAMES:
        assert name in names
        m = make_method(name)
        assert isinstance(m, HybridMethod)
        assert m.name == name
        assert isinstance(m.params, HybridParams)
        assert type(m).sharing is True


@pytest.mark.parametrize("name", NAMES)
def test_ablations_differ_in_exactly_the_documented_mechanism(name):
    overrides, time_varying = ABLATIONS[name]
    ref = HybridParams().model_dump()
    assert ref["third_party"] is True and ref["predictor"] == "lstm"
    got = make_method(name).params.model_dump()
    assert {k for k in ref if got[k] != ref[k]} == set(overrides)
    for k, v in overrides.items():
        assert got[k] == v
    assert type(make_method(name)).time_varying is time_varying


def test_defaults_are_the_papers():
    p = HybridParams()
    assert p.w_search == 0.3
    assert p.w_track == 0.2
    assert p.d_thre_m == 3.5
    assert p.horizon_steps == 15


@pytest.mark.parametrize("name", NAMES)
def test_time_varying_ablations_freeze_the_perception_grid(name):
    _, time_varying = ABLATIONS[name]
    mission = Mission(open_scenario(method={"name": name}))
    rate = mission.perception.grid.rate_per_s
    if time_varying is False:
        assert rate == 0.0
    else:
        assert rate == pytest.approx(1.0 / 90.0)
    # A method that leaves it to the scenario follows the scenario's switch.
    static = Mission(open_scenario(method={"name": name}, belief={"time_varying": False}))
    assert static.perception.grid.rate_per_s == 0.0


def test_parameters_are_validated():
    m = make_method("hybrid-no-lstm", {"third_party": False, "d_thre_m": 2.0})
    assert m.params.predictor == "cv" and m.params.third_party is False and m.params.d_thre_m == 2.0
    with pytest.raises(Exception, match="no_such_key"):
        make_method("hybrid", {"no_such_key": 1})


# ---------------------------------------------------------------------------- the objective


def test_spread_constraint_rules_out_close_candidates_when_some_are_far():
    m = make_method("hybrid-no-lstm").agent()
    je = np.array([1.0, 2.0, 4.0, 3.0])
    jx = np.zeros(4)
    spread = np.array([5.0, 1.0, 2.0, 4.0])  # D(τ) [m]; D_thre = 3.5
    v = m._objective(0.3, je, jx, spread)
    assert np.isneginf(v[[1, 2]]).all()
    np.testing.assert_allclose(v[[0, 3]], 0.3 * je[[0, 3]] / 4.0)
    assert int(np.argmax(v)) == 3  # the best of the spread-out ones, not the best overall (2)


def test_spread_constraint_relaxes_when_no_candidate_meets_it():
    m = make_method("hybrid-no-lstm").agent()
    je = np.array([1.0, 2.0, 4.0, 3.0])
    jx = np.array([0.0, 1.0, 0.0, 2.0])
    value = 0.3 * je / 4.0 + 0.7 * jx / 2.0
    # None at 3.5 m: the relaxed level keeps those that are farthest apart, never all −inf.
    v = m._objective(0.3, je, jx, np.array([1.0, 2.0, 0.5, 3.0]))
    assert np.isfinite(v).any()
    assert np.isneginf(v[[0, 2]]).all()
    np.testing.assert_allclose(v[[1, 3]], value[[1, 3]])
    # All crowded: no constraint left, the plain objective decides.
    v = m._objective(0.3, je, jx, np.array([0.1, 0.2, 1.0, 0.0]))
    assert np.isfinite(v).all()
    np.testing.assert_allclose(v, value)
    # Alone (D = ∞): unconstrained.
    v = m._objective(0.3, je, jx, np.full(4, np.inf))
    np.testing.assert_allclose(v, value)


def test_objective_normalises_and_handles_all_zero_terms():
    m = make_method("hybrid-no-lstm").agent()
    far = np.full(3, 10.0)
    v = m._objective(0.2, np.zeros(3), np.array([1.0, 4.0, 2.0]), far)
    np.testing.assert_allclose(v, 0.8 * np.array([0.25, 1.0, 0.5]))
    v = m._objective(0.2, np.zeros(3), np.zeros(3), far)
    np.testing.assert_array_equal(v, np.zeros(3))
    # Scaling one term does not change the choice (Ĵ = J / max J).
    je, jx = np.array([3.0, 1.0, 2.0]), np.array([0.5, 2.0, 1.0])
    a = m._objective(0.3, je, jx, far)
    b = m._objective(0.3, 1000 * je, 0.001 * jx, far)
    np.testing.assert_allclose(a, b)


# ---------------------------------------------------------------------------- missions


def test_cut_off_agents_still_search_and_clear_on_their_own():
    results = [run_mission(open_scenario(comm={"loss_prob": 1.0}), seed=s) for s in (0, 3, 4)]
    for r in results:
        m = r.metrics
        assert m["messages_sent"] > 0
        assert m["messages_lost"] == m["messages_sent"]
        # Every agent moved, on its own belief: nobody waits for an HQ that never answers.
        per_agent = np.hypot(*np.diff(r.agent_xy, axis=0).transpose(2, 0, 1)).sum(axis=0)
        assert per_agent.min() > 20.0
    assert max(r.metrics["tracked_ratio"] for r in results) > 0
    assert sum(r.metrics["completed"] for r in results) >= 1


def test_missions_complete_with_heavy_message_loss():
    sc = open_scenario(agents={"count": 4}, targets={"count": 3}, comm={"loss_prob": 0.8})
    results = [run_mission(sc, seed=s) for s in (1, 3, 0)]
    for r in results:
        assert r.metrics["messages_lost"] > 0.6 * r.metrics["messages_sent"]
        assert r.metrics["tracked_ratio"] > 0
    assert any(r.metrics["completed"] for r in results)


def test_lossless_open_missions_complete():
    sc = open_scenario(agents={"count": 4}, targets={"count": 3})
    for s in (0, 2):
        r = run_mission(sc, seed=s)
        assert r.metrics["completed"], r.metrics
        assert r.metrics["messages_lost"] == 0


@pytest.mark.skipif(not lstm_available(), reason="LSTM weights not shipped")
@pytest.mark.parametrize("name", ["hybrid", "hybrid-no-tv", "hybrid-no-tr", "hybrid-lstm-only"])
def test_lstm_variants_run_an_open_mission_and_clear_targets(name):
    r = run_mission(open_scenario(agents={"count": 4}, targets={"count": 3}), method=name, seed=0)
    assert r.metrics["tracked_ratio"] > 0
    if name != "hybrid-lstm-only":  # (without reports or the time-varying belief it does
        assert r.metrics["completed"]  # not find its last target on seed 0 within 300 s)


@pytest.mark.parametrize("name", ["hybrid-no-tv", "hybrid-lstm-only", "hybrid-no-tr"])
def test_ablations_run_with_the_cv_predictor(name):
    sc = open_scenario(method={"name": name, "params": {"predictor": "cv"}}, cap_s=200.0, seed=2)
    mission = Mission(sc)
    r = mission.run()
    assert r.metrics["tracked_ratio"] > 0
    if ABLATIONS[name][1] is False:
        # The static belief never relaxes: an explored cell keeps its value forever.
        grid = mission.perception.grid
        hq = mission.perception.hq
        seen = grid.t_last[hq] > 0
        assert seen.any()
        np.testing.assert_array_equal(grid.values(hq, 1e6)[seen], grid.p_last[hq][seen])


# ---------------------------------------------------------------------------- third-party reports

REPORT_SCENARIO = {
    "map": {"env": "open"},
    "agents": {"count": 1},
    "targets": {"count": 1, "motion": "stationary"},
    "reporters": {"count": 1, "mean_period_s": 2.0, "noise_m": 0.5},
    "cap_s": 30.0,
}


def _start_distance(seed):
    m = Mission(
        Scenario.build({**REPORT_SCENARIO, "seed": seed, "method": {"name": "hybrid-no-lstm"}})
    )
    return float(np.hypot(*(m.agent_xy[0] - m.targets.positions[0])))


def _seeds_with_target_at(lo, hi, n, search=80):
    out = [s for s in range(search) if lo < _start_distance(s) < hi][:n]
    assert len(out) == n, f"only {len(out)} seeds put the target {lo}-{hi} m away"
    return out


def _run_report_mission(seed, third_party, cap_s):
    """Distance agent–target after 30 s [m] and the first detection time (``cap_s`` if none)."""
    sc = Scenario.build(
        {
            **REPORT_SCENARIO,
            "seed": seed,
            "cap_s": cap_s,
            "method": {"name": "hybrid-no-lstm", "params": {"third_party": third_party}},
        }
    )
    r = Mission(sc).run()
    i = min(int(np.searchsorted(r.times, 30.0 - 1e-9)), len(r.times) - 1)
    dist = float(np.hypot(*(r.agent_xy[i, 0] - r.target_xy[0, 0])))
    first = r.first_detection_s[0]
    return dist, float(cap_s if np.isnan(first) else first)


def _report_pull(lo, hi, cap_s, n=6):
    seeds = _seeds_with_target_at(lo, hi, n)
    start = np.array([_start_distance(s) for s in seeds])
    with_tr = np.array([_run_report_mission(s, True, cap_s) for s in seeds])
    without = np.array([_run_report_mission(s, False, cap_s) for s in seeds])
    return start, with_tr, without


def test_third_party_reports_pull_a_searching_agent_toward_the_target():
    # One agent, one stationary target 25-29 m away, a reporter every 2 s with σ_e = 0.5 m.
    start, with_tr, without = _report_pull(25.0, 29.0, cap_s=100.0)
    assert start.min() > 25.0
    d_tr, d_no = with_tr[:, 0], without[:, 0]
    # After 30 s (at most 12 m of travel) the agent with reports has closed most of that;
    # without them it explores the frontiers around it.
    assert d_tr.mean() < start.mean() - 6.0
    assert d_tr.mean() < d_no.mean() - 4.0
    assert np.all(d_tr <= d_no + 0.5)
    # And it finds the target much earlier.
    t_tr, t_no = with_tr[:, 1], without[:, 1]
    assert (t_tr < 100.0).sum() >= 5
    assert t_tr.mean() < t_no.mean() - 20.0


def test_far_third_party_reports_also_lead_to_the_target():
    # Targets 33-45 m away, beyond the first search paths' look-ahead.
    start, with_tr, without = _report_pull(33.0, 45.0, cap_s=150.0)
    assert start.min() > 33.0
    t_tr, t_no = with_tr[:, 1], without[:, 1]
    assert (t_tr < 150.0).sum() >= 4
    assert t_tr.mean() < t_no.mean() - 20.0
    assert with_tr[:, 0].mean() < start.mean() - 4.0


# ---------------------------------------------------------------------------- coordination


def test_hq_search_goals_are_distinct_and_spread():
    sc = open_scenario(agents={"count": 4}, targets={"count": 3}, cap_s=40.0, seed=2)
    mission = Mission(sc)
    log: list[dict[int, int]] = []
    while not mission.done:
        due = mission.views[0].hq_due
        mission.step()
        if due:  # HQ's assignments of the tick it just made
            log.append(dict(mission.hq.hq_search_assign))
    geo = mission.geometry
    assert len(log) >= 30
    multi = 0
    for assign in log:
        goals = list(assign.values())
        assert len(set(goals)) == len(goals)
        if len(goals) >= 2:
            multi += 1
            xy = geo.cell_xy[goals]
            d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
            np.fill_diagonal(d, np.inf)
            assert d.min() >= mission.method.params.d_thre_m
    assert multi > 0


# ---------------------------------------------------------------------------- determinism


def test_same_seed_same_trajectories():
    sc = open_scenario(agents={"count": 3}, targets={"count": 2}, cap_s=120.0)
    a = run_mission(sc, seed=7)
    b = run_mission(sc, seed=7)
    np.testing.assert_array_equal(a.agent_xy, b.agent_xy)
    np.testing.assert_array_equal(a.target_xy, b.target_xy)
    np.testing.assert_array_equal(a.clear_s, b.clear_s)
    np.testing.assert_array_equal(a.detections, b.detections)
    c = run_mission(sc, seed=8)
    assert a.agent_xy.shape != c.agent_xy.shape or not np.array_equal(a.agent_xy, c.agent_xy)


# ---------------------------------------------------------------------------- messages


def test_agents_and_hq_talk_only_through_messages():
    sc = open_scenario(agents={"count": 3}, targets={"count": 3}, cap_s=60.0, seed=2)
    mission = Mission(sc)
    record_messages(mission)
    r = mission.run()
    got: dict[str, int] = {}
    for pol in mission.agents:
        for _, inbox, _ in pol.log:
            for msg in inbox:
                got[type(msg).__name__] = got.get(type(msg).__name__, 0) + 1
    kinds = r.comm["by_kind"]
    # Status up every HQ tick from every agent; a plan table down to every agent (HQ decides
    # on every tick but the one that ends the mission).
    ticks = (r.metrics["steps"] - 1) // round(sc.hq_period_s / sc.dt_s)
    assert kinds["status"][0] == 3 * ticks
    assert got[PlanTable.__name__] == kinds["plan-table"][1] == 3 * ticks
    assert got.get(GoalAssignment.__name__, 0) + got.get(TrackAssignment.__name__, 0) > 0
    assert kinds["bid"][0] > 0 and kinds["search-bid-request"][0] > 0
    # What HQ knows of an agent's pose is the last status it heard: the estimate it sent.
    for a in range(3):
        assert np.hypot(*(mission.hq.pose[a] - mission.agent_xy[a])) < 1.0


def test_hq_knows_agents_only_from_their_status():
    sc = open_scenario(agents={"count": 3}, cap_s=30.0, seed=1,
                       faults={"publisher_loss": {"agent": 2, "prob": 1.0}})  # fmt: skip
    mission = Mission(sc)
    start = mission.ctx.start.copy()
    mission.run()
    # Agent 2's status never arrives: HQ still believes it is where it started.
    np.testing.assert_array_equal(mission.hq.pose[2], start[2])
    assert np.hypot(*(mission.agent_xy[2] - start[2])) > 1.0
    assert not np.array_equal(mission.hq.pose[0], start[0])


# ---------------------------------------------------------------------------- names and hybrid-plus

ALIASES = {
    "ours": "hybrid",
    "ours-no-tr": "hybrid-no-tr",
    "ours-no-tv": "hybrid-no-tv",
    "ours-lstm-only": "hybrid-lstm-only",
    "ours-no-lstm": "hybrid-no-lstm",
}


@pytest.mark.parametrize("old", sorted(ALIASES))
def test_old_names_are_aliases_of_the_new_ones(old):
    new = make_method(ALIASES[old])
    alias = make_method(old)
    assert isinstance(alias, type(new))
    assert alias.name == old  # results stay labelled as before the rename
    assert alias.params == new.params
    assert type(alias).time_varying is type(new).time_varying


def test_an_alias_runs_the_same_mission_bit_for_bit():
    sc = open_scenario(cap_s=120.0)
    a = run_mission(sc, method="ours-no-lstm", seed=3).metrics
    b = run_mission(sc, method="hybrid-no-lstm", seed=3).metrics
    assert (a.pop("method"), b.pop("method")) == ("ours-no-lstm", "hybrid-no-lstm")
    for k in ("wall_time_s", "real_time_factor"):
        a.pop(k), b.pop(k)
    assert a == b


def test_hybrid_plus_defaults_and_its_tv_ablation():
    m = make_method("hybrid-plus")
    assert isinstance(m, HybridMethod)
    assert type(m).time_varying is False  # the belief does not relax
    assert m.params.commit_s == 8.0  # the paper's (3 s stopped paying once reports were dispatched)
    assert m.params.dispatch_reports is True
    assert m.params.predictor == "cv"
    assert m.params.third_party is True and m.params.track_policy == "close-in"
    tv = make_method("hybrid-plus-tv")
    assert type(tv).time_varying is None and tv.params == m.params
    # The paper's method keeps the paper's settings and no J_exploit repairs.
    h = make_method("hybrid").params
    assert (h.commit_s, h.predictor) == (8.0, "lstm")
    assert (h.track_policy, h.exploit_tail_s, h.uncertain_range) == ("exploit", 0.0, False)
    with pytest.raises(Exception, match="track_policy"):
        make_method("hybrid-plus", {"track_policy": "chase"})


def test_hybrid_plus_belief_never_relaxes_and_its_tv_ablation_does():
    assert Mission(open_scenario(method={"name": "hybrid-plus"})).perception.grid.rate_per_s == 0
    tv = Mission(open_scenario(method={"name": "hybrid-plus-tv"}))
    assert tv.perception.grid.rate_per_s == pytest.approx(1.0 / 90.0)


def _first_track_decision(method: str, seed: int = 0, **params):
    """Step a mission until some agent holds an uncleared track of its own; return the agent's
    pose, the track and the command it gives."""
    sc = open_scenario(
        agents={"count": 2}, targets={"count": 2}, method={"name": method, "params": params}
    )
    m = Mission(sc)
    views = m.reset(seed=seed)
    while not m.done:
        for a, view in enumerate(views):
            own = [tr for tr in view.belief.tracks() if tr.label not in view.belief.cleared]
            if own:
                policy = m.agents[a]
                cmd = policy.decide(view, [])
                return view, policy, cmd
        views = m.step()
    raise AssertionError("no agent ever tracked a target")


def test_hybrid_plus_follows_a_track_only_while_it_is_precise_enough():
    """A first sighting from afar gives a track too uncertain to chase (tr Σ above
    ``lost_trace_m2``, 20 m² in hybrid-plus): the agent keeps searching until more sightings
    firm it up. With the paper's 300 m² the same sighting is followed at once."""
    view, policy, _cmd = _first_track_decision("hybrid-plus")
    tr = next(t for t in view.belief.tracks() if t.label not in view.belief.cleared)
    assert policy.params.lost_trace_m2 == 20.0 < tr.trace
    assert policy.mode == "search" and policy.target is None
    view, policy, _cmd = _first_track_decision("hybrid-plus", lost_trace_m2=300.0)
    assert policy.mode == "track"


def test_close_in_heads_for_the_led_estimate_of_its_target():
    view, policy, cmd = _first_track_decision("hybrid-plus", lost_trace_m2=300.0)
    assert policy.mode == "track"
    tr = next(t for t in view.belief.tracks() if t.label == policy.target)
    gap = float(np.hypot(*(tr.position - view.pose)))
    lead = min(gap / policy.ctx.team.speed_mps, policy.params.lead_max_s)
    np.testing.assert_allclose(policy.plan_xy, tr.position + tr.x[2:] * lead)
    assert cmd is not None
    if cmd.velocity is not None:
        v = np.asarray(cmd.velocity)
        to_aim = policy.plan_xy - view.pose
        # Straight at the aim point, at full speed while far from it.
        assert float(v @ to_aim) > 0.99 * np.linalg.norm(v) * np.linalg.norm(to_aim)
        if np.linalg.norm(to_aim) > 2.0:
            assert np.linalg.norm(v) == pytest.approx(policy.ctx.team.speed_mps)
    else:
        assert cmd.path is not None and len(cmd.path) >= 2


def test_close_in_on_an_uncertain_track_heads_for_its_filters_most_probable_cell():
    view, policy, cmd = _first_track_decision(
        "hybrid-plus", target_filter=True, lost_trace_m2=300.0
    )
    assert policy.params.target_filter
    tr = next(t for t in view.belief.tracks() if t.label == policy.target)
    assert tr.trace > policy.params.grid_aim_trace_m2  # a first sighting from afar
    grid = policy.target_grid
    assert grid is not None and policy.grid_label == tr.label
    np.testing.assert_array_equal(policy.plan_xy, grid.mode())
    # Just sighted: the filter holds only cells the agent sees, whatever the track's mean.
    geo, a = policy.ctx.geometry, policy.index
    seen, _ = geo.footprint(int(geo.nearest_index(view.pose)), float(policy.ctx.team.range_m[a]))
    assert set(grid.cells.tolist()) <= set(seen.tolist())
    assert cmd is not None


def test_the_paper_track_mode_scores_candidates_instead():
    view, policy, _cmd = _first_track_decision("hybrid-no-lstm")
    assert policy.mode == "track"
    assert policy.params.track_policy == "exploit"
    # The chosen candidate's end point, not the led estimate, is what it plans toward.
    tr = next(t for t in view.belief.tracks() if t.label == policy.target)
    assert not np.allclose(policy.plan_xy, tr.position)


def test_hybrid_plus_clears_open_missions():
    sc = open_scenario(agents={"count": 4}, targets={"count": 3}, method={"name": "hybrid-plus"})
    results = [run_mission(sc, seed=s).metrics for s in range(4)]
    # Without relaxation a target that slips into explored ground is found again only by
    # chance or a report (seed 0 misses one within 300 s); the others complete.
    assert sum(m["completed"] for m in results) >= 3, results
    assert min(m["tracked_ratio"] for m in results) >= 2 / 3


# ---------------------------------------------------------------------------- report dispatch

#: REPORT_SCENARIO with three agents, a report every 3 s and a 60 s cap.
DISPATCH_SCENARIO = {
    **REPORT_SCENARIO,
    "agents": {"count": 3},
    "reporters": {**REPORT_SCENARIO["reporters"], "mean_period_s": 3.0},
    "cap_s": 60.0,
}


def _dispatch_scenario(seed, dispatch):
    method = {"name": "hybrid-plus", "params": {"dispatch_reports": dispatch}}
    return Scenario.build({**DISPATCH_SCENARIO, "seed": seed, "method": method})


def test_report_dispatch_sends_the_agent_that_reaches_the_hypothesis_soonest():
    checked = 0
    for seed in range(6):
        mission = Mission(_dispatch_scenario(seed, True))
        hq = mission.hq
        first: list[tuple[dict[int, int], np.ndarray, list[int]]] = []
        dispatch = hq._dispatch

        def spy(view, ask, searching, out, dispatch=dispatch, first=first, hq=hq):
            won = dispatch(view, ask, searching, out)
            if won and not first:
                first.append((dict(won), hq.pose.copy(), list(searching)))
            return won

        hq._dispatch = spy
        while not mission.done and not first:
            mission.step()
        if not first:
            continue
        won, pose, searching = first[0]
        ((winner, cell),) = won.items()  # one target, one hypothesis
        geo = mission.geometry
        travel = {}
        for a in searching:
            start = np.array([geo.nearest_index(pose[a])])
            travel[a] = float(hq.graph.distances(start, np.inf, targets=np.array([cell]))[cell])
        assert travel[winner] == min(travel.values()), (seed, travel, winner)
        # The requests went out over the radio.
        assert mission.radio.by_kind["dispatch-bid-request"][1] > 0
        checked += 1
    assert checked >= 4


def test_report_dispatch_finds_a_reported_target_sooner():
    first = {True: [], False: []}
    for seed in range(8):
        for dispatch in (True, False):
            r = run_mission(_dispatch_scenario(seed, dispatch))
            t = r.first_detection_s[0]
            first[dispatch].append(60.0 if np.isnan(t) else float(t))
    on, off = np.array(first[True]), np.array(first[False])
    assert on.mean() < off.mean() - 5.0, (on, off)
    assert (on <= off + 2.0).sum() >= 6, (on, off)


def test_the_paper_method_does_not_dispatch():
    assert make_method("hybrid").params.dispatch_reports is False
    r = run_mission(_dispatch_scenario(0, False))
    assert "dispatch-bid-request" not in r.comm["by_kind"]


def test_a_reached_report_cell_is_not_dispatched_to_again_while_banned():
    mission = Mission(_dispatch_scenario(0, True))
    hq = mission.hq
    calls: list[tuple] = []
    dispatch = hq._dispatch

    def spy(view, ask, searching, out):
        won = dispatch(view, ask, searching, out)
        if won and not calls:
            calls.append((view, ask, list(searching), dict(won)))
        return won

    hq._dispatch = spy
    while not calls:
        mission.step()
    view, ask, searching, won = calls[0]
    ((winner, cell),) = won.items()
    # HQ hears that the winner stands on the cell: the cell is banned for blacklist_s ...
    heard = hq.pose[winner].copy()
    hq.pose[winner] = mission.geometry.cell_xy[cell]
    assert dispatch(view, ask, searching, []) == {}
    assert hq.hq_banned[cell] == view.t + hq.params.blacklist_s
    # ... and handed out again once the ban has run out.
    hq.pose[winner] = heard
    hq.hq_banned[cell] = view.t
    assert dispatch(view, ask, searching, [])[winner] == cell


def test_a_predictor_that_learns_online_is_each_agents_own():
    """``lstm-online`` keeps what it learns, so no two parts of the team share one; each agent
    teaches its own from the 5 s windows of the tracks it keeps."""
    from searchtrack.methods.hybrid import WINDOW_STEPS

    s = open_scenario(agents={"count": 3}, targets={"count": 3}, cap_s=120.0, seed=4).replace(
        method={"name": "hybrid", "params": {"predictor": "lstm-online"}}
    )
    m = Mission(s)
    shown: list[list[np.ndarray]] = [[] for _ in m.agents]
    for a, agent in enumerate(m.agents):
        learn = agent.predictor.observe

        def spy(windows, a=a, learn=learn):
            shown[a].append(np.array(windows))
            learn(windows)

        agent.predictor.observe = spy
    m.run()
    predictors = [agent.predictor for agent in m.agents] + [m.hq.predictor]
    assert len({id(p) for p in predictors}) == len(predictors)
    assert all(p.learns_online for p in predictors)
    taught = [a for a in range(len(m.agents)) if shown[a]]
    assert taught, "no agent kept a track for 5 s"
    for a in taught:
        seen = np.concatenate(shown[a])
        assert seen.shape[1:] == (WINDOW_STEPS, 2)
        assert m.agents[a].predictor.windows_seen == len(seen)
    assert m.hq.predictor.windows_seen == 0


def test_a_track_missing_for_a_step_starts_a_new_predictor_history():
    """The predictor reads its history as positions one step apart, so a track lost and found
    again under its label must not continue the history from before the gap (the last step
    would read as a leap of metres)."""
    from types import SimpleNamespace

    m = Mission(open_scenario(seed=3))
    agent = m.agents[0]
    dt = agent.ctx.dt_s

    def seen(step, x):
        track = SimpleNamespace(label=7, position=np.array([x, 0.0]))
        belief = SimpleNamespace(track_count=lambda: 1, tracks=lambda: [track])
        agent._remember(SimpleNamespace(t=step * dt, belief=belief))

    for step in range(5):
        seen(step, 0.1 * step)
    assert len(agent.history[7]) == 5
    seen(5, 0.5)  # the next step: the same history
    assert len(agent.history[7]) == 6
    seen(9, 6.0)  # three steps missed
    np.testing.assert_array_equal(np.array(agent.history[7]), [[6.0, 0.0]])
    seen(10, 6.1)
    assert len(agent.history[7]) == 2
