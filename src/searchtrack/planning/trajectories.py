"""Candidate trajectories and the constrained objective of the proposed method (SPEC 8), as pure
functions any method can reuse.

- :func:`velocity_rollouts` — constant-velocity samples over a horizon;
- :func:`pursuit_positions` / :func:`heading_velocity` — heading each step for a (moving) aim
  point at full speed and stopping ``standoff_m`` short of it;
- :func:`positions_along` — where a point following a polyline at constant speed is at given
  times;
- :func:`cap_step_speed` — a predicted path with each step held to a speed bound;
- :func:`spread_distance` — D(τ), the smallest distance of each candidate to other agents' plans;
- :func:`constrained_objective` — ``w·Ĵ_explore + (1 − w)·Ĵ_exploit`` under the spread
  constraint ``D(τ) ≥ D_thre``, relaxed step by step when no candidate meets it.
"""

from __future__ import annotations

import numpy as np


def velocity_rollouts(pose: np.ndarray, velocities: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Positions (K, H, 2) [m] of an agent at ``pose`` moving with each of ``velocities`` (K, 2)
    [m/s] for ``times_s`` (H,) [s] from now."""
    return pose[None, None, :] + velocities[:, None, :] * times_s[None, :, None]


def pursuit_positions(
    pose: np.ndarray, aims: np.ndarray, step_m: float, standoff_m: float
) -> np.ndarray:
    """Positions (H, 2) [m] of an agent that moves, each step, up to ``step_m`` toward that
    step's aim point ``aims[i]`` and stops ``standoff_m`` short of it."""
    out = np.empty_like(aims)
    pos = pose.astype(float).copy()
    for i, goal in enumerate(aims):
        d = goal - pos
        gap = float(np.hypot(d[0], d[1]))
        move = min(step_m, max(gap - standoff_m, 0.0))
        if gap > 1e-9:
            pos = pos + d * (move / gap)
        out[i] = pos
    return out


def heading_velocity(
    pose: np.ndarray,
    point: np.ndarray,
    standoff_m: float,
    speed_mps: float,
    dt_s: float,
    tol_m: float = 0.0,
) -> np.ndarray:
    """Velocity (2,) [m/s] straight toward ``point``, slowing so as to stop ``standoff_m`` short
    of it within a step; zero once within ``standoff_m + tol_m``."""
    d = np.asarray(point, dtype=float) - pose
    gap = float(np.hypot(d[0], d[1]))
    if gap <= standoff_m + tol_m:
        return np.zeros(2)
    return d / gap * min(speed_mps, (gap - standoff_m) / dt_s)


def positions_along(path: np.ndarray, distances_m: np.ndarray) -> np.ndarray:
    """Points (len(distances), 2) [m] at arc lengths ``distances_m`` along polyline ``path``
    (clipped to its end)."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    want = np.minimum(distances_m, s[-1])
    return np.stack([np.interp(want, s, path[:, 0]), np.interp(want, s, path[:, 1])], 1)


def cap_step_speed(start: np.ndarray, path: np.ndarray, max_step_m: float) -> np.ndarray:
    """``path`` (H, 2) from ``start`` (2,) with each step shortened to at most ``max_step_m``
    (directions kept)."""
    steps = np.diff(np.vstack([start[None], path]), axis=0)
    norm = np.hypot(steps[:, 0], steps[:, 1])
    steps *= np.minimum(1.0, max_step_m / np.maximum(norm, 1e-12))[:, None]
    return start + np.cumsum(steps, axis=0)


def spread_distance(candidates: np.ndarray, others: np.ndarray) -> np.ndarray:
    """D(τ) of each candidate: the smallest distance [m] between its points (K, H, 2) — or goal
    points (K, 2) — and the other agents' planned positions ``others`` (N, 2); ∞ alone."""
    if len(others) == 0:
        return np.full(len(candidates), np.inf)
    if candidates.ndim == 2:
        return np.hypot(*(candidates[:, None] - others[None]).transpose(2, 0, 1)).min(axis=1)
    d = np.hypot(*(candidates[:, :, None, :] - others[None, None]).transpose(3, 0, 1, 2))
    return d.min(axis=(1, 2))


def constrained_objective(
    w: float,
    j_explore: np.ndarray,
    j_exploit: np.ndarray,
    spread_m: np.ndarray,
    d_thre_m: float,
) -> np.ndarray:
    """``w·Ĵ_explore + (1 − w)·Ĵ_exploit`` per candidate, Ĵ = J / max J (0 when all are 0), and
    −inf for candidates that break the spread constraint at the strictest of the levels
    D_thre, D_thre/2 and 0 that some candidate meets (SPEC 8: relax rather than stop)."""

    def norm(j: np.ndarray) -> np.ndarray:
        top = float(j.max()) if j.size else 0.0
        return j / top if top > 0 else np.zeros_like(j)

    value = w * norm(j_explore) + (1 - w) * norm(j_exploit)
    for level in (d_thre_m, d_thre_m / 2, 0.0):
        ok = spread_m >= level
        if ok.any():
            return np.where(ok, value, -np.inf)
    return value
