"""Typed messages between agents and HQ, with the size model of the communication metric.

Every exchange between an agent and HQ (or between two agents) is a :class:`Message` sent
through the radio (:class:`~searchtrack.comms.channel.Radio`), which may lose it. A message is a
frozen dataclass; its payload is its fields. Methods define their own message types by
subclassing :class:`Message` (the planning messages of the built-in methods are in
:mod:`searchtrack.methods.messages`); the belief layer's own (evidence up, team belief down) are
here.

**Size model** (SPEC 13), for the bytes-per-second metric: a 16-byte header per message, plus
8 bytes per float and 4 per integer of the payload (numpy arrays by element, lists and tuples
by item); a search-belief message counts its changed cells, 12 bytes each (index + value).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

#: Address of HQ (agents are addressed by their index 0..n−1).
HQ = -1
#: Bytes of every message's header.
HEADER_BYTES = 16
#: Bytes per float and per integer of a payload.
FLOAT_BYTES, INT_BYTES = 8, 4
#: Bytes per changed belief cell (cell index + value).
CELL_BYTES = INT_BYTES + FLOAT_BYTES
#: Bytes of one Gaussian track: label, state (4) and covariance (4×4).
TRACK_BYTES = INT_BYTES + 20 * FLOAT_BYTES
#: Bytes of one detection: agent, label, position (2) and variance.
DETECTION_BYTES = 2 * INT_BYTES + 3 * FLOAT_BYTES
#: Bytes of one report hypothesis: mean (2), variance, weight, time.
HYPOTHESIS_BYTES = 5 * FLOAT_BYTES


_SCALAR_BYTES: dict[type, int] = {
    type(None): 0,
    bool: INT_BYTES,
    int: INT_BYTES,
    float: FLOAT_BYTES,
    np.bool_: INT_BYTES,
    np.int32: INT_BYTES,
    np.int64: INT_BYTES,
    np.float64: FLOAT_BYTES,
}
"""The commonest payload types and their sizes, looked up before the general rules."""


def payload_bytes(value: Any) -> int:
    """Size of ``value`` under the size model (floats 8, integers and booleans 4)."""
    kind = type(value)
    size = _SCALAR_BYTES.get(kind)
    if size is not None:
        return size
    if kind is np.ndarray:  # the commonest payload after scalars (kind "f": np.floating)
        return (FLOAT_BYTES if value.dtype.kind == "f" else INT_BYTES) * value.size
    if value is None:
        return 0
    if isinstance(value, bool | int | np.integer | np.bool_):
        return INT_BYTES
    if isinstance(value, float | np.floating):
        return FLOAT_BYTES
    if isinstance(value, np.ndarray):
        per = FLOAT_BYTES if np.issubdtype(value.dtype, np.floating) else INT_BYTES
        return per * int(value.size)
    if isinstance(value, list | tuple | frozenset | set):
        return sum(payload_bytes(v) for v in value)
    if isinstance(value, dict):
        return sum(payload_bytes(k) + payload_bytes(v) for k, v in value.items())
    if isinstance(value, str):
        return len(value.encode())
    raise TypeError(f"no size model for {type(value).__name__}")


_PAYLOAD_FIELDS: dict[type, tuple[str, ...]] = {}


def _payload_fields(kind: type) -> tuple[str, ...]:
    """Names of a message type's payload fields (all but the addresses), looked up once."""
    names = _PAYLOAD_FIELDS.get(kind)
    if names is None:
        names = _PAYLOAD_FIELDS[kind] = tuple(
            f.name for f in dataclasses.fields(kind) if f.name not in ("sender", "receiver")
        )
    return names


@dataclass(frozen=True)
class Message:
    """One message: who sent it, to whom (an agent index or :data:`HQ`), and a payload (the
    fields of a subclass). ``kind`` names the type in the communication metrics."""

    kind: ClassVar[str] = "message"
    sender: int
    receiver: int

    def size_bytes(self) -> int:
        """Header plus payload, by the size model."""
        return HEADER_BYTES + sum(
            [payload_bytes(getattr(self, f)) for f in _payload_fields(type(self))]
        )


@dataclass(frozen=True)
class BeliefUpdate(Message):
    """Agent → HQ, once per HQ period: the evidence gathered since the last one (per changed
    cell, the steps in view without and with a detection), its detections and its tracks."""

    kind: ClassVar[str] = "belief-update"
    n_cells: int
    n_detections: int
    n_tracks: int

    def size_bytes(self) -> int:
        return (
            HEADER_BYTES
            + self.n_cells * (CELL_BYTES + INT_BYTES)
            + self.n_detections * DETECTION_BYTES
            + self.n_tracks * TRACK_BYTES
        )


@dataclass(frozen=True)
class TeamBelief(Message):
    """HQ → agent, each HQ tick: the fused belief cells that changed since the agent last
    heard from HQ, the fused tracks, the report hypotheses and the cleared targets."""

    kind: ClassVar[str] = "team-belief"
    n_cells: int
    n_tracks: int
    n_hypotheses: int
    n_cleared: int

    def size_bytes(self) -> int:
        return (
            HEADER_BYTES
            + self.n_cells * CELL_BYTES
            + self.n_tracks * TRACK_BYTES
            + self.n_hypotheses * HYPOTHESIS_BYTES
            + self.n_cleared * INT_BYTES
        )


@dataclass(frozen=True)
class Status(Message):
    """Agent → HQ: where the agent believes it is, what it does and where it is headed.

    ``mode`` 0 search, 1 track; ``target`` the label tracked (or −1); ``goal`` its search goal
    cell (or −1); ``plan_xy`` the end of its planned trajectory [m].
    """

    kind: ClassVar[str] = "status"
    pose: np.ndarray
    mode: int
    target: int
    goal: int
    plan_xy: np.ndarray
