"""The predictor-motion tables (``results/predictor-motion/pairs.md``): per map and target
motion, ``hybrid`` (the shipped ``lstm``) against ``hybrid-no-lstm`` (constant velocity), and
``hybrid-lstm-ade``, ``hybrid-lstm-track`` and ``hybrid-lstm-online`` (``hybrid`` with the
``lstm-ade``, ``lstm-track`` or ``lstm-online`` predictor) against both; runs paired by
position set and repetition, a paired t-test per metric.

    python bench/predictor_pairs.py runs/predictor-motion results/predictor-motion/pairs.md
    python bench/predictor_pairs.py STORE OUT.md --pair hybrid:hybrid-no-lstm
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

from searchtrack.experiments.stats import paired_test
from searchtrack.experiments.store import ResultStore

METRICS = ("mission_time_s", "mean_clear_time_s", "mean_tracking_time_s")
PAIRS = (
    ("hybrid", "hybrid-no-lstm"),
    ("hybrid-lstm-ade", "hybrid-no-lstm"),
    ("hybrid-lstm-ade", "hybrid"),
    ("hybrid-lstm-track", "hybrid-no-lstm"),
    ("hybrid-lstm-track", "hybrid"),
    ("hybrid-lstm-online", "hybrid-no-lstm"),
    ("hybrid-lstm-online", "hybrid-lstm-ade"),
)
"""Default pairs (first against second), each kept when the store holds both methods."""


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("store", help="the predictor-motion sweep folder")
    ap.add_argument("out", help="the markdown file to write")
    ap.add_argument(
        "--pair",
        action="append",
        metavar="A:B",
        help="methods to pair, A against B (repeatable; default: the pairs the store holds of "
        + ", ".join(f"{a}:{b}" for a, b in PAIRS)
        + ")",
    )
    args = ap.parse_args()
    with ResultStore(args.store, create=False) as store:
        rows = [r for r in store.rows() if r["status"] == "ok"]
    runs: dict[tuple[str, str], dict[str, dict]] = defaultdict(lambda: defaultdict(dict))
    for r in rows:
        lab = r["labels"]
        nominal = lab.get("factor") in (None, "nominal")
        motion = "random_waypoint" if nominal else str(lab["level"])
        runs[(lab["env"], motion)][lab["method"]][(lab["position_set"], lab["rep"])] = r
    held = {m for by_method in runs.values() for m in by_method}
    if args.pair:
        pairs = [tuple(p.split(":", 1)) for p in args.pair]
        missing = sorted({m for pair in pairs for m in pair} - held)
        if missing or any(len(pair) != 2 for pair in pairs):
            ap.error(f"pairs must be A:B of methods in the store ({', '.join(sorted(held))})")
    else:
        pairs = [pair for pair in PAIRS if set(pair) <= held]
    lines = [
        "# Predictors in hybrid, per target motion (paired by position set and repetition)",
        "",
        "`hybrid` predicts with `lstm`, `hybrid-no-lstm` with constant velocity, "
        "`hybrid-lstm-ade`, `hybrid-lstm-track` and `hybrid-lstm-online` with `lstm-ade`, "
        "`lstm-track` and `lstm-online`. "
        "Differences are first minus second, mean ± standard error; p from a paired t-test.",
        "",
    ]
    for first, second in pairs:
        lines += [
            f"## {first} against {second}",
            "",
            f"| env | target motion | metric | {first} | {second} | paired difference | p "
            "| pairs |",
            "|---|---|---|--:|--:|--:|--:|--:|",
        ]
        for (env, motion), by_method in sorted(runs.items()):
            if by_method.get(first) and by_method.get(second):  # a cell both were run in
                lines += _rows(env, motion, by_method[first], by_method[second])
        lines.append("")
    with open(args.out, "w") as f:
        f.write("\n".join(lines))
    print(f"{len(pairs)} tables -> {args.out}")


def _rows(env: str, motion: str, first: dict, second: dict) -> list[str]:
    """One table row per metric: both means and the paired difference over common runs."""
    common = sorted(set(first) & set(second))
    rows = []
    for metric in METRICS:
        a = np.array([first[k]["metrics"][metric] for k in common], dtype=float)
        b = np.array([second[k]["metrics"][metric] for k in common], dtype=float)
        ok = np.isfinite(a) & np.isfinite(b)  # tracking time: None when nothing cleared
        test = paired_test(a[ok], b[ok])
        d = a[ok] - b[ok]
        se = d.std(ddof=1) / np.sqrt(d.size)
        rows.append(
            f"| {env} | {motion} | {metric} | {np.nanmean(a):.1f} | {np.nanmean(b):.1f} "
            f"| {test.mean_diff:+.1f} ± {se:.1f} | {test.p:.2f} | {test.n} |"
        )
    return rows


if __name__ == "__main__":
    main()
