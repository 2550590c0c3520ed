"""Frontier cells and clusters (SPEC 8) on small hand-made belief grids."""

import numpy as np
import pytest
from scipy import ndimage

from searchtrack.planning.frontiers import frontier_clusters, frontier_mask
from searchtrack.world.builtin import load_env
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.visibility import BeliefGeometry, geometry_for


def geometry(cols=6, rows=4):
    grid_map = OccupancyMap(np.zeros((rows * 5, cols * 5), dtype=bool), 0.2, name="tiny")
    return BeliefGeometry(grid_map, 1.0, 2.0, occlusion=False)


def test_frontier_is_known_cell_next_to_unknown():
    geo = geometry()
    p = np.full(geo.n_cells, 0.5)
    grid = geo.grid_of(p)
    assert grid.shape == (4, 6)
    # Columns 0-2 explored (p = 0.1), columns 3-5 unknown.
    known = geo.cell_rc[:, 1] <= 2
    p[known] = 0.1
    f = frontier_mask(p, geo.neighbours, 0.1)
    assert set(np.flatnonzero(f)) == set(np.flatnonzero(geo.cell_rc[:, 1] == 2))
    # Unknown threshold: 0.45 counts as unknown, so its neighbours become frontier cells.
    p2 = p.copy()
    p2[(geo.cell_rc[:, 1] == 1) & (geo.cell_rc[:, 0] == 0)] = 0.45
    f2 = frontier_mask(p2, geo.neighbours, 0.1)
    assert f2[(geo.cell_rc[:, 1] == 0) & (geo.cell_rc[:, 0] == 0)].all()
    # Cells believed occupied (p > 0.5 + u) are neither known-empty nor unknown.
    p3 = np.full(geo.n_cells, 0.9)
    assert not frontier_mask(p3, geo.neighbours, 0.1).any()


def test_clusters_split_by_connectivity_and_goal_is_a_member_near_the_centroid():
    geo = geometry(cols=8, rows=4)
    mask = np.zeros(geo.n_cells, dtype=bool)
    col = geo.cell_rc[:, 1]
    row = geo.cell_rc[:, 0]
    mask[(col == 1)] = True  # a vertical line of 4 cells
    mask[(col == 6) & (row <= 1)] = True  # a separate pair
    clusters = sorted(frontier_clusters(mask, geo), key=lambda c: -c.size)
    assert [c.size for c in clusters] == [4, 2]
    big = clusters[0]
    assert big.goal in set(big.cells.tolist())
    assert abs(geo.cell_xy[big.goal][1] - big.centroid[1]) <= 1.0
    # Diagonal contact joins clusters (8-connectivity).
    mask2 = np.zeros(geo.n_cells, dtype=bool)
    mask2[(col == 3) & (row == 0)] = True
    mask2[(col == 4) & (row == 1)] = True
    assert len(frontier_clusters(mask2, geo)) == 1
    assert frontier_clusters(np.zeros(geo.n_cells, dtype=bool), geo) == []


def _clusters_by_loop(mask, geo, max_extent_m):
    """Reference: each cluster's centroid as numpy's row mean, goal by argmin, one by one."""
    out = []
    for c in frontier_clusters(mask, geo, max_extent_m):
        xy = geo.cell_xy[c.cells]
        centre = xy.mean(axis=0)
        out.append((c.cells, int(c.cells[np.argmin(((xy - centre) ** 2).sum(axis=1))]), centre))
    return out


@pytest.mark.parametrize("max_extent_m", [None, 8.0, 3.0])
def test_cluster_centroids_and_goals_equal_numpy_means_bit_for_bit(max_extent_m):
    geo = geometry_for(load_env("city2"), 1.0, 8.0, True)
    rng = np.random.default_rng(5)
    for share in (0.002, 0.05, 0.4):
        mask = rng.random(geo.n_cells) < share
        got = frontier_clusters(mask, geo, max_extent_m)
        want = _clusters_by_loop(mask, geo, max_extent_m)
        assert len(got) == len(want) > 0
        for c, (cells, goal, centre) in zip(got, want, strict=True):
            np.testing.assert_array_equal(c.cells, cells)
            np.testing.assert_array_equal(c.centroid, centre)
            assert c.goal == goal
        # The clusters partition the frontier cells: connected parts (scipy's 8-connected
        # labelling) without a tiling, else cut so that each lies in one tile.
        every = np.sort(np.concatenate([c.cells for c in got]))
        np.testing.assert_array_equal(every, np.flatnonzero(mask))
        grid = np.zeros(geo.shape, dtype=bool)
        rc = geo.cell_rc[np.flatnonzero(mask)]
        grid[rc[:, 0], rc[:, 1]] = True
        labels, n_parts = ndimage.label(grid, structure=np.ones((3, 3)))
        for c in got:
            crc = geo.cell_rc[c.cells]
            assert np.unique(labels[crc[:, 0], crc[:, 1]]).size == 1
            if max_extent_m is not None:
                tile = round(max_extent_m / geo.resolution_m)
                assert np.unique(crc // tile, axis=0).shape[0] == 1
        if max_extent_m is None:
            assert len(got) == n_parts
