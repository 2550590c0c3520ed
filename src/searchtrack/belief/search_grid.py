"""The time-varying search belief (SPEC 6.1; paper §4.1, Eq. 1–2).

Each belief cell holds p = P(a target occupies the cell now). A :class:`SearchGrid` stores the
beliefs of several owners at once (one row per agent, plus HQ), as two arrays: the probability at
the last update ``p_last`` and the time of that update ``t_last``. The current value is
evaluated lazily from those two numbers, so cells out of view cost nothing per step.

Update in view (Bayes with the detection model, miss probability α, false-positive β)::

    no detection:  p ← α p / (α p + (1 − β)(1 − p))
    detection:     p ← (1 − α) p / ((1 − α) p + β (1 − p))

done in log-odds, where each is an additive increment, optionally tempered by a weight
w ∈ (0, 1] (HQ fuses agents' evidence with their reliability), then clamped to [p_min, p_max].

Relaxation out of view, Δt = t − t_last, rate r (the paper's Eq. 1–2 with the sign that makes p
converge to 0.5, as its text and Fig. 3 describe)::

    p_last < 0.5:  p = min(0.5, p_last · e^{r Δt})
    p_last > 0.5:  p = max(0.5, 1 − (1 − p_last) · e^{r Δt})

Cells below 0.5 stop relaxing once all targets are known to be detected (:meth:`freeze_low`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from searchtrack.arrays import unique_ints_inverse
from searchtrack.belief.kernels import (
    adopt_rows,
    gather_relax,
    relaxed_clamped,
    store_posterior,
)

_LOGIT_CAP = 30.0  # bounds a single increment, so α = 0 or β = 0 stay finite
_AFTER_START = float(np.nextafter(0.0, 1.0))  # the smallest time after 0


def logit(p: np.ndarray) -> np.ndarray:
    """log(p / (1 − p))."""
    return np.log(p) - np.log1p(-p)


def entropy(p: np.ndarray) -> np.ndarray:
    """Bernoulli entropy H(p) = −p log p − (1 − p) log(1 − p) [nats]; 0 at p ∈ {0, 1}."""
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return -(p * np.log(p) + (1 - p) * np.log1p(-p))


def detection_increments(
    miss_prob: np.ndarray | float, false_pos_prob: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Log-odds increments (no-detection, detection) of the Bayes update for α and β."""
    a = np.asarray(miss_prob, dtype=float)
    b = np.asarray(false_pos_prob, dtype=float)
    with np.errstate(divide="ignore"):
        miss = np.log(a) - np.log1p(-b)
        hit = np.log1p(-a) - np.log(b)
    return np.clip(miss, -_LOGIT_CAP, _LOGIT_CAP), np.clip(hit, -_LOGIT_CAP, _LOGIT_CAP)


def relaxed(
    p_last: np.ndarray,
    t_last: np.ndarray,
    t: float,
    rate_per_s: float,
    freeze_t: float | np.ndarray = np.inf,
) -> np.ndarray:
    """The belief at time ``t`` of cells last updated to ``p_last`` at ``t_last`` (Eq. 1–2).

    Cells below 0.5 relax only until ``freeze_t`` (all targets detected); cells above 0.5 always.
    """
    if rate_per_s == 0.0:
        return np.array(p_last, dtype=float, copy=True)
    low = p_last < 0.5
    t_low = np.minimum(t, freeze_t)
    dt = np.where(low, t_low - t_last, t - t_last)
    growth = np.exp(rate_per_s * np.maximum(dt, 0.0))
    return np.where(
        low, np.minimum(0.5, p_last * growth), np.maximum(0.5, 1.0 - (1.0 - p_last) * growth)
    )


class SearchGrid:
    """Search beliefs of ``n_rows`` owners over ``n_cells`` belief cells.

    Args:
        n_rows: number of owners (agents, HQ).
        n_cells: number of belief cells.
        clamp: (p_min, p_max) bounds after each update.
        rate_per_s: relaxation rate r [1/s]; 0 disables the time-varying belief.
        prior: initial probability of every cell (0.5: unknown).
    """

    def __init__(
        self,
        n_rows: int,
        n_cells: int,
        clamp: tuple[float, float] = (0.1, 0.9),
        rate_per_s: float = 1.0 / 90.0,
        prior: float | np.ndarray = 0.5,
    ) -> None:
        self.n_rows, self.n_cells = int(n_rows), int(n_cells)
        self.clamp = (float(clamp[0]), float(clamp[1]))
        self.rate_per_s = float(rate_per_s)
        self.p_last = np.empty((n_rows, n_cells))
        self.p_last[:] = prior
        self.t_last = np.zeros((n_rows, n_cells))
        self.freeze_t = np.full(n_rows, np.inf)
        # For adopt: per source row, the latest time each row took from it (its newest cell
        # then). Cells are only ever written at the current time, so a row that adopted at
        # that mark holds every cell of the source that is older: later, only cells whose
        # source time is at or after the mark can be newer than it.
        self._adopted: dict[int, np.ndarray] = {}
        self._untouched = True  # no row overwritten yet

    # ------------------------------------------------------------------ reading
    def values(self, row: int, t: float, cells: np.ndarray | None = None) -> np.ndarray:
        """Current probabilities of ``row`` at time ``t`` (all cells, or ``cells``)."""
        if cells is None:
            return relaxed(
                self.p_last[row], self.t_last[row], t, self.rate_per_s, self.freeze_t[row]
            )
        return relaxed(
            self.p_last[row, cells], self.t_last[row, cells], t, self.rate_per_s, self.freeze_t[row]
        )

    def values_at(self, row: int, cells: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Probabilities of ``cells`` at per-cell future ``times`` (a planner's look-ahead)."""
        cells = np.asarray(cells, dtype=np.int64)
        if self.rate_per_s == 0.0:
            return self.p_last[row, cells]  # a copy (fancy indexing)
        times = np.asarray(times, dtype=float)
        if times.shape != cells.shape:
            times = np.broadcast_to(times, cells.shape)
        p, x = gather_relax(
            self.p_last.reshape(-1), self.t_last.reshape(-1), row * self.n_cells + cells.ravel(),
            self.n_cells, times.ravel(), self.rate_per_s, self.freeze_t,
        )  # fmt: skip
        return relaxed_clamped(p, np.exp(x), True, -np.inf, np.inf).reshape(cells.shape)

    # ------------------------------------------------------------------ writing
    def observe(
        self,
        rows: np.ndarray,
        cells: np.ndarray,
        increments: np.ndarray,
        t: float,
        unique: bool = False,
    ) -> None:
        """Apply log-odds ``increments`` to (``rows``, ``cells``) at time ``t``.

        Each cell is first relaxed to ``t``; increments that hit the same (row, cell) add up (so
        several agents' views of one cell in one step fuse in any order); the result is clamped.
        Pass ``unique=True`` when the caller guarantees no repeated (row, cell) pairs.
        """
        rows = np.asarray(rows, dtype=np.int64)
        cells = np.asarray(cells, dtype=np.int64)
        inc = np.asarray(increments, dtype=float)
        if rows.size == 0:
            return
        flat = rows * self.n_cells + cells
        if not unique:
            flat, inverse = unique_ints_inverse(flat)
            inc = np.bincount(inverse, weights=inc, minlength=flat.size)
        p_flat = self.p_last.reshape(-1)
        t_flat = self.t_last.reshape(-1)
        lo, hi = self.clamp
        # relaxed(), the clamp and the Bayes step, with numpy's exp and log between compiled
        # passes (the same operations as the array expressions, so the same bits).
        p, x = gather_relax(
            p_flat, t_flat, flat, self.n_cells, np.full(flat.size, t), self.rate_per_s,
            self.freeze_t,
        )  # fmt: skip
        relax = self.rate_per_s != 0.0
        now = relaxed_clamped(p, np.exp(x) if relax else x, relax, lo, hi)
        store_posterior(p_flat, t_flat, flat, np.exp(-(logit(now) + inc)), lo, hi, t)

    def freeze_low(self, row: int, t: float) -> None:
        """Stop relaxation of ``row``'s cells below 0.5 from time ``t`` on (all targets found)."""
        if not np.isfinite(self.freeze_t[row]):
            self.freeze_t[row] = t

    def adopt(self, src: int, dst: int | np.ndarray) -> None:
        """Copy ``src``'s belief into ``dst`` wherever ``src`` holds newer information.

        An agent that hears from HQ takes the team belief, but keeps its own cells that it has
        seen more recently than HQ has (e.g. when its own reports were lost on the way).
        """
        src = int(src)
        dst = np.atleast_1d(np.asarray(dst, dtype=np.int64))
        if dst.size == 0:
            return
        # Rows start alike, every cell at time 0: until a row is overwritten, only cells
        # written after that can differ.
        start = _AFTER_START if self._untouched else -np.inf
        mark = self._adopted.setdefault(src, np.full(self.n_rows, start))
        t_src = self.t_last[src]
        cells = np.flatnonzero(t_src >= mark[dst].min())
        adopt_rows(self.p_last, self.t_last, src, dst, cells)
        mark[dst] = t_src[cells].max() if cells.size else mark[dst].min()
        for r in dst.tolist():  # they got older times than their own: not a source to trust
            self._adopted.pop(r, None)
        self.freeze_t[dst] = np.minimum(self.freeze_t[dst], self.freeze_t[src])

    def set_row(self, row: int, p: np.ndarray, t_last: np.ndarray) -> None:
        """Overwrite a row (used by the literal-average fusion option)."""
        self.p_last[row] = p
        self.t_last[row] = t_last
        # Its times may have gone back: what adopted from it, or what it adopted, starts anew.
        self._adopted.pop(row, None)
        for mark in self._adopted.values():
            mark[row] = -np.inf
        self._untouched = False

    def entropy(self, row: int, t: float) -> float:
        """Total entropy of ``row``'s belief at time ``t`` [nats]."""
        return float(entropy(self.values(row, t)).sum())


@dataclass
class BeliefArrays:
    """One owner's search belief as stored: the value at the last update and its time."""

    p_last: np.ndarray  # (n_cells,)
    t_last: np.ndarray  # (n_cells,) [s]
    rate_per_s: float  # relaxation rate r (0: static belief) [1/s]
    freeze_t: float  # cells below 0.5 stop relaxing from this time on [s]

    @classmethod
    def of(cls, grid: SearchGrid, row: int, copy: bool = False) -> BeliefArrays:
        """Row ``row`` of ``grid``: read-only views, or copies that may be changed freely."""
        p, tl = grid.p_last[row], grid.t_last[row]
        if copy:
            p, tl = p.copy(), tl.copy()
        else:
            p, tl = p.view(), tl.view()
            p.flags.writeable = tl.flags.writeable = False
        return cls(p, tl, grid.rate_per_s, float(grid.freeze_t[row]))
