"""Compare two runs of the same sweep, run by run (issue: speed and scale).

A change that should not move any mission is checked by counting the runs whose metrics are
identical; a change that may move them in the last bits (a different but equivalent
computation) is checked per cell with a paired t-test on the runs both stores hold (the same
run key is the same scenario and seed): the figures should stay within noise.

    python bench/compare_stores.py OLD_DIR NEW_DIR [--metric mission_time_s] [--alpha 0.05]
    python bench/compare_stores.py results/comparative/runs.jsonl.gz NEW_DIR
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
from collections import defaultdict

import numpy as np

from searchtrack.experiments.stats import paired_test
from searchtrack.experiments.store import ResultStore
from searchtrack.experiments.worker import WALL_KEYS

CELL_LABELS = ("env", "agents", "targets", "method", "factor", "level")


def _ok_runs(source: str) -> dict[str, dict]:
    """The ok runs of a sweep folder, or of a ``runs.jsonl.gz`` export (one JSON object per
    run: key, labels, metrics), such as ``results/comparative/runs.jsonl.gz``."""
    if source.endswith(".jsonl.gz"):
        with gzip.open(source, "rt") as f:
            return {r["key"]: r for r in map(json.loads, f)}
    with ResultStore(source, create=False) as store:
        return {r["key"]: r for r in store.rows() if r["status"] == "ok"}


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--metric", default="mission_time_s")
    ap.add_argument("--alpha", type=float, default=0.05)
    args = ap.parse_args()
    old, new = _ok_runs(args.old), _ok_runs(args.new)
    common = sorted(set(old) & set(new))
    if not common:
        sys.exit("no run is in both stores")

    identical = 0
    one_sided: set[str] = set()  # metrics only one store records (added since, or dropped)
    cells: dict[tuple, list[tuple[float, float]]] = defaultdict(list)
    for key in common:
        a, b = old[key]["metrics"], new[key]["metrics"]
        shared = (set(a) & set(b)) - set(WALL_KEYS)
        one_sided |= set(a) ^ set(b)
        if all(a[k] == b[k] for k in shared):
            identical += 1
        labels = old[key]["labels"]
        cell = tuple(labels.get(k) for k in CELL_LABELS)
        cells[cell].append((float(a[args.metric]), float(b[args.metric])))
    print(
        f"{len(common)} runs in both ({len(old)} old, {len(new)} new); "
        f"{identical} with identical metrics, {len(common) - identical} differ"
    )
    if one_sided - set(WALL_KEYS):
        print(f"not compared (in one store only): {', '.join(sorted(one_sided - set(WALL_KEYS)))}")
    moved = []
    for cell, pairs in sorted(cells.items(), key=lambda kv: str(kv[0])):
        ref, other = np.array(pairs).T
        if np.array_equal(ref, other):
            continue
        test = paired_test(other, ref)  # new − old
        moved.append((cell, test))
    print(f"{len(cells)} cells, {len(moved)} with any {args.metric} difference")
    if moved:
        print("| cell | n | old mean | new mean | new − old | p |")
        print("|---|--:|--:|--:|--:|--:|")
        for cell, t in moved:
            name = " ".join(str(c) for c in cell if c is not None)
            flag = " *" if t.p < args.alpha else ""
            print(
                f"| {name} | {t.n} | {t.other_mean:.2f} | {t.ref_mean:.2f} | {t.mean_diff:+.2f} "
                f"| {t.p:.3f}{flag} |"
            )
        sig = sum(t.p < args.alpha for _, t in moved)
        print(
            f"{sig} of the {len(moved)} cells that moved differ at p < {args.alpha} "
            f"(about {args.alpha * len(moved):.1f} expected by chance alone)"
        )


if __name__ == "__main__":
    main()
