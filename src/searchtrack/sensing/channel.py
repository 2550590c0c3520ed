"""The lossy agent <-> HQ channel: every message is lost with probability p_cf (SPEC 5)."""

from __future__ import annotations

import numpy as np


class Channel:
    """Decides which messages get through, from the scenario's communication stream.

    Args:
        loss_prob: p_cf.
        rng: the communication random stream.
    """

    def __init__(self, loss_prob: float, rng: np.random.Generator) -> None:
        self.loss_prob = float(loss_prob)
        self.rng = rng
        self.sent = 0
        self.lost = 0

    def deliver(self, n: int = 1) -> np.ndarray:
        """For ``n`` messages, whether each arrives (bool array)."""
        self.sent += n
        if self.loss_prob <= 0.0:
            return np.ones(n, dtype=bool)
        ok = self.rng.random(n) >= self.loss_prob
        self.lost += int(n - ok.sum())
        return ok

    def deliver_one(self) -> bool:
        """Whether a single message arrives."""
        return bool(self.deliver(1)[0])
