"""Holonomic kinematics: no agent moves faster than s_a, whatever the separation rule or a
velocity command does to the path it follows."""

import numpy as np

from searchtrack.sim.kinematics import Kinematics
from searchtrack.world.builtin import load_env
from searchtrack.world.planner import GridPlanner

DT = 0.2


def _team(start) -> Kinematics:
    return Kinematics(GridPlanner(load_env("open"), 0.2), np.array(start, float), 0.4, 0.5)


def _steps(kin: Kinematics, n: int) -> np.ndarray:
    moves = []
    for _ in range(n):
        before = kin.xy.copy()
        kin.move(DT)
        moves.append(np.hypot(*(kin.xy - before).T))
        for a, f in enumerate(kin.followers):
            if f is not None:
                np.testing.assert_array_equal(f.pos, kin.xy[a])  # a path goes on from the agent
    return np.array(moves)


def test_agents_that_meet_head_on_sidestep_at_most_at_full_speed():
    """Two agents on one line toward each other: the separation rule makes them sidestep.
    Before the fix a sidestepped agent's path went on from where the path had got to, and
    the next free step jumped back to it (up to 1.25 m in one 0.2 s step on ``room``)."""
    kin = _team([[10.0, 20.0], [14.0, 20.0]])
    kin.command(
        {0: np.array([[10.0, 20.0], [20.0, 20.0]]), 1: np.array([[14.0, 20.0], [4.0, 20.0]])},
        {},
        set(),
    )
    moves = _steps(kin, 60)
    assert moves.max() <= 0.4 * DT + 1e-9
    assert (np.abs(kin.xy[:, 1] - 20.0) > 1e-6).any()  # someone did sidestep
    assert kin.xy[0, 0] > 14.0 and kin.xy[1, 0] < 10.0  # and both got past


def test_a_path_resumes_from_where_a_velocity_command_left_the_agent():
    kin = _team([[10.0, 20.0]])
    kin.command({0: np.array([[10.0, 20.0], [20.0, 20.0]])}, {}, set())
    _steps(kin, 3)
    for _ in range(5):  # five steps straight up, the path kept
        kin.command({}, {0: np.array([0.0, 0.4])}, set())
        _steps(kin, 1)
    kin.command({}, {}, set())
    moves = _steps(kin, 10)
    assert moves.max() <= 0.4 * DT + 1e-9


def test_a_long_step_does_not_jump_a_thin_wall():
    from searchtrack.world.grid import OccupancyMap

    grid = np.zeros((10, 10), dtype=bool)
    grid[:, 5] = True  # a one-cell wall, x in [2.0, 2.4) m
    planner = GridPlanner(OccupancyMap(grid, 0.4, (0.0, 0.0), "wall"), 0.0)
    # 0.8 m in one step: both ends are free, the wall lies between.
    kin = Kinematics(planner, np.array([[1.8, 2.0], [1.8, 3.0]]), 4.0, 0.5)
    kin.command({}, {0: np.array([4.0, 0.0]), 1: np.array([0.0, 2.0])}, set())
    kin.move(0.2)
    np.testing.assert_array_equal(kin.xy[0], [1.8, 2.0])  # refused
    np.testing.assert_allclose(kin.xy[1], [1.8, 3.4])  # along the wall: taken
