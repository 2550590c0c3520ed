"""The PettingZoo ``ParallelEnv``: every robot of a scenario is a learning agent.

Agents are named ``"agent_0"`` .. ``"agent_{n-1}"``. Observations, actions, the decision period,
rewards and ends are described in :mod:`searchtrack.envs.observation` and
:mod:`searchtrack.envs.core`. ``infos[agent]["action_mask"]`` repeats the observation's mask.
``reset(seed=s)`` runs the mission of seed ``s`` (the same mission as
``run_mission(scenario, seed=s)``); a later ``reset()`` without a seed draws the next mission
seed from a generator seeded by the last one given. :meth:`SearchTrackParallelEnv.state` is the
team's joint state for centralised critics: every agent's own state vector, stacked — what the
agents know between them, never the engine's truth.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from searchtrack.envs.core import EnvSpec, MissionDriver
from searchtrack.envs.observation import STATE_DIM
from searchtrack.envs.spaces import action_space, observation_space
from searchtrack.errors import ConfigError
from searchtrack.scenario import Scenario


class MissionSeeds:
    """Mission seeds for successive resets: the one given, else the next from a generator."""

    def __init__(self, default: int) -> None:
        self.default = default
        self.rng: np.random.Generator | None = None

    def next(self, seed: int | None) -> int:
        """The mission seed of this reset."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
            return int(seed)
        if self.rng is None:
            self.rng = np.random.default_rng(self.default)
            return self.default
        return int(self.rng.integers(2**31 - 1))


class SearchTrackParallelEnv(ParallelEnv):  # type: ignore[misc]
    """Multi-robot search and track as a PettingZoo ``ParallelEnv`` (one agent per robot).

    Args:
        scenario: a :class:`~searchtrack.Scenario` or a dict of its fields (any map, team size).
        config: :class:`~searchtrack.envs.core.EnvSpec` or a dict of its fields.
        render_mode: None or ``"rgb_array"``.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "searchtrack_v0",
        "render_modes": ["rgb_array"],
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: Scenario | Mapping[str, Any] | None = None,
        config: EnvSpec | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode {render_mode!r}: only None or 'rgb_array'")
        self.render_mode = render_mode
        from searchtrack.envs.core import scenario_of

        sc = scenario_of(scenario)
        n = sc.agents.count
        self.driver = MissionDriver(sc, list(range(n)), None, config)
        self.possible_agents = [f"agent_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        self._obs_space = observation_space(self.driver.spec.options)
        self._act_space = action_space(self.driver.spec.options)
        self._seeds = MissionSeeds(sc.seed)
        self.state_space = spaces.Box(0.0, 1.0, (n * STATE_DIM,), dtype=np.float32)
        self._last_obs: dict[str, Any] = {}

    def observation_space(self, agent: str) -> spaces.Space:  # type: ignore[override]
        """The observation space of ``agent`` (the same for all)."""
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:  # type: ignore[override]
        """The action space of ``agent`` (the same for all)."""
        return self._act_space

    def _infos(self) -> dict[str, dict[str, Any]]:
        return {name: self.driver.info(self._index[name]) for name in self.agents}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """Start a mission; the agents' first observations and infos."""
        obs = self.driver.reset(self._seeds.next(seed))
        self.agents = list(self.possible_agents)
        self._last_obs = {f"agent_{a}": o for a, o in obs.items()}
        return dict(self._last_obs), self._infos()

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """One decision of every agent, then one decision period of the mission."""
        if not self.agents:
            raise RuntimeError("the mission is over: reset the environment")
        unknown = [k for k in actions if k not in self._index]
        if unknown:
            raise ValueError(f"actions for unknown agents {unknown}; agents: {self.agents}")
        obs, rew, terminated, truncated = self.driver.step(
            {self._index[k]: v for k, v in actions.items()}
        )
        names = list(self.agents)
        out_obs = {k: obs[self._index[k]] for k in names}
        self._last_obs = dict(out_obs)
        out_rew = {k: rew[self._index[k]] for k in names}
        infos = self._infos()
        terms = dict.fromkeys(names, terminated)
        truncs = dict.fromkeys(names, truncated)
        if terminated or truncated:
            self.agents = []
        return out_obs, out_rew, terms, truncs, infos

    def render(self) -> np.ndarray | None:
        """An RGB frame of the mission (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array" or self.driver.mission is None:
            return None
        return self.driver.frame()

    def close(self) -> None:
        """Nothing to release."""

    def state(self) -> np.ndarray:
        """(n · STATE_DIM,) every agent's latest ``state`` vector, in agent order: the team's
        joint knowledge (for centralised critics), built from the agents' observations only.

        Raises:
            RuntimeError: before the first :meth:`reset`.
        """
        if not self._last_obs:
            raise RuntimeError("no state before the first reset")
        parts = [self._last_obs[name]["state"] for name in self.possible_agents]
        return np.concatenate(parts).astype(np.float32)


def parallel_env(
    scenario: Scenario | Mapping[str, Any] | None = None,
    config: EnvSpec | Mapping[str, Any] | None = None,
    render_mode: str | None = None,
) -> SearchTrackParallelEnv:
    """A :class:`SearchTrackParallelEnv` over ``scenario``."""
    return SearchTrackParallelEnv(scenario, config, render_mode)
