"""The engine: the step API, metrics, determinism, common random numbers, faults."""

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

from searchtrack import Scenario, run_mission
from searchtrack.comms.messages import TeamBelief
from searchtrack.methods.base import (
    AgentPolicy,
    AgentView,
    Command,
    Method,
    MethodParams,
    MissionContext,
)
from searchtrack.sim.engine import WALL_CHECK_STEPS, Mission, WallTimeExceeded
from searchtrack.world.planner import path_length
from tests.helpers import without_wall

SMALL = {"map": {"env": "open"}, "agents": {"count": 3}, "targets": {"count": 3}, "cap_s": 120.0}


def small(**changes):
    return Scenario.build(SMALL).replace(**changes) if changes else Scenario.build(SMALL)


class _Stay(AgentPolicy):
    def reset(self, ctx: MissionContext, index: int) -> None:
        self.index = index

    def decide(self, view: AgentView, inbox) -> Command | None:
        return None


class StayMethod(Method[MethodParams]):
    """Agents never move (a method that cannot find anything by looking)."""

    name = "test-stay"

    def agent(self) -> AgentPolicy:
        return _Stay()


def _digest(result):
    h = hashlib.sha256()
    for arr in (result.agent_xy, result.target_xy, result.clear_s, result.detections):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def test_metrics_are_consistent_with_the_recordings():
    r = run_mission(small(), method="nearest-frontier", seed=3)
    m = r.metrics
    cleared = np.isfinite(r.clear_s)
    assert m["tracked_ratio"] == pytest.approx(cleared.mean())
    assert m["completed"] == bool(cleared.all())
    if m["completed"]:
        assert m["mission_time_s"] == pytest.approx(np.nanmax(r.clear_s))
    else:
        assert m["mission_time_s"] == 120.0
    dist = np.mean([path_length(r.agent_xy[:, a]) for a in range(3)])
    assert m["mean_distance_m"] == pytest.approx(dist, rel=1e-9)
    assert m["sim_time_s"] == pytest.approx(m["steps"] * 0.2)
    assert m["real_time_factor"] == pytest.approx(m["sim_time_s"] / m["wall_time_s"])
    if cleared.any():
        expected = np.mean(r.clear_s[cleared] - r.first_detection_s[cleared])
        assert m["mean_tracking_time_s"] == pytest.approx(expected)
    # Cleared targets stop: NaN after their clear step.
    for k in np.flatnonzero(cleared):
        after = r.times > r.clear_s[k] + 1e-9
        assert np.isnan(r.target_xy[after, k]).all()


def test_a_wall_time_limit_stops_the_mission_and_a_generous_one_changes_nothing():
    sc = small(cap_s=60.0)
    with pytest.raises(WallTimeExceeded, match="limit 1e-09 s") as caught:
        Mission(sc, StayMethod()).run(record=False, wall_limit_s=1e-9)
    # It stops at the first check, not at the end of the mission.
    assert f"sim time {WALL_CHECK_STEPS * sc.dt_s:.1f} s" in str(caught.value)
    free = Mission(sc).run(record=False).metrics
    limited = Mission(sc).run(record=False, wall_limit_s=3600.0).metrics
    assert without_wall(limited) == without_wall(free)


def test_same_seed_same_result_bit_for_bit():
    a = run_mission(small(), method="nearest-frontier", seed=5)
    b = run_mission(small(), method="nearest-frontier", seed=5)
    assert without_wall(a.metrics) == without_wall(b.metrics)
    assert _digest(a) == _digest(b)
    c = run_mission(small(), method="nearest-frontier", seed=6)
    assert _digest(a) != _digest(c)


def test_same_seed_same_result_in_another_process():
    code = (
        "import hashlib, numpy as np\n"
        "from searchtrack import Scenario, run_mission\n"
        f"sc = Scenario.build({SMALL!r})\n"
        "r = run_mission(sc, method='nearest-frontier', seed=5)\n"
        "h = hashlib.sha256()\n"
        "for arr in (r.agent_xy, r.target_xy, r.clear_s, r.detections):\n"
        "    h.update(np.ascontiguousarray(arr).tobytes())\n"
        "print(h.hexdigest())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    here = run_mission(small(), method="nearest-frontier", seed=5)
    assert out.stdout.strip() == _digest(here)


def test_targets_move_the_same_whatever_the_method():
    sc = small(seed=11)
    a = Mission(sc, StayMethod()).run()
    b = Mission(sc).run()
    first_clear = np.nanmin(np.concatenate([a.clear_s, b.clear_s, [np.inf]]))
    steps = min(len(a.times), len(b.times))
    until = a.times[:steps] <= first_clear
    assert until.sum() > 50
    np.testing.assert_array_equal(a.target_xy[:steps][until], b.target_xy[:steps][until])
    # Same team, same start.
    np.testing.assert_array_equal(a.agent_xy[0], b.agent_xy[0])


def test_positions_seed_fixes_the_start_but_not_the_rest():
    a = Mission(small(seed=1, positions_seed=42)).run()
    b = Mission(small(seed=2, positions_seed=42)).run()
    np.testing.assert_array_equal(a.agent_xy[0], b.agent_xy[0])
    np.testing.assert_array_equal(a.target_xy[0], b.target_xy[0])
    assert not np.array_equal(a.target_xy[10], b.target_xy[10])


def test_agents_stay_in_free_space_and_apart_on_a_city_map():
    sc = Scenario.build(
        {
            "map": {"env": "city1"},
            "agents": {"count": 6},
            "targets": {"count": 4},
            "cap_s": 150.0,
            "seed": 2,
        }
    )
    mission = Mission(sc)
    r = mission.run()
    pts = r.agent_xy.reshape(-1, 2)
    assert mission.planner.is_free(pts).all()
    assert r.metrics["mean_distance_m"] > 20.0
    d = np.hypot(*(r.agent_xy[:, :, None] - r.agent_xy[:, None, :]).transpose(3, 0, 1, 2))
    iu = np.triu_indices(6, 1)
    assert d[:, iu[0], iu[1]].min() >= 0.5 - 1e-9


def test_lost_messages_do_not_stop_the_team():
    r = run_mission(small(comm={"loss_prob": 1.0}, cap_s=200.0), method="nearest-frontier", seed=3)
    assert r.metrics["messages_lost"] == r.metrics["messages_sent"] > 0
    assert r.metrics["tracked_ratio"] > 0


def test_stationary_targets_do_not_move_and_get_cleared():
    r = run_mission(
        small(targets={"motion": "stationary", "count": 2}, cap_s=300.0),
        method="nearest-frontier",
        seed=1,
    )
    live = np.isfinite(r.target_xy[:, :, 0])
    first = r.target_xy[0]
    for k in range(2):
        assert np.all(r.target_xy[live[:, k], k] == first[k])
    assert r.metrics["completed"]


def test_replay_targets_follow_their_recording(tmp_path):
    t = np.arange(0, 100, 0.5)
    track = np.column_stack([t, 0.1 * t, 0.05 * t])  # 0.11 m/s
    np.savez(tmp_path / "tr.npz", a=track)
    sc = small(targets={"motion": "replay", "replay_file": str(tmp_path / "tr.npz"), "count": 1})
    r = Mission(sc, StayMethod()).run()
    xy = r.target_xy[:, 0]
    ok = np.isfinite(xy[:, 0])
    step = np.diff(xy[ok], axis=0)
    assert np.allclose(step[:100], [0.1 * 0.2, 0.05 * 0.2], atol=1e-9)


def test_no_cap_runs_until_cleared():
    r = run_mission(small(cap_s=None, targets={"count": 1}), method="nearest-frontier", seed=2)
    assert r.metrics["completed"]
    assert r.metrics["mission_time_s"] == pytest.approx(r.metrics["sim_time_s"])


def test_unknown_count_runs_and_never_freezes_relaxation():
    # Seed 1 finds its one target in both missions: with the count known, every agent's
    # relaxation freezes once it has been detected; with it hidden, none does.
    unknown = Mission(small(targets={"known_count": False, "count": 1}, cap_s=100.0, seed=1))
    assert unknown.run().metrics["detected_ratio"] == 1.0
    assert np.isinf(unknown.perception.grid.freeze_t).all()
    known = Mission(small(targets={"count": 1}, cap_s=100.0, seed=1))
    assert known.run().metrics["detected_ratio"] == 1.0
    assert np.isfinite(known.perception.grid.freeze_t).all()


def test_false_positives_do_not_clear_targets_and_open_only_negative_labels():
    # At β = 0.3 tracks of false positives (made by agents standing still) reach the clear
    # threshold; they must not count as cleared targets.
    sc = small(sensor={"false_positive_prob": 0.3}, cap_s=60.0)
    mission = Mission(sc, StayMethod())
    r = mission.run()
    fp = r.detections[r.detections[:, 2] < 0]
    assert len(fp) > 0
    assert all(k < 0 for k in mission.perception.tracks.labels if k not in range(3))
    cleared = set().union(*mission.perception.cleared)
    assert any(k < 0 for k in cleared)
    true_cleared = {k for k in cleared if k >= 0}
    clear_s = r.metrics["target_clear_s"]
    assert {k for k, c in enumerate(clear_s) if c is not None} == true_cleared
    assert r.metrics["tracked_ratio"] == pytest.approx(len(true_cleared) / len(clear_s))


def test_false_positive_tracks_are_labelled_apart_from_unlabelled_detections():
    # An unlabelled detection is −1; the tracks of false positives are −2, −3, ... An updated
    # track of a false positive gathers no miss, and HQ never counts a raw false positive as
    # an agent seeing some track.
    sc = small(sensor={"false_positive_prob": 0.3}, cap_s=40.0)
    mission = Mission(sc, StayMethod())
    mission.reset()
    perception = mission.perception
    tracks = perception.tracks
    updated_fp = 0
    while not mission.done:
        mission.step()
        t = mission.t  # the time of the readings of the step just taken
        assert -1 not in tracks.labels
        n = tracks.n_slots
        fp = np.array([k < 0 for k in tracks.labels[:n]], dtype=bool)
        mine = tracks.alive[: perception.n, :n] & fp & (tracks.t_update[: perception.n, :n] == t)
        updated_fp += int(mine.sum())
        assert (tracks.misses[: perception.n, :n][mine] == 0).all()
        assert all(k >= 0 or k in tracks.labels for k in perception.hq_seen_by)
    assert updated_fp > 0


def test_an_agents_first_team_belief_carries_only_what_hq_changed():
    sc = small(cap_s=1.2)
    mission = Mission(sc)
    first: list = []

    def tap(messages, ok, sizes, t):
        first.extend(m for m in messages if isinstance(m, TeamBelief) and not first)

    mission.radio.tap = tap
    mission.reset()
    mission.radio.tap = tap
    while not first:
        mission.step()
    hq_row = mission.perception.grid.t_last[mission.perception.hq]
    changed = int((hq_row > 0).sum())
    assert 0 < first[0].n_cells == changed < hq_row.size


def test_run_is_the_step_loop():
    sc = small(seed=3, cap_s=60.0)
    ran = Mission(sc).run()
    m = Mission(sc)
    views = m.reset()
    assert len(views) == 3 and views[0].t == 0.0 and views[0].index == 0
    steps = 0
    while not m.done:
        views = m.step()
        steps += 1
    stepped = m.result()
    assert steps == ran.metrics["steps"] == stepped.metrics["steps"]
    assert without_wall(stepped.metrics) == without_wall(ran.metrics)
    assert _digest(stepped) == _digest(ran)
    assert views[0].step == steps and views[0].t == pytest.approx(steps * sc.dt_s)
    with pytest.raises(RuntimeError, match="over"):
        m.step()


def test_reset_with_a_seed_replays_that_seed():
    m = Mission(small(seed=1, cap_s=30.0))
    m.reset(seed=9)
    a = m.run()
    b = Mission(small(seed=9, cap_s=30.0)).run()
    assert _digest(a) == _digest(b)


def test_outside_commands_drive_the_named_agents_only():
    sc = small(seed=2, cap_s=20.0)
    plain = Mission(sc).run()
    m = Mission(sc)
    start = m.agent_xy.copy()
    east = Command(velocity=np.array([0.4, 0.0]))
    while not m.done:
        m.step({0: east})
    r = m.result()
    # Agent 0 went east at full speed, as told (until a wall or the edge stopped it).
    moved = r.agent_xy[-1, 0] - start[0]
    assert moved[0] > 2.0 and abs(moved[1]) < 1e-9
    # The others ran the method and moved; agent 0 did not follow the method's plan.
    assert not np.allclose(r.agent_xy[:, 0], plain.agent_xy[:, 0])
    assert np.linalg.norm(r.agent_xy[-1, 1:] - start[1:], axis=1).max() > 1.0
    with pytest.raises(ValueError, match=r"agents 0\.\.2"):
        Mission(sc).step({5: east})


def test_a_broken_down_agent_stops_falls_silent_and_senses_nothing():
    sc = small(seed=3, cap_s=60.0, faults={"breakdown": [{"agent": 1, "at_s": 10.0}]})
    twin = Mission(sc)  # the same mission, stopped at the breakdown
    twin.reset()
    while twin.t < 10.0 + sc.dt_s / 2:
        twin.step()
    heard_before = int(twin.radio.delivered[1])
    sent_before = int(twin.radio.sent[1])
    m = Mission(sc)
    r = m.run()
    k = round(10.0 / sc.dt_s)
    still = r.agent_xy[k:, 1]
    assert np.all(still == still[0])
    assert not np.all(r.agent_xy[:k, 1] == r.agent_xy[0, 1])  # it moved before
    det = r.detections
    assert not ((det[:, 1] == 1) & (det[:, 0] >= 10.0)).any()
    assert m.radio.silent[1]
    # It sends nothing after the breakdown, and nothing of it arrives.
    assert heard_before > 0
    assert int(m.radio.sent[1]) == sent_before
    assert int(m.radio.delivered[1]) == heard_before
    assert int(m.radio.delivered[0]) > heard_before
    # The others keep working.
    others = [0, 2]
    assert np.linalg.norm(r.agent_xy[-1, others] - r.agent_xy[k, others], axis=1).max() > 1.0


def test_a_failing_publisher_loses_its_messages_only():
    sc = small(seed=3, cap_s=60.0, faults={"publisher_loss": {"agent": 0, "prob": 1.0}})
    m = Mission(sc)
    m.run()
    radio = m.radio
    assert radio.sent[0] > 0 and radio.delivered[0] == 0
    assert radio.delivered[1] == radio.sent[1] > 0


def test_faults_name_real_agents():
    from searchtrack.errors import ConfigError

    with pytest.raises(ConfigError, match="agent 7 does not exist"):
        small(faults={"breakdown": [{"agent": 7, "at_s": 1.0}]})


def test_communication_metrics_follow_the_radio():
    r = run_mission(small(cap_s=60.0), method="nearest-frontier", seed=3)
    m = r.metrics
    span = m["sim_time_s"]
    sent = r.comm["sent"]
    assert m["comm_sent_per_agent_s"] == pytest.approx(sent[:3].sum() / 3 / span)
    assert m["comm_bytes_per_agent_s"] == pytest.approx(r.comm["bytes"][:3].sum() / 3 / span)
    assert m["comm_hq_sent_per_s"] == pytest.approx(sent[3] / span)
    # nearest-frontier sends only the belief layer's messages: one up, one down per HQ tick.
    ticks = int(span / 1.0)
    assert r.comm["by_kind"]["belief-update"][0] == 3 * ticks
    assert r.comm["by_kind"]["team-belief"][0] == 3 * ticks
    assert m["messages_sent"] == sent.sum()


def test_mean_clear_time_counts_uncleared_targets_at_the_cap():
    r = run_mission(small(cap_s=40.0), method="nearest-frontier", seed=3)
    per = np.where(np.isfinite(r.clear_s), r.clear_s, 40.0)
    assert r.metrics["mean_clear_time_s"] == pytest.approx(per.mean())


def test_per_target_times_match_the_recordings():
    r = run_mission(small(cap_s=30.0), method="nearest-frontier", seed=5)
    first, clear = r.metrics["target_first_detection_s"], r.metrics["target_clear_s"]
    assert len(first) == len(clear) == len(r.clear_s)
    for got, want in ((first, r.first_detection_s), (clear, r.clear_s)):
        assert [v is None for v in got] == list(np.isnan(want))
        assert [v for v in got if v is not None] == pytest.approx(want[np.isfinite(want)])
    # The case censoring is for: a target detected and never cleared, next to cleared ones.
    det, cl = np.isfinite(r.first_detection_s), np.isfinite(r.clear_s)
    assert (det & ~cl).any() and cl.any()
    json.dumps(r.metrics)  # JSON-ready (None, not NaN)


def test_closeness_check_agrees_with_the_pairwise_distances():
    from searchtrack.sim.kinematics import _any_closer

    rng = np.random.default_rng(3)
    for n in (1, 2, 8, 30):
        for _ in range(20):
            xy = rng.random((n, 2)) * 10
            d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
            np.fill_diagonal(d, np.inf)
            for sep in (0.1, 0.5, 2.0):
                assert _any_closer(xy, sep) == bool(d.min() < sep)
