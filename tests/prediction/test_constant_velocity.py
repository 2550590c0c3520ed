"""Constant-velocity prediction."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.prediction import DT_S, FUTURE_STEPS, PAST_STEPS, ConstantVelocityPredictor


def straight_line(start, velocity, steps):
    return np.asarray(start) + np.arange(steps)[:, None] * DT_S * np.asarray(velocity)


@pytest.mark.parametrize("fit_steps", [2, 5, PAST_STEPS])
def test_continues_a_straight_line_exactly(fit_steps):
    v = np.array([0.13, -0.07])
    line = straight_line([3.0, 4.0], v, PAST_STEPS + FUTURE_STEPS)
    out = ConstantVelocityPredictor(fit_steps).predict(line[None, :PAST_STEPS])
    np.testing.assert_allclose(out[0], line[PAST_STEPS:], rtol=0, atol=1e-12)


def test_stationary_target_stays_put():
    hist = np.full((1, PAST_STEPS, 2), 7.5)
    np.testing.assert_array_equal(ConstantVelocityPredictor().predict(hist)[0], 7.5)


def test_least_squares_averages_noise_the_last_difference_does_not():
    # A wobble on the last point only: the last difference doubles the speed, the fit does not.
    line = straight_line([0.0, 0.0], [1.0, 0.0], PAST_STEPS)
    line[-1, 0] += 0.2
    v_ls = ConstantVelocityPredictor().velocities(line[None])[0]
    v_last = ConstantVelocityPredictor(fit_steps=2).velocities(line[None])[0]
    assert v_last[0] == pytest.approx(2.0)
    assert 1.0 < v_ls[0] < 1.3


def test_rotation_equivariant():
    rng = np.random.default_rng(0)
    hist = np.cumsum(rng.normal(size=(4, PAST_STEPS, 2)), axis=1)
    a = 0.7
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    p = ConstantVelocityPredictor()
    np.testing.assert_allclose(p.predict(hist @ rot.T), p.predict(hist) @ rot.T, atol=1e-12)


def test_fit_steps_is_checked():
    with pytest.raises(ValueError, match="fit_steps"):
        ConstantVelocityPredictor(1)
