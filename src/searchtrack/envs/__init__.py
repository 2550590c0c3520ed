"""Learning environments over the benchmark (needs the ``rl`` extra for the env classes).

- :func:`parallel_env` — a PettingZoo ``ParallelEnv``, one agent per robot;
- :func:`single_agent_env` — a Gymnasium env, one robot learning among teammates that run a
  registered method.

Observations and actions: :mod:`searchtrack.envs.observation`; decision period, rewards and
ends: :mod:`searchtrack.envs.core`. PettingZoo and Gymnasium are imported only when one of the
env classes is asked for, so the ``rl-policy`` method (which shares the observation code) runs
without them.
"""

from __future__ import annotations

from typing import Any

from searchtrack.envs.core import EnvSpec, MissionDriver, RewardSpec
from searchtrack.envs.observation import ObservationBuilder, OptionController, OptionSpec

_LAZY = {
    "parallel_env": "searchtrack.envs.parallel",
    "SearchTrackParallelEnv": "searchtrack.envs.parallel",
    "single_agent_env": "searchtrack.envs.single",
    "SingleAgentEnv": "searchtrack.envs.single",
}

__all__ = [
    "EnvSpec",
    "MissionDriver",
    "ObservationBuilder",
    "OptionController",
    "OptionSpec",
    "RewardSpec",
    "SearchTrackParallelEnv",
    "SingleAgentEnv",
    "parallel_env",
    "single_agent_env",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        try:
            module = importlib.import_module(_LAZY[name])
        except ModuleNotFoundError as exc:
            raise ImportError(
                f"searchtrack.envs.{name} needs the rl extra: pip install 'searchtrack[rl]' "
                f"({exc.name} is missing)"
            ) from None
        return getattr(module, name)
    raise AttributeError(f"module 'searchtrack.envs' has no attribute {name!r}")
