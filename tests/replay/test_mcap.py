"""MCAP export (the optional 'mcap' extra): the file is MCAP, with the topics and counts the
module documents, and positions as recorded."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.scenario import Scenario
from searchtrack.sim.engine import run_mission

fg = pytest.importorskip("foxglove", reason="the 'mcap' extra is not installed")
mcap_reader = pytest.importorskip("mcap.reader", reason="the 'mcap' extra is not installed")
decoder = pytest.importorskip("mcap_protobuf.decoder", reason="the 'mcap' extra is not installed")


def test_mcap_topics_and_positions(tmp_path):
    from searchtrack.replay.mcap import write_mcap

    sc = Scenario().replace(
        map={"env": "open"}, agents={"count": 2}, targets={"count": 2}, cap_s=20, seed=4
    )
    rp = run_mission(sc, "nearest-frontier", replay=True).replay
    path = write_mcap(rp, tmp_path / "m.mcap", hz=1.0)
    assert path.read_bytes()[:8] == b"\x89MCAP0\r\n"
    counts: dict[str, int] = {}
    scenes = []
    with open(path, "rb") as fh:
        reader = mcap_reader.make_reader(fh, decoder_factories=[decoder.DecoderFactory()])
        for _, channel, message, proto in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/scene":
                scenes.append((message.log_time, proto))
    assert counts == {"/map": 1, "/belief": len(rp["belief/t"]), "/scene": 21}
    # The scene at t = 10 s has agent 1 where the replay has it.
    log_time, update = scenes[10]
    assert log_time == 10 * 10**9
    agent = next(e for e in update.entities if e.id == "agent-1")
    got = agent.spheres[0].pose.position
    np.testing.assert_allclose([got.x, got.y], rp.agent_xy[rp.step_at(10.0), 1])
