"""The LSTM predictor: numpy inference matches torch, and the shipped model behaves."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.prediction import (
    DT_S,
    FUTURE_STEPS,
    PAST_STEPS,
    LSTMArchitecture,
    LSTMPredictor,
    load_predictor,
)
from searchtrack.prediction.datasets import dataset_windows, split_windows, subsample
from searchtrack.prediction.metrics import ade


def test_numpy_inference_matches_torch():
    torch = pytest.importorskip("torch")
    from searchtrack.prediction.lstm_net import LSTMNet, state_to_numpy

    arch = LSTMArchitecture(hidden_size=16, mlp_sizes=(24, 20), dropout=0.4)
    torch.manual_seed(0)
    net = LSTMNet(arch).eval()
    rng = np.random.default_rng(0)
    hist = np.cumsum(rng.normal(0, 0.2, (6, PAST_STEPS, 2)), axis=1) + np.array([5.0, -3.0])
    local = hist - hist[:, -1:]
    with torch.inference_mode():
        expected = net(torch.from_numpy(local.astype(np.float32))).numpy() + hist[:, -1:]
    got = LSTMPredictor(state_to_numpy(net), arch).predict(hist)
    np.testing.assert_allclose(got, expected, atol=1e-5)


def test_weights_of_the_wrong_size_are_rejected():
    pred = load_predictor("lstm")
    weights = {"lstm.weight_hh_l0": np.zeros((8, 2))}
    with pytest.raises(ValueError, match="lack"):
        LSTMPredictor(weights, pred.architecture)


@pytest.mark.parametrize("speed_mps", [0.2, 1.0])
def test_shipped_model_continues_straight_lines_closely(speed_mps):
    lstm = load_predictor("lstm")
    angles = np.deg2rad(np.arange(0, 360, 30))
    v = speed_mps * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    steps = np.arange(PAST_STEPS + FUTURE_STEPS)[None, :, None] * DT_S
    lines = np.array([10.0, -20.0]) + steps * v[:, None, :]
    err = ade(lstm.predict(lines[:, :PAST_STEPS]), lines[:, PAST_STEPS:])
    # Over 3 s the line runs 0.6 m (0.2 m/s) or 3 m (1 m/s); the model stays near it.
    assert err.max() < 0.15 * speed_mps * FUTURE_STEPS * DT_S
    assert np.median(err) < 0.08 * speed_mps * FUTURE_STEPS * DT_S


def test_shipped_model_beats_constant_velocity_on_held_out_synthetic_data():
    windows = subsample(dataset_windows("synthetic-test"), 400, np.random.default_rng(0))
    past, future = split_windows(windows)
    lstm_err = ade(load_predictor("lstm").predict(past), future).mean()
    cv_err = ade(load_predictor("cv").predict(past), future).mean()
    assert lstm_err < cv_err
