"""Line of sight on the occupancy grid, and the belief grid's precomputed visibility footprints.

Sensors do not see through obstacles. A segment is clear when every cell it passes through is
free: it is sampled every quarter cell, and where two samples sit in diagonal cells the cell
beside the corner that the segment crosses is tested too, so no wall is jumped, even a one-cell
diagonal one.

The search belief lives on a coarser grid (default 1 m). :class:`BeliefGeometry` maps it onto the
occupancy grid once per map: which belief cells hold free space, a representative free point for
each (the free map cell nearest the belief cell's centre), and for each belief cell the set of
belief cells visible from its representative point within the largest sensor range. Sensing then
costs one slice and one distance test per agent and step.

The tests are compiled (numba). For footprints, which test every pair of cells within range
(~2·10⁷ segments on a 1024² map), runs of samples whose cells span a box free of obstacles (a
summed-area-table lookup) need no sampling between their ends; the outcome equals plain sampling
exactly. The geometry is kept in the disk cache (:mod:`searchtrack.world.cache`).
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
from numba import njit

from searchtrack.world.cache import cached_arrays
from searchtrack.world.grid import OccupancyMap


@njit(cache=True, inline="always")
def _blocked(grid: np.ndarray, row: int, col: int) -> bool:
    h, w = grid.shape
    return row < 0 or row >= h or col < 0 or col >= w or grid[row, col]


#: Samples spanned by one summed-area box test in :func:`_clear_sampled`.
_BOX_SAMPLES = 8


@njit(cache=True, inline="always")
def _sample_cell(
    rx: float, ry: float, dx: float, dy: float, res: float, k: int, n: int
) -> tuple[int, int]:
    """(row, col) of sample k of n on the segment from (rx, ry) (map frame) along (dx, dy)."""
    f = k / (n - 1)
    return math.floor((ry + f * dy) / res), math.floor((rx + f * dx) / res)


@njit(cache=True, inline="always")
def _box_free(occ_sum: np.ndarray, row_a: int, col_a: int, row_b: int, col_b: int) -> bool:
    """Whether the box of cells spanned by cells a and b lies in the grid and holds no blocked
    cell; ``occ_sum`` is the (H+1, W+1) summed-area table of the blocked cells."""
    r_lo, r_hi = min(row_a, row_b), max(row_a, row_b)
    c_lo, c_hi = min(col_a, col_b), max(col_a, col_b)
    if r_lo < 0 or c_lo < 0 or r_hi + 1 >= occ_sum.shape[0] or c_hi + 1 >= occ_sum.shape[1]:
        return False
    blocked = (
        occ_sum[r_hi + 1, c_hi + 1]
        - occ_sum[r_lo, c_hi + 1]
        - occ_sum[r_hi + 1, c_lo]
        + occ_sum[r_lo, c_lo]
    )
    return blocked == 0


@njit(cache=True, error_model="numpy")
def _run_clear(
    grid: np.ndarray,
    rx: float,
    ry: float,
    dx: float,
    dy: float,
    res: float,
    n: int,
    k0: int,
    k1: int,
    row: int,
    col: int,
) -> bool:
    """Whether samples k0+1..k1 (sample k0 lies in cell (row, col)) and the corner cells
    between consecutive samples are free."""
    for k in range(k0 + 1, k1 + 1):
        r, c = _sample_cell(rx, ry, dx, dy, res, k, n)
        if _blocked(grid, r, c):
            return False
        if r != row and c != col:
            # The cell beside the corner that the segment enters first, from which of the
            # two boundaries it crosses first (ties: the row-first cell).
            tx = (max(c, col) * res - rx) / dx
            ty = (max(r, row) * res - ry) / dy
            if tx < ty:
                if _blocked(grid, row, c):
                    return False
            elif _blocked(grid, r, col):
                return False
        row, col = r, c
    return True


@njit(cache=True, error_model="numpy")
def _clear_sampled(
    grid: np.ndarray,
    occ_sum: np.ndarray | None,
    ox: float,
    oy: float,
    res: float,
    ax: float,
    ay: float,
    bx: float,
    by: float,
) -> bool:
    """:func:`sampled_clear`, optionally sped up by ``occ_sum``, the summed-area table of
    ``grid``: a run of samples whose cells span a box free of obstacles needs no sampling
    between its ends. Rounding is monotone, so samples k0..k1 and the corner cells tested
    between them all lie in the box spanned by the cells of samples k0 and k1."""
    if not (math.isfinite(ax) and math.isfinite(ay) and math.isfinite(bx) and math.isfinite(by)):
        return False
    dx = bx - ax
    dy = by - ay
    n = max(math.ceil(math.hypot(dx, dy) / (0.25 * res)), 1) + 1
    rx = ax - ox
    ry = ay - oy
    row, col = _sample_cell(rx, ry, dx, dy, res, 0, n)
    if _blocked(grid, row, col):
        return False
    if occ_sum is None:
        return _run_clear(grid, rx, ry, dx, dy, res, n, 0, n - 1, row, col)
    end_row, end_col = _sample_cell(rx, ry, dx, dy, res, n - 1, n)
    if _box_free(occ_sum, row, col, end_row, end_col):
        return True
    k0 = 0
    while k0 < n - 1:
        k1 = min(k0 + _BOX_SAMPLES, n - 1)
        row1, col1 = _sample_cell(rx, ry, dx, dy, res, k1, n)
        if not _box_free(occ_sum, row, col, row1, col1):
            if not _run_clear(grid, rx, ry, dx, dy, res, n, k0, k1, row, col):
                return False
        k0, row, col = k1, row1, col1
    return True


@njit(cache=True)
def sampled_clear(
    grid: np.ndarray, ox: float, oy: float, res: float, ax: float, ay: float, bx: float, by: float
) -> bool:
    """Whether segment a→b [m] crosses only free cells of ``grid`` (True where blocked).

    The segment of length L is sampled at n = max(⌈L / (res/4)⌉, 1) + 1 evenly spaced points,
    ends included: sample k lies in column ⌊((ax − ox) + (k / (n − 1))·(bx − ax)) / res⌋, in
    this floating-point order, and likewise for rows. Consecutive samples therefore lie in the
    same or adjacent cells. Where both row
    and column change between two samples, the segment passes through one of the two cells
    beside the corner; the one it enters first (from which cell boundary it crosses first,
    ties to the row-first cell) is tested too. Cells outside the grid and non-finite points
    count as blocked. ``ox, oy`` is the map origin and ``res`` its cell side [m].
    """
    return _clear_sampled(grid, None, ox, oy, res, ax, ay, bx, by)


@njit(cache=True)
def _segments_clear(
    grid: np.ndarray, ox: float, oy: float, res: float, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    out = np.empty(a.shape[0], dtype=np.bool_)
    for i in range(a.shape[0]):
        out[i] = sampled_clear(grid, ox, oy, res, a[i, 0], a[i, 1], b[i, 0], b[i, 1])
    return out


def segments_clear(
    grid_map: OccupancyMap, grid: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """Whether each segment a[i]→b[i] (N, 2) [m] crosses only free cells of ``grid``.

    Every cell the segment passes through is tested (:func:`sampled_clear`); points outside
    the map count as blocked. A single segment takes the exact traversal of
    :func:`segment_clear` instead.
    """
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if len(a) == 1:
        return np.array([segment_clear(grid_map, grid, a[0], b[0])])
    ox, oy = grid_map.origin_m
    return _segments_clear(grid, float(ox), float(oy), float(grid_map.resolution_m), a, b)


@njit(cache=True)
def clear_line(
    grid: np.ndarray, ox: float, oy: float, res: float, ax: float, ay: float, bx: float, by: float
) -> bool:
    """Exact grid traversal from a to b (both in metres) on ``grid`` (True = blocked)."""
    h, w = grid.shape
    x = (ax - ox) / res
    y = (ay - oy) / res
    ex = (bx - ox) / res
    ey = (by - oy) / res
    col = math.floor(x)
    row = math.floor(y)
    end_col = math.floor(ex)
    end_row = math.floor(ey)
    dx = ex - x
    dy = ey - y
    step_c = 1 if dx > 0 else -1
    step_r = 1 if dy > 0 else -1
    inf = 1e300
    t_dc = abs(1.0 / dx) if dx != 0 else inf
    t_dr = abs(1.0 / dy) if dy != 0 else inf
    if dx > 0:
        t_c = (col + 1 - x) * t_dc
    elif dx < 0:
        t_c = (x - col) * t_dc
    else:
        t_c = inf
    if dy > 0:
        t_r = (row + 1 - y) * t_dr
    elif dy < 0:
        t_r = (y - row) * t_dr
    else:
        t_r = inf
    n = abs(end_col - col) + abs(end_row - row) + 1
    for _ in range(n):
        if row < 0 or row >= h or col < 0 or col >= w or grid[row, col]:
            return False
        if col == end_col and row == end_row:
            return True
        if t_c < t_r:
            col += step_c
            t_c += t_dc
        else:
            row += step_r
            t_r += t_dr
    return True


@njit(cache=True)
def _flat_indices(
    xy: np.ndarray, x0: float, y0: float, inv: float, rows: int, cols: int
) -> tuple[np.ndarray, bool]:
    """:meth:`BeliefGeometry._flat_of` of points (K, 2), compiled: the same arithmetic, each
    coordinate truncated and clipped onto the grid. Returns False as well when some point is
    not finite or too far out to truncate exactly (numpy's conversion then decides)."""
    out = np.empty(xy.shape[0], dtype=np.int64)
    for i in range(xy.shape[0]):
        fx = (xy[i, 0] - x0) * inv
        fy = (xy[i, 1] - y0) * inv
        if not (abs(fx) < 2.0**62 and abs(fy) < 2.0**62):
            return out, False
        c = min(max(int(fx), 0), cols - 1)
        r = min(max(int(fy), 0), rows - 1)
        out[i] = r * cols + c
    return out, True


def segment_clear(grid_map: OccupancyMap, grid: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """:func:`segments_clear` for one segment: an exact grid traversal (Amanatides & Woo),
    cell by cell, cheaper than array set-up for the short segments agents check each step."""
    ox, oy = grid_map.origin_m
    return bool(
        clear_line(
            grid, ox, oy, grid_map.resolution_m, float(a[0]), float(a[1]), float(b[0]), float(b[1])
        )
    )


#: How many teams' range cuts a geometry keeps (:meth:`BeliefGeometry.range_cuts`).
CUT_CACHE_SIZE = 4


class BeliefGeometry:
    """The belief grid laid over a map, with visibility footprints.

    Everything here depends only on the map and the arguments, so it is kept in the disk cache
    (:mod:`searchtrack.world.cache`); all arrays are read-only.

    Args:
        grid_map: the map (its raw obstacles block sight).
        resolution_m: belief cell side [m].
        max_range_m: the largest sensor range any agent may have [m].
        occlusion: when False, footprints ignore obstacles (range-only sensing).

    Attributes:
        shape: belief grid shape (rows, cols).
        n_cells: number of belief cells that hold free space (the belief vector's length).
        cell_xy: (n_cells, 2) representative free point of each belief cell [m].
        cell_index: (rows, cols) int array, belief vector index or -1 for all-obstacle cells.
        fp_ptr, fp_cells, fp_dist: CSR footprints; cells visible from cell i are
            ``fp_cells[fp_ptr[i]:fp_ptr[i+1]]`` at distances ``fp_dist[...]`` [m], sorted by
            distance.
    """

    def __init__(
        self,
        grid_map: OccupancyMap,
        resolution_m: float = 1.0,
        max_range_m: float = 8.0,
        occlusion: bool = True,
    ) -> None:
        self.map = grid_map
        self._cut_cache: dict[bytes, np.ndarray] = {}  # range cuts of the last few teams
        self.resolution_m = float(resolution_m)
        self.max_range_m = float(max_range_m)
        self.occlusion = occlusion
        w_m, h_m = grid_map.size_m
        self.shape = (
            int(np.ceil(h_m / self.resolution_m - 1e-9)),
            int(np.ceil(w_m / self.resolution_m - 1e-9)),
        )
        params = {
            "resolution_m": self.resolution_m,
            "max_range_m": self.max_range_m,
            "occlusion": bool(occlusion),
        }
        arrays = cached_arrays("belief", grid_map, params, self._build_arrays)
        self.cell_flat = arrays["cell_flat"]
        self.n_cells = int(self.cell_flat.size)
        self.cell_xy = arrays["cell_xy"]
        self.cell_rc = arrays["cell_rc"]
        self.cell_index = arrays["cell_index"]
        self._nearest_cell = arrays["nearest_cell"]
        self._nearest_flat = self._nearest_cell.ravel()
        self._index_flat = self.cell_index.ravel()
        # Share of each belief cell that is free (for plots and for weighting, if wanted).
        self.free_share = arrays["free_share"]
        # 8-neighbours in the belief grid, -1 where absent (for frontier tests).
        self.neighbours = arrays["neighbours"]
        self.fp_ptr = arrays["fp_ptr"]
        self.fp_cells = arrays["fp_cells"]
        self.fp_dist = arrays["fp_dist"]

    def _build_arrays(self) -> dict[str, np.ndarray]:
        """Compute every cached array from the map (needs only ``map``, ``shape`` and the
        arguments set)."""
        from scipy import ndimage  # only to build (the disk cache keeps the result)

        grid_map = self.map
        rows, cols = self.shape
        # Map cells -> belief cells; pick per belief cell the free map cell nearest its centre.
        free_r, free_c = np.nonzero(~grid_map.occupied)
        free_xy = grid_map.to_world(np.stack([free_r, free_c], axis=1))
        bcell = self._cell_of(free_xy)
        bflat = bcell[:, 0] * cols + bcell[:, 1]
        centre = self._centre(bcell)
        d2 = ((free_xy - centre) ** 2).sum(axis=1)
        order = np.lexsort((d2, bflat))
        first = np.ones(order.size, dtype=bool)
        first[1:] = bflat[order][1:] != bflat[order][:-1]
        chosen = order[first]
        cell_flat = bflat[chosen]
        n_cells = int(chosen.size)
        cell_xy = free_xy[chosen]
        cell_rc = np.stack(np.divmod(cell_flat, cols), axis=1)
        cell_index = np.full(self.shape, -1, dtype=np.int64)
        cell_index.ravel()[cell_flat] = np.arange(n_cells)
        _, near = ndimage.distance_transform_edt(cell_index < 0, return_indices=True)
        counts = np.bincount(bflat, minlength=rows * cols)
        per_cell = (self.resolution_m / grid_map.resolution_m) ** 2
        fp_ptr, fp_cells, fp_dist = self._footprints(cell_xy, cell_rc, cell_index)
        return {
            "cell_flat": cell_flat,
            "cell_xy": cell_xy,
            "cell_rc": cell_rc,
            "cell_index": cell_index,
            "nearest_cell": cell_index[near[0], near[1]],
            "free_share": np.minimum(counts[cell_flat] / per_cell, 1.0),
            "neighbours": _neighbours(cell_rc, cell_index),
            "fp_ptr": fp_ptr,
            "fp_cells": fp_cells,
            "fp_dist": fp_dist,
        }

    # ------------------------------------------------------------------ geometry helpers
    def _cell_of(self, xy: np.ndarray) -> np.ndarray:
        x0, y0 = self.map.origin_m
        col = np.floor((xy[..., 0] - x0) / self.resolution_m).astype(np.int64)
        row = np.floor((xy[..., 1] - y0) / self.resolution_m).astype(np.int64)
        row = np.clip(row, 0, self.shape[0] - 1)
        col = np.clip(col, 0, self.shape[1] - 1)
        return np.stack([row, col], axis=-1)

    def _centre(self, cells: np.ndarray) -> np.ndarray:
        x0, y0 = self.map.origin_m
        return np.stack(
            [
                x0 + (cells[..., 1] + 0.5) * self.resolution_m,
                y0 + (cells[..., 0] + 0.5) * self.resolution_m,
            ],
            axis=-1,
        )

    def _flat_of(self, xy: np.ndarray) -> np.ndarray:
        """Flat belief-grid index (row * cols + col) of points, clipped onto the grid."""
        xy = np.asarray(xy, dtype=float)
        x0, y0 = self.map.origin_m
        inv = 1.0 / self.resolution_m
        rows, cols = self.shape
        if xy.shape == (2,):  # one point (most calls): the same arithmetic on Python floats
            x, y = xy.tolist()
            fx, fy = (x - x0) * inv, (y - y0) * inv
            if abs(fx) < 2.0**62 and abs(fy) < 2.0**62:  # finite and exact as integers
                c = min(max(int(fx), 0), cols - 1)
                r = min(max(int(fy), 0), rows - 1)
                return cast(np.ndarray, np.int64(r * cols + c))  # as a 0-d batch gives
        if xy.ndim == 2 and xy.shape[1] == 2 and xy.dtype == np.float64:
            flat, exact = _flat_indices(xy, float(x0), float(y0), inv, rows, cols)
            if exact:
                return flat
        # Truncation equals floor for x >= 0; points further left are clipped anyway.
        col = ((xy[..., 0] - x0) * inv).astype(np.int64)
        row = ((xy[..., 1] - y0) * inv).astype(np.int64)
        col = np.minimum(np.maximum(col, 0), cols - 1)
        row = np.minimum(np.maximum(row, 0), rows - 1)
        return row * cols + col

    def index_at(self, xy: np.ndarray) -> np.ndarray:
        """Belief index of each world point (..., 2); -1 where the belief cell has no free space."""
        return self._index_flat[self._flat_of(xy)]

    def nearest_index(self, xy: np.ndarray) -> np.ndarray:
        """Belief index of each point, falling back to the nearest cell with free space."""
        return self._nearest_flat[self._flat_of(xy)]

    def grid_of(self, values: np.ndarray, fill: float = np.nan) -> np.ndarray:
        """Belief vector (n_cells,) laid out as the belief grid (rows, cols), ``fill`` elsewhere."""
        out = np.full(self.shape[0] * self.shape[1], fill, dtype=float)
        out[self.cell_flat] = values
        return out.reshape(self.shape)

    # ------------------------------------------------------------------ footprints
    def _footprints(
        self, cell_xy: np.ndarray, cell_rc: np.ndarray, cell_index: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CSR footprints: belief cells within ``max_range_m`` of each cell's representative
        point and, with occlusion, in its line of sight (:func:`_footprint_kernel`)."""
        reach = self.max_range_m + self.resolution_m * np.sqrt(2.0)
        span = int(np.ceil(reach / self.resolution_m))
        dr, dc = np.mgrid[-span : span + 1, -span : span + 1]
        keep = np.hypot(dr, dc) * self.resolution_m <= reach + self.resolution_m
        ox, oy = self.map.origin_m
        occupied = self.map.occupied
        occ_sum = np.zeros((occupied.shape[0] + 1, occupied.shape[1] + 1), dtype=np.int64)
        occ_sum[1:, 1:] = occupied.cumsum(axis=0, dtype=np.int64).cumsum(axis=1)
        return _footprint_kernel(
            cell_xy,
            cell_rc,
            cell_index,
            dr[keep].astype(np.int64),
            dc[keep].astype(np.int64),
            self.max_range_m,
            bool(self.occlusion and self.map.occupied.any()),
            occupied,
            occ_sum,
            float(ox),
            float(oy),
            float(self.map.resolution_m),
        )

    def range_cuts(self, ranges_m: np.ndarray) -> np.ndarray:
        """cut[a, c]: how many of cell c's footprint entries (sorted by distance) lie within
        ``ranges_m[a]``; the view of a sensor of that range from cell c is their first entries.

        Read-only; the last few teams' cuts are kept, since the sensor and every part of a
        method (each agent, HQ) ask for the same team's."""
        ranges = np.atleast_1d(np.asarray(ranges_m, dtype=float))
        key = ranges.tobytes()
        cache = self._cut_cache
        cut = cache.get(key)
        if cut is None:
            levels, which = np.unique(ranges.astype(np.float32), return_inverse=True)
            cut = _range_cuts(self.fp_ptr, self.fp_dist, levels, which.ravel())
            cut.flags.writeable = False
            while len(cache) >= CUT_CACHE_SIZE:
                cache.pop(next(iter(cache)))
            cache[key] = cut
        return cut

    def footprint(self, cell: int, range_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Belief cells visible from belief cell ``cell`` within ``range_m``, with distances."""
        lo, hi = self.fp_ptr[cell], self.fp_ptr[cell + 1]
        d = self.fp_dist[lo:hi]
        n = int(np.searchsorted(d, range_m, side="right"))
        return self.fp_cells[lo : lo + n], d[:n]


def _neighbours(cell_rc: np.ndarray, cell_index: np.ndarray) -> np.ndarray:
    """(n_cells, 8) indices of each cell's 8-neighbours in the belief grid, -1 where absent."""
    rows, cols = cell_index.shape
    r, c = cell_rc[:, 0], cell_rc[:, 1]
    out = np.full((len(cell_rc), 8), -1, dtype=np.int64)
    k = 0
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == 0 and dc == 0:
                continue
            r2, c2 = r + dr, c + dc
            ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
            out[ok, k] = cell_index[r2[ok], c2[ok]]
            k += 1
    return out


@njit(cache=True, error_model="numpy")
def _footprint_kernel(
    cell_xy: np.ndarray,
    cell_rc: np.ndarray,
    cell_index: np.ndarray,
    off_r: np.ndarray,
    off_c: np.ndarray,
    max_range_m: float,
    occlusion: bool,
    occupied: np.ndarray,
    occ_sum: np.ndarray,
    ox: float,
    oy: float,
    res: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR footprints (ptr, cells, dist [m] as float32) of every belief cell.

    Cell j is in cell i's footprint when it is at one of the offsets (off_r, off_c) from i, its
    representative point lies within ``max_range_m`` of i's and, with ``occlusion``, the
    segment between them is clear (:func:`sampled_clear` on ``occupied``, sped up by
    ``occ_sum``, its summed-area table).
    Entries are sorted by distance, ties kept in offset order (a stable sort).
    """
    n = cell_xy.shape[0]
    n_off = off_r.size
    rows, cols = cell_index.shape
    near2 = (max_range_m * (1.0 - 1e-9)) ** 2
    far2 = (max_range_m * (1.0 + 1e-9)) ** 2
    seen = np.zeros((n, n_off), dtype=np.bool_)
    counts = np.zeros(n, dtype=np.int64)
    for i in range(n):
        xi, yi = cell_xy[i, 0], cell_xy[i, 1]
        found = 0
        for k in range(n_off):
            r2 = cell_rc[i, 0] + off_r[k]
            c2 = cell_rc[i, 1] + off_c[k]
            if r2 < 0 or r2 >= rows or c2 < 0 or c2 >= cols:
                continue
            j = cell_index[r2, c2]
            if j < 0:
                continue
            xj, yj = cell_xy[j, 0], cell_xy[j, 1]
            dx, dy = xj - xi, yj - yi
            d2 = dx * dx + dy * dy
            # The squared distance settles all but a thin band round the range; hypot, whose
            # rounding decides there, is slower.
            if d2 > far2 or (d2 >= near2 and not math.hypot(dx, dy) <= max_range_m):
                continue
            if occlusion and not _clear_sampled(occupied, occ_sum, ox, oy, res, xi, yi, xj, yj):
                continue
            seen[i, k] = True
            found += 1
        counts[i] = found
    ptr = np.zeros(n + 1, dtype=np.int64)
    ptr[1:] = np.cumsum(counts)
    cells = np.empty(ptr[n], dtype=np.int64)
    dist = np.empty(ptr[n], dtype=np.float32)
    js = np.empty(n_off, dtype=np.int64)
    ds = np.empty(n_off, dtype=np.float64)
    for i in range(n):
        m = counts[i]
        q = 0
        for k in range(n_off):
            if seen[i, k]:
                j = cell_index[cell_rc[i, 0] + off_r[k], cell_rc[i, 1] + off_c[k]]
                js[q] = j
                ds[q] = math.hypot(cell_xy[j, 0] - cell_xy[i, 0], cell_xy[j, 1] - cell_xy[i, 1])
                q += 1
        order = np.argsort(ds[:m], kind="mergesort")
        base = ptr[i]
        for q in range(m):
            cells[base + q] = js[order[q]]
            dist[base + q] = np.float32(ds[order[q]])
    return ptr, cells, dist


@njit(cache=True)
def _range_cuts(
    ptr: np.ndarray, dist: np.ndarray, levels: np.ndarray, which: np.ndarray
) -> np.ndarray:
    """cut[a, c]: how many of ``dist[ptr[c]:ptr[c+1]]`` are at most ``levels[which[a]]``.

    ``levels`` are ascending (NaN last). Each entry is counted once, at the first level that
    reaches it, then counts are summed over levels: exact whatever the entries' order, in
    O(entries · log levels)."""
    n = ptr.size - 1
    n_lev = levels.size
    cut = np.zeros((which.size, n), dtype=np.int64)
    count = np.zeros(n_lev, dtype=np.int64)
    for c in range(n):
        count[:] = 0
        for e in range(ptr[c], ptr[c + 1]):
            b = np.searchsorted(levels, dist[e])
            if b < n_lev:
                count[b] += 1
        for b in range(1, n_lev):
            count[b] += count[b - 1]
        for a in range(which.size):
            if not math.isnan(levels[which[a]]):  # d <= NaN never holds
                cut[a, c] = count[which[a]]
    return cut


def geometry_for(
    grid_map: OccupancyMap, resolution_m: float, max_range_m: float, occlusion: bool
) -> BeliefGeometry:
    """The cached :class:`BeliefGeometry` of a map (one per resolution, range and occlusion)."""
    key = ("belief", round(resolution_m, 9), round(max_range_m, 6), bool(occlusion))
    cache = grid_map._cache
    if key not in cache:
        cache[key] = BeliefGeometry(grid_map, resolution_m, max_range_m, occlusion)
    return cache[key]


def distance_to_obstacles(grid_map: OccupancyMap) -> np.ndarray:
    """Distance [m] from each cell centre to the nearest obstacle cell centre (cached)."""
    key = ("edt",)
    if key not in grid_map._cache:
        if grid_map.occupied.any():
            from scipy import ndimage  # imported when first needed (a tenth of a second)

            d = ndimage.distance_transform_edt(~grid_map.occupied) * grid_map.resolution_m
        else:
            d = np.full(grid_map.shape, np.inf)
        grid_map._cache[key] = d
    return grid_map._cache[key]
