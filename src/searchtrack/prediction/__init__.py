"""Trajectory prediction: predictors (constant velocity, LSTM, Gaussian processes), their data
sets, training and evaluation.

Every predictor maps (N, 10, 2) histories, 0.2 s apart in metres, to (N, 15, 2) futures::

    from searchtrack.prediction import load_predictor
    future = load_predictor("lstm").predict(histories)
"""

from searchtrack.prediction.base import (
    DT_S,
    FUTURE_STEPS,
    PAST_STEPS,
    PredictionInputError,
    Predictor,
)
from searchtrack.prediction.constant_velocity import ConstantVelocityPredictor
from searchtrack.prediction.gaussian_process import GaussianProcessPredictor
from searchtrack.prediction.lstm import LSTMArchitecture, LSTMPredictor
from searchtrack.prediction.metrics import ade, fde
from searchtrack.prediction.registry import PREDICTORS, available_predictors, load_predictor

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
