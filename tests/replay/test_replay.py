"""Replays: what the recorder keeps is the mission as it happened, the file gives it back
exactly, numpy alone can read it, and damaged or foreign files are refused in one line."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from searchtrack.errors import ConfigError
from searchtrack.replay import FORMAT_VERSION, TABLES, Replay
from searchtrack.scenario import Scenario
from searchtrack.sim.engine import run_mission
from tests.helpers import bad_input, cli, without_wall

SCENARIO = Scenario().replace(
    map={"env": "open"}, agents={"count": 3}, targets={"count": 3}, cap_s=90, seed=5
)


@pytest.fixture(scope="module")
def recorded():
    return run_mission(SCENARIO, "hybrid-plus", replay=True)


@pytest.fixture(scope="module")
def saved(recorded, tmp_path_factory) -> Path:
    return recorded.replay.save(tmp_path_factory.mktemp("replay") / "m.replay")


def test_recording_does_not_change_the_mission(recorded):
    plain = run_mission(SCENARIO, "hybrid-plus")
    assert plain.replay is None
    assert without_wall(plain.metrics) == without_wall(recorded.metrics)


def test_steps_match_the_mission_result(recorded):
    rp = recorded.replay
    np.testing.assert_array_equal(rp.t, recorded.times)
    np.testing.assert_array_equal(rp.agent_xy, recorded.agent_xy)
    # Targets are recorded after the step's sensing, so a target is gone (NaN) from the step
    # that cleared it on; the result's paths keep it up to that step.
    differ = np.isnan(rp.target_xy[..., 0]) != np.isnan(recorded.target_xy[..., 0])
    steps, labels = np.nonzero(differ)
    np.testing.assert_allclose(rp.t[steps], recorded.clear_s[labels])
    same = ~differ
    np.testing.assert_array_equal(rp.target_xy[same], recorded.target_xy[same])
    np.testing.assert_array_equal(rp["targets/clear_s"], recorded.clear_s)
    # The cleared count rises by one at each clear time.
    cleared = rp["steps/cleared"]
    for t_clear in recorded.clear_s[np.isfinite(recorded.clear_s)]:
        i = int(np.flatnonzero(np.isclose(rp.t, t_clear))[0])
        assert cleared[i] > cleared[i - 1]
    assert cleared[-1] == np.isfinite(recorded.clear_s).sum()
    # Localisation: estimated poses are near, not equal to, the true ones.
    err = np.linalg.norm(rp["steps/agent_pose"] - rp.agent_xy, axis=-1)
    assert 0 < np.median(err) < 1.0


def test_tables_hold_what_happened(recorded):
    rp = recorded.replay
    det = rp.table("detections")
    np.testing.assert_array_equal(det.to_numpy(), recorded.detections)
    msgs = rp.table("messages")
    assert len(msgs) == recorded.comm["sent"].sum()
    assert msgs["delivered"].sum() == recorded.comm["delivered"].sum()
    kinds = rp.meta["message_kinds"]
    for kind, (sent, delivered, nbytes) in recorded.comm["by_kind"].items():
        rows = msgs[msgs["kind"] == kinds.index(kind)]
        assert (len(rows), rows["delivered"].sum(), rows["bytes"].sum()) == (
            sent, delivered, nbytes,
        )  # fmt: skip
    reports = rp.table("reports")
    assert len(reports) == len(recorded.reports)
    assert list(reports["lost"]) == [r.lost for r in recorded.reports]
    # HQ's orders are assignments to agents, each one of the messages sent.
    assign = rp.table("assignments")
    assert len(assign) > 0 and assign["agent"].between(0, 2).all()
    n_orders = sum(
        recorded.comm["by_kind"].get(k, (0, 0, 0))[0]
        for k in ("track-assignment", "goal-assignment")
    )
    assert len(assign) == n_orders


def test_tracks_follow_their_targets(recorded):
    """Each recorded track of a true target lies near that target at its step: the rows are
    labelled and timed right."""
    rp = recorded.replay
    tr = rp.table("tracks")
    true = tr[tr["label"] >= 0]
    assert len(true) > 20
    steps, labels = true["step"].to_numpy(), true["label"].to_numpy()
    target = rp.target_xy[steps, labels]
    ok = np.isfinite(target[:, 0])
    mean = true[["x", "y"]].to_numpy()
    dist = np.linalg.norm(mean[ok] - target[ok], axis=1)
    assert np.median(dist) < 3.0
    # Against the wrong target the same tracks are far off.
    other = rp.target_xy[steps, (labels + 1) % rp.target_xy.shape[1]]
    ok2 = np.isfinite(other[:, 0])
    assert np.median(np.linalg.norm(mean[ok2] - other[ok2], axis=1)) > 3 * np.median(dist)
    assert (tr["pxx"] > 0).all() and (tr["pxx"] * tr["pyy"] >= tr["pxy"] ** 2 - 1e-12).all()
    assert set(tr["owner"]) <= {-1, 0, 1, 2}


def test_belief_frames_once_a_second(recorded):
    rp = recorded.replay
    bt = rp["belief/t"]
    np.testing.assert_allclose(np.diff(bt), 1.0)
    assert bt[0] == 0.0 and bt[-1] > rp.duration_s - 1.0
    p = rp["belief/p"][:, rp["belief/cells"]]
    assert p.min() >= round(0.1 * 255) and p.max() <= round(0.9 * 255)  # the belief's clamp
    assert (p[0] == 128).mean() > 0.5  # at first most cells are unknown (0.5)
    if bt[-1] == rp.duration_s:  # the last frame is the final belief
        cells = recorded.geometry.cell_flat
        final = np.rint(recorded.final_belief * 255)
        np.testing.assert_array_equal(rp["belief/p"][-1].ravel()[cells], final)
    assert np.isnan(rp.belief_at(30.0)[~rp["belief/cells"]]).all()


def test_round_trip_is_exact(recorded, saved):
    back = Replay.load(saved)
    assert back.meta == json.loads(json.dumps(recorded.replay.meta))
    assert set(back.arrays) == set(recorded.replay.arrays)
    for name, arr in recorded.replay.arrays.items():
        got = back.arrays[name]
        assert got.dtype == arr.dtype, name
        np.testing.assert_array_equal(got, arr, err_msg=name)
    assert set(TABLES) <= {name.split("/")[0] for name in back.arrays}


def test_numpy_reads_it_without_searchtrack(saved):
    with np.load(saved) as z:
        meta = json.loads(z["meta.json"])
        assert meta["version"] == FORMAT_VERSION
        xy = z["steps/agent_xy"]
        assert xy.shape == (len(z["steps/t"]), meta["n_agents"], 2)
        assert z["belief/p"].dtype == np.uint8


def _rewrite_meta(src: Path, dst: Path, **changes) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "meta.json":
                data = json.dumps({**json.loads(data), **changes}).encode()
            zout.writestr(item, data)
    return dst


def test_other_versions_and_damage_are_refused(saved, tmp_path, capsys):
    old = _rewrite_meta(saved, tmp_path / "old.replay", version=0)
    with pytest.raises(ConfigError, match=f"version 0.*reads version {FORMAT_VERSION}"):
        Replay.load(old)
    assert "version 0" in bad_input(["replay", old], capsys)
    cut = tmp_path / "cut.replay"
    cut.write_bytes(saved.read_bytes()[: saved.stat().st_size // 2])
    assert "damaged or truncated" in bad_input(["replay", cut], capsys)
    other = _rewrite_meta(saved, tmp_path / "other.replay", format="something-else")
    assert "not a searchtrack replay" in bad_input(["replay", other], capsys)
    assert "does not exist" in bad_input(["replay", tmp_path / "none.replay"], capsys)


def test_cli_records_and_summarises(tmp_path, capsys):
    out = tmp_path / "run.replay"
    argv = ["run", "--env", "open", "--agents", "2", "--targets", "1", "--seed", "1",
            "--cap-s", "20", "--record", out]  # fmt: skip
    code, stdout, err = cli(argv, capsys)
    assert code == 0, err
    assert f"replay written to {out}" in stdout
    rp = Replay.load(out)
    assert rp.meta["n_agents"] == 2 and rp.duration_s == pytest.approx(20.0)
    code, stdout, err = cli(["replay", out], capsys)
    assert code == 0, err
    assert "2 agents, 1 targets" in stdout and "101 steps" in stdout
    # A bad output path is refused before the mission runs.
    assert "--record" in bad_input([*argv[:-1], tmp_path / "run.txt"], capsys)


def test_lookups_by_time_and_step(recorded):
    rp = recorded.replay
    steps = rp["tracks/step"]
    covered = 0
    for i in range(len(rp.t)):
        rows = rp.track_rows(i)
        assert (steps[rows] == i).all()
        covered += rows.stop - rows.start
    assert covered == len(steps)
    bt = rp["belief/t"]
    assert rp.belief_frame_at(10.0) == int(np.flatnonzero(bt <= 10.0)[-1])
    assert rp.belief_frame_at(-5.0) == 0 and rp.belief_frame_at(1e9) == len(bt) - 1
    assert rp.step_at(rp.t[7]) == 7
    stars = rp.cleared_xy()
    for k, t_clear in enumerate(rp["targets/clear_s"]):
        if np.isfinite(t_clear):
            i = rp.step_at(t_clear)
            np.testing.assert_array_equal(stars[k], rp.target_xy[i - 1, k])
        else:
            assert np.isnan(stars[k]).all()
