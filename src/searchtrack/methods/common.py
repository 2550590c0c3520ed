"""Agent-side pieces several methods share (built on :mod:`searchtrack.planning.evaluation`)."""

from __future__ import annotations

import numpy as np

from searchtrack.methods.base import AgentView, Command, MissionContext
from searchtrack.planning.evaluation import approach_velocity, path_toward


def close_in(
    ctx: MissionContext,
    view: AgentView,
    aim: np.ndarray,
    standoff_m: float,
    next_decision: float,
    shortcut: bool = True,
) -> tuple[Command | None, float]:
    """Head for ``aim`` [m]: straight at full speed, stopping ``standoff_m`` short, when the
    line is clear; otherwise along the grid path to it, planned again when the path is done or
    at ``next_decision`` [s] (then every ``replan_period_s``). Returns the command (None: keep
    the current path) and the next decision time. ``shortcut``: see :func:`path_toward`."""
    v = approach_velocity(ctx.planner, view.pose, aim, standoff_m, ctx.team.speed_mps, ctx.dt_s)
    if v is not None:
        return Command(velocity=v), next_decision
    if view.path_done or view.t >= next_decision:
        next_decision = view.t + ctx.replan_period_s
        path = path_toward(ctx.planner, view.pose, aim, shortcut)
        if len(path):
            return Command(path=path), next_decision
    return None, next_decision
