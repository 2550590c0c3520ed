"""The typed scenario: everything a mission varies, validated, loadable from TOML.

A scenario is a tree of small pydantic models; unknown keys are rejected, numbers are checked for
range, and a scenario is immutable once built. Ranges written ``[lo, hi]`` are per-agent (or
per-reporter) parameters drawn uniformly from the scenario seed; a single number fixes them.

Example (TOML)::

    seed = 7
    cap_s = 300
    [map]
    env = "city2"
    [agents]
    count = 4
    range_m = [5.0, 8.0]
    [targets]
    count = 5
    [comm]
    loss_prob = 0.2
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from searchtrack.errors import ConfigError, SearchtrackError
from searchtrack.registry import Registry


def _no_bool(value: Any) -> Any:
    """Reject booleans where numbers are expected (pydantic would read true as 1)."""
    if isinstance(value, bool):
        raise ValueError("expected a number, got a boolean")
    return value


NoBool = BeforeValidator(_no_bool)
Probability = Annotated[float, Field(ge=0.0, le=1.0), NoBool]
Positive = Annotated[float, Field(gt=0.0), NoBool]
NonNegative = Annotated[float, Field(ge=0.0), NoBool]
Count = Annotated[int, Field(strict=True)]


def _as_range(value: Any) -> Any:
    """Accept a number for a fixed value or a two-element list for a uniform range."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return (float(value), float(value))
    if isinstance(value, list | tuple) and len(value) == 2:
        return (value[0], value[1])
    if isinstance(value, list | tuple):
        raise ValueError("a range is a number or a list of two numbers [low, high]")
    return value


def _registered(registry: Registry[Any], name: str) -> str:
    """``name`` if ``registry`` knows it (the error, if not, lists what it knows)."""
    try:
        registry.get(name)
    except ConfigError as exc:
        raise ValueError(str(exc)) from None
    return name


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


def _check_range(
    value: tuple[float, float], lower: float, upper: float | None, what: str
) -> tuple[float, float]:
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{what} must be finite")
    if lo > hi:
        raise ValueError(f"{what} range low {lo} is above high {hi}")
    if lo < lower or (upper is not None and hi > upper):
        bound = f"[{lower}, {upper}]" if upper is not None else f">= {lower}"
        raise ValueError(f"{what} must lie in {bound}, got [{lo}, {hi}]")
    return value


RangeSpec = Annotated[tuple[float, float], BeforeValidator(_as_range)]


class MapSpec(_Spec):
    """Which map: a built-in environment name, a map file with its resolution, or a generated
    map.

    A generated map is rebuilt from its generator, seed and parameters each time (the same
    grid, bit for bit)::

        [map]
        generator = "office"          # office | warehouse | city | cave
        generator_seed = 7
        params = { rooms = 8, clutter = 0.2, width_m = 40.0, height_m = 30.0 }

    ``params`` takes the generator's parameters (``searchtrack maps generate --help``; sizes in
    metres, the cell side as ``resolution_m``); missing ones take their defaults, and the
    scenario keeps the full set, so the TOML written beside a result names every value.
    """

    env: str | None = None  # built-in environment; default "city2" when nothing else is given
    file: Path | None = None
    resolution_m: Positive | None = None  # [m/cell] for MovingAI and image files
    generator: str | None = None  # a map generator (searchtrack.world.generators)
    generator_seed: Annotated[Count, Field(ge=0)] | None = None  # default 0 with a generator
    params: dict[str, Any] | None = None  # the generator's parameters (all of them once built)

    @model_validator(mode="before")
    @classmethod
    def _one_source(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        given = [k for k in ("env", "file", "generator") if data.get(k) is not None]
        if len(given) > 1:
            raise ValueError(f"give one of map.env, map.file or map.generator, not {given}")
        if "generator" not in given:
            for key in ("generator_seed", "params"):
                if data.get(key) is not None:
                    raise ValueError(f"map.{key} applies to generated maps (set map.generator)")
        if not given:
            return {**data, "env": "city2"}
        if given == ["generator"]:
            return _generated_map_data(data)
        return data

    @property
    def label(self) -> str:
        """Short name for reports: the env name, the file stem, or for a generated map
        ``<generator>-<seed>`` (with a hash of the parameters when they are not the
        defaults)."""
        if self.generator is not None:
            from searchtrack.world.generators import generated_label

            return generated_label(self.generator, int(self.generator_seed or 0), self.params)
        return self.file.stem if self.file is not None else str(self.env)


def _generated_map_data(data: dict[str, Any]) -> dict[str, Any]:
    """A generated map's section with the generator checked and its parameters validated and
    completed (so that two spellings of one map are one scenario)."""
    from searchtrack.world.generators import generator_params

    if data.get("resolution_m") is not None:
        raise ValueError(
            "map.resolution_m applies to map files; a generated map's cell side is "
            "map.params.resolution_m"
        )
    generator, params = data["generator"], data.get("params")
    if not isinstance(generator, str) or not (params is None or isinstance(params, dict)):
        return data  # the field types report it
    try:
        full = generator_params(generator, params, where="params")
    except SearchtrackError as exc:
        raise ValueError(str(exc)) from None
    seed = data.get("generator_seed")
    return {**data, "params": full, "generator_seed": 0 if seed is None else seed}


def _drop_defaults(data: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
    """``data`` without the keys in ``defaults`` whose value is their default.

    Options added after results were stored are left out of a dump while they keep their
    defaults, so that the configuration (and the run key hashed from it) of every scenario that
    does not use them stays what it was.
    """
    return {k: v for k, v in data.items() if k not in defaults or v != defaults[k]}


class UnicycleSpec(_Spec):
    """Differential-drive limits, local controller and odometry of ``dynamics = "unicycle"``.

    Defaults are TurtleBot3-like (Waffle: 0.26 m/s, 1.82 rad/s; navigation-stack acceleration
    limits scaled down to what the motors deliver under load); the top linear speed is
    ``agents.speed_mps`` so that missions stay comparable with holonomic ones. The localisation
    error is a random walk driven by the distance travelled (odometry), reset by a position fix
    every ``correction_period_s`` (see :mod:`searchtrack.sim.dynamics`).
    """

    max_turn_rate_rps: Positive = 1.82  # |omega| <= this [rad/s]
    max_accel_mps2: Positive = 0.5  # |dv/dt| <= this [m/s^2]
    max_turn_accel_rps2: Positive = 3.2  # |d omega/dt| <= this [rad/s^2]
    lookahead_m: Positive = 0.4  # pure-pursuit lookahead distance [m]
    goal_tolerance_m: Positive = 0.15  # a path is done within this of its end [m]
    odometry_drift: NonNegative = 0.05  # random-walk std per sqrt(metre) travelled [m/sqrt(m)]
    correction_period_s: Positive = 10.0  # a position fix (error reset) this often [s]


class AgentSpec(_Spec):
    """The team: size and (heterogeneous) capabilities.

    ``dynamics`` picks how agents move: ``"holonomic"`` (point robots gliding along their paths
    at ``speed_mps``, turning instantly, with independent localisation noise each step: the
    paper's model) or ``"unicycle"`` (differential-drive robots, limits and controller in
    ``unicycle``; :mod:`searchtrack.sim.dynamics`).
    """

    count: Annotated[Count, Field(ge=1, le=256)] = 4
    speed_mps: Positive = 0.4
    range_m: RangeSpec = (5.0, 8.0)  # sensor range vr_a [m], per agent
    miss_prob: RangeSpec = (0.08, 0.2)  # alpha, per agent
    noise_at_1m_m: RangeSpec = (0.7, 1.3)  # sigma_o: measurement std at 1 m [m], per agent
    localization_sigma_m: NonNegative = 0.05  # pose noise std [m]
    radius_m: NonNegative = 0.2  # obstacles are inflated by this for planning [m]
    min_separation_m: NonNegative = 0.5  # agents keep at least this apart [m]
    dynamics: Literal["holonomic", "unicycle"] = "holonomic"
    unicycle: UnicycleSpec = Field(default_factory=UnicycleSpec)

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        data = handler(self)
        if self.dynamics == "holonomic" and self.unicycle == UnicycleSpec():
            data.pop("unicycle", None)
        return _drop_defaults(data, {"dynamics": "holonomic"})

    @field_validator("range_m")
    @classmethod
    def _range(cls, v: tuple[float, float]) -> tuple[float, float]:
        _check_range(v, 0.0, None, "range_m")
        if v[0] <= 0:
            raise ValueError("range_m must be positive")
        return v

    @field_validator("miss_prob")
    @classmethod
    def _miss(cls, v: tuple[float, float]) -> tuple[float, float]:
        return _check_range(v, 0.0, 1.0, "miss_prob")

    @field_validator("noise_at_1m_m")
    @classmethod
    def _noise(cls, v: tuple[float, float]) -> tuple[float, float]:
        return _check_range(v, 0.0, None, "noise_at_1m_m")


class TargetSpec(_Spec):
    """The moving targets."""

    count: Annotated[Count, Field(ge=1, le=1024)] = 5
    speed_mps: Positive = 0.2  # s_o [m/s]
    motion: str = "random_waypoint"  # a registered motion model (searchtrack.targets.motion)
    replay_file: Path | None = None  # .npz or .csv trajectories for motion = "replay"
    known_count: bool = True  # the team knows how many targets there are
    allow_fast: bool = False  # permit s_o >= s_a (the problem assumes s_o < s_a)

    @field_validator("motion")
    @classmethod
    def _motion(cls, v: str) -> str:
        from searchtrack.targets.motion import MOTIONS

        return _registered(MOTIONS, v)

    @model_validator(mode="after")
    def _replay(self) -> TargetSpec:
        if self.motion == "replay" and self.replay_file is None:
            raise ValueError("motion = 'replay' needs targets.replay_file")
        return self


class SensorSpec(_Spec):
    """Sensor effects shared by the team.

    ``fov_deg`` below 360 makes the sensor a forward-facing camera: detections and belief
    updates only within ±fov/2 of the agent's heading (a unicycle's own heading; a holonomic
    agent's direction of travel, east until it first moves).
    """

    model: str = "camera"  # a registered sensor model (searchtrack.sensing.sensor)
    false_positive_prob: Probability = 0.0  # beta, per agent and step
    occlusion: bool = True  # obstacles block the sensor's line of sight
    fov_deg: Annotated[float, NoBool] = 360.0  # field of view centred on the heading [deg]

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        return _drop_defaults(handler(self), {"fov_deg": 360.0})

    @field_validator("fov_deg")
    @classmethod
    def _fov(cls, v: float) -> float:
        if not (math.isfinite(v) and 0.0 < v <= 360.0):
            raise ValueError(f"fov_deg must lie in (0, 360], got {v:g}")
        return v

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        from searchtrack.sensing.sensor import SENSORS

        return _registered(SENSORS, v)


class ReporterSpec(_Spec):
    """Third-party reporters and their (lossy, possibly untrusted) reports."""

    count: Annotated[Count, Field(ge=0, le=256)] = 2
    mean_period_s: Positive = 10.0  # mean time between a reporter's reports (Poisson) [s]
    noise_m: RangeSpec = (0.5, 1.0)  # sigma_e, per reporter [m]
    loss_prob: Probability = 0.0  # p_ef: a report is lost on its way to HQ
    unreliable: Annotated[Count, Field(ge=0)] = 0  # how many reporters are unreliable
    unreliable_prob: Probability = 0.5  # q: an unreliable report names a random free spot
    learn_trust: bool = True  # HQ learns each reporter's reliability online (SPEC 6.3)

    @field_validator("noise_m")
    @classmethod
    def _noise(cls, v: tuple[float, float]) -> tuple[float, float]:
        return _check_range(v, 0.0, None, "noise_m")

    @model_validator(mode="after")
    def _unreliable(self) -> ReporterSpec:
        if self.unreliable > self.count:
            raise ValueError(f"unreliable ({self.unreliable}) exceeds count ({self.count})")
        return self


class CommSpec(_Spec):
    """The agent <-> HQ radio (SPEC 13): which messages get through.

    ``model = "iid"`` is the paper's: every message is lost with ``loss_prob`` (p_cf).
    ``model = "range"``: a message between two ends within ``close_m`` and in line of sight
    always goes; within ``far_m`` at most ``far_rate_hz`` messages per second per sender get
    through; beyond, none. ``loss_prob`` applies on top. HQ stands at ``hq_xy`` (default: the
    centroid of the agents' start positions).
    """

    model: str = "iid"  # a registered channel model (searchtrack.comms.channel)
    loss_prob: Probability = 0.0  # p_cf: any message is lost with this probability
    close_m: Positive = 5.0  # [m] full rate within this distance and in line of sight
    far_m: Positive = 20.0  # [m] reduced rate up to this distance, nothing beyond
    far_rate_hz: Positive = 1.0  # [1/s] per sender, between close_m and far_m
    hq_xy: tuple[float, float] | None = None  # HQ's position [m]; default: agents' centroid

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        from searchtrack.comms.channel import CHANNELS

        return _registered(CHANNELS, v)

    @model_validator(mode="after")
    def _distances(self) -> CommSpec:
        if self.far_m < self.close_m:
            raise ValueError(f"far_m ({self.far_m}) is below close_m ({self.close_m})")
        return self


class Breakdown(_Spec):
    """Agent ``agent`` stops at ``at_s``: it no longer moves, senses or sends."""

    agent: Annotated[Count, Field(ge=0)]
    at_s: NonNegative  # [s]


class PublisherLoss(_Spec):
    """Every message agent ``agent`` sends fails with ``prob`` (on top of the channel)."""

    agent: Annotated[Count, Field(ge=0)]
    prob: Probability


def _as_list(value: Any) -> Any:
    """A single table stands for a list of one."""
    return [value] if isinstance(value, dict) else value


class FaultSpec(_Spec):
    """Robot faults (SPEC 13): breakdowns and failing radios, per agent.

    ``breakdown`` and ``publisher_loss`` name agents one by one; the scalar keys are shortcuts
    for sweeps (one number per factor level): agents 0..``broken_agents``−1 break down at
    ``broken_at_s``, agents 0..``lossy_agents``−1 lose each outgoing message with
    ``lossy_prob``.
    """

    breakdown: Annotated[list[Breakdown], BeforeValidator(_as_list)] = Field(default_factory=list)
    publisher_loss: Annotated[list[PublisherLoss], BeforeValidator(_as_list)] = Field(
        default_factory=list
    )
    broken_agents: Annotated[Count, Field(ge=0)] = 0
    broken_at_s: NonNegative = 60.0  # [s]
    lossy_agents: Annotated[Count, Field(ge=0)] = 0
    lossy_prob: Probability = 0.5

    def breakdowns(self) -> list[tuple[float, int]]:
        """(time [s], agent) of every breakdown, explicit and shortcut."""
        out = {f.agent: f.at_s for f in self.breakdown}
        for a in range(self.broken_agents):
            out[a] = min(out.get(a, np.inf), self.broken_at_s)
        return sorted((t, a) for a, t in out.items())

    def publisher_losses(self, n_agents: int) -> np.ndarray:
        """(n,) probability that each agent's outgoing messages fail."""
        loss = np.zeros(n_agents)
        loss[: min(self.lossy_agents, n_agents)] = self.lossy_prob
        for f in self.publisher_loss:
            loss[f.agent] = f.prob
        return loss


class BeliefSpec(_Spec):
    """The time-varying search belief (SPEC 6.1)."""

    resolution_m: Positive = 1.0  # belief cell side [m]
    clamp: RangeSpec = (0.1, 0.9)  # bounds on a cell's probability after each update
    relax_rate_per_s: NonNegative = 1.0 / 90.0  # r [1/s]
    unknown_threshold: Annotated[float, Field(gt=0.0, lt=0.5)] = 0.1  # u: |p - 0.5| <= u is unknown
    time_varying: bool = True  # relax unseen cells toward 0.5
    fusion: Literal["evidence", "average"] = "evidence"

    @field_validator("clamp")
    @classmethod
    def _clamp(cls, v: tuple[float, float]) -> tuple[float, float]:
        _check_range(v, 0.0, 1.0, "clamp")
        if not (0.0 < v[0] < 0.5 < v[1] < 1.0):
            raise ValueError("clamp must satisfy 0 < low < 0.5 < high < 1")
        return v


class TrackingSpec(_Spec):
    """Kalman tracks and the clear rule (SPEC 6.2)."""

    process_noise: NonNegative = 0.02  # q, white-acceleration spectral density [m^2/s^3]
    clear_trace_m2: Positive = 2.0  # a target is cleared when tr(Sigma_pos) <= this [m^2]
    confirm_hits: Annotated[Count, Field(ge=1)] = 3  # a tentative track needs this many hits ...
    confirm_window: Annotated[Count, Field(ge=1)] = 5  # ... within this many steps
    miss_limit: Annotated[Count, Field(ge=1)] = 10  # drop a track after this many in-view misses
    gate_sigma: Positive = 3.0  # association gate (Mahalanobis distance)

    @model_validator(mode="after")
    def _window(self) -> TrackingSpec:
        if self.confirm_hits > self.confirm_window:
            raise ValueError("confirm_hits cannot exceed confirm_window")
        return self


class MethodSpec(_Spec):
    """Which method plays the team, with method-specific parameters."""

    name: str = "nearest-frontier"
    params: dict[str, Any] = Field(default_factory=dict)

    @field_validator("params")
    @classmethod
    def _writable(cls, params: dict[str, Any]) -> dict[str, Any]:
        # Each scenario is written beside its results as TOML and must read back equal: TOML
        # has no null, a NaN is not equal to itself, and numpy scalars and tuples come back
        # as Python numbers and lists, so they are turned into those here.
        def plain(value: Any, where: str) -> Any:
            if value is None:
                raise ValueError(f"'{where}' is null; leave the key out for the default")
            if isinstance(value, np.generic):
                value = value.item()
            if isinstance(value, float) and math.isnan(value):
                raise ValueError(f"'{where}' is NaN")
            if isinstance(value, dict):
                return {k: plain(v, f"{where}.{_one_line(str(k))}") for k, v in value.items()}
            if isinstance(value, list | tuple):
                return [plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
            return value

        return {k: plain(v, _one_line(str(k))) for k, v in params.items()}


class Scenario(_Spec):
    """One mission's full configuration. Build it in code or with :meth:`from_toml`."""

    seed: Annotated[Count, Field(ge=0)] = 0
    positions_seed: Annotated[Count, Field(ge=0)] | None = None  # default: seed
    dt_s: Positive = 0.2  # simulation step (sensor rate) [s]
    # Mission time cap [s], run as round(cap_s / dt_s) steps; None: until all targets cleared.
    cap_s: Positive | None = 300.0
    hq_period_s: Positive = 1.0  # HQ tick period [s]
    replan_period_s: Positive = 1.0  # agents re-decide at least this often [s]
    map: MapSpec = Field(default_factory=MapSpec)
    agents: AgentSpec = Field(default_factory=AgentSpec)
    targets: TargetSpec = Field(default_factory=TargetSpec)
    sensor: SensorSpec = Field(default_factory=SensorSpec)
    reporters: ReporterSpec = Field(default_factory=ReporterSpec)
    comm: CommSpec = Field(default_factory=CommSpec)
    faults: FaultSpec = Field(default_factory=FaultSpec)
    belief: BeliefSpec = Field(default_factory=BeliefSpec)
    tracking: TrackingSpec = Field(default_factory=TrackingSpec)
    method: MethodSpec = Field(default_factory=MethodSpec)

    @field_validator("cap_s", mode="before")
    @classmethod
    def _cap(cls, v: Any) -> Any:
        if isinstance(v, str) and v.strip().lower() in ("none", "inf", "no"):
            return None
        return v

    @model_validator(mode="after")
    def _speeds(self) -> Scenario:
        if self.targets.speed_mps >= self.agents.speed_mps and not self.targets.allow_fast:
            raise ValueError(
                f"target speed {self.targets.speed_mps} m/s must be below agent speed "
                f"{self.agents.speed_mps} m/s (the problem assumes s_o < s_a; set "
                "targets.allow_fast = true to allow it)"
            )
        if self.agents.speed_mps * self.dt_s > 2.0:
            raise ValueError("agents.speed_mps * dt_s must be at most 2 m per step")
        if self.cap_s is not None and self.cap_s < self.dt_s:
            # The mission runs round(cap_s / dt_s) steps: under one step there is no mission.
            raise ValueError(
                f"cap_s ({self.cap_s:g} s) must be at least dt_s ({self.dt_s:g} s): a mission "
                "runs whole steps"
            )
        if self.reporters.mean_period_s < self.dt_s:
            # A reporter reports at most once per step: a shorter period would be cut to dt_s.
            raise ValueError(
                f"reporters.mean_period_s ({self.reporters.mean_period_s:g} s) must be at least "
                f"dt_s ({self.dt_s:g} s): a reporter reports at most once per step"
            )
        params = self.map.params
        if params is not None and self.agents.radius_m > params["robot_radius_m"]:
            raise ValueError(
                f"agents.radius_m ({self.agents.radius_m:g} m) is above "
                f"map.params.robot_radius_m ({params['robot_radius_m']:g} m): the generated map "
                "only lets robots up to that radius through; raise map.params.robot_radius_m"
            )
        n = self.agents.count
        if self.faults.broken_agents >= n:
            raise ValueError(
                f"faults.broken_agents ({self.faults.broken_agents}) must leave at least one of "
                f"the {n} agents working"
            )
        if self.faults.lossy_agents > n:
            raise ValueError(f"faults.lossy_agents ({self.faults.lossy_agents}) exceeds {n} agents")
        for kind, faults in (
            ("breakdown", self.faults.breakdown),
            ("publisher_loss", self.faults.publisher_loss),
        ):
            for f in faults:
                if f.agent >= n:
                    raise ValueError(
                        f"faults.{kind}: agent {f.agent} does not exist (agents 0..{n - 1})"
                    )
        return self

    @property
    def effective_positions_seed(self) -> int:
        """Seed of the initial-position draw (the 'position set')."""
        return self.seed if self.positions_seed is None else self.positions_seed

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def build(cls, data: dict[str, Any], source: str = "scenario") -> Scenario:
        """Validate a nested dict, turning pydantic's report into one :class:`ConfigError` line."""
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise ConfigError(f"{source}: {describe_validation_error(exc)}") from None

    @classmethod
    def from_toml(cls, path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
        """Load a scenario file; ``overrides`` (nested dict) win over the file's values."""
        from searchtrack.files import read_text

        path = Path(path)
        text = read_text(path, "scenario file")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from None
        if overrides:
            data = deep_merge(data, overrides)
        scenario = cls.build(data, str(path))
        if scenario.map.file is not None and not scenario.map.file.is_absolute():
            scenario = scenario.replace(map={"file": path.parent / scenario.map.file})
        if (
            scenario.targets.replay_file is not None
            and not scenario.targets.replay_file.is_absolute()
        ):
            scenario = scenario.replace(
                targets={"replay_file": path.parent / scenario.targets.replay_file}
            )
        return scenario

    def replace(self, **changes: Any) -> Scenario:
        """A copy with nested changes, e.g. ``replace(agents={"count": 8}, seed=3)``, validated."""
        return Scenario.build(deep_merge(self.model_dump(), changes))

    def to_toml(self) -> str:
        """The scenario as TOML text (written beside results so a run can be repeated)."""
        data = self.model_dump(mode="json", exclude_none=True)
        # JSON mode turns an infinite parameter into null; TOML can write it as it is.
        data["method"]["params"] = self.method.params
        if self.cap_s is None:
            data["cap_s"] = "none"  # TOML has no null
        return dump_toml(data)


# ---------------------------------------------------------------------------------- memory
MEMORY_BUDGET_ENV = "SEARCHTRACK_MEMORY_GIB"
"""Environment variable that sets the memory budget of one mission [GiB]."""
MEMORY_BUDGET_SHARE = 0.8
"""Default budget: this share of the machine's memory (or of the process's cgroup limit)."""
_GIB = 2.0**30


def memory_budget_bytes() -> float:
    """The most memory one mission may be expected to need [bytes]: ``$SEARCHTRACK_MEMORY_GIB``
    GiB when set, else :data:`MEMORY_BUDGET_SHARE` of the machine's physical memory or of the
    cgroup limit below it.

    Raises:
        ConfigError: the variable is set to something other than a positive number.
    """
    import os

    text = os.environ.get(MEMORY_BUDGET_ENV, "").strip()
    if text:
        try:
            gib = float(text)
        except ValueError:
            gib = math.nan
        if not (math.isfinite(gib) and gib > 0):
            raise ConfigError(
                f"{MEMORY_BUDGET_ENV} must be a positive number of GiB, got {text!r}"
            ) from None
        return gib * _GIB
    total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    for limit_file in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            limit = Path(limit_file).read_text().strip()
        except OSError:
            continue
        if limit.isdigit():
            total = min(total, float(limit))
    return MEMORY_BUDGET_SHARE * total


def mission_memory(
    scenario: Scenario, map_shape: tuple[int, int], size_m: tuple[float, float]
) -> dict[str, float]:
    """Estimated peak memory of one mission by part [bytes], from sizes alone (nothing is
    allocated): what building the world and running the mission need, on the high side
    (measured: 1.5 GB for an estimate of 1.6 GB, 0.45 GB for one of 2.1 GB).

    Parts (B: bytes; G: belief-grid cells, ⌈w/res⌉·⌈h/res⌉; S: the sensor stencil's side,
    2·⌈(range + √2·res)/res⌉ + 1 for the largest range; K ≈ π·S²/4 offsets in its disc):

    - ``belief grid``: per-grid arrays built once (cell index, nearest free cell, distance
      transform), 64 B · G;
    - ``sensor stencil``: the offsets' grids, 40 B · S²;
    - ``footprints``: visibility footprints and their build, (K + 12 · min(K, G) + 128) B · G
      (a flag per cell and offset, then at most every cell, 12 B each, in view of each cell);
    - ``beliefs``: every agent's and HQ's search grid and the sensors' range cuts,
      (32 · (agents + 1) + 8 · agents) B · G;
    - ``map``: the occupancy grid and the planner's graph, 128 B per map cell;
    - ``recording``: positions kept every step up to the cap, (256 + 16 · (agents +
      targets)) B per step (nothing when the cap is ``none``: the length is then unknown);
    - ``libraries``: the interpreter, numpy, numba and the rest, 256 MiB.

    Args:
        scenario: the scenario.
        map_shape: the map's (rows, cols) cells.
        size_m: the map's (width, height) [m].
    """
    res = scenario.belief.resolution_m
    width_m, height_m = size_m
    grid = math.ceil(height_m / res - 1e-9) * math.ceil(width_m / res - 1e-9)
    reach = scenario.agents.range_m[1] + res * math.sqrt(2.0)
    side = 2.0 * math.ceil(reach / res) + 1.0
    offsets = math.pi * side**2 / 4.0
    n, m = scenario.agents.count, scenario.targets.count
    steps = 0.0 if scenario.cap_s is None else scenario.cap_s / scenario.dt_s
    return {
        "belief grid": 64.0 * grid,
        "sensor stencil": 40.0 * side**2,
        "footprints": (offsets + 12.0 * min(offsets, grid) + 128.0) * grid,
        "beliefs": (32.0 * (n + 1) + 8.0 * n) * grid,
        "map": 128.0 * map_shape[0] * map_shape[1],
        "recording": (256.0 + 16.0 * (n + m)) * steps,
        "libraries": 256.0 * 2.0**20,
    }


_MEMORY_CAUSES = {
    "belief grid": "belief.resolution_m against the map's size",
    "sensor stencil": "agents.range_m against belief.resolution_m",
    "footprints": "agents.range_m against belief.resolution_m",
    "beliefs": "agents.count and belief.resolution_m",
    "map": "the map's size in cells",
    "recording": "cap_s / dt_s steps of agents.count + targets.count positions",
    "libraries": "the program itself",
}


def _size(nbytes: float) -> str:
    if nbytes >= 1e3 * _GIB:
        return f"{nbytes / 2.0**40:.3g} TiB"
    return f"{nbytes / _GIB:.1f} GiB" if nbytes >= _GIB else f"{nbytes / 2.0**20:.0f} MiB"


def check_belief_resolution(scenario: Scenario, map_resolution_m: float, where: str) -> None:
    """Refuse a belief grid finer than the map's cells: a belief cell is free space by the map
    cell centres it holds, so finer cells would hold none and count as obstacles.

    Raises:
        ConfigError: ``belief.resolution_m`` below ``map_resolution_m``.
    """
    b = scenario.belief.resolution_m
    if b < map_resolution_m * (1.0 - 1e-9):
        raise ConfigError(
            f"{where}: belief.resolution_m ({b:g} m) is finer than the map's cells "
            f"({map_resolution_m:g} m on {scenario.map.label}): it must be at least that"
        )


def check_memory(
    scenario: Scenario, map_shape: tuple[int, int], size_m: tuple[float, float], where: str
) -> None:
    """Refuse, before anything is allocated, a mission whose :func:`mission_memory` exceeds
    :func:`memory_budget_bytes`; the message gives the size it would need and its cause.

    Raises:
        ConfigError: over the budget (``where`` names the scenario or sweep).
    """
    parts = mission_memory(scenario, map_shape, size_m)
    need = sum(parts.values())
    budget = memory_budget_bytes()
    if need <= budget:
        return
    part = max(parts, key=parts.__getitem__)
    raise ConfigError(
        f"{where}: a mission on {scenario.map.label} ({size_m[0]:g} x {size_m[1]:g} m) with "
        f"belief.resolution_m = {scenario.belief.resolution_m:g} would need about "
        f"{_size(need)} of memory, most of it for the {part} ({_MEMORY_CAUSES[part]}); the "
        f"budget is {_size(budget)} ({MEMORY_BUDGET_ENV} sets it)"
    )


def deep_merge(base: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """Recursively merge ``changes`` into a copy of ``base``."""
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def describe_validation_error(exc: ValidationError) -> str:
    """The first problem of a pydantic error, as 'where: what'."""
    err = exc.errors()[0]
    # A key may hold any text; escape what would break the line (a newline shows as \\n).
    where = ".".join(_one_line(str(p)) for p in err["loc"])
    if err["type"] == "extra_forbidden":
        return f"unknown key '{where}'"
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    msg = " ".join(msg.split())
    return f"{where}: {msg}" if where else msg


def _one_line(text: str) -> str:
    """``text`` with its control and line-breaking characters written as escapes."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_string(text: str) -> str:
    """``text`` as a TOML basic string: JSON's escapes are TOML's, bar DEL, which TOML wants
    escaped too."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def dump_toml(data: dict[str, Any]) -> str:
    """Write a nested dict of scalars, lists and dicts as TOML (the subset scenarios use)."""

    def scalar(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int | float):
            return repr(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{key(k)} = {scalar(x)}" for k, x in v.items()) + "}"
        return _toml_string(str(v))

    def key(k: Any) -> str:
        k = str(k)
        return k if k and _BARE_KEY.fullmatch(k) else _toml_string(k)

    lines = [f"{key(k)} = {scalar(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{key(k)}]")
            lines += [f"{key(kk)} = {scalar(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"
