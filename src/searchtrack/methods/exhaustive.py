"""``exhaustive``: multi-robot coverage search (the paper's *Exhaustive* baseline; SPEC 10.4).

Class of approach: coverage path planning — search by sweeping all of the free space, blind to
the search belief, the reports and the other agents once the space is divided.
Agents only; no HQ part and no messages of their own.

What it does:

- **Partition** (once, in :meth:`~ExhaustiveAgent.reset`): the free space is split into
  geodesic Voronoi cells of the agents' start positions ``ctx.start`` (distance along the map
  grid) — known before the mission, so every agent computes the same partition alone.
- **Coverage**: each agent sweeps its cell with a boustrophedon (lawnmower) tour: lanes along the
  cell's longer axis, ``spacing_factor`` × its sensor range apart, the free parts of each lane
  visited in order and joined by grid shortest paths, plus waypoints for what the lanes miss
  (see :mod:`searchtrack.planning.coverage`). Having finished, it sweeps the tour backwards, and
  so on until the mission ends.
- **Track**: an agent holding a live track of its own (an uncleared target it detects) follows
  the constant-velocity Kalman prediction of the nearest one — it heads for where the filter
  says the target will be when the agent gets there (at most ``horizon_s`` ahead), straight
  when the way is clear, along the grid otherwise, and stops ``standoff_m`` short of it — until
  the target is cleared or the track is lost.
- **Resume**: it then goes back along the grid to the point of its tour where it left off and
  carries on from there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit
from pydantic import Field

from searchtrack.comms.messages import Message
from searchtrack.methods.base import (
    AgentPolicy,
    AgentView,
    Command,
    Method,
    MethodParams,
    MissionContext,
    Track,
    register,
)
from searchtrack.planning.coverage import coverage_path, voronoi_partition
from searchtrack.planning.evaluation import approach_velocity, path_toward

#: An agent within this of its tour counts as on it (progress is measured there) [m].
ON_TOUR_M = 1.0
#: Progress along the tour is searched this far behind and ahead of the last estimate [m].
PROGRESS_WINDOW_M = (0.5, 3.0)


class ExhaustiveParams(MethodParams):
    """Parameters of ``exhaustive``."""

    spacing_factor: float = Field(1.5, gt=0.0)  # lane spacing / sensor range
    standoff_m: float = Field(1.0, ge=0.0)  # stop this close to the predicted target [m]
    horizon_s: float = Field(2.0, ge=0.0)  # furthest Kalman prediction the agent aims at [s]


class ExhaustiveAgent(AgentPolicy):
    """One agent of ``exhaustive``: sweeps its own cell and follows its own tracks, sends
    nothing; it knows of the other agents only through the Voronoi partition, computed from
    their known start poses ``ctx.start`` before the mission."""

    def __init__(self, params: ExhaustiveParams) -> None:
        self.params = params

    def reset(self, ctx: MissionContext, index: int) -> None:
        self.ctx = ctx
        self.index = index
        self.tour = _tours_for(ctx, self.params.spacing_factor)[index]
        self.arc = _arc_length(self.tour)
        self.done_m = 0.0  # progress along the tour [m]
        self.mode = "resume"  # "cover", "track" or "resume" (needs a path to its tour)
        self.next_replan = 0.0

    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        belief = view.belief
        if belief.track_count() > 0:
            tracks = [tr for tr in belief.tracks() if tr.label not in belief.cleared]
            if tracks:
                return self._track(view, tracks)
        return self._cover(view)

    # ------------------------------------------------------------------ coverage
    def _cover(self, view: AgentView) -> Command | None:
        pose = view.pose
        if self.mode != "cover":
            self.mode = "cover"
            return Command(path=self._resume_path(pose))
        self._progress(pose)
        if view.path_done:
            if self.arc[-1] - self.done_m <= 2.0 * ON_TOUR_M:
                # Tour finished: sweep it again, backwards, from where the agent stands.
                self.tour = self.tour[::-1].copy()
                self.arc = _arc_length(self.tour)
                self.done_m = 0.0
            return Command(path=self._resume_path(pose))
        return None

    def _progress(self, pose: np.ndarray) -> None:
        """Advance ``done_m`` to the nearest point of the tour near the last progress."""
        tour, s = self.tour, self.arc
        if len(tour) < 2:
            return
        lo = max(int(np.searchsorted(s, self.done_m - PROGRESS_WINDOW_M[0])) - 1, 0)
        hi = min(int(np.searchsorted(s, self.done_m + PROGRESS_WINDOW_M[1])) + 1, len(tour))
        if hi - 1 <= lo:
            return
        i, f, seg, gap = _nearest_on_segments(tour, lo, hi, float(pose[0]), float(pose[1]))
        if gap <= ON_TOUR_M:
            self.done_m = max(self.done_m, float(s[lo + i] + f * seg))

    def _resume_path(self, pose: np.ndarray) -> np.ndarray:
        """Path from ``pose`` back onto the tour where it was left, then the rest of the tour."""
        tour, s = self.tour, self.arc
        j = min(int(np.searchsorted(s, self.done_m, side="right")) - 1, len(tour) - 1)
        if j < len(tour) - 1:
            f = (self.done_m - s[j]) / max(s[j + 1] - s[j], 1e-12)
            join = tour[j] + f * (tour[j + 1] - tour[j])
        else:
            join = tour[-1]
        planner = self.ctx.planner
        if planner.segment_free(pose[None], join[None])[0]:
            lead = np.stack([pose, join])
        else:
            lead = planner.shortest_path(pose, join)
            if len(lead) == 0:
                lead = pose[None]
        return np.vstack([lead, tour[j + 1 :]])

    # ------------------------------------------------------------------ tracking
    def _track(self, view: AgentView, tracks: list[Track]) -> Command | None:
        ctx, p = self.ctx, self.params
        planner, speed = ctx.planner, ctx.team.speed_mps
        pose = view.pose
        stop = False
        if self.mode != "track":
            self.mode = "track"
            self.next_replan = view.t
            stop = True  # drop the tour; it is resumed from ``done_m`` later
        gaps = [float(np.hypot(*(tr.position - pose))) for tr in tracks]
        tr = tracks[int(np.argmin(gaps))]
        lead_s = min(min(gaps) / speed, p.horizon_s)
        aim = tr.position + tr.x[2:] * lead_s
        if not planner.is_free(aim[None])[0]:
            aim = planner.node_xy[planner.node_at(aim)]
        v = approach_velocity(planner, pose, aim, p.standoff_m, speed, ctx.dt_s)
        if v is not None:
            if v.any():
                self.next_replan = view.t  # a path is needed at once if the view closes
                return Command(velocity=v, stop=stop)
            return Command(velocity=v, stop=True)  # there (within the standoff)
        path: np.ndarray | None = None
        if view.t >= self.next_replan or view.path_done:
            self.next_replan = view.t + ctx.replan_period_s
            way = path_toward(planner, pose, aim)
            if len(way):
                path = way
        if path is None and not stop:
            return None
        return Command(path=path, stop=stop)


@njit(cache=True)
def _nearest_on_segments(
    tour: np.ndarray, lo: int, hi: int, px: float, py: float
) -> tuple[int, float, float, float]:
    """Of the tour's segments lo..hi−2 (vertex k to k+1), the one nearest the point (px, py):
    its offset from ``lo``, the fraction along it of the nearest point, its length, and the
    distance to that point (the first of equal distances)."""
    best, best_f, best_seg, best_gap = 0, 0.0, 0.0, np.inf
    for k in range(lo, hi - 1):
        ax, ay = tour[k, 0], tour[k, 1]
        dx, dy = tour[k + 1, 0] - ax, tour[k + 1, 1] - ay
        seg = math.hypot(dx, dy)
        f = ((px - ax) * dx + (py - ay) * dy) / max(seg, 1e-12) ** 2
        f = min(max(f, 0.0), 1.0)
        gap = math.hypot(ax + f * dx - px, ay + f * dy - py)
        if gap < best_gap:
            best, best_f, best_seg, best_gap = k - lo, f, seg, gap
    return best, best_f, best_seg, best_gap


def _arc_length(path: np.ndarray) -> np.ndarray:
    """Cumulative length (K,) [m] at each vertex of a polyline (K, 2)."""
    if len(path) < 2:
        return np.zeros(len(path))
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])


def _tours_for(ctx: MissionContext, spacing_factor: float) -> list[np.ndarray]:
    """Each agent's coverage tour (cached on the map per start positions and team)."""
    key = (
        "exhaustive-tours",
        ctx.planner.radius_m,
        id(ctx.geometry),
        ctx.start.tobytes(),
        ctx.team.range_m.tobytes(),
        float(spacing_factor),
    )
    cache = ctx.map._cache
    if key not in cache:
        owner = voronoi_partition(ctx.planner, ctx.start)
        cache[key] = [
            coverage_path(
                ctx.planner,
                np.flatnonzero(owner == a),
                spacing_factor * float(r),
                float(r),
                ctx.start[a],
                ctx.geometry if ctx.occlusion else None,
            )
            for a, r in enumerate(ctx.team.range_m)
        ]
    return [t.copy() for t in cache[key]]


@register
class ExhaustiveMethod(Method[ExhaustiveParams]):
    """Sweep a geodesic Voronoi cell with a lawnmower tour; on detection follow the target's
    Kalman prediction until cleared, then resume the tour where it was left."""

    name = "exhaustive"
    Params = ExhaustiveParams

    def agent(self) -> AgentPolicy:
        return ExhaustiveAgent(self.params)
