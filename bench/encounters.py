"""How each method meets its targets, and what that does to its tracking time (issue 12).

The comparative preset's tracking time (first detection to cleared, over the targets cleared)
depends on how a target is first seen. A target walking away from the agent that saw it is
closed in on at s_a − s_o (0.2 m/s by default); one walking toward it at up to s_a + s_o.
This probe runs missions step by step and, at each target's first detection, reads from the
engine's ground truth (on the side; nothing reaches the method) the range from the agent that
saw it and the target's speed along the line from that agent: *away* above +0.05 m/s, *toward*
below −0.05 m/s, *across* in between. It prints, per environment and method:

- the share of first sightings in each class and the mean tracking time of each;
- the method's mean tracking time, and that mean with its per-class times weighted by the
  first method's class shares (``--methods``' first entry): what it would be had it met its
  targets as the first method does.

    python bench/encounters.py
    python bench/encounters.py --envs city1 --seeds 24 --min-range 5
    python bench/encounters.py --methods "hybrid-plus,hybrid-plus:dispatch_reports=false"

A method is a name, or a name and parameters as ``name:key=value;key=value``.
"""

from __future__ import annotations

import argparse
import itertools
from multiprocessing import Pool

import numpy as np

from searchtrack import Scenario
from searchtrack.errors import SearchtrackError
from searchtrack.methods.base import make_method
from searchtrack.sim.engine import Mission
from searchtrack.world.builtin import BUILTIN_ENVS
from tracking_controlled import parse_method  # bench/, the script's own folder

CLASSES = ("away", "toward", "across")
#: Radial speed beyond which a target walks away from (or toward) the agent [m/s].
RADIAL_MPS = 0.05


def one(job: tuple[str, str, int, int, int]) -> list[tuple[str, float, float]]:
    """(class, range at first sighting [m], tracking time [s], NaN if never cleared) per
    target first seen in one mission."""
    env, label, agents, targets, seed = job
    method, params = parse_method(label)
    sc = Scenario.build(
        {
            "map": {"env": env},
            "agents": {"count": agents},
            "targets": {"count": targets},
            "seed": seed,
            "positions_seed": seed + 7919,
            "method": {"name": method, "params": params},
        }
    )
    m = Mission(sc, method=method)
    first: dict[int, tuple[float, str, float]] = {}
    seen = 0
    prev = m.targets.positions.copy()
    while not m.done:
        m.step()
        pos = m.targets.positions
        vel = (pos - prev) / sc.dt_s
        prev = pos.copy()
        for t, a, k, *_ in m.detections[seen:]:
            if k < 0 or k in first:
                continue
            r = pos[k] - m.kin.xy[a]
            d = float(np.hypot(*r))
            radial = float(vel[k] @ r) / max(d, 1e-9)
            kind = "away" if radial > RADIAL_MPS else "toward" if radial < -RADIAL_MPS else "across"
            first[k] = (t, kind, d)
        seen = len(m.detections)
    return [(kind, d, float(m.clear_time[k] - t)) for k, (t, kind, d) in first.items()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", nargs="+", default=["open", "city1", "city2"])
    ap.add_argument(
        "--methods", default="hybrid-plus,exhaustive,central-kf,independent,random,hybrid"
    )
    ap.add_argument("--cells", default="2x5,4x5,8x10", help="agents x targets, comma-separated")
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--first-seed", type=int, default=500)
    ap.add_argument("--min-range", type=float, default=0.0, help="only sightings from this far [m]")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for label in methods:  # a bad name or parameter fails here, before any mission
        try:
            make_method(*parse_method(label))
        except SearchtrackError as exc:
            ap.error(f"--methods: {exc}")
    try:
        cells = [(int(a), int(t)) for a, t in (c.split("x") for c in args.cells.split(","))]
    except ValueError:
        ap.error(f"--cells: expected agents x targets, e.g. 2x5,4x5; got {args.cells!r}")
    unknown = [e for e in args.envs if e not in BUILTIN_ENVS]
    if unknown:
        ap.error(f"--envs: unknown {', '.join(unknown)}; known: {', '.join(BUILTIN_ENVS)}")
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(
        f"cells {args.cells}, seeds {seeds.start}-{seeds.stop - 1}, first sightings from "
        f"{args.min_range:g} m on; tracking time [s] over the targets cleared\n"
    )
    print(
        "| env | method | first sightings | away | toward | across | tracking: away | toward | "
        f"across | all | with {methods[0]}'s shares |"
    )
    print("|---|---|" + "--:|" * 9)
    with Pool(args.workers) as pool:
        for env in args.envs:
            jobs = [(env, m, a, t, s) for m, (a, t), s in itertools.product(methods, cells, seeds)]
            per = len(cells) * len(seeds)
            done = pool.map(one, jobs, chunksize=2)
            ref_share: dict[str, float] = {}
            for i, method in enumerate(methods):
                rows = [
                    x for r in done[i * per : (i + 1) * per] for x in r if x[1] >= args.min_range
                ]
                kind = np.array([r[0] for r in rows])
                trk = np.array([r[2] for r in rows])
                share = {c: float(np.mean(kind == c)) if rows else float("nan") for c in CLASSES}
                mean = {
                    c: float(np.nanmean(trk[kind == c])) if (kind == c).any() else float("nan")
                    for c in CLASSES
                }
                if i == 0:
                    ref_share = share
                adjusted = sum(ref_share[c] * mean[c] for c in CLASSES if np.isfinite(mean[c]))
                print(
                    f"| {env} | {method} | {len(rows)} | "
                    + " | ".join(f"{share[c]:.2f}" for c in CLASSES)
                    + " | "
                    + " | ".join(f"{mean[c]:.1f}" for c in CLASSES)
                    + f" | {np.nanmean(trk):.1f} | {adjusted:.1f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
