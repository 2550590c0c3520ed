"""Pooled paired differences of an ablation sweep: per environment, every column minus the
reference over all of the environment's paired runs (same cell, position set and rep), with a
paired t-test (the table of the ablation in ``README.md`` and ``results/README.md``).

    python bench/ablation_pooled.py runs/ablation [--metric mission_time_s]
"""

from __future__ import annotations

import argparse

from searchtrack.experiments.stats import paired_test
from searchtrack.experiments.store import ResultStore

PAIR_ON = ["env", "agents", "targets", "position_set", "rep"]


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
    envs = list(dict.fromkeys(df["env"]))
    columns = [m for m in dict.fromkeys(df["method"]) if m != args.reference]
    print(f"{args.metric}: column − {args.reference}, pooled per env (n pairs, p)")
    print("| column | " + " | ".join(envs) + " |")
    print("|---|" + "--:|" * len(envs))
    for col in columns:
        cells = []
        for env in envs:
            sub = df[df["env"] == env]
            ref = sub[sub["method"] == args.reference].set_index(PAIR_ON)[args.metric]
            other = sub[sub["method"] == col].set_index(PAIR_ON)[args.metric]
            common = ref.index.intersection(other.index)
            if not len(common):
                cells.append("–")
                continue
            res = paired_test(other.loc[common].to_numpy(), ref.loc[common].to_numpy())
            cells.append(f"{res.mean_diff:+.1f} (n {len(common)}, p {res.p:.2g})")
        print(f"| {col} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
