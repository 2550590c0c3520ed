"""HQ confirms report hypotheses near the targets its agents detect (SPEC 6.3).

A far sighting is metres off: its variance (σ_o·d)² gives a gate tens of metres wide, and with
the default rule it drops the reports of every other target inside it. ``confirm_by_track``
gates with the detecting agent's track instead, ``confirm_nearest`` confirms only the nearest
hypothesis, ``corroborate_sharp`` lets only a track as sharp as a report absorb it, and
``confirm_first`` lets the period's detections confirm before its misses refute.
"""

import numpy as np
import pytest

from searchtrack import Scenario
from searchtrack.belief.kernels import count_new
from searchtrack.sim.engine import Mission


def _perception(method: str, **params: object):
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 2},
            "targets": {"count": 2},
            "seed": 3,
            "method": {"name": method, "params": params},
        }
    )
    return Mission(sc).perception


def _confirm(
    perception, track_xy, sighting_xy, sighting_var, reports_xy, delivered=True, track_var=0.5
):
    """Agent 0 holds a track of target 0 at ``track_xy`` (None: no track; per-axis variance
    ``track_var``, sharp by default) and sighted it
    at ``sighting_xy`` (variance ``sighting_var``); HQ holds one hypothesis per ``reports_xy``
    and hears the agents' messages if ``delivered``. Returns the hypotheses left after HQ's
    confirmation step."""
    rb = perception.reports
    for z in reports_xy:
        rb.add_report(np.asarray(z, float), 0, 0.0, np.zeros((0, 2)), np.zeros(0))
    if track_xy is not None:
        tb = perception.tracks
        s = tb.slot(0)
        tb.x[0, s] = [*track_xy, 0.0, 0.0]
        tb.P[0, s] = np.diag([track_var, track_var, 0.04, 0.04])
        tb.alive[0, s] = True
    perception._ev_detections.append((0, 0, np.asarray(sighting_xy, float), sighting_var))
    perception._confirm_reports(1.0, np.full(perception.n, delivered))
    return rb.mean


@pytest.mark.parametrize(
    ("method", "params", "far_kept"),
    [
        ("hybrid", {}, False),  # the paper's method: the single sighting's gate
        ("hybrid", {"confirm_by_track": True}, True),
        ("hybrid-plus", {}, True),  # on by default
        ("hybrid-plus", {"confirm_by_track": False, "confirm_nearest": False}, False),
        ("hybrid-plus", {"confirm_by_track": False}, True),  # the nearer report alone goes
    ],
)
def test_a_far_sighting_drops_distant_reports_only_without_the_track(method, params, far_kept):
    # A sighting from 7 m by an agent with σ_o = 1.3: per-axis variance about 83 m², so the
    # gate (3 σ) is about 27 m wide; the track it updated is sharp (0.5 m² per axis).
    near, far = (11.0, 10.5), (25.0, 10.0)
    left = _confirm(_perception(method, **params), (10.0, 10.0), (14.0, 13.0), 83.0, [near, far])
    kept = {tuple(np.round(m, 1)) for m in left}
    assert near not in kept  # the report of the target seen is confirmed either way
    assert (far in kept) is far_kept


def test_without_a_track_the_sighting_itself_confirms():
    """A sighting whose track the agent no longer holds (dropped, or cleared since) falls
    back to the sighting's own gate."""
    p = _perception("hybrid-plus")
    assert len(_confirm(p, None, (14.0, 13.0), 83.0, [(25.0, 10.0)])) == 0
    assert p.reports.confirmed[0] == 1.0


def test_an_undelivered_message_confirms_nothing():
    p = _perception("hybrid-plus")
    assert len(_confirm(p, None, (11.0, 10.5), 1.0, [(11.0, 10.5)], delivered=False)) == 1


@pytest.mark.parametrize(
    ("method", "params", "mass"),
    [
        ("hybrid", {}, None),  # the paper's rule: the centre's cell alone
        ("hybrid-plus", {}, 0.9),
        ("hybrid-plus", {"refute_mass": 0.0}, None),  # 0 says the paper's rule too
        ("hybrid", {"refute_mass": 0.5}, 0.5),
    ],
)
def test_the_method_sets_how_much_of_a_report_must_be_seen_to_refute_it(method, params, mass):
    assert _perception(method, **params).reports.refute_mass == mass


@pytest.mark.parametrize(("params", "std"), [({}, 15.0), ({"report_max_std_m": 8.0}, 8.0)])
def test_the_method_sets_when_a_spread_report_is_dropped(params, std):
    rb = _perception("hybrid-plus", **params).reports
    assert rb.max_var == pytest.approx(std**2)


@pytest.mark.parametrize(("nearest", "left"), [(False, 0), (True, 1)])
def test_with_confirm_nearest_a_sighting_confirms_only_the_nearest_report(nearest, left):
    # Two hypotheses 4 m apart (too far apart to merge), both within the gate of the track of
    # the target seen (4 m² per axis: 3 σ about 6.4 m); the one 0.5 m from it is its report,
    # the other most likely another target's.
    p = _perception("hybrid-plus", confirm_nearest=nearest)
    mine, other = (10.5, 10.0), (10.0, 14.0)
    kept = _confirm(p, (10.0, 10.0), (10.0, 10.0), 1.0, [mine, other], track_var=4.0)
    assert len(kept) == left
    if nearest:
        assert tuple(np.round(kept[0], 1)) == other
    assert p.reports.confirmed[0] == 2 - left


def test_a_target_that_confirmed_its_report_confirms_only_reports_made_since():
    """Its next detections leave the other targets' hypotheses in its gate alone (one at each
    HQ tick would go otherwise), but confirm a report of it that came in since."""
    p = _perception("hybrid-plus")
    mine, other = (10.5, 10.0), (10.0, 14.0)
    _confirm(p, (10.0, 10.0), (10.0, 10.0), 1.0, [mine, other], track_var=4.0)
    assert len(p.reports.mean) == 1
    for t in (2.0, 3.0):  # two more HQ ticks while the target is seen
        p._ev_detections.append((0, 0, np.array([10.0, 10.0]), 1.0))
        p._confirm_reports(t, np.ones(p.n, dtype=bool))
    assert len(p.reports.mean) == 1  # the other target's report is kept
    p.reports.add_report(np.array([10.4, 10.2]), 0, 3.5, np.zeros((0, 2)), np.zeros(0))
    assert len(p.reports.mean) == 2  # a new report of the target seen
    p._ev_detections.append((0, 0, np.array([10.0, 10.0]), 1.0))
    p._confirm_reports(4.0, np.ones(p.n, dtype=bool))
    assert [tuple(np.round(m, 1)) for m in p.reports.mean] == [other]


@pytest.mark.parametrize(
    ("sharp", "ratio", "outcome"),
    [
        (False, 25.0, "track"),  # the paper's rule: any track within the gate
        (True, 25.0, "new"),  # a track 5 times vaguer (in σ) does not explain the report away
        (True, 0.5, "track"),  # a track sharper than the report does
    ],
)
def test_with_corroborate_sharp_only_a_track_as_sharp_as_the_report_absorbs_it(
    sharp, ratio, outcome
):
    rb = _perception("hybrid-plus", corroborate_sharp=sharp).reports
    sigma = float(rb.sigma[0])
    track_var = ratio * sigma**2  # per-axis variance of HQ's track, against the report's σ²
    z = np.array([20.0, 20.0])
    got = rb.add_report(z, 0, 1.0, np.array([[20.0 + sigma, 20.0]]), np.array([track_var]))
    assert got == outcome
    assert len(rb.mean) == (outcome == "new")


@pytest.mark.parametrize(("first", "confirmed", "refuted"), [(False, 0.0, 1.0), (True, 1.0, 0.0)])
def test_with_confirm_first_a_report_of_a_target_in_view_counts_for_its_reporter(
    first, confirmed, refuted
):
    # The agent saw every cell within 4 m of the report and detected its target there, but
    # from afar: the sighting lands 6 m off, so the target's own cell counts as seen empty.
    p = _perception("hybrid-plus", confirm_first=first)
    rb = p.reports
    rb.add_report(np.array([10.0, 10.0]), 0, 0.0, np.zeros((0, 2)), np.zeros(0))
    near = np.flatnonzero(np.hypot(*(p.geo.cell_xy - [10.0, 10.0]).T) <= 4.0)
    held = count_new(p._ev_miss, np.zeros(near.size, dtype=np.int64), near)
    p._ev_detections.append((0, 0, np.array([16.0, 10.0]), 40.0))
    p._receive_observations(1.0, np.ones(p.n, dtype=bool), held)
    assert len(rb.mean) == 0  # dropped either way
    assert (rb.confirmed[0], rb.refuted[0]) == (confirmed, refuted)
