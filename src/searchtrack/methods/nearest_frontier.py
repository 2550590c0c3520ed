"""``nearest-frontier``: a simple, honest reference method.

Search: each agent heads for the frontier cell of its own belief (which includes what HQ shared
with it) that is nearest along the belief-cell road map. Track: an agent holding its own track of
an uncleared target goes for the nearest such target's Kalman estimate, straight when the way is
clear and along the map grid otherwise, until it is within ``standoff_m`` of it; the target is
cleared when the track's covariance falls below the threshold. No HQ assignments, no
look-ahead, no prediction beyond the Kalman filter's own.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import Field

from searchtrack.comms.messages import Message
from searchtrack.methods.base import (
    AgentPolicy,
    AgentView,
    BeliefView,
    Command,
    Method,
    MethodParams,
    MissionContext,
    Track,
    register,
)
from searchtrack.planning.evaluation import is_frontier
from searchtrack.world.planner import cell_graph_for


class NearestFrontierParams(MethodParams):
    """Parameters of ``nearest-frontier``."""

    standoff_m: float = Field(1.0, ge=0.0)  # stop this close to a tracked target [m]
    search_radii_m: tuple[float, ...] = (12.0, 40.0)  # growing limits of the frontier search [m]
    blacklist_s: float = Field(30.0, ge=0.0)  # ignore a reached goal still unseen this long [s]


class NearestFrontierAgent(AgentPolicy):
    """One agent of ``nearest-frontier``: decides from its own belief alone, sends nothing."""

    def __init__(self, params: NearestFrontierParams) -> None:
        self.params = params

    def reset(self, ctx: MissionContext, index: int) -> None:
        self.ctx = ctx
        self.graph = cell_graph_for(ctx.planner, ctx.geometry)
        self.goal = -1  # belief cell the agent is heading for
        self.next_replan = 0.0
        # A frontier the agent reached without seeing past it (its unknown neighbour is hidden
        # behind a corner from there) is ignored for a while, or the agent would stay on it.
        self.banned_until = np.zeros(ctx.geometry.n_cells)
        self.u = ctx.belief.unknown_threshold

    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        ctx, p = self.ctx, self.params
        belief = view.belief
        pose = view.pose
        if belief.track_count() > 0:
            # Own tracks of cleared targets are dropped at once, so every live one counts.
            return self._track(view, pose, belief.tracks())
        if not (view.path_done or view.t >= self.next_replan or self.goal < 0):
            return None
        self.next_replan = view.t + ctx.replan_period_s
        g = self.goal
        if g >= 0 and self._is_frontier(belief, np.array([g]))[0]:
            near = np.hypot(*(ctx.geometry.cell_xy[g] - pose)) < ctx.geometry.resolution_m
            if not (view.path_done or near):
                return None  # still a frontier: keep going
            self.banned_until[g] = view.t + p.blacklist_s
        path, goal = self._nearest(pose, belief, view.t)
        self.goal = goal
        return Command(path=path) if path is not None else None

    def _track(self, view: AgentView, pose: np.ndarray, tracks: list[Track]) -> Command | None:
        ctx, p = self.ctx, self.params
        d = [float(np.hypot(*(tr.position - pose))) for tr in tracks]
        target = tracks[int(np.argmin(d))].position
        self.goal = -1
        gap = min(d)
        if gap <= p.standoff_m:
            return Command(stop=True)
        if ctx.planner.segment_free(pose[None], target[None])[0]:
            speed = min(ctx.team.speed_mps, (gap - p.standoff_m) / ctx.dt_s)
            return Command(velocity=(target - pose) / gap * speed)
        if view.path_done or view.t >= self.next_replan:
            self.next_replan = view.t + ctx.replan_period_s
            path = ctx.planner.shortest_path(pose, target, limit_m=3.0 * gap + 10.0)
            if len(path):
                return Command(path=path)
        return None

    def _is_frontier(self, belief: BeliefView, cells: np.ndarray) -> np.ndarray:
        return is_frontier(belief, cells, self.ctx.geometry.neighbours, self.u)

    def _nearest(
        self, pose: np.ndarray, belief: BeliefView, t: float
    ) -> tuple[np.ndarray | None, int]:
        """Path to the nearest frontier cell (or, with none, to the most uncertain cell)."""
        geo = self.ctx.geometry
        start = int(geo.nearest_index(pose))
        for limit in (*self.params.search_radii_m, np.inf):
            dist, pred = self.graph.distances(np.array([start]), limit, predecessors=True)
            reached = np.flatnonzero(np.isfinite(dist))
            cand = reached[self._is_frontier(belief, reached) & (self.banned_until[reached] <= t)]
            if cand.size:
                goal = int(cand[np.argmin(dist[cand])])
                return self.graph.path(pose, pred, goal), goal
        # Nothing at the edge of the known: go where the belief is most uncertain.
        p = belief.search()
        far = np.abs(p - 0.5)
        reach = np.isfinite(dist)
        if not reach.any():
            return None, -1
        goal = int(np.flatnonzero(reach)[np.argmin(far[reach])])
        return self.graph.path(pose, pred, goal), goal


@register
class NearestFrontierMethod(Method[NearestFrontierParams]):
    """Go to the nearest frontier; on detection, close in on the target's Kalman estimate."""

    name = "nearest-frontier"
    Params = NearestFrontierParams

    def agent(self) -> AgentPolicy:
        return NearestFrontierAgent(self.params)
