"""Information-gain utilities of candidate trajectories (SPEC 8; paper Eq. 6–8).

J_explore(τ): expected entropy reduction of the search belief over the cells the sensor would see
along τ, each cell counted once, with the belief taken at the time the cell would first be seen
(so explored cells that have relaxed back toward 0.5 are worth revisiting). For a cell with
belief p seen by a sensor with miss probability α and false-positive probability β::

    P(z = 1) = (1 − α) p + β (1 − p)
    gain(p)  = H(p) − [P(z = 1) H(p | z = 1) + P(z = 0) H(p | z = 0)]

with the posteriors clamped as the belief update clamps them.

J_exploit(τ): expected reduction of the Gaussian entropy ½ log((2πe)² |Σ_pos|) of the targets'
tracks (and of third-party report hypotheses) by the time τ ends, simulating Kalman updates at
the times the predicted target position would be in the agent's view along τ
(time–configuration space). A detection happens with probability 1 − α; the expected update
uses R / (1 − α), i.e. the measurement information scaled by the detection probability. The
reduction is measured against the covariance the track would have without any observation.

The inner loops are compiled with numba: every agent evaluates tens of candidates every second,
each touching hundreds of cells, which array code cannot do without building large temporaries.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from searchtrack.world.visibility import clear_line

# ---------------------------------------------------------------------------- scalar helpers


@njit(cache=True, inline="always")
def _h(p: float) -> float:
    if p <= 1e-12 or p >= 1.0 - 1e-12:
        return 0.0
    return -(p * math.log(p) + (1.0 - p) * math.log(1.0 - p))


@njit(cache=True, inline="always")
def _cell_gain(p: float, alpha: float, beta: float, lo: float, hi: float) -> float:
    p = min(max(p, lo), hi)
    pz1 = (1.0 - alpha) * p + beta * (1.0 - p)
    pz0 = 1.0 - pz1
    post = 0.0
    if pz1 > 1e-15:
        p1 = min(max((1.0 - alpha) * p / pz1, lo), hi)
        post += pz1 * _h(p1)
    if pz0 > 1e-15:
        p0 = min(max(alpha * p / pz0, lo), hi)
        post += pz0 * _h(p0)
    return _h(p) - post


@njit(cache=True, inline="always")
def _relaxed(p: float, tl: float, t: float, rate: float, freeze_t: float) -> float:
    if rate == 0.0 or p == 0.5:
        return p  # 0.5 is where relaxation leads: it stays there
    if p < 0.5:
        dt = min(t, freeze_t) - tl
        if dt <= 0.0:
            return p
        return min(0.5, p * math.exp(rate * dt))
    dt = t - tl
    if dt <= 0.0:
        return p
    return max(0.5, 1.0 - (1.0 - p) * math.exp(rate * dt))


def expected_gain(
    p: np.ndarray, miss_prob: float, false_pos_prob: float, clamp: tuple[float, float]
) -> np.ndarray:
    """Expected entropy reduction [nats] of cells with belief ``p`` seen once (array version)."""
    a, b = miss_prob, false_pos_prob
    lo, hi = clamp
    p = np.clip(np.asarray(p, dtype=float), lo, hi)

    def h(q: np.ndarray) -> np.ndarray:
        q = np.clip(q, 1e-12, 1 - 1e-12)
        return -(q * np.log(q) + (1 - q) * np.log1p(-q))

    pz1 = (1 - a) * p + b * (1 - p)
    pz0 = 1 - pz1
    with np.errstate(divide="ignore", invalid="ignore"):
        p1 = np.clip(np.where(pz1 > 0, (1 - a) * p / pz1, 0.5), lo, hi)
        p0 = np.clip(np.where(pz0 > 0, a * p / pz0, 0.5), lo, hi)
    return h(p) - (pz1 * h(p1) + pz0 * h(p0))


# ---------------------------------------------------------------------------- J_explore

#: Size of the per-call table of gains by belief value (a power of two), and the scale that
#: spreads values in [0, 1] over its slots.
_MEMO = 256
_MEMO_SCALE = 4093.0


@njit(cache=True)
def explore_gains(
    fp_ptr: np.ndarray,
    fp_cells: np.ndarray,
    cut: np.ndarray,
    samp_cell: np.ndarray,
    samp_time: np.ndarray,
    cand_ptr: np.ndarray,
    p_last: np.ndarray,
    t_last: np.ndarray,
    rate: float,
    freeze_t: float,
    alpha: float,
    beta: float,
    lo: float,
    hi: float,
    stamp: np.ndarray,
    epoch: int,
) -> tuple[np.ndarray, int]:
    """J_explore of K candidates given as samples (cell, time) grouped by ``cand_ptr``.

    A sample sees the first ``cut[cell]`` footprint entries of its cell (those within the
    agent's range). ``stamp`` (n_cells, int64) marks cells already counted for a candidate; it
    is reused across calls by passing the returned epoch back in, so nothing is cleared.

    A belief holds few distinct values (unseen cells sit at 0.5, often-seen ones at the clamp),
    so the gain of each value is kept in a small direct-mapped table for the call: the same
    value gives the same gain, so the sums are exactly those computed cell by cell.
    """
    k_count = cand_ptr.size - 1
    out = np.zeros(k_count)
    memo_p = np.full(_MEMO, -1.0)
    memo_g = np.zeros(_MEMO)
    for k in range(k_count):
        tag = epoch + k + 1
        g = 0.0
        for s in range(cand_ptr[k], cand_ptr[k + 1]):
            c0 = samp_cell[s]
            t = samp_time[s]
            base = fp_ptr[c0]
            for j in range(base, base + cut[c0]):
                c = fp_cells[j]
                if stamp[c] == tag:
                    continue
                stamp[c] = tag
                p = _relaxed(p_last[c], t_last[c], t, rate, freeze_t)
                slot = int(p * _MEMO_SCALE) & (_MEMO - 1)
                if memo_p[slot] != p:
                    memo_p[slot] = p
                    memo_g[slot] = _cell_gain(p, alpha, beta, lo, hi)
                g += memo_g[slot]
        out[k] = g
    return out, epoch + k_count


@njit(cache=True)
def candidates_touching(
    fp_ptr: np.ndarray,
    fp_cells: np.ndarray,
    cut: np.ndarray,
    samp_cell: np.ndarray,
    cand_ptr: np.ndarray,
    changed: np.ndarray,
) -> np.ndarray:
    """Which candidates (samples grouped by ``cand_ptr``) see a cell marked in ``changed``
    (n_cells, bool): only their J_explore can differ after those cells change."""
    k_count = cand_ptr.size - 1
    out = np.zeros(k_count, dtype=np.bool_)
    for k in range(k_count):
        for s in range(cand_ptr[k], cand_ptr[k + 1]):
            c0 = samp_cell[s]
            base = fp_ptr[c0]
            for j in range(base, base + cut[c0]):
                if changed[fp_cells[j]]:
                    out[k] = True
                    break
            if out[k]:
                break
    return out


@njit(cache=True)
def cells_seen(
    fp_ptr: np.ndarray,
    fp_cells: np.ndarray,
    cut: np.ndarray,
    cells: np.ndarray,
    stamp: np.ndarray,
    epoch: int,
) -> tuple[np.ndarray, int]:
    """The distinct cells in view from any of ``cells`` (each footprint cut at ``cut``), in
    increasing order: ``np.unique`` of their footprints joined. ``stamp`` and ``epoch`` as in
    :func:`explore_gains` (the returned epoch goes into the next call)."""
    tag = epoch + 1
    total = 0
    for c in cells:
        total += cut[c]
    found = np.empty(total, dtype=np.int64)
    count = 0
    for c in cells:
        base = fp_ptr[c]
        for j in range(base, base + cut[c]):
            v = fp_cells[j]
            if stamp[v] != tag:
                stamp[v] = tag
                found[count] = v
                count += 1
    return np.sort(found[:count]), tag


# ---------------------------------------------------------------------------- J_exploit


@njit(cache=True, inline="always")
def _predict(p: np.ndarray, dt: float, q: float) -> None:
    """In place: P ← F P Fᵀ + Q for the constant-velocity model (axes decoupled)."""
    for ax in range(2):
        i, j = ax, ax + 2
        pp, pv, vv = p[i, i], p[i, j], p[j, j]
        p[i, i] = pp + 2 * dt * pv + dt * dt * vv + q * dt**3 / 3
        p[i, j] = pv + dt * vv + q * dt * dt / 2
        p[j, i] = p[i, j]
        p[j, j] = vv + q * dt


@njit(cache=True, inline="always")
def _update(p: np.ndarray, r: float) -> None:
    """In place: position update of P with isotropic measurement variance r."""
    s00 = p[0, 0] + r
    s11 = p[1, 1] + r
    s01 = p[0, 1]
    det = s00 * s11 - s01 * s01
    i00 = s11 / det
    i11 = s00 / det
    i01 = -s01 / det
    k = np.empty((4, 2))
    for a in range(4):
        k[a, 0] = p[a, 0] * i00 + p[a, 1] * i01
        k[a, 1] = p[a, 0] * i01 + p[a, 1] * i11
    new = np.empty((4, 4))
    for a in range(4):
        for b in range(4):
            new[a, b] = p[a, b] - (k[a, 0] * p[0, b] + k[a, 1] * p[1, b])
    for a in range(4):
        for b in range(a, 4):
            v = 0.5 * (new[a, b] + new[b, a])
            p[a, b] = v
            p[b, a] = v


@njit(cache=True, inline="always")
def _noise_var(
    p: np.ndarray, d: float, noise_at_1m: float, loc_var: float, det_prob: float, expected: bool
) -> float:
    """Effective measurement variance per axis [m²] of a sighting from ``d`` metres: the
    sensor's (σ_o·d)² plus the agent's localisation variance, divided by the detection
    probability (a miss is no update). With ``expected`` the squared range is its expectation
    under the target's position uncertainty, |μ − a|² + tr Σ_pos: an agent 2 m from an estimate
    that is itself uncertain by a metre or two is, on average, further from the target."""
    d2 = d * d + (p[0, 0] + p[1, 1] if expected else 0.0)
    return (noise_at_1m * noise_at_1m * max(d2, 0.25) + loc_var) / det_prob


@njit(cache=True, inline="always")
def _half_logdet_pos(p: np.ndarray) -> float:
    det = p[0, 0] * p[1, 1] - p[0, 1] * p[1, 0]
    return 0.5 * math.log(max(det, 1e-300))


@njit(cache=True)
def exploit_gains(
    samp_xy: np.ndarray,
    samp_time: np.ndarray,
    cand_ptr: np.ndarray,
    tgt_xy: np.ndarray,
    tgt_p0: np.ndarray,
    tgt_weight: np.ndarray,
    t0: float,
    q: float,
    range_m: float,
    alpha: float,
    noise_at_1m: float,
    loc_var: float,
    grid: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    occlusion: bool,
    tgt_clear: np.ndarray,
    tail_steps: int = 0,
    tail_dt: float = 0.0,
    tail_closing_mps: float = 0.0,
    tail_standoff_m: float = 0.0,
    uncertain_range: bool = False,
) -> np.ndarray:
    """J_exploit of K candidates given as samples (position, time) grouped by ``cand_ptr``.

    ``tgt_xy`` (M, T, 2) holds each target's predicted position at each sample's time,
    ``tgt_p0`` (T, 4, 4) the targets' covariances at ``t0``, ``tgt_weight`` (T,) their weights
    (1 for tracks, the trust weight for report hypotheses), ``tgt_clear`` (T,) the clear
    threshold on tr(Σ_pos) [m²] (0 for hypotheses, which only a detection can turn into a
    track). A track that would reach its threshold along the candidate is worth the whole
    reduction to that level, more the earlier it gets there (the rest of the samples are free
    for other work): ``(H_nominal − H_clear) · (1 + remaining / samples)``.

    ``tail_steps`` > 0 adds a terminal value (the improved method's, not the paper's): a rollout
    of a base policy past the candidate's last sample, for ``tail_steps`` more steps of
    ``tail_dt`` [s], in which the agent closes in on the target's last predicted position at
    ``tail_closing_mps`` (its speed: a target that wanders is as likely to come nearer as to
    walk away) down to
    ``tail_standoff_m``, measuring it whenever within range — unless the last sample has the
    target in range but behind an obstacle, in which case the straight approach is blocked and
    the tail adds nothing (beyond the range, the line of sight is assumed clear). Without it a
    3 s horizon cannot
    tell a candidate that ends 1 m from the target from one that ends 5 m away — the
    measurement noise grows with distance, so only the first clears the track soon — and gives
    every candidate zero when the prediction is beyond reach within the horizon, leaving the
    explore term (or the first candidate) to decide. With it the value is the time to clear
    under "this candidate, then close in".
    """
    k_count = cand_ptr.size - 1
    n_t = tgt_p0.shape[0]
    out = np.zeros(k_count)
    p = np.empty((4, 4))
    pn = np.empty((4, 4))
    det_prob = max(1.0 - alpha, 1e-6)
    for k in range(k_count):
        total = 0.0
        for tt in range(n_t):
            p[:, :] = tgt_p0[tt]
            pn[:, :] = tgt_p0[tt]
            t_prev = t0
            seen = False
            cleared_at = -1
            n_s = cand_ptr[k + 1] - cand_ptr[k]
            for s in range(cand_ptr[k], cand_ptr[k + 1]):
                dt = samp_time[s] - t_prev
                if dt > 0:
                    _predict(p, dt, q)
                    _predict(pn, dt, q)
                    t_prev = samp_time[s]
                ax, ay = samp_xy[s, 0], samp_xy[s, 1]
                bx, by = tgt_xy[s, tt, 0], tgt_xy[s, tt, 1]
                d = math.hypot(bx - ax, by - ay)
                if d > range_m:
                    continue
                if occlusion and not clear_line(grid, ox, oy, res, ax, ay, bx, by):
                    continue
                _update(p, _noise_var(p, d, noise_at_1m, loc_var, det_prob, uncertain_range))
                seen = True
                if cleared_at < 0 and p[0, 0] + p[1, 1] <= tgt_clear[tt]:
                    cleared_at = s - cand_ptr[k]
            if tail_steps > 0:
                last = cand_ptr[k + 1] - 1
                bx, by = tgt_xy[last, tt, 0], tgt_xy[last, tt, 1]
                ax, ay = samp_xy[last, 0], samp_xy[last, 1]
                d_end = math.hypot(bx - ax, by - ay)
                blocked = (
                    d_end <= range_m
                    and occlusion
                    and not clear_line(grid, ox, oy, res, ax, ay, bx, by)
                )
                d = d_end
                for s in range(tail_steps):
                    _predict(pn, tail_dt, q)
                    if cleared_at >= 0:
                        continue
                    _predict(p, tail_dt, q)
                    d = max(d - tail_closing_mps * tail_dt, min(d, tail_standoff_m))
                    if d <= range_m and not blocked:
                        r = _noise_var(p, d, noise_at_1m, loc_var, det_prob, uncertain_range)
                        _update(p, r)
                        seen = True
                        if p[0, 0] + p[1, 1] <= tgt_clear[tt]:
                            cleared_at = n_s + s
                n_s += tail_steps
            if cleared_at >= 0:
                # Propagate the nominal covariance to the end, for a like-for-like comparison.
                dt = samp_time[cand_ptr[k + 1] - 1] - t_prev
                if dt > 0:
                    _predict(pn, dt, q)
                h_clear = math.log(0.5 * tgt_clear[tt])  # ½ log det of (clear/2) I
                bonus = 1.0 + (n_s - 1 - cleared_at) / max(n_s, 1)
                total += tgt_weight[tt] * max(_half_logdet_pos(pn) - h_clear, 0.0) * bonus
            elif seen:
                total += tgt_weight[tt] * (_half_logdet_pos(pn) - _half_logdet_pos(p))
        out[k] = total
    return out


# ---------------------------------------------------------------------------- path sampling


@njit(cache=True)
def path_samples(
    pred: np.ndarray,
    goals: np.ndarray,
    cell_xy: np.ndarray,
    spacing_m: float,
    speed_mps: float,
    t_now: float,
    max_time_s: float,
    start_xy: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample the road-map paths to ``goals`` every ``spacing_m`` (and at the goal).

    Returns per-sample (cell, time) and the candidate pointer, plus each candidate's travel time
    and path length. Samples stop at ``max_time_s`` of travel (the look-ahead).
    """
    n_goals = goals.size
    cells_out = []
    times_out = []
    ptr = np.zeros(n_goals + 1, dtype=np.int64)
    travel = np.zeros(n_goals)
    length = np.zeros(n_goals)
    chain = np.empty(cell_xy.shape[0], dtype=np.int64)
    for g in range(n_goals):
        n = 0
        c = goals[g]
        while c >= 0:
            chain[n] = c
            n += 1
            c = pred[c]
        # chain[n-1] is the start cell; walk forward from the agent.
        px, py = start_xy[0], start_xy[1]
        dist = 0.0
        next_mark = 0.0
        for i in range(n - 1, -1, -1):
            c = chain[i]
            x, y = cell_xy[c, 0], cell_xy[c, 1]
            dist += math.hypot(x - px, y - py)
            px, py = x, y
            t = dist / speed_mps
            if t > max_time_s:
                continue  # beyond the look-ahead: counts for the length, not for the samples
            if dist >= next_mark or i == 0:
                cells_out.append(c)
                times_out.append(t_now + t)
                next_mark = dist + spacing_m
        travel[g] = dist / speed_mps
        length[g] = dist
        ptr[g + 1] = len(cells_out)
    cells = np.empty(len(cells_out), dtype=np.int64)
    times = np.empty(len(times_out))
    for i in range(len(cells_out)):
        cells[i] = cells_out[i]
        times[i] = times_out[i]
    return cells, times, ptr, travel, length
