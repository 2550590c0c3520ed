"""``random``: random walk on the frontier (the paper's "Random walk" baseline, §5.2).

Class: undirected, uncoordinated frontier exploration — no utility, no assignment, no
prediction; the floor any informed method has to beat. Agents only; no HQ part, no messages
of their own (the belief layer still shares beliefs through HQ).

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
    register,
)
from searchtrack.planning.evaluation import approach_velocity, is_frontier, path_toward
from searchtrack.planning.frontiers import frontier_mask
from searchtrack.world.planner import cell_graph_for


class RandomFrontierParams(MethodParams):
    """Parameters of ``random``."""

    standoff_m: float = Field(1.0, ge=0.0)  # stop this close to the last known position [m]
    patience_s: float = Field(2.0, ge=0.0)  # wait there this long for the target to show [s]


class RandomFrontierAgent(AgentPolicy):
    """One agent of ``random``: decides from its own belief and the method's random stream,
    sends nothing; it knows of the other agents only through the team belief HQ shares into
    its own."""

    def __init__(self, params: RandomFrontierParams) -> None:
        self.params = params

    def reset(self, ctx: MissionContext, index: int) -> None:
        self.ctx = ctx
        self.index = index
        self.graph = cell_graph_for(ctx.planner, ctx.geometry)
        self.u = ctx.belief.unknown_threshold
        self.goal = -1  # belief cell the agent is heading for
        self.next_check = 0.0
        # label -> (time of the track's last measurement, position estimated then).
        self.last_known: dict[int, tuple[float, np.ndarray]] = {}
        # label -> measurement time of the last known position it reached in vain.
        self.given_up: dict[int, float] = {}
        self.target: int | None = None
        #: Goals chosen so far: (time, cell) (for inspection and tests).
        self.goal_log: list[tuple[float, int]] = []

    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        belief = view.belief
        if belief.track_count() > 0:
            live = self._live(belief)
            if live:
                return self._track(view, live)
        self.target = None
        return self._search(view, belief)

    # ------------------------------------------------------------------ track
    def _live(self, belief: BeliefView) -> list[int]:
        """Update the last known positions; the labels whose one is still worth going to."""
        known = self.last_known
        live = []
        for tr in belief.tracks():
            t_meas = belief.track_updated_at(tr.label)
            if tr.label not in known or known[tr.label][0] < t_meas:
                known[tr.label] = (t_meas, tr.position.copy())  # measured this step
            if self.given_up.get(tr.label, -np.inf) < known[tr.label][0]:
                live.append(tr.label)
        return live

    def _track(self, view: AgentView, live: list[int]) -> Command | None:
        """Head for the last known position of one of the ``live`` targets."""
        known = self.last_known
        pose = view.pose
        label = self.target if self.target in live else None
        if label is None:
            label = min(live, key=lambda k: float(np.hypot(*(known[k][1] - pose))))
        if self.target != label:
            self.next_check = view.t  # new target: plan at once
        self.target = label
        self.goal = -1
        t_meas, spot = known[label]
        ctx, p = self.ctx, self.params
        v = approach_velocity(ctx.planner, pose, spot, p.standoff_m, ctx.team.speed_mps, ctx.dt_s)
        if v is not None:
            if not v.any() and view.t - t_meas > p.patience_s:
                self.given_up[label] = t_meas  # there, and the target is out of sight
            return Command(velocity=v)
        if view.path_done or view.t >= self.next_check:
            self.next_check = view.t + ctx.replan_period_s
            path = path_toward(ctx.planner, pose, spot)
            if len(path):
                return Command(path=path)
            self.given_up[label] = t_meas  # out of reach
        return None

    # ------------------------------------------------------------------ search
    def _search(self, view: AgentView, belief: BeliefView) -> Command | None:
        ctx = self.ctx
        geo = ctx.geometry
        g = self.goal
        if g >= 0 and not view.path_done:
            if view.t < self.next_check:
                return None
            self.next_check = view.t + ctx.replan_period_s
            reached = np.hypot(*(geo.cell_xy[g] - view.pose)) < geo.resolution_m
            if not reached and is_frontier(belief, np.array([g]), geo.neighbours, self.u)[0]:
                return None
        self.next_check = view.t + ctx.replan_period_s
        start = int(geo.nearest_index(view.pose))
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
            self.goal = -1
            return None
        goal = int(cand[ctx.rng.integers(cand.size)])
        self.goal = goal
        self.goal_log.append((view.t, goal))
        return Command(path=self.graph.path(view.pose, pred, goal))


@register
class RandomFrontierMethod(Method[RandomFrontierParams]):
    """Random frontier goals; on detection, go to the target's last known position."""

    name = "random"
    Params = RandomFrontierParams

    def agent(self) -> AgentPolicy:
        return RandomFrontierAgent(self.params)
