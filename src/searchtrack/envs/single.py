"""The Gymnasium env: one robot learns while its teammates run a registered method.

Observations, actions, the decision period, rewards and ends as in the parallel env
(:mod:`searchtrack.envs.observation`, :mod:`searchtrack.envs.core`); ``info["action_mask"]``
repeats the observation's mask, and ``action_space.sample()`` draws among the goals offered
now (:class:`~searchtrack.envs.spaces.OfferedDiscrete`); a masked-out action is refused.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from searchtrack.envs.core import EnvSpec, MissionDriver, scenario_of
from searchtrack.envs.parallel import MissionSeeds
from searchtrack.envs.spaces import OfferedDiscrete, observation_space
from searchtrack.errors import ConfigError
from searchtrack.scenario import Scenario


class SingleAgentEnv(gym.Env):  # type: ignore[type-arg]
    """Agent ``learner`` of ``scenario`` learns; the others run method ``teammates``.

    Args:
        scenario: a :class:`~searchtrack.Scenario` or a dict of its fields.
        learner: index of the learning agent (0 .. n − 1).
        teammates: a registered method name for the other agents (their HQ part runs too; it
            gets no answer when it asks the learner for a bid).
        config: :class:`~searchtrack.envs.core.EnvSpec` or a dict of its fields.
        render_mode: None or ``"rgb_array"``.
    """

    metadata = {"render_modes": ["rgb_array"]}  # noqa: RUF012 (gymnasium declares it so)

    def __init__(
        self,
        scenario: Scenario | Mapping[str, Any] | None = None,
        learner: int = 0,
        teammates: str = "hybrid-plus",
        config: EnvSpec | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode {render_mode!r}: only None or 'rgb_array'")
        if isinstance(learner, bool) or not isinstance(learner, int | np.integer):
            raise ConfigError(f"learner must be an agent index, not {learner!r}")
        sc = scenario_of(scenario)
        self.render_mode = render_mode
        self.learner = int(learner)
        self.driver = MissionDriver(sc, [self.learner], teammates, config)
        self.observation_space = observation_space(self.driver.spec.options)
        self._actions = OfferedDiscrete(self.driver.spec.options.n_slots)
        self.action_space = self._actions
        self._seeds = MissionSeeds(sc.seed)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start a mission; the learner's first observation and info."""
        super().reset(seed=seed)
        obs = self.driver.reset(self._seeds.next(seed))
        self._actions.offered = obs[self.learner]["action_mask"]
        return obs[self.learner], self.driver.info(self.learner)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        """One decision of the learner, then one decision period of the mission."""
        obs, rew, terminated, truncated = self.driver.step({self.learner: action})
        self._actions.offered = obs[self.learner]["action_mask"]
        return (
            obs[self.learner],
            rew[self.learner],
            terminated,
            truncated,
            self.driver.info(self.learner),
        )

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """An RGB frame of the mission (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array" or self.driver.mission is None:
            return None
        return self.driver.frame()


def single_agent_env(
    scenario: Scenario | Mapping[str, Any] | None = None,
    learner: int = 0,
    teammates: str = "hybrid-plus",
    config: EnvSpec | Mapping[str, Any] | None = None,
    render_mode: str | None = None,
) -> SingleAgentEnv:
    """A :class:`SingleAgentEnv`: agent ``learner`` learns, the others run ``teammates``."""
    return SingleAgentEnv(scenario, learner, teammates, config, render_mode)
