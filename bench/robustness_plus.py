"""Robustness of ``hybrid-plus``: heavy message and report loss against ``central-kf``, and
unreliable reporters with and without HQ's online trust learning (issue 12).

    python bench/robustness_plus.py [--seeds 10] [--first-seed 1000] [--workers 2] [--out F.md]

Open area, 2/4/8 agents x 10 targets, the same seeds for every condition and method (paired
t-tests on the per-seed differences). Conditions: nominal; p_cf = 0.8 (agent <-> HQ messages);
p_ef = 0.8 (third-party reports); one of the two reporters unreliable (half of its reports name
a random free place), with trust learning on and off.

Each ratio to the nominal time has a 95 % bootstrap interval (the missions drawn again with
replacement, the same draw for the condition and the method's nominal runs): on 30 missions
it spans ten points or more, so a ratio near a threshold needs more seeds.
"""

from __future__ import annotations

import argparse
import itertools
from multiprocessing import Pool

import numpy as np
from scipy import stats

from searchtrack import Scenario, run_mission
from searchtrack.experiments.stats import ratio_interval

TEAMS = ((2, 10), (4, 10), (8, 10))
CONDITIONS: dict[str, dict] = {
    "nominal": {},
    "p_cf 0.8": {"comm": {"loss_prob": 0.8}},
    "p_ef 0.8": {"reporters": {"loss_prob": 0.8}},
    "unreliable, learning": {"reporters": {"unreliable": 1, "unreliable_prob": 0.5}},
    "unreliable, no learning": {
        "reporters": {"unreliable": 1, "unreliable_prob": 0.5, "learn_trust": False}
    },
}
METHODS = ("hybrid-plus", "hybrid", "central-kf")


def one(job: tuple[str, str, int, int, int]) -> tuple[str, str, int, int, float, float]:
    cond, method, agents, targets, seed = job
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": agents},
            "targets": {"count": targets},
            "method": {"name": method},
            **CONDITIONS[cond],
        }
    )
    m = run_mission(sc, seed=seed, record=False).metrics
    return cond, method, agents, seed, m["mission_time_s"], m["mean_clear_time_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    jobs = [
        (c, m, a, t, s) for c, m, (a, t), s in itertools.product(CONDITIONS, METHODS, TEAMS, seeds)
    ]
    with Pool(args.workers) as pool:
        rows = pool.map(one, jobs, chunksize=1)
    res = {(c, m, a, s): (mt, ct) for c, m, a, s, mt, ct in rows}

    def values(cond: str, method: str, k: int) -> np.ndarray:
        return np.array([res[(cond, method, a, s)][k] for a, _ in TEAMS for s in seeds])

    lines = [
        f"open, agents {{2, 4, 8}} x 10 targets, seeds {seeds.start}-{seeds.stop - 1} "
        f"({len(TEAMS) * len(seeds)} missions per condition and method); mean over them.",
        "",
        "| condition | method | mission time [s] | mean clear time [s] | vs nominal | "
        "95 % interval | hybrid-plus − method, mission time (p) |",
        "|---|---|--:|--:|--:|--:|--:|",
    ]
    for cond, method in itertools.product(CONDITIONS, METHODS):
        mt, ct = values(cond, method, 0), values(cond, method, 1)
        nominal_runs = values("nominal", method, 0)
        nominal = nominal_runs.mean()
        lo, hi = ratio_interval(mt, nominal_runs)
        test = ""
        if method != "hybrid-plus":
            d = values(cond, "hybrid-plus", 0) - mt
            p = stats.ttest_rel(values(cond, "hybrid-plus", 0), mt).pvalue
            test = f"{d.mean():+.1f} (p={p:.3g})"
        lines.append(
            f"| {cond} | {method} | {mt.mean():.1f} | {ct.mean():.1f} | "
            f"{mt.mean() / nominal:.3f}× | {lo:.3f}–{hi:.3f} | {test} |"
        )
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
