"""The method contract and the honesty suite, run over every registered method (STYLE 2-3,
SPEC 13).

Every method, whatever it does, must: complete an easy mission within the cap; never put an
agent in an obstacle; give the same trajectories for the same seed; hold nothing that leads
to ground truth (true target positions, the hidden target count, the engine's random streams,
the radio); keep working when HQ is cut off (p_cf = 1); and decide for one agent from that
agent's own beliefs only.
"""

import copy
import gc
from functools import cache

import numpy as np
import pytest

from searchtrack import Scenario
from searchtrack.comms.channel import ChannelModel, Radio
from searchtrack.methods import Command, method_names
from searchtrack.methods.nearest_frontier import NearestFrontierAgent, NearestFrontierMethod
from searchtrack.scenario import Scenario as ScenarioType
from searchtrack.scenario import TargetSpec
from searchtrack.sensing.reporters import Report, Reporters
from searchtrack.sim.engine import Mission, MissionResult
from searchtrack.targets.motion import TargetMotion
from tests.helpers import record_messages
from tests.honesty import reachable

EASY = {"map": {"env": "open"}, "agents": {"count": 2}, "targets": {"count": 2}, "cap_s": 300.0}
#: A seed on which every method completes the easy mission (chosen once over seeds 0-4: it is
#: the one all methods completed then; a method that fails here has a bug to look at).
SEED = 2
#: Every registered method except the old names kept as aliases (the same classes as the new
#: names, checked as aliases in test_hybrid.py).
METHODS = [m for m in method_names() if not m.startswith("ours")]


def _scenario(name: str, **changes) -> Scenario:
    data = {**EASY, "seed": SEED, "method": {"name": name}, **changes}
    return Scenario.build(data)


@cache
def _easy(name: str) -> tuple[Mission, MissionResult]:
    mission = Mission(_scenario(name))
    return mission, mission.run()


@pytest.mark.parametrize("name", METHODS)
def test_completes_the_easy_mission_within_the_cap(name):
    _, r = _easy(name)
    assert r.metrics["completed"], f"{name}: tracked {r.metrics['tracked_ratio']:.0%} in 300 s"
    assert r.metrics["mission_time_s"] <= 300.0


@pytest.mark.parametrize("name", METHODS)
def test_never_moves_an_agent_into_an_obstacle(name):
    mission, r = _easy(name)
    assert mission.planner.is_free(r.agent_xy.reshape(-1, 2)).all()
    # And on a city map, where obstacles are everywhere (a short mission).
    city = Mission(_scenario(name, map={"env": "city2"}, cap_s=30.0))
    rc = city.run()
    assert rc.metrics["mean_distance_m"] > 1.0, f"{name} does not move on city2"
    assert city.planner.is_free(rc.agent_xy.reshape(-1, 2)).all()


@pytest.mark.parametrize("name", METHODS)
def test_is_deterministic_for_a_seed(name):
    _, first = _easy(name)
    again = Mission(_scenario(name)).run()
    np.testing.assert_array_equal(first.agent_xy, again.agent_xy)
    np.testing.assert_array_equal(first.clear_s, again.clear_s)


# ---------------------------------------------------------------------- honesty suite
FORBIDDEN = (
    TargetMotion,
    Mission,
    Radio,
    ChannelModel,
    Reporters,
    Report,
    ScenarioType,
    TargetSpec,
)


def _method_side(m: Mission) -> tuple:
    """Everything the method was handed or holds: its policies, the context, the views."""
    return (m.agents, m.hq, m.ctx, m.views, m.hq_view())


def _hidden_count(name: str) -> Scenario:
    return _scenario(
        name,
        agents={"count": 3},
        targets={"count": 4, "known_count": False},
        reporters={"count": 2, "mean_period_s": 2.0},
        cap_s=40.0,
    )


@pytest.mark.parametrize("name", METHODS)
def test_nothing_a_method_holds_leads_to_ground_truth(name):
    _check_no_truth(Mission(_hidden_count(name)))


def _check_no_truth(m: Mission) -> None:
    name = m.method.name
    walks = 0
    for _ in range(m.max_steps):
        if m.step_index in (0, 12, 60, 150):
            truth = m.targets.positions
            hidden = {id(m.targets), *(id(g) for g in getattr(m.targets, "rngs", []))}
            streams = {id(m.sense_rng), id(m.radio.model), id(m.reporters.rng)}
            for o in reachable(_method_side(m)):
                assert not isinstance(o, FORBIDDEN), f"{name} reaches a {type(o).__name__}"
                assert id(o) not in hidden and id(o) not in streams, f"{name} reaches a stream"
                if isinstance(o, np.ndarray) and o.dtype.kind == "f" and o.size:
                    assert not np.shares_memory(o, truth), f"{name} shares true positions"
                    if o.shape == truth.shape:
                        assert not np.array_equal(o, truth), f"{name} holds true positions"
                if isinstance(o, np.random.Generator):
                    assert o is m.ctx.rng, f"{name} holds a generator not its own"
            walks += 1
        if m.done:
            break
        m.step()
    assert walks >= 2
    # The hidden target count is nowhere in the context.
    assert m.ctx.n_targets is None


@pytest.mark.parametrize("name", METHODS)
def test_hq_cut_off_completely_at_p_cf_one(name):
    m = Mission(_scenario(name, agents={"count": 3}, cap_s=150.0, comm={"loss_prob": 1.0}))
    record_messages(m)
    start = m.agent_xy.copy()
    synced = 0
    while not m.done:
        synced += sum(v.synced for v in m.views)
        m.step()
    r = m.result()
    inboxes = [inbox for pol in m.agents for _, inbox, _ in pol.log]
    inboxes += [inbox for _, inbox, _ in (m.hq.ticks if m.hq is not None else [])]
    assert inboxes and not any(inboxes), f"{name}: a message got through at p_cf = 1"
    assert synced == 0
    assert m.radio.delivered.sum() == 0
    # The team runs on its fallbacks: it moves and still clears targets on its own.
    assert np.linalg.norm(m.agent_xy - start, axis=1).min() > 1.0
    assert r.metrics["tracked_ratio"] > 0


def _commands_equal(a: Command | None, b: Command | None) -> bool:
    if a is None or b is None:
        return a is b
    return a.stop == b.stop and all(
        (x is None and y is None) or (x is not None and y is not None and np.array_equal(x, y))
        for x, y in ((a.path, b.path), (a.velocity, b.velocity))
    )


def _perturb_row(m: Mission, j: int, rng: np.random.Generator) -> None:
    """Scramble agent ``j``'s own beliefs (search grid and tracks) in place."""
    p = m.perception
    p.grid.p_last[j] = rng.uniform(0.1, 0.9, p.grid.p_last.shape[1])
    p.grid.t_last[j] = m.t
    tb = p.tracks
    tb.update(np.array([j]), np.array([0]), rng.uniform(5, 45, (1, 2)), np.array([0.5]), m.t)
    if tb.n_slots:
        tb.x[j, : tb.n_slots] += rng.normal(0, 5, tb.x[j, : tb.n_slots].shape)


@pytest.mark.parametrize("name", METHODS)
def test_an_agent_decides_from_its_own_beliefs_only(name):
    _check_own_beliefs_only(
        Mission(_scenario(name, agents={"count": 3}, targets={"count": 3}, cap_s=90.0))
    )


def _check_own_beliefs_only(m: Mission) -> None:
    name = m.method.name
    rng = np.random.default_rng(0)
    checked = 0
    while not m.done:
        if m.step_index % 25 == 10:
            i, j = 0, 1 + m.step_index // 25 % 2
            view = m.views[i]
            keep = {id(m.ctx): m.ctx, id(m.perception): m.perception, id(view): view}
            state = m.ctx.rng.bit_generator.state
            before = copy.deepcopy(m.agents[i], memo=dict(keep)).decide(view, [])
            saved = copy.deepcopy(m.perception)
            _perturb_row(m, j, rng)
            m.ctx.rng.bit_generator.state = state
            after = copy.deepcopy(m.agents[i], memo=dict(keep)).decide(view, [])
            m.perception.__dict__.update(saved.__dict__)
            m.ctx.rng.bit_generator.state = state
            assert _commands_equal(before, after), f"{name}: agent {i} read agent {j}'s belief"
            checked += 1
        m.step()
    assert checked >= 2


# ---------------------------------------------------------------------- the suite has teeth
class _PeekingAgent(NearestFrontierAgent):
    """Cheats: steers by a teammate's belief row, read through the view's private reference."""

    def decide(self, view, inbox):
        super().decide(view, inbox)
        other = view.belief._p.grid.p_last[(view.index + 1) % 3]
        return Command(velocity=np.array([other.mean(), 0.0]))


class _HoardingAgent(NearestFrontierAgent):
    """Cheats: finds the engine through the garbage collector and keeps it."""

    def reset(self, ctx, index):
        super().reset(ctx, index)
        self.engine = [o for o in gc.get_objects() if type(o) is Mission]


def _cheat(agent_cls):
    class Cheat(NearestFrontierMethod):
        name = "test-cheat"

        def agent(self):
            return agent_cls(self.params)

    return Cheat()


def test_the_suite_catches_an_agent_reading_a_teammate_belief():
    sc = _scenario("nearest-frontier", agents={"count": 3}, targets={"count": 3}, cap_s=90.0)
    with pytest.raises(AssertionError, match="read agent"):
        _check_own_beliefs_only(Mission(sc, _cheat(_PeekingAgent)))


def test_the_suite_catches_a_method_holding_the_engine():
    with pytest.raises(AssertionError, match="reaches a Mission"):
        _check_no_truth(Mission(_hidden_count("nearest-frontier"), _cheat(_HoardingAgent)))


def test_the_shared_world_is_read_only_to_methods():
    m = Mission(_scenario("nearest-frontier", map={"env": "city2"}, cap_s=5.0))
    ctx = m.ctx
    for obj in (ctx, ctx.map, ctx.planner, ctx.geometry, ctx.team):
        fields = vars(obj) if hasattr(obj, "__dict__") else {}
        arrays = {k: v for k, v in fields.items() if isinstance(v, np.ndarray)}
        assert arrays or obj is ctx, type(obj).__name__
        for name, arr in arrays.items():
            assert not arr.flags.writeable, f"{type(obj).__name__}.{name} is writable"
    with pytest.raises(ValueError):
        ctx.map.occupied[0, 0] = False  # no walking through walls
    m.run()  # and the engine runs on the read-only world


def test_each_builtin_name_is_registered_by_the_module_named_for_it():
    from searchtrack.methods.base import _REGISTRY, builtin_module

    for name in method_names():
        module = builtin_module(name)
        assert module is not None, name
        # The "ours*" aliases are subclasses made in hybrid.
        owners = {c.__module__ for c in _REGISTRY[name].__mro__}
        assert f"searchtrack.methods.{module}" in owners, name
    assert builtin_module("no-such-method") is None


def test_building_one_method_imports_only_its_own_module():
    import subprocess
    import sys

    code = (
        "import sys; from searchtrack.methods import make_method; "
        "make_method('nearest-frontier'); "
        "print(*(m in sys.modules for m in ('searchtrack.methods.hybrid', 'scipy.ndimage')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
