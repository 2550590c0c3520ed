"""Resident memory of one sweep worker over many runs (issue: speed and scale).

Executes the runs of a preset one after another in this process, as a sweep worker does, and
prints the resident set size every ``--every`` runs: it should level off once every map and
method has been met, not keep growing.

    python bench/bench_memory.py [--preset comparative] [--runs 2000] [--every 200]
"""

from __future__ import annotations

import argparse
import os
import random
import time
import tomllib

os.environ.setdefault("OMP_NUM_THREADS", "1")

from searchtrack import Scenario
from searchtrack.experiments.spec import load_sweep
from searchtrack.experiments.sweep import expand
from searchtrack.experiments.worker import prepare_process, run_one


def rss_mb() -> float:
    """Current resident set size [MB] (Linux)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--preset", default="comparative")
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--every", type=int, default=200)
    ap.add_argument("--cap-s", type=float, default=60.0, help="shorter missions, more of them")
    args = ap.parse_args()
    prepare_process()
    runs = expand(load_sweep(args.preset))
    random.Random(0).shuffle(runs)  # every method and map early, as a sweep's chunks mix them
    runs = runs[: args.runs]
    t0 = time.perf_counter()
    print(f"{args.preset}: {len(runs)} runs in one process, missions capped at {args.cap_s:.0f} s")
    print("| runs | RSS MB | wall s |")
    print("|--:|--:|--:|")
    failed = 0
    for i, run in enumerate(runs, 1):
        task = run.task()
        sc = Scenario.build(tomllib.loads(task["payload"]["scenario"]), "run")
        task["payload"] = {"scenario": sc.replace(cap_s=min(args.cap_s, sc.cap_s)).to_toml()}
        failed += run_one(task).get("status") != "ok"
        if i % args.every == 0 or i == len(runs):
            print(f"| {i} | {rss_mb():.0f} | {time.perf_counter() - t0:.0f} |", flush=True)
    print(f"failed runs: {failed}")


if __name__ == "__main__":
    main()
