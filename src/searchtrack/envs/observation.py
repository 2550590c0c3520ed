"""What a learning agent sees and what it may choose: observations and goal options.

Everything here is built from what the engine hands a method — the :class:`MissionContext`
before the mission and one agent's :class:`AgentView` each step — never from the engine itself,
so the sealed boundary (SPEC 13) holds for learners as it does for the hand-written methods. The
module imports neither PettingZoo nor Gymnasium: the ``rl-policy`` method uses it too.

**Actions** are goal options. At each decision an agent is offered ``n_slots`` candidate goals,
in fixed slots:

=========================  ===============================================================
slot                       goal
=========================  ===============================================================
0                          stay: stop where it is
1 .. T                     intercept one of its own live tracks (smallest tr Σ first)
T+1 .. T+H                 go to a third-party report hypothesis (highest trust first)
T+H+1 .. T+H+F             go to a frontier cluster's goal cell (nearest by road first)
=========================  ===============================================================

with T = ``max_tracks``, H = ``max_reports``, F = ``max_frontiers``. Slots without a candidate
are masked out (``action_mask`` 0). While an option runs, :class:`OptionController` turns it
into the engine's :class:`Command` s, step by step: a path along the belief-cell road map for
frontier and report goals, and for a track a straight approach (re-aimed every step at the
track's current estimate, stopping ``standoff_m`` short) or a grid path when a wall is in the way.

**Observations** (one dict per agent; :meth:`ObservationBuilder.observe`):

- ``grid`` (3, S, S) float32, S = 2 ``crop_radius_cells`` + 1, an egocentric crop of the belief
  grid centred on the agent's cell (row 0 is the smallest y, as the map):
  channel 0 its own search belief, the probability that a target is in the cell [0, 1]
  (0 off the map and in all-obstacle cells); channel 1 known obstacles, 1 for an all-obstacle
  belief cell or off the map, else 0; channel 2 its own tracks: tr Σ_pos [m²] of each live
  track, clipped to ``trace_clip_m2``, in the cell of the track's mean (0 elsewhere).
- ``state`` (8,) float32: position x/W, y/H (W, H the map's width and height [m]), time t/cap,
  path done (0/1), own live tracks / T, targets it knows cleared / number of targets (0 when
  the count is hidden), share of its belief cells still unknown (|p − 0.5| ≤ u), synced with HQ
  this step (0/1).
- ``candidates`` (n_slots, 10) float32, one row per slot: valid (0/1); kind one-hot (stay,
  track, report, frontier); goal offset dx/L, dy/L from the agent (L the map's larger side
  [m]); distance to it / L (road-map distance for frontiers and reports, straight for tracks);
  a size term (frontier: cells in the cluster / 20; track: log(1 + tr Σ) / 5; report: trust
  weight); whether it is the goal the agent is on now (0/1).
- ``action_mask`` (n_slots,) int8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from searchtrack.methods.base import AgentView, Command, MissionContext, Track
from searchtrack.planning.evaluation import approach_velocity, path_toward
from searchtrack.planning.frontiers import frontier_clusters, frontier_mask
from searchtrack.world.planner import cell_graph_for

STAY, TRACK, REPORT, FRONTIER = 0, 1, 2, 3
#: Length of the state vector.
STATE_DIM = 8
#: Features per candidate slot.
CANDIDATE_DIM = 10
#: Candidate features are clipped to [−1, FEATURE_MAX].
FEATURE_MAX = 100.0
#: Grid channels.
GRID_CHANNELS = 3


class OptionSpec(BaseModel):
    """Sizes of the option set and the observation (typed; unknown keys rejected)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_tracks: int = Field(2, ge=0, le=16)  # T: track slots
    max_reports: int = Field(2, ge=0, le=16)  # H: report-hypothesis slots
    max_frontiers: int = Field(8, ge=1, le=64)  # F: frontier slots
    frontier_extent_m: float = Field(10.0, gt=0.0)  # long frontiers are cut into tiles this big [m]
    crop_radius_cells: int = Field(10, ge=1, le=64)  # grid crop half-width [belief cells]
    trace_clip_m2: float = Field(100.0, gt=0.0)  # track channel clip [m²]
    standoff_m: float = Field(1.0, ge=0.0)  # stop this short of a tracked target [m]

    @property
    def n_slots(self) -> int:
        """Number of action slots."""
        return 1 + self.max_tracks + self.max_reports + self.max_frontiers

    def kind_of(self, slot: int) -> int:
        """The kind (STAY, TRACK, REPORT, FRONTIER) of action ``slot``."""
        if slot == 0:
            return STAY
        if slot <= self.max_tracks:
            return TRACK
        if slot <= self.max_tracks + self.max_reports:
            return REPORT
        return FRONTIER


@dataclass(frozen=True)
class Candidates:
    """The goals offered to one agent at one decision.

    Attributes:
        mask: (n_slots,) bool, which slots hold a goal.
        goal_xy: (n_slots, 2) goal points [m] (the agent's pose for stay and empty slots).
        cell: (n_slots,) belief cell of frontier and report goals (−1 otherwise).
        label: (n_slots,) track label of track slots (−1 otherwise).
        features: (n_slots, CANDIDATE_DIM) float32, as in the module docstring.
        pred: road-map predecessors from the agent's cell (for paths to ``cell`` goals).
    """

    mask: np.ndarray
    goal_xy: np.ndarray
    cell: np.ndarray
    label: np.ndarray
    features: np.ndarray
    pred: np.ndarray


def _entropy(p: np.ndarray) -> np.ndarray:
    """Binary entropy of each probability [nats]."""
    q = np.clip(p, 1e-9, 1.0 - 1e-9)
    return -(q * np.log(q) + (1.0 - q) * np.log1p(-q))


def belief_entropy(p: np.ndarray) -> float:
    """Total entropy of a search belief ``p`` (n_cells,) [nats] (the information reward)."""
    return float(_entropy(p).sum())


class ObservationBuilder:
    """Observations and candidate goals of one agent, from its :class:`AgentView` alone.

    Args:
        ctx: what the team knows before the mission.
        spec: option-set and observation sizes.
    """

    def __init__(self, ctx: MissionContext, spec: OptionSpec) -> None:
        self.ctx = ctx
        self.spec = spec
        geo = ctx.geometry
        self.graph = cell_graph_for(ctx.planner, geo)
        w_m, h_m = ctx.map.size_m
        self.size_m = np.array([w_m, h_m])
        self.origin_m = np.array(ctx.map.origin_m, dtype=float)
        self.scale_m = float(max(w_m, h_m))
        r = spec.crop_radius_cells
        rows, cols = geo.shape
        # Padded belief-grid layouts: the crop is then one slice, wherever the agent is.
        obstacle = np.ones((rows + 2 * r, cols + 2 * r), dtype=np.float32)
        obstacle[r : r + rows, r : r + cols] = geo.cell_index < 0
        self._obstacle = obstacle
        self._flat = geo.cell_flat  # belief index -> flat index of the (rows, cols) grid
        self._cells_rc = geo.cell_rc
        self.n_targets = ctx.n_targets

    # ------------------------------------------------------------------ candidates
    def candidates(
        self, view: AgentView, current: tuple[int, int] | None = None, p: np.ndarray | None = None
    ) -> Candidates:
        """The goals offered to the agent now; ``current`` is the (kind, key) of the goal it
        is on (key: cell for frontier/report goals, label for tracks), flagged in features;
        ``p`` its search belief now if already read (``view.belief.search()``)."""
        spec, ctx, geo = self.spec, self.ctx, self.ctx.geometry
        k = spec.n_slots
        pose = np.asarray(view.pose, dtype=float)
        mask = np.zeros(k, dtype=bool)
        goal_xy = np.repeat(pose[None], k, axis=0)
        cell = np.full(k, -1, dtype=np.int64)
        label = np.full(k, -1, dtype=np.int64)
        feat = np.zeros((k, CANDIDATE_DIM), dtype=np.float32)
        dist_road = np.zeros(k)
        size = np.zeros(k)
        start = int(geo.nearest_index(pose[None])[0])
        belief = view.belief
        hyp = belief.hypotheses()
        hcell = geo.nearest_index(hyp.mean) if len(hyp) and spec.max_reports else None
        p = belief.search() if p is None else p
        clusters = frontier_clusters(
            frontier_mask(p, geo.neighbours, ctx.belief.unknown_threshold),
            geo,
            spec.frontier_extent_m,
        )
        goals = np.array([c.goal for c in clusters], dtype=np.int64)
        # One road-map search from the agent, stopped once every cell it will be asked about
        # (report and frontier goals) is settled: their distances and paths are final.
        wanted = goals if hcell is None else np.concatenate([goals, hcell])
        dist, pred = self.graph.distances(
            np.array([start]), np.inf, predecessors=True, targets=np.unique(wanted)
        )
        mask[0] = True  # stay is always offered
        # Tracks: own live ones of targets not known cleared, closest to clearing first.
        cleared = belief.cleared
        tracks: list[Track] = [tr for tr in belief.tracks() if tr.label not in cleared]
        tracks.sort(key=lambda tr: (tr.trace, tr.label))
        for j, tr in enumerate(tracks[: spec.max_tracks]):
            s = 1 + j
            mask[s] = True
            goal_xy[s] = tr.position
            label[s] = tr.label
            dist_road[s] = float(np.hypot(*(tr.position - pose)))
            size[s] = np.log1p(tr.trace) / 5.0
        # Report hypotheses as last received, most trusted first, where the road map reaches.
        if hcell is not None:
            ok = np.isfinite(dist[hcell])
            trusted = [i for i in np.argsort(-hyp.weight, kind="stable") if ok[i]]
            for j, i in enumerate(trusted[: spec.max_reports]):
                s = 1 + spec.max_tracks + j
                mask[s] = True
                cell[s] = hcell[i]
                goal_xy[s] = geo.cell_xy[hcell[i]]
                dist_road[s] = dist[hcell[i]]
                size[s] = hyp.weight[i]
        # Frontier clusters of its own belief, nearest by road first.
        if goals.size:
            sizes = np.array([c.size for c in clusters], dtype=float)
            d = dist[goals]
            keep = np.isfinite(d) & (goals != start)
            goals, sizes, d = goals[keep], sizes[keep], d[keep]
            order = np.lexsort((goals, d))[: spec.max_frontiers]
            for j, i in enumerate(order):
                s = 1 + spec.max_tracks + spec.max_reports + j
                mask[s] = True
                cell[s] = goals[i]
                goal_xy[s] = geo.cell_xy[goals[i]]
                dist_road[s] = d[i]
                size[s] = sizes[i] / 20.0
        kinds = np.array([spec.kind_of(s) for s in range(k)])
        feat[:, 0] = mask
        feat[np.arange(k), 1 + kinds] = 1.0
        rel = (goal_xy - pose) / self.scale_m
        feat[:, 5:7] = rel
        feat[:, 7] = dist_road / self.scale_m
        feat[:, 8] = size
        if current is not None:
            ck, key = current
            on = (kinds == ck) & (
                ((label == key) & (ck == TRACK)) | ((cell == key) & (ck != TRACK))
            )
            if ck == STAY:
                on = kinds == STAY
            feat[:, 9] = on
        feat[~mask, 1:] = 0.0
        np.clip(feat, -1.0, FEATURE_MAX, out=feat)
        return Candidates(mask, goal_xy, cell, label, feat, pred)

    # ------------------------------------------------------------------ observation
    def observe(
        self, view: AgentView, cand: Candidates, p: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The observation dict of the agent (see the module docstring for units)."""
        spec, ctx = self.spec, self.ctx
        r = spec.crop_radius_cells
        rows, cols = ctx.geometry.shape
        p = view.belief.search() if p is None else p
        belief = np.zeros((rows + 2 * r) * (cols + 2 * r), dtype=np.float32)
        rc = self._cells_rc
        belief_grid = belief.reshape(rows + 2 * r, cols + 2 * r)
        belief_grid[rc[:, 0] + r, rc[:, 1] + r] = p
        tracks = np.zeros_like(belief_grid)
        for tr in view.belief.tracks():
            c = ctx.geometry.nearest_index(tr.position[None])[0]
            tracks[rc[c, 0] + r, rc[c, 1] + r] += min(tr.trace, spec.trace_clip_m2)
        np.minimum(tracks, spec.trace_clip_m2, out=tracks)
        me = int(ctx.geometry.nearest_index(np.asarray(view.pose)[None])[0])
        r0, c0 = int(rc[me, 0]), int(rc[me, 1])  # padded crop [r0, r0 + 2r] spans it
        sl = (slice(r0, r0 + 2 * r + 1), slice(c0, c0 + 2 * r + 1))
        grid = np.stack([belief_grid[sl], self._obstacle[sl], tracks[sl]])
        u = ctx.belief.unknown_threshold
        cap = ctx.cap_s if ctx.cap_s is not None else 36_000.0
        n_tr = view.belief.track_count()
        # Targets only: a false positive's track (a negative label) can reach the clear
        # threshold too. A hidden count gives 0.
        n_clr = sum(1 for k in view.belief.cleared if k >= 0)
        known = n_clr / self.n_targets if self.n_targets else 0.0
        xy = (np.asarray(view.pose) - self.origin_m) / self.size_m
        state = np.array(
            [
                np.clip(xy[0], 0.0, 1.0),
                np.clip(xy[1], 0.0, 1.0),
                min(view.t / cap, 1.0),
                float(view.path_done),
                min(n_tr / max(spec.max_tracks, 1), 1.0),
                min(known, 1.0),
                float(np.mean(np.abs(p - 0.5) <= u)),
                float(view.synced),
            ],
            dtype=np.float32,
        )
        return {
            "grid": grid.astype(np.float32, copy=False),
            "state": state,
            "candidates": cand.features,
            "action_mask": cand.mask.astype(np.int8),
        }


class OptionController:
    """Runs one agent's chosen option, step by step, from its own view.

    :meth:`start` takes the slot chosen from :class:`Candidates` and returns the first command;
    :meth:`command` gives each later step's (None: keep following the path).
    """

    def __init__(self, ctx: MissionContext, spec: OptionSpec, builder: ObservationBuilder) -> None:
        self.ctx = ctx
        self.spec = spec
        self.builder = builder
        self.kind = STAY
        self.key = -1  # cell (frontier, report) or label (track)
        self.next_replan = 0.0

    @property
    def current(self) -> tuple[int, int]:
        """(kind, key) of the option being run."""
        return (self.kind, self.key)

    def start(self, view: AgentView, cand: Candidates, slot: int) -> Command | None:
        """Begin option ``slot`` (it must be offered: ``cand.mask[slot]``)."""
        kind = self.spec.kind_of(slot)
        if kind == STAY:
            self.kind, self.key = STAY, -1
            return Command(stop=True)
        if kind == TRACK:
            self.kind, self.key = TRACK, int(cand.label[slot])
            self.next_replan = view.t
            return self.command(view)
        goal = int(cand.cell[slot])
        if (kind, goal) == self.current and not view.path_done:
            return None  # the same goal again: keep following the path already given
        self.kind, self.key = kind, goal
        return Command(path=self.builder.graph.path(np.asarray(view.pose), cand.pred, goal))

    def command(self, view: AgentView) -> Command | None:
        """This step's command for the running option."""
        if self.kind != TRACK:
            return None
        ctx = self.ctx
        pose = np.asarray(view.pose, dtype=float)
        track = next((tr for tr in view.belief.tracks() if tr.label == self.key), None)
        if track is None or track.label in view.belief.cleared:
            self.kind, self.key = STAY, -1  # cleared or lost: wait for the next decision
            return Command(stop=True)
        v = approach_velocity(
            ctx.planner, pose, track.position, self.spec.standoff_m, ctx.team.speed_mps, ctx.dt_s
        )
        if v is not None:
            return Command(velocity=v)
        if view.path_done or view.t >= self.next_replan:
            self.next_replan = view.t + ctx.replan_period_s
            path = path_toward(ctx.planner, pose, track.position)
            if len(path):
                return Command(path=path)
        return None
