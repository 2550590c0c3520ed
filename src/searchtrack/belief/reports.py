"""Third-party report hypotheses, kept apart from the agents' tracks (SPEC 6.3; paper §4.1).

A report is a noisy position of some target with no identity. HQ gates it (Mahalanobis distance)
against the hypotheses it holds and against the agents' tracks: a report near an agent's track
corroborates the reporter and adds nothing else; a report near a hypothesis sharpens it (product
of Gaussians); any other report opens a new hypothesis. A hypothesis is an isotropic Gaussian
whose variance grows with the time since its last report by (s_o Δt)², since the target may have
walked away at up to s_o. A report never clears a target: only an agent's sensor can. (With
``ReportRules.velocity`` a hypothesis also carries a velocity, learnt from its reports.)

Trust: each hypothesis carries the weight of its reporter, w_e = tr(Σ_e⁻¹) / max tr(Σ⁻¹) times
the reporter's estimated reliability. Beyond the paper, reliability is learnt online as the mean
of a Beta(1 + confirmed, 1 + refuted) posterior: a hypothesis is *confirmed* when an agent detects
a target inside its gate, *refuted* when an agent sees its centre while it is still sharp and
detects nothing there. Unreliable reporters (who sometimes report random places) thus lose weight.

Seeing the centre is weak evidence: the centre's cell may lie at the edge of a view that leaves
most of the Gaussian out, and a target a metre or two from where it was reported goes unseen.
With ``refute_mass`` set, a sharp hypothesis whose centre was seen is refuted only if the cells
seen hold at least that share of its probability (over its free cells within 3 σ).

Three more choices a method can make (:class:`ReportRules`), all about evidence that explains
away more than it knows: ``corroborate_sharp`` keeps a report as a hypothesis unless the track
it falls near already places its target at least as well as the report does,
``confirm_nearest`` lets a detection confirm only the one hypothesis nearest it, not every one
within its gate, and ``confirm_first`` (applied by the caller) weighs an HQ period's
detections before its misses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Process noise of a hypothesis' velocity with ``ReportRules.velocity`` [m²/s³]: a target
#: turns, so the velocity a few reports gave is forgotten over tens of seconds.
VELOCITY_Q = 0.002


@dataclass(frozen=True)
class ReportRules:
    """How HQ's belief layer keeps third-party report hypotheses: a method's choice
    (:meth:`searchtrack.methods.base.Method.report_rules`). The defaults are the paper's rules.

    Attributes:
        refute_mass: refute a hypothesis whose centre was seen only when the cells seen hold
            this share of its probability (None: when its centre's cell is seen).
        max_std_m: a hypothesis is dropped, unconfirmed and unrefuted, once its std exceeds
            this [m].
        confirm_by_track: a detection confirms hypotheses within the gate of the detecting
            agent's track of the target, as it stands at HQ's tick (False: of each single
            sighting, whose variance grows with the square of the range; see
            :meth:`searchtrack.belief.team.TeamPerception._confirm_reports`).
        confirm_nearest: a detection confirms, and drops, only the hypothesis nearest it
            (Mahalanobis distance) among those within its gate (False: every one within it);
            once a target has confirmed one, its later detections consider only hypotheses
            reported since. Reports of one target merge into one hypothesis, so the others in
            the gate are most likely other targets' (and stay so while the target is tracked).
        corroborate_sharp: a report within the gate of one of HQ's tracks corroborates that
            track, and is not kept, only if the track's per-axis variance is at most the
            report's σ_e² (False: whatever the track's variance). A track whose target is out
            of view spreads, and a report places its target better than it does.
        confirm_first: at each HQ tick the detections of the period confirm the hypotheses
            they explain before the cells seen in it refute any (False: refutation first).
            A far sighting is metres off (σ_o·d), so its hit lands in another cell while the
            cell the target stands in counts as seen without a detection: refuted first, the
            report of a target in plain view counts against its reporter.
        velocity: a hypothesis is a constant-velocity Kalman filter of its reports (per axis,
            position and velocity, the same covariance on both axes; the velocity's prior
            variance s_o², process noise :data:`VELOCITY_Q`, its variance never above s_o²),
            so two or more reports of a walking target place it where it walks to, not where
            it was last reported (False: the paper's Gaussian that stays put and spreads at
            s_o).
    """

    refute_mass: float | None = None
    max_std_m: float = 15.0
    confirm_by_track: bool = False
    confirm_nearest: bool = False
    corroborate_sharp: bool = False
    confirm_first: bool = False
    velocity: bool = False


@dataclass(frozen=True)
class Hypotheses:
    """A snapshot of report hypotheses at one time (what HQ sends to agents).

    Frozen, with read-only arrays: every agent that heard the same HQ tick holds the same
    snapshot, so one agent's policy must not be able to change what another was told.
    """

    mean: np.ndarray  # (H, 2) [m]
    var0: np.ndarray  # (H,) per-axis variance right after the last report [m²]
    t_ref: np.ndarray  # (H,) time of the last report [s]
    weight: np.ndarray  # (H,) trust weight in [0, 1]
    reporter: np.ndarray  # (H,) reporter index
    t: float  # snapshot time [s]
    target_speed_mps: float

    def __post_init__(self) -> None:
        for a in (self.mean, self.var0, self.t_ref, self.weight, self.reporter):
            a.flags.writeable = False

    def __len__(self) -> int:
        return len(self.mean)

    def var_at(self, t: float | np.ndarray) -> np.ndarray:
        """Per-axis variance at time ``t``: σ² + (s_o (t − t_report))² [m²]."""
        return self.var0 + (self.target_speed_mps * np.maximum(t - self.t_ref, 0.0)) ** 2

    @property
    def var(self) -> np.ndarray:
        """Per-axis variance at the snapshot time [m²]."""
        return self.var_at(self.t)

    @staticmethod
    def empty(target_speed_mps: float = 0.2) -> Hypotheses:
        """No hypotheses."""
        z = np.zeros(0)
        return Hypotheses(
            np.zeros((0, 2)), z, z, z, np.zeros(0, dtype=np.int64), 0.0, target_speed_mps
        )


def _share_seen(
    mean: np.ndarray,
    var: float,
    seen: np.ndarray,
    index_at: Callable[[np.ndarray], np.ndarray],
    spacing_m: float,
) -> float:
    """The share of an isotropic Gaussian (per-axis ``var``) within 3 σ of ``mean`` that lies
    in ``seen`` belief cells, over the part of it that lies in free cells at all, weighed on a
    square lattice of points ``spacing_m`` apart."""
    half = 3.0 * np.sqrt(var)
    ax = np.arange(-half, half + 1e-9, spacing_m)
    dx, dy = np.meshgrid(ax, ax)
    w = np.exp(-(dx**2 + dy**2) / (2.0 * var)).ravel()
    cell = index_at(np.stack([mean[0] + dx.ravel(), mean[1] + dy.ravel()], axis=1))
    free = cell >= 0
    total = float(w[free].sum())
    if total <= 0.0:
        return 1.0
    return float(w[free & seen[np.maximum(cell, 0)]].sum()) / total


class ReportBelief:
    """HQ's report hypotheses and its estimate of each reporter's reliability.

    Args:
        reporter_sigma_m: (E,) each reporter's stated noise std σ_e [m].
        target_speed_mps: s_o, the rate hypotheses spread [m/s].
        gate_sigma: association gate (Mahalanobis distance).
        learn: fold the learnt reliability into the weights (False: trust from σ_e alone,
            the paper's w_e ∝ tr(Σ_e⁻¹)).
        rules: the method's choices (:class:`ReportRules`; None: the paper's rules;
            ``confirm_by_track`` and ``confirm_first`` are the caller's to apply).
    """

    def __init__(
        self,
        reporter_sigma_m: np.ndarray,
        target_speed_mps: float,
        gate_sigma: float = 3.0,
        learn: bool = True,
        rules: ReportRules | None = None,
    ) -> None:
        self.learn = learn
        self.rules = rules if rules is not None else ReportRules()
        sig = np.asarray(reporter_sigma_m, dtype=float)
        self.sigma = sig
        info = 2.0 / np.maximum(sig**2, 1e-12)
        self.trust = info / info.max() if sig.size else info
        self.speed = float(target_speed_mps)
        self.gate2 = float(gate_sigma) ** 2
        self.max_var = float(self.rules.max_std_m) ** 2
        self.confirmed = np.zeros(sig.size)
        self.refuted = np.zeros(sig.size)
        self.confirmed_at: dict[int, float] = {}  # target label -> its last confirmation [s]
        self.mean = np.zeros((0, 2))
        self.var = np.zeros(0)  # per-axis variance at t_ref
        self.t_ref = np.zeros(0)
        self.reporter = np.zeros(0, dtype=np.int64)
        # With rules.velocity: each hypothesis' velocity [m/s] and the position-velocity and
        # velocity variances per axis at t_ref.
        self.vel = np.zeros((0, 2))
        self.pxv = np.zeros(0)
        self.pvv = np.zeros(0)

    @property
    def refute_mass(self) -> float | None:
        """The rules' ``refute_mass`` (None: the centre's cell alone)."""
        return self.rules.refute_mass

    def reliability(self) -> np.ndarray:
        """Posterior mean reliability of each reporter, (1 + c) / (2 + c + r)."""
        return (1.0 + self.confirmed) / (2.0 + self.confirmed + self.refuted)

    def weights(self) -> np.ndarray:
        """Trust weight of each reporter, w_e ∝ tr(Σ_e⁻¹) · reliability (without learning:
        tr(Σ_e⁻¹) alone)."""
        return self.trust * self.reliability() if self.learn else self.trust

    def var_now(self, t: float) -> np.ndarray:
        """Per-axis variance of every hypothesis at time ``t`` [m²]."""
        dt = np.maximum(t - self.t_ref, 0.0)
        if self.rules.velocity:
            return self._moving_var(self.var, self.pxv, self.pvv, dt)
        return self.var + (self.speed * dt) ** 2

    def _moving_var(self, var: Any, pxv: Any, pvv: Any, dt: Any) -> Any:
        """Per-axis position variance of a moving hypothesis ``dt`` after its t_ref. The
        velocity's variance grows with the process noise up to s_o², the speed bound: a
        hypothesis of one report spreads exactly as the paper's does."""
        return var + 2.0 * dt * pxv + dt**2 * np.minimum(pvv + VELOCITY_Q * dt / 3.0, self.speed**2)

    def mean_now(self, t: float) -> np.ndarray:
        """Position of every hypothesis at time ``t`` (H, 2) [m]."""
        if self.rules.velocity:
            return self.mean + self.vel * np.maximum(t - self.t_ref, 0.0)[:, None]
        return self.mean

    def add_report(
        self, z: np.ndarray, reporter: int, t: float, track_mean: np.ndarray, track_var: np.ndarray
    ) -> str:
        """Process one report at time ``t``; ``track_*`` are HQ's live tracks (K, 2), (K,).

        Returns what happened: ``"track"`` (corroborated a track), ``"merged"`` or ``"new"``.
        """
        z = np.asarray(z, dtype=float)
        r_var = self.sigma[reporter] ** 2
        if len(track_mean):
            d2 = ((track_mean - z) ** 2).sum(axis=1) / (track_var + r_var)
            if self.rules.corroborate_sharp:
                d2 = np.where(track_var <= r_var, d2, np.inf)
            if d2.min() <= self.gate2:
                self.confirmed[reporter] += 1.0
                return "track"
        self.prune(t)
        if len(self.mean):
            v = self.var_now(t)
            mean = self.mean_now(t)
            d2 = ((mean - z) ** 2).sum(axis=1) / (v + r_var)
            k = int(np.argmin(d2))
            if d2[k] <= self.gate2:
                if self.rules.velocity:
                    self._update_moving(k, z, r_var, t)
                else:
                    w = v[k] / (v[k] + r_var)
                    self.mean[k] = self.mean[k] + w * (z - self.mean[k])
                    self.var[k] = v[k] * r_var / (v[k] + r_var)
                self.t_ref[k] = t
                if self.reporter[k] != reporter:
                    # Two sources agree: both gain credit.
                    self.confirmed[reporter] += 0.5
                    self.confirmed[self.reporter[k]] += 0.5
                    if self.trust[reporter] > self.trust[self.reporter[k]]:
                        self.reporter[k] = reporter
                return "merged"
        self.mean = np.vstack([self.mean, z[None]])
        self.var = np.append(self.var, r_var)
        self.t_ref = np.append(self.t_ref, t)
        self.reporter = np.append(self.reporter, reporter)
        self.vel = np.vstack([self.vel, np.zeros((1, 2))])
        self.pxv = np.append(self.pxv, 0.0)
        self.pvv = np.append(self.pvv, self.speed**2)
        return "new"

    def _update_moving(self, k: int, z: np.ndarray, r_var: float, t: float) -> None:
        """Kalman update of hypothesis ``k``'s position and velocity with report z (per
        axis, the same gains on both), predicted from its t_ref to ``t`` first; its speed is
        capped at 1.25 s_o, the bound targets keep."""
        dt, q, top2 = max(t - float(self.t_ref[k]), 0.0), VELOCITY_Q, self.speed**2
        x = self.mean[k] + self.vel[k] * dt
        pxx = float(self._moving_var(self.var[k], self.pxv[k], self.pvv[k], dt))
        pvv = min(self.pvv[k] + q * dt, top2)
        # (with the variances capped, the covariance must stay positive definite)
        pxv_free = self.pxv[k] + dt * min(self.pvv[k] + q * dt / 2.0, top2)
        pxv = min(pxv_free, 0.999 * np.sqrt(pxx * pvv))
        s = pxx + r_var
        kx, kv = pxx / s, pxv / s
        y = z - x
        self.mean[k] = x + kx * y
        vel = self.vel[k] + kv * y
        top = 1.25 * self.speed
        speed = float(np.hypot(*vel))
        self.vel[k] = vel * (top / speed) if speed > top else vel
        self.var[k] = (1.0 - kx) * pxx
        self.pxv[k] = (1.0 - kx) * pxv
        self.pvv[k] = pvv - kv * pxv

    def confirm_near(self, z: np.ndarray, r_var: float, t: float, label: int | None = None) -> None:
        """An agent detected target ``label`` at z (variance r_var): confirm and drop the
        hypotheses there. With ``confirm_nearest`` only the nearest; and once that target has
        confirmed one, only among those reported since (the rest were judged others')."""
        if not len(self.mean):
            return
        d2 = ((self.mean_now(t) - z) ** 2).sum(axis=1) / (self.var_now(t) + r_var)
        if self.rules.confirm_nearest:
            if label is not None and label in self.confirmed_at:
                d2 = np.where(self.t_ref > self.confirmed_at[label], d2, np.inf)
            hit = (d2 <= self.gate2) & (np.arange(len(d2)) == np.argmin(d2))
        else:
            hit = d2 <= self.gate2
        if hit.any():
            np.add.at(self.confirmed, self.reporter[hit], 1.0)
            self._keep(~hit)
            if self.rules.confirm_nearest and label is not None:
                self.confirmed_at[label] = t

    def refute_seen(
        self,
        seen: np.ndarray,
        t: float,
        index_at: Callable[[np.ndarray], np.ndarray],
        spacing_m: float = 0.5,
    ) -> None:
        """Agents saw belief cells ``seen`` (bool per cell) and detected nothing there:
        hypotheses whose centre lies in a seen cell while still sharp (std < 3 m) are refuted
        (with ``refute_mass``: if the cells seen also hold that share of their probability).

        ``index_at`` gives the belief cell of points (-1: no free space); ``refute_mass``
        weighs the Gaussian on points ``spacing_m`` apart.
        """
        if not len(self.mean):
            return
        mean = self.mean_now(t)
        cell_of = index_at(mean)
        var = self.var_now(t)
        sharp = var < 9.0
        hit = sharp & (cell_of >= 0) & seen[np.maximum(cell_of, 0)]
        if self.refute_mass is not None:
            for h in np.flatnonzero(hit):
                share = _share_seen(mean[h], float(var[h]), seen, index_at, spacing_m)
                hit[h] = share >= self.refute_mass
        if hit.any():
            np.add.at(self.refuted, self.reporter[hit], 1.0)
            self._keep(~hit)

    def prune(self, t: float) -> None:
        """Drop hypotheses that have spread beyond the rules' ``max_std_m``."""
        if len(self.mean):
            self._keep(self.var_now(t) <= self.max_var)

    def _keep(self, keep: np.ndarray) -> None:
        self.mean, self.var = self.mean[keep], self.var[keep]
        self.t_ref, self.reporter = self.t_ref[keep], self.reporter[keep]
        self.vel, self.pxv, self.pvv = self.vel[keep], self.pxv[keep], self.pvv[keep]

    def snapshot(self, t: float) -> Hypotheses:
        """The hypotheses at time ``t`` with their trust weights (what HQ broadcasts)."""
        self.prune(t)
        w = self.weights()
        if self.rules.velocity:
            # Brought to ``t``; from there a reader spreads them at s_o, as any hypothesis.
            mean, var, t_ref = self.mean_now(t), self.var_now(t), np.full(len(self.mean), t)
        else:
            mean, var, t_ref = self.mean.copy(), self.var.copy(), self.t_ref.copy()
        return Hypotheses(
            mean,
            var,
            t_ref,
            w[self.reporter] if len(self.reporter) else np.zeros(0),
            self.reporter.copy(),
            t,
            self.speed,
        )
