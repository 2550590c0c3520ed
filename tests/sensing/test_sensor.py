"""Sensor statistics, occlusion, reporters and the lossy channel (SPEC 5)."""

import numpy as np
import pytest

from searchtrack.scenario import Scenario
from searchtrack.sensing.reporters import Reporters
from searchtrack.sensing.sensor import Sensor, TeamParams, measurement_std, within_fov
from searchtrack.sim.engine import Mission
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.visibility import BeliefGeometry


def open_map(side=125):
    return OccupancyMap(np.zeros((side, side), dtype=bool), 0.4, name="test-open")


def wall_map():
    occ = np.zeros((50, 50), dtype=bool)
    occ[:, 24:26] = True  # a wall at x in [9.6, 10.4] m, full height
    return OccupancyMap(occ, 0.4, name="test-wall")


def team(n=1, alpha=0.1, beta=0.0, sigma=1.0, loc=0.0, rng_m=6.0):
    return TeamParams(
        range_m=np.full(n, rng_m),
        miss_prob=np.full(n, alpha),
        noise_at_1m_m=np.full(n, sigma),
        false_positive_prob=beta,
        localization_sigma_m=loc,
        speed_mps=0.4,
    )


def make_sensor(grid_map, params, occlusion=True):
    geo = BeliefGeometry(grid_map, 1.0, float(params.range_m.max()), occlusion)
    return Sensor(grid_map, geo, params, occlusion)


def binomial_bounds(n, p, z=4.5):
    sd = np.sqrt(n * p * (1 - p))
    return n * p - z * sd, n * p + z * sd


def test_miss_rate_within_statistical_bounds():
    sensor = make_sensor(open_map(), team(alpha=0.15))
    rng = np.random.default_rng(0)
    agent = np.array([[10.0, 10.0]])
    target = np.array([[13.0, 10.0]])
    n = 4000
    hits = sum(len(sensor.sense(agent, target, np.array([True]), rng).det_agent) for _ in range(n))
    lo, hi = binomial_bounds(n, 0.85)
    assert lo <= hits <= hi


def test_false_positive_rate_within_statistical_bounds():
    sensor = make_sensor(open_map(), team(alpha=0.1, beta=0.05))
    rng = np.random.default_rng(1)
    agent = np.array([[10.0, 10.0]])
    far = np.array([[45.0, 45.0]])  # out of range: every detection is false
    n = 4000
    fps = 0
    for _ in range(n):
        r = sensor.sense(agent, far, np.array([True]), rng)
        assert (r.det_label == -1).all()
        fps += len(r.det_label)
        if len(r.det_label):
            assert np.hypot(*(r.det_z[0] - agent[0])) <= 6.0 + 1.0  # at a visible cell
    lo, hi = binomial_bounds(n, 0.05)
    assert lo <= fps <= hi


def test_out_of_range_and_inactive_targets_are_never_detected():
    sensor = make_sensor(open_map(), team(alpha=0.0))
    rng = np.random.default_rng(2)
    agent = np.array([[10.0, 10.0]])
    targets = np.array([[16.5, 10.0], [11.0, 10.0]])
    for _ in range(50):
        r = sensor.sense(agent, targets, np.array([True, False]), rng)
        assert len(r.det_label) == 0


def test_measurement_noise_grows_linearly_with_distance():
    assert measurement_std(1.0, 0.1) == pytest.approx(0.5)
    assert measurement_std(0.8, 5.0) == pytest.approx(4.0)
    sensor = make_sensor(open_map(), team(alpha=0.0, sigma=0.5, rng_m=8.0))
    rng = np.random.default_rng(3)
    for d in (1.0, 4.0):
        agent = np.array([[10.0, 10.0]])
        target = np.array([[10.0 + d, 10.0]])
        z = np.array(
            [sensor.sense(agent, target, np.array([True]), rng).det_z[0] for _ in range(3000)]
        )
        err = z - target[0]
        assert err.mean(axis=0) == pytest.approx([0, 0], abs=4 * 0.5 * d / np.sqrt(3000))
        assert err.std(axis=0) == pytest.approx([0.5 * d, 0.5 * d], rel=0.06)


def test_wall_blocks_detection_and_view_but_not_without_occlusion():
    rng = np.random.default_rng(4)
    agent = np.array([[8.0, 10.0]])
    behind = np.array([[12.0, 10.0]])  # 4 m away, behind the wall
    blocked = make_sensor(wall_map(), team(alpha=0.0))
    for _ in range(20):
        assert len(blocked.sense(agent, behind, np.array([True]), rng).det_agent) == 0
    seeing = make_sensor(wall_map(), team(alpha=0.0), occlusion=False)
    assert len(seeing.sense(agent, behind, np.array([True]), rng).det_agent) == 1
    # The view (belief cells) stops at the wall with occlusion, crosses it without.
    _, cells = blocked.view(agent)
    xs = blocked.geometry.cell_xy[cells][:, 0]
    assert xs.max() < 10.0
    _, cells = seeing.view(agent)
    assert seeing.geometry.cell_xy[cells][:, 0].max() > 11.0


def test_view_respects_each_agents_range():
    params = TeamParams(np.array([5.0, 8.0]), np.full(2, 0.1), np.ones(2), 0.0, 0.0, 0.4)
    sensor = make_sensor(open_map(), params)
    agents, _ = sensor.view(np.array([[25.0, 25.0], [25.0, 25.0]]))
    n5, n8 = (agents == 0).sum(), (agents == 1).sum()
    assert n5 == pytest.approx(np.pi * 25, rel=0.15)
    assert n8 == pytest.approx(np.pi * 64, rel=0.15)


def test_a_field_of_view_keeps_exactly_the_cells_and_detections_in_front():
    sensor = make_sensor(open_map(), team(n=2, alpha=0.0, beta=0.2, loc=0.05))
    geo = sensor.geometry
    rng = np.random.default_rng(3)
    agents = np.array([[20.0, 20.0], [30.0, 25.0]])
    heading = np.array([0.3, -2.0])
    ring = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    targets = agents[0] + 3.0 * np.c_[np.cos(ring), np.sin(ring)]  # all round agent 0
    active = np.ones(len(targets), dtype=bool)

    def ahead(dx, dy, th):
        rel = np.arctan2(dy, dx) - th
        return np.abs((rel + np.pi) % (2 * np.pi) - np.pi) <= np.radians(45)

    for _ in range(20):
        full = sensor.sense(agents, targets, active, rng)
        cut = within_fov(full, geo, agents, heading, targets, 90.0)
        # Cells: those of the full view whose centre lies ahead, seen from the estimated pose.
        cxy = geo.cell_xy[full.view_cell]
        d = cxy - full.pose[full.view_agent]
        keep = ahead(d[:, 0], d[:, 1], heading[full.view_agent])
        assert 0 < keep.sum() < keep.size
        np.testing.assert_array_equal(cut.view_agent, full.view_agent[keep])
        np.testing.assert_array_equal(cut.view_cell, full.view_cell[keep])
        # True detections: the target ahead of the true pose; false ones: ahead of the estimate.
        true = cut.det_label >= 0
        t = targets[cut.det_label[true]] - agents[cut.det_agent[true]]
        assert ahead(t[:, 0], t[:, 1], heading[cut.det_agent[true]]).all()
        f = cut.det_z[~true] - full.pose[cut.det_agent[~true]]
        assert ahead(f[:, 0], f[:, 1], heading[cut.det_agent[~true]]).all()
        lost = np.setdiff1d(full.det_label[full.det_label >= 0], cut.det_label[true])
        t_lost = targets[lost] - agents[0]
        assert not ahead(t_lost[:, 0], t_lost[:, 1], heading[0]).any()
        assert cut.det_var.shape == cut.det_label.shape
    assert within_fov(full, geo, agents, heading, targets, 360.0) is full


def test_reporters_rate_noise_loss_and_unreliability():
    rng = np.random.default_rng(6)
    free = np.array([[40.0, 40.0]])
    reps = Reporters(np.array([0.5, 1.0]), np.array([False, True]), 10.0, 1.0, 0.25, free, rng)
    target = np.array([[5.0, 5.0]])
    out = []
    for k in range(1, 50001):
        out += reps.step(k * 0.2, target, np.array([True]))
    t_total = 50000 * 0.2
    good = [r for r in out if r.reporter == 0]
    bad = [r for r in out if r.reporter == 1]
    assert len(good) == pytest.approx(t_total / 10, rel=0.1)
    z = np.array([r.z for r in good])
    assert z.std(axis=0) == pytest.approx([0.5, 0.5], rel=0.1)
    assert all(r.target == -1 for r in bad)  # q = 1: always made up
    # ... at the one free spot, with the reporter's noise as a true report has
    zb = np.array([r.z for r in bad])
    assert zb.mean(axis=0) == pytest.approx(free[0], abs=0.1)
    assert zb.std(axis=0) == pytest.approx([1.0, 1.0], rel=0.1)
    lost = np.mean([r.lost for r in out])
    assert lost == pytest.approx(0.25, abs=0.03)
    # No reports about cleared targets.
    assert reps.step(t_total + 100, target, np.array([False])) == [] or all(
        r.target == -1 for r in reps.step(t_total + 200, target, np.array([False]))
    )


def test_made_up_reports_are_not_told_apart_by_where_they_lie_on_the_grid():
    """A method that flags reports at free cells' centres (the made-up reports' spot before they
    got a point of the cell and the reporter's noise) must find no more of them among the
    made-up reports than among the true ones: none."""
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 1},
            "targets": {"count": 10},
            "cap_s": 200.0,
            "reporters": {"count": 4, "unreliable": 2, "unreliable_prob": 0.5},
        }
    )
    m = Mission(sc, method="random")
    m.run(record=False)
    res = m.map.resolution_m
    origin = np.asarray(m.map.origin_m)

    def offsets(reports: list) -> np.ndarray:
        z = np.array([r.z for r in reports])
        return np.abs((z - origin) / res % 1.0 - 0.5)  # 0: a cell's centre

    fake = [r for r in m.reports if r.target < 0]
    true = [r for r in m.reports if r.target >= 0]
    assert len(fake) >= 20 and len(true) >= 20
    for group in (fake, true):
        off = offsets(group)
        assert (off.max(axis=1) < 1e-6).sum() == 0
        assert off.mean() == pytest.approx(0.25, abs=0.06)  # uniform over the cell
