"""How much of an unreliable reporter's cost a dispatch rule could win back (issue 12).

    python bench/reporter_headroom.py [--seeds 30] [--first-seed 2000] [--workers 2]
        [--rows nominal,shipped,...]

A probe, not a method: its oracles read the engine's truth (which reports were made up, which
reporter is unreliable), which no method is ever handed. Open area, 2/4/8 agents x 10 targets,
``hybrid-plus``, one of the two reporters unreliable (half of its reports name a random free
place), the same seeds in every row. Rows:

- nominal: both reporters reliable;
- shipped: as released, with and without HQ's trust learning;
- oracle drop: the made-up reports never reach HQ (the floor: what is left is the lost
  information, the other half of that reporter's reports);
- oracle no dispatch: none of the unreliable reporter's hypotheses is dispatched (they stay in
  HQ's belief and its search auction);
- oracle cap: its hypotheses are dispatched only to an agent at most ``--cap-s`` away.

The oracles patch the engine's reporters and ``HybridHQ._dispatch`` in the worker processes.

Each ratio to the nominal time comes with a 95 % bootstrap interval: the missions (team and
seed) are drawn again with replacement, the same draw for a row and the nominal one. A mission
with an unreliable reporter can take minutes longer than its nominal twin or be shorter, so the
ratio of 90 missions is uncertain by several per cent; ``--rows`` runs only some rows (those
whose names start with the words given, the nominal one always) to afford more seeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
from collections.abc import Callable
from multiprocessing import Pool
from typing import Any

import numpy as np

from searchtrack import Scenario, run_mission
from searchtrack.experiments.stats import ratio_interval
from searchtrack.methods import hybrid
from searchtrack.methods.messages import Bid, DispatchBidRequest
from searchtrack.sensing import reporters

TEAMS = ((2, 10), (4, 10), (8, 10))
UNRELIABLE = {"unreliable": 1, "unreliable_prob": 0.5}
NOMINAL = "nominal (both reliable)"
ROWS: dict[str, tuple[dict, str]] = {
    NOMINAL: ({}, ""),
    "shipped, trust learning": (UNRELIABLE, ""),
    "shipped, no trust learning": (UNRELIABLE | {"learn_trust": False}, ""),
    "oracle drop: made-up reports never reach HQ": (UNRELIABLE, "drop"),
    "oracle no dispatch: none of its hypotheses": (UNRELIABLE, "no-dispatch"),
    "oracle cap: its hypotheses only to an agent near enough": (UNRELIABLE, "cap"),
}
_TRUTH: dict[str, np.ndarray] = {}
_ORIG_INIT = reporters.Reporters.__init__
_ORIG_STEP = reporters.Reporters.step
_ORIG_DISPATCH = hybrid.HybridHQ._dispatch


def _init(self: reporters.Reporters, *args: Any, **kwargs: Any) -> None:
    _ORIG_INIT(self, *args, **kwargs)
    _TRUTH["unreliable"] = self.unreliable.copy()


def _drop_made_up(self: reporters.Reporters, t: float, xy: np.ndarray, active: np.ndarray):
    out = _ORIG_STEP(self, t, xy, active)
    return [dataclasses.replace(r, lost=True) if r.target < 0 else r for r in out]


def _masked_dispatch(cap_s: float) -> Callable[..., dict[int, int]]:
    """HQ's dispatch, with the unreliable reporter's hypotheses out of reach for an agent more
    than ``cap_s`` away (0: for every agent not already at one)."""

    def dispatch(self: Any, view: Any, ask: Any, searching: Any, out: Any) -> dict[int, int]:
        hyp = view.belief.hypotheses()
        cells = self.ctx.geometry.nearest_index(hyp.mean) if len(hyp) else np.zeros(0, int)
        bad = set(cells[_TRUTH["unreliable"][hyp.reporter]].tolist()) if len(hyp) else set()

        def masked_ask(request: Any) -> Any:
            reply = ask(request)
            if isinstance(request, DispatchBidRequest) and isinstance(reply, Bid):
                v = reply.values.copy()
                far = np.isin(request.goals, list(bad)) & (-v > cap_s)
                v[far] = -np.inf
                reply = dataclasses.replace(reply, values=v)
            return reply

        return _ORIG_DISPATCH(self, view, masked_ask, searching, out)

    return dispatch


def one(job: tuple[str, int, int, int, float]) -> tuple[str, int, int, int, float]:
    row, agents, targets, seed, cap_s = job
    rep, oracle = ROWS[row]
    reporters.Reporters.__init__ = _init
    reporters.Reporters.step = _drop_made_up if oracle == "drop" else _ORIG_STEP
    hybrid.HybridHQ._dispatch = (
        _masked_dispatch(0.0 if oracle == "no-dispatch" else cap_s)
        if oracle in ("no-dispatch", "cap")
        else _ORIG_DISPATCH
    )
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": agents},
            "targets": {"count": targets},
            "method": {"name": "hybrid-plus"},
            "reporters": rep,
        }
    )
    return row, agents, targets, seed, float(run_mission(sc, seed=seed).metrics["mission_time_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=2000)
    ap.add_argument("--cap-s", type=float, default=40.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--rows",
        default="",
        help="comma-separated starts of row names to run (default: every row); e.g. shipped",
    )
    args = ap.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    wanted = [w.strip() for w in args.rows.split(",") if w.strip()]
    rows = [r for r in ROWS if r == NOMINAL or not wanted or any(r.startswith(w) for w in wanted)]
    if len(rows) == 1 and wanted:
        ap.error(f"--rows: no row starts with {args.rows!r}; rows: {', '.join(ROWS)}")
    jobs = [(row, a, t, s, args.cap_s) for row, (a, t), s in itertools.product(rows, TEAMS, seeds)]
    with Pool(args.workers) as pool:
        done = pool.map(one, jobs, chunksize=4)
    times: dict[str, list[float]] = {row: [] for row in rows}
    by_team: dict[tuple[str, int], list[float]] = {}
    for row, agents, _, _, m in done:  # in job order: the same missions in the same order
        times[row].append(m)
        by_team.setdefault((row, agents), []).append(m)
    nominal = float(np.mean(times[NOMINAL]))
    print(
        f"open, agents {{2, 4, 8}} x 10 targets, hybrid-plus, seeds {seeds.start}-{seeds.stop - 1}"
        f" ({len(seeds) * len(TEAMS)} missions per row); cap {args.cap_s:g} s\n"
    )
    teams = [a for a, _ in TEAMS]
    print(
        "| row | mission time [s] | vs nominal | 95 % interval | "
        + " | ".join(f"{a} agents [s]" for a in teams)
        + " |\n|---|--:|--:|--:|"
        + "--:|" * len(teams)
    )
    for row, ms in times.items():
        cells = []
        for a in teams:
            m, m0 = np.mean(by_team[(row, a)]), np.mean(by_team[(NOMINAL, a)])
            cells.append(f"{m:.1f} ({m / m0:.3f}×)")
        lo, hi = ratio_interval(np.asarray(ms), np.asarray(times[NOMINAL]))
        print(
            f"| {row} | {np.mean(ms):.1f} | {np.mean(ms) / nominal:.3f}× | {lo:.3f}–{hi:.3f} | "
            + " | ".join(cells)
            + " |"
        )


if __name__ == "__main__":
    main()
