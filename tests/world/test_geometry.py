"""Grid geometry: frames, inflation, line of sight, shortest paths, sampling, belief footprints."""

from __future__ import annotations

import heapq
import itertools

import numpy as np
import pytest

from searchtrack.errors import ConfigError, MapError
from searchtrack.world import (
    BeliefGeometry,
    GridPlanner,
    OccupancyMap,
    load_env,
    path_length,
    planner_for,
    segments_clear,
)


def empty_map(rows: int, cols: int, res: float = 0.4, origin=(0.0, 0.0)) -> OccupancyMap:
    return OccupancyMap(np.zeros((rows, cols), dtype=bool), res, origin, "empty")


def octile(a_rc, b_rc, res: float) -> float:
    dr, dc = abs(a_rc[0] - b_rc[0]), abs(a_rc[1] - b_rc[1])
    return res * (max(dr, dc) - min(dr, dc) + np.sqrt(2.0) * min(dr, dc))


def reference_distance(blocked: np.ndarray, start, goal, res: float) -> float:
    """Plain Dijkstra, 8-connected, diagonal only when both orthogonal cells are free."""
    h, w = blocked.shape
    best = {tuple(start): 0.0}
    heap = [(0.0, tuple(start))]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == tuple(goal):
            return d
        if d > best[(r, c)]:
            continue
        for dr, dc in itertools.product((-1, 0, 1), repeat=2):
            r2, c2 = r + dr, c + dc
            if (dr, dc) == (0, 0) or not (0 <= r2 < h and 0 <= c2 < w) or blocked[r2, c2]:
                continue
            if dr and dc and (blocked[r, c2] or blocked[r2, c]):
                continue
            nd = d + res * np.hypot(dr, dc)
            if nd < best.get((r2, c2), np.inf):
                best[(r2, c2)] = nd
                heapq.heappush(heap, (nd, (r2, c2)))
    return np.inf


def dense(path: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` metres (at most) along a polyline, vertices included."""
    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(int(np.ceil(np.hypot(*(b - a)) / step)), 1)
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pts.append(a + t * (b - a))
    return np.concatenate(pts)


# ---------------------------------------------------------------------- frames
def test_cell_world_round_trip_with_offset_origin():
    m = empty_map(10, 15, res=0.4, origin=(-3.0, 1.5))
    cells = np.stack(np.mgrid[0:10, 0:15], axis=-1).reshape(-1, 2)
    np.testing.assert_array_equal(m.to_cell(m.to_world(cells)), cells)
    rng = np.random.default_rng(1)
    xy = rng.uniform([-3.0, 1.5], [-3.0 + 6.0, 1.5 + 4.0], size=(500, 2))
    back = m.to_world(m.to_cell(xy))
    assert np.all(np.abs(back - xy) <= 0.2 + 1e-12)


def test_cell_is_row_y_col_x():
    m = empty_map(10, 15, res=0.4, origin=(-3.0, 1.5))
    # x selects the column, y the row; the lower-left corner is the origin.
    assert m.to_cell(np.array([-3.0 + 0.01, 1.5 + 0.01])).tolist() == [0, 0]
    assert m.to_cell(np.array([-3.0 + 2.05, 1.5 + 0.85])).tolist() == [2, 5]
    np.testing.assert_allclose(m.to_world(np.array([2, 5])), [-3.0 + 2.2, 1.5 + 1.0])
    assert m.extent_m == pytest.approx((-3.0, 3.0, 1.5, 5.5))
    # Points outside the grid map to out-of-bounds cells, which are not free.
    out = m.to_cell(np.array([[-3.1, 2.0], [3.1, 2.0], [0.0, 5.6]]))
    assert not m.in_bounds(out).any()
    assert not m.is_free(np.array([[-3.1, 2.0], [0.0, 5.6]])).any()


def test_occupancy_map_is_read_only_and_validated():
    m = empty_map(3, 3)
    with pytest.raises(ValueError):
        m.occupied[0, 0] = True
    with pytest.raises(MapError):
        OccupancyMap(np.zeros((1, 5), dtype=bool), 0.4)
    with pytest.raises(MapError):
        OccupancyMap(np.zeros((3, 3), dtype=bool), 0.0)


# ---------------------------------------------------------------------- inflation
def single_obstacle() -> OccupancyMap:
    occ = np.zeros((7, 7), dtype=bool)
    occ[3, 3] = True
    return OccupancyMap(occ, 0.4)


def test_inflation_below_half_a_cell_blocks_nothing_new():
    m = single_obstacle()
    np.testing.assert_array_equal(m.inflated(0.2), m.occupied)
    np.testing.assert_array_equal(m.inflated(0.0), m.occupied)


def test_inflation_at_half_a_metre_blocks_the_eight_neighbours_only():
    m = single_obstacle()
    grown = m.inflated(0.5)
    expected = np.zeros((7, 7), dtype=bool)
    expected[2:5, 2:5] = True
    np.testing.assert_array_equal(grown, expected)
    assert m.inflated(0.5) is grown  # cached
    assert not m.occupied[2, 2]  # the map itself is untouched


def test_inflation_grows_with_radius():
    m = single_obstacle()
    counts = [int(m.inflated(r).sum()) for r in (0.2, 0.25, 0.5, 0.7, 1.0)]
    assert counts == sorted(counts)
    assert counts[0] == 1 and counts[-1] > counts[2]


def test_inflation_blocks_cells_whose_centre_is_within_radius_of_an_obstacle_corner():
    # Diagonal neighbour's centre to the obstacle's nearest corner: 0.4 * sqrt(0.5) = 0.283 m.
    assert single_obstacle().inflated(0.3)[2, 2]


def test_dilation_equals_scipy_binary_dilation():
    from scipy import ndimage

    from searchtrack.world.grid import dilated

    rng = np.random.default_rng(3)
    for shape, k, fill in (((9, 13), 1, 0.1), ((40, 31), 2, 0.05), ((5, 5), 3, 0.3)):
        grid = rng.random(shape) < fill
        off = np.arange(-k, k + 1)
        disc = np.hypot(off[:, None], off[None, :]) <= k - 0.5 + rng.random()
        for footprint in (disc, np.ones((2 * k + 1,) * 2, dtype=bool)):
            np.testing.assert_array_equal(
                dilated(grid, footprint), ndimage.binary_dilation(grid, structure=footprint)
            )
    city = load_env("city1")
    off = np.arange(-3, 4)
    disc = np.hypot(off[:, None], off[None, :]) < 2.6
    np.testing.assert_array_equal(
        dilated(city.occupied, disc), ndimage.binary_dilation(city.occupied, structure=disc)
    )


# ---------------------------------------------------------------------- line of sight
def wall_map() -> OccupancyMap:
    """20x20 cells at 0.4 m; a one-cell wall at column 10, rows 0..14 (gap above)."""
    occ = np.zeros((20, 20), dtype=bool)
    occ[0:15, 10] = True
    return OccupancyMap(occ, 0.4)


def test_segment_through_a_wall_is_blocked_and_alongside_it_clear():
    m = wall_map()
    a = np.array([[2.0, 2.0], [2.0, 1.0], [3.0, 0.5], [3.0, 2.0], [6.0, 5.5]])
    b = np.array([[6.0, 2.0], [6.0, 5.0], [4.5, 5.5], [4.1, 2.0], [2.0, 0.3]])
    # Crossing horizontally and obliquely (both ways), or just reaching into the wall cell.
    assert not segments_clear(m, m.occupied, a, b).any()
    # Parallel to the wall one cell away on each side, and over the top through the gap.
    a = np.array([[3.8, 0.1], [4.6, 0.1], [2.0, 7.0], [0.5, 6.5]])
    b = np.array([[3.8, 5.9], [4.6, 5.9], [6.0, 7.0], [7.5, 6.5]])
    assert segments_clear(m, m.occupied, a, b).all()


def test_segments_leaving_the_map_are_blocked_and_zero_length_is_clear():
    m = wall_map()
    a = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    b = np.array([[-0.5, 1.0], [1.0, 8.5], [1.0, 1.0]])
    assert segments_clear(m, m.occupied, a, b).tolist() == [False, False, True]
    assert segments_clear(m, m.occupied, np.empty((0, 2)), np.empty((0, 2))).shape == (0,)


def diagonal_wall(n: int = 20, res: float = 0.4) -> OccupancyMap:
    occ = np.zeros((n, n), dtype=bool)
    occ[np.arange(n), np.arange(n)] = True
    return OccupancyMap(occ, res)


def test_diagonal_segment_through_a_thin_diagonal_wall_is_blocked():
    m = diagonal_wall()
    res = 0.4
    # Perpendicular crossings through the middle of wall cells (k + 0.5, k + 0.5), various
    # lengths, plus a diagonal-ish oblique one; none may see through.
    a, b = [], []
    for k in range(3, 17):
        for half in (0.3, 0.6, 1.0):  # [m]; both ends lie in free cells
            c = (k + 0.5) * res
            a.append([c + half, c - half])
            b.append([c - half, c + half])
    a.append([5.3, 0.8])  # oblique, direction (-1, 2), through the centre of wall cell 9
    b.append([2.3, 6.8])
    assert not segments_clear(m, m.occupied, np.array(a), np.array(b)).any()
    # Alongside the wall (parallel to it, 1.5 cells away on either side) is clear.
    off = 1.5 * res
    a = np.array([[0.5 + off, 0.5], [0.5, 0.5 + off]])
    b = np.array([[7.5, 7.5 - off], [7.5 - off, 7.5]])
    assert segments_clear(m, m.occupied, a, b).all()


def test_near_corner_crossings_of_a_thin_diagonal_wall_are_blocked():
    m = diagonal_wall()
    res = 0.4
    a, b = [], []
    for k in range(5, 15):
        for eps in (0.05, 0.1, 0.15):  # crossing point (k + eps, k + eps) lies inside wall cell k
            c = (k + eps) * res
            for half in (2.0, 3.3, 4.7):
                a.append([c + half * res, c - half * res])
                b.append([c - half * res, c + half * res])
    clear = segments_clear(m, m.occupied, np.array(a), np.array(b))
    assert not clear.any(), f"{int(clear.sum())} of {clear.size} rays see through the wall"


# ---------------------------------------------------------------------- shortest paths
@pytest.mark.parametrize(
    ("start", "goal"),
    [
        ((2, 3), (15, 25)),
        ((0, 0), (19, 29)),
        ((10, 10), (10, 20)),
        ((5, 5), (12, 5)),
        ((7, 7), (8, 8)),
    ],
)
def test_path_length_on_empty_grid_is_octile_distance(start, goal):
    m = empty_map(20, 30)
    planner = GridPlanner(m, 0.2)
    path = planner.shortest_path(m.to_world(np.array(start)), m.to_world(np.array(goal)))
    assert path_length(path) == pytest.approx(octile(start, goal, 0.4), abs=1e-9)
    np.testing.assert_allclose(path[0], m.to_world(np.array(start)))
    np.testing.assert_allclose(path[-1], m.to_world(np.array(goal)))


def test_path_starts_at_the_exact_start_point():
    m = empty_map(20, 30)
    planner = GridPlanner(m, 0.2)
    start = np.array([1.13, 2.07])
    path = planner.shortest_path(start, np.array([9.0, 5.0]))
    np.testing.assert_allclose(path[0], start)
    np.testing.assert_allclose(path[-1], m.to_world(m.to_cell(np.array([9.0, 5.0]))))


def test_path_never_enters_an_inflated_obstacle_on_a_city_map():
    m = load_env("city1")
    planner = planner_for(m, 0.5)
    assert planner is planner_for(m, 0.5)
    assert planner.blocked.sum() > m.occupied.sum()
    rng = np.random.default_rng(7)
    pts = planner.sample_free(rng, 12, 10.0)
    checked = 0
    for a, b in itertools.pairwise(pts):
        path = planner.shortest_path(a, b)
        assert len(path) >= 2
        samples = dense(path, 0.05)
        assert planner.is_free(samples).all()
        np.testing.assert_allclose(path[0], a)
        np.testing.assert_allclose(path[-1], b)
        assert path_length(path) >= np.hypot(*(b - a)) - 1e-9
        checked += 1
    assert checked == 11


def test_path_length_matches_a_reference_dijkstra_around_obstacles():
    m = load_env("city2")
    planner = planner_for(m, 0.2)
    rng = np.random.default_rng(3)
    # Short hops keep the pure-Python reference fast.
    a = planner.sample_free(rng, 1)[0]
    goal_cells = planner.node_cells[planner.main_nodes]
    a_rc = m.to_cell(a)
    near = goal_cells[np.abs(goal_cells - a_rc).max(axis=1) <= 25]
    exact = 0
    for b_rc in near[rng.choice(len(near), 5, replace=False)]:
        lo = np.maximum(a_rc - 60, 0)
        sub = (slice(lo[0], a_rc[0] + 61), slice(lo[1], a_rc[1] + 61))
        ref = reference_distance(planner.blocked[sub], a_rc - lo, b_rc - lo, 0.4)
        got = path_length(planner.shortest_path(a, m.to_world(b_rc)))
        # The reference searches a window only, so it can only be longer (or inf) ...
        assert got <= ref + 1e-9
        # ... unless the path is too short to leave the window: then both are exact.
        if ref < 0.4 * 59:
            assert got == pytest.approx(ref, abs=1e-9)
            exact += 1
    assert exact >= 3


def test_no_corner_cutting_between_two_diagonal_obstacles():
    #   row 3: . . . .
    #   row 2: . @ G .      S -> G diagonally would squeeze between the two '@' corners
    #   row 1: . S @ .
    #   row 0: . . . .
    occ = np.zeros((4, 4), dtype=bool)
    occ[1, 2] = occ[2, 1] = True
    m = OccupancyMap(occ, 1.0)
    planner = GridPlanner(m, 0.0)
    start, goal = m.to_world(np.array([1, 1])), m.to_world(np.array([2, 2]))
    path = planner.shortest_path(start, goal)
    assert path_length(path) > np.sqrt(2.0) + 1e-9
    assert path_length(path) == pytest.approx(reference_distance(occ, (1, 1), (2, 2), 1.0))
    assert path_length(path) == pytest.approx(6.0)
    samples = dense(path, 0.01)
    assert planner.is_free(samples).all()
    # It goes around: it passes a cell that is not one of the four around the pinch.
    cells = {tuple(c) for c in m.to_cell(samples)}
    assert cells - {(1, 1), (2, 2), (1, 2), (2, 1)}


def test_no_diagonal_past_a_single_corner():
    # One obstacle beside the diagonal is enough to forbid the diagonal step.
    occ = np.zeros((3, 3), dtype=bool)
    occ[0, 1] = True
    m = OccupancyMap(occ, 1.0)
    planner = GridPlanner(m, 0.0)
    path = planner.shortest_path(m.to_world(np.array([0, 0])), m.to_world(np.array([1, 1])))
    assert path_length(path) == pytest.approx(2.0)


def test_unreachable_goal_gives_an_empty_path():
    occ = np.zeros((10, 10), dtype=bool)
    occ[:, 5] = True
    m = OccupancyMap(occ, 0.4)
    planner = GridPlanner(m, 0.2)
    path = planner.shortest_path(m.to_world(np.array([5, 1])), m.to_world(np.array([5, 8])))
    assert path.shape == (0, 2)
    # Reachable within the same side, and a distance limit makes a far goal unreachable.
    same_side = planner.shortest_path(m.to_world(np.array([0, 0])), m.to_world(np.array([9, 4])))
    assert len(same_side) >= 2
    limited = planner.shortest_path(
        m.to_world(np.array([0, 0])), m.to_world(np.array([9, 4])), limit_m=1.0
    )
    assert limited.shape == (0, 2)


def test_diagonal_wall_is_a_wall_for_the_planner():
    occ = np.zeros((10, 10), dtype=bool)
    occ[np.arange(10), np.arange(10)] = True
    m = OccupancyMap(occ, 0.4)
    planner = GridPlanner(m, 0.0)
    path = planner.shortest_path(m.to_world(np.array([1, 5])), m.to_world(np.array([5, 1])))
    assert path.shape == (0, 2)


# ---------------------------------------------------------------------- sampling
def test_sample_free_respects_min_separation_and_free_space():
    m = load_env("city1")
    planner = planner_for(m, 0.2)
    rng = np.random.default_rng(0)
    pts = planner.sample_free(rng, 40, 3.0)
    assert pts.shape == (40, 2)
    d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    assert d[np.triu_indices(40, 1)].min() >= 3.0
    assert planner.is_free(pts).all()
    avoid = pts[:5]
    more = planner.sample_free(rng, 10, 3.0, avoid=avoid)
    assert np.hypot(*(more[:, None] - avoid[None]).transpose(2, 0, 1)).min() >= 3.0


def test_sample_free_draws_from_the_largest_component():
    occ = np.zeros((20, 20), dtype=bool)
    occ[:, 14] = True  # columns 15..19: small side; columns 0..13: large side
    m = OccupancyMap(occ, 0.4)
    planner = GridPlanner(m, 0.2)
    pts = planner.sample_free(np.random.default_rng(5), 60)
    assert (m.to_cell(pts)[:, 1] < 14).all()


def test_sample_free_is_reproducible():
    planner = planner_for(load_env("open"), 0.2)
    a = planner.sample_free(np.random.default_rng(11), 8, 1.0)
    b = planner.sample_free(np.random.default_rng(11), 8, 1.0)
    np.testing.assert_array_equal(a, b)


def test_sample_free_too_many_points_for_a_tiny_map():
    planner = GridPlanner(empty_map(3, 3), 0.2)
    with pytest.raises(ConfigError, match="cannot place 20"):
        planner.sample_free(np.random.default_rng(0), 20, 1.0)
    assert planner.capacity(1.0) < 20


# ---------------------------------------------------------------------- belief footprints
def room_with_wall() -> OccupancyMap:
    """10 x 10 m at 0.5 m/cell; a wall along x in [4.5, 5.5) m for y < 8 m; a 3x3 m block."""
    occ = np.zeros((20, 20), dtype=bool)
    occ[0:16, 9:11] = True
    occ[12:18, 1:7] = True  # block: x 0.5..3.5 m, y 6..9 m
    return OccupancyMap(occ, 0.5, name="room")


@pytest.fixture(scope="module")
def geometries():
    m = room_with_wall()
    return m, BeliefGeometry(m, 1.0, 6.0, True), BeliefGeometry(m, 1.0, 6.0, False)


def footprint_of(geom: BeliefGeometry, xy, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    return geom.footprint(int(geom.index_at(np.array(xy))), range_m)


def test_belief_cells_hold_free_space(geometries):
    m, geom, _ = geometries
    assert geom.shape == (10, 10)
    assert m.is_free(geom.cell_xy).all()
    # The wall (x 4.5..5.5) leaves free map cells in belief columns 4 and 5; the 3x3 m block
    # covers belief cells fully only where x in [1, 3) and y in [6, 9).
    assert (geom.cell_index >= 0).sum() == geom.n_cells == 100 - 6
    assert geom.index_at(np.array([2.0, 7.5])) == -1


def test_every_cell_sees_itself_first(geometries):
    _, geom, flat = geometries
    for g in (geom, flat):
        for i in range(g.n_cells):
            cells, dist = g.footprint(i, 6.0)
            assert cells[0] == i
            assert dist[0] == 0.0


def test_footprints_are_sorted_by_distance_and_limited_by_range(geometries):
    _, geom, flat = geometries
    for g in (geom, flat):
        for i in range(g.n_cells):
            lo, hi = g.fp_ptr[i], g.fp_ptr[i + 1]
            assert np.all(np.diff(g.fp_dist[lo:hi]) >= 0)
            cells, dist = g.footprint(i, 3.0)
            assert (dist <= 3.0).all()
            true = np.hypot(*(g.cell_xy[cells] - g.cell_xy[i]).T)
            np.testing.assert_allclose(dist, true, rtol=1e-6)
        # A smaller range gives a prefix of the full footprint.
        full, _ = g.footprint(0, 6.0)
        part, _ = g.footprint(0, 2.0)
        np.testing.assert_array_equal(part, full[: len(part)])


def test_occlusion_hides_cells_behind_the_wall(geometries):
    _, geom, flat = geometries
    here, behind = [3.5, 2.5], [6.5, 2.5]  # 3 m apart, wall in between
    target = int(geom.index_at(np.array(behind)))
    occluded, _ = footprint_of(geom, here, 6.0)
    seen, _ = footprint_of(flat, here, 6.0)
    assert target not in occluded
    assert target in seen
    # Cells on the same side at the same distance stay visible with occlusion.
    same_side = int(geom.index_at(np.array([3.5, 5.5])))
    assert same_side in occluded
    # Over the top of the wall (y > 8 m) there is a clear line again.
    a, b = int(geom.index_at(np.array([3.5, 8.5]))), int(geom.index_at(np.array([6.5, 8.5])))
    assert b in geom.footprint(a, 6.0)[0]
    assert len(occluded) < len(seen)


def test_footprints_are_subsets_without_occlusion(geometries):
    _, geom, flat = geometries
    for i in range(geom.n_cells):
        assert set(geom.footprint(i, 6.0)[0]) <= set(flat.footprint(i, 6.0)[0])


def test_nearest_index_maps_obstacle_points_to_a_free_cell(geometries):
    m, geom, _ = geometries
    inside = np.array([[2.0, 7.5], [1.5, 6.5], [2.9, 8.9]])
    assert (geom.index_at(inside) == -1).all()
    idx = geom.nearest_index(inside)
    assert (idx >= 0).all()
    assert m.is_free(geom.cell_xy[idx]).all()
    # It is a nearest belief cell (in belief-grid steps) among those holding free space.
    query_rc = np.floor(inside[:, ::-1] / 1.0).astype(int)
    for q, i in zip(query_rc, idx, strict=True):
        all_d = np.hypot(*(geom.cell_rc - q).T)
        assert np.hypot(*(geom.cell_rc[i] - q)) == pytest.approx(all_d.min())
    # Free points map to their own cell.
    free = np.array([[0.2, 0.2], [9.7, 9.7]])
    np.testing.assert_array_equal(geom.nearest_index(free), geom.index_at(free))


def test_one_point_indexes_like_a_batch():
    import warnings

    from searchtrack.world.builtin import load_env
    from searchtrack.world.visibility import geometry_for

    geo = geometry_for(load_env("city2"), 1.0, 8.0, True)
    rng = np.random.default_rng(0)
    odd = [[np.nan, 1.0], [1e30, -1e30], [np.inf, 3.0], [-0.3, -0.0], [0.0, 0.0]]
    pts = np.concatenate([rng.uniform(-20, 150, size=(2000, 2)), odd])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # casting NaN and inf
        batch = geo.nearest_index(pts)
        one = np.array([geo.nearest_index(p) for p in pts])
    np.testing.assert_array_equal(one, batch)
    np.testing.assert_array_equal([geo.index_at(p) for p in pts[:50]], geo.index_at(pts[:50]))
