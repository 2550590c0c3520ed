"""The mission engine: one fixed-step loop from the scenario to the metrics (SPEC 11).

Per step of ``dt_s``: targets move; agents move along their commands; sensors read the world;
agents update their beliefs; messages travel (with losses); reporters report; HQ ticks when due;
the method decides. Ground truth (true target positions, which report is made up) never leaves
this module: the method gets a :class:`~searchtrack.methods.base.TeamView` built from readings.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from searchtrack.errors import ConfigError
from searchtrack.methods.base import (
    Commands,
    Detection,
    Method,
    MissionContext,
    TeamView,
    make_method,
)
from searchtrack.sensing.channel import Channel
from searchtrack.sensing.reporters import Report, Reporters
from searchtrack.sensing.sensor import Sensor, TeamParams
from searchtrack.sim.perception import TeamPerception
from searchtrack.sim.rng import stream
from searchtrack.sim.scenario import Scenario
from searchtrack.targets.motion import (
    PathFollower,
    RandomWaypointMotion,
    ReplayMotion,
    StationaryMotion,
    TargetMotion,
    load_trajectories,
)
from searchtrack.world.builtin import load_env
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.loaders import load_map
from searchtrack.world.planner import GridPlanner, planner_for
from searchtrack.world.visibility import BeliefGeometry, geometry_for

#: Simulated-time guard for missions without a cap [s].
UNCAPPED_LIMIT_S = 36_000.0
#: Minimum distance between spawn positions [m].
SPAWN_SEPARATION_M = 1.0
#: How often (in steps) :meth:`Mission.run` compares its wall time with ``wall_limit_s``.
WALL_CHECK_STEPS = 50


class WallTimeExceeded(RuntimeError):
    """A mission ran past its wall-clock limit (a machine-time failure, not bad input)."""


def scenario_map(scenario: Scenario) -> OccupancyMap:
    """The map a scenario names (built-in environment or file)."""
    spec = scenario.map
    if spec.file is not None:
        return load_map(spec.file, spec.resolution_m)
    return load_env(str(spec.env))


@dataclass
class MissionResult:
    """Metrics and recordings of one mission.

    Attributes:
        metrics: the mission's metrics (see :meth:`Mission.metrics`).
        times: (T,) simulation time of each recorded step [s].
        agent_xy: (T, n, 2) true agent positions [m].
        target_xy: (T, m, 2) true target positions [m] (NaN after a target is cleared).
        first_detection_s: (m,) time each target was first detected (NaN: never) [s].
        clear_s: (m,) time each target was cleared (NaN: never) [s].
        detections: rows of (t, agent, label, z_x, z_y) of every detection (label −1: false).
        reports: third-party reports as sent, with whether each was lost.
        final_belief: (n_cells,) HQ's (or, without sharing, the agents' mean) search belief at
            the end.
        scenario, method: what ran.
    """

    metrics: dict[str, Any]
    times: np.ndarray
    agent_xy: np.ndarray
    target_xy: np.ndarray
    first_detection_s: np.ndarray
    clear_s: np.ndarray
    detections: np.ndarray
    reports: list[Report]
    final_belief: np.ndarray
    geometry: BeliefGeometry = field(repr=False)
    map: OccupancyMap = field(repr=False)
    scenario: Scenario = field(repr=False)
    method: str = ""

    def __getattr__(self, name: str) -> Any:
        metrics = self.__dict__.get("metrics", {})
        if name in metrics:
            return metrics[name]
        raise AttributeError(name)


class Mission:
    """One mission: the world, the team, the method and the loop.

    Args:
        scenario: the scenario.
        method: a :class:`Method` instance, or None to build ``scenario.method``.
    """

    def __init__(
        self,
        scenario: Scenario,
        method: Method | None = None,
        agent_start: np.ndarray | None = None,
        target_start: np.ndarray | None = None,
        target_motion: TargetMotion | None = None,
    ) -> None:
        self.scenario = sc = scenario
        self.method = (
            method if method is not None else make_method(sc.method.name, sc.method.params)
        )
        self.map = scenario_map(sc)
        self.planner: GridPlanner = planner_for(self.map, sc.agents.radius_m)
        seed = sc.seed
        n, m = sc.agents.count, sc.targets.count
        capacity = self.planner.capacity(SPAWN_SEPARATION_M)
        if n + m > capacity:
            raise ConfigError(
                f"{self.map.name}: {n} agents and {m} targets do not fit in the free space "
                f"(room for about {capacity} points {SPAWN_SEPARATION_M} m apart)"
            )

        team_rng = stream(seed, "team")
        a = sc.agents
        self.team = TeamParams(
            range_m=team_rng.uniform(*a.range_m, size=n),
            miss_prob=team_rng.uniform(*a.miss_prob, size=n),
            noise_at_1m_m=team_rng.uniform(*a.noise_at_1m_m, size=n),
            false_positive_prob=sc.sensor.false_positive_prob,
            localization_sigma_m=a.localization_sigma_m,
            speed_mps=a.speed_mps,
        )
        rp = sc.reporters
        reporter_sigma = team_rng.uniform(*rp.noise_m, size=rp.count)
        unreliable = np.zeros(rp.count, dtype=bool)
        unreliable[: rp.unreliable] = True
        team_rng.shuffle(unreliable)

        self.geometry = geometry_for(
            self.map, sc.belief.resolution_m, float(a.range_m[1]), sc.sensor.occlusion
        )
        pos_rng = stream(sc.effective_positions_seed, "positions")
        self.agent_xy = self.planner.sample_free(pos_rng, n, SPAWN_SEPARATION_M)
        drawn = self.planner.sample_free(pos_rng, m, SPAWN_SEPARATION_M, avoid=self.agent_xy)
        # Controlled experiments may place the agents and targets themselves.
        if agent_start is not None:
            self.agent_xy = self._placed(agent_start, n, "agent")
        if target_start is None:
            target_start = drawn
        else:
            target_start = self._placed(target_start, m, "target")

        self.targets = target_motion if target_motion is not None else self._target_motion()
        self.targets.reset(target_start, [stream(seed, "targets", k) for k in range(m)])
        self.sense_rng = stream(seed, "sensing")
        self.channel = Channel(sc.comm.loss_prob, stream(seed, "comm"))
        free_pts = self.planner.node_xy[self.planner.main_nodes]
        self.reporters = Reporters(
            reporter_sigma,
            unreliable,
            rp.mean_period_s,
            rp.unreliable_prob,
            rp.loss_prob,
            free_pts,
            stream(seed, "reports"),
        )
        self.sensor = Sensor(self.map, self.geometry, self.team, sc.sensor.occlusion)
        time_varying = (
            sc.belief.time_varying if self.method.time_varying is None else self.method.time_varying
        )
        n_known = m if sc.targets.known_count else None
        self.perception = TeamPerception(
            sc,
            self.geometry,
            self.team,
            reporter_sigma,
            self.channel,
            sharing=self.method.sharing,
            time_varying=time_varying,
            n_targets=n_known,
        )
        self.ctx = MissionContext(
            map=self.map,
            planner=self.planner,
            geometry=self.geometry,
            cell_node=self.planner.node_at(self.geometry.cell_xy),
            team=self.team,
            start=self.agent_xy.copy(),
            n_targets=n_known,
            dt_s=sc.dt_s,
            hq_period_s=sc.hq_period_s,
            replan_period_s=sc.replan_period_s,
            scenario=sc,
            rng=stream(seed, "method"),
            channel=self.channel,
        )
        self.followers: list[PathFollower | None] = [None] * n
        self.velocity: dict[int, np.ndarray] = {}
        self.distance_m = np.zeros(n)
        self.first_detection = np.full(m, np.nan)
        self.clear_time = np.full(m, np.nan)
        self.detections: list[tuple[float, int, int, float, float]] = []
        self.reports: list[Report] = []

    def _placed(self, xy: np.ndarray, count: int, what: str) -> np.ndarray:
        xy = np.array(xy, dtype=float).reshape(-1, 2)
        if len(xy) != count:
            raise ConfigError(f"{len(xy)} {what} start positions given for {count} {what}s")
        if not self.planner.is_free(xy).all():
            raise ConfigError(f"a {what} start position lies in an obstacle or off the map")
        return xy

    def _target_motion(self) -> TargetMotion:
        t = self.scenario.targets
        if t.motion == "stationary":
            return StationaryMotion()
        if t.motion == "replay":
            assert t.replay_file is not None
            return ReplayMotion(
                self.planner, load_trajectories(t.replay_file), t.speed_mps, self.scenario.dt_s
            )
        return RandomWaypointMotion(self.planner, t.speed_mps)

    # ------------------------------------------------------------------ agent motion
    def _move_agents(self) -> None:
        """Advance every agent one step along its velocity command or path."""
        dt, speed = self.scenario.dt_s, self.team.speed_mps
        step_m = speed * dt
        old = self.agent_xy
        cand = old.copy()
        saved: dict[int, tuple[int, np.ndarray, bool]] = {}
        for a in range(len(old)):
            v = self.velocity.get(a)
            if v is not None:
                norm = float(np.hypot(*v))
                if norm > speed:
                    v = v * (speed / norm)
                cand[a] = old[a] + v * dt
                continue
            f = self.followers[a]
            if f is not None and not f.done:
                saved[a] = (f.seg, f.pos.copy(), f.done)
                cand[a] = f.advance(step_m)
        moved = np.flatnonzero(np.any(cand != old, axis=1))
        if moved.size == 0:
            return
        # Every move must land in free space. Paths are planned free, but from the agent's
        # estimated pose; a step that would still end in an obstacle is not taken, and the path
        # is dropped so that the method plans again from where the agent really is.
        free = self.planner.is_free(cand[moved])
        for who, ok in zip(moved.tolist(), free, strict=True):
            if not ok:
                cand[who] = old[who]
                if who in saved:
                    del saved[who]
                    self.followers[who] = None
        final = self._separate(old, cand)
        for a, (seg, pos, done) in saved.items():
            if not np.array_equal(final[a], cand[a]):
                f = self.followers[a]
                assert f is not None
                f.seg, f.pos, f.done = seg, pos, done
        self.distance_m += np.hypot(*(final - old).T)
        self.agent_xy = final

    def _separate(self, old: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """Keep agents ``min_separation_m`` apart: a move that closes in on another agent
        inside that distance is replaced by a sidestep, or cancelled."""
        sep = self.scenario.agents.min_separation_m
        n = len(old)
        if n < 2 or sep <= 0:
            return cand
        d_new = np.hypot(*(cand[:, None] - cand[None]).transpose(2, 0, 1))
        np.fill_diagonal(d_new, np.inf)
        if d_new.min() >= sep:
            return cand
        final = cand.copy()
        for a in range(n):
            others = np.delete(final, a, axis=0)
            d_after = np.hypot(*(others - final[a]).T)
            if d_after.min() >= sep:
                continue
            d_before = np.hypot(*(others - old[a]).T)
            if np.all((d_after >= sep) | (d_after >= d_before - 1e-9)):
                continue  # not closing in on anyone it is too near
            move = cand[a] - old[a]
            final[a] = old[a]
            for angle in (np.pi / 3, -np.pi / 3, 2 * np.pi / 3, -2 * np.pi / 3):
                c, s = np.cos(angle), np.sin(angle)
                trial = old[a] + np.array([c * move[0] - s * move[1], s * move[0] + c * move[1]])
                d_t = np.hypot(*(others - trial).T)
                ok = np.all((d_t >= sep) | (d_t >= d_before - 1e-9))
                if ok and self.planner.is_free(trial[None])[0]:
                    final[a] = trial
                    break
        return final

    def _apply(self, cmds: Commands) -> None:
        for a in cmds.stop:
            self.followers[a] = None
        for a, path in cmds.paths.items():
            path = np.asarray(path, dtype=float)
            if path.ndim != 2 or path.shape[1] != 2 or len(path) == 0:
                raise ValueError(f"method {self.method.name}: agent {a} got a malformed path")
            # A path starts where the agent believes it is; join it from where it really is
            # (through the believed start when the direct join is not clear).
            here = self.agent_xy[a][None]
            if len(path) > 1 and self.planner.segment_free(here, path[1:2])[0]:
                path = np.vstack([here, path[1:]])
            else:
                path = np.vstack([here, path])
            self.followers[a] = PathFollower(path)
        self.velocity = {a: np.asarray(v, dtype=float) for a, v in cmds.velocities.items()}

    # ------------------------------------------------------------------ the loop
    def run(self, record: bool = True, wall_limit_s: float | None = None) -> MissionResult:
        """Run the mission to completion or the cap and return its result.

        Args:
            record: keep per-step trajectories.
            wall_limit_s: give up after this much wall-clock time (checked every
                :data:`WALL_CHECK_STEPS` steps) by raising :class:`WallTimeExceeded`; sweeps use
                it so that one stuck run cannot hold a worker for ever.
        """
        sc = self.scenario
        wall0 = time.perf_counter()
        dt = sc.dt_s
        cap = sc.cap_s if sc.cap_s is not None else UNCAPPED_LIMIT_S
        max_steps = round(cap / dt)
        hq_every = max(1, round(sc.hq_period_s / dt))
        n, m = self.team.n, len(self.targets.positions)
        self.method.reset(self.ctx)

        times = [0.0]
        agent_hist = [self.agent_xy.copy()]
        target_hist = [self.targets.positions.copy()]
        synced = np.zeros(n, dtype=bool)
        step = 0
        t = 0.0
        while True:
            readings = self.sensor.sense(
                self.agent_xy, self.targets.positions, self.targets.active, self.sense_rng
            )
            events = self.perception.step(t, readings, step)
            self._record_detections(t, readings)
            for _, label in events.cleared:
                if self.targets.active[label]:
                    self.targets.deactivate(label)
                    self.clear_time[label] = t
            if step > 0:
                reports = self.reporters.step(t, self.targets.positions, self.targets.active)
                self.reports.extend(reports)
                self.perception.add_reports(t, reports)
            hq_tick = step % hq_every == 0 and step > 0
            synced = self.perception.hq_tick(t) if hq_tick else np.zeros(n, dtype=bool)
            if not self.targets.active.any() or step >= max_steps:
                break
            view = TeamView(
                t=t,
                step=step,
                hq_tick=hq_tick,
                synced=synced,
                pose=readings.pose,
                path_done=np.array([f is None or f.done for f in self.followers]),
                detections=[
                    Detection(int(a), int(k), z, float(v))
                    for a, k, z, v in zip(
                        readings.det_agent,
                        readings.det_label,
                        readings.det_z,
                        readings.det_var,
                        strict=True,
                    )
                ],
                perception=self.perception,
            )
            self._apply(self.method.act(view))
            step += 1
            if wall_limit_s is not None and step % WALL_CHECK_STEPS == 0:
                spent = time.perf_counter() - wall0
                if spent > wall_limit_s:
                    raise WallTimeExceeded(
                        f"stopped after {spent:.0f} s of wall time at sim time {t:.1f} s "
                        f"(limit {wall_limit_s:g} s)"
                    )
            t = step * dt
            self.targets.step(dt)
            self._move_agents()
            if record:
                times.append(t)
                agent_hist.append(self.agent_xy.copy())
                tp = self.targets.positions.copy()
                tp[~self.targets.active] = np.nan
                target_hist.append(tp)
        wall = time.perf_counter() - wall0

        cleared = np.isfinite(self.clear_time)
        completed = bool(cleared.all())
        mission_time = (
            float(self.clear_time.max())
            if completed
            else float(step * dt if sc.cap_s is None else sc.cap_s)
        )
        track_time = self.clear_time[cleared] - self.first_detection[cleared]
        metrics: dict[str, Any] = {
            "mission_time_s": round(mission_time, 6),
            "completed": completed,
            "tracked_ratio": float(cleared.mean()) if m else 1.0,
            "mean_tracking_time_s": float(track_time.mean()) if track_time.size else None,
            "mean_distance_m": float(self.distance_m.mean()),
            "sim_time_s": round(step * dt, 6),
            "wall_time_s": wall,
            "real_time_factor": (step * dt) / wall if wall > 0 else float("inf"),
            "steps": step,
            "method": self.method.name,
            "env": sc.map.label,
            "seed": sc.seed,
            "agents": n,
            "targets": m,
            "detected_ratio": float(np.isfinite(self.first_detection).mean()) if m else 1.0,
            "messages_sent": self.channel.sent,
            "messages_lost": self.channel.lost,
        }
        hq_row = self.perception.hq
        if self.method.sharing:
            belief = self.perception.grid.values(hq_row, t)
        else:
            belief = np.mean([self.perception.grid.values(a, t) for a in range(n)], axis=0)
        det = np.array(self.detections, dtype=float).reshape(-1, 5)
        return MissionResult(
            metrics=metrics,
            times=np.array(times),
            agent_xy=np.array(agent_hist),
            target_xy=np.array(target_hist),
            first_detection_s=self.first_detection.copy(),
            clear_s=self.clear_time.copy(),
            detections=det,
            reports=self.reports,
            final_belief=belief,
            geometry=self.geometry,
            map=self.map,
            scenario=sc,
            method=self.method.name,
        )

    def _record_detections(self, t: float, readings) -> None:
        labels = readings.det_label
        if labels.size == 0:
            return
        true = labels[labels >= 0]
        new = true[np.isnan(self.first_detection[true])]
        self.first_detection[new] = t
        for a, k, z in zip(readings.det_agent, labels, readings.det_z, strict=True):
            self.detections.append((t, int(a), int(k), float(z[0]), float(z[1])))


def run_mission(
    scenario: Scenario | None = None,
    method: str | Method | None = None,
    seed: int | None = None,
    record: bool = True,
    **overrides: Any,
) -> MissionResult:
    """Run one mission and return its :class:`MissionResult`.

    Args:
        scenario: the scenario (default: ``Scenario()``, city2 with 4 agents and 5 targets).
        method: a registered method name or a :class:`Method`; default the scenario's.
        seed: overrides the scenario's seed.
        record: keep per-step trajectories (turn off in sweeps to save memory).
        overrides: nested scenario changes, e.g. ``agents={"count": 8}``.
    """
    sc = scenario if scenario is not None else Scenario()
    changes = dict(overrides)
    if seed is not None:
        changes["seed"] = seed
    if isinstance(method, str):
        changes["method"] = {
            "name": method,
            "params": sc.method.params if sc.method.name == method else {},
        }
    if changes:
        sc = sc.replace(**changes)
    meth = method if isinstance(method, Method) else None
    return Mission(sc, meth).run(record=record)
