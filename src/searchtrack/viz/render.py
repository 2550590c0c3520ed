"""A picture of one mission: map, final search belief, agent and target paths, clears, reports."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from searchtrack.files import check_output_file
from searchtrack.sim.engine import MissionResult

RENDER_SUFFIXES = (".png", ".pdf", ".svg")
"""Picture formats :func:`render_mission` writes, by file extension."""
DEFAULT_RENDER_NAME = "mission.png"
"""File name used when the picture's path is a folder."""


def render_path(path: str | Path, flag: str = "--render") -> Path:
    """The file a picture given as ``path`` is written to, checked before the mission runs: a
    known extension (:data:`RENDER_SUFFIXES`), a writable place; a folder gets
    :data:`DEFAULT_RENDER_NAME`."""
    return check_output_file(path, flag, RENDER_SUFFIXES, DEFAULT_RENDER_NAME)


def render_mission(result: MissionResult, path: str | Path, dpi: int = 130) -> Path:
    """Draw ``result`` to an image file (format from the suffix: .png, .pdf, .svg; a folder
    gets ``mission.png``) and return the file's path.

    Raises:
        ConfigError: the path is refused by :func:`render_path` (checked before drawing).

    The look and the legend are those of the video frames and the HTML viewer
    (:mod:`searchtrack.viz.style`): the final search belief on the shared colour scale, each
    agent's whole path in its colour (a ring where it started, a disc and its sensor footprint
    where it ended), target paths in red, cleared targets as magenta stars, third-party reports
    as grey crosses (faded when lost on the way).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from searchtrack.viz import style
    from searchtrack.viz.frames import add_legend

    path = render_path(path, "picture")
    geo, grid_map = result.geometry, result.map
    x0, x1, y0, y1 = grid_map.extent_m
    fig = plt.figure(figsize=(10.4, 8.0))
    side = 0.90 * 8.0 / 10.4
    ax = fig.add_axes((0.06, 0.06, side, 0.86))
    ax.set_facecolor(style.OBSTACLE_COLOUR)

    belief = geo.grid_of(result.final_belief)
    gx0, gy0 = grid_map.origin_m
    bext = (gx0, gx0 + geo.shape[1] * geo.resolution_m, gy0, gy0 + geo.shape[0] * geo.resolution_m)
    ax.imshow(style.belief_rgb(belief), origin="lower", extent=bext, interpolation="nearest")
    ax.imshow(
        style.obstacle_rgba(grid_map.occupied), origin="lower", extent=(x0, x1, y0, y1),
        interpolation="nearest",
    )  # fmt: skip

    occlusion = result.scenario.sensor.occlusion
    ranges = result.agent_range_m
    for a in range(result.agent_xy.shape[1]):
        xy, colour = result.agent_xy[:, a], style.agent_colour(a)
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.2, alpha=0.9)
        ax.plot(*xy[0], marker="o", mfc="none", mec=colour, ms=7, mew=1.4)
        if ranges is not None:
            fp = style.footprint_polygon(
                grid_map.occupied, grid_map.origin_m, grid_map.resolution_m, xy[-1],
                float(ranges[a]), occlusion,
            )  # fmt: skip
            ax.fill(fp[:, 0], fp[:, 1], facecolor=colour + "40", edgecolor=colour, lw=0.6)
        ax.plot(*xy[-1], marker="o", color=colour, ms=8, mec="white", mew=1.0)
    for k in range(result.target_xy.shape[1]):
        xy = result.target_xy[:, k]
        ax.plot(xy[:, 0], xy[:, 1], color=style.TARGET_COLOUR, lw=1.0, alpha=0.9)
        seen = xy[np.isfinite(xy[:, 0])]
        if not seen.size:
            continue
        if np.isfinite(result.clear_s[k]):
            ax.plot(*seen[-1], marker="*", color=style.CLEARED_COLOUR, ms=13, mec="white",
                    mew=0.6, ls="none")  # fmt: skip
        else:
            ax.plot(*seen[-1], marker="D", color=style.TARGET_COLOUR, ms=6, mec="white",
                    mew=0.8, ls="none")  # fmt: skip
    if result.reports:
        z = np.array([r.z for r in result.reports])
        lost = np.array([r.lost for r in result.reports])
        ax.plot(z[~lost, 0], z[~lost, 1], "x", color=style.REPORT_COLOUR, ms=6, mew=1.5,
                ls="none")  # fmt: skip
        ax.plot(z[lost, 0], z[lost, 1], "x", color=style.LOST_REPORT_COLOUR, ms=5, mew=0.8,
                alpha=0.6, ls="none")  # fmt: skip
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    m = result.metrics
    track = m["mean_tracking_time_s"]
    ax.set_title(
        f"{m['method']} on {m['env']}: {m['agents']} agents, {m['targets']} targets, "
        f"seed {m['seed']}\n"
        f"mission {m['mission_time_s']:.1f} s ({'complete' if m['completed'] else 'cap reached'}), "
        f"tracked {100 * m['tracked_ratio']:.0f}%, "
        f"tracking {'-' if track is None else f'{track:.1f} s'}, "
        f"distance {m['mean_distance_m']:.1f} m",
        fontsize=9.5,
    )
    add_legend(fig, ax, bbox_to_anchor=(0.06 + side + 0.01, 0.92))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
