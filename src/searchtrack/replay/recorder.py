"""Recording a mission for its replay (engine side: it sees the truth, methods never see it).

The engine (:class:`searchtrack.sim.engine.Mission` with ``replay=True``) calls
:meth:`Recorder.on_step` after each step's sensing and belief update, and the radio calls
:meth:`Recorder.on_messages` for every batch it carries. :meth:`Recorder.finish` packs what was
gathered into a :class:`~searchtrack.replay.format.Replay`.

Per step the recorder copies what the engine does not keep (estimated poses, live tracks); the
true positions and step times are the engine's own trajectories (kept whenever a recorder is
attached), and the fused belief is taken once per ``belief_period_s`` as uint8, so a 300 s city
mission stays a few MB.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from searchtrack.comms.messages import HQ, Message
from searchtrack.replay.format import FORMAT_NAME, FORMAT_VERSION, TABLES, Replay
from searchtrack.sensing.sensor import Readings

if TYPE_CHECKING:
    from searchtrack.sim.engine import Mission

#: Default period of the belief frames [s].
BELIEF_PERIOD_S = 1.0


class Recorder:
    """Gathers one mission's replay.

    Args:
        mission: the mission being recorded (read at each step; never changed).
        belief_period_s: how often the fused search belief is kept [s].
    """

    def __init__(self, mission: Mission, belief_period_s: float = BELIEF_PERIOD_S) -> None:
        self.mission = mission
        dt = mission.scenario.dt_s
        self.belief_every = max(1, round(belief_period_s / dt))
        self.belief_period_s = self.belief_every * dt
        self._pose: list[np.ndarray] = []
        self._tracks: list[np.ndarray] = []  # per step, (k, 10) rows of the tracks table
        self._belief_t: list[float] = []
        self._belief: list[np.ndarray] = []
        self._kinds: dict[str, int] = {}
        self._messages: list[tuple[float, int, int, int, bool, int]] = []
        self._assignments: list[tuple[float, int, bool, int, float, float, bool]] = []
        geo = mission.geometry
        self._cells = geo.cell_index >= 0
        self._cell_flat = geo.cell_flat

    # ------------------------------------------------------------------ engine hooks
    def on_step(self, readings: Readings) -> None:
        """Record the state after the current step's sensing (and HQ fusion, when due)."""
        m = self.mission
        self._pose.append(np.array(readings.pose, dtype=float))
        self._tracks.append(self._live_tracks(m.step_index))
        if m.step_index % self.belief_every == 0:
            self._belief_t.append(m.t)
            self._belief.append(self._belief_frame())

    def on_messages(
        self, messages: Sequence[Message], delivered: np.ndarray, sizes: list[int], t: float
    ) -> None:
        """Record a batch the radio carried (``delivered``: which arrived; ``sizes``: their
        sizes [bytes], as the radio counted them)."""
        kinds = self._kinds
        cell_xy = self.mission.geometry.cell_xy
        for msg, ok, size in zip(messages, delivered.tolist(), sizes, strict=True):
            code = kinds.setdefault(msg.kind, len(kinds))
            self._messages.append((t, msg.sender, msg.receiver, code, ok, size))
            if msg.sender != HQ or msg.receiver == HQ:
                continue
            # HQ's orders: a message naming a target and where to head, or a goal cell.
            plan = getattr(msg, "plan_xy", None)
            label = getattr(msg, "label", None)
            if plan is not None and isinstance(label, int | np.integer):
                xy = np.asarray(plan, dtype=float).reshape(-1)
                self._assignments.append(
                    (t, msg.receiver, True, int(label), float(xy[0]), float(xy[1]), ok)
                )
                continue
            cell = getattr(msg, "cell", None)
            if isinstance(cell, int | np.integer) and 0 <= cell < len(cell_xy):
                x, y = cell_xy[cell]
                self._assignments.append((t, msg.receiver, False, -1, float(x), float(y), ok))

    # ------------------------------------------------------------------ reading the state
    def _live_tracks(self, step: int) -> np.ndarray:
        bank = self.mission.perception.tracks
        k = bank.n_slots
        if k == 0:
            return np.zeros((0, 10))
        rows, slots = np.nonzero(bank.alive[:, :k])
        if rows.size == 0:
            return np.zeros((0, 10))
        n = self.mission.team.n
        x = bank.x[rows, slots]
        p = bank.P[rows, slots]
        labels = np.asarray(bank.labels, dtype=float)[slots]
        owner = np.where(rows == n, HQ, rows).astype(float)
        return np.column_stack([
            np.full(rows.size, float(step)), owner, labels, x,
            p[:, 0, 0], p[:, 0, 1], p[:, 1, 1],
        ])  # fmt: skip

    def _belief_frame(self) -> np.ndarray:
        p = self.mission.fused_belief()
        frame = np.zeros(self._cells.shape, dtype=np.uint8)
        frame.ravel()[self._cell_flat] = np.rint(np.clip(p, 0.0, 1.0) * 255.0).astype(np.uint8)
        return frame

    # ------------------------------------------------------------------ packing
    def finish(self, metrics: dict[str, Any]) -> Replay:
        """The replay of everything recorded so far, with the mission's ``metrics``."""
        m = self.mission
        sc, geo, grid_map = m.scenario, m.geometry, m.map
        n, k_targets = m.team.n, len(m.clear_time)
        times, agent_xy, target_xy = m.trajectories()
        # The engine keeps a target's position up to the step that cleared it; the replay,
        # recorded after that step's sensing, has it gone from there on.
        gone = times[:, None] >= m.clear_time[None, :]  # NaN clear times compare False
        target_xy[gone] = np.nan
        cleared = (m.clear_time[None, :] <= times[:, None]).sum(axis=1)
        arrays: dict[str, np.ndarray] = {
            "map/occupied": np.array(grid_map.occupied, dtype=bool),
            "agents/range_m": np.array(m.team.range_m, dtype=float),
            "agents/miss_prob": np.array(m.team.miss_prob, dtype=float),
            "agents/noise_at_1m_m": np.array(m.team.noise_at_1m_m, dtype=float),
            "steps/t": times,
            "steps/agent_xy": agent_xy.reshape(-1, n, 2),
            "steps/agent_pose": np.array(self._pose, dtype=float).reshape(-1, n, 2),
            "steps/target_xy": target_xy.reshape(-1, k_targets, 2),
            "steps/cleared": cleared.astype(np.int32),
            "targets/first_detection_s": m.first_detection.copy(),
            "targets/clear_s": m.clear_time.copy(),
            "belief/t": np.array(self._belief_t, dtype=float),
            "belief/p": np.array(self._belief, dtype=np.uint8).reshape(-1, *self._cells.shape),
            "belief/cells": self._cells.copy(),
        }
        tracks = np.concatenate(self._tracks) if self._tracks else np.zeros((0, 10))
        det = np.array(m.detections, dtype=float).reshape(-1, 5)
        rep = [(r.t, r.reporter, r.z[0], r.z[1], r.lost, r.target) for r in m.reports]
        tables = {
            "tracks": (tracks, (np.int32, np.int32, np.int32) + (np.float64,) * 7),
            "detections": (det, (np.float64, np.int32, np.int32, np.float64, np.float64)),
            "reports": (
                _rows(rep, 6),
                (np.float64, np.int32, np.float64, np.float64, bool, np.int32),
            ),
            "messages": (
                _rows(self._messages, 6),
                (np.float64, np.int32, np.int32, np.int16, bool, np.int32),
            ),
            "assignments": (
                _rows(self._assignments, 7),
                (np.float64, np.int32, bool, np.int32, np.float64, np.float64, bool),
            ),
        }
        for name, (data, dtypes) in tables.items():
            for j, (col, dtype) in enumerate(zip(TABLES[name], dtypes, strict=True)):
                arrays[f"{name}/{col}"] = data[:, j].astype(dtype)
        meta = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "method": m.method.name,
            "env": sc.map.label,
            "seed": sc.seed,
            "dt_s": sc.dt_s,
            "cap_s": sc.cap_s,
            "n_agents": n,
            "n_targets": k_targets,
            "occlusion": bool(sc.sensor.occlusion),
            "sharing": bool(m.method.sharing),
            "belief_period_s": self.belief_period_s,
            "map": {
                "origin_m": list(grid_map.origin_m),
                "resolution_m": grid_map.resolution_m,
                "shape": list(grid_map.shape),
            },
            "belief": {
                "origin_m": list(grid_map.origin_m),
                "resolution_m": geo.resolution_m,
                "shape": list(geo.shape),
            },
            "message_kinds": list(self._kinds),
            "metrics": {k: v for k, v in metrics.items() if _plain(v)},
            "scenario": sc.model_dump(mode="json"),
            "tables": {g: list(cols) for g, cols in TABLES.items()},
        }
        return Replay(meta, arrays)


def _rows(rows: list[tuple[Any, ...]], width: int) -> np.ndarray:
    """Rows of mixed numbers as one float array (exact for the ints and bools stored here)."""
    return np.array(rows, dtype=float).reshape(-1, width)


def _plain(value: Any) -> bool:
    return value is None or isinstance(value, bool | int | float | str)
