"""The radio between agents and HQ: which messages get through (SPEC 5, 13).

A :class:`Radio` carries every message of a mission. A pluggable **channel model** decides, per
message, whether it arrives:

- ``iid`` (the paper's): each message is lost with probability p_cf, independently.
- ``range`` (as multi-robot search stacks over ROS 2 meet it): between two ends within
  ``close_m`` and in line of sight, every message goes; within ``far_m`` a sender gets at most
  ``far_rate_hz`` messages per second through (a token bucket of one message); beyond, nothing.
  p_cf applies on top. HQ stands at a fixed position.

On top of the channel, **faults** of the scenario: an agent that has broken down sends nothing,
and an agent with a failing publisher loses each outgoing message with its probability (drawn
from the separate ``faults`` stream, so that adding a fault does not shift the channel's own
draws). The radio counts, per sender, the messages sent and delivered and their bytes.

Channel models register by name with :func:`register_channel`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np

from searchtrack.comms.messages import HQ, Message
from searchtrack.registry import Registry
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.visibility import segments_clear


class ChannelModel(ABC):
    """Decides which of a batch of messages arrive, given where their ends are."""

    #: Whether :meth:`passes` reads the positions (a model that does not is handed empty ones).
    uses_positions: ClassVar[bool] = True

    @abstractmethod
    def passes(
        self, senders: np.ndarray, src_xy: np.ndarray, dst_xy: np.ndarray, t: float
    ) -> np.ndarray:
        """For messages from ``senders`` between true positions ``src_xy`` and ``dst_xy``
        (K, 2) [m] at time ``t`` [s], whether each arrives (bool (K,))."""


class IIDChannel(ChannelModel):
    """Each message lost with probability p_cf (no draw at all when p_cf = 0)."""

    uses_positions = False

    def __init__(self, loss_prob: float, rng: np.random.Generator) -> None:
        self.loss_prob = float(loss_prob)
        self.rng = rng

    def passes(
        self, senders: np.ndarray, src_xy: np.ndarray, dst_xy: np.ndarray, t: float
    ) -> np.ndarray:
        k = len(senders)
        if self.loss_prob <= 0.0:
            return np.ones(k, dtype=bool)
        return self.rng.random(k) >= self.loss_prob


class RangeChannel(ChannelModel):
    """Distance and line of sight decide the rate (see the module docstring); p_cf on top."""

    def __init__(
        self,
        grid_map: OccupancyMap,
        close_m: float,
        far_m: float,
        far_rate_hz: float,
        loss: IIDChannel,
    ) -> None:
        self.map = grid_map
        self.close_m, self.far_m = float(close_m), float(far_m)
        self.period_s = 1.0 / float(far_rate_hz)
        self.loss = loss
        self._next_far: dict[int, float] = {}  # per sender: when its next far message may go

    def passes(
        self, senders: np.ndarray, src_xy: np.ndarray, dst_xy: np.ndarray, t: float
    ) -> np.ndarray:
        k = len(senders)
        ok = self.loss.passes(senders, src_xy, dst_xy, t)
        if k == 0:
            return ok
        d = np.hypot(*(np.asarray(dst_xy) - np.asarray(src_xy)).T)
        close = d <= self.close_m
        if close.any() and self.map.occupied.any():
            idx = np.flatnonzero(close)
            close[idx] = segments_clear(self.map, self.map.occupied, src_xy[idx], dst_xy[idx])
        for i in range(k):
            if close[i]:
                continue
            if d[i] > self.far_m:
                ok[i] = False
                continue
            s = int(senders[i])
            if t + 1e-9 >= self._next_far.get(s, -np.inf):
                self._next_far[s] = t + self.period_s  # the bucket empties, lost or not
            else:
                ok[i] = False
        return ok


_NOWHERE = np.zeros((0, 2))
_NOWHERE.flags.writeable = False  # the positions handed to a model that does not read them

#: A channel-model factory: (comm spec, map, comm stream) -> model.
ChannelFactory = Callable[[Any, OccupancyMap, np.random.Generator], ChannelModel]

CHANNELS: Registry[ChannelFactory] = Registry(
    "channel model",
    {
        "iid": lambda spec, m, rng: IIDChannel(spec.loss_prob, rng),
        "range": lambda spec, m, rng: RangeChannel(
            m, spec.close_m, spec.far_m, spec.far_rate_hz, IIDChannel(spec.loss_prob, rng)
        ),
    },
)
#: Decorator adding a channel-model factory under a name (``comm.model``).
register_channel = CHANNELS.register
#: Registered channel models.
channel_names = CHANNELS.names


def make_channel(
    name: str, spec: Any, grid_map: OccupancyMap, rng: np.random.Generator
) -> ChannelModel:
    """Build channel model ``name`` (an unknown name is a :class:`ConfigError`)."""
    return CHANNELS.get(name)(spec, grid_map, rng)


class Radio:
    """Carries every message of a mission through a channel model and the team's faults.

    The engine keeps it (it holds the communication random streams and true positions);
    methods never see it: they hand messages to the engine and find delivered ones in their
    inboxes.

    Args:
        model: the channel model.
        n_agents: team size.
        hq_xy: HQ's position (2,) [m].
        publisher_loss: (n,) per agent, probability that each of its messages fails.
        fault_rng: the ``faults`` stream (drawn from only for agents with a publisher loss).
    """

    def __init__(
        self,
        model: ChannelModel,
        n_agents: int,
        hq_xy: np.ndarray,
        publisher_loss: np.ndarray,
        fault_rng: np.random.Generator,
    ) -> None:
        self.model = model
        self.n = n_agents
        self.hq_xy = np.asarray(hq_xy, dtype=float)
        self.publisher_loss = np.asarray(publisher_loss, dtype=float)
        self.fault_rng = fault_rng
        self.agent_xy = np.zeros((n_agents, 2))
        self._silent = np.zeros(n_agents, dtype=bool)  # broken-down agents (:meth:`silence`)
        self._any_silent = False
        self._any_flaky = bool((self.publisher_loss > 0).any())
        # Per sender (row n: HQ): messages sent, delivered, bytes sent (Python integers while
        # counting, one message at a time; arrays through the properties).
        self._sent = [0] * (n_agents + 1)
        self._delivered = [0] * (n_agents + 1)
        self._bytes = [0] * (n_agents + 1)
        self.by_kind: dict[str, list[int]] = {}  # kind -> [sent, delivered, bytes]
        # Engine-side listener of every batch (a replay recorder), called after delivery with
        # the messages, which arrived, their sizes [bytes] and the time.
        self.tap: Callable[[Sequence[Message], np.ndarray, list[int], float], None] | None = None

    def silence(self, agent: int) -> None:
        """Agent ``agent`` has broken down: from now on it neither sends nor hears."""
        self._silent[agent] = True
        self._any_silent = True

    @property
    def silent(self) -> np.ndarray:
        """(n,) bool, read-only: the agents that have broken down (:meth:`silence`)."""
        view = self._silent.view()
        view.flags.writeable = False
        return view

    @property
    def sent(self) -> np.ndarray:
        """(n + 1,) messages sent per sender (row n: HQ)."""
        return np.array(self._sent, dtype=np.int64)

    @property
    def delivered(self) -> np.ndarray:
        """(n + 1,) messages delivered per sender (row n: HQ)."""
        return np.array(self._delivered, dtype=np.int64)

    @property
    def bytes(self) -> np.ndarray:
        """(n + 1,) bytes sent per sender (row n: HQ), by the size model."""
        return np.array(self._bytes, dtype=np.int64)

    def _xy(self, who: np.ndarray) -> np.ndarray:
        out = np.empty((len(who), 2))
        hq = who == HQ
        out[hq] = self.hq_xy
        out[~hq] = self.agent_xy[who[~hq]]
        return out

    def send(self, messages: Sequence[Message], t: float) -> np.ndarray:
        """Send ``messages`` at time ``t``; returns which arrive (bool, one per message)."""
        k = len(messages)
        if k == 0:
            return np.zeros(0, dtype=bool)
        senders = [m.sender for m in messages]
        src = np.array(senders, dtype=np.int64)
        dst = np.array([m.receiver for m in messages], dtype=np.int64)
        if self.model.uses_positions:
            ok = self.model.passes(src, self._xy(src), self._xy(dst), t)
        else:
            ok = self.model.passes(src, _NOWHERE, _NOWHERE, t)
        agent = src >= 0
        if self._any_silent:
            to_agent = dst >= 0  # a broken-down agent hears nothing, whoever sends
            ok[to_agent] &= ~self._silent[dst[to_agent]]
            ok[agent] &= ~self._silent[src[agent]]
        if self._any_flaky:
            flaky = agent & (self.publisher_loss[np.maximum(src, 0)] > 0)
            if flaky.any():
                draw = self.fault_rng.random(int(flaky.sum()))
                ok[flaky] &= draw >= self.publisher_loss[src[flaky]]
        n = self.n
        sent, delivered, nbytes = self._sent, self._delivered, self._bytes
        sizes = [m.size_bytes() for m in messages]
        good_list = ok.tolist()
        # A broken-down agent transmits nothing: what the engine still hands over for it (its
        # belief uplink) is neither counted nor shown to the tap. (It went through the channel
        # model above all the same, so the loss draws do not depend on the breakdown.)
        mute = self._silent[np.maximum(src, 0)] & agent if self._any_silent else None
        for i, (m, who, good, b) in enumerate(
            zip(messages, senders, good_list, sizes, strict=True)
        ):
            if mute is not None and mute[i]:
                continue
            row = who if who >= 0 else n
            sent[row] += 1
            delivered[row] += good
            nbytes[row] += b
            rec = self.by_kind.get(m.kind)
            if rec is None:
                rec = self.by_kind[m.kind] = [0, 0, 0]
            rec[0] += 1
            rec[1] += good
            rec[2] += b
        if self.tap is not None:
            if mute is not None and mute.any():
                keep = np.flatnonzero(~mute).tolist()
                self.tap([messages[i] for i in keep], ok[keep], [sizes[i] for i in keep], t)
            else:
                self.tap(messages, ok, sizes, t)
        return ok

    @property
    def total_sent(self) -> int:
        """Messages sent in all."""
        return int(self.sent.sum())

    @property
    def total_lost(self) -> int:
        """Messages lost in all."""
        return int(self.sent.sum() - self.delivered.sum())
