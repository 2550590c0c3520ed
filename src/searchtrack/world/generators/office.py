"""Office floors: rows of rooms along corridors, doors onto the corridors, furniture inside."""

from __future__ import annotations

import math
from dataclasses import dataclass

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

#: Smallest room side [m] (inside its walls).
MIN_ROOM_M = 2.0
#: Chance that two neighbouring rooms of a row get a door between them.
CONNECTING_DOOR_PROB = 0.25
#: Chance of a second stairwell corridor at the other end when the floor has several corridors.
SECOND_CONNECTOR_PROB = 0.5
#: Furniture sides [m]: desks, cabinets, tables.
FURNITURE_M = (0.6, 1.8)
#: Floor kept free in front of every door [m].
DOOR_CLEAR_M = 0.8


class OfficeParams(GeneratorParams):
    """Parameters of :class:`OfficeGenerator`."""

    width_m: float = Field(50.0, ge=8.0, le=2000.0, description="map width [m]")
    height_m: float = Field(40.0, ge=8.0, le=2000.0, description="map height [m]")
    rooms: int = Field(16, ge=1, le=2000, strict=True, description="number of rooms")
    corridor_m: float = Field(2.0, gt=0.0, le=20.0, description="corridor width [m]")
    door_m: float = Field(1.0, gt=0.0, le=10.0, description="door width [m]")
    wall_m: float = Field(0.4, gt=0.0, le=2.0, description="wall thickness [m]")
    clutter: float = Field(
        0.1, ge=0.0, le=0.5, description="share of each room's floor covered by furniture"
    )

    @model_validator(mode="after")
    def _passable(self) -> OfficeParams:
        self.check_wider_than_robot(corridor_m=self.corridor_m, door_m=self.door_m)
        return self


@dataclass(frozen=True)
class _Plan:
    """The floor's arrangement in cells: corridors, bands of rooms, rooms per band."""

    corridors: int
    band_width: int  # cells of each band's width with one stairwell


class OfficeGenerator(MapGenerator[OfficeParams]):
    """An office floor inside outer walls.

    Horizontal corridors run the width of the floor with a band of rooms on each side; with
    more than one corridor a stairwell corridor at one end (sometimes both) joins them. Each
    room has a door onto its corridor and, now and then, one to its neighbour; a band without
    rooms (fewer rooms than bands) is an open-plan area on its corridor. The number of
    corridors follows from the room count: rooms come out roughly square. Furniture covers
    ``clutter`` of each room's floor, never in front of a door and never cutting a room off.

    Features: ``rooms`` (as asked), ``corridors``.
    """

    name = "office"
    kind_id = 1
    Params = OfficeParams

    def _plan(self) -> _Plan:
        """How many corridors (and stairwells) the rooms need, or a ConfigError saying how
        many rooms fit at most."""
        p = self.params
        h, w = p.shape
        tw, corr = p.cells(p.wall_m), p.passage_cells(p.corridor_m)
        side = self._min_side()
        inner_h, inner_w = h - 2 * tw, w - 2 * tw

        def band_room(n_c: int) -> int:  # height left for each band
            return (inner_h - n_c * (2 * tw + corr) - (n_c - 1) * tw) // (2 * n_c)

        def per_band_max(n_c: int) -> int:
            bw = inner_w - (corr + tw) * (1 if n_c > 1 else 0)
            return max(0, (bw + tw) // (side + tw))

        def fits(n_c: int) -> bool:
            return band_room(n_c) >= side and per_band_max(n_c) * 2 * n_c >= p.rooms

        area = p.width_m * p.height_m
        room_m = math.sqrt(area / p.rooms)
        target = max(1, round(p.height_m / (2 * room_m + p.corridor_m + 3 * p.wall_m)))
        top = max(1, inner_h // (2 * side + corr))
        order = sorted(range(1, top + 1), key=lambda n: (abs(n - target), n))
        for n_c in order:
            if fits(n_c):
                return _Plan(n_c, inner_w - (corr + tw) * int(n_c > 1))
        most = max(
            (per_band_max(n) * 2 * n for n in range(1, top + 1) if band_room(n) >= side),
            default=0,
        )
        if most == 0:
            raise ConfigError(
                f"office: a {p.width_m:g} x {p.height_m:g} m floor has no room for a "
                f"{p.corridor_m:g} m corridor with rooms of at least {self._min_side_m():g} m "
                "on either side; make the map larger or corridor_m smaller"
            )
        raise ConfigError(
            f"office: {p.rooms} rooms do not fit in {p.width_m:g} x {p.height_m:g} m with "
            f"corridor_m = {p.corridor_m:g}, door_m = {p.door_m:g}, wall_m = {p.wall_m:g} "
            f"(at most {most}); use fewer rooms or a larger map"
        )

    def _min_side(self) -> int:
        p = self.params
        return max(p.passage_cells(p.door_m) + 2, p.cells(MIN_ROOM_M))

    def _min_side_m(self) -> float:
        return self._min_side() * self.params.resolution_m

    def layout(self, rng: np.random.Generator, details: np.random.Generator) -> Layout:
        """Walls, corridors, rooms and doors from ``rng``; furniture from ``details``."""
        p = self.params
        plan = self._plan()
        h, w = p.shape
        tw, corr = p.cells(p.wall_m), p.passage_cells(p.corridor_m)
        door = p.passage_cells(p.door_m)
        side = self._min_side()
        occ = np.ones((h, w), dtype=bool)
        regions: list[tuple[int, int, int, int]] = []
        keep_clear = np.zeros((h, w), dtype=bool)
        clear = p.cells(DOOR_CLEAR_M)
        n_c = plan.corridors

        # Stairwells at the left or right end (a second one at the other end, sometimes).
        inner_r0, inner_r1, inner_c0, inner_c1 = tw, h - tw, tw, w - tw
        band_c0, band_c1 = inner_c0, inner_c1
        connectors: list[int] = []
        if n_c > 1:
            left = bool(rng.random() < 0.5)
            connectors.append(inner_c0 if left else inner_c1 - corr)
            both = rng.random() < SECOND_CONNECTOR_PROB
            max_rooms = -(-p.rooms // (2 * n_c))
            if both and plan.band_width - (corr + tw) >= max_rooms * (side + tw) - tw:
                connectors.append(inner_c1 - corr if left else inner_c0)
            for c in connectors:
                if c == inner_c0:
                    band_c0 = c + corr + tw
                else:
                    band_c1 = c - tw
        band_w = band_c1 - band_c0

        # Bands and corridors, bottom to top.
        spare_h = inner_r1 - inner_r0 - n_c * (2 * tw + corr) - (n_c - 1) * tw
        bands_h = split_lengths(rng, spare_h, 2 * n_c, side)
        bands: list[tuple[int, int, int]] = []  # (row0, height, wall row0 towards corridor)
        row = inner_r0
        for u in range(n_c):
            lo_h, hi_h = bands_h[2 * u], bands_h[2 * u + 1]
            lo0 = row
            corr0 = lo0 + lo_h + tw
            hi0 = corr0 + corr + tw
            occ[corr0 : corr0 + corr, inner_c0:inner_c1] = False
            regions.append((corr0, corr0 + corr, inner_c0, inner_c1))
            bands.append((lo0, lo_h, lo0 + lo_h))
            bands.append((hi0, hi_h, hi0 - tw))
            row = hi0 + hi_h + tw
        for c in connectors:
            occ[inner_r0:inner_r1, c : c + corr] = False
            regions.append((inner_r0, inner_r1, c, c + corr))

        # Rooms: as even a share per band as the count allows, the extra ones in random bands.
        per_band = np.full(len(bands), p.rooms // len(bands))
        per_band[rng.permutation(len(bands))[: p.rooms % len(bands)]] += 1
        rooms: list[tuple[int, int, int, int]] = []
        open_plan: list[tuple[int, int, int, int]] = []
        doors: list[tuple[int, int, int, int]] = []
        for (b0, bh, wall0), k in zip(bands, per_band, strict=True):
            if k == 0:
                # Open plan: the band and its wall onto the corridor are floor.
                r0, r1 = min(b0, wall0), max(b0 + bh, wall0 + tw)
                occ[r0:r1, band_c0:band_c1] = False
                open_plan.append((b0, b0 + bh, band_c0, band_c1))
                continue
            widths = split_lengths(rng, band_w - (int(k) - 1) * tw, int(k), side)
            c = band_c0
            for i, rw in enumerate(widths):
                occ[b0 : b0 + bh, c : c + rw] = False
                rooms.append((b0, b0 + bh, c, c + rw))
                dc = c + 1 + int(rng.integers(rw - door - 1))
                doors.append((wall0, wall0 + tw, dc, dc + door))
                if i + 1 < len(widths) and rng.random() < CONNECTING_DOOR_PROB:
                    dr = b0 + 1 + int(rng.integers(bh - door - 1))
                    doors.append((dr, dr + door, c + rw, c + rw + tw))
                c += rw + tw
        for r0, r1, c0, c1 in doors:
            occ[r0:r1, c0:c1] = False
            regions.append((r0, r1, c0, c1))
            keep_clear[max(r0 - clear, 0) : r1 + clear, max(c0 - clear, 0) : c1 + clear] = True

        # Furniture, room by room (and in open-plan areas).
        bare = occ.copy()
        for r0, r1, c0, c1 in rooms + open_plan:
            region = np.zeros((h, w), dtype=bool)
            region[r0:r1, c0:c1] = True
            scatter_boxes(occ, region, p.clutter, FURNITURE_M, details, p, keep_clear)
        regions += rooms + open_plan
        restore_lost_regions(occ, bare, regions, p)
        return Layout(occ, {"rooms": len(rooms), "corridors": n_c}, regions)
