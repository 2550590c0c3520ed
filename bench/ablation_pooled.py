"""Pooled paired differences of an ablation sweep: per environment, every column minus the
reference over all of the environment's paired runs (same cell, position set and rep), with a
paired t-test (the table of the ablation in ``README.md`` and ``results/README.md``).

    python bench/ablation_pooled.py runs/ablation [--metric mission_time_s]
"""

from __future__ import annotations

import argparse

from searchtrack.experiments.stats import paired_tests
from searchtrack.experiments.store import ResultStore

#: Runs are paired on these (same cell, position set and rep) and pooled per environment.
PAIR_ON = ["agents", "targets", "position_set", "rep"]


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("store", help="a sweep folder")
    ap.add_argument("--metric", default="mission_time_s")
    ap.add_argument("--reference", default="hybrid-plus")
    args = ap.parse_args()
    with ResultStore(args.store, create=False) as store:
        df = store.frame()
    df = df[df["status"] == "ok"]
    tests = paired_tests(df, args.reference, args.metric, by=["env"], pair_on=PAIR_ON)
    envs = list(dict.fromkeys(df["env"]))
    print(f"{args.metric}: column − {args.reference}, pooled per env (n pairs, p)")
    print("| column | " + " | ".join(envs) + " |")
    print("|---|" + "--:|" * len(envs))
    for col in dict.fromkeys(tests["method"]):
        cells = []
        for env in envs:
            row = tests[(tests["method"] == col) & (tests["env"] == env)]
            if row.empty:
                cells.append("–")
                continue
            r = row.iloc[0]  # mean_diff is reference − column
            cells.append(f"{-r['mean_diff']:+.1f} (n {int(r['n'])}, p {r['p']:.2g})")
        print(f"| {col} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
