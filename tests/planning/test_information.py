"""Information utilities (SPEC 8): cell gain, J_explore, J_exploit and path sampling.

Each kernel is checked against a hand computation or a plain numpy reference written here, and
against the qualitative behaviour the decisions rely on (unknown beats explored, relaxed beats
fresh, in view beats lost, near beats far).
"""

import math

import numpy as np
import pytest

from searchtrack.belief.search_grid import relaxed
from searchtrack.planning.information import (
    expected_gain,
    exploit_gains,
    explore_gains,
    path_samples,
)
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.visibility import BeliefGeometry

CLAMP = (0.1, 0.9)
RATE = 1.0 / 90.0


def H(p):
    """Bernoulli entropy [nats], written out by hand."""
    return -(p * math.log(p) + (1 - p) * math.log(1 - p))


# ---------------------------------------------------------------------------- expected_gain


def test_expected_gain_matches_a_hand_computation_at_one_half():
    # p = 0.5, α = 0.1, β = 0: P(z=1) = 0.45 with posterior 1 → clamped to 0.9;
    # P(z=0) = 0.55 with posterior 0.05 / 0.55 = 0.0909 → clamped to 0.1.
    expected = H(0.5) - (0.45 * H(0.9) + 0.55 * H(0.1))
    assert expected == pytest.approx(math.log(2) - H(0.1))  # H(0.9) = H(0.1)
    got = expected_gain(np.array([0.5]), 0.1, 0.0, CLAMP)
    assert got.shape == (1,)
    assert got[0] == pytest.approx(expected, abs=1e-12)
    assert got[0] == pytest.approx(0.368064, abs=1e-6)


def test_expected_gain_without_clamp_effects_uses_both_posteriors():
    # α = 0.2, β = 0.1 and a loose clamp: no posterior hits a bound.
    a, b, p = 0.2, 0.1, 0.5
    pz1 = (1 - a) * p + b * (1 - p)  # 0.45
    p1 = (1 - a) * p / pz1  # 0.888...
    p0 = a * p / (1 - pz1)  # 0.1818...
    expected = H(p) - (pz1 * H(p1) + (1 - pz1) * H(p0))
    got = expected_gain(np.array([p]), a, b, (0.01, 0.99))[0]
    assert got == pytest.approx(expected, abs=1e-12)
    # Posteriors inside (0.1, 0.9) are untouched by that clamp ...
    assert expected_gain(np.array([p]), a, b, CLAMP)[0] == pytest.approx(expected, abs=1e-12)
    # ... but a tighter one moves both: (0.2, 0.8) caps 0.889 at 0.8 and lifts 0.182 to 0.2.
    tight = expected_gain(np.array([p]), a, b, (0.2, 0.8))[0]
    assert tight == pytest.approx(H(p) - (pz1 * H(0.8) + (1 - pz1) * H(0.2)), abs=1e-12)


@pytest.mark.parametrize("alpha", [0.01, 0.1, 0.2])
def test_expected_gain_is_zero_at_the_lower_clamp_bound(alpha):
    # At p = 0.1 with β = 0: a detection gives posterior 1 → 0.9, no detection a posterior below
    # 0.1 → 0.1. Both have entropy H(0.1), so the expected posterior entropy equals H(p): no gain.
    p = 0.1
    pz1 = (1 - alpha) * p
    hand = H(p) - (pz1 * H(0.9) + (1 - pz1) * H(0.1))
    assert hand == pytest.approx(0.0, abs=1e-15)
    assert expected_gain(np.array([p]), alpha, 0.0, CLAMP)[0] == pytest.approx(0.0, abs=1e-12)
    # Below the bound it is clamped first, so still no gain.
    assert expected_gain(np.array([0.02]), alpha, 0.0, CLAMP)[0] == pytest.approx(0.0, abs=1e-12)


def test_expected_gain_decreases_from_one_half_toward_the_bound():
    p = np.linspace(0.5, 0.1, 41)
    g = expected_gain(p, 0.1, 0.0, CLAMP)
    assert np.all(np.diff(g) < 0)
    assert g[0] == pytest.approx(math.log(2) - H(0.1), abs=1e-12)
    # While both posteriors clamp, gain(p) = H(p) − H(0.1).
    assert g[20] == pytest.approx(H(p[20]) - H(0.1), abs=1e-12)
    assert np.all(g >= -1e-12)


# ---------------------------------------------------------------------------- J_explore


def geometry(range_m=8.0, occlusion=False, occupied=None):
    occ = np.zeros((50, 50), dtype=bool) if occupied is None else occupied
    return BeliefGeometry(OccupancyMap(occ, 0.4), 1.0, range_m, occlusion)


def cut_for(geo, range_m):
    """Per cell, how many footprint entries lie within ``range_m`` (as the method builds it)."""
    owner = np.repeat(np.arange(geo.n_cells), np.diff(geo.fp_ptr))
    keep = geo.fp_dist <= np.float32(range_m)
    return np.bincount(owner[keep], minlength=geo.n_cells).astype(np.int64)


def cell_at(geo, x, y):
    return int(geo.index_at(np.array([x, y])))


def run_explore(
    geo, cut, cands, p_last, t_last, rate=0.0, freeze=np.inf, alpha=0.1, stamp=None, epoch=0
):
    """``cands``: list of candidates, each a list of (cell, time) samples."""
    cells = np.array([c for cand in cands for c, _ in cand], dtype=np.int64)
    times = np.array([t for cand in cands for _, t in cand], dtype=float)
    ptr = np.concatenate([[0], np.cumsum([len(c) for c in cands])]).astype(np.int64)
    if stamp is None:
        stamp = np.zeros(geo.n_cells, dtype=np.int64)
    return explore_gains(
        geo.fp_ptr,
        geo.fp_cells,
        cut,
        cells,
        times,
        ptr,
        p_last,
        t_last,
        rate,
        freeze,
        alpha,
        0.0,
        CLAMP[0],
        CLAMP[1],
        stamp,
        epoch,
    )


def reference_explore(geo, range_m, cand, p_last, t_last, rate, alpha=0.1, freeze=np.inf):
    """Sum of expected_gain over the union of the samples' footprints, each cell at the time of
    the first sample that sees it."""
    first_t: dict[int, float] = {}
    for c0, t in cand:
        for c in geo.footprint(c0, range_m)[0].tolist():
            first_t.setdefault(c, t)
    cells = np.array(sorted(first_t), dtype=np.int64)
    t = np.array([first_t[c] for c in cells.tolist()])
    p = np.array(
        [
            relaxed(p_last[c : c + 1], t_last[c : c + 1], ti, rate, freeze)[0]
            for c, ti in zip(cells, t, strict=True)
        ]
    )
    return float(expected_gain(p, alpha, 0.0, CLAMP).sum()), cells


def test_cut_selects_the_footprint_within_range():
    geo = geometry()
    cut = cut_for(geo, 5.0)
    c = cell_at(geo, 10.5, 10.5)
    lo = geo.fp_ptr[c]
    mine = geo.fp_cells[lo : lo + cut[c]]
    ref, _ = geo.footprint(c, 5.0)
    assert set(mine.tolist()) == set(ref.tolist())
    d = np.hypot(*(geo.cell_xy[mine] - geo.cell_xy[c]).T)
    assert d.max() <= 5.0 + 1e-6
    assert 60 < mine.size < 100  # about π·5² cells of 1 m²


def test_explore_gain_is_the_sum_over_the_union_of_footprints():
    geo = geometry()
    r = 5.0
    cut = cut_for(geo, r)
    rng = np.random.default_rng(0)
    p_last = rng.uniform(0.1, 0.6, geo.n_cells)
    t_last = np.zeros(geo.n_cells)
    # Three overlapping samples: a cell seen from two of them counts once.
    cand = [(cell_at(geo, x, 10.5), 0.0) for x in (6.5, 8.5, 10.5)]
    gains, _ = run_explore(geo, cut, [cand], p_last, t_last)
    ref, _ = reference_explore(geo, r, cand, p_last, t_last, 0.0)
    assert gains[0] == pytest.approx(ref, rel=1e-9)
    # Counting each footprint separately would be more: the overlap is real.
    separate = sum(
        expected_gain(p_last[geo.footprint(c, r)[0]], 0.1, 0.0, CLAMP).sum() for c, _ in cand
    )
    assert separate > gains[0] * 1.3
    # Repeating a sample adds nothing.
    again, _ = run_explore(geo, cut, [cand + cand], p_last, t_last)
    assert again[0] == pytest.approx(gains[0], rel=1e-12)
    # Each candidate is scored on its own: identical candidates score the same.
    both, _ = run_explore(geo, cut, [cand, cand, cand[:1]], p_last, t_last)
    assert both[0] == pytest.approx(gains[0], rel=1e-12)
    assert both[1] == pytest.approx(gains[0], rel=1e-12)
    single, _ = reference_explore(geo, r, cand[:1], p_last, t_last, 0.0)
    assert both[2] == pytest.approx(single, rel=1e-9)


def test_unknown_space_scores_higher_than_freshly_seen_space():
    geo = geometry()
    cut = cut_for(geo, 5.0)
    now = 50.0
    x = geo.cell_xy[:, 0]
    p_last = np.where(x > 10.0, 0.5, 0.1)
    t_last = np.where(x > 10.0, 0.0, now)
    toward_unknown = [(cell_at(geo, 14.5, 10.5), now + 5.0), (cell_at(geo, 16.5, 10.5), now + 10.0)]
    toward_seen = [(cell_at(geo, 5.5, 10.5), now + 5.0), (cell_at(geo, 3.5, 10.5), now + 10.0)]
    gains, _ = run_explore(geo, cut, [toward_unknown, toward_seen], p_last, t_last, rate=RATE)
    assert gains[0] > 5 * gains[1]
    assert gains[1] > 0  # a fresh cell has relaxed a little by the visit time


def test_relaxation_makes_old_explored_cells_worth_revisiting():
    geo = geometry()
    r = 5.0
    cut = cut_for(geo, r)
    now = 200.0
    x = geo.cell_xy[:, 0]
    p_last = np.full(geo.n_cells, 0.1)
    t_last = np.where(x > 10.0, 0.0, now)  # right half explored long ago, left half just now
    old = [(cell_at(geo, 15.5, 10.5), now)]
    fresh = [(cell_at(geo, 4.5, 10.5), now)]
    gains, _ = run_explore(geo, cut, [old, fresh], p_last, t_last, rate=RATE)
    # Old cells have relaxed to 0.1·e^{200/90} > 0.5 → 0.5: full value; fresh ones are at the bound.
    n_old = geo.footprint(old[0][0], r)[0].size
    assert gains[0] == pytest.approx(n_old * (math.log(2) - H(0.1)), rel=1e-9)
    assert gains[1] == pytest.approx(0.0, abs=1e-9)
    # Without relaxation (rate 0) the old cells are worth nothing either.
    static, _ = run_explore(geo, cut, [old, fresh], p_last, t_last, rate=0.0)
    assert static[0] == pytest.approx(0.0, abs=1e-9)
    # Once relaxation of low cells is frozen (all targets found), they stay at p_last.
    frozen, _ = run_explore(geo, cut, [old], p_last, t_last, rate=RATE, freeze=0.0)
    assert frozen[0] == pytest.approx(0.0, abs=1e-9)


def test_belief_is_taken_at_the_visit_time():
    geo = geometry()
    r = 5.0
    cut = cut_for(geo, r)
    p_last = np.full(geo.n_cells, 0.1)
    t_last = np.full(geo.n_cells, 100.0)
    c = cell_at(geo, 10.5, 10.5)
    visits = [[(c, 100.0)], [(c, 130.0)], [(c, 160.0)], [(c, 300.0)]]
    gains, _ = run_explore(geo, cut, visits, p_last, t_last, rate=RATE)
    assert np.all(np.diff(gains) > 0)
    for g, cand in zip(gains, visits, strict=True):
        ref, _ = reference_explore(geo, r, cand, p_last, t_last, RATE)
        assert g == pytest.approx(ref, rel=1e-9)
    # A cell seen from two samples counts with the first one's time.
    c2 = cell_at(geo, 11.5, 10.5)
    two, _ = run_explore(geo, cut, [[(c, 130.0), (c2, 160.0)]], p_last, t_last, rate=RATE)
    ref, _ = reference_explore(geo, r, [(c, 130.0), (c2, 160.0)], p_last, t_last, RATE)
    assert two[0] == pytest.approx(ref, rel=1e-9)


def test_stamp_and_epoch_give_the_same_result_on_repeated_calls():
    geo = geometry()
    cut = cut_for(geo, 6.0)
    rng = np.random.default_rng(1)
    p_last = rng.uniform(0.1, 0.9, geo.n_cells)
    t_last = rng.uniform(0.0, 50.0, geo.n_cells)
    cands = [
        [(cell_at(geo, 4.5, 4.5), 60.0), (cell_at(geo, 6.5, 5.5), 65.0)],
        [(cell_at(geo, 15.5, 15.5), 70.0)],
        [(cell_at(geo, 10.5, 3.5), 61.0), (cell_at(geo, 10.5, 8.5), 75.0)],
    ]
    stamp = np.zeros(geo.n_cells, dtype=np.int64)
    first, epoch = run_explore(geo, cut, cands, p_last, t_last, rate=RATE, stamp=stamp, epoch=0)
    assert epoch == 3
    second, epoch2 = run_explore(
        geo, cut, cands, p_last, t_last, rate=RATE, stamp=stamp, epoch=epoch
    )
    assert epoch2 == 6
    np.testing.assert_array_equal(first, second)
    # Another set in between, then the first again: still identical, and equal to a fresh stamp.
    run_explore(geo, cut, cands[::-1], p_last, t_last, rate=RATE, stamp=stamp, epoch=epoch2)
    third, _ = run_explore(
        geo, cut, cands, p_last, t_last, rate=RATE, stamp=stamp, epoch=epoch2 + 3
    )
    np.testing.assert_array_equal(first, third)
    fresh, _ = run_explore(geo, cut, cands, p_last, t_last, rate=RATE)
    np.testing.assert_array_equal(first, fresh)
    for g, cand in zip(first, cands, strict=True):
        ref, _ = reference_explore(geo, 6.0, cand, p_last, t_last, RATE)
        assert g == pytest.approx(ref, rel=1e-9)


def test_explore_respects_occlusion_in_the_footprints():
    occ = np.zeros((50, 50), dtype=bool)
    occ[:, 25] = True  # a wall at x = 10.0–10.4 m
    geo = geometry(occlusion=True, occupied=occ)
    cut = cut_for(geo, 8.0)
    x = geo.cell_xy[:, 0]
    p_last = np.where(x > 10.2, 0.5, 0.1)  # unknown only behind the wall
    t_last = np.zeros(geo.n_cells)
    behind_wall = [(cell_at(geo, 8.5, 10.5), 0.0)]
    gains, _ = run_explore(geo, cut, [behind_wall], p_last, t_last)
    assert gains[0] == pytest.approx(0.0, abs=1e-12)
    open_geo = geometry(occlusion=False, occupied=occ)
    open_gains, _ = run_explore(
        open_geo, cut_for(open_geo, 8.0), [[(cell_at(open_geo, 8.5, 10.5), 0.0)]], p_last, t_last
    )
    assert open_gains[0] > 1.0


# ---------------------------------------------------------------------------- J_exploit

Q = 0.02
ALPHA = 0.1
SIGMA1 = 1.0
LOC_VAR = 0.05**2
FREE = np.zeros((50, 50), dtype=bool)  # 20 × 20 m at 0.4 m
TIMES = 0.2 * np.arange(1, 16)


def p0(pos_var=4.0, vel_var=0.04):
    return np.diag([pos_var, pos_var, vel_var, vel_var])


def run_exploit(
    cands,
    targets,
    covs,
    weights=None,
    range_m=5.0,
    grid=FREE,
    occlusion=False,
    times=TIMES,
    clear=None,
    tail_s=0.0,
    uncertain_range=False,
):
    """``cands``: list of (H, 2) agent positions at ``times``; ``targets``: list of (H, 2);
    ``clear``: per target clear threshold on tr(Σ_pos) (default 0: never cleared); ``tail_s``
    and ``uncertain_range``: the terminal close-in rollout (at 0.4 m/s, 1 m standoff) and the
    expected-range noise."""
    k = len(cands)
    h = len(times)
    samp_xy = np.concatenate(cands).astype(float)
    samp_t = np.tile(times, k)
    ptr = np.arange(0, k * h + 1, h, dtype=np.int64)
    tgt = np.stack(targets, axis=1)  # (H, T, 2)
    tgt_xy = np.tile(tgt, (k, 1, 1))
    w = np.ones(len(targets)) if weights is None else np.asarray(weights, dtype=float)
    tgt_clear = np.zeros(len(targets)) if clear is None else np.asarray(clear, dtype=float)
    return exploit_gains(
        samp_xy,
        samp_t,
        ptr,
        np.ascontiguousarray(tgt_xy),
        np.ascontiguousarray(np.array(covs, dtype=float)),
        w,
        0.0,
        Q,
        range_m,
        ALPHA,
        SIGMA1,
        LOC_VAR,
        grid,
        0.0,
        0.0,
        0.4,
        occlusion,
        tgt_clear,
        round(tail_s / 0.2),
        0.2,
        0.4,
        1.0,
        uncertain_range,
    )


def reference_exploit(agent, target, cov, range_m=5.0, times=TIMES, clear=0.0):
    """Plain numpy Kalman filter: predict to each sample time, update when in range.

    Without a clear threshold: ½ log det Σ_nominal − ½ log det Σ at the end. When tr(Σ_pos)
    reaches ``clear`` at sample i of n: (½ log det Σ_nominal − log(clear / 2)) · (1 + (n−1−i)/n).
    """
    hm = np.zeros((2, 4))
    hm[0, 0] = hm[1, 1] = 1.0
    p = cov.copy()
    pn = cov.copy()
    t_prev = 0.0
    seen = False
    cleared_at = None
    for i, t in enumerate(times):
        dt = t - t_prev
        t_prev = t
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        q1 = Q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        qm = np.zeros((4, 4))
        qm[np.ix_([0, 2], [0, 2])] = q1
        qm[np.ix_([1, 3], [1, 3])] = q1
        p = f @ p @ f.T + qm
        pn = f @ pn @ f.T + qm
        d = float(np.hypot(*(target[i] - agent[i])))
        if d > range_m:
            continue
        r = ((SIGMA1 * max(d, 0.5)) ** 2 + LOC_VAR) / (1 - ALPHA)
        s = hm @ p @ hm.T + r * np.eye(2)
        k = p @ hm.T @ np.linalg.inv(s)
        p = (np.eye(4) - k @ hm) @ p
        seen = True
        if cleared_at is None and p[0, 0] + p[1, 1] <= clear:
            cleared_at = i
    h_nominal = 0.5 * np.log(np.linalg.det(pn[:2, :2]))
    if cleared_at is not None:
        n = len(times)
        return max(h_nominal - np.log(0.5 * clear), 0.0) * (1 + (n - 1 - cleared_at) / n)
    if not seen:
        return 0.0
    return h_nominal - 0.5 * np.log(np.linalg.det(p[:2, :2]))


def moving_target():
    return np.column_stack([5.0 + 0.2 * TIMES, np.full_like(TIMES, 10.0)])


def test_exploit_matches_a_numpy_kalman_filter():
    tgt = moving_target()
    cov = p0()
    follow = tgt - [3.0, 0.0]
    away = np.column_stack([2.0 - 0.4 * TIMES, np.full_like(TIMES, 10.0)])
    diagonal = np.column_stack([6.0 + 0.3 * TIMES, 7.0 + 0.1 * TIMES])
    gains = run_exploit([follow, away, diagonal], [tgt], [cov], range_m=4.0)
    for g, agent in zip(gains, [follow, away, diagonal], strict=True):
        assert g == pytest.approx(reference_exploit(agent, tgt, cov, range_m=4.0), rel=1e-9)


def test_keeping_a_moving_target_in_view_beats_losing_it():
    tgt = moving_target()  # moves along x at 0.2 m/s
    follow = tgt - [3.0, 0.0]  # 3 m behind, all the way
    away = np.column_stack([2.0 - 0.4 * TIMES, np.full_like(TIMES, 10.0)])  # 3 m + 0.6 m/s
    far = np.column_stack([np.full_like(TIMES, 15.0), np.full_like(TIMES, 18.0)])  # never in range
    gains = run_exploit([follow, away, far], [tgt], [p0()], range_m=4.0)
    d_away = np.hypot(*(tgt - away).T)
    assert (d_away > 4.0).any() and (d_away <= 4.0).any()  # B loses it half way
    assert gains[0] > gains[1] > 0.0
    assert gains[2] == 0.0


def test_occlusion_hides_a_target_behind_a_wall():
    wall = np.zeros((50, 50), dtype=bool)
    wall[:, 25] = True  # x in [10.0, 10.4) m, full height
    agent = np.tile([8.0, 10.0], (len(TIMES), 1))
    tgt = np.tile([12.0, 10.0], (len(TIMES), 1))
    shut = run_exploit([agent], [tgt], [p0()], range_m=8.0, grid=wall, occlusion=True)
    open_ = run_exploit([agent], [tgt], [p0()], range_m=8.0, grid=wall, occlusion=False)
    assert shut[0] == 0.0
    assert open_[0] > 0.0
    # Same side of the wall: visible with occlusion on.
    near = np.tile([9.5, 10.0], (len(TIMES), 1))
    same_side = run_exploit([agent], [near], [p0()], range_m=8.0, grid=wall, occlusion=True)
    assert same_side[0] > 0.0
    assert same_side[0] == pytest.approx(
        reference_exploit(agent, near, p0(), range_m=8.0), rel=1e-9
    )


def test_closer_is_better():
    tgt = np.tile([10.0, 10.0], (len(TIMES), 1))
    line = np.column_stack([np.zeros_like(TIMES), 0.05 * TIMES])
    at2 = line + np.array([8.0, 10.0])
    at5 = line + np.array([5.0, 10.0])
    gains = run_exploit([at2, at5], [tgt], [p0()], range_m=8.0)
    assert gains[0] > gains[1] > 0.0


def test_weights_scale_the_gain_and_targets_add_up():
    tgt_a = moving_target()
    tgt_b = np.tile([7.0, 12.0], (len(TIMES), 1))
    agent = tgt_a - [3.0, 0.0]
    one = run_exploit([agent], [tgt_a], [p0()])[0]
    assert one > 0
    assert run_exploit([agent], [tgt_a], [p0()], weights=[2.5])[0] == pytest.approx(
        2.5 * one, rel=1e-12
    )
    assert run_exploit([agent], [tgt_a], [p0()], weights=[0.0])[0] == 0.0
    b = run_exploit([agent], [tgt_b], [p0(2.0)])[0]
    both = run_exploit([agent], [tgt_a, tgt_b], [p0(), p0(2.0)], weights=[1.0, 0.5])[0]
    assert both == pytest.approx(one + 0.5 * b, rel=1e-12)


def test_a_track_cleared_along_the_candidate_is_worth_the_reduction_to_the_threshold():
    tgt = np.tile([10.0, 10.0], (len(TIMES), 1))
    near = np.tile([9.0, 10.0], (len(TIMES), 1))  # 1 m: σ ≈ 1 m, clears within a few samples
    mid = np.tile([8.0, 10.0], (len(TIMES), 1))  # 2 m: clears later
    far = np.tile([5.5, 10.0], (len(TIMES), 1))  # 4.5 m: never reaches tr Σ ≤ 2 m² in 3 s
    cov = p0(4.0)
    cands = [near, mid, far]
    gains = run_exploit(cands, [tgt], [cov], range_m=6.0, clear=[2.0])
    for g, agent in zip(gains, cands, strict=True):
        assert g == pytest.approx(
            reference_exploit(agent, tgt, cov, range_m=6.0, clear=2.0), rel=1e-9
        )
    # Clearing earlier is worth more, and clearing beats not clearing.
    assert gains[0] > gains[1] > gains[2] > 0.0
    # The far candidate never clears: its gain is the plain entropy reduction.
    plain = run_exploit([far], [tgt], [cov], range_m=6.0)[0]
    assert gains[2] == pytest.approx(plain, rel=1e-12)
    # A clearing candidate is worth between one and two times the reduction to the threshold:
    # unobserved, the position variance grows to 4 + 3²·0.04 + 0.02·3³/3 = 4.54 m² per axis, and
    # ½ log det of (2 m² / 2)·I is 0.
    h_nominal = math.log(4.0 + 9 * 0.04 + Q * 27 / 3)
    assert h_nominal < gains[0] < 2 * h_nominal
    assert h_nominal < gains[1] < gains[0]
    # Weights still scale linearly in the clear branch.
    w = run_exploit([near], [tgt], [cov], range_m=6.0, clear=[2.0], weights=[0.5])[0]
    assert w == pytest.approx(0.5 * gains[0], rel=1e-12)


# ---------------------------------------------------------------------------- path_samples


def line_chain(n=21, step=0.5):
    """Cells 0..n-1 on the x axis, each one's predecessor the previous (0 is the start)."""
    cell_xy = np.column_stack([np.arange(n) * step, np.zeros(n)])
    pred = np.arange(-1, n - 1, dtype=np.int64)
    return pred, cell_xy


def test_path_samples_every_spacing_along_the_chain():
    pred, cell_xy = line_chain()  # 10 m straight
    cells, times, ptr, travel, length = path_samples(
        pred, np.array([20], dtype=np.int64), cell_xy, 1.5, 0.4, 100.0, 1e9, np.array([0.0, 0.0])
    )
    np.testing.assert_array_equal(cells, [0, 3, 6, 9, 12, 15, 18, 20])
    np.testing.assert_allclose(times, 100.0 + cell_xy[cells, 0] / 0.4)
    np.testing.assert_array_equal(ptr, [0, 8])
    assert length[0] == pytest.approx(10.0)
    assert travel[0] == pytest.approx(25.0)


def test_path_samples_several_goals_and_the_look_ahead_cut():
    pred, cell_xy = line_chain()
    goals = np.array([20, 4], dtype=np.int64)
    cells, times, ptr, travel, length = path_samples(
        pred, goals, cell_xy, 1.5, 0.4, 0.0, 10.0, np.array([0.0, 0.0])
    )
    # Goal 20: only the first 4 m (10 s at 0.4 m/s) are sampled, the goal itself is not.
    first = cells[ptr[0] : ptr[1]]
    np.testing.assert_array_equal(first, [0, 3, 6])
    assert times[ptr[0] : ptr[1]].max() <= 10.0
    assert travel[0] == pytest.approx(25.0)  # the whole path counts for travel and length
    assert length[0] == pytest.approx(10.0)
    # Goal 4 (2 m): inside the look-ahead, ends with the goal.
    second = cells[ptr[1] : ptr[2]]
    np.testing.assert_array_equal(second, [0, 3, 4])
    assert travel[1] == pytest.approx(5.0)
    assert ptr[2] == cells.size


def test_path_samples_travel_time_is_length_over_speed_on_a_bent_path():
    # Start off the grid point, go up a diagonal, then along x.
    cell_xy = np.array([[0.5, 0.5], [1.5, 1.5], [2.5, 2.5], [3.5, 2.5], [4.5, 2.5], [5.5, 2.5]])
    pred = np.array([-1, 0, 1, 2, 3, 4], dtype=np.int64)
    start = np.array([0.2, 0.1])
    cells, times, _, travel, length = path_samples(
        pred, np.array([5], dtype=np.int64), cell_xy, 1.0, 0.4, 3.0, 1e9, start
    )
    pts = np.vstack([start, cell_xy])
    expected = np.hypot(*np.diff(pts, axis=0).T).sum()
    assert length[0] == pytest.approx(expected)
    assert travel[0] == pytest.approx(expected / 0.4)
    assert cells[-1] == 5
    assert times[-1] == pytest.approx(3.0 + expected / 0.4)
    # Distances along the path between consecutive samples are at least the spacing (the goal
    # sample excepted), and times grow with distance.
    along = (times - 3.0) * 0.4
    assert np.all(np.diff(along)[:-1] >= 1.0 - 1e-9)
    assert np.all(np.diff(times) > 0)


def test_path_samples_goal_at_the_start():
    pred, cell_xy = line_chain()
    cells, times, _, travel, length = path_samples(
        pred, np.array([0], dtype=np.int64), cell_xy, 1.5, 0.4, 7.0, 60.0, np.array([0.0, 0.0])
    )
    np.testing.assert_array_equal(cells, [0])
    np.testing.assert_allclose(times, [7.0])
    assert travel[0] == 0.0 and length[0] == 0.0


# ---------------------------------------------------------------------------- J_exploit repairs


def test_beyond_reach_every_candidate_is_worth_zero_without_the_tail():
    """The flaw the tail repairs: a prediction out of range for the whole horizon gives every
    candidate zero, whether it heads for the target or away from it."""
    tgt = np.tile([18.0, 10.0], (len(TIMES), 1))
    toward = np.column_stack([2.0 + 0.4 * TIMES, np.full_like(TIMES, 10.0)])
    away = np.column_stack([2.0 - 0.4 * TIMES, np.full_like(TIMES, 10.0)])
    plain = run_exploit([toward, away], [tgt], [p0(20.0)], range_m=6.0, clear=[2.0])
    assert plain.tolist() == [0.0, 0.0]
    tail = run_exploit([toward, away], [tgt], [p0(20.0)], range_m=6.0, clear=[2.0], tail_s=30.0)
    assert tail[0] > tail[1] > 0.0  # both get there in the rollout; heading there first is sooner


def test_the_tail_prefers_ending_close_to_ending_far():
    """Both candidates see the target all along; only the one that ends near clears it soon."""
    tgt = np.tile([10.0, 10.0], (len(TIMES), 1))
    hold_far = np.tile([5.5, 10.0], (len(TIMES), 1))  # 4.5 m away throughout
    close_in = np.column_stack([5.5 + 0.2 * TIMES, np.full_like(TIMES, 10.0)])
    args = dict(range_m=8.0, clear=[2.0])
    plain = run_exploit([hold_far, close_in], [tgt], [p0(6.0)], **args)
    tail = run_exploit([hold_far, close_in], [tgt], [p0(6.0)], tail_s=10.0, **args)
    assert tail[1] > tail[0]
    # The relative advantage of closing in grows with the tail.
    assert tail[1] / tail[0] > plain[1] / plain[0]


def test_a_zero_tail_is_the_paper_kernel():
    tgt = moving_target()
    follow = tgt - [3.0, 0.0]
    a = run_exploit([follow], [tgt], [p0()], range_m=4.0, clear=[2.0])
    b = run_exploit([follow], [tgt], [p0()], range_m=4.0, clear=[2.0], tail_s=0.0)
    assert a.tolist() == b.tolist()
    assert a[0] == pytest.approx(reference_exploit(follow, tgt, p0(), range_m=4.0, clear=2.0))


def test_uncertain_range_adds_the_track_variance_to_the_squared_range():
    """With the expected range the same sightings are worth less, and a candidate right on the
    estimate is not measured as if from 0.5 m."""
    tgt = np.tile([10.0, 10.0], (len(TIMES), 1))
    on_top = tgt.copy()
    at3 = tgt - [3.0, 0.0]
    plain = run_exploit([on_top, at3], [tgt], [p0(8.0)], range_m=8.0)
    expected = run_exploit([on_top, at3], [tgt], [p0(8.0)], range_m=8.0, uncertain_range=True)
    assert (expected < plain).all()
    assert expected[0] > expected[1] > 0.0


def test_the_tail_adds_nothing_when_the_target_ends_behind_a_wall():
    wall = np.zeros((50, 50), dtype=bool)
    wall[:, 25] = True  # x in [10.0, 10.4) m
    agent = np.tile([8.0, 10.0], (len(TIMES), 1))
    tgt = np.tile([12.0, 10.0], (len(TIMES), 1))
    args = dict(range_m=8.0, grid=wall, occlusion=True, clear=[2.0])
    assert run_exploit([agent], [tgt], [p0()], tail_s=20.0, **args)[0] == 0.0
    # Without the wall the same tail clears it.
    free = dict(args, occlusion=False)
    assert run_exploit([agent], [tgt], [p0()], tail_s=20.0, **free)[0] > 0.0
