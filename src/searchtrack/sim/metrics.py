"""Mission metrics (SPEC 11, 13), computed from the engine's records after (or during) a run."""

from __future__ import annotations

from typing import Any

import numpy as np

from searchtrack.comms.channel import Radio


def mission_metrics(
    clear_time: np.ndarray,
    first_detection: np.ndarray,
    distance_m: np.ndarray,
    sim_time_s: float,
    cap_s: float | None,
    wall_s: float,
    radio: Radio,
) -> dict[str, Any]:
    """The metrics of one mission.

    - ``mission_time_s``: when the last target was cleared; the cap when not all were (the
      simulated time when there is no cap).
    - ``mean_clear_time_s``: mean over targets of their clear time, an uncleared target counted
      at the cap (a measure that does not saturate when some targets are never cleared).
    - ``tracked_ratio``, ``detected_ratio``: share of targets cleared / ever detected.
    - ``mean_tracking_time_s``: mean time from first detection to cleared (cleared targets).
    - ``target_first_detection_s``, ``target_clear_s``: per target, when it was first detected
      and when cleared (None: never). The mean tracking time leaves out the targets a method
      found and never cleared, the hardest ones, so a method that gives up on them looks
      faster; with these a report treats them as censored at the end of the mission
      (:func:`searchtrack.experiments.stats.tracking_median`).
    - ``mean_distance_m``: distance travelled per agent.
    - ``comm_*``: messages sent and delivered and bytes sent, per agent per second (agents'
      own messages), and HQ's per second; ``messages_sent`` / ``messages_lost`` in all.
    - ``wall_time_s``, ``real_time_factor``: machine time of the steps and simulated/wall.
    """
    m = len(clear_time)
    n = len(distance_m)
    cleared = np.isfinite(clear_time)
    completed = bool(cleared.all())
    end = sim_time_s if cap_s is None else cap_s
    mission_time = float(clear_time.max()) if completed and m else float(end)
    track_time = clear_time[cleared] - first_detection[cleared]
    per_target = np.where(cleared, clear_time, end)
    span = max(sim_time_s, 1e-9)
    agents = slice(0, n)
    return {
        "mission_time_s": round(mission_time, 6),
        "mean_clear_time_s": round(float(per_target.mean()), 6) if m else 0.0,
        "completed": completed,
        "tracked_ratio": float(cleared.mean()) if m else 1.0,
        "mean_tracking_time_s": float(track_time.mean()) if track_time.size else None,
        "target_first_detection_s": _times(first_detection),
        "target_clear_s": _times(clear_time),
        "mean_distance_m": float(distance_m.mean()),
        "sim_time_s": round(sim_time_s, 6),
        "wall_time_s": wall_s,
        "real_time_factor": sim_time_s / wall_s if wall_s > 0 else float("inf"),
        "detected_ratio": float(np.isfinite(first_detection).mean()) if m else 1.0,
        "messages_sent": radio.total_sent,
        "messages_lost": radio.total_lost,
        "comm_sent_per_agent_s": float(radio.sent[agents].sum()) / n / span,
        "comm_delivered_per_agent_s": float(radio.delivered[agents].sum()) / n / span,
        "comm_bytes_per_agent_s": float(radio.bytes[agents].sum()) / n / span,
        "comm_hq_sent_per_s": float(radio.sent[n]) / span,
        "comm_hq_bytes_per_s": float(radio.bytes[n]) / span,
    }


def _times(t: np.ndarray) -> list[float | None]:
    """Per-target times as a JSON-ready list (None where NaN: never)."""
    return [round(float(x), 6) if np.isfinite(x) else None for x in t]
