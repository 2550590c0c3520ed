"""How far a history-only predictor can get on one pedestrian scene: the in-scene ceiling.

A small network is trained *on the test scene itself* (k folds by whole track: each fold's
windows are predicted by a network that was trained on the other folds' tracks) and scored
against the constant-velocity variants on the same windows. It sees what the shipped
predictors see, the 10 observed points, turned so that the least-squares velocity over the
last 6 points points along +x, and learns a correction to ``cv-k6`` (``--base`` picks another
window); its loss is the ADE.
A least-squares linear map from the same history to the future, fitted on the same folds, is
scored beside it ("linear"): every constant velocity is such a map, so where it is no better
than the best of them, no linear extrapolation is.

No shipped predictor may train on a test scene; this only bounds what one that never sees the
scene could reach from the history alone. It also splits the errors by the walker's speed,
to show where a better predictor gains.

    python bench/predictor_ceiling.py --scene hotel --folds 5 --epochs 60
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from searchtrack.prediction.base import DT_S, FUTURE_STEPS, PAST_STEPS
from searchtrack.prediction.constant_velocity import ConstantVelocityPredictor
from searchtrack.prediction.datasets import load_tracks, make_windows, normalise_windows
from searchtrack.prediction.lstm import heading_cos_sin, heading_weights, turn
from searchtrack.prediction.registry import CV_VARIANTS

SPEED_BINS_MPS = (0.0, 0.2, 0.6, 1.0, 1.4, np.inf)


def heading_frame(windows: np.ndarray) -> np.ndarray:
    """Normalised windows turned as the ``heading_frame`` LSTMs turn their histories: the
    heading (the last 6 points' least-squares velocity) along +x."""
    local = normalise_windows(windows)
    cos, sin = heading_cos_sin(local[:, :PAST_STEPS], heading_weights())
    return turn(local, cos, -sin)


def train_and_predict(
    train: np.ndarray, test: np.ndarray, epochs: int, seed: int, base_steps: int = 6
) -> np.ndarray:
    """Futures of ``test`` (heading frame) from a network fitted to ``train`` (heading frame),
    as a correction to the constant velocity fitted over the last ``base_steps`` points."""
    import torch

    base = ConstantVelocityPredictor(base_steps)
    x = torch.tensor(train[:, : PAST_STEPS - 1].reshape(len(train), -1), dtype=torch.float32)
    y = torch.tensor(train[:, PAST_STEPS:] - base.predict(train[:, :PAST_STEPS]))
    y = y.to(torch.float32)
    torch.manual_seed(seed)
    width = 128
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], width),
        torch.nn.ReLU(),
        torch.nn.Linear(width, width),
        torch.nn.ReLU(),
        torch.nn.Linear(width, FUTURE_STEPS * 2),
    )
    opt = torch.optim.Adam(net.parameters(), 1e-3, weight_decay=1e-4)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        order = torch.randperm(len(x), generator=gen)
        for start in range(0, len(x), 256):
            b = order[start : start + 256]
            err = net(x[b]).view(-1, FUTURE_STEPS, 2) - y[b]
            loss = torch.linalg.vector_norm(err, dim=-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    xt = torch.tensor(test[:, : PAST_STEPS - 1].reshape(len(test), -1), dtype=torch.float32)
    with torch.no_grad():
        out = net(xt).view(-1, FUTURE_STEPS, 2).numpy().astype(np.float64)
    return out + base.predict(test[:, :PAST_STEPS])


def fit_linear(train: np.ndarray, test: np.ndarray) -> np.ndarray:
    """Futures of ``test`` from the least-squares linear map (with an offset) of the turned
    history to the future, fitted to ``train``: what a linear extrapolation can reach at best,
    constant velocity of any window length being one such map."""

    def design(w: np.ndarray) -> np.ndarray:
        flat = w[:, : PAST_STEPS - 1].reshape(len(w), -1)
        return np.concatenate([flat, np.ones((len(w), 1))], axis=1)

    target = train[:, PAST_STEPS:].reshape(len(train), -1)
    coef = np.linalg.lstsq(design(train), target, rcond=None)[0]
    return (design(test) @ coef).reshape(len(test), FUTURE_STEPS, 2)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scene", default="hotel", help="an ETH/UCY data set name")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--base",
        type=int,
        default=6,
        help="points of the constant velocity the network corrects (2: the last step)",
    )
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    tracks = load_tracks(args.scene)
    fold = np.random.default_rng(args.seed).integers(0, args.folds, len(tracks))
    errors: dict[str, list[np.ndarray]] = {"network": [], "linear": []}
    errors.update({name: [] for name in ("cv", *CV_VARIANTS)})
    speeds = []
    folded = list(zip(tracks, fold, strict=True))
    for k in range(args.folds):
        train = heading_frame(make_windows([t for t, f in folded if f != k]))
        test = heading_frame(make_windows([t for t, f in folded if f == k]))
        future = test[:, PAST_STEPS:]
        pred = train_and_predict(train, test, args.epochs, args.seed + k, args.base)
        errors["network"].append(np.linalg.norm(pred - future, axis=-1))
        errors["linear"].append(np.linalg.norm(fit_linear(train, test) - future, axis=-1))
        for name, steps in (("cv", PAST_STEPS), *CV_VARIANTS.items()):
            cv_pred = ConstantVelocityPredictor(steps).predict(test[:, :PAST_STEPS])
            errors[name].append(np.linalg.norm(cv_pred - future, axis=-1))
        moved = test[:, PAST_STEPS - 1] - test[:, PAST_STEPS - 6]  # over the last second
        speeds.append(np.linalg.norm(moved, axis=-1) / (5 * DT_S))
    err = {name: np.concatenate(parts) for name, parts in errors.items()}
    speed = np.concatenate(speeds)
    best = min((n for n in err if n not in ("network", "linear")), key=lambda n: err[n].mean())
    print(f"{args.scene}: {len(speed)} windows, {args.folds} folds by track, in-scene network")
    for name, e in err.items():
        print(f"  {name:10s} ADE {e.mean():.4f}  FDE {e[:, -1].mean():.4f}")
    gain = 1 - err["network"].mean() / err[best].mean()
    side = "lower" if gain >= 0 else "higher"
    print(f"  network against the best constant velocity ({best}): {abs(gain):.1%} {side} ADE")
    print("by speed over the last second [m/s]: share, ADE network / best CV, share of all error")
    total = err[best].mean(axis=1).sum()
    for lo, hi in itertools.pairwise(SPEED_BINS_MPS):
        m = (speed >= lo) & (speed < hi)
        net_e, cv_e = err["network"][m].mean(axis=1), err[best][m].mean(axis=1)
        print(
            f"  {lo:.1f}–{hi:.1f}: {m.mean():5.1%}  {net_e.mean():.3f} / {cv_e.mean():.3f}"
            f"  {cv_e.sum() / total:5.1%}"
        )


if __name__ == "__main__":
    main()
