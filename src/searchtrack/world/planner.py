"""Shortest paths on the occupancy grid.

The free cells of the inflated grid form an 8-connected graph whose edge weights are metric
lengths (one cell side, or sqrt(2) sides for a diagonal). A diagonal step is allowed only when
both orthogonal neighbours it passes between are free, so no path cuts an obstacle's corner.
Searches run on that graph with :mod:`searchtrack.world.dijkstra` (compiled, with an optional
distance limit that keeps local searches cheap).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from searchtrack.errors import ConfigError
from searchtrack.world.cache import cached_arrays
from searchtrack.world.dijkstra import ShortestPaths
from searchtrack.world.grid import OccupancyMap

_NEIGHBOUR_STEPS = ((0, 1), (1, 0), (1, 1), (1, -1))
_FOUR_NEIGHBOURS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


class GridPlanner:
    """Grid shortest paths and free-space sampling for one map and one robot radius.

    Build it once per map (:func:`planner_for` caches it); everything it precomputes depends only
    on the map and the radius.

    Args:
        grid_map: the map.
        radius_m: robot radius the obstacles are inflated by [m].
    """

    def __init__(self, grid_map: OccupancyMap, radius_m: float = 0.2) -> None:
        self.map = grid_map
        self.radius_m = float(radius_m)
        self.blocked = grid_map.inflated(radius_m)
        # The graph depends only on the map and the radius: kept in the disk cache.
        arrays = cached_arrays(
            "planner",
            grid_map,
            {"radius_m": self.radius_m},
            lambda: self._build_arrays(grid_map, self.blocked),
        )
        self.node_of = arrays["node_of"]
        self.node_cells = arrays["node_cells"]
        self.node_xy = arrays["node_xy"]
        self.n_nodes = int(self.node_cells.shape[0])
        self.graph = sp.csr_matrix((self.n_nodes, self.n_nodes), dtype=np.float64)
        # Set directly: the constructor would copy the (memory-mapped, read-only) arrays.
        self.graph.data = arrays["graph_data"]
        self.graph.indices = arrays["graph_indices"]
        self.graph.indptr = arrays["graph_indptr"]
        self._nearest_free = arrays["nearest_free"]
        self.in_main = arrays["in_main"]
        self.main_nodes = arrays["main_nodes"]

    @staticmethod
    def _build_arrays(grid_map: OccupancyMap, blocked: np.ndarray) -> dict[str, np.ndarray]:
        """The graph of the free cells of ``blocked``, as arrays (see :meth:`__init__`)."""
        # Needed only to build (a map in the disk cache is not built again); importing them
        # takes a tenth of a second.
        from scipy import ndimage
        from scipy.sparse.csgraph import connected_components

        node_of, graph = free_space_graph(grid_map, blocked)
        rows, cols = np.nonzero(~blocked)
        # For every blocked cell, the nearest free cell: snaps points that fall in an inflated
        # obstacle (localisation noise, a target replay) back onto the graph.
        _, nearest = ndimage.distance_transform_edt(blocked, return_indices=True)
        # The largest component of the graph itself (diagonals that would cut a corner are
        # not edges, so 8-connected labelling of the grid would join what the graph does not).
        _, comp = connected_components(graph, directed=False)
        in_main = comp == np.argmax(np.bincount(comp))
        node_cells = np.stack([rows, cols], axis=1)
        return {
            "node_of": node_of,
            "node_cells": node_cells,
            "node_xy": grid_map.to_world(node_cells),
            "graph_data": graph.data,
            "graph_indices": graph.indices,
            "graph_indptr": graph.indptr,
            "nearest_free": node_of[nearest[0], nearest[1]],
            "in_main": in_main,
            "main_nodes": np.flatnonzero(in_main),
        }

    # ------------------------------------------------------------------ nodes and points
    def node_at(self, xy: np.ndarray) -> np.ndarray:
        """Graph node of each world point (..., 2), snapped to the nearest free cell."""
        cells = self.map.to_cell(xy)
        h, w = self.blocked.shape
        cells[..., 0] = np.clip(cells[..., 0], 0, h - 1)
        cells[..., 1] = np.clip(cells[..., 1], 0, w - 1)
        return self._nearest_free[cells[..., 0], cells[..., 1]]

    def is_free(self, xy: np.ndarray) -> np.ndarray:
        """Mask of world points (..., 2) in free cells of the inflated grid."""
        return self.map.is_free(xy, self.blocked)

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether straight segments a[i]→b[i] (N, 2) stay in free cells of the inflated grid."""
        from searchtrack.world.visibility import segments_clear

        return segments_clear(self.map, self.blocked, a, b)

    def sample_free(
        self,
        rng: np.random.Generator,
        n: int,
        min_separation_m: float = 0.0,
        avoid: np.ndarray | None = None,
        max_tries: int = 200,
    ) -> np.ndarray:
        """Draw ``n`` cell-centre points (n, 2) in the largest free component.

        Points are at least ``min_separation_m`` from each other and from ``avoid`` (M, 2).
        Raises :class:`ConfigError` when the free space cannot hold them.
        """
        taken = [] if avoid is None else [np.asarray(p, dtype=float) for p in avoid]
        out = []
        for _ in range(n):
            for _ in range(max_tries):
                p = self.node_xy[self.main_nodes[rng.integers(self.main_nodes.size)]]
                if all(np.hypot(*(p - q)) >= min_separation_m for q in taken):
                    break
            else:
                raise ConfigError(
                    f"{self.map.name}: cannot place {n} points {min_separation_m} m apart "
                    "in the free space; use fewer agents or targets"
                )
            taken.append(p)
            out.append(p)
        return np.array(out, dtype=float).reshape(n, 2)

    def capacity(self, min_separation_m: float) -> int:
        """Rough number of points ``min_separation_m`` apart that the main free component holds."""
        area = self.main_nodes.size * self.map.resolution_m**2
        return int(area / max(min_separation_m, self.map.resolution_m) ** 2)

    # ------------------------------------------------------------------ searches
    @cached_property
    def searches(self) -> ShortestPaths:
        """Shortest-path searches on :attr:`graph`, goal-directed ones included (its edges are
        4- and diagonal steps between cell centres)."""
        return ShortestPaths(self.graph, self.node_xy, octile=True)

    def distances(
        self,
        sources: np.ndarray,
        limit_m: float = np.inf,
        predecessors: bool = False,
        targets: np.ndarray | None = None,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Geodesic distance [m] from the nearest of ``sources`` (node ids) to every node.

        With ``predecessors``, also the predecessor of each node on its shortest path (-9999
        where unreached), for :meth:`path_from_predecessors`. Unreached nodes have ``inf``.
        With ``targets``, the search stops once they are settled and only their entries (and
        their paths) are final. Results equal :func:`scipy.sparse.csgraph.dijkstra`'s
        (``min_only=True``) bit for bit (:mod:`searchtrack.world.dijkstra`).
        """
        return _distances(self, sources, limit_m, predecessors, targets)

    def path_from_predecessors(self, pred: np.ndarray, goal: int) -> np.ndarray:
        """Node ids from the search source to ``goal`` (empty if unreached)."""
        nodes = [int(goal)]
        while pred[nodes[-1]] >= 0:
            nodes.append(int(pred[nodes[-1]]))
        return np.array(nodes[::-1], dtype=np.int64)

    def shortest_path(
        self, start_xy: np.ndarray, goal_xy: np.ndarray, limit_m: float = np.inf
    ) -> np.ndarray:
        """Waypoints (K, 2) [m] from ``start_xy`` to ``goal_xy`` along the grid.

        The first waypoint is ``start_xy`` itself, the others are cell centres; collinear
        waypoints are dropped. Returns an empty (0, 2) array when the goal cannot be reached
        within ``limit_m``.
        """
        start, goal = int(self.node_at(start_xy)), int(self.node_at(goal_xy))
        if start == goal:
            return np.array([start_xy, self.node_xy[goal]], dtype=float)
        nodes = self.searches.path(start, goal, limit_m)
        if not nodes.size:
            return np.empty((0, 2))
        return self.waypoints(start_xy, nodes)

    def waypoints(self, start_xy: np.ndarray, nodes: np.ndarray) -> np.ndarray:
        """Polyline (K, 2) from ``start_xy`` through the ``nodes``, collinear ones dropped."""
        pts = self.node_xy[nodes]
        if len(pts) > 2:
            d = np.diff(pts, axis=0)
            turn = np.abs(d[1:, 0] * d[:-1, 1] - d[1:, 1] * d[:-1, 0]) > 1e-9
            keep = np.concatenate([[True], turn, [True]])
            pts = pts[keep]
        return np.vstack([np.asarray(start_xy, dtype=float)[None], pts])


def free_space_graph(
    grid_map: OccupancyMap, blocked: np.ndarray
) -> tuple[np.ndarray, sp.csr_matrix]:
    """The planner's graph of the free cells of ``blocked`` (an inflated grid of ``grid_map``).

    Returns ``node_of`` ((H, W) node id of each free cell, -1 where blocked; nodes numbered in
    row-major order) and the symmetric (N, N) graph of metric edge lengths [m]: one cell side to
    each free 4-neighbour, √2 sides to a free diagonal neighbour when both cells it passes
    between are free.

    Raises:
        ConfigError: no cell of ``blocked`` is free.
    """
    free = ~blocked
    h, w = free.shape
    node_of = np.full(free.shape, -1, dtype=np.int64)
    rows, cols = np.nonzero(free)
    node_of[rows, cols] = np.arange(rows.size)
    n_nodes = int(rows.size)
    if n_nodes == 0:
        raise ConfigError(f"{grid_map.name}: no free space left after inflating obstacles")

    src, dst, weight = [], [], []
    res = grid_map.resolution_m
    for dr, dc in _NEIGHBOUR_STEPS:
        r2, c2 = rows + dr, cols + dc
        ok = (r2 >= 0) & (r2 < h) & (c2 >= 0) & (c2 < w)
        r1, c1, r2, c2 = rows[ok], cols[ok], r2[ok], c2[ok]
        ok = free[r2, c2]
        if dr and dc:
            ok &= free[r1, c2] & free[r2, c1]
        a, b = node_of[r1[ok], c1[ok]], node_of[r2[ok], c2[ok]]
        src += [a, b]
        dst += [b, a]
        weight += [np.full(2 * a.size, np.hypot(dr, dc) * res)]
    graph = sp.csr_matrix(
        (np.concatenate(weight), (np.concatenate(src), np.concatenate(dst))),
        shape=(n_nodes, n_nodes),
    )
    return node_of, graph


def free_components(grid_map: OccupancyMap, radius_m: float) -> np.ndarray:
    """Which connected part of the free space each cell is in, for a robot of ``radius_m``.

    The parts are the connected components of the planner's graph over the map inflated by
    ``radius_m`` (:func:`free_space_graph`): the places a robot of that radius can travel
    between. That graph joins every pair of free 4-neighbours and adds a diagonal only where
    both cells it passes between are free, so its components are the 4-connected components of
    the inflated free space; they are labelled as such (the tests check that the two agree).
    Returns an (H, W) int array: -1 on blocked cells, else the component's rank by size (0 the
    largest; ties in the order their first cell comes in row-major order, as the planner's
    main component). A map whose free space is connected for that robot has no label above 0.
    """
    from scipy import ndimage  # imported when first needed (a tenth of a second)

    free = ~grid_map.inflated(radius_m)
    raw, n = ndimage.label(free, structure=_FOUR_NEIGHBOURS)
    labels = np.full(free.shape, -1, dtype=np.int64)
    if n == 0:
        return labels
    sizes = np.bincount(raw.ravel())[1:]
    rank = np.empty(n, dtype=np.int64)
    rank[np.argsort(-sizes, kind="stable")] = np.arange(n)
    labels[free] = rank[raw[free] - 1]
    return labels


def planner_for(grid_map: OccupancyMap, radius_m: float = 0.2) -> GridPlanner:
    """The cached :class:`GridPlanner` of a map and radius."""
    key = ("planner", round(float(radius_m), 9))
    cache = grid_map._cache
    if key not in cache:
        cache[key] = GridPlanner(grid_map, radius_m)
    return cache[key]


def _distances(
    owner: GridPlanner | CellGraph,
    sources: np.ndarray,
    limit_m: float,
    predecessors: bool,
    targets: np.ndarray | None,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The searches of a planner's graph (its :class:`ShortestPaths`)."""
    dist, pred = owner.searches.run(sources, limit_m, predecessors, targets)
    return (dist, pred) if predecessors else dist


def path_length(path: np.ndarray) -> float:
    """Length of a polyline (K, 2) [m]."""
    if len(path) < 2:
        return 0.0
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


#: Landmarks of the road map's goal-directed searches (:class:`ShortestPaths`). Their
#: distances take 17 complete searches at a map's first goal-directed search: about 35 ms and
#: 1 MB on a city map, 0.7 s and 17 MB on the 130 000 nodes of ``berlin-large``. Against 8
#: landmarks, 16 cut the goal-directed searches of ``hybrid-plus``'s report dispatch with 64
#: agents there by a further 30 %; on the city maps they make no difference.
ROAD_LANDMARKS = 16

#: A detour edge of the road map (:class:`CellGraph`) follows a map-grid path at most this many
#: belief cells long: across a wall to the neighbouring cell through a door up to about a
#: cell and a half along it.
DETOUR_CELLS = 4.0


class CellGraph:
    """Shortest paths between belief cells: a coarse, fast road map for agents' decisions.

    Nodes are the belief cells' representative free points; an edge joins two 8-neighbouring
    cells when the straight segment between their points stays in the inflated free space. A
    search here touches ~(belief / map resolution)² fewer nodes than on the map grid, which is
    what makes evaluating every frontier for every agent each second affordable. Paths are
    polylines through representative points, collision-free by construction.

    Straight segments alone leave the road map in pieces where passages are narrower than a
    belief cell: a 0.4 m door in a wall between 1 m cells lies on no segment between two
    cells' points (on ``room`` the straight road map had 16 parts, the largest with a quarter
    of the cells, while a robot can walk through every door). So two neighbouring cells in
    different parts of the straight road map are also joined when the map grid has a path
    between their points no longer than :data:`DETOUR_CELLS` belief cells: the edge weighs
    that path's length, and a road-map path through it follows the grid path's waypoints.
    Where the straight road map is already in one piece (``open``), nothing is added. (The
    information a planner samples along a road-map path,
    :func:`~searchtrack.planning.information.path_samples`, still walks from cell point to
    cell point, so it counts a detour edge by its straight length.)

    Args:
        planner: the map-grid planner (its inflated obstacles).
        geometry: the belief grid.
    """

    def __init__(self, planner: GridPlanner, geometry) -> None:
        self.planner = planner
        self.geometry = geometry
        n = geometry.n_cells
        # Depends only on the map, the robot radius and the belief grid: kept in the disk
        # cache (the detour edges' grid searches take 0.5 s on ``warehouse``).
        params = {
            "radius_m": planner.radius_m,
            "resolution_m": geometry.resolution_m,
            "max_range_m": geometry.max_range_m,
            "occlusion": bool(geometry.occlusion),
            "detour_cells": DETOUR_CELLS,
        }
        arrays = cached_arrays("roadmap", planner.map, params, self._build_arrays)
        self.graph = sp.csr_matrix((n, n), dtype=np.float64)
        # Set directly: the constructor would copy the (memory-mapped, read-only) arrays.
        self.graph.data = arrays["graph_data"]
        self.graph.indices = arrays["graph_indices"]
        self.graph.indptr = arrays["graph_indptr"]
        self.n_nodes = n
        # Detour edges, both directions: ``detour_key`` (sorted) is u·n + v, and the waypoints
        # between the two cells' points are ``detour_xy[detour_ptr[i]:detour_ptr[i + 1]]``.
        self._detour_key = arrays["detour_key"]
        self._detour_ptr, self._detour_xy = arrays["detour_ptr"], arrays["detour_xy"]

    @cached_property
    def detours(self) -> dict[tuple[int, int], np.ndarray]:
        """(from cell, to cell) -> the waypoints between their points of a detour edge."""
        n, ptr, pts = self.n_nodes, self._detour_ptr, self._detour_xy
        return {
            (k // n, k % n): pts[ptr[i] : ptr[i + 1]]
            for i, k in enumerate(self._detour_key.tolist())
        }

    def _build_arrays(self) -> dict[str, np.ndarray]:
        """The road map's edges (CSR) and its detour edges' waypoints (see :meth:`__init__`)."""
        from scipy.sparse.csgraph import connected_components

        planner, geometry = self.planner, self.geometry
        nb = geometry.neighbours
        src = np.repeat(np.arange(geometry.n_cells), nb.shape[1])
        dst = nb.ravel()
        ok = (dst >= 0) & (src < dst)
        src, dst = src[ok], dst[ok]
        xy = geometry.cell_xy
        a, b = xy[src], xy[dst]
        both_free = planner.is_free(a) & planner.is_free(b)
        clear = planner.segment_free(a, b) & both_free
        n = geometry.n_cells
        w = np.zeros(src.size)
        w[clear] = np.hypot(*(b[clear] - a[clear]).T)
        # Neighbours whose segment is blocked, in different parts of the straight road map,
        # are joined through the map grid where a short path exists.
        straight = sp.csr_matrix((w[clear], (src[clear], dst[clear])), shape=(n, n))
        _, part = connected_components(straight, directed=False)
        cand = both_free & ~clear & (part[src] != part[dst])
        detours: dict[int, np.ndarray] = {}  # u·n + v -> waypoints from u's point to v's
        cap = DETOUR_CELLS * geometry.resolution_m
        edge = clear.copy()
        for k in np.flatnonzero(cand).tolist():
            u, v = int(src[k]), int(dst[k])
            path = _grid_detour(planner, xy[u], xy[v], cap)
            if path is not None:
                edge[k], w[k] = True, path_length(path)
                detours[u * n + v] = path[1:-1]
                detours[v * n + u] = path[-2:0:-1]
        src, dst, w = src[edge], dst[edge], w[edge]
        graph = sp.csr_matrix(
            (np.concatenate([w, w]), (np.concatenate([src, dst]), np.concatenate([dst, src]))),
            shape=(n, n),
        )
        keys = sorted(detours)
        sizes = [len(detours[k]) for k in keys]
        return {
            "graph_data": graph.data,
            "graph_indices": graph.indices,
            "graph_indptr": graph.indptr,
            "detour_key": np.array(keys, dtype=np.int64),
            "detour_ptr": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            "detour_xy": (
                np.vstack([detours[k] for k in keys]) if keys else np.zeros((0, 2))
            ).astype(float),
        }

    @cached_property
    def searches(self) -> ShortestPaths:
        """Shortest-path searches on :attr:`graph`, goal-directed ones included (an edge
        weighs the straight-line distance between the cells' points, a detour edge more, so
        the line bounds every distance), which aim by :data:`ROAD_LANDMARKS` landmarks as well
        as the line."""
        return ShortestPaths(self.graph, self.geometry.cell_xy, landmarks=ROAD_LANDMARKS)

    def distances(
        self,
        sources: np.ndarray,
        limit_m: float = np.inf,
        predecessors: bool = False,
        targets: np.ndarray | None = None,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Road-map distance [m] from the nearest of ``sources`` (cell ids) to every cell; as
        :meth:`GridPlanner.distances`."""
        return _distances(self, sources, limit_m, predecessors, targets)

    def path(self, start_xy: np.ndarray, pred: np.ndarray, goal: int) -> np.ndarray:
        """Polyline (K, 2) from ``start_xy`` through the cells on the way to ``goal``."""
        cells = [int(goal)]
        while pred[cells[-1]] >= 0:
            cells.append(int(pred[cells[-1]]))
        return self.path_along(start_xy, np.array(cells[::-1]))

    def path_along(self, start_xy: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Polyline (K, 2) from ``start_xy`` through ``cells`` (from the start's cell on, as
        :meth:`path` walks them)."""
        pts = self._points(np.asarray(cells, dtype=np.int64))
        start = np.asarray(start_xy, dtype=float)
        if len(pts) >= 2 and self.planner.segment_free(start[None], pts[1:2])[0]:
            pts = pts[1:]  # the start cell's point may lie behind the agent: skip it
        if not self.planner.segment_free(start[None], pts[:1])[0]:
            # The start cell's representative point is round a corner: reach it on the map grid.
            lead = self.planner.shortest_path(start, pts[0], limit_m=10.0)
            if not len(lead):
                # A cell that spans a wall: its point may lie more than 10 m round it. The
                # straight segment would run through the wall, the motion would refuse it and
                # the method would plan it again, step after step.
                lead = self.planner.shortest_path(start, pts[0])
            if len(lead):
                return np.vstack([lead, pts[1:]])
        return np.vstack([start[None], pts])

    def _points(self, cells: np.ndarray) -> np.ndarray:
        """The cells' points in order, with the waypoints of the detour edges between them."""
        pts = self.geometry.cell_xy[cells]
        keys = self._detour_key
        if not keys.size or len(cells) < 2:
            return pts
        hop = cells[:-1] * self.n_nodes + cells[1:]
        at = np.minimum(np.searchsorted(keys, hop), keys.size - 1)
        hops = np.flatnonzero(keys[at] == hop)
        if not hops.size:
            return pts
        ptr, inner = self._detour_ptr, self._detour_xy
        parts, done = [], 0
        for i, j in zip(hops.tolist(), at[hops].tolist(), strict=True):
            parts += [pts[done : i + 1], inner[ptr[j] : ptr[j + 1]]]
            done = i + 1
        parts.append(pts[done:])
        return np.vstack(parts)


def _grid_detour(
    planner: GridPlanner, a: np.ndarray, b: np.ndarray, cap_m: float
) -> np.ndarray | None:
    """The map grid's path (K, 2) from point ``a`` to point ``b``, both ends included and no
    point repeated, if it is at most ``cap_m`` long (else None)."""
    path = planner.shortest_path(a, b, limit_m=cap_m)
    if not len(path):
        return None
    path = np.vstack([path, b[None]])
    path = path[np.concatenate([[True], np.hypot(*np.diff(path, axis=0).T) > 1e-12])]
    return path if path_length(path) <= cap_m else None


def cell_graph_for(planner: GridPlanner, geometry) -> CellGraph:
    """The cached :class:`CellGraph` of a planner and belief geometry."""
    key = ("cellgraph", round(planner.radius_m, 9), id(geometry))
    cache = planner.map._cache
    if key not in cache:
        cache[key] = CellGraph(planner, geometry)
    return cache[key]
