"""Frontiers of the search belief (SPEC 8; paper §4.2.3).

A frontier cell is a *known* cell (p < 0.5 − u) with at least one *unknown* 8-neighbour
(|p − 0.5| ≤ u). Frontier cells that touch (8-connectivity) form a cluster; a cluster's goal is
its cell nearest the cluster's centroid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from searchtrack.world.visibility import BeliefGeometry


def frontier_mask(p: np.ndarray, neighbours: np.ndarray, unknown_threshold: float) -> np.ndarray:
    """Frontier cells of belief ``p`` (n_cells,); ``neighbours`` (n_cells, 8), −1 for none."""
    known = p < 0.5 - unknown_threshold
    unknown = np.abs(p - 0.5) <= unknown_threshold
    ext = np.append(unknown, False)  # index −1 reads this False
    return known & ext[neighbours].any(axis=1)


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
    labels, n = ndimage.label(grid, structure=np.ones((3, 3), dtype=bool))
    lab = labels[rc[:, 0], rc[:, 1]]
    if max_extent_m is not None:
        tile = max(1, round(max_extent_m / geometry.resolution_m))
        tiles_per_row = geometry.shape[1] // tile + 1
        key = (
            lab.astype(np.int64) * (geometry.shape[0] // tile + 1) + rc[:, 0] // tile
        ) * tiles_per_row
        key += rc[:, 1] // tile
        _, lab = np.unique(key, return_inverse=True)
        lab = lab + 1
        n = int(lab.max())
    order = np.argsort(lab, kind="stable")
    lab_sorted, idx_sorted = lab[order], idx[order]
    bounds = np.searchsorted(lab_sorted, np.arange(1, n + 2))
    out = []
    for k in range(n):
        cells = idx_sorted[bounds[k] : bounds[k + 1]]
        xy = geometry.cell_xy[cells]
        c = xy.mean(axis=0)
        goal = int(cells[np.argmin(((xy - c) ** 2).sum(axis=1))])
        out.append(FrontierCluster(cells, goal, c))
    return out
