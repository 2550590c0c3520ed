"""``independent``: every agent maximises its own information gain alone (paper §5.2, baseline 2).

Class: decentralised, uncoordinated information-driven search and track — the same utility as
the proposed method's search mode, but no HQ, no belief or track sharing, no assignments and no
spread constraint between agents.

The class attribute ``sharing = False`` makes the engine keep every agent's belief private and
skip HQ entirely (the belief layer sends no messages); the method has no HQ part and its agents
send no messages of their own. Each agent:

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
from searchtrack.methods.common import close_in
from searchtrack.planning.evaluation import (
    ExploreEvaluator,
    frontier_goals,
    is_frontier,
    lead_point,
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


class IndependentAgent(AgentPolicy):
    """One agent of ``independent``: decides from its own, private belief alone and sends
    nothing; it knows nothing of the other agents (no messages, no shared belief)."""

    def __init__(self, params: IndependentParams) -> None:
        self.params = params

    def reset(self, ctx: MissionContext, index: int) -> None:
        self.ctx = ctx
        self.index = index
        p = self.params
        self.graph = cell_graph_for(ctx.planner, ctx.geometry)
        self.evaluator = ExploreEvaluator(
            ctx.geometry, self.graph, ctx.team, ctx.belief.clamp,
            p.lookahead_s, p.sample_spacing_m,
        )  # fmt: skip
        self.u = ctx.belief.unknown_threshold
        self.goal = -1
        self.next_decision = 0.0
        self.goal_t = 0.0  # when the goal was chosen [s]
        self.banned_until: dict[int, float] = {}
        self.target: int | None = None

    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        belief = view.belief
        # The current target while it is usable, else the own track closest to clearing.
        # (TrackLike declares settable label/x; the frozen Track only reads as one.)
        target = (
            pick_track(belief.tracks(), belief.cleared, self.target, self.params.lost_trace_m2)
            if belief.track_count() > 0
            else None
        )
        if target is not None:
            return self._track(view, target)
        if self.target is not None:
            self.next_decision = view.t  # back to search: decide at once
            self.goal = -1
        self.target = None
        return self._search(view, belief)

    # ------------------------------------------------------------------ track
    def _track(self, view: AgentView, target: Track) -> Command | None:
        ctx, p = self.ctx, self.params
        if self.target != target.label:
            self.next_decision = view.t
        self.target = target.label
        self.goal = -1
        ahead = lead_point(ctx.planner, target, p.lead_s)  # constant-velocity prediction
        cmd, self.next_decision = close_in(ctx, view, ahead, p.standoff_m, self.next_decision)
        return cmd

    # ------------------------------------------------------------------ search
    def _search(self, view: AgentView, belief: BeliefView) -> Command | None:
        ctx, p = self.ctx, self.params
        geo = ctx.geometry
        if view.t + 1e-9 < self.next_decision and not view.path_done:
            return None
        self.next_decision = view.t + ctx.replan_period_s
        pose = view.pose
        banned = self.banned_until
        g = self.goal
        if g >= 0:
            near = np.hypot(*(geo.cell_xy[g] - pose)) < geo.resolution_m
            frontier = is_frontier(belief, np.array([g]), geo.neighbours, self.u)[0]
            # A goal at the edge of the range stops being a frontier as soon as the agent heads
            # for it: keep it ``commit_s`` anyway, or the agent would turn at every decision.
            fresh = view.t - self.goal_t < p.commit_s
            if not (near or view.path_done) and (frontier or fresh):
                return None  # still worth going to
            if frontier:
                banned[g] = view.t + p.blacklist_s
        prob = belief.search()
        goals = frontier_goals(prob, geo, self.u, p.cluster_extent_m)
        goals = goals[[banned.get(int(c), -np.inf) <= view.t for c in goals]]
        if goals.size == 0:
            goals = np.array([int(np.argmin(np.abs(prob - 0.5)))])  # the most uncertain cell
        arrays = belief.arrays()
        limit = p.lookahead_s * ctx.team.speed_mps * 1.25
        paths = self.evaluator.paths(self.index, arrays, pose, goals, view.t, limit)
        if paths is None:
            return None
        util = paths.explore / (np.minimum(paths.travel_s, p.lookahead_s) + p.time_offset_s)
        best = int(np.argmax(util))
        self.goal, self.goal_t = int(paths.goals[best]), view.t
        return Command(path=paths.path(best))


@register
class IndependentMethod(Method[IndependentParams]):
    """Own information gain on own belief; follow the Kalman prediction when tracking."""

    name = "independent"
    sharing = False
    Params = IndependentParams

    def agent(self) -> AgentPolicy:
        return IndependentAgent(self.params)
