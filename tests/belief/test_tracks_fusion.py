"""Kalman tracks, fusion weights and report hypotheses (SPEC 6.2, 6.3)."""

import numpy as np
import pytest

from searchtrack.belief.fusion import (
    average_weights,
    covariance_intersection,
    reliability_weights,
)
from searchtrack.belief.reports import ReportBelief, ReportRules
from searchtrack.belief.tracks import TrackBank, cv_matrices, kalman_update


def test_cv_matrices_closed_form():
    f, q = cv_matrices(0.5, 0.02)
    assert f.tolist() == [[1, 0, 0.5, 0], [0, 1, 0, 0.5], [0, 0, 1, 0], [0, 0, 0, 1]]
    assert q[0, 0] == pytest.approx(0.02 * 0.5**3 / 3)
    assert q[0, 2] == pytest.approx(0.02 * 0.5**2 / 2)
    assert q[2, 2] == pytest.approx(0.02 * 0.5)
    assert q[0, 1] == 0.0


def test_kalman_update_scalar_closed_form():
    # Static position prior N(0, 4) per axis, measurement z = 2 with variance 1:
    # posterior mean 4/5 * 2 = 1.6, variance 4*1/5 = 0.8.
    x = np.zeros((1, 4))
    p = np.diag([4.0, 4.0, 1.0, 1.0])[None]
    xn, pn = kalman_update(x, p, np.array([[2.0, -2.0]]), np.array([1.0]))
    assert xn[0, :2].tolist() == pytest.approx([1.6, -1.6])
    assert pn[0, 0, 0] == pytest.approx(0.8) and pn[0, 1, 1] == pytest.approx(0.8)
    assert xn[0, 2:].tolist() == [0.0, 0.0]  # no cross-covariance: velocity untouched


def test_stationary_target_variance_matches_information_sum():
    """With q = 0, n updates of variance R from prior R give variance R / n per axis."""
    bank = TrackBank(1, 0.2, process_noise=0.0, initial_speed_var=0.0)
    r = 2.0
    for k in range(10):
        bank.predict()
        bank.update(np.array([0]), np.array([7]), np.array([[1.0, 1.0]]), np.array([r]), t=0.2 * k)
    tr = bank.trace_pos()[0, bank.slot(7)]
    assert tr == pytest.approx(2 * r / 10, rel=1e-9)


def test_constant_velocity_track_estimates_velocity():
    bank = TrackBank(1, 0.2, process_noise=0.02, initial_speed_var=0.04)
    rng = np.random.default_rng(0)
    for k in range(200):
        bank.predict()
        truth = np.array([0.2 * k * 0.15, -0.2 * k * 0.1])
        z = truth[None] + rng.normal(0, 0.02, (1, 2))
        bank.update(np.array([0]), np.array([0]), z, np.array([0.02**2]), 0.2 * k)
    ((label, x, _),) = bank.live(0)
    assert label == 0
    assert x[2:] == pytest.approx([0.15, -0.1], abs=0.03)


def test_clearing_distance_calibration_pinned():
    """SPEC 5: held at a constant distance, sigma_o = 1, 5 Hz, alpha = 0.1: cleared within
    about 2 s from 3 m but never from 4 m."""
    rng = np.random.default_rng(1)

    def steps_to_clear(distance_m, max_steps=300):
        bank = TrackBank(1, 0.2, 0.02, 0.04)
        bank.slot(0)
        var = (1.0 * max(distance_m, 0.5)) ** 2 + 0.05**2
        for k in range(max_steps):
            bank.predict()
            if rng.random() >= 0.1:
                bank.update(
                    np.array([0]), np.array([0]), np.zeros((1, 2)), np.array([var]), 0.2 * k
                )
            if bank.trace_pos()[0, 0] <= 2.0:
                return k + 1
        return None

    at3 = [steps_to_clear(3.0) for _ in range(20)]
    assert all(s is not None and s * 0.2 <= 3.0 for s in at3)
    assert all(steps_to_clear(4.0) is None for _ in range(5))


def test_track_bank_grows_slots_and_drops():
    bank = TrackBank(2, 0.2, 0.02, 0.04)
    for label in range(9):
        bank.update(
            np.array([label % 2]), np.array([label]), np.array([[label, 0.0]]), np.array([1.0]), 0.0
        )
    assert bank.n_slots == 9 and bank.x.shape[1] >= 9
    assert sorted(k for k, _, _ in bank.live(0)) == [0, 2, 4, 6, 8]
    bank.drop(np.array([0]), np.array([bank.slot(4)]))
    assert sorted(k for k, _, _ in bank.live(0)) == [0, 2, 6, 8]


def test_reliability_weights_follow_trace_of_information():
    w = reliability_weights(np.array([0.7, 1.0, 1.3]), 0.0)
    assert w[0] == 1.0
    assert w[1] == pytest.approx(0.7**2 / 1.0**2)
    assert w[2] == pytest.approx(0.7**2 / 1.3**2)
    a = average_weights(np.array([0.7, 1.0, 1.3]), 0.0)
    assert a.sum() == pytest.approx(1.0) and a[0] > a[1] > a[2]


def test_covariance_intersection_two_equal_estimates():
    x = np.array([[0.0, 0, 0, 0], [2.0, 0, 0, 0]])
    p = np.stack([np.eye(4), np.eye(4)])
    xf, pf = covariance_intersection(x, p)
    # Equal weights 1/2: info = I, so P_f = I and x_f the mean.
    assert xf.tolist() == pytest.approx([1.0, 0, 0, 0])
    assert np.allclose(pf, np.eye(4))


def test_covariance_intersection_prefers_the_sharper_estimate():
    x = np.array([[0.0, 0, 0, 0], [10.0, 0, 0, 0]])
    p = np.stack([np.eye(4) * 0.1, np.eye(4) * 10.0])
    xf, pf = covariance_intersection(x, p)
    assert xf[0] < 0.5
    assert np.trace(pf) < np.trace(p[1])


def test_reports_merge_spread_and_never_exceed_max():
    rb = ReportBelief(np.array([0.5, 1.0]), target_speed_mps=0.2, gate_sigma=3.0)
    assert rb.add_report(np.array([10.0, 10.0]), 0, 0.0, np.zeros((0, 2)), np.zeros(0)) == "new"
    assert rb.add_report(np.array([10.5, 10.0]), 1, 1.0, np.zeros((0, 2)), np.zeros(0)) == "merged"
    assert rb.add_report(np.array([40.0, 40.0]), 1, 1.0, np.zeros((0, 2)), np.zeros(0)) == "new"
    snap = rb.snapshot(11.0)
    assert len(snap) == 2
    # Variance grows by (s_o * dt)^2 from the last report.
    # The merged hypothesis was last reported at t = 1 with the product variance.
    var_after_merge = (0.25 + 0.04) * 1.0 / (0.25 + 0.04 + 1.0)
    assert snap.var_at(21.0)[0] == pytest.approx(var_after_merge + (0.2 * 20) ** 2)
    assert snap.var_at(21.0)[1] == pytest.approx(1.0 + (0.2 * 20) ** 2)
    rb.prune(1.0 + (15.0 / 0.2) + 5)
    assert len(rb.mean) == 0


def test_reports_are_dropped_at_the_rules_max_std():
    # A hypothesis of std 1 m spreads at 0.2 m/s: its std passes 8 m after about 39.7 s.
    rb = ReportBelief(np.array([1.0]), 0.2, rules=ReportRules(max_std_m=8.0))
    rb.add_report(np.array([5.0, 5.0]), 0, 0.0, np.zeros((0, 2)), np.zeros(0))
    rb.prune(39.0)
    assert len(rb.mean) == 1
    rb.prune(40.0)
    assert len(rb.mean) == 0
    assert rb.refuted[0] == 0.0 and rb.confirmed[0] == 0.0  # dropped, not judged


def test_report_near_a_track_corroborates_the_reporter():
    rb = ReportBelief(np.array([0.5]), 0.2)
    before = rb.reliability()[0]
    what = rb.add_report(np.array([1.0, 1.0]), 0, 0.0, np.array([[1.2, 1.0]]), np.array([1.0]))
    assert what == "track"
    assert rb.reliability()[0] > before and len(rb.mean) == 0


def test_refuted_reports_lower_reliability_and_weight():
    rb = ReportBelief(np.array([0.5, 0.5]), 0.2)
    for k in range(4):
        rb.add_report(np.array([5.0 * k, 0.0]), 1, float(k), np.zeros((0, 2)), np.zeros(0))
        seen = np.ones(10, dtype=bool)
        rb.refute_seen(seen, float(k), lambda xy: np.zeros(len(xy), dtype=np.int64))
    w = rb.weights()
    assert rb.reliability()[1] < 0.5 < rb.reliability()[0] + 1e-9
    assert w[1] < w[0]


def _grid_index_at(n: int, res: float):
    """index_at of an n × n free belief grid of cells ``res`` wide from the origin."""

    def index_at(xy: np.ndarray) -> np.ndarray:
        c = np.floor(np.asarray(xy) / res).astype(np.int64)
        inside = (c >= 0).all(axis=-1) & (c < n).all(axis=-1)
        return np.where(inside, c[..., 1] * n + c[..., 0], -1)

    return index_at


def test_share_seen_weighs_the_gaussian_over_the_cells_seen():
    from searchtrack.belief.reports import _share_seen

    n, res = 40, 1.0
    index_at = _grid_index_at(n, res)
    mean, var = np.array([20.0, 20.0]), 2.0
    every = np.ones(n * n, dtype=bool)
    assert _share_seen(mean, var, every, index_at, 0.25) == pytest.approx(1.0)
    assert _share_seen(mean, var, ~every, index_at, 0.25) == 0.0
    left = (np.arange(n * n) % n) < 20  # the cells west of the mean
    assert _share_seen(mean, var, left, index_at, 0.25) == pytest.approx(0.5, abs=0.05)
    # Off the free cells the Gaussian does not count: half of it off the grid, the other
    # half all seen.
    edge = np.array([0.0, 20.0])
    assert _share_seen(edge, var, left, index_at, 0.25) == pytest.approx(1.0)


def test_refute_mass_spares_a_hypothesis_seen_only_at_its_centre():
    """Its centre's cell seen is enough for the default rule; with ``refute_mass`` the cells
    seen must hold that share of its probability."""
    n, res = 40, 1.0
    index_at = _grid_index_at(n, res)
    centre = np.array([20.5, 20.5])
    only_centre = np.zeros(n * n, dtype=bool)
    only_centre[index_at(centre[None])[0]] = True
    around = np.zeros(n * n, dtype=bool)
    xy = np.stack(np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5), axis=-1).reshape(-1, 2)
    around[index_at(xy)] = np.hypot(*(xy - centre).T) < 6.0
    for mass, seen, refuted in (
        (None, only_centre, True),
        (0.9, only_centre, False),
        (0.9, around, True),
    ):
        rb = ReportBelief(np.array([1.0]), 0.2, rules=ReportRules(refute_mass=mass))
        rb.add_report(centre, 0, 0.0, np.zeros((0, 2)), np.zeros(0))
        rb.refute_seen(seen, 2.0, index_at, 0.5 * res)
        assert (len(rb.mean) == 0) is refuted
        assert bool(rb.refuted[0] == 1.0) is refuted
