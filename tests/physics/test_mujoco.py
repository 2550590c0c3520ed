"""The MuJoCo check (issue 18): walls from the map, robots that keep their limits and stay out
of walls, and a mission that reports the engine's metrics. Skipped without MuJoCo."""

from __future__ import annotations

import json

import numpy as np
import pytest

from searchtrack import Scenario
from searchtrack.physics.mujoco_sim import wall_rectangles

mujoco = pytest.importorskip("mujoco")

from searchtrack.physics.mujoco_sim import PhysicsMission  # noqa: E402


def test_wall_rectangles_cover_each_occupied_cell_once() -> None:
    rng = np.random.default_rng(0)
    occ = rng.random((30, 40)) < 0.3
    occ[5:15, 10:20] = True
    cover = np.zeros(occ.shape, dtype=int)
    rects = wall_rectangles(occ)
    for r0, c0, r1, c1 in rects:
        cover[r0:r1, c0:c1] += 1
    assert np.array_equal(cover, occ.astype(int))
    assert len(rects) < occ.sum()  # merged, not one box per cell


def test_a_mission_runs_in_mujoco_and_reports_the_metrics() -> None:
    sc = Scenario.build(
        {
            "map": {"env": "city2"},
            "agents": {"count": 2},
            "targets": {"count": 3},
            "cap_s": 30.0,
            "sensor": {"fov_deg": 120.0},
            "method": {"name": "nearest-frontier"},
        }
    )
    m = PhysicsMission(sc)
    assert m.scenario.agents.dynamics == "unicycle"
    kin = m.kin
    lim = kin.limits
    raw = m.map
    prev = kin.xy.copy()
    while not m.done:
        m.step()
        # Physical limits: the actuators' force caps bound the speed, up to the response lag.
        assert np.all(np.hypot(*(kin.xy - prev).T) <= lim.max_speed_mps * 1.1 * sc.dt_s + 1e-6)
        assert np.all(np.abs(kin.omega) <= lim.max_turn_rate_rps * 1.1)
        assert raw.is_free(kin.xy).all()  # never inside a wall
        prev = kin.xy.copy()
    r = m.result()
    assert r.metrics["sim_time_s"] == 30.0
    assert r.metrics["mean_distance_m"] > 1.0
    assert set(r.metrics) >= {"mission_time_s", "tracked_ratio", "mean_clear_time_s"}


def test_cli_runs_a_mission_in_mujoco(capsys: pytest.CaptureFixture[str]) -> None:
    from tests.helpers import bad_input, cli

    argv = ["run", "--physics", "mujoco", "--env", "open", "--agents", "2", "--targets", "2"]
    code, out, err = cli([*argv, "--cap-s", "10", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out.strip().splitlines()[-1])["sim_time_s"] == 10.0
    assert "unknown engine" in bad_input(["run", "--physics", "bullet", "--cap-s", "5"], capsys)
