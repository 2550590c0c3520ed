"""Caves: rock grown by a cellular automaton, caverns joined by dug tunnels."""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, model_validator

from searchtrack.errors import ConfigError
from searchtrack.world.generators.base import GeneratorParams, Layout, MapGenerator
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.planner import free_components

#: Least share of the map that must be open, after smoothing and after the small caverns are
#: filled.
MIN_OPEN_SHARE = 0.1
#: Most tunnels dug before giving up on joining the rest (they are filled instead).
MAX_TUNNELS = 400


class CaveParams(GeneratorParams):
    """Parameters of :class:`CaveGenerator`."""

    width_m: float = Field(60.0, ge=8.0, le=2000.0, description="map width [m]")
    height_m: float = Field(50.0, ge=8.0, le=2000.0, description="map height [m]")
    fill: float = Field(0.45, ge=0.3, le=0.6, description="initial share of rock")
    smoothing: int = Field(
        4, ge=0, le=20, strict=True, description="rounds of the cellular automaton"
    )
    feature_m: float = Field(
        1.2, gt=0.0, le=20.0, description="cell side the automaton runs on: the caves' grain [m]"
    )
    passage_m: float = Field(
        1.6, gt=0.0, le=20.0, description="width of the tunnels dug to join caverns [m]"
    )
    min_cavern_m2: float = Field(
        4.0, ge=0.0, le=10000.0, description="caverns smaller than this are filled, not joined [m²]"
    )

    @model_validator(mode="after")
    def _passable(self) -> CaveParams:
        self.check_wider_than_robot(passage_m=self.passage_m)
        if self.feature_m < self.resolution_m:
            raise ValueError(
                f"feature_m ({self.feature_m:g} m) must be at least resolution_m "
                f"({self.resolution_m:g} m)"
            )
        return self


class CaveGenerator(MapGenerator[CaveParams]):
    """A cave inside solid rock.

    Rock is strewn at random with probability ``fill`` on a grid of ``feature_m`` cells and
    smoothed by ``smoothing`` rounds of the 4-5 rule (a cell becomes rock when at least five of
    the nine cells around it, itself included, are rock; beyond the edge is rock), then brought
    to the map's resolution and its corners rounded by a majority vote over one feature's width.
    Caverns smaller than ``min_cavern_m2`` are filled; every other one is joined to the largest
    by a straight tunnel at least ``passage_m`` wide, dug from its nearest point — the same for
    parts that only a neck narrower than the robot held together (a tunnel the robot still
    cannot pass is dug again, wider).

    Features: ``caverns`` (joined ones and the largest), ``tunnels`` (dug).
    """

    name = "cave"
    kind_id = 4
    Params = CaveParams

    def layout(self, rng: np.random.Generator, details: np.random.Generator) -> Layout:
        """The rock from ``rng``; ``details`` is not used (a cave has no clutter)."""
        from scipy import ndimage  # imported when first needed (a tenth of a second)

        del details
        p = self.params
        h, w = p.shape
        coarse = (math.ceil(p.height_m / p.feature_m), math.ceil(p.width_m / p.feature_m))
        rock = rng.random(coarse) < p.fill
        ones = np.ones((3, 3))
        for _ in range(p.smoothing):
            count = ndimage.convolve(rock.astype(np.int64), ones, mode="constant", cval=1)
            rock = count >= 5
        # To map cells: each takes the coarse cell its centre lies in.
        ri = np.minimum(
            ((np.arange(h) + 0.5) * p.resolution_m / p.feature_m).astype(int), coarse[0] - 1
        )
        ci = np.minimum(
            ((np.arange(w) + 0.5) * p.resolution_m / p.feature_m).astype(int), coarse[1] - 1
        )
        occ = rock[np.ix_(ri, ci)]
        k = round(p.feature_m / p.resolution_m) | 1
        if k >= 3:
            share = ndimage.uniform_filter(occ.astype(float), size=k, mode="constant", cval=1.0)
            occ = share > 0.5
        occ[[0, -1], :] = True
        occ[:, [0, -1]] = True
        open_share = 1.0 - float(occ.mean())
        if open_share < MIN_OPEN_SHARE:
            raise ConfigError(
                f"cave: fill = {p.fill:g} with smoothing = {p.smoothing} leaves "
                f"{100 * open_share:.0f} % of the map open for this seed (at least "
                f"{100 * MIN_OPEN_SHARE:.0f} % needed); lower fill"
            )
        layout = self._join(occ)
        open_share = 1.0 - float(layout.occupied.mean())
        if open_share < MIN_OPEN_SHARE:
            raise ConfigError(
                f"cave: filling the caverns smaller than min_cavern_m2 = {p.min_cavern_m2:g} m² "
                f"leaves {100 * open_share:.0f} % of the map open for this seed (at least "
                f"{100 * MIN_OPEN_SHARE:.0f} % needed); lower fill or min_cavern_m2, or smooth "
                "more"
            )
        return layout

    def _join(self, occ: np.ndarray) -> Layout:
        """Fill small caverns and dig tunnels from the others to the largest."""
        from scipy import ndimage  # imported when first needed (a tenth of a second)

        p = self.params
        width = p.passage_cells(p.passage_m)
        small = p.min_cavern_m2 / p.resolution_m**2
        regions: list[tuple[int, int, int, int]] = []
        caverns = tunnels = 0
        tries: dict[tuple[int, int], int] = {}
        for _ in range(MAX_TUNNELS):
            labels = free_components(OccupancyMap(occ.copy(), p.resolution_m), p.robot_radius_m)
            n = int(labels.max()) + 1
            if n <= 1:
                break
            sizes = np.bincount(labels[labels >= 0], minlength=n)
            tiny = np.flatnonzero(sizes < small)
            tiny = tiny[tiny > 0]
            if tiny.size:
                occ = occ | np.isin(labels, tiny)
                continue
            # The cavern nearest the main one gets the next tunnel.
            dist, (near_r, near_c) = ndimage.distance_transform_edt(
                labels != 0, return_indices=True
            )
            flat = np.flatnonzero(labels > 0)
            i = int(flat[np.argmin(dist.ravel()[flat])])
            r, c = divmod(i, occ.shape[1])
            rows, cols = np.nonzero(labels == labels[r, c])
            box = (int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1)
            # A tunnel that rock beside it still blocks for the robot is dug again, wider.
            again = tries.get((r, c), 0)
            tries[(r, c)] = again + 1
            if not again:
                regions.append(box)
                caverns += 1
            occ = _dig(occ, (r, c), (int(near_r[r, c]), int(near_c[r, c])), width + 2 * again)
            tunnels += 1
        main = np.argwhere(
            free_components(OccupancyMap(occ.copy(), p.resolution_m), p.robot_radius_m) == 0
        )
        if main.size:
            (r0, c0), (r1, c1) = main.min(axis=0), main.max(axis=0) + 1
            regions.append((int(r0), int(r1), int(c0), int(c1)))
        return Layout(occ, {"caverns": caverns + 1, "tunnels": tunnels}, regions)


def _dig(occ: np.ndarray, a: tuple[int, int], b: tuple[int, int], width: int) -> np.ndarray:
    """``occ`` with a straight tunnel from cell ``a`` to cell ``b``: every cell whose centre is
    within half of ``width`` cells, plus one cell for the grid's steps, of the segment (the
    map's outer ring of rock stays)."""
    h, w = occ.shape
    half = width / 2.0 + 1.0
    pad = math.ceil(half) + 1
    r0, r1 = max(min(a[0], b[0]) - pad, 1), min(max(a[0], b[0]) + pad + 1, h - 1)
    c0, c1 = max(min(a[1], b[1]) - pad, 1), min(max(a[1], b[1]) + pad + 1, w - 1)
    rr, cc = np.mgrid[r0:r1, c0:c1]
    # Distance of each cell centre to the segment a-b [cells].
    d = np.array(b, dtype=float) - np.array(a, dtype=float)
    length2 = float(d @ d)
    t = ((rr - a[0]) * d[0] + (cc - a[1]) * d[1]) / length2 if length2 else np.zeros(rr.shape)
    t = np.clip(t, 0.0, 1.0)
    dist = np.hypot(rr - (a[0] + t * d[0]), cc - (a[1] + t * d[1]))
    out = occ.copy()
    out[r0:r1, c0:c1] &= ~(dist <= half)
    return out
