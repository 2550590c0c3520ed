"""Drift trajectories from OpenDrift's Leeway model, for the aquatic experiment's predictor.

Generation (:func:`generate`, ``python -m searchtrack.prediction.drift_data``) needs OpenDrift
(``pip install searchtrack[drift]``) and the MET Norway test forcing files listed in
``shared/data/PROVENANCE.md`` §3; nothing is downloaded. It is run once by a maintainer and the
result ships in ``searchtrack/data/trajectories/drift/leeway_arctic20.npz``; loading it
(:func:`load_drift_tracks`) needs only numpy.

Setup: the Arctic-20 km ROMS surface current (``Arctic20_1to5Feb_2016.nc``) drives
``N_BATCHES`` batches of ``N_PER_BATCH`` Leeway objects for ``HOURS`` hours from 2016-02-01
12:00, each batch with its own seeding centre in the open Barents Sea, its own constant 10 m
wind (speed and direction drawn from the seed) and its own Leeway object category. The current
file has no wind, and the one wind file available (AROME, 3 hourly fields over 2 h on another
date and area) cannot cover a 60 h drift, so a constant wind per batch stands in for it. Leeway
adds each object's own windage coefficients and random jibing, so tracks in one batch differ.
Positions are saved every ``OUTPUT_STEP_S`` = 120 s, in metres on a local tangent plane at each
track's start (equirectangular; the error is far below a metre over these distances), rounded
to the centimetre.

Rescaling to the simulator (:func:`rescale`): drift moves kilometres over hours, targets in the
aquatic experiment move at pedestrian speeds in a 50 m square over a 300 s mission. One drift
sample (120 s) becomes one simulator step (DT_S = 0.2 s), so time is compressed by
``TIME_SCALE`` = 600 and a 60 h drift lasts 360 s. Space is scaled by a single factor for the
whole set, chosen so that the fastest step of any track moves at ``MAX_SPEED_MPS`` = 0.2 m/s
(the target max speed of SPEC §2); the factor is stored in the file. Velocities therefore scale
by ``TIME_SCALE · space_scale``, and shapes (curvature, jibes) are kept.

Split by object, seeded: 152 train, 38 test, 10 kept for the experiment's replay targets (as in
the paper: 200 objects, 152/38 for the predictor, 10 never seen in training or testing).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from datetime import datetime, timedelta
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from searchtrack.prediction.base import DT_S

N_BATCHES = 4
N_PER_BATCH = 50
HOURS = 60
"""Simulated drift duration [h]."""
MODEL_STEP_S = 120
"""OpenDrift integration step [s]."""
OUTPUT_STEP_S = 120
"""OpenDrift output interval [s]: one sample per simulator step after rescaling."""
TIME_SCALE = OUTPUT_STEP_S / DT_S
"""Drift seconds per simulator second."""
MAX_SPEED_MPS = 0.2
"""Fastest simulator speed after rescaling [m/s]."""
SEED = 7
SPLIT = {"train": 152, "test": 38, "experiment": 10}
"""Objects per part, in that order of a seeded permutation."""
START = datetime(2016, 2, 1, 12, 0, 0)
CURRENT_FILE = "Arctic20_1to5Feb_2016.nc"
WIND_SPEED_RANGE_MPS = (3.0, 12.0)
"""Range of the constant 10 m wind speed per batch [m/s]."""
SEED_RADIUS_M = 5000.0
"""Radius of the disc each batch is seeded in [m]."""
SEED_BOX_DEG = ((72.5, 75.0), (20.0, 40.0))
"""(lat range, lon range) of batch seeding centres: open water, away from coast and ice."""
OBJECT_TYPES = (1, 7, 27, 66)
"""Leeway categories, one per batch: person in water, deep-ballast life raft, no-ballast
life raft without canopy, fishing-vessel debris."""
FILE_NAME = "leeway_arctic20.npz"
EARTH_RADIUS_M = 6_371_000.0


def _data_path() -> Path:
    return Path(
        str(resources.files("searchtrack").joinpath("data", "trajectories", "drift", FILE_NAME))
    )


def _require_opendrift():
    try:
        from opendrift.models.leeway import Leeway
        from opendrift.readers import reader_constant, reader_netCDF_CF_generic
    except ImportError:
        raise ImportError(
            "generating drift data needs OpenDrift: pip install 'searchtrack[drift]' "
            "(the shipped trajectories load without it)"
        ) from None
    return Leeway, reader_constant, reader_netCDF_CF_generic


@dataclass(frozen=True)
class BatchSetup:
    """Forcing and seeding of one batch of Leeway objects."""

    lat: float
    lon: float
    wind_speed_mps: float
    wind_from_deg: float
    object_type: int


def batch_setups(rng: np.random.Generator) -> list[BatchSetup]:
    """Seeding centre, constant wind and object category of each batch."""
    (lat0, lat1), (lon0, lon1) = SEED_BOX_DEG
    return [
        BatchSetup(
            lat=float(rng.uniform(lat0, lat1)),
            lon=float(rng.uniform(lon0, lon1)),
            wind_speed_mps=float(rng.uniform(*WIND_SPEED_RANGE_MPS)),
            wind_from_deg=float(rng.uniform(0.0, 360.0)),
            object_type=OBJECT_TYPES[b % len(OBJECT_TYPES)],
        )
        for b in range(N_BATCHES)
    ]


def run_batch(forcing_dir: Path, setup: BatchSetup, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Run Leeway for one batch; returns lon, lat arrays (N_PER_BATCH, T) [deg] (NaN if lost)."""
    leeway_cls, reader_constant, reader_cf = _require_opendrift()
    # OpenDrift draws from numpy's global generator, so pin it per batch for reproducibility.
    np.random.seed(seed)  # noqa: NPY002
    model = leeway_cls(loglevel=50)
    theta = np.deg2rad(setup.wind_from_deg)
    # "from" direction: a wind from the north (0°) blows towards the south (v < 0).
    u, v = -setup.wind_speed_mps * np.sin(theta), -setup.wind_speed_mps * np.cos(theta)
    model.add_reader(
        [
            reader_cf.Reader(str(forcing_dir / CURRENT_FILE)),
            reader_constant.Reader({"x_wind": u, "y_wind": v}),
        ]
    )
    model.seed_elements(
        lon=setup.lon,
        lat=setup.lat,
        radius=SEED_RADIUS_M,
        number=N_PER_BATCH,
        time=START,
        object_type=setup.object_type,
    )
    model.run(
        duration=timedelta(hours=HOURS),
        time_step=timedelta(seconds=MODEL_STEP_S),
        time_step_output=timedelta(seconds=OUTPUT_STEP_S),
    )
    lon = np.ma.filled(np.ma.asarray(model.result["lon"].values), np.nan)
    lat = np.ma.filled(np.ma.asarray(model.result["lat"].values), np.nan)
    return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)


def to_local_metres(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """(N, T) lon/lat [deg] → (N, T, 2) east/north metres relative to each track's start."""
    lat0 = np.deg2rad(lat[:, :1])
    x = EARTH_RADIUS_M * np.cos(lat0) * np.deg2rad(lon - lon[:, :1])
    y = EARTH_RADIUS_M * np.deg2rad(lat - lat[:, :1])
    return np.stack([x, y], axis=-1)


def generate(forcing_dir: str | Path, out_path: str | Path | None = None) -> Path:
    """Run all batches, check every object stayed afloat, and write the .npz; returns its path."""
    forcing_dir = Path(forcing_dir)
    out = Path(out_path) if out_path is not None else _data_path()
    rng = np.random.default_rng(SEED)
    setups = batch_setups(rng)
    tracks, meta = [], []
    for b, setup in enumerate(setups):
        lon, lat = run_batch(forcing_dir, setup, seed=SEED * 1000 + b)
        xy = to_local_metres(lon, lat)
        if not np.isfinite(xy).all():
            lost = int((~np.isfinite(xy)).any(axis=(1, 2)).sum())
            raise RuntimeError(f"batch {b}: {lost} objects stranded or deactivated; move the seed")
        tracks.append(xy)
        meta.append(
            [setup.lat, setup.lon, setup.wind_speed_mps, setup.wind_from_deg, setup.object_type]
        )
    xy = np.concatenate(tracks, axis=0)
    order = rng.permutation(len(xy))
    sizes = np.cumsum([0, *SPLIT.values()])
    if sizes[-1] != len(xy):
        raise RuntimeError(f"split sizes {SPLIT} do not add up to {len(xy)} objects")
    part = np.empty(len(xy), dtype=np.int64)
    for k, (a, b_) in enumerate(itertools.pairwise(sizes)):
        part[order[a:b_]] = k
    step_speed = np.linalg.norm(np.diff(xy, axis=1), axis=-1) / OUTPUT_STEP_S
    space_scale = MAX_SPEED_MPS / (TIME_SCALE * float(step_speed.max()))
    out.parent.mkdir(parents=True, exist_ok=True)
    # Stored compactly: positions rounded to the centimetre, as int16 per-step differences
    # (steps are under 100 m), which decode exactly to the rounded positions.
    xy_cm = np.round(xy * 100.0).astype(np.int64)
    steps_cm = np.diff(xy_cm, axis=1)
    if np.abs(steps_cm).max() >= 2**15:
        raise RuntimeError("a drift step exceeds the int16 range of the storage format")
    np.savez_compressed(
        out,
        start_cm=xy_cm[:, 0].astype(np.int32),
        steps_cm=steps_cm.astype(np.int16),
        part=part,
        part_names=np.array(list(SPLIT)),
        batch=np.repeat(np.arange(len(setups)), N_PER_BATCH),
        batch_setup=np.array(meta, dtype=np.float64),
        output_step_s=np.float64(OUTPUT_STEP_S),
        time_scale=np.float64(TIME_SCALE),
        space_scale=np.float64(space_scale),
    )
    return out


@cache
def _load() -> dict[str, np.ndarray]:
    with np.load(_data_path()) as data:
        out = {k: data[k] for k in data.files}
    start = out["start_cm"][:, None, :].astype(np.int64)
    steps = np.cumsum(out.pop("steps_cm").astype(np.int64), axis=1)
    out["xy_m"] = np.concatenate([start, start + steps], axis=1) / 100.0
    return out


def raw_drift_tracks(part: str) -> np.ndarray:
    """Unscaled drift tracks of a part, (N, T, 2) [m], every OUTPUT_STEP_S seconds."""
    data = _load()
    names = [str(n) for n in data["part_names"]]
    if part not in names:
        raise ValueError(f"part must be one of {', '.join(names)}; got {part!r}")
    return data["xy_m"][data["part"] == names.index(part)]


def rescale(raw_xy_m: np.ndarray) -> np.ndarray:
    """Scale drift tracks in space by the shipped ``space_scale``; each sample is one DT_S step."""
    return raw_xy_m * float(_load()["space_scale"])


def load_drift_tracks(part: str) -> list[np.ndarray]:
    """Rescaled drift tracks (T, 2) [m] at DT_S for ``part`` in train/test/experiment."""
    return list(rescale(raw_drift_tracks(part)))


def main() -> None:
    """Regenerate the shipped file from ``--forcing-dir`` (default ``shared/data/opendrift``)."""
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--forcing-dir", default="/work/shared/data/opendrift")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    path = generate(args.forcing_dir, args.out)
    with np.load(path) as data:
        shape, scale = data["steps_cm"].shape, float(data["space_scale"])
    print(f"wrote {path}: {shape[0]} tracks of {shape[1] + 1} points, space_scale={scale:.3e}")


if __name__ == "__main__":
    main()
