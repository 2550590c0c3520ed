"""Statistics of a map: free area, obstacle share, corridor width, connectivity for a robot."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from searchtrack.world.grid import OccupancyMap
from searchtrack.world.planner import free_components


@dataclass(frozen=True)
class MapStats:
    """What :func:`map_stats` measures.

    Attributes:
        width_m, height_m: the map's extent [m].
        free_area_m2: area of the free cells [m²].
        obstacle_share: share of cells that are obstacles.
        mean_corridor_width_m: the free space's mean width along its centre lines [m] (see
            :func:`mean_corridor_width`).
        components: connected parts of the free space for a robot of ``radius_m`` (1: every
            free place reachable from every other).
        reachable_area_m2: area of the largest of them [m²].
        radius_m: the robot radius the two above are for [m].
    """

    width_m: float
    height_m: float
    free_area_m2: float
    obstacle_share: float
    mean_corridor_width_m: float
    components: int
    reachable_area_m2: float
    radius_m: float

    def as_dict(self) -> dict[str, Any]:
        """The statistics as a plain dict (for JSON)."""
        return asdict(self)


def map_stats(grid_map: OccupancyMap, radius_m: float = 0.2) -> MapStats:
    """Measure ``grid_map`` for a robot of ``radius_m`` [m]."""
    res = grid_map.resolution_m
    labels = free_components(grid_map, radius_m) if (~grid_map.inflated(radius_m)).any() else None
    w, h = grid_map.size_m
    return MapStats(
        width_m=w,
        height_m=h,
        free_area_m2=float((~grid_map.occupied).sum()) * res**2,
        obstacle_share=grid_map.obstacle_fraction,
        mean_corridor_width_m=mean_corridor_width(grid_map),
        components=0 if labels is None else int(labels.max()) + 1,
        reachable_area_m2=0.0 if labels is None else float((labels == 0).sum()) * res**2,
        radius_m=float(radius_m),
    )


#: Disc radii tried by :func:`mean_corridor_width`: every whole grid cell up to this many, then
#: as many again spaced geometrically up to the largest.
WIDTH_LEVELS = 24
#: Most cells :func:`mean_corridor_width` works on (larger maps are measured on a coarser grid).
WIDTH_MAX_CELLS = 1 << 21


def mean_corridor_width(grid_map: OccupancyMap) -> float:
    """Mean width of the free space [m]: its local width averaged over the free area (0 for a
    map without free cells).

    The local width of a free point is the diameter of the widest disc of free space that holds
    it (the "local thickness" of porous-media analysis; the map's edge counts as an obstacle):
    in a corridor its width, in a room about its width across, whatever their direction.

    It is computed from the distance transform on a grid of half the map's cell side: there, a
    passage of whole map cells has two rows of cells beside its centre line whose distance to
    the nearest obstacle cell's centre is the half-width, so a straight passage's width comes
    out exact. Disc radii are taken in whole cells up to :data:`WIDTH_LEVELS` and spaced
    geometrically (about 5 % apart) above. A map of more than :data:`WIDTH_MAX_CELLS` / 4
    cells is measured on its own grid instead (widths then to within a cell), and one of more
    than :data:`WIDTH_MAX_CELLS` on a coarser one whose cell is an obstacle where any of the
    cells it covers is (narrower by up to a coarse cell).
    """
    from scipy import ndimage  # imported when first needed (a tenth of a second)

    occ = grid_map.occupied
    cells = occ.size
    grid: np.ndarray
    if 4 * cells <= WIDTH_MAX_CELLS:
        grid, cell_m = np.repeat(np.repeat(occ, 2, axis=0), 2, axis=1), grid_map.resolution_m / 2
    elif cells <= WIDTH_MAX_CELLS:
        grid, cell_m = occ, grid_map.resolution_m
    else:
        k = int(np.ceil(np.sqrt(cells / WIDTH_MAX_CELLS)))
        h, w = (-(-n // k) * k for n in occ.shape)
        block = np.ones((h, w), dtype=bool)
        block[: occ.shape[0], : occ.shape[1]] = occ
        grid = np.asarray(block.reshape(h // k, k, w // k, k).any(axis=(1, 3)))
        cell_m = grid_map.resolution_m * k
    free = ~grid
    if not free.any():
        return 0.0
    padded = np.pad(free, 1, constant_values=False)
    half_width = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]  # [cells of `grid`]
    top = float(half_width.max())
    levels = np.arange(1.0, min(top, WIDTH_LEVELS) + 1.0)
    if top > WIDTH_LEVELS:
        levels = np.union1d(levels, np.floor(np.geomspace(WIDTH_LEVELS, top, WIDTH_LEVELS)))
    width = np.zeros(free.shape)
    for radius in levels[::-1]:
        centres = half_width >= radius
        # Cells within reach of a disc of this radius about a centre that has room for it.
        reach = ndimage.distance_transform_edt(~centres)
        width[free & (width == 0) & (reach <= radius - 0.5)] = 2.0 * radius
    return float(width[free].mean() * cell_m)
