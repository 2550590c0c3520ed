"""Warehouses: parallel rack rows with aisles between them, cross aisles and loading docks."""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from searchtrack.errors import ConfigError
from searchtrack.world.generators.base import (
    GeneratorParams,
    Layout,
    MapGenerator,
    restore_lost_regions,
    scatter_boxes,
    split_lengths,
)

#: Outer wall thickness [m].
WALL_M = 0.4
#: Shortest rack run [m].
MIN_RACK_M = 2.0
#: Pallet sides [m].
PALLET_M = (0.8, 1.2)


class WarehouseParams(GeneratorParams):
    """Parameters of :class:`WarehouseGenerator`."""

    width_m: float = Field(60.0, ge=8.0, le=2000.0, description="map width [m]")
    height_m: float = Field(40.0, ge=8.0, le=2000.0, description="map height [m]")
    aisle_m: float = Field(2.0, gt=0.0, le=20.0, description="aisle width between rack rows [m]")
    shelf_depth_m: float = Field(
        1.2, gt=0.0, le=10.0, description="depth of a rack row (back-to-back shelves) [m]"
    )
    shelf_length_m: float = Field(
        12.0, ge=MIN_RACK_M, le=500.0, description="length of a rack run between cross aisles [m]"
    )
    cross_aisle_m: float = Field(3.0, gt=0.0, le=20.0, description="cross-aisle width [m]")
    margin_m: float = Field(
        4.0, gt=0.0, le=100.0, description="depth of the open dock area at each end [m]"
    )
    gaps: float = Field(0.1, ge=0.0, le=0.9, description="share of rack runs left out")
    clutter: float = Field(
        0.05, ge=0.0, le=0.5, description="share of the dock areas covered by pallets"
    )

    @model_validator(mode="after")
    def _passable(self) -> WarehouseParams:
        self.check_wider_than_robot(
            aisle_m=self.aisle_m, cross_aisle_m=self.cross_aisle_m, margin_m=self.margin_m
        )
        return self


class WarehouseGenerator(MapGenerator[WarehouseParams]):
    """A warehouse hall inside outer walls.

    Rack rows run along the longer side of the hall, ``aisle_m`` apart; cross aisles cut every
    row into runs of about ``shelf_length_m`` (the cuts line up from row to row, with the run
    lengths drawn from the seed), and an open dock area ``margin_m`` deep lies at each end. A
    share ``gaps`` of the runs is missing (an empty bay, a forklift lane), and pallets cover
    ``clutter`` of the docks without blocking any way through.

    Features: ``racks`` (runs placed), ``aisles`` (aisles between and beside the rows).
    """

    name = "warehouse"
    kind_id = 2
    Params = WarehouseParams

    def layout(self, rng: np.random.Generator, details: np.random.Generator) -> Layout:
        """Racks and aisles from ``rng``; pallets from ``details``."""
        p = self.params
        h, w = p.shape
        if h > w:  # lay the racks out along the longer side, then turn the picture
            turned = self._rows_along_x(rng, details, w, h)
            regions = [(c0, c1, r0, r1) for r0, r1, c0, c1 in turned.regions]
            return Layout(np.ascontiguousarray(turned.occupied.T), turned.features, regions)
        return self._rows_along_x(rng, details, h, w)

    def _rows_along_x(
        self, rng: np.random.Generator, details: np.random.Generator, h: int, w: int
    ) -> Layout:
        p = self.params
        tw = p.cells(WALL_M)
        aisle, cross = p.passage_cells(p.aisle_m), p.passage_cells(p.cross_aisle_m)
        depth, margin = p.cells(p.shelf_depth_m), p.passage_cells(p.margin_m)
        inner_h, inner_w = h - 2 * tw, w - 2 * tw
        zone_w = inner_w - 2 * margin
        n_rows = (inner_h - aisle) // (depth + aisle)
        if n_rows < 1 or zone_w < p.cells(MIN_RACK_M):
            raise ConfigError(
                f"warehouse: a {p.width_m:g} x {p.height_m:g} m hall has no room for one rack "
                f"row ({p.shelf_depth_m:g} m deep, {p.aisle_m:g} m aisles on both sides, "
                f"{p.margin_m:g} m docks at both ends); make the map larger or those smaller"
            )
        occ = np.ones((h, w), dtype=bool)
        occ[tw : h - tw, tw : w - tw] = False
        regions: list[tuple[int, int, int, int]] = []

        # Rows: what is left over widens the first and last aisle.
        spare = inner_h - aisle - n_rows * (depth + aisle)
        below = int(rng.integers(spare + 1))
        n_runs = max(1, round((zone_w + cross) / (p.cells(p.shelf_length_m) + cross)))
        while n_runs > 1 and zone_w - (n_runs - 1) * cross < n_runs * p.cells(MIN_RACK_M):
            n_runs -= 1
        runs = split_lengths(rng, zone_w - (n_runs - 1) * cross, n_runs, p.cells(MIN_RACK_M))
        racks = 0
        row = tw + aisle + below
        x0 = tw + margin
        for _ in range(n_rows):
            c = x0
            for length in runs:
                if rng.random() >= p.gaps:
                    occ[row : row + depth, c : c + length] = True
                    racks += 1
                c += length + cross
            regions.append((row - aisle, row, x0, w - tw - margin))  # the aisle below the row
            row += depth + aisle
        regions.append((row - aisle, row, x0, w - tw - margin))  # the last aisle
        # Docks at both ends, with pallets.
        docks = np.zeros((h, w), dtype=bool)
        docks[tw : h - tw, tw : tw + margin] = True
        docks[tw : h - tw, w - tw - margin : w - tw] = True
        regions += [(tw, h - tw, tw, tw + margin), (tw, h - tw, w - tw - margin, w - tw)]
        bare = occ.copy()
        scatter_boxes(occ, docks, p.clutter, PALLET_M, details, p)
        restore_lost_regions(occ, bare, regions, p)
        return Layout(occ, {"racks": racks, "aisles": n_rows + 1}, regions)
