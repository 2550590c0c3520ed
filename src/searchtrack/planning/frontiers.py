"""Frontiers of the search belief (SPEC 8; paper §4.2.3).

A frontier cell is a *known* cell (p < 0.5 − u) with at least one *unknown* 8-neighbour
(|p − 0.5| ≤ u). Frontier cells that touch (8-connectivity) form a cluster; a cluster's goal is
its cell nearest the cluster's centroid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from searchtrack.arrays import unique_ints_inverse
from searchtrack.world.visibility import BeliefGeometry


def frontier_mask(p: np.ndarray, neighbours: np.ndarray, unknown_threshold: float) -> np.ndarray:
    """Frontier cells of belief ``p`` (n_cells,); ``neighbours`` (n_cells, 8), −1 for none."""
    return _frontier_mask(np.asarray(p, dtype=float), neighbours, float(unknown_threshold))


@njit(cache=True)
def _frontier_mask(p: np.ndarray, neighbours: np.ndarray, u: float) -> np.ndarray:
    """Known cells (p < 0.5 − u) with an unknown 8-neighbour (|p − 0.5| ≤ u), in one pass."""
    out = np.zeros(p.size, dtype=np.bool_)
    for c in range(p.size):
        if not p[c] < 0.5 - u:
            continue
        for k in range(neighbours.shape[1]):
            j = neighbours[c, k]
            if j >= 0 and abs(p[j] - 0.5) <= u:
                out[c] = True
                break
    return out


@dataclass(frozen=True)
class FrontierCluster:
    """A connected group of frontier cells and its goal cell."""

    cells: np.ndarray  # belief cell indices
    goal: int  # the member nearest the centroid
    centroid: np.ndarray  # (2,) [m]

    @property
    def size(self) -> int:
        """Number of cells."""
        return int(self.cells.size)


def frontier_clusters(
    mask: np.ndarray, geometry: BeliefGeometry, max_extent_m: float | None = None
) -> list[FrontierCluster]:
    """Cluster frontier cells by 8-connectivity on the belief grid.

    With ``max_extent_m``, connected clusters are also cut along a square tiling of that side,
    so a long frontier (the ring round an explored disc is one connected cluster) gives several
    goals along it rather than one goal at its far-off centroid.
    """
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    grid = np.zeros(geometry.shape, dtype=bool)
    rc = geometry.cell_rc[idx]
    grid[rc[:, 0], rc[:, 1]] = True
    labels, n = _label8(grid)
    lab = labels[rc[:, 0], rc[:, 1]]
    if max_extent_m is not None:
        tile = max(1, round(max_extent_m / geometry.resolution_m))
        tiles_per_row = geometry.shape[1] // tile + 1
        key = (
            lab.astype(np.int64) * (geometry.shape[0] // tile + 1) + rc[:, 0] // tile
        ) * tiles_per_row
        key += rc[:, 1] // tile
        _, lab = unique_ints_inverse(key)
        lab = lab + 1
        n = int(lab.max())
    order = np.argsort(lab, kind="stable")
    lab_sorted, idx_sorted = lab[order], idx[order]
    bounds = np.searchsorted(lab_sorted, np.arange(1, n + 2))
    centroid, goal = _centroids(geometry.cell_xy, idx_sorted, bounds)
    b, g = bounds.tolist(), goal.tolist()
    return [FrontierCluster(idx_sorted[b[k] : b[k + 1]], g[k], centroid[k]) for k in range(n)]


@njit(cache=True)
def _label8(grid: np.ndarray) -> tuple[np.ndarray, int]:
    """8-connected components of ``grid`` (bool), numbered 1.. in the raster order of their
    first cell, 0 elsewhere: what ``scipy.ndimage.label`` with a 3×3 structure returns."""
    rows, cols = grid.shape
    lab = np.zeros((rows, cols), dtype=np.int32)
    stack = np.empty(rows * cols, dtype=np.int64)
    n = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if not grid[r0, c0] or lab[r0, c0] != 0:
                continue
            n += 1
            lab[r0, c0] = n
            stack[0] = r0 * cols + c0
            top = 1
            while top:
                top -= 1
                r, c = divmod(stack[top], cols)
                for rr in range(max(r - 1, 0), min(r + 2, rows)):
                    for cc in range(max(c - 1, 0), min(c + 2, cols)):
                        if grid[rr, cc] and lab[rr, cc] == 0:
                            lab[rr, cc] = n
                            stack[top] = rr * cols + cc
                            top += 1
    return lab, n


@njit(cache=True)
def _centroids(
    cell_xy: np.ndarray, members: np.ndarray, bounds: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per cluster (members[bounds[k]:bounds[k+1]]): the centroid, member coordinates added in
    order and divided by their number, and the member nearest it (the first on ties)."""
    n = bounds.size - 1
    centroid = np.empty((n, 2))
    goal = np.empty(n, dtype=np.int64)
    for k in range(n):
        lo, hi = bounds[k], bounds[k + 1]
        sx = 0.0
        sy = 0.0
        for i in range(lo, hi):
            sx += cell_xy[members[i], 0]
            sy += cell_xy[members[i], 1]
        cx, cy = sx / (hi - lo), sy / (hi - lo)
        centroid[k, 0], centroid[k, 1] = cx, cy
        best, best_d = members[lo], np.inf
        for i in range(lo, hi):
            c = members[i]
            dx, dy = cell_xy[c, 0] - cx, cell_xy[c, 1] - cy
            d = dx * dx + dy * dy
            if d < best_d:
                best, best_d = c, d
        goal[k] = best
    return centroid, goal
