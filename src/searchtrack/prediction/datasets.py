"""Trajectory data sets for training and testing predictors, and the window pipeline.

Every data set is a list of tracks, each a (T, 2) array of positions [m] sampled every
``DT_S`` = 0.2 s. A track is cut into windows of ``PAST_STEPS + FUTURE_STEPS`` consecutive points
(10 observed + 15 to predict); for training, windows are expressed relative to their last
observed point and augmented by rotations about it.

Data sets (names used by the training config and ``eval-predictors``):

- ``eth`` (``biwi_eth.txt``), ``univ`` (``students001.txt`` + ``students003.txt``),
  ``zara01`` (``crowds_zara01.txt``), ``zara03`` (``crowds_zara03.txt``), ``uni_examples``:
  ETH/UCY pedestrians, training;
- ``hotel`` (``biwi_hotel.txt``): ETH pedestrians, held-out test;
- ``synthetic-train`` / ``synthetic-test``: random waypoints on Berlin_1_256, split by track
  (:mod:`searchtrack.prediction.synthetic_data`);
- ``drift-train`` / ``drift-test``: OpenDrift Leeway drift, rescaled, split by object
  (:mod:`searchtrack.prediction.drift_data`); its ``experiment`` part is kept for replays.

ETH/UCY files are sampled every 0.4 s; each pedestrian's track is linearly interpolated to
0.2 s (one midpoint between consecutive samples). A pedestrian whose frames are not 10 apart
(a gap) is split into separate tracks there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from searchtrack.errors import UnknownNameError
from searchtrack.prediction.base import DT_S, FUTURE_STEPS, PAST_STEPS, rotation_matrices

WINDOW_STEPS = PAST_STEPS + FUTURE_STEPS
"""Points in one window: observed then predicted [samples]."""

ETH_UCY_DT_S = 0.4
"""Sampling period of the ETH/UCY files [s]."""
ETH_UCY_FRAME_STEP = 10
"""Frame-number difference between consecutive ETH/UCY samples."""

ETH_UCY_FILES: dict[str, tuple[str, ...]] = {
    "eth": ("biwi_eth.txt",),
    "hotel": ("biwi_hotel.txt",),
    "univ": ("students001.txt", "students003.txt"),
    "zara01": ("crowds_zara01.txt",),
    "zara03": ("crowds_zara03.txt",),
    "uni_examples": ("uni_examples.txt",),
}
"""Scene name → ETH/UCY files shipped in ``searchtrack/data/trajectories/eth_ucy/``."""

PEDESTRIAN_TRAIN_SETS = ("eth", "univ", "zara01", "zara03", "uni_examples", "synthetic-train")
"""Data sets the shipped ``lstm`` model is trained on."""
PEDESTRIAN_TEST_SETS = ("hotel", "synthetic-test")
"""Held-out test sets of the pedestrian model, reported separately."""
DRIFT_TRAIN_SETS = ("drift-train",)
"""Data sets the shipped ``lstm-drift`` model is trained on."""
DRIFT_TEST_SETS = ("drift-test",)
"""Held-out test set of the drift model."""


def _data_dir(*parts: str) -> Path:
    return Path(str(resources.files("searchtrack").joinpath("data", "trajectories", *parts)))


def read_eth_ucy_file(path: str | Path) -> list[np.ndarray]:
    """Read one ETH/UCY file (tab-separated ``frame ped_id x y``) into 0.2 s tracks.

    Returns:
        One (T, 2) array [m] per contiguous stretch of each pedestrian, in file order of ids.
    """
    return [track for _, track in read_eth_ucy_timed(path)]


def read_eth_ucy_timed(path: str | Path) -> list[tuple[int, np.ndarray]]:
    """The tracks of :func:`read_eth_ucy_file`, each with the time of its first point in steps
    of DT_S from the file's frame 0 (ETH/UCY frames are 0.04 s apart)."""
    path = Path(path)
    try:
        table = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read ETH/UCY table: {exc}") from None
    if table.shape[1] != 4:
        raise ValueError(f"{path}: expected 4 columns (frame ped_id x y); got {table.shape[1]}")
    factor = round(ETH_UCY_DT_S / DT_S)
    frames_per_step = ETH_UCY_FRAME_STEP / factor
    tracks: list[tuple[int, np.ndarray]] = []
    for ped in np.unique(table[:, 1]):
        rows = table[table[:, 1] == ped]
        rows = rows[np.argsort(rows[:, 0], kind="stable")]
        breaks = np.flatnonzero(np.diff(rows[:, 0]) != ETH_UCY_FRAME_STEP) + 1
        for part in np.split(rows, breaks):
            if len(part) >= 2:
                start = round(part[0, 0] / frames_per_step)
                tracks.append((start, upsample_track(part[:, 2:4], factor=factor)))
    return tracks


def upsample_track(track: np.ndarray, factor: int) -> np.ndarray:
    """Linearly interpolate ``factor − 1`` points between consecutive samples of ``track``."""
    n = len(track)
    t_old = np.arange(n, dtype=np.float64)
    t_new = np.arange((n - 1) * factor + 1, dtype=np.float64) / factor
    return np.stack([np.interp(t_new, t_old, track[:, d]) for d in range(2)], axis=1)


@cache
def _eth_ucy_tracks(scene: str) -> tuple[np.ndarray, ...]:
    files = ETH_UCY_FILES[scene]
    out: list[np.ndarray] = []
    for name in files:
        out.extend(read_eth_ucy_file(_data_dir("eth_ucy", name)))
    return tuple(out)


@dataclass(frozen=True)
class DatasetSpec:
    """How to get one named data set's tracks, and how densely to cut them into windows."""

    name: str
    loader: Callable[[], Sequence[np.ndarray]]
    stride: int
    """Samples between the starts of consecutive windows of a track."""
    description: str
    sample_factor: int = 1
    """Points per annotated sample: 2 where each recorded sample is followed by an
    interpolated midpoint (ETH/UCY, recorded at 0.4 s), 1 where every point was recorded."""


def _synthetic(part: str) -> Callable[[], Sequence[np.ndarray]]:
    def load() -> Sequence[np.ndarray]:
        from searchtrack.prediction.synthetic_data import load_synthetic_tracks

        return load_synthetic_tracks(part)

    return load


def _drift(part: str) -> Callable[[], Sequence[np.ndarray]]:
    def load() -> Sequence[np.ndarray]:
        from searchtrack.prediction.drift_data import load_drift_tracks

        return load_drift_tracks(part)

    return load


def _eth(scene: str) -> Callable[[], Sequence[np.ndarray]]:
    return lambda: _eth_ucy_tracks(scene)


DATASETS: dict[str, DatasetSpec] = {
    **{
        scene: DatasetSpec(
            scene, _eth(scene), 1, f"ETH/UCY {', '.join(files)}", round(ETH_UCY_DT_S / DT_S)
        )
        for scene, files in ETH_UCY_FILES.items()
    },
    # Random-waypoint tracks move 4 cm per sample along straight grid segments, so windows
    # one sample apart are near copies; every 10th keeps the set varied and small.
    "synthetic-train": DatasetSpec(
        "synthetic-train", _synthetic("train"), 10, "random waypoints on Berlin_1_256, train"
    ),
    "synthetic-test": DatasetSpec(
        "synthetic-test", _synthetic("test"), 10, "random waypoints on Berlin_1_256, test"
    ),
    "drift-train": DatasetSpec("drift-train", _drift("train"), 2, "OpenDrift Leeway, train"),
    "drift-test": DatasetSpec("drift-test", _drift("test"), 2, "OpenDrift Leeway, test"),
}
"""Registry of named data sets."""


def dataset_spec(name: str) -> DatasetSpec:
    """The :class:`DatasetSpec` called ``name``; raises UnknownNameError listing the known ones."""
    try:
        return DATASETS[name]
    except KeyError:
        raise UnknownNameError("trajectory data set", name, list(DATASETS)) from None


def load_tracks(name: str) -> list[np.ndarray]:
    """Tracks of a named data set, each (T, 2) [m] at DT_S."""
    return [np.asarray(t, dtype=np.float64) for t in dataset_spec(name).loader()]


def _starts(n: int, stride: int) -> np.ndarray:
    return np.arange(0, max(n - WINDOW_STEPS + 1, 0), stride)


def make_windows(tracks: Sequence[np.ndarray], stride: int = 1) -> np.ndarray:
    """Cut tracks into windows of WINDOW_STEPS consecutive points, (M, WINDOW_STEPS, 2) [m]."""
    if stride < 1:
        raise ValueError(f"stride must be >= 1; got {stride}")
    out = []
    for track in tracks:
        starts = _starts(len(track), stride)
        if len(starts):
            out.append(track[starts[:, None] + np.arange(WINDOW_STEPS)[None, :]])
    if not out:
        return np.zeros((0, WINDOW_STEPS, 2))
    return np.concatenate(out, axis=0)


def window_starts(tracks: Sequence[np.ndarray], stride: int = 1) -> np.ndarray:
    """Index within its track of the first point of each window :func:`make_windows` cuts,
    in the same order, (M,) int."""
    if stride < 1:
        raise ValueError(f"stride must be >= 1; got {stride}")
    parts = [_starts(len(t), stride) for t in tracks]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def dataset_windows(name: str) -> np.ndarray:
    """All windows of a named data set at its stride, (M, WINDOW_STEPS, 2) [m], world frame."""
    spec = dataset_spec(name)
    return make_windows(load_tracks(name), spec.stride)


def timed_tracks(name: str) -> list[tuple[int, np.ndarray]]:
    """Tracks of a named data set, in :func:`load_tracks` order, each with the time of its
    first point [steps of DT_S].

    ETH/UCY scenes keep their recorded times; a scene of several files lays each file after
    the one before. Data sets recorded without times (synthetic, drift) lay each track after
    the one before, as if its targets were watched one at a time.
    """
    out: list[tuple[int, np.ndarray]] = []
    offset = 0
    if name in ETH_UCY_FILES:
        for file in ETH_UCY_FILES[name]:
            part = [(offset + s, t) for s, t in read_eth_ucy_timed(_data_dir("eth_ucy", file))]
            out.extend(part)
            offset = max((s + len(t) for s, t in part), default=offset)
        return out
    for track in load_tracks(name):
        out.append((offset, track))
        offset += len(track)
    return out


def dataset_timed_windows(name: str) -> tuple[np.ndarray, np.ndarray]:
    """:func:`dataset_windows` and the time of each window's last observed point [steps of
    DT_S] (:func:`timed_tracks`)."""
    return timed_windows(timed_tracks(name), dataset_spec(name).stride)


def timed_windows(
    tracks: Sequence[tuple[int, np.ndarray]], stride: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Windows of :func:`make_windows` (same order) and the time of each one's last observed
    point [steps of DT_S], (M,) int."""
    bare = [track for _, track in tracks]
    windows = make_windows(bare, stride)
    ends = [start + _starts(len(track), stride) + PAST_STEPS - 1 for start, track in tracks]
    end = np.concatenate(ends).astype(np.int64) if ends else np.zeros(0, dtype=np.int64)
    return windows, end


def split_windows(windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(past, future)``: the first PAST_STEPS and last FUTURE_STEPS points of each window."""
    return windows[:, :PAST_STEPS], windows[:, PAST_STEPS:]


def normalise_windows(windows: np.ndarray) -> np.ndarray:
    """Shift each window so its last observed point (index PAST_STEPS − 1) is the origin."""
    return windows - windows[:, PAST_STEPS - 1 : PAST_STEPS, :]


def rotate_windows(windows: np.ndarray, n_rotations: int = 8) -> np.ndarray:
    """Rotate each (normalised) window about the origin by k·360°/n_rotations, k = 0..n−1.

    Returns (n_rotations · M, WINDOW_STEPS, 2): all windows at angle 0, then all at the next
    angle, and so on. With the default 8 rotations the angles are multiples of 45°.
    """
    if n_rotations < 1:
        raise ValueError(f"n_rotations must be >= 1; got {n_rotations}")
    rots = rotation_matrices(2.0 * np.pi * np.arange(n_rotations) / n_rotations)
    # p' = R p for every point: (R, 2, 2) x (M, W, 2) -> (R, M, W, 2)
    rotated = np.einsum("rij,mwj->rmwi", rots, windows)
    return rotated.reshape(-1, *windows.shape[1:])


def subsample(windows: np.ndarray, max_windows: int | None, rng: np.random.Generator) -> np.ndarray:
    """At most ``max_windows`` windows drawn without replacement (all, in order, if fewer)."""
    idx = subsample_index(len(windows), max_windows, rng)
    return windows if idx is None else windows[idx]


def subsample_index(n: int, max_windows: int | None, rng: np.random.Generator) -> np.ndarray | None:
    """The sorted indices :func:`subsample` keeps of ``n`` windows; None when it keeps all."""
    if max_windows is None or n <= max_windows:
        return None
    return np.sort(rng.choice(n, size=max_windows, replace=False))


def annotation_noise(
    phases: np.ndarray, sigmas_m: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Noise on the observed part of windows, shaped like the annotators' own, (M, PAST_STEPS, 2).

    Hand-clicked positions (ETH) jitter from sample to sample; spline-fitted ones (UCY) do
    not, and a predictor trained mostly on the latter is thrown by the former. This draws the
    jitter a recorded sample would carry: Gaussian, ``sigmas_m[i]`` per axis for window ``i``,
    on each recorded sample, with an interpolated midpoint carrying the mean of its two
    neighbours' noise, as :func:`upsample_track` made it.

    Args:
        phases: per window, -1 where every point was recorded (``sample_factor`` 1), else the
            index of the window's first point in its track modulo 2 (0: a recorded sample).
        sigmas_m: per window, the noise's standard deviation [m].
    """
    phases = np.asarray(phases)
    draws = rng.normal(0.0, 1.0, (len(phases), PAST_STEPS + 1, 2))
    draws *= np.asarray(sigmas_m)[:, None, None]
    return np.einsum("njk,nkd->njd", _noise_maps()[phases], draws)


@cache
def _noise_maps() -> np.ndarray:
    """(3, PAST_STEPS, PAST_STEPS + 1): from independent draws to the observed points' noise,
    for phase 0, phase 1 and (index 2 = −1) every point recorded."""
    halves = []
    for phase in (0, 1):
        m = np.zeros((PAST_STEPS, PAST_STEPS + 1))
        for j in range(PAST_STEPS):
            g = j + phase  # recorded samples sit at even g and take draw g // 2
            if g % 2 == 0:
                m[j, g // 2] = 1.0
            else:
                m[j, g // 2] = m[j, g // 2 + 1] = 0.5
        halves.append(m)
    return np.stack([*halves, np.eye(PAST_STEPS + 1)[:PAST_STEPS]])
