"""Report hypotheses that carry a velocity (``ReportRules.velocity``; ``report_velocity``)."""

import numpy as np
import pytest

from searchtrack.belief.reports import ReportBelief, ReportRules

NO_TRACKS = (np.zeros((0, 2)), np.zeros(0))


def walked(velocity: bool, period_s: float = 10.0, n: int = 6) -> ReportBelief:
    """Reports of one target walking east at 0.2 m/s, every ``period_s``, without noise."""
    rb = ReportBelief(np.array([0.7]), 0.2, rules=ReportRules(velocity=velocity))
    for i in range(n):
        t = i * period_s
        assert rb.add_report(np.array([10.0 + 0.2 * t, 20.0]), 0, t, *NO_TRACKS) == (
            "new" if i == 0 else "merged"
        )
    return rb


def test_reports_of_a_walking_target_place_it_where_it_walks_to():
    moving, still = walked(True), walked(False)
    t = 70.0  # 20 s after the last report, at x = 24
    ahead = moving.snapshot(t).mean[0]
    assert ahead[0] == pytest.approx(24.0, abs=0.6)
    assert ahead[1] == pytest.approx(20.0, abs=0.2)
    assert moving.vel[0, 0] == pytest.approx(0.2, abs=0.03)
    # The paper's hypothesis stays where the reports put it last.
    assert still.snapshot(t).mean[0][0] == pytest.approx(20.0, abs=0.6)


def test_a_known_velocity_spreads_the_hypothesis_slower_than_the_speed_bound():
    moving, still = walked(True), walked(False)
    assert moving.var_now(70.0)[0] < still.var_now(70.0)[0]
    # ... and the snapshot spreads on from its own time at s_o, as every hypothesis does
    snap = moving.snapshot(70.0)
    assert snap.var_at(70.0)[0] == pytest.approx(moving.var_now(70.0)[0])
    assert snap.var_at(75.0)[0] == pytest.approx(moving.var_now(70.0)[0] + (0.2 * 5.0) ** 2)


def test_one_report_alone_behaves_as_the_papers_hypothesis():
    rules = ReportRules(velocity=True)
    rb, paper = ReportBelief(np.array([0.7]), 0.2, rules=rules), ReportBelief(np.array([0.7]), 0.2)
    for b in (rb, paper):
        b.add_report(np.array([5.0, 5.0]), 0, 3.0, *NO_TRACKS)
    for t in (3.0, 10.0, 40.0):
        assert rb.var_now(t)[0] == pytest.approx(paper.var_now(t)[0], rel=0.05)
        np.testing.assert_allclose(rb.mean_now(t), paper.mean_now(t))


def test_the_covariance_stays_valid_and_the_speed_within_the_bound():
    rng = np.random.default_rng(3)
    rb = ReportBelief(np.array([0.5, 1.0]), 0.2, rules=ReportRules(velocity=True, max_std_m=1e3))
    t = 0.0
    for _ in range(300):
        t += rng.exponential(8.0)
        z = np.array([25.0, 25.0]) + rng.normal(0.0, 3.0, size=2)
        rb.add_report(z, int(rng.integers(2)), t, *NO_TRACKS)
        assert np.all(rb.var >= 0.0) and np.all(rb.pvv >= 0.0)
        assert np.all(rb.pxv**2 <= rb.var * rb.pvv + 1e-12)
        assert np.all(np.hypot(*rb.vel.T) <= 1.25 * 0.2 + 1e-12)
        assert np.all(np.isfinite(rb.var_now(t + 30.0)))
