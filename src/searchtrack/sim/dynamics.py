"""Differential-drive agents (``agents.dynamics = "unicycle"``): limits, a local controller and
odometry-like localisation error.

State per agent: pose (x, y, θ) [m, m, rad] and body velocities (v, ω) [m/s, rad/s]. Each step
of ``dt`` the controller picks wanted velocities (v*, ω*), the limits bound them, and the pose
moves along the exact arc of the bounded velocities:

- ``0 ≤ v ≤ v_max`` (``agents.speed_mps``; no reversing), ``|ω| ≤ ω_max``;
- ``|v_k − v_{k−1}| ≤ a_max·dt``, ``|ω_k − ω_{k−1}| ≤ α_max·dt``.

**Local controller** (:meth:`UnicycleKinematics._wanted`). A path is followed by pure pursuit:
the goal point g lies ``lookahead_m`` further along the path than the agent's projection onto
it; with α the bearing of g from the heading and ℓ its distance, the arc through g has
curvature κ = 2 sin α / ℓ and ω* = v·κ. The wanted speed slows for turns and for the end:
``v* = min(v_max·max(0.2, cos α₂), ω_max / |κ|, √(2·a_max·d_end))`` with α₂ the bearing of the
path point two lookaheads on (a turn coming) and d_end the path left. When |α| > 60° the agent
turns on the spot (v* = 0, ω* = 2 s⁻¹·α). A velocity command u (world frame, one step) maps to
the same: turn on the spot when it points more than 60° away, else v* = |u| cos α, ω* = 2·α.
**Stopping short**: before moving, the controller looks ahead along the heading by the braking
distance v²/(2·a_max) plus a step and a 0.1 m margin; an obstacle there (the planner's inflated
grid) brings v* to 0, and an agent there closer than ``min_separation_m`` does too, the agent
then yielding to its right (ω* = −ω_max/2) so that two robots meeting head-on pass each other.
A move that would still end in an obstacle, or inside another agent's separation while closing
in, is not taken (a *bump*, counted in :attr:`UnicycleKinematics.bumps`; v then drops to 0, the
one place the acceleration limit gives way, as a robot touching a wall stops); a path whose way
ahead stays blocked for ``BLOCKED_STEPS`` steps is dropped so that the method plans again.

**Localisation error** (what makes the estimated pose differ from the true one). Instead of a
fresh N(0, σ_loc²) every step (the holonomic model), the error e is a random walk driven by the
distance travelled, like wheel odometry::

    e_k = e_{k−1} + σ_d · √|Δs_k| · ξ_k,   ξ_k ~ N(0, I₂)     (σ_d = ``odometry_drift`` [m/√m])

and a position fix every ``correction_period_s`` resets it, e ← N(0, σ_loc² I₂)
(``localization_sigma_m``). Between fixes the error's std is √(σ_loc² + σ_d²·s) after s metres
(0.4 m/s for 10 s with the defaults: about 0.11 m), and it is correlated over time rather than
independent, so a track built between fixes carries a bias. The heading is taken as known
(gyro and compass); only the position drifts. Every draw comes from the ``dynamics`` stream.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from searchtrack.scenario import UnicycleSpec
from searchtrack.sim.kinematics import CommandedTeam
from searchtrack.world.planner import GridPlanner

#: Turn on the spot when the goal lies further than this from the heading [rad].
TURN_IN_PLACE_RAD = math.radians(60.0)
#: Proportional gain of heading corrections [1/s].
HEADING_GAIN_PER_S = 2.0
#: Distance kept from obstacles beyond the braking distance [m].
STOP_MARGIN_M = 0.1
#: A path whose way ahead stays blocked this many steps is dropped.
BLOCKED_STEPS = 10
#: Points tested along the stopping distance.
PROBES = 4
#: Slowest wanted speed on a straight-enough path, as a share of v_max.
MIN_SPEED_SHARE = 0.2


@dataclass(frozen=True)
class UnicycleLimits:
    """The robot's limits and controller settings (units in the names)."""

    max_speed_mps: float
    max_turn_rate_rps: float
    max_accel_mps2: float
    max_turn_accel_rps2: float
    lookahead_m: float
    goal_tolerance_m: float

    @classmethod
    def from_spec(cls, speed_mps: float, spec: UnicycleSpec) -> UnicycleLimits:
        """From ``agents.speed_mps`` and an ``agents.unicycle`` section."""
        return cls(
            max_speed_mps=float(speed_mps),
            max_turn_rate_rps=spec.max_turn_rate_rps,
            max_accel_mps2=spec.max_accel_mps2,
            max_turn_accel_rps2=spec.max_turn_accel_rps2,
            lookahead_m=spec.lookahead_m,
            goal_tolerance_m=spec.goal_tolerance_m,
        )


def wrap_angle(a: float) -> float:
    """``a`` wrapped to [−π, π) [rad]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PurePursuitPath:
    """A path being followed: its vertices and the agent's progress along it (scalar
    bookkeeping in plain floats: a handful of agents per step)."""

    __slots__ = ("blocked", "cum", "done", "pts", "seg")

    def __init__(self, path: np.ndarray) -> None:
        pts = np.asarray(path, dtype=float)
        seglen = np.hypot(*np.diff(pts, axis=0).T) if len(pts) > 1 else np.zeros(0)
        self.pts: list[list[float]] = pts.tolist()
        self.cum: list[float] = np.concatenate([[0.0], np.cumsum(seglen)]).tolist()  # [m]
        self.seg = 0
        self.done = len(pts) < 2
        self.blocked = 0  # steps in a row the way ahead was blocked

    @property
    def length_m(self) -> float:
        """The path's length [m]."""
        return self.cum[-1]

    def project(self, x: float, y: float) -> float:
        """Arc length of the agent's projection onto the path, searching a few segments on
        from the last one (progress never goes back) [m]."""
        best_d, best_s, best_seg = math.inf, self.cum[self.seg], self.seg
        pts = self.pts
        for k in range(self.seg, min(self.seg + 4, len(pts) - 1)):
            ax, ay = pts[k]
            bx, by = pts[k + 1]
            dx, dy = bx - ax, by - ay
            ll = dx * dx + dy * dy
            f = 0.0 if ll <= 0 else min(1.0, max(0.0, ((x - ax) * dx + (y - ay) * dy) / ll))
            d = (ax + f * dx - x) ** 2 + (ay + f * dy - y) ** 2
            if d < best_d - 1e-12:
                best_d, best_s, best_seg = d, self.cum[k] + f * math.sqrt(ll), k
        self.seg = best_seg
        return best_s

    def point_at(self, s: float) -> tuple[float, float]:
        """The path point at arc length ``s`` (clamped to the path) [m]."""
        cum, pts = self.cum, self.pts
        if s >= cum[-1]:
            return pts[-1][0], pts[-1][1]
        k = max(0, min(bisect.bisect_right(cum, s) - 1, len(pts) - 2))
        ll = cum[k + 1] - cum[k]
        f = 0.0 if ll <= 0 else (s - cum[k]) / ll
        (ax, ay), (bx, by) = pts[k], pts[k + 1]
        return ax + f * (bx - ax), ay + f * (by - ay)


class UnicycleKinematics(CommandedTeam):
    """The true motion of a team of differential-drive robots (module docstring).

    The same interface as :class:`searchtrack.sim.kinematics.Kinematics` (``command``,
    ``move``, ``path_done``, ``stop_agent``, ``xy``, ``distance_m``), plus the headings, body
    velocities and the localisation error the sensor adds to the true pose.

    Args:
        planner: the planner of the map (free-space tests on the inflated grid).
        start: (n, 2) true start positions [m].
        limits: the robots' limits.
        min_separation_m: agents keep at least this far apart [m].
        rng: the ``dynamics`` random stream (start headings, odometry drift, fixes).
        localization_sigma_m: std of a position fix [m].
        odometry_drift: random-walk std per √m travelled [m/√m].
        correction_period_s: time between position fixes [s].
    """

    def __init__(
        self,
        planner: GridPlanner,
        start: np.ndarray,
        limits: UnicycleLimits,
        min_separation_m: float,
        rng: np.random.Generator,
        localization_sigma_m: float,
        odometry_drift: float,
        correction_period_s: float,
    ) -> None:
        self.planner = planner
        self.limits = limits
        self.xy = np.array(start, dtype=float)
        n = len(self.xy)
        self.min_separation_m = float(min_separation_m)
        self.rng = rng
        self.heading = rng.uniform(-math.pi, math.pi, size=n)  # θ [rad]
        self.v = np.zeros(n)  # [m/s]
        self.omega = np.zeros(n)  # [rad/s]
        self.loc_sigma_m = float(localization_sigma_m)
        self.drift = float(odometry_drift)
        self.correction_period_s = float(correction_period_s)
        self.error = rng.normal(0.0, self.loc_sigma_m, size=(n, 2))  # e [m]
        self._since_fix_s = 0.0
        self.followers: list[PurePursuitPath | None] = [None] * n
        self.velocity: dict[int, np.ndarray] = {}
        self.distance_m = np.zeros(n)
        self.stopped = np.zeros(n, dtype=bool)
        self.bumps = np.zeros(n, dtype=np.int64)  # moves refused by the final collision test
        self._blocked = planner.blocked.tolist()  # scalar lookups in plain Python
        self._rows, self._cols = planner.blocked.shape
        self._ox, self._oy = (float(c) for c in planner.map.origin_m)
        self._res = float(planner.map.resolution_m)
        self._pos: list[list[float]] = self.xy.tolist()

    # ------------------------------------------------------------------ commands
    # (command, path_done: CommandedTeam's; the robot keeps its body velocities across
    # commands)
    def _follower(self, path: np.ndarray) -> PurePursuitPath:
        return PurePursuitPath(path)

    def stop_agent(self, a: int) -> None:
        """Agent ``a`` breaks down: it stops where it is and never moves again."""
        super().stop_agent(a)
        self.v[a] = self.omega[a] = 0.0

    # ------------------------------------------------------------------ one step
    def _free(self, x: float, y: float) -> bool:
        """The point lies in a free cell of the inflated grid (scalar :meth:`is_free`)."""
        col = math.floor((x - self._ox) / self._res)
        row = math.floor((y - self._oy) / self._res)
        return 0 <= row < self._rows and 0 <= col < self._cols and not self._blocked[row][col]

    def move(self, dt_s: float) -> None:
        """Advance every agent one step: controller, limits, exact arc, collision test, then
        the odometry error (module docstring). Agents move one after the other, each seeing
        where those before it went."""
        old = self.xy.copy()
        self._pos = old.tolist()  # the agents' positions as this step goes (plain floats)
        vs, ws, ths = self.v.tolist(), self.omega.tolist(), self.heading.tolist()
        for a in range(len(old)):
            if self.stopped[a]:
                continue
            v, w = self._bounded(a, dt_s, vs[a], ws[a], ths[a])
            th = ths[a]
            th1 = th + w * dt_s
            x0, y0 = self._pos[a]
            if abs(w) > 1e-9:
                x = x0 + v / w * (math.sin(th1) - math.sin(th))
                y = y0 - v / w * (math.cos(th1) - math.cos(th))
            else:
                x = x0 + v * dt_s * math.cos(th)
                y = y0 + v * dt_s * math.sin(th)
            ths[a] = wrap_angle(th1)
            ws[a] = w
            if v > 0 and not self._may_move(a, x, y):
                self.bumps[a] += 1
                vs[a] = 0.0
                continue
            vs[a] = v
            self._pos[a] = [x, y]
            self._check_done(a, x, y)
        self.v[:] = vs
        self.omega[:] = ws
        self.heading[:] = ths
        self.xy = np.array(self._pos, dtype=float)
        self._account(old, dt_s)

    def bounded_velocities(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(n,) v [m/s] and ω [rad/s] the controller and the limits choose for this step for
        every agent at once, from the current state (0 for a stopped agent), for a physics
        engine to carry out; it then sets the state and calls :meth:`finish_step`."""
        self._pos = self.xy.tolist()
        n = len(self.xy)
        v, w = np.zeros(n), np.zeros(n)
        vs, ws, ths = self.v.tolist(), self.omega.tolist(), self.heading.tolist()
        for a in range(n):
            if not self.stopped[a]:
                v[a], w[a] = self._bounded(a, dt_s, vs[a], ws[a], ths[a])
        return v, w

    def finish_step(self, old: np.ndarray, dt_s: float) -> None:
        """After an outside engine moved the agents from ``old`` (n, 2) [m] and set ``xy``,
        ``heading``, ``v`` and ``omega``: paths reached, distance and odometry."""
        for a, (x, y) in enumerate(self.xy.tolist()):
            self._check_done(a, x, y)
        self._account(old, dt_s)

    def _bounded(self, a: int, dt_s: float, v0: float, w0: float, th: float) -> tuple[float, float]:
        """Agent ``a``'s wanted velocities bounded by the speed and acceleration limits."""
        lim = self.limits
        dv, dw = lim.max_accel_mps2 * dt_s, lim.max_turn_accel_rps2 * dt_s
        v_want, w_want = self._wanted(a, dt_s, v0, th)
        v = min(max(v_want, v0 - dv, 0.0), v0 + dv, lim.max_speed_mps)
        w = min(max(w_want, w0 - dw, -lim.max_turn_rate_rps), w0 + dw, lim.max_turn_rate_rps)
        return v, w

    def _check_done(self, a: int, x: float, y: float) -> None:
        p = self.followers[a]
        if p is not None and not p.done:
            ex, ey = p.pts[-1]
            if math.hypot(x - ex, y - ey) <= self.limits.goal_tolerance_m:
                p.done = True

    def _account(self, old: np.ndarray, dt_s: float) -> None:
        step = np.hypot(*(self.xy - old).T)
        self.distance_m += step
        self._odometry(step, dt_s)

    def _may_move(self, a: int, x: float, y: float) -> bool:
        """The final test of a move: free on the inflated grid, and not closing in on an
        agent inside the separation distance."""
        if not self._free(x, y):
            return False
        sep = self.min_separation_m
        x0, y0 = self._pos[a]
        for b, (bx, by) in enumerate(self._pos):
            if b == a:
                continue
            d_new = math.hypot(bx - x, by - y)
            if d_new < sep and d_new < math.hypot(bx - x0, by - y0) - 1e-9:
                return False
        return True

    def _wanted(self, a: int, dt_s: float, v0: float, th: float) -> tuple[float, float]:
        """(v*, ω*) of agent ``a`` (speed ``v0``, heading ``th``) from its velocity command or
        path, after stopping short."""
        lim = self.limits
        x, y = self._pos[a]
        u = self.velocity.get(a)
        p = self.followers[a]
        if u is not None:
            ux, uy = float(u[0]), float(u[1])
            speed = min(math.hypot(ux, uy), lim.max_speed_mps)
            if speed < 1e-9:
                return 0.0, 0.0
            alpha = wrap_angle(math.atan2(uy, ux) - th)
            w_want = HEADING_GAIN_PER_S * alpha
            v_want = 0.0 if abs(alpha) > TURN_IN_PLACE_RAD else speed * math.cos(alpha)
        elif p is not None and not p.done:
            s = p.project(x, y)
            px, py = p.point_at(s)
            left = p.length_m - s + math.hypot(px - x, py - y)  # path left [m]
            gx, gy = p.point_at(s + lim.lookahead_m)
            dist = math.hypot(gx - x, gy - y)
            if dist < 1e-6:
                p.done = True
                return 0.0, 0.0
            alpha = wrap_angle(math.atan2(gy - y, gx - x) - th)
            if abs(alpha) > TURN_IN_PLACE_RAD:
                v_want, w_want = 0.0, HEADING_GAIN_PER_S * alpha
            else:
                hx, hy = p.point_at(s + 2.0 * lim.lookahead_m)
                alpha2 = wrap_angle(math.atan2(hy - y, hx - x) - th)
                kappa = 2.0 * math.sin(alpha) / dist
                v_want = lim.max_speed_mps * max(MIN_SPEED_SHARE, math.cos(alpha2))
                if abs(kappa) > 1e-9:
                    v_want = min(v_want, lim.max_turn_rate_rps / abs(kappa))
                v_want = min(v_want, math.sqrt(2.0 * lim.max_accel_mps2 * left) + 0.02)
                # ω follows the arc at the speed the robot will actually have this step.
                w_want = min(v_want, v0 + lim.max_accel_mps2 * dt_s) * kappa
        else:
            return 0.0, 0.0
        if v_want > 0:
            blocked = self._blocked_ahead(a, dt_s, v0, th)
            if blocked:
                v_want = 0.0
                if blocked == 2:
                    w_want = -0.5 * lim.max_turn_rate_rps  # yield to the right
                if p is not None and u is None:
                    p.blocked += 1
                    if p.blocked >= BLOCKED_STEPS and v0 == 0.0:
                        self.followers[a] = None  # the method plans again from here
            elif p is not None:
                p.blocked = 0
        return v_want, w_want

    def _blocked_ahead(self, a: int, dt_s: float, v0: float, th: float) -> int:
        """0: the way ahead is clear; 1: an obstacle within stopping distance; 2: an agent
        ahead that the stopping point would come within ``min_separation_m`` of."""
        lim = self.limits
        v = max(v0, lim.max_accel_mps2 * dt_s)
        reach = v * v / (2.0 * lim.max_accel_mps2) + v * dt_s + STOP_MARGIN_M
        c, s = math.cos(th), math.sin(th)
        x, y = self._pos[a]
        for k in range(1, PROBES + 1):
            d = reach * k / PROBES
            if not self._free(x + d * c, y + d * s):
                return 1
        sep = self.min_separation_m
        ex, ey = x + reach * c, y + reach * s
        for b, (bx, by) in enumerate(self._pos):
            if b != a and (bx - x) * c + (by - y) * s > 0 and math.hypot(bx - ex, by - ey) < sep:
                return 2
        return 0

    def _odometry(self, step_m: np.ndarray, dt_s: float) -> None:
        """Drift the localisation error by the distance travelled; reset it at a fix."""
        n = len(self.xy)
        xi = self.rng.normal(size=(n, 2))  # drawn every step: the stream never shifts
        self.error += xi * (self.drift * np.sqrt(step_m))[:, None]
        self._since_fix_s += dt_s
        if self._since_fix_s >= self.correction_period_s - 1e-9:
            self._since_fix_s = 0.0
            self.error = self.rng.normal(0.0, self.loc_sigma_m, size=(n, 2))
