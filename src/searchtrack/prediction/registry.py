"""Predictors by name: :func:`load_predictor`."""

from __future__ import annotations

from collections.abc import Callable

from searchtrack.errors import UnknownNameError
from searchtrack.prediction.base import Predictor
from searchtrack.prediction.constant_velocity import ConstantVelocityPredictor
from searchtrack.prediction.lstm import LSTMPredictor, shipped_weights_path

SHIPPED_LSTM_WEIGHTS = {
    "lstm": "lstm_pedestrian",
    "lstm-all": "lstm_all",
    "lstm-track": "lstm_track",
    "lstm-ade": "lstm_ade",
    "lstm-drift": "lstm_drift",
}
"""Registry name → stem of the shipped weights in ``searchtrack/data/predictors/``."""


def _lstm(name: str) -> Callable[[], Predictor]:
    return lambda: LSTMPredictor.from_file(shipped_weights_path(SHIPPED_LSTM_WEIGHTS[name]), name)


GP_KERNELS = ("matern", "rbf", "rq", "exp", "linear")
"""Base kernels of the ``gp-*`` predictors: the keys of
:data:`searchtrack.prediction.gaussian_process.KERNELS`, named here so that reading the registry
does not import scikit-learn."""


def online_around(network: Predictor, name: str = "lstm-online", eta: float = 1.0) -> Predictor:
    """``lstm-online``'s learner around ``network`` (``lstm-online`` itself: ``lstm-ade``): its
    experts are ``linear-online``, ``network``, ``cv-last`` and ``cv``, in that order."""
    from searchtrack.prediction.online import OnlinePredictor, SceneLinearPredictor

    experts = (SceneLinearPredictor(), network, load_predictor("cv-last"), load_predictor("cv"))
    return OnlinePredictor(experts, name, eta=eta)


def _scene_linear() -> Predictor:
    from searchtrack.prediction.online import SceneLinearPredictor

    return SceneLinearPredictor()


def _online() -> Predictor:
    return online_around(_lstm("lstm-ade")())


def _gp(kernel: str) -> Callable[[], Predictor]:
    def make() -> Predictor:
        from searchtrack.prediction.gaussian_process import GaussianProcessPredictor

        return GaussianProcessPredictor(kernel)

    return make


def _cv(fit_steps: int, name: str) -> Callable[[], Predictor]:
    def make() -> Predictor:
        cv = ConstantVelocityPredictor(fit_steps)
        cv.name = name
        return cv

    return make


CV_VARIANTS = {"cv-last": 2, "cv-k3": 3, "cv-k6": 6}
"""Constant-velocity baselines besides ``cv`` (least squares over the whole 10-point window):
registry name → points the velocity is fitted to (2: the last step's velocity)."""

PREDICTORS: dict[str, Callable[[], Predictor]] = {
    "cv": ConstantVelocityPredictor,
    **{name: _cv(k, name) for name, k in CV_VARIANTS.items()},
    "lstm": _lstm("lstm"),
    "lstm-all": _lstm("lstm-all"),
    "lstm-track": _lstm("lstm-track"),
    "lstm-ade": _lstm("lstm-ade"),
    "lstm-drift": _lstm("lstm-drift"),
    "lstm-online": _online,
    "linear-online": _scene_linear,
    **{f"gp-{k}": _gp(k) for k in GP_KERNELS},
}
"""Name → factory of every registered predictor."""


def available_predictors() -> tuple[str, ...]:
    """Registered predictor names."""
    return tuple(PREDICTORS)


def load_predictor(name: str) -> Predictor:
    """A new predictor by registry name.

    The ``lstm*`` predictors read the weights shipped in the package (local files only).

    Raises:
        UnknownNameError: ``name`` is not registered (the message lists the known names).
    """
    try:
        factory = PREDICTORS[name]
    except KeyError:
        raise UnknownNameError("predictor", name, list(PREDICTORS)) from None
    return factory()
