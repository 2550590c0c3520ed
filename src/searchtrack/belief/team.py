"""What the team knows: every agent's beliefs and HQ's, and the messages that keep them in step.

Rows 0..n−1 of the search grid and the track bank are the agents' own beliefs; row n is HQ's.
Per step (SPEC 6, 9):

1. every track is predicted one step;
2. each agent applies its readings to its own grid (Bayes in view, detection cells raised) and its
   own tracks (labelled detections update the labelled track; unlabelled ones feed tentative
   tracks that need ``confirm_hits`` hits within ``confirm_window`` steps);
3. a track whose predicted position is in view but not detected ``miss_limit`` steps running is
   dropped; an agent's track that reaches tr(Σ_pos) ≤ threshold clears its target;
4. with belief sharing on, each agent collects its evidence (per cell: steps in view without and
   with a detection) and its detections for its next message to HQ;
5. on an HQ tick, the agents' messages (:class:`~searchtrack.comms.messages.BeliefUpdate`)
   travel over the radio; HQ adds the evidence of
   those that arrive, tempered by the agent's reliability w̃_a, then fuses the agents' tracks it
   received (covariance intersection) and sends the
   team belief back; an agent that receives it adopts the cells where HQ's information is newer,
   HQ's fused tracks (as *team tracks*, separate from its own), the report hypotheses, and the
   list of cleared targets.

The team's beliefs never touch the radio themselves: :meth:`TeamPerception.hq_tick` is handed
the engine's ``send`` for the duration of the call (messages in, delivered mask out), so nothing
reachable from a belief leads to the radio's random streams or to the true positions it knows.

Rows are stored together (batched over agents, for speed). Methods read them only through
:class:`~searchtrack.methods.base.BeliefView`, one row per view.

With ``fusion = "average"``, HQ instead sets its grid to the reliability-weighted average of the
agents' grids it received (the paper's Eq. 4 taken literally), for comparison.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from searchtrack.arrays import unique_ints
from searchtrack.belief.fusion import average_weights, covariance_intersection, reliability_weights
from searchtrack.belief.kernels import (
    count_new,
    mark_view,
    newer_than,
    take_evidence,
)
from searchtrack.belief.reports import Hypotheses, ReportBelief, ReportRules
from searchtrack.belief.search_grid import SearchGrid, detection_increments
from searchtrack.belief.tracks import TrackBank
from searchtrack.comms.messages import HQ, BeliefUpdate, Message, TeamBelief
from searchtrack.scenario import Scenario
from searchtrack.sensing.sensor import Readings, TeamParams
from searchtrack.world.visibility import BeliefGeometry

#: Tracks more uncertain than this are forgotten: tr Σ_pos of a (20 m)² blob per axis [m²].
MAX_TRACK_TRACE_M2 = 800.0


@dataclass
class _Tentative:
    z: np.ndarray
    var: float
    hits: list[int]
    label: int


@dataclass
class PerceptionEvents:
    """What changed in one step (for the engine's records)."""

    cleared: list[tuple[int, int]] = field(default_factory=list)  # (agent, label)
    new_tracks: list[tuple[int, int]] = field(default_factory=list)  # (agent, label)


class TeamPerception:
    """Beliefs of all agents and HQ, updated from readings, reports and messages.

    Args:
        scenario: the scenario (belief, tracking and communication settings).
        geometry: belief grid geometry.
        params: the team's parameters.
        reporter_sigma_m: (E,) reporters' stated noise [m].
        sharing: agents exchange beliefs with HQ (False: each agent alone).
        time_varying: relax unseen cells (False: a static belief, as in central-kf).
        n_targets: number of targets if known to the team (stops relaxation of cells below 0.5
            once that many are detected), else None.
        rules: how report hypotheses are refuted, confirmed and corroborated
            (:class:`~searchtrack.belief.reports.ReportRules`, the method's choice; None: the
            paper's rules).
    """

    def __init__(
        self,
        scenario: Scenario,
        geometry: BeliefGeometry,
        params: TeamParams,
        reporter_sigma_m: np.ndarray,
        sharing: bool,
        time_varying: bool,
        n_targets: int | None,
        rules: ReportRules | None = None,
    ) -> None:
        self.geo = geometry
        self.rules = rules if rules is not None else ReportRules()
        self.params = params
        self.n = params.n
        self.hq = self.n
        self.sharing = sharing
        self.n_targets = n_targets
        b, tr = scenario.belief, scenario.tracking
        self.fusion = b.fusion
        self.hq_period_s = scenario.hq_period_s
        rate = b.relax_rate_per_s if time_varying else 0.0
        self.grid = SearchGrid(self.n + 1, geometry.n_cells, b.clamp, rate)
        var_speed = scenario.targets.speed_mps**2
        self.tracks = TrackBank(self.n + 1, scenario.dt_s, tr.process_noise, var_speed)
        self.team_tracks = TrackBank(self.n, scenario.dt_s, tr.process_noise, var_speed)
        self.reports = ReportBelief(
            reporter_sigma_m,
            scenario.targets.speed_mps,
            tr.gate_sigma,
            learn=scenario.reporters.learn_trust,
            rules=self.rules,
        )
        self.hypotheses = [Hypotheses.empty(scenario.targets.speed_mps) for _ in range(self.n)]
        self.clear_trace = tr.clear_trace_m2
        self.confirm_hits, self.confirm_window = tr.confirm_hits, tr.confirm_window
        self.miss_limit = tr.miss_limit
        self.gate2 = tr.gate_sigma**2
        self.miss_inc, self.hit_inc = detection_increments(
            params.miss_prob, params.false_positive_prob
        )
        self.weight = reliability_weights(params.noise_at_1m_m, params.localization_sigma_m)
        self.avg_weight = average_weights(params.noise_at_1m_m, params.localization_sigma_m)
        self.cleared: list[set[int]] = [set() for _ in range(self.n + 1)]
        self.detected: list[set[int]] = [set() for _ in range(self.n + 1)]
        self.tentative: list[list[_Tentative]] = [[] for _ in range(self.n)]
        # Labels of tracks of false positives: −2, −3, ... (−1 is an unlabelled detection's).
        self._next_fp_label = -2
        self.in_view = np.zeros((self.n, geometry.n_cells), dtype=bool)
        # When each agent last heard from HQ. Every row starts from the same prior, so a first
        # sync carries only the cells HQ has changed since the start (t_last > 0).
        self.last_sync = np.zeros(self.n)
        self._freeze_seen = -1
        self._received_avg: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._received_tracks: dict[int, list[tuple[int, np.ndarray, np.ndarray]]] = {}
        self._ev_miss = np.zeros((self.n, geometry.n_cells), dtype=np.int32)
        self._ev_hit = np.zeros((self.n, geometry.n_cells), dtype=np.int32)
        # Flat indices (agent · n_cells + cell) of the buffer entries that hold evidence, as
        # they were first touched, so an HQ tick visits only those.
        self._ev_held: list[np.ndarray] = []
        self._view_pairs = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
        self._ev_detections: list[tuple[int, int, np.ndarray, float]] = []
        # Which agents reported detecting each label in the last HQ period (as heard by HQ).
        self.hq_seen_by: dict[int, set[int]] = {}

    # ------------------------------------------------------------------ per step
    def step(self, t: float, readings: Readings, step_index: int) -> PerceptionEvents:
        """Apply one step of readings; returns the clears and new tracks it produced."""
        events = PerceptionEvents()
        self.tracks.predict()
        self.team_tracks.predict()
        r = readings
        geo = self.geo

        # Search grid: misses everywhere in view, hits at the cells of detections.
        mark_view(self.in_view, *self._view_pairs, r.view_agent, r.view_cell)
        self._view_pairs = (r.view_agent.copy(), r.view_cell.copy())
        det_cell = geo.nearest_index(r.det_z) if len(r.det_z) else np.zeros(0, dtype=np.int64)
        miss_agent, miss_cell = r.view_agent, r.view_cell
        hit_agent = hit_cell = np.zeros(0, dtype=np.int64)
        if len(r.det_agent):
            # A detection cell gets the hit, not the miss; cells of several detections one hit.
            n_cells = geo.n_cells
            det_flat = unique_ints(r.det_agent * n_cells + det_cell)
            keep = ~np.isin(r.view_agent * n_cells + r.view_cell, det_flat, kind="sort")
            miss_agent, miss_cell = miss_agent[keep], miss_cell[keep]
            hit_agent, hit_cell = det_flat // n_cells, det_flat % n_cells
        self.grid.observe(
            np.concatenate([miss_agent, hit_agent]),
            np.concatenate([miss_cell, hit_cell]),
            np.concatenate([self.miss_inc[miss_agent], self.hit_inc[hit_agent]]),
            t,
            unique=True,
        )

        # Tracks: labelled detections update directly; unlabelled ones go through tentatives.
        lab = r.det_label >= 0
        if lab.any():
            a, k = r.det_agent[lab], r.det_label[lab]
            slots = [self.tracks.slot(int(x)) for x in k]
            before = self.tracks.alive[a, slots]
            self.tracks.update(a, k, r.det_z[lab], r.det_var[lab], t)
            for ai, ki, was in zip(a, k, before, strict=True):
                if not was:
                    events.new_tracks.append((int(ai), int(ki)))
                self.detected[ai].add(int(ki))
        if (~lab).any():
            self._tentative_step(
                r.det_agent[~lab], r.det_z[~lab], r.det_var[~lab], t, step_index, events
            )
        for tlist in self.tentative:
            tlist[:] = [c for c in tlist if step_index - c.hits[-1] < self.confirm_window]
        self._count_misses(r, t)
        self._drop_diffuse()
        self._check_clears(t, events)
        self._check_freeze(t)

        if self.sharing:
            self._buffer_observations(miss_agent, miss_cell, hit_agent, hit_cell, r)
        return events

    def _tentative_step(
        self,
        agents: np.ndarray,
        z: np.ndarray,
        var: np.ndarray,
        t: float,
        step_index: int,
        events: PerceptionEvents,
    ) -> None:
        """Unlabelled detections: update a gated unlabelled track or a tentative, or start one."""
        tb = self.tracks
        for a, zi, vi in zip(agents, z, var, strict=True):
            # An existing confirmed unlabelled track within the gate takes the measurement.
            best, best_d2 = None, self.gate2
            for label, x, p in tb.live(int(a)):
                if label >= 0:
                    continue
                s = p[0, 0] + p[1, 1] + 2 * vi
                d2 = 2 * ((x[:2] - zi) ** 2).sum() / s
                if d2 <= best_d2:
                    best, best_d2 = label, d2
            if best is not None:
                tb.update(np.array([a]), np.array([best]), zi[None], np.array([vi]), t)
                continue
            match = None
            for cand in self.tentative[a]:
                if ((cand.z - zi) ** 2).sum() / (cand.var + vi) <= self.gate2:
                    match = cand
                    break
            if match is None:
                self.tentative[a].append(_Tentative(zi.copy(), float(vi), [step_index], 0))
                continue
            match.hits.append(step_index)
            match.z, match.var = zi.copy(), float(vi)
            recent = [h for h in match.hits if step_index - h < self.confirm_window]
            match.hits = recent
            if len(recent) >= self.confirm_hits:
                label = self._next_fp_label
                self._next_fp_label -= 1
                tb.update(np.array([a]), np.array([label]), zi[None], np.array([vi]), t)
                self.tentative[a].remove(match)
                events.new_tracks.append((int(a), label))

    def _count_misses(self, r: Readings, t: float) -> None:
        """Tracks predicted in view but not updated this step accumulate misses."""
        tb = self.tracks
        n_slots = tb.n_slots
        if n_slots == 0:
            return
        alive = tb.alive[: self.n, :n_slots]
        if not alive.any():
            return
        a_idx, s_idx = np.nonzero(alive)
        pos = tb.x[a_idx, s_idx, :2]
        cell = self.geo.index_at(pos)
        d = np.hypot(*(pos - r.pose[a_idx]).T)
        seen = (cell >= 0) & (d <= self.params.range_m[a_idx])
        seen &= self.in_view[a_idx, np.maximum(cell, 0)]
        # Updated this step: by a labelled detection, or (a false positive's track) by an
        # unlabelled one within its gate.
        fresh = tb.t_update[a_idx, s_idx] == t
        miss = seen & ~fresh
        tb.misses[a_idx[miss], s_idx[miss]] += 1
        tb.misses[a_idx[fresh], s_idx[fresh]] = 0
        gone = tb.misses[a_idx, s_idx] >= self.miss_limit
        if gone.any():
            tb.drop(a_idx[gone], s_idx[gone])

    def _drop_diffuse(self) -> None:
        """Forget tracks so uncertain (tr Σ_pos > MAX_TRACK_TRACE_M2) that they say nothing."""
        for bank in (self.tracks, self.team_tracks):
            if bank.n_slots and bank.alive.any():
                tr = bank.trace_pos()
                rows, slots = np.nonzero(np.isfinite(tr) & (tr > MAX_TRACK_TRACE_M2))
                if rows.size:
                    bank.drop(rows, slots)

    def _check_clears(self, t: float, events: PerceptionEvents) -> None:
        tb = self.tracks
        if tb.n_slots == 0 or not tb.alive[: self.n, : tb.n_slots].any():
            return
        tr = tb.trace_pos()[: self.n]
        a_idx, s_idx = np.nonzero(tr <= self.clear_trace)
        for a, s in zip(a_idx, s_idx, strict=True):
            label = tb.labels[s]
            tb.drop(np.array([a]), np.array([s]))
            self.cleared[a].add(label)
            if label >= 0:
                events.cleared.append((int(a), label))
        if len(a_idx):
            self._forget_cleared()

    def _forget_cleared(self) -> None:
        """Drop every row's tracks of targets that row knows to be cleared."""
        cleared = self.cleared
        for bank, rows in ((self.tracks, self.n + 1), (self.team_tracks, self.n)):
            row_idx, slot_idx = np.nonzero(bank.alive[:rows, : bank.n_slots])
            labels = bank.labels
            gone = [
                i
                for i, (row, slot) in enumerate(
                    zip(row_idx.tolist(), slot_idx.tolist(), strict=True)
                )
                if labels[slot] in cleared[row]
            ]
            if gone:
                bank.alive[row_idx[gone], slot_idx[gone]] = False

    def _check_freeze(self, t: float) -> None:
        if self.n_targets is None:
            return
        size = sum(len(x) for x in self.detected) + sum(len(x) for x in self.cleared)
        if size == self._freeze_seen:
            return  # nothing new was detected or cleared
        self._freeze_seen = size
        for row in range(self.n + 1):
            known = {k for k in self.detected[row] | self.cleared[row] if k >= 0}
            if len(known) >= self.n_targets:
                self.grid.freeze_low(row, t)

    def _buffer_observations(
        self,
        miss_agent: np.ndarray,
        miss_cell: np.ndarray,
        hit_agent: np.ndarray,
        hit_cell: np.ndarray,
        r: Readings,
    ) -> None:
        """Agents collect this step's evidence for their next message to HQ."""
        # Each (agent, cell) once per step.
        self._ev_held.append(count_new(self._ev_miss, miss_agent, miss_cell))
        if len(hit_agent):
            self._ev_held.append(count_new(self._ev_hit, hit_agent, hit_cell))
            for a, k, z, v in zip(r.det_agent, r.det_label, r.det_z, r.det_var, strict=True):
                self._ev_detections.append((int(a), int(k), z, float(v)))

    def _uplink(self, cells: np.ndarray) -> list[Message]:
        """Each agent's belief update of the last HQ period (one message per agent); ``cells``:
        how many cells of evidence each carries."""
        dets = np.bincount(
            np.array([d[0] for d in self._ev_detections], dtype=np.int64), minlength=self.n
        )
        n_slots = self.tracks.n_slots
        tracks = self.tracks.alive[: self.n, :n_slots].sum(axis=1)
        return [
            BeliefUpdate(a, HQ, int(cells[a]), int(dets[a]), int(tracks[a])) for a in range(self.n)
        ]

    def _downlink(self, t: float) -> list[Message]:
        """HQ's team belief for each agent: the cells changed since that agent last heard."""
        changed = newer_than(self.grid.t_last[self.hq], self.last_sync)
        n_tracks = int(self.tracks.alive[self.hq, : self.tracks.n_slots].sum())
        n_hyp = len(self.reports.mean)
        n_clr = len(self.cleared[self.hq])
        return [TeamBelief(HQ, a, int(changed[a]), n_tracks, n_hyp, n_clr) for a in range(self.n)]

    def _receive_observations(self, t: float, ok: np.ndarray, held: np.ndarray) -> None:
        """Agents' messages of the last HQ period reach HQ (or not); HQ applies what arrives.

        Evidence is sent once per HQ period: per cell, the number of steps it was in view
        without and with a detection. In log-odds the steps' increments add, so HQ applies
        their sum, each agent's tempered by its reliability w̃_a.
        """
        agents = np.flatnonzero(ok)
        cells, inc, seen = take_evidence(
            self._ev_miss, self._ev_hit, ok, held, self.miss_inc, self.hit_inc, self.weight
        )  # and clears the buffers
        if agents.size and self.fusion == "evidence":
            self.grid.observe(np.full(cells.size, self.hq), cells, inc, t)
        if self.rules.confirm_first:
            self._confirm_reports(t, ok)
        if agents.size:
            self.reports.refute_seen(seen, t, self.geo.index_at, 0.5 * self.geo.resolution_m)
        self.hq_seen_by = {}
        for sender, k, _, _ in self._ev_detections:
            # (An unlabelled detection, −1, is no track's: the tracks of false positives are
            # counted below, from their updates.)
            if ok[sender] and k >= 0:
                self.hq_seen_by.setdefault(k, set()).add(sender)
                self.detected[self.hq].add(k)
        if not self.rules.confirm_first:
            self._confirm_reports(t, ok)
        tb = self.tracks
        for who in agents.tolist():
            self.cleared[self.hq] |= self.cleared[who]
            self._received_tracks[who] = tb.live(who)
            if self.fusion == "average":
                self._received_avg[who] = (self.grid.values(who, t), self.grid.t_last[who].copy())
        # Tracks updated in the last 1.5 HQ periods count as seeing their target (agent by
        # agent, slots in order).
        n_slots = tb.n_slots
        fresh = tb.alive[agents, :n_slots] & (
            tb.t_update[agents, :n_slots] >= t - 1.5 * self.hq_period_s
        )
        for i, s in zip(*np.nonzero(fresh), strict=True):
            self.hq_seen_by.setdefault(tb.labels[s], set()).add(int(agents[i]))
        self._ev_detections.clear()

    def _confirm_reports(self, t: float, ok: np.ndarray) -> None:
        """The detections of targets that reached HQ confirm the report hypotheses near them.

        By default each sighting confirms, and drops, every hypothesis within the gate of its
        own variance, (σ_o·d)² per axis: a sighting from 7 m by an agent with σ_o = 1.3 has a
        gate some 27 m wide, so it clears the reports of other targets from a large part of the
        map. With ``confirm_by_track`` the gate is that of the agent's track of the target as
        it stands now (every sighting of the HQ period folded in), once per agent and target;
        a sighting whose track the agent no longer holds falls back to the sighting itself.
        """
        tb = self.tracks
        done: set[tuple[int, int]] = set()
        for sender, k, z, v in self._ev_detections:
            if not ok[sender] or k < 0:
                continue
            s = tb.slot_of.get(k, -1) if self.rules.confirm_by_track else -1
            if s >= 0 and tb.alive[sender, s]:
                if (sender, k) in done:
                    continue
                done.add((sender, k))
                p = tb.P[sender, s]
                self.reports.confirm_near(tb.x[sender, s, :2], 0.5 * float(p[0, 0] + p[1, 1]), t, k)
            else:
                self.reports.confirm_near(z, v, t, k)

    def add_reports(self, t: float, reports: Sequence[tuple[int, np.ndarray]]) -> None:
        """Third-party reports that reached HQ, as (reporter, position [m]): what HQ hears,
        with no word of which target (if any) a report is about."""
        if not self.sharing:
            return
        tb = self.tracks
        for reporter, z in reports:
            live = tb.live(self.hq)
            mean = np.array([x[:2] for _, x, _ in live]).reshape(-1, 2)
            var = np.array([0.5 * (p[0, 0] + p[1, 1]) for _, _, p in live])
            self.reports.add_report(z, reporter, t, mean, var)

    # ------------------------------------------------------------------ HQ tick
    def hq_tick(self, t: float, send: Callable[[list[Message]], np.ndarray]) -> np.ndarray:
        """Agents' belief updates up to HQ, fusion at HQ, the team belief back down; returns
        which agents received it. ``send`` is the radio's (messages -> delivered mask), lent
        for this call only."""
        if not self.sharing:
            return np.zeros(self.n, dtype=bool)
        held = unique_ints(np.concatenate([np.zeros(0, dtype=np.int64), *self._ev_held]))
        self._ev_held.clear()
        cells = np.bincount(held // self.geo.n_cells, minlength=self.n)
        self._receive_observations(t, send(self._uplink(cells)), held)
        self._fuse_tracks()
        if self.fusion == "average" and self._received_avg:
            agents = sorted(self._received_avg)
            w = self.avg_weight[agents]
            p = np.einsum(
                "a,ac->c", w / w.sum(), np.array([self._received_avg[a][0] for a in agents])
            )
            tl = np.max([self._received_avg[a][1] for a in agents], axis=0)
            self.grid.set_row(self.hq, p, np.where(p == 0.5, tl, t))
        self._forget_cleared()
        got = send(self._downlink(t))
        snap = self.reports.snapshot(t)
        hq_labels = [label for label, _, _ in self.tracks.live(self.hq)]
        if got.any():
            self.grid.adopt(self.hq, np.flatnonzero(got))
        for a in np.flatnonzero(got):
            self.cleared[a] |= self.cleared[self.hq]
            self.detected[a] |= self.detected[self.hq]
            for label in hq_labels:
                src = self.tracks.slot(label)
                dst = self.team_tracks.slot(label)
                self.team_tracks.x[a, dst] = self.tracks.x[self.hq, src]
                self.team_tracks.P[a, dst] = self.tracks.P[self.hq, src]
                self.team_tracks.alive[a, dst] = True
                self.team_tracks.t_update[a, dst] = t
            self.hypotheses[a] = snap
            self.last_sync[a] = t
        self._forget_cleared()
        return got

    def _fuse_tracks(self) -> None:
        """Covariance intersection of the agents' tracks that reached HQ since the last tick."""
        by_label: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        for items in self._received_tracks.values():
            for label, x, p in items:
                if label in self.cleared[self.hq]:
                    continue
                by_label.setdefault(label, []).append((x, p))
        self._received_tracks.clear()
        tb = self.tracks
        for label, estimates in by_label.items():
            x, p = covariance_intersection(
                np.array([e[0] for e in estimates]), np.array([e[1] for e in estimates])
            )
            s = tb.slot(label)
            tb.x[self.hq, s], tb.P[self.hq, s] = x, p
            if not tb.alive[self.hq, s]:
                tb.t_start[self.hq, s] = np.nan
            tb.alive[self.hq, s] = True
        # HQ's fused tracks that nobody refreshes for long grow until they are useless: drop them.
        tr = tb.trace_pos()[self.hq]
        stale = np.flatnonzero(np.isfinite(tr) & (tr > 400.0))
        if stale.size:
            tb.drop(np.full(stale.size, self.hq), stale)
