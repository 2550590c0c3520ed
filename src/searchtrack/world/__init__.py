"""The static world: maps and their loaders, geometry, line of sight and shortest paths."""

from searchtrack.world.builtin import BUILTIN_ENVS, CITY_RESOLUTION_M, EnvInfo, load_env
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.loaders import load_image, load_map, load_movingai, load_ros_yaml
from searchtrack.world.planner import GridPlanner, path_length, planner_for
from searchtrack.world.visibility import BeliefGeometry, geometry_for, segments_clear

__all__ = [
    "BUILTIN_ENVS",
    "CITY_RESOLUTION_M",
    "BeliefGeometry",
    "EnvInfo",
    "GridPlanner",
    "OccupancyMap",
    "geometry_for",
    "load_env",
    "load_image",
    "load_map",
    "load_movingai",
    "load_ros_yaml",
    "path_length",
    "planner_for",
    "segments_clear",
]
