"""The ``searchtrack`` command line.

Bad input (unknown names, malformed files, impossible parameters) ends with one line on stderr
and exit code 2; results already written are kept. SIGINT (Ctrl-C) and SIGTERM both stop a
command cleanly, with exit code 130 or 143 (a sweep says on stderr what it kept and how to
resume).
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from searchtrack.errors import ConfigError, SearchtrackError

app = typer.Typer(
    name="searchtrack",
    help="Multi-agent active search and tracking of moving targets: run missions, see them, "
    "and benchmark methods.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


_FLAG_FIELDS = {
    "--agents": "agents.count",
    "--targets": "targets.count",
    "--seed": "seed",
    "--reporters": "reporters.count",
    "--p-ef": "reporters.loss_prob",
    "--p-cf": "comm.loss_prob",
    "--radio": "comm.model",
    "--false-positive": "sensor.false_positive_prob",
}
"""Scenario field set by each `run` option (error messages name both)."""


def _name_flags(message: str, given: set[str]) -> str:
    """``message`` with each scenario field set by a given option shown as ``--flag (field)``."""
    for flag in sorted(given):
        field_name = _FLAG_FIELDS[flag]
        message = re.sub(
            rf"(?<![\w.]){re.escape(field_name)}(?=:)", f"{flag} ({field_name})", message
        )
    return message


def _has_path(nested: dict[str, Any], dotted: str) -> bool:
    """Whether ``nested`` sets the field ``a.b.c``."""
    node: Any = nested
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _parse_cap(value: str | None) -> float | str | None:
    if value is None:
        return "unset"
    if value.strip().lower() in ("none", "inf", "no"):
        return None
    try:
        cap = float(value)
    except ValueError:
        raise ConfigError(f"--cap-s must be a number of seconds or 'none', got {value!r}") from None
    if not math.isfinite(cap) or cap <= 0:
        raise ConfigError(f"--cap-s must be positive, got {value!r}")
    return cap


def _parse_set(items: list[str]) -> dict[str, Any]:
    """``a.b=value`` pairs to a nested dict (values parsed as TOML scalars when possible)."""
    import tomllib

    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        node = out
        parts = key.strip().split(".")
        for i, p in enumerate(parts[:-1]):
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {item!r}: '{'.'.join(parts[: i + 1])}' is not a table")
        if isinstance(node.get(parts[-1]), dict):
            raise ConfigError(f"--set {item!r}: '{key.strip()}' is a table, not a value")
        node[parts[-1]] = value
    return out


#: --env and --map replace a scenario file's generated map, if it has one.
_NO_GENERATOR: dict[str, Any] = {"generator": None, "generator_seed": None, "params": None}


@app.command()
def run(
    env: Annotated[
        str | None,
        typer.Option(help="Built-in environment (default city2; 'searchtrack maps' lists them)."),
    ] = None,
    map_file: Annotated[
        Path | None,
        typer.Option(
            "--map", help="Map file: MovingAI .map, ROS map_server .yaml, or PNG/PGM image."
        ),
    ] = None,
    resolution: Annotated[
        float | None,
        typer.Option(help="Cell size of --map in metres (MovingAI default 0.4, images 0.1)."),
    ] = None,
    agents: Annotated[int | None, typer.Option(help="Number of agents (default 4).")] = None,
    targets: Annotated[int | None, typer.Option(help="Number of targets (default 5).")] = None,
    method: Annotated[
        str | None,
        typer.Option(help="Method name (default nearest-frontier; see 'searchtrack methods')."),
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Scenario seed (default 0).")] = None,
    cap_s: Annotated[
        str | None,
        typer.Option("--cap-s", help="Mission time cap in seconds, or 'none' (default 300)."),
    ] = None,
    reporters: Annotated[
        int | None, typer.Option(help="Number of third-party reporters (default 2).")
    ] = None,
    p_cf: Annotated[
        float | None,
        typer.Option("--p-cf", help="Agent<->HQ message loss probability (default 0)."),
    ] = None,
    p_ef: Annotated[
        float | None,
        typer.Option("--p-ef", help="Third-party report loss probability (default 0)."),
    ] = None,
    radio: Annotated[
        str | None,
        typer.Option(
            "--radio",
            help="Channel model: 'iid' (each message lost with --p-cf; default) or 'range' "
            "(full rate within comm.close_m in line of sight, comm.far_rate_hz up to "
            "comm.far_m, nothing beyond; --p-cf on top).",
        ),
    ] = None,
    breakdown: Annotated[
        list[str] | None,
        typer.Option(
            "--breakdown",
            help="AGENT@SECONDS: that agent stops and falls silent at that time (repeatable).",
        ),
    ] = None,
    publisher_loss: Annotated[
        list[str] | None,
        typer.Option(
            "--publisher-loss",
            help="AGENT=PROB: each message that agent sends fails with PROB (repeatable).",
        ),
    ] = None,
    false_positive: Annotated[
        float | None, typer.Option(help="Per-step false-positive probability beta (default 0).")
    ] = None,
    no_occlusion: Annotated[
        bool,
        typer.Option("--no-occlusion", help="Sensors see through obstacles (range-only sensing)."),
    ] = False,
    unknown_count: Annotated[
        bool,
        typer.Option("--unknown-count", help="The team does not know how many targets there are."),
    ] = False,
    scenario: Annotated[
        Path | None, typer.Option(help="Scenario TOML file; the options above override it.")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set", help="Override any scenario field, e.g. --set belief.resolution_m=0.5."
        ),
    ] = None,
    render: Annotated[
        Path | None,
        typer.Option(
            help="Write a picture of the mission: FILE.png, .pdf or .svg, or a folder (it gets "
            "mission.png); checked before the mission runs."
        ),
    ] = None,
    record: Annotated[
        Path | None,
        typer.Option(
            help="Record the whole mission to FILE.replay (a folder gets mission.replay); "
            "see 'searchtrack replay'."
        ),
    ] = None,
    video: Annotated[
        Path | None,
        typer.Option(
            help="Record the mission and render it as a video: FILE.mp4 or FILE.gif "
            "(10 fps, 10 simulated seconds per second; 'searchtrack replay' has more options)."
        ),
    ] = None,
    html: Annotated[
        Path | None,
        typer.Option(help="Record the mission and write the HTML viewer: FILE.html."),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the metrics as one JSON object.")
    ] = False,
    physics: Annotated[
        str | None,
        typer.Option(
            "--physics",
            help="Run the mission in a 3D physics engine, headless: 'mujoco' (needs "
            "pip install -e '.[physics]'; agents move as unicycle robots).",
        ),
    ] = None,
) -> None:
    """Run one mission and print its metrics."""
    from searchtrack.scenario import Scenario, deep_merge
    from searchtrack.sim.engine import run_mission

    picture = None
    if render is not None:
        from searchtrack.viz.render import render_path

        # Checked before the mission: a bad path must not throw a finished mission away.
        picture = render_path(render)
    replay_file = video_file = html_file = None
    if record is not None:
        from searchtrack.replay.cli import replay_path

        replay_file = replay_path(record)
    if video is not None:
        from searchtrack.viz.video import video_path

        video_file = video_path(video)
    if html is not None:
        from searchtrack.viz.html import html_path

        html_file = html_path(html)
    changes: dict[str, Any] = {}
    if env is not None and map_file is not None:
        raise ConfigError("give either --env or --map, not both")
    if env is not None:
        changes["map"] = {**_NO_GENERATOR, "env": env, "file": None}
    if map_file is not None:
        # Paths on the command line are relative to the working directory.
        changes["map"] = {
            **_NO_GENERATOR,
            "file": str(map_file.resolve()),
            "env": None,
            "resolution_m": resolution,
        }
    elif resolution is not None:
        raise ConfigError("--resolution applies to --map files only")
    if agents is not None:
        changes.setdefault("agents", {})["count"] = agents
    if targets is not None:
        changes.setdefault("targets", {})["count"] = targets
    if method is not None:
        changes["method"] = {"name": method}
    if seed is not None:
        changes["seed"] = seed
    cap = _parse_cap(cap_s)
    if cap != "unset":
        changes["cap_s"] = cap
    if reporters is not None:
        changes.setdefault("reporters", {})["count"] = reporters
    if p_ef is not None:
        changes.setdefault("reporters", {})["loss_prob"] = p_ef
    if p_cf is not None:
        changes.setdefault("comm", {})["loss_prob"] = p_cf
    if radio is not None:
        changes.setdefault("comm", {})["model"] = radio
    if breakdown:
        changes.setdefault("faults", {})["breakdown"] = [
            {"agent": a, "at_s": v} for a, v in _agent_pairs(breakdown, "@", "--breakdown")
        ]
    if publisher_loss:
        changes.setdefault("faults", {})["publisher_loss"] = [
            {"agent": a, "prob": v}
            for a, v in _agent_pairs(publisher_loss, "=", "--publisher-loss")
        ]
    if false_positive is not None:
        changes["sensor"] = {"false_positive_prob": false_positive}
    if no_occlusion:
        changes.setdefault("sensor", {})["occlusion"] = False
    if unknown_count:
        changes.setdefault("targets", {})["known_count"] = False
    overrides = _parse_set(set_ or [])
    # Options whose field is in the scenario as they set it (--set wins over them).
    given = {
        flag
        for flag, name in _FLAG_FIELDS.items()
        if _has_path(changes, name) and not _has_path(overrides, name)
    }
    changes = deep_merge(changes, overrides)
    try:
        if scenario is not None:
            sc = Scenario.from_toml(scenario, overrides=changes)
        else:
            sc = Scenario.build(changes, "options")
    except ConfigError as exc:
        raise ConfigError(_name_flags(str(exc), given)) from None

    recording = replay_file is not None or video_file is not None or html_file is not None
    if physics is not None:
        from searchtrack.physics import PHYSICS_ENGINES

        if physics not in PHYSICS_ENGINES:
            raise ConfigError(f"--physics: unknown engine {physics!r} (known: mujoco)")
        from searchtrack.physics.mujoco_sim import PhysicsMission

        result = PhysicsMission(sc, replay=recording).run()
    else:
        result = run_mission(sc, replay=recording)
    if as_json:
        typer.echo(json.dumps(result.metrics))
    else:
        _print_metrics(result.metrics)
    # Outputs in order of cost, the replay first: a failing video loses nothing else.
    if replay_file is not None and result.replay is not None:
        written = result.replay.save(replay_file)
        typer.echo(f"replay written to {written}", err=as_json)
    if picture is not None:
        from searchtrack.viz.render import render_mission

        picture = render_mission(result, picture)
        typer.echo(f"picture written to {picture}", err=as_json)
    if html_file is not None and result.replay is not None:
        from searchtrack.viz.html import write_html

        typer.echo(f"viewer written to {write_html(result.replay, html_file)}", err=as_json)
    if video_file is not None and result.replay is not None:
        from searchtrack.replay.cli import encode_video
        from searchtrack.viz.video import DEFAULT_FPS, DEFAULT_SPEED

        written = encode_video(result.replay, video_file, DEFAULT_FPS, DEFAULT_SPEED)
        typer.echo(f"video written to {written}", err=as_json)


def _agent_pairs(items: list[str], sep: str, flag: str) -> list[tuple[int, float]]:
    """``AGENT<sep>NUMBER`` items as (agent, number); a malformed one is a ConfigError."""
    out = []
    for item in items:
        agent, _, value = item.partition(sep)
        try:
            out.append((int(agent), float(value)))
        except ValueError:
            raise ConfigError(f"{flag} {item!r}: expected AGENT{sep}NUMBER") from None
    return out


def _print_metrics(metrics: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    m = metrics
    table = Table(
        title=f"{m['method']} on {m['env']}: {m['agents']} agents, {m['targets']} targets, "
        f"seed {m['seed']}"
    )
    table.add_column("metric")
    table.add_column("value", justify="right")

    def fmt(v: Any, unit: str = "") -> str:
        if v is None:
            return "-"
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            return f"{v:.2f}{unit}"
        return f"{v}{unit}"

    rows = [
        ("mission time", fmt(m["mission_time_s"], " s")),
        ("completed", fmt(m["completed"])),
        ("tracked ratio", f"{100 * m['tracked_ratio']:.0f} %"),
        ("mean clear time per target", fmt(m["mean_clear_time_s"], " s")),
        ("mean tracking time", fmt(m["mean_tracking_time_s"], " s")),
        (
            "messages per agent",
            f"{m['comm_sent_per_agent_s']:.2f}/s sent, "
            f"{m['comm_delivered_per_agent_s']:.2f}/s delivered",
        ),
        (
            "bytes per agent",
            f"{m['comm_bytes_per_agent_s']:.0f} B/s (HQ: {m['comm_hq_bytes_per_s']:.0f} B/s)",
        ),
        ("mean distance per agent", fmt(m["mean_distance_m"], " m")),
        ("simulated time", fmt(m["sim_time_s"], " s")),
        ("wall time", fmt(m["wall_time_s"], " s")),
        ("real-time factor", f"{m['real_time_factor']:.0f}x"),
        ("steps", fmt(m["steps"])),
    ]
    for k, v in rows:
        table.add_row(k, v)
    Console().print(table)


def _mount_map_commands() -> None:
    # maps (list, generate, show) lives with the maps; mounted as the `maps` group.
    from searchtrack.world.cli import app as maps_app

    app.add_typer(maps_app, name="maps")


_mount_map_commands()


@app.command()
def methods() -> None:
    """List the available methods."""
    from searchtrack.methods import method_names
    from searchtrack.methods.base import _REGISTRY

    for name in method_names():
        # The docstring's first paragraph, on one line.
        doc = " ".join((_REGISTRY[name].__doc__ or "").strip().split("\n\n")[0].split())
        typer.echo(f"{name:20s} {doc}")


experiment_app = typer.Typer(
    help="Controlled experiments of the paper.",
    no_args_is_help=True,
)
app.add_typer(experiment_app, name="experiment")


@experiment_app.command("lstm-vs-kf")
def experiment_lstm_vs_kf(
    runs: Annotated[int, typer.Option(min=2, help="Missions per case and predictor.")] = 50,
    case: Annotated[
        list[str] | None,
        typer.Option(help="Cases to run: crossing, overtaking, drift (default all)."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the results as JSON.")] = False,
) -> None:
    """Tracking time with LSTM vs Kalman-filter prediction: one agent, one target, no search."""
    from searchtrack.experiments.lstm_vs_kf import CASES, run_case

    cases = tuple(case) if case else CASES
    for c in cases:
        if c not in CASES:
            raise ConfigError(f"unknown case {c!r}; known: {', '.join(CASES)}")
    rows = [run_case(c, runs).row() for c in cases]
    if as_json:
        typer.echo(json.dumps(rows))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"tracking time (s), {runs} runs per case and predictor, Welch t-test")
    for col in ("case", "LSTM", "KF", "t", "p", "cleared (LSTM / KF)"):
        table.add_column(col, justify="right" if col != "case" else "left")
    for r in rows:
        table.add_row(
            str(r["case"]),
            f"{r['lstm_mean_s']:.2f} ± {r['lstm_std_s']:.2f}",
            f"{r['kf_mean_s']:.2f} ± {r['kf_std_s']:.2f}",
            f"{r['t']:.2f}",
            f"{r['p']:.2g}",
            f"{r['lstm_cleared']} / {r['kf_cleared']} of {r['runs']}",
        )
    Console().print(table)


def _mount_prediction_commands() -> None:
    # train-predictor and eval-predictors live with the predictors; they are top-level commands.
    from searchtrack.prediction.cli import app as prediction_app

    app.registered_commands.extend(prediction_app.registered_commands)


def _mount_replay_commands() -> None:
    # replay lives with the replay format; it is a top-level command.
    from searchtrack.replay.cli import app as replay_app

    app.registered_commands.extend(replay_app.registered_commands)


def _mount_experiment_commands() -> None:
    # sweep and report live with the experiments; they are top-level commands.
    from searchtrack.experiments.cli import app as experiments_app

    app.registered_commands.extend(experiments_app.registered_commands)


_mount_prediction_commands()
_mount_experiment_commands()
_mount_replay_commands()


def _is_usage_error(exc: BaseException) -> bool:
    # Typer raises click's UsageError family (vendored in recent Typer releases, so matched by
    # class name rather than imported).
    return any(cls.__name__ == "UsageError" for cls in type(exc).__mro__)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: runs the app and turns bad input into one line and exit code 2,
    an interruption (SIGINT, SIGTERM) into exit code 128 + the signal number."""
    from searchtrack.interrupts import Terminated, exit_code, signal_name, sigterm_as_interrupt

    try:
        with sigterm_as_interrupt() as caught:
            try:
                rc = app(args=argv, standalone_mode=False, prog_name="searchtrack")
            except SystemError as exc:
                # A signal that arrives while compiled (numba) code runs surfaces, when that
                # code returns, as a SystemError ("returned a result with an exception set")
                # instead of the interruption itself: treat it as the interruption.
                inner = exc.__cause__ or exc.__context__
                if isinstance(inner, KeyboardInterrupt):
                    raise inner from None
                if caught.terminated:
                    raise Terminated() from None
                raise
        if caught.terminated:
            # Typer turns any interruption inside a command into exit code 130.
            rc = Terminated.exit_code
        if isinstance(rc, int) and rc != 0:
            # Without standalone mode, a command's typer.Exit(code) comes back as a return value.
            sys.exit(rc)
    except SearchtrackError as exc:
        # One line, even when a library's text inside the message spans several.
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        sys.exit(2)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        print("aborted", file=sys.stderr)
        sys.exit(130)
    except KeyboardInterrupt as exc:
        print(f"interrupted ({signal_name(exc)})", file=sys.stderr)
        sys.exit(exit_code(exc))
    except Exception as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":
            ctx = getattr(exc, "ctx", None)
            try:
                print(ctx.get_help() if ctx is not None else str(exc))
            except BrokenPipeError:
                pass
            sys.exit(0)
        if _is_usage_error(exc):
            msg = exc.format_message() if hasattr(exc, "format_message") else str(exc)
            print(f"error: {msg}", file=sys.stderr)
            sys.exit(2)
        raise


if __name__ == "__main__":
    main()
