"""A mission in MuJoCo: the map as 3D walls, the agents as rigid robots driven through actuators.

What is simulated in 3D, and what is not:

- **Walls**: the map's occupied cells, merged into as few boxes as rectangles allow
  (:func:`wall_rectangles`: runs along each row, stacked while the next row has the same run),
  0.5 m tall, plus four walls around the map's edge.
- **Agents**: each a rigid body (1.8 kg, a TurtleBot3 Waffle's mass; a sphere of
  ``agents.radius_m`` for collisions) on planar joints (slide x, slide y, hinge yaw), driven by
  *velocity actuators* (not torque-driven wheels: a two-wheel-and-caster model needs friction and
  contact tuning that gives nothing this check is after). Every physics substep the actuators
  are asked for the body velocity (v cos θ, v sin θ, ω) the local controller chose, with θ the
  body's current yaw, so the robot pushes along its own axis and resists sideways slip the way
  wheels do. Their forces are capped at 1.2 · m · a_max (torque at 1.2 · I · α_max): the
  acceleration limits are physical, the response lags (time constant 0.05 s), and walls and
  other robots stop the body by contact. A robot held by a contact (commanded above half its
  top speed, covering less than a quarter of that in a step) counts a bump and drops its path,
  as a refused move does in 2D.
- **Local controller and odometry**: the same as the 2D ``unicycle`` model
  (:class:`~searchtrack.sim.dynamics.UnicycleKinematics`), fed the poses and velocities MuJoCo
  reports back each step; the same random streams.
- **Targets**: mocap bodies moved to the targets' positions each step (kinematic: nothing
  collides with them).
- **Sensing and belief**: the engine's own, from the simulated poses. Occlusion is the 2D line
  of sight against the same occupancy grid (the walls are that grid extruded, so a ray cast
  through the boxes would give the same answer up to the grid's sampling).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from searchtrack.errors import ConfigError
from searchtrack.scenario import Scenario
from searchtrack.sim.dynamics import UnicycleKinematics, UnicycleLimits
from searchtrack.sim.engine import Mission
from searchtrack.sim.rng import stream
from searchtrack.targets.motion import TargetMotion
from searchtrack.world.grid import OccupancyMap

#: Robot mass [kg] (TurtleBot3 Waffle: 1.8 kg).
ROBOT_MASS_KG = 1.8
#: Wall height [m].
WALL_HEIGHT_M = 0.5
#: Physics step [s].
TIMESTEP_S = 0.01
#: Time constant of the velocity actuators [s].
ACTUATOR_TAU_S = 0.05
#: Actuator force (torque) cap as a share above m·a_max (I·α_max).
FORCE_HEADROOM = 1.2
#: A robot commanded above this share of v_max ...
STALL_SPEED_SHARE = 0.5
#: ... that covers less than this share of v·dt in a step is stalled (held by a contact).
STALL_PROGRESS = 0.25


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError:
        raise ConfigError(
            "--physics mujoco needs MuJoCo: pip install -e '.[physics]' (or pip install mujoco)"
        ) from None
    return mujoco


def wall_rectangles(occupied: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Occupied cells merged into rectangles (row0, col0, row1, col1), half-open.

    Each row's runs of occupied cells are rectangles; a rectangle grows down while the next
    row has exactly the same run. Every occupied cell is covered once.
    """
    occ = np.asarray(occupied, dtype=bool)
    done: list[tuple[int, int, int, int]] = []
    open_: dict[tuple[int, int], int] = {}  # (col0, col1) -> row0 of a rectangle still growing
    for r in range(occ.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if r < occ.shape[0]:
            row = np.concatenate([[False], occ[r], [False]])
            edges = np.flatnonzero(row[1:] != row[:-1])
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)}
        for run in list(open_):
            if run not in runs:
                done.append((open_.pop(run), run[0], r, run[1]))
        for run in runs:
            open_.setdefault(run, r)
    return done


def world_xml(
    grid_map: OccupancyMap, n_agents: int, n_targets: int, radius_m: float, limits: UnicycleLimits
) -> str:
    """The MJCF text of the world (module docstring)."""
    res = grid_map.resolution_m
    ox, oy = grid_map.origin_m
    w, h = grid_map.size_m
    half_h = WALL_HEIGHT_M / 2
    geoms = []
    for r0, c0, r1, c1 in wall_rectangles(grid_map.occupied):
        cx, cy = ox + (c0 + c1) * res / 2, oy + (r0 + r1) * res / 2
        sx, sy = (c1 - c0) * res / 2, (r1 - r0) * res / 2
        geoms.append(f'<geom type="box" pos="{cx} {cy} {half_h}" size="{sx} {sy} {half_h}"/>')
    t = 0.1  # border wall half-thickness [m]
    for cx, cy, sx, sy in (
        (ox + w / 2, oy - t, w / 2 + 2 * t, t),
        (ox + w / 2, oy + h + t, w / 2 + 2 * t, t),
        (ox - t, oy + h / 2, t, h / 2),
        (ox + w + t, oy + h / 2, t, h / 2),
    ):
        geoms.append(f'<geom type="box" pos="{cx} {cy} {half_h}" size="{sx} {sy} {half_h}"/>')
    inertia = 0.4 * ROBOT_MASS_KG * radius_m**2  # a solid sphere's [kg m²]
    bodies, actuators = [], []
    f_max = FORCE_HEADROOM * ROBOT_MASS_KG * limits.max_accel_mps2
    tq_max = FORCE_HEADROOM * inertia * limits.max_turn_accel_rps2
    kv, kv_yaw = ROBOT_MASS_KG / ACTUATOR_TAU_S, inertia / ACTUATOR_TAU_S
    v_max, w_max = limits.max_speed_mps, limits.max_turn_rate_rps
    for a in range(n_agents):
        bodies.append(
            f'<body name="agent{a}" pos="0 0 {radius_m}">'
            f'<joint name="a{a}x" type="slide" axis="1 0 0"/>'
            f'<joint name="a{a}y" type="slide" axis="0 1 0"/>'
            f'<joint name="a{a}yaw" type="hinge" axis="0 0 1"/>'
            f'<geom type="sphere" size="{radius_m}" mass="{ROBOT_MASS_KG}" rgba="0.2 0.4 0.9 1"/>'
            f'<geom type="box" pos="{radius_m * 0.6} 0 0" size="{radius_m * 0.3} 0.03 0.03" '
            f'contype="0" conaffinity="0" mass="0.001"/>'
            "</body>"
        )
        for j, gain, ctrl, force in (
            ("x", kv, v_max, f_max),
            ("y", kv, v_max, f_max),
            ("yaw", kv_yaw, w_max, tq_max),
        ):
            actuators.append(
                f'<velocity joint="a{a}{j}" kv="{gain}" ctrlrange="{-ctrl} {ctrl}" '
                f'forcerange="{-force} {force}" forcelimited="true" ctrllimited="true"/>'
            )
    for k in range(n_targets):
        bodies.append(
            f'<body name="target{k}" mocap="true" pos="0 0 -10">'
            f'<geom type="cylinder" size="0.15 0.2" contype="0" conaffinity="0" '
            f'rgba="0.9 0.2 0.2 1"/></body>'
        )
    return (
        '<mujoco model="searchtrack"><compiler angle="radian"/>'
        f'<option timestep="{TIMESTEP_S}" gravity="0 0 0"/>'
        '<default><geom friction="0.3 0.005 0.0001"/></default>'
        "<worldbody>"
        f'<geom type="plane" pos="{ox + w / 2} {oy + h / 2} 0" size="{w / 2} {h / 2} 0.1" '
        'contype="0" conaffinity="0"/>'
        + "".join(geoms)
        + "".join(bodies)
        + "</worldbody><actuator>"
        + "".join(actuators)
        + "</actuator></mujoco>"
    )


class MujocoKinematics(UnicycleKinematics):
    """:class:`UnicycleKinematics` whose motion comes from MuJoCo (module docstring).

    The controller and the limits pick body velocities as in 2D; MuJoCo moves the bodies for
    the step; the poses and velocities it reports become the robots' state.

    Args:
        grid_map: the map (its occupied cells become walls).
        targets: the mission's target motion (mocap bodies follow it).
        radius_m: robot radius [m].
        other arguments: as :class:`UnicycleKinematics`.
    """

    def __init__(
        self,
        grid_map: OccupancyMap,
        targets: TargetMotion,
        radius_m: float,
        *args: Any,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        mj = _mujoco()
        self._mj = mj
        self.targets = targets
        n = len(self.xy)
        self.model = mj.MjModel.from_xml_string(
            world_xml(grid_map, n, len(targets.positions), radius_m, self.limits)
        )
        self.data = mj.MjData(self.model)
        self.n_walls = int(self.model.ngeom) - 1 - 2 * n - len(targets.positions)
        self._ix = np.arange(n) * 3
        self.data.qpos[self._ix] = self.xy[:, 0]
        self.data.qpos[self._ix + 1] = self.xy[:, 1]
        self.data.qpos[self._ix + 2] = self.heading
        mj.mj_forward(self.model, self.data)
        self.contacts = 0  # physics steps with a robot touching something

    def move(self, dt_s: float) -> None:
        """Controller and limits as in 2D, then ``dt_s`` of physics; read the state back."""
        mj, d, ix = self._mj, self.data, self._ix
        old = self.xy.copy()
        v, w = self.bounded_velocities(dt_s)
        v[self.stopped] = 0.0
        w[self.stopped] = 0.0
        tp = self.targets.positions
        active = self.targets.active
        d.mocap_pos[:, 0] = tp[:, 0]
        d.mocap_pos[:, 1] = tp[:, 1]
        d.mocap_pos[:, 2] = np.where(active, 0.2, -10.0)
        for _ in range(max(1, round(dt_s / TIMESTEP_S))):
            th = d.qpos[ix + 2]
            d.ctrl[ix] = v * np.cos(th)
            d.ctrl[ix + 1] = v * np.sin(th)
            d.ctrl[ix + 2] = w
            mj.mj_step(self.model, d)
            self.contacts += int(d.ncon > 0)
        th = d.qpos[ix + 2].copy()
        self.xy = np.stack([d.qpos[ix], d.qpos[ix + 1]], axis=1).copy()
        self.heading = (th + np.pi) % (2 * np.pi) - np.pi
        self.v = np.maximum(d.qvel[ix] * np.cos(th) + d.qvel[ix + 1] * np.sin(th), 0.0)
        self.omega = d.qvel[ix + 2].copy()
        # A robot held by a wall (or another robot) the grid test did not see: it counts as a
        # bump and drops its path, as a refused move does in 2D, so that its method plans again.
        moved = np.hypot(*(self.xy - old).T)
        stalled = (v > STALL_SPEED_SHARE * self.limits.max_speed_mps) & (
            moved < STALL_PROGRESS * v * dt_s
        )
        for a in np.flatnonzero(stalled).tolist():
            self.bumps[a] += 1
            self.followers[a] = None
        self.finish_step(old, dt_s)


class PhysicsMission(Mission):
    """A :class:`Mission` whose agents move in MuJoCo (``agents.dynamics`` is set to
    ``unicycle``: its limits and controller drive the bodies).

    ``body_radius_m`` sets the robots' collision sphere (default ``agents.radius_m``, the radius
    the planner inflates obstacles by); the other arguments are :class:`Mission`'s.
    """

    def __init__(
        self, scenario: Scenario, *args: Any, body_radius_m: float | None = None, **kwargs: Any
    ) -> None:
        _mujoco()
        if scenario.agents.dynamics != "unicycle":
            scenario = scenario.replace(agents={"dynamics": "unicycle"})
        self.body_radius_m = scenario.agents.radius_m if body_radius_m is None else body_radius_m
        if not self.body_radius_m > 0:
            raise ConfigError(f"body_radius_m must be positive, got {self.body_radius_m:g}")
        super().__init__(scenario, *args, **kwargs)

    def reset(self, seed: int | None = None) -> list[Any]:
        """As :meth:`Mission.reset`, then the same robots (same start poses and draws of the
        ``dynamics`` stream) are rebuilt in MuJoCo."""
        views = super().reset(seed)
        sc = self.scenario
        a = sc.agents
        self.kin = MujocoKinematics(
            self.map,
            self.targets,
            self.body_radius_m,
            self.planner,
            self.kin.xy.copy(),
            UnicycleLimits.from_spec(a.speed_mps, a.unicycle),
            a.min_separation_m,
            stream(sc.seed, "dynamics"),
            a.localization_sigma_m,
            a.unicycle.odometry_drift,
            a.unicycle.correction_period_s,
        )
        self.radio.agent_xy = self.kin.xy
        return views
