"""Constant-velocity prediction: the straight-line extrapolation a Kalman filter makes."""

from __future__ import annotations

import numpy as np

from searchtrack.prediction.base import DT_S, FUTURE_STEPS, PAST_STEPS, Predictor


class ConstantVelocityPredictor(Predictor):
    """Extrapolate each target at its least-squares velocity from its last observed point.

    The velocity is the slope of an ordinary least-squares line fitted, per axis, to the last
    ``fit_steps`` observed points against time:

        v = Σ_k (t_k − t̄)(p_k − p̄) / Σ_k (t_k − t̄)²,

    and the prediction is p_{T+j} = p_T + v · j·DT_S for j = 1..FUTURE_STEPS. Least squares is
    used rather than the last difference because it averages out measurement noise; on an exact
    straight line at constant speed both give the same velocity, so such a history is continued
    exactly. ``fit_steps=2`` gives the last-difference velocity.
    """

    name = "cv"

    def __init__(self, fit_steps: int = PAST_STEPS) -> None:
        if not 2 <= fit_steps <= PAST_STEPS:
            raise ValueError(f"fit_steps must be in [2, {PAST_STEPS}]; got {fit_steps}")
        self.fit_steps = fit_steps
        t = np.arange(fit_steps, dtype=np.float64) * DT_S
        tc = t - t.mean()
        # Weights w_k with v = Σ w_k p_k (they sum to zero, so the mean of p drops out).
        self._weights = tc / np.dot(tc, tc)  # [1/s]
        self._horizon_s = np.arange(1, FUTURE_STEPS + 1, dtype=np.float64) * DT_S

    def velocities(self, histories: np.ndarray) -> np.ndarray:
        """Least-squares velocity of each history, (N, 2) [m/s]; input must already be checked."""
        # Relative to the last point (Σ w_k = 0 makes this the same fit): a target that has not
        # moved then gets exactly zero velocity, not rounding noise.
        rel = histories[:, -self.fit_steps :, :] - histories[:, -1:, :]
        return np.einsum("k,nkd->nd", self._weights, rel)

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        v = self.velocities(histories)
        return histories[:, -1:, :] + self._horizon_s[None, :, None] * v[:, None, :]
