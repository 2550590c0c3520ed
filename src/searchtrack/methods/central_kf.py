"""``central-kf``: team-level information gain assigned by HQ (paper §5.2, "Central KF").

Class: centralised, myopic information-driven exploration (greedy multi-robot frontier
assignment by information minus travel cost, as in Burgard et al. 2005 and Charrow et al. 2015)
with Kalman-filter tracking. Compared with the proposed method it has no exploit term in search
(w = 1), no time-varying belief (class attribute ``time_varying = False``: cells never relax),
one-step Kalman prediction instead of a learned long-horizon predictor, and no track auction.

- **HQ** (every HQ tick): every agent's status (pose, current goal, whether it tracks) travels
  over the lossy channel ``ctx.channel``; HQ keeps the last status it heard. HQ takes the goals
  of the frontier clusters of the shared (fused) belief (the ``max_goals`` with the most
  information in view of the goal itself) and, for each agent it believes is searching, the
  road-map path to each goal and its J_explore ``J(a, g)`` (expected entropy reduction over the
  cells seen along the path within ``lookahead_s``). Greedy assignment: the (agent, goal) pair of
  highest ``J(a, g) − travel_cost_per_s · travel_s(a, g)`` wins (the agent's current goal gets a
  ``hysteresis`` bonus; goals with ``J < min_gain_nats`` are not goals), the goal is taken (goals
  are distinct), the belief is updated as if the winner had looked along its path (one
  no-detection update of every cell it would see), ``J`` of the others is recomputed on that
  belief (so the team utility counts every cell once), and so on until every agent has a goal or
  no goal is left. Each assignment is one message over the channel.
- **Agents in search**: an assignment heard this step replaces the current goal (the agent plans
  its own road-map path to it). An agent that hears nothing keeps its goal until it is reached,
  as long as it is a frontier of its own belief or was taken less than ``commit_s`` ago (checked
  every ``replan_period_s``), then picks its own best frontier by the same utility on its own
  belief. With no frontier left in a belief that never
  relaxes, it goes where its information is oldest: the reachable cell maximising
  ``(t − t_last) − travel_s``.
- **Track**: an agent holding its own track of an uncleared target (tr Σ_pos ≤
  ``lost_trace_m2``) heads for the track's next-step constant-velocity prediction
  ``x + v·dt`` (myopic), straight when the way is clear and along the map grid otherwise,
  stopping ``standoff_m`` short, until the track clears the target.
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
    BeliefArrays,
    ExploreEvaluator,
    GoalPaths,
    approach_velocity,
    frontier_goals,
    is_frontier,
    lead_point,
    path_toward,
    pick_track,
)
from searchtrack.world.planner import cell_graph_for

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


@register
class CentralKFMethod(Method):
    """HQ assigns frontier goals by team information gain; agents track with a one-step KF."""

    name = "central-kf"
    time_varying = False
    Params = CentralKFParams
    params: CentralKFParams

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
        self.goal_is_oldest = np.zeros(n, dtype=bool)  # goal from the no-frontier fallback
        self.next_decision = np.zeros(n)
        self.goal_t = np.zeros(n)  # when each agent's goal was chosen [s]
        self.banned_until: list[dict[int, float]] = [{} for _ in range(n)]
        self.target: list[int | None] = [None] * n
        self.inbox: list[int | None] = [None] * n  # goal heard from HQ this step
        # HQ's memory: last status heard from each agent, goals banned for the whole team.
        self.hq_pose = ctx.start.astype(float).copy()
        self.hq_goal = np.full(n, -1, dtype=np.int64)
        self.hq_tracking = np.zeros(n, dtype=bool)
        self.hq_banned: dict[int, float] = {}
        #: HQ assignments made so far: (time, {agent: goal}) (for inspection and tests).
        self.assign_log: list[tuple[float, dict[int, int]]] = []

    def act(self, view: TeamView) -> Commands:
        cmds = Commands()
        counts = view.own_track_counts()
        # The current target while it is usable, else the own track closest to clearing.
        lost = self.params.lost_trace_m2
        targets: list[Track | None] = [None] * view.n_agents
        for a in np.flatnonzero(counts).tolist():
            belief = view.belief(a)
            targets[a] = pick_track(belief.tracks(), belief.cleared, self.target[a], lost)
        if view.hq_tick:
            self._hq(view, [t is not None for t in targets])
        for a, target in enumerate(targets):
            if target is not None:
                self._track(a, view, target, cmds)
            else:
                if self.target[a] is not None:
                    self.next_decision[a] = view.t
                    self.goal[a] = -1
                self.target[a] = None
                self._search(a, view, view.belief(a), cmds)
            self.inbox[a] = None
        return cmds

    # ------------------------------------------------------------------ HQ
    def _hq(self, view: TeamView, tracking: list[bool]) -> None:
        ctx, p = self.ctx, self.params
        chan = ctx.channel
        geo = ctx.geometry
        heard = chan.deliver(view.n_agents)  # status messages
        for a in np.flatnonzero(heard).tolist():
            self.hq_pose[a] = view.pose[a]
            self.hq_goal[a] = self.goal[a]
            self.hq_tracking[a] = tracking[a]
        hq = view.hq()
        busy = set(np.flatnonzero(self.hq_tracking).tolist())
        for k, who in hq.seen_by().items():
            if k not in hq.cleared:
                busy |= who
        searching = [a for a in range(view.n_agents) if a not in busy]
        if not searching:
            return
        for a in searching:  # an agent standing on a goal that stayed a frontier: drop it
            g = int(self.hq_goal[a])
            if g >= 0 and np.hypot(*(geo.cell_xy[g] - self.hq_pose[a])) < geo.resolution_m:
                self.hq_banned[g] = view.t + p.blacklist_s
        goals = frontier_goals(hq.search(), geo, self.u, p.cluster_extent_m)
        goals = goals[[self.hq_banned.get(int(g), -np.inf) <= view.t for g in goals]]
        if goals.size == 0:
            return
        belief = hq.arrays(copy=True)
        if goals.size > p.max_goals:
            at_goal = self.evaluator.gains(
                int(np.argsort(ctx.team.range_m)[len(ctx.team.range_m) // 2]),
                belief, goals, np.full(goals.size, view.t), np.arange(goals.size + 1),
            )  # fmt: skip
            goals = goals[np.argsort(-at_goal, kind="stable")[: p.max_goals]]
        won = self._greedy(searching, belief, goals, view.t)
        self.assign_log.append((view.t, dict(won)))
        for a, g in won.items():
            if chan.deliver_one():
                self.inbox[a] = g
                self.hq_goal[a] = g

    def _greedy(
        self, agents: list[int], belief: BeliefArrays, goals: np.ndarray, t: float
    ) -> dict[int, int]:
        """Sequential greedy assignment maximising team J_explore minus travel cost."""
        p = self.params
        paths: dict[int, GoalPaths] = {}
        for a in agents:
            gp = self.evaluator.paths(a, belief, self.hq_pose[a], goals, t)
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
            self.evaluator.assume_seen(a, belief, cells, t)
            for b, other in paths.items():
                gain[b] = self.evaluator.gains(b, belief, other.cells, other.times, other.ptr)
        return out

    # ------------------------------------------------------------------ agents: track
    def _track(self, a: int, view: TeamView, target: Track, cmds: Commands) -> None:
        ctx, p = self.ctx, self.params
        if self.target[a] != target.label:
            self.next_decision[a] = view.t
        self.target[a] = target.label
        self.goal[a] = -1
        pose = view.pose[a]
        ahead = lead_point(ctx.planner, target, ctx.dt_s)  # one-step Kalman prediction
        v = approach_velocity(ctx.planner, pose, ahead, p.standoff_m, ctx.team.speed_mps, ctx.dt_s)
        if v is not None:
            cmds.velocities[a] = v
        elif view.path_done[a] or view.t >= self.next_decision[a]:
            path = path_toward(ctx.planner, pose, ahead)
            if len(path):
                cmds.paths[a] = path
            self.next_decision[a] = view.t + ctx.replan_period_s

    # ------------------------------------------------------------------ agents: search
    def _search(self, a: int, view: TeamView, belief: BeliefView, cmds: Commands) -> None:
        ctx, p = self.ctx, self.params
        geo = ctx.geometry
        pose = view.pose[a]
        g_rx = self.inbox[a]
        if g_rx is not None:
            if g_rx != self.goal[a] or view.path_done[a]:
                dist, pred = self.graph.distances(
                    np.array([int(geo.nearest_index(pose))]), np.inf, True
                )
                if np.isfinite(dist[g_rx]):
                    self.goal[a], self.goal_is_oldest[a], self.goal_t[a] = g_rx, False, view.t
                    cmds.paths[a] = self.graph.path(pose, pred, g_rx)
            self.next_decision[a] = view.t + ctx.replan_period_s
            return
        if view.t + 1e-9 < self.next_decision[a] and not view.path_done[a]:
            return
        self.next_decision[a] = view.t + ctx.replan_period_s
        banned = self.banned_until[a]
        g = int(self.goal[a])
        if g >= 0:
            near = np.hypot(*(geo.cell_xy[g] - pose)) < geo.resolution_m
            done = near or view.path_done[a]
            if self.goal_is_oldest[a] and not done:
                return
            frontier = is_frontier(belief, np.array([g]), geo.neighbours, self.u)[0]
            if not done and (frontier or view.t - self.goal_t[a] < p.commit_s):
                return  # keep the last goal while it is worth going to
            if frontier:
                banned[g] = view.t + p.blacklist_s
        self.goal_is_oldest[a] = False
        goals = frontier_goals(belief.search(), geo, self.u, p.cluster_extent_m)
        goals = goals[[banned.get(int(c), -np.inf) <= view.t for c in goals]]
        arrays = belief.arrays()
        paths = self.evaluator.paths(a, arrays, pose, goals, view.t) if goals.size else None
        if paths is not None and (paths.explore >= p.min_gain_nats).any():
            util = W_SEARCH * paths.explore - p.travel_cost_per_s * paths.travel_s
            util[paths.explore < p.min_gain_nats] = -np.inf
            best = int(np.argmax(util))
            self.goal[a], self.goal_t[a] = int(paths.goals[best]), view.t
            cmds.paths[a] = paths.path(best)
            return
        self._oldest(a, view, belief, cmds)

    def _oldest(self, a: int, view: TeamView, belief: BeliefView, cmds: Commands) -> None:
        """No frontier in a belief that never relaxes: go where the information is oldest."""
        geo = self.ctx.geometry
        pose = view.pose[a]
        start = int(geo.nearest_index(pose))
        dist, pred = self.graph.distances(np.array([start]), np.inf, predecessors=True)
        score = (view.t - belief.last_seen()) - dist / self.ctx.team.speed_mps
        score[start] = -np.inf
        best = int(np.argmax(score))
        if not np.isfinite(score[best]):
            return
        self.goal[a], self.goal_is_oldest[a] = best, True
        cmds.paths[a] = self.graph.path(pose, pred, best)
