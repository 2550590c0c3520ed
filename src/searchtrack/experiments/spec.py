"""Sweep specifications: the typed sweep file and the paper's presets (SPEC §12).

A sweep is a grid of runs. Three kinds exist:

- ``missions`` (default): env × agents × targets × position sets × repetitions × methods, each
  run one full mission, optionally crossed with one-at-a-time *factors* (the robustness study);
- ``lstm-vs-kf``: the controlled tracking study (cases × repetitions × {LSTM, KF} arms);
- ``predictors``: offline ADE/FDE of predictors on held-out test sets (one run per test set and
  predictor).

A sweep file is TOML; unknown keys are rejected with the key and the file named. Example::

    name = "my-study"
    seed = 0                       # root of every derived seed
    envs = ["open", "city1",       # built-in names, or map files (relative to this file),
            {generator = "office", seeds = [0, 1, 2], params = {rooms = 10}}]
                                   # or generated maps: one env per seed (office-0, ...)
    agents = [2, 4]
    targets = [2, 5]
    position_sets = 3              # initial-position draws per cell, shared by methods and reps
    reps = 5                       # repetitions per position set
    methods = ["hybrid-plus", "random", {name = "swarm", envs = ["open"]},
               {name = "hybrid", label = "hybrid (cv)", params = {predictor = "cv"}}]
    reference = "hybrid-plus"      # the method the report compares every other one against

    [scenario]                     # any scenario field, applied to every run
    cap_s = 300
    reporters = {count = 2}

    [[factors]]                    # one-at-a-time variations (each level is its own variant)
    label = "p_cf"
    key = "comm.loss_prob"
    values = [0.2, 0.4, 0.6, 0.8]

Presets (:data:`PRESETS`) are sweep files written in code; ``searchtrack sweep PRESET`` runs one.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
)

from searchtrack.errors import ConfigError, UnknownNameError
from searchtrack.scenario import Scenario, deep_merge, describe_validation_error, dump_toml

if TYPE_CHECKING:
    from searchtrack.world.grid import OccupancyMap

MAP_SUFFIXES = (".map", ".yaml", ".yml", ".png", ".pgm")
"""File endings accepted as map files in ``envs``."""

GRID_KEYS = (
    "seed",
    "positions_seed",
    "map.env",
    "map.file",
    "map.generator",
    "map.generator_seed",
    "map.params",
    "agents.count",
    "targets.count",
    "method",
)
"""Scenario fields the sweep grid sets itself (an override of them is rejected)."""


def _entry(value: Any) -> Any:
    """A method given by name alone is a method entry with default parameters."""
    return {"name": value} if isinstance(value, str) else value


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


PositiveInt = Annotated[int, Field(strict=True, ge=1)]


class MethodEntry(_Spec):
    """One column of the comparison: a registered method with parameters and a label."""

    name: str
    label: str = ""  # column name in reports; default the method name
    params: dict[str, Any] = Field(default_factory=dict)
    envs: list[str] | None = None  # run only on these envs (e.g. swarm on open)

    @property
    def column(self) -> str:
        """The label reports use."""
        return self.label or self.name


class Factor(_Spec):
    """A scenario field varied one level at a time (robustness curves)."""

    label: str  # short name in reports, e.g. "p_cf"
    key: str  # dotted scenario field, e.g. "comm.loss_prob"
    values: list[float | int | bool | str] = Field(min_length=1)


class GeneratedEnvs(_Spec):
    """Generated maps in ``envs``: one env per seed, e.g.
    ``{generator = "office", seeds = [0, 1, 2], params = {rooms = 10}}`` (``params``: the
    generator's parameters, as in a scenario's ``[map]``; missing ones take their defaults).
    Each env is named as its map is (``office-0``, ...)."""

    generator: str
    seeds: list[Annotated[int, Field(strict=True, ge=0)]] = Field(min_length=1)
    params: dict[str, Any] = Field(default_factory=dict)


def _env_kind(value: Any) -> str:
    return "generated" if isinstance(value, dict | GeneratedEnvs) else "name"


EnvEntry = Annotated[
    Annotated[str, Tag("name")] | Annotated[GeneratedEnvs, Tag("generated")],
    Discriminator(_env_kind),
]
"""An ``envs`` entry: a built-in name, a map file, or generated maps."""


def _open_only() -> list[str | GeneratedEnvs]:
    return ["open"]


class MissionSweep(_Spec):
    """A grid of missions (SPEC §12 comparative, ablation, robustness, aquatic)."""

    kind: Literal["missions"] = "missions"
    name: str = "sweep"
    description: str = ""
    seed: Annotated[int, Field(strict=True, ge=0)] = 0  # root of all derived seeds
    envs: list[EnvEntry] = Field(default_factory=lambda: _open_only(), min_length=1)
    agents: list[PositiveInt] = Field(default_factory=lambda: [4], min_length=1)
    targets: list[PositiveInt] = Field(default_factory=lambda: [5], min_length=1)
    position_sets: PositiveInt = 3
    reps: PositiveInt = 10
    methods: list[Annotated[MethodEntry, BeforeValidator(_entry)]] = Field(min_length=1)
    reference: str = ""  # label of the method compared against the others; default the first
    scenario: dict[str, Any] = Field(default_factory=dict)  # override applied to every run
    factors: list[Factor] = Field(default_factory=list)
    nominal: bool = True  # with factors: also run the unperturbed scenario
    target_tracks: Literal["drift-experiment"] | None = None  # replay these recorded tracks

    @property
    def reference_label(self) -> str:
        """The reference method's label."""
        return self.reference or self.methods[0].column


class LstmVsKfSweep(_Spec):
    """The controlled tracking study: LSTM against KF prediction (SPEC §12 lstm-vs-kf)."""

    kind: Literal["lstm-vs-kf"]
    name: str = "lstm-vs-kf"
    description: str = ""
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    cases: list[str] = Field(
        default_factory=lambda: ["crossing", "overtaking", "drift"], min_length=1
    )
    reps: PositiveInt = 50


class PredictorSweep(_Spec):
    """Offline scores of predictors on held-out windows (SPEC §12 predictors)."""

    kind: Literal["predictors"]
    name: str = "predictors"
    description: str = ""
    seed: Annotated[int, Field(strict=True, ge=0)] = 0  # seed of the window subsample
    test_sets: list[str] | None = None  # default: every test set of the default plan
    predictors: list[str] | None = None  # default: per test set, the default plan's
    max_windows: Annotated[int, Field(strict=True, ge=0)] = 500  # per test set; 0: all


SweepSpec = MissionSweep | LstmVsKfSweep | PredictorSweep
KINDS: dict[str, type[BaseModel]] = {
    "missions": MissionSweep,
    "lstm-vs-kf": LstmVsKfSweep,
    "predictors": PredictorSweep,
}


# ---------------------------------------------------------------------------------- presets
_BASELINES: list[Any] = [
    "random",
    "independent",
    "central-kf",
    "exhaustive",
    {"name": "swarm", "envs": ["open"]},
]


def _undo(label: str, **params: Any) -> dict[str, Any]:
    """An ablation column: ``hybrid-plus`` with ``params`` (one change undone, or an option on)."""
    return {"name": "hybrid-plus", "label": label, "params": params}


#: The paper's grid of cells (SPEC §12): its three environments × 2/4/8 agents × 2/5/10
#: targets, three start-position sets per cell.
_PAPER_GRID: dict[str, Any] = {
    "envs": ["open", "city1", "city2"],
    "agents": [2, 4, 8],
    "targets": [2, 5, 10],
    "position_sets": 3,
}

#: Seeds of the generated maps of the ``generalisation`` preset: apart from every map seed used
#: in development (0–10) and in the tests (0–999). Four maps of each kind keep the preset
#: within about 25 minutes on two cores.
GENERALISATION_MAP_SEEDS = [1001, 1002, 1003, 1004]

PRESETS: dict[str, dict[str, Any]] = {
    "comparative": {
        "name": "comparative",
        "description": "Paper Table 2: hybrid-plus (ours) and hybrid (the paper's method) against "
        "five baselines (swarm on open only).",
        **_PAPER_GRID,
        "reps": 10,
        "methods": ["hybrid-plus", "hybrid", *_BASELINES],
        "reference": "hybrid-plus",
    },
    "unicycle": {
        "name": "unicycle",
        "description": "Issue 18: the comparative grid on open and city2 with differential-drive "
        "robots (agents.dynamics = unicycle) and a forward 120 deg sensor; one position set and "
        "5 reps, the seeds of the comparative preset's position set 0, reps 0-4 (paired).",
        "envs": ["open", "city2"],
        "agents": [2, 4, 8],
        "targets": [2, 5, 10],
        "position_sets": 1,
        "reps": 5,
        "methods": ["hybrid-plus", "hybrid", *_BASELINES],
        "reference": "hybrid-plus",
        "scenario": {"agents": {"dynamics": "unicycle"}, "sensor": {"fov_deg": 120.0}},
    },
    "ablation": {
        "name": "ablation",
        "description": "What each change of hybrid-plus is worth: it against itself with one "
        "change undone (or a mechanism it dropped put back), and the paper's hybrid.",
        **_PAPER_GRID,
        "reps": 5,
        "methods": [
            {"name": "hybrid-plus", "label": "hybrid-plus"},
            {"name": "hybrid-plus-tv", "label": "with TV"},
            *(
                _undo(label, **params)
                for label, params in (
                    ("commit 3 s", {"commit_s": 3.0}),
                    ("no TR", {"third_party": False}),
                    ("no dispatch", {"dispatch_reports": False}),
                    ("LSTM", {"predictor": "lstm"}),
                    ("J_exploit track", {"track_policy": "exploit"}),
                    ("no shortcut", {"shortcut_paths": False}),
                    ("with target filter", {"target_filter": True}),
                    ("with lead speed cap", {"lead_speed_cap": True}),
                    ("lead 1 s", {"lead_max_s": 1.0}),
                    ("no lead", {"lead_max_s": 0.0}),
                    ("refute at centre", {"refute_mass": 0.0}),
                    ("lost at 300 m2", {"lost_trace_m2": 300.0}),
                    ("confirm by sighting", {"confirm_by_track": False}),
                    ("confirm all in gate", {"confirm_nearest": False}),
                    ("any track corroborates", {"corroborate_sharp": False}),
                    ("refute first", {"confirm_first": False}),
                    # Item 9 as one mechanism: its three rules undone together.
                    (
                        "weak evidence explains away",
                        {
                            "confirm_nearest": False,
                            "corroborate_sharp": False,
                            "confirm_first": False,
                        },
                    ),
                )
            ),
            {"name": "hybrid", "label": "hybrid"},
        ],
        "reference": "hybrid-plus",
    },
    "ablation-paper": {
        "name": "ablation-paper",
        "description": "Paper Table 3: hybrid against its ablations (columns as in the paper).",
        **_PAPER_GRID,
        "reps": 5,
        "methods": [
            {"name": "hybrid", "label": "hybrid"},
            {"name": "hybrid-no-tv", "label": "TR, LSTM"},
            {"name": "hybrid-lstm-only", "label": "LSTM"},
            {"name": "hybrid-no-tr", "label": "TV, LSTM"},
            {"name": "hybrid-no-lstm", "label": "TR, TV"},
        ],
    },
    "generalisation": {
        "name": "generalisation",
        "description": "Maps of other kinds than the paper's (rooms, a warehouse, two game "
        "levels, and four generated maps of each kind: office, warehouse, city, cave): "
        "hybrid-plus and hybrid against the baselines.",
        "envs": [
            "room",
            "warehouse",
            "den520d",
            "chantry",
            *(
                {"generator": kind, "seeds": GENERALISATION_MAP_SEEDS}
                for kind in ("office", "warehouse", "city", "cave")
            ),
        ],
        "agents": [4, 8],
        "targets": [5, 10],
        "position_sets": 3,
        "reps": 2,
        "methods": [
            "hybrid-plus",
            "hybrid",
            "random",
            "independent",
            "central-kf",
            "exhaustive",
        ],
        "reference": "hybrid-plus",
        "seed": 20261215,
    },
    "robustness": {
        "name": "robustness",
        "description": "Paper §5.4: hybrid under message loss, report loss and false positives; "
        "beyond the paper: a range-limited radio, one agent breaking down at 60 s, and agents "
        "whose outgoing messages fail half the time.",
        "envs": ["open"],
        "agents": [2, 4, 8],
        "targets": [10],
        "position_sets": 1,
        "reps": 10,
        "methods": ["hybrid"],
        "factors": [
            {"label": "p_cf", "key": "comm.loss_prob", "values": [0.2, 0.4, 0.6, 0.8]},
            {"label": "p_ef", "key": "reporters.loss_prob", "values": [0.2, 0.4, 0.6, 0.8]},
            {
                "label": "beta",
                "key": "sensor.false_positive_prob",
                "values": [0.01, 0.02, 0.03, 0.04, 0.05],
            },
            {"label": "radio", "key": "comm.model", "values": ["range"]},
            {"label": "breakdown", "key": "faults.broken_agents", "values": [1]},
            {"label": "lossy", "key": "faults.lossy_agents", "values": [1, 2]},
        ],
    },
    "aquatic": {
        "name": "aquatic",
        "description": "Paper Table 9: targets replay OpenDrift Leeway drift on the open area; "
        "hybrid uses the drift LSTM.",
        "envs": ["open"],
        "agents": [2, 4, 8],
        "targets": [2, 5, 10],
        "position_sets": 2,
        "reps": 5,
        "methods": [{"name": "hybrid", "params": {"predictor": "lstm-drift"}}, *_BASELINES],
        "target_tracks": "drift-experiment",
    },
    "lstm-vs-kf": {
        "kind": "lstm-vs-kf",
        "name": "lstm-vs-kf",
        "description": "Paper Table 8: tracking time with LSTM vs KF prediction.",
        "cases": ["crossing", "overtaking", "drift"],
        "reps": 50,
    },
    "predictors": {
        "kind": "predictors",
        "name": "predictors",
        "description": "Paper Table 4: ADE/FDE of the LSTMs, CV and five GP kernels.",
        "max_windows": 500,
    },
    "smoke": {
        "name": "smoke",
        "description": "A handful of short missions, for CI.",
        "envs": ["open"],
        "agents": [2],
        "targets": [1, 2],
        "position_sets": 1,
        "reps": 2,
        "methods": ["hybrid-plus", "hybrid", "random", "nearest-frontier"],
        "scenario": {"cap_s": 60.0},
    },
}
"""Name → sweep file contents of every preset."""


# ---------------------------------------------------------------------------------- loading
def load_sweep(source: str | Path, reps: int | None = None) -> SweepSpec:
    """The sweep of a preset name or a TOML file, validated (``reps`` overrides the file's).

    Raises:
        UnknownNameError: neither a preset nor an existing ``.toml`` file.
        ConfigError: the file is malformed (the message names the file and the key).
    """
    text = str(source)
    path = Path(text)
    if text in PRESETS and not path.is_file():
        return build_sweep(PRESETS[text], f"preset {text}", None, reps)
    if path.suffix == ".toml" or path.is_file():
        from searchtrack.files import read_text

        try:
            data = tomllib.loads(read_text(path, "sweep file"))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from None
        return build_sweep(data, str(path), path.parent, reps)
    raise UnknownNameError("preset", text, list(PRESETS))


def build_sweep(
    data: dict[str, Any], source: str, base_dir: Path | None = None, reps: int | None = None
) -> SweepSpec:
    """Validate sweep-file contents; relative paths resolve against ``base_dir``."""
    kind = data.get("kind", "missions")
    if kind not in KINDS:
        raise ConfigError(f"{source}: kind: unknown sweep kind {kind!r}; known: {', '.join(KINDS)}")
    if reps is not None:
        if kind == "predictors":
            raise ConfigError("--reps does not apply to a predictors sweep")
        if reps < 1:
            raise ConfigError(f"--reps must be at least 1, got {reps}")
        data = {**data, "reps": reps}
    try:
        spec = KINDS[kind].model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{source}: {_describe(exc)}") from None
    if isinstance(spec, MissionSweep):
        return _check_missions(spec, source, base_dir)
    if isinstance(spec, LstmVsKfSweep):
        return _check_lstm_vs_kf(spec, source)
    assert isinstance(spec, PredictorSweep)
    return _check_predictors(spec, source)


def sweep_toml(spec: SweepSpec) -> str:
    """The sweep as TOML text, loadable again by :func:`load_sweep` (written beside results)."""
    return dump_toml(spec.model_dump(mode="json", exclude_none=True))


def _flat_keys(data: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k, v in data.items():
        key = f"{prefix}{k}"
        out.append(key)
        if isinstance(v, dict):
            out += _flat_keys(v, key + ".")
    return out


def nested(key: str, value: Any) -> dict[str, Any]:
    """``"a.b", v`` → ``{"a": {"b": v}}``."""
    out: dict[str, Any] = {}
    node = out
    parts = key.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


def _resolve(path: str, base_dir: Path | None) -> str:
    p = Path(path).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    return str(p.resolve())


def env_is_file(env: str | GeneratedEnvs) -> bool:
    """Whether an ``envs`` entry names a map file rather than a built-in environment."""
    return isinstance(env, str) and Path(env).suffix.lower() in MAP_SUFFIXES


def env_label(env: str | GeneratedEnvs) -> str:
    """The name an env goes by in results: the built-in name, the map file's stem, or a
    generated map's label (``office-7``; of its first seed, for an entry not yet expanded)."""
    if isinstance(env, GeneratedEnvs):
        from searchtrack.world.generators import generated_label

        return generated_label(env.generator, env.seeds[0], env.params)
    return Path(env).stem if env_is_file(env) else env


def env_map_change(env: str | GeneratedEnvs) -> dict[str, Any]:
    """The scenario's ``map`` section for an (expanded) ``envs`` entry."""
    none = {"env": None, "file": None, "generator": None, "generator_seed": None, "params": None}
    if isinstance(env, GeneratedEnvs):
        return {
            **none,
            "generator": env.generator,
            "generator_seed": env.seeds[0],
            "params": env.params,
        }
    if env_is_file(env):
        return {**none, "file": env}
    return {**none, "env": env}


def env_map(env: str | GeneratedEnvs, resolution_m: float | None = None) -> OccupancyMap:
    """The map of an (expanded) ``envs`` entry (``resolution_m``: for map files)."""
    from searchtrack.world.builtin import load_env
    from searchtrack.world.generators import generated_map
    from searchtrack.world.loaders import load_map

    if isinstance(env, GeneratedEnvs):
        return generated_map(env.generator, env.seeds[0], env.params)
    if env_is_file(env):
        return load_map(env, resolution_m)
    return load_env(env)


def env_kind(env: str | GeneratedEnvs) -> str | None:
    """The generator of a generated env (its kind in reports), else None."""
    return env.generator if isinstance(env, GeneratedEnvs) else None


def _check_missions(spec: MissionSweep, source: str, base_dir: Path | None) -> MissionSweep:
    from searchtrack.methods.base import _REGISTRY, method_names
    from searchtrack.world.builtin import BUILTIN_ENVS

    # Envs: built-in names, map files, or generated maps (one env per seed).
    envs: list[str | GeneratedEnvs] = []
    for i, env in enumerate(spec.envs):
        if isinstance(env, GeneratedEnvs):
            envs += _expand_generated(env, f"{source}: envs.{i}")
        elif env_is_file(env):
            resolved = _resolve(env, base_dir)
            if not Path(resolved).is_file():
                raise ConfigError(f"{source}: envs: no such map file {env!r}")
            envs.append(resolved)
        elif env in BUILTIN_ENVS:
            envs.append(env)
        else:
            raise ConfigError(
                f"{source}: envs: unknown environment {env!r}; known: "
                f"{', '.join(sorted(BUILTIN_ENVS))} "
                f"(or a map file ending {', '.join(MAP_SUFFIXES)}, or generated maps "
                "{generator = ..., seeds = [...]})"
            )
    labels = [env_label(e) for e in envs]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"{source}: envs: two envs share the name {_dup(labels)!r}")
    for key, values in (("agents", spec.agents), ("targets", spec.targets)):
        if len(set(values)) != len(values):
            raise ConfigError(f"{source}: {key}: {_dup(values)} is listed twice")

    # Methods: registered names, valid parameters, unique labels.
    known = method_names()
    seen: dict[str, str] = {}
    configs: set[str] = set()
    entries = []
    for i, m in enumerate(spec.methods):
        where = f"{source}: methods.{i}"
        if m.name not in known:
            raise ConfigError(f"{where}: unknown method {m.name!r}; known: {', '.join(known)}")
        try:
            _REGISTRY[m.name].Params.model_validate(m.params)
        except ValidationError as exc:
            raise ConfigError(
                f"{where}: method {m.name} params: {describe_validation_error(exc)}"
            ) from None
        if m.column in seen:
            raise ConfigError(f"{where}: label {m.column!r} is used twice")
        seen[m.column] = m.name
        config = repr((m.name, sorted(m.params.items())))
        if config in configs:
            raise ConfigError(f"{where}: method {m.name} with these params is listed twice")
        configs.add(config)
        if m.envs is not None:
            for env in m.envs:
                if env not in labels:
                    raise ConfigError(
                        f"{where}: envs: {env!r} is not one of the sweep's envs "
                        f"({', '.join(labels)})"
                    )
        entries.append(m)
    if spec.reference and spec.reference not in seen:
        raise ConfigError(
            f"{source}: reference: {spec.reference!r} is not a method label; "
            f"known: {', '.join(seen)}"
        )

    # Scenario override: validated as a scenario; grid-owned fields are refused.
    override = dict(spec.scenario)
    flat = _flat_keys(override)
    for key in GRID_KEYS:
        if key in flat:
            hint = {
                "agents.count": " (use agents = [...])",
                "targets.count": " (use targets = [...])",
                "map.env": " (use envs = [...])",
                "map.file": " (list the map file in envs)",
                "method": " (use methods = [...])",
                "seed": " (seeds are derived from the sweep's seed)",
                "positions_seed": " (position sets are derived from the sweep's seed)",
            }[key]
            raise ConfigError(f"{source}: scenario.{key} is set by the sweep grid{hint}")
    targets = override.get("targets")
    if isinstance(targets, dict) and isinstance(targets.get("replay_file"), str):
        override = deep_merge(
            override, {"targets": {"replay_file": _resolve(targets["replay_file"], base_dir)}}
        )
    if spec.target_tracks is not None and isinstance(targets, dict) and "replay_file" in targets:
        raise ConfigError(f"{source}: give target_tracks or scenario.targets.replay_file, not both")
    probe_changes = {"targets": {"motion": "replay", "replay_file": "tracks.npz"}}
    probe_base = deep_merge(override, probe_changes) if spec.target_tracks else override
    base = Scenario.build(probe_base, f"{source}: scenario")

    # Factors: each level must make a valid scenario.
    factor_labels = set()
    levels = [base]
    for i, f in enumerate(spec.factors):
        where = f"{source}: factors.{i}"
        if f.label in factor_labels or f.label == "nominal":
            raise ConfigError(f"{where}: label {f.label!r} is used twice or reserved")
        factor_labels.add(f.label)
        if any(f.key == k or f.key.startswith(k + ".") for k in GRID_KEYS):
            raise ConfigError(f"{where}: key {f.key!r} is set by the sweep grid")
        for value in f.values:
            try:
                levels.append(base.replace(**nested(f.key, value)))
            except ConfigError as exc:
                raise ConfigError(f"{where}: {f.key} = {value!r}: {_strip_source(exc)}") from None
        if len(set(map(repr, f.values))) != len(f.values):
            raise ConfigError(f"{where}: values: a level is listed twice")

    _check_envs(envs, levels, max(spec.agents), max(spec.targets), source)
    return spec.model_copy(update={"envs": envs, "methods": entries, "scenario": override})


def _expand_generated(entry: GeneratedEnvs, where: str) -> list[GeneratedEnvs]:
    """One entry per seed, with the generator's parameters validated and completed."""
    from searchtrack.errors import SearchtrackError
    from searchtrack.world.generators import generator_params

    try:
        params = generator_params(entry.generator, entry.params, where="params")
    except SearchtrackError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if len(set(entry.seeds)) != len(entry.seeds):
        raise ConfigError(f"{where}: seeds: {_dup(entry.seeds)} is listed twice")
    return [GeneratedEnvs(generator=entry.generator, seeds=[s], params=params) for s in entry.seeds]


def _check_envs(
    envs: list[str | GeneratedEnvs],
    levels: list[Scenario],
    agents: int,
    targets: int,
    source: str,
) -> None:
    """Load (or generate) every env's map (a malformed map file fails here, not in each of its
    runs) and check the largest team of every variant against the memory budget."""
    from searchtrack.errors import MapError
    from searchtrack.scenario import check_belief_resolution, check_memory

    for env in envs:
        try:
            grid_map = env_map(env, levels[0].map.resolution_m)
        except MapError as exc:
            raise MapError(f"{source}: envs: {exc}") from None
        except ConfigError as exc:
            raise ConfigError(f"{source}: envs: {env_label(env)}: {exc}") from None
        map_change = env_map_change(env)
        where = f"{source}: envs: {env if isinstance(env, str) else env_label(env)}"
        for sc in levels:
            try:
                largest = sc.replace(
                    map=map_change, agents={"count": agents}, targets={"count": targets}
                )
            except ConfigError as exc:
                raise ConfigError(f"{where}: {_strip_source(exc)}") from None
            check_memory(largest, grid_map.shape, grid_map.size_m, where)
            check_belief_resolution(largest, grid_map.resolution_m, where)


def _check_lstm_vs_kf(spec: LstmVsKfSweep, source: str) -> LstmVsKfSweep:
    from searchtrack.experiments.lstm_vs_kf import CASES

    for case in spec.cases:
        if case not in CASES:
            raise ConfigError(f"{source}: cases: unknown case {case!r}; known: {', '.join(CASES)}")
    if len(set(spec.cases)) != len(spec.cases):
        raise ConfigError(f"{source}: cases: {_dup(spec.cases)!r} is listed twice")
    return spec


def _check_predictors(spec: PredictorSweep, source: str) -> PredictorSweep:
    from searchtrack.prediction.datasets import DATASETS
    from searchtrack.prediction.registry import PREDICTORS

    for name in spec.test_sets or []:
        if name not in DATASETS:
            raise ConfigError(
                f"{source}: test_sets: unknown test set {name!r}; known: {', '.join(DATASETS)}"
            )
    for name in spec.predictors or []:
        if name not in PREDICTORS:
            raise ConfigError(
                f"{source}: predictors: unknown predictor {name!r}; known: {', '.join(PREDICTORS)}"
            )
    return spec


def _describe(exc: ValidationError) -> str:
    """The most telling problem first: an unknown key (a typo) explains a missing one."""
    errors = exc.errors()
    first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    # An envs entry's union tag ('name', 'generated') is not a key of the file.
    loc = [
        p
        for i, p in enumerate(first["loc"])
        if not (p in ("name", "generated") and i and isinstance(first["loc"][i - 1], int))
    ]
    where = ".".join(str(p) for p in loc)
    if first["type"] == "extra_forbidden":
        return f"unknown key '{where}'"
    msg = first["msg"].removeprefix("Value error, ")
    return f"{where}: {msg}" if where else msg


def _strip_source(exc: ConfigError) -> str:
    msg = str(exc)
    return msg.split(": ", 1)[1] if ": " in msg else msg


def _dup(values: list[Any]) -> Any:
    seen = set()
    for v in values:
        if v in seen:
            return v
        seen.add(v)
    return None


def comparable(spec: SweepSpec) -> dict[str, Any]:
    """What must match for two invocations to share one results folder (all but ``reps``)."""
    data = spec.model_dump(mode="json")
    data.pop("reps", None)
    data.pop("description", None)
    return data
