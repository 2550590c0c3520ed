"""Candidate trajectories and the spread distance (planning/trajectories.py)."""

import numpy as np
import pytest

from searchtrack.planning.trajectories import (
    cap_step_speed,
    heading_velocity,
    positions_along,
    pursuit_positions,
    spread_distance,
    velocity_rollouts,
)


def test_velocity_rollouts_move_at_constant_velocity():
    traj = velocity_rollouts(np.array([1.0, 2.0]), np.array([[0.4, 0.0], [0.0, -0.2]]),
                             np.array([0.2, 0.4]))  # fmt: skip
    np.testing.assert_allclose(traj[0], [[1.08, 2.0], [1.16, 2.0]])
    np.testing.assert_allclose(traj[1], [[1.0, 1.96], [1.0, 1.92]])


def test_pursuit_stops_short_of_the_aim_and_never_overshoots():
    aims = np.tile([[5.0, 0.0]], (30, 1))
    pos = pursuit_positions(np.zeros(2), aims, 0.08, 1.0)
    steps = np.hypot(*np.diff(np.vstack([[0.0, 0.0], pos]), axis=0).T)
    assert steps.max() <= 0.08 + 1e-12
    np.testing.assert_allclose(pos[-1], [2.4, 0.0])  # 30 steps of 0.08 m
    far = pursuit_positions(np.zeros(2), np.tile([[1.5, 0.0]], (30, 1)), 0.08, 1.0)
    np.testing.assert_allclose(far[-1], [0.5, 0.0])  # stopped 1 m short


def test_heading_velocity_slows_to_stop_at_the_standoff():
    v = heading_velocity(np.zeros(2), np.array([3.0, 4.0]), 1.0, 0.4, 0.2)
    np.testing.assert_allclose(v, [0.24, 0.32])  # full speed, toward the point
    v = heading_velocity(np.zeros(2), np.array([1.04, 0.0]), 1.0, 0.4, 0.2)
    np.testing.assert_allclose(v, [0.2, 0.0])  # 0.04 m to go in one 0.2 s step
    assert not heading_velocity(np.zeros(2), np.array([0.9, 0.0]), 1.0, 0.4, 0.2).any()


def test_positions_along_a_polyline_clip_at_its_end():
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 3.0]])
    pts = positions_along(path, np.array([1.0, 2.5, 10.0]))
    np.testing.assert_allclose(pts, [[1.0, 0.0], [2.0, 0.5], [2.0, 3.0]])


def test_cap_step_speed_keeps_directions_and_bounds_steps():
    path = np.array([[1.0, 0.0], [1.0, 0.1], [4.0, 0.1]])
    capped = cap_step_speed(np.zeros(2), path, 0.5)
    steps = np.diff(np.vstack([[0.0, 0.0], capped]), axis=0)
    np.testing.assert_allclose(steps, [[0.5, 0.0], [0.0, 0.1], [0.5, 0.0]])


def test_spread_distance_of_trajectories_and_goals():
    others = np.array([[0.0, 0.0], [10.0, 0.0]])
    cand = np.array([[[3.0, 4.0], [6.0, 0.0]], [[5.0, 0.0], [5.0, 5.0]]])
    np.testing.assert_allclose(spread_distance(cand, others), [4.0, 5.0])
    np.testing.assert_allclose(spread_distance(np.array([[1.0, 0.0]]), others), [1.0])
    assert spread_distance(cand, np.zeros((0, 2))) == pytest.approx([np.inf, np.inf])
