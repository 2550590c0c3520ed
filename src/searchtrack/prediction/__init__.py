"""Trajectory prediction: predictors (constant velocity, LSTM, Gaussian processes), their data
sets, training and evaluation.

Every predictor maps (N, 10, 2) histories, 0.2 s apart in metres, to (N, 15, 2) futures::

    from searchtrack.prediction import load_predictor
    future = load_predictor("lstm").predict(histories)

The Gaussian-process predictors need scikit-learn, which takes about a second to import: it is
imported only when one of them is first asked for, never by a mission that does not use one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from searchtrack.prediction.base import (
    DT_S,
    FUTURE_STEPS,
    PAST_STEPS,
    PredictionInputError,
    Predictor,
)
from searchtrack.prediction.constant_velocity import ConstantVelocityPredictor
from searchtrack.prediction.lstm import LSTMArchitecture, LSTMPredictor
from searchtrack.prediction.metrics import ade, fde
from searchtrack.prediction.registry import PREDICTORS, available_predictors, load_predictor

if TYPE_CHECKING:
    from searchtrack.prediction.gaussian_process import GaussianProcessPredictor

__all__ = [
    "DT_S",
    "FUTURE_STEPS",
    "PAST_STEPS",
    "PREDICTORS",
    "ConstantVelocityPredictor",
    "GaussianProcessPredictor",
    "LSTMArchitecture",
    "LSTMPredictor",
    "PredictionInputError",
    "Predictor",
    "ade",
    "available_predictors",
    "fde",
    "load_predictor",
]


def __getattr__(name: str) -> object:
    """Import :class:`GaussianProcessPredictor` (and scikit-learn) on first use."""
    if name == "GaussianProcessPredictor":
        from searchtrack.prediction.gaussian_process import GaussianProcessPredictor

        return GaussianProcessPredictor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
