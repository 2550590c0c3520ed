"""The method contract: how a search-and-track strategy plugs into the mission (SPEC 13).

A method is **an agent part and, optionally, an HQ part**, each deciding only from what it knows:

- an :class:`AgentPolicy` (one instance per agent) sees its :class:`AgentView` — its own
  estimated pose, its own detections this step, its own beliefs (search grid, tracks, what HQ
  last sent it) — and the messages that reached it;
- an :class:`HQPolicy` sees its :class:`HQView` — HQ's fused beliefs, built from the agents'
  belief updates and the third-party reports that reached it — and the messages that reached it.

Both know, before the mission, the :class:`MissionContext`: the map and what is derived from it,
the team's published parameters, timing, the target speed bound and (only when the scenario
says so) the number of targets. Nothing else: no seed, no motion model, no replay file, no
report's truth. The method's randomness is a generator handed over in the context.

Everything that passes between agents and HQ is a :class:`~searchtrack.comms.messages.Message`
sent through the engine's radio, which may lose it. One step of the engine, as a method sees it:

1. every agent's :meth:`AgentPolicy.status` returns the messages it sends now (to HQ or to other
   agents); they travel;
2. on an HQ tick (every ``hq_period_s``; ``view.hq_due`` tells the agents), the belief layer
   fuses the agents' evidence at HQ and sends the team belief back, then
   :meth:`HQPolicy.tick` reads HQ's inbox, may ask agents for bids through ``ask`` (request and
   answer both travel; a lost one gives ``None``) and returns its messages (assignments), which
   travel;
3. every agent's :meth:`AgentPolicy.decide` reads its inbox and returns a :class:`Command`.

Agents know of each other only what messages told them, unless a method documents that it
reads a sensor of its own for that. Views hand out copies or read-only arrays, and nothing
reachable from a view or the context leads to the engine's state (true positions, random
streams, the radio). The belief rows of the whole team are stored together for speed; a view
reads its own row only, through private attributes a method must not follow (the honesty suite
in the tests catches a method that does).

Implementations are registered by name with :func:`register` and built with :func:`make_method`.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, TypeVar, cast

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from searchtrack.belief.reports import Hypotheses, ReportRules
from searchtrack.belief.search_grid import BeliefArrays
from searchtrack.belief.team import TeamPerception
from searchtrack.comms.messages import Message
from searchtrack.errors import ConfigError, UnknownNameError
from searchtrack.scenario import BeliefSpec, TrackingSpec, describe_validation_error
from searchtrack.sensing.sensor import TeamParams
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.planner import GridPlanner
from searchtrack.world.visibility import BeliefGeometry


def read_only(a: np.ndarray, copy: bool = True) -> np.ndarray:
    """A read-only copy of ``a`` (or, with ``copy=False``, a read-only view of it): what views
    and the context hand to methods."""
    out = np.array(a, copy=True) if copy else a.view()
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class MissionContext:
    """What the team knows before the mission starts (SPEC 13: no ground truth, no seed).

    Attributes:
        map: the known map.
        planner: grid shortest paths on the inflated map.
        geometry: the belief grid and its footprints.
        cell_node: (n_cells,) planner node of each belief cell's representative point.
        team: every agent's published parameters (ranges, α, σ_o, β, speed).
        start: (n, 2) the agents' initial poses [m] (known at launch).
        n_targets: number of targets if the scenario makes it known, else None.
        dt_s, hq_period_s, replan_period_s: timing [s].
        cap_s: the mission time cap [s] (None: none).
        target_speed_mps: the bound s_o on target speed [m/s].
        belief: the search-belief settings the team runs (clamp, relaxation, unknown band).
        tracking: the track settings (process noise, clear threshold, gates).
        occlusion: whether obstacles block the sensors' line of sight.
        rng: the method's own random stream (shared by its agent and HQ parts).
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
    cap_s: float | None
    target_speed_mps: float
    belief: BeliefSpec
    tracking: TrackingSpec
    occlusion: bool
    rng: np.random.Generator

    @property
    def n_agents(self) -> int:
        """Team size."""
        return self.team.n

    @staticmethod
    def published(team: TeamParams) -> TeamParams:
        """Read-only copies of the team's parameters, as handed to methods."""
        return TeamParams(
            range_m=read_only(team.range_m),
            miss_prob=read_only(team.miss_prob),
            noise_at_1m_m=read_only(team.noise_at_1m_m),
            false_positive_prob=team.false_positive_prob,
            localization_sigma_m=team.localization_sigma_m,
            speed_mps=team.speed_mps,
        )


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


def _tracks(items: list[tuple[int, np.ndarray, np.ndarray]]) -> list[Track]:
    # TrackBank.live returns copies, so a method may keep or change them freely.
    return [Track(k, x, p) for k, x, p in items]


class BeliefView:
    """Read access to one owner's beliefs: an agent's own, or HQ's fused ones.

    Arrays are copies or read-only views of that owner's row only.
    """

    __slots__ = ("_p", "row", "t")

    def __init__(self, perception: TeamPerception, row: int, t: float) -> None:
        self._p = perception
        self.row = row
        self.t = t

    @property
    def is_hq(self) -> bool:
        """Whether these are HQ's beliefs."""
        return self.row >= self._p.n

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
        """Time each cell was last updated (n_cells,) [s] (read-only)."""
        return read_only(self._p.grid.t_last[self.row], copy=False)

    def tracks(self) -> list[Track]:
        """This owner's own live tracks (for HQ: the fused tracks)."""
        return _tracks(self._p.tracks.live(self.row))

    def track_count(self) -> int:
        """Number of this owner's own live tracks (cheaper than ``len(tracks())``)."""
        bank = self._p.tracks
        return int(np.count_nonzero(bank.alive[self.row, : bank.n_slots]))

    def track_updated_at(self, label: int) -> float:
        """Time [s] of the last measurement in this owner's own track of ``label`` (−inf when
        it holds none)."""
        bank = self._p.tracks
        slot = bank.slot_of.get(label)
        if slot is None or not bank.alive[self.row, slot]:
            return -np.inf
        return float(bank.t_update[self.row, slot])

    def seen_by(self) -> dict[int, frozenset[int]]:
        """HQ only: for each label, the agents whose belief updates of the last HQ period said
        they saw it (their detections or recently updated tracks, as far as updates arrived)."""
        if not self.is_hq:
            raise ValueError("seen_by is HQ's knowledge")
        return {k: frozenset(v) for k, v in self._p.hq_seen_by.items()}

    def team_tracks(self) -> list[Track]:
        """HQ's fused tracks as last received (agents only; HQ's own are :meth:`tracks`)."""
        if self.is_hq:
            return self.tracks()
        return _tracks(self._p.team_tracks.live(self.row))

    def hypotheses(self) -> Hypotheses:
        """Third-party report hypotheses (HQ: current; agents: as last received)."""
        if self.is_hq:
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
        """Cells in this agent's view this step (bool, n_cells, read-only); HQ: none (HQ has
        no sensor)."""
        if self.is_hq:
            return np.zeros(self._p.geo.n_cells, dtype=bool)
        return read_only(self._p.in_view[self.row], copy=False)


@dataclass(frozen=True)
class Detection:
    """One detection by the agent's sensor this step (label −1: no identity)."""

    agent: int
    label: int
    z: np.ndarray
    var: float


@dataclass(frozen=True)
class AgentView:
    """What one agent knows at one step (passed to :meth:`AgentPolicy.decide`).

    Attributes:
        t: simulation time [s]; step: step index.
        index: this agent's index.
        pose: (2,) its estimated position [m] (true position plus localisation noise).
        path_done: it has no path left to follow.
        detections: its own detections this step.
        belief: its own beliefs.
        hq_due: HQ ticks this step (the team's published schedule).
        synced: it received HQ's team belief this step.
    """

    t: float
    step: int
    index: int
    pose: np.ndarray
    path_done: bool
    detections: tuple[Detection, ...]
    belief: BeliefView
    hq_due: bool
    synced: bool


@dataclass(frozen=True)
class HQView:
    """What HQ knows at one of its ticks (passed to :meth:`HQPolicy.tick`)."""

    t: float
    step: int
    n_agents: int
    belief: BeliefView


@dataclass(frozen=True)
class Command:
    """An agent's motion command for one step.

    ``path`` replaces its waypoint path ((K, 2) [m], followed at full speed from where it
    is); ``velocity`` moves it this step only ((2,) [m/s], capped at s_a), overriding the path;
    ``stop`` drops its path. ``None`` from :meth:`AgentPolicy.decide`: keep following the path.
    """

    path: np.ndarray | None = None
    velocity: np.ndarray | None = None
    stop: bool = False


#: HQ's way to ask an agent something within a tick: request -> answer (None: lost or none).
Ask = Callable[[Message], Message | None]


class AgentPolicy(ABC):
    """The agent part of a method: one instance per agent, deciding from its own view."""

    @abstractmethod
    def reset(self, ctx: MissionContext, index: int) -> None:
        """Prepare agent ``index`` for a new mission."""

    def status(self, view: AgentView) -> Sequence[Message]:
        """Messages this agent sends this step, before HQ's tick (default: none)."""
        return ()

    @abstractmethod
    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        """This step's command, from the agent's view and the messages that reached it."""

    def answer(self, view: AgentView, request: Message) -> Message | None:
        """The reply to HQ's ``request`` (a bid), computed from the agent's own view."""
        return None


class HQPolicy(ABC):
    """The HQ part of a method: decides from HQ's fused beliefs and the messages it got."""

    @abstractmethod
    def reset(self, ctx: MissionContext) -> None:
        """Prepare HQ for a new mission."""

    @abstractmethod
    def tick(self, view: HQView, inbox: Sequence[Message], ask: Ask) -> list[Message]:
        """One HQ tick: read the inbox, ask for bids if needed, return messages to send."""


class MethodParams(BaseModel):
    """Base of a method's typed parameters (unknown keys rejected)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


P = TypeVar("P", bound=MethodParams)


class Method(ABC, Generic[P]):
    """A search-and-track strategy: a factory of agent policies and (optionally) an HQ policy.

    Class attributes:
        name: registry name.
        sharing: agents exchange beliefs with HQ through the belief layer (False: each agent
            alone, no HQ fusion).
        time_varying: whether the search belief relaxes; None leaves it to the scenario.
        Params: the typed parameter model (scenario ``[method] params``).
    """

    name: ClassVar[str] = ""
    sharing: ClassVar[bool] = True
    time_varying: ClassVar[bool | None] = None
    Params: ClassVar[type[MethodParams]] = MethodParams

    def __init__(self, params: P | None = None) -> None:
        self.params: P = params if params is not None else cast(P, self.Params())

    @abstractmethod
    def agent(self) -> AgentPolicy:
        """A fresh policy for one agent."""

    def report_rules(self) -> ReportRules:
        """How HQ's belief layer refutes, confirms and corroborates third-party report
        hypotheses for this method (:class:`~searchtrack.belief.reports.ReportRules`); the
        default: the paper's rules."""
        return ReportRules()

    def hq(self) -> HQPolicy | None:
        """A fresh HQ policy, or None for a method without HQ."""
        return None


_REGISTRY: dict[str, type[Method[Any]]] = {}


def register(cls: type[Method[Any]]) -> type[Method[Any]]:
    """Class decorator adding a method to the registry under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    _REGISTRY[cls.name] = cls
    return cls


def method_names() -> list[str]:
    """Registered method names."""
    _load_builtin()
    return sorted(_REGISTRY)


def make_method(name: str, params: dict[str, Any] | None = None) -> Method[Any]:
    """Build method ``name`` with validated ``params``."""
    _load_for(name)
    if name not in _REGISTRY:
        raise UnknownNameError("method", name, list(_REGISTRY))
    cls = _REGISTRY[name]
    try:
        p = cls.Params.model_validate(params or {})
    except ValidationError as exc:
        raise ConfigError(f"method {name}: {describe_validation_error(exc)}") from None
    return cls(p)


#: The module that registers each built-in method (``hybrid`` registers every ``hybrid-*`` and
#: ``ours*`` name), so that building one imports only its own module: importing them all
#: costs about a tenth of a second at the start of every process. A test checks it against the
#: registry.
BUILTIN_MODULES: dict[str, str] = {
    "central-kf": "central_kf",
    "exhaustive": "exhaustive",
    "independent": "independent",
    "nearest-frontier": "nearest_frontier",
    "random": "random_frontier",
    "rl-policy": "rl_policy",
    "swarm": "swarm",
}


def builtin_module(name: str) -> str | None:
    """The module of ``searchtrack.methods`` that registers built-in method ``name`` (None: not
    a built-in name)."""
    if name in BUILTIN_MODULES:
        return BUILTIN_MODULES[name]
    if name == "ours" or name.startswith(("hybrid", "ours-")):
        return "hybrid"
    return None


def _load_for(name: str) -> None:
    """Register ``name``: import its own module, or every built-in one when that does not."""
    if name in _REGISTRY:
        return
    module = builtin_module(name)
    if module is not None:
        importlib.import_module(f"searchtrack.methods.{module}")
    if name not in _REGISTRY:
        _load_builtin()


def _load_builtin() -> None:
    # Importing the package registers every built-in method.
    import searchtrack.methods.registry  # noqa: F401
