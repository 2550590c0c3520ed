"""Command-line sub-app for predictors: ``train-predictor`` and ``eval-predictors``.

Mount it on the main app with ``app.add_typer(prediction_app)`` (or register its commands), or
run it alone with ``python -m searchtrack.prediction.cli``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from pydantic import ValidationError
from rich.console import Console

from searchtrack.errors import SearchtrackError

app = typer.Typer(help="Trajectory predictors: train and compare.", no_args_is_help=True)


def _fail(message: str) -> None:
    # One plain line (no wrapping at the terminal width), exit code 2.
    message = " ".join(message.replace("Value error, ", "").split())
    print(f"error: {message}", file=sys.stderr)
    raise typer.Exit(2)


@app.command("train-predictor")
def train_predictor_cmd(
    preset: Annotated[
        str,
        typer.Argument(
            help="Configuration to start from: lstm, lstm-drift, lstm-all, lstm-track or lstm-ade."
        ),
    ] = "lstm",
    config: Annotated[
        Path | None,
        typer.Option(help="JSON file of TrainConfig fields overriding the preset."),
    ] = None,
    epochs: Annotated[
        int | None,
        typer.Option(
            help="Most epochs (default: the preset's, 300; lstm-all, lstm-track, lstm-ade 60)."
        ),
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of subsampling, init and order.")] = None,
    output: Annotated[
        Path | None,
        typer.Option(
            help="Path stem for <stem>.npz and <stem>.json, checked before training; a folder "
            "gets <name>.npz and <name>.json [default: ./<preset>]."
        ),
    ] = None,
    train_set: Annotated[
        list[str] | None,
        typer.Option(help="Training data set (repeatable; default: the preset's)."),
    ] = None,
    test_set: Annotated[
        list[str] | None,
        typer.Option(help="Held-out test set (repeatable; default: the preset's)."),
    ] = None,
) -> None:
    """Train an LSTM predictor reproducibly and write its weights and metrics."""
    from searchtrack.prediction.training import PRESETS, TrainConfig, train_predictor

    if preset not in PRESETS:
        _fail(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    fields = PRESETS[preset].model_dump()
    if config is not None:
        try:
            fields.update(json.loads(config.read_text()))
        except (OSError, ValueError) as exc:  # ValueError: not UTF-8, or not JSON
            _fail(f"{config}: cannot read JSON config: {exc}")
    overrides = {
        "epochs": epochs,
        "seed": seed,
        "train_sets": tuple(train_set) if train_set else None,
        "test_sets": tuple(test_set) if test_set else None,
    }
    fields.update({k: v for k, v in overrides.items() if v is not None})
    fields["output"] = output if output is not None else fields.get("output") or Path(preset)
    try:
        cfg = TrainConfig(**fields)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = f" in {config}" if config is not None else ""
        field = ".".join(map(str, err["loc"]))
        _fail(f"bad training config{where}: {field + ': ' if field else ''}{err['msg']}")
    try:
        result = train_predictor(cfg)
    except SearchtrackError as exc:
        _fail(str(exc))
    console = Console()
    console.print(f"wrote {result.weights_path} and {result.metadata_path}")
    ran = len(result.loss_history)
    stopped = f" (stopped early, of {cfg.epochs})" if ran < cfg.epochs else ""
    console.print(f"training took {result.wall_time_s:.0f} s for {ran} epochs{stopped}")
    for name, m in result.test_metrics.items():
        console.print(
            f"{name}: ADE {m['ade_mean']:.3f} m (cv {m['cv_ade_mean']:.3f}), "
            f"FDE {m['fde_mean']:.3f} m (cv {m['cv_fde_mean']:.3f}) on {m['n_windows']} windows"
        )


@app.command("eval-predictors")
def eval_predictors_cmd(
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    max_windows: Annotated[
        int,
        typer.Option(help="Windows per test set, seeded subsample; 0 for all (slow for GPs)."),
    ] = 500,  # = evaluation.DEFAULT_MAX_WINDOWS, not imported here to keep --help fast
    seed: Annotated[int, typer.Option(help="Seed of the subsample.")] = 0,
    test_set: Annotated[
        list[str] | None,
        typer.Option("--test-set", "-t", help="Test sets to score (default: all)."),
    ] = None,
    predictor: Annotated[
        list[str] | None,
        typer.Option("--predictor", "-p", help="Predictors to score (default: per test set)."),
    ] = None,
    track_noise_m: Annotated[
        float | None,
        typer.Option(
            help="Score on Kalman-track histories (as in missions) from measurements with this "
            "noise std [m] instead of on true positions."
        ),
    ] = None,
    track_miss_prob: Annotated[
        float, typer.Option(help="With --track-noise-m: probability a point is not measured.")
    ] = 0.2,
    scene_file: Annotated[
        list[Path] | None,
        typer.Option(
            help="Also score a pedestrian scene from a file in the ETH/UCY format (frame "
            "ped_id x y; 0.4 s, frames 10 apart), named by its stem; repeatable."
        ),
    ] = None,
) -> None:
    """ADE and FDE (mean, std, metres) of every predictor on the held-out test sets.

    A predictor that learns online (lstm-online, linear-online) watches each test scene in time
    order: every window is predicted after it has been shown the windows whose futures had ended
    by then.
    """
    from searchtrack.prediction.datasets import DATASETS
    from searchtrack.prediction.evaluation import DEFAULT_PLAN, evaluate_predictors, results_table
    from searchtrack.prediction.registry import PREDICTORS

    files = {Path(f).stem: Path(f) for f in scene_file or []}
    sets = test_set or ([] if files else list(DEFAULT_PLAN))
    for name in sets:
        if name not in DATASETS:
            _fail(f"unknown test set {name!r}; known: {', '.join(DATASETS)}")
    for name in predictor or []:
        if name not in PREDICTORS:
            _fail(f"unknown predictor {name!r}; known: {', '.join(PREDICTORS)}")
    plan: dict[str, tuple[str, ...]] = {
        s: tuple(predictor) if predictor else DEFAULT_PLAN.get(s, ("cv",)) for s in sets
    }
    for name in files:
        plan[name] = tuple(predictor) if predictor else DEFAULT_PLAN["hotel"]
    if max_windows < 0 or seed < 0:
        _fail("--max-windows and --seed must not be negative")
    if track_noise_m is not None and not (track_noise_m > 0 and 0 <= track_miss_prob < 1):
        _fail("--track-noise-m must be positive and --track-miss-prob in [0, 1)")
    try:
        results = evaluate_predictors(
            plan, max_windows or None, seed, track_noise_m, track_miss_prob, files
        )
    except SearchtrackError as exc:
        _fail(str(exc))
    if as_json:
        sys.stdout.write(json.dumps(results, indent=1) + "\n")
        return
    console = Console()
    for name in results:
        console.print(results_table(results, name))


def main() -> None:
    """Entry point of ``python -m searchtrack.prediction.cli``."""
    app()


if __name__ == "__main__":
    main()
