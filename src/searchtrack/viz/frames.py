"""Frames of a recorded mission drawn with matplotlib (for videos; the look is
:mod:`searchtrack.viz.style`'s).

:class:`FrameRenderer` lays out one figure (the map with the belief, a legend and a belief
colour bar beside it) and, for each time asked, moves its artists to that moment of the replay
and returns the frame as an RGB array. :meth:`FrameRenderer.pixel_of` says where a world point
lands in the frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from searchtrack.replay.format import Replay
from searchtrack.viz import style

#: Frame size [pixels] (even, as H.264 needs).
FRAME_W, FRAME_H = 1040, 800
_DPI = 100


def legend_handles() -> list[Any]:
    """Proxy artists for :data:`style.LEGEND`, in its order (shared with the still picture)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Ellipse, Patch

    a0 = style.agent_colour(0)
    by_kind: dict[str, Any] = {
        "agent": Line2D([], [], ls="none", marker="o", ms=9, mfc=a0, mec="white", mew=1.0),
        "footprint": Patch(facecolor=a0, alpha=0.25, edgecolor=a0),
        "path": Line2D([], [], color=a0, lw=1.5),
        "target": Line2D([], [], ls="none", marker="D", ms=7, mfc=style.TARGET_COLOUR,
                         mec="white", mew=0.8),
        "cleared": Line2D([], [], ls="none", marker="*", ms=13, mfc=style.CLEARED_COLOUR,
                          mec="white", mew=0.6),
        "track": Ellipse((0, 0), 1, 0.6, fill=False, edgecolor=a0, lw=1.5),
        "hq-track": Ellipse((0, 0), 1, 0.6, fill=False, edgecolor=style.HQ_TRACK_COLOUR, lw=1.2,
                             ls="--"),
        "report": Line2D([], [], ls="none", marker="x", ms=7, mew=1.8,
                         color=style.REPORT_COLOUR),
        "lost-report": Line2D([], [], ls="none", marker="x", ms=6, mew=1.0,
                              color=style.LOST_REPORT_COLOUR, alpha=0.6),
        "assignment": Line2D([], [], color=a0, lw=1.2, ls=(0, (4, 3))),
    }  # fmt: skip
    handles = []
    for label, kind in style.LEGEND:
        h = by_kind[kind]
        h.set_label(label)
        handles.append(h)
    return handles


class _EllipseHandler:
    """Legend handler that draws an Ellipse proxy as an ellipse."""

    def legend_artist(self, legend: Any, orig: Any, fontsize: float, box: Any) -> Any:
        from matplotlib.patches import Ellipse

        x0, y0 = box.xdescent, box.ydescent
        w, h = box.width, box.height
        e = Ellipse(
            (x0 + w / 2, y0 + h / 2), w * 0.8, h * 0.9, fill=False,
            edgecolor=orig.get_edgecolor(), lw=orig.get_linewidth(), ls=orig.get_linestyle(),
            transform=box.get_transform(),
        )  # fmt: skip
        box.add_artist(e)
        return e


def add_legend(fig: Any, ax: Any, **kwargs: Any) -> None:
    """Draw the shared legend (and a belief colour bar) on ``fig`` beside ``ax``."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.patches import Ellipse

    handles = legend_handles()
    kwargs = {"loc": "upper left", "fontsize": 9, "framealpha": 0.95, **kwargs}
    fig.legend(handles=handles, handler_map={Ellipse: _EllipseHandler()}, **kwargs)
    cax = fig.add_axes((0.77, 0.10, 0.025, 0.30))
    sm = ScalarMappable(norm=Normalize(0.0, 1.0), cmap=style.belief_colormap())
    cb = fig.colorbar(sm, cax=cax)
    cb.set_ticks([0.1, 0.5, 0.9])
    cb.set_ticklabels(["0.1 seen empty", "0.5 unknown", "0.9 target likely"])
    cb.ax.tick_params(labelsize=8)
    cax.set_title("search belief p", fontsize=9, loc="left")


class FrameRenderer:
    """Draws moments of ``replay`` into frames of :data:`FRAME_W` × :data:`FRAME_H` pixels."""

    def __init__(self, replay: Replay) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.collections import LineCollection, PolyCollection

        self.replay = rp = replay
        meta = rp.meta
        self.n = int(meta["n_agents"])
        self.colours = [style.agent_colour(a) for a in range(self.n)]
        mp = meta["map"]
        self.occupied = rp["map/occupied"]
        self.origin = (float(mp["origin_m"][0]), float(mp["origin_m"][1]))
        self.res = float(mp["resolution_m"])
        h, w = self.occupied.shape
        x0, y0 = self.origin
        self.extent = (x0, x0 + w * self.res, y0, y0 + h * self.res)
        bm = meta["belief"]
        bh, bw = rp["belief/cells"].shape
        bres = float(bm["resolution_m"])
        self.belief_extent = (x0, x0 + bw * bres, y0, y0 + bh * bres)
        self.range_m = rp["agents/range_m"]
        self.occlusion = bool(meta["occlusion"])

        self.fig = fig = plt.figure(figsize=(FRAME_W / _DPI, FRAME_H / _DPI), dpi=_DPI)
        side = 0.90 * FRAME_H / FRAME_W
        self.ax = ax = fig.add_axes((0.06, 0.06, side, 0.88))
        ax.set_facecolor(style.OBSTACLE_COLOUR)
        ax.set_xlim(self.extent[0], self.extent[1])
        ax.set_ylim(self.extent[2], self.extent[3])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]", fontsize=9)
        ax.set_ylabel("y [m]", fontsize=9)
        ax.tick_params(labelsize=8)
        self.belief_im = ax.imshow(
            np.zeros((bh, bw, 3), dtype=np.uint8), origin="lower", extent=self.belief_extent,
            interpolation="nearest", zorder=1,
        )  # fmt: skip
        ax.imshow(
            style.obstacle_rgba(self.occupied), origin="lower", extent=self.extent,
            interpolation="nearest", zorder=2,
        )  # fmt: skip
        self.footprints = PolyCollection(
            [], facecolors=[c + "40" for c in self.colours], edgecolors=self.colours,
            linewidths=0.6, zorder=3,
        )  # fmt: skip
        ax.add_collection(self.footprints)
        self.paths = LineCollection([], colors=self.colours, linewidths=1.4, zorder=4)
        ax.add_collection(self.paths)
        self.assign = LineCollection([], colors=self.colours, linewidths=1.2,
                                     linestyles=(0, (4, 3)), zorder=4)  # fmt: skip
        ax.add_collection(self.assign)
        self.reports = ax.scatter([], [], marker="x", s=40, linewidths=1.8,
                                  c=style.REPORT_COLOUR, zorder=5)  # fmt: skip
        self.lost_reports = ax.scatter([], [], marker="x", s=30, linewidths=1.0,
                                       c=style.LOST_REPORT_COLOUR, alpha=0.6, zorder=5)  # fmt: skip
        self.targets = ax.scatter([], [], marker="D", s=42, c=style.TARGET_COLOUR,
                                  edgecolors="white", linewidths=0.8, zorder=7)  # fmt: skip
        self.cleared = ax.scatter([], [], marker="*", s=170, c=style.CLEARED_COLOUR,
                                  edgecolors="white", linewidths=0.6, zorder=7)  # fmt: skip
        self.track_means = ax.scatter([], [], marker="+", s=40, linewidths=1.2, zorder=6)
        self.agents = ax.scatter(
            np.zeros(self.n), np.zeros(self.n), s=90, c=self.colours, edgecolors="white",
            linewidths=1.0, zorder=8,
        )  # fmt: skip
        self._ellipses: Any = None
        m = meta["metrics"]
        ax.set_title(
            f"{meta['method']} on {meta['env']}: {self.n} agents, {meta['n_targets']} targets, "
            f"seed {meta['seed']}; mission {m.get('mission_time_s', float('nan')):.1f} s",
            fontsize=10,
        )
        self.clock = ax.text(
            0.015, 0.985, "", transform=ax.transAxes, va="top", ha="left", fontsize=11,
            family="monospace", color="black", zorder=9,
            bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "none", "alpha": 0.85},
        )  # fmt: skip
        add_legend(fig, ax, bbox_to_anchor=(0.06 + side + 0.01, 0.94))
        self._belief_cache: dict[int, np.ndarray] = {}
        self._clear_xy = rp.cleared_xy()

    # ------------------------------------------------------------------ one moment
    def draw(self, t: float) -> np.ndarray:
        """The frame at time ``t`` [s] as an (H, W, 3) uint8 array."""
        from matplotlib.collections import EllipseCollection

        rp = self.replay
        i = rp.step_at(t)
        now = float(rp.t[i])
        b = rp.belief_frame_at(now)
        if b not in self._belief_cache:
            self._belief_cache = {b: style.belief_rgb(rp.belief_at(now))}
        self.belief_im.set_data(self._belief_cache[b])

        axy = rp.agent_xy[i]
        self.agents.set_offsets(axy)
        self.footprints.set_verts([
            style.footprint_polygon(self.occupied, self.origin, self.res, axy[a],
                                    float(self.range_m[a]), self.occlusion)
            for a in range(self.n)
        ])  # fmt: skip
        dt = float(rp.meta["dt_s"])
        j0 = max(0, i - round(style.PATH_TAIL_S / dt))
        self.paths.set_segments([rp.agent_xy[j0 : i + 1, a] for a in range(self.n)])

        txy = rp.target_xy[i]
        live = np.isfinite(txy[:, 0])
        self.targets.set_offsets(txy[live] if live.any() else np.zeros((0, 2)))
        done = rp["targets/clear_s"] <= now + 1e-9
        self.cleared.set_offsets(self._clear_xy[done] if done.any() else np.zeros((0, 2)))

        rt, lost = rp["reports/t"], rp["reports/lost"]
        show = (rt <= now + 1e-9) & (rt > now - style.REPORT_SHOW_S)
        rxy = np.column_stack([rp["reports/x"], rp["reports/y"]])
        self.reports.set_offsets(rxy[show & ~lost] if (show & ~lost).any() else np.zeros((0, 2)))
        self.lost_reports.set_offsets(rxy[show & lost] if (show & lost).any() else np.zeros((0, 2)))

        self.assign.set_segments(self._assignment_segments(now, axy))
        self._draw_tracks(i, EllipseCollection)

        cleared = int(rp["steps/cleared"][i])
        self.clock.set_text(f"t = {now:6.1f} s   cleared {cleared}/{rp.meta['n_targets']}")
        self.fig.canvas.draw()
        buf = np.asarray(self.fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
        return np.ascontiguousarray(buf[..., :3])

    def _assignment_segments(self, now: float, axy: np.ndarray) -> list[np.ndarray]:
        """Per agent, a segment to its latest delivered assignment (empty if none in 30 s)."""
        rp = self.replay
        at, ag, ok = rp["assignments/t"], rp["assignments/agent"], rp["assignments/delivered"]
        gx, gy = rp["assignments/x"], rp["assignments/y"]
        recent = ok & (at <= now + 1e-9) & (at > now - style.PATH_TAIL_S)
        segs = []
        for a in range(self.n):
            sel = (recent & (ag == a)).nonzero()[0]
            if sel.size:
                k = sel[-1]
                segs.append(np.array([axy[a], [gx[k], gy[k]]]))
            else:
                segs.append(np.zeros((0, 2)))
        return segs

    def _draw_tracks(self, i: int, ellipse_collection: Any) -> None:
        rp, ax = self.replay, self.ax
        rows = rp.track_rows(i)
        if self._ellipses is not None:
            self._ellipses.remove()
            self._ellipses = None
        owner = rp["tracks/owner"][rows]
        if owner.size == 0:
            self.track_means.set_offsets(np.zeros((0, 2)))
            return
        xy = np.column_stack([rp["tracks/x"][rows], rp["tracks/y"][rows]])
        width, height, angle = style.ellipse_2sigma(
            rp["tracks/pxx"][rows], rp["tracks/pxy"][rows], rp["tracks/pyy"][rows]
        )
        colours = [style.HQ_TRACK_COLOUR if o < 0 else self.colours[o] for o in owner.tolist()]
        self._ellipses = ellipse_collection(
            width, height, angle, units="xy", offsets=xy,
            offset_transform=ax.transData, facecolors="none", edgecolors=colours,
            linewidths=[1.0 if o < 0 else 1.4 for o in owner.tolist()],
            linestyles=["--" if o < 0 else "-" for o in owner.tolist()], zorder=6,
        )  # fmt: skip
        ax.add_collection(self._ellipses)
        self.track_means.set_offsets(xy)
        self.track_means.set_color(colours)

    def pixel_of(self, xy: np.ndarray) -> np.ndarray:
        """(…, 2) frame pixel (column, row; row 0 at the top) of world points ``xy`` [m]."""
        self.fig.canvas.draw()
        disp = self.ax.transData.transform(np.asarray(xy, dtype=float).reshape(-1, 2))
        h = self.fig.canvas.get_width_height()[1]
        out = np.column_stack([disp[:, 0], h - disp[:, 1]])
        return out.reshape(np.shape(xy))

    def close(self) -> None:
        """Free the figure."""
        import matplotlib.pyplot as plt

        plt.close(self.fig)
