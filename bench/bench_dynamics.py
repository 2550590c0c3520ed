"""Unicycle dynamics and MuJoCo (issue 18): real-time factors, and 2D against 3D missions.

    python bench/bench_dynamics.py rtf [--reps 2]
    python bench/bench_dynamics.py compare [--envs open,city2] [--seeds 0,1,2] [--cap-s 600]
        [--out results/unicycle/physics.json]
    python bench/bench_dynamics.py ranks SWEEP_DIR [--out results/unicycle/rankings.md]
    python bench/bench_dynamics.py track [--envs open,city1,city2] [--seeds 0,1,2]

``rtf``: the same missions (city2, 4 agents x 5 targets, 300 s cap; two methods, two seeds) with
holonomic and unicycle dynamics, and in MuJoCo; real-time factor = simulated time / engine wall
time summed over the missions (the best of ``--reps``), and the motion model's own cost per step.
``compare``: per method, map and seed, the 2D unicycle engine against MuJoCo (2 agents x 10
targets, the same scenario, the same seeds), and the per-method means and gaps.
``track``: one robot following the same shortest path (between two random free points) in the
2D unicycle model and in MuJoCo, no method on top: arrival times and how far apart the two
trajectories get (the motion models alone, before any decision can diverge).
``ranks``: the unicycle sweep's cells against the holonomic runs of the same cells and seeds
(``results/comparative/runs.jsonl.gz``, position set 0, the same reps): per cell the methods
ranked by mean mission time under each model, and Kendall's tau between the two rankings.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path
from typing import Any

from searchtrack import Scenario
from searchtrack.sim.engine import Mission

RTF_METHODS = ["nearest-frontier", "hybrid-plus"]
METHODS = ["hybrid-plus", "hybrid", "random", "independent", "central-kf", "exhaustive", "swarm"]
KEYS = ["mission_time_s", "mean_clear_time_s", "tracked_ratio", "mean_distance_m"]


def _scenario(env: str, method: str, seed: int, n: int, m: int, cap: float | None, **more: Any):
    data: dict[str, Any] = {
        "map": {"env": env},
        "agents": {"count": n},
        "targets": {"count": m},
        "cap_s": "none" if cap is None else cap,
        "seed": seed,
        "method": {"name": method},
    }
    for k, v in more.items():
        data.setdefault(k, {}).update(v)
    return Scenario.build(data)


def _mission(sc: Scenario, physics: bool, body_radius_m: float | None = None) -> Mission:
    if physics:
        from searchtrack.physics.mujoco_sim import PhysicsMission

        return PhysicsMission(sc, body_radius_m=body_radius_m)
    return Mission(sc)


def rtf(reps: int) -> dict[str, Any]:
    """Real-time factors of holonomic, unicycle and MuJoCo missions."""
    out: dict[str, Any] = {}
    variants = {
        "holonomic": ({}, False),
        "unicycle": ({"agents": {"dynamics": "unicycle"}}, False),
        "unicycle fov120": (
            {"agents": {"dynamics": "unicycle"}, "sensor": {"fov_deg": 120.0}},
            False,
        ),
        "mujoco fov120": ({"sensor": {"fov_deg": 120.0}}, True),
    }
    for label, (more, physics) in variants.items():
        best_sim, best_wall, best_move = 0.0, float("inf"), float("inf")
        for _ in range(reps):
            sim = wall = move_s = 0.0
            steps = 0
            for method in RTF_METHODS:
                for seed in (0, 1):
                    m = _mission(_scenario("city2", method, seed, 4, 5, 300.0, **more), physics)
                    move = m.kin.move
                    spent = [0.0]

                    def timed(dt_s: float, move=move, spent=spent) -> None:
                        t0 = time.perf_counter()
                        move(dt_s)
                        spent[0] += time.perf_counter() - t0

                    m.kin.move = timed  # type: ignore[method-assign]
                    r = m.run(record=False)
                    sim += r.metrics["sim_time_s"]
                    wall += r.metrics["wall_time_s"]
                    move_s += spent[0]
                    steps += r.metrics["steps"]
            if wall < best_wall:
                best_sim, best_wall, best_move = sim, wall, move_s / steps
        out[label] = {
            "rtf": best_sim / best_wall,
            "sim_s": best_sim,
            "wall_s": best_wall,
            "motion_us_per_step": best_move * 1e6,
        }
        print(f"{label:18s} RTF {best_sim / best_wall:7.1f}  motion {best_move * 1e6:8.1f} us/step")
    base = out["holonomic"]["rtf"]
    for label in out:
        out[label]["share_of_holonomic"] = out[label]["rtf"] / base
    return out


def compare(
    envs: list[str], seeds: list[int], cap: float | None, body_radius_m: float | None = None
) -> dict[str, Any]:
    """2D unicycle against MuJoCo, 2 agents x 10 targets."""
    rows = []
    for method in METHODS:
        for env in envs:
            if method == "swarm" and env != "open":
                continue
            for seed in seeds:
                row: dict[str, Any] = {"method": method, "env": env, "seed": seed}
                for label, physics in (("2d", False), ("3d", True)):
                    sc = _scenario(
                        env,
                        method,
                        seed,
                        2,
                        10,
                        cap,
                        agents={"dynamics": "unicycle"},
                        sensor={"fov_deg": 120.0},
                    )
                    t0 = time.perf_counter()
                    m = _mission(sc, physics, body_radius_m)
                    r = m.run(record=False)
                    for k in KEYS:
                        row[f"{label}_{k}"] = r.metrics[k]
                    row[f"{label}_wall_s"] = time.perf_counter() - t0
                    row[f"{label}_bumps"] = int(m.kin.bumps.sum())  # type: ignore[union-attr]
                    if physics:
                        row["3d_contact_steps"] = int(m.kin.contacts)  # type: ignore[union-attr]
                rows.append(row)
                print(
                    f"{method:12s} {env:6s} s{seed}  2D {row['2d_mission_time_s']:6.1f} s  "
                    f"3D {row['3d_mission_time_s']:6.1f} s",
                    flush=True,
                )
    summary = []
    for method in METHODS:
        sel = [r for r in rows if r["method"] == method]
        if not sel:
            continue
        entry: dict[str, Any] = {"method": method, "missions": len(sel)}
        for k in KEYS:
            a = [r[f"2d_{k}"] for r in sel]
            b = [r[f"3d_{k}"] for r in sel]
            entry[f"2d_{k}"] = statistics.mean(a)
            entry[f"3d_{k}"] = statistics.mean(b)
            entry[f"mean_abs_gap_{k}"] = statistics.mean(
                abs(x - y) for x, y in zip(a, b, strict=True)
            )
        summary.append(entry)
    print(
        "\n| method | missions | mission time 2D [s] | 3D [s] | mean abs gap [s] | clear 2D | 3D "
        "| tracked 2D | 3D |"
    )
    print("|---|--:|--:|--:|--:|--:|--:|--:|--:|")
    for e in summary:
        print(
            f"| {e['method']} | {e['missions']} | {e['2d_mission_time_s']:.1f} | "
            f"{e['3d_mission_time_s']:.1f} | {e['mean_abs_gap_mission_time_s']:.1f} | "
            f"{e['2d_mean_clear_time_s']:.1f} | {e['3d_mean_clear_time_s']:.1f} | "
            f"{e['2d_tracked_ratio']:.2f} | {e['3d_tracked_ratio']:.2f} |"
        )
    return {
        "rows": rows,
        "summary": summary,
        "cap_s": cap,
        "envs": envs,
        "seeds": seeds,
        "body_radius_m": body_radius_m,
    }


def _load(source: str) -> list[dict[str, Any]]:
    """Ok runs of a sweep folder or of a ``runs.jsonl.gz`` export."""
    if source.endswith(".jsonl.gz"):
        import gzip

        with gzip.open(source, "rt") as f:
            return [json.loads(line) for line in f]
    from searchtrack.experiments.store import ResultStore

    with ResultStore(source, create=False) as store:
        return [r for r in store.rows() if r["status"] == "ok"]


def _taus(a: list[dict[str, Any]], b: list[dict[str, Any]], metric: str) -> dict[str, list[float]]:
    """Per env, Kendall's tau between the method orders (mean ``metric``) of two run sets
    over the cells both hold (cells where one set has no order left out)."""
    from scipy.stats import kendalltau

    def means(runs: list[dict[str, Any]]) -> dict[tuple[str, int, int], dict[str, float]]:
        acc: dict[tuple[str, int, int], dict[str, list[float]]] = {}
        for r in runs:
            lab = r["labels"]
            cell = acc.setdefault((lab["env"], lab["agents"], lab["targets"]), {})
            cell.setdefault(lab["method"], []).append(r["metrics"][metric])
        return {c: {k: statistics.mean(v) for k, v in ms.items()} for c, ms in acc.items()}

    ma, mb = means(a), means(b)
    out: dict[str, list[float]] = {}
    for cell in sorted(set(ma) & set(mb)):
        both = sorted(set(ma[cell]) & set(mb[cell]))
        tau = float(kendalltau([ma[cell][k] for k in both], [mb[cell][k] for k in both]).statistic)
        if math.isfinite(tau):
            out.setdefault(cell[0], []).append(tau)
    return out


def ranks(sweep: str, holonomic: str, metric: str) -> str:
    """Markdown: per cell, methods ranked by mean ``metric`` with each dynamics model."""
    from scipy.stats import kendalltau

    uni = _load(sweep)
    seeds = {r["labels"]["seed"] for r in uni}
    envs = {r["labels"]["env"] for r in uni}
    reps = {r["labels"]["rep"] for r in uni}
    everything = [r for r in _load(holonomic) if r["labels"]["env"] in envs]
    holo = [r for r in everything if r["labels"]["seed"] in seeds]
    # The noise floor: the same cells, holonomic, on another position set (1) with as many
    # reps: how far two orders of the same model drift apart on this few missions.
    other = [
        r for r in everything if r["labels"]["position_set"] == 1 and r["labels"]["rep"] in reps
    ]
    floor = _taus(holo, other, metric)
    cells: dict[tuple[str, int, int], dict[str, dict[str, list[float]]]] = {}
    for label, runs in (("holonomic", holo), ("unicycle", uni)):
        for r in runs:
            lab = r["labels"]
            cell = cells.setdefault((lab["env"], lab["agents"], lab["targets"]), {})
            cell.setdefault(lab["method"], {}).setdefault(label, []).append(r["metrics"][metric])
    lines = [
        f"Per cell: methods ranked by mean {metric} (best first), holonomic (the comparative "
        "preset's runs with the same seeds: position set 0, reps 0-4) against unicycle with "
        "a forward 120 deg sensor; n: missions per method and cell under each model; tau: "
        "Kendall's rank correlation of the two orders (1: same order; '-' where every method "
        "of one model sits at the cap, so that it has no order).",
        "",
        "| env | agents | targets | n | holonomic order | unicycle order | tau | best same? |",
        "|:--|--:|--:|--:|:--|:--|--:|:--|",
    ]
    taus: dict[str, list[float]] = {}
    same: dict[str, int] = {}
    cells_in: dict[str, int] = {}
    means: dict[tuple[str, str, str], list[float]] = {}
    for (env, n, m), methods in sorted(cells.items()):
        both = [k for k, v in methods.items() if "holonomic" in v and "unicycle" in v]
        if len(both) < 2:
            continue
        mean = {
            lab: {k: statistics.mean(methods[k][lab]) for k in both}
            for lab in ("holonomic", "unicycle")
        }
        for lab in mean:
            for k in both:
                means.setdefault((env, lab, k), []).append(mean[lab][k])
        order = {lab: sorted(both, key=mean[lab].__getitem__) for lab in mean}
        tau = float(kendalltau([mean["holonomic"][k] for k in both],
                               [mean["unicycle"][k] for k in both]).statistic)  # fmt: skip
        taus.setdefault(env, [])
        if math.isfinite(tau):
            taus[env].append(tau)
        hit = order["holonomic"][0] == order["unicycle"][0]
        same[env] = same.get(env, 0) + int(hit)
        cells_in[env] = cells_in.get(env, 0) + 1
        count = min(len(methods[k][lab]) for k in both for lab in mean)
        lines.append(
            f"| {env} | {n} | {m} | {count} | {', '.join(order['holonomic'])} | "
            f"{', '.join(order['unicycle'])} | {tau:.2f} | {'yes' if hit else 'no'} |".replace(
                "| nan |", "| - |"
            )
        )
    lines += ["", f"Mean {metric} over the cells [s]:", ""]
    lines += ["| env | method | holonomic | unicycle | ratio |", "|:--|:--|--:|--:|--:|"]
    for env in sorted(taus):
        rows = sorted(
            {k for (e, _, k) in means if e == env},
            key=lambda k: statistics.mean(means[(env, "unicycle", k)]),
        )
        for k in rows:
            h = statistics.mean(means[(env, "holonomic", k)])
            u = statistics.mean(means[(env, "unicycle", k)])
            lines.append(f"| {env} | {k} | {h:.1f} | {u:.1f} | {u / h:.2f} |")
    lines.append("")
    for env, t in sorted(taus.items()):
        f = floor.get(env, [])
        lines.append(
            f"- {env}: mean tau {statistics.mean(t):.2f} over the {len(t)} cells with an order; "
            f"the same best method in {same[env]} of {cells_in[env]} cells. Noise floor: "
            f"holonomic position set 0 against position set 1 (same reps), mean tau "
            f"{statistics.mean(f) if f else float('nan'):.2f} over {len(f)} cells."
        )
    return "\n".join(lines) + "\n"


def track(envs: list[str], seeds: list[int]) -> dict[str, Any]:
    """2D unicycle against MuJoCo on the same paths, one robot, no method."""
    from types import SimpleNamespace

    import numpy as np

    from searchtrack.physics.mujoco_sim import MujocoKinematics
    from searchtrack.sim.dynamics import UnicycleKinematics, UnicycleLimits
    from searchtrack.sim.rng import stream
    from searchtrack.sim.world import scenario_map
    from searchtrack.world.planner import planner_for

    rows = []
    for env in envs:
        sc = Scenario.build({"map": {"env": env}, "agents": {"dynamics": "unicycle"}})
        grid = scenario_map(sc)
        planner = planner_for(grid, sc.agents.radius_m)
        lim = UnicycleLimits.from_spec(sc.agents.speed_mps, sc.agents.unicycle)
        none = SimpleNamespace(positions=np.zeros((0, 2)), active=np.zeros(0, dtype=bool))
        for seed in seeds:
            rng = np.random.default_rng(seed)
            a, b = planner.node_xy[rng.choice(planner.main_nodes, size=2, replace=False)]
            path = planner.shortest_path(a, b)
            args = (planner, path[:1], lim, 0.5, stream(seed, "dynamics"), 0.05, 0.05, 10.0)
            kins = {
                "2d": UnicycleKinematics(*args),
                "3d": MujocoKinematics(grid, none, sc.agents.radius_m, *args),  # type: ignore[arg-type]
            }
            traj: dict[str, list[np.ndarray]] = {k: [] for k in kins}
            arrive: dict[str, float] = {}
            for label, kin in kins.items():
                kin.command({0: path}, {}, set())
                for step in range(1, 6000):
                    kin.move(sc.dt_s)
                    traj[label].append(kin.xy[0].copy())
                    if kin.path_done()[0]:
                        arrive[label] = step * sc.dt_s
                        break
                else:
                    arrive[label] = float("nan")
            k = min(len(traj["2d"]), len(traj["3d"]))
            gap = np.hypot(*(np.array(traj["2d"][:k]) - np.array(traj["3d"][:k])).T)
            length = float(np.hypot(*np.diff(path, axis=0).T).sum())
            row = {
                "env": env,
                "seed": seed,
                "path_m": length,
                "vertices": len(path),
                "2d_arrival_s": arrive["2d"],
                "3d_arrival_s": arrive["3d"],
                "max_gap_m": float(gap.max()),
                "mean_gap_m": float(gap.mean()),
                "3d_contact_steps": int(kins["3d"].contacts),  # type: ignore[attr-defined]
            }
            rows.append(row)
            print(
                f"{env:6s} s{seed} path {length:5.1f} m: arrival 2D {arrive['2d']:6.1f} s, "
                f"3D {arrive['3d']:6.1f} s; gap mean {row['mean_gap_m']:.3f} m, "
                f"max {row['max_gap_m']:.3f} m; contacts {row['3d_contact_steps']}"
            )
    return {"rows": rows}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=["rtf", "compare", "ranks", "track"])
    ap.add_argument("sweep", nargs="?", help="ranks: the unicycle sweep's folder")
    ap.add_argument("--holonomic", default="results/comparative/runs.jsonl.gz")
    ap.add_argument("--metric", default="mission_time_s")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--envs", default="open,city2")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--cap-s", default="600")
    ap.add_argument("--body-radius", type=float, help="compare: MuJoCo collision radius [m]")
    ap.add_argument("--out")
    args = ap.parse_args()
    if args.what == "ranks":
        text = ranks(args.sweep, args.holonomic, args.metric)
        print(text)
        if args.out:
            Path(args.out).write_text(text)
        return
    if args.what == "rtf":
        result: dict[str, Any] = rtf(args.reps)
    elif args.what == "track":
        result = track(args.envs.split(","), [int(s) for s in args.seeds.split(",")])
    else:
        cap = None if args.cap_s == "none" else float(args.cap_s)
        seeds = [int(s) for s in args.seeds.split(",")]
        result = compare(args.envs.split(","), seeds, cap, args.body_radius)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
