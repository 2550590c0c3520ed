"""A tiny, fast training run exercises the whole pipeline."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydantic import ValidationError

pytest.importorskip("torch")

from searchtrack.prediction import LSTMPredictor
from searchtrack.prediction.datasets import dataset_windows, load_tracks, split_windows, subsample
from searchtrack.prediction.metrics import summarise
from searchtrack.prediction.training import (
    PRESETS,
    TrainConfig,
    split_tracks,
    train_predictor,
    training_windows,
)

TINY = dict(
    train_sets=("zara01",),
    test_sets=("hotel",),
    max_train_windows={"zara01": 128},
    max_test_windows=200,
    epochs=1,
    hidden_size=16,
    mlp_sizes=(32, 32),
    learning_rate=1e-2,  # 32 steps of Adam: enough to see learning
    progress=False,
)


def untrained(config: TrainConfig) -> LSTMPredictor:
    import torch

    from searchtrack.prediction.lstm_net import LSTMNet, state_to_numpy

    torch.manual_seed(config.seed)
    return LSTMPredictor(state_to_numpy(LSTMNet(config.architecture)), config.architecture)


def mse_on(predictor, windows) -> float:
    past, future = split_windows(windows)
    return float(np.mean((predictor.predict(past) - future) ** 2))


@pytest.mark.parametrize(
    ("velocity_inputs", "cv_residual", "max_ratio"),
    [
        # The plain SPEC network starts far off (it predicts ~0) and learns fast.
        (False, False, 0.6),
        # The default one starts at constant velocity plus noise, so there is less to gain.
        (True, True, 0.95),
    ],
)
def test_one_epoch_lowers_the_loss_and_writes_files(
    tmp_path, velocity_inputs, cv_residual, max_ratio
):
    config = TrainConfig(
        **TINY,
        velocity_inputs=velocity_inputs,
        cv_residual=cv_residual,
        output=tmp_path / "tiny",
    )
    windows, counts = training_windows(config, np.random.default_rng(config.seed))
    assert counts == {"zara01": 128}
    assert len(windows) == 128 * 8
    before = mse_on(untrained(config), windows)
    result = train_predictor(config)
    after = mse_on(result.predictor, windows)
    assert after < max_ratio * before
    assert len(result.loss_history) == 1
    assert result.n_train_samples == 1024
    # The written files reload to the same predictor, with the config and metrics beside them.
    reloaded = LSTMPredictor.from_file(result.weights_path)
    past = windows[:5, :10]
    np.testing.assert_allclose(reloaded.predict(past), result.predictor.predict(past), atol=1e-12)
    meta = json.loads(result.metadata_path.read_text())
    assert meta["training"]["epochs"] == 1
    assert meta["architecture"]["cv_residual"] is cv_residual
    assert meta["n_train_windows"] == {"zara01": 128}
    hotel = meta["test_metrics"]["hotel"]
    assert hotel["n_windows"] == 200
    assert {"ade_mean", "ade_std", "fde_mean", "fde_std", "cv_ade_mean"} <= set(hotel)


def test_training_is_reproducible():
    config = TrainConfig(**TINY)
    a = train_predictor(config).predictor
    b = train_predictor(config).predictor
    windows = subsample(dataset_windows("zara01"), 20, np.random.default_rng(1))
    past, future = split_windows(windows)
    np.testing.assert_array_equal(a.predict(past), b.predict(past))
    c = train_predictor(config.model_copy(update={"seed": 1})).predictor
    assert summarise(a.predict(past), future) != summarise(c.predict(past), future)


def test_config_rejects_unknown_keys_and_sets():
    with pytest.raises(ValidationError, match="learning_rat"):
        TrainConfig(learning_rat=1e-3)
    with pytest.raises(ValidationError, match="unknown data sets"):
        TrainConfig(train_sets=("zara02",))
    with pytest.raises(ValidationError, match="unknown data sets"):
        TrainConfig(max_train_windows={"zara02": 10})


def test_presets_keep_the_specified_optimisation():
    for preset in (PRESETS["lstm"], PRESETS["lstm-drift"]):
        assert (preset.epochs, preset.batch_size, preset.learning_rate) == (300, 32, 1e-4)
        assert (preset.dropout, preset.n_rotations) == (0.4, 8)
    assert set(PRESETS["lstm"].train_sets) >= {"eth", "univ", "zara01", "zara03", "synthetic-train"}
    assert PRESETS["lstm"].test_sets == ("hotel", "synthetic-test")


def test_the_all_windows_preset_uses_every_window_and_validates_on_other_tracks():
    preset = PRESETS["lstm-all"]
    assert preset.max_train_windows == {}
    assert preset.val_fraction > 0 and preset.patience is not None
    assert not set(preset.train_sets) & set(preset.test_sets)


def test_validation_takes_whole_tracks_never_trained_on():
    rng = np.random.default_rng(5)
    train, val = split_tracks("zara01", 0.3, rng)
    tracks = load_tracks("zara01")
    assert len(train) + len(val) == len(tracks) and val and train
    trained = {t.tobytes() for t in train}
    assert not any(t.tobytes() in trained for t in val)
    # The training windows of a run with a validation split come from its training tracks only.
    config = TrainConfig(**{**TINY, "max_train_windows": {}}, val_fraction=0.3, rotation="random")
    held: list[np.ndarray] = []
    windows, counts = training_windows(config, np.random.default_rng(config.seed), held)
    assert len(windows) == counts["zara01"]  # no rotated copies with random rotations
    val_w = np.concatenate(held)
    assert len(val_w) > 0
    seen = {w.tobytes() for w in np.round(windows[:, 1:] - windows[:, :1], 9)}
    own = np.round(val_w[:, 1:] - val_w[:, :1], 9)
    assert sum(w.tobytes() in seen for w in own) < 0.01 * len(own)


def test_early_stopping_keeps_the_best_validation_epoch(tmp_path):
    config = TrainConfig(
        **{**TINY, "epochs": 6, "learning_rate": 5e-2},
        val_fraction=0.3,
        patience=1,
        schedule="one-cycle",
        rotation="random",
        output=tmp_path / "stop",
    )
    result = train_predictor(config)
    meta = json.loads(result.metadata_path.read_text())
    ades = meta["validation"]["ade_history"]
    best = meta["validation"]["best_epoch"]
    assert meta["epochs_run"] == len(ades) == len(result.loss_history) <= 6
    assert ades[best - 1] == min(ades)
    # Stopped by patience, or ran every epoch.
    assert meta["epochs_run"] == 6 or meta["epochs_run"] - best == 1
    # The weights written are the best epoch's: its validation ADE is reproduced from them.
    held: list[np.ndarray] = []
    training_windows(config, np.random.default_rng(config.seed), held)
    past, future = split_windows(np.concatenate(held))
    ade = summarise(LSTMPredictor.from_file(result.weights_path).predict(past), future)["ade_mean"]
    assert ade == pytest.approx(ades[best - 1], rel=1e-3)
    # Same seed, same run.
    again = train_predictor(config.model_copy(update={"output": None}))
    np.testing.assert_array_equal(again.predictor.predict(past), result.predictor.predict(past))


def test_patience_needs_a_validation_split():
    with pytest.raises(ValidationError, match="patience needs a validation split"):
        TrainConfig(patience=3)


def test_track_histories_replace_the_observed_part_only():
    config = TrainConfig(
        **{**TINY, "max_train_windows": {"zara01": 64}}, track_noise_m=0.1, rotation="random"
    )
    clean = TrainConfig(**{**TINY, "max_train_windows": {"zara01": 64}}, rotation="random")
    tracked, _ = training_windows(config, np.random.default_rng(config.seed))
    plain, _ = training_windows(clean, np.random.default_rng(clean.seed))
    # Windows are shifted to their last observed point, which the track moved: compare shapes
    # of the future relative to the window's last true point, and the histories themselves.
    assert tracked.shape == plain.shape
    past_gap = np.abs(tracked[:, :10] - plain[:, :10]).max(axis=(1, 2))
    assert (past_gap > 1e-3).mean() > 0.9  # the histories are track estimates, not the truth
    step = np.diff(tracked[:, 10:], axis=1) - np.diff(plain[:, 10:], axis=1)
    np.testing.assert_allclose(step, 0.0, atol=1e-12)  # the future's steps are untouched
    again, _ = training_windows(config, np.random.default_rng(config.seed))
    np.testing.assert_array_equal(again, tracked)


def test_annotation_noise_and_the_ade_loss_train_and_reproduce():
    config = TrainConfig(
        **{**TINY, "max_train_windows": {"zara01": 64}},
        rotation="random",
        loss="ade",
        annotation_noise_m=0.1,
        val_fraction=0.3,
    )
    held: list[np.ndarray] = []
    phases: list[np.ndarray] = []
    windows, _ = training_windows(config, np.random.default_rng(config.seed), held, phases)
    clean_held: list[np.ndarray] = []
    clean = config.model_copy(update={"annotation_noise_m": None})
    plain, _ = training_windows(clean, np.random.default_rng(clean.seed), clean_held)
    # Training windows stay clean (the noise is drawn per batch); ETH/UCY phases alternate.
    np.testing.assert_array_equal(windows, plain)
    assert set(np.unique(phases[0])) == {0, 1}
    # The validation windows carry it once, on their observed part only.
    gap = np.abs(held[0] - clean_held[0])
    assert gap[:, :10].max() > 1e-3
    np.testing.assert_array_equal(gap[:, 10:], 0.0)
    first = train_predictor(config)
    again = train_predictor(config)
    # The loss is the ADE [m], not a squared error: of the order of the hotel ADE itself.
    assert 0.05 < first.loss_history[0] < 1.0
    past, _ = split_windows(subsample(dataset_windows("hotel"), 20, np.random.default_rng(0)))
    np.testing.assert_array_equal(first.predictor.predict(past), again.predictor.predict(past))
    assert first.metadata["training"]["loss"] == "ade"


def test_annotation_noise_and_track_histories_exclude_each_other():
    with pytest.raises(ValidationError, match="exclude each other"):
        TrainConfig(annotation_noise_m=0.1, track_noise_m=0.1)


def test_a_clean_share_leaves_that_share_of_windows_without_annotation_noise():
    config = TrainConfig(
        **{**TINY, "max_train_windows": {"zara01": 64}},
        annotation_noise_m=0.1,
        annotation_clean_share=0.5,
        val_fraction=0.3,
    )
    held: list[np.ndarray] = []
    training_windows(config, np.random.default_rng(config.seed), held)
    clean_held: list[np.ndarray] = []
    clean = config.model_copy(update={"annotation_noise_m": None, "annotation_clean_share": 0.0})
    training_windows(clean, np.random.default_rng(clean.seed), clean_held)
    moved = np.abs(held[0] - clean_held[0]).max(axis=(1, 2)) > 0
    # About half of the validation windows (a few hundred) are left exactly as recorded.
    assert 0.35 < 1 - moved.mean() < 0.65
    with pytest.raises(ValidationError, match="needs annotation_noise_m"):
        TrainConfig(annotation_clean_share=0.5)
