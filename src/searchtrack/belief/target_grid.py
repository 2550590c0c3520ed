"""Where one tracked target may be, on the belief grid: a histogram filter beside its track.

A Kalman track is one Gaussian. After a far sighting (the noise grows with the range, σ_o·d)
its mean is often metres off: inside a building, or in a street the agent can see is empty. It
also learns nothing from the steps in which its target was in view and not seen. This filter
holds the target's probability over the free belief cells instead:

- **a sighting** multiplies each cell by the measurement's likelihood and keeps only the cells
  the sensor saw (the target was in view);
- **a step without a sighting** multiplies the cells in view by the sensor's miss probability;
- **between**, the probability spreads to the 8 neighbouring cells once per time the target
  needs to cross a cell at its top speed, so its support grows as fast as the target can move.

It is the agent's own inference from its own sensor, its map and the published bound on target
speed; it changes no track and clears nothing (clearing stays the track's covariance).
"""

from __future__ import annotations

import numpy as np

from searchtrack.arrays import unique_ints_inverse
from searchtrack.world.visibility import BeliefGeometry

#: Cells whose probability falls below this share of the largest are dropped from the support.
PRUNE_SHARE = 1e-6


class TargetGrid:
    """Probability of one target's position over free belief cells (a sparse histogram).

    Args:
        geometry: the belief grid and its footprints.
        speed_mps: the bound s_o on the target's speed [m/s].
        t: time of the first estimate [s].
        mean: (2,) the track's position estimate [m].
        cov: (2, 2) its position covariance [m²].
        n_sigma: the support starts as the free cells within this many standard deviations.
    """

    def __init__(
        self,
        geometry: BeliefGeometry,
        speed_mps: float,
        t: float,
        mean: np.ndarray,
        cov: np.ndarray,
        n_sigma: float = 3.0,
    ) -> None:
        self.geometry = geometry
        self.spread_period_s = geometry.resolution_m / max(speed_mps, 1e-9)
        self.t_spread = t
        res = geometry.resolution_m
        radius = n_sigma * float(np.sqrt(max(np.linalg.eigvalsh(cov)[-1], 0.0))) + res
        rows, cols = geometry.shape
        c0 = np.asarray(geometry.map.origin_m, dtype=float)
        lo = np.floor((mean - radius - c0) / res).astype(int)
        hi = np.ceil((mean + radius - c0) / res).astype(int)
        block = geometry.cell_index[
            max(lo[1], 0) : min(hi[1] + 1, rows), max(lo[0], 0) : min(hi[0] + 1, cols)
        ]
        cells = block[block >= 0].ravel()
        if cells.size == 0:
            cells = geometry.nearest_index(np.asarray(mean, dtype=float)[None])
        d = geometry.cell_xy[cells] - mean
        inv = np.linalg.inv(cov + np.eye(2) * (res * res / 6.0))
        w = np.exp(-0.5 * np.einsum("ni,ij,nj->n", d, inv, d))
        if not np.isfinite(w).all() or w.sum() <= 0.0:
            w = np.ones(cells.size)
        self.cells = cells.astype(np.int64)
        self.w = w / w.sum()

    # ------------------------------------------------------------------ the filter
    def predict(self, t: float) -> None:
        """Spread the probability to time ``t``: one step to the neighbours per elapsed
        crossing time of a cell."""
        while t - self.t_spread >= self.spread_period_s - 1e-9:
            self.t_spread += self.spread_period_s
            self._spread()

    def _spread(self) -> None:
        nb = self.geometry.neighbours[self.cells]  # (k, 8), -1 where absent
        ok = nb >= 0
        share = self.w / 9.0
        # Each cell keeps its own share and the shares of the neighbours that have no cell.
        keep = self.w - share * ok.sum(axis=1)
        to = np.concatenate([self.cells, nb[ok]])
        mass = np.concatenate([keep, np.repeat(share, ok.sum(axis=1))])
        cells, inv = unique_ints_inverse(to)
        w = np.zeros(cells.size)
        np.add.at(w, inv, mass)
        self._set(cells, w)

    def missed(self, view_cells: np.ndarray, miss_prob: float) -> None:
        """A step in which the sensor saw ``view_cells`` and not the target."""
        hit = np.isin(self.cells, view_cells)
        if not hit.any():
            return
        w = self.w.copy()
        w[hit] *= miss_prob
        self._set(self.cells, w)

    def sighted(self, view_cells: np.ndarray, z: np.ndarray, var: float | None) -> None:
        """A sighting at ``z`` [m] with noise variance ``var`` [m²] per axis by a sensor that
        saw ``view_cells`` (``var`` None: the sighting is already in the support's weights, only
        confine them to the view). If no cell of the support is consistent with it (the filter
        had lost the target), the support starts again from the cells in view."""
        res2 = self.geometry.resolution_m**2 / 6.0
        seen = np.isin(self.cells, view_cells)
        w = self.w * seen
        if var is not None:
            d2 = np.sum((self.geometry.cell_xy[self.cells] - z) ** 2, axis=1)
            w *= np.exp(-0.5 * d2 / (var + res2))
        if w.sum() > 1e-12:
            self._set(self.cells, w)
            return
        cells = np.asarray(view_cells, dtype=np.int64)
        d2 = np.sum((self.geometry.cell_xy[cells] - z) ** 2, axis=1)
        w = np.exp(-0.5 * (d2 - d2.min()) / ((var or 0.0) + res2 + 1.0))
        self._set(cells, w)

    def _set(self, cells: np.ndarray, w: np.ndarray) -> None:
        total = float(w.sum())
        if total <= 0.0 or not np.isfinite(total):
            return  # nothing left to normalise: keep the last support
        w = w / total
        keep = w >= PRUNE_SHARE * float(w.max())
        self.cells, self.w = cells[keep], w[keep] / float(w[keep].sum())

    # ------------------------------------------------------------------ read-outs
    def mode(self) -> np.ndarray:
        """Representative point [m] of the most probable cell."""
        return self.geometry.cell_xy[self.cells[int(np.argmax(self.w))]].copy()

    def area_m2(self, share: float = 0.9) -> float:
        """Area [m²] of the fewest cells that hold ``share`` of the probability."""
        w = np.sort(self.w)[::-1]
        n = int(np.searchsorted(np.cumsum(w), share * float(w.sum()))) + 1
        return min(n, w.size) * self.geometry.resolution_m**2

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean (2,) [m] (may lie off free space) and covariance (2, 2) [m²] of the position
        (cells as points, each widened by a uniform cell's variance)."""
        xy = self.geometry.cell_xy[self.cells]
        mean = self.w @ xy
        d = xy - mean
        cov = (d * self.w[:, None]).T @ d + np.eye(2) * (self.geometry.resolution_m**2 / 12.0)
        return mean, cov
