"""The radio (SPEC 13): channel models, faults, accounting and the message size model."""

import numpy as np
import pytest

from searchtrack.comms.channel import IIDChannel, Radio, RangeChannel, make_channel
from searchtrack.comms.messages import (
    HEADER_BYTES,
    HQ,
    BeliefUpdate,
    Message,
    Status,
    payload_bytes,
)
from searchtrack.errors import ConfigError
from searchtrack.scenario import CommSpec
from searchtrack.world.grid import OccupancyMap


def radio(model, n=2, hq=(0.0, 0.0), loss=None, seed=0):
    r = Radio(
        model,
        n,
        np.array(hq),
        np.zeros(n) if loss is None else np.array(loss),
        np.random.default_rng(seed + 100),
    )
    return r


def ping(sender, receiver=HQ):
    return Message(sender, receiver)


def test_iid_loss_rate_and_accounting():
    r = radio(IIDChannel(0.3, np.random.default_rng(5)))
    ok = r.send([ping(0) for _ in range(20000)], 0.0)
    assert ok.mean() == pytest.approx(0.7, abs=0.015)
    assert r.sent[0] == 20000 and r.delivered[0] == ok.sum()
    assert r.bytes[0] == 20000 * HEADER_BYTES
    assert r.total_lost == int((~ok).sum())
    assert radio(IIDChannel(0.0, np.random.default_rng(0))).send([ping(1)] * 10, 0.0).all()
    assert not radio(IIDChannel(1.0, np.random.default_rng(0))).send([ping(1)] * 10, 0.0).any()


def test_iid_without_loss_draws_nothing():
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    radio(IIDChannel(0.0, rng)).send([ping(0)] * 50, 0.0)
    assert rng.bit_generator.state == state


def wall_map():
    occ = np.zeros((100, 100), dtype=bool)  # 40 m square at 0.4 m
    occ[:, 49:51] = True  # a wall at x ≈ 20 m
    occ[:5, 49:51] = False  # with a gap at the bottom
    return OccupancyMap(occ, 0.4, name="wall")


def range_radio(hq_xy, agent_xy):
    model = RangeChannel(wall_map(), 5.0, 20.0, 1.0, IIDChannel(0.0, np.random.default_rng(0)))
    r = radio(model, n=len(agent_xy), hq=hq_xy)
    r.agent_xy = np.array(agent_xy, dtype=float)
    return r


def test_range_close_with_line_of_sight_always_goes():
    r = range_radio((10.0, 20.0), [[13.0, 20.0]])
    assert r.send([ping(0)] * 5, 0.0).all()


def test_range_close_behind_a_wall_is_rate_limited():
    r = range_radio((18.0, 30.0), [[22.0, 30.0]])  # 4 m apart, wall between
    ok = r.send([ping(0)] * 5, 0.0)
    assert ok.tolist() == [True, False, False, False, False]


def test_range_far_band_gets_far_rate_per_sender():
    r = range_radio((5.0, 5.0), [[5.0, 20.0], [5.0, 19.0]])  # 15 m and 14 m away
    delivered = 0
    for k in range(50):  # 10 s at 5 Hz, one message per step from agent 0
        delivered += int(r.send([ping(0)], k * 0.2)[0])
    assert delivered == 10  # 1 Hz
    # The other agent's bucket is its own.
    assert r.send([ping(1)], 0.0)[0]


def test_range_beyond_far_is_blackout_both_ways():
    r = range_radio((2.0, 2.0), [[35.0, 35.0]])
    assert not r.send([ping(0), Message(HQ, 0)], 0.0).any()


def test_make_channel_knows_its_models():
    spec = CommSpec(model="range", close_m=3.0, far_m=10.0)
    m = make_channel("range", spec, wall_map(), np.random.default_rng(0))
    assert isinstance(m, RangeChannel) and m.close_m == 3.0 and m.far_m == 10.0
    with pytest.raises(ConfigError, match="unknown channel model 'mesh'"):
        make_channel("mesh", spec, wall_map(), np.random.default_rng(0))


def test_publisher_loss_and_breakdown():
    rng = np.random.default_rng(1)
    r = radio(IIDChannel(0.0, rng), n=3, loss=[0.0, 0.5, 0.0])
    ok = r.send([ping(1) for _ in range(4000)], 0.0)
    assert ok.mean() == pytest.approx(0.5, abs=0.03)
    assert r.send([ping(0)] * 10, 0.0).all()  # others unaffected
    r.silence(2)
    assert r.silent.tolist() == [False, False, True]
    with pytest.raises(ValueError, match="read-only"):  # only through silence()
        r.silent[0] = True
    assert not r.send([ping(2), Message(HQ, 2)], 0.0).any()  # neither sends nor hears
    # ... also when only HQ sends in the batch (HQ's replies and assignments go alone).
    assert r.send([Message(HQ, 2), Message(HQ, 1)], 0.0).tolist() == [False, True]
    assert r.delivered[-1] == 1


def test_size_model():
    assert payload_bytes(np.zeros(3)) == 24
    assert payload_bytes(np.zeros(3, dtype=np.int64)) == 12
    assert payload_bytes(np.zeros(2, dtype=np.float32)) == 16  # the model counts 8 per float
    assert payload_bytes(np.zeros(5, dtype=bool)) == 20
    assert payload_bytes([1, 2.0]) == 12
    st = Status(0, HQ, np.zeros(2), 1, 3, -1, np.zeros(2))
    assert st.size_bytes() == HEADER_BYTES + 16 + 4 + 4 + 4 + 16
    up = BeliefUpdate(0, HQ, n_cells=10, n_detections=1, n_tracks=2)
    assert up.size_bytes() == HEADER_BYTES + 10 * 16 + 32 + 2 * 164
    r = radio(IIDChannel(0.0, np.random.default_rng(0)))
    r.send([st, up], 0.0)
    assert r.bytes[0] == st.size_bytes() + up.size_bytes()
    assert r.by_kind["status"] == [1, 1, st.size_bytes()]
