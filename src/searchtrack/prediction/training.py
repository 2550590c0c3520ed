"""Training the LSTM predictor (SPEC §7): :func:`train_predictor` with a :class:`TrainConfig`.

Pipeline: tracks of the training sets → optionally a seeded share of each set's tracks set
aside for validation (``val_fraction``) → windows of 10 + 15 points (each set cut at its own
stride, see :data:`searchtrack.prediction.datasets.DATASETS`) → optional seeded cap per set →
shift to the last observed point → 8 rotations by multiples of 45° (or a random angle per
window and batch, ``rotation = "random"``) → MSE on the 15 future points [m²], Adam (constant
or one-cycle learning rate), mini-batches, dropout; with validation, the ADE on the validation
windows after every epoch, early stopping (``patience``) and the best epoch's weights kept.
Test sets are never rotated and never seen in training. The network
(:class:`~searchtrack.prediction.lstm.LSTMArchitecture`) by default sees step velocities as
well as positions and learns a correction to the constant-velocity extrapolation; both can be
switched off to train exactly the SPEC §7 network.

Reproducible: one seed drives the validation split, the window subsample, the torch
initialisation, the batch order and the random rotations; torch runs on ``threads`` CPU
threads (1 by default, which is also deterministic).

Output: ``<output>.npz`` (float32 weights, read by :class:`LSTMPredictor` without torch) and
``<output>.json`` (architecture, this config, data sizes, loss per epoch, wall time, ADE/FDE on
each test set next to constant velocity on the same windows, and the validation ADE of every
epoch).
"""

from __future__ import annotations

import copy
import json
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from searchtrack.prediction.base import PAST_STEPS, Predictor, rotation_matrices
from searchtrack.prediction.constant_velocity import ConstantVelocityPredictor
from searchtrack.prediction.datasets import (
    DATASETS,
    DRIFT_TEST_SETS,
    DRIFT_TRAIN_SETS,
    PEDESTRIAN_TEST_SETS,
    PEDESTRIAN_TRAIN_SETS,
    WINDOW_STEPS,
    DatasetSpec,
    annotation_noise,
    dataset_windows,
    load_tracks,
    make_windows,
    normalise_windows,
    rotate_windows,
    split_windows,
    subsample,
    subsample_index,
    window_starts,
)
from searchtrack.prediction.lstm import LSTMArchitecture, LSTMPredictor
from searchtrack.prediction.metrics import summarise


class TrainConfig(BaseModel):
    """Everything that determines a training run. Unknown keys are rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = "lstm"
    """Registry name stored with the weights."""
    train_sets: tuple[str, ...] = PEDESTRIAN_TRAIN_SETS
    test_sets: tuple[str, ...] = PEDESTRIAN_TEST_SETS
    max_train_windows: dict[str, int] = Field(default_factory=dict)
    """Per training set, at most this many windows (seeded subsample, before rotation);
    sets not listed use all their windows."""
    max_test_windows: int | None = None
    """Per test set, at most this many windows for the reported metrics (None: all)."""
    epochs: int = Field(300, ge=1)
    batch_size: int = Field(32, ge=1)
    learning_rate: float = Field(1e-4, gt=0)
    dropout: float = Field(0.4, ge=0, lt=1)
    hidden_size: int = Field(64, ge=1)
    mlp_sizes: tuple[int, int] = (128, 64)
    velocity_inputs: bool = True
    """Feed step velocities to the LSTM (see :class:`LSTMArchitecture`)."""
    cv_residual: bool = True
    """Learn the deviation from the constant-velocity extrapolation."""
    heading_frame: bool = False
    """Run the network in each history's heading frame (see :class:`LSTMArchitecture`)."""
    n_rotations: int = Field(8, ge=1)
    """Rotation copies of each training window, k·360°/n for k = 0..n−1 (with
    ``rotation = "copies"``)."""
    rotation: Literal["copies", "random"] = "copies"
    """Rotation augmentation: ``n_rotations`` fixed copies of every window, or ``"random"``:
    every window of every batch turned by its own seeded uniform angle (no copies)."""
    schedule: Literal["constant", "one-cycle"] = "constant"
    """Learning rate: constant, or one cycle (warm-up to ``learning_rate``, then annealing to
    near zero over all epochs)."""
    val_fraction: float = Field(0.0, ge=0.0, lt=1.0)
    """Share of each training set's tracks (whole tracks, seeded) set aside for validation;
    their windows are never trained on. 0: no validation."""
    patience: int | None = Field(None, ge=1)
    """With validation: stop once the validation ADE has not improved for this many epochs.
    The weights kept are those of the best validation epoch."""
    track_noise_m: float | None = Field(None, gt=0)
    """Train (and validate) on histories as missions feed them: each window's observed part
    replaced by a Kalman track of it from measurements with this noise [m] and
    ``track_miss_prob`` misses (:func:`~searchtrack.prediction.evaluation.tracked_windows`).
    None: true positions."""
    track_miss_prob: float = Field(0.2, ge=0, lt=1)
    annotation_noise_m: float | None = Field(None, gt=0)
    """Augment every training batch with the jitter of hand-annotated positions
    (:func:`~searchtrack.prediction.datasets.annotation_noise`): each window's observed part
    moved by Gaussian noise whose standard deviation per axis is drawn uniformly in
    [0, ``annotation_noise_m``] [m] for that window, on recorded samples, interpolated
    midpoints taking the mean; the future stays as recorded. The validation windows get such
    noise once. None: no augmentation."""
    annotation_clean_share: float = Field(0.0, ge=0, lt=1)
    """With ``annotation_noise_m``: the share of windows, drawn afresh each batch, left without
    the noise, so that the network also sees smooth (spline-fitted, as in UCY) histories."""
    loss: Literal["mse", "ade"] = "mse"
    """What training minimises: the mean squared error per coordinate [m²] (SPEC §7), or the
    ADE itself, the mean Euclidean distance over the future points [m], whose minimiser is
    the median future rather than the mean one."""
    seed: int = Field(0, ge=0)
    threads: int = Field(1, ge=1)
    """torch CPU threads while training."""
    output: Path | None = None
    """Path stem: writes ``<stem>.npz`` and ``<stem>.json``. None: write nothing."""
    progress: bool = True
    """Show a rich progress bar with the loss."""

    @field_validator("train_sets", "test_sets")
    @classmethod
    def _known_sets(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = [v for v in value if v not in DATASETS]
        if unknown:
            raise ValueError(f"unknown data sets {unknown}; known: {', '.join(DATASETS)}")
        return value

    @field_validator("max_train_windows")
    @classmethod
    def _known_caps(cls, value: dict[str, int]) -> dict[str, int]:
        unknown = [k for k in value if k not in DATASETS]
        if unknown:
            raise ValueError(f"unknown data sets {unknown}; known: {', '.join(DATASETS)}")
        return value

    @model_validator(mode="after")
    def _patience_needs_validation(self) -> TrainConfig:
        if self.patience is not None and self.val_fraction == 0:
            raise ValueError("patience needs a validation split (val_fraction > 0)")
        if self.annotation_noise_m is not None and self.track_noise_m is not None:
            raise ValueError("annotation_noise_m and track_noise_m exclude each other")
        if self.annotation_clean_share > 0 and self.annotation_noise_m is None:
            raise ValueError("annotation_clean_share needs annotation_noise_m")
        return self

    @property
    def architecture(self) -> LSTMArchitecture:
        """Network sizes of this run."""
        return LSTMArchitecture(
            self.hidden_size,
            self.mlp_sizes,
            self.dropout,
            self.velocity_inputs,
            self.cv_residual,
            self.heading_frame,
        )


PRESETS: dict[str, TrainConfig] = {
    # The shipped models. 300 epochs over every window × 8 rotations (1.23 million samples for
    # the pedestrian model) would take about 8 h on one CPU core (~2.4 ms per batch of 32), so
    # the training sets are capped: with the caps below a 300-epoch run takes about 30 min
    # (pedestrian) and 15 min (drift). See searchtrack/data/predictors/README.md.
    "lstm": TrainConfig(
        name="lstm",
        max_train_windows={
            "eth": 1200,
            "univ": 2400,
            "zara01": 1200,
            "zara03": 1200,
            "uni_examples": 1000,
            "synthetic-train": 3000,
        },
    ),
    "lstm-drift": TrainConfig(
        name="lstm-drift",
        train_sets=DRIFT_TRAIN_SETS,
        test_sets=DRIFT_TEST_SETS,
        max_train_windows={"drift-train": 5000},
        seed=1,
    ),
    # Every window of every training set (138 706 of them), a validation split of whole tracks,
    # early stopping and a one-cycle schedule with large batches: about 4 min on one thread.
    "lstm-all": TrainConfig(
        name="lstm-all",
        epochs=60,
        batch_size=256,
        learning_rate=2e-3,
        dropout=0.1,
        rotation="random",
        schedule="one-cycle",
        val_fraction=0.1,
        patience=10,
    ),
}
"""Configurations of the shipped models (``lstm``, ``lstm-drift``, ``lstm-all`` and the two
variants of it below)."""
# lstm-all on the histories missions hand the predictor: Kalman tracks of noisy, gappy
# measurements (0.1 m, 20 % missed) instead of true positions; the ADE as loss, and the
# heading frame, as lstm-ade.
PRESETS["lstm-track"] = PRESETS["lstm-all"].model_copy(
    update={
        "name": "lstm-track",
        "track_noise_m": 0.1,
        "track_miss_prob": 0.2,
        "loss": "ade",
        "heading_frame": True,
    }
)
# lstm-all trained for the ADE it is judged by, on histories that jitter as hand-annotated
# ones do, in each walker's heading frame (searchtrack/data/predictors/README.md, "lstm-ade").
PRESETS["lstm-ade"] = PRESETS["lstm-all"].model_copy(
    update={"name": "lstm-ade", "loss": "ade", "annotation_noise_m": 0.1, "heading_frame": True}
)


@dataclass
class TrainResult:
    """What :func:`train_predictor` produced."""

    predictor: LSTMPredictor
    loss_history: list[float]
    """Mean training loss of each epoch (MSE [m²] or ADE [m], as ``loss`` says; dropout on)."""
    test_metrics: dict[str, dict[str, float]]
    """Per test set: ADE/FDE of the model, and of constant velocity as ``cv_*``."""
    wall_time_s: float
    n_train_windows: dict[str, int]
    """Windows used per training set, before rotation."""
    n_train_samples: int
    """Training samples after rotation."""
    weights_path: Path | None = None
    metadata_path: Path | None = None
    metadata: dict[str, object] = field(default_factory=dict)


def training_windows(
    config: TrainConfig,
    rng: np.random.Generator,
    validation: list[np.ndarray] | None = None,
    phases: list[np.ndarray] | None = None,
) -> tuple[np.ndarray, dict]:
    """Normalised training windows (M, 25, 2), rotated copies included with ``rotation =
    "copies"``, and the per-set counts before rotation. With ``val_fraction``, whole tracks are
    set aside first and the world-frame windows of each set's validation tracks are appended
    to ``validation`` (when given). With ``annotation_noise_m``, those validation windows carry
    annotation noise, and ``phases`` (when given) receives each training window's phase for
    :func:`~searchtrack.prediction.datasets.annotation_noise`, in the order of the windows."""
    parts, counts, phase_parts = [], {}, []
    for name in config.train_sets:
        spec = DATASETS[name]
        val: list[np.ndarray] = []
        if config.val_fraction > 0:
            train, val = split_tracks(name, config.val_fraction, rng)
        else:
            train = load_tracks(name)
        starts = window_starts(train, spec.stride)
        idx = subsample_index(len(starts), config.max_train_windows.get(name), rng)
        if validation is not None and config.val_fraction > 0:
            val_windows = make_windows(val, spec.stride)
            if config.annotation_noise_m is not None:
                val_phases = _phases(window_starts(val, spec.stride), spec)
                val_windows = val_windows.copy()
                val_windows[:, :PAST_STEPS] += _draw_annotation_noise(val_phases, config, rng)
            validation.append(val_windows)
        w = make_windows(train, spec.stride)
        p = _phases(starts, spec)
        if idx is not None:
            w, p = w[idx], p[idx]
        counts[name] = len(w)
        parts.append(w)
        phase_parts.append(p)
    windows = np.concatenate(parts, axis=0)
    if config.track_noise_m is not None:
        windows = _as_tracked(windows, config, rng)
        if validation:
            validation[:] = [_as_tracked(np.concatenate(validation), config, rng)]
    windows = normalise_windows(windows)
    copies = 1 if config.rotation == "random" else config.n_rotations
    if phases is not None:
        phases.append(np.tile(np.concatenate(phase_parts), copies))
    if config.rotation == "random":
        return windows, counts
    return rotate_windows(windows, config.n_rotations), counts


def _phases(starts: np.ndarray, spec: DatasetSpec) -> np.ndarray:
    """Per window of a set (its :func:`window_starts`): the phase :func:`annotation_noise`
    needs."""
    if spec.sample_factor == 1:
        return np.full(len(starts), -1)
    if spec.sample_factor != 2:
        raise ValueError(f"{spec.name}: annotation noise needs sample_factor 1 or 2")
    return starts % 2


def _draw_annotation_noise(
    phases: np.ndarray, config: TrainConfig, rng: np.random.Generator
) -> np.ndarray:
    """Annotation noise (M, PAST_STEPS, 2) [m] for windows of these phases, each with its own
    spread drawn uniformly in [0, ``annotation_noise_m``], a share
    ``annotation_clean_share`` of them none."""
    assert config.annotation_noise_m is not None
    share = config.annotation_clean_share
    # One uniform draw per window either way: below the share it leaves the window clean,
    # above it maps onto [0, annotation_noise_m] (with no share, exactly the draw itself).
    u = rng.uniform(0.0, 1.0, len(phases))
    sigmas = np.maximum(u - share, 0.0) * (config.annotation_noise_m / (1.0 - share))
    return annotation_noise(phases, sigmas, rng)


def _as_tracked(windows: np.ndarray, config: TrainConfig, rng: np.random.Generator) -> np.ndarray:
    """World-frame windows with Kalman-track histories (seeded from ``rng``)."""
    from searchtrack.prediction.evaluation import tracked_windows

    assert config.track_noise_m is not None
    seed = int(rng.integers(2**63))
    return tracked_windows(windows, config.track_noise_m, config.track_miss_prob, seed)


def split_tracks(
    name: str, val_fraction: float, rng: np.random.Generator
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A data set's tracks split into (training, validation): each track goes to validation
    with probability ``val_fraction`` (whole tracks, so that no validation window overlaps a
    training one)."""
    tracks = load_tracks(name)
    to_val = rng.random(len(tracks)) < val_fraction
    train = [t for t, v in zip(tracks, to_val, strict=True) if not v]
    return train, [t for t, v in zip(tracks, to_val, strict=True) if v]


def held_out_windows(
    names: tuple[str, ...], max_windows: int | None, seed: int
) -> dict[str, np.ndarray]:
    """World-frame test windows per set, each subsampled with its own seeded generator."""
    out = {}
    for k, name in enumerate(names):
        rng = np.random.default_rng([seed, k])
        out[name] = subsample(dataset_windows(name), max_windows, rng)
    return out


def evaluate_on(predictor: Predictor, windows: np.ndarray) -> dict[str, float]:
    """ADE/FDE summary of ``predictor`` on world-frame windows."""
    past, future = split_windows(windows)
    return summarise(predictor.predict(past), future)


def output_paths(config: TrainConfig) -> tuple[Path, Path] | None:
    """The weights and metadata files ``config.output`` names, checked before training (a
    writable place, no folder in their way): ``<stem>.npz`` and ``<stem>.json``; a folder gets
    ``<name>.npz`` and ``<name>.json`` inside it. None when nothing is to be written.

    Raises:
        ConfigError: either file cannot be written there.
    """
    from searchtrack.files import check_output_file

    if config.output is None:
        return None
    out = Path(config.output)
    stem = out / config.name if out.is_dir() else out
    weights = check_output_file(stem.with_suffix(".npz"), "--output", (".npz",))
    return weights, check_output_file(weights.with_suffix(".json"), "--output", (".json",))


def train_predictor(
    config: TrainConfig, on_epoch: Callable[[int, float], None] | None = None
) -> TrainResult:
    """Train an LSTM predictor; write weights and metadata if ``config.output`` is set (see
    :func:`output_paths`, checked before training starts).

    Args:
        config: the run.
        on_epoch: optional callback ``(epoch, mean_loss)`` after every epoch (for logging).
    """
    import torch
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from searchtrack.prediction.lstm_net import LSTMNet, state_to_numpy

    paths = output_paths(config)
    t0 = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    val_parts: list[np.ndarray] = []
    phase_parts: list[np.ndarray] = []
    windows, counts = training_windows(config, rng, val_parts, phase_parts)
    window_phases = phase_parts[0]
    if len(windows) == 0:
        raise ValueError(f"no training windows in {config.train_sets}")
    past = torch.from_numpy(windows[:, :PAST_STEPS].astype(np.float32))
    future = torch.from_numpy(windows[:, PAST_STEPS:].astype(np.float32))
    val = np.zeros((0, WINDOW_STEPS, 2))
    if val_parts:
        val = normalise_windows(np.concatenate(val_parts))
    if config.val_fraction > 0 and len(val) == 0:
        raise ValueError("the validation split holds no window; raise val_fraction")
    val_past = torch.from_numpy(val[:, :PAST_STEPS].astype(np.float32))
    val_future = torch.from_numpy(val[:, PAST_STEPS:].astype(np.float32))

    old_threads = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        torch.manual_seed(config.seed)
        net = LSTMNet(config.architecture)
        optimiser = torch.optim.Adam(net.parameters(), lr=config.learning_rate)
        n = len(windows)
        batches = -(-n // config.batch_size)
        schedule = (
            torch.optim.lr_scheduler.OneCycleLR(
                optimiser, max_lr=config.learning_rate, total_steps=config.epochs * batches
            )
            if config.schedule == "one-cycle"
            else None
        )

        def loss_fn(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
            if config.loss == "ade":
                return torch.linalg.vector_norm(pred - target, dim=-1).mean()
            return torch.nn.functional.mse_loss(pred, target)

        loss_unit = "m" if config.loss == "ade" else "m²"
        history: list[float] = []
        val_history: list[float] = []
        best: tuple[float, int, dict[str, torch.Tensor]] | None = None
        progress = Progress(
            TextColumn("[bold]train {task.fields[model]}[/]"),
            BarColumn(),
            TextColumn("epoch {task.completed}/{task.total}"),
            TextColumn("loss {task.fields[loss]}"),
            TimeElapsedColumn(),
            disable=not config.progress,
        )
        with progress:
            task = progress.add_task("train", total=config.epochs, model=config.name, loss="—")
            for epoch in range(config.epochs):
                net.train()
                order = torch.from_numpy(rng.permutation(n))
                total = 0.0
                for start in range(0, n, config.batch_size):
                    idx = order[start : start + config.batch_size]
                    x, y = past[idx], future[idx]
                    if config.annotation_noise_m is not None:
                        drawn = _draw_annotation_noise(window_phases[idx.numpy()], config, rng)
                        noise = torch.from_numpy(drawn.astype(np.float32))
                        # Shift to the noisy last point again: the net sees what it would.
                        x = x + noise - noise[:, -1:]
                        y = y - noise[:, -1:]
                    if config.rotation == "random":
                        turn = rotation_matrices(rng.uniform(0.0, 2.0 * np.pi, len(idx)))
                        r = torch.from_numpy(turn.astype(np.float32))
                        x = torch.einsum("bij,bwj->bwi", r, x)
                        y = torch.einsum("bij,bwj->bwi", r, y)
                    optimiser.zero_grad()
                    loss = loss_fn(net(x), y)
                    loss.backward()
                    optimiser.step()
                    if schedule is not None:
                        schedule.step()
                    total += loss.item() * len(idx)
                history.append(total / n)
                shown = f"{history[-1]:.5f} {loss_unit}"
                if len(val):
                    net.eval()
                    with torch.no_grad():
                        err = torch.linalg.vector_norm(net(val_past) - val_future, dim=-1)
                    val_history.append(float(err.mean()))
                    shown += f", validation ADE {val_history[-1]:.4f} m"
                    if best is None or val_history[-1] < best[0]:
                        best = (val_history[-1], epoch, copy.deepcopy(net.state_dict()))
                progress.update(task, advance=1, loss=shown)
                if on_epoch is not None:
                    on_epoch(epoch, history[-1])
                if (
                    best is not None
                    and config.patience is not None
                    and epoch - best[1] >= config.patience
                ):
                    break
        if best is not None:
            net.load_state_dict(best[2])  # the best validation epoch's weights
        net.eval()
        weights = state_to_numpy(net)
    finally:
        torch.set_num_threads(old_threads)
    train_time_s = time.perf_counter() - t0

    predictor = LSTMPredictor(weights, config.architecture, name=config.name)
    cv = ConstantVelocityPredictor()
    metrics: dict[str, dict[str, float]] = {}
    for name, w in held_out_windows(config.test_sets, config.max_test_windows, config.seed).items():
        m = evaluate_on(predictor, w)
        m.update({f"cv_{k}": v for k, v in evaluate_on(cv, w).items()})
        m["n_windows"] = len(w)
        metrics[name] = m

    metadata: dict[str, object] = {
        "name": config.name,
        "architecture": config.architecture.to_dict(),
        "training": config.model_dump(mode="json", exclude={"output", "progress"}),
        "n_train_windows": counts,
        "n_train_samples": len(windows),
        "epochs_run": len(history),
        "train_wall_time_s": round(train_time_s, 1),
        "loss_history": [round(v, 7) for v in history],
        **(
            {
                "validation": {
                    "what": "ADE [m] on the windows of the validation tracks after each epoch",
                    "n_windows": len(val),
                    "best_epoch": best[1] + 1 if best is not None else None,
                    "ade_history": [round(v, 5) for v in val_history],
                }
            }
            if len(val)
            else {}
        ),
        "test_metrics": metrics,
        "metrics_note": "ADE = mean L2 distance over the 15 predicted points, FDE = L2 at the "
        "last one, in metres; cv_* = constant velocity on the same windows",
        "environment": {
            "torch": torch.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
            "threads": config.threads,
        },
    }
    predictor.metadata = metadata
    weights_path = metadata_path = None
    if paths is not None:
        weights_path, metadata_path = paths
        weights_path.parent.mkdir(parents=True, exist_ok=True)
        # No allow_pickle keyword: numpy 1.26's savez has none and would store it as an array
        # (one the weights' reader refuses). mypy takes a ** key for that keyword.
        np.savez(weights_path, **weights)  # type: ignore[arg-type]
        metadata_path.write_text(json.dumps(metadata, indent=1) + "\n")
    return TrainResult(
        predictor=predictor,
        loss_history=history,
        test_metrics=metrics,
        wall_time_s=train_time_s,
        n_train_windows=counts,
        n_train_samples=len(windows),
        weights_path=weights_path,
        metadata_path=metadata_path,
        metadata=metadata,
    )
