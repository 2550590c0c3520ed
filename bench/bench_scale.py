"""Per-step cost as teams and target counts grow (issue: speed and scale).

Runs one short mission per (agents, targets) pair on one map and splits the wall time of a step
into the engine (targets, motion, sensing, beliefs, HQ fusion, radio) and the method (agents'
decisions, HQ's ticks, of which HQ's auctions are reported separately), after a warm-up mission
that pays compilation and map set-up (and the road map's landmarks, which a sweep worker finds
once per map).

    python bench/bench_scale.py [--env berlin-large] [--method hybrid] [--agents 8,16,32,64]
                                [--targets 10,50,100] [--sim-s 20]
"""

from __future__ import annotations

import argparse
import os
import resource
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from searchtrack import Scenario
from searchtrack.sim.engine import Mission
from searchtrack.world.planner import cell_graph_for


def _timed(obj, name: str, acc: dict[str, float], key: str) -> None:
    """Wrap ``obj.name`` so that its wall time adds up in ``acc[key]``."""
    inner = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            acc[key] += time.perf_counter() - t0

    setattr(obj, name, wrapper)


def run(env: str, method: str, agents: int, targets: int, sim_s: float) -> dict[str, float]:
    sc = Scenario.build(
        {
            "map": {"env": env},
            "agents": {"count": agents},
            "targets": {"count": targets},
            "cap_s": sim_s,
            "method": {"name": method},
        }
    )
    m = Mission(sc)
    acc = {"decide": 0.0, "advance": 0.0, "sense": 0.0, "hq": 0.0}
    _timed(m, "_decide", acc, "decide")
    _timed(m, "_advance", acc, "advance")
    _timed(m, "_sense", acc, "sense")
    if m.hq is not None:
        _timed(m.hq, "tick", acc, "hq")
    t0 = time.perf_counter()
    r = m.run(record=False)
    wall = time.perf_counter() - t0
    steps = max(m.step_index, 1)
    return {
        "steps": steps,
        "wall_s": wall,
        "rtf": r.metrics["sim_time_s"] / wall,
        "engine_ms": 1e3 * (acc["advance"] + acc["sense"]) / steps,
        "method_ms": 1e3 * acc["decide"] / steps,
        "hq_ms": 1e3 * acc["hq"] / steps,
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--env", default="berlin-large")
    ap.add_argument("--method", default="hybrid")
    ap.add_argument("--agents", default="8,16,32,64")
    ap.add_argument("--targets", default="10,50,100")
    ap.add_argument("--sim-s", type=float, default=20.0)
    args = ap.parse_args()
    agents = [int(x) for x in args.agents.split(",")]
    targets = [int(x) for x in args.targets.split(",")]

    t0 = time.perf_counter()
    run(args.env, args.method, agents[0], targets[0], 2.0)  # set-up and compilation
    # What a sweep worker pays once per map: the road map's landmarks (found at its first
    # goal-directed search, which a 2 s mission may not make).
    m = Mission(Scenario.build({"map": {"env": args.env}, "cap_s": 1.0}))
    _ = cell_graph_for(m.planner, m.geometry).searches.landmark_distances
    warm = time.perf_counter() - t0
    print(f"{args.method} on {args.env}, {args.sim_s:.0f} s missions; warm-up {warm:.1f} s")
    print("| agents | targets | RTF | engine ms/step | method ms/step | of which HQ ms/step |")
    print("|--:|--:|--:|--:|--:|--:|")
    for n in agents:
        for k in targets:
            f = run(args.env, args.method, n, k, args.sim_s)
            print(
                f"| {n} | {k} | {f['rtf']:.1f}x | {f['engine_ms']:.2f} | {f['method_ms']:.2f} "
                f"| {f['hq_ms']:.2f} |",
                flush=True,
            )
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory: {peak_mb:.0f} MB")


if __name__ == "__main__":
    main()
