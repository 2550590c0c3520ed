"""Built-in environments, shipped inside the package.

The maps are MovingAI benchmark maps (N. Sturtevant, "Benchmarks for Grid-Based
Pathfinding", IEEE TCIAIG 2012), made available under the Open Data Commons Attribution
License; see ``searchtrack/data/maps/README.md`` for sources and checksums. Each map is used whole
at 0.4 m per cell (a 256x256 city is 102.4 m square, the scale of the paper's ~100x100 m city
areas). ``room``, ``warehouse``, ``den520d`` and ``chantry`` are maps of other kinds (indoor,
warehouse, game levels) for the ``generalisation`` preset.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np

from searchtrack.errors import UnknownNameError
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.loaders import load_movingai

#: Cell side of the built-in city maps [m].
CITY_RESOLUTION_M = 0.4


@dataclass(frozen=True)
class EnvInfo:
    """A built-in environment: its name, what it is, and where it comes from."""

    name: str
    description: str
    file: str | None  # MovingAI file in searchtrack/data/maps, or None for a generated map
    in_experiments: bool = True


BUILTIN_ENVS: dict[str, EnvInfo] = {
    env.name: env
    for env in (
        EnvInfo("open", "empty 50 x 50 m area (the paper's 'open')", None),
        EnvInfo("city1", "Boston_0_256 (MovingAI), the paper's 'city1'", "Boston_0_256.map"),
        EnvInfo("city2", "Shanghai_0_256 (MovingAI), the paper's 'city2'", "Shanghai_0_256.map"),
        EnvInfo(
            "room",
            "room-64-64-8 (MovingAI MAPF), 25.6 m square of small rooms: generalisation",
            "room-64-64-8.map",
        ),
        EnvInfo(
            "warehouse",
            "warehouse-20-40-10-2-1 (MovingAI MAPF), 128 x 49 m of shelf rows: generalisation",
            "warehouse-20-40-10-2-1.map",
        ),
        EnvInfo(
            "den520d",
            "den520d (MovingAI, Dragon Age), 102 m square dungeon: generalisation",
            "den520d.map",
        ),
        EnvInfo(
            "chantry",
            "ht_chantry (MovingAI, Dragon Age 2), 65 x 56 m castle: generalisation",
            "ht_chantry.map",
        ),
        EnvInfo(
            "berlin1",
            "Berlin_1_256 (MovingAI): predictor training data only",
            "Berlin_1_256.map",
            in_experiments=False,
        ),
        EnvInfo(
            "berlin-large",
            "Berlin_0_1024 (MovingAI), 409.6 m square: scale tests",
            "Berlin_0_1024.map",
            in_experiments=False,
        ),
    )
}


@cache
def load_env(name: str) -> OccupancyMap:
    """Return the built-in environment ``name`` (cached: the same object on every call)."""
    if name not in BUILTIN_ENVS:
        raise UnknownNameError("environment", name, list(BUILTIN_ENVS))
    info = BUILTIN_ENVS[name]
    if info.file is None:
        side = round(50.0 / CITY_RESOLUTION_M)
        return OccupancyMap(
            np.zeros((side, side), dtype=bool), CITY_RESOLUTION_M, (0.0, 0.0), name, "generated"
        )
    ref = resources.files("searchtrack") / "data" / "maps" / info.file
    with resources.as_file(ref) as path:
        grid_map = load_movingai(path, CITY_RESOLUTION_M, name=name)
    return OccupancyMap(
        grid_map.occupied, CITY_RESOLUTION_M, (0.0, 0.0), name, f"MovingAI {info.file}"
    )
