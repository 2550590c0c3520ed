"""Data sets and the window pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.errors import UnknownNameError
from searchtrack.prediction import DT_S, FUTURE_STEPS, PAST_STEPS
from searchtrack.prediction.datasets import (
    DRIFT_TEST_SETS,
    DRIFT_TRAIN_SETS,
    PEDESTRIAN_TEST_SETS,
    PEDESTRIAN_TRAIN_SETS,
    WINDOW_STEPS,
    annotation_noise,
    dataset_spec,
    dataset_windows,
    load_tracks,
    make_windows,
    normalise_windows,
    read_eth_ucy_file,
    rotate_windows,
    split_windows,
    subsample,
    subsample_index,
    window_starts,
)
from searchtrack.prediction.drift_data import load_drift_tracks, raw_drift_tracks
from searchtrack.prediction.synthetic_data import SPEED_MPS


def test_eth_ucy_reader_interpolates_and_splits_at_gaps(tmp_path):
    path = tmp_path / "scene.txt"
    rows = [
        (0, 1, 0.0, 0.0),
        (10, 1, 0.8, 0.4),
        (20, 1, 1.6, 0.8),
        (40, 1, 9.0, 9.0),  # frame gap: a new track
        (50, 1, 9.4, 9.0),
        (10, 2, 5.0, 5.0),  # a lone sample: no track
    ]
    path.write_text("\n".join("\t".join(str(v) for v in r) for r in rows) + "\n")
    tracks = read_eth_ucy_file(path)
    assert len(tracks) == 2
    np.testing.assert_allclose(tracks[0], [[0, 0], [0.4, 0.2], [0.8, 0.4], [1.2, 0.6], [1.6, 0.8]])
    np.testing.assert_allclose(tracks[1], [[9.0, 9.0], [9.2, 9.0], [9.4, 9.0]])


def test_eth_ucy_reader_names_a_bad_file(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("1\t2\t3\n")
    with pytest.raises(ValueError, match=r"bad\.txt"):
        read_eth_ucy_file(path)


def test_windows_cover_each_long_enough_track():
    tracks = [np.arange(60.0).reshape(30, 2), np.zeros((WINDOW_STEPS - 1, 2))]
    w = make_windows(tracks, stride=2)
    assert w.shape == (3, WINDOW_STEPS, 2)  # starts 0, 2, 4 in a 30-point track
    np.testing.assert_array_equal(w[1], tracks[0][2 : 2 + WINDOW_STEPS])
    past, future = split_windows(w)
    assert past.shape[1:] == (PAST_STEPS, 2)
    assert future.shape[1:] == (FUTURE_STEPS, 2)


def test_normalisation_and_rotation_round_trip():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(5, WINDOW_STEPS, 2)) + np.array([100.0, -40.0])
    local = normalise_windows(w)
    np.testing.assert_allclose(local[:, PAST_STEPS - 1], 0.0)
    # Translation invariance: shifting a window does not change its normalised form.
    np.testing.assert_allclose(normalise_windows(w + np.array([3.0, 7.0])), local, atol=1e-12)
    rotated = rotate_windows(local, 8).reshape(8, 5, WINDOW_STEPS, 2)
    np.testing.assert_allclose(rotated[0], local, atol=1e-12)
    # k · 45°: distances to the origin are kept, and copy 2 is the 90° turn (x, y) → (−y, x).
    np.testing.assert_allclose(
        np.linalg.norm(rotated, axis=-1),
        np.broadcast_to(np.linalg.norm(local, axis=-1), (8, 5, WINDOW_STEPS)),
        atol=1e-12,
    )
    np.testing.assert_allclose(
        rotated[2], np.stack([-local[..., 1], local[..., 0]], -1), atol=1e-12
    )
    # Rotating the 45° copy by 7 more steps of 45° gives the original back.
    back = rotate_windows(rotated[1], 8).reshape(8, 5, WINDOW_STEPS, 2)[7]
    np.testing.assert_allclose(back, local, atol=1e-12)


def test_subsample_is_seeded_and_without_replacement():
    w = np.arange(100.0)[:, None, None] * np.ones((1, WINDOW_STEPS, 2))
    a = subsample(w, 10, np.random.default_rng(3))
    b = subsample(w, 10, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(a[:, 0, 0])) == 10
    assert subsample(w, None, np.random.default_rng(0)) is w


def test_test_sets_are_not_training_sets():
    assert not set(PEDESTRIAN_TEST_SETS) & set(PEDESTRIAN_TRAIN_SETS)
    assert not set(DRIFT_TEST_SETS) & set(DRIFT_TRAIN_SETS)


@pytest.mark.parametrize("name", ["eth", "hotel", "univ", "zara01", "zara03", "uni_examples"])
def test_pedestrian_sets_are_at_pedestrian_speeds(name):
    w = dataset_windows(name)
    assert len(w) > 1000
    speed = np.linalg.norm(np.diff(w, axis=1), axis=-1) / DT_S
    assert 0.3 < np.median(speed) < 2.5


@pytest.mark.parametrize("part", ["train", "test"])
def test_synthetic_tracks_move_at_target_speed(part):
    tracks = load_tracks(f"synthetic-{part}")
    assert len(tracks) >= 10
    step = np.concatenate([np.linalg.norm(np.diff(t, axis=0), axis=-1) for t in tracks])
    # Steps are 4 cm of path; a chord across a corner is shorter, never longer.
    assert step.max() <= SPEED_MPS * DT_S + 1e-9
    assert np.median(step) == pytest.approx(SPEED_MPS * DT_S)


def test_synthetic_tracks_stay_in_free_space():
    from searchtrack.world import load_env

    grid = load_env("berlin1")
    pts = np.concatenate(load_tracks("synthetic-test"))
    assert grid.is_free(pts).all()


def test_drift_split_and_rescaling():
    parts = {p: load_drift_tracks(p) for p in ("train", "test", "experiment")}
    assert {p: len(t) for p, t in parts.items()} == {"train": 152, "test": 38, "experiment": 10}
    allt = np.concatenate([np.stack(t) for t in parts.values()])
    speed = np.linalg.norm(np.diff(allt, axis=1), axis=-1) / DT_S
    assert speed.max() == pytest.approx(0.2, abs=1e-3)
    assert 300 <= (allt.shape[1] - 1) * DT_S  # long enough to replay a 300 s mission
    # The rescaling is one factor in space: shapes are kept.
    raw = raw_drift_tracks("test")
    ratio = np.linalg.norm(np.stack(parts["test"])[:, -1], axis=-1) / np.linalg.norm(
        raw[:, -1], axis=-1
    )
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)


def test_unknown_data_set():
    with pytest.raises(UnknownNameError, match="hotel"):
        dataset_spec("hotle")


def test_window_starts_match_the_windows_cut():
    tracks = [np.arange(40.0)[:, None] * np.ones((1, 2)), np.zeros((10, 2)), np.ones((26, 2))]
    for stride in (1, 3):
        windows = make_windows(tracks, stride)
        starts = window_starts(tracks, stride)
        assert len(starts) == len(windows)
        n_first = len(range(0, 40 - WINDOW_STEPS + 1, stride))
        # The first track's points are their own indices, so each window begins at its start.
        np.testing.assert_array_equal(windows[:n_first, 0, 0], starts[:n_first])


def test_annotation_noise_sits_on_recorded_samples_and_midpoints_average_it():
    rng = np.random.default_rng(0)
    phases = np.array([0, 1, -1] * 50)
    noise = annotation_noise(phases, np.full(len(phases), 0.05), rng)
    assert noise.shape == (len(phases), PAST_STEPS, 2)
    for phase in (0, 1):
        n = noise[phases == phase]
        recorded = np.arange(phase, PAST_STEPS, 2)  # window points that are recorded samples
        inner = recorded[(recorded > 0) & (recorded < PAST_STEPS - 1)]
        # A recorded sample's neighbours are midpoints: the mean of its noise and the next.
        mids = inner[inner >= 2] - 1
        np.testing.assert_allclose(n[:, mids], 0.5 * (n[:, mids - 1] + n[:, mids + 1]))
        # Recorded samples carry independent noise: no such relation there.
        gap = n[:, inner] - 0.5 * (n[:, inner - 1] + n[:, inner + 1])
        assert np.abs(gap).mean() > 0.01
    # Where every point was recorded, each carries its own draw at the full spread.
    full = noise[phases == -1]
    assert abs(full.std() - 0.05) < 0.005
    np.testing.assert_array_equal(annotation_noise(phases, np.zeros(len(phases)), rng), 0.0)


def test_subsample_index_is_what_subsample_keeps():
    w = np.arange(100.0)[:, None, None] * np.ones((1, WINDOW_STEPS, 2))
    idx = subsample_index(len(w), 10, np.random.default_rng(3))
    assert idx is not None
    np.testing.assert_array_equal(w[idx], subsample(w, 10, np.random.default_rng(3)))
    assert subsample_index(len(w), 100, np.random.default_rng(3)) is None
