"""nearest-frontier behaves as documented and stays honest."""

from pathlib import Path

import numpy as np

from searchtrack import Scenario
from searchtrack.methods import make_method, method_names
from searchtrack.planning.frontiers import frontier_mask
from searchtrack.sim.engine import Mission


def test_registered_and_parameters_validated():
    assert "nearest-frontier" in method_names()
    m = make_method("nearest-frontier", {"standoff_m": 2.0})
    assert m.params.standoff_m == 2.0


def test_first_goal_is_a_frontier_near_the_agent():
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 1},
            "targets": {"count": 1},
            "cap_s": 2.0,
            "seed": 3,
        }
    )
    mission = Mission(sc)
    mission.reset()
    agent = mission.agents[0]
    decide, seen = agent.decide, []

    def watched(view, inbox):
        belief = view.belief.search().copy()  # what the agent knew when it chose
        command = decide(view, inbox)
        seen.append((agent.goal, belief))
        return command

    agent.decide = watched  # type: ignore[method-assign]
    mission.step()
    goal, belief = seen[0]
    assert goal >= 0
    assert frontier_mask(belief, mission.geometry.neighbours, agent.u)[goal]
    start = mission.ctx.start[0]
    # The goal lies at the edge of what the agent has seen from its start (about its range).
    d = np.hypot(*(mission.geometry.cell_xy[goal] - start))
    assert 1.0 < d <= mission.team.range_m[0] + 2.0


def test_completes_an_open_mission_and_clears_by_approaching():
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 3},
            "targets": {"count": 2},
            "cap_s": 300.0,
            "seed": 1,
        }
    )
    r = Mission(sc).run()
    assert r.metrics["completed"]
    # Clearing needs tr(P) <= 2 m^2: the clearing agent is close to the target then.
    for k in range(2):
        i = np.searchsorted(r.times, r.clear_s[k])
        d = np.hypot(*(r.agent_xy[i] - r.target_xy[i - 1, k]).T).min()
        assert d < 5.0


def test_example_scenario_file_documents_the_defaults():
    example = Path(__file__).parents[2] / "examples" / "scenario.toml"
    assert Scenario.from_toml(example) == Scenario()
