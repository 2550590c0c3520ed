"""Agent kinematics (SPEC 5): holonomic point robots at speed ≤ s_a, following waypoint paths
or per-step velocity commands, never stepping into an obstacle, keeping apart from each other."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from functools import cache
from typing import Any

import numpy as np
from numba import njit

from searchtrack.targets.motion import PathFollower
from searchtrack.world.planner import GridPlanner


def joined_path(planner: GridPlanner, a: int, here: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Agent ``a``'s commanded ``path`` (K, 2) [m], made to start at its true position ``here``.

    A path starts where the agent believes it is; it is joined from where the agent really is,
    straight to its second point when that segment is clear, else through the believed start.

    Raises:
        ValueError: the path is not a non-empty (K, 2) array.
    """
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) == 0:
        raise ValueError(f"agent {a} got a malformed path {path.shape}")
    start = here[None]
    if len(path) > 1 and planner.segment_free(start, path[1:2])[0]:
        return np.vstack([start, path[1:]])
    return np.vstack([start, path])


@njit(cache=True)
def _any_closer(xy: np.ndarray, sep: float) -> bool:
    """Whether two of the points (n, 2) lie closer than ``sep`` [m]."""
    n = xy.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            if math.hypot(xy[i, 0] - xy[j, 0], xy[i, 1] - xy[j, 1]) < sep:
                return True
    return False


#: Sidesteps tried in turn by a move that closes in on a too-near agent: (cos, sin) of the
#: move turned by ±60° and ±120°.
_SIDESTEPS = [
    (float(np.cos(angle)), float(np.sin(angle)))
    for angle in (np.pi / 3, -np.pi / 3, 2 * np.pi / 3, -2 * np.pi / 3)
]


@cache
def _others(n: int) -> tuple[np.ndarray, ...]:
    """For each of ``n`` agents, the indices of the other agents (in order)."""
    rest = tuple(np.delete(np.arange(n), a) for a in range(n))
    for r in rest:
        r.setflags(write=False)
    return rest


class CommandedTeam(ABC):
    """What the motion models share: the commands a step hands them (paths to follow,
    one-step velocities, stops) and broken-down agents. A model makes the follower of a path
    (:meth:`_follower`); ``followers[a]`` is agent ``a``'s, or None."""

    planner: GridPlanner
    xy: np.ndarray
    followers: list[Any]
    velocity: dict[int, np.ndarray]
    stopped: np.ndarray

    @abstractmethod
    def _follower(self, path: np.ndarray) -> Any:
        """The follower of a path already joined to the agent's true position."""

    def path_done(self) -> np.ndarray:
        """(n,) bool: the agent has no path left to follow."""
        return np.array([f is None or f.done for f in self.followers])

    def command(
        self,
        paths: dict[int, np.ndarray],
        velocities: dict[int, np.ndarray],
        stop: set[int],
    ) -> None:
        """Take this step's commands: ``stop`` drops paths, ``paths`` replace paths (joined
        from where each agent really is), ``velocities`` hold for this step only."""
        for a in stop:
            self.followers[a] = None
        for a, path in paths.items():
            self.followers[a] = self._follower(joined_path(self.planner, a, self.xy[a], path))
        self.velocity = {a: np.asarray(v, dtype=float) for a, v in velocities.items()}

    def stop_agent(self, a: int) -> None:
        """Agent ``a`` breaks down: it drops its path and never moves again."""
        self.stopped[a] = True
        self.followers[a] = None
        self.velocity.pop(a, None)


class Kinematics(CommandedTeam):
    """The true motion of the team: positions, paths being followed, distance travelled.

    Args:
        planner: the planner of the map (free-space tests).
        start: (n, 2) true start positions [m].
        speed_mps: s_a [m/s].
        min_separation_m: agents keep at least this far apart [m].
    """

    def __init__(
        self, planner: GridPlanner, start: np.ndarray, speed_mps: float, min_separation_m: float
    ) -> None:
        self.planner = planner
        self.xy = np.array(start, dtype=float)
        self.speed_mps = float(speed_mps)
        self.min_separation_m = float(min_separation_m)
        n = len(self.xy)
        self.followers: list[PathFollower | None] = [None] * n
        self.velocity: dict[int, np.ndarray] = {}
        self.distance_m = np.zeros(n)
        self.stopped = np.zeros(n, dtype=bool)  # broken down: never moves again

    def _follower(self, path: np.ndarray) -> PathFollower:
        return PathFollower(path)

    def move(self, dt_s: float) -> None:
        """Advance every agent one step along its velocity command or path."""
        speed = self.speed_mps
        step_m = speed * dt_s
        old = self.xy
        cand = old.copy()
        saved: dict[int, tuple[int, bool]] = {}  # followers advanced: their seg and done before
        stopped, velocity, followers = self.stopped.tolist(), self.velocity, self.followers
        for a in range(len(old)):
            if stopped[a]:
                continue
            v = velocity.get(a)
            if v is not None:
                norm = float(np.hypot(*v))
                if norm > speed:
                    v = v * (speed / norm)
                cand[a] = old[a] + v * dt_s
                continue
            f = followers[a]
            if f is not None and not f.done:
                saved[a] = (f.seg, f.done)
                cand[a] = f.advance(step_m)
        moved = np.flatnonzero((cand != old).any(axis=1))
        if moved.size == 0:
            return
        # Every move must land in free space. Paths are planned free, but from the agent's
        # estimated pose; a step that would still end in an obstacle is not taken, and the path
        # is dropped so that the method plans again from where the agent really is.
        free = self._steps_free(old[moved], cand[moved])
        for who, ok in zip(moved.tolist(), free, strict=True):
            if not ok:
                cand[who] = old[who]
                if who in saved:
                    del saved[who]
                    self.followers[who] = None
        final = self._separate(old, cand)
        # A path goes on from where its agent is, toward its next point, not from where the
        # path had got to (which the next step would reach in one jump however far off that
        # is): for an agent held back or sidestepped, and one moved by a velocity command.
        for a, (seg, done) in saved.items():
            if final[a, 0] != cand[a, 0] or final[a, 1] != cand[a, 1]:
                f = self.followers[a]
                assert f is not None
                f.seg, f.done, f.pos = seg, done, final[a].copy()
        for a in velocity:
            f = self.followers[a]
            if f is not None:
                f.pos = final[a].copy()
        self.distance_m += np.hypot(*(final - old).T)
        self.xy = final

    def _steps_free(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Which steps (N, 2) → (N, 2) may be taken: each lands in free space and, when it is
        as long as a map cell, does not cross an obstacle on the way (such a step could jump
        a thin wall with both ends free; shorter ones, the default 0.08 m among them, cannot)."""
        free = self.planner.is_free(end)
        long = free & (np.hypot(*(end - start).T) >= self.planner.map.resolution_m)
        if long.any():
            free[long] = self.planner.segment_free(start[long], end[long])
        return free

    def _separate(self, old: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """Keep agents ``min_separation_m`` apart: a move that closes in on another agent
        inside that distance is replaced by a sidestep, or cancelled."""
        sep = self.min_separation_m
        n = len(old)
        if n < 2 or sep <= 0:
            return cand
        if not _any_closer(cand, sep):
            return cand
        final = cand.copy()
        for a, rest in enumerate(_others(n)):
            others = final[rest]
            d_after = np.hypot(*(others - final[a]).T)
            if d_after.min() >= sep:
                continue
            d_before = np.hypot(*(others - old[a]).T)
            if ((d_after >= sep) | (d_after >= d_before - 1e-9)).all():
                continue  # not closing in on anyone it is too near
            move = cand[a] - old[a]
            final[a] = old[a]
            for c, s in _SIDESTEPS:
                trial = old[a] + np.array([c * move[0] - s * move[1], s * move[0] + c * move[1]])
                d_t = np.hypot(*(others - trial).T)
                ok = ((d_t >= sep) | (d_t >= d_before - 1e-9)).all()
                if ok and self._steps_free(old[a][None], trial[None])[0]:
                    final[a] = trial
                    break
        return final
