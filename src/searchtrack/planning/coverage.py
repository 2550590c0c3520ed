"""Coverage geometry for the ``exhaustive`` baseline: geodesic Voronoi cells and lawnmower paths.

- :func:`voronoi_partition` splits the free space among agents by *geodesic* distance (along the
  map grid, round obstacles), the multi-robot coverage partition of Voronoi-based coverage path
  planning: each free node belongs to the agent whose start is nearest along the grid.
- :func:`lawnmower_lanes` lays boustrophedon lanes over one cell: parallel lines along the cell's
  longer axis, ``spacing_m`` apart, clipped to the cell's free nodes (a lane that crosses
  obstacles or another agent's cell splits into several *runs*), visited back and forth.
- :func:`coverage_path` orders the runs from the corner nearest the agent, joins them with grid
  shortest paths (so obstacles are respected), and patches what the lanes miss — nodes farther
  than the sensor range from the path and, with a belief geometry, belief cells hidden from it
  behind obstacles — with extra waypoints inserted where they lengthen the tour least.

Everything here is plain functions on a :class:`~searchtrack.world.planner.GridPlanner`.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from searchtrack.world.planner import GridPlanner
from searchtrack.world.visibility import BeliefGeometry

#: Rounds of gap patching before left-over gaps are appended to the end of the tour.
_PATCH_ROUNDS = 3


def voronoi_partition(planner: GridPlanner, sources_xy: np.ndarray) -> np.ndarray:
    """Geodesic Voronoi cells: the owner of every planner node.

    One multi-source Dijkstra over the grid (``min_only``) gives, per node, the source it is
    nearest to along the grid; ties go to whichever source the search reaches first. Because a
    node's owner is its shortest-path predecessor's owner, every cell is connected.

    Args:
        planner: the map-grid planner.
        sources_xy: (n, 2) source positions [m] (the agents' starts), snapped to free nodes.

    Returns:
        (n_nodes,) int array: index into ``sources_xy`` of each node's owner, −1 for nodes no
        source reaches (other free components). If two sources snap to the same node, the first
        owns it and the second owns nothing.
    """
    nodes = planner.node_at(np.asarray(sources_xy, dtype=float).reshape(-1, 2))
    unique, first = np.unique(nodes, return_index=True)
    _, _, nearest = dijkstra(planner.graph, indices=unique, min_only=True, return_predecessors=True)
    agent_of = np.full(planner.n_nodes, -1, dtype=np.int64)
    agent_of[unique] = first
    owner = np.full(planner.n_nodes, -1, dtype=np.int64)
    reached = nearest >= 0
    owner[reached] = agent_of[nearest[reached]]
    return owner


def lawnmower_lanes(
    planner: GridPlanner, nodes: np.ndarray, spacing_m: float
) -> list[list[np.ndarray]]:
    """Boustrophedon lanes over the cell made of ``nodes``.

    Lanes run along the longer side of the cell's bounding box; there are
    ``n = ceil(width / spacing_m)`` of them, ``width / n`` apart with half that left at either
    side, so every point of the box is within ``spacing_m / 2`` of a lane across it. Each lane
    is cut into runs of consecutive cell nodes. :func:`sweep` turns the lanes into a
    back-and-forth visiting order.

    Args:
        planner: the map-grid planner.
        nodes: planner node ids of the cell.
        spacing_m: distance between lanes [m].

    Returns:
        One list per lane (in order across the cell, lanes without cell nodes left out) of its
        runs, each a (2, 2) array [start, end] of node centres [m], low to high along the lane.
    """
    nodes = np.asarray(nodes, dtype=np.int64)
    if nodes.size == 0:
        return []
    res = planner.map.resolution_m
    rc = planner.node_cells[nodes]
    span = rc.max(axis=0) - rc.min(axis=0)
    # Horizontal lanes (fixed row, along x) when the cell is at least as wide as it is tall.
    across, along = (0, 1) if span[1] >= span[0] else (1, 0)
    lo, hi = int(rc[:, across].min()), int(rc[:, across].max())
    width = hi - lo + 1  # [cells]
    n_lanes = max(1, int(np.ceil(width * res / spacing_m)))
    step = width / n_lanes  # <= spacing_m, with half a step left at each side [cells]
    lanes = np.unique(np.floor(lo + step * (np.arange(n_lanes) + 0.5)).astype(int))
    out: list[list[np.ndarray]] = []
    for lane in lanes:
        on = np.sort(rc[rc[:, across] == lane, along])
        if on.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(on) > 1)
        starts = np.concatenate([[on[0]], on[breaks + 1]])
        ends = np.concatenate([on[breaks], [on[-1]]])
        lane_runs = []
        for s, e in zip(starts, ends, strict=True):
            cells = np.zeros((2, 2), dtype=np.int64)
            cells[:, across] = lane
            cells[:, along] = (s, e)
            lane_runs.append(planner.map.to_world(cells))
        out.append(lane_runs)
    return out


def sweep(
    lanes: list[list[np.ndarray]], reverse: bool = False, flip: bool = False
) -> list[np.ndarray]:
    """Boustrophedon order of the runs of ``lanes``: every other lane is swept backwards.

    Args:
        lanes: as returned by :func:`lawnmower_lanes`.
        reverse: start from the last lane.
        flip: sweep the first lane from high to low coordinate.

    Returns:
        The runs, (2, 2) arrays [start, end] [m], in visiting order.
    """
    order = lanes[::-1] if reverse else lanes
    runs: list[np.ndarray] = []
    for k, lane in enumerate(order):
        if (k % 2 == 1) != flip:
            runs.extend(r[::-1] for r in lane[::-1])
        else:
            runs.extend(lane)
    return runs


def coverage_path(
    planner: GridPlanner,
    nodes: np.ndarray,
    spacing_m: float,
    range_m: float,
    start_xy: np.ndarray,
    geometry: BeliefGeometry | None = None,
) -> np.ndarray:
    """A lawnmower tour of the cell made of ``nodes``, within ``range_m`` of all of it.

    The runs of :func:`lawnmower_lanes` are swept (:func:`sweep`) from whichever of the four
    corners begins nearest ``start_xy``, joined by straight segments where those are free and by
    grid shortest paths elsewhere. Then gaps are patched: cell nodes farther than ``range_m``
    from the tour, and (with ``geometry``) belief cells of the cell that no footprint along the
    tour sees within ``range_m`` (occluded ones), get waypoints chosen greedily (each one covers
    the gaps within range of it) and inserted where they add the least Euclidean length.

    Args:
        planner: the map-grid planner.
        nodes: planner node ids of the cell.
        spacing_m: lane spacing [m].
        range_m: the agent's sensor range [m].
        start_xy: (2,) the agent's position [m].
        geometry: the belief grid, to patch occluded belief cells too (None: range only).

    Returns:
        (K, 2) waypoints [m], starting at ``start_xy``; every segment lies in free space.
    """
    start = np.asarray(start_xy, dtype=float)
    nodes = np.asarray(nodes, dtype=np.int64)
    lanes = lawnmower_lanes(planner, nodes, spacing_m)
    if not lanes:
        return start[None].copy()
    orders = [sweep(lanes, reverse, flip) for reverse in (False, True) for flip in (False, True)]
    visits = min(orders, key=lambda o: float(np.hypot(*(o[0][0] - start))))
    joins: dict[tuple, np.ndarray] = {}
    cell_xy = planner.node_xy[nodes]
    belief_cells = _owned_belief_cells(planner, nodes, geometry)
    path = _join(planner, start, visits, joins)
    for round_ in range(_PATCH_ROUNDS + 1):
        spots = _gaps(planner, path, cell_xy, range_m, geometry, belief_cells)
        if len(spots) == 0:
            break
        if round_ == _PATCH_ROUNDS:
            # Appending keeps every earlier join, so nothing covered so far is lost.
            tail = _nearest_neighbour_order(path[-1], spots)
            return _join(planner, start, [*visits, *[np.stack([s, s]) for s in tail]], joins)
        for s in spots:
            visits = _insert_cheapest(start, visits, s)
        path = _join(planner, start, visits, joins)
    return path


def sample_polyline(path: np.ndarray, step_m: float) -> np.ndarray:
    """Points (M, 2) along a polyline (K, 2) at most ``step_m`` apart, vertices included."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) < 2:
        return path.copy()
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / step_m)))
        f = np.arange(1, n + 1)[:, None] / n
        out.append(a + f * (b - a))
    return np.vstack(out)


# ---------------------------------------------------------------------- helpers
def _join(
    planner: GridPlanner, start: np.ndarray, visits: list[np.ndarray], joins: dict
) -> np.ndarray:
    """Polyline from ``start`` through every visit's start and end, joined along the grid."""
    pts = [start[None]]
    here = start
    for v in visits:
        for target in v:
            if np.array_equal(target, here):
                continue
            pts.append(_connect(planner, here, target, joins)[1:])
            here = target
    path = np.vstack(pts)
    keep = np.concatenate([[True], np.any(np.diff(path, axis=0) != 0, axis=1)])
    return path[keep]


def _connect(planner: GridPlanner, a: np.ndarray, b: np.ndarray, joins: dict) -> np.ndarray:
    """Free polyline from ``a`` to ``b``: straight if clear, else the grid shortest path."""
    key = (*a.tolist(), *b.tolist())
    if key not in joins:
        if planner.segment_free(a[None], b[None])[0]:
            seg = np.stack([a, b])
        else:
            gap = float(np.hypot(*(b - a)))
            seg = planner.shortest_path(a, b, limit_m=3.0 * gap + 10.0)
            if len(seg) == 0:
                seg = planner.shortest_path(a, b)
            if len(seg) == 0:
                seg = a[None]  # unreachable (another free component): skip it
            elif not np.array_equal(seg[-1], b):
                seg = np.vstack([seg, b[None]])
        joins[key] = seg
    return joins[key]


def _owned_belief_cells(
    planner: GridPlanner, nodes: np.ndarray, geometry: BeliefGeometry | None
) -> np.ndarray:
    """Belief cells whose representative point lies on one of ``nodes``."""
    if geometry is None:
        return np.zeros(0, dtype=np.int64)
    mine = np.zeros(planner.n_nodes, dtype=bool)
    mine[nodes] = True
    return np.flatnonzero(mine[planner.node_at(geometry.cell_xy)])


def _gaps(
    planner: GridPlanner,
    path: np.ndarray,
    cell_xy: np.ndarray,
    range_m: float,
    geometry: BeliefGeometry | None,
    belief_cells: np.ndarray,
) -> np.ndarray:
    """Waypoints (S, 2) that cover what ``path`` misses, chosen greedily."""
    samples = sample_polyline(path, planner.map.resolution_m)
    d, _ = cKDTree(samples).query(cell_xy, distance_upper_bound=range_m)
    far = cell_xy[~(d <= range_m)]
    spots = _greedy_cover(far, 0.9 * range_m)
    if geometry is not None and belief_cells.size:
        seen = np.zeros(geometry.n_cells, dtype=bool)
        for c in np.unique(geometry.nearest_index(samples)):
            seen[geometry.footprint(int(c), range_m)[0]] = True
        hidden = belief_cells[~seen[belief_cells]]
        while hidden.size:
            c = int(hidden[0])
            spots.append(planner.node_xy[planner.node_at(geometry.cell_xy[c])])
            seen[geometry.footprint(int(geometry.nearest_index(spots[-1])), range_m)[0]] = True
            seen[c] = True  # its own spot stands in it, whatever the footprint's rounding
            hidden = hidden[~seen[hidden]]
    return np.array(spots, dtype=float).reshape(-1, 2)


def _greedy_cover(points: np.ndarray, radius_m: float) -> list[np.ndarray]:
    """Points from ``points`` such that every point is within ``radius_m`` of one of them."""
    out: list[np.ndarray] = []
    if len(points) == 0:
        return out
    tree = cKDTree(points)
    left = np.ones(len(points), dtype=bool)
    for i in range(len(points)):
        if left[i]:
            out.append(points[i])
            left[tree.query_ball_point(points[i], radius_m)] = False
    return out


def _insert_cheapest(start: np.ndarray, visits: list[np.ndarray], spot: np.ndarray) -> list:
    """``visits`` with the point visit ``spot`` put where it lengthens the tour least."""
    ends = np.vstack([start[None], np.array([v[-1] for v in visits])])
    begins = np.vstack([np.array([v[0] for v in visits]), np.full((1, 2), np.nan)])
    detour = np.hypot(*(ends - spot).T) + np.hypot(*(begins - spot).T)
    detour -= np.hypot(*(ends - begins).T)
    detour[-1] = np.hypot(*(ends[-1] - spot))  # after the last visit
    i = int(np.nanargmin(detour))
    return [*visits[:i], np.stack([spot, spot]), *visits[i:]]


def _nearest_neighbour_order(start: np.ndarray, spots: np.ndarray) -> list[np.ndarray]:
    """``spots`` in greedy nearest-neighbour order from ``start``."""
    left = list(range(len(spots)))
    here, out = start, []
    while left:
        j = min(left, key=lambda i: float(np.hypot(*(spots[i] - here))))
        left.remove(j)
        here = spots[j]
        out.append(here)
    return out
