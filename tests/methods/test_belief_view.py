"""BeliefView: what a method may read of the team's beliefs, and that it cannot change them."""

import numpy as np
import pytest

from searchtrack import Scenario
from searchtrack.sim.engine import Mission


def test_belief_accessors_read_the_own_row_and_cannot_change_it():
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 3},
            "targets": {"count": 3},
            "cap_s": 60.0,
            "method": {"name": "random"},
        }
    )
    m = Mission(sc)
    grid = m.perception.grid
    checked = 0
    while not m.done:
        for view in m.views:
            a = view.index
            belief = view.belief
            arrays = belief.arrays()
            assert np.array_equal(arrays.p_last, grid.p_last[a])
            assert np.array_equal(arrays.t_last, grid.t_last[a])
            with pytest.raises(ValueError):
                arrays.p_last[0] = 0.5  # read-only: a method cannot change the belief
            with pytest.raises(ValueError):
                view.pose[0] = 0.0
            before = grid.p_last[a].copy()
            copy = belief.arrays(copy=True)
            assert not np.shares_memory(copy.p_last, grid.p_last)
            copy.p_last[:] = 0.123  # a value no cell holds
            assert np.array_equal(grid.p_last[a], before)
            with pytest.raises(ValueError, match="HQ"):
                belief.seen_by()
            for tr in belief.tracks():
                assert 0.0 <= belief.track_updated_at(tr.label) <= view.t
                tr.x[:] = 1e6  # a copy: the belief is untouched
                checked += 1
            assert all(np.all(tr.x < 1e5) for tr in belief.tracks())
            assert belief.track_updated_at(10_000) == -np.inf
            assert belief.track_count() == len(belief.tracks())
        seen = m.hq_view().belief.seen_by()
        assert all(isinstance(w, frozenset) for w in seen.values())
        assert all(0 <= a < 3 for w in seen.values() for a in w)
        m.step()
    assert checked > 0  # some steps held tracks


def test_report_hypotheses_an_agent_holds_cannot_be_changed_for_the_others():
    # Agents synced at one HQ tick hold one snapshot: writing through one view must fail,
    # or a policy could pass word to its teammates outside the radio.
    sc = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 2},
            "targets": {"count": 5},
            "cap_s": 40.0,
            "reporters": {"count": 3},
            "method": {"name": "central-kf"},
        }
    )
    m = Mission(sc)
    m.reset()
    checked = 0
    while not m.done:
        m.step()
        for view in m.views:
            hyp = view.belief.hypotheses()
            if not len(hyp):
                continue
            checked += 1
            for arr in (hyp.mean, hyp.var0, hyp.t_ref, hyp.weight, hyp.reporter):
                with pytest.raises(ValueError):
                    arr[...] = 0
            with pytest.raises(AttributeError):
                hyp.t = 0.0  # type: ignore[misc]
    assert checked > 0
    # HQ's own view gets a fresh snapshot each time, read-only as well.
    hq = m.hq_view().belief.hypotheses()
    assert not hq.mean.flags.writeable
