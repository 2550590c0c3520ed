"""Planning messages of the built-in methods (SPEC 13): bids, assignments, plan tables.

Each is a :class:`~searchtrack.comms.messages.Message` (sent through the engine's radio, lost or
delivered; sized by its fields). A method that needs another kind defines its own subclass.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from searchtrack.comms.messages import Message


@dataclass(frozen=True)
class TrackBidRequest(Message):
    """HQ → agent: bid for tracking target ``label``, whose fused estimate is (``x``, ``P``)."""

    kind: ClassVar[str] = "track-bid-request"
    label: int
    x: np.ndarray  # (4,) state (x, y, vx, vy)
    P: np.ndarray  # (4, 4) covariance


@dataclass(frozen=True)
class SearchBidRequest(Message):
    """HQ → agent: bid for each of the search goal cells ``goals`` (``is_hyp``: which are
    third-party report hypotheses)."""

    kind: ClassVar[str] = "search-bid-request"
    goals: np.ndarray  # (G,) belief cells
    is_hyp: np.ndarray  # (G,) bool


@dataclass(frozen=True)
class DispatchBidRequest(Message):
    """HQ → agent: how soon it could reach each of the report-hypothesis cells ``goals``
    (answered by a :class:`Bid` of minus the travel times [s])."""

    kind: ClassVar[str] = "dispatch-bid-request"
    goals: np.ndarray  # (G,) belief cells


@dataclass(frozen=True)
class Bid(Message):
    """Agent → HQ: its utilities for what was asked (one per goal, −inf: cannot reach)."""

    kind: ClassVar[str] = "bid"
    values: np.ndarray


@dataclass(frozen=True)
class TrackAssignment(Message):
    """HQ → agent: track ``label``; ``plan_xy`` is where HQ expects the agent to head [m]."""

    kind: ClassVar[str] = "track-assignment"
    label: int
    plan_xy: np.ndarray


@dataclass(frozen=True)
class GoalAssignment(Message):
    """HQ → agent: search toward belief cell ``cell``."""

    kind: ClassVar[str] = "goal-assignment"
    cell: int


@dataclass(frozen=True)
class PlanTable(Message):
    """HQ → agent: where every agent is headed and what it tracks, as far as HQ knows."""

    kind: ClassVar[str] = "plan-table"
    plans: np.ndarray  # (n, 2) [m]
    labels: np.ndarray  # (n,) target tracked (a large negative number: none)
