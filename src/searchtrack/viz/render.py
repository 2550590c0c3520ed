"""A picture of one mission: map, final search belief, agent and target paths, clears, reports."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from searchtrack.belief.search_grid import entropy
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

    The search belief is drawn as certainty, 1 − H(p)/log 2: cells seen recently (known empty)
    are light, unknown cells dark; cells believed occupied are tinted orange. Agent paths are
    blue, target paths red, cleared targets magenta stars, third-party reports grey crosses
    (hollow when the report was lost on the way).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    path = render_path(path, "picture")
    geo, grid_map = result.geometry, result.map
    x0, x1, y0, y1 = grid_map.extent_m
    fig, ax = plt.subplots(figsize=(7.2, 7.6))
    ax.set_facecolor("black")

    p = result.final_belief
    certainty = 1.0 - entropy(p) / np.log(2.0)
    occupied_like = np.where(p > 0.5, certainty, np.nan)
    empty_like = np.where(p <= 0.5, certainty, np.nan)
    gx0, gy0 = grid_map.origin_m
    bext = (gx0, gx0 + geo.shape[1] * geo.resolution_m, gy0, gy0 + geo.shape[0] * geo.resolution_m)
    ax.imshow(
        geo.grid_of(empty_like),
        origin="lower",
        extent=bext,
        cmap="Greys_r",
        vmin=0,
        vmax=1,
        interpolation="nearest",
        alpha=0.9,
    )
    ax.imshow(
        geo.grid_of(occupied_like),
        origin="lower",
        extent=bext,
        cmap="Oranges",
        vmin=0,
        vmax=1,
        interpolation="nearest",
        alpha=0.9,
    )
    obstacles = np.where(grid_map.occupied, 1.0, np.nan)
    ax.imshow(
        obstacles,
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap=ListedColormap(["#3b4a5a"]),
        interpolation="nearest",
    )

    for a in range(result.agent_xy.shape[1]):
        xy = result.agent_xy[:, a]
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            color="#1f6fff",
            lw=1.2,
            alpha=0.9,
            label="agent paths" if a == 0 else None,
        )
        ax.plot(*xy[0], marker="o", color="#1f6fff", ms=5, mec="white", mew=0.6)
        ax.plot(*xy[-1], marker="^", color="#1f6fff", ms=6, mec="white", mew=0.6)
    for k in range(result.target_xy.shape[1]):
        xy = result.target_xy[:, k]
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            color="#e8262a",
            lw=1.0,
            alpha=0.9,
            label="target paths" if k == 0 else None,
        )
        ax.plot(*xy[0], marker="o", color="#e8262a", ms=4)
        if np.isfinite(result.clear_s[k]):
            last = xy[np.isfinite(xy[:, 0])][-1]
            ax.plot(
                *last,
                marker="*",
                color="magenta",
                ms=13,
                mec="white",
                mew=0.6,
                ls="none",
                label="cleared" if not np.isfinite(result.clear_s[:k]).any() else None,
            )
    if result.reports:
        z = np.array([r.z for r in result.reports])
        lost = np.array([r.lost for r in result.reports])
        if (~lost).any():
            ax.plot(
                z[~lost, 0],
                z[~lost, 1],
                "x",
                color="#bbbbbb",
                ms=6,
                mew=1.5,
                ls="none",
                label="third-party reports",
            )
        if lost.any():
            ax.plot(
                z[lost, 0],
                z[lost, 1],
                "x",
                color="#777777",
                ms=5,
                mew=0.8,
                ls="none",
                label="lost reports",
            )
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
    from matplotlib.patches import Patch

    handles, _ = ax.get_legend_handles_labels()
    handles.append(Patch(color="#d9d9d9", label="belief: seen empty (light) to unknown (dark)"))
    if (p > 0.5).any():
        handles.append(Patch(color="#f08c3c", label="belief: target likely"))
    ax.legend(handles=handles, loc="upper right", fontsize=7.5, framealpha=0.85)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
