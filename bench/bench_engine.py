"""Real-time factor and peak memory of one mission (SPEC 11; issue: engine speed).

Default: city2, 8 agents, 10 targets, 300 s cap, nearest-frontier, on one core. The first run of
a process also builds the map's planner graph and belief footprints (cached afterwards); that
set-up time is reported separately from the per-mission figures.

    python bench/bench_engine.py [--method NAME] [--env ENV] [--seeds 5] [--profile]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from searchtrack import Scenario
from searchtrack.sim.engine import Mission


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--method", default="nearest-frontier")
    ap.add_argument("--env", default="city2")
    ap.add_argument("--agents", type=int, default=8)
    ap.add_argument("--targets", type=int, default=10)
    ap.add_argument("--cap-s", type=float, default=300.0)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--profile", action="store_true", help="print a cProfile of one mission")
    args = ap.parse_args()

    base = Scenario.build(
        {
            "map": {"env": args.env},
            "agents": {"count": args.agents},
            "targets": {"count": args.targets},
            "cap_s": args.cap_s,
            "method": {"name": args.method},
        }
    )
    t0 = time.perf_counter()
    Mission(base)  # builds and caches the map's planner and footprints
    setup = time.perf_counter() - t0

    rtf, wall, sim = [], [], []
    for seed in range(args.seeds):
        m = Mission(base.replace(seed=seed))
        t = time.perf_counter()
        r = m.run(record=True)
        w = time.perf_counter() - t
        wall.append(w)
        sim.append(r.metrics["sim_time_s"])
        rtf.append(r.metrics["sim_time_s"] / w)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"{args.method} on {args.env}, {args.agents} agents, {args.targets} targets, "
        f"cap {args.cap_s:.0f} s"
    )
    print(f"  map set-up (once per process): {setup:.2f} s")
    print(f"  missions: {args.seeds}, simulated {statistics.mean(sim):.0f} s each on average")
    print(
        f"  wall per mission: mean {statistics.mean(wall):.3f} s "
        f"(min {min(wall):.3f}, max {max(wall):.3f})"
    )
    print(
        f"  real-time factor: mean {statistics.mean(rtf):.0f}x "
        f"(min {min(rtf):.0f}x, max {max(rtf):.0f}x)"
    )
    print(f"  peak resident memory: {peak_mb:.0f} MB")
    if args.profile:
        import cProfile
        import pstats

        m = Mission(base.replace(seed=0))
        cProfile.runctx("m.run()", globals(), {"m": m}, "/tmp/searchtrack.prof")
        pstats.Stats("/tmp/searchtrack.prof").sort_stats("cumulative").print_stats(30)


if __name__ == "__main__":
    main()
