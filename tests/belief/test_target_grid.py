"""The histogram filter of one tracked target (belief.target_grid) against hand-worked cases."""

import numpy as np
import pytest

from searchtrack.belief.target_grid import TargetGrid
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.visibility import BeliefGeometry

SPEED = 0.2  # target speed bound [m/s]: a 1 m cell is crossed in 5 s


def geometry(occupied=None):
    """A 20 m × 20 m map at 0.4 m/cell, belief cells of 1 m, range 8 m, occlusion on."""
    occ = np.zeros((50, 50), dtype=bool) if occupied is None else occupied
    return BeliefGeometry(OccupancyMap(occ, 0.4), 1.0, 8.0, True)


def cell_at(geo, xy):
    return int(geo.index_at(np.asarray(xy, dtype=float)))


def test_start_is_the_tracks_gaussian_over_free_cells_only():
    occ = np.zeros((50, 50), dtype=bool)
    occ[20:35, 20:35] = True  # a building from 8 m to 14 m on both axes
    geo = geometry(occ)
    mean = np.array([11.0, 11.0])  # inside the building
    g = TargetGrid(geo, SPEED, 0.0, mean, np.eye(2) * 4.0)
    assert g.w.sum() == pytest.approx(1.0)
    assert (geo.index_at(geo.cell_xy[g.cells]) >= 0).all()
    # The most probable free cell is the one nearest the mean, just outside the building.
    mode = g.mode()
    assert np.linalg.norm(mode - mean) == pytest.approx(
        np.min(np.linalg.norm(geo.cell_xy[g.cells] - mean, axis=1))
    )
    assert not (8.0 <= mode[0] <= 14.0 and 8.0 <= mode[1] <= 14.0)


def test_a_step_without_sighting_scales_the_cells_in_view_by_the_miss_probability():
    geo = geometry()
    g = TargetGrid(geo, SPEED, 0.0, np.array([10.0, 10.0]), np.eye(2) * 9.0)
    before = dict(zip(g.cells.tolist(), g.w.tolist(), strict=True))
    view, _ = geo.footprint(cell_at(geo, [7.5, 10.5]), 2.0)
    g.missed(view, 0.1)
    after = dict(zip(g.cells.tolist(), g.w.tolist(), strict=True))
    inside = [c for c in before if c in set(view.tolist())]
    outside = [c for c in before if c not in set(view.tolist())]
    assert inside and outside
    # Relative to a cell out of view, a cell in view lost a factor 0.1.
    c_out, c_in = outside[0], inside[0]
    ratio_before = before[c_in] / before[c_out]
    assert after[c_in] / after[c_out] == pytest.approx(0.1 * ratio_before)
    assert g.w.sum() == pytest.approx(1.0)


def test_refuted_cells_send_the_mode_elsewhere():
    geo = geometry()
    g = TargetGrid(geo, SPEED, 0.0, np.array([10.5, 10.5]), np.eye(2) * 9.0)
    first = g.mode()
    view, _ = geo.footprint(cell_at(geo, first), 1.5)
    for _ in range(5):
        g.missed(view, 0.1)
    assert cell_at(geo, g.mode()) not in set(view.tolist())


def test_a_sighting_keeps_only_the_cells_in_view_and_centres_on_the_measurement():
    geo = geometry()
    g = TargetGrid(geo, SPEED, 0.0, np.array([10.0, 10.0]), np.eye(2) * 16.0)
    view, _ = geo.footprint(cell_at(geo, [14.5, 10.5]), 3.0)
    g.sighted(view, np.array([13.0, 10.0]), 0.25)
    assert set(g.cells.tolist()) <= set(view.tolist())
    assert np.linalg.norm(g.moments()[0] - [13.0, 10.0]) < 0.6


def test_a_sighting_far_from_the_support_starts_it_again_from_the_view():
    geo = geometry()
    g = TargetGrid(geo, SPEED, 0.0, np.array([3.0, 3.0]), np.eye(2) * 0.1)
    view, _ = geo.footprint(cell_at(geo, [16.5, 16.5]), 2.0)
    g.sighted(view, np.array([16.5, 16.5]), 0.25)
    assert set(g.cells.tolist()) <= set(view.tolist())
    assert cell_at(geo, g.mode()) == cell_at(geo, [16.5, 16.5])


def extent(geo, g):
    """(rows, cols) spanned by the support."""
    rc = geo.cell_rc[g.cells]
    return tuple(int(v) for v in rc.max(axis=0) - rc.min(axis=0) + 1)


def test_probability_spreads_one_cell_per_crossing_time():
    geo = geometry()
    g = TargetGrid(geo, SPEED, 0.0, np.array([10.5, 10.5]), np.eye(2) * 1e-4)
    g.cells, g.w = np.array([cell_at(geo, [10.5, 10.5])]), np.ones(1)  # all mass in one cell
    g.predict(4.9)  # less than the 5 s a target needs to cross a 1 m cell
    assert g.cells.size == 1
    g.predict(5.0)
    assert extent(geo, g) == (3, 3)  # the cell and its 8 neighbours, a ninth each
    assert g.w == pytest.approx(np.full(9, 1.0 / 9.0))
    g.predict(10.0)
    assert extent(geo, g) == (5, 5)
    assert g.w.sum() == pytest.approx(1.0)


def test_spreading_keeps_the_mass_at_the_maps_edge():
    geo = geometry()
    g = TargetGrid(geo, SPEED, 0.0, np.array([0.5, 0.5]), np.eye(2) * 1e-4)
    corner = cell_at(geo, [0.5, 0.5])
    g.cells, g.w = np.array([corner]), np.ones(1)
    g.predict(5.0)
    # The corner cell has 3 neighbours: it keeps 6 of its 9 shares, each neighbour gets one.
    assert g.cells.size == 4
    w = dict(zip(g.cells.tolist(), g.w.tolist(), strict=True))
    assert w[corner] == pytest.approx(6.0 / 9.0)
    assert g.w.sum() == pytest.approx(1.0)
