"""``random``: random walk on the frontier (the paper's "Random walk" baseline, §5.2).

Class: undirected, uncoordinated frontier exploration — no utility, no assignment, no
prediction; the floor any informed method has to beat.

Search: each agent draws a goal uniformly among the frontier cells of its own belief (which holds
what HQ shared with it) that the belief-cell road map reaches, from the method's own random
stream ``ctx.rng``, and follows the road-map path to it. It draws a new goal when it reaches the
goal (within one belief cell), when its path ends, or when the goal stops being a frontier
(checked every ``replan_period_s``). With no frontier left it draws among the unknown cells, and
failing that among all reachable cells.

Track: an agent holding its own track of an uncleared target goes to that target's *last known
position* — the track's estimate at its last measurement, never extrapolated — straight when
the way is clear and along the map grid otherwise, and stops ``standoff_m`` short of it. The
target is cleared (by the perception, not by the method) once the agent's track is precise
enough. If the agent gets there and the target stays out of sight for ``patience_s``, it gives
the track up and resumes the random walk until that track is measured again.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from searchtrack.methods.base import (
    BeliefView,
    Commands,
    Method,
    MethodParams,
    MissionContext,
    TeamView,
    register,
)
from searchtrack.planning.evaluation import approach_velocity, is_frontier, path_toward
from searchtrack.planning.frontiers import frontier_mask
from searchtrack.world.planner import cell_graph_for


class RandomFrontierParams(MethodParams):
    """Parameters of ``random``."""

    standoff_m: float = Field(1.0, ge=0.0)  # stop this close to the last known position [m]
    patience_s: float = Field(2.0, ge=0.0)  # wait there this long for the target to show [s]


@register
class RandomFrontierMethod(Method):
    """Random frontier goals; on detection, go to the target's last known position."""

    name = "random"
    Params = RandomFrontierParams
    params: RandomFrontierParams

    def reset(self, ctx: MissionContext) -> None:
        self.ctx = ctx
        n = ctx.team.n
        self.graph = cell_graph_for(ctx.planner, ctx.geometry)
        self.u = ctx.scenario.belief.unknown_threshold
        self.goal = np.full(n, -1, dtype=np.int64)  # belief cell each agent is heading for
        self.next_check = np.zeros(n)
        # Per agent: label -> (time of the track's last measurement, position estimated then).
        self.last_known: list[dict[int, tuple[float, np.ndarray]]] = [{} for _ in range(n)]
        # Per agent: label -> measurement time of the last known position it reached in vain.
        self.given_up: list[dict[int, float]] = [{} for _ in range(n)]
        self.target: list[int | None] = [None] * n
        #: Goals chosen so far: (time, agent, cell) (for inspection and tests).
        self.goal_log: list[tuple[float, int, int]] = []

    def act(self, view: TeamView) -> Commands:
        cmds = Commands()
        counts = view.own_track_counts()
        for a in range(view.n_agents):
            belief = view.belief(a)
            if counts[a] > 0 and self._track(a, view, belief, cmds):
                continue
            self.target[a] = None
            self._search(a, view, belief, cmds)
        return cmds

    # ------------------------------------------------------------------ track
    def _track(self, a: int, view: TeamView, belief: BeliefView, cmds: Commands) -> bool:
        """Head for a target's last known position; False when there is none to go to."""
        known = self.last_known[a]
        live = []
        for tr in belief.tracks():
            t_meas = belief.track_updated_at(tr.label)
            if tr.label not in known or known[tr.label][0] < t_meas:
                known[tr.label] = (t_meas, tr.position.copy())  # measured this step
            if self.given_up[a].get(tr.label, -np.inf) < known[tr.label][0]:
                live.append(tr.label)
        if not live:
            return False
        pose = view.pose[a]
        label = self.target[a] if self.target[a] in live else None
        if label is None:
            label = min(live, key=lambda k: float(np.hypot(*(known[k][1] - pose))))
        if self.target[a] != label:
            self.next_check[a] = view.t  # new target: plan at once
        self.target[a] = label
        self.goal[a] = -1
        t_meas, spot = known[label]
        ctx, p = self.ctx, self.params
        v = approach_velocity(ctx.planner, pose, spot, p.standoff_m, ctx.team.speed_mps, ctx.dt_s)
        if v is not None:
            if not v.any() and view.t - t_meas > p.patience_s:
                self.given_up[a][label] = t_meas  # there, and the target is out of sight
            cmds.velocities[a] = v
        elif view.path_done[a] or view.t >= self.next_check[a]:
            path = path_toward(ctx.planner, pose, spot)
            if len(path):
                cmds.paths[a] = path
            else:
                self.given_up[a][label] = t_meas  # out of reach
            self.next_check[a] = view.t + ctx.replan_period_s
        return True

    # ------------------------------------------------------------------ search
    def _search(self, a: int, view: TeamView, belief: BeliefView, cmds: Commands) -> None:
        ctx = self.ctx
        geo = ctx.geometry
        g = self.goal[a]
        if g >= 0 and not view.path_done[a]:
            if view.t < self.next_check[a]:
                return
            self.next_check[a] = view.t + ctx.replan_period_s
            reached = np.hypot(*(geo.cell_xy[g] - view.pose[a])) < geo.resolution_m
            if not reached and is_frontier(belief, np.array([g]), geo.neighbours, self.u)[0]:
                return
        self.next_check[a] = view.t + ctx.replan_period_s
        start = int(geo.nearest_index(view.pose[a]))
        dist, pred = self.graph.distances(np.array([start]), np.inf, predecessors=True)
        reach = np.isfinite(dist)
        reach[start] = False
        if g >= 0:
            reach[g] = False
        p = belief.search()
        cand = np.flatnonzero(reach & frontier_mask(p, geo.neighbours, self.u))
        if cand.size == 0:
            cand = np.flatnonzero(reach & (np.abs(p - 0.5) <= self.u))
        if cand.size == 0:
            cand = np.flatnonzero(reach)
        if cand.size == 0:
            self.goal[a] = -1
            return
        goal = int(cand[ctx.rng.integers(cand.size)])
        self.goal[a] = goal
        self.goal_log.append((view.t, a, goal))
        cmds.paths[a] = self.graph.path(view.pose[a], pred, goal)
