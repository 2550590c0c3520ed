"""Small shared pieces for evaluating search goals and closing in on targets (SPEC 8, 10).

Used by the baselines (and available to any method):

- :func:`is_frontier` — the frontier test of a few cells, reading only them and their
  neighbours (SPEC 8: known cell, p < 0.5 − u, with an unknown 8-neighbour, |p − 0.5| ≤ u);
- :func:`frontier_goals` — the goal cells of the frontier clusters of a belief;
- :class:`ExploreEvaluator` — J_explore (:func:`~searchtrack.planning.information.explore_gains`)
  of road-map paths to goal cells, sampled every ``spacing_m`` up to a look-ahead, on a belief
  given as its stored arrays (:class:`BeliefArrays`); and the *expected* belief after an agent
  has followed a path (:meth:`ExploreEvaluator.assume_seen`), for team-level greedy assignment
  where a goal is worth only what earlier assignments leave of it;
- :func:`approach_velocity` — the velocity that heads straight for a point at full speed and stops
  ``standoff_m`` short of it, or None when the straight line is blocked;
- :func:`path_toward` — the grid path to a point when the straight line is blocked;
- :func:`pick_track` and :func:`lead_point` — which own track to follow, and where to aim.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, TypeVar

import numpy as np

from searchtrack.belief.kernels import frontier_flags, frontier_support
from searchtrack.belief.search_grid import BeliefArrays, detection_increments, logit, relaxed
from searchtrack.planning.frontiers import frontier_clusters, frontier_mask
from searchtrack.planning.information import (
    candidates_touching,
    cells_seen,
    explore_gains,
    path_samples,
)
from searchtrack.planning.trajectories import heading_velocity
from searchtrack.sensing.sensor import TeamParams
from searchtrack.world.dijkstra import KeptSearches
from searchtrack.world.planner import CellGraph, GridPlanner
from searchtrack.world.visibility import BeliefGeometry


class TrackLike(Protocol):
    """A track as methods see it (e.g. :class:`~searchtrack.methods.base.Track`)."""

    @property
    def label(self) -> int: ...

    @property
    def x(self) -> np.ndarray:
        """State (x, y, vx, vy)."""
        ...

    @property
    def position(self) -> np.ndarray: ...

    @property
    def trace(self) -> float: ...


class SupportsSearchAt(Protocol):
    """A belief that can be read at a few cells (e.g. a method's ``BeliefView``)."""

    t: float

    def search_at(self, cells: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Search probabilities of ``cells`` at ``times``."""
        ...


def is_frontier(
    belief: SupportsSearchAt, cells: np.ndarray, neighbours: np.ndarray, unknown_threshold: float
) -> np.ndarray:
    """Frontier test of ``cells`` (bool, len(cells)) at the belief's time; ``neighbours`` is the
    geometry's (n_cells, 8) neighbour table (−1: none)."""
    cells = np.asarray(cells, dtype=np.int64)
    need = frontier_support(cells, neighbours)
    p = np.full(neighbours.shape[0] + 1, np.nan)  # index −1 (no neighbour) reads NaN
    p[need] = belief.search_at(need, np.full(need.size, belief.t))
    return frontier_flags(p, cells, neighbours, unknown_threshold)


def frontier_goals(
    p: np.ndarray,
    geometry: BeliefGeometry,
    unknown_threshold: float,
    max_extent_m: float | None = None,
) -> np.ndarray:
    """Goal cells (int64) of the frontier clusters of belief ``p`` (n_cells,), in cluster order;
    with ``max_extent_m``, clusters are cut into tiles that big (several goals along a long
    frontier, see :func:`~searchtrack.planning.frontiers.frontier_clusters`)."""
    mask = frontier_mask(p, geometry.neighbours, unknown_threshold)
    clusters = frontier_clusters(mask, geometry, max_extent_m)
    return np.array([c.goal for c in clusters], dtype=np.int64)


@dataclass(frozen=True)
class GoalPaths:
    """Road-map paths from one agent to the goals it can reach, and their J_explore.

    Attributes:
        index: (G,) positions of the reachable goals in the goals passed in.
        goals: (G,) their cells.
        explore: (G,) J_explore along each path within the look-ahead [nats].
        travel_s: (G,) travel time of each whole path [s].
        cells, times, ptr: the path samples (cells seen from, visit times), grouped by ``ptr``.
    """

    index: np.ndarray
    goals: np.ndarray
    explore: np.ndarray
    travel_s: np.ndarray
    cells: np.ndarray
    times: np.ndarray
    ptr: np.ndarray
    pose: np.ndarray
    pred: np.ndarray
    graph: CellGraph

    def path(self, i: int) -> np.ndarray:
        """Waypoints (K, 2) of the path to ``goals[i]``."""
        return self.graph.path(self.pose, self.pred, int(self.goals[i]))

    def samples(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """The (cells, times) sampled along the path to ``goals[i]``."""
        lo, hi = self.ptr[i], self.ptr[i + 1]
        return self.cells[lo:hi], self.times[lo:hi]


class ExploreEvaluator:
    """J_explore of candidate paths for each agent of a team (SPEC 8; paper Eq. 6).

    Args:
        geometry: the belief grid and its footprints.
        graph: the belief-cell road map.
        team: the team's parameters (ranges, miss probabilities, β, speed).
        clamp: the belief's clamp bounds.
        lookahead_s: paths are evaluated this far ahead [s].
        spacing_m: sensor footprints are taken this far apart along a path [m].
    """

    def __init__(
        self,
        geometry: BeliefGeometry,
        graph: CellGraph,
        team: TeamParams,
        clamp: tuple[float, float],
        lookahead_s: float = 60.0,
        spacing_m: float = 1.5,
    ) -> None:
        self.geometry, self.graph, self.team = geometry, graph, team
        self.clamp = (float(clamp[0]), float(clamp[1]))
        self.lookahead_s, self.spacing_m = float(lookahead_s), float(spacing_m)
        self.cut = geometry.range_cuts(team.range_m)
        self._stamp = np.zeros(geometry.n_cells, dtype=np.int64)
        self._epoch = 0
        self._miss_inc, _ = detection_increments(team.miss_prob, team.false_positive_prob)
        self._kept: KeptSearches | None = None  # this evaluator's own, made when first asked

    def gains(
        self,
        agent: int,
        belief: BeliefArrays,
        cells: np.ndarray,
        times: np.ndarray,
        ptr: np.ndarray,
    ) -> np.ndarray:
        """J_explore [nats] of candidates given as samples (cell, time) grouped by ``ptr``."""
        gains, self._epoch = explore_gains(
            self.geometry.fp_ptr,
            self.geometry.fp_cells,
            self.cut[agent],
            np.asarray(cells, dtype=np.int64),
            np.asarray(times, dtype=float),
            np.asarray(ptr, dtype=np.int64),
            belief.p_last,
            belief.t_last,
            belief.rate_per_s,
            belief.freeze_t,
            float(self.team.miss_prob[agent]),
            float(self.team.false_positive_prob),
            self.clamp[0],
            self.clamp[1],
            self._stamp,
            self._epoch,
        )
        return gains

    def paths(
        self,
        agent: int,
        belief: BeliefArrays,
        pose: np.ndarray,
        goals: np.ndarray,
        t: float,
        limit_m: float = np.inf,
        reuse: bool = False,
    ) -> GoalPaths | None:
        """Shortest road-map paths from ``pose`` to ``goals`` and their J_explore.

        Goals farther than ``limit_m`` along the road map are left out; if that leaves none,
        the search is repeated without a limit. Returns None when no goal can be reached.
        With ``reuse`` (and no limit), this evaluator keeps its last complete searches and
        answers from them when asked from the same cell again (HQ planning from the poses it
        last heard, again after each assignment).
        """
        goals = np.asarray(goals, dtype=np.int64)
        start = np.array([int(self.geometry.nearest_index(pose))])
        if reuse and not np.isfinite(limit_m):
            if self._kept is None:
                self._kept = KeptSearches(self.graph.searches)
            dist, pred = self._kept.run(int(start[0]))
        else:
            dist, pred = self.graph.distances(start, limit_m, predecessors=True, targets=goals)
        reach = np.isfinite(dist[goals])
        if not reach.any() and np.isfinite(limit_m):
            dist, pred = self.graph.distances(start, np.inf, predecessors=True, targets=goals)
            reach = np.isfinite(dist[goals])
        if not reach.any():
            return None
        pred = pred.astype(np.int64)
        idx = np.flatnonzero(reach)
        cells, times, ptr, travel, _ = path_samples(
            pred,
            goals[idx],
            self.geometry.cell_xy,
            self.spacing_m,
            self.team.speed_mps,
            t,
            self.lookahead_s,
            np.asarray(pose, dtype=float),
        )
        explore = self.gains(agent, belief, cells, times, ptr)
        return GoalPaths(
            idx, goals[idx], explore, travel, cells, times, ptr, np.asarray(pose), pred, self.graph
        )

    def regains(
        self,
        agent: int,
        belief: BeliefArrays,
        paths: GoalPaths,
        old: np.ndarray,
        changed: np.ndarray,
    ) -> np.ndarray:
        """J_explore of ``paths`` after the cells marked in ``changed`` (n_cells, bool) changed,
        given their values ``old`` from before: only candidates that see a changed cell are
        evaluated again (each candidate's J_explore depends on the cells it sees alone)."""
        redo = candidates_touching(
            self.geometry.fp_ptr, self.geometry.fp_cells, self.cut[agent],
            paths.cells, paths.ptr, changed,
        )  # fmt: skip
        if not redo.any():
            return old.copy()
        ptr = paths.ptr
        k = np.flatnonzero(redo)
        lo, hi = ptr[k], ptr[k + 1]
        lengths = hi - lo
        take = np.repeat(lo - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
        take += np.arange(int(lengths.sum()))
        sub_ptr = np.concatenate([[0], np.cumsum(lengths)])
        out = old.copy()
        out[k] = self.gains(agent, belief, paths.cells[take], paths.times[take], sub_ptr)
        return out

    def assume_seen(
        self, agent: int, belief: BeliefArrays, cells: np.ndarray, t: float
    ) -> np.ndarray:
        """In place: the expected belief after ``agent`` has looked from ``cells`` at time ``t``.

        Every cell in those footprints takes one no-detection update (the likely outcome when
        searching), so that what is left to gain there is what a second look would add. Only
        meaningful on copies (:meth:`BeliefArrays.of` with ``copy=True``). Returns the cells it
        changed.
        """
        if len(cells) == 0:
            return np.zeros(0, dtype=np.int64)
        geo = self.geometry
        seen, self._epoch = cells_seen(
            geo.fp_ptr, geo.fp_cells, self.cut[agent], np.asarray(cells, dtype=np.int64),
            self._stamp, self._epoch,
        )  # fmt: skip
        lo, hi = self.clamp
        now = relaxed(
            belief.p_last[seen], belief.t_last[seen], t, belief.rate_per_s, belief.freeze_t
        )
        p = np.clip(now, lo, hi)
        post = 1.0 / (1.0 + np.exp(-(logit(p) + self._miss_inc[agent])))
        belief.p_last[seen] = np.clip(post, lo, hi)
        belief.t_last[seen] = t
        return seen


def approach_velocity(
    planner: GridPlanner,
    pose: np.ndarray,
    point: np.ndarray,
    standoff_m: float,
    speed_mps: float,
    dt_s: float,
) -> np.ndarray | None:
    """Velocity (2,) [m/s] heading straight for ``point``, slowing to stop ``standoff_m`` short
    of it (zero once there); None when the straight segment leaves free space."""
    point = np.asarray(point, dtype=float)
    if float(np.hypot(*(point - pose))) <= standoff_m:
        return np.zeros(2)
    if not planner.segment_free(pose[None], point[None])[0]:
        return None
    return heading_velocity(pose, point, standoff_m, speed_mps, dt_s)


#: A shortcut heads for one of this many waypoints of a grid path after its start
#: (:func:`path_toward`).
SHORTCUT_WAYPOINTS = 4


def path_toward(
    planner: GridPlanner, pose: np.ndarray, point: np.ndarray, shortcut: bool = True
) -> np.ndarray:
    """Grid path (K, 2) from ``pose`` to ``point``, searched no further than three times the
    straight distance plus 10 m (a target round a corner is near; one behind a long wall is
    not worth the detour); empty when there is none.

    With ``shortcut`` (the default) the path goes straight from ``pose`` to the furthest of its
    first :data:`SHORTCUT_WAYPOINTS` waypoints that the straight line reaches in free space.
    The grid path starts at the centre of the agent's own planner cell, often behind it; a
    path planned again every second would otherwise send the agent back to that centre each
    time, and round the next corner of the grid, so that it barely advances. ``shortcut =
    False`` gives the plain grid path."""
    gap = float(np.hypot(*(np.asarray(point, dtype=float) - pose)))
    path = planner.shortest_path(pose, point, limit_m=3.0 * gap + 10.0)
    if not shortcut or len(path) < 3:
        return path
    ahead = path[2 : 2 + SHORTCUT_WAYPOINTS - 1]
    free = planner.segment_free(np.repeat(path[:1], len(ahead), axis=0), ahead)
    if not free.any():
        return path
    last = 2 + int(np.flatnonzero(free)[-1])
    return np.vstack([path[:1], path[last:]])


T = TypeVar("T", bound=TrackLike)


def pick_track(
    tracks: Sequence[T], cleared: frozenset[int], current: int | None, lost_trace_m2: float
) -> T | None:
    """The track of label ``current`` while it is usable, else the usable one closest to being
    cleared (smallest tr Σ); usable means not cleared and tr Σ ≤ ``lost_trace_m2`` [m²]."""
    usable = [tr for tr in tracks if tr.label not in cleared and tr.trace <= lost_trace_m2]
    for tr in usable:
        if tr.label == current:
            return tr
    return min(usable, key=lambda tr: tr.trace) if usable else None


def lead_point(
    planner: GridPlanner, track: TrackLike, lead_s: float, max_speed_mps: float | None = None
) -> np.ndarray:
    """Where to aim for ``track``: its constant-velocity position ``lead_s`` ahead, or its
    position now when that point is not free space. With ``max_speed_mps`` the track's velocity
    is first scaled down to at most that speed (a target's known bound)."""
    v = track.x[2:]
    if max_speed_mps is not None:
        speed = float(np.hypot(*v))
        if speed > max_speed_mps:
            v = v * (max_speed_mps / speed)
    ahead = track.position + v * lead_s
    return ahead if planner.is_free(ahead[None])[0] else track.position
