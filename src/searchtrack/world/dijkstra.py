"""Shortest paths from a set of sources on a CSR graph, compiled, stopping early once chosen
targets are settled.

The planners run thousands of searches per mission, most of them local (a distance limit) or
needing only a few goals. :func:`scipy.sparse.csgraph.dijkstra` cannot stop at a goal, and its
per-call set-up (argument checks, conversions) costs as much as a small search. This is the
same search with the same queue order: nodes leave the queue by increasing distance, ties by
decreasing node index (scipy ≥ 1.15 keeps (−distance, index) pairs in a max-heap), an edge
improves a node only when strictly shorter and within the limit, and stale queue entries are
skipped. The distances and predecessors are therefore bit for bit those of
``dijkstra(graph, indices=sources, limit=limit, min_only=True, return_predecessors=True)``
(the tests compare them on the built-in maps).

With ``targets``, the search stops once each of them has left the queue: their distances and
predecessor chains are final then, the rest of the arrays are not.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from numba import njit

#: Predecessor of a node that no search reached (scipy's value).
NO_PRED = -9999


@njit(cache=True, inline="always")
def _before(da: float, ia: float, db: float, ib: float) -> bool:
    """Queue order: smaller distance first, then larger index."""
    return da < db or (da == db and ia > ib)


@njit(cache=True, inline="always")
def _push(heap: np.ndarray, size: int, d: float, node: float) -> None:
    pos = size
    while pos > 0:
        up = (pos - 1) >> 1
        if not _before(d, node, heap[up, 0], heap[up, 1]):
            break
        heap[pos, 0] = heap[up, 0]
        heap[pos, 1] = heap[up, 1]
        pos = up
    heap[pos, 0] = d
    heap[pos, 1] = node


@njit(cache=True, inline="always")
def _pop_last_into_root(heap: np.ndarray, size: int) -> None:
    """With the root taken, sift the entry at ``size`` (the old last one) down from the root."""
    ld, li = heap[size, 0], heap[size, 1]
    pos = 0
    while True:
        c = 2 * pos + 1
        if c >= size:
            break
        if c + 1 < size and _before(heap[c + 1, 0], heap[c + 1, 1], heap[c, 0], heap[c, 1]):
            c += 1
        if not _before(heap[c, 0], heap[c, 1], ld, li):
            break
        heap[pos, 0] = heap[c, 0]
        heap[pos, 1] = heap[c, 1]
        pos = c
    heap[pos, 0] = ld
    heap[pos, 1] = li


@njit(cache=True)
def _search(
    indptr: np.ndarray,
    indices: np.ndarray,
    weights: np.ndarray,
    sources: np.ndarray,
    targets: np.ndarray,
    limit: float,
    want_pred: bool,
) -> tuple[np.ndarray, np.ndarray]:
    n = indptr.size - 1
    dist = np.full(n, np.inf)
    pred = np.full(n if want_pred else 0, NO_PRED, dtype=np.int32)
    # Every entry is a strict improvement along one edge (or a source): this bounds the queue.
    # Rows are (distance, node); node ids are exact in a float64 below 2**53.
    heap = np.empty((indices.size + sources.size, 2))
    size = 0
    wanted = np.zeros(n if targets.size else 0, dtype=np.bool_)
    left = 0
    for k in targets:
        if not wanted[k]:
            wanted[k] = True
            left += 1
    for s in sources:
        dist[s] = 0.0
    for s in sources:
        _push(heap, size, 0.0, float(s))
        size += 1
    while size:
        d = heap[0, 0]
        v = int(heap[0, 1])
        size -= 1
        if size:
            _pop_last_into_root(heap, size)
        if dist[v] < d:
            continue  # stale: v was reached more cheaply after this entry was queued
        for e in range(indptr[v], indptr[v + 1]):
            j = indices[e]
            nv = d + weights[e]
            if nv <= limit and dist[j] > nv:
                dist[j] = nv
                if want_pred:
                    pred[j] = v
                _push(heap, size, nv, float(j))
                size += 1
        if left and wanted[v]:
            wanted[v] = False
            left -= 1
            if left == 0:
                break
    return dist, pred


#: Memory the kept complete searches of one graph may take (:meth:`ShortestPaths.run` with
#: ``reuse``) [bytes].
REUSE_BYTES = 32 << 20


class ShortestPaths:
    """Searches on one graph.

    The graph never changes, so a complete search from given sources is the same whoever asks
    and whenever: with ``reuse``, the last few complete searches (up to :data:`REUSE_BYTES`) are
    kept and handed out again, read-only.

    Args:
        graph: a ``scipy.sparse`` CSR matrix of positive edge weights (row = from).
    """

    def __init__(self, graph) -> None:
        self.indptr = np.asarray(graph.indptr)
        self.indices = np.asarray(graph.indices)
        self.weights = np.asarray(graph.data, dtype=float)
        self.n = self.indptr.size - 1
        self._kept: OrderedDict[tuple[bytes, float], tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._keep = max(4, REUSE_BYTES // (12 * max(self.n, 1)))

    def run(
        self,
        sources: np.ndarray,
        limit_m: float = np.inf,
        predecessors: bool = False,
        targets: np.ndarray | None = None,
        reuse: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distances from the nearest of ``sources`` (``inf`` where unreached within
        ``limit_m``) and predecessors (int32, :data:`NO_PRED` at sources and unreached nodes;
        empty unless asked for). With ``targets``, only their entries (and their predecessor
        chains) are final: the search stops once all are settled. With ``reuse``, the search
        runs to completion and is kept (see the class); the arrays returned are read-only."""
        src = np.atleast_1d(np.asarray(sources, dtype=np.int64))
        tgt = np.zeros(0, dtype=np.int64) if targets is None else np.asarray(targets, np.int64)
        for name, ids in (("source", src), ("target", tgt)):
            if ids.size and (ids.min() < 0 or ids.max() >= self.n):
                raise ValueError(f"{name} node out of range 0..{self.n - 1}")
        limit = float(limit_m)
        if not limit >= 0:
            raise ValueError("limit must be >= 0")
        if not reuse:
            return _search(
                self.indptr, self.indices, self.weights, src, tgt.ravel(), limit, predecessors
            )
        key = (src.tobytes(), limit)
        hit = self._kept.get(key)
        if hit is None:
            dist, pred = _search(self.indptr, self.indices, self.weights, src, tgt[:0], limit, True)
            dist.flags.writeable = pred.flags.writeable = False
            hit = self._kept[key] = (dist, pred)
            while len(self._kept) > self._keep:
                self._kept.popitem(last=False)
        else:
            self._kept.move_to_end(key)
        return hit if predecessors else (hit[0], hit[1][:0])
