"""``nearest-frontier``: a simple, honest reference method.

Search: each agent heads for the frontier cell of its own belief (which includes what HQ shared
with it) that is nearest along the grid. Track: an agent holding its own track of an uncleared
target goes for the nearest such target's Kalman estimate, straight when the way is clear and along
the grid otherwise, until it is within ``standoff_m`` of it; the target is cleared when the
track's covariance falls below the threshold. No HQ assignments, no look-ahead, no prediction
beyond the Kalman filter's own.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from searchtrack.methods.base import (
    Commands,
    Method,
    MethodParams,
    MissionContext,
    TeamView,
    register,
)
from searchtrack.planning.frontiers import frontier_mask


class NearestFrontierParams(MethodParams):
    """Parameters of ``nearest-frontier``."""

    standoff_m: float = Field(1.0, ge=0.0)  # stop this close to a tracked target [m]
    search_radii_m: tuple[float, ...] = (12.0, 40.0)  # growing limits of the frontier search [m]
    blacklist_s: float = Field(30.0, ge=0.0)  # ignore a reached goal still unseen this long [s]


@register
class NearestFrontierMethod(Method):
    """Go to the nearest frontier; on detection, close in on the target's Kalman estimate."""

    name = "nearest-frontier"
    Params = NearestFrontierParams

    def reset(self, ctx: MissionContext) -> None:
        self.ctx = ctx
        n = ctx.team.n
        self.goal = np.full(n, -1, dtype=np.int64)  # belief cell each agent is heading for
        self.next_replan = np.zeros(n)
        # A frontier the agent reached without seeing past it (its unknown neighbour is hidden
        # behind a corner from there) is ignored for a while, or the agent would stay on it.
        self.banned_until = np.zeros((n, ctx.geometry.n_cells))
        self.u = ctx.scenario.belief.unknown_threshold

    def act(self, view: TeamView) -> Commands:
        ctx, p = self.ctx, self.params
        cmds = Commands()
        for a in range(view.n_agents):
            belief = view.belief(a)
            pose = view.pose[a]
            cleared = belief.cleared
            tracks = [tr for tr in belief.tracks() if tr.label not in cleared]
            if tracks:
                # Track mode: the nearest own track.
                d = [float(np.hypot(*(tr.position - pose))) for tr in tracks]
                target = tracks[int(np.argmin(d))].position
                self.goal[a] = -1
                gap = min(d)
                if gap <= p.standoff_m:
                    cmds.stop.add(a)
                elif ctx.planner.segment_free(pose[None], target[None])[0]:
                    speed = min(ctx.team.speed_mps, (gap - p.standoff_m) / ctx.dt_s)
                    cmds.velocities[a] = (target - pose) / gap * speed
                elif view.path_done[a] or view.t >= self.next_replan[a]:
                    path = ctx.planner.shortest_path(pose, target, limit_m=3.0 * gap + 10.0)
                    if len(path):
                        cmds.paths[a] = path
                    self.next_replan[a] = view.t + ctx.replan_period_s
                continue
            # Search mode.
            due = view.path_done[a] or view.t >= self.next_replan[a] or self.goal[a] < 0
            if not due:
                continue
            self.next_replan[a] = view.t + ctx.replan_period_s
            frontier = frontier_mask(belief.search(), ctx.geometry.neighbours, self.u)
            g = self.goal[a]
            if g >= 0 and frontier[g]:
                near = np.hypot(*(ctx.geometry.cell_xy[g] - pose)) < ctx.geometry.resolution_m
                if not (view.path_done[a] or near):
                    continue  # still a frontier: keep going
                self.banned_until[a, g] = view.t + p.blacklist_s
            frontier &= self.banned_until[a] <= view.t
            path, goal = self._nearest(pose, frontier, belief)
            self.goal[a] = goal
            if path is not None:
                cmds.paths[a] = path
        return cmds

    def _nearest(self, pose: np.ndarray, frontier: np.ndarray, belief) -> tuple[np.ndarray | None, int]:
        """Path to the nearest frontier cell (or, with none, to the most uncertain cell)."""
        ctx = self.ctx
        planner = ctx.planner
        start = planner.node_at(pose)
        targets = np.flatnonzero(frontier)
        if targets.size == 0:
            # Nothing left at the edge of the known: go where the belief is most uncertain.
            p = belief.search()
            targets = np.flatnonzero(np.abs(p - 0.5) == np.abs(p - 0.5).min())
        nodes = ctx.cell_node[targets]
        for limit in (*self.params.search_radii_m, np.inf):
            dist, pred = planner.distances(np.array([start]), limit, predecessors=True)
            d = dist[nodes]
            if np.isfinite(d).any():
                k = int(np.argmin(d))
                route = planner.path_from_predecessors(pred, int(nodes[k]))
                return planner.waypoints(pose, route), int(targets[k])
        return None, -1
