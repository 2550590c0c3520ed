"""Shortest paths from a set of sources on a CSR graph, compiled, stopping early once chosen
targets are settled.

The planners run thousands of searches per mission, most of them local (a distance limit) or
needing only a few goals. :func:`scipy.sparse.csgraph.dijkstra` cannot stop at a goal, and its
per-call set-up (argument checks, conversions) costs as much as a small search. This is the
same search with the same queue order: nodes leave the queue by increasing distance, ties by
decreasing node index (scipy's Dijkstra, since its 2024 rewrite on a binary heap, keeps
(−distance, index) pairs in a max-heap; the project requires a scipy that has it), an edge
improves a node only when strictly shorter and within the limit (scipy skips the stale
entries this leaves in its queue; here a node whose distance improves moves up in an indexed
heap, which settles the nodes in the same order). The distances and predecessors are therefore
bit for bit those of
``dijkstra(graph, indices=sources, limit=limit, min_only=True, return_predecessors=True)``
(the tests compare them on the built-in maps).

With ``targets``, the search stops once each of them has left the queue: their distances and
predecessor chains are final then, the rest of the arrays are not.

A graph whose nodes have coordinates (the map grid, the belief cells' road map) also has
goal-directed searches (A*; :func:`_astar`) for the path to one far goal: they visit a corridor
toward the goal instead of a disc around the source, and return the path and distances the
search above returns, bit for bit, ties included.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from numba import njit

#: Predecessor of a node that no search reached (scipy's value).
NO_PRED = -9999

_NO_FLAGS = np.zeros(0, dtype=np.bool_)
_NO_LANDMARKS = np.zeros((1, 0))
_NO_LANDMARKS.flags.writeable = False  # read-only, as landmark distances are: one compilation


@njit(cache=True, inline="always")
def _before(da: float, ia: int, db: float, ib: int) -> bool:
    """Queue order: smaller distance first, then larger index."""
    return da < db or (da == db and ia > ib)


@njit(cache=True, inline="always")
def _sift_up(
    keys: np.ndarray, nodes: np.ndarray, where: np.ndarray, pos: int, d: float, v: int
) -> None:
    """Put node ``v`` with key ``d`` at heap position ``pos`` or above (an indexed heap:
    ``where[node]`` is the node's position)."""
    while pos > 0:
        up = (pos - 1) >> 1
        if not _before(d, v, keys[up], nodes[up]):
            break
        keys[pos] = keys[up]
        nodes[pos] = nodes[up]
        where[nodes[pos]] = pos
        pos = up
    keys[pos] = d
    nodes[pos] = v
    where[v] = pos


@njit(cache=True, inline="always")
def _sift_last_down(keys: np.ndarray, nodes: np.ndarray, where: np.ndarray, size: int) -> None:
    """With the root taken, sift the entry at ``size`` (the old last one) down from the root."""
    ld, li = keys[size], nodes[size]
    pos = 0
    while True:
        c = 2 * pos + 1
        if c >= size:
            break
        if c + 1 < size and _before(keys[c + 1], nodes[c + 1], keys[c], nodes[c]):
            c += 1
        if not _before(keys[c], nodes[c], ld, li):
            break
        keys[pos] = keys[c]
        nodes[pos] = nodes[c]
        where[nodes[pos]] = pos
        pos = c
    keys[pos] = ld
    nodes[pos] = li
    where[li] = pos


@njit(cache=True)
def _dijkstra(
    indptr: np.ndarray,
    indices: np.ndarray,
    weights: np.ndarray,
    sources: np.ndarray,
    targets: np.ndarray,
    must: np.ndarray,
    limit: float,
    staged: bool,
    want_pred: bool,
    directed: bool = False,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The search. Plain (``staged`` False): nothing beyond ``limit``, stop once every target
    is settled. Staged: no limit on the edges, but stop where the plain search within
    ``limit`` would have ended, if by then some target is settled and every one flagged in
    ``must`` (one flag per target) is — or, with ``directed``, some target is settled,
    whatever the flags (the caller then searches for the flagged ones beyond the limit
    itself); the returned flag says it ended within the limit (the caller masks what lies
    beyond), else it ran on until every target was settled.

    The queue is an indexed heap: each node in it once, at its current distance, moved up
    when an edge improves it. Nodes leave it in the order of (distance, −index), the order
    a queue with stale entries gives once those are skipped, so the arrays are the same."""
    n = indptr.size - 1
    dist = np.full(n, np.inf)
    pred = np.full(n if want_pred else 0, NO_PRED, dtype=np.int32)
    keys = np.empty(n)
    nodes = np.empty(n, dtype=np.int32)
    where = np.full(n, -1, dtype=np.int32)  # heap position; -1 never queued, -2 settled
    size = 0
    wanted = np.zeros(n if targets.size else 0, dtype=np.bool_)
    needed = np.zeros(n if staged else 0, dtype=np.bool_)
    left = 0
    left_must = 0
    for i in range(targets.size):
        k = targets[i]
        if not wanted[k]:
            wanted[k] = True
            left += 1
        if staged and must[i] and not needed[k]:
            needed[k] = True
            left_must += 1
    settled_any = False
    crossed = False
    edge_limit = np.inf if staged else limit
    for s in sources:
        dist[s] = 0.0
    for s in sources:
        if where[s] == -1:
            _sift_up(keys, nodes, where, size, 0.0, s)
            size += 1
    while size:
        d = keys[0]
        v = nodes[0]
        where[v] = -2
        size -= 1
        if size:
            _sift_last_down(keys, nodes, where, size)
        if staged and not crossed and d > limit:
            # The plain search within the limit would have ended here, its queue empty.
            crossed = True
            if settled_any and (left_must == 0 or directed):
                return dist, pred, True
        for e in range(indptr[v], indptr[v + 1]):
            j = indices[e]
            nv = d + weights[e]
            if nv <= edge_limit and dist[j] > nv:
                # (never a settled node: the weights are positive)
                dist[j] = nv
                if want_pred:
                    pred[j] = v
                at = where[j]
                if at < 0:
                    at = size
                    size += 1
                _sift_up(keys, nodes, where, at, nv, j)
        if left and wanted[v]:
            wanted[v] = False
            left -= 1
            settled_any = True
            if staged and needed[v]:
                needed[v] = False
                left_must -= 1
            if left == 0:
                break
    return dist, pred, not crossed


@njit(cache=True, inline="always")
def _aim(
    xy: np.ndarray, lm: np.ndarray, v: int, goal: int, gx: float, gy: float, octile: bool
) -> float:
    """The heuristic: the straight line from ``v`` to the goal or, on a grid of 4- and
    diagonal steps, the octile distance (the shortest path of such steps with nothing in the
    way); or, where larger, the landmarks' bound |d(L, goal) − d(L, v)| (the distances from
    landmark L are ``lm[:, L]``, by the triangle inequality; a landmark that does not reach
    both says nothing). Shrunk by 1e-9 so that rounding cannot make it exceed a path's length."""
    dx, dy = abs(xy[v, 0] - gx), abs(xy[v, 1] - gy)
    if octile:
        h = max(dx, dy) + (np.sqrt(2.0) - 1.0) * min(dx, dy)
    else:
        h = np.hypot(dx, dy)
    for k in range(lm.shape[1]):
        a, b = lm[goal, k], lm[v, k]
        if a < np.inf and b < np.inf:
            h = max(h, abs(a - b))
    return (1.0 - 1e-9) * h


@njit(cache=True)
def _astar(
    indptr: np.ndarray,
    indices: np.ndarray,
    weights: np.ndarray,
    xy: np.ndarray,
    lm: np.ndarray,
    source: int,
    goal: int,
    limit: float,
    known: np.ndarray,
    octile: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Dijkstra's path to ``goal`` by an A* search. Returns the path's nodes from ``goal``
    back to ``source``, or to the first node flagged in ``known`` (empty: no flags), and
    their distances; both empty when the goal is out of reach within ``limit``.

    The search goes on until the queue holds nothing that could still lie on a shortest path
    (a key above the goal's distance), so every node on any shortest path has its final
    distance, in the same floating-point sums as Dijkstra's. Walking back, each node takes
    the neighbour Dijkstra would have given it: of those whose distance plus the edge equals
    its own, the one Dijkstra's queue settles first (the smallest distance, then the largest
    index). So path and distances equal :func:`_dijkstra`'s bit for bit, whatever the
    heuristic, as long as it never exceeds an edge's weight plus its value at the far end
    (consistent): the line and the octile distance on a symmetric graph whose edge weights are
    at least those distances of their nodes, and the landmarks' bound on any graph. A goal
    in another part of the graph than the source (a landmark reaches just one of them) is out
    of reach at once, instead of after a search of the source's whole part.
    """
    n = indptr.size - 1
    if lm.shape[1] and (lm[source, 0] < np.inf) != (lm[goal, 0] < np.inf):
        # A landmark reaches one and not the other: they lie in different parts of the graph.
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    gx, gy = xy[goal, 0], xy[goal, 1]
    g = np.full(n, np.inf)
    # An indexed heap keyed by g + heuristic, as in _dijkstra; a node expanded already goes in
    # again if it is ever improved (a queue with stale entries would expand it again too).
    keys = np.empty(n)
    nodes = np.empty(n, dtype=np.int32)
    where = np.full(n, -1, dtype=np.int32)
    g[source] = 0.0
    _sift_up(keys, nodes, where, 0, _aim(xy, lm, source, goal, gx, gy, octile), source)
    size = 1
    while size:
        if keys[0] > g[goal] + 1e-9 * (1.0 + g[goal]):
            break
        v = nodes[0]
        where[v] = -2
        size -= 1
        if size:
            _sift_last_down(keys, nodes, where, size)
        d = g[v]
        for e in range(indptr[v], indptr[v + 1]):
            j = indices[e]
            nv = d + weights[e]
            if nv <= limit and g[j] > nv:
                g[j] = nv
                at = where[j]
                if at < 0:
                    at = size
                    size += 1
                _sift_up(keys, nodes, where, at, nv + _aim(xy, lm, j, goal, gx, gy, octile), j)
    if not np.isfinite(g[goal]):
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    back = [goal]
    v = goal
    while v != source and not (known.size and known[v]):
        best = -1
        for e in range(indptr[v], indptr[v + 1]):
            u = indices[e]
            if g[u] + weights[e] == g[v] and (
                best < 0 or g[u] < g[best] or (g[u] == g[best] and u > best)
            ):
                best = u
        back.append(best)
        v = best
    path = np.array(back, dtype=np.int64)
    return path, g[path]


class ShortestPaths:
    """Searches on one graph (holds nothing but the graph: it may be shared freely).

    Args:
        graph: a ``scipy.sparse`` CSR matrix of positive edge weights (row = from).
        xy: node coordinates (n, 2), for the goal-directed searches, which need a symmetric
            graph whose edge weights are at least the straight-line distances between their
            nodes (both planners' graphs are; None: no goal-directed searches).
        octile: the nodes are grid cells joined by 4- and diagonal steps, each weighing at
            least the octile distance it covers (the map grid's graph): the goal-directed
            searches then aim by the octile distance, a much closer bound than the line.
        landmarks: how many landmark nodes the goal-directed searches also aim by (ALT:
            the complete distances from each, found at the first such search, bound the
            distance between any two nodes by the triangle inequality). Far fewer nodes are
            visited round buildings, where the line says little; the paths are the same.
    """

    def __init__(
        self, graph, xy: np.ndarray | None = None, octile: bool = False, landmarks: int = 0
    ) -> None:
        self.indptr = np.asarray(graph.indptr)
        self.indices = np.asarray(graph.indices)
        self.weights = np.asarray(graph.data, dtype=float)
        self.n = self.indptr.size - 1
        self.xy = None if xy is None else np.ascontiguousarray(xy, dtype=float)
        self.octile = bool(octile)
        if self.xy is not None:
            if self.xy.shape != (self.n, 2):
                raise ValueError(f"xy must be ({self.n}, 2), got {self.xy.shape}")
        self.n_landmarks = max(int(landmarks), 0)
        self._landmarks: np.ndarray | None = None

    def _in_largest_part(self) -> np.ndarray:
        """Complete distances from a node of the graph's largest connected part: searches from
        the first node no search has reached yet, until no part left can be larger. (Usually
        one search, whose distances the farthest-point choice needs anyway; labelling the
        parts with ``scipy.sparse.csgraph`` would import it into every process that plans.)"""
        covered = np.zeros(self.n, dtype=bool)
        best, best_size, start = np.zeros(0), 0, 0
        while True:
            d = self.run(np.array([start]), np.inf)[0]
            reached = np.isfinite(d)
            covered |= reached
            if int(reached.sum()) > best_size:
                best, best_size = d, int(reached.sum())
            if self.n - int(covered.sum()) <= best_size:
                return best
            start = int(np.argmax(~covered))

    @property
    def landmark_distances(self) -> np.ndarray:
        """(n, L) complete distances from each of L landmarks (a node's side by side; read-only,
        found on first use). The landmarks lie in the largest connected part of the graph,
        spread by farthest points: the first is the node farthest from a node there, each next
        one the node farthest from those chosen."""
        if self._landmarks is None:
            rows: list[np.ndarray] = []
            if self.n_landmarks and self.n:
                near = self._in_largest_part()
                for _ in range(self.n_landmarks):
                    node = int(np.argmax(np.where(np.isfinite(near), near, -1.0)))
                    d = self.run(np.array([node]), np.inf)[0]
                    rows.append(d)
                    near = d if len(rows) == 1 else np.minimum(near, d)
            out = np.ascontiguousarray(np.array(rows).T) if rows else _NO_LANDMARKS
            out.flags.writeable = False
            self._landmarks = out
        return self._landmarks

    def run(
        self,
        sources: np.ndarray,
        limit_m: float = np.inf,
        predecessors: bool = False,
        targets: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distances from the nearest of ``sources`` (``inf`` where unreached within
        ``limit_m``) and predecessors (int32, :data:`NO_PRED` at sources and unreached nodes;
        empty unless asked for). With ``targets``, only their entries (and their predecessor
        chains) are final: the search stops once all are settled."""
        src = np.atleast_1d(np.asarray(sources, dtype=np.int64))
        tgt = np.zeros(0, dtype=np.int64) if targets is None else np.asarray(targets, np.int64)
        for name, ids in (("source", src), ("target", tgt)):
            if ids.size and (ids.min() < 0 or ids.max() >= self.n):
                raise ValueError(f"{name} node out of range 0..{self.n - 1}")
        limit = float(limit_m)
        if not limit >= 0:
            raise ValueError("limit must be >= 0")
        dist, pred, _ = _dijkstra(
            self.indptr, self.indices, self.weights, src, tgt.ravel(), _NO_FLAGS, limit, False,
            predecessors,
        )  # fmt: skip
        return dist, pred

    def within_unless(
        self,
        source: int,
        limit_m: float,
        targets: np.ndarray,
        must: np.ndarray,
        directed: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distances and predecessors (int32) from ``source`` to ``targets``: those of the
        search within ``limit_m`` when it settles some target and every one flagged in
        ``must``, else those of the search without a limit. Bit for bit the two calls of
        :meth:`run` that decide so, in one search: the second does not repeat the first.

        ``directed`` (needs node coordinates): when the search within the limit settles some
        target but not every flagged one, the flagged ones beyond it are reached by
        goal-directed searches (:meth:`toward`; the same distances and paths as the search
        without a limit) and the other targets beyond stay unreached (but for those on such
        a path), instead of searching on until every target is settled."""
        # Copies: writable arrays of one type, so the kernel is compiled once.
        tgt = np.array(targets, dtype=np.int64).ravel()
        flags = np.array(must, dtype=np.bool_).ravel()
        if tgt.size == 0 or flags.size != tgt.size:
            raise ValueError("need targets, and one must flag per target")
        if not 0 <= source < self.n or tgt.min() < 0 or tgt.max() >= self.n:
            raise ValueError(f"node out of range 0..{self.n - 1}")
        limit = float(limit_m)
        if not limit >= 0:
            raise ValueError("limit must be >= 0")
        if directed and self.xy is None:
            raise ValueError("goal-directed searches need node coordinates")
        dist, pred, within = _dijkstra(
            self.indptr, self.indices, self.weights, np.array([source]), tgt, flags, limit, True,
            True, directed,
        )  # fmt: skip
        if within:  # as the search within the limit leaves them: nothing beyond it
            beyond = dist > limit
            dist[beyond] = np.inf
            pred[beyond] = NO_PRED
            if directed:
                for k in np.unique(tgt[flags & np.isinf(dist[tgt])]).tolist():
                    self._toward(source, k, dist, pred)
        return dist, pred

    def path(self, source: int, goal: int, limit_m: float = np.inf) -> np.ndarray:
        """Nodes of the shortest path from ``source`` to ``goal`` (empty if out of reach
        within ``limit_m``), by a goal-directed search (needs node coordinates): bit for bit
        the path of :meth:`run` with ``targets=[goal]``."""
        if self.xy is None:
            raise ValueError("goal-directed searches need node coordinates")
        if not (0 <= source < self.n and 0 <= goal < self.n):
            raise ValueError(f"node out of range 0..{self.n - 1}")
        nodes, _ = _astar(
            self.indptr, self.indices, self.weights, self.xy, self.landmark_distances, source,
            goal, float(limit_m), _NO_FLAGS, self.octile,
        )  # fmt: skip
        return nodes[::-1].copy()

    def toward(self, source: int, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shortest paths from ``source`` to each of ``targets`` by goal-directed searches (one
        per target; needs node coordinates): distances (``inf`` off the paths and at
        unreachable targets) and predecessors (int32, :data:`NO_PRED` off the paths) along a
        shortest path to each target: bit for bit the distances at the targets and the
        predecessor chains to them of :meth:`run` with ``targets``."""
        if self.xy is None:
            raise ValueError("goal-directed searches need node coordinates")
        tgt = np.asarray(targets, dtype=np.int64).ravel()
        if not 0 <= source < self.n or (tgt.size and (tgt.min() < 0 or tgt.max() >= self.n)):
            raise ValueError(f"node out of range 0..{self.n - 1}")
        dist = np.full(self.n, np.inf)
        pred = np.full(self.n, NO_PRED, dtype=np.int32)
        dist[source] = 0.0
        for k in dict.fromkeys(tgt.tolist()):
            self._toward(source, k, dist, pred)
        return dist, pred

    def _toward(self, source: int, goal: int, dist: np.ndarray, pred: np.ndarray) -> None:
        """Write the shortest path to ``goal`` into ``dist`` and ``pred``, back to the first
        node that has a distance there already (its chain there is Dijkstra's)."""
        assert self.xy is not None
        nodes, d = _astar(
            self.indptr, self.indices, self.weights, self.xy, self.landmark_distances, source,
            goal, np.inf, np.isfinite(dist), self.octile,
        )  # fmt: skip
        if nodes.size:
            dist[nodes[:-1]] = d[:-1]
            pred[nodes[:-1]] = nodes[1:]

    def chain(self, source: int, goal: int) -> tuple[np.ndarray, np.ndarray]:
        """The shortest path from ``source`` to ``goal`` as its nodes from ``goal`` back to
        ``source`` and their distances (both empty when out of reach); read-only."""
        assert self.xy is not None
        nodes, d = _astar(
            self.indptr, self.indices, self.weights, self.xy, self.landmark_distances, source,
            goal, np.inf, _NO_FLAGS, self.octile,
        )  # fmt: skip
        nodes.flags.writeable = d.flags.writeable = False
        return nodes, d


#: Goals per source node whose paths :meth:`KeptSearches.chains` keeps.
KEPT_GOALS = 64


class KeptSearches:
    """The last few searches of one caller: a caller that asks again from the same node (HQ
    planning from the poses it last heard, an agent asked for travel times from the cell it
    still stands in) gets the kept answer back, the same arrays as a new search would give.

    Owned by one caller, never shared: what it holds says where that caller searched from.

    Args:
        paths: the graph's searches.
        budget_bytes: memory the kept complete searches may take.
        keep_toward: source nodes whose goal-directed paths are kept (:meth:`chains`; at most
            :data:`KEPT_GOALS` goals each, only the paths' nodes and distances).
    """

    def __init__(
        self, paths: ShortestPaths, budget_bytes: int = 16 << 20, keep_toward: int = 8
    ) -> None:
        self.paths = paths
        self.keep = int(min(64, max(2, budget_bytes // (12 * max(paths.n, 1)))))
        self.keep_toward = int(keep_toward)
        self._kept: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        # Per source node (the last keep_toward), per goal: its shortest path's nodes from the
        # goal back to the source and their distances (empty: out of reach).
        self._toward: OrderedDict[int, dict[int, tuple[np.ndarray, np.ndarray]]] = OrderedDict()

    def chains(self, source: int, targets: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """For each of ``targets``, :meth:`ShortestPaths.chain` from ``source`` (its shortest
        path's nodes from the target back to ``source`` and their distances, read-only; both
        empty when out of reach), searched only if it was not asked from ``source`` before."""
        paths = self.paths
        src = int(source)
        tgt = np.asarray(targets, dtype=np.int64).ravel()
        if not 0 <= src < paths.n or (tgt.size and (tgt.min() < 0 or tgt.max() >= paths.n)):
            raise ValueError(f"node out of range 0..{paths.n - 1}")
        kept = self._toward.get(src)
        if kept is None:
            kept = self._toward[src] = {}
            while len(self._toward) > self.keep_toward:
                self._toward.popitem(last=False)
        else:
            self._toward.move_to_end(src)
        found: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for k in dict.fromkeys(tgt.tolist()):
            chain = kept.get(k)
            if chain is None:
                chain = kept[k] = paths.chain(src, k)
                if len(kept) > KEPT_GOALS:
                    del kept[next(iter(kept))]  # the first kept
            found[k] = chain
        return [found[k] for k in tgt.tolist()]

    def run(self, source: int) -> tuple[np.ndarray, np.ndarray]:
        """Complete search (no limit) from ``source``: distances and predecessors, read-only."""
        hit = self._kept.get(source)
        if hit is not None:
            self._kept.move_to_end(source)
            return hit
        dist, pred = self.paths.run(np.array([source]), np.inf, predecessors=True)
        dist.flags.writeable = pred.flags.writeable = False
        self._kept[source] = (dist, pred)
        while len(self._kept) > self.keep:
            self._kept.popitem(last=False)
        return dist, pred
