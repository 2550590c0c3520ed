"""The controlled tracking study: LSTM prediction against the Kalman filter's own (paper §5.3,
Table 8; SPEC §12 "lstm-vs-kf").

One agent (sensor range 6 m) and one target that starts 0.9 · 6 m from it, on the open map, with
no search, no HQ and no third-party reports: the agent tracks from the first step, choosing its
track-mode trajectories exactly as the proposed method does, and the only thing that differs
between the two arms is the predictor feeding J_exploit — the LSTM, or the constant-velocity
prediction of the Kalman filter ("KF"). Three target behaviours:

- ``crossing``: the target walks a straight line across the agent's line of sight;
- ``overtaking``: the target walks straight away from the agent, which has to catch up;
- ``drift``: the target replays an OpenDrift Leeway drift track (the held-out "experiment" part),
  rescaled to the target speed; the LSTM arm uses the drift model ``lstm-drift``.

Each case runs ``runs`` missions per arm on common seeds (the same placement, heading and target
path for both arms). The figure is the tracking time (first detection to cleared); the two arms
are compared with Welch's t-test (negative t: the LSTM is faster).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from searchtrack.comms.messages import Message
from searchtrack.methods.base import AgentPolicy, AgentView, Command, HQPolicy
from searchtrack.methods.hybrid import HybridAgent, HybridMethod, HybridParams
from searchtrack.scenario import Scenario
from searchtrack.sim.engine import Mission
from searchtrack.sim.rng import stream
from searchtrack.targets.motion import ReplayMotion
from searchtrack.world.builtin import load_env
from searchtrack.world.planner import planner_for

CASES = ("crossing", "overtaking", "drift")
RANGE_M = 6.0
CAP_S = 120.0


class TrackOnlyAgent(HybridAgent):
    """The proposed method's track mode alone: no HQ, no search, no reports.

    While the agent holds a track it decides as ``ours`` does in track mode; when it has lost
    the track it heads for the end of its last planned trajectory.
    """

    def decide(self, view: AgentView, inbox: Sequence[Message]) -> Command | None:
        belief = view.belief
        tracks = [tr for tr in belief.tracks() if tr.label not in belief.cleared]
        if tracks:
            target = min(tracks, key=lambda tr: tr.trace)
            self.mode, self.target = "track", target.label
            return self._track(view, target)
        if self.target is not None:
            return Command(velocity=self._pursuit_velocity(view.pose, self.plan_xy[None], 0))
        return None


class TrackOnlyMethod(HybridMethod):
    """``ours`` reduced to :class:`TrackOnlyAgent` (no sharing, no HQ)."""

    name = "track-only"
    sharing = False

    def agent(self) -> AgentPolicy:
        return TrackOnlyAgent(self.params, self._shared)

    def hq(self) -> HQPolicy | None:
        return None


@dataclass(frozen=True)
class CaseResult:
    """Tracking times of one case for both arms, and the t-test between them."""

    case: str
    lstm_s: np.ndarray  # tracking time per run [s] (cap when never cleared)
    kf_s: np.ndarray
    t_stat: float
    p_value: float

    def row(self) -> dict[str, float | str]:
        """A flat summary."""
        return {
            "case": self.case,
            "lstm_mean_s": float(self.lstm_s.mean()),
            "lstm_std_s": float(self.lstm_s.std(ddof=1)),
            "kf_mean_s": float(self.kf_s.mean()),
            "kf_std_s": float(self.kf_s.std(ddof=1)),
            "t": self.t_stat,
            "p": self.p_value,
            "lstm_cleared": int((self.lstm_s < CAP_S).sum()),
            "kf_cleared": int((self.kf_s < CAP_S).sum()),
            "runs": len(self.lstm_s),
        }


def _placement(case: str, seed: int, speed_mps: float) -> tuple[np.ndarray, np.ndarray, list]:
    """Agent start, target start and the target's recorded path for one run."""
    rng = stream(seed, "positions")
    target = np.array([25.0, 25.0]) + rng.uniform(-3.0, 3.0, 2)
    bearing = rng.uniform(0.0, 2 * np.pi)
    away = np.array([np.cos(bearing), np.sin(bearing)])  # from the agent toward the target
    agent = target - 0.9 * RANGE_M * away
    times = np.arange(0.0, CAP_S + 1.0, 0.2)
    if case == "drift":
        from searchtrack.prediction.drift_data import load_drift_tracks

        tracks = load_drift_tracks("experiment")
        xy = tracks[int(rng.integers(len(tracks)))]
        xy = xy[: len(times)] - xy[0]
        times = times[: len(xy)]
    else:
        jitter = rng.normal(0.0, np.deg2rad(10.0))
        side = 1.0 if rng.random() < 0.5 else -1.0
        angle = bearing + (side * np.pi / 2 if case == "crossing" else 0.0) + jitter
        heading = np.array([np.cos(angle), np.sin(angle)])
        xy = times[:, None] * speed_mps * heading[None]
    path = np.column_stack([times, target[0] + xy[:, 0], target[1] + xy[:, 1]])
    return agent, target, [path]


def run_case(case: str, runs: int = 50, seed0: int = 0) -> CaseResult:
    """Run one case: ``runs`` missions per arm on seeds ``seed0 ..``."""
    if case not in CASES:
        from searchtrack.errors import UnknownNameError

        raise UnknownNameError("case", case, CASES)
    base = Scenario.build(
        {
            "map": {"env": "open"},
            "agents": {"count": 1, "range_m": RANGE_M},
            "targets": {"count": 1},
            "reporters": {"count": 0},
            "cap_s": CAP_S,
        }
    )
    lstm_name = "lstm-drift" if case == "drift" else "lstm"
    planner = planner_for(load_env("open"), base.agents.radius_m)
    out: dict[str, list[float]] = {"lstm": [], "kf": []}
    for k in range(runs):
        sc = base.replace(seed=seed0 + k)
        agent, target, paths = _placement(case, seed0 + k, sc.targets.speed_mps)
        for arm, predictor in (("lstm", lstm_name), ("kf", "cv")):
            method = TrackOnlyMethod(HybridParams(predictor=predictor, third_party=False))
            motion = ReplayMotion(planner, paths, sc.targets.speed_mps * 1.001, sc.dt_s)
            mission = Mission(
                sc, method, agent_start=agent[None], target_start=target[None], target_motion=motion
            )
            r = mission.run(record=False)
            first, clear = r.first_detection_s[0], r.clear_s[0]
            out[arm].append(
                float(clear - first) if np.isfinite(clear) and np.isfinite(first) else CAP_S
            )
    lstm, kf = np.array(out["lstm"]), np.array(out["kf"])
    t, p = stats.ttest_ind(lstm, kf, equal_var=False)
    return CaseResult(case, lstm, kf, float(t), float(p))


def run_study(runs: int = 50, cases: tuple[str, ...] = CASES) -> list[CaseResult]:
    """All cases of the study."""
    return [run_case(c, runs) for c in cases]
