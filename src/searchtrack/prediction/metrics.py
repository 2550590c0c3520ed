"""Displacement errors of predicted trajectories.

ADE is the mean Euclidean (L2) distance between predicted and true points over the horizon; FDE
is the L2 distance at the last point. The paper names its ADE a "mean square error"; here ADE is
the mean L2 distance, the usual definition in trajectory prediction, in metres.
"""

from __future__ import annotations

import numpy as np


def _pointwise_l2(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    predicted = np.asarray(predicted, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if predicted.shape != truth.shape or predicted.ndim != 3 or predicted.shape[-1] != 2:
        raise ValueError(
            f"predicted and truth must both be (N, T, 2); got {predicted.shape} and {truth.shape}"
        )
    return np.linalg.norm(predicted - truth, axis=-1)


def ade(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Average displacement error per trajectory, (N,) [m]: mean over t of ‖p̂_t − p_t‖₂."""
    return _pointwise_l2(predicted, truth).mean(axis=1)


def fde(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Final displacement error per trajectory, (N,) [m]: ‖p̂_T − p_T‖₂ at the last point."""
    return _pointwise_l2(predicted, truth)[:, -1]


def summarise(predicted: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Mean and (population) standard deviation of ADE and FDE over trajectories [m]."""
    a, f = ade(predicted, truth), fde(predicted, truth)
    return {
        "ade_mean": float(a.mean()),
        "ade_std": float(a.std()),
        "fde_mean": float(f.mean()),
        "fde_std": float(f.std()),
    }
