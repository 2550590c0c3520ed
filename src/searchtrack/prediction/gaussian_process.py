"""Gaussian-process regression baselines (the paper's Table 4 kernels), via scikit-learn.

For each target and each axis independently, a GP over time is fitted to the 10 observed
coordinates and its posterior mean at the 15 future times is the prediction. Choices:

- input: time in seconds, with the last observation at t = 0 (past at −1.8 … 0 s, future at
  0.2 … 3.0 s);
- output: the coordinate minus the last observed one (rounded to a nanometre, so that a
  history's fit does not depend on where on the map it lies), then ``normalize_y=True`` (sklearn
  subtracts the mean of the 10 values and divides by their standard deviation), so the prior
  mean is the history's mean and kernel amplitudes are in units of its spread;
- kernel: ``ConstantKernel × base + WhiteKernel``: the constant sets the amplitude, the white
  kernel absorbs measurement noise (its level is fitted, bounded to [1e-6, 1] in normalised
  units);
- hyperparameters: maximum marginal likelihood with L-BFGS-B from sklearn's defaults, no
  restarts (restarts multiply the cost and change little on 10 points).

Stationary kernels (Matérn, RBF, RQ, exponential) revert to the history's mean beyond a few
length-scales, which is why they extrapolate poorly over 3 s; the linear (dot-product) kernel
extrapolates a trend. Fitting costs tens of milliseconds per target, so these are baselines for
offline comparison rather than for the simulation loop.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import (
    RBF,
    ConstantKernel,
    DotProduct,
    Kernel,
    Matern,
    RationalQuadratic,
    WhiteKernel,
)

from searchtrack.prediction.base import DT_S, FUTURE_STEPS, PAST_STEPS, Predictor

_LENGTH_BOUNDS_S = (0.05, 100.0)

KERNELS: dict[str, Callable[[], Kernel]] = {
    "matern": lambda: Matern(length_scale=1.0, length_scale_bounds=_LENGTH_BOUNDS_S, nu=1.5),
    "rbf": lambda: RBF(length_scale=1.0, length_scale_bounds=_LENGTH_BOUNDS_S),
    "rq": lambda: RationalQuadratic(
        length_scale=1.0, alpha=1.0, length_scale_bounds=_LENGTH_BOUNDS_S
    ),
    "exp": lambda: Matern(length_scale=1.0, length_scale_bounds=_LENGTH_BOUNDS_S, nu=0.5),
    "linear": lambda: DotProduct(sigma_0=1.0, sigma_0_bounds=(1e-3, 1e3)),
}
"""Base kernels by short name: Matérn ν=1.5, RBF, rational quadratic, exponential (Matérn
ν=0.5), linear (dot product)."""


def make_kernel(kernel: str) -> Kernel:
    """``ConstantKernel × KERNELS[kernel] + WhiteKernel``."""
    return ConstantKernel(1.0, (1e-3, 1e3)) * KERNELS[kernel]() + WhiteKernel(
        noise_level=1e-2, noise_level_bounds=(1e-6, 1.0)
    )


class GaussianProcessPredictor(Predictor):
    """One scikit-learn GP per target and axis, over time, fitted on the observed points.

    Args:
        kernel: a key of :data:`KERNELS`.
    """

    def __init__(self, kernel: str = "matern") -> None:
        if kernel not in KERNELS:
            raise ValueError(f"unknown GP kernel {kernel!r}; known: {', '.join(KERNELS)}")
        self.kernel = kernel
        self.name = f"gp-{kernel}"
        self._t_past = ((np.arange(PAST_STEPS) - (PAST_STEPS - 1)) * DT_S)[:, None]  # [s]
        self._t_future = (np.arange(1, FUTURE_STEPS + 1) * DT_S)[:, None]  # [s]

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        out = np.empty((len(histories), FUTURE_STEPS, 2))
        last = histories[:, -1, :]
        with warnings.catch_warnings():
            # Bounds reached on 10 points are expected and harmless; keep the console quiet.
            warnings.simplefilter("ignore", ConvergenceWarning)
            for n in range(len(histories)):
                for d in range(2):
                    # Rounded to a nanometre: the same history anywhere on the map gives
                    # bit for bit the same data, so the same fit (the hyperparameter search
                    # would otherwise follow rounding-level differences of the subtraction).
                    y = np.round(histories[n, :, d] - last[n, d], 9)
                    gp = GaussianProcessRegressor(kernel=make_kernel(self.kernel), normalize_y=True)
                    gp.fit(self._t_past, y)
                    out[n, :, d] = gp.predict(self._t_future) + last[n, d]
        return out
