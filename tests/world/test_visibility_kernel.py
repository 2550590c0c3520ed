"""The compiled line-of-sight and footprint kernels against the numpy code they replace.

The reference functions below are the earlier numpy implementation, kept verbatim in
behaviour: segments sampled every quarter cell at fractions k / (n - 1), the corner cell of
each diagonal step, outside the map blocked. Equality is exact (``np.array_equal``).
"""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.world import BeliefGeometry, OccupancyMap, segments_clear
from searchtrack.world.visibility import _clear_sampled, _segments_clear, sampled_clear


# ---------------------------------------------------------------------- numpy reference
def ref_crosses_blocked(grid_map, grid, a, d, frac):
    res = grid_map.resolution_m
    x0, y0 = grid_map.origin_m
    h, w = grid.shape
    fx = a[:, 0, None] - x0 + frac * d[:, 0, None]
    fy = a[:, 1, None] - y0 + frac * d[:, 1, None]
    col = np.floor(fx / res).astype(np.int64)
    row = np.floor(fy / res).astype(np.int64)

    def blocked_at(r, c):
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        out = ~inside
        out[inside] = grid[r[inside], c[inside]]
        return out

    hit = np.asarray(blocked_at(row, col).any(axis=1))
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


def ref_segments_clear(grid_map, grid, a, b, chunk=1 << 16):
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    out = np.ones(len(a), dtype=bool)
    if len(a) == 0:
        return out
    step = 0.25 * grid_map.resolution_m
    d = b - a
    n_samples = np.maximum(np.ceil(np.hypot(*d.T) / step).astype(np.int64), 1) + 1
    order = np.argsort(n_samples, kind="stable")
    start = 0
    while start < len(order):
        m = n_samples[order[start]]
        stop = start + max(1, min(len(order) - start, chunk // int(m)))
        idx = order[start:stop]
        m = int(n_samples[idx].max())
        frac = np.minimum(np.arange(m)[None, :] / (n_samples[idx, None] - 1), 1.0)
        out[idx] = ~ref_crosses_blocked(grid_map, grid, a[idx], d[idx], frac)
        start = stop
    return out


def ref_footprints(geom: BeliefGeometry):
    reach = geom.max_range_m + geom.resolution_m * np.sqrt(2.0)
    span = int(np.ceil(reach / geom.resolution_m))
    dr, dc = np.mgrid[-span : span + 1, -span : span + 1]
    keep = np.hypot(dr, dc) * geom.resolution_m <= reach + geom.resolution_m
    src_parts, dst_parts = [], []
    rows, cols = geom.shape
    for r_off, c_off in zip(dr[keep], dc[keep], strict=True):
        r2 = geom.cell_rc[:, 0] + r_off
        c2 = geom.cell_rc[:, 1] + c_off
        ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
        dst = np.full(geom.n_cells, -1, dtype=np.int64)
        dst[ok] = geom.cell_index[r2[ok], c2[ok]]
        src_parts.append(np.nonzero(dst >= 0)[0])
        dst_parts.append(dst[dst >= 0])
    src, dst = np.concatenate(src_parts), np.concatenate(dst_parts)
    dist = np.hypot(*(geom.cell_xy[dst] - geom.cell_xy[src]).T)
    near = dist <= geom.max_range_m
    src, dst, dist = src[near], dst[near], dist[near]
    if geom.occlusion and geom.map.occupied.any():
        clear = ref_segments_clear(
            geom.map, geom.map.occupied, geom.cell_xy[src], geom.cell_xy[dst]
        )
        src, dst, dist = src[clear], dst[clear], dist[clear]
    order = np.lexsort((dist, src))
    src, dst, dist = src[order], dst[order], dist[order]
    ptr = np.searchsorted(src, np.arange(geom.n_cells + 1)).astype(np.int64)
    return ptr, dst, dist.astype(np.float32)


def ref_range_cuts(geom: BeliefGeometry, ranges):
    owner = np.repeat(np.arange(geom.n_cells), np.diff(geom.fp_ptr))
    return np.stack(
        [np.bincount(owner[geom.fp_dist <= np.float32(r)], minlength=geom.n_cells) for r in ranges]
    ).astype(np.int64)


# ---------------------------------------------------------------------- maps
def walls_map(res: float = 0.4, origin=(0.0, 0.0)) -> OccupancyMap:
    """30 x 40 cells: a straight wall with a gap, a one-cell diagonal wall each way, a block,
    scattered single cells."""
    occ = np.zeros((30, 40), dtype=bool)
    occ[2:20, 12] = True
    occ[24:28, 12] = True
    k = np.arange(12)
    occ[5 + k, 18 + k] = True  # diagonal, rising
    occ[25 - k, 28 + k] = True  # diagonal, falling
    occ[20:24, 2:6] = True
    rng = np.random.default_rng(3)
    occ[rng.integers(0, 30, 25), rng.integers(0, 40, 25)] = True
    return OccupancyMap(occ, res, origin, "walls")


MAPS = {
    "walls": walls_map(),
    "walls-shifted": walls_map(0.25, (-3.1, 7.7)),
    "random": OccupancyMap(np.random.default_rng(5).random((35, 33)) < 0.15, 0.4, (1.3, -2.2)),
}


def random_segments(grid_map: OccupancyMap, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Segments of every length up to ~1/3 of the map, some leaving it, plus special cases:
    zero length, axis-aligned, exact 45 degrees through cell corners, cell-centre ends."""
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = grid_map.extent_m[0], grid_map.extent_m[2], *grid_map.extent_m[1::2]
    lo, hi = np.array([x0, y0]), np.array([x1, y1])
    a = rng.uniform(lo - 0.5, hi + 0.5, (n, 2))
    b = a + rng.normal(0.0, 0.15 * (hi - lo).min(), (n, 2))
    res = grid_map.resolution_m
    centres = grid_map.to_world(np.stack([rng.integers(0, s, 200) for s in grid_map.shape], axis=1))
    corners = lo + res * rng.integers(1, 20, (100, 2)).astype(float)
    extra_a = np.concatenate([centres[:100], centres[:50], corners, a[:20]])
    extra_b = np.concatenate(
        [
            centres[100:],  # centre to centre
            centres[:50] + np.array([[3 * res, 0.0]]),  # axis-aligned
            corners + 4 * res,  # through cell corners at 45 degrees
            a[:20],  # zero length
        ]
    )
    return np.concatenate([a, extra_a]), np.concatenate([b, extra_b])


@pytest.mark.parametrize("name", list(MAPS))
def test_segment_kernel_equals_numpy_sampling(name):
    m = MAPS[name]
    a, b = random_segments(m, 4000, seed=len(name))
    ox, oy = m.origin_m
    ref = ref_segments_clear(m, m.occupied, a, b)
    assert 0.1 < ref.mean() < 0.9  # both outcomes well represented
    got = _segments_clear(m.occupied, ox, oy, m.resolution_m, a, b)
    np.testing.assert_array_equal(got, ref)
    # The public function for many segments, and the summed-area shortcut, agree too.
    np.testing.assert_array_equal(segments_clear(m, m.occupied, a, b), ref)
    occ_sum = np.zeros((m.shape[0] + 1, m.shape[1] + 1), dtype=np.int64)
    occ_sum[1:, 1:] = m.occupied.cumsum(axis=0).cumsum(axis=1)
    boxed = [
        _clear_sampled(m.occupied, occ_sum, ox, oy, m.resolution_m, *p, *q)
        for p, q in zip(a, b, strict=True)
    ]
    np.testing.assert_array_equal(boxed, ref)
    assert sampled_clear(m.occupied, ox, oy, m.resolution_m, *a[0], *b[0]) == ref[0]


def test_non_finite_segments_are_blocked():
    m = MAPS["walls"]
    a = np.array([[1.0, 1.0], [np.nan, 1.0], [1.0, 1.0]])
    b = np.array([[1.0, np.inf], [2.0, 2.0], [2.0, 2.0]])
    assert segments_clear(m, m.occupied, a, b).tolist() == [False, False, True]


@pytest.mark.parametrize("name", list(MAPS))
@pytest.mark.parametrize(
    ("resolution_m", "range_m", "occlusion"),
    [(1.0, 4.0, True), (0.7, 3.3, True), (1.0, 4.0, False)],
)
def test_footprints_equal_numpy_path(name, resolution_m, range_m, occlusion, monkeypatch):
    monkeypatch.setenv("SEARCHTRACK_CACHE_DIR", "off")
    geom = BeliefGeometry(MAPS[name], resolution_m, range_m, occlusion)
    ptr, cells, dist = ref_footprints(geom)
    for got, want in ((geom.fp_ptr, ptr), (geom.fp_cells, cells), (geom.fp_dist, dist)):
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(got, want)
    # Exact ties in distance occur (cells at mirrored offsets) and keep their offset order.
    assert (np.diff(dist) == 0).sum() > 0


def test_range_cuts_equal_bincounts():
    geom = BeliefGeometry(MAPS["walls"], 1.0, 4.0, True)
    d = float(geom.fp_dist[geom.fp_ptr[3] + 2])  # a range equal to an entry's distance
    ranges = np.array([4.0, 2.5, 0.0, d, 2.5, 1e-3, 3.999])  # unsorted, repeated
    cut = geom.range_cuts(ranges)
    np.testing.assert_array_equal(cut, ref_range_cuts(geom, ranges))
    assert cut.dtype == np.int64 and cut.flags.c_contiguous and not cut.flags.writeable
    np.testing.assert_array_equal(geom.range_cuts(np.array([np.nan, 4.0]))[0], 0)


def ref_flat_of(geom, xy):
    x0, y0 = geom.map.origin_m
    inv = 1.0 / geom.resolution_m
    rows, cols = geom.shape
    col = ((xy[..., 0] - x0) * inv).astype(np.int64)
    row = ((xy[..., 1] - y0) * inv).astype(np.int64)
    return np.minimum(np.maximum(row, 0), rows - 1) * cols + np.minimum(
        np.maximum(col, 0), cols - 1
    )


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")
def test_flat_index_kernel_equals_numpy_arithmetic():
    geom = BeliefGeometry(MAPS["walls"], 0.7, 3.0, True)
    rng = np.random.default_rng(5)
    w = geom.shape[1] * geom.resolution_m
    h = geom.shape[0] * geom.resolution_m
    xy = rng.uniform([-3.0, -3.0], [w + 3.0, h + 3.0], size=(500, 2))  # off the grid too
    xy[:40] = np.round(xy[:40] / geom.resolution_m) * geom.resolution_m  # on cell edges
    for pts in (xy, xy[::3], np.asfortranarray(xy), xy[:1], xy[:0]):
        np.testing.assert_array_equal(geom._flat_of(pts), ref_flat_of(geom, pts))
    np.testing.assert_array_equal(geom._flat_of(xy[5]), ref_flat_of(geom, xy[5]))  # one point
    # Points that are not finite, or too far out to truncate exactly, go to numpy's conversion.
    odd = np.array([[np.nan, 1.0], [np.inf, 1.0], [-np.inf, 2.0], [1e300, 1.0], [1.0, 1.0]])
    np.testing.assert_array_equal(geom._flat_of(odd), ref_flat_of(geom, odd))
