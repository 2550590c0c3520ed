"""The LSTM predictor: numpy inference matches torch, and the shipped model behaves."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.prediction import (
    DT_S,
    FUTURE_STEPS,
    PAST_STEPS,
    ConstantVelocityPredictor,
    LSTMArchitecture,
    LSTMPredictor,
    load_predictor,
)
from searchtrack.prediction.datasets import dataset_windows, split_windows, subsample
from searchtrack.prediction.metrics import ade


@pytest.mark.parametrize(
    ("velocity_inputs", "cv_residual", "heading_frame"),
    [
        (False, False, False),
        (False, True, False),
        (True, False, False),
        (True, True, False),
        (False, False, True),
        (True, True, True),
    ],
)
def test_numpy_inference_matches_torch(velocity_inputs, cv_residual, heading_frame):
    torch = pytest.importorskip("torch")
    from searchtrack.prediction.lstm_net import LSTMNet, state_to_numpy

    arch = LSTMArchitecture(16, (24, 20), 0.4, velocity_inputs, cv_residual, heading_frame)
    torch.manual_seed(0)
    net = LSTMNet(arch).eval()
    rng = np.random.default_rng(0)
    hist = np.cumsum(rng.normal(0, 0.2, (6, PAST_STEPS, 2)), axis=1) + np.array([5.0, -3.0])
    hist[0] = hist[0, -1]  # one target that has not moved: no heading, no turn
    local = hist - hist[:, -1:]
    with torch.inference_mode():
        expected = net(torch.from_numpy(local.astype(np.float32))).numpy() + hist[:, -1:]
    got = LSTMPredictor(state_to_numpy(net), arch).predict(hist)
    np.testing.assert_allclose(got, expected, atol=1e-5)


def test_the_heading_frame_makes_the_network_rotation_invariant():
    torch = pytest.importorskip("torch")
    from searchtrack.prediction.base import rotation_matrices
    from searchtrack.prediction.lstm_net import LSTMNet, state_to_numpy

    rng = np.random.default_rng(2)
    hist = np.cumsum(rng.normal(0.1, 0.2, (5, PAST_STEPS, 2)), axis=1)
    turn = rotation_matrices(np.array([1.1]))[0]
    turned = hist @ turn.T
    for heading_frame in (False, True):
        arch = LSTMArchitecture(8, (8, 8), 0.0, True, True, heading_frame)
        torch.manual_seed(0)
        model = LSTMPredictor(state_to_numpy(LSTMNet(arch)), arch)
        gap = np.abs(model.predict(turned) - model.predict(hist) @ turn.T).max()
        # An untrained network is not equivariant by itself; in the heading frame it is.
        assert (gap < 1e-5) if heading_frame else (gap > 1e-3)


def test_cv_residual_with_a_silent_network_is_constant_velocity():
    pytest.importorskip("torch")
    from searchtrack.prediction.lstm_net import LSTMNet, state_to_numpy

    arch = LSTMArchitecture(8, (8, 8), 0.4, True, True)
    weights = state_to_numpy(LSTMNet(arch))
    weights["mlp.6.weight"][:] = 0.0
    weights["mlp.6.bias"][:] = 0.0
    rng = np.random.default_rng(1)
    hist = np.cumsum(rng.normal(0, 0.2, (4, PAST_STEPS, 2)), axis=1)
    np.testing.assert_allclose(
        LSTMPredictor(weights, arch).predict(hist),
        ConstantVelocityPredictor().predict(hist),
        atol=1e-12,
    )


def test_weights_that_do_not_fit_are_rejected():
    with pytest.raises(ValueError, match="lack"):
        LSTMPredictor({"lstm.weight_hh_l0": np.zeros((8, 2))})
    pytest.importorskip("torch")
    from searchtrack.prediction.lstm_net import LSTMNet, state_to_numpy

    weights = state_to_numpy(LSTMNet(LSTMArchitecture(8, (8, 8), velocity_inputs=False)))
    with pytest.raises(ValueError, match="hidden_size=16"):
        LSTMPredictor(weights, LSTMArchitecture(16, (8, 8), velocity_inputs=False))
    with pytest.raises(ValueError, match="2 inputs per step"):
        LSTMPredictor(weights, LSTMArchitecture(8, (8, 8), velocity_inputs=True))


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
