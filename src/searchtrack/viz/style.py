"""One look for every picture of a mission: the still (``--render``), the video frames and the
HTML viewer share these colours, this belief colour scale, this legend and these footprints.

- Agents: one colour each from :data:`AGENT_COLOURS` (cycled for larger teams), a disc at the
  agent's true position, its sensor footprint (the area within its range that its line of sight
  reaches, by :func:`footprint_polygon`) tinted in its colour, its recent path as a line.
- Targets: red diamonds; cleared targets magenta stars where they were cleared.
- Tracks: each agent's Kalman tracks as the mean and the 2σ ellipse of the position covariance
  in the agent's colour; HQ's fused tracks as black dashed ellipses.
- Third-party reports: grey crosses (faded when the report was lost on the way).
- HQ's assignments: a dashed line from an agent to where HQ last sent it.
- Search belief: the probability p that a cell holds a target, from light (seen empty, p = 0.1)
  through slate (unknown, 0.5) to orange (target likely, 0.9); obstacles near black.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from matplotlib.colors import LinearSegmentedColormap

#: Agent colours, in agent order (cycled); none is close to the target red or the belief scale.
AGENT_COLOURS = (
    "#1f6fff",
    "#19a34a",
    "#8e44ff",
    "#00b8d4",
    "#ff4fa3",
    "#9acd32",
    "#a0522d",
    "#008080",
    "#ffd000",
    "#3949ab",
)
TARGET_COLOUR = "#e8262a"
CLEARED_COLOUR = "#ff00ff"
HQ_TRACK_COLOUR = "#000000"
REPORT_COLOUR = "#c8c8c8"
LOST_REPORT_COLOUR = "#777777"
OBSTACLE_COLOUR = "#141a22"
#: Belief colour scale: (p, colour) anchors, linear between them (clamped outside).
BELIEF_STOPS = ((0.1, "#f4f6f8"), (0.5, "#4a5a70"), (0.9, "#ff8c1a"))
#: How long an agent's drawn path reaches back [s], and how long a report stays drawn [s].
PATH_TAIL_S = 30.0
REPORT_SHOW_S = 10.0
#: Number of rays of a drawn sensor footprint.
FOOTPRINT_RAYS = 72

#: The legend: (label, what is drawn) in the order shown; shared by every view.
LEGEND = (
    ("agent (one colour each)", "agent"),
    ("sensor footprint", "footprint"),
    ("agent path", "path"),
    ("target", "target"),
    ("cleared target", "cleared"),
    ("track: mean and 2σ ellipse", "track"),
    ("HQ's fused track", "hq-track"),
    ("third-party report", "report"),
    ("report lost on the way", "lost-report"),
    ("HQ assignment", "assignment"),
)


def agent_colour(a: int) -> str:
    """Colour of agent ``a``."""
    return AGENT_COLOURS[a % len(AGENT_COLOURS)]


def hex_rgb(colour: str) -> tuple[int, int, int]:
    """``"#rrggbb"`` as three 0–255 integers."""
    c = colour.lstrip("#")
    return (int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16))


def belief_rgb(p: np.ndarray) -> np.ndarray:
    """Colours (…, 3) uint8 of belief probabilities ``p`` on the shared scale (NaN: black)."""
    p = np.asarray(p, dtype=float)
    xs = np.array([s[0] for s in BELIEF_STOPS])
    cols = np.array([hex_rgb(s[1]) for s in BELIEF_STOPS], dtype=float)
    q = np.clip(np.nan_to_num(p, nan=xs[0]), xs[0], xs[-1])
    out = np.stack([np.interp(q, xs, cols[:, j]) for j in range(3)], axis=-1)
    out[np.isnan(p)] = hex_rgb(OBSTACLE_COLOUR)
    return np.rint(out).astype(np.uint8)


def obstacle_rgba(occupied: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 overlay: obstacles opaque in :data:`OBSTACLE_COLOUR`, free cells clear."""
    out = np.zeros((*occupied.shape, 4), dtype=np.uint8)
    out[occupied] = (*hex_rgb(OBSTACLE_COLOUR), 255)
    return out


def belief_colormap() -> LinearSegmentedColormap:
    """The belief scale as a matplotlib colormap over p in [0, 1] (for colour bars)."""
    from matplotlib.colors import LinearSegmentedColormap

    anchors = [(0.0, BELIEF_STOPS[0][1]), *BELIEF_STOPS, (1.0, BELIEF_STOPS[-1][1])]
    return LinearSegmentedColormap.from_list("searchtrack-belief", anchors)


def footprint_polygon(
    occupied: np.ndarray,
    origin_m: tuple[float, float] | list[float],
    resolution_m: float,
    xy: np.ndarray,
    range_m: float,
    occlusion: bool = True,
    rays: int = FOOTPRINT_RAYS,
) -> np.ndarray:
    """(rays, 2) outline of what a sensor at ``xy`` sees: along each ray, up to ``range_m`` or
    the first obstacle cell (with ``occlusion``), sampled every half cell [m]."""
    ang = np.linspace(0.0, 2.0 * np.pi, rays, endpoint=False)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    if not occlusion:
        return np.asarray(xy, dtype=float) + range_m * d
    step = 0.5 * resolution_m
    s = np.arange(1, int(np.ceil(range_m / step)) + 1) * step
    s = np.minimum(s, range_m)
    pts = np.asarray(xy, dtype=float)[None, None, :] + s[None, :, None] * d[:, None, :]
    col = np.floor((pts[..., 0] - origin_m[0]) / resolution_m).astype(np.int64)
    row = np.floor((pts[..., 1] - origin_m[1]) / resolution_m).astype(np.int64)
    h, w = occupied.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    blocked = ~inside
    blocked[inside] = occupied[row[inside], col[inside]]
    first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), s.size)
    reach = np.where(first > 0, s[np.maximum(first - 1, 0)], 0.0)
    reach = np.where(first >= s.size, range_m, reach)
    return np.asarray(xy, dtype=float) + reach[:, None] * d


def ellipse_2sigma(
    pxx: ArrayLike, pxy: ArrayLike, pyy: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Width (major axis), height [m] and angle of the major axis [deg] of the 2σ ellipses of
    2×2 position covariances [[pxx, pxy], [pxy, pyy]], batched (closed-form eigenvalues)."""
    pxx, pxy, pyy = (np.asarray(v, dtype=float) for v in (pxx, pxy, pyy))
    mid = 0.5 * (pxx + pyy)
    rad = np.hypot(0.5 * (pxx - pyy), pxy)
    major, minor = np.maximum(mid + rad, 0.0), np.maximum(mid - rad, 0.0)
    angle = np.degrees(0.5 * np.arctan2(2.0 * pxy, pxx - pyy))
    return 4.0 * np.sqrt(major), 4.0 * np.sqrt(minor), angle


def ellipse_outline(pxx: float, pxy: float, pyy: float, points: int = 32) -> np.ndarray:
    """(points, 2) outline of the 2σ ellipse of a position covariance, about the origin [m]."""
    w, h, deg = ellipse_2sigma(pxx, pxy, pyy)
    ang = np.linspace(0.0, 2.0 * np.pi, points, endpoint=False)
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    ex, ey = 0.5 * w * np.cos(ang), 0.5 * h * np.sin(ang)
    return np.stack([c * ex - s * ey, s * ex + c * ey], axis=1)
