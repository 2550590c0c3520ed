"""``hybrid``, the paper's method: information-driven search and track with HQ auctions (SPEC 8–9).

Every agent chooses trajectories that maximise ``w·Ĵ_explore + (1 − w)·Ĵ_exploit`` (Ĵ normalised
over the candidates), subject to keeping ``D_thre`` from the other agents' plans (relaxed step by
step when no candidate satisfies it), with w = 0.3 in search and 0.2 in track.

- **Search mode**: candidates are the goals of the frontier clusters of the agent's belief and the
  third-party report hypotheses, reached along the belief-cell road map; J_explore is the
  expected entropy reduction along the path up to the look-ahead, J_exploit that of the
  hypotheses and lost tracks seen on the way, both per second of travel. Goals are those within
  reach of the look-ahead (all of them when none is), and report hypotheses wherever they lie
  (the road-map search goes on to them goal-directed, Dijkstra's paths bit for bit).
- **Track mode**: candidates are constant-velocity samples (speeds × headings over the 15-step
  horizon, colliding ones dropped), standing still, and a path-following candidate toward the
  target's predicted position. The target's future comes from the pluggable predictor (LSTM by
  default) applied to its recent track estimates; J_exploit simulates Kalman updates whenever
  the predicted position would be in view.
- **HQ** (every ``hq_period_s``): track auction first (targets closest to being cleared first,
  bids from the agents that see them, shared targets, hysteresis), then search auction over the
  frontiers of the fused belief and the report hypotheses, in order of team utility (the best
  ``max_goals``, or ``goals_per_agent`` per agent in a larger team), among the agents left.
- **Fallback** (Alg. 2): an agent without a fresh assignment picks its own best goal from its own
  belief; an agent that detects a target switches to track at once and reports to HQ.

**Messages** (all through the radio, each lost with p_cf; SPEC 13):

- agent → HQ, on HQ-tick steps: :class:`~searchtrack.comms.messages.Status` (estimated pose,
  mode, target tracked, search goal, end of its planned trajectory);
- HQ → agent: :class:`~searchtrack.methods.messages.TrackBidRequest` /
  :class:`~searchtrack.methods.messages.SearchBidRequest`, answered by a
  :class:`~searchtrack.methods.messages.Bid` computed by the agent from its own belief (a lost
  request or answer is no bid); :class:`~searchtrack.methods.messages.TrackAssignment` /
  :class:`~searchtrack.methods.messages.GoalAssignment` to the winners; and every tick a
  :class:`~searchtrack.methods.messages.PlanTable` to each agent (where every agent is headed,
  as far as HQ heard), which is all an agent knows of its teammates (the spread constraint
  D(τ) reads it). Beliefs, tracks and reports travel in the belief layer's own messages.

HQ knows of the agents only what their status messages and bids said; an agent knows of the
others only the last plan table it received (until then: the known start poses).

Ablations (each a registered method name; ``ours`` and ``ours-*`` are aliases of ``hybrid`` and
``hybrid-*``, so that sweep files written before the rename keep working):

- ``hybrid-no-tr`` — no third-party reports in the decisions (the paper's "TV, LSTM" column);
- ``hybrid-no-tv`` — no time-varying belief (cells never relax; "TR, LSTM");
- ``hybrid-lstm-only`` — neither reports nor time-varying belief ("LSTM": only the predictor on);
- ``hybrid-no-lstm`` — constant-velocity prediction instead of the LSTM ("TR, TV").

Beyond the paper, as parameters that default to the paper's behaviour: ``track_policy =
"close-in"`` (track mode heads for the led Kalman estimate instead of scoring candidates),
``exploit_tail_s`` and ``uncertain_range`` (two repairs of J_exploit, see
:func:`~searchtrack.planning.information.exploit_gains`), and ``dispatch_reports`` (HQ sends each
report hypothesis the agent that can reach it soonest, before the search auction).
``hybrid-plus`` (:class:`HybridPlus`) is the project's improved method built from them; its
docstring says what it changes and why.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from searchtrack.arrays import unique_ints_first
from searchtrack.belief.reports import ReportRules
from searchtrack.belief.target_grid import TargetGrid
from searchtrack.comms.messages import HQ, Message, Status
from searchtrack.coordination.auction import assign_frontiers, assign_tracks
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
from searchtrack.methods.messages import (
    Bid,
    DispatchBidRequest,
    GoalAssignment,
    PlanTable,
    SearchBidRequest,
    TrackAssignment,
    TrackBidRequest,
)
from searchtrack.planning.evaluation import (
    ExploreEvaluator,
    is_frontier,
    lead_point,
    pick_track,
)
from searchtrack.planning.frontiers import frontier_clusters, frontier_mask
from searchtrack.planning.information import exploit_gains, path_samples
from searchtrack.planning.trajectories import (
    cap_step_speed,
    constrained_objective,
    heading_velocity,
    positions_along,
    pursuit_positions,
    spread_distance,
    velocity_rollouts,
)
from searchtrack.prediction.base import FUTURE_STEPS
from searchtrack.world.dijkstra import KeptSearches
from searchtrack.world.planner import cell_graph_for

#: Steps of the predictor's input history.
HISTORY_STEPS = 10
#: Steps of a completed window shown to a predictor that learns online: a history and the
#: predictor's horizon after it.
WINDOW_STEPS = HISTORY_STEPS + FUTURE_STEPS
#: Steps between the windows shown to a predictor that learns online.
OBSERVE_EVERY = 5
#: Plan label of an agent that tracks nothing.
NO_TARGET = -(10**9)


class HybridParams(MethodParams):
    """Parameters of ``hybrid`` (defaults: the paper's Table 5 and SPEC §2; the ones marked
    "beyond the paper" default to the paper's behaviour)."""

    w_search: float = Field(0.3, ge=0.0, le=1.0)  # weight of J_explore in search mode
    w_track: float = Field(0.2, ge=0.0, le=1.0)  # weight of J_explore in track mode
    d_thre_m: float = Field(3.5, ge=0.0)  # spread distance D_thre [m]
    predictor: str = "lstm"  # trajectory predictor for J_exploit (lstm, cv, gp-...)
    third_party: bool = True  # use third-party report hypotheses (TR)
    horizon_steps: int = Field(15, ge=1, le=100)  # track-mode horizon (15 x 0.2 s = 3 s)
    headings: int = Field(24, ge=4, le=360)  # velocity samples: headings ...
    speed_fractions: tuple[float, ...] = (1.0, 0.5)  # ... times these fractions of s_a
    track_replan_s: float = Field(0.4, gt=0.0)  # track-mode decisions this often [s]
    lookahead_s: float = Field(60.0, gt=0.0)  # search paths are evaluated this far [s]
    sample_spacing_m: float = Field(1.5, gt=0.0)  # sensor footprints along search paths [m]
    time_offset_s: float = Field(2.0, ge=0.0)  # added to travel time in information per second
    # Frontier goals auctioned per HQ tick: this many, or goals_per_agent per agent in a larger
    # team (with fewer goals than free agents, the auction leaves agents without a goal).
    max_goals: int = Field(24, ge=1)
    goals_per_agent: int = Field(3, ge=1)
    max_trackers: int = Field(2, ge=1)  # agents sharing one target
    share_ratio: float = Field(0.8, ge=0.0, le=1.0)
    hysteresis: float = Field(0.2, ge=0.0)  # margin against assignment oscillation
    fallback_after_s: float = Field(2.5, gt=0.0)  # act alone when HQ is silent this long [s]
    commit_s: float = Field(8.0, ge=0.0)  # keep a goal this long even once it is seen [s]
    max_commit_s: float = Field(30.0, gt=0.0)  # re-auction any goal held this long [s]
    lost_trace_m2: float = Field(300.0, gt=0.0)  # a track this uncertain is searched for again
    blacklist_s: float = Field(30.0, ge=0.0)  # skip a reached goal that stayed a frontier [s]
    standoff_m: float = Field(1.0, ge=0.0)  # pursuit stops this short of the target [m]
    cluster_extent_m: float = Field(8.0, gt=0.0)  # frontier clusters are cut into tiles this big
    # Beyond the paper (the defaults are the paper's behaviour). Repairs of J_exploit: a
    # terminal value, a rollout of "close in on the target" this long past the horizon [s] ...
    exploit_tail_s: float = Field(0.0, ge=0.0, le=60.0)
    # ... and the measurement noise at the expected squared range under the track's uncertainty
    # (see exploit_gains). Track mode: "exploit" (the paper's: velocity samples scored by
    # J_exploit) or "close-in" (head for the target's led estimate; HybridAgent._close_in).
    uncertain_range: bool = False
    track_policy: Literal["exploit", "close-in"] = "exploit"
    lead_max_s: float = Field(3.0, ge=0.0)  # close-in: lead the estimate by at most this [s]
    # ... by its velocity scaled down to at most s_o, the targets' known speed bound (False: the
    # track's velocity, which after a far sighting is mostly noise).
    lead_speed_cap: bool = False
    # Close-in on a target's histogram filter (belief.target_grid): while the track's tr Σ is
    # above grid_aim_trace_m2 [m²] aim at the filter's most probable cell instead of the track's
    # mean, and keep following a target whose track is lost or dropped while the filter's 90 %
    # area is at most grid_keep_area_m2 [m²] (False: the track alone).
    target_filter: bool = False
    grid_aim_trace_m2: float = Field(8.0, ge=0.0)
    grid_keep_area_m2: float = Field(300.0, ge=0.0)
    # Close-in grid paths start straight for the furthest of their first waypoints in line of
    # free space (planning.evaluation.path_toward, as every method's close-in does; False:
    # from the agent's own cell centre, as before that repair).
    shortcut_paths: bool = True
    # Report dispatch: before the search auction HQ sends to each report hypothesis the
    # searching agent that can reach it soonest (False: the paper's auction alone).
    dispatch_reports: bool = False
    # HQ refutes a report hypothesis whose centre the agents saw, with no detection, only if
    # the cells they saw hold this share of its probability (None or 0: the centre's cell
    # alone, the paper's rule; see belief.reports).
    refute_mass: float | None = Field(None, ge=0.0, le=1.0)
    # HQ drops a report hypothesis, unconfirmed, once its std has grown beyond this [m]
    # (belief.reports.ReportRules.max_std_m).
    report_max_std_m: float = Field(15.0, gt=0.0)
    # HQ confirms (and drops) the report hypotheses near a detected target with the gate of
    # the detecting agent's track instead of the single sighting's (see
    # belief.team.TeamPerception._confirm_reports).
    confirm_by_track: bool = False
    # A detection confirms only the nearest report hypothesis within its gate (False: every
    # one), and a report is taken as corroborating one of HQ's tracks only if the track is
    # at least as sharp as the report (False: any track within the gate); see
    # belief.reports.ReportRules.
    confirm_nearest: bool = False
    corroborate_sharp: bool = False
    # At HQ's tick the period's detections confirm report hypotheses before its misses refute
    # them (False: refutation first); see belief.reports.ReportRules.
    confirm_first: bool = False
    # A report hypothesis carries a velocity, a constant-velocity Kalman filter of its reports
    # (False: it stays where it was reported and spreads); see belief.reports.ReportRules.
    report_velocity: bool = False


class _Shared:
    """What every part of one mission's ``hybrid`` team derives from the context alone: the
    road map, the predictor and the track-mode velocity samples. Built once per mission;
    read-only."""

    def __init__(self, ctx: MissionContext, params: HybridParams) -> None:
        from searchtrack.prediction import load_predictor

        geo = ctx.geometry
        self.graph = cell_graph_for(ctx.planner, geo)
        self.predictor = load_predictor(params.predictor)
        ang = np.arange(params.headings) * (2 * np.pi / params.headings)
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        self.velocities = np.concatenate(
            [dirs * f * ctx.team.speed_mps for f in params.speed_fractions]
        )
        self.steps = np.arange(1, params.horizon_steps + 1) * ctx.dt_s


class _HybridPart:
    """What the agent and HQ parts share: set-up from the context, goals and their checks."""

    def __init__(self, params: HybridParams, shared: Callable[[MissionContext], _Shared]) -> None:
        self.params = params
        self._shared = shared

    def _setup(self, ctx: MissionContext) -> None:
        self.ctx = ctx
        sh = self._shared(ctx)
        self.graph = sh.graph
        self.predictor = sh.predictor
        if self.predictor.learns_online:
            # It keeps what it learns: each part gets its own, so nothing learned passes
            # between agents outside the radio.
            from searchtrack.prediction import load_predictor

            self.predictor = load_predictor(self.params.predictor)
        self.evaluator = ExploreEvaluator(
            ctx.geometry, self.graph, ctx.team, ctx.belief.clamp,
            self.params.lookahead_s, self.params.sample_spacing_m,
        )  # fmt: skip
        self.velocities = sh.velocities
        self.steps = sh.steps
        self.u = ctx.belief.unknown_threshold
        self.clamp = ctx.belief.clamp
        self.q = ctx.tracking.process_noise
        self.clear_trace = ctx.tracking.clear_trace_m2
        self.loc_var = ctx.team.localization_sigma_m**2
        self.grid = ctx.map.occupied
        self.occlusion = ctx.occlusion and bool(ctx.map.occupied.any())

    def _committed(self, belief: BeliefView, goal: int, pose: np.ndarray, age_s: float) -> bool:
        """Whether to keep heading for ``goal``, chosen ``age_s`` ago: until it is reached, and
        while it is still a frontier or was chosen less than ``commit_s`` ago (a frontier at the
        edge of the sensor range stops being one as soon as the agent moves toward it; dropping
        it then would make the agent turn at every step), but never beyond ``max_commit_s``."""
        geo = self.ctx.geometry
        p = self.params
        if np.hypot(*(geo.cell_xy[goal] - pose)) < geo.resolution_m or age_s > p.max_commit_s:
            return False
        return age_s < p.commit_s or bool(self._is_frontier(belief, np.array([goal]))[0])

    def _is_frontier(self, belief: BeliefView, cells: np.ndarray) -> np.ndarray:
        return is_frontier(belief, cells, self.ctx.geometry.neighbours, self.u)

    def _goals(
        self, belief: BeliefView, t: float, banned: dict[int, float] | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Goal cells: frontier-cluster goals of ``belief`` and, with TR, report hypotheses.

        Returns the cells, a weight per goal (cluster size, or a hypothesis's trust weight) and
        whether each goal is a hypothesis.
        """
        geo = self.ctx.geometry
        mask = frontier_mask(belief.search(), geo.neighbours, self.u)
        clusters = frontier_clusters(mask, geo, self.params.cluster_extent_m)
        goals = [c.goal for c in clusters]
        weight = [float(c.size) for c in clusters]
        is_hyp = [False] * len(goals)
        if self.params.third_party:
            hyp = belief.hypotheses()
            if len(hyp):
                cells = geo.nearest_index(hyp.mean)
                goals += cells.tolist()
                weight += hyp.weight.tolist()
                is_hyp += [True] * len(cells)
        keep = [i for i, g in enumerate(goals) if not banned or banned.get(g, -np.inf) <= t]
        if not keep:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=bool)
        g = np.array(goals, dtype=np.int64)[keep]
        w = np.array(weight)[keep]
        hy = np.array(is_hyp)[keep]
        _, first = unique_ints_first(g)
        first.sort()
        return g[first], w[first], hy[first]

    def _explore(self, a: int, belief: BeliefView, cells: Any, times: Any, ptr: Any) -> np.ndarray:
        """J_explore of sampled paths for agent ``a`` (its range and α) on ``belief``."""
        return self.evaluator.gains(a, belief.arrays(), cells, times, ptr)

    def _exploit(
        self,
        a: int,
        samp_xy: Any,
        samp_time: Any,
        ptr: Any,
        tgt_xy: Any,
        tgt_p: Any,
        tgt_w: Any,
        t0: float,
        tgt_clear: Any,
    ) -> np.ndarray:
        """J_exploit of sampled trajectories for agent ``a`` (SPEC 8)."""
        m = self.ctx.map
        return exploit_gains(
            np.ascontiguousarray(samp_xy, dtype=float),
            np.asarray(samp_time, dtype=float),
            np.asarray(ptr, dtype=np.int64),
            np.ascontiguousarray(tgt_xy, dtype=float),
            np.ascontiguousarray(tgt_p, dtype=float),
            np.asarray(tgt_w, dtype=float),
            float(t0),
            self.q,
            float(self.ctx.team.range_m[a]),
            float(self.ctx.team.miss_prob[a]),
            float(self.ctx.team.noise_at_1m_m[a]),
            self.loc_var,
            self.grid,
            m.origin_m[0],
            m.origin_m[1],
            m.resolution_m,
            self.occlusion,
            np.asarray(tgt_clear, dtype=float),
            round(self.params.exploit_tail_s / self.ctx.dt_s),
            self.ctx.dt_s,
            self.ctx.team.speed_mps,
            self.params.standoff_m,
            self.params.uncertain_range,
        )


class HybridAgent(_HybridPart, AgentPolicy):
    """One agent of ``hybrid``: decides from its own belief, HQ's messages and its own memory."""

    def reset(self, ctx: MissionContext, index: int) -> None:
        self._setup(ctx)
        self.index = index
        n = ctx.team.n
        self.mode = "search"
        self.target: int | None = None  # label tracked
        self.goal = -1  # belief cell of the search goal
        self.goal_t = -np.inf  # when the goal was chosen or assigned
        self.assigned_target: tuple[int, float] | None = None  # (label, time received)
        self.assigned_goal: tuple[int, np.ndarray, float] | None = None  # (cell, path, time)
        self.velocity: np.ndarray | None = None  # track-mode command held between decisions
        self.pursue: tuple[float, np.ndarray] | None = None  # (decision time, predictions)
        self.next_track_decision = 0.0
        self.close_in_replan = 0.0  # close-in: when its grid path is planned again
        self.target_grid: TargetGrid | None = None  # histogram filter of the target tracked
        self.grid_label = NO_TARGET
        self.next_search_decision = 0.0
        self.history: dict[int, deque[np.ndarray]] = {}  # label -> recent positions
        self.history_step: dict[int, int] = {}  # label -> step of its last position
        # Other agents' planned positions and targets, as in the last plan table from HQ.
        self.plans = ctx.start.copy()
        self.plan_labels = np.full(n, NO_TARGET, dtype=np.int64)
        self.plan_xy = ctx.start[index].copy()  # where this agent is headed
        self.banned_until: dict[int, float] = {}
        # The last search bid: goals asked and the paths to them, for a goal assignment.
        self._bid: tuple[np.ndarray, Callable[[int], np.ndarray]] | None = None
        # Its own last goal-directed searches (asked for travel times again from the same
        # cell, it answers from them).
        self._kept = KeptSearches(self.graph.searches)

    # ------------------------------------------------------------------ messages
    def status(self, view: AgentView) -> list[Message]:
        self._remember(view)
        if not view.hq_due:
            return []
        return [
            Status(
                self.index,
                HQ,
                view.pose.copy(),
                1 if self.mode == "track" else 0,
                -1 if self.target is None else self.target,
                self.goal,
                np.array(self.plan_xy, dtype=float),
            )
        ]

    def answer(self, view: AgentView, request: Message) -> Message | None:
        if isinstance(request, TrackBidRequest):
            value = self._track_bid(view, Track(request.label, request.x, request.P))
            return Bid(self.index, HQ, np.array([value]))
        if isinstance(request, DispatchBidRequest):
            return Bid(self.index, HQ, -self._travel_times(view, request.goals))
        if isinstance(request, SearchBidRequest):
            util, path, _ = self._search_utilities(view, request.goals, False, request.is_hyp)
            if util is None or path is None:
                self._bid = None
                return Bid(self.index, HQ, np.zeros(0))
            self._bid = (request.goals, path)
            return Bid(self.index, HQ, util)
        return None

    def _road_paths(
        self, view: AgentView, goals: np.ndarray
    ) -> tuple[np.ndarray, Callable[[int], np.ndarray]]:
        """Road-map distances from the agent to each of ``goals`` (goal-directed searches;
        ``inf``: out of reach) and path(i) to ``goals[i]``."""
        start = int(self.ctx.geometry.nearest_index(view.pose))
        chains = self._kept.chains(start, goals)
        dist = np.array([d[0] if d.size else np.inf for _, d in chains])
        pose = view.pose.copy()

        def path(i: int) -> np.ndarray:
            nodes = chains[i][0]
            # A goal out of reach is walked to alone, as a predecessor array would give it.
            cells = nodes[::-1] if nodes.size else np.array([int(goals[i])])
            return self.graph.path_along(pose, cells)

        return dist, path

    def _travel_times(self, view: AgentView, goals: np.ndarray) -> np.ndarray:
        """Time to reach each goal cell along the road map at full speed (inf: unreachable);
        the paths are kept for a goal assignment, as a search bid's are."""
        dist, path = self._road_paths(view, goals)
        self._bid = (goals, path)
        return dist / self.ctx.team.speed_mps

    def _read(self, view: AgentView, inbox: Sequence[Message]) -> None:
        for msg in inbox:
            if isinstance(msg, TrackAssignment):
                self.assigned_target = (msg.label, view.t)
                self.plan_xy = msg.plan_xy
            elif isinstance(msg, GoalAssignment):
                self.plan_xy = self.ctx.geometry.cell_xy[msg.cell]
                self.assigned_goal = (msg.cell, self._path_to(view, msg.cell), view.t)
            elif isinstance(msg, PlanTable):
                self.plans = msg.plans.copy()
                self.plan_labels = msg.labels.copy()
        self._bid = None

    def _path_to(self, view: AgentView, cell: int) -> np.ndarray:
        """Path to an assigned goal: the one of the bid that won it, else planned anew."""
        if self._bid is not None:
            goals, path = self._bid
            hit = np.flatnonzero(goals == cell)
            if hit.size:
                return path(int(hit[0]))
        _, path = self._road_paths(view, np.array([cell], dtype=np.int64))
        return path(0)

    # ------------------------------------------------------------------ decisions
    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        self._read(view, inbox)
        target = self._pick_target(view)
        if target is not None:
            if self.mode != "track" or self.target != target.label:
                self.next_track_decision = view.t  # switch at once
            self.mode, self.target = "track", target.label
            return self._track(view, target)
        if self.mode == "track":
            self.next_search_decision = view.t
            self.goal = -1
            self.target_grid = None
        self.mode, self.target, self.velocity, self.pursue = "search", None, None, None
        return self._search(view)

    def _remember(self, view: AgentView) -> None:
        """Keep the last positions of the agent's own tracks (the predictor's input); a
        track missing for a step starts a new history.

        A predictor that learns online keeps 5 s of each instead, and every
        :data:`OBSERVE_EVERY` steps it is shown each track's last 5 s as a completed window
        (the first 2 s as the history, the last 3 s as what followed)."""
        if view.belief.track_count() == 0:
            return
        online = self.predictor.learns_online
        keep = WINDOW_STEPS if online else HISTORY_STEPS
        step = round(view.t / self.ctx.dt_s)
        for tr in view.belief.tracks():
            dq = self.history.get(tr.label)
            if dq is None or self.history_step.get(tr.label) != step - 1:
                # A track missing for a step starts a new history: positions from before the
                # gap, read as one step apart, would tell the predictor of a leap (and online,
                # a window must be 5 s without a gap).
                dq = self.history[tr.label] = deque(maxlen=keep)
            dq.append(tr.position.copy())
            self.history_step[tr.label] = step
        if online and step % OBSERVE_EVERY == 0:
            done = [
                np.array(dq)
                for label, dq in self.history.items()
                if len(dq) == WINDOW_STEPS and self.history_step[label] == step
            ]
            if done:
                self.predictor.observe(np.stack(done))  # type: ignore[attr-defined]

    def _pick_target(self, view: AgentView) -> Track | None:
        """The target this agent tracks now, if any (HQ's assignment, else its own detection)."""
        p = self.params
        belief = view.belief
        if (
            self.assigned_target is None
            and belief.track_count() == 0
            and self.target_grid is None  # only held with target_filter
        ):
            return None  # nothing assigned, nothing of its own (most steps)
        cleared = belief.cleared
        own = {tr.label: tr for tr in belief.tracks() if tr.label not in cleared}
        if self.assigned_target is not None:
            label, t_rx = self.assigned_target
            if label in cleared or view.t - t_rx > p.fallback_after_s:
                self.assigned_target = None
            else:
                tr = self._track_of(belief, own, label)
                if tr is not None and tr.trace <= p.lost_trace_m2:
                    return tr
        grid = self.target_grid
        if (
            grid is not None
            and self.grid_label == self.target
            and self.target not in cleared
            and grid.area_m2() <= p.grid_keep_area_m2
        ):
            # The track has grown too uncertain, or was dropped after misses in view, but the
            # filter still places the target in a small area: keep looking there.
            tr = self._track_of(belief, own, self.target)
            if tr is not None:
                return tr
            mean, cov = grid.moments()
            s2 = self.ctx.target_speed_mps**2
            p_xy = np.zeros((4, 4))
            p_xy[:2, :2], p_xy[2, 2], p_xy[3, 3] = cov, s2, s2
            return Track(self.target, np.r_[mean, 0.0, 0.0], p_xy)
        # Keep the current one (no oscillation between own detections), else the closest to
        # clearing.
        return pick_track(list(own.values()), cleared, self.target, p.lost_trace_m2)

    @staticmethod
    def _track_of(belief: BeliefView, own: dict[int, Track], label: int) -> Track | None:
        """The agent's own track of ``label``, else HQ's fused one as last received."""
        tr = own.get(label)
        if tr is None:
            tr = next((t for t in belief.team_tracks() if t.label == label), None)
        return tr

    # ------------------------------------------------------------------ track mode
    def _predicted(self, tr: Track) -> np.ndarray:
        """Predicted positions (H, 2) of a tracked target over the horizon."""
        dt = self.ctx.dt_s
        hist = self.history.get(tr.label)
        if hist is not None and len(hist) >= HISTORY_STEPS:
            past = np.array(hist)[-HISTORY_STEPS:]
        else:
            # A young track: its few estimates jump by metres; the filter's own velocity is the
            # better summary, so the history is drawn back along it.
            back = np.arange(-(HISTORY_STEPS - 1), 1)[:, None] * dt
            past = tr.x[:2][None] + back * tr.x[2:][None]
        fut = self.predictor.predict(past[None])[0]
        h = self.params.horizon_steps
        if len(fut) < h:
            extra = fut[-1] + (fut[-1] - fut[-2]) * np.arange(1, h - len(fut) + 1)[:, None]
            fut = np.vstack([fut, extra])
        fut = fut[:h]
        # Targets are known to move no faster than s_o: cap each predicted step at that speed
        # (with 25 % slack), so a noisy history cannot send the agent after a phantom.
        return cap_step_speed(past[-1], fut, 1.25 * self.ctx.target_speed_mps * dt)

    def _track_candidates(
        self, pose: np.ndarray, fut: np.ndarray
    ) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
        """Candidate trajectories (K, H, 2) and, per candidate, the command that produces it.

        Velocity samples (kept if collision-free), standing still, and the path-following
        candidate toward the predicted target: straight pursuit of the predicted positions
        (stopping ``standoff_m`` short) when the way is clear, else the road map round the
        obstacles to the predicted end position.
        """
        ctx, p = self.ctx, self.params
        h = p.horizon_steps
        steps = self.steps
        traj = velocity_rollouts(pose, self.velocities, steps)
        free = ctx.planner.is_free(traj.reshape(-1, 2)).reshape(traj.shape[:2]).all(axis=1)
        cands = [traj[i] for i in np.flatnonzero(free)]
        cmds: list[tuple[str, np.ndarray]] = [
            ("v", self.velocities[i]) for i in np.flatnonzero(free)
        ]
        cands.append(np.repeat(pose[None], h, axis=0))
        cmds.append(("v", np.zeros(2)))
        pursuit = self._pursuit(pose, fut)
        if (
            ctx.planner.is_free(pursuit).all()
            and ctx.planner.segment_free(pose[None], pursuit[-1:])[0]
        ):
            cands.append(pursuit)
            cmds.append(("pursue", fut))
        else:
            goal = fut[-1]
            gap = float(np.hypot(*(goal - pose)))
            path = self._road_path(pose, goal, 3.0 * gap + 10.0) if gap > 0.5 else np.empty((0, 2))
            if len(path) >= 2:
                cands.append(positions_along(path, steps * ctx.team.speed_mps))
                cmds.append(("p", path))
        return np.array(cands), cmds

    def _pursuit(self, pose: np.ndarray, fut: np.ndarray) -> np.ndarray:
        """Positions (H, 2) of an agent heading each step for the target's predicted position
        at full speed, stopping ``standoff_m`` short of it."""
        step = self.ctx.team.speed_mps * self.ctx.dt_s
        return pursuit_positions(pose, fut, step, self.params.standoff_m)

    def _pursuit_velocity(self, pose: np.ndarray, fut: np.ndarray, i: int) -> np.ndarray:
        """Velocity toward the predicted ``fut[i]``, slowing to stop ``standoff_m`` short."""
        ctx = self.ctx
        return heading_velocity(
            pose, fut[i], self.params.standoff_m, ctx.team.speed_mps, ctx.dt_s, tol_m=1e-9
        )

    def _road_path(self, start: np.ndarray, goal: np.ndarray, limit_m: float) -> np.ndarray:
        """Road-map path from ``start`` to the cell of ``goal`` (empty if out of reach)."""
        geo = self.ctx.geometry
        src, dst = int(geo.nearest_index(start)), int(geo.nearest_index(goal))
        dist, pred = self.graph.distances(
            np.array([src]), limit_m, predecessors=True, targets=np.array([dst])
        )
        if not np.isfinite(dist[dst]):
            return np.empty((0, 2))
        return self.graph.path(start, pred, dst)

    def _track(self, view: AgentView, target: Track) -> Command | None:
        if self.params.track_policy == "close-in":
            return self._close_in(view, target)
        a, belief = self.index, view.belief
        if view.t + 1e-9 < self.next_track_decision:
            if self.velocity is not None:
                return Command(velocity=self.velocity)
            if self.pursue is not None:
                t0, fut = self.pursue
                i = min(round((view.t - t0) / self.ctx.dt_s), len(fut) - 1)
                return Command(velocity=self._pursuit_velocity(view.pose, fut, i))
            return None
        ctx, p = self.ctx, self.params
        self.next_track_decision = view.t + p.track_replan_s
        pose = view.pose
        fut = self._predicted(target)
        cand, how = self._track_candidates(pose, fut)
        k, h = cand.shape[0], cand.shape[1]
        times = view.t + self.steps
        # J_exploit: the target and other known tracks/hypotheses nearby.
        tgt_xy = [np.repeat(fut[None], k, axis=0).reshape(k * h, 1, 2)]
        tgt_p, tgt_w, tgt_c = [target.P], [1.0], [self.clear_trace]
        others = self._exploit_targets(belief, view.t, pose, exclude=target.label, times=times)
        if others is not None:
            oxy, op, ow, oc = others
            tgt_xy.append(np.tile(oxy, (k, 1, 1)))
            tgt_p += list(op)
            tgt_w += list(ow)
            tgt_c += list(oc)
        j_exploit = self._exploit(
            a,
            cand.reshape(-1, 2),
            np.tile(times, k),
            np.arange(0, k * h + 1, h),
            np.concatenate(tgt_xy, axis=1),
            np.array(tgt_p),
            np.array(tgt_w),
            view.t,
            np.array(tgt_c),
        )
        # J_explore at three points along each candidate.
        pick = np.unique(np.linspace(h // 3, h, 3).astype(int) - 1)
        cells = ctx.geometry.nearest_index(cand[:, pick].reshape(-1, 2))
        j_explore = self._explore(
            a, belief, cells, np.tile(times[pick], k), np.arange(0, k * pick.size + 1, pick.size)
        )
        spread = self._spread(cand, target.label)
        best = self._choose(p.w_track, j_explore, j_exploit, spread)
        kind, value = how[best]
        self.pursue = None
        self.plan_xy = cand[best][-1]
        if kind == "v":
            self.velocity = value
            return Command(velocity=value)
        self.velocity = None
        if kind == "pursue":
            self.pursue = (view.t, value)
            return Command(velocity=self._pursuit_velocity(pose, value, 0))
        return Command(path=value)

    def _close_in(self, view: AgentView, target: Track) -> Command | None:
        """Track mode of ``track_policy = "close-in"``: head for where the target will be when
        the agent gets there — its Kalman estimate led by its velocity over the travel time, at
        most ``lead_max_s`` — straight when the line is clear, else along the grid path, and
        stop ``standoff_m`` short. A target is cleared by a close sighting (the measurement
        noise grows with the range), so getting close is the fastest way to clear it."""
        ctx, p = self.ctx, self.params
        self.velocity = self.pursue = None
        grid = self._update_grid(view, target) if p.target_filter else None
        if grid is not None and target.trace > p.grid_aim_trace_m2:
            aim = grid.mode()
        else:
            gap = float(np.hypot(*(target.position - view.pose)))
            cap = ctx.target_speed_mps if p.lead_speed_cap else None
            lead_s = min(gap / ctx.team.speed_mps, p.lead_max_s)
            aim = lead_point(ctx.planner, target, lead_s, cap)
        self.plan_xy = aim
        cmd, self.close_in_replan = close_in(
            ctx, view, aim, p.standoff_m, self.close_in_replan, p.shortcut_paths
        )
        return cmd

    def _update_grid(self, view: AgentView, target: Track) -> TargetGrid:
        """The histogram filter of ``target``, brought to this step with what the agent's sensor
        saw (started from the track's Gaussian when the agent follows a new target)."""
        ctx, geo = self.ctx, self.ctx.geometry
        grid, fresh = self.target_grid, False
        if grid is None or self.grid_label != target.label:
            grid = TargetGrid(geo, ctx.target_speed_mps, view.t, target.position, target.P[:2, :2])
            self.target_grid, self.grid_label, fresh = grid, target.label, True
        else:
            grid.predict(view.t)
        cell = int(geo.nearest_index(view.pose))
        seen, _ = geo.footprint(cell, float(ctx.team.range_m[self.index]))
        hits = [d for d in view.detections if d.label == target.label]
        if hits:
            # A new filter starts from the track, which holds this sighting already: only
            # confine it to the view.
            grid.sighted(seen, hits[0].z, None if fresh else hits[0].var)
        else:
            grid.missed(seen, float(ctx.team.miss_prob[self.index]))
        return grid

    def _exploit_targets(
        self,
        belief: BeliefView,
        t: float,
        pose: np.ndarray,
        exclude: int | None,
        times: np.ndarray,
    ) -> tuple[np.ndarray, list[np.ndarray], list[float], list[float]] | None:
        """Other tracks and hypotheses within reach, as constant-velocity predictions at
        ``times``: positions (len(times), T, 2), covariances, weights and clear thresholds."""
        ctx, p = self.ctx, self.params
        reach = 2.0 * float(ctx.team.range_m[self.index]) + ctx.team.speed_mps * float(
            times[-1] - t
        )
        xs: list[np.ndarray] = []
        ps: list[np.ndarray] = []
        ws: list[float] = []
        cs: list[float] = []
        cleared = belief.cleared
        seen = set()
        for tr in belief.tracks() + belief.team_tracks():
            if tr.label == exclude or tr.label in cleared or tr.label in seen:
                continue
            seen.add(tr.label)
            if np.hypot(*(tr.position - pose)) <= reach and tr.trace <= p.lost_trace_m2 * 4:
                xs.append(tr.x[:2][None] + (times - t)[:, None] * tr.x[2:][None])
                ps.append(tr.P)
                ws.append(1.0)
                cs.append(self.clear_trace)
        if p.third_party:
            hyp = belief.hypotheses()
            if len(hyp):
                var = hyp.var_at(t)
                near = np.hypot(*(hyp.mean - pose).T) <= reach
                for i in np.flatnonzero(near):
                    xs.append(np.repeat(hyp.mean[i][None], len(times), axis=0))
                    s2 = ctx.target_speed_mps**2
                    ps.append(np.diag([var[i], var[i], s2, s2]))
                    ws.append(float(hyp.weight[i]))
                    cs.append(0.0)  # a report is never cleared
        if not xs:
            return None
        return np.stack(xs, axis=1), ps, ws, cs

    # ------------------------------------------------------------------ search mode
    def _search(self, view: AgentView) -> Command | None:
        belief = view.belief
        p = self.params
        if self.assigned_goal is not None:
            cell, path, _ = self.assigned_goal
            self.assigned_goal = None
            self.next_search_decision = view.t + p.fallback_after_s
            if cell != self.goal or view.path_done:
                self.goal, self.goal_t = cell, view.t
                return Command(path=path)
            return None
        if view.t + 1e-9 < self.next_search_decision and not view.path_done:
            return None
        self.next_search_decision = view.t + self.ctx.replan_period_s
        if (
            self.goal >= 0
            and not view.path_done
            and self._goal_valid(belief, self.goal, view.pose, view.t)
        ):
            return None
        goals, _, is_hyp = self._goals(belief, view.t, self.banned_until)
        if goals.size == 0:
            return None
        util, paths, _ = self._search_utilities(view, goals, True, is_hyp)
        if util is None or paths is None:
            return None
        best = int(np.argmax(util))
        self.goal, self.goal_t = int(goals[best]), view.t
        self.plan_xy = self.ctx.geometry.cell_xy[self.goal]
        return Command(path=paths(best))

    def _goal_valid(self, belief: BeliefView, goal: int, pose: np.ndarray, t: float) -> bool:
        """Agent side of :meth:`_committed`; a goal reached while still a frontier (its unknown
        side hidden from there) is banned for ``blacklist_s``."""
        geo = self.ctx.geometry
        near = np.hypot(*(geo.cell_xy[goal] - pose)) < geo.resolution_m
        if near and self._is_frontier(belief, np.array([goal]))[0]:
            self.banned_until[goal] = t + self.params.blacklist_s
            return False
        return self._committed(belief, goal, pose, t - self.goal_t)

    def _search_utilities(
        self,
        view: AgentView,
        goals: np.ndarray,
        normalise: bool,
        must_reach: np.ndarray | None = None,
    ) -> tuple[
        np.ndarray | None,
        Callable[[int], np.ndarray] | None,
        tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    ]:
        """Utility of each goal for agent ``a``: information per second along its path.

        Returns (utility (G,), path(i) -> waypoints, raw (explore, exploit, travel)); goals the
        road map cannot reach get −inf. The road-map search stops a little beyond the look-ahead
        distance; a goal in ``must_reach`` (report hypotheses) that lies further is reached by a
        goal-directed search, and the other goals beyond are left out. When no goal at all lies
        within that distance, the search goes on until every goal is reached.
        """
        ctx, p = self.ctx, self.params
        geo = ctx.geometry
        a, belief = self.index, view.belief
        pose = view.pose
        start = int(geo.nearest_index(pose))
        limit = p.lookahead_s * ctx.team.speed_mps * 1.25
        must = np.zeros(goals.size, dtype=bool) if must_reach is None else must_reach
        dist, pred = self.graph.searches.within_unless(start, limit, goals, must, directed=True)
        reach = np.isfinite(dist[goals])
        if not reach.any():
            return None, None, None
        pred = pred.astype(np.int64)
        idx = np.flatnonzero(reach)
        cells, times, ptr, travel, _ = path_samples(
            pred,
            goals[idx],
            geo.cell_xy,
            p.sample_spacing_m,
            ctx.team.speed_mps,
            view.t,
            p.lookahead_s,
            pose,
        )
        j_explore = self._explore(a, belief, cells, times, ptr)
        j_exploit = np.zeros(idx.size)
        if p.third_party or belief.team_tracks():
            others = self._exploit_targets(belief, view.t, pose, exclude=None, times=times)
            if others is not None:
                oxy, op, ow, oc = others
                j_exploit = self._exploit(
                    a,
                    geo.cell_xy[cells],
                    times,
                    ptr,
                    oxy,
                    np.array(op),
                    np.array(ow),
                    view.t,
                    np.array(oc),
                )
        per_s = 1.0 / (np.minimum(travel, p.lookahead_s) + p.time_offset_s)
        e, x = j_explore * per_s, j_exploit * per_s
        util = np.full(goals.size, -np.inf)
        if normalise:
            spread = self._spread_goals(geo.cell_xy[goals[idx]])
            util[idx] = self._objective(p.w_search, e, x, spread)
        else:
            util[idx] = p.w_search * e + (1 - p.w_search) * x

        def path(i: int) -> np.ndarray:
            return self.graph.path(pose, pred, int(goals[i]))

        return util, path, (e, x, travel)

    # ------------------------------------------------------------------ utilities
    def _spread(self, cand: np.ndarray, label: int) -> np.ndarray:
        """D(τ): smallest distance over the horizon to the other agents' planned positions
        (agents tracking the same target are left out: they are meant to close in on it)."""
        mask = (np.arange(len(self.plans)) != self.index) & (self.plan_labels != label)
        return spread_distance(cand, self.plans[mask])

    def _spread_goals(self, goal_xy: np.ndarray) -> np.ndarray:
        """Distance from each goal to the nearest other agent's planned position."""
        return spread_distance(goal_xy, np.delete(self.plans, self.index, axis=0))

    def _objective(
        self, w: float, j_explore: np.ndarray, j_exploit: np.ndarray, spread: np.ndarray
    ) -> np.ndarray:
        """The constrained objective (:func:`constrained_objective`) with this method's D_thre."""
        return constrained_objective(w, j_explore, j_exploit, spread, self.params.d_thre_m)

    def _choose(
        self, w: float, j_explore: np.ndarray, j_exploit: np.ndarray, spread: np.ndarray
    ) -> int:
        return int(np.argmax(self._objective(w, j_explore, j_exploit, spread)))

    def _track_bid(self, view: AgentView, target: Track) -> float:
        """This agent's bid for tracking ``target`` (HQ's estimate, used when the agent holds
        no track of its own of it): the best expected entropy reduction of it over the horizon
        among its track candidates."""
        a = self.index
        own = {tr.label: tr for tr in view.belief.tracks()}
        tr = own.get(target.label, target)
        pose = view.pose
        fut = self._predicted(tr)
        cand, _ = self._track_candidates(pose, fut)
        k, h = cand.shape[0], cand.shape[1]
        times = view.t + self.steps
        gains = self._exploit(
            a,
            cand.reshape(-1, 2),
            np.tile(times, k),
            np.arange(0, k * h + 1, h),
            np.repeat(fut[None], k, axis=0).reshape(k * h, 1, 2),
            tr.P[None],
            np.ones(1),
            view.t,
            np.array([self.clear_trace]),
        )
        return float(gains.max())


class HybridHQ(_HybridPart, HQPolicy):
    """HQ of ``hybrid``: auctions tracks and search goals among the agents it hears from."""

    def reset(self, ctx: MissionContext) -> None:
        self._setup(ctx)
        n = ctx.team.n
        # What HQ heard of each agent (status messages): pose, search goal.
        self.pose = ctx.start.copy()
        self.goal = np.full(n, -1, dtype=np.int64)
        self.hq_plan = ctx.start.copy()  # where each agent is headed, as far as HQ knows
        self.hq_plan_label = np.full(n, NO_TARGET, dtype=np.int64)  # ... and what it tracks
        self.hq_track_assign: dict[int, int] = {}
        self.hq_search_assign: dict[int, int] = {}
        self.hq_search_t: dict[int, float] = {}  # when each agent's search goal was given
        self.hq_banned: dict[int, float] = {}  # reached report cell -> not dispatched to before

    def tick(self, view: HQView, inbox: Sequence[Message], ask: Ask) -> list[Message]:
        """Track auction, then search auction (Alg. 1 and 3); bids are asked of the agents,
        assignments and the plan table sent to them (all over the radio)."""
        for msg in inbox:
            if isinstance(msg, Status):
                self.pose[msg.sender] = msg.pose
                self.goal[msg.sender] = msg.goal
                self.hq_plan[msg.sender] = msg.plan_xy
        out: list[Message] = []
        self._auctions(view, ask, out)
        for a in range(view.n_agents):
            out.append(PlanTable(HQ, a, self.hq_plan.copy(), self.hq_plan_label.copy()))
        return out

    def _auctions(self, view: HQView, ask: Ask, out: list[Message]) -> None:
        ctx, p = self.ctx, self.params
        hq = view.belief
        cleared = hq.cleared
        # ---- track auction
        tracks = [tr for tr in hq.tracks() if tr.label not in cleared]
        tracks.sort(key=lambda tr: tr.trace)
        seen_by = hq.seen_by()
        bidders = {tr.label: sorted(seen_by.get(tr.label, ())) for tr in tracks}
        by_label = {tr.label: tr for tr in tracks}
        cache: dict[tuple[int, int], float | None] = {}

        def track_bid(a: int, k: int) -> float | None:
            if (a, k) not in cache:
                tr = by_label[k]
                reply = ask(TrackBidRequest(HQ, a, k, tr.x, tr.P))
                cache[(a, k)] = (
                    float(reply.values[0]) if isinstance(reply, Bid) and reply.values.size else None
                )
            return cache[(a, k)]

        current = {a: k for a, k in self.hq_track_assign.items() if k in by_label}
        assign = assign_tracks(
            [tr.label for tr in tracks],
            bidders,
            track_bid,
            current,
            p.hysteresis,
            p.max_trackers,
            p.share_ratio,
        )
        self.hq_track_assign = assign
        self.hq_plan_label[:] = NO_TARGET
        for a, k in assign.items():
            self.hq_plan[a] = by_label[k].position
            self.hq_plan_label[a] = k
            out.append(TrackAssignment(HQ, a, k, by_label[k].position.copy()))
        # ---- search auction among the others (HQ knows who reported tracking)
        busy = set(assign)
        for k, who in seen_by.items():
            if k not in cleared:
                busy |= who
        searching = [a for a in range(view.n_agents) if a not in busy]
        dispatched = self._dispatch(view, ask, searching, out) if p.dispatch_reports else {}
        searching = [a for a in searching if a not in dispatched]
        # Agents still on the way to a goal that is still a frontier keep it; every
        # goals held too long go up for auction again (see _committed).
        keep: dict[int, int] = {}
        for a in searching:
            g = self.hq_search_assign.get(a, -1)
            if g >= 0 and self._committed(
                hq, g, self.pose[a], view.t - self.hq_search_t.get(a, -np.inf)
            ):
                keep[a] = g
        free = [a for a in searching if a not in keep]
        self.hq_search_assign = dict(keep) | dispatched
        if not free:
            return
        goals, weight, is_hyp = self._goals(hq, view.t)
        if keep or dispatched:
            taken = ctx.geometry.cell_xy[list(keep.values()) + list(dispatched.values())]
            far = np.hypot(*(ctx.geometry.cell_xy[goals][:, None] - taken[None]).transpose(2, 0, 1))
            ok = far.min(axis=1) >= p.d_thre_m
            goals, weight, is_hyp = goals[ok], weight[ok], is_hyp[ok]
        if goals.size == 0:
            return
        team_util = self._team_utility(hq, goals, weight, is_hyp, view.t)
        n_goals = max(p.max_goals, p.goals_per_agent * view.n_agents)
        order = np.argsort(-team_util, kind="stable")[:n_goals]
        goals, is_hyp = goals[order], is_hyp[order]
        utils: dict[int, np.ndarray | None] = {}

        def search_bid(a: int, g: int) -> float | None:
            if a not in utils:
                reply = ask(SearchBidRequest(HQ, a, goals.copy(), is_hyp.copy()))
                ok = isinstance(reply, Bid) and reply.values.size == goals.size
                utils[a] = reply.values if ok and isinstance(reply, Bid) else None
            util = utils[a]
            if util is None:
                return None
            i = int(np.flatnonzero(goals == g)[0])
            return float(util[i]) if np.isfinite(util[i]) else None

        current_goal = {a: int(self.goal[a]) for a in free if self.goal[a] >= 0}
        won = assign_frontiers(
            goals.tolist(),
            ctx.geometry.cell_xy[goals],
            free,
            search_bid,
            current_goal,
            p.hysteresis,
            p.d_thre_m,
        )
        self.hq_search_assign.update(won)
        for a, g in won.items():
            self.hq_search_t[a] = view.t
            self.hq_plan[a] = ctx.geometry.cell_xy[g]
            out.append(GoalAssignment(HQ, a, int(g)))

    def _dispatch(
        self, view: HQView, ask: Ask, searching: list[int], out: list[Message]
    ) -> dict[int, int]:
        """Report dispatch: each report hypothesis (most trusted first) goes to the searching
        agent that says it can reach it soonest, whatever search goal that agent held; a
        hypothesis cell an agent has reached is not dispatched to again for ``blacklist_s``.
        Returns {agent: cell}."""
        ctx, p = self.ctx, self.params
        if not p.third_party or not searching:
            return {}
        hyp = view.belief.hypotheses()
        if not len(hyp):
            return {}
        geo = ctx.geometry
        for a, g in self.hq_search_assign.items():
            if np.hypot(*(geo.cell_xy[g] - self.pose[a])) < geo.resolution_m:
                self.hq_banned[g] = view.t + p.blacklist_s
        cells = geo.nearest_index(hyp.mean)
        order = np.argsort(-hyp.weight, kind="stable")
        goals: list[int] = []
        for g in cells[order].tolist():
            if g not in goals and self.hq_banned.get(g, -np.inf) <= view.t:
                goals.append(g)
        if not goals:
            return {}
        asked = np.array(goals, dtype=np.int64)
        slot = {g: i for i, g in enumerate(goals)}
        times: dict[int, np.ndarray | None] = {}

        def bid(a: int, g: int) -> float | None:
            if a not in times:
                reply = ask(DispatchBidRequest(HQ, a, asked.copy()))
                ok = isinstance(reply, Bid) and reply.values.size == asked.size
                times[a] = reply.values if ok and isinstance(reply, Bid) else None
            v = times[a]
            if v is None:
                return None
            x = float(v[slot[g]])
            return x if np.isfinite(x) else None

        current = {a: g for a, g in self.hq_search_assign.items() if a in searching}
        won = assign_frontiers(
            goals, geo.cell_xy[asked], searching, bid, current, p.hysteresis, p.d_thre_m
        )
        for a, g in won.items():
            if current.get(a) != g:
                self.hq_search_t[a] = view.t
            self.hq_plan[a] = geo.cell_xy[g]
            out.append(GoalAssignment(HQ, a, int(g)))
        return won

    def _team_utility(
        self, hq: BeliefView, goals: np.ndarray, weight: np.ndarray, is_hyp: np.ndarray, t: float
    ) -> np.ndarray:
        """Priority of each goal for the team: the expected information seen from the goal
        (with the median agent's range), plus, for a report hypothesis, its trust weight times
        the best such information (a trusted report ranks with the best frontier)."""
        n = goals.size
        a_med = int(np.argsort(self.ctx.team.range_m)[len(self.ctx.team.range_m) // 2])
        gain = self._explore(a_med, hq, goals, np.full(n, t), np.arange(n + 1))
        top = float(gain.max()) if gain.size else 1.0
        return gain + np.where(is_hyp, weight * top, 0.0)


@register
class HybridMethod(Method[HybridParams]):
    """The paper's method (Jeong et al.): information-driven search and track with HQ auctions."""

    name = "hybrid"
    Params = HybridParams

    def __init__(self, params: HybridParams | None = None) -> None:
        super().__init__(params)
        self._cache: tuple[tuple[int, bytes], _Shared] | None = None

    def _shared(self, ctx: MissionContext) -> _Shared:
        key = (id(ctx), ctx.team.range_m.tobytes())
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, _Shared(ctx, self.params))
        return self._cache[1]

    def agent(self) -> AgentPolicy:
        return HybridAgent(self.params, self._shared)

    def report_rules(self) -> ReportRules:
        p = self.params
        return ReportRules(
            refute_mass=p.refute_mass or None,  # 0: the centre's cell alone
            max_std_m=p.report_max_std_m,
            confirm_by_track=p.confirm_by_track,
            confirm_nearest=p.confirm_nearest,
            corroborate_sharp=p.corroborate_sharp,
            confirm_first=p.confirm_first,
            velocity=p.report_velocity,
        )

    def hq(self) -> HQPolicy | None:
        return HybridHQ(self.params, self._shared)


@register
class HybridNoThirdParty(HybridMethod):
    """Ablation: no third-party reports in the decisions (the paper's "TV, LSTM")."""

    name = "hybrid-no-tr"

    class Params(HybridParams):
        third_party: bool = False


@register
class HybridNoTimeVarying(HybridMethod):
    """Ablation: the search belief never relaxes (the paper's "TR, LSTM")."""

    name = "hybrid-no-tv"
    time_varying = False


@register
class HybridLSTMOnly(HybridMethod):
    """Ablation: neither reports nor time-varying belief (the paper's "LSTM")."""

    name = "hybrid-lstm-only"
    time_varying = False

    class Params(HybridParams):
        third_party: bool = False


@register
class HybridNoLSTM(HybridMethod):
    """Ablation: constant-velocity prediction instead of the LSTM (the paper's "TR, TV")."""

    name = "hybrid-no-lstm"

    class Params(HybridParams):
        predictor: str = "cv"


@register
class HybridPlus(HybridMethod):
    """Our hybrid: the paper's method with the changes the ablation preset says pay.

    What it changes relative to ``hybrid`` (each change undone in a column of the ``ablation``
    preset, ``results/ablation``: 15 paired runs per cell, pooled paired t-test per env):

    - **Report dispatch** (``dispatch_reports = True``; :meth:`HybridHQ._dispatch`): before the
      search auction, HQ gives each report hypothesis (most trusted first) to the searching
      agent that can reach it soonest along the road map, even one that is committed to a
      frontier goal. A report places a target within about 1 m. In the paper's auction it
      competes with frontiers as information per second along a 60 s look-ahead, so it loses
      to nearby frontiers and waits for agents' commitments to run out. Measured on tuning seeds
      with ``hybrid-plus`` before this change (open, 4 agents × 5 targets, seeds 500–539):
      targets were first reported 16.5 s into a mission on average, and the team first saw them
      52 s after that (median 39 s); on city2 (4 × 5) 146 s after it (median 142 s).
      The price is in the tracking time: an agent sent to a report arrives where the target
      was, and comes upon it from behind more often than a searching agent does (on the city
      maps 32–42 % of first sightings are of a target walking away, against 15–25 % for the
      baselines; ``bench/encounters.py``), and a target walking away is closed in on at
      s_a − s_o.
    - **Track mode closes in** (``track_policy = "close-in"``): on its target the agent heads
      for the Kalman estimate led by the target's velocity over the travel time, straight or
      along the grid path, stopping ``standoff_m`` short, instead of scoring velocity samples
      with J_exploit. A target is cleared by a close sighting — the measurement noise grows
      linearly with range, so from 4–5 m the track's covariance settles above the clear
      threshold, from 1–2 m it clears in a few steps — and J_exploit's 3 s horizon cannot see
      that: after a first sighting from 6–8 m the prediction is often out of every candidate's
      reach and J_exploit is zero for all of them; within reach, candidates differ by about
      1 %, because clearing is judged at the estimated range, itself off by metres.
    - **No time-varying belief** (``time_varying = False``): explored cells keep their value
      instead of relaxing back to 0.5 at r = 1/90 s⁻¹, which makes every explored cell look
      unknown again about two minutes after it was seen, wherever it lies, and sends agents back
      over covered ground although a target spreads at only 0.2 m/s. (The paper's mechanism is
      dropped, not replaced: putting it back shortens missions nowhere; in the ablation of
      2026-12-25 it lengthens them by 0.7 / 4.1 / 3.8 s on open / city1 / city2, p = 0.29 /
      0.019 / 0.044, and in earlier runs by up to 6.3 s on open, p = 0.0004.)
    - **Constant-velocity prediction** (``predictor = "cv"``): with the close-in track mode the
      predictor only enters HQ's track bids, where it rarely changes an assignment; CV is
      cheaper. (The LSTM is dropped for the same reason as the time-varying belief.)
    - **Close-in paths start straight** (``shortcut_paths = True``; see
      :func:`~searchtrack.planning.evaluation.path_toward`). A grid path starts at the centre
      of the agent's own planner cell, often behind it, and turns at the next cell corner; the
      close-in mode plans it again every second, and an agent could spend each second going
      back and forth (traced on city1: 40 s within 0.3 m of one spot, 6 m from its aim).
      Found in ``hybrid-plus``; it is a repair of the shared path helper, so the baselines'
      close-in (``independent``, ``central-kf``, ``exhaustive``, ``random``) has it too. It is
      a difference from ``hybrid``'s own track mode only through item 2.
    - **A track is followed only while it is precise** (``lost_trace_m2`` 20 m² instead of
      300 m²): the agent follows a track only while tr(Σ_pos) ≤ 20 m² (σ about 3 m per axis:
      the target lies within a disc not much wider than the 3 m a clearing sighting needs), and
      otherwise searches, with HQ's auctions and the reports. This cuts two ways:
      - a first sighting from 6–8 m is metres off (σ_o·d), and with 300 m² the agent heads for
        it at once; with 20 m² it keeps to its search while further sightings firm the track
        up (four or five sightings from 6 m, about a second, bring it under 20 m²), then
        closes in on a better estimate;
      - a track that has lost its target is given up after a few seconds instead of chased for
        tens of them. A constant-velocity estimate runs on through walls; inside a building it
        is never in view, gathers no misses and is not dropped. Traced on city1 (4 agents × 5
        targets, tuning seeds): while an agent held a track of a target it did not see, the
        estimate lay inside an obstacle 44 % of the time and 7.9 m from the target on
        average; a fifth of the cleared targets took over 20 s, most of it in such chases.

      Chosen on tuning seeds (sweep seed 777, 54 pairs per environment) among 5, 10, 20, 40
      and 300 m². On the same seeds, a probe with a second threshold (start following at
      20 m², give up only at 300 m²) kept most of the gain on city2 but a third of it on city1:
      there, giving a lost track up sooner is the larger part.
    - **Reports are confirmed by the agent's track** (``confirm_by_track = True``; see
      :meth:`~searchtrack.belief.team.TeamPerception._confirm_reports`). When an agent
      detects a target, HQ takes it as confirming, and drops, the report hypotheses within
      the association gate. The paper's method gates with the single sighting, whose variance
      (σ_o·d)² grows with the square of the range: a sighting from 7 m by an agent with
      σ_o = 1.3 confirms every hypothesis within about 27 m, those of other targets too.
      Traced on open (8 agents × 2 targets, the comparative preset's first position set): a
      report placed the second target within about 1 m at 3.8, 15.4 and 45 s, each time a far
      sighting of the first target dropped it within seconds, and the team first saw the
      second target at 58.8 s. The gate is now that of the detecting agent's track of the
      target, as it stands at HQ's tick. On tuning seeds 500–507 (72 pairs per environment):
      −8.7 / +3.1 / −4.5 s on open / city1 / city2 (p = 0.002 / 0.25 / 0.07).
    - **A report is refuted only once most of it was seen** (``refute_mass = 0.9``; see
      :meth:`~searchtrack.belief.reports.ReportBelief.refute_seen`). HQ drops a report
      hypothesis, and counts a miss against its reporter, when the agents see it and detect
      nothing; the paper's method does so as soon as its centre's cell is seen. Traced on
      tuning seeds, a live target was within 2 m of the centre at most of those refutations:
      the centre lay at the edge of a view that left the target out. Now the cells seen must
      hold 90 % of the hypothesis' probability. It passed the ablation's rule on open twice,
      barely, and was switched on after a confirmatory run on fresh seeds
      (``results/refute-confirm``): missions −3.4 / −3.9 / −3.4 s (p = 0.006 / 0.21 / 0.025).
    - **Weak evidence no longer explains a report away** (``confirm_nearest``,
      ``corroborate_sharp`` and ``confirm_first``; see
      :class:`~searchtrack.belief.reports.ReportRules`). A detection confirms only the
      hypothesis nearest it within its gate, and once its target has confirmed one, only
      among those reported since: reports of one target merge into one hypothesis, and a
      track a second old from 6–8 m still has a gate some 10 m wide (traced on open,
      8 × 2: a sighting of one target dropped the report of the other, 8.9 m away, and the
      agent sent to it turned back 8.6 m from it). A report corroborates one of HQ's tracks,
      and is dropped, only if the track is as sharp as the report: HQ's tracks of targets out
      of view spread, while a report places its target within about a metre. And the HQ
      period's detections confirm before its misses refute: a far sighting's hit lands in
      another cell, so the cell its target stands in counts as seen empty, and the report of a
      target in plain view counted against its reporter (29 of 37 refutations on open 4 × 10
      had a live target within 2 σ + 1 m; after, 3 of 11). On tuning seeds 500–515 (144
      pairs per environment) the first two: −0.1 / −7.7 / −1.6 s on open / city1 / city2
      (p = 0.94 / 0.0002 / 0.12); the third is a repair of the trust learning (the reliable
      reporters' estimated reliability 0.63 → 0.87, the unreliable one's 0.64 → 0.75). The
      price: the unreliable reporter's random places are kept too, and agents are sent to
      them, so with such a reporter missions take longer than before
      (``results/robustness-plus``). In the ablation of 2026-12-25 the three rules undone
      together cost +9.5 s on city1 (p = 0.0002), but ``confirm_nearest`` alone misses the
      ablation's rule (+1.5 / +1.5 / +0.4 s without it, p ≥ 0.21); it stays
      because without it the generalisation preset's 16 generated maps took 3.3 s longer
      (p = 0.002, 384 pairs; README, "hybrid-plus: what it changes and why"). A power-sized
      run on fresh seeds (``results/confirm-nearest``, 324 pairs per environment) gave
      +0.9 / +1.2 / +0.7 s without it (p ≥ 0.22).

    Tried and off by default: a histogram filter of the tracked target (``target_filter``;
    :class:`~searchtrack.belief.target_grid.TargetGrid`). A first sighting from 6–8 m is metres
    off (σ_o·d), often inside a building or in a street the agent sees is empty, and the track
    learns nothing from the steps in which the agent looked and saw nothing (after 10 such
    misses the engine drops it). The filter holds the target's probability over the free cells
    (a sighting confines it to the view, a miss scales the cells in view by α, it spreads at
    s_o); while the track's tr Σ is above ``grid_aim_trace_m2`` the agent heads for its most
    probable cell, and it keeps looking while its 90 % area is at most ``grid_keep_area_m2``,
    even once the track is dropped. Against the ``hybrid-plus`` before the 20 m² threshold
    it saved about 3 s per mission over three seed sets (p < 0.001); since, nothing
    (``results/filter-confirm``: +0.5 s over 1782 pairs, p = 0.42), though it still
    shortens tracking on city1.

    Tried and off too: report hypotheses that carry a velocity (``report_velocity``; see
    :class:`~searchtrack.belief.reports.ReportRules`), a constant-velocity Kalman filter of
    each hypothesis' reports in place of a Gaussian that stays where it was last reported.
    A confirmatory run sized for power passed its planned test (``results/report-velocity``:
    +5.1 s on city2 without it, p = 3e-6), but in the whole ablation with it on, three of the
    report rules above shortened missions significantly nowhere (two of them did without
    it); it stays off until they are tested together (README, "hybrid-plus: what it changes
    and why").

    Tried and off too: ``lead_speed_cap`` (the close-in aim led by the track's velocity capped
    at s_o) and a shorter lead (``lead_max_s``); neither shortens missions in the ablation.

    Dropped again: a shorter goal commitment (``commit_s`` 3 s instead of the paper's 8 s),
    which paid before reports were dispatched and is faster nowhere since (the ablation).
    Kept from the paper: HQ's auctions and the third-party reports. ``exploit_tail_s`` and
    ``uncertain_range`` are repairs of J_exploit itself, for the paper's track mode (see
    :func:`~searchtrack.planning.information.exploit_gains`).
    """

    name = "hybrid-plus"
    time_varying: ClassVar[bool | None] = False

    class Params(HybridParams):
        track_policy: Literal["exploit", "close-in"] = "close-in"
        predictor: str = "cv"
        dispatch_reports: bool = True
        lost_trace_m2: float = Field(20.0, gt=0.0)
        confirm_by_track: bool = True
        refute_mass: float | None = Field(0.9, ge=0.0, le=1.0)
        confirm_nearest: bool = True
        corroborate_sharp: bool = True
        confirm_first: bool = True


@register
class HybridPlusTimeVarying(HybridPlus):
    """Ablation of ``hybrid-plus``: with the paper's time-varying belief put back."""

    name = "hybrid-plus-tv"
    time_varying = None  # the scenario's (relaxing by default)


def _alias(old: str, cls: type[HybridMethod]) -> None:
    """Register ``cls`` under its former name ``old`` too (same behaviour, results labelled
    ``old``, as before the rename)."""
    doc = f"Alias of ``{cls.name}`` (its name before the rename)."
    register(type(cls.__name__ + "Alias", (cls,), {"name": old, "__doc__": doc}))


for _old, _cls in (
    ("ours", HybridMethod),
    ("ours-no-tr", HybridNoThirdParty),
    ("ours-no-tv", HybridNoTimeVarying),
    ("ours-lstm-only", HybridLSTMOnly),
    ("ours-no-lstm", HybridNoLSTM),
):
    _alias(_old, _cls)
