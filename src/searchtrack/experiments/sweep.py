"""Sweeps: expanding a spec into runs, seeding them, and running what is not yet stored.

Seeding (common random numbers, SPEC §11). From the sweep's root ``seed`` and a cell
``c = (env, agents, targets)``:

- position set ``k`` has ``positions_seed = H(seed, "positions", c, k)``: every method, every
  repetition and every factor level of the cell starts from the same agent and target positions;
- repetition ``r`` of position set ``k`` has ``seed = H(seed, "run", c, k, r)``, shared by every
  method and factor level: team parameters, target motion, sensing, reports and message losses
  are the same draws, so methods can be compared pair by pair (paired t-tests).

``H`` is SHA-256 of the parts, cut to 32 bits. A run's *key* is SHA-256 of its full
configuration (the scenario as TOML, with files named by the hash of their contents and a
generated map also by the hash of its grid, which includes the method and both seeds), so the
same run has the same key in any folder and any sweep; the store skips keys it already holds.
"""

from __future__ import annotations

import hashlib
import json
import math
import statistics
import sys
import time
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from searchtrack.errors import ConfigError, SearchtrackError
from searchtrack.experiments.executors import check_backend
from searchtrack.experiments.spec import (
    LstmVsKfSweep,
    MissionSweep,
    PredictorSweep,
    SweepSpec,
    comparable,
    env_kind,
    env_label,
    env_map,
    env_map_change,
    nested,
    sweep_toml,
)
from searchtrack.files import check_output_dir
from searchtrack.interrupts import signal_name, sigterm_as_interrupt
from searchtrack.scenario import Scenario, deep_merge

if TYPE_CHECKING:
    from rich.progress import Progress

TARGET_TASK_S = 1.0
"""Chunks of short runs are grouped to take at least about this long [s]."""
MAX_CHUNK = 64
"""Upper bound on runs per chunk (a SIGKILL loses at most the chunks in flight)."""
RUN_TIMEOUT_S = 900.0
"""Default wall-clock limit of one run [s]: a run past it is stored as failed (a sweep's runs
take a few seconds each, so only a stuck run reaches it)."""
INPUTS_DIR = "inputs"
"""Sub-folder of the output folder for files the runs read (replayed tracks)."""

FILTER_KEYS = (
    "env",
    "agents",
    "targets",
    "position_set",
    "rep",
    "method",
    "factor",
    "level",
    "case",
    "arm",
    "test_set",
    "predictor",
    "map_kind",
)
"""Labels ``--filter`` can select on."""


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its key, what it is (labels) and what the worker needs (payload)."""

    key: str
    kind: str
    labels: dict[str, Any]
    payload: dict[str, Any]

    def task(self, wall_limit_s: float | None = None) -> dict[str, Any]:
        """The dict shipped to a worker (``wall_limit_s``: stop the run after this long)."""
        return {
            "key": self.key,
            "kind": self.kind,
            "payload": self.payload,
            "wall_limit_s": wall_limit_s,
        }


def derive_seed(*parts: Any) -> int:
    """A 32-bit seed from the parts (SHA-256 of their JSON form)."""
    text = json.dumps([p if isinstance(p, int | str) else str(p) for p in parts])
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "big")


def _digest_file(path: str, cache: dict[str, str]) -> str:
    if path not in cache:
        try:
            cache[path] = "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return cache[path]


def run_key(kind: str, config: dict[str, Any]) -> str:
    """Hash of a run's full configuration (hex, 128 bits)."""
    text = json.dumps({"kind": kind, **config}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _scenario_key(scenario: Scenario, digests: dict[str, str]) -> str:
    data = scenario.model_dump(mode="json", exclude_none=True)
    # Files are named by their contents, not their path: the same run in another folder, or
    # on another machine, has the same key.
    if scenario.map.file is not None:
        data["map"]["file"] = _digest_file(str(scenario.map.file), digests)
    if scenario.targets.replay_file is not None:
        data["targets"]["replay_file"] = _digest_file(str(scenario.targets.replay_file), digests)
    if scenario.map.generator is not None:
        # A generated map is named by its recipe and by its grid: should the generator's code
        # change what a seed makes, the runs on the old grid no longer count.
        from searchtrack.sim.world import scenario_map

        data["map"]["grid"] = scenario_map(scenario).fingerprint()
    return run_key("missions", {"scenario": data})


# ---------------------------------------------------------------------------------- inputs
def write_drift_tracks(path: Path) -> Path:
    """Write the held-out drift tracks (the ``experiment`` part) as replay ``.npz`` of (T, 3)
    ``t, x, y`` arrays at 0.2 s; kept if already there with the same contents."""
    import io

    import numpy as np

    from searchtrack.prediction.base import DT_S
    from searchtrack.prediction.drift_data import load_drift_tracks

    arrays = {}
    for i, xy in enumerate(load_drift_tracks("experiment")):
        t = np.arange(len(xy)) * DT_S
        arrays[f"track_{i:02d}"] = np.column_stack([t, xy]).astype(float)
    buf = io.BytesIO()
    # No allow_pickle keyword: numpy 1.26's savez has none and would store it as an array.
    # (mypy takes a ** key for that keyword; none of these names is one.)
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    data = buf.getvalue()
    if not (path.is_file() and path.read_bytes() == data):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(data)
        tmp.replace(path)
    return path


def _prepare_inputs(spec: MissionSweep, inputs_dir: Path | None) -> dict[str, Any]:
    """Scenario changes for files the sweep generates (aquatic: the replayed drift tracks)."""
    if spec.target_tracks is None:
        return {}
    if inputs_dir is None:
        raise ConfigError("this sweep writes its replay tracks into the output folder; give --out")
    path = write_drift_tracks(inputs_dir / "drift_experiment.npz")
    return {"targets": {"motion": "replay", "replay_file": str(path)}}


# ---------------------------------------------------------------------------------- expansion
def expand(spec: SweepSpec, inputs_dir: Path | None = None) -> list[Run]:
    """Every run of ``spec``, in a fixed order (envs, cells, position sets, reps, variants,
    methods); the same spec always gives the same runs, keys and seeds."""
    if isinstance(spec, MissionSweep):
        return _expand_missions(spec, inputs_dir)
    if isinstance(spec, LstmVsKfSweep):
        return _expand_lstm_vs_kf(spec)
    return _expand_predictors(spec)


def variants(spec: MissionSweep) -> list[tuple[str, Any, dict[str, Any]]]:
    """``(factor, level, scenario change)`` of each variant: the nominal one and each level."""
    if not spec.factors:
        return [("", None, {})]
    out: list[tuple[str, Any, dict[str, Any]]] = []
    if spec.nominal:
        out.append(("nominal", None, {}))
    for f in spec.factors:
        out += [(f.label, v, nested(f.key, v)) for v in f.values]
    return out


def _expand_missions(spec: MissionSweep, inputs_dir: Path | None) -> list[Run]:
    base_data = deep_merge(spec.scenario, _prepare_inputs(spec, inputs_dir))
    base = Scenario.build(base_data, "sweep scenario")
    digests: dict[str, str] = {}
    runs = []
    for env in spec.envs:
        label = env_label(env)
        map_change = env_map_change(env)
        # Which map ran, whatever it is called: the hash of its grid (and a generated map's kind).
        map_labels: dict[str, Any] = {
            "map_fingerprint": env_map(env, base.map.resolution_m).fingerprint()
        }
        if env_kind(env) is not None:
            map_labels["map_kind"] = env_kind(env)
        methods = [m for m in spec.methods if m.envs is None or label in m.envs]
        for n_agents in spec.agents:
            for n_targets in spec.targets:
                cell = (label, n_agents, n_targets)
                cell_sc = base.replace(
                    map=map_change, agents={"count": n_agents}, targets={"count": n_targets}
                )
                for k in range(spec.position_sets):
                    pos_seed = derive_seed(spec.seed, "positions", *cell, k)
                    for r in range(spec.reps):
                        seed = derive_seed(spec.seed, "run", *cell, k, r)
                        rep_sc = cell_sc.replace(seed=seed, positions_seed=pos_seed)
                        for factor, level, change in variants(spec):
                            var_sc = rep_sc.replace(**change) if change else rep_sc
                            for m in methods:
                                sc = var_sc.replace(method={"name": m.name, "params": m.params})
                                labels = {
                                    "env": label,
                                    "agents": n_agents,
                                    "targets": n_targets,
                                    "position_set": k,
                                    "rep": r,
                                    "method": m.column,
                                    "method_name": m.name,
                                    "seed": seed,
                                    "positions_seed": pos_seed,
                                    **map_labels,
                                }
                                if factor:
                                    labels["factor"] = factor
                                    labels["level"] = level
                                runs.append(
                                    Run(
                                        _scenario_key(sc, digests),
                                        "missions",
                                        labels,
                                        {"scenario": sc.to_toml()},
                                    )
                                )
    _refuse_twins(runs)
    return runs


def _refuse_twins(runs: list[Run]) -> None:
    """Two runs of one sweep with the same scenario would share a key, and the store would
    keep one of them: a factor level equal to the nominal value, or two method columns with
    the same name and parameters. Refuse the sweep, naming both."""

    def name(labels: dict[str, Any]) -> str:
        what = f"method {labels['method']!r}"
        if labels.get("level") is not None:
            return f"{what}, {labels['factor']} = {labels['level']!r}"
        return f"{what}, nominal"

    seen: dict[str, dict[str, Any]] = {}
    for run in runs:
        other = seen.setdefault(run.key, run.labels)
        if other is not run.labels:
            raise ConfigError(
                f"two runs of the sweep are the same mission ({name(other)}; {name(run.labels)}):"
                " a factor level that equals the nominal value, or two method columns alike"
            )


def _expand_lstm_vs_kf(spec: LstmVsKfSweep) -> list[Run]:
    runs = []
    for case in spec.cases:
        lstm = "lstm-drift" if case == "drift" else "lstm"
        for r in range(spec.reps):
            seed = derive_seed(spec.seed, "lstm-vs-kf", case, r)
            for arm, predictor in (("lstm", lstm), ("kf", "cv")):
                payload = {"case": case, "arm": arm, "predictor": predictor, "seed": seed}
                labels = {"case": case, "rep": r, "arm": arm, "predictor": predictor, "seed": seed}
                runs.append(Run(run_key("lstm-vs-kf", payload), "lstm-vs-kf", labels, payload))
    return runs


def _expand_predictors(spec: PredictorSweep) -> list[Run]:
    from searchtrack.prediction.evaluation import DEFAULT_PLAN

    sets = spec.test_sets or list(DEFAULT_PLAN)
    runs = []
    for index, test_set in enumerate(sets):
        names = spec.predictors or DEFAULT_PLAN.get(test_set, ("cv",))
        for name in names:
            payload = {
                "test_set": test_set,
                "predictor": name,
                "max_windows": spec.max_windows,
                "seed": spec.seed,
                "index": index,
            }
            labels = {"test_set": test_set, "predictor": name}
            runs.append(Run(run_key("predictors", payload), "predictors", labels, payload))
    return runs


# ---------------------------------------------------------------------------------- filters
def parse_filters(items: Iterable[str]) -> list[tuple[str, bool, set[str]]]:
    """``KEY=V1,V2`` (keep runs whose KEY is one of the values) or ``KEY!=V1,V2`` (drop them).

    Several filters all apply (and); values within one filter are alternatives (or).
    """
    out = []
    for item in items:
        negate = "!=" in item
        sep = "!=" if negate else "="
        if sep not in item:
            raise ConfigError(f"--filter expects KEY=VALUE[,VALUE...] or KEY!=VALUE, got {item!r}")
        key, raw = item.split(sep, 1)
        key = key.strip()
        if key not in FILTER_KEYS:
            raise ConfigError(
                f"--filter {item!r}: unknown key {key!r}; known: {', '.join(FILTER_KEYS)}"
            )
        values = {v.strip() for v in raw.split(",") if v.strip()}
        if not values:
            raise ConfigError(f"--filter {item!r}: no value given")
        out.append((key, negate, values))
    return out


def _by_value(text: str) -> tuple[int, float, str]:
    """Sort key of label values: numbers by value, then names alphabetically."""
    try:
        return (0, float(text), text)
    except ValueError:
        return (1, 0.0, text)


def select_checked(runs: list[Run], filters: list[tuple[str, bool, set[str]]]) -> list[Run]:
    """The runs every filter keeps; a filter value no run of the sweep has (a typo, say) and
    filters that together keep nothing are errors that say so."""
    for key, negate, values in filters:
        present = {str(v) for r in runs if (v := r.labels.get(key)) is not None}
        absent = sorted(values - present, key=_by_value)
        if absent:
            given = f"{key}{'!=' if negate else '='}{','.join(sorted(values, key=_by_value))}"
            why = (
                f"no run has {key} {', '.join(absent)} (its {key} values: "
                f"{', '.join(sorted(present, key=_by_value))})"
                if present
                else f"its runs have no {key}"
            )
            raise ConfigError(f"--filter {given} matches no run of this sweep: {why}")
    kept = select(runs, filters)
    if not kept:
        raise ConfigError(
            "the --filter options select no run of this sweep (each matches some runs, but no "
            "run matches them all)"
        )
    return kept


def select(runs: list[Run], filters: list[tuple[str, bool, set[str]]]) -> list[Run]:
    """The runs every filter keeps."""

    def keep(run: Run) -> bool:
        for key, negate, values in filters:
            value = run.labels.get(key)
            hit = (str(value) if value is not None else "") in values
            if hit == negate:
                return False
        return True

    return [r for r in runs if keep(r)]


# ---------------------------------------------------------------------------------- running
@dataclass
class SweepSummary:
    """What one invocation did."""

    out: Path
    name: str
    total: int  # runs of the (filtered) sweep
    already: int  # of those, stored before this invocation
    ran: int  # run now
    failed: int  # of those run now, failed
    wall_time_s: float
    backend: str
    cpu_time_s: float = 0.0  # CPU time of the runs done now, summed over workers
    errors: list[str] = field(default_factory=list)  # first few failure messages

    def line(self) -> str:
        """One-line summary."""
        if not self.ran:
            return (
                f"{self.name}: nothing to run; {self.already} of {self.total} runs already "
                f"stored in {self.out}"
            )
        rate = (
            f", {self.wall_time_s / self.ran:.2f} s per run "
            f"({self.cpu_time_s / self.ran:.2f} s CPU per run)"
        )
        return (
            f"{self.name}: {self.ran} runs in {self.wall_time_s:.1f} s on {self.backend}{rate}; "
            f"{self.failed} failed; {self.already} already stored; "
            f"{self.already + self.ran} of {self.total} done -> {self.out}"
        )


def chunk_size(estimate_s: float | None, remaining: int, slots: int) -> int:
    """Runs per chunk: enough to take :data:`TARGET_TASK_S`, few enough to keep every slot busy
    to the end."""
    if estimate_s is None:
        return 1
    size = math.ceil(TARGET_TASK_S / max(estimate_s, 1e-3))
    size = min(size, MAX_CHUNK, max(1, math.ceil(remaining / (2 * slots))))
    return max(1, size)


@cache
def _version() -> str:
    """The package version, with the git revision when running from a work tree
    (``0.1.0+g706a8dd``, ``.dirty`` with uncommitted changes): results depend on the code."""
    import subprocess

    from searchtrack import __version__

    here = Path(__file__).resolve().parent.parent  # the searchtrack package
    try:
        rev = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no", "--", "."],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return __version__
    if not rev:
        return __version__
    return f"{__version__}+g{rev}{'.dirty' if dirty else ''}"


class _Lock:
    """An exclusive lock on the output folder (released by the kernel if we die)."""

    def __init__(self, out: Path) -> None:
        import fcntl
        import os

        self.file = open(out / ".sweep.lock", "a+")
        try:
            fcntl.flock(self.file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.file.seek(0)
            pid = self.file.read().strip() or "?"
            self.file.close()
            raise ConfigError(f"{out} is in use by another sweep (pid {pid})") from None
        self.file.seek(0)
        self.file.truncate()
        self.file.write(str(os.getpid()))
        self.file.flush()

    def release(self) -> None:
        self.file.close()


def _write_beside(out: Path, spec: SweepSpec, store, argv: list[str] | None) -> None:
    """Write the sweep's configuration and version beside the results (files and DB)."""
    import platform

    text = sweep_toml(spec)
    spec_json = check_same_sweep(out, spec, store)
    version = _version()
    old_version = store.get_meta("version")
    versions = sorted({version, *(old_version or version).split(",")})
    store.set_meta("spec_json", spec_json)
    store.set_meta("sweep_toml", text)
    store.set_meta("version", ",".join(versions))
    store.set_meta("name", spec.name)
    store.set_meta("kind", spec.kind)
    if isinstance(spec, MissionSweep):
        store.set_meta("reference", spec.reference_label)
        store.set_meta("methods", json.dumps([m.column for m in spec.methods]))
        store.set_meta("envs", json.dumps([env_label(e) for e in spec.envs]))
        store.set_meta("factors", json.dumps(_factor_meta(spec)))
    (out / "sweep.toml").write_text(text)
    meta = {
        "name": spec.name,
        "kind": spec.kind,
        "searchtrack_version": version,
        "versions_in_store": versions,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "argv": argv,
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")


def check_same_sweep(out: Path, spec: SweepSpec, store) -> str:
    """The sweep's comparable configuration (JSON); refused when ``store`` holds results of
    another one."""
    spec_json = json.dumps(comparable(spec), sort_keys=True)
    stored = store.get_meta("spec_json")
    if stored is not None and stored != spec_json:
        raise ConfigError(
            f"{out} holds results of a different sweep configuration "
            f"(see {out / 'sweep.toml'}); use another --out, or the same configuration "
            "(only --reps and --filter may change)"
        )
    return spec_json


def _factor_meta(spec: MissionSweep) -> list[dict[str, Any]]:
    """Each factor with the value the nominal scenario has (the curve's reference point)."""
    base = Scenario.build(spec.scenario, "sweep scenario").model_dump(mode="json")
    out = []
    for f in spec.factors:
        node: Any = base
        for part in f.key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        out.append({"label": f.label, "key": f.key, "values": f.values, "nominal": node})
    return out


def preflight(spec: SweepSpec, runs: list[Run]) -> None:
    """Fail fast, before any run, on what would make every run of a method fail: predictors
    whose weights cannot be loaded."""
    from searchtrack.methods.base import _REGISTRY, method_names
    from searchtrack.prediction.registry import load_predictor

    names: set[str] = set()
    if isinstance(spec, MissionSweep):
        method_names()
        used = {r.labels["method"] for r in runs}
        for m in spec.methods:
            if m.column not in used:
                continue
            params = _REGISTRY[m.name].Params.model_validate(m.params)
            predictor = getattr(params, "predictor", None)
            if isinstance(predictor, str):
                names.add(predictor)
    elif isinstance(spec, LstmVsKfSweep):
        names = {r.labels["predictor"] for r in runs}
    for name in sorted(names):
        try:
            load_predictor(name)
        except (OSError, ValueError, KeyError, SearchtrackError) as exc:
            raise ConfigError(f"predictor {name!r} cannot be loaded: {exc}") from None


def check_options(
    out: str | Path,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    run_timeout_s: float | None = RUN_TIMEOUT_S,
) -> Path:
    """Reject impossible options before anything runs or is written (a dry run makes the same
    checks as a real run); returns the output folder.

    Raises:
        ConfigError: an unknown backend, fewer than one worker, a timeout that is not
            positive, or an output folder that is a file or cannot be written.
    """
    check_backend(backend, workers, ray_address)
    if run_timeout_s is not None and not run_timeout_s > 0:
        raise ConfigError(f"the run timeout must be positive, got {run_timeout_s:g} s")
    return check_output_dir(out, "--out")


@dataclass(frozen=True)
class SweepPlan:
    """What an invocation would do, as a dry run reports it."""

    name: str
    total: int  # runs of the whole sweep
    selected: int  # of those, kept by the filters
    stored: int  # of those, already stored (failed ones count unless retried)
    todo: int  # of those, to run

    def line(self) -> str:
        """One-line summary."""
        return (
            f"{self.name}: {self.total} runs, {self.selected} selected, "
            f"{self.stored} stored, {self.todo} to run"
        )


def plan_sweep(
    spec: SweepSpec,
    out: str | Path,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    filters: Iterable[str] = (),
    retry_failed: bool = False,
    run_timeout_s: float | None = RUN_TIMEOUT_S,
) -> SweepPlan:
    """Count what :func:`run_sweep` would run with these arguments, making every check it
    makes before its first run (options, output folder, filters, the stored results and their
    configuration, predictors) and writing nothing."""
    import tempfile

    from searchtrack.experiments.store import DB_NAME, ResultStore

    out = check_options(out, workers, backend, ray_address, run_timeout_s)
    parsed = parse_filters(filters)
    with tempfile.TemporaryDirectory() as tmp:
        inputs = out / INPUTS_DIR if (out / INPUTS_DIR).is_dir() else Path(tmp)
        every = expand(spec, inputs)
    runs = select_checked(every, parsed)
    stored: set[str] = set()
    if (out / DB_NAME).exists():
        with ResultStore(out, create=False) as store:
            check_same_sweep(out, spec, store)
            stored = store.finished_keys(include_failed=not retry_failed)
    todo = [r for r in runs if r.key not in stored]
    preflight(spec, todo)
    return SweepPlan(spec.name, len(every), len(runs), len(runs) - len(todo), len(todo))


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    filters: Iterable[str] = (),
    retry_failed: bool = False,
    progress: bool = True,
    argv: list[str] | None = None,
    run_timeout_s: float | None = RUN_TIMEOUT_S,
) -> SweepSummary:
    """Run every run of ``spec`` (after ``filters``) not yet stored in ``out``.

    SIGINT and SIGTERM stop the workers and keep every finished run; the invocation log
    records how the invocation ended (:mod:`searchtrack.experiments.store`), one line on
    stderr says how to resume, and the interruption is raised again
    (:class:`~searchtrack.interrupts.Terminated` for SIGTERM).

    Args:
        spec: the sweep.
        out: output folder (created); holds ``results.sqlite``, ``sweep.toml``, ``meta.json``.
        workers: parallel processes (default ``os.cpu_count()``; 1 runs in this process).
        backend: ``local`` (process pool) or ``ray``.
        ray_address: Ray cluster to attach to (``--backend ray``); default a local Ray.
        filters: ``--filter`` expressions (see :func:`parse_filters`).
        retry_failed: run again the runs stored as failed.
        progress: show a progress bar (a plain line now and then when not on a terminal).
        argv: the command line, recorded with the results.
        run_timeout_s: wall-clock limit of one run (``None``: no limit); a run past it is stored
            as failed and can be retried with ``retry_failed``.
    """
    with sigterm_as_interrupt():
        return _run_sweep(
            spec,
            out,
            workers,
            backend,
            ray_address,
            filters,
            retry_failed,
            progress,
            argv,
            run_timeout_s,
        )


def _run_sweep(
    spec: SweepSpec,
    out: str | Path,
    workers: int | None,
    backend: str,
    ray_address: str | None,
    filters: Iterable[str],
    retry_failed: bool,
    progress: bool,
    argv: list[str] | None,
    run_timeout_s: float | None,
) -> SweepSummary:
    from searchtrack.experiments.executors import WorkerDied, make_executor
    from searchtrack.experiments.store import ResultStore

    out = check_options(out, workers, backend, ray_address, run_timeout_s)
    parsed = parse_filters(filters)
    runs = select_checked(expand(spec, out / INPUTS_DIR), parsed)
    out.mkdir(parents=True, exist_ok=True)
    lock = _Lock(out)
    try:
        store = ResultStore(out)
    except BaseException:
        lock.release()
        raise
    executor = None
    summary = SweepSummary(out, spec.name, len(runs), 0, 0, 0, 0.0, "")
    ident: int | None = None
    # The chunk being stored: (runs counted before it, its size, one of its keys, when its
    # storing began). An interruption can land between storing a chunk and counting it; the
    # store then says which of the two happened (see the KeyboardInterrupt handler).
    storing: tuple[int, int, str, float] | None = None
    t0 = time.perf_counter()
    try:
        _write_beside(out, spec, store, argv)
        stored = store.finished_keys(include_failed=not retry_failed)
        todo = [r for r in runs if r.key not in stored]
        summary.already = len(runs) - len(todo)
        if not todo:
            summary.backend = "nothing to run"
            return summary
        preflight(spec, todo)
        executor = make_executor(backend, workers, ray_address)
        summary.backend = executor.description
        ident = store.start_invocation(
            argv=json.dumps(argv),
            version=_version(),
            backend=executor.description,
            workers=executor.slots,
            selected=len(runs),
            todo=len(todo),
        )
        t0 = time.perf_counter()
        by_key = {r.key: r for r in todo}
        queue = deque(todo)
        retry: deque[Run] = deque()  # runs whose worker died: each goes again on its own
        deaths: dict[str, int] = {}
        estimate = store.recent_wall_time(spec.kind)
        walls: deque[float] = deque(maxlen=50)
        version = _version()
        with _Progress(len(runs), summary.already, spec.name, progress) as bar:
            while queue or retry or executor.pending():
                while (queue or retry) and executor.pending() < 2 * executor.slots:
                    if retry:
                        executor.submit([retry.popleft().task(run_timeout_s)])
                        continue
                    size = chunk_size(estimate, len(queue), executor.slots)
                    executor.submit(
                        [queue.popleft().task(run_timeout_s) for _ in range(min(size, len(queue)))]
                    )
                for chunk, results in executor.completed(timeout_s=0.5):
                    if isinstance(results, WorkerDied):
                        results = _after_death(chunk, results, deaths, retry, by_key)
                        if not results:
                            continue
                    rows = []
                    for res in results:
                        run = by_key[res["key"]]
                        rows.append(
                            {**res, "kind": run.kind, "labels": run.labels, "payload": run.payload}
                        )
                        if res["status"] == "failed":
                            summary.failed += 1
                            if len(summary.errors) < 5:
                                summary.errors.append(f"{_describe(run)}: {res['error']}")
                        if res.get("wall_time_s") is not None:
                            walls.append(float(res["wall_time_s"]))
                        summary.cpu_time_s += float(res.get("cpu_time_s") or 0.0)
                    storing = (summary.ran, len(rows), rows[0]["key"], time.time())
                    store.add(rows, version)
                    summary.ran = storing[0] + storing[1]
                    storing = None
                    if walls:
                        estimate = statistics.median(walls)
                    bar.advance(len(rows), summary.failed)
        summary.wall_time_s = time.perf_counter() - t0
        store.end_invocation(ident, "completed", summary.ran, summary.failed, summary.wall_time_s)
        return summary
    except KeyboardInterrupt as exc:
        if executor is not None:
            executor.close(cancel=True)
            executor = None
        how = f"interrupted ({signal_name(exc)})"
        if storing is not None:
            before, size, key, since = storing
            summary.ran = before + (size if store.stored_since(key, since) else 0)
        if ident is not None:
            store.end_invocation(ident, how, summary.ran, summary.failed, time.perf_counter() - t0)
        print(
            f"{how}: {summary.already + summary.ran} of {summary.total} runs are stored in "
            f"{out}; run the same command to resume",
            file=sys.stderr,
        )
        raise
    except Exception as exc:
        if ident is not None:
            first = (str(exc).splitlines() or [""])[0]
            store.end_invocation(
                ident,
                f"failed: {type(exc).__name__}: {first}",
                summary.ran,
                summary.failed,
                time.perf_counter() - t0,
            )
        raise
    finally:
        if executor is not None:
            executor.close()
        store.close()
        lock.release()


def _after_death(chunk, death, deaths: dict[str, int], retry: deque, by_key) -> list[dict]:
    """A chunk lost with its worker: its runs go to ``retry``, which the caller submits one
    run per chunk, so that a run present at two deaths was alone the second time; it is then
    recorded as failed (it is what kills the worker), and the others run as usual."""
    failed = []
    for task in chunk:
        key = task["key"]
        deaths[key] = deaths.get(key, 0) + 1
        if deaths[key] >= 2:
            failed.append(
                {
                    "key": key,
                    "status": "failed",
                    "metrics": None,
                    "error": f"{death} (twice, while running this run)",
                    "traceback": None,
                    "wall_time_s": None,
                    "worker": None,
                }
            )
        else:
            retry.append(by_key[key])
    return failed


def _describe(run: Run) -> str:
    keys: tuple[str, ...] = ("env", "agents", "targets", "position_set", "rep", "method")
    keys += ("factor", "level", "case", "arm", "test_set", "predictor")
    return " ".join(f"{k}={run.labels[k]}" for k in keys if k in run.labels)


class _Progress:
    """A rich progress bar on a terminal; otherwise a plain line every 10 % or 30 s."""

    def __init__(self, total: int, done: int, name: str, enabled: bool) -> None:
        self.total, self.done, self.name, self.enabled = total, done, name, enabled
        self.failed = 0
        self.rich: Progress | None = None
        self.t0 = time.perf_counter()
        self.start_done = done
        self.last_print = 0.0
        self.last_fraction = done / total if total else 1.0

    def __enter__(self) -> _Progress:
        if not self.enabled:
            return self
        from rich.console import Console

        console = Console(stderr=True)
        if console.is_terminal:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.rich = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("failed {task.fields[failed]}"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=console,
                speed_estimate_period=120.0,
            )
            self.rich.start()
            self.task = self.rich.add_task(self.name, total=self.total, failed=0)
            self.rich.update(self.task, completed=self.done)
        else:
            self._plain(force=True)
        return self

    def advance(self, n: int, failed: int) -> None:
        self.done += n
        self.failed = failed
        if self.rich is not None:
            self.rich.update(self.task, advance=n, failed=failed)
        elif self.enabled:
            self._plain()

    def _plain(self, force: bool = False) -> None:
        now = time.perf_counter()
        frac = self.done / self.total if self.total else 1.0
        if (
            not force
            and frac < 1.0
            and frac - self.last_fraction < 0.1
            and now - self.last_print < 30
        ):
            return
        self.last_print, self.last_fraction = now, frac
        elapsed = now - self.t0
        ran = self.done - self.start_done
        eta = ""
        if ran and self.done < self.total:
            eta = f", ETA {_hms(elapsed / ran * (self.total - self.done))}"
        print(
            f"[{self.name}] {self.done}/{self.total} done, {self.failed} failed, "
            f"elapsed {_hms(elapsed)}{eta}",
            file=sys.stderr,
            flush=True,
        )

    def __exit__(self, *exc: object) -> None:
        if self.rich is not None:
            self.rich.stop()
        elif self.enabled and exc[0] is None and self.last_fraction < 1.0:
            self._plain(force=True)


def _hms(seconds: float) -> str:
    s = round(seconds)
    return (
        f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
    )
