"""Videos of recorded missions: MP4 (H.264 through the ffmpeg binary that imageio-ffmpeg ships)
or animated GIF (Pillow).

A video shows ``speed`` simulated seconds per second of video at ``fps`` frames per second, from
``t_from`` to ``t_to`` (default the whole mission): frame k shows time
``t_from + k * speed / fps``, so it has ``floor((t_to − t_from) * fps / speed) + 1`` frames.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from searchtrack.errors import ConfigError
from searchtrack.files import check_output_file
from searchtrack.replay.format import Replay

VIDEO_SUFFIXES = (".mp4", ".gif")
"""Video formats, by file extension."""
DEFAULT_FPS = 10.0
DEFAULT_SPEED = 10.0
#: GIFs above this many frames are refused (they get huge; use MP4).
MAX_GIF_FRAMES = 2000


def video_path(path: str | Path, flag: str = "--video") -> Path:
    """The video file ``path``, checked before any work (``.mp4`` or ``.gif``; a folder gets
    ``mission.mp4``)."""
    return check_output_file(path, flag, VIDEO_SUFFIXES, "mission.mp4")


def frame_times(
    replay: Replay,
    fps: float = DEFAULT_FPS,
    speed: float = DEFAULT_SPEED,
    t_from: float | None = None,
    t_to: float | None = None,
) -> np.ndarray:
    """Simulated times [s] of the frames of a video of ``replay`` (see the module docstring).

    Raises:
        ConfigError: a non-positive fps or speed, or an empty or reversed time window.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise ConfigError(f"--fps must be a positive number (got {fps:g})")
    if not (math.isfinite(speed) and speed > 0):
        raise ConfigError(f"--speed must be a positive number (got {speed:g})")
    end = replay.duration_s
    lo = 0.0 if t_from is None else float(t_from)
    hi = end if t_to is None else min(float(t_to), end)
    if not (0.0 <= lo <= end):
        raise ConfigError(f"--from {lo:g} s lies outside the mission (0 to {end:g} s)")
    if hi < lo:
        raise ConfigError(f"--to {hi:g} s comes before --from {lo:g} s")
    step = speed / fps
    count = math.floor((hi - lo) / step + 1e-9) + 1
    return lo + step * np.arange(count)


def write_video(
    replay: Replay,
    path: str | Path,
    fps: float = DEFAULT_FPS,
    speed: float = DEFAULT_SPEED,
    t_from: float | None = None,
    t_to: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render ``replay`` to ``path`` (``.mp4`` or ``.gif``) and return the path.

    Args:
        fps: frames per second of the video.
        speed: simulated seconds per second of video.
        t_from, t_to: the time window [s] (default: the whole mission).
        progress: called with (frames done, frames in all) after each frame.

    Raises:
        ConfigError: a refused path (:func:`video_path`) or bad timing (:func:`frame_times`).
    """
    from searchtrack.viz.frames import FrameRenderer

    path = video_path(path)
    times = frame_times(replay, fps, speed, t_from, t_to)
    if path.suffix.lower() == ".gif" and len(times) > MAX_GIF_FRAMES:
        raise ConfigError(
            f"{path}: {len(times)} frames is too many for a GIF (at most {MAX_GIF_FRAMES}); "
            "raise --speed, lower --fps, shorten --from/--to, or write .mp4"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    renderer = FrameRenderer(replay)
    tmp = path.with_name(f".{path.stem}.part{path.suffix}")

    def frames() -> Iterator[np.ndarray]:
        for k, t in enumerate(times):
            yield renderer.draw(float(t))
            if progress is not None:
                progress(k + 1, len(times))

    try:
        if path.suffix.lower() == ".gif":
            _write_gif(tmp, frames(), fps)
        else:
            _write_mp4(tmp, frames(), fps)
        tmp.replace(path)
    finally:
        renderer.close()
        tmp.unlink(missing_ok=True)
    return path


def _write_mp4(path: Path, frames: Iterator[np.ndarray], fps: float) -> None:
    import imageio_ffmpeg

    from searchtrack.viz.frames import FRAME_H, FRAME_W

    writer = imageio_ffmpeg.write_frames(
        str(path),
        (FRAME_W, FRAME_H),
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        quality=7,
        macro_block_size=16,
        ffmpeg_log_level="error",
    )
    writer.send(None)  # start the encoder
    try:
        for frame in frames:
            writer.send(frame)
    finally:
        writer.close()


def _write_gif(path: Path, frames: Iterator[np.ndarray], fps: float) -> None:
    from PIL import Image

    images = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
              for f in frames]  # fmt: skip
    if not images:
        raise ConfigError("no frames to write")
    images[0].save(
        path,
        save_all=True,
        append_images=images[1:],
        duration=max(20, round(1000.0 / fps)),
        loop=0,
        optimize=False,
    )
