"""The compiled belief loops equal the array expressions they replace, bit for bit."""

from __future__ import annotations

import numpy as np

from searchtrack.belief.kernels import adopt_rows, evidence_cells, newer_than, take_evidence


def _evidence(rng, n=5, m=300):
    miss = (rng.random((n, m)) < 0.2) * rng.integers(1, 5, size=(n, m))
    hit = (rng.random((n, m)) < 0.05) * rng.integers(1, 3, size=(n, m))
    return miss.astype(np.int32), hit.astype(np.int32)


def test_evidence_cells_counts_cells_with_any_evidence():
    miss, hit = _evidence(np.random.default_rng(0))
    want = np.count_nonzero((miss > 0) | (hit > 0), axis=1)
    np.testing.assert_array_equal(evidence_cells(miss, hit), want)


def test_take_evidence_matches_the_array_version_and_clears_every_buffer():
    rng = np.random.default_rng(1)
    miss, hit = _evidence(rng)
    n = miss.shape[0]
    ok = np.array([True, False, True, True, False])
    miss_inc, hit_inc, weight = rng.normal(size=n), rng.normal(size=n), rng.random(n)
    agents = np.flatnonzero(ok)
    m, h = miss[agents], hit[agents]
    ai, cells = np.nonzero((m > 0) | (h > 0))
    a = agents[ai]
    inc = (m[ai, cells] * miss_inc[a] + h[ai, cells] * hit_inc[a]) * weight[a]
    seen = (m > 0).any(axis=0)

    got_cells, got_inc, got_seen = take_evidence(miss, hit, ok, miss_inc, hit_inc, weight)
    np.testing.assert_array_equal(got_cells, cells)
    np.testing.assert_array_equal(got_inc, inc)  # same values in the same order
    np.testing.assert_array_equal(got_seen, seen)
    assert not miss.any() and not hit.any()


def test_adopt_rows_takes_only_newer_cells():
    rng = np.random.default_rng(2)
    p, t = rng.random((6, 200)), rng.integers(0, 5, size=(6, 200)).astype(float)
    src, dst = 5, np.array([0, 2, 3])
    newer = t[src][None, :] > t[dst]
    want_p = np.where(newer, p[src][None, :], p[dst])
    want_t = np.where(newer, t[src][None, :], t[dst])
    untouched = p[[1, 4]].copy()
    adopt_rows(p, t, src, dst)
    np.testing.assert_array_equal(p[dst], want_p)
    np.testing.assert_array_equal(t[dst], want_t)
    np.testing.assert_array_equal(p[[1, 4]], untouched)


def test_newer_than_counts_cells_updated_after_each_time():
    rng = np.random.default_rng(3)
    t_row = rng.integers(0, 10, size=500).astype(float)
    since = np.array([-np.inf, 0.0, 4.0, 9.0, 3.0])
    want = (t_row[None, :] > since[:, None]).sum(axis=1)
    np.testing.assert_array_equal(newer_than(t_row, since), want)
