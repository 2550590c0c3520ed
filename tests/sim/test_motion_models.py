"""Target motion models that move like walkers and like people: deterministic per stream,
always in free space, at the target speed, and with the character they claim."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.scenario import Scenario
from searchtrack.sim.rng import stream
from searchtrack.sim.world import scenario_map
from searchtrack.targets.motion import StreetWalkerMotion, make_motion
from searchtrack.world.planner import planner_for

SPEED, DT = 0.2, 0.2


def _walk(env: str, motion: str, seed: int, steps: int = 1500, count: int = 4) -> np.ndarray:
    sc = Scenario().replace(map={"env": env}, targets={"count": count, "motion": motion})
    planner = planner_for(scenario_map(sc), sc.agents.radius_m)
    model = make_motion(motion, planner, sc.targets, DT)
    rng = np.random.default_rng(seed)
    nodes = planner.main_nodes[rng.integers(planner.main_nodes.size, size=count)]
    model.reset(planner.node_xy[nodes], [stream(seed, "targets", k) for k in range(count)])
    out = [model.positions.copy()]
    for _ in range(steps):
        model.step(DT)
        out.append(model.positions.copy())
    xy = np.array(out)
    assert planner.is_free(xy.reshape(-1, 2)).all()
    return xy


def _turns(xy: np.ndarray, every: int = 25) -> np.ndarray:
    """|Heading change| [rad] between consecutive 5 s displacements of moving targets."""
    d = np.diff(xy[::every], axis=0)
    ang = np.arctan2(d[..., 1], d[..., 0])
    moving = np.hypot(d[..., 0], d[..., 1]) > 0.3 * SPEED * every * DT
    turn = np.abs(np.angle(np.exp(1j * np.diff(ang, axis=0))))
    return turn[moving[1:] & moving[:-1]]


@pytest.mark.parametrize(("env", "motion"), [("city2", "street_walker"), ("open", "pedestrians")])
def test_deterministic_free_and_at_speed(env, motion):
    a, b = _walk(env, motion, 3), _walk(env, motion, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _walk(env, motion, 4))
    step = np.hypot(*np.diff(a, axis=0).transpose(2, 0, 1)) / DT
    assert step.max() <= 1.9 * SPEED + 1e-9  # always slower than the agents (0.4 m/s)
    assert step.mean() == pytest.approx(SPEED, rel=0.2)


def test_street_walkers_keep_their_direction(monkeypatch):
    """Each leg heads 8–25 m on within ±60° of the last one (a dead end aside), so walkers
    rarely turn back."""
    legs = []
    new_leg = StreetWalkerMotion._new_leg

    def spy(self, i):
        before, here = self.heading[i], self.positions[i].copy()
        leg = new_leg(self, i)
        legs.append((before, here, leg.path[-1]))
        return leg

    monkeypatch.setattr(StreetWalkerMotion, "_new_leg", spy)
    xy = _walk("city2", "street_walker", 1, steps=3000, count=6)
    ahead = [
        abs(np.angle(np.exp(1j * (np.arctan2(g[1] - p[1], g[0] - p[0]) - h)))) <= np.pi / 3 + 0.05
        and 8.0 - 0.5 <= np.hypot(*(g - p)) <= 25.0 + 0.5
        for h, p, g in legs
        if np.isfinite(h)
    ]
    assert len(ahead) > 30 and np.mean(ahead) > 0.9
    assert np.mean(_turns(xy) > np.pi / 2) < 0.05


def test_pedestrians_walk_recorded_curves():
    """People's walks bend smoothly: small turns between 5 s displacements, rarely a U-turn
    (only where a walk hits an obstacle or ends)."""
    turns = _turns(_walk("open", "pedestrians", 2, steps=3000, count=6))
    assert np.median(turns) < 0.35
    assert np.mean(turns > np.pi / 2) < 0.1
