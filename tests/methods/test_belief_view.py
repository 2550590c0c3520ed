"""BeliefView: what a method may read of the team's beliefs, and that it cannot change them."""

import numpy as np
import pytest

from searchtrack import Scenario
from searchtrack.methods.base import Commands, Method, MissionContext, TeamView, make_method
from searchtrack.sim.engine import Mission


class Probe(Method):
    """Runs ``random`` and checks the belief accessors on every step where a track is held."""

    name = "test-probe"

    def __init__(self) -> None:
        self.inner = make_method("random")
        self.checked = 0

    def reset(self, ctx: MissionContext) -> None:
        self.inner.reset(ctx)

    def act(self, view: TeamView) -> Commands:
        self._check(view)
        return self.inner.act(view)

    def _check(self, view: TeamView) -> None:
        grid = view.perception.grid
        for a in range(view.n_agents):
            belief = view.belief(a)
            arrays = belief.arrays()
            assert np.array_equal(arrays.p_last, grid.p_last[a])
            assert np.array_equal(arrays.t_last, grid.t_last[a])
            with pytest.raises(ValueError):
                arrays.p_last[0] = 0.5  # read-only: a method cannot change the belief
            copy = belief.arrays(copy=True)
            copy.p_last[:] = 0.5
            assert np.array_equal(belief.arrays().p_last, grid.p_last[a])
            with pytest.raises(ValueError, match="HQ"):
                belief.seen_by()
            for tr in belief.tracks():
                assert 0.0 <= belief.track_updated_at(tr.label) <= view.t
                self.checked += 1
            assert belief.track_updated_at(10_000) == -np.inf
        seen = view.hq().seen_by()
        assert all(isinstance(w, frozenset) for w in seen.values())
        assert all(0 <= a < view.n_agents for w in seen.values() for a in w)


def test_belief_accessors_read_the_team_belief_and_cannot_change_it():
    sc = Scenario.build(
        {"map": {"env": "open"}, "agents": {"count": 3}, "targets": {"count": 3}, "cap_s": 60.0}
    )
    probe = Probe()
    Mission(sc, probe).run(record=False)
    assert probe.checked > 0  # some steps held tracks
