"""HQ task assignment by sequential auctions (paper Alg. 1 and Alg. 3; SPEC 9).

Both auctions are greedy and O(n²): tasks are taken from a priority queue one at a time and
offered to the agents that may take them; each agent's bid comes back over the lossy channel
(``None`` when the request or the answer was lost); the best bid wins.

- :func:`assign_tracks` — detected, uncleared targets in order of priority (the one closest to
  being cleared first); bidders are the agents that currently see the target. Several agents may
  share a target (every bid within ``share_ratio`` of the best, up to ``max_trackers``). An agent
  keeps its current target unless another bid beats it by the ``hysteresis`` margin.
- :func:`assign_frontiers` — search goals in order of team utility, offered to the agents not
  tracking; each agent wins at most one goal, goals closer than ``min_spacing_m`` to one already
  given are skipped (spread), and an agent's current goal gets the ``hysteresis`` bonus too.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

Bid = Callable[[int, int], float | None]


def assign_tracks(
    targets: Sequence[int],
    bidders: Mapping[int, Sequence[int]],
    bid: Bid,
    current: dict[int, int],
    hysteresis: float = 0.2,
    max_trackers: int = 2,
    share_ratio: float = 0.8,
) -> dict[int, int]:
    """Track assignment (Alg. 1). Returns {agent: target label}.

    Args:
        targets: target labels in priority order.
        bidders: for each target, the agents that see it.
        bid: bid(agent, target) → utility (higher is better), or None if it never arrived.
        current: the assignment in force, for hysteresis.
        hysteresis: relative bonus of an agent's bid for the target it already tracks.
        max_trackers: at most this many agents per target.
        share_ratio: other bidders within this share of the best bid join the winner.
    """
    out: dict[int, int] = {}
    for k in targets:
        bids: list[tuple[float, int]] = []
        for a in bidders.get(k, ()):
            if a in out:
                continue
            v = bid(a, k)
            if v is None or not np.isfinite(v):
                continue
            if current.get(a) == k:
                v = v * (1.0 + hysteresis) if v >= 0 else v * (1.0 - hysteresis)
            bids.append((v, a))
        if not bids:
            continue
        bids.sort(key=lambda b: (-b[0], b[1]))
        best = bids[0][0]
        for rank, (v, a) in enumerate(bids):
            if rank >= max_trackers:
                break
            if rank == 0 or (best > 0 and v >= share_ratio * best):
                out[a] = k
    return out


def assign_frontiers(
    goals: Sequence[int],
    goal_xy: np.ndarray,
    agents: Sequence[int],
    bid: Bid,
    current: dict[int, int] | None = None,
    hysteresis: float = 0.2,
    min_spacing_m: float = 0.0,
) -> dict[int, int]:
    """Search assignment (Alg. 3). Returns {agent: goal}.

    Args:
        goals: goal ids in order of team utility (best first).
        goal_xy: (len(goals), 2) goal positions [m], aligned with ``goals``.
        agents: agents available for search.
        bid: bid(agent, goal) → utility per second, or None if it never arrived.
        current: each agent's goal in force, for hysteresis.
        min_spacing_m: skip goals closer than this to a goal already assigned (spread).
    """
    current = current or {}
    out: dict[int, int] = {}
    taken: list[np.ndarray] = []
    free = list(agents)
    for i, g in enumerate(goals):
        if not free:
            break
        xy = goal_xy[i]
        if min_spacing_m > 0 and any(np.hypot(*(xy - t)) < min_spacing_m for t in taken):
            continue
        bids = []
        for a in free:
            v = bid(a, g)
            if v is None or not np.isfinite(v):
                continue
            if current.get(a) == g:
                v = v * (1.0 + hysteresis) if v >= 0 else v * (1.0 - hysteresis)
            bids.append((v, a))
        if not bids:
            continue
        bids.sort(key=lambda b: (-b[0], b[1]))
        winner = bids[0][1]
        out[winner] = g
        free.remove(winner)
        taken.append(xy)
    return out
