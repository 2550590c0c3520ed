"""Mean ± std mission time of methods over seeds (the table in the issue notes).

    python bench/compare_methods.py --envs open city2 --methods hybrid-plus nearest-frontier \
        --agents 4 --targets 5 --seeds 10 [--p-cf 0.8]
"""

from __future__ import annotations

import argparse
import statistics

from searchtrack import Scenario, run_mission


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--envs", nargs="+", default=["open", "city2"])
    ap.add_argument("--methods", nargs="+", default=["hybrid-plus", "nearest-frontier"])
    ap.add_argument("--agents", type=int, default=4)
    ap.add_argument("--targets", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--p-cf", type=float, default=0.0)
    args = ap.parse_args()
    print(
        f"{args.agents} agents, {args.targets} targets, p_cf = {args.p_cf}, "
        f"seeds 0..{args.seeds - 1}"
    )
    print("| env | method | mission time [s] | completed | tracked | tracking time [s] | RTF |")
    print("|---|---|---|---|---|---|---|")
    for env in args.envs:
        for method in args.methods:
            times, done, tracked, track_t, rtf = [], 0, [], [], []
            for seed in range(args.seeds):
                sc = Scenario.build(
                    {
                        "map": {"env": env},
                        "agents": {"count": args.agents},
                        "targets": {"count": args.targets},
                        "comm": {"loss_prob": args.p_cf},
                        "seed": seed,
                    }
                )
                m = run_mission(sc, method=method, record=False).metrics
                times.append(m["mission_time_s"])
                done += m["completed"]
                tracked.append(m["tracked_ratio"])
                if m["mean_tracking_time_s"] is not None:
                    track_t.append(m["mean_tracking_time_s"])
                rtf.append(m["real_time_factor"])
            sd = statistics.stdev(times) if len(times) > 1 else 0.0
            tt = f"{statistics.mean(track_t):.1f}" if track_t else "-"
            print(
                f"| {env} | {method} | {statistics.mean(times):.1f} ± {sd:.1f} "
                f"| {done}/{args.seeds} "
                f"| {100 * statistics.mean(tracked):.0f}% | {tt} | {statistics.median(rtf):.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
