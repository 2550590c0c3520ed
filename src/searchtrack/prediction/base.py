"""The predictor role: constants, the abstract base and input checking.

A predictor maps the last ``PAST_STEPS`` observed positions of each target to its next
``FUTURE_STEPS`` positions, all ``DT_S`` apart, in metres, batched over targets.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from searchtrack.errors import SearchtrackError

PAST_STEPS = 10
"""Observed positions fed to a predictor [samples]."""
FUTURE_STEPS = 15
"""Predicted positions returned by a predictor [samples]."""
DT_S = 0.2
"""Time between consecutive positions, past and future [s]."""


class PredictionInputError(SearchtrackError, ValueError):
    """Histories of the wrong shape, type, or with non-finite values."""


def check_histories(histories: object) -> np.ndarray:
    """Return ``histories`` as a float64 array of shape (N, PAST_STEPS, 2), or raise.

    Raises:
        PredictionInputError: the input is not numeric, not (N, 10, 2), or holds NaN/inf.
    """
    return check_points(histories, PAST_STEPS, "histories")


def check_points(values: object, steps: int, what: str) -> np.ndarray:
    """Return ``values`` as a float64 array of shape (N, steps, 2), or raise (``what`` names
    them in the message).

    Raises:
        PredictionInputError: the input is not numeric, not (N, steps, 2), or holds NaN/inf.
    """
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PredictionInputError(f"{what} must be a numeric array: {exc}") from None
    if arr.ndim != 3 or arr.shape[1:] != (steps, 2):
        raise PredictionInputError(f"{what} must have shape (N, {steps}, 2) [m]; got {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).any(axis=(1, 2)).sum())
        raise PredictionInputError(f"{what} hold NaN or inf values in {bad} of {len(arr)} rows")
    return arr


def to_local(histories: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shift each history so its last observed point is the origin.

    Returns:
        ``(local, origin)``: ``local`` has the shape of ``histories``; ``origin`` is (N, 1, 2),
        the last observed point of each row [m].
    """
    origin = histories[:, -1:, :]
    return histories - origin, origin


def rotation_matrices(angles_rad: np.ndarray) -> np.ndarray:
    """Stack of 2×2 counter-clockwise rotation matrices, shape (len(angles), 2, 2)."""
    c, s = np.cos(angles_rad), np.sin(angles_rad)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


class Predictor(ABC):
    """Predicts future positions of many targets at once.

    Subclasses implement :meth:`_predict` on checked input; callers use :meth:`predict`.
    """

    name: str = "predictor"
    """Registry name of the predictor (e.g. ``"cv"``, ``"lstm"``)."""
    learns_online: bool = False
    """Whether it learns from the scene as it goes (:mod:`searchtrack.prediction.online`): such
    a predictor keeps state, so each user needs its own instance, and it is scored in time
    order."""

    def predict(self, histories: np.ndarray) -> np.ndarray:
        """Predict the next positions of every target.

        Args:
            histories: (N, PAST_STEPS, 2) observed positions [m], oldest first, DT_S apart.

        Returns:
            (N, FUTURE_STEPS, 2) predicted positions [m]; row k of the horizon is
            (k + 1)·DT_S after the last observed point.

        Raises:
            PredictionInputError: bad shape, type or non-finite values.
        """
        arr = check_histories(histories)
        if len(arr) == 0:
            return np.zeros((0, FUTURE_STEPS, 2))
        out = self._predict(arr)
        return np.asarray(out, dtype=np.float64).reshape(len(arr), FUTURE_STEPS, 2)

    @abstractmethod
    def _predict(self, histories: np.ndarray) -> np.ndarray:
        """Predict from a checked, non-empty (N, PAST_STEPS, 2) float64 array."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"
