"""The method interface: how a search-and-track strategy plugs into the simulation.

A :class:`Method` sees the mission through a :class:`MissionContext` (the known map, the team's
own parameters, a random stream, the lossy channel) and, every step, a :class:`TeamView` (the
agents' estimated poses, what their sensors reported this step, their beliefs and HQ's). Neither
holds ground truth: the engine keeps true target positions to itself, and beliefs are built only
from sensor readings, reports and messages. A method answers with :class:`Commands`: new paths
for some agents and velocity commands for others.

Implementations are registered by name with :func:`register` and built with :func:`make_method`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from searchtrack.belief.reports import Hypotheses
from searchtrack.belief.search_grid import BeliefArrays
from searchtrack.errors import ConfigError, UnknownNameError
from searchtrack.sensing.channel import Channel
from searchtrack.sensing.sensor import TeamParams
from searchtrack.sim.perception import TeamPerception
from searchtrack.sim.scenario import Scenario, describe_validation_error
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.planner import GridPlanner
from searchtrack.world.visibility import BeliefGeometry


@dataclass(frozen=True)
class MissionContext:
    """What a method knows before the mission starts (no ground truth).

    Attributes:
        map: the known map.
        planner: grid shortest paths on the inflated map.
        geometry: the belief grid and its footprints.
        cell_node: (n_cells,) planner node of each belief cell's representative point.
        team: the team's own parameters (ranges, noise, speed).
        start: (n, 2) the agents' initial (known) poses [m].
        n_targets: number of targets if known to the team, else None.
        dt_s, hq_period_s, replan_period_s: timing [s].
        scenario: the scenario configuration (holds no target positions).
        rng: the method's own random stream.
        channel: the lossy agent <-> HQ channel for the method's own messages (bids,
            assignments); each call to ``deliver`` decides whether messages arrive.
    """

    map: OccupancyMap
    planner: GridPlanner
    geometry: BeliefGeometry
    cell_node: np.ndarray
    team: TeamParams
    start: np.ndarray
    n_targets: int | None
    dt_s: float
    hq_period_s: float
    replan_period_s: float
    scenario: Scenario
    rng: np.random.Generator
    channel: Channel


@dataclass(frozen=True)
class Track:
    """A Gaussian estimate of a target: label, state (x, y, vx, vy) and its covariance."""

    label: int
    x: np.ndarray
    P: np.ndarray

    @property
    def position(self) -> np.ndarray:
        """Estimated position (2,) [m]."""
        return self.x[:2]

    @property
    def trace(self) -> float:
        """tr(Σ_pos) [m²]."""
        return float(self.P[0, 0] + self.P[1, 1])


class BeliefView:
    """Read access to one owner's beliefs (an agent's, or HQ's with ``row = n``)."""

    def __init__(self, perception: TeamPerception, row: int, t: float) -> None:
        self._p = perception
        self.row = row
        self.t = t

    def search(self, t: float | None = None) -> np.ndarray:
        """Search probabilities of every belief cell at time ``t`` (default now), (n_cells,)."""
        return self._p.grid.values(self.row, self.t if t is None else t)

    def search_at(self, cells: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Search probabilities of ``cells`` at future ``times`` (relaxation included)."""
        return self._p.grid.values_at(self.row, cells, times)

    def arrays(self, copy: bool = False) -> BeliefArrays:
        """The search belief as stored (value and time of each cell's last update, relaxation
        rate, freeze time): read-only views, or copies a method may change for look-ahead."""
        return BeliefArrays.of(self._p.grid, self.row, copy=copy)

    def last_seen(self) -> np.ndarray:
        """Time each cell was last updated (n_cells,) [s] (read-only view)."""
        v = self._p.grid.t_last[self.row].view()
        v.flags.writeable = False
        return v

    def tracks(self) -> list[Track]:
        """This owner's own live tracks (for HQ: the fused tracks)."""
        return [Track(k, x, p) for k, x, p in self._p.tracks.live(self.row)]

    def track_updated_at(self, label: int) -> float:
        """Time [s] of the last measurement in this owner's own track of ``label`` (−inf when
        it holds none)."""
        bank = self._p.tracks
        slot = bank.slot_of.get(label)
        if slot is None or not bank.alive[self.row, slot]:
            return -np.inf
        return float(bank.t_update[self.row, slot])

    def seen_by(self) -> dict[int, frozenset[int]]:
        """HQ only: for each label, the agents that reported seeing it in the last HQ period
        (their detections or recently updated tracks, as far as their messages arrived)."""
        if self.row < self._p.n:
            raise ValueError("seen_by is HQ's knowledge; call it on TeamView.hq()")
        return {k: frozenset(v) for k, v in self._p.hq_seen_by.items()}

    def team_tracks(self) -> list[Track]:
        """HQ's fused tracks as last received (agents only; HQ's own are :meth:`tracks`)."""
        if self.row >= self._p.n:
            return self.tracks()
        return [Track(k, x, p) for k, x, p in self._p.team_tracks.live(self.row)]

    def hypotheses(self) -> Hypotheses:
        """Third-party report hypotheses (HQ: current; agents: as last received)."""
        if self.row >= self._p.n:
            return self._p.reports.snapshot(self.t)
        return self._p.hypotheses[self.row]

    @property
    def cleared(self) -> frozenset[int]:
        """Labels this owner knows to be cleared."""
        return frozenset(self._p.cleared[self.row])

    @property
    def detected(self) -> frozenset[int]:
        """Labels this owner knows to have been detected."""
        return frozenset(self._p.detected[self.row])

    def in_view(self) -> np.ndarray:
        """Cells in this agent's view this step (bool, n_cells); HQ: in any agent's view."""
        if self.row >= self._p.n:
            return self._p.in_view.any(axis=0)
        v = self._p.in_view[self.row].view()
        v.flags.writeable = False
        return v


@dataclass(frozen=True)
class Detection:
    """One detection reported by an agent's sensor this step (label −1: no identity)."""

    agent: int
    label: int
    z: np.ndarray
    var: float


@dataclass
class TeamView:
    """What the team knows at one step (passed to :meth:`Method.act`)."""

    t: float
    step: int
    hq_tick: bool
    synced: np.ndarray  # (n,) bool: agents that heard from HQ this step
    pose: np.ndarray  # (n, 2) estimated poses [m]
    path_done: np.ndarray  # (n,) bool: agent has no path left to follow
    detections: list[Detection]
    perception: TeamPerception = field(repr=False)

    @property
    def n_agents(self) -> int:
        """Team size."""
        return len(self.pose)

    def own_track_counts(self) -> np.ndarray:
        """Number of live tracks each agent holds of its own (n,), a cheap test for track mode."""
        p = self.perception
        return p.tracks.alive[: p.n, : p.tracks.n_slots].sum(axis=1)

    def belief(self, agent: int) -> BeliefView:
        """Agent ``agent``'s beliefs."""
        return BeliefView(self.perception, agent, self.t)

    def hq(self) -> BeliefView:
        """HQ's beliefs."""
        return BeliefView(self.perception, self.perception.hq, self.t)


@dataclass
class Commands:
    """A method's answer for one step.

    ``paths`` replace the named agents' waypoint paths ((K, 2) [m], followed at full speed);
    ``velocities`` move the named agents this step only ((2,) [m/s], capped at s_a), overriding
    their path; agents in ``stop`` drop their path. Agents not mentioned keep following theirs.
    """

    paths: dict[int, np.ndarray] = field(default_factory=dict)
    velocities: dict[int, np.ndarray] = field(default_factory=dict)
    stop: set[int] = field(default_factory=set)


class MethodParams(BaseModel):
    """Base of a method's typed parameters (unknown keys rejected)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Method(ABC):
    """A search-and-track strategy for the whole team (agents and HQ).

    Class attributes:
        name: registry name.
        sharing: agents exchange beliefs with HQ (False: each agent alone, no HQ).
        time_varying: whether the search belief relaxes; None leaves it to the scenario.
        Params: the typed parameter model (scenario ``[method] params``).
    """

    name: ClassVar[str] = ""
    sharing: ClassVar[bool] = True
    time_varying: ClassVar[bool | None] = None
    Params: ClassVar[type[MethodParams]] = MethodParams

    def __init__(self, params: MethodParams | None = None) -> None:
        self.params = params if params is not None else self.Params()

    @abstractmethod
    def reset(self, ctx: MissionContext) -> None:
        """Prepare for a new mission."""

    @abstractmethod
    def act(self, view: TeamView) -> Commands:
        """Decide this step's commands."""


_REGISTRY: dict[str, type[Method]] = {}


def register(cls: type[Method]) -> type[Method]:
    """Class decorator adding a method to the registry under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    _REGISTRY[cls.name] = cls
    return cls


def method_names() -> list[str]:
    """Registered method names."""
    _load_builtin()
    return sorted(_REGISTRY)


def make_method(name: str, params: dict[str, Any] | None = None) -> Method:
    """Build method ``name`` with validated ``params``."""
    _load_builtin()
    if name not in _REGISTRY:
        raise UnknownNameError("method", name, list(_REGISTRY))
    cls = _REGISTRY[name]
    try:
        p = cls.Params.model_validate(params or {})
    except ValidationError as exc:
        raise ConfigError(f"method {name}: {describe_validation_error(exc)}") from None
    return cls(p)


def _load_builtin() -> None:
    # Importing the package registers every built-in method.
    import searchtrack.methods.registry  # noqa: F401
