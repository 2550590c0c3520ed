"""The belief cells' road map (CellGraph): in one piece wherever the map grid is, and its paths
collision-free and as long as its distances say, detour edges through narrow doors included."""

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from searchtrack import Scenario
from searchtrack.sim.engine import Mission
from searchtrack.world.builtin import load_env
from searchtrack.world.planner import CellGraph, GridPlanner, path_length
from searchtrack.world.visibility import geometry_for


def _road_map(env: str) -> tuple[GridPlanner, CellGraph]:
    grid_map = load_env(env)
    planner = GridPlanner(grid_map, 0.2)
    return planner, CellGraph(planner, geometry_for(grid_map, 1.0, 8.0, True))


@pytest.mark.parametrize("env", ["room", "warehouse", "city1"])
def test_the_road_map_joins_what_the_map_grid_joins(env):
    """On ``room`` the doors are one 0.4 m grid cell wide, narrower than a belief cell: with
    straight edges alone its road map fell into 16 parts (warehouse: 362) while a robot can
    walk through every door."""
    planner, graph = _road_map(env)
    _, road = connected_components(graph.graph, directed=False)
    _, grid = connected_components(planner.graph, directed=False)
    grid_of_cell = grid[planner.node_at(graph.geometry.cell_xy)]
    # Cells in one part of the map grid are in one part of the road map, and the other way.
    pairs = set(zip(road.tolist(), grid_of_cell.tolist(), strict=True))
    assert len(pairs) == len(set(road.tolist())) == len(set(grid_of_cell.tolist()))
    if env != "city1":
        assert graph.detours and len(set(road.tolist())) == 1


def test_an_open_map_gets_no_detour_edges():
    _, graph = _road_map("open")
    assert graph.detours == {}


@pytest.mark.parametrize("env", ["room", "warehouse"])
def test_road_map_paths_are_free_and_as_long_as_the_distances(env):
    planner, graph = _road_map(env)
    geo = graph.geometry
    rng = np.random.default_rng(3)
    through_detour = 0
    for src in rng.choice(geo.n_cells, 12, replace=False):
        dist, pred = graph.distances(np.array([src]), predecessors=True)
        for dst in rng.choice(geo.n_cells, 10, replace=False):
            path = graph.path(geo.cell_xy[src], pred, int(dst))
            np.testing.assert_array_equal(path[-1], geo.cell_xy[dst])
            # At an exact cell corner the traversal's tie-break depends on the direction, and
            # the straight edges were tested from the lower cell index on.
            fwd = planner.segment_free(path[:-1], path[1:])
            assert (fwd | planner.segment_free(path[1:], path[:-1])).all()
            cells = [int(dst)]
            while pred[cells[-1]] >= 0:
                cells.append(int(pred[cells[-1]]))
            hops = list(zip(cells[1:], cells[:-1], strict=True))
            through_detour += any(h in graph.detours for h in hops)
            # The start's own point is skipped when the path can go straight past it, so the
            # polyline is at most as long as the search's distance.
            assert path_length(path) <= dist[dst] + 1e-9
            if len(cells) > 1:
                start, second = geo.cell_xy[src], geo.cell_xy[cells[-2]]
                if not planner.segment_free(start[None], second[None])[0]:
                    assert path_length(path) == pytest.approx(dist[dst])
    assert through_detour > 0


def test_an_agent_in_a_cell_that_spans_a_wall_gets_a_path_round_it():
    # On room, this start lies in a belief cell whose point is behind a wall and more than
    # 10 m round it on the grid. The road map used to hand back the straight segment through
    # the wall, which the motion refused, and the agent stood still for the whole mission.
    sc = Scenario.build(
        {
            "map": {"env": "room"},
            "agents": {"count": 1},
            "targets": {"count": 1},
            "cap_s": 60.0,
            "method": {"name": "nearest-frontier"},
        }
    )
    mission = Mission(
        sc, agent_start=np.array([[19.14518, 4.62576513]]), target_start=np.array([[2.2, 23.0]])
    )
    xy = mission.run().agent_xy[:, 0]
    assert np.hypot(*np.diff(xy, axis=0).T).sum() > 10.0
