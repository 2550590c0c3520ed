"""Metrics of a fixed set of short missions per method, for bit-for-bit checks across changes.

    python bench/regression_metrics.py OUT.json [--methods a,b] [--p-cf 0.0]

Writes {key: metrics} without wall-clock fields; compare two files with ``--compare A B``.
"""

from __future__ import annotations

import argparse
import json
import sys

from searchtrack import Scenario
from searchtrack.sim.engine import Mission

WALL = {"wall_time_s", "real_time_factor"}
METHODS = [
    "nearest-frontier",
    "random",
    "exhaustive",
    "swarm",
    "independent",
    "central-kf",
    "ours",
    "hybrid-plus",
]


def cases(methods: list[str], p_cf: float):
    for method in methods:
        for env in ("open", "city2"):
            if method == "swarm" and env != "open":
                continue
            for agents, targets, seeds, cap_s in (
                (2, 2, (0, 1), 120.0),
                (4, 5, (0, 1), 120.0),
                (8, 10, (0,), 300.0),
            ):
                if agents == 8 and env != "city2":
                    continue
                for seed in seeds:
                    key = f"{method}/{env}/{agents}x{targets}/s{seed}/pcf{p_cf}"
                    yield (
                        key,
                        Scenario.build(
                            {
                                "map": {"env": env},
                                "agents": {"count": agents},
                                "targets": {"count": targets},
                                "cap_s": cap_s,
                                "seed": seed,
                                "comm": {"loss_prob": p_cf},
                                "method": {"name": method},
                            }
                        ),
                    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", nargs="?")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--p-cf", type=float, default=0.0)
    ap.add_argument("--compare", nargs=2)
    args = ap.parse_args()
    if args.compare:
        a, b = (json.load(open(f)) for f in args.compare)
        bad = 0
        for k in sorted(set(a) & set(b)):
            diff = {f: (a[k][f], b[k].get(f)) for f in a[k] if f in b[k] and a[k][f] != b[k][f]}
            if diff:
                bad += 1
                print(k, diff)
        print(f"{len(set(a) & set(b))} common, {bad} differ")
        sys.exit(1 if bad else 0)
    out = {}
    for key, sc in cases(args.methods.split(","), args.p_cf):
        r = Mission(sc).run(record=False)
        out[key] = {k: v for k, v in r.metrics.items() if k not in WALL}
        print(key, out[key]["mission_time_s"], flush=True)
    json.dump(out, open(args.out, "w"), indent=1)


if __name__ == "__main__":
    main()
