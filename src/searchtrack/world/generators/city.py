"""City districts: blocks of buildings between streets, alleys inside blocks, open squares."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from pydantic import Field, model_validator

from searchtrack.world.generators.base import (
    GeneratorParams,
    Layout,
    MapGenerator,
    restore_lost_regions,
    scatter_boxes,
    split_lengths,
)

#: Block sides vary by this factor either way around ``block_m``.
BLOCK_SPREAD = 0.3
#: Smallest block side [m].
MIN_BLOCK_M = 4.0
#: Typical side of one building's lot [m]; a block holds about (side / LOT_M)² lots.
LOT_M = 8.0
#: Smallest lot side [m].
MIN_LOT_M = 3.0
#: Chance that the boundary between two lots of a block is an alley (else they share a wall).
ALLEY_PROB = 0.5
#: Largest distance a building stands back from a street or alley [m].
SETBACK_M = 1.2
#: Street furniture sides [m]: trees, kiosks, bins.
FURNITURE_M = (0.6, 1.2)


class CityParams(GeneratorParams):
    """Parameters of :class:`CityGenerator`."""

    width_m: float = Field(60.0, ge=8.0, le=2000.0, description="map width [m]")
    height_m: float = Field(60.0, ge=8.0, le=2000.0, description="map height [m]")
    block_m: float = Field(
        16.0, ge=MIN_BLOCK_M, le=500.0, description="mean side of a city block [m]"
    )
    street_m: float = Field(5.0, gt=0.0, le=50.0, description="street width [m]")
    alley_m: float = Field(1.6, gt=0.0, le=20.0, description="width of alleys inside blocks [m]")
    park_share: float = Field(
        0.1, ge=0.0, le=1.0, description="share of blocks left open as squares and parks"
    )
    clutter: float = Field(
        0.02,
        ge=0.0,
        le=0.5,
        description="share of the open ground covered by street furniture (trees, kiosks)",
    )

    @model_validator(mode="after")
    def _passable(self) -> CityParams:
        self.check_wider_than_robot(street_m=self.street_m, alley_m=self.alley_m)
        return self


class CityGenerator(MapGenerator[CityParams]):
    """A district of city blocks with no outer wall (streets run off the map's edges).

    Streets cross the map in both directions ``street_m`` wide, blocks between them about
    ``block_m`` on a side (each drawn within ±30 %). A share ``park_share`` of the blocks are
    open squares; the others are cut into lots of about 8 m, and each boundary between two
    lots is either an alley ``alley_m`` wide or a shared wall. Buildings fill their lots and
    stand back from streets and alleys by up to 1.2 m, never from a shared wall, so no
    courtyard is ever closed in. Street furniture covers ``clutter`` of the open ground
    (never an alley).

    Features: ``blocks`` (built blocks), ``buildings`` (lots built on), ``squares``.
    """

    name = "city"
    kind_id = 3
    Params = CityParams

    def layout(self, rng: np.random.Generator, details: np.random.Generator) -> Layout:
        """Streets, blocks and buildings from ``rng``; street furniture from ``details``."""
        p = self.params
        h, w = p.shape
        occ = np.zeros((h, w), dtype=bool)
        street = p.passage_cells(p.street_m)
        alley = p.passage_cells(p.alley_m)
        rows = self._blocks(rng, h, street)
        cols = self._blocks(rng, w, street)
        regions: list[tuple[int, int, int, int]] = []
        alley_boxes: list[tuple[int, int, int, int]] = []
        counts = {"blocks": 0, "buildings": 0, "squares": 0}
        for r0, r1 in rows:
            for c0, c1 in cols:
                if rng.random() < p.park_share:
                    counts["squares"] += 1
                    regions.append((r0, r1, c0, c1))
                    continue
                counts["blocks"] += 1
                built, alleys = self._build_block(rng, occ, (r0, r1, c0, c1), alley)
                counts["buildings"] += built
                alley_boxes += alleys
        # Every street, each way, must be reachable (the strips the map's edge leaves beside a
        # block may be narrower than a street, and than the robot: not those).
        regions += [(a, b, 0, w) for a, b in _gaps(rows, h) if b - a >= street]
        regions += [(0, h, a, b) for a, b in _gaps(cols, w) if b - a >= street]
        alley_mask = np.zeros((h, w), dtype=bool)
        for r0, r1, c0, c1 in alley_boxes:
            alley_mask[r0:r1, c0:c1] = True
        bare = occ.copy()
        scatter_boxes(occ, ~occ, p.clutter, FURNITURE_M, details, p, keep_clear=alley_mask)
        restore_lost_regions(occ, bare, regions + alley_boxes, p)
        return Layout(occ, counts, regions + alley_boxes)

    def _blocks(self, rng: np.random.Generator, n: int, street: int) -> list[tuple[int, int]]:
        """Blocks along one axis of ``n`` cells as (start, end) cells, streets between them;
        the first street starts at a random offset, so blocks may run off the edges."""
        p = self.params
        lo, hi = (1 - BLOCK_SPREAD) * p.block_m, (1 + BLOCK_SPREAD) * p.block_m
        least = p.cells(MIN_LOT_M)
        out = []
        pos = -int(rng.integers(p.cells(lo)))  # the first block may start off the map
        while pos < n:
            size = p.cells(float(rng.uniform(lo, hi)))
            start, end = max(pos, 0), min(pos + size, n)
            if end - start >= least:
                out.append((start, end))
            pos += size + street
        if len(out) == 1:
            # One block across the whole map would cut the streets the other way apart: a
            # street through its middle joins them (the map is all street if that leaves no
            # room for lots).
            start, end = out[0]
            s0 = (start + end - street) // 2
            out = [b for b in ((start, s0), (s0 + street, end)) if b[1] - b[0] >= least]
        return out

    def _build_block(
        self,
        rng: np.random.Generator,
        occ: np.ndarray,
        block: tuple[int, int, int, int],
        alley: int,
    ) -> tuple[int, list[tuple[int, int, int, int]]]:
        """Cut the block into lots and put a building on each; returns how many, and the
        block's alleys as cell boxes."""
        p = self.params
        r0, r1, c0, c1 = block
        h, w = occ.shape
        # A block's side on the map's edge faces no street: buildings stand back from it never
        # (the strip would be a pocket closed by the edge).
        row_cuts = self._lots(rng, r0, r1, alley, r0 > 0, r1 < h)
        col_cuts = self._lots(rng, c0, c1, alley, c0 > 0, c1 < w)
        setback = p.cells(SETBACK_M)
        for a0, a1, open_lo, open_hi in row_cuts:
            for b0, b1, open_left, open_right in col_cuts:
                # Only sides on a street or an alley stand back.
                s = rng.integers(0, setback + 1, size=4) * np.array(
                    [open_lo, open_hi, open_left, open_right]
                )
                top, bottom = a0 + int(s[0]), a1 - int(s[1])
                left, right = b0 + int(s[2]), b1 - int(s[3])
                if bottom > top and right > left:
                    occ[top:bottom, left:right] = True
        alleys = [(a, b, c0, c1) for a, b in _inner_gaps(row_cuts)]
        alleys += [(r0, r1, a, b) for a, b in _inner_gaps(col_cuts)]
        return len(row_cuts) * len(col_cuts), alleys

    def _lots(
        self,
        rng: np.random.Generator,
        start: int,
        end: int,
        alley: int,
        open_start: bool,
        open_end: bool,
    ) -> list[tuple[int, int, bool, bool]]:
        """Lots along one side of a block: (start, end, open before, open after), where open
        means a street or an alley lies on that side (``open_start``, ``open_end``: whether
        the block's own ends face a street)."""
        p = self.params
        length = end - start
        n = max(1, min(3, round(length * p.resolution_m / LOT_M)))
        alleys = [bool(rng.random() < ALLEY_PROB) for _ in range(n - 1)]
        while n > 1 and length - alley * sum(alleys) < n * p.cells(MIN_LOT_M):
            n -= 1
            alleys = alleys[: n - 1]
        sizes = split_lengths(rng, length - alley * sum(alleys), n, min(p.cells(MIN_LOT_M), length))
        out = []
        pos = start
        for k, size in enumerate(sizes):
            before = open_start if k == 0 else alleys[k - 1]
            after = open_end if k == n - 1 else alleys[k]
            out.append((pos, pos + size, before, after))
            pos += size + (alley if k < n - 1 and alleys[k] else 0)
        return out


def _gaps(blocks: list[tuple[int, int]], n: int) -> list[tuple[int, int]]:
    """The streets along one axis of ``n`` cells: the (start, end) gaps around ``blocks``."""
    edges = [0, *(v for b in blocks for v in b), n]
    return [(a, b) for a, b in zip(edges[::2], edges[1::2], strict=True) if b > a]


def _inner_gaps(lots: list[tuple[int, int, bool, bool]]) -> list[tuple[int, int]]:
    """The alleys between consecutive lots (gaps of at least one cell)."""
    return [(a[1], b[0]) for a, b in pairwise(lots) if b[0] > a[1]]
