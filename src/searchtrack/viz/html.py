"""The mission viewer: one self-contained HTML file that plays a replay back in a browser.

:func:`write_html` writes a single ``.html`` file holding the page (template in
``searchtrack/viz/viewer/``: ``viewer.html``, ``viewer.css``, ``viewer.js``, inlined), the
mission's arrays and the shared look of :mod:`searchtrack.viz.style`. It needs no network and
no server: open it from disk. The page draws, at a chosen time, the map, the team's search
belief, the agents with their sensor footprints and recent paths, the targets and cleared
stars, the tracks with their 2σ ellipses, third-party reports and HQ's assignments; it has
play/pause, a time slider, a speed selector, layer toggles, tooltips, the legend, the belief
colour bar and the metrics table.

Data. The large arrays are stored little-endian (positions and covariances as float32, the
belief frames as uint8, times as float64 so that a time equal to a step shows that step),
each zlib-compressed and base64-encoded in one JSON element, ``#searchtrack-data``; the page
inflates them with the browser's ``DecompressionStream("deflate")``. A 300 s mission of 8
agents on city2 gives a file of about 0.3 MB.

Coordinates. The canvas shows exactly the map's extent ``[x0, x0 + W] × [y0, y0 + H]``
(origin ``meta["map"]["origin_m"]``; ``W, H`` the map's columns and rows times its
resolution) at one scale ``s`` [CSS px per m], x to the right and y up: the world point
``(x, y)`` is drawn ``((x - x0) s, (y0 + H - y) s)`` CSS pixels from the top-left corner of
the canvas's bounding box, and ``s = box.width / W``. The view at time ``t`` shows the last
step at or before ``t`` (as :meth:`Replay.step_at`) and the last belief frame at or before
``t``.

JavaScript API, ``window.searchtrack``: ``ready`` (a Promise, resolved once the data is
decoded and drawn), ``seek(t)``, ``time()``, ``worldToCanvas(x, y)`` (→ ``[px, py]`` as
above), ``canvasToWorld(px, py)``, ``play()``, ``pause()``, ``playing()``, ``setSpeed(x)``
(simulated seconds per second), ``setLayer(name, on)``, ``stepAt(t)``,
``footprint(agent, t)`` (the outline the page draws [m]) and ``data`` (the decoded arrays).
"""

from __future__ import annotations

import base64
import json
import math
import re
import zlib
from html import escape
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from searchtrack.files import check_output_file
from searchtrack.replay.format import TABLES, Replay
from searchtrack.viz import style

HTML_SUFFIXES = (".html",)
"""File formats :func:`write_html` writes, by extension."""
DEFAULT_HTML_NAME = "mission.html"
"""File name used when the viewer's path is a folder."""
IFRAME_HEIGHT_PX = 760
"""Height of the inline viewer of :func:`iframe_html` [CSS px]."""
PAYLOAD_VERSION = 1
"""Version of the JSON layout the page reads (``payload["version"]``)."""

_TEMPLATE_DIR = "viewer"
_DTYPE_CODES = {"u1": "<u1", "i2": "<i2", "i4": "<i4", "f4": "<f4", "f8": "<f8"}


def html_path(path: str | Path, flag: str = "--html") -> Path:
    """The file a viewer given as ``path`` is written to, checked before any work: a
    ``.html`` name in a writable place; a folder gets :data:`DEFAULT_HTML_NAME`.

    Raises:
        ConfigError: another extension, or a place that cannot be written (``flag`` names
            the option in the message).
    """
    return check_output_file(path, flag, HTML_SUFFIXES, DEFAULT_HTML_NAME)


def write_html(replay: Replay, path: str | Path, title: str | None = None) -> Path:
    """Write the viewer of ``replay`` to ``path`` (one self-contained ``.html`` file; a
    folder gets ``mission.html``) and return the file's path.

    Args:
        title: the page's heading; by default the method, map, team and seed.

    Raises:
        ConfigError: the path is refused by :func:`html_path` (checked before any work).
    """
    path = html_path(path, "HTML viewer")
    document = html_document(replay, title)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(document, encoding="utf-8")
    tmp.replace(path)
    return path


def iframe_html(replay: Replay, height_px: int = IFRAME_HEIGHT_PX) -> str:
    """The viewer as an ``<iframe srcdoc=…>`` element (for Jupyter's ``_repr_html_``: a
    notebook does not run scripts of inline HTML, but it does run an iframe's)."""
    document = html_document(replay)
    return (
        f'<iframe srcdoc="{escape(document, quote=True)}" '
        f'style="width: 100%; height: {int(height_px)}px; border: 0" '
        f'title="searchtrack mission viewer"></iframe>'
    )


def html_document(replay: Replay, title: str | None = None) -> str:
    """The viewer page of ``replay`` as one HTML string (what :func:`write_html` writes)."""
    from searchtrack import __version__

    meta = replay.meta
    if title is None:
        title = (
            f"{meta['method']} on {meta['env']}: {meta['n_agents']} agents, "
            f"{meta['n_targets']} targets, seed {meta['seed']}"
        )
    css = _template("viewer.css")
    js = _template("viewer.js")
    # Inlined text must not close the element that holds it.
    if re.search(r"</style", css, re.IGNORECASE) or re.search(r"</script", js, re.IGNORECASE):
        raise RuntimeError("viewer template closes its own <style> or <script> element")
    parts = {
        "title": escape(title),
        "version": escape(str(__version__)),
        "css": css,
        "js": js,
        "data": _script_json(viewer_payload(replay)),
    }
    # One pass, so that nothing inserted is itself read as a placeholder.
    return re.sub(r"\{\{(\w+)\}\}", lambda m: parts[m.group(1)], _template("viewer.html"))


def viewer_payload(replay: Replay) -> dict[str, Any]:
    """What the page reads: ``meta`` (times, sizes, map and belief grids), ``metrics``,
    ``style`` (the shared look) and ``arrays`` (name → ``{"dtype", "shape", "z"}``, ``z``
    the base64 of the zlib-compressed little-endian bytes)."""
    meta = replay.meta
    t = np.asarray(replay.t, dtype=float)
    n, m = int(meta["n_agents"]), int(meta["n_targets"])
    target_xy = np.asarray(replay.target_xy, dtype=float).reshape(len(t), m, 2)

    # The page finds a step's tracks as rows track_start[s] … track_start[s + 1] − 1, and an
    # agent's latest order by bisection, so both tables are put in time order here.
    tracks = _table(replay, "tracks", "step")
    track_start = np.searchsorted(tracks["step"], np.arange(len(t) + 1), side="left")
    orders = _table(replay, "assignments", "t")

    arrays = {
        "map_occupied": ("u1", replay["map/occupied"]),
        "range_m": ("f8", replay["agents/range_m"]),
        "t": ("f8", t),
        "agent_xy": ("f4", np.reshape(replay.agent_xy, (len(t), n, 2))),
        "target_xy": ("f4", target_xy),
        "cleared": ("i4", replay["steps/cleared"]),
        "first_detection_s": ("f8", replay["targets/first_detection_s"]),
        "clear_s": ("f8", replay["targets/clear_s"]),
        "cleared_xy": ("f4", replay.cleared_xy()),
        "belief_t": ("f8", replay["belief/t"]),
        "belief_p": ("u1", replay["belief/p"]),
        "belief_cells": ("u1", replay["belief/cells"]),
        "track_start": ("i4", track_start),
        "track_owner": ("i2", tracks["owner"]),
        "track_label": ("i4", tracks["label"]),
        "track_xy": ("f4", np.column_stack([tracks["x"], tracks["y"]])),
        "track_cov": ("f4", np.column_stack([tracks["pxx"], tracks["pxy"], tracks["pyy"]])),
        "report_t": ("f8", replay["reports/t"]),
        "report_xy": ("f4", np.column_stack([replay["reports/x"], replay["reports/y"]])),
        "report_lost": ("u1", replay["reports/lost"]),
        "assign_t": ("f8", orders["t"]),
        "assign_agent": ("i2", orders["agent"]),
        "assign_track": ("u1", orders["track"]),
        "assign_label": ("i4", orders["label"]),
        "assign_xy": ("f4", np.column_stack([orders["x"], orders["y"]])),
        "assign_delivered": ("u1", orders["delivered"]),
    }
    return {
        "version": PAYLOAD_VERSION,
        "meta": {
            "method": meta["method"],
            "env": meta["env"],
            "seed": meta["seed"],
            "dt_s": float(meta["dt_s"]),
            "duration_s": replay.duration_s,
            "n_agents": n,
            "n_targets": m,
            "occlusion": bool(meta["occlusion"]),
            "belief_period_s": float(meta["belief_period_s"]),
            "map": meta["map"],
            "belief": meta["belief"],
        },
        "metrics": {k: _finite_or_none(v) for k, v in meta["metrics"].items()},
        "style": {
            "agent_colours": [style.agent_colour(a) for a in range(n)],
            "target": style.TARGET_COLOUR,
            "cleared": style.CLEARED_COLOUR,
            "hq_track": style.HQ_TRACK_COLOUR,
            "report": style.REPORT_COLOUR,
            "lost_report": style.LOST_REPORT_COLOUR,
            "obstacle": style.OBSTACLE_COLOUR,
            "belief_stops": [list(s) for s in style.BELIEF_STOPS],
            "legend": [list(entry) for entry in style.LEGEND],
            "path_tail_s": style.PATH_TAIL_S,
            "report_show_s": style.REPORT_SHOW_S,
            "footprint_rays": style.FOOTPRINT_RAYS,
        },
        "arrays": {name: _pack(values, code) for name, (code, values) in arrays.items()},
    }


def unpack_array(spec: dict[str, Any]) -> np.ndarray:
    """The array one ``payload["arrays"]`` entry holds (the inverse of what the page reads)."""
    raw = zlib.decompress(base64.b64decode(spec["z"]))
    return np.frombuffer(raw, dtype=_DTYPE_CODES[spec["dtype"]]).reshape(spec["shape"])


def _pack(values: Any, code: str) -> dict[str, Any]:
    arr = np.ascontiguousarray(values, dtype=_DTYPE_CODES[code])
    z = base64.b64encode(zlib.compress(arr.tobytes(), 9)).decode("ascii")
    return {"dtype": code, "shape": list(arr.shape), "z": z}


def _table(replay: Replay, name: str, key: str) -> dict[str, np.ndarray]:
    """Table ``name``'s columns (without the group prefix), rows stably sorted by ``key``."""
    cols = {c: np.asarray(replay[f"{name}/{c}"]) for c in TABLES[name]}
    order = np.argsort(cols[key], kind="stable")
    return {c: v[order] for c, v in cols.items()}


def _finite_or_none(value: Any) -> Any:
    """JSON has no NaN or infinity: such metrics are shown as missing."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _script_json(payload: dict[str, Any]) -> str:
    """``payload`` as JSON that is safe inside ``<script>``: no ``<``, ``>`` or ``&``."""
    text = json.dumps(payload, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _template(name: str) -> str:
    return resources.files("searchtrack.viz").joinpath(_TEMPLATE_DIR, name).read_text("utf-8")
