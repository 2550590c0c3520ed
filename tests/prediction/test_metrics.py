"""ADE and FDE against values worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.prediction import ade, fde
from searchtrack.prediction.metrics import summarise


def test_hand_computed_values():
    truth = np.zeros((2, 3, 2))
    pred = np.zeros((2, 3, 2))
    # Trajectory 0: errors of length 3 (3-4-5 triangle scaled), 0 and 5 → ADE 8/3, FDE 5.
    pred[0, 0] = [1.8, 2.4]
    pred[0, 2] = [3.0, 4.0]
    # Trajectory 1: every point off by 1 m along y → ADE 1, FDE 1.
    pred[1, :, 1] = 1.0
    np.testing.assert_allclose(ade(pred, truth), [8 / 3, 1.0])
    np.testing.assert_allclose(fde(pred, truth), [5.0, 1.0])
    s = summarise(pred, truth)
    assert s["ade_mean"] == pytest.approx((8 / 3 + 1) / 2)
    assert s["ade_std"] == pytest.approx((8 / 3 - 1) / 2)
    assert s["fde_mean"] == pytest.approx(3.0)
    assert s["fde_std"] == pytest.approx(2.0)


def test_ade_is_mean_distance_not_squared():
    truth = np.zeros((1, 2, 2))
    pred = np.array([[[2.0, 0.0], [0.0, 4.0]]])
    assert ade(pred, truth)[0] == pytest.approx(3.0)  # mean of 2 and 4, not of 4 and 16


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="both be"):
        ade(np.zeros((1, 15, 2)), np.zeros((1, 14, 2)))


def test_tracked_windows_are_kalman_estimates():
    """Track histories: the future is untouched, the past is a filter's estimate — close to
    the truth for small noise, further for large, the same for the same seed."""
    from searchtrack.prediction.datasets import dataset_windows
    from searchtrack.prediction.evaluation import tracked_windows

    w = dataset_windows("hotel")[:300]
    small = tracked_windows(w, noise_m=0.01, miss_prob=0.0, seed=1)
    big = tracked_windows(w, noise_m=0.5, miss_prob=0.3, seed=1)
    np.testing.assert_array_equal(small[:, 10:], w[:, 10:])
    np.testing.assert_array_equal(big, tracked_windows(w, noise_m=0.5, miss_prob=0.3, seed=1))
    err_small = np.abs(small[:, :10] - w[:, :10]).max(axis=-1).mean()
    err_big = np.abs(big[:, :10] - w[:, :10]).max(axis=-1).mean()
    assert err_small < 0.05 < err_big
    with pytest.raises(ValueError):
        tracked_windows(w, noise_m=0.0, miss_prob=0.1)
