"""Command-line sub-app for experiments: ``sweep`` and ``report``.

Mounted on the main ``searchtrack`` app (its commands become top-level commands). Bad input
raises :class:`~searchtrack.errors.SearchtrackError`, which the main entry point turns into one
line on stderr and exit code 2.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

app = typer.Typer(help="Monte Carlo sweeps and their reports.", no_args_is_help=True)


@app.command("sweep")
def sweep_cmd(
    source: Annotated[
        str,
        typer.Argument(
            help="A preset (comparative, ablation, ablation-paper, generalisation, robustness, "
            "aquatic, unicycle, predictors, lstm-vs-kf, smoke) or a sweep file (.toml).",
            metavar="PRESET|FILE.toml",
        ),
    ],
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Output folder (results.sqlite, sweep.toml).")
    ],
    workers: Annotated[
        int | None,
        typer.Option(help="Parallel processes (default: all cores; 1 runs in this process)."),
    ] = None,
    backend: Annotated[str, typer.Option(help="Where runs execute: local or ray.")] = "local",
    ray_address: Annotated[
        str | None,
        typer.Option(help="Ray cluster to attach to (--backend ray); default: start a local Ray."),
    ] = None,
    reps: Annotated[
        int | None, typer.Option(help="Repetitions per position set (overrides the sweep's).")
    ] = None,
    filter_: Annotated[
        list[str] | None,
        typer.Option(
            "--filter",
            help="Run only part of the grid: KEY=V1,V2 or KEY!=V (repeatable, all apply). Keys: "
            "env, agents, targets, position_set, rep, method, factor, level, case, arm, "
            "test_set, predictor, map_kind (a generated map's generator).",
        ),
    ] = None,
    retry_failed: Annotated[
        bool, typer.Option("--retry-failed", help="Run again the runs stored as failed.")
    ] = False,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help="Count the runs (total, stored, to run) after the checks a real run makes; "
            "run and write nothing.",
        ),
    ] = False,
    no_progress: Annotated[
        bool, typer.Option("--no-progress", help="No progress bar or progress lines.")
    ] = False,
    run_timeout: Annotated[
        float,
        typer.Option(
            help="Wall-clock limit of one run [s]; a run past it is stored as failed "
            "(0: no limit).",
        ),
    ] = 900.0,
) -> None:
    """Run a grid of missions (resumable: finished runs in --out are skipped).

    Exits with 1 when some runs failed (they are stored with their errors; --retry-failed runs
    them again), 2 on bad input, and 130 or 143 when stopped by SIGINT (Ctrl-C) or SIGTERM
    (finished runs are kept; the same command resumes).
    """
    from searchtrack.experiments.spec import load_sweep
    from searchtrack.experiments.sweep import plan_sweep, run_sweep

    spec = load_sweep(source, reps)
    filters = filter_ or []
    options: dict[str, Any] = {
        "workers": workers,
        "backend": backend,
        "ray_address": ray_address,
        "filters": filters,
        "retry_failed": retry_failed,
        "run_timeout_s": run_timeout or None,
    }
    if dry_run:
        typer.echo(plan_sweep(spec, out, **options).line())
        return
    argv = ["searchtrack", *sys.argv[1:]] if sys.argv and "searchtrack" in sys.argv[0] else None
    summary = run_sweep(
        spec,
        out,
        progress=not no_progress,
        argv=argv,
        **options,
    )
    typer.echo(summary.line())
    for err in summary.errors:
        typer.echo(f"failed: {err}", err=True)
    if summary.failed:
        shown = len(summary.errors)
        more = f" (first {shown} shown)" if shown < summary.failed else ""
        typer.echo(
            f"{summary.failed} run(s) failed{more}; their errors are stored in {out}; "
            "run again with --retry-failed to retry them",
            err=True,
        )
        raise typer.Exit(1)


@app.command("report")
def report_cmd(
    folder: Annotated[Path, typer.Argument(help="A sweep's output folder.", metavar="DIR")],
    format_: Annotated[
        str, typer.Option("--format", "-f", help="Tables as md, latex or csv.")
    ] = "md",
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Where to write (default DIR/report).")
    ] = None,
    no_figures: Annotated[bool, typer.Option("--no-figures", help="Skip the PNG plots.")] = False,
) -> None:
    """Tables (mean ± std, best marked), paired t-tests, plots and a summary of a sweep."""
    from searchtrack.experiments.report import write_report

    report, written = write_report(folder, format_, out, figures=not no_figures)
    for line in report.info + report.summary:
        typer.echo(line)
    tables = [p for p in written if p.suffix in (".md", ".tex", ".csv")]
    figures = [p for p in written if p.suffix == ".png"]
    where = tables[0].parent if tables else (out or folder)
    typer.echo(f"wrote {len(tables)} table file(s) and {len(figures)} figure(s) to {where}")
