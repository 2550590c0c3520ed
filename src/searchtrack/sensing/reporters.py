"""Third-party reporters (SPEC 5): bystanders or passing vessels that now and then tell HQ where
they saw a target.

Reporter e reports at Poisson times (mean period T_e), each time about a random target that is
not yet cleared, anywhere on the map, with noise N(0, σ_e² I). An unreliable reporter instead
names a random free spot with probability q; its σ_e says nothing about q. Each report is lost on
its way to HQ with probability p_ef. Reports carry no target identity.

A made-up report must not give itself away by its value. The free spot is a uniform point of a
random free cell (not the cell's centre: a centre on the map's lattice would tell a method which
reports are made up), and it carries the reporter's noise N(0, σ_e² I) as a true report does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Report:
    """One report as sent (``lost``: it never reached HQ; ``target``: ground truth, engine only)."""

    t: float
    reporter: int
    z: np.ndarray
    lost: bool
    target: int  # -1 for a made-up report; never passed to methods


class Reporters:
    """All third-party reporters of a mission.

    Args:
        sigma_m: (E,) noise std per reporter [m].
        unreliable: (E,) bool, which reporters are unreliable.
        mean_period_s: mean time between one reporter's reports [s].
        unreliable_prob: q.
        loss_prob: p_ef.
        free_points: (K, 2) centres of the free cells for made-up reports [m].
        rng: the reports random stream.
        cell_m: side of those cells [m]; a made-up report is a uniform point of one of them.
    """

    def __init__(
        self,
        sigma_m: np.ndarray,
        unreliable: np.ndarray,
        mean_period_s: float,
        unreliable_prob: float,
        loss_prob: float,
        free_points: np.ndarray,
        rng: np.random.Generator,
        cell_m: float = 0.0,
    ) -> None:
        self.sigma_m = np.asarray(sigma_m, dtype=float)
        self.unreliable = np.asarray(unreliable, dtype=bool)
        self.mean_period_s = float(mean_period_s)
        self.unreliable_prob = float(unreliable_prob)
        self.loss_prob = float(loss_prob)
        self.free_points = free_points
        self.rng = rng
        self.cell_m = float(cell_m)
        self.next_t = rng.exponential(self.mean_period_s, size=self.sigma_m.size)

    def step(self, t: float, target_xy: np.ndarray, target_active: np.ndarray) -> list[Report]:
        """Reports due by time ``t``."""
        out: list[Report] = []
        if self.sigma_m.size == 0:
            return out
        live = np.flatnonzero(target_active)
        for e in np.flatnonzero(self.next_t <= t):
            self.next_t[e] += self.rng.exponential(self.mean_period_s)
            if live.size == 0:
                continue
            k = int(live[self.rng.integers(live.size)])
            if self.unreliable[e] and self.rng.random() < self.unreliable_prob:
                z = self.free_points[self.rng.integers(len(self.free_points))].astype(float)
                z = z + (self.rng.random(2) - 0.5) * self.cell_m
                z = z + self.rng.normal(0.0, self.sigma_m[e], size=2)
                k = -1
            else:
                z = target_xy[k] + self.rng.normal(0.0, self.sigma_m[e], size=2)
            lost = bool(self.rng.random() < self.loss_prob)
            out.append(Report(t, int(e), z, lost, k))
        return out
