"""Speed of the learning environments and the learned policy's mission times (issue 15).

Two figures, on one core:

1. Environment steps per second of the PettingZoo env (every agent deciding, observations
   built, random offered goals) on ``open`` 4×5 and ``city2`` 8×10, for the default decision
   period (2 s = 10 engine steps per env step) and for a period of one engine step (0.2 s).
   Also engine steps per second, and the same count for ``Mission.step`` with no learner.
2. Mission time [s] of ``rl-policy`` (the shipped weights, or ``--weights``) against ``random``
   and ``hybrid-plus`` on held seeds 0 .. ``--seeds`` − 1 of ``open`` with 2 agents and 2
   targets (training used seeds ≥ 1 000 000), with paired differences.

    python bench/bench_envs.py [--seconds 15] [--seeds 30] [--weights PATH] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import torch

from searchtrack import Scenario
from searchtrack.envs import parallel_env
from searchtrack.methods import make_method
from searchtrack.sim.engine import Mission, run_mission

SETTINGS = [("open", 4, 5), ("city2", 8, 10)]


def env_speed(env_name: str, n: int, m: int, period_s: float, seconds: float) -> dict:
    """Env steps and engine steps per second with random offered goals."""
    sc = Scenario.build({"map": {"env": env_name}, "agents": {"count": n},
                         "targets": {"count": m}})  # fmt: skip
    env = parallel_env(sc, config={"decision_period_s": period_s})
    rng = np.random.default_rng(0)
    env.reset(seed=0)  # builds and caches the map's planner and belief geometry
    steps = engine = 0
    seed = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        obs, _ = env.reset(seed=seed)
        seed += 1
        while env.agents and time.perf_counter() - t0 < seconds:
            acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
            before = env.driver.mission.step_index
            obs, *_ = env.step(acts)
            engine += env.driver.mission.step_index - before
            steps += 1
    wall = time.perf_counter() - t0
    return {"env": f"{env_name} {n}x{m}", "decision_period_s": period_s,
            "env_steps_per_s": steps / wall, "engine_steps_per_s": engine / wall}  # fmt: skip


def engine_speed(env_name: str, n: int, m: int, seconds: float) -> float:
    """Engine steps per second of ``Mission.step`` with every agent idle (no learner side)."""
    from searchtrack.envs.core import ExternalTeam

    sc = Scenario.build({"map": {"env": env_name}, "agents": {"count": n},
                         "targets": {"count": m}})  # fmt: skip
    mission = Mission(sc, ExternalTeam())
    k, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds and not mission.done:
        mission.step()
        k += 1
    return k / (time.perf_counter() - t0)


def mission_times(seeds: int, weights: str | None) -> dict:
    """Mission time of rl-policy, random and hybrid-plus on the held seeds."""
    sc = Scenario.build({"map": {"env": "open"}, "agents": {"count": 2}, "targets": {"count": 2}})
    rl = make_method("rl-policy", {"weights": weights} if weights else {})
    out: dict = {}
    for label, method in (("rl-policy", rl), ("random", "random"), ("hybrid-plus", "hybrid-plus")):
        t0 = time.perf_counter()
        res = [run_mission(sc, method, seed=s, record=False).metrics for s in range(seeds)]
        out[label] = {
            "mission_time_s": [r["mission_time_s"] for r in res],
            "completed": sum(bool(r["completed"]) for r in res),
            "wall_s": time.perf_counter() - t0,
        }
    for other in ("random", "hybrid-plus"):
        d = np.array(out["rl-policy"]["mission_time_s"]) - np.array(out[other]["mission_time_s"])
        se = d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else float("nan")
        out[f"rl-policy - {other}"] = {
            "mean_s": float(d.mean()),
            "se_s": float(se),
            "wins": int((d < 0).sum()),
            "losses": int((d > 0).sum()),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seconds", type=float, default=15.0, help="wall time per speed figure")
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--weights", default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--skip-speed", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    report: dict = {"speed": [], "engine_only": {}}
    if not args.skip_speed:
        for env_name, n, m in SETTINGS:
            for period in (2.0, 0.2):
                r = env_speed(env_name, n, m, period, args.seconds)
                report["speed"].append(r)
                print(
                    f"{r['env']:12s} period {period:3.1f} s: {r['env_steps_per_s']:7.0f} env "
                    f"steps/s, {r['engine_steps_per_s']:6.0f} engine steps/s",
                    flush=True,
                )
            e = engine_speed(env_name, n, m, args.seconds / 2)
            report["engine_only"][f"{env_name} {n}x{m}"] = e
            print(f"{env_name} {n}x{m} Mission.step alone: {e:.0f} steps/s", flush=True)
    times = mission_times(args.seeds, args.weights) if args.seeds > 0 else {}
    report["missions"] = times
    for k, v in times.items():
        if "mission_time_s" in v:
            t = np.array(v["mission_time_s"])
            print(f"{k:12s} mission time {t.mean():6.1f} ± {t.std(ddof=1) / np.sqrt(t.size):4.1f} "
                  f"s, completed {v['completed']}/{t.size}, {v['wall_s']:.0f} s wall")  # fmt: skip
        else:
            print(f"{k}: {v['mean_s']:+.1f} ± {v['se_s']:.1f} s (wins {v['wins']}, "
                  f"losses {v['losses']})")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
