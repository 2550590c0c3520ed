"""Controlled tracking study: each method's tracking alone, from the same first sighting.

The preset's mean tracking time (first detection to cleared, over the targets a method
cleared) mixes how a method tracks with which targets it gets to track: a method that finds
targets later, or gives up on the hard ones, averages over easier sightings. Here every method
starts from the same situation: one agent and one target, the target placed in line of sight
on the open map (or ``--env``), the agent's sensor fixed: each of ``--cases`` gives its range
and the start distance (``8:7``: range 8 m, target 7 m away; ``7:6.9``: at the edge of the
range, where a target is easily lost again), ``--sigmas`` its noise σ_o at 1 m, the miss
probability is ``MISS_PROB``. The target moves as in the presets (the scenario's default
motion). Runs share their seeds across methods (placement, the target's path, the sensor
draws), so methods are compared run by run. A method may carry parameters:
``hybrid-plus:lead_max_s=1``.

Per setting and method: the share of targets cleared within the cap, the mean and median
tracking time of the cleared ones (the preset's figure), and the mean with an uncleared
target counted until the cap, compared with the reference's by a paired t-test.

    python bench/tracking_controlled.py --runs 40 --out results/tracking
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from searchtrack import Scenario
from searchtrack.cli import _parse_set
from searchtrack.experiments.spec import PRESETS
from searchtrack.experiments.stats import paired_test
from searchtrack.sim.engine import Mission
from searchtrack.sim.world import scenario_map
from searchtrack.world.planner import planner_for

MISS_PROB = 0.12
#: The comparative preset's methods.
METHODS = [m if isinstance(m, str) else m["name"] for m in PRESETS["comparative"]["methods"]]


def placements(sc: Scenario, runs: int, distance_m: float, seed: int) -> list[np.ndarray]:
    """``runs`` (agent, target) start pairs (2, 2): the agent in the map's central 70 %, the
    target ``distance_m`` away at a random bearing, both free and in line of sight."""
    grid_map = scenario_map(sc)
    planner, size = planner_for(grid_map, sc.agents.radius_m), np.asarray(grid_map.size_m, float)
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    while len(out) < runs:
        agent = rng.uniform(0.15 * size, 0.85 * size)
        bearing = rng.uniform(0.0, 2.0 * np.pi)
        target = agent + distance_m * np.array([np.cos(bearing), np.sin(bearing)])
        pair = np.stack([agent, target])
        if planner.is_free(pair).all() and planner.segment_free(agent[None], target[None])[0]:
            out.append(pair)
    return out


def parse_method(text: str) -> tuple[str, dict[str, Any]]:
    """``name`` or ``name:key=value;key=value`` (values as TOML scalars) → (name, params)."""
    name, _, rest = text.partition(":")
    return name, _parse_set([item for item in rest.split(";") if item])


def run_setting(
    env: str,
    methods: list[str],
    sigma: float,
    range_m: float,
    distance_m: float,
    runs: int,
    cap_s: float,
    seed: int,
) -> dict[str, np.ndarray]:
    """Tracking time (NaN: not cleared within the cap) per method and run."""
    base = Scenario.build(
        {
            "map": {"env": env},
            "agents": {
                "count": 1,
                "range_m": [range_m, range_m],
                "noise_at_1m_m": [sigma, sigma],
                "miss_prob": [MISS_PROB, MISS_PROB],
            },
            "targets": {"count": 1},
            "cap_s": cap_s,
            "seed": seed,
        }
    )
    starts = placements(base, runs, distance_m, seed)
    out: dict[str, np.ndarray] = {}
    for label in methods:
        name, params = parse_method(label)
        times = np.full(runs, np.nan)
        for i, pair in enumerate(starts):
            sc = base.replace(seed=seed + 1 + i, method={"name": name, "params": params})
            r = Mission(sc, agent_start=pair[:1], target_start=pair[1:]).run()
            fd, ct = float(r.first_detection_s[0]), float(r.clear_s[0])
            if np.isfinite(fd) and np.isfinite(ct):
                times[i] = ct - fd
        out[label] = times
    return out


def table(results: dict[str, np.ndarray], ref: str, cap_s: float) -> list[str]:
    """Markdown rows: one per method."""
    rows = [
        "| method | cleared | mean (cleared) | median (cleared) | mean, uncleared until the cap "
        f"| − {ref}, paired (p) |",
        "|---|--:|--:|--:|--:|--:|",
    ]
    capped_ref = np.where(np.isfinite(results[ref]), results[ref], cap_s)
    for name, x in results.items():
        ok = np.isfinite(x)
        capped = np.where(ok, x, cap_s)
        diff = ""
        if name != ref:
            test = paired_test(capped, capped_ref)
            diff = f"{test.mean_diff:+.1f} ({test.p:.3f})"
        mean = f"{x[ok].mean():.1f}" if ok.any() else "–"
        med = f"{np.median(x[ok]):.1f}" if ok.any() else "–"
        share = f"{100 * ok.mean():.0f} %"
        rows.append(f"| `{name}` | {share} | {mean} | {med} | {capped.mean():.1f} | {diff} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40, help="runs per setting and method")
    ap.add_argument("--sigmas", default="0.7,1.0,1.3", help="sensor noise σ_o at 1 m [m]")
    ap.add_argument(
        "--cases", default="8:5,8:7,7:6.9", help="sensor range:start distance pairs [m]"
    )
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--env", default="open", help="built-in environment")
    ap.add_argument("--cap-s", type=float, default=120.0, help="mission cap [s]")
    ap.add_argument("--seed", type=int, default=20261221)
    ap.add_argument("--out", type=Path, help="folder for report.md and runs.csv")
    args = ap.parse_args(argv)
    methods = args.methods.split(",")
    ref = methods[0]
    lines = [
        "# Controlled tracking: one agent, one target placed in view",
        "",
        f"Map `{args.env}`, one agent (miss probability {MISS_PROB:g}), cap "
        f"{args.cap_s:g} s, {args.runs} runs per setting on common seeds (seed {args.seed}). "
        "Times in seconds from first detection; the last column compares the mean with "
        f"uncleared targets counted until the cap against `{ref}`'s (paired t-test).",
    ]
    csv_rows: list[tuple[float, float, float, str, int, float]] = []
    t0 = time.perf_counter()
    for sigma in (float(s) for s in args.sigmas.split(",")):
        for case in args.cases.split(","):
            rng_m, dist = (float(v) for v in case.split(":"))
            res = run_setting(
                args.env, methods, sigma, rng_m, dist, args.runs, args.cap_s, args.seed
            )
            lines += ["", f"## σ_o = {sigma:g} m, range {rng_m:g} m, start {dist:g} m away", ""]
            lines += table(res, ref, args.cap_s)
            for name, x in res.items():
                csv_rows += [(sigma, rng_m, dist, name, i, float(v)) for i, v in enumerate(x)]
            print("\n".join(lines[-len(methods) - 4 :]), flush=True)
    lines += ["", f"_{len(csv_rows)} missions in {time.perf_counter() - t0:.0f} s, one process._"]
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "report.md").write_text("\n".join(lines) + "\n")
        with open(args.out / "runs.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(
                ["sigma_o_m", "range_m", "start_distance_m", "method", "run", "tracking_time_s"]
            )
            w.writerows(csv_rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
