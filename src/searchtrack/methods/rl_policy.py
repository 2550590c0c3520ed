"""``rl-policy``: a learned goal-choosing policy (trained in :mod:`searchtrack.envs`).

Each agent runs the same network (:class:`~searchtrack.envs.policy.GoalScorer`). Every
decision period (the one it was trained with, from the weights' record) the agent builds its
observation from its own :class:`AgentView` — exactly as the learning environments do — and
takes the goal the network scores best among those offered (stay, intercept an own track, a
report hypothesis, a frontier cluster); between decisions its option controller follows that
goal (:mod:`searchtrack.envs.observation`). No HQ part, no messages of its own; the belief
layer shares beliefs through HQ. ``greedy = false`` draws goals from the policy with the
method's own random stream instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

from searchtrack.comms.messages import Message
from searchtrack.methods.base import (
    AgentPolicy,
    AgentView,
    Command,
    Method,
    MethodParams,
    MissionContext,
    register,
)

if TYPE_CHECKING:
    # Imported when the method is built, not when the registry is read: the network needs
    # torch, which no other method (nor a sweep worker that runs none of this) should load.
    from searchtrack.envs.core import EnvSpec
    from searchtrack.envs.policy import GoalScorer


class RLPolicyParams(MethodParams):
    """Parameters of ``rl-policy``."""

    weights: str | None = None  # .npz written by examples/train_ppo.py; None: the shipped one
    greedy: bool = True  # take the best-scored goal (False: draw from the policy)


class RLPolicyAgent(AgentPolicy):
    """One agent of ``rl-policy``: decides from its own view through the shared network."""

    def __init__(self, net: GoalScorer, spec: EnvSpec, greedy: bool) -> None:
        self.net = net
        self.spec = spec
        self.greedy = greedy

    def reset(self, ctx: MissionContext, index: int) -> None:
        from searchtrack.envs.core import LearnerAgent

        self.ctx = ctx
        self.part = LearnerAgent(ctx, self.spec.options)
        self.every = max(1, round(self.spec.decision_period_s / ctx.dt_s))

    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        if view.step % self.every:
            return self.part.controller.command(view)
        obs = self.part.observe(view)
        slot = self.net.act(obs, None if self.greedy else self.ctx.rng)
        assert self.part.cand is not None
        return self.part.controller.start(view, self.part.cand, slot)


@register
class RLPolicyMethod(Method[RLPolicyParams]):
    """A learned policy choosing among planner-offered goals."""

    name = "rl-policy"
    Params = RLPolicyParams
    _cache: ClassVar[dict[str, tuple[GoalScorer, EnvSpec]]] = {}

    def __init__(self, params: RLPolicyParams | None = None) -> None:
        from searchtrack.envs.core import EnvSpec
        from searchtrack.envs.policy import load_policy

        super().__init__(params)
        w = Path(self.params.weights) if self.params.weights else None
        key = f"{w.resolve()}@{w.stat().st_mtime_ns}" if w is not None and w.exists() else str(w)
        if key not in self._cache:
            net, meta = load_policy(self.params.weights)
            self._cache[key] = (net, EnvSpec.build(meta.get("env", {})))
        self.net, self.spec = self._cache[key]

    def agent(self) -> AgentPolicy:
        return RLPolicyAgent(self.net, self.spec, self.params.greedy)
