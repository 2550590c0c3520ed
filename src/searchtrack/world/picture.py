"""A picture of a map: obstacles, free space, axes in metres and a scale bar."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from searchtrack.files import check_output_file
from searchtrack.world.grid import OccupancyMap

PICTURE_SUFFIXES = (".png", ".pdf", ".svg")
"""Formats :func:`draw_map` writes, by file extension."""


def picture_path(path: str | Path, flag: str = "--out") -> Path:
    """The file a map picture given as ``path`` goes to, checked before any work: a known
    extension (:data:`PICTURE_SUFFIXES`), a writable place; a folder gets ``map.png``."""
    return check_output_file(path, flag, PICTURE_SUFFIXES, "map.png")


def scale_bar_m(width_m: float) -> float:
    """A round length (1, 2 or 5 times a power of ten) [m] near a fifth of ``width_m``."""
    target = max(width_m / 5.0, 1e-9)
    power = 10.0 ** math.floor(math.log10(target))
    return min((f * power for f in (1.0, 2.0, 5.0, 10.0)), key=lambda v: abs(v - target))


def draw_map(
    grid_map: OccupancyMap,
    path: str | Path,
    title: str | None = None,
    blocked: np.ndarray | None = None,
    dpi: int = 130,
) -> Path:
    """Draw ``grid_map`` to an image file (format from the suffix) and return its path.

    Obstacles are dark, free space white; ``blocked`` (an inflated grid, optional) shows the
    cells a robot's planner keeps out of in light grey. A scale bar in metres sits in the lower
    left corner, the axes are in metres.

    Raises:
        ConfigError: the path is refused by :func:`picture_path` (checked before drawing).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    path = picture_path(path, "picture")
    x0, x1, y0, y1 = grid_map.extent_m
    w_m, h_m = grid_map.size_m
    aspect = h_m / max(w_m, 1e-9)
    fig, ax = plt.subplots(figsize=(7.2, min(max(7.2 * aspect, 2.5), 12.0) + 0.6))
    shade = grid_map.occupied.astype(float) * 2.0
    if blocked is not None:
        shade = np.where(blocked & ~grid_map.occupied, 1.0, shade)
    ax.imshow(
        shade,
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap=ListedColormap(["white", "#c8c8c8", "#2b2b2b"]),
        vmin=0,
        vmax=2,
        interpolation="nearest",
    )
    bar = scale_bar_m(w_m)
    ax.add_artist(
        AnchoredSizeBar(
            ax.transData,
            bar,
            f"{bar:g} m",
            "lower left",
            pad=0.4,
            color="tab:red",
            frameon=True,
            size_vertical=max(h_m / 150.0, grid_map.resolution_m),
        )
    )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_title(title or grid_map.name)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
