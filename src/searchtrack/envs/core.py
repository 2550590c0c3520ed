"""The engine side of the learning environments: a mission driven one decision at a time.

:class:`MissionDriver` holds a :class:`~searchtrack.sim.engine.Mission` in which the learning
agents are driven from outside (``Mission.step(commands)``) and every other agent runs a
registered method. It hands the learners' observation builders their :class:`AgentView` s
only; the rewards and the rendering are computed here, on the engine side, because they are
training signals and pictures, not things the agent knows.

**Decision period.** One environment step is one decision of every learner followed by
``decision_period_s / dt_s`` engine steps (default 2 s = 10 steps of 0.2 s), during which
each learner's :class:`~searchtrack.envs.observation.OptionController` runs its option (fewer
when the mission ends first). A goal reached early leaves the agent waiting for the next
decision; picking the goal it is already on keeps its path.

**Rewards** (per learner, summed over the period; weights in :class:`RewardSpec`):
``clear`` × targets cleared by the team in the period + ``info_gain_per_nat`` × the drop of the
entropy of the agent's own search belief [nats] (it includes what HQ shared into it) −
``time_per_s`` × the period's length [s].

**Ends.** ``terminated`` when every target is cleared; ``truncated`` when the mission's cap
(``cap_s``) is reached first.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from searchtrack.comms.messages import Message
from searchtrack.envs.observation import (
    Candidates,
    ObservationBuilder,
    OptionController,
    OptionSpec,
    belief_entropy,
)
from searchtrack.errors import ConfigError, UnknownNameError
from searchtrack.methods.base import (
    AgentPolicy,
    AgentView,
    Command,
    Method,
    MissionContext,
    make_method,
)
from searchtrack.scenario import Scenario, describe_validation_error
from searchtrack.sim.engine import Mission


class RewardSpec(BaseModel):
    """Reward weights (see :mod:`searchtrack.envs.core`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    clear: float = 5.0  # per target cleared by the team [1/target]
    info_gain_per_nat: float = 0.02  # per nat of own-belief entropy drop [1/nat]
    time_per_s: float = 0.05  # penalty per simulated second [1/s]


class EnvSpec(BaseModel):
    """Settings of the learning environments (typed; unknown keys rejected)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    decision_period_s: float = Field(2.0, gt=0.0)  # simulated time per env step [s]
    options: OptionSpec = Field(default_factory=OptionSpec)
    reward: RewardSpec = Field(default_factory=RewardSpec)

    @classmethod
    def build(cls, data: Mapping[str, Any] | EnvSpec | None) -> EnvSpec:
        """Validate ``data`` with a one-line error naming the bad key."""
        if isinstance(data, EnvSpec):
            return data
        try:
            return cls.model_validate(dict(data or {}))
        except ValidationError as exc:
            raise ConfigError(f"env config: {describe_validation_error(exc)}") from None


class _Idle(AgentPolicy):
    def reset(self, ctx: MissionContext, index: int) -> None:
        pass

    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        return None


class ExternalTeam(Method):  # type: ignore[type-arg]
    """The method of a team whose every agent is driven from outside (not registered): it
    shares beliefs through HQ like the built-in methods and has no HQ part."""

    name = "external"

    def agent(self) -> AgentPolicy:
        return _Idle()


class LearnerAgent:
    """One learning agent's side: its observation builder and option controller, fed views."""

    def __init__(self, ctx: MissionContext, spec: OptionSpec) -> None:
        self.builder = ObservationBuilder(ctx, spec)
        self.controller = OptionController(ctx, spec, self.builder)
        self.cand: Candidates | None = None
        self.entropy = 0.0  # of its search belief at the last observation [nats]

    def observe(self, view: AgentView) -> dict[str, np.ndarray]:
        """Offer candidates and build the observation for the next decision."""
        p = view.belief.search()
        self.entropy = belief_entropy(p)
        self.cand = self.builder.candidates(view, self.controller.current, p)
        return self.builder.observe(view, self.cand, p)


def scenario_of(scenario: Scenario | Mapping[str, Any] | None) -> Scenario:
    """A :class:`Scenario` from one or from a dict of its fields (default: ``Scenario()``)."""
    if scenario is None:
        return Scenario()
    if isinstance(scenario, Scenario):
        return scenario
    return Scenario.build(dict(scenario))


class MissionDriver:
    """A mission stepped one decision period at a time for the ``learners``.

    Args:
        scenario: the scenario (map, team, targets, radio, cap...).
        learners: indices of the agents driven by the learner(s).
        teammates: registered method of the other agents (None when every agent learns).
        config: :class:`EnvSpec` or a dict of its fields.
        render: keep what :meth:`frame` needs.
    """

    def __init__(
        self,
        scenario: Scenario | Mapping[str, Any] | None,
        learners: Sequence[int],
        teammates: str | None = None,
        config: EnvSpec | Mapping[str, Any] | None = None,
    ) -> None:
        self.scenario = scenario_of(scenario)
        self.spec = EnvSpec.build(config)
        n = self.scenario.agents.count
        self.learners = list(learners)
        for a in self.learners:
            if not 0 <= a < n:
                raise ConfigError(
                    f"learner index {a} is out of range: the team has agents 0..{n - 1}"
                )
        if len(set(self.learners)) != len(self.learners):
            raise ConfigError(f"learner indices repeat: {self.learners}")
        if teammates is None:
            if len(self.learners) != n:
                raise ConfigError("teammates: name a method for the agents that do not learn")
            self.method: Method[Any] = ExternalTeam()
        else:
            try:
                self.method = make_method(teammates)
            except UnknownNameError as exc:
                raise ConfigError(f"teammates: {exc}") from None
        self.steps_per_decision = max(1, round(self.spec.decision_period_s / self.scenario.dt_s))
        self.mission: Mission | None = None

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None) -> dict[int, dict[str, np.ndarray]]:
        """Start a mission (``seed`` None: the scenario's); the learners' first observations."""
        sc = self.scenario if seed is None else self.scenario.replace(seed=int(seed))
        self.mission = m = Mission(sc, self.method)
        self.parts = {a: LearnerAgent(m.ctx, self.spec.options) for a in self.learners}
        views = m.views
        return {a: self.parts[a].observe(views[a]) for a in self.learners}

    def check_action(self, agent: int, action: Any) -> int:
        """The slot of ``action``, or a ValueError saying why it is not allowed."""
        k = self.spec.options.n_slots
        try:
            slot = int(action)
        except (TypeError, ValueError):
            raise ValueError(f"agent {agent}: action {action!r} is not an integer slot") from None
        if slot != action or not 0 <= slot < k:
            raise ValueError(f"agent {agent}: action {action!r} is outside Discrete({k})")
        cand = self.parts[agent].cand
        assert cand is not None
        if not cand.mask[slot]:
            raise ValueError(f"agent {agent}: action {slot} is masked out now (no such goal)")
        return slot

    def step(
        self, actions: Mapping[int, Any]
    ) -> tuple[dict[int, dict[str, np.ndarray]], dict[int, float], bool, bool]:
        """Apply the learners' actions for one decision period.

        Returns the observations, the rewards, ``terminated`` (all targets cleared) and
        ``truncated`` (cap reached first).
        """
        m = self.mission
        if m is None or m.done:
            raise RuntimeError("the mission is over: reset the environment")
        missing = [a for a in self.learners if a not in actions]
        if missing:
            raise ValueError(f"no action for agents {missing}")
        slots = {a: self.check_action(a, actions[a]) for a in self.learners}
        cleared0 = int(np.count_nonzero(~np.isnan(m.clear_time)))
        t0 = m.t
        views = m.views
        commands: dict[int, Command] = {}
        for a in self.learners:
            part = self.parts[a]
            assert part.cand is not None
            cmd = part.controller.start(views[a], part.cand, slots[a])
            commands[a] = cmd if cmd is not None else Command()
        for k in range(self.steps_per_decision):
            if k:
                views = m.views
                commands = {}
                for a in self.learners:
                    cmd = self.parts[a].controller.command(views[a])
                    commands[a] = cmd if cmd is not None else Command()
            m.step(commands)
            if m.done:
                break
        views = m.views
        r = self.spec.reward
        cleared = int(np.count_nonzero(~np.isnan(m.clear_time))) - cleared0
        before = {a: self.parts[a].entropy for a in self.learners}
        obs = {a: self.parts[a].observe(views[a]) for a in self.learners}
        rewards = {}
        for a in self.learners:
            gain = before[a] - self.parts[a].entropy
            rewards[a] = float(
                r.clear * cleared + r.info_gain_per_nat * gain - r.time_per_s * (m.t - t0)
            )
        terminated = not m.targets.active.any()
        truncated = m.done and not terminated
        return obs, rewards, terminated, truncated

    def info(self, agent: int) -> dict[str, Any]:
        """What the engine reports about the mission for ``agent`` (not an observation)."""
        m = self.mission
        assert m is not None
        cand = self.parts[agent].cand
        return {
            "t_s": m.t,
            "cleared": int(np.count_nonzero(~np.isnan(m.clear_time))),
            "action_mask": None if cand is None else cand.mask.astype(np.int8),
        }

    # ------------------------------------------------------------------ picture
    def frame(self, pixels_per_cell: int = 4) -> np.ndarray:
        """An RGB picture (H, W, 3) uint8 of the mission now, north up: obstacles dark grey,
        HQ's search belief as shades of blue (deeper: likelier), agents green (learners
        orange), active targets red, the learners' own track estimates yellow."""
        m = self.mission
        assert m is not None
        geo = m.geometry
        p = m.perception.grid.values(m.perception.hq, m.t)
        grid = geo.grid_of(p, fill=np.nan)
        img = np.empty((*geo.shape, 3), dtype=np.float64)
        shade = np.nan_to_num(grid, nan=0.0)[..., None]
        img[:] = (1.0 - shade) * np.array([1.0, 1.0, 1.0]) + shade * np.array([0.1, 0.3, 0.9])
        img[np.isnan(grid)] = (0.25, 0.25, 0.25)

        def dot(xy: np.ndarray, colour: tuple[float, float, float]) -> None:
            rc = np.floor((xy - np.array(m.map.origin_m)) / geo.resolution_m).astype(int)
            for c, r in rc.reshape(-1, 2):
                if 0 <= r < geo.shape[0] and 0 <= c < geo.shape[1]:
                    img[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2] = colour

        active = m.targets.active
        dot(m.targets.positions[active], (0.85, 0.1, 0.1))
        for a in range(m.team.n):
            dot(m.agent_xy[a], (1.0, 0.55, 0.0) if a in self.parts else (0.1, 0.6, 0.2))
        for a in self.learners:
            for tr in m.views[a].belief.tracks():
                dot(tr.position, (0.95, 0.85, 0.1))
        out = (img[::-1] * 255).astype(np.uint8)  # row 0 is the bottom of the map
        return np.repeat(np.repeat(out, pixels_per_cell, axis=0), pixels_per_cell, axis=1)
