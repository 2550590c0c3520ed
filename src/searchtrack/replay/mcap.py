"""Export a replay to MCAP with Foxglove message schemas (the optional ``mcap`` extra).

Why MCAP: it is an open, versioned container with a published specification, the default bag
format of ROS 2 (rosbag2), and what Foxglove opens natively; a file written today stays
readable. (Rerun's ``.rrd`` needs a viewer of the SDK's own version.)

Topics, in the world frame ``map`` (x, y in metres, z up; time = simulated time from 0):

- ``/map`` — :class:`Grid` once: field ``occupied`` (uint8, 1 = obstacle).
- ``/belief`` — :class:`Grid` every belief frame: field ``p`` (uint8, round(255 p), 0 off
  free cells) and ``red``/``green``/``blue``/``alpha`` on the viewers' colour scale.
- ``/scene`` — :class:`SceneUpdate` every exported step: entities ``agent-<a>`` (a sphere in
  the agent's colour, its sensor footprint as a line loop, its latest assignment as a line),
  ``target-<k>`` (red cube; gone once cleared), ``track-<owner>-<label>`` (the 2σ ellipse as a
  line loop; owner ``hq`` for HQ's fused tracks) and ``reports`` (grey spheres for 10 s).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from searchtrack.errors import ConfigError
from searchtrack.files import check_output_file
from searchtrack.replay.format import Replay
from searchtrack.viz import style

#: Default rate of the exported scene [Hz].
DEFAULT_HZ = 5.0


def mcap_path(path: str | Path, flag: str = "--mcap") -> Path:
    """The MCAP file ``path``, checked before any work (``.mcap``)."""
    return check_output_file(path, flag, (".mcap",), "mission.mcap")


def _foxglove() -> Any:
    try:
        import foxglove
    except ImportError:
        raise ConfigError(
            "MCAP export needs the 'mcap' extra: pip install -e '.[mcap]' (foxglove-sdk)"
        ) from None
    return foxglove


def write_mcap(replay: Replay, path: str | Path, hz: float = DEFAULT_HZ) -> Path:
    """Write ``replay`` to ``path`` as MCAP (topics in the module docstring); returns the path.

    Raises:
        ConfigError: the extra is not installed, a refused path, or a non-positive rate.
    """
    fg = _foxglove()
    from foxglove.channels import GridChannel, SceneUpdateChannel

    if not hz > 0:
        raise ConfigError(f"MCAP scene rate must be positive (got {hz:g} Hz)")
    path = mcap_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.part.mcap")
    ctx = fg.Context()
    try:
        with fg.open_mcap(tmp, allow_overwrite=True, context=ctx):
            grids = GridChannel("/map", context=ctx)
            belief = GridChannel("/belief", context=ctx)
            scene = SceneUpdateChannel("/scene", context=ctx)
            _Exporter(replay, hz).write(grids, belief, scene)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


class _Exporter:
    def __init__(self, replay: Replay, hz: float) -> None:
        from foxglove import messages as fm

        self.fm = fm
        self.rp = replay
        meta = replay.meta
        self.n = int(meta["n_agents"])
        mp = meta["map"]
        self.origin = (float(mp["origin_m"][0]), float(mp["origin_m"][1]))
        self.res = float(mp["resolution_m"])
        self.occupied = replay["map/occupied"]
        self.occlusion = bool(meta["occlusion"])
        dt = float(meta["dt_s"])
        self.every = max(1, round(1.0 / (hz * dt)))

    # ------------------------------------------------------------------ helpers
    def _time(self, t: float) -> Any:
        sec = int(np.floor(t))
        return self.fm.Timestamp(sec=sec, nsec=round((t - sec) * 1e9))

    def _colour(self, hex_colour: str, alpha: float = 1.0) -> Any:
        r, g, b = style.hex_rgb(hex_colour)
        return self.fm.Color(r=r / 255, g=g / 255, b=b / 255, a=alpha)

    def _pose(self, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        fm = self.fm
        return fm.Pose(
            position=fm.Vector3(x=x, y=y, z=z), orientation=fm.Quaternion(x=0, y=0, z=0, w=1)
        )

    def _loop(self, pts: np.ndarray, colour: Any, thickness: float = 0.08) -> Any:
        fm = self.fm
        return fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineLoop,
            pose=self._pose(),
            thickness=thickness,
            scale_invariant=False,
            points=[fm.Point3(x=float(x), y=float(y), z=0.05) for x, y in pts],
            color=colour,
        )

    def _grid(self, t: float, data: np.ndarray, fields: list[tuple[str, int]], res: float) -> Any:
        fm = self.fm
        cols = data.shape[1]
        width = data.shape[2] if data.ndim == 3 else 1
        return fm.Grid(
            timestamp=self._time(t),
            frame_id="map",
            pose=self._pose(*self.origin),
            column_count=cols,
            cell_size=fm.Vector2(x=res, y=res),
            row_stride=cols * width,
            cell_stride=width,
            fields=[
                fm.PackedElementField(
                    name=name, offset=off, type=fm.PackedElementFieldNumericType.Uint8
                )
                for name, off in fields
            ],
            data=np.ascontiguousarray(data, dtype=np.uint8).tobytes(),
        )

    # ------------------------------------------------------------------ topics
    def write(self, grids: Any, belief: Any, scene: Any) -> None:
        rp = self.rp
        grids.log(
            self._grid(0.0, self.occupied.astype(np.uint8), [("occupied", 0)], self.res),
            log_time=0,
        )
        cells = rp["belief/cells"]
        bres = float(rp.meta["belief"]["resolution_m"])
        for k, t in enumerate(rp["belief/t"].tolist()):
            p = rp["belief/p"][k]
            rgb = style.belief_rgb(np.where(cells, p / 255.0, np.nan))
            alpha = np.where(cells, 200, 0).astype(np.uint8)
            data = np.dstack([p, rgb, alpha])
            fields = [("p", 0), ("red", 1), ("green", 2), ("blue", 3), ("alpha", 4)]
            belief.log(self._grid(t, data, fields, bres), log_time=round(t * 1e9))
        for i in range(0, len(rp.t), self.every):
            t = float(rp.t[i])
            entities = self._agents(i, t) + self._targets(i, t) + self._tracks(i, t)
            entities += self._reports(t)
            scene.log(self.fm.SceneUpdate(entities=entities), log_time=round(t * 1e9))

    def _entity(self, t: float, ident: str, **prims: Any) -> Any:
        lifetime = self.fm.Duration(sec=0, nsec=int(self.every * self.rp.meta["dt_s"] * 1.5e9))
        return self.fm.SceneEntity(
            timestamp=self._time(t), frame_id="map", id=ident, lifetime=lifetime, **prims
        )

    def _agents(self, i: int, t: float) -> list[Any]:
        fm, rp = self.fm, self.rp
        at, ag, ok = rp["assignments/t"], rp["assignments/agent"], rp["assignments/delivered"]
        recent = ok & (at <= t + 1e-9) & (at > t - style.PATH_TAIL_S)
        out = []
        for a in range(self.n):
            x, y = (float(v) for v in rp.agent_xy[i, a])
            colour = self._colour(style.agent_colour(a))
            fp = style.footprint_polygon(
                self.occupied, self.origin, self.res, rp.agent_xy[i, a],
                float(rp["agents/range_m"][a]), self.occlusion,
            )  # fmt: skip
            lines = [self._loop(fp, self._colour(style.agent_colour(a), 0.8), 0.05)]
            sel = (recent & (ag == a)).nonzero()[0]
            if sel.size:
                k = sel[-1]
                goal = (float(rp["assignments/x"][k]), float(rp["assignments/y"][k]))
                lines.append(
                    fm.LinePrimitive(
                        type=fm.LinePrimitiveLineType.LineStrip, pose=self._pose(),
                        thickness=0.06, scale_invariant=False,
                        points=[fm.Point3(x=x, y=y, z=0.1), fm.Point3(x=goal[0], y=goal[1], z=0.1)],
                        color=self._colour(style.agent_colour(a), 0.6),
                    )
                )  # fmt: skip
            sphere = fm.SpherePrimitive(
                pose=self._pose(x, y, 0.3), size=fm.Vector3(x=0.7, y=0.7, z=0.7), color=colour
            )
            out.append(self._entity(t, f"agent-{a}", spheres=[sphere], lines=lines))
        return out

    def _targets(self, i: int, t: float) -> list[Any]:
        fm = self.fm
        out = []
        for k, (x, y) in enumerate(self.rp.target_xy[i].tolist()):
            if not np.isfinite(x):
                continue
            cube = fm.CubePrimitive(
                pose=self._pose(x, y, 0.25),
                size=fm.Vector3(x=0.5, y=0.5, z=0.5),
                color=self._colour(style.TARGET_COLOUR),
            )
            out.append(self._entity(t, f"target-{k}", cubes=[cube]))
        return out

    def _tracks(self, i: int, t: float) -> list[Any]:
        rp = self.rp
        rows = rp.track_rows(i)
        out = []
        for j in range(rows.start, rows.stop):
            owner, label = int(rp["tracks/owner"][j]), int(rp["tracks/label"][j])
            cov = (rp["tracks/pxx"][j], rp["tracks/pxy"][j], rp["tracks/pyy"][j])
            pts = style.ellipse_outline(*cov) + np.array([rp["tracks/x"][j], rp["tracks/y"][j]])
            colour = style.HQ_TRACK_COLOUR if owner < 0 else style.agent_colour(owner)
            who = "hq" if owner < 0 else str(owner)
            out.append(
                self._entity(
                    t, f"track-{who}-{label}", lines=[self._loop(pts, self._colour(colour))]
                )
            )
        return out

    def _reports(self, t: float) -> list[Any]:
        fm, rp = self.fm, self.rp
        rt = rp["reports/t"]
        show = ((rt <= t + 1e-9) & (rt > t - style.REPORT_SHOW_S)).nonzero()[0]
        if not show.size:
            return []
        spheres = [
            fm.SpherePrimitive(
                pose=self._pose(float(rp["reports/x"][j]), float(rp["reports/y"][j]), 0.2),
                size=fm.Vector3(x=0.4, y=0.4, z=0.4),
                color=self._colour(
                    style.LOST_REPORT_COLOUR if rp["reports/lost"][j] else style.REPORT_COLOUR
                ),
            )
            for j in show.tolist()
        ]
        return [self._entity(t, "reports", spheres=spheres)]
