"""The learning environments: PettingZoo and Gymnasium contracts, determinism, honesty of the
observation builder, bad input, rendering."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from searchtrack.envs import parallel_env, single_agent_env
from searchtrack.envs.observation import ObservationBuilder
from searchtrack.errors import ConfigError
from searchtrack.methods.base import AgentView, MissionContext
from searchtrack.sim.engine import Mission
from tests.honesty import reachable

EASY = {"map": {"env": "open"}, "agents": {"count": 2}, "targets": {"count": 2}, "cap_s": 120.0}


def _first_offered(obs: dict) -> int:
    return int(np.flatnonzero(obs["action_mask"])[-1])


def _play(env, seed: int, pick) -> list[tuple]:
    """A whole mission; every step's observations, rewards, terminations and truncations."""
    obs, _ = env.reset(seed=seed)
    out = []
    while env.agents:
        obs, rew, term, trunc, _ = env.step({a: pick(obs[a]) for a in env.agents})
        out.append((obs, rew, term, trunc))
    return out


def test_parallel_api_over_whole_missions():
    # 400 cycles: several missions end (the cap is 60 decisions of 2 s) and are reset.
    parallel_api_test(parallel_env(EASY), num_cycles=400)


def _first_goal(obs: dict) -> int:
    """The first slot offered after "stay": a track if there is one, else a report, else the
    nearest frontier."""
    offered = np.flatnonzero(obs["action_mask"])
    offered = offered[offered > 0]
    return int(offered[0]) if offered.size else 0


def test_a_mission_can_end_by_clearing_every_target():
    env = parallel_env({**EASY, "cap_s": 300.0})
    steps = _play(env, 2, _first_goal)
    _, _, term, trunc = steps[-1]
    # Ended by clearing, not by the cap: every agent terminated, none truncated.
    assert all(term.values()) and not any(trunc.values())
    result = env.driver.mission.result().metrics
    assert result["completed"] and result["mission_time_s"] < 300.0


def test_same_seed_same_actions_same_mission():
    rng = np.random.default_rng(5)
    picks: list[int] = []

    def random_pick(obs):
        picks.append(int(rng.choice(np.flatnonzero(obs["action_mask"]))))
        return picks[-1]

    first = _play(parallel_env(EASY), 7, random_pick)
    replayed = iter(list(picks))
    again = _play(parallel_env(EASY), 7, lambda obs: next(replayed))
    assert len(first) == len(again) > 5
    for (o1, r1, t1, u1), (o2, r2, t2, u2) in zip(first, again, strict=True):
        assert r1 == r2 and t1 == t2 and u1 == u2
        for a in o1:
            for k in o1[a]:
                np.testing.assert_array_equal(o1[a][k], o2[a][k])


def test_single_agent_env_passes_gymnasium_checks():
    env = single_agent_env({**EASY, "cap_s": 20.0}, learner=1, teammates="random")
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    done = False
    while not done:
        obs, _r, term, trunc, _info = env.step(_first_offered(obs))
        done = term or trunc
    assert trunc or term


def test_observations_have_the_documented_layout():
    env = parallel_env(EASY)
    obs, infos = env.reset(seed=1)
    o = obs["agent_0"]
    spec = env.driver.spec.options
    s = 2 * spec.crop_radius_cells + 1
    assert o["grid"].shape == (3, s, s)
    belief, obstacles = o["grid"][0], o["grid"][1]
    assert ((belief >= 0) & (belief <= 1)).all()
    # open has no obstacles: only off-map cells are marked; the agent's own cell is on the map.
    assert obstacles[spec.crop_radius_cells, spec.crop_radius_cells] == 0
    assert o["action_mask"][0] == 1  # stay is always offered
    np.testing.assert_array_equal(infos["agent_0"]["action_mask"], o["action_mask"])
    assert env.observation_space("agent_0").contains(o)


def test_the_cleared_share_counts_targets_not_false_positives():
    # Agents that stay put at β = 0.3: tracks of false positives reach the clear threshold.
    env = parallel_env({**EASY, "cap_s": 60.0, "sensor": {"false_positive_prob": 0.3}})
    obs, _ = env.reset(seed=0)
    phantoms = 0
    while env.agents:
        obs, _, _, _, _ = env.step({a: 0 for a in env.agents})
        cleared = env.driver.mission.perception.cleared
        for name, o in obs.items():
            row = cleared[int(name.split("_")[1])]
            phantoms += sum(1 for k in row if k < 0)
            assert o["state"][5] == pytest.approx(sum(1 for k in row if k >= 0) / 2)
    assert phantoms > 0


def test_the_observation_builder_only_ever_receives_views(monkeypatch):
    seen: list[type] = []
    for name in ("candidates", "observe"):
        orig = getattr(ObservationBuilder, name)

        def spy(self, view, *args, _orig=orig, **kwargs):
            seen.append(type(view))
            for a in args:
                seen.append(type(a))
            return _orig(self, view, *args, **kwargs)

        monkeypatch.setattr(ObservationBuilder, name, spy)
    init = ObservationBuilder.__init__

    def spy_init(self, ctx, spec):
        seen.append(type(ctx))
        init(self, ctx, spec)

    monkeypatch.setattr(ObservationBuilder, "__init__", spy_init)
    env = parallel_env({**EASY, "cap_s": 30.0})
    _play(env, 0, _first_offered)
    from searchtrack.envs.observation import Candidates, OptionSpec

    # (the belief array is the one read from the view: view.belief.search())
    allowed = {AgentView, MissionContext, Candidates, tuple, OptionSpec, np.ndarray}
    assert seen and set(seen) <= allowed
    # Nothing the learners' side holds leads back to the engine.
    parts = env.driver.parts
    for o in reachable(parts):
        assert not isinstance(o, Mission), "a learner's observation side reaches the Mission"
        assert o is not env.driver.mission.targets


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: single_agent_env(EASY, learner=2), "out of range"),
        (lambda: single_agent_env(EASY, learner=-1), "out of range"),
        (lambda: single_agent_env(EASY, teammates="no-such-method"), "no-such-method"),
        (lambda: parallel_env(EASY, config={"decision_periods": 2.0}), "decision_periods"),
    ],
)
def test_bad_configuration_is_a_clear_error(make, match):
    with pytest.raises(ConfigError, match=match):
        make()


def test_bad_actions_are_refused_not_clamped():
    env = parallel_env(EASY)
    obs, _ = env.reset(seed=0)
    k = env.action_space("agent_0").n
    ok = _first_offered(obs["agent_1"])
    with pytest.raises(ValueError, match="outside"):
        env.step({"agent_0": k, "agent_1": ok})
    with pytest.raises(ValueError, match="outside"):
        env.step({"agent_0": 1.5, "agent_1": ok})
    masked = int(np.flatnonzero(obs["agent_0"]["action_mask"] == 0)[0])
    with pytest.raises(ValueError, match="masked out"):
        env.step({"agent_0": masked, "agent_1": ok})
    with pytest.raises(ValueError, match="no action"):
        env.step({"agent_0": ok})


def test_rgb_frames():
    env = parallel_env(EASY, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert parallel_env(EASY).render() is None
    with pytest.raises(ConfigError):
        parallel_env(EASY, render_mode="human")


def test_rewards_follow_their_weights():
    quiet = {"reward": {"clear": 0.0, "info_gain_per_nat": 0.0, "time_per_s": 1.0}}
    env = parallel_env(EASY, config=quiet)
    _obs, _ = env.reset(seed=0)
    _, rew, _, _, _ = env.step({a: 0 for a in env.agents})
    assert rew == {"agent_0": pytest.approx(-2.0), "agent_1": pytest.approx(-2.0)}


def test_single_agent_env_samples_offered_goals_and_refuses_others():
    env = single_agent_env(EASY, learner=0, teammates="random")
    obs, _ = env.reset(seed=0)
    offered = obs["action_mask"].astype(bool)
    assert all(offered[env.action_space.sample()] for _ in range(20))
    masked = int(np.flatnonzero(~offered)[0])
    assert env.action_space.contains(masked)
    with pytest.raises(ValueError, match="masked out"):
        env.step(masked)


def test_state_is_the_agents_own_state_vectors():
    env = parallel_env(EASY)
    with pytest.raises(RuntimeError):
        env.state()
    obs, _ = env.reset(seed=3)
    for _ in range(3):
        s = env.state()
        assert env.state_space.contains(s)
        np.testing.assert_array_equal(s, np.concatenate([obs[a]["state"] for a in env.agents]))
        obs, *_ = env.step({a: _first_offered(obs[a]) for a in env.agents})
