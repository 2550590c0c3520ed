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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import ndimage

from searchtrack.world.grid import OccupancyMap

_CHUNK = 1 << 16


def _crosses_blocked(
    grid_map: OccupancyMap, grid: np.ndarray, a: np.ndarray, d: np.ndarray, frac: np.ndarray
) -> np.ndarray:
    """For segments a + f·d sampled at fractions ``frac`` (S, m), whether any blocks.

    Samples are less than a cell apart, so consecutive samples are in the same or adjacent
    cells; where both row and column change, the segment also passes through one of the two
    cells beside the corner, found from which cell boundary it crosses first. Every cell the
    segment crosses is therefore tested (ties at an exact corner count as the row-first cell).
    """
    res = grid_map.resolution_m
    x0, y0 = grid_map.origin_m
    h, w = grid.shape
    fx = a[:, 0, None] - x0 + frac * d[:, 0, None]
    fy = a[:, 1, None] - y0 + frac * d[:, 1, None]
    col = np.floor(fx / res).astype(np.int64)
    row = np.floor(fy / res).astype(np.int64)

    def blocked_at(r: np.ndarray, c: np.ndarray) -> np.ndarray:
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        out = ~inside
        out[inside] = grid[r[inside], c[inside]]
        return out

    hit: np.ndarray = np.asarray(blocked_at(row, col).any(axis=1))
    r0, r1, c0, c1 = row[:, :-1], row[:, 1:], col[:, :-1], col[:, 1:]
    diag = (r0 != r1) & (c0 != c1)
    if diag.any():
        si, ki = np.nonzero(diag)
        xb = np.maximum(c0[si, ki], c1[si, ki]) * res
        yb = np.maximum(r0[si, ki], r1[si, ki]) * res
        ax, ay = a[si, 0] - x0, a[si, 1] - y0
        dx, dy = d[si, 0], d[si, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = (xb - ax) / dx
            ty = (yb - ay) / dy
        x_first = tx < ty
        mid_r = np.where(x_first, r0[si, ki], r1[si, ki])
        mid_c = np.where(x_first, c1[si, ki], c0[si, ki])
        mid_hit = blocked_at(mid_r, mid_c)
        if mid_hit.any():
            hit[np.unique(si[mid_hit])] = True
    return hit


def segments_clear(
    grid_map: OccupancyMap, grid: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """Whether each segment a[i]→b[i] (N, 2) [m] crosses only free cells of ``grid``.

    Every cell the segment passes through is tested; points outside the map count as blocked.
    """
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if len(a) == 1:
        return np.array([segment_clear(grid_map, grid, a[0], b[0])])
    out = np.ones(len(a), dtype=bool)
    if len(a) == 0:
        return out
    step = 0.25 * grid_map.resolution_m
    d = b - a
    n_samples = np.maximum(np.ceil(np.hypot(*d.T) / step).astype(np.int64), 1) + 1
    # Group segments so that each chunk is one rectangular (segments x samples) array.
    order = np.argsort(n_samples, kind="stable")
    start = 0
    while start < len(order):
        m = n_samples[order[start]]
        stop = start + max(1, min(len(order) - start, _CHUNK // int(m)))
        idx = order[start:stop]
        m = int(n_samples[idx].max())
        # Shorter segments in the chunk repeat their end point.
        frac = np.minimum(np.arange(m)[None, :] / (n_samples[idx, None] - 1), 1.0)
        out[idx] = ~_crosses_blocked(grid_map, grid, a[idx], d[idx], frac)
        start = stop
    return out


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
        res_map = grid_map.resolution_m
        w_m, h_m = grid_map.size_m
        rows, cols = (
            int(np.ceil(h_m / resolution_m - 1e-9)),
            int(np.ceil(w_m / resolution_m - 1e-9)),
        )
        self.shape = (rows, cols)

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
        self.cell_flat = bflat[chosen]
        self.n_cells = int(chosen.size)
        self.cell_xy = free_xy[chosen]
        self.cell_rc = np.stack(np.divmod(self.cell_flat, cols), axis=1)
        self.cell_index = np.full(self.shape, -1, dtype=np.int64)
        self.cell_index.ravel()[self.cell_flat] = np.arange(self.n_cells)
        _, near = ndimage.distance_transform_edt(self.cell_index < 0, return_indices=True)
        self._nearest_cell = self.cell_index[near[0], near[1]]
        self._nearest_flat = self._nearest_cell.ravel()
        self._index_flat = self.cell_index.ravel()
        # Share of each belief cell that is free (for plots and for weighting, if wanted).
        counts = np.bincount(bflat, minlength=rows * cols)
        per_cell = (resolution_m / res_map) ** 2
        self.free_share = np.minimum(counts[self.cell_flat] / per_cell, 1.0)
        # 8-neighbours in the belief grid, -1 where absent (for frontier tests).
        self.neighbours = self._neighbours()
        self._footprints()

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

    def _neighbours(self) -> np.ndarray:
        rows, cols = self.shape
        r, c = self.cell_rc[:, 0], self.cell_rc[:, 1]
        out = np.full((self.n_cells, 8), -1, dtype=np.int64)
        k = 0
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == 0 and dc == 0:
                    continue
                r2, c2 = r + dr, c + dc
                ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
                out[ok, k] = self.cell_index[r2[ok], c2[ok]]
                k += 1
        return out

    def grid_of(self, values: np.ndarray, fill: float = np.nan) -> np.ndarray:
        """Belief vector (n_cells,) laid out as the belief grid (rows, cols), ``fill`` elsewhere."""
        out = np.full(self.shape[0] * self.shape[1], fill, dtype=float)
        out[self.cell_flat] = values
        return out.reshape(self.shape)

    # ------------------------------------------------------------------ footprints
    def _footprints(self) -> None:
        """Visible belief cells within ``max_range_m`` of each cell's representative point."""
        reach = self.max_range_m + self.resolution_m * np.sqrt(2.0)
        span = int(np.ceil(reach / self.resolution_m))
        dr, dc = np.mgrid[-span : span + 1, -span : span + 1]
        keep = np.hypot(dr, dc) * self.resolution_m <= reach + self.resolution_m
        dr, dc = dr[keep], dc[keep]
        src_parts, dst_parts = [], []
        rows, cols = self.shape
        for r_off, c_off in zip(dr, dc, strict=True):
            r2 = self.cell_rc[:, 0] + r_off
            c2 = self.cell_rc[:, 1] + c_off
            ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
            dst = np.full(self.n_cells, -1, dtype=np.int64)
            dst[ok] = self.cell_index[r2[ok], c2[ok]]
            has = dst >= 0
            src_parts.append(np.nonzero(has)[0])
            dst_parts.append(dst[has])
        src = np.concatenate(src_parts)
        dst = np.concatenate(dst_parts)
        dist = np.hypot(*(self.cell_xy[dst] - self.cell_xy[src]).T)
        near = dist <= self.max_range_m
        src, dst, dist = src[near], dst[near], dist[near]
        if self.occlusion and self.map.occupied.any():
            # A cell is visible when the ray to it is clear up to the cell's own map cell; the
            # representative point is free, so the end sample never blocks by itself.
            clear = segments_clear(
                self.map, self.map.occupied, self.cell_xy[src], self.cell_xy[dst]
            )
            src, dst, dist = src[clear], dst[clear], dist[clear]
        order = np.lexsort((dist, src))
        src, dst, dist = src[order], dst[order], dist[order]
        self.fp_ptr = np.searchsorted(src, np.arange(self.n_cells + 1)).astype(np.int64)
        self.fp_cells = dst
        self.fp_dist = dist.astype(np.float32)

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
            owner = np.repeat(np.arange(self.n_cells), np.diff(self.fp_ptr))
            cut = np.stack(
                [
                    np.bincount(owner[self.fp_dist <= np.float32(r)], minlength=self.n_cells)
                    for r in ranges
                ]
            ).astype(np.int64)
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
            d = ndimage.distance_transform_edt(~grid_map.occupied) * grid_map.resolution_m
        else:
            d = np.full(grid_map.shape, np.inf)
        grid_map._cache[key] = d
    return grid_map._cache[key]
