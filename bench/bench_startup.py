"""How long a fresh process takes to run its first short mission (issue: speed and scale).

Each repetition starts a new Python process (as a spawned sweep worker or a ``searchtrack run``
starts) and times, inside it: importing the engine, building the first mission (the map from
the disk cache, the method, the compiled kernels loaded from numba's cache) and running it. The
figures are medians over the repetitions; the first repetition after a change to the sources
also recompiles kernels, so run it twice and read the second.

    python bench/bench_startup.py [--method NAME] [--env ENV] [--cap-s 10] [--reps 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

CHILD = """
import json, os, sys, time
os.environ.setdefault("OMP_NUM_THREADS", "1")
t0 = time.perf_counter()
from searchtrack.scenario import Scenario
from searchtrack.sim.engine import Mission
t1 = time.perf_counter()
sc = Scenario.build(json.loads(sys.argv[1]))
mission = Mission(sc)
mission.reset()
t2 = time.perf_counter()
mission.run(record=False)
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "set-up": t2 - t1, "mission": t3 - t2, "total": t3 - t0}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--method", default="hybrid-plus")
    ap.add_argument("--env", default="city2")
    ap.add_argument("--agents", type=int, default=8)
    ap.add_argument("--targets", type=int, default=10)
    ap.add_argument("--cap-s", type=float, default=10.0)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    scenario = {
        "map": {"env": args.env},
        "agents": {"count": args.agents},
        "targets": {"count": args.targets},
        "cap_s": args.cap_s,
        "method": {"name": args.method},
    }
    runs = []
    for _ in range(args.reps):
        out = subprocess.run(
            [sys.executable, "-c", CHILD, json.dumps(scenario)],
            capture_output=True,
            text=True,
            check=True,
        )
        runs.append(json.loads(out.stdout.splitlines()[-1]))
    print(
        f"{args.method} on {args.env}, {args.agents} agents, {args.targets} targets, "
        f"a {args.cap_s:g} s mission in a fresh process ({args.reps} processes, medians):"
    )
    for part in ("import", "set-up", "mission", "total"):
        values = [r[part] for r in runs]
        print(
            f"  {part:8s} {statistics.median(values):.3f} s "
            f"(min {min(values):.3f}, max {max(values):.3f})"
        )


if __name__ == "__main__":
    main()
