"""The map-generator contract and the pieces every generator shares.

A generator turns a seed and typed parameters into an occupancy grid: :class:`MapGenerator`
with one verb, :meth:`MapGenerator.generate`. Every map it hands out is connected for the robot
it was made for: after the obstacles are inflated by ``robot_radius_m`` (as the planner
inflates them) the free space is one component of the planner's graph
(:func:`searchtrack.world.planner.free_components`). Layouts are built connected (doors,
aisles, streets and tunnels wider than the robot, clutter placed only where it cuts nothing
off); a last pass fills whatever free pocket is still cut off, and the map records how many
cells that took.

Randomness: one seed, two streams spawned from ``SeedSequence([seed, kind id, stream])``: the
layout (rooms, racks, blocks, the cave's rock) and the details (doors, clutter), so that more or
less clutter leaves the rooms where they were. No global random state is used.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from searchtrack.errors import ConfigError
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.planner import free_components

#: Largest grid side a generator builds [cells].
MAX_SIDE_CELLS = 4096
#: Smallest grid side [cells].
MIN_SIDE_CELLS = 16
#: Random stream ids inside a generator's seed (never renumber: maps depend on them).
LAYOUT_STREAM = 1
DETAIL_STREAM = 2


class GeneratorParams(BaseModel):
    """Parameters every generator has: the map's size and cell side, and the robot it is made
    for. Sizes are in metres; the generator rounds them to whole cells."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    width_m: float = Field(50.0, ge=8.0, le=2000.0, description="map width [m]")
    height_m: float = Field(40.0, ge=8.0, le=2000.0, description="map height [m]")
    resolution_m: float = Field(0.4, ge=0.05, le=2.0, description="cell side [m/cell]")
    robot_radius_m: float = Field(
        0.2,
        ge=0.0,
        le=2.0,
        description="radius of the largest robot the map must let through [m] (the scenario's "
        "agents.radius_m may not exceed it)",
    )

    @model_validator(mode="after")
    def _cells(self) -> GeneratorParams:
        for what, side_m in (("width_m", self.width_m), ("height_m", self.height_m)):
            n = round(side_m / self.resolution_m)
            if n > MAX_SIDE_CELLS:
                raise ValueError(
                    f"{what} / resolution_m = {side_m:g} / {self.resolution_m:g} gives {n} "
                    f"cells; at most {MAX_SIDE_CELLS}"
                )
            if n < MIN_SIDE_CELLS:
                raise ValueError(
                    f"{what} / resolution_m = {side_m:g} / {self.resolution_m:g} gives {n} "
                    f"cells; at least {MIN_SIDE_CELLS}"
                )
        return self

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (rows, cols)."""
        return (round(self.height_m / self.resolution_m), round(self.width_m / self.resolution_m))

    def cells(self, length_m: float) -> int:
        """``length_m`` as a whole number of cells, rounded up, at least one."""
        return max(1, math.ceil(length_m / self.resolution_m - 1e-9))

    def passage_cells(self, width_m: float) -> int:
        """Cells a door or passage of ``width_m`` gets: at least its width, and enough that
        a cell centre lies ``robot_radius_m`` from both sides (so the robot's planner, which
        keeps cell centres that far from obstacles, finds a lane through it)."""
        margin = max(0, math.ceil(self.robot_radius_m / self.resolution_m - 0.5 - 1e-9))
        return max(self.cells(width_m), 2 * margin + 1)

    def check_wider_than_robot(self, **widths_m: float) -> None:
        """Raise ``ValueError`` naming the first width [m] not above the robot's diameter."""
        for name, width in widths_m.items():
            if not width > 2.0 * self.robot_radius_m:
                raise ValueError(
                    f"{name} ({width:g} m) must be wider than the robot "
                    f"(2 x robot_radius_m = {2.0 * self.robot_radius_m:g} m)"
                )


P = TypeVar("P", bound=GeneratorParams)


@dataclass(frozen=True, eq=False)
class GeneratedMap:
    """A generated map and what its generator knows about it.

    Attributes:
        map: the occupancy grid (named ``<kind>-<seed>``, source says how it was made).
        kind: generator name.
        seed: the seed it was made from.
        params: the full parameters (defaults filled in).
        features: counts by construction, e.g. ``{"rooms": 12}`` (what "rooms" means per kind
            is in each generator's docstring).
        regions: (K, 4) cell boxes (row0, row1, col0, col1; half-open) of the places the robot
            must be able to reach (rooms, doors, corridors, aisles, docks, streets, alleys,
            caverns): each holds a cell of the robot's one free component (the tests check it).
        filled_cells: free cells the last pass turned into obstacles because they were cut off
            (0 when the layout came out connected, as it should).
    """

    map: OccupancyMap
    kind: str
    seed: int
    params: GeneratorParams
    features: dict[str, int] = field(default_factory=dict)
    regions: np.ndarray = field(default_factory=lambda: np.empty((0, 4), dtype=np.int64))
    filled_cells: int = 0


@dataclass
class Layout:
    """What :meth:`MapGenerator.layout` returns: the grid and its bookkeeping.

    ``occupied`` is (H, W) bool, row 0 at the bottom (the map convention); ``regions`` are
    cell boxes (row0, row1, col0, col1) as in :class:`GeneratedMap`.
    """

    occupied: np.ndarray
    features: dict[str, int] = field(default_factory=dict)
    regions: list[tuple[int, int, int, int]] = field(default_factory=list)


class MapGenerator(ABC, Generic[P]):
    """Makes maps of one kind. Subclasses set :attr:`name`, :attr:`kind_id` and :attr:`Params`
    and implement :meth:`layout`.

    Args:
        params: the generator's parameters (validated).
    """

    name: ClassVar[str]
    kind_id: ClassVar[int]  # fixed per kind: part of every seed (never renumber)
    Params: ClassVar[type[GeneratorParams]]

    def __init__(self, params: P) -> None:
        self.params = params

    def generate(self, seed: int, label: str | None = None) -> GeneratedMap:
        """The map of ``seed``: the same seed and parameters give the same grid, bit for bit.

        Raises:
            ConfigError: the parameters leave no room for the layout (the message says what
                to change).
        """
        p = self.params
        streams = [
            np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, self.kind_id, s])))
            for s in (LAYOUT_STREAM, DETAIL_STREAM)
        ]
        lay = self.layout(*streams)
        name = label or f"{self.name}-{seed}"
        occupied, filled = _fill_cut_off(lay.occupied, p, name)
        grid_map = OccupancyMap(
            occupied, p.resolution_m, (0.0, 0.0), name, f"generated: {self.name}, seed {seed}"
        )
        regions = np.array(lay.regions, dtype=np.int64).reshape(-1, 4)
        return GeneratedMap(grid_map, self.name, seed, p, dict(lay.features), regions, filled)

    @abstractmethod
    def layout(self, rng: np.random.Generator, details: np.random.Generator) -> Layout:
        """Build the grid from the layout stream ``rng`` and the detail stream ``details``."""


# ---------------------------------------------------------------------------------- helpers
def _fill_cut_off(occupied: np.ndarray, p: GeneratorParams, name: str) -> tuple[np.ndarray, int]:
    """``occupied`` with every free cell outside the robot's main component made an obstacle;
    repeated until the free space is one component (filling can narrow a neck)."""
    occ = occupied.copy()
    filled = 0
    for _ in range(50):
        # (OccupancyMap freezes the array it is given: hand it a copy.)
        grid = OccupancyMap(occ.copy(), p.resolution_m, name=name)
        labels = free_components(grid, p.robot_radius_m)
        cut_off = labels > 0
        if not cut_off.any():
            return occ, filled
        occ |= cut_off
        filled += int(cut_off.sum())
    raise ConfigError(f"{name}: could not make the free space connected")  # pragma: no cover


def split_lengths(
    rng: np.random.Generator, total: int, parts: int, minimum: int, spread: float = 8.0
) -> list[int]:
    """``parts`` whole lengths, each at least ``minimum``, that add up to ``total``; their
    variation comes from a Dirichlet draw (larger ``spread``: more even)."""
    if parts <= 0:
        return []
    spare = total - parts * minimum
    if spare < 0:
        raise ValueError("lengths do not fit")
    shares = rng.dirichlet(np.full(parts, spread))
    extra = np.floor(shares * spare).astype(int)
    # Hand out what the rounding left, largest remainders first.
    left = spare - int(extra.sum())
    order = np.argsort(-(shares * spare - extra), kind="stable")
    extra[order[:left]] += 1
    return [minimum + int(e) for e in extra]


def keeps_connected(
    occupied: np.ndarray,
    box: tuple[int, int, int, int],
    resolution_m: float,
    radius_m: float,
) -> bool:
    """Whether making the cells ``box`` = (r0, r1, c0, c1) (half-open) obstacles leaves every
    place the robot could reach joined as it was, and cuts off no new pocket.

    A local test: inside a window around the box (far enough that the box's inflation does not
    reach its rim), the free cells on the rim that were connected inside the window must still
    be, and every free part of the window must still touch the rim. Any path through the window
    can then be rerouted inside it. The rim counts only where it is not the map's edge.
    """
    h, w = occupied.shape
    r0, r1, c0, c1 = box
    reach = math.ceil(radius_m / resolution_m) + 2
    wr0, wr1, wc0, wc1 = (
        max(r0 - reach, 0),
        min(r1 + reach, h),
        max(c0 - reach, 0),
        min(c1 + reach, w),
    )
    # The crop sees `reach` cells beyond the window so that inflation inside it is exact.
    cr0, cr1, cc0, cc1 = (
        max(wr0 - reach, 0),
        min(wr1 + reach, h),
        max(wc0 - reach, 0),
        min(wc1 + reach, w),
    )
    before = occupied[cr0:cr1, cc0:cc1]
    after = before.copy()
    after[r0 - cr0 : r1 - cr0, c0 - cc0 : c1 - cc0] = True
    inner = (slice(wr0 - cr0, wr1 - cr0), slice(wc0 - cc0, wc1 - cc0))
    rim = np.zeros((wr1 - wr0, wc1 - wc0), dtype=bool)
    if wr0 > 0:
        rim[0, :] = True
    if wr1 < h:
        rim[-1, :] = True
    if wc0 > 0:
        rim[:, 0] = True
    if wc1 < w:
        rim[:, -1] = True

    def parts(grid: np.ndarray) -> np.ndarray:
        blocked = OccupancyMap(grid, resolution_m).inflated(radius_m)[inner]
        return free_components(OccupancyMap(blocked.copy(), resolution_m), 0.0)

    lb, la = parts(before), parts(after)
    # Every free part after must touch the rim (no new pocket) ...
    touching = np.unique(la[rim & (la >= 0)])
    if np.setdiff1d(np.unique(la[la >= 0]), touching).size:
        return False
    # ... and rim cells joined before must stay joined.
    for part in np.unique(lb[rim & (lb >= 0)]):
        on_rim = rim & (lb == part)
        now = np.unique(la[on_rim])
        if now.size != 1 or now[0] < 0:
            return False
    return True


def scatter_boxes(
    occupied: np.ndarray,
    region: np.ndarray,
    share: float,
    side_m: tuple[float, float],
    rng: np.random.Generator,
    p: GeneratorParams,
    keep_clear: np.ndarray | None = None,
    tries_per_box: int = 20,
) -> int:
    """Put rectangular obstacles (furniture, pallets, kiosks) into ``region`` until about
    ``share`` of its cells are covered; a box is kept only where it stays inside the free part
    of ``region``, off ``keep_clear`` and :func:`keeps_connected` allows it. Changes
    ``occupied`` in place; returns the number of boxes placed."""
    target = share * float(region.sum())
    if target <= 0:
        return 0
    rows, cols = np.nonzero(region)
    lo, hi = (p.cells(s) for s in side_m)
    covered, placed, failures = 0, 0, 0
    while covered < target and failures < tries_per_box * (placed + 1):
        bh, bw = (int(v) for v in rng.integers(lo, hi + 1, size=2))
        i = int(rng.integers(rows.size))
        r0, c0 = int(rows[i]), int(cols[i])
        r1, c1 = r0 + bh, c0 + bw
        ok = r1 <= occupied.shape[0] and c1 <= occupied.shape[1]
        ok = ok and bool(region[r0:r1, c0:c1].all()) and not occupied[r0:r1, c0:c1].any()
        if ok and keep_clear is not None:
            ok = not keep_clear[r0:r1, c0:c1].any()
        if ok and keeps_connected(occupied, (r0, r1, c0, c1), p.resolution_m, p.robot_radius_m):
            occupied[r0:r1, c0:c1] = True
            covered += bh * bw
            placed += 1
        else:
            failures += 1
    return placed


def restore_lost_regions(
    occupied: np.ndarray,
    bare: np.ndarray,
    regions: list[tuple[int, int, int, int]],
    p: GeneratorParams,
) -> None:
    """Give back, as they were in ``bare`` (the grid before :func:`scatter_boxes`), the cells
    of every region in ``regions`` that the clutter left with no cell the robot can reach.

    :func:`keeps_connected` keeps the reachable places joined, but boxes may still fill a
    region one lane wide from end to end (a shallow dock): the map stays connected and the
    region is lost. Changes ``occupied`` in place; a grid whose regions are all reachable is
    left as it is."""
    labels = free_components(OccupancyMap(occupied.copy(), p.resolution_m), p.robot_radius_m)
    for r0, r1, c0, c1 in regions:
        if not (labels[r0:r1, c0:c1] == 0).any():
            occupied[r0:r1, c0:c1] = bare[r0:r1, c0:c1]


def describe_params(params: type[GeneratorParams]) -> dict[str, dict[str, Any]]:
    """Each parameter's default, bounds and description (for help texts and docs)."""
    out: dict[str, dict[str, Any]] = {}
    for name, info in params.model_fields.items():
        bounds = {}
        for meta in info.metadata:
            for key in ("ge", "gt", "le", "lt"):
                if getattr(meta, key, None) is not None:
                    bounds[key] = getattr(meta, key)
        out[name] = {"default": info.default, "description": info.description or "", **bounds}
    return out
