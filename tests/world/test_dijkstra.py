"""The compiled shortest-path search returns scipy's distances and predecessors bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from searchtrack.world.builtin import load_env
from searchtrack.world.dijkstra import NO_PRED, KeptSearches, ShortestPaths
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.planner import GridPlanner


def _walled_map() -> OccupancyMap:
    """40 x 40 cells with blocks and a diagonal wall: many equal-length detours (ties)."""
    occ = np.zeros((40, 40), dtype=bool)
    occ[5:15, 10:12] = True
    occ[20:22, 3:30] = True
    occ[25:35, 25:35] = True
    for i in range(8):
        occ[28 + i, 5 + i] = True
    return OccupancyMap(occ, resolution_m=0.5, name="walled")


@pytest.fixture(scope="module", params=["walled", "city2"])
def graph(request):
    grid_map = _walled_map() if request.param == "walled" else load_env("city2")
    return GridPlanner(grid_map, 0.2).graph


def _chain(pred: np.ndarray, node: int) -> list[int]:
    out = [node]
    while pred[out[-1]] >= 0:
        out.append(int(pred[out[-1]]))
    return out


def test_equals_scipy_for_sources_and_limits(graph):
    search = ShortestPaths(graph)
    rng = np.random.default_rng(3)
    n = graph.shape[0]
    for i in range(24):
        sources = rng.integers(n, size=1 + i % 3)
        limit = (np.inf, 6.0, 2.5)[i % 3]
        want_d, want_p, _ = dijkstra(
            graph, indices=sources, limit=limit, min_only=True, return_predecessors=True
        )
        got_d, got_p = search.run(sources, limit, predecessors=True)
        np.testing.assert_array_equal(got_d, want_d)
        np.testing.assert_array_equal(got_p, want_p)
        np.testing.assert_array_equal(search.run(sources, limit)[0], want_d)


def test_early_stop_keeps_the_targets_exact(graph):
    search = ShortestPaths(graph)
    rng = np.random.default_rng(4)
    n = graph.shape[0]
    for _ in range(12):
        source = rng.integers(n, size=1)
        targets = rng.integers(n, size=3)
        want_d, want_p, _ = dijkstra(graph, indices=source, min_only=True, return_predecessors=True)
        got_d, got_p = search.run(source, np.inf, predecessors=True, targets=targets)
        np.testing.assert_array_equal(got_d[targets], want_d[targets])
        for k in targets:
            if np.isfinite(want_d[k]):
                assert _chain(got_p, int(k)) == _chain(want_p, int(k))
        # It stopped early: fewer nodes settled than the full search reaches.
        assert np.isfinite(got_d).sum() <= np.isfinite(want_d).sum()


def test_stop_at_a_near_target_visits_little():
    graph = GridPlanner(_walled_map(), 0.2).graph
    search = ShortestPaths(graph)
    dist, _ = search.run([0], targets=[1])
    assert np.isfinite(dist).sum() < graph.shape[0] // 10
    assert dist[1] == dijkstra(graph, indices=[0], min_only=True)[1]


def test_unreached_and_bad_input():
    graph = GridPlanner(_walled_map(), 0.2).graph
    search = ShortestPaths(graph)
    dist, pred = search.run([0], 0.0, predecessors=True)
    assert dist[0] == 0 and np.isinf(dist[1:]).all()
    assert (pred == NO_PRED).all()
    with pytest.raises(ValueError, match="source node out of range"):
        search.run([graph.shape[0]])
    with pytest.raises(ValueError, match="limit"):
        search.run([0], -1.0)


def test_kept_searches_hand_out_the_complete_search_read_only():
    graph = GridPlanner(_walled_map(), 0.2).graph
    search = ShortestPaths(graph)
    want_d, want_p = search.run([7], predecessors=True)
    kept = KeptSearches(search)
    got_d, got_p = kept.run(7)
    np.testing.assert_array_equal(got_d, want_d)
    np.testing.assert_array_equal(got_p, want_p)
    assert kept.run(7)[0] is got_d  # kept, not searched again
    with pytest.raises(ValueError):
        got_d[0] = 1.0
    kept.keep = 3  # the oldest are let go beyond the budget
    for s in range(6):
        kept.run(s)
    assert len(kept._kept) == 3


def test_staged_search_equals_the_two_searches_it_replaces(graph):
    search = ShortestPaths(graph)
    rng = np.random.default_rng(5)
    n = graph.shape[0]
    cases = 0
    for i in range(120):
        source = int(rng.integers(n))
        goals = np.unique(rng.integers(n, size=1 + i % 12))
        must = rng.random(goals.size) < (0.0, 0.3, 1.0)[i % 3]
        limit = (1.5, 4.0, 8.0, 20.0, 60.0)[i % 5]
        dist, pred = search.run([source], limit, predecessors=True, targets=goals)
        reach = np.isfinite(dist[goals])
        if not reach.any() or (must & ~reach).any():
            dist, pred = search.run([source], np.inf, predecessors=True, targets=goals)
            cases += 1
        got_d, got_p = search.within_unless(source, limit, goals, must)
        np.testing.assert_array_equal(got_d, dist)
        np.testing.assert_array_equal(got_p, pred)
    assert 0 < cases < 120  # both branches were taken


@pytest.fixture(
    scope="module",
    params=["lattice", "open", "walled", "walled-landmarks", "city2", "city2-road-map"],
)
def located(request):
    """Searches with node coordinates: map grids (one with landmarks too) and a belief-cell
    road map (which aims by landmarks)."""
    from searchtrack.world.planner import CellGraph
    from searchtrack.world.visibility import geometry_for

    if request.param == "lattice":  # 4-neighbour unit steps: ties of equal distances everywhere
        import scipy.sparse as sp

        side = 25
        node = np.arange(side * side).reshape(side, side)
        a = np.concatenate([node[:, :-1].ravel(), node[:-1, :].ravel()])
        b = np.concatenate([node[:, 1:].ravel(), node[1:, :].ravel()])
        w = np.ones(2 * a.size)
        lattice = sp.csr_matrix((w, (np.r_[a, b], np.r_[b, a])), shape=(side**2, side**2))
        xy = np.stack(np.divmod(np.arange(side * side), side), axis=1).astype(float)
        return ShortestPaths(lattice, xy)
    if request.param == "open":  # nothing but ties: every mix of the same steps
        grid_map = OccupancyMap(np.zeros((30, 30), dtype=bool), resolution_m=1.0, name="open")
    else:
        grid_map = _walled_map() if request.param.startswith("walled") else load_env("city2")
    planner = GridPlanner(grid_map, 0.2)
    if request.param == "walled-landmarks":
        grid = planner.searches
        return ShortestPaths(planner.graph, grid.xy, octile=True, landmarks=4)
    if request.param == "city2-road-map":
        return CellGraph(planner, geometry_for(grid_map, 1.0, 8.0, True)).searches
    return planner.searches


def test_located_graphs_are_symmetric_with_edges_no_shorter_than_the_line(located):
    import scipy.sparse as sp

    g = sp.csr_matrix((located.weights, located.indices, located.indptr))
    assert abs(g - g.T).nnz == 0
    rows = np.repeat(np.arange(located.n), np.diff(located.indptr))
    dx, dy = np.abs(located.xy[located.indices] - located.xy[rows]).T
    line = np.hypot(dx, dy)
    if located.octile:
        line = np.maximum(dx, dy) + (np.sqrt(2) - 1) * np.minimum(dx, dy)
    assert (located.weights >= line * (1 - 1e-12)).all()


def test_goal_directed_paths_equal_dijkstras_bit_for_bit(located):
    rng = np.random.default_rng(6)
    n = located.n
    reached = 0
    for i in range(60):
        source, goal = (int(x) for x in rng.integers(n, size=2))
        limit = (np.inf, 15.0, 40.0)[i % 3]
        dist, pred = located.run([source], limit, predecessors=True, targets=[goal])
        want = _chain(pred, goal)[::-1] if np.isfinite(dist[goal]) else []
        assert located.path(source, goal, limit).tolist() == want
        reached += bool(want)
        goals = rng.integers(n, size=1 + i % 5)
        dist, pred = located.run([source], np.inf, predecessors=True, targets=goals)
        got_d, got_p = located.toward(source, goals)
        np.testing.assert_array_equal(got_d[goals], dist[goals])
        for k in goals[np.isfinite(dist[goals])]:
            assert _chain(got_p, int(k)) == _chain(pred, int(k))
    assert 10 < reached <= 60


def test_kept_goal_directed_searches_give_the_paths_of_a_new_search(located):
    class Counted:
        def __init__(self) -> None:
            self.n, self.searches = located.n, 0

        def chain(self, source: int, goal: int) -> tuple[np.ndarray, np.ndarray]:
            self.searches += 1
            return located.chain(source, goal)

    rng = np.random.default_rng(8)
    n = located.n
    counted = Counted()
    kept = KeptSearches(counted, keep_toward=2)  # type: ignore[arg-type]
    sources = [int(s) for s in rng.integers(n, size=3)]
    pool = rng.integers(n, size=6)
    asked = [
        (sources[0], pool[:3]),  # 3 searched
        (sources[0], pool[[2, 0, 2]]),  # kept, in another order, one twice
        (sources[0], pool[1:5]),  # 2 searched, 2 kept
        (sources[1], np.array([sources[1], pool[5]])),  # the source itself: 2 searched
        (sources[2], pool[:2]),  # 2 searched; sources[0] is let go
        (sources[0], pool[:1]),  # searched again; sources[1] is let go
        (sources[0], pool[:1]),  # kept
    ]
    for source, goals in asked:
        chains = kept.chains(source, goals)
        want_d, want_p = located.toward(source, goals)
        assert len(chains) == len(goals)
        # Each goal's path, kept or searched: the predecessor chain of a new search to it,
        # with its distances (empty and out of reach alike).
        for k, (nodes, d) in zip(goals.tolist(), chains, strict=True):
            want = located.chain(source, k)
            np.testing.assert_array_equal(nodes, want[0])
            np.testing.assert_array_equal(d, want[1])
            assert nodes.tolist() == _chain(want_p, k) if nodes.size else np.isinf(want_d[k])
            if nodes.size:
                assert d[0] == want_d[k] and nodes[-1] == source
            assert not nodes.flags.writeable and not d.flags.writeable  # the kept paths
    assert counted.searches == 3 + 0 + 2 + 2 + 2 + 1 + 0
    assert len(kept._toward) == 2
    with pytest.raises(ValueError, match="out of range"):
        kept.chains(n, pool)


def test_directed_staged_search_reaches_flagged_goals_beyond_the_limit(located):
    """Within the limit as before; a flagged goal beyond it gets the complete search's
    distance and path; the other goals beyond it stay unreached unless such a path passes
    through them."""
    rng = np.random.default_rng(7)
    n = located.n
    directed_cases = 0
    for i in range(80):
        source = int(rng.integers(n))
        goals = np.unique(rng.integers(n, size=2 + i % 10))
        must = rng.random(goals.size) < 0.4
        limit = (4.0, 10.0, 25.0)[i % 3]
        near, near_p = located.run([source], limit, predecessors=True, targets=goals)
        full, full_p = located.run([source], np.inf, predecessors=True, targets=goals)
        got_d, got_p = located.within_unless(source, limit, goals, must, directed=True)
        within = np.isfinite(near[goals])
        if not within.any():  # nothing within: the complete search, as before
            np.testing.assert_array_equal(got_d[goals], full[goals])
            continue
        directed_cases += bool((must & ~within).any())
        for k, inside, flagged in zip(goals, within, must, strict=True):
            if inside:
                assert got_d[k] == near[k] and _chain(got_p, k) == _chain(near_p, k)
            elif (flagged and np.isfinite(full[k])) or np.isfinite(got_d[k]):
                assert got_d[k] == full[k] and _chain(got_p, k) == _chain(full_p, k)
            else:
                assert np.isinf(got_d[k])
    assert directed_cases > 5


def test_landmark_bounds_never_exceed_the_distance():
    from searchtrack.world.planner import ROAD_LANDMARKS, CellGraph
    from searchtrack.world.visibility import geometry_for

    grid_map = load_env("city2")
    search = CellGraph(GridPlanner(grid_map, 0.2), geometry_for(grid_map, 1.0, 8.0, True)).searches
    lm = search.landmark_distances
    assert lm.shape == (search.n, ROAD_LANDMARKS) and not lm.flags.writeable
    assert len({int(np.argmin(lm[:, k])) for k in range(ROAD_LANDMARKS)}) == ROAD_LANDMARKS
    rng = np.random.default_rng(11)
    for a in rng.integers(search.n, size=6):
        d = search.run(np.array([a]), np.inf)[0]
        both = np.isfinite(d)
        bound = np.abs(lm[a] - lm[both]).max(axis=1)
        assert (bound <= d[both] * (1 + 1e-12) + 1e-12).all()


def test_landmarks_tell_apart_the_parts_of_a_graph():
    """Two lattices with no edge between them: the landmarks lie in the larger one, and a goal
    in the other part is out of reach, as a complete search says."""
    import scipy.sparse as sp

    def lattice(side: int, first: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        node = first + np.arange(side * side).reshape(side, side)
        a = np.concatenate([node[:, :-1].ravel(), node[:-1, :].ravel()])
        b = np.concatenate([node[:, 1:].ravel(), node[1:, :].ravel()])
        xy = np.stack(np.divmod(np.arange(side * side), side), axis=1).astype(float)
        return a, b, xy + 100.0 * (first > 0)

    a1, b1, xy1 = lattice(4, 0)  # nodes 0..15: the smaller part holds node 0
    a2, b2, xy2 = lattice(10, 16)
    a, b = np.r_[a1, a2], np.r_[b1, b2]
    n = 16 + 100
    g = sp.csr_matrix((np.ones(2 * a.size), (np.r_[a, b], np.r_[b, a])), shape=(n, n))
    search = ShortestPaths(g, np.vstack([xy1, xy2]), landmarks=3)
    lm = search.landmark_distances
    assert np.isinf(lm[:16]).all() and np.isfinite(lm[16:]).all()
    for source, goal in ((3, 50), (50, 3), (20, 90), (1, 14)):
        want = search.run([source], np.inf, predecessors=True, targets=[goal])
        nodes, d = search.chain(source, goal)
        assert bool(nodes.size) == bool(np.isfinite(want[0][goal]))
        if nodes.size:
            assert d[0] == want[0][goal]
        assert search.path(source, goal).size == nodes.size
