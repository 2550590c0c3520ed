"""Loading predictors by name, offline."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from searchtrack.errors import UnknownNameError
from searchtrack.prediction import (
    DT_S,
    FUTURE_STEPS,
    PAST_STEPS,
    ConstantVelocityPredictor,
    GaussianProcessPredictor,
    LSTMPredictor,
    available_predictors,
    load_predictor,
)
from searchtrack.prediction.lstm import shipped_weights_path
from searchtrack.prediction.registry import SHIPPED_LSTM_WEIGHTS


def test_constants_match_the_spec():
    assert (PAST_STEPS, FUTURE_STEPS, DT_S) == (10, 15, 0.2)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(UnknownNameError) as info:
        load_predictor("kalman-magic")
    message = str(info.value)
    assert "kalman-magic" in message
    for name in available_predictors():
        assert name in message


@pytest.mark.parametrize(
    ("name", "cls"),
    [
        ("cv", ConstantVelocityPredictor),
        ("lstm", LSTMPredictor),
        ("lstm-drift", LSTMPredictor),
        ("gp-matern", GaussianProcessPredictor),
        ("gp-linear", GaussianProcessPredictor),
    ],
)
def test_names_map_to_their_families(name, cls):
    p = load_predictor(name)
    assert type(p) is cls
    assert p.name == name


def test_gp_kernels_are_the_papers():
    kernels = {n: load_predictor(n).kernel for n in available_predictors() if n.startswith("gp-")}
    assert kernels == {
        "gp-matern": "matern",
        "gp-rbf": "rbf",
        "gp-rq": "rq",
        "gp-exp": "exp",
        "gp-linear": "linear",
    }


@pytest.mark.parametrize("name", list(SHIPPED_LSTM_WEIGHTS))
def test_shipped_weights_load_without_network(monkeypatch, name):
    def no_network(*args, **kwargs):
        raise AssertionError("a predictor tried to open a network socket")

    monkeypatch.setattr(socket, "socket", no_network)
    monkeypatch.setattr(socket, "create_connection", no_network)
    predictor = load_predictor(name)
    out = predictor.predict(np.zeros((2, PAST_STEPS, 2)))
    assert out.shape == (2, FUTURE_STEPS, 2)


@pytest.mark.parametrize("name", list(SHIPPED_LSTM_WEIGHTS))
def test_shipped_weights_are_small_and_documented(name):
    path = shipped_weights_path(SHIPPED_LSTM_WEIGHTS[name])
    assert path.stat().st_size < 1_000_000
    meta = load_predictor(name).metadata
    assert meta["name"] == name
    # Each shipped file records the preset it was trained with, and that preset is unchanged.
    from searchtrack.prediction.training import PRESETS

    assert meta["training"] == PRESETS[name].model_dump(mode="json", exclude={"output", "progress"})
    assert meta["epochs_run"] <= meta["training"]["epochs"]
    assert len(meta["loss_history"]) == meta["epochs_run"]
    assert meta["test_metrics"]
    if meta["training"]["val_fraction"] > 0:
        val = meta["validation"]
        assert len(val["ade_history"]) == meta["epochs_run"]
        assert val["ade_history"][val["best_epoch"] - 1] == min(val["ade_history"])
    else:
        assert meta["epochs_run"] == meta["training"]["epochs"]


def test_cv_variants_fit_their_own_window():
    """cv-last uses the last step only, cv-k3/cv-k6 the last 3/6 points, cv all 10: on a
    history that turns, each continues its own stretch of it."""
    t = np.arange(10) * 0.2
    hist = np.stack([t, t**2], axis=1)[None]  # ever steeper
    last = {}
    for name, k in [("cv-last", 2), ("cv-k3", 3), ("cv-k6", 6), ("cv", 10)]:
        p = load_predictor(name)
        assert type(p) is ConstantVelocityPredictor and p.name == name and p.fit_steps == k
        last[name] = p.predict(hist)[0, -1, 1]
    # The shorter the window, the steeper the slope it fits.
    assert last["cv-last"] > last["cv-k3"] > last["cv-k6"] > last["cv"]
