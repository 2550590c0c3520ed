"""Synthetic random-waypoint trajectories on Berlin_1_256, for training the pedestrian model.

A target starts at a random free cell, walks the grid shortest path (8-connected, no corner
cutting; :class:`searchtrack.world.GridPlanner`) to another random free cell of the same
connected component at constant speed, and on arrival picks the next one — the random-waypoint
motion of SPEC §4. Berlin_1_256 is never used in experiments, so the predictor is not trained on
the maps it is tested on.

What ships (``searchtrack/data/trajectories/synthetic/berlin1_random_waypoint.npz``) are the
waypoint polylines (corner points only), which are small; :func:`load_synthetic_tracks`
resamples them at ``SPEED_MPS · DT_S`` = 4 cm along the path, i.e. every 0.2 s at 0.2 m/s.
Regenerate with ``python -m searchtrack.prediction.synthetic_data`` (seeded, about a minute).
"""

from __future__ import annotations

import itertools
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from searchtrack.prediction.base import DT_S

SPEED_MPS = 0.2
"""Target speed along the path [m/s] (SPEC §2 target max speed)."""
N_TRACKS = 100
"""Tracks generated; the first ``N_TRAIN`` are the train part, the rest the test part."""
N_TRAIN = 80
LEGS_PER_TRACK = 6
"""Waypoints visited per track."""
MIN_LEG_M = 5.0
"""Waypoints closer than this to the previous one are redrawn [m]."""
SEED = 20240601
ENV_NAME = "berlin1"
FILE_NAME = "berlin1_random_waypoint.npz"


def _data_path() -> Path:
    return Path(
        str(resources.files("searchtrack").joinpath("data", "trajectories", "synthetic", FILE_NAME))
    )


def generate_polylines(
    rng: np.random.Generator, n_tracks: int = N_TRACKS, legs: int = LEGS_PER_TRACK
) -> list[np.ndarray]:
    """Random-waypoint polylines (K, 2) [m] on Berlin_1_256 (needs :mod:`searchtrack.world`)."""
    from searchtrack.world import load_env, planner_for

    planner = planner_for(load_env(ENV_NAME))
    tracks = []
    for _ in range(n_tracks):
        pos = planner.sample_free(rng, 1)[0]
        pieces = [pos[None]]
        for _ in range(legs):
            while True:
                goal = planner.sample_free(rng, 1)[0]
                if np.hypot(*(goal - pos)) < MIN_LEG_M:
                    continue
                path = planner.shortest_path(pos, goal)
                if len(path):
                    break
            pieces.append(path[1:])
            pos = path[-1]
        tracks.append(np.concatenate(pieces, axis=0))
    return tracks


def resample_polyline(polyline: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points every ``spacing_m`` of arc length along a polyline, starting at its first vertex."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    keep = np.concatenate([[True], seg > 0])
    polyline = polyline[keep]
    s = np.concatenate([[0.0], np.cumsum(seg[seg > 0])])
    s_new = np.arange(0.0, s[-1] + 1e-12, spacing_m)
    return np.stack([np.interp(s_new, s, polyline[:, d]) for d in range(2)], axis=1)


def save_polylines(polylines: list[np.ndarray], path: Path) -> None:
    """Write polylines to .npz as one flat point array plus per-track offsets."""
    lengths = np.array([len(p) for p in polylines], dtype=np.int64)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path,
        points=np.concatenate(polylines).astype(np.float32),
        offsets=np.concatenate([[0], np.cumsum(lengths)]),
        n_train=np.int64(N_TRAIN),
        speed_mps=np.float64(SPEED_MPS),
        seed=np.int64(SEED),
    )


@cache
def _polylines() -> tuple[tuple[np.ndarray, ...], int]:
    with np.load(_data_path()) as data:
        pts, off = data["points"].astype(np.float64), data["offsets"]
        n_train = int(data["n_train"])
    return tuple(pts[a:b] for a, b in itertools.pairwise(off)), n_train


def load_synthetic_tracks(part: str) -> list[np.ndarray]:
    """Shipped random-waypoint tracks, resampled to DT_S at SPEED_MPS.

    Args:
        part: ``"train"`` or ``"test"`` (a split by track, so no test window shares a track
            with a training window).
    """
    polylines, n_train = _polylines()
    if part == "train":
        chosen = polylines[:n_train]
    elif part == "test":
        chosen = polylines[n_train:]
    else:
        raise ValueError(f"part must be 'train' or 'test'; got {part!r}")
    return [resample_polyline(p, SPEED_MPS * DT_S) for p in chosen]


def main() -> None:
    """Regenerate the shipped file."""
    rng = np.random.default_rng(SEED)
    polylines = generate_polylines(rng)
    save_polylines(polylines, _data_path())
    total = sum(float(np.hypot(*np.diff(p, axis=0).T).sum()) for p in polylines)
    print(f"wrote {len(polylines)} tracks, {total / 1000:.1f} km of path, to {_data_path()}")


if __name__ == "__main__":
    main()
