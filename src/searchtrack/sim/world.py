"""A mission's world as its scenario and seed make it: the map, the team's drawn parameters,
the reporters' and the start positions (SPEC 2, 3, 11). Every draw comes from the named streams
of :mod:`searchtrack.sim.rng`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from searchtrack.errors import ConfigError
from searchtrack.scenario import Scenario
from searchtrack.sensing.sensor import TeamParams
from searchtrack.sim.rng import stream
from searchtrack.world.builtin import load_env
from searchtrack.world.generators import generated_map
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.loaders import load_map
from searchtrack.world.planner import GridPlanner

#: Minimum distance between spawn positions [m].
SPAWN_SEPARATION_M = 1.0


def scenario_map(scenario: Scenario) -> OccupancyMap:
    """The map a scenario names (built-in environment, file or generated map; a generated map
    is built once per process and named by its label)."""
    spec = scenario.map
    if spec.file is not None:
        return load_map(spec.file, spec.resolution_m)
    if spec.generator is not None:
        return generated_map(spec.generator, int(spec.generator_seed or 0), spec.params)
    return load_env(str(spec.env))


@dataclass(frozen=True)
class DrawnTeam:
    """The team's and the reporters' parameters drawn from the ``team`` stream.

    Attributes:
        params: each agent's range, α, σ_o (and the shared β, localisation noise, speed).
        reporter_sigma_m: (E,) each reporter's noise σ_e [m].
        unreliable: (E,) which reporters are unreliable (engine side only).
    """

    params: TeamParams
    reporter_sigma_m: np.ndarray
    unreliable: np.ndarray


def draw_team(scenario: Scenario) -> DrawnTeam:
    """Draw the agents' heterogeneous parameters and the reporters' (SPEC 2)."""
    sc = scenario
    n = sc.agents.count
    rng = stream(sc.seed, "team")
    a = sc.agents
    params = TeamParams(
        range_m=rng.uniform(*a.range_m, size=n),
        miss_prob=rng.uniform(*a.miss_prob, size=n),
        noise_at_1m_m=rng.uniform(*a.noise_at_1m_m, size=n),
        false_positive_prob=sc.sensor.false_positive_prob,
        localization_sigma_m=a.localization_sigma_m,
        speed_mps=a.speed_mps,
    )
    rp = sc.reporters
    sigma = rng.uniform(*rp.noise_m, size=rp.count)
    unreliable = np.zeros(rp.count, dtype=bool)
    unreliable[: rp.unreliable] = True
    rng.shuffle(unreliable)
    return DrawnTeam(params, sigma, unreliable)


def draw_starts(scenario: Scenario, planner: GridPlanner) -> tuple[np.ndarray, np.ndarray]:
    """Agent (n, 2) and target (m, 2) start positions [m] from the position seed: in the main
    free component, at least :data:`SPAWN_SEPARATION_M` apart."""
    n, m = scenario.agents.count, scenario.targets.count
    capacity = planner.capacity(SPAWN_SEPARATION_M)
    if n + m > capacity:
        raise ConfigError(
            f"{planner.map.name}: {n} agents and {m} targets do not fit in the free space "
            f"(room for about {capacity} points {SPAWN_SEPARATION_M} m apart)"
        )
    rng = stream(scenario.effective_positions_seed, "positions")
    agent_xy = planner.sample_free(rng, n, SPAWN_SEPARATION_M)
    target_xy = planner.sample_free(rng, m, SPAWN_SEPARATION_M, avoid=agent_xy)
    return agent_xy, target_xy


def seal(*objs: object) -> None:
    """Make the arrays of the static world read-only: the map, the planner, the belief geometry
    and what they cache (road map, footprints, coverage tours). Methods are handed these very
    objects (building copies would double every map's set-up), so this keeps a method from
    changing what the engine's sensors and kinematics use (walls, footprints)."""
    seen: set[int] = set()
    stack: list[object] = list(objs)
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, np.ndarray):
            obj.flags.writeable = False
        elif isinstance(obj, dict):
            stack.extend(obj.values())
        elif isinstance(obj, list | tuple):
            stack.extend(obj)
        elif type(obj).__module__.startswith(("searchtrack.world", "searchtrack.planning")):
            stack.extend(vars(obj).values())
