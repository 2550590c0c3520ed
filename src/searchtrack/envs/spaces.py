"""Gymnasium spaces of the observations and actions (see :mod:`searchtrack.envs.observation`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from searchtrack.envs.observation import (
    CANDIDATE_DIM,
    FEATURE_MAX,
    GRID_CHANNELS,
    STATE_DIM,
    OptionSpec,
)


def observation_space(spec: OptionSpec) -> spaces.Dict:
    """The observation space of one agent."""
    s = 2 * spec.crop_radius_cells + 1
    k = spec.n_slots
    high_grid = np.ones((GRID_CHANNELS, s, s), dtype=np.float32)
    high_grid[2] = spec.trace_clip_m2
    return spaces.Dict(
        {
            "grid": spaces.Box(0.0, high_grid, dtype=np.float32),
            "state": spaces.Box(0.0, 1.0, (STATE_DIM,), dtype=np.float32),
            "candidates": spaces.Box(-1.0, FEATURE_MAX, (k, CANDIDATE_DIM), dtype=np.float32),
            "action_mask": spaces.MultiBinary(k),
        }
    )


def action_space(spec: OptionSpec) -> spaces.Discrete:
    """The action space of one agent: one of the option slots."""
    return spaces.Discrete(spec.n_slots)


class OfferedDiscrete(spaces.Discrete):
    """``Discrete(n)`` whose :meth:`sample` without a mask draws among the slots offered now
    (``offered``, set by the env after each reset and step), so that generic tools sampling
    the space (e.g. Gymnasium's env checker) pick allowed goals; ``contains`` is unchanged and
    a masked-out action is still refused by the env."""

    def __init__(self, n: int) -> None:
        super().__init__(n)
        self.offered: np.ndarray | None = None

    def sample(self, mask: Any = None, probability: Any = None) -> np.int64:  # type: ignore[override]
        """A random slot: among ``mask`` if given, else among those offered now."""
        if mask is None and probability is None and self.offered is not None:
            mask = self.offered
        return super().sample(mask=mask, probability=probability)
