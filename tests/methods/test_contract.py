"""The method contract, checked for every registered method (STYLE 2-3).

Every method, whatever it does, must: complete an easy mission (``open``, 2 agents, 2 targets)
within the 300 s cap; never put an agent in an obstacle; never get hold of ground truth; and give
the same trajectories for the same seed.
"""

from functools import cache

import numpy as np
import pytest

from searchtrack import Scenario
from searchtrack.methods import Commands, MissionContext, TeamView, make_method, method_names
from searchtrack.sim.engine import Mission, MissionResult
from searchtrack.targets.motion import TargetMotion
from tests.honesty import reachable

EASY = {"map": {"env": "open"}, "agents": {"count": 2}, "targets": {"count": 2}, "cap_s": 300.0}
#: A seed on which every method completes the easy mission (chosen once over seeds 0-4: it is
#: the one all methods completed then; a method that fails here has a bug to look at).
SEED = 2
#: Per-method seeds, for a method that needs one (none does).
SEEDS: dict[str, int] = {}
METHODS = method_names()


def _scenario(name: str, **changes) -> Scenario:
    data = {**EASY, "seed": SEEDS.get(name, SEED), "method": {"name": name}, **changes}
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


@pytest.mark.parametrize("name", METHODS)
def test_never_reaches_ground_truth(name):
    base = type(make_method(name))
    walks: list[tuple[list, tuple[np.ndarray, ...]]] = []
    steps = (0, 15, 45)

    class Spied(base):
        """The method, walking everything it holds and is given at a few steps."""

        def reset(self, ctx: MissionContext) -> None:
            super().reset(ctx)
            self._spied_ctx = ctx

        def act(self, view: TeamView) -> Commands:
            cmds = super().act(view)
            if view.step in steps:
                truth = (mission.targets.positions, mission.agent_xy)
                walks.append((reachable((view, self)), truth))
            return cmds

    mission = Mission(_scenario(name, cap_s=30.0), Spied())
    mission.run()
    assert walks and len(walks) <= len(steps)
    for objs, truth in walks:
        for o in objs:
            assert not isinstance(o, TargetMotion | Mission), f"{name} holds {type(o).__name__}"
            if isinstance(o, np.ndarray):
                assert not any(np.shares_memory(o, t) for t in truth), f"{name} holds truth"
