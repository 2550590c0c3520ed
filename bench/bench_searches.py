"""Goal-directed searches on a map's road map (the belief cells' graph) with 0, 8 and 16
landmarks: the time to find the landmarks, the time per search over random node pairs (all of
them, and those with a path between them), and a check that every setting returns the same
paths and distances.

    python bench/bench_searches.py [--envs city2 berlin-large] [--pairs 300]
"""

from __future__ import annotations

import argparse
import hashlib
import time

import numpy as np

from searchtrack import Scenario
from searchtrack.sim.engine import Mission
from searchtrack.world.dijkstra import ShortestPaths
from searchtrack.world.planner import cell_graph_for


def _timed(search: ShortestPaths, pairs: list[tuple[int, int]], rounds: int) -> float:
    """Best mean time per search over ``rounds`` passes [ms]."""
    best = np.inf
    for _ in range(rounds):
        t = time.perf_counter()
        for a, b in pairs:
            search.chain(a, b)
        best = min(best, (time.perf_counter() - t) / max(len(pairs), 1))
    return 1e3 * best


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--envs", nargs="+", default=["city2", "berlin-large"])
    ap.add_argument("--landmarks", default="0,8,16")
    ap.add_argument("--pairs", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    print("| map | nodes | landmarks | finding them | per search, any pair | with a path |")
    print("|---|--:|--:|--:|--:|--:|")
    for env in args.envs:
        m = Mission(Scenario.build({"map": {"env": env}, "cap_s": 1.0}))
        graph = cell_graph_for(m.planner, m.geometry).graph
        xy = m.geometry.cell_xy
        rng = np.random.default_rng(0)
        n = graph.shape[0]
        pairs = [(int(a), int(b)) for a, b in rng.integers(n, size=(args.pairs, 2))]
        digests = set()
        joined: list[tuple[int, int]] | None = None
        for count in (int(x) for x in args.landmarks.split(",")):
            search = ShortestPaths(graph, xy, landmarks=count)
            t = time.perf_counter()
            shape = search.landmark_distances.shape
            found = time.perf_counter() - t
            search.chain(*pairs[0])  # compiled
            digest = hashlib.sha1()
            for a, b in pairs:
                nodes, d = search.chain(a, b)
                digest.update(nodes.tobytes() + d.tobytes())
            digests.add(digest.hexdigest())
            if joined is None:
                joined = [(a, b) for a, b in pairs if search.chain(a, b)[0].size]
            print(
                f"| {env} | {n} | {shape[1]} | {1e3 * found:.0f} ms "
                f"| {_timed(search, pairs, args.rounds):.3f} ms "
                f"| {_timed(search, joined, args.rounds):.3f} ms ({len(joined)} pairs) |",
                flush=True,
            )
        print(f"same paths and distances with every setting: {len(digests) == 1}")


if __name__ == "__main__":
    main()
