"""Target motion models: points moving at most at s_o, in ways unknown to the agents.

All models share one interface, :class:`TargetMotion`: ``reset`` places the targets and ``step``
advances the active ones by one time step; a cleared target is deactivated and stays where it
was. Each target draws from its own random stream, so clearing one never changes another's path.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from searchtrack.errors import ConfigError, FileFormatError
from searchtrack.registry import Registry
from searchtrack.world.planner import GridPlanner


class PathFollower:
    """Moves a point along a polyline by a given distance per step (scalar bookkeeping)."""

    __slots__ = ("_pts", "done", "path", "pos", "seg")

    def __init__(self, path: np.ndarray) -> None:
        self.path = np.asarray(path, dtype=float)
        self._pts: list[list[float]] = self.path.tolist()  # scalar access without numpy
        self.seg = 0
        self.pos = self.path[0].copy()
        self.done = len(self.path) < 2

    def advance(self, distance: float) -> np.ndarray:
        """Move up to ``distance`` [m] along the path; returns the new position."""
        if self.done or not distance > 1e-12:
            return self.pos
        pts, seg, last = self._pts, self.seg, len(self._pts) - 1
        x, y = self.pos.tolist()
        while distance > 1e-12 and seg < last:
            ex, ey = pts[seg + 1]
            dx, dy = ex - x, ey - y
            left = (dx * dx + dy * dy) ** 0.5
            if left <= distance:
                x, y = ex, ey
                distance -= left
                seg += 1
            else:
                f = distance / left
                x += f * dx
                y += f * dy
                distance = 0.0
        self.seg, self.done = seg, seg >= last
        self.pos[0], self.pos[1] = x, y
        return self.pos

    def remaining(self) -> np.ndarray:
        """The rest of the path from the current position (K, 2)."""
        return np.vstack([self.pos[None], self.path[self.seg + 1 :]])


class TargetMotion(ABC):
    """Batched motion of all targets. ``positions`` is (M, 2) [m]; ``active`` is (M,) bool."""

    positions: np.ndarray
    active: np.ndarray

    @abstractmethod
    def reset(self, start: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Place targets at ``start`` (M, 2); ``rngs`` holds one generator per target."""

    @abstractmethod
    def step(self, dt_s: float) -> None:
        """Advance the active targets by ``dt_s`` seconds."""

    def deactivate(self, index: int) -> None:
        """Stop target ``index`` (it was cleared)."""
        self.active[index] = False


class StationaryMotion(TargetMotion):
    """Targets that never move."""

    def reset(self, start: np.ndarray, rngs: list[np.random.Generator]) -> None:
        self.positions = np.array(start, dtype=float)
        self.active = np.ones(len(start), dtype=bool)

    def step(self, dt_s: float) -> None:
        return None


class RandomWaypointMotion(TargetMotion):
    """The paper's motion: go to a random reachable free waypoint along the shortest path at
    ``speed_mps``, then pick the next one.

    Args:
        planner: grid planner of the map (waypoints are drawn in its largest free component).
        speed_mps: target speed s_o [m/s].
    """

    def __init__(self, planner: GridPlanner, speed_mps: float) -> None:
        self.planner = planner
        self.speed_mps = float(speed_mps)

    def reset(self, start: np.ndarray, rngs: list[np.random.Generator]) -> None:
        self.positions = np.array(start, dtype=float)
        self.active = np.ones(len(start), dtype=bool)
        self.rngs = rngs
        self.followers = [self._new_leg(i) for i in range(len(start))]

    def _new_leg(self, i: int) -> PathFollower:
        nodes = self.planner.main_nodes
        here = self.positions[i]
        for _ in range(20):
            goal = self.planner.node_xy[nodes[self.rngs[i].integers(nodes.size)]]
            path = self.planner.shortest_path(here, goal)
            if len(path) >= 2:
                return PathFollower(path)
        return PathFollower(np.array([here, here]))

    def step(self, dt_s: float) -> None:
        step_m = self.speed_mps * dt_s
        for i in np.flatnonzero(self.active):
            follower = self.followers[i]
            if follower.done:
                follower = self.followers[i] = self._new_leg(int(i))
            self.positions[i] = follower.advance(step_m)


class ReplayMotion(TargetMotion):
    """Targets that follow recorded trajectories, fitted into the map's free space.

    Each trajectory is resampled to the simulation step at the recorded speed, scaled so that
    its largest speed is at most ``speed_mps``, and placed with its first point at the target's
    start position; points that would leave the free space are snapped onto the nearest free cell.
    When a recording ends, the target stays at its last point.

    Args:
        planner: grid planner (for snapping to free space).
        trajectories: list of (T_i, 3) arrays of (t [s], x [m], y [m]).
        speed_mps: speed cap s_o [m/s].
        dt_s: simulation step [s].
    """

    def __init__(
        self, planner: GridPlanner, trajectories: list[np.ndarray], speed_mps: float, dt_s: float
    ) -> None:
        if not trajectories:
            raise ConfigError("replay motion needs at least one trajectory")
        self.planner = planner
        self.tracks = [np.asarray(t, dtype=float) for t in trajectories]
        self.speed_mps = float(speed_mps)
        self.dt_s = float(dt_s)

    def reset(self, start: np.ndarray, rngs: list[np.random.Generator]) -> None:
        self.positions = np.array(start, dtype=float)
        self.active = np.ones(len(start), dtype=bool)
        self.step_index = 0
        self.paths = []
        for i in range(len(start)):
            track = self.tracks[int(rngs[i].integers(len(self.tracks)))]
            self.paths.append(self._fit(track, self.positions[i]))

    def _fit(self, track: np.ndarray, start: np.ndarray) -> np.ndarray:
        t, xy = track[:, 0] - track[0, 0], track[:, 1:3]
        times = np.arange(0.0, t[-1] + 1e-9, self.dt_s)
        res = np.stack([np.interp(times, t, xy[:, 0]), np.interp(times, t, xy[:, 1])], axis=1)
        speeds = np.hypot(*np.diff(res, axis=0).T) / self.dt_s if len(res) > 1 else np.zeros(1)
        top = float(speeds.max()) if speeds.size else 0.0
        scale = min(1.0, self.speed_mps / top) if top > 0 else 1.0
        path = start + (res - res[0]) * scale
        free = self.planner.is_free(path)
        if not free.all():
            snapped = self.planner.node_xy[self.planner.node_at(path[~free])]
            path[~free] = snapped
        return path

    def step(self, dt_s: float) -> None:
        self.step_index += 1
        for i in np.flatnonzero(self.active):
            path = self.paths[i]
            self.positions[i] = path[min(self.step_index, len(path) - 1)]


class StreetWalkerMotion(RandomWaypointMotion):
    """Walkers that keep their direction: each leg goes to a waypoint 8–25 m away within ±60°
    of the way the target was heading, along the shortest path; only when no such waypoint is
    reachable does it pick one anywhere (a dead end, where it turns back).

    On a city map this walks down streets and turns where a street turns or at a crossing,
    instead of the random waypoint model's to-and-fro across the whole map.
    """

    #: Distances of the next waypoint [m] and the half-angle of the cone ahead [rad].
    LEG_M = (8.0, 25.0)
    CONE_RAD = np.pi / 3

    def reset(self, start: np.ndarray, rngs: list[np.random.Generator]) -> None:
        self.heading = np.full(len(start), np.nan)
        self._xy = self.planner.node_xy[self.planner.main_nodes]
        super().reset(start, rngs)

    def _new_leg(self, i: int) -> PathFollower:
        here = self.positions[i]
        d = self._xy - here
        dist = np.hypot(d[:, 0], d[:, 1])
        near = (dist >= self.LEG_M[0]) & (dist <= self.LEG_M[1])
        if np.isfinite(self.heading[i]):
            off = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - self.heading[i])))
            near &= np.abs(off) <= self.CONE_RAD
        rng = self.rngs[i]
        for pool in (np.flatnonzero(near), np.arange(len(self._xy))):
            for _ in range(10 if pool.size else 0):
                goal = self._xy[pool[rng.integers(pool.size)]]
                path = self.planner.shortest_path(here, goal)
                if len(path) >= 2:
                    tail = path[-1] - path[max(0, len(path) - 6)]
                    self.heading[i] = np.arctan2(tail[1], tail[0])
                    return PathFollower(path)
        return PathFollower(np.array([here, here]))


class PedestrianMotion(TargetMotion):
    """Targets that walk like people: recorded pedestrian walks chained one after another.

    The walks are ETH/UCY tracks (by default the ``hotel`` scene, which no shipped predictor is
    trained on) of at least 6 s in which the person moves. Each walk is slowed down in time so
    that its mean speed is ``speed_mps`` (its shape stays at the real scale: a turn a person
    took over 3 m is taken over 3 m, only more slowly), capped so that its fastest second
    stays under 1.5 ``speed_mps`` and its fastest step under 1.9 ``speed_mps``; it is rotated
    to continue the target's heading (± 30°, more when that way is blocked) and starts where
    the target is. A walk ends at its last
    point or before the first point that is not free space, and the next one begins there.

    Args:
        planner: grid planner (free-space tests).
        tracks: (T_i, 2) walks sampled every ``track_dt_s`` [m].
        speed_mps: mean target speed s_o [m/s].
        dt_s: simulation step [s].
        track_dt_s: sampling period of ``tracks`` [s].
    """

    MIN_WALK_S = 6.0
    MIN_SPEED_MPS = 0.3  # a recorded walk's mean speed at least this (people standing: out)

    def __init__(
        self,
        planner: GridPlanner,
        tracks: list[np.ndarray],
        speed_mps: float,
        dt_s: float,
        track_dt_s: float,
    ) -> None:
        keep = []
        for tr in tracks:
            tr = np.asarray(tr, dtype=float)
            if len(tr) * track_dt_s < self.MIN_WALK_S:
                continue
            step = np.hypot(*np.diff(tr, axis=0).T)
            if step.mean() / track_dt_s >= self.MIN_SPEED_MPS:
                keep.append(tr)
        if not keep:
            raise ConfigError("pedestrian motion: no recorded walk is long and fast enough")
        self.planner = planner
        self.walks = keep
        self.speed_mps = float(speed_mps)
        self.dt_s = float(dt_s)
        self.track_dt_s = float(track_dt_s)
        self._slowed_walks: dict[int, np.ndarray] = {}  # walk index -> slowed, resampled walk

    def reset(self, start: np.ndarray, rngs: list[np.random.Generator]) -> None:
        self.positions = np.array(start, dtype=float)
        self.active = np.ones(len(start), dtype=bool)
        self.rngs = rngs
        self.heading = np.array([r.uniform(-np.pi, np.pi) for r in rngs])
        self.paths = [self._new_walk(i) for i in range(len(start))]
        self.cursor = np.zeros(len(start), dtype=np.int64)

    def _slowed(self, k: int) -> np.ndarray:
        """Walk ``k`` resampled at the simulation step, slowed to the mean speed s_o (made once
        per walk: it depends only on the recording and the speed)."""
        done = self._slowed_walks.get(k)
        if done is not None:
            return done
        walk = self.walks[k]
        step = np.hypot(*np.diff(walk, axis=0).T) / self.track_dt_s
        per_s = max(1, round(1.0 / self.track_dt_s))
        fastest = max(float(np.convolve(step, np.ones(per_s) / per_s, "valid").max()), 1e-9)
        rate = min(
            self.speed_mps / step.mean(),
            1.5 * self.speed_mps / fastest,
            1.9 * self.speed_mps / max(float(step.max()), 1e-9),
        )
        t_rec = np.arange(len(walk)) * self.track_dt_s
        t_new = np.arange(0.0, t_rec[-1] / rate, self.dt_s) * rate
        out = np.stack([np.interp(t_new, t_rec, walk[:, d]) for d in range(2)], axis=1)
        self._slowed_walks[k] = out
        return out

    def _new_walk(self, i: int) -> np.ndarray:
        rng, here = self.rngs[i], self.positions[i]
        for attempt in range(24):
            walk = self._slowed(int(rng.integers(len(self.walks))))
            rel = walk - walk[0]
            lead = rel[min(len(rel) - 1, max(1, round(1.0 / self.dt_s)))]
            spread = np.pi / 6 if attempt < 8 else np.pi
            turn = self.heading[i] + rng.uniform(-spread, spread) - np.arctan2(lead[1], lead[0])
            c, s = np.cos(turn), np.sin(turn)
            path = here + rel @ np.array([[c, s], [-s, c]])
            free = self.planner.is_free(path)
            stop = int(np.argmin(free)) if not free.all() else len(path)
            if stop * self.dt_s >= 2.0:  # at least 2 s of it can be walked
                return path[:stop]
        return np.array([here])

    def step(self, dt_s: float) -> None:
        for i in np.flatnonzero(self.active):
            self.cursor[i] += 1
            if self.cursor[i] >= len(self.paths[i]):
                path = self.paths[i]
                if len(path) >= 2:
                    d = path[-1] - path[max(0, len(path) - 6)]
                    if np.hypot(*d) > 1e-9:
                        self.heading[i] = np.arctan2(d[1], d[0])
                self.paths[i] = self._new_walk(int(i))
                self.cursor[i] = min(1, len(self.paths[i]) - 1)
            self.positions[i] = self.paths[i][self.cursor[i]]


def load_trajectories(path: str | Path) -> list[np.ndarray]:
    """Read recorded trajectories for replay: ``.npz`` (arrays of (T, 3) t, x, y) or ``.csv``
    with columns ``id, t, x, y`` (header optional)."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: no such trajectory file")
    if path.suffix == ".npz":
        tracks = _npz_tracks(path)
    elif path.suffix == ".csv":
        import warnings

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # an empty file: refused below, in one line
                raw = np.genfromtxt(path, delimiter=",", names=None, comments="#")
        except ValueError as exc:
            why = " ".join(str(exc).split())  # numpy's message spans lines
            raise ConfigError(f"{path}: cannot parse trajectories ({why})") from None
        if raw.ndim != 2 or raw.shape[1] != 4:
            raise ConfigError(f"{path}: expected 4 columns id, t, x, y")
        raw = raw[~np.isnan(raw).any(axis=1)]
        tracks = [raw[raw[:, 0] == k][:, 1:] for k in np.unique(raw[:, 0])]
    else:
        raise ConfigError(f"{path}: trajectories must be .npz or .csv")
    if not tracks:
        raise FileFormatError(f"{path}: holds no trajectories")
    for k, tr in enumerate(tracks):
        if tr.ndim != 2 or tr.shape[1] != 3 or len(tr) < 2 or np.any(np.diff(tr[:, 0]) <= 0):
            raise ConfigError(
                f"{path}: trajectory {k} must be (T>=2, 3) rows of increasing t, x, y"
            )
        if not np.isfinite(tr).all():
            raise FileFormatError(f"{path}: trajectory {k} holds values that are not finite")
    return tracks


def _npz_tracks(path: Path) -> list[np.ndarray]:
    """The arrays of a replay ``.npz`` as float tracks (pickled objects refused)."""
    import zipfile

    try:
        with open(path, "rb") as fh:
            is_zip = fh.read(2) == b"PK"  # every .npz is a zip archive
        data = np.load(path, allow_pickle=False) if is_zip else None
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise FileFormatError(f"{path}: not a trajectory file (not an .npz archive)")
        with data:
            arrays = [data[k] for k in data.files]
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise FileFormatError(f"{path}: not a trajectory file ({exc})") from None
    for k, a in enumerate(arrays):
        if a.dtype.kind not in "fiu":
            raise FileFormatError(f"{path}: trajectory {k} holds {a.dtype} values, not numbers")
    return [np.asarray(a, dtype=float) for a in arrays]


#: A motion-model factory: (planner, target spec, dt_s) -> a fresh :class:`TargetMotion`.
MotionFactory = Callable[[GridPlanner, Any, float], TargetMotion]

MOTIONS: Registry[MotionFactory] = Registry("motion model")
#: Decorator adding a motion-model factory under a name (``targets.motion``); the factory gets
#: the planner, the scenario's ``targets`` section and dt [s].
register_motion = MOTIONS.register
#: Registered target motion models.
motion_names = MOTIONS.names


def make_motion(name: str, planner: GridPlanner, spec: Any, dt_s: float) -> TargetMotion:
    """Build motion model ``name`` (an unknown name is a :class:`ConfigError`)."""
    return MOTIONS.get(name)(planner, spec, dt_s)


@register_motion("random_waypoint")
def _random_waypoint(planner: GridPlanner, spec: Any, dt_s: float) -> TargetMotion:
    return RandomWaypointMotion(planner, spec.speed_mps)


@register_motion("stationary")
def _stationary(planner: GridPlanner, spec: Any, dt_s: float) -> TargetMotion:
    return StationaryMotion()


@register_motion("street_walker")
def _street_walker(planner: GridPlanner, spec: Any, dt_s: float) -> TargetMotion:
    return StreetWalkerMotion(planner, spec.speed_mps)


@register_motion("pedestrians")
def _pedestrians(planner: GridPlanner, spec: Any, dt_s: float) -> TargetMotion:
    from searchtrack.prediction.base import DT_S
    from searchtrack.prediction.datasets import load_tracks

    return PedestrianMotion(planner, load_tracks("hotel"), spec.speed_mps, dt_s, DT_S)


@register_motion("replay")
def _replay(planner: GridPlanner, spec: Any, dt_s: float) -> TargetMotion:
    if spec.replay_file is None:
        raise ConfigError("motion = 'replay' needs targets.replay_file")
    return ReplayMotion(planner, load_trajectories(spec.replay_file), spec.speed_mps, dt_s)
