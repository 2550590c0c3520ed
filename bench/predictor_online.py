"""What makes ``lstm-online`` work: the same online learner with other experts, or without its
weighting, on every window of hotel and of each training scene left out.

Columns, each against the best constant velocity of each metric on the same windows:

- ``online``: ``OnlinePredictor([linear-online, network, cv-last, cv])``, as ``lstm-online``
  (for hotel the shipped ``lstm-ade``; for a training scene the model
  ``bench/predictor_loso.py`` trained without it);
- ``linear alone``: ``linear-online`` (:class:`SceneLinearPredictor`) on its own;
- ``without linear``: ``OnlinePredictor([network, cv-last, cv])`` (``lstm-online`` before the
  linear expert joined);
- ``without cv``: ``OnlinePredictor([linear-online, network, cv-last])``;
- ``no network``: ``OnlinePredictor([linear-online, cv-k6, cv-last, cv])``;
- ``eta 0``: as ``online``, the candidates always weighed equally (the scales still learn).

With ``--track-noise-m`` the histories scored are Kalman tracks (``eval-predictors``' way, its
seeds), and so is what the learner is shown.

    python bench/predictor_online.py --models /tmp/loso [--scene hotel] [--track-noise-m 0.1]

``--models`` is a folder of ``predictor_loso.py`` (``lstm-ade-without-<scene>.npz``); scenes
without a model there are skipped, hotel never needs one.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from searchtrack.prediction import Predictor, load_predictor
from searchtrack.prediction.datasets import ETH_UCY_FILES, dataset_timed_windows
from searchtrack.prediction.evaluation import evaluate_online, tracked_windows
from searchtrack.prediction.lstm import LSTMPredictor
from searchtrack.prediction.online import OnlinePredictor, SceneLinearPredictor
from searchtrack.prediction.registry import CV_VARIANTS, online_around
from searchtrack.prediction.training import evaluate_on


def network_for(scene: str, models: Path | None) -> Predictor | None:
    if scene == "hotel":
        return load_predictor("lstm-ade")
    path = None if models is None else models / f"lstm-ade-without-{scene}.npz"
    return LSTMPredictor.from_file(path) if path is not None and path.exists() else None


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--models", type=Path, help="folder of predictor_loso.py's models")
    ap.add_argument("--scene", action="append", choices=sorted(ETH_UCY_FILES))
    ap.add_argument("--track-noise-m", type=float, help="score on Kalman-track histories")
    ap.add_argument("--track-miss-prob", type=float, default=0.2)
    args = ap.parse_args()
    noise, miss = args.track_noise_m, args.track_miss_prob
    if noise is not None and not (noise > 0 and 0 <= miss < 1):
        print(
            "error: --track-noise-m must be positive and --track-miss-prob in [0, 1)",
            file=sys.stderr,
        )
        raise SystemExit(2)
    if args.models is not None and not args.models.is_dir():
        print(f"error: --models {args.models}: no such folder", file=sys.stderr)
        raise SystemExit(2)
    histories = "true" if noise is None else f"Kalman-track ({noise} m, {miss:.0%} missed)"
    print(f"ADE, FDE against the best constant velocity; every window, {histories} histories")
    print(
        "| scene | best CV (ADE / FDE) | online | linear alone | without linear | without cv"
        " | no network | eta 0 |"
    )
    print("|---|--:|--:|--:|--:|--:|--:|--:|")
    for scene in args.scene or ("hotel", "eth", "univ", "zara01", "zara03", "uni_examples"):
        network = network_for(scene, args.models)
        if network is None:
            continue
        windows, ends = dataset_timed_windows(scene)
        watched = windows
        if noise is not None:
            watched = tracked_windows(windows, noise, miss, [0, 0, 1], whole=True)
            windows = tracked_windows(windows, noise, miss, 0)
        cvs = [evaluate_on(load_predictor(n), windows) for n in ("cv", *CV_VARIANTS)]
        best_ade = min(m["ade_mean"] for m in cvs)
        best_fde = min(m["fde_mean"] for m in cvs)
        last, fit = load_predictor("cv-last"), load_predictor("cv")
        k6 = load_predictor("cv-k6")
        rows = {
            "online": online_around(network),
            "linear alone": SceneLinearPredictor(),
            "without linear": OnlinePredictor([network, last, fit]),
            "without cv": OnlinePredictor([SceneLinearPredictor(), network, last]),
            "no network": OnlinePredictor([SceneLinearPredictor(), k6, last, fit]),
            "eta 0": online_around(network, eta=0.0),
        }
        cells = []
        for predictor in rows.values():
            m = evaluate_online(predictor, windows, ends, watched, ends)
            cells.append(
                f"{m['ade_mean'] / best_ade - 1:+.1%}, {m['fde_mean'] / best_fde - 1:+.1%}"
            )
        print(f"| {scene} | {best_ade:.3f} / {best_fde:.3f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
