"""The mission engine: a steppable, sealed simulation of one mission (SPEC 11, 13).

``Mission(scenario, method=...)``; :meth:`Mission.reset` builds the world for a seed and takes
the first readings; each :meth:`Mission.step` lets the method decide (agents' status messages,
HQ's tick when due, the agents' commands — or commands from outside for the agents they name),
then advances ``dt_s``: targets move, agents move, sensors read the world, the belief layer
applies the readings, third-party reports arrive, and on HQ ticks the agents' evidence travels
to HQ and the team belief back. :attr:`Mission.done` says when every target is cleared or the
cap is reached; :meth:`Mission.result` gives the metrics. :meth:`Mission.run` is that loop.

The engine owns the truth (target states, true agent positions, every random stream, the
radio). Methods receive views built from readings, beliefs and delivered messages only
(:mod:`searchtrack.methods.base`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from searchtrack.belief.team import TeamPerception
from searchtrack.comms.channel import Radio, make_channel
from searchtrack.comms.messages import HQ, Message
from searchtrack.errors import ConfigError
from searchtrack.methods.base import (
    AgentPolicy,
    AgentView,
    BeliefView,
    Command,
    Detection,
    HQPolicy,
    HQView,
    Method,
    MissionContext,
    make_method,
    read_only,
)
from searchtrack.replay.format import Replay
from searchtrack.replay.recorder import Recorder
from searchtrack.scenario import Scenario, check_belief_resolution, check_memory
from searchtrack.sensing.reporters import Report, Reporters
from searchtrack.sensing.sensor import Readings, make_sensor, within_fov
from searchtrack.sim.dynamics import UnicycleKinematics, UnicycleLimits
from searchtrack.sim.kinematics import Kinematics
from searchtrack.sim.metrics import mission_metrics
from searchtrack.sim.rng import stream
from searchtrack.sim.world import draw_starts, draw_team, scenario_map, seal
from searchtrack.targets.motion import TargetMotion, make_motion
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.planner import GridPlanner, planner_for
from searchtrack.world.visibility import BeliefGeometry, geometry_for

#: Simulated-time guard for missions without a cap [s].
UNCAPPED_LIMIT_S = 36_000.0
#: How often (in steps) :meth:`Mission.run` compares its wall time with ``wall_limit_s``.
WALL_CHECK_STEPS = 50


class WallTimeExceeded(RuntimeError):
    """A mission ran past its wall-clock limit (a machine-time failure, not bad input)."""


@dataclass
class MissionResult:
    """Metrics and recordings of one mission.

    Attributes:
        metrics: the mission's metrics (see :func:`searchtrack.sim.metrics.mission_metrics`).
        times: (T,) simulation time of each recorded step [s].
        agent_xy: (T, n, 2) true agent positions [m].
        target_xy: (T, m, 2) true target positions [m] (NaN after a target is cleared).
        first_detection_s: (m,) time each target was first detected (NaN: never) [s].
        clear_s: (m,) time each target was cleared (NaN: never) [s].
        detections: rows of (t, agent, label, z_x, z_y) of every detection (label −1: false).
        reports: third-party reports as sent, with whether each was lost.
        final_belief: (n_cells,) HQ's (or, without sharing, the agents' mean) search belief at
            the end.
        comm: per sender (rows 0..n−1 agents, row n HQ) messages sent and delivered and bytes
            sent, and the same per message kind.
        scenario, method: what ran.
        agent_range_m: (n,) each agent's sensor range [m].
        replay: the whole mission step by step when it was recorded (``replay=True``), else
            None (:class:`~searchtrack.replay.format.Replay`).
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
    comm: dict[str, Any] = field(default_factory=dict, repr=False)
    replay: Replay | None = field(default=None, repr=False)
    agent_range_m: np.ndarray | None = field(default=None, repr=False)

    def __getattr__(self, name: str) -> Any:
        metrics = self.__dict__.get("metrics", {})
        if name in metrics:
            return metrics[name]
        raise AttributeError(name)


def _masked(r: Readings, off: np.ndarray) -> Readings:
    """Readings without those of the agents in ``off`` (broken down: their sensors are dead)."""
    v = ~off[r.view_agent]
    d = ~off[r.det_agent]
    return Readings(
        r.pose, r.view_agent[v], r.view_cell[v], r.det_agent[d], r.det_label[d], r.det_z[d],
        r.det_var[d],
    )  # fmt: skip


class Mission:
    """One mission, driven step by step (or to the end with :meth:`run`).

    Args:
        scenario: the scenario.
        method: a registered method name, a :class:`Method` instance, or None for
            ``scenario.method``.
        agent_start, target_start: (n, 2) / (m, 2) start positions for controlled experiments
            (default: drawn from the position seed).
        target_motion: a motion model instance to use instead of the scenario's.
        replay: record the whole mission (poses, tracks, messages, belief frames) for
            :attr:`MissionResult.replay`; the recorder is engine side and never reaches the
            method.

    The constructor builds the world and resets the mission (:meth:`reset`).
    """

    def __init__(
        self,
        scenario: Scenario,
        method: str | Method[Any] | None = None,
        agent_start: np.ndarray | None = None,
        target_start: np.ndarray | None = None,
        target_motion: TargetMotion | None = None,
        replay: bool = False,
    ) -> None:
        if isinstance(method, str):
            params = scenario.method.params if scenario.method.name == method else {}
            scenario = scenario.replace(method={"name": method, "params": params})
            method = None
        self.scenario = scenario
        self.method: Method[Any] = (
            method
            if method is not None
            else make_method(scenario.method.name, scenario.method.params)
        )
        self._agent_start = agent_start
        self._target_start = target_start
        self._target_motion = target_motion
        self._replay = replay
        self.reset()

    # ------------------------------------------------------------------ building
    def reset(self, seed: int | None = None) -> list[AgentView]:
        """Build the world for ``seed`` (default: the scenario's), place everyone, take the
        first readings; returns the agents' first views."""
        if seed is not None:
            self.scenario = self.scenario.replace(seed=seed)
        sc = self.scenario
        self.map = scenario_map(sc)
        # Sizes checked before the planner and the belief geometry allocate anything.
        check_memory(sc, self.map.shape, self.map.size_m, "scenario")
        check_belief_resolution(sc, self.map.resolution_m, "scenario")
        self.planner: GridPlanner = planner_for(self.map, sc.agents.radius_m)
        seed = sc.seed
        n, m = sc.agents.count, sc.targets.count
        a, rp = sc.agents, sc.reporters
        drawn_team = draw_team(sc)
        self.team = drawn_team.params
        reporter_sigma = drawn_team.reporter_sigma_m
        self.geometry = geometry_for(
            self.map, sc.belief.resolution_m, float(a.range_m[1]), sc.sensor.occlusion
        )
        agent_xy, drawn = draw_starts(sc, self.planner)
        # Controlled experiments may place the agents and targets themselves.
        if self._agent_start is not None:
            agent_xy = self._placed(self._agent_start, n, "agent")
        target_start = (
            drawn if self._target_start is None else self._placed(self._target_start, m, "target")
        )
        self.kin: Kinematics | UnicycleKinematics
        if a.dynamics == "unicycle":
            u = a.unicycle
            self.kin = UnicycleKinematics(
                self.planner,
                agent_xy,
                UnicycleLimits.from_spec(a.speed_mps, u),
                a.min_separation_m,
                stream(seed, "dynamics"),
                a.localization_sigma_m,
                u.odometry_drift,
                u.correction_period_s,
            )
        else:
            self.kin = Kinematics(self.planner, agent_xy, a.speed_mps, a.min_separation_m)
        # Headings for a forward field of view: the unicycle's own, or a holonomic agent's
        # direction of travel (kept while it stands still).
        self._fov_deg = float(sc.sensor.fov_deg)
        self._heading = np.zeros(n)

        self.targets = (
            self._target_motion
            if self._target_motion is not None
            else make_motion(sc.targets.motion, self.planner, sc.targets, sc.dt_s)
        )
        self.targets.reset(target_start, [stream(seed, "targets", k) for k in range(m)])
        self.sense_rng = stream(seed, "sensing")
        hq_xy = (
            np.array(sc.comm.hq_xy, dtype=float)
            if sc.comm.hq_xy is not None
            else self.planner.node_xy[self.planner.node_at(agent_xy.mean(axis=0))]
        )
        loss = sc.faults.publisher_losses(n)
        self.radio = Radio(
            make_channel(sc.comm.model, sc.comm, self.map, stream(seed, "comm")),
            n,
            hq_xy,
            loss,
            stream(seed, "faults"),
        )
        self.radio.agent_xy = self.kin.xy
        self.breakdown = sc.faults.breakdowns()
        self.broken = np.zeros(n, dtype=bool)
        free_pts = self.planner.node_xy[self.planner.main_nodes]
        self.reporters = Reporters(
            reporter_sigma,
            drawn_team.unreliable,
            rp.mean_period_s,
            rp.unreliable_prob,
            rp.loss_prob,
            free_pts,
            stream(seed, "reports"),
            self.planner.map.resolution_m,
        )
        self.sensor = make_sensor(sc.sensor.model, self.map, self.geometry, self.team,
                                  sc.sensor.occlusion)  # fmt: skip
        time_varying = (
            sc.belief.time_varying if self.method.time_varying is None else self.method.time_varying
        )
        n_known = m if sc.targets.known_count else None
        published = MissionContext.published(self.team)  # read-only: views reach the beliefs
        self.perception = TeamPerception(
            sc,
            self.geometry,
            published,
            reporter_sigma.copy(),  # the engine's reporters keep their own
            sharing=self.method.sharing,
            time_varying=time_varying,
            n_targets=n_known,
            rules=self.method.report_rules(),
        )
        self.ctx = MissionContext(
            map=self.map,
            planner=self.planner,
            geometry=self.geometry,
            cell_node=read_only(self.planner.node_at(self.geometry.cell_xy), copy=False),
            team=published,
            start=read_only(agent_xy),
            n_targets=n_known,
            dt_s=sc.dt_s,
            hq_period_s=sc.hq_period_s,
            replan_period_s=sc.replan_period_s,
            cap_s=sc.cap_s,
            target_speed_mps=sc.targets.speed_mps,
            belief=sc.belief,
            tracking=sc.tracking,
            occlusion=sc.sensor.occlusion,
            rng=stream(seed, "method"),
        )
        self.agents: list[AgentPolicy] = [self.method.agent() for _ in range(n)]
        for i, pol in enumerate(self.agents):
            pol.reset(self.ctx, i)
        self.hq: HQPolicy | None = self.method.hq()
        if self.hq is not None:
            self.hq.reset(self.ctx)
        seal(self.map, self.planner, self.geometry)  # including what the method just cached
        self.inbox: list[list[Message]] = [[] for _ in range(n)]
        self.hq_inbox: list[Message] = []

        cap = sc.cap_s if sc.cap_s is not None else UNCAPPED_LIMIT_S
        self.max_steps = round(cap / sc.dt_s)
        self.hq_every = max(1, round(sc.hq_period_s / sc.dt_s))
        self.step_index = 0
        self.t = 0.0
        self.first_detection = np.full(m, np.nan)
        self.clear_time = np.full(m, np.nan)
        self.detections: list[tuple[float, int, int, float, float]] = []
        self.reports: list[Report] = []
        self._times = [0.0]
        self._agent_hist = [self.kin.xy.copy()]
        self._target_hist = [self.targets.positions.copy()]
        self._wall_s = 0.0
        self._record = True  # keep per-step trajectories (run(record=False) turns it off)
        self._external: dict[int, Command] = {}  # agents driven from outside this step
        self.recorder: Recorder | None = None
        if self._replay:
            self.recorder = Recorder(self)
            self.radio.tap = self.recorder.on_messages
        self._sense()
        return self.views

    def _placed(self, xy: np.ndarray, count: int, what: str) -> np.ndarray:
        xy = np.array(xy, dtype=float).reshape(-1, 2)
        if len(xy) != count:
            raise ConfigError(f"{len(xy)} {what} start positions given for {count} {what}s")
        if not self.planner.is_free(xy).all():
            raise ConfigError(f"a {what} start position lies in an obstacle or off the map")
        return xy

    # ------------------------------------------------------------------ state
    @property
    def agent_xy(self) -> np.ndarray:
        """(n, 2) true agent positions [m] (engine side: never handed to methods)."""
        return self.kin.xy

    def trajectories(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T,) step times [s], (T, n, 2) true agent and (T, m, 2) target positions [m] (NaN
        after a target was cleared), as kept so far (new arrays)."""
        return (
            np.array(self._times),
            np.array(self._agent_hist).reshape(-1, self.team.n, 2),
            np.array(self._target_hist).reshape(-1, len(self.clear_time), 2),
        )

    @property
    def done(self) -> bool:
        """Every target cleared, or the cap reached."""
        return not self.targets.active.any() or self.step_index >= self.max_steps

    @property
    def views(self) -> list[AgentView]:
        """Each agent's view at the current step (what its policy decides from)."""
        return self._views

    def fused_belief(self) -> np.ndarray:
        """(n_cells,) the team's search belief now: HQ's, or without sharing the agents' mean
        (engine side: for results and replays, never handed to methods)."""
        grid, t = self.perception.grid, self.t
        if self.method.sharing:
            return grid.values(self.perception.hq, t)
        return np.mean([grid.values(a, t) for a in range(self.team.n)], axis=0)

    def hq_view(self) -> HQView:
        """HQ's view at the current step."""
        p = self.perception
        return HQView(self.t, self.step_index, p.n, BeliefView(p, p.hq, self.t))

    # ------------------------------------------------------------------ one step
    def step(self, commands: Mapping[int, Command] | None = None) -> list[AgentView]:
        """Decide (the method, or ``commands`` for the agents they name) and advance ``dt_s``.

        An agent named in ``commands`` is driven from outside this step: its policy does not
        run (it sends no status, answers no bids, and the messages that reached it are
        dropped). Returns the agents' new views.
        """
        if self.done:
            raise RuntimeError("the mission is over (reset it to start again)")
        wall0 = time.perf_counter()
        external = dict(commands or {})
        for a in external:
            if not 0 <= a < self.team.n:
                raise ValueError(f"command for agent {a}: the team has agents 0..{self.team.n - 1}")
        self._decide(external)
        self._advance()
        self._sense()
        self._wall_s += time.perf_counter() - wall0
        return self.views

    def _send(self, messages: Sequence[Message]) -> None:
        """Messages through the radio into their receivers' inboxes."""
        if not messages:
            return
        ok = self.radio.send(messages, self.t)
        for msg, good in zip(messages, ok.tolist(), strict=True):
            if not good:
                continue
            if msg.receiver == HQ:
                self.hq_inbox.append(msg)
            else:
                self.inbox[msg.receiver].append(msg)

    def _ask(self, request: Message) -> Message | None:
        """HQ asks agent ``request.receiver``; request and answer both travel."""
        if request.sender != HQ or not 0 <= request.receiver < self.team.n:
            raise ValueError(f"method {self.method.name}: HQ sent a request that is not its own")
        if not self.radio.send([request], self.t)[0]:
            return None
        a = request.receiver
        if self.broken[a] or a in self._external:
            return None
        reply = self.agents[a].answer(self._views[a], request)
        if reply is None:
            return None
        if reply.sender != a or reply.receiver != HQ:
            raise ValueError(f"method {self.method.name}: agent {a} answered as someone else")
        return reply if self.radio.send([reply], self.t)[0] else None

    def _decide(self, external: dict[int, Command]) -> None:
        self._external = external
        views = self._views
        n = self.team.n
        live = [a for a in range(n) if not self.broken[a] and a not in external]
        out: list[Message] = []
        for a in live:
            msgs = self.agents[a].status(views[a])
            for msg in msgs:
                if msg.sender != a:
                    raise ValueError(f"method {self.method.name}: agent {a} sent as {msg.sender}")
            out.extend(msgs)
        self._send(out)
        if self._hq_due and self.hq is not None:
            inbox, self.hq_inbox = self.hq_inbox, []
            msgs = self.hq.tick(self.hq_view(), inbox, self._ask)
            if any(m.sender != HQ for m in msgs):
                raise ValueError(f"method {self.method.name}: HQ sent as an agent")
            self._send(msgs)
        paths: dict[int, np.ndarray] = {}
        velocities: dict[int, np.ndarray] = {}
        stop: set[int] = set()
        for a in range(n):
            inbox, self.inbox[a] = self.inbox[a], []
            if self.broken[a]:
                continue
            cmd = external[a] if a in external else self.agents[a].decide(views[a], inbox)
            if cmd is None:
                continue
            if cmd.stop:
                stop.add(a)
            if cmd.path is not None:
                paths[a] = cmd.path
            if cmd.velocity is not None:
                velocities[a] = cmd.velocity
        try:
            self.kin.command(paths, velocities, stop)
        except ValueError as exc:
            raise ValueError(f"method {self.method.name}: {exc}") from None

    def _advance(self) -> None:
        sc = self.scenario
        self.step_index += 1
        self.t = t = self.step_index * sc.dt_s
        while self.breakdown and self.breakdown[0][0] <= t:
            _, a = self.breakdown.pop(0)
            self.broken[a] = True
            self.radio.silence(a)
            self.kin.stop_agent(a)
        self.targets.step(sc.dt_s)
        if self._fov_deg < 360.0 and isinstance(self.kin, Kinematics):
            before = self.kin.xy.copy()
            self.kin.move(sc.dt_s)
            d = self.kin.xy - before
            moved = np.hypot(d[:, 0], d[:, 1]) > 1e-12
            self._heading[moved] = np.arctan2(d[moved, 1], d[moved, 0])
        else:
            self.kin.move(sc.dt_s)
        self.radio.agent_xy = self.kin.xy
        if self._record:
            self._times.append(t)
            self._agent_hist.append(self.kin.xy.copy())
            tp = self.targets.positions.copy()
            tp[~self.targets.active] = np.nan
            self._target_hist.append(tp)

    def _sense(self) -> None:
        """Readings at the current time, the belief layer's step, reports and HQ fusion."""
        t, step = self.t, self.step_index
        kin = self.kin
        # Unicycle robots keep a drifting odometry error; holonomic ones draw one per step.
        odometry = kin.error if isinstance(kin, UnicycleKinematics) else None
        readings = self.sensor.sense(
            kin.xy, self.targets.positions, self.targets.active, self.sense_rng, odometry
        )
        if self._fov_deg < 360.0:
            heading = kin.heading if isinstance(kin, UnicycleKinematics) else self._heading
            readings = within_fov(
                readings, self.geometry, kin.xy, heading, self.targets.positions, self._fov_deg
            )
        if self.broken.any():
            readings = _masked(readings, self.broken)
        events = self.perception.step(t, readings, step)
        self._record_detections(t, readings)
        for _, label in events.cleared:
            if self.targets.active[label]:
                self.targets.deactivate(label)
                self.clear_time[label] = t
        if step > 0:
            reports = self.reporters.step(t, self.targets.positions, self.targets.active)
            self.reports.extend(reports)
            self.perception.add_reports(t, [(r.reporter, r.z) for r in reports if not r.lost])
        self._hq_due = step % self.hq_every == 0 and step > 0
        n = self.team.n
        synced = (
            self.perception.hq_tick(t, lambda msgs: self.radio.send(msgs, t))
            if self._hq_due
            else np.zeros(n, dtype=bool)
        )
        by_agent: list[list[Detection]] = [[] for _ in range(n)]
        for a, k, z, v in zip(
            readings.det_agent.tolist(),
            readings.det_label.tolist(),
            readings.det_z,
            readings.det_var.tolist(),
            strict=True,
        ):
            by_agent[a].append(Detection(a, k, z.copy(), v))
        done = self.kin.path_done()
        pose = [read_only(readings.pose[a]) for a in range(n)]  # copies: no view of the others'
        p = self.perception
        self._views = [
            AgentView(
                t=t,
                step=step,
                index=a,
                pose=pose[a],
                path_done=bool(done[a]),
                detections=tuple(by_agent[a]),
                belief=BeliefView(p, a, t),
                hq_due=self._hq_due,
                synced=bool(synced[a]),
            )
            for a in range(n)
        ]
        if self.recorder is not None:
            self.recorder.on_step(readings)

    def _record_detections(self, t: float, readings: Readings) -> None:
        labels = readings.det_label
        if labels.size == 0:
            return
        true = labels[labels >= 0]
        new = true[np.isnan(self.first_detection[true])]
        self.first_detection[new] = t
        for a, k, z in zip(readings.det_agent, labels, readings.det_z, strict=True):
            self.detections.append((t, int(a), int(k), float(z[0]), float(z[1])))

    # ------------------------------------------------------------------ to the end
    def run(self, record: bool = True, wall_limit_s: float | None = None) -> MissionResult:
        """Step until :attr:`done` and return :meth:`result`.

        Args:
            record: keep per-step trajectories (kept anyway when a replay is recorded).
            wall_limit_s: give up after this much wall-clock time (checked every
                :data:`WALL_CHECK_STEPS` steps) by raising :class:`WallTimeExceeded`; sweeps use
                it so that one stuck run cannot hold a worker for ever.
        """
        # A replay is made from the kept trajectories, so a recorder keeps them on.
        self._record = record or self.recorder is not None
        wall0 = time.perf_counter()
        while not self.done:
            self.step()
            if wall_limit_s is not None and self.step_index % WALL_CHECK_STEPS == 0:
                spent = time.perf_counter() - wall0
                if spent > wall_limit_s:
                    raise WallTimeExceeded(
                        f"stopped after {spent:.0f} s of wall time at sim time {self.t:.1f} s "
                        f"(limit {wall_limit_s:g} s)"
                    )
        return self.result()

    def result(self) -> MissionResult:
        """The metrics and recordings of the mission so far."""
        sc = self.scenario
        n = self.team.n
        metrics = mission_metrics(
            clear_time=self.clear_time,
            first_detection=self.first_detection,
            distance_m=self.kin.distance_m,
            sim_time_s=self.step_index * sc.dt_s,
            cap_s=sc.cap_s,
            wall_s=self._wall_s,
            radio=self.radio,
        )
        metrics.update(
            steps=self.step_index,
            method=self.method.name,
            env=sc.map.label,
            map_fingerprint=self.map.fingerprint(),
            seed=sc.seed,
            agents=n,
            targets=len(self.clear_time),
        )
        belief = self.fused_belief()
        det = np.array(self.detections, dtype=float).reshape(-1, 5)
        comm = {
            "sent": self.radio.sent.copy(),
            "delivered": self.radio.delivered.copy(),
            "bytes": self.radio.bytes.copy(),
            "by_kind": {k: tuple(v) for k, v in self.radio.by_kind.items()},
        }
        times, agent_xy, target_xy = self.trajectories()
        return MissionResult(
            metrics=metrics,
            times=times,
            agent_xy=agent_xy,
            target_xy=target_xy,
            first_detection_s=self.first_detection.copy(),
            clear_s=self.clear_time.copy(),
            detections=det,
            reports=self.reports,
            final_belief=belief,
            geometry=self.geometry,
            map=self.map,
            scenario=sc,
            method=self.method.name,
            comm=comm,
            replay=self.recorder.finish(metrics) if self.recorder is not None else None,
            agent_range_m=np.array(self.team.range_m, dtype=float),
        )


def run_mission(
    scenario: Scenario | None = None,
    method: str | Method[Any] | None = None,
    seed: int | None = None,
    record: bool = True,
    replay: bool = False,
    **overrides: Any,
) -> MissionResult:
    """Run one mission and return its :class:`MissionResult`.

    Args:
        scenario: the scenario (default: ``Scenario()``, city2 with 4 agents and 5 targets).
        method: a registered method name or a :class:`Method`; default the scenario's.
        seed: overrides the scenario's seed.
        record: keep per-step trajectories (turn off in sweeps to save memory).
        replay: record the whole mission for ``result.replay`` (:mod:`searchtrack.replay`).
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
    return Mission(sc, meth, replay=replay).run(record=record)
