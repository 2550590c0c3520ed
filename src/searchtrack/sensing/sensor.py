"""The agents' sensor: detection, false positives and location measurement (SPEC 5).

A target inside an agent's range and line of sight is detected with probability 1 − α_a. A false
positive appears with probability β per agent and step at a random visible belief cell and carries
no identity. A detection returns z = x + w + e with w ~ N(0, σ(d)² I), σ(d) = σ_o,a · max(d, 0.5 m)
/ 1 m (noise grows linearly with distance, like a camera's range estimate), and e the agent's
current localisation error. True detections carry the target's identity (label).

The engine calls :meth:`Sensor.sense` with ground truth; what comes out (:class:`Readings`) is all
an agent ever learns about the targets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from searchtrack.registry import Registry
from searchtrack.world.grid import OccupancyMap
from searchtrack.world.visibility import BeliefGeometry, segments_clear

#: Distance below which the measurement noise stops shrinking [m].
MIN_NOISE_DISTANCE_M = 0.5


def measurement_std(
    noise_at_1m_m: np.ndarray | float, distance_m: np.ndarray | float
) -> np.ndarray:
    """σ(d) = σ_o · max(d, 0.5 m) / 1 m [m]."""
    return np.asarray(noise_at_1m_m) * np.maximum(distance_m, MIN_NOISE_DISTANCE_M)


@dataclass(frozen=True)
class TeamParams:
    """The team's heterogeneous parameters (known to the team: its own calibration)."""

    range_m: np.ndarray  # (n,) sensor range vr_a [m]
    miss_prob: np.ndarray  # (n,) α_a
    noise_at_1m_m: np.ndarray  # (n,) σ_o,a [m]
    false_positive_prob: float  # β
    localization_sigma_m: float  # pose noise std [m]
    speed_mps: float  # s_a [m/s]

    @property
    def n(self) -> int:
        """Team size."""
        return len(self.range_m)

    def measurement_var(self, agents: np.ndarray, distance_m: np.ndarray) -> np.ndarray:
        """Per-axis variance of a measurement taken by ``agents`` at ``distance_m`` [m²]."""
        sd = measurement_std(self.noise_at_1m_m[agents], distance_m)
        return sd**2 + self.localization_sigma_m**2


@dataclass
class Readings:
    """Everything the team's sensors produced in one step.

    Attributes:
        pose: (n, 2) estimated agent positions (true position + localisation noise) [m].
        view_agent, view_cell: belief cells in view, flattened over agents (agent index, cell).
        det_agent, det_label, det_z, det_var: detections (label −1: no identity, i.e. a false
            positive), measured positions [m] and the per-axis variance the sensor reports [m²].
    """

    pose: np.ndarray
    view_agent: np.ndarray
    view_cell: np.ndarray
    det_agent: np.ndarray
    det_label: np.ndarray
    det_z: np.ndarray
    det_var: np.ndarray


class Sensor:
    """Batched sensing for the whole team.

    Args:
        grid_map: the map (raw obstacles block line of sight when ``occlusion``).
        geometry: belief grid and footprints.
        params: team parameters.
        occlusion: obstacles block sight.
    """

    def __init__(
        self, grid_map: OccupancyMap, geometry: BeliefGeometry, params: TeamParams, occlusion: bool
    ) -> None:
        self.map = grid_map
        self.geometry = geometry
        self.params = params
        self.occlusion = occlusion and bool(grid_map.occupied.any())
        # Per agent and belief cell, how many footprint entries (sorted by distance) lie within
        # the agent's range: the agent's view from that cell is the footprint's first entries.
        self._cut = geometry.range_cuts(params.range_m)

    def view(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Belief cells in view of each agent at estimated ``pose`` (n, 2): (agent, cell) arrays.

        The view is the precomputed footprint of the belief cell the agent stands in, cut at the
        agent's range (distances measured from that cell's representative point): sensing
        resolves space no finer than the belief grid it feeds.
        """
        geo = self.geometry
        home = np.asarray(geo.nearest_index(pose), dtype=np.int64)
        return _view_cells(home, geo.fp_ptr, geo.fp_cells, self._cut)

    def sense(
        self,
        agent_xy: np.ndarray,
        target_xy: np.ndarray,
        target_active: np.ndarray,
        rng: np.random.Generator,
        loc_err: np.ndarray | None = None,
    ) -> Readings:
        """One step of sensing from the true agent and target positions.

        ``loc_err`` (n, 2) is the agents' localisation error [m] when the dynamics model keeps
        one (odometry drift); by default each step draws a fresh N(0, σ_loc²) error.
        """
        p = self.params
        n = len(agent_xy)
        if loc_err is None:
            loc_err = rng.normal(0.0, p.localization_sigma_m, size=(n, 2))
        else:
            loc_err = np.asarray(loc_err, dtype=float)
        pose = agent_xy + loc_err
        view_agent, view_cell = self.view(pose)

        # True detections: in range, in sight, not missed.
        diff = target_xy[None, :, :] - agent_xy[:, None, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        cand = (dist <= p.range_m[:, None]) & target_active[None, :]
        ai, ti = np.nonzero(cand)
        if ai.size and self.occlusion:
            clear = segments_clear(self.map, self.map.occupied, agent_xy[ai], target_xy[ti])
            ai, ti = ai[clear], ti[clear]
        hit = rng.random(ai.size) >= p.miss_prob[ai]
        ai, ti = ai[hit], ti[hit]
        d = dist[ai, ti]
        z = (
            target_xy[ti]
            + rng.normal(size=(ai.size, 2)) * measurement_std(p.noise_at_1m_m[ai], d)[:, None]
        )
        z += loc_err[ai]
        labels = ti.astype(np.int64)

        # False positives at a random visible cell.
        if p.false_positive_prob > 0:
            fp = np.flatnonzero(rng.random(n) < p.false_positive_prob)
            fz = []
            fa = []
            for a in fp:
                cells = view_cell[view_agent == a]
                if cells.size == 0:
                    continue
                c = cells[rng.integers(cells.size)]
                jitter = (rng.random(2) - 0.5) * self.geometry.resolution_m * 0.5
                fz.append(self.geometry.cell_xy[c] + jitter)
                fa.append(a)
            if fa:
                ai = np.concatenate([ai, np.array(fa, dtype=np.int64)])
                z = np.vstack([z, np.array(fz)])
                labels = np.concatenate([labels, np.full(len(fa), -1, dtype=np.int64)])
        # The sensor reports each measurement's covariance R(d) with the detection, as a camera
        # detector's range-dependent uncertainty model does. It uses the range to the object:
        # re-deriving d from the noisy position would make a measurement that happens to land
        # near the agent look precise, and clear targets from afar by luck. False positives
        # come with the covariance of their apparent range.
        fake = labels < 0
        d_all = (
            np.concatenate([d, np.hypot(*(z[len(d) :] - pose[ai[len(d) :]]).T)])
            if fake.any()
            else d
        )
        var = p.measurement_var(ai, d_all)
        return Readings(pose, view_agent, view_cell, ai, labels, z, var)


def within_fov(
    readings: Readings,
    geometry: BeliefGeometry,
    agent_xy: np.ndarray,
    heading: np.ndarray,
    target_xy: np.ndarray,
    fov_deg: float,
) -> Readings:
    """``readings`` cut to a forward field of view of ``fov_deg`` centred on each heading.

    Belief cells stay in view when the bearing of their centre from the agent's *estimated*
    pose lies within ±fov/2 of its heading (the belief update uses what the agent believes);
    a true detection stays when the target's bearing from the *true* pose does, a false
    positive when its apparent position's bearing from the estimated pose does. Headings are
    taken as known [rad]. The readings are drawn first and cut after, so a narrower view never
    shifts the sensing stream.
    """
    if fov_deg >= 360.0:
        return readings
    half = np.radians(fov_deg) / 2.0

    def inside(dx: np.ndarray, dy: np.ndarray, th: np.ndarray) -> np.ndarray:
        rel = np.arctan2(dy, dx) - th
        return np.abs((rel + np.pi) % (2.0 * np.pi) - np.pi) <= half

    pose = readings.pose
    va, vc = readings.view_agent, readings.view_cell
    cxy = geometry.cell_xy[vc]
    keep_v = inside(cxy[:, 0] - pose[va, 0], cxy[:, 1] - pose[va, 1], heading[va])
    da, lab = readings.det_agent, readings.det_label
    true = lab >= 0
    seen = np.where(true[:, None], target_xy[np.maximum(lab, 0)], readings.det_z)
    origin = np.where(true[:, None], agent_xy[da], pose[da])
    keep_d = inside(seen[:, 0] - origin[:, 0], seen[:, 1] - origin[:, 1], heading[da])
    return Readings(
        pose, va[keep_v], vc[keep_v], da[keep_d], lab[keep_d], readings.det_z[keep_d],
        readings.det_var[keep_d],
    )  # fmt: skip


#: A sensor-model factory: (map, belief geometry, team parameters, occlusion) -> a sensor with
#: :meth:`Sensor.sense` and :meth:`Sensor.view`.
SensorFactory = Callable[[OccupancyMap, BeliefGeometry, TeamParams, bool], Sensor]

#: ``camera`` is the model above (noise growing linearly with distance, SPEC 5).
SENSORS: Registry[SensorFactory] = Registry("sensor model", {"camera": Sensor})
#: Decorator adding a sensor-model factory under a name (``sensor.model``).
register_sensor = SENSORS.register
#: Registered sensor models.
sensor_names = SENSORS.names


def make_sensor(
    name: str, grid_map: OccupancyMap, geometry: BeliefGeometry, params: TeamParams, occlusion: bool
) -> Sensor:
    """Build sensor model ``name`` (an unknown name is a :class:`ConfigError`)."""
    return SENSORS.get(name)(grid_map, geometry, params, occlusion)


@njit(cache=True)
def _view_cells(
    home: np.ndarray, fp_ptr: np.ndarray, fp_cells: np.ndarray, cut: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(agent, cell) pairs of every agent's view: the first ``cut[a, home[a]]`` footprint
    entries of the belief cell ``home[a]`` it stands in, agent by agent."""
    n = home.size
    total = 0
    for a in range(n):
        total += cut[a, home[a]]
    agents = np.empty(total, dtype=np.int64)
    cells = np.empty(total, dtype=fp_cells.dtype)
    k = 0
    for a in range(n):
        lo = fp_ptr[home[a]]
        for j in range(cut[a, home[a]]):
            agents[k] = a
            cells[k] = fp_cells[lo + j]
            k += 1
    return agents, cells
