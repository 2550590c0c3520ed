"""Predictors by name: :func:`load_predictor`."""

from __future__ import annotations

from collections.abc import Callable

from searchtrack.errors import UnknownNameError
from searchtrack.prediction.base import Predictor
from searchtrack.prediction.constant_velocity import ConstantVelocityPredictor
from searchtrack.prediction.gaussian_process import KERNELS, GaussianProcessPredictor
from searchtrack.prediction.lstm import LSTMPredictor, shipped_weights_path

SHIPPED_LSTM_WEIGHTS = {"lstm": "lstm_pedestrian", "lstm-drift": "lstm_drift"}
"""Registry name → stem of the shipped weights in ``searchtrack/data/predictors/``."""


def _lstm(name: str) -> Callable[[], Predictor]:
    return lambda: LSTMPredictor.from_file(shipped_weights_path(SHIPPED_LSTM_WEIGHTS[name]), name)


def _gp(kernel: str) -> Callable[[], Predictor]:
    return lambda: GaussianProcessPredictor(kernel)


PREDICTORS: dict[str, Callable[[], Predictor]] = {
    "cv": ConstantVelocityPredictor,
    "lstm": _lstm("lstm"),
    "lstm-drift": _lstm("lstm-drift"),
    **{f"gp-{k}": _gp(k) for k in KERNELS},
}
"""Name → factory of every registered predictor."""


def available_predictors() -> tuple[str, ...]:
    """Registered predictor names."""
    return tuple(PREDICTORS)


def load_predictor(name: str) -> Predictor:
    """A new predictor by registry name.

    ``lstm`` and ``lstm-drift`` read the weights shipped in the package (local files only).

    Raises:
        UnknownNameError: ``name`` is not registered (the message lists the known names).
    """
    try:
        factory = PREDICTORS[name]
    except KeyError:
        raise UnknownNameError("predictor", name, list(PREDICTORS)) from None
    return factory()
