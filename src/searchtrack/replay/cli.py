"""``searchtrack replay``: look at a recorded mission, turn it into a video or an HTML viewer."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from searchtrack.replay.format import Replay

app = typer.Typer(add_completion=False)


def replay_path(path: str | Path, flag: str = "--record") -> Path:
    """The replay file ``path``, checked before the mission runs (``.replay``; a folder gets
    ``mission.replay``)."""
    from searchtrack.files import check_output_file

    return check_output_file(path, flag, (".replay",), "mission.replay")


def encode_video(
    replay: Replay,
    path: Path,
    fps: float,
    speed: float,
    t_from: float | None = None,
    t_to: float | None = None,
    quiet: bool = False,
) -> Path:
    """Write ``replay`` as a video with a progress bar on stderr (none when ``quiet``)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from searchtrack.viz.video import write_video

    console = Console(stderr=True)
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        disable=quiet,
        transient=True,
    ) as bar:
        task = bar.add_task(f"encoding {path.name}", total=None)

        def step(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        return write_video(replay, path, fps, speed, t_from, t_to, progress=step)


@app.command("replay")
def replay_command(
    file: Annotated[Path, typer.Argument(help="A replay file written by 'run --record'.")],
    video: Annotated[
        Path | None,
        typer.Option(help="Write a video: FILE.mp4 or FILE.gif (a folder gets mission.mp4)."),
    ] = None,
    html: Annotated[
        Path | None,
        typer.Option(help="Write the self-contained HTML viewer: FILE.html (opens from disk)."),
    ] = None,
    mcap: Annotated[
        Path | None,
        typer.Option(
            help="Export to FILE.mcap with Foxglove schemas, for Foxglove or ROS 2 tools "
            "(needs the 'mcap' extra)."
        ),
    ] = None,
    fps: Annotated[float, typer.Option(help="Video frames per second.")] = 10.0,
    speed: Annotated[float, typer.Option(help="Simulated seconds per second of video.")] = 10.0,
    t_from: Annotated[
        float | None, typer.Option("--from", help="Video start, simulated time [s].")
    ] = None,
    t_to: Annotated[
        float | None, typer.Option("--to", help="Video end, simulated time [s].")
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """Show what a replay holds; with --video, --html or --mcap, render or export it."""
    from searchtrack.viz.video import frame_times, video_path

    # Every output path and the timing are checked before any rendering starts.
    out_video = video_path(video) if video is not None else None
    out_html = None
    if html is not None:
        from searchtrack.viz.html import html_path

        out_html = html_path(html)
    out_mcap = None
    if mcap is not None:
        from searchtrack.replay.mcap import mcap_path

        out_mcap = mcap_path(mcap)
    rp = Replay.load(file)
    if out_video is not None:
        frame_times(rp, fps, speed, t_from, t_to)
    _summary(rp, file)
    if out_html is not None:
        from searchtrack.viz.html import write_html

        typer.echo(f"viewer written to {write_html(rp, out_html)}")
    if out_mcap is not None:
        from searchtrack.replay.mcap import write_mcap

        typer.echo(f"MCAP written to {write_mcap(rp, out_mcap)}")
    if out_video is not None:
        written = encode_video(rp, out_video, fps, speed, t_from, t_to, quiet)
        typer.echo(f"video written to {written}")


def _summary(rp: Replay, file: Path) -> None:
    m, meta = rp.metrics, rp.meta
    size_mb = file.stat().st_size / 1e6
    typer.echo(
        f"{file}: {meta['method']} on {meta['env']}, {meta['n_agents']} agents, "
        f"{meta['n_targets']} targets, seed {meta['seed']}; {rp.duration_s:.1f} s in "
        f"{len(rp.t)} steps, {len(rp['belief/t'])} belief frames, "
        f"{len(rp['messages/t'])} messages, {size_mb:.2f} MB"
    )
    cleared = int(rp["steps/cleared"][-1]) if len(rp.t) else 0
    typer.echo(
        f"cleared {cleared}/{meta['n_targets']}; mission time "
        f"{m.get('mission_time_s', float('nan')):.1f} s"
    )
