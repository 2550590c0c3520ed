"""Replays (issue 14): the recording overhead on the real-time factor, file sizes, and the time
to render videos and the HTML viewer.

Each seed runs the same mission twice, without and with recording, alternating which goes
first; the overhead is the median over seeds of the relative difference of the wall time.

    python bench/bench_replay.py [--method hybrid-plus] [--env city2] [--seeds 5] [--video]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from searchtrack import Scenario
from searchtrack.sim.engine import Mission


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--method", default="hybrid-plus")
    ap.add_argument("--env", default="city2")
    ap.add_argument("--agents", type=int, default=8)
    ap.add_argument("--targets", type=int, default=10)
    ap.add_argument("--cap-s", type=float, default=300.0)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--video", action="store_true", help="also time MP4 and HTML output")
    args = ap.parse_args()
    base = Scenario.build({
        "map": {"env": args.env}, "agents": {"count": args.agents},
        "targets": {"count": args.targets}, "cap_s": args.cap_s,
        "method": {"name": args.method},
    })  # fmt: skip
    Mission(base)  # map set-up, cached
    overhead, rtf_plain, rtf_rec, sizes, sim = [], [], [], [], []
    out = Path(tempfile.mkdtemp(prefix="bench-replay-"))
    last = None
    for seed in range(args.seeds):
        walls = {}
        for recording in (False, True) if seed % 2 == 0 else (True, False):
            m = Mission(base.replace(seed=seed), replay=recording)
            t = time.perf_counter()
            r = m.run()
            walls[recording] = time.perf_counter() - t
            if recording:
                last = r.replay
                path = r.replay.save(out / f"s{seed}.replay")
                sizes.append(path.stat().st_size / 1e6)
        s = r.metrics["sim_time_s"]
        sim.append(s)
        rtf_plain.append(s / walls[False])
        rtf_rec.append(s / walls[True])
        overhead.append(walls[True] / walls[False] - 1.0)
    med = statistics.median
    print(f"{args.method} on {args.env}, {args.agents} agents x {args.targets} targets, "
          f"{args.seeds} seeds (mission {med(sim):.0f} s median)")  # fmt: skip
    print(f"  real-time factor without recording {med(rtf_plain):.0f}x, with {med(rtf_rec):.0f}x; "
          f"overhead {100 * med(overhead):+.1f}% (median; range "
          f"{100 * min(overhead):+.1f} to {100 * max(overhead):+.1f}%)")  # fmt: skip
    print(f"  replay file {med(sizes):.2f} MB median, {max(sizes):.2f} MB largest")
    if args.video and last is not None:
        t = time.perf_counter()
        last.to_video(out / "m.mp4")
        w = time.perf_counter() - t
        minutes = last.duration_s / 60.0
        mp4 = (out / "m.mp4").stat().st_size / 1e6
        print(f"  MP4 (10 fps, 10x): {w:.1f} s for {last.duration_s:.0f} s simulated = "
              f"{w / minutes:.1f} s per simulated minute; {mp4:.1f} MB")  # fmt: skip
        try:
            t = time.perf_counter()
            last.to_html(out / "m.html")
            w = time.perf_counter() - t
            print(f"  HTML viewer: {w:.1f} s, {(out / 'm.html').stat().st_size / 1e6:.2f} MB")
        except ImportError as exc:
            print(f"  HTML viewer: not available ({exc})")


if __name__ == "__main__":
    main()
