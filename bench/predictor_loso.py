"""Leave one scene out: how a predictor's training recipe does on a pedestrian scene it has
never seen.

For each named ETH/UCY training scene, the preset is trained again without that scene (its
validation tracks come from the other training sets, as always) and scored on every window of
the scene left out, against the constant-velocity variants on the same windows. hotel is never
trained on, so the shipped weights already answer for it (``searchtrack eval-predictors
--max-windows 0``).

A trained model is written to ``OUT/<preset>-without-<scene>.{npz,json}`` and reused when it
is already there, so an interrupted run resumes and the table can be rebuilt without training.
The table goes to stdout and ``OUT/loso.json``. Each model is also scored wrapped as
``lstm-online`` wraps ``lstm-ade`` (:class:`~searchtrack.prediction.online.OnlinePredictor`
with ``cv-last`` and ``cv``, learning from the scene's completed windows in time order). With
``--gp-windows N`` the network, the constant velocities and every GP kernel are also scored on
a seeded subsample of N windows.

    python bench/predictor_loso.py --preset lstm-ade --out /tmp/loso --workers 2

Each training takes about 12 minutes on one core (``lstm-ade``, 60 epochs).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import NoReturn

os.environ.setdefault("OMP_NUM_THREADS", "1")

from pydantic import ValidationError

from searchtrack.prediction.datasets import dataset_timed_windows
from searchtrack.prediction.evaluation import GP_NAMES, evaluate_online
from searchtrack.prediction.lstm import LSTMPredictor
from searchtrack.prediction.registry import CV_VARIANTS, load_predictor, online_around
from searchtrack.prediction.training import (
    PRESETS,
    TrainConfig,
    evaluate_on,
    held_out_windows,
    train_predictor,
)
from searchtrack.scenario import describe_validation_error

SCENES = ("eth", "univ", "zara01", "zara03", "uni_examples")
"""The ETH/UCY scenes the presets train on, each of which can be left out."""

CV_NAMES = ("cv", *CV_VARIANTS)


def fail(message: str) -> NoReturn:
    """One line on stderr, exit code 2: bad input, as the package's commands do."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def config_without(preset: str, scene: str, out: Path, overrides: dict) -> TrainConfig:
    """``preset`` (with ``overrides``) trained without ``scene``, written under ``out``."""
    # Validated, unlike model_copy(update=...): a bad override is reported, not trained.
    base = TrainConfig.model_validate({**PRESETS[preset].model_dump(), **overrides})
    if scene not in base.train_sets:
        fail(f"{preset} does not train on {scene}")
    return base.model_copy(
        update={
            "train_sets": tuple(s for s in base.train_sets if s != scene),
            "test_sets": (scene,),
            "output": out / f"{preset}-without-{scene}",
            "progress": False,
        }
    )


def score(config: TrainConfig, scene: str, gp_windows: int = 0) -> dict:
    """Train (unless its weights are there) and score on every window of ``scene``; with
    ``gp_windows``, also the network, the constant velocities and every GP kernel on a seeded
    subsample of that many windows (the GPs are too slow for all of them)."""
    assert config.output is not None
    weights = config.output.with_suffix(".npz")
    if not weights.exists():
        train_predictor(config)
    network = LSTMPredictor.from_file(weights)
    windows, ends = dataset_timed_windows(scene)
    out: dict = {"windows": len(windows), "network": evaluate_on(network, windows)}
    online = online_around(network, "online")
    out["online"] = evaluate_online(online, windows, ends, windows, ends)
    for name in CV_NAMES:
        out[name] = evaluate_on(load_predictor(name), windows)
    if gp_windows:
        sample = held_out_windows((scene,), gp_windows, 0)[scene]
        sub = {"windows": len(sample), "network": evaluate_on(network, sample)}
        for name in (*CV_NAMES, *GP_NAMES):
            sub[name] = evaluate_on(load_predictor(name), sample)
        out["subsample"] = sub
    return out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--preset", default="lstm-ade", choices=sorted(PRESETS))
    ap.add_argument("--scene", action="append", choices=SCENES, help="default: all five")
    ap.add_argument("--out", type=Path, required=True, help="folder for weights and loso.json")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--config", type=Path, help="JSON file of TrainConfig fields to override")
    ap.add_argument(
        "--gp-windows",
        type=int,
        default=0,
        help="also score every GP kernel on a seeded subsample of this many windows",
    )
    args = ap.parse_args()
    overrides = json.loads(args.config.read_text()) if args.config else {}
    scenes = tuple(args.scene or SCENES)
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        configs = [config_without(args.preset, s, args.out, overrides) for s in scenes]
    except ValidationError as exc:
        fail(f"bad --config: {describe_validation_error(exc)}")
    with ProcessPoolExecutor(args.workers) as pool:
        gp = [args.gp_windows] * len(scenes)
        results = dict(zip(scenes, pool.map(score, configs, scenes, gp), strict=True))
    (args.out / "loso.json").write_text(json.dumps(results, indent=1) + "\n")
    print(f"{args.preset}, each scene left out of training; ADE / FDE [m] on all its windows")
    print(
        "| scene | windows | best CV (ADE) | held out | against the best CV: ADE, FDE "
        "| online | against the best CV: ADE, FDE |"
    )
    print("|---|--:|--:|--:|--:|--:|--:|")
    for scene, r in results.items():
        best = min(CV_NAMES, key=lambda n: r[n]["ade_mean"])
        best_ade, best_fde = r[best]["ade_mean"], min(r[n]["fde_mean"] for n in CV_NAMES)
        cells = [f"`{best}` {best_ade:.3f} / {r[best]['fde_mean']:.3f}"]
        for name in ("network", "online"):
            m = r[name]
            cells += [
                f"{m['ade_mean']:.3f} / {m['fde_mean']:.3f}",
                f"{m['ade_mean'] / best_ade - 1:+.1%}, {m['fde_mean'] / best_fde - 1:+.1%}",
            ]
        print(f"| {scene} | {r['windows']} | " + " | ".join(cells) + " |")
    if args.gp_windows:
        names = ("network", *CV_NAMES, *GP_NAMES)
        print(f"\nADE / FDE [m] on a seeded subsample of {args.gp_windows} windows per scene")
        print("| scene | " + " | ".join(names) + " |")
        print("|---|" + "--:|" * len(names))
        for scene, r in results.items():
            sub = r["subsample"]
            cells = (f"{sub[n]['ade_mean']:.3f} / {sub[n]['fde_mean']:.3f}" for n in names)
            print(f"| {scene} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
