"""Where a hybrid-family method's time goes, target by target (the figures of
``results/README.md``, 2026-12-21 fifth entry). It runs missions step by step and reads the
engine's ground truth on the side; nothing of it reaches the method.

- **Reports to first sighting**: for each target the team saw, whether it was reported first,
  and how long from its first report to its first sighting; the nearest agent's distance along
  the map at that first report, and the time that alone takes (less one sensor range, at full
  speed).
- **HQ ticks between a target's first report and its first sighting**: was an agent dispatched
  to a hypothesis of that target (its search goal within ``NEAR_M`` of the hypothesis), was
  there none, or was no one sent?
- **Report hypotheses**: of the reports merged into a hypothesis, how many were about the
  target that hypothesis had followed (the live target nearest its mean before); at each
  refutation, how far the nearest live target was from the hypothesis' centre.
- **Tracking**: every step between a target's first detection and its clearing, by what the
  team held: detected that step, an agent's own track (not seen), HQ's track only, no track.
- **Trust**, with ``--unreliable``: each reporter's estimated reliability at the end of a
  mission, and the confirmations and refutations it got, reliable and unreliable ones apart.

    python bench/hybrid_phases.py --env city1 --agents 4 --targets 5 --seeds 30
    python bench/hybrid_phases.py --env city1 --set target_filter=true
    python bench/hybrid_phases.py --env open --targets 10 --seeds 20 --unreliable 1
"""

from __future__ import annotations

import argparse
import collections
import json
from multiprocessing import Pool
from typing import Any

import numpy as np

from searchtrack import Scenario
from searchtrack.belief import reports as report_belief
from searchtrack.methods.base import make_method
from searchtrack.sim.engine import Mission
from searchtrack.world.planner import path_length

#: A dispatched agent's goal this close to a hypothesis counts as sent to it [m].
NEAR_M = 8.0
#: Tracking times above this are "the tail" [s].
TAIL_S = 20.0

_LOG: dict[str, list[Any]] = {}


def _hook() -> None:
    """Log what HQ's report belief does (merges, refutations) into ``_LOG``."""
    cls = report_belief.ReportBelief
    add, refute = cls.add_report, cls.refute_seen

    def add_report(self: Any, z: Any, reporter: int, t: float, *rest: Any) -> str:
        self.prune(t)
        before = self.mean.copy()
        out = add(self, z, reporter, t, *rest)
        if out == "merged":
            k = int(np.flatnonzero(self.t_ref == t)[-1])
            _LOG["merges"].append((t, before[k].copy()))
        return out

    def refute_seen(self: Any, seen: Any, t: float, *rest: Any) -> None:
        sd = np.sqrt(self.var_now(t))
        before = {tuple(m): float(s) for m, s in zip(self.mean, sd, strict=True)}
        refute(self, seen, t, *rest)
        after = {tuple(m) for m in self.mean}
        for m, sd in before.items():
            if m not in after:
                _LOG["refuted"].append((t, np.array(m), sd))

    cls.add_report = add_report  # type: ignore[method-assign]
    cls.refute_seen = refute_seen  # type: ignore[method-assign]


def _nearest_live(xy: np.ndarray, targets: np.ndarray, active: np.ndarray) -> tuple[int, float]:
    d = np.where(active, np.hypot(*(targets - xy).T), np.inf)
    k = int(np.argmin(d))
    return k, float(d[k])


def one(job: tuple[str, int, int, str, dict[str, Any], int, int, float]) -> dict[str, Any]:
    env, agents, targets, method, params, seed, unreliable, prob = job
    _LOG.update(merges=[], refuted=[])
    sc = Scenario.build(
        {
            "map": {"env": env},
            "agents": {"count": agents},
            "targets": {"count": targets},
            "reporters": {"unreliable": unreliable, "unreliable_prob": prob},
            "seed": seed,
        }
    )
    m = Mission(sc, make_method(method, params))
    range_m = float(np.median(m.team.range_m))
    speed = float(m.team.speed_mps)
    first_report: dict[int, float] = {}
    bound: dict[int, float] = {}
    hq_phase: collections.Counter[str] = collections.Counter()
    track_phase: dict[int, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    merge_right = merge_wrong = 0
    refute_gaps: list[tuple[float, float]] = []
    seen_reports = 0
    seen_detections = 0
    while not m.done:
        m.step()
        xy, active = m.targets.positions, m.targets.active
        new_reports = [r for r in m.reports[seen_reports:] if not r.lost]
        seen_reports = len(m.reports)
        for r in new_reports:
            if r.target >= 0 and r.target not in first_report:
                first_report[r.target] = r.t
                paths = [m.planner.shortest_path(a, xy[r.target]) for a in m.agent_xy]
                dist = min(path_length(p) if len(p) else np.inf for p in paths)
                bound[r.target] = max(dist - range_m, 0.0) / speed
        for t, mean in _LOG["merges"]:
            # The merged hypothesis followed the target nearest its mean before the merge.
            k, _ = _nearest_live(mean, xy, active)
            last = [r for r in new_reports if abs(r.t - t) < 1e-9]
            if last and last[-1].target >= 0:
                merge_right += int(last[-1].target == k)
                merge_wrong += int(last[-1].target != k)
        _LOG["merges"].clear()
        for _, centre, sd in _LOG["refuted"]:
            refute_gaps.append((_nearest_live(centre, xy, active)[1], sd))
        _LOG["refuted"].clear()
        detected_now = {k for (_, _, k, _, _) in m.detections[seen_detections:]}
        seen_detections = len(m.detections)
        if m.hq is not None and m.step_index % m.hq_every == 0:
            hyp = m.perception.reports.snapshot(m.t)
            sent = getattr(m.hq, "hq_search_assign", {})
            goals = [m.geometry.cell_xy[g] for g in sent.values()]
            # Each hypothesis follows the live target nearest it, if that lies within 3 σ + 3 m.
            owner = []
            for h in range(len(hyp)):
                k, d = _nearest_live(hyp.mean[h], xy, active)
                owner.append(k if d < 3.0 * np.sqrt(hyp.var[h]) + 3.0 else -1)
            for k in first_report:
                if not np.isnan(m.first_detection[k]) or not active[k]:
                    continue
                mine = [h for h in range(len(hyp)) if owner[h] == k]
                if not mine:
                    hq_phase["no hypothesis"] += 1
                elif any(np.hypot(*(hyp.mean[h] - g)) < NEAR_M for h in mine for g in goals):
                    hq_phase["an agent sent"] += 1
                else:
                    hq_phase["hypothesis, no one sent"] += 1
        tracking = [
            k
            for k in range(targets)
            if not np.isnan(m.first_detection[k]) and np.isnan(m.clear_time[k])
        ]
        if tracking:
            p = m.perception
            own = {lab for a in range(agents) for lab, _, _ in p.tracks.live(a)}
            hq_own = {lab for lab, _, _ in p.tracks.live(p.hq)}
        for k in tracking:
            if k in detected_now:
                what = "detected"
            elif k in own:
                what = "an agent's track, not seen"
            elif k in hq_own:
                what = "HQ's track only"
            else:
                what = "no track"
            track_phase[k][what] += 1
    found = [
        (first_report.get(k), float(m.first_detection[k]), bound.get(k))
        for k in range(targets)
        if not np.isnan(m.first_detection[k])
    ]
    cleared = [
        (float(m.clear_time[k] - m.first_detection[k]), dict(track_phase[k]))
        for k in range(targets)
        if not np.isnan(m.clear_time[k]) and not np.isnan(m.first_detection[k])
    ]
    rb = m.perception.reports
    return {
        "trust": (
            rb.reliability().tolist(),
            m.reporters.unreliable.tolist(),
            rb.confirmed.tolist(),
            rb.refuted.tolist(),
        ),
        "found": found,
        "hq_phase": dict(hq_phase),
        "merges": (merge_right, merge_wrong),
        "refute_gaps": refute_gaps,
        "cleared": cleared,
        "dt": sc.dt_s,
    }


def _quartiles(x: list[float]) -> str:
    q = np.percentile(x, [25, 50, 75]) if x else [np.nan] * 3
    return f"mean {np.mean(x):.1f}, quartiles {q[0]:.1f} / {q[1]:.1f} / {q[2]:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--env", default="city1")
    ap.add_argument("--agents", type=int, default=4)
    ap.add_argument("--targets", type=int, default=5)
    ap.add_argument("--method", default="hybrid-plus")
    ap.add_argument(
        "--set", action="append", default=[], help="a method parameter, KEY=VALUE (JSON value)"
    )
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=500, help="tuning seeds by default")
    ap.add_argument("--unreliable", type=int, default=0, help="unreliable reporters")
    ap.add_argument("--unreliable-prob", type=float, default=0.5)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    params = {}
    for item in args.set:
        key, _, value = item.partition("=")
        params[key] = json.loads(value)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    jobs = [
        (
            args.env,
            args.agents,
            args.targets,
            args.method,
            params,
            s,
            args.unreliable,
            args.unreliable_prob,
        )
        for s in seeds
    ]
    with Pool(args.workers, initializer=_hook) as pool:
        res = pool.map(one, jobs)
    print(
        f"{args.method} {params or ''} on {args.env}, {args.agents} agents x {args.targets} "
        f"targets, seeds {seeds.start}-{seeds.stop - 1}"
    )
    found = [f for r in res for f in r["found"]]
    reported = [(t0, d, b) for t0, d, b in found if t0 is not None and t0 <= d]
    print(f"- detected {len(found)} targets, {len(reported)} of them reported before")
    gaps = [d - t0 for t0, d, _ in reported]
    print(f"  - first report to first sighting [s]: {_quartiles(gaps)}")
    bounds = [b for _, _, b in reported if b is not None and np.isfinite(b)]
    print(f"  - the nearest agent's travel alone then [s]: {_quartiles(bounds)}")
    hq = sum((collections.Counter(r["hq_phase"]) for r in res), collections.Counter())
    n = max(sum(hq.values()), 1)
    print(
        "- HQ ticks between a first report and the first sighting: "
        + ", ".join(f"{k} {v / n:.0%}" for k, v in hq.most_common())
    )
    right = sum(r["merges"][0] for r in res)
    wrong = sum(r["merges"][1] for r in res)
    print(f"- reports merged into a hypothesis: {right} of {right + wrong} about its target")
    refuted = [g for r in res for g in r["refute_gaps"]]
    if refuted:
        near = sum(1 for d, sd in refuted if d <= 2.0 * sd + 1.0)
        print(
            f"- refutations: {len(refuted)}; a live target within 2 sd + 1 m of the centre at "
            f"{near}; its distance {_quartiles([d for d, _ in refuted])} m"
        )
    cleared = [c for r in res for c in r["cleared"]]
    dt = res[0]["dt"] if res else 0.2
    times = np.array([c[0] for c in cleared])
    print(
        f"- tracking: {len(cleared)} cleared, mean {times.mean():.1f} s; "
        f"{np.mean(times > TAIL_S):.0%} over {TAIL_S:.0f} s"
    )
    for name, pick in (("all", times >= 0), (f"over {TAIL_S:.0f} s", times > TAIL_S)):
        total: collections.Counter[str] = collections.Counter()
        for (_, phases), keep in zip(cleared, pick, strict=True):
            if keep:
                total.update(phases)
        per = max(int(pick.sum()), 1)
        print(
            f"  - {name} ({int(pick.sum())}), per target: "
            + ", ".join(f"{k} {v * dt / per:.1f} s" for k, v in total.most_common())
        )

    if args.unreliable:
        rel, bad, conf, ref = (np.array([r["trust"][i] for r in res]) for i in range(4))
        bad = bad.astype(bool)
        for name, pick in (("reliable", ~bad), ("unreliable", bad)):
            print(
                f"- {name} reporters at the end: reliability {rel[pick].mean():.3f}, "
                f"confirmed {conf[pick].mean():.1f}, refuted {ref[pick].mean():.1f} per mission"
            )


if __name__ == "__main__":
    main()
