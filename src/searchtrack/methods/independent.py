"""``independent``: every agent maximises its own information gain alone (paper §5.2, baseline 2).

Class: decentralised, uncoordinated information-driven search and track — the same utility as
the proposed method's search mode, but no HQ, no belief or track sharing, no assignments and no
spread constraint between agents.

The class attribute ``sharing = False`` makes the engine keep every agent's belief private and
skip HQ entirely (no messages are sent). Each agent:

- **Search**: candidates are the goals of the frontier clusters of its *own* belief, reached along
  the belief-cell road map. The utility of a goal is J_explore of the path to it (expected entropy
  reduction of the search belief over the cells seen along it, within ``lookahead_s``, computed as
  the proposed method computes it) per second of travel,
  ``J / (min(travel, lookahead_s) + time_offset_s)``; the agent takes the best and keeps it while
  it is a frontier and not reached (re-checked every ``replan_period_s``). A goal reached that is
  still a frontier (its unknown side hidden from there) is skipped for ``blacklist_s``.
- **Track**: as soon as it holds its own track of an uncleared target (tr Σ_pos ≤
  ``lost_trace_m2``), it follows the track's Kalman (constant-velocity) prediction ``lead_s``
  ahead, ``x + v·lead_s``, straight when the way is clear and along the map grid otherwise,
  stopping ``standoff_m`` short, until its own track clears the target.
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
    Track,
    register,
)
from searchtrack.planning.evaluation import (
    ExploreEvaluator,
    approach_velocity,
    frontier_goals,
    is_frontier,
    lead_point,
    path_toward,
    pick_track,
)
from searchtrack.world.planner import cell_graph_for


class IndependentParams(MethodParams):
    """Parameters of ``independent`` (search defaults as the proposed method's)."""

    lookahead_s: float = Field(60.0, gt=0.0)  # search paths are evaluated this far [s]
    sample_spacing_m: float = Field(1.5, gt=0.0)  # sensor footprints along search paths [m]
    time_offset_s: float = Field(2.0, ge=0.0)  # added to travel time in information per second
    blacklist_s: float = Field(30.0, ge=0.0)  # skip a reached goal that stayed a frontier [s]
    commit_s: float = Field(8.0, ge=0.0)  # keep a goal this long even once it is seen [s]
    cluster_extent_m: float = Field(8.0, gt=0.0)  # frontier clusters are cut into tiles this big
    lead_s: float = Field(1.0, ge=0.0)  # follow the CV prediction this far ahead [s]
    standoff_m: float = Field(1.0, ge=0.0)  # stop this short of the predicted target [m]
    lost_trace_m2: float = Field(300.0, gt=0.0)  # a track this uncertain is not followed [m²]


@register
class IndependentMethod(Method):
    """Own information gain on own belief; follow the Kalman prediction when tracking."""

    name = "independent"
    sharing = False
    Params = IndependentParams
    params: IndependentParams

    def reset(self, ctx: MissionContext) -> None:
        self.ctx = ctx
        p = self.params
        n = ctx.team.n
        self.graph = cell_graph_for(ctx.planner, ctx.geometry)
        self.evaluator = ExploreEvaluator(
            ctx.geometry, self.graph, ctx.team, ctx.scenario.belief.clamp,
            p.lookahead_s, p.sample_spacing_m,
        )  # fmt: skip
        self.u = ctx.scenario.belief.unknown_threshold
        self.goal = np.full(n, -1, dtype=np.int64)
        self.next_decision = np.zeros(n)
        self.goal_t = np.zeros(n)  # when each agent's goal was chosen [s]
        self.banned_until: list[dict[int, float]] = [{} for _ in range(n)]
        self.target: list[int | None] = [None] * n

    def act(self, view: TeamView) -> Commands:
        cmds = Commands()
        counts = view.own_track_counts()
        lost = self.params.lost_trace_m2
        for a in range(view.n_agents):
            belief = view.belief(a)
            # The current target while it is usable, else the own track closest to clearing.
            target = (
                pick_track(belief.tracks(), belief.cleared, self.target[a], lost)
                if counts[a] > 0
                else None
            )
            if target is not None:
                self._track(a, view, target, cmds)
            else:
                if self.target[a] is not None:
                    self.next_decision[a] = view.t  # back to search: decide at once
                    self.goal[a] = -1
                self.target[a] = None
                self._search(a, view, belief, cmds)
        return cmds

    # ------------------------------------------------------------------ track
    def _track(self, a: int, view: TeamView, target: Track, cmds: Commands) -> None:
        ctx, p = self.ctx, self.params
        if self.target[a] != target.label:
            self.next_decision[a] = view.t
        self.target[a] = target.label
        self.goal[a] = -1
        pose = view.pose[a]
        ahead = lead_point(ctx.planner, target, p.lead_s)  # constant-velocity prediction
        v = approach_velocity(ctx.planner, pose, ahead, p.standoff_m, ctx.team.speed_mps, ctx.dt_s)
        if v is not None:
            cmds.velocities[a] = v
        elif view.path_done[a] or view.t >= self.next_decision[a]:
            path = path_toward(ctx.planner, pose, ahead)
            if len(path):
                cmds.paths[a] = path
            self.next_decision[a] = view.t + ctx.replan_period_s

    # ------------------------------------------------------------------ search
    def _search(self, a: int, view: TeamView, belief: BeliefView, cmds: Commands) -> None:
        ctx, p = self.ctx, self.params
        geo = ctx.geometry
        if view.t + 1e-9 < self.next_decision[a] and not view.path_done[a]:
            return
        self.next_decision[a] = view.t + ctx.replan_period_s
        pose = view.pose[a]
        banned = self.banned_until[a]
        g = int(self.goal[a])
        if g >= 0:
            near = np.hypot(*(geo.cell_xy[g] - pose)) < geo.resolution_m
            frontier = is_frontier(belief, np.array([g]), geo.neighbours, self.u)[0]
            # A goal at the edge of the range stops being a frontier as soon as the agent heads
            # for it: keep it ``commit_s`` anyway, or the agent would turn at every decision.
            fresh = view.t - self.goal_t[a] < p.commit_s
            if not (near or view.path_done[a]) and (frontier or fresh):
                return  # still worth going to
            if frontier:
                banned[g] = view.t + p.blacklist_s
        prob = belief.search()
        goals = frontier_goals(prob, geo, self.u, p.cluster_extent_m)
        goals = goals[[banned.get(int(c), -np.inf) <= view.t for c in goals]]
        if goals.size == 0:
            goals = np.array([int(np.argmin(np.abs(prob - 0.5)))])  # the most uncertain cell
        arrays = belief.arrays()
        limit = p.lookahead_s * ctx.team.speed_mps * 1.25
        paths = self.evaluator.paths(a, arrays, pose, goals, view.t, limit)
        if paths is None:
            return
        util = paths.explore / (np.minimum(paths.travel_s, p.lookahead_s) + p.time_offset_s)
        best = int(np.argmax(util))
        self.goal[a], self.goal_t[a] = int(paths.goals[best]), view.t
        cmds.paths[a] = paths.path(best)
