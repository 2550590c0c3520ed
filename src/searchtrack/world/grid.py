"""Occupancy grids: the static map agents and targets move in.

Convention used throughout the package: ``occupied[row, col]`` is True for an obstacle; row 0 is
the bottom of the map (smallest y) and column 0 the left (smallest x). A cell's centre is at
``origin + (col + 0.5, row + 0.5) * resolution``. Loaders flip image-like files (MovingAI text,
PNG) so that the picture keeps its orientation when drawn with the y axis pointing up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from searchtrack.errors import MapError


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A boolean occupancy grid with its metric frame.

    Attributes:
        occupied: (H, W) bool, True where the cell is an obstacle.
        resolution_m: cell side [m].
        origin_m: world coordinates of the lower-left corner of cell (0, 0) [m].
        name: short name (built-in environment name or file stem).
        source: where the grid came from (file path or description), for reports.
    """

    occupied: np.ndarray
    resolution_m: float
    origin_m: tuple[float, float] = (0.0, 0.0)
    name: str = "map"
    source: str = ""
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        occ = np.ascontiguousarray(self.occupied, dtype=bool)
        if occ.ndim != 2 or occ.shape[0] < 2 or occ.shape[1] < 2:
            raise MapError(f"{self.name}: a map needs a 2D grid of at least 2x2 cells")
        if not np.isfinite(self.resolution_m) or self.resolution_m <= 0:
            raise MapError(f"{self.name}: resolution must be a positive number of metres")
        occ.setflags(write=False)
        object.__setattr__(self, "occupied", occ)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (rows, cols)."""
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def size_m(self) -> tuple[float, float]:
        """Map extent (width, height) [m]."""
        h, w = self.shape
        return (w * self.resolution_m, h * self.resolution_m)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) [m], the bounds for plotting."""
        w, h = self.size_m
        x0, y0 = self.origin_m
        return (x0, x0 + w, y0, y0 + h)

    @property
    def obstacle_fraction(self) -> float:
        """Share of cells that are obstacles."""
        return float(self.occupied.mean())

    def to_cell(self, xy: np.ndarray) -> np.ndarray:
        """World points (..., 2) [m] to cells (..., 2) as (row, col); may be out of bounds."""
        xy = np.asarray(xy, dtype=float)
        col = np.floor((xy[..., 0] - self.origin_m[0]) / self.resolution_m).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin_m[1]) / self.resolution_m).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def to_world(self, cells: np.ndarray) -> np.ndarray:
        """Cells (..., 2) as (row, col) to the world coordinates of their centres (..., 2) [m]."""
        cells = np.asarray(cells)
        x = self.origin_m[0] + (cells[..., 1] + 0.5) * self.resolution_m
        y = self.origin_m[1] + (cells[..., 0] + 0.5) * self.resolution_m
        return np.stack([x, y], axis=-1)

    def in_bounds(self, cells: np.ndarray) -> np.ndarray:
        """Mask of cells (..., 2) that lie inside the grid."""
        cells = np.asarray(cells)
        h, w = self.shape
        return (
            (cells[..., 0] >= 0) & (cells[..., 0] < h) & (cells[..., 1] >= 0) & (cells[..., 1] < w)
        )

    def is_free(self, xy: np.ndarray, grid: np.ndarray | None = None) -> np.ndarray:
        """Mask of world points (..., 2) in a free cell of ``grid`` (default: this map)."""
        grid = self.occupied if grid is None else grid
        xy = np.asarray(xy, dtype=float)
        flat = np.ascontiguousarray(xy.reshape(-1, 2))
        ox, oy = self.origin_m
        return _free_at(grid, flat, float(ox), float(oy), float(self.resolution_m)).reshape(
            xy.shape[:-1]
        )

    def inflated(self, radius_m: float) -> np.ndarray:
        """Obstacles grown by ``radius_m`` (the agent radius), for planning; cached per radius.

        A free cell is blocked when its centre is closer than ``radius_m`` to some obstacle
        cell (the distance from a point to a square cell, corners included). A radius of at
        most half a cell blocks no orthogonal neighbour of an obstacle, and one below √2/2 of a
        cell no diagonal neighbour: a point robot at the cell centre is far enough from the wall.
        """
        key = ("inflated", round(float(radius_m), 9))
        if key not in self._cache:
            if radius_m <= 0 or not self.occupied.any():
                grid = self.occupied.copy()
            else:
                res = self.resolution_m
                k = int(np.ceil(radius_m / res)) + 1
                off = np.arange(-k, k + 1)
                gap_r = np.maximum(np.abs(off)[:, None] * res - res / 2, 0.0)
                gap_c = np.maximum(np.abs(off)[None, :] * res - res / 2, 0.0)
                footprint = np.hypot(gap_r, gap_c) < radius_m
                grid = dilated(self.occupied, footprint)
            grid.setflags(write=False)
            self._cache[key] = grid
        return self._cache[key]

    def largest_component(self, grid: np.ndarray | None = None) -> np.ndarray:
        """Mask of the largest 8-connected free component of ``grid`` (default: this map)."""
        grid = self.occupied if grid is None else grid
        key = ("component", hash(np.packbits(grid).tobytes()), grid.shape)
        if key not in self._cache:
            from scipy import ndimage  # only here: importing it costs a tenth of a second

            labels, n = ndimage.label(~grid, structure=np.ones((3, 3), dtype=bool))
            if n == 0:
                raise MapError(f"{self.name}: the map has no free cell")
            sizes = np.bincount(labels.ravel())
            sizes[0] = 0
            comp = labels == int(np.argmax(sizes))
            comp.setflags(write=False)
            self._cache[key] = comp
        return self._cache[key]

    def fingerprint(self) -> str:
        """A short hash of everything that defines the grid (obstacle cells, shape, resolution,
        origin; not the name or source), to key caches of map-derived data. Cached: the grid is
        read-only."""
        key = ("fingerprint",)
        if key not in self._cache:
            import hashlib

            h = hashlib.sha1()
            h.update(np.packbits(self.occupied).tobytes())
            h.update(np.asarray([*self.shape, self.resolution_m, *self.origin_m]).tobytes())
            self._cache[key] = h.hexdigest()[:16]
        return self._cache[key]


@njit(cache=True)
def _free_at(grid: np.ndarray, xy: np.ndarray, ox: float, oy: float, res: float) -> np.ndarray:
    """Whether each point (K, 2) lies in a cell of ``grid`` that is in bounds and not blocked
    (the cell as :meth:`OccupancyMap.to_cell` finds it)."""
    h, w = grid.shape
    out = np.zeros(xy.shape[0], dtype=np.bool_)
    for i in range(xy.shape[0]):
        col = math.floor((xy[i, 0] - ox) / res)
        row = math.floor((xy[i, 1] - oy) / res)
        out[i] = 0 <= row < h and 0 <= col < w and not grid[row, col]
    return out


def dilated(grid: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """``grid`` (H, W, bool) grown by a symmetric ``footprint`` (odd square, bool) centred on
    each cell, outside the grid counting as free: what ``scipy.ndimage.binary_dilation(grid,
    structure=footprint)`` gives, without importing scipy.ndimage on every start (a mission on
    a cached map needs nothing else from it)."""
    k = footprint.shape[0] // 2
    h, w = grid.shape
    padded = np.zeros((h + 2 * k, w + 2 * k), dtype=bool)
    padded[k : k + h, k : k + w] = grid
    out = np.zeros((h, w), dtype=bool)
    for dr, dc in zip(*np.nonzero(footprint), strict=True):
        out |= padded[dr : dr + h, dc : dc + w]
    return out
