"""``central-kf``: team-level information gain assigned by HQ (paper §5.2, "Central KF").

Class: centralised, myopic information-driven exploration (greedy multi-robot frontier
assignment by information minus travel cost, as in Burgard et al. 2005 and Charrow et al. 2015)
with Kalman-filter tracking. Compared with the proposed method it has no exploit term in search
(w = 1), no time-varying belief (class attribute ``time_varying = False``: cells never relax),
one-step Kalman prediction instead of a learned long-horizon predictor, and no track auction.

**Messages** (all through the engine's lossy radio; each may be lost):

- :class:`AgentStatus`, agent → HQ, on every step where HQ ticks (``view.hq_due``), sent before
  the tick: the agent's estimated pose, its current search goal cell (−1: none) and whether it
  is tracking (it holds a usable own track, chosen as in *Track* below).
- :class:`~searchtrack.methods.messages.GoalAssignment`, HQ → agent, at the tick: the goal
  cell HQ assigns it; the agent reads it from its inbox in the same step.

Agents know other agents only through the team belief HQ shares into their own (the belief
layer's messages); HQ knows the agents only through their status messages (and that belief).

- **HQ** (every HQ tick): keeps the last status it got from each agent (at the start, the launch
  poses, no goal, not tracking). It takes the goals of the frontier clusters of the shared
  (fused) belief (the ``max_goals`` with the most information in view of the goal itself) and,
  for each agent it believes is searching (not tracking by its last status, and not among the
  agents whose belief updates said they saw an uncleared target), the road-map path to each goal
  and its J_explore ``J(a, g)`` (expected entropy reduction over the cells seen along the path
  within ``lookahead_s``). Greedy assignment: the (agent, goal) pair of highest
  ``J(a, g) − travel_cost_per_s · travel_s(a, g)`` wins (the agent's current goal, as HQ knows
  it, gets a ``hysteresis`` bonus; goals with ``J < min_gain_nats`` are not goals), the goal is
  taken (goals are distinct), the belief is updated as if the winner had looked along its path
  (one no-detection update of every cell it would see), ``J`` of the others is recomputed on
  that belief (so the team utility counts every cell once), and so on until every agent has a
  goal or no goal is left. Each assignment is one :class:`GoalAssignment`; HQ cannot know
  whether it arrived and takes it as the agent's goal until the agent's next status says
  otherwise. A searching agent HQ believes stands on its goal while that goal is still a
  frontier has the goal banned for everyone for ``blacklist_s``.
- **Agents in search**: an assignment received this step replaces the current goal (the agent
  plans its own road-map path to it). An agent that receives nothing keeps its goal until it is
  reached, as long as it is a frontier of its own belief or was taken less than ``commit_s`` ago
  (checked every ``replan_period_s``), then picks its own best frontier by the same utility on
  its own belief. With no frontier left in a belief that never relaxes, it goes where its
  information is oldest: the reachable cell maximising ``(t − t_last) − travel_s``.
- **Track**: an agent holding its own track of an uncleared target (tr Σ_pos ≤
  ``lost_trace_m2``) heads for the track's next-step constant-velocity prediction
  ``x + v·dt`` (myopic), straight when the way is clear and along the map grid otherwise,
  stopping ``standoff_m`` short, until the track clears the target. An assignment that reaches a
  tracking agent is ignored.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from pydantic import Field

from searchtrack.comms.messages import HQ, Message
from searchtrack.methods.base import (
    AgentPolicy,
    AgentView,
    Ask,
    BeliefView,
    Command,
    HQPolicy,
    HQView,
    Method,
    MethodParams,
    MissionContext,
    Track,
    register,
)
from searchtrack.methods.common import close_in
from searchtrack.methods.messages import GoalAssignment
from searchtrack.planning.evaluation import (
    BeliefArrays,
    ExploreEvaluator,
    GoalPaths,
    frontier_goals,
    is_frontier,
    lead_point,
    pick_track,
)
from searchtrack.world.planner import CellGraph, cell_graph_for

#: Weight of J_explore in search: explore only.
W_SEARCH = 1.0


class CentralKFParams(MethodParams):
    """Parameters of ``central-kf``."""

    lookahead_s: float = Field(60.0, gt=0.0)  # search paths are evaluated this far [s]
    sample_spacing_m: float = Field(1.5, gt=0.0)  # sensor footprints along search paths [m]
    travel_cost_per_s: float = Field(0.25, ge=0.0)  # information a second of travel costs [nats/s]
    min_gain_nats: float = Field(1.0, ge=0.0)  # a goal must promise at least this much [nats]
    max_goals: int = Field(32, ge=1)  # frontier goals HQ evaluates per tick
    hysteresis: float = Field(0.2, ge=0.0)  # relative bonus of an agent's current goal
    blacklist_s: float = Field(30.0, ge=0.0)  # skip a reached goal that stayed a frontier [s]
    commit_s: float = Field(8.0, ge=0.0)  # keep a goal this long even once it is seen [s]
    cluster_extent_m: float = Field(8.0, gt=0.0)  # frontier clusters are cut into tiles this big
    standoff_m: float = Field(1.0, ge=0.0)  # stop this short of the predicted target [m]
    lost_trace_m2: float = Field(300.0, gt=0.0)  # a track this uncertain is not followed [m²]


@dataclass(frozen=True)
class AgentStatus(Message):
    """Agent → HQ, on HQ-tick steps: estimated pose (2,) [m], current search goal cell (−1:
    none), whether it is tracking."""

    kind: ClassVar[str] = "kf-status"
    pose: np.ndarray
    goal: int
    tracking: bool


def _evaluator(ctx: MissionContext, p: CentralKFParams, graph: CellGraph) -> ExploreEvaluator:
    return ExploreEvaluator(
        ctx.geometry, graph, ctx.team, ctx.belief.clamp, p.lookahead_s, p.sample_spacing_m
    )


class CentralKFHQ(HQPolicy):
    """HQ of ``central-kf``: greedy frontier assignment from the agents' last status."""

    def __init__(self, params: CentralKFParams) -> None:
        self.params = params

    def reset(self, ctx: MissionContext) -> None:
        self.ctx = ctx
        n = ctx.team.n
        self.graph = cell_graph_for(ctx.planner, ctx.geometry)
        self.evaluator = _evaluator(ctx, self.params, self.graph)
        self.u = ctx.belief.unknown_threshold
        # HQ's memory: last status heard from each agent, goals banned for the whole team.
        self.hq_pose = ctx.start.astype(float).copy()
        self.hq_goal = np.full(n, -1, dtype=np.int64)
        self.hq_tracking = np.zeros(n, dtype=bool)
        self.hq_banned: dict[int, float] = {}
        #: HQ assignments made so far: (time, {agent: goal}) (for inspection and tests).
        self.assign_log: list[tuple[float, dict[int, int]]] = []

    def tick(self, view: HQView, inbox: Sequence[Message], ask: Ask) -> list[Message]:
        ctx, p = self.ctx, self.params
        geo = ctx.geometry
        for msg in inbox:
            if isinstance(msg, AgentStatus):
                a = msg.sender
                self.hq_pose[a] = msg.pose
                self.hq_goal[a] = msg.goal
                self.hq_tracking[a] = msg.tracking
        hq = view.belief
        busy = set(np.flatnonzero(self.hq_tracking).tolist())
        for k, who in hq.seen_by().items():
            if k not in hq.cleared:
                busy |= who
        searching = [a for a in range(view.n_agents) if a not in busy]
        if not searching:
            return []
        for a in searching:  # an agent standing on a goal that stayed a frontier: drop it
            g = int(self.hq_goal[a])
            if g >= 0 and np.hypot(*(geo.cell_xy[g] - self.hq_pose[a])) < geo.resolution_m:
                self.hq_banned[g] = view.t + p.blacklist_s
        goals = frontier_goals(hq.search(), geo, self.u, p.cluster_extent_m)
        goals = goals[[self.hq_banned.get(int(g), -np.inf) <= view.t for g in goals]]
        if goals.size == 0:
            return []
        belief = hq.arrays(copy=True)
        if goals.size > p.max_goals:
            at_goal = self.evaluator.gains(
                int(np.argsort(ctx.team.range_m)[len(ctx.team.range_m) // 2]),
                belief, goals, np.full(goals.size, view.t), np.arange(goals.size + 1),
            )  # fmt: skip
            goals = goals[np.argsort(-at_goal, kind="stable")[: p.max_goals]]
        won = self._greedy(searching, belief, goals, view.t)
        self.assign_log.append((view.t, dict(won)))
        out: list[Message] = []
        for a, g in won.items():
            out.append(GoalAssignment(HQ, a, g))
            self.hq_goal[a] = g  # HQ cannot tell whether it arrives: until told otherwise
        return out

    def _greedy(
        self, agents: list[int], belief: BeliefArrays, goals: np.ndarray, t: float
    ) -> dict[int, int]:
        """Sequential greedy assignment maximising team J_explore minus travel cost."""
        p = self.params
        paths: dict[int, GoalPaths] = {}
        for a in agents:
            gp = self.evaluator.paths(a, belief, self.hq_pose[a], goals, t, reuse=True)
            if gp is not None:
                paths[a] = gp
        gain = {a: gp.explore.copy() for a, gp in paths.items()}
        free = np.ones(goals.size, dtype=bool)
        out: dict[int, int] = {}
        while paths:
            best: tuple[float, int, int] | None = None
            for a, gp in paths.items():
                util = W_SEARCH * gain[a] - p.travel_cost_per_s * gp.travel_s
                util = np.where(
                    gp.goals == self.hq_goal[a], util + p.hysteresis * np.abs(util), util
                )
                ok = free[gp.index] & (gain[a] >= p.min_gain_nats)
                if not ok.any():
                    continue
                i = int(np.flatnonzero(ok)[np.argmax(util[ok])])
                if best is None or util[i] > best[0]:
                    best = (float(util[i]), a, i)
            if best is None:
                break
            _, a, i = best
            gp = paths.pop(a)
            out[a] = int(gp.goals[i])
            free[gp.index[i]] = False
            cells, _ = gp.samples(i)
            changed = np.zeros(belief.p_last.size, dtype=bool)
            changed[self.evaluator.assume_seen(a, belief, cells, t)] = True
            for b, other in paths.items():
                gain[b] = self.evaluator.regains(b, belief, other, gain[b], changed)
        return out


class CentralKFAgent(AgentPolicy):
    """One agent of ``central-kf``: reports its status at HQ ticks, follows HQ's assignments,
    searches and tracks on its own belief otherwise."""

    def __init__(self, params: CentralKFParams) -> None:
        self.params = params

    def reset(self, ctx: MissionContext, index: int) -> None:
        self.ctx = ctx
        self.index = index
        self.graph = cell_graph_for(ctx.planner, ctx.geometry)
        self.evaluator = _evaluator(ctx, self.params, self.graph)
        self.u = ctx.belief.unknown_threshold
        self.goal = -1
        self.goal_is_oldest = False  # goal from the no-frontier fallback
        self.next_decision = 0.0
        self.goal_t = 0.0  # when the goal was chosen [s]
        self.banned_until: dict[int, float] = {}
        self.target: int | None = None

    def _pick(self, belief: BeliefView) -> Track | None:
        """The current target while it is usable, else the own track closest to clearing."""
        if belief.track_count() == 0:
            return None
        return pick_track(belief.tracks(), belief.cleared, self.target, self.params.lost_trace_m2)

    def status(self, view: AgentView) -> Sequence[Message]:
        if not view.hq_due:
            return ()
        tracking = self._pick(view.belief) is not None
        return (AgentStatus(self.index, HQ, view.pose.copy(), self.goal, tracking),)

    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        g_rx: int | None = None
        for msg in inbox:
            if isinstance(msg, GoalAssignment):
                g_rx = msg.cell
        target = self._pick(view.belief)
        if target is not None:
            return self._track(view, target)
        if self.target is not None:
            self.next_decision = view.t
            self.goal = -1
        self.target = None
        return self._search(view, g_rx)

    # ------------------------------------------------------------------ track
    def _track(self, view: AgentView, target: Track) -> Command | None:
        ctx, p = self.ctx, self.params
        if self.target != target.label:
            self.next_decision = view.t
        self.target = target.label
        self.goal = -1
        ahead = lead_point(ctx.planner, target, ctx.dt_s)  # one-step Kalman prediction
        cmd, self.next_decision = close_in(ctx, view, ahead, p.standoff_m, self.next_decision)
        return cmd

    # ------------------------------------------------------------------ search
    def _search(self, view: AgentView, g_rx: int | None) -> Command | None:
        ctx, p = self.ctx, self.params
        geo = ctx.geometry
        belief = view.belief
        pose = view.pose
        if g_rx is not None:
            cmd = None
            if g_rx != self.goal or view.path_done:
                dist, pred = self.graph.distances(
                    np.array([int(geo.nearest_index(pose))]), np.inf, True, np.array([g_rx])
                )
                if np.isfinite(dist[g_rx]):
                    self.goal, self.goal_is_oldest, self.goal_t = g_rx, False, view.t
                    cmd = Command(path=self.graph.path(pose, pred, g_rx))
            self.next_decision = view.t + ctx.replan_period_s
            return cmd
        if view.t + 1e-9 < self.next_decision and not view.path_done:
            return None
        self.next_decision = view.t + ctx.replan_period_s
        banned = self.banned_until
        g = self.goal
        if g >= 0:
            near = np.hypot(*(geo.cell_xy[g] - pose)) < geo.resolution_m
            done = near or view.path_done
            if self.goal_is_oldest and not done:
                return None
            frontier = is_frontier(belief, np.array([g]), geo.neighbours, self.u)[0]
            if not done and (frontier or view.t - self.goal_t < p.commit_s):
                return None  # keep the last goal while it is worth going to
            if frontier:
                banned[g] = view.t + p.blacklist_s
        self.goal_is_oldest = False
        goals = frontier_goals(belief.search(), geo, self.u, p.cluster_extent_m)
        goals = goals[[banned.get(int(c), -np.inf) <= view.t for c in goals]]
        arrays = belief.arrays()
        a = self.index
        paths = self.evaluator.paths(a, arrays, pose, goals, view.t) if goals.size else None
        if paths is not None and (paths.explore >= p.min_gain_nats).any():
            util = W_SEARCH * paths.explore - p.travel_cost_per_s * paths.travel_s
            util[paths.explore < p.min_gain_nats] = -np.inf
            best = int(np.argmax(util))
            self.goal, self.goal_t = int(paths.goals[best]), view.t
            return Command(path=paths.path(best))
        return self._oldest(view, belief)

    def _oldest(self, view: AgentView, belief: BeliefView) -> Command | None:
        """No frontier in a belief that never relaxes: go where the information is oldest."""
        geo = self.ctx.geometry
        pose = view.pose
        start = int(geo.nearest_index(pose))
        dist, pred = self.graph.distances(np.array([start]), np.inf, predecessors=True)
        score = (view.t - belief.last_seen()) - dist / self.ctx.team.speed_mps
        score[start] = -np.inf
        best = int(np.argmax(score))
        if not np.isfinite(score[best]):
            return None
        self.goal, self.goal_is_oldest = best, True
        return Command(path=self.graph.path(pose, pred, best))


@register
class CentralKFMethod(Method[CentralKFParams]):
    """HQ assigns frontier goals by team information gain; agents track with a one-step KF."""

    name = "central-kf"
    time_varying = False
    Params = CentralKFParams

    def agent(self) -> AgentPolicy:
        return CentralKFAgent(self.params)

    def hq(self) -> HQPolicy:
        return CentralKFHQ(self.params)
