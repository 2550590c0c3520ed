"""``swarm``: self-organising cooperative pursuit by vector forces (the paper's *Swarm*; SPEC 10.5).

Class of approach: swarm intelligence / artificial potential fields — no planner, no auction,
no look-ahead: every agent, every step, moves along the sum of a few local forces, and the
team's behaviour (spreading out to search, converging on and surrounding targets) emerges.

Forces on agent a at position x (each a vector in units of "full push"):

- **targets**: toward the constant-velocity prediction of each uncleared track, ``horizon_s``
  at most ahead — its own tracks with weight ``w_own``, HQ's fused team tracks with
  ``w_team · exp(−d / team_decay_m)`` (nearby agents join a pursuit, far ones keep searching);
  a pull fades to 0 within ``standoff_m`` of the aim point;
- **exploration**: toward uncertain parts of its own (HQ-shared) belief within
  ``explore_radius_m``: the mean direction to the cells weighted by their excess uncertainty
  u = max(0, (1 − |2p − 1| − u₀) / (1 − u₀)), where u₀ is that of a fully known (clamped) cell,
  so unexplored and stale (relaxed) cells pull (re-evaluated every ``explore_period_s``);
- **formation**: from every other agent closer than ``spacing_m`` a push
  ``w_agent · (spacing_m / d − 1)``, and toward those between ``spacing_m`` and ``cohesion_m``
  a weak pull ``w_cohesion`` — preferred inter-agent distance ``spacing_m``; the other agents'
  positions are those of the last :class:`PositionTable` the agent received (see *Messages*),
  moved on by the velocities in it for at most ``extrapolate_s`` past the table's time (an
  entry HQ did not refresh at that tick too; before any table: the launch positions, standing
  still);
- **obstacles**: away from the inflated obstacles within ``obstacle_margin_m``, along the
  gradient of the map's distance field, growing linearly to ``w_obstacle`` at contact;
- **inertia**: ``w_inertia`` times the previous step's heading (smooth paths, no dithering);
- **escape**: when the net force is below ``still_force`` (nothing pulls), or the agent has moved
  less than ``stuck_m`` in ``stuck_s`` without a target to chase, a random heading from the
  method's random stream is added for ``escape_s``.

The command is a velocity (``Command.velocity``) along the net force, at full speed once the
force reaches ``full_force`` (slower below, so it settles at a target's standoff), capped at the
agent speed. It never drives into an obstacle: a step whose segment leaves the free space has its
component toward the nearest obstacle removed (sliding along the wall); failing that, rotated
headings are tried, and failing those the agent stays put.

**Messages** (all through the engine's lossy radio; each may be lost). On every step where HQ
ticks (``view.hq_due``):

1. each agent sends HQ a :class:`PositionReport` (its estimated pose and the velocity it
   commanded the step before), before the tick;
2. at the tick HQ updates its table of last known positions and velocities with the reports that
   reached it (an agent not heard keeps its older entry) and sends the whole table, stamped with
   the tick's time, to every agent as a :class:`PositionTable`;
3. an agent that receives the table uses it, from that step on, until the next one arrives.

Agents know other agents only through those tables (and the team belief HQ shares into their
own beliefs); HQ knows the agents' positions only through their reports.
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
    register,
)

#: Headings tried, in order, when the force's own direction would leave the free space [rad].
_TURNS = (np.pi / 4, -np.pi / 4, np.pi / 2, -np.pi / 2, 3 * np.pi / 4, -3 * np.pi / 4)


class SwarmParams(MethodParams):
    """Parameters of ``swarm`` (force weights are in units of one full push)."""

    w_own: float = Field(3.0, ge=0.0)  # pull of the agent's own tracks
    w_team: float = Field(1.5, ge=0.0)  # pull of HQ's team tracks at zero distance
    team_decay_m: float = Field(15.0, gt=0.0)  # decay length of the team-track pull [m]
    lost_trace_m2: float = Field(300.0, gt=0.0)  # tracks more uncertain than this are ignored
    standoff_m: float = Field(1.0, ge=0.0)  # the target pull vanishes this close [m]
    horizon_s: float = Field(2.0, ge=0.0)  # furthest constant-velocity prediction aimed at [s]
    w_explore: float = Field(2.0, ge=0.0)  # pull of uncertain belief cells
    explore_radius_m: float = Field(20.0, gt=0.0)  # cells this close pull [m]
    explore_share: float = Field(0.1, gt=0.0, le=1.0)  # below this uncertain share, pull less
    explore_period_s: float = Field(0.6, gt=0.0)  # the exploration pull is re-evaluated this often
    w_agent: float = Field(1.0, ge=0.0)  # push between agents closer than spacing_m
    spacing_m: float = Field(9.0, gt=0.0)  # preferred inter-agent distance [m]
    w_cohesion: float = Field(0.3, ge=0.0)  # pull toward agents between spacing_m and cohesion_m
    cohesion_m: float = Field(22.0, gt=0.0)  # [m]
    extrapolate_s: float = Field(2.0, ge=0.0)  # others' positions are moved on at most this [s]
    w_obstacle: float = Field(2.0, ge=0.0)  # push from obstacles at contact
    obstacle_margin_m: float = Field(1.5, gt=0.0)  # obstacles closer than this push [m]
    w_inertia: float = Field(0.2, ge=0.0)  # keep going the way the agent went
    full_force: float = Field(0.3, gt=0.0)  # net force at which the agent moves at full speed
    still_force: float = Field(0.05, ge=0.0)  # below this the escape rule kicks in
    w_escape: float = Field(1.0, ge=0.0)  # strength of the random escape heading
    escape_s: float = Field(4.0, gt=0.0)  # an escape heading is kept this long [s]
    stuck_m: float = Field(1.0, ge=0.0)  # moving less than this in stuck_s means stuck [m]
    stuck_s: float = Field(8.0, gt=0.0)  # [s]


@dataclass(frozen=True)
class PositionReport(Message):
    """Agent → HQ, on HQ-tick steps: its estimated pose (2,) [m] and the velocity (2,) [m/s] it
    commanded the step before."""

    kind: ClassVar[str] = "position-report"
    pose: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True)
class PositionTable(Message):
    """HQ → agent, at each HQ tick: the last known position (n, 2) [m] and velocity (n, 2)
    [m/s] of every agent, as HQ has them at time ``t`` [s]."""

    kind: ClassVar[str] = "position-table"
    positions: np.ndarray
    velocities: np.ndarray
    t: float


class SwarmHQ(HQPolicy):
    """HQ of ``swarm``: relays the agents' reported positions to the whole team."""

    def reset(self, ctx: MissionContext) -> None:
        n = ctx.team.n
        # What HQ last heard of each agent (position, velocity).
        self.pos, self.vel = ctx.start.copy(), np.zeros((n, 2))

    def tick(self, view: HQView, inbox: Sequence[Message], ask: Ask) -> list[Message]:
        for msg in inbox:
            if isinstance(msg, PositionReport):
                self.pos[msg.sender] = msg.pose
                self.vel[msg.sender] = msg.velocity
        return [
            PositionTable(HQ, a, self.pos.copy(), self.vel.copy(), view.t)
            for a in range(view.n_agents)
        ]


class SwarmAgent(AgentPolicy):
    """One agent of ``swarm``: reports its position at HQ ticks and follows its forces."""

    def __init__(self, params: SwarmParams) -> None:
        self.params = params

    def reset(self, ctx: MissionContext, index: int) -> None:
        self.ctx = ctx
        self.index = index
        n = ctx.team.n
        self.dist_m, self.grad = _distance_field(ctx)
        geo = ctx.geometry
        u0 = 1.0 - abs(2.0 * ctx.belief.clamp[0] - 1.0)
        self.u_known = max(u0, 1.0 - abs(2.0 * ctx.belief.clamp[1] - 1.0))
        span = int(np.ceil(self.params.explore_radius_m / geo.resolution_m))
        dr, dc = np.mgrid[-span : span + 1, -span : span + 1]
        keep = np.hypot(dr, dc) * geo.resolution_m <= self.params.explore_radius_m
        self.stencil = np.stack([dr[keep], dc[keep]], axis=1)
        # The last position table received: positions, velocities, its time.
        self.known: tuple[np.ndarray, np.ndarray, float] = (ctx.start.copy(), np.zeros((n, 2)), 0.0)
        self.heading = np.zeros(2)
        self.explore = np.zeros(2)
        self.next_explore = 0.0
        self.last_v = np.zeros(2)
        self.escape_until = -np.inf
        self.escape_dir = np.zeros(2)
        self.anchor = ctx.start[index].copy()
        self.anchor_t = 0.0

    def status(self, view: AgentView) -> Sequence[Message]:
        if not view.hq_due:
            return ()
        return (PositionReport(self.index, HQ, view.pose.copy(), self.last_v.copy()),)

    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        for msg in inbox:
            if isinstance(msg, PositionTable):
                self.known = (msg.positions.copy(), msg.velocities.copy(), msg.t)
        v = self._velocity(view)
        self.last_v = v
        return Command(velocity=v)

    # ------------------------------------------------------------------ forces
    def _velocity(self, view: AgentView) -> np.ndarray:
        p, ctx = self.params, self.ctx
        pose = view.pose
        belief = view.belief
        chasing, f_target = self._target_force(pose, belief)
        force = (
            f_target
            + p.w_explore * self._explore_pull(pose, belief)
            + self._formation_force(pose, view.t)
            + self._obstacle_force(pose)
            + p.w_inertia * self.heading
        )
        force = force + self._escape(view.t, pose, chasing, float(np.hypot(*force)))
        mag = float(np.hypot(*force))
        if mag < 1e-9:
            return np.zeros(2)
        v = force / mag * ctx.team.speed_mps * min(1.0, mag / p.full_force)
        v = self._keep_free(pose, v)
        speed = float(np.hypot(*v))
        if speed > 1e-9:
            self.heading = v / speed
        return v

    def _target_force(self, pose: np.ndarray, belief: BeliefView) -> tuple[bool, np.ndarray]:
        """Pull toward own and team tracks; whether the agent has a target of its own."""
        p = self.params
        cleared = belief.cleared
        own = [t for t in belief.tracks() if t.label not in cleared and t.trace <= p.lost_trace_m2]
        labels = {t.label for t in own}
        team = [
            t
            for t in belief.team_tracks()
            if t.label not in cleared and t.label not in labels and t.trace <= p.lost_trace_m2
        ]
        force = np.zeros(2)
        for tracks, own_track in ((own, True), (team, False)):
            for tr in tracks:
                gap = float(np.hypot(*(tr.position - pose)))
                lead = min(gap / self.ctx.team.speed_mps, p.horizon_s)
                d = tr.position + tr.x[2:] * lead - pose
                dist = float(np.hypot(*d))
                if dist <= p.standoff_m:
                    continue
                w = p.w_own if own_track else p.w_team * np.exp(-gap / p.team_decay_m)
                force += w * min(1.0, dist - p.standoff_m) * d / dist
        return bool(own), force

    def _explore_pull(self, pose: np.ndarray, belief: BeliefView) -> np.ndarray:
        """The exploration force, re-evaluated every ``explore_period_s`` (it changes slowly)."""
        if belief.t >= self.next_explore - 1e-9:
            self.explore = self._explore_force(pose, belief)
            self.next_explore = belief.t + self.params.explore_period_s
        return self.explore

    def _explore_force(self, pose: np.ndarray, belief: BeliefView) -> np.ndarray:
        """Mean direction to the uncertain belief cells within the exploration radius."""
        geo = self.ctx.geometry
        home = geo.cell_rc[int(geo.nearest_index(pose))]
        rc = home + self.stencil
        ok = np.all((rc >= 0) & (rc < np.array(geo.shape)), axis=1)
        cells = geo.cell_index[rc[ok, 0], rc[ok, 1]]
        cells = cells[cells >= 0]
        if cells.size == 0:
            return np.zeros(2)
        prob = belief.search_at(cells, np.full(cells.size, belief.t))
        u = np.maximum(1.0 - np.abs(2.0 * prob - 1.0) - self.u_known, 0.0) / (1.0 - self.u_known)
        d = geo.cell_xy[cells] - pose
        inv = 1.0 / np.maximum(np.hypot(d[:, 0], d[:, 1]), geo.resolution_m)
        total = float((u * inv).sum())
        if total <= 0.0:
            return np.zeros(2)
        pull = ((u * inv * inv)[:, None] * d).sum(axis=0)
        return pull / max(total, self.params.explore_share * float(inv.sum()))

    def _formation_force(self, pose: np.ndarray, t: float) -> np.ndarray:
        """Push from agents nearer than the preferred spacing, a weak pull from those further
        (their positions from the last table received)."""
        p = self.params
        pos, vel, t_rx = self.known
        others = np.delete(pos + vel * min(t - t_rx, p.extrapolate_s), self.index, axis=0)
        if len(others) == 0:
            return np.zeros(2)
        d = pose - others
        dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 0.1)
        unit = d / dist[:, None]
        push = np.where(dist < p.spacing_m, p.w_agent * (p.spacing_m / dist - 1.0), 0.0)
        pull = np.where((dist >= p.spacing_m) & (dist < p.cohesion_m), p.w_cohesion, 0.0)
        return ((push - pull)[:, None] * unit).sum(axis=0)

    def _obstacle_force(self, pose: np.ndarray) -> np.ndarray:
        """Push away from obstacles within the margin, along the distance field's gradient."""
        p = self.params
        r, c = self._cell(pose)
        d = self.dist_m[r, c]
        if d >= p.obstacle_margin_m:
            return np.zeros(2)
        return p.w_obstacle * (1.0 - d / p.obstacle_margin_m) * self.grad[:, r, c]

    def _escape(self, t: float, pose: np.ndarray, chasing: bool, mag: float) -> np.ndarray:
        """A random heading while nothing pulls or the agent has been stuck."""
        p = self.params
        if t - self.anchor_t >= p.stuck_s:
            stuck = np.hypot(*(pose - self.anchor)) < p.stuck_m and not chasing
            self.anchor, self.anchor_t = pose.copy(), t
            if stuck:
                self._new_escape(t)
        if t >= self.escape_until and mag < p.still_force:
            self._new_escape(t)
        if t < self.escape_until:
            return p.w_escape * self.escape_dir
        return np.zeros(2)

    def _new_escape(self, t: float) -> None:
        # The method's stream is shared by the team: agents draw in index order each step.
        ang = self.ctx.rng.uniform(0.0, 2.0 * np.pi)
        self.escape_dir = np.array([np.cos(ang), np.sin(ang)])
        self.escape_until = t + self.params.escape_s

    # ------------------------------------------------------------------ safety
    def _keep_free(self, pose: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``v`` if its step stays in free space; else slid along the wall, turned, or zero."""
        planner, dt = self.ctx.planner, self.ctx.dt_s

        def ok(u: np.ndarray) -> bool:
            end = (pose + u * dt)[None]
            return bool(planner.is_free(end)[0] and planner.segment_free(pose[None], end)[0])

        if ok(v):
            return v
        r, c = self._cell(pose)
        away = self.grad[:, r, c]
        into = float(v @ away)
        if into < 0.0:
            slide = v - into * away
            if ok(slide):
                return slide
        for ang in _TURNS:
            cs, sn = np.cos(ang), np.sin(ang)
            turned = np.array([cs * v[0] - sn * v[1], sn * v[0] + cs * v[1]])
            if ok(turned):
                return turned
        return np.zeros(2)

    def _cell(self, pose: np.ndarray) -> tuple[int, int]:
        h, w = self.dist_m.shape
        rc = self.ctx.map.to_cell(pose)
        return int(np.clip(rc[0], 0, h - 1)), int(np.clip(rc[1], 0, w - 1))


@register
class SwarmMethod(Method[SwarmParams]):
    """Every agent follows the sum of target, exploration, formation and obstacle forces."""

    name = "swarm"
    Params = SwarmParams

    def agent(self) -> AgentPolicy:
        return SwarmAgent(self.params)

    def hq(self) -> HQPolicy:
        return SwarmHQ()


def _distance_field(ctx: MissionContext) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] from each map cell to the nearest inflated obstacle or the map edge, and
    its unit gradient (2, H, W) as (x, y) components (cached on the map)."""
    key = ("swarm-field", ctx.planner.radius_m)
    cache = ctx.map._cache
    if key not in cache:
        blocked = np.pad(ctx.planner.blocked, 1, constant_values=True)
        from scipy import ndimage  # imported when first needed (a tenth of a second)

        dist = ndimage.distance_transform_edt(~blocked)[1:-1, 1:-1] * ctx.map.resolution_m
        gy, gx = np.gradient(dist)
        norm = np.maximum(np.hypot(gx, gy), 1e-9)
        grad = np.stack([gx / norm, gy / norm])
        cache[key] = (dist, grad)
    return cache[key]
