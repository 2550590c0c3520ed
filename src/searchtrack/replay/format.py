"""The replay file: a whole mission, step by step, in a zip of ``.npy`` arrays.

A replay (suffix ``.replay``) is a deflate-compressed zip archive laid out as
:func:`numpy.savez_compressed` writes one, so ``numpy.load`` opens it without searchtrack
(``np.load(path)["steps/agent_xy"]``; ``np.load(path)["meta.json"]`` gives the JSON bytes).
It holds one JSON member, ``meta.json``, and one ``.npy`` member per array, named
``group/column``. Groups of equal-length columns are tables (``pandas.DataFrame({c:
z[f"tracks/{c}"] for c in columns})``); the column lists are in ``meta.json`` under ``tables``.
Format version :data:`FORMAT_VERSION`:

``meta.json``
    ``format`` (``"searchtrack-replay"``), ``version``, ``method``, ``env``, ``seed``,
    ``dt_s``, ``cap_s``, ``n_agents``, ``n_targets``, ``occlusion``, ``belief_period_s``,
    ``map`` (``origin_m``, ``resolution_m``, ``shape``), ``belief`` (``origin_m``,
    ``resolution_m``, ``shape``), ``message_kinds`` (names of the codes in
    ``messages/kind``), ``metrics`` (as ``searchtrack run --json``), ``scenario`` (the
    scenario as a dict), ``tables`` (group → column names).

``map/occupied``
    (H, W) bool, True where an obstacle is; row 0 at the bottom (smallest y), cell centres at
    ``origin_m + (col + 0.5, row + 0.5) * resolution_m``.
``agents/range_m``, ``agents/miss_prob``, ``agents/noise_at_1m_m``
    (n,) each agent's sensor range [m], miss probability and noise std at 1 m [m].
``steps/t``
    (T,) time of each step [s], from 0 (the first readings) to the mission's end.
``steps/agent_xy``, ``steps/agent_pose``
    (T, n, 2) true agent positions, and where each agent believes it is (its localisation) [m].
``steps/target_xy``
    (T, m, 2) true target positions [m]; NaN once a target is cleared.
``steps/cleared``
    (T,) number of targets cleared by then.
``targets/first_detection_s``, ``targets/clear_s``
    (m,) when each target was first detected and cleared [s] (NaN: never).
``tracks/…`` (table, one row per live track per step)
    ``step``, ``owner`` (agent index, −1 for HQ's fused tracks), ``label`` (target label the
    track follows; negative: a false alarm's), ``x``, ``y``, ``vx``, ``vy`` [m, m/s],
    ``pxx``, ``pxy``, ``pyy`` (position covariance [m²]).
``detections/…`` (table)
    ``t``, ``agent``, ``label`` (−1 false positive), ``x``, ``y`` (measured position [m]).
``reports/…`` (table, third-party reports as sent)
    ``t``, ``reporter``, ``x``, ``y``, ``lost`` (never reached HQ), ``target`` (the target
    reported, −1 a made-up report; ground truth).
``messages/…`` (table, every message through the radio)
    ``t``, ``sender``, ``receiver`` (−1 HQ), ``kind`` (code into ``message_kinds``),
    ``delivered``, ``bytes``.
``assignments/…`` (table, HQ's orders to agents, delivered or not)
    ``t``, ``agent``, ``track`` (True: track ``label``; False: search toward a cell), ``label``
    (−1 for a search goal), ``x``, ``y`` (where the agent is sent [m]), ``delivered``.
``belief/t``, ``belief/p``, ``belief/cells``
    (F,) times of the belief frames (every ``belief_period_s``) [s]; (F, rows, cols) uint8 the
    team's fused search belief (HQ's; without sharing the agents' mean) as round(255 p);
    (rows, cols) bool, which belief cells hold free space (the others are 0 in ``p``). Belief
    cell (r, c) covers ``belief.origin_m + ([c, c+1], [r, r+1]) * belief.resolution_m``.

A file of another format version is refused with a message naming both versions.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from searchtrack.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd

#: Name in ``meta.json`` that marks a searchtrack replay.
FORMAT_NAME = "searchtrack-replay"
#: Version of the layout described in this module; files of other versions are refused.
FORMAT_VERSION = 1
#: Suffix of replay files.
REPLAY_SUFFIX = ".replay"

#: Tables and their columns (each column one ``group/column`` array of equal length).
TABLES: dict[str, tuple[str, ...]] = {
    "tracks": ("step", "owner", "label", "x", "y", "vx", "vy", "pxx", "pxy", "pyy"),
    "detections": ("t", "agent", "label", "x", "y"),
    "reports": ("t", "reporter", "x", "y", "lost", "target"),
    "messages": ("t", "sender", "receiver", "kind", "delivered", "bytes"),
    "assignments": ("t", "agent", "track", "label", "x", "y", "delivered"),
}
#: Arrays every replay holds besides the tables.
ARRAYS = (
    "map/occupied",
    "agents/range_m",
    "agents/miss_prob",
    "agents/noise_at_1m_m",
    "steps/t",
    "steps/agent_xy",
    "steps/agent_pose",
    "steps/target_xy",
    "steps/cleared",
    "targets/first_detection_s",
    "targets/clear_s",
    "belief/t",
    "belief/p",
    "belief/cells",
)


def _columns() -> list[str]:
    return [*ARRAYS, *(f"{g}/{c}" for g, cols in TABLES.items() for c in cols)]


@dataclass(eq=False)
class Replay:
    """A recorded mission: ``meta`` (the ``meta.json`` contents) and ``arrays`` (name →
    array, names as in the module docstring). Attribute shortcuts give the common arrays.

    Build one with ``run_mission(..., replay=True).replay``, or :meth:`load` a file.
    """

    meta: dict[str, Any]
    arrays: dict[str, np.ndarray] = field(repr=False)

    def __post_init__(self) -> None:
        missing = [name for name in _columns() if name not in self.arrays]
        if missing:
            raise ConfigError(f"replay lacks the arrays {', '.join(missing[:4])}")

    # ------------------------------------------------------------------ shortcuts
    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    @property
    def t(self) -> np.ndarray:
        """(T,) step times [s]."""
        return self.arrays["steps/t"]

    @property
    def agent_xy(self) -> np.ndarray:
        """(T, n, 2) true agent positions [m]."""
        return self.arrays["steps/agent_xy"]

    @property
    def target_xy(self) -> np.ndarray:
        """(T, m, 2) true target positions [m] (NaN once cleared)."""
        return self.arrays["steps/target_xy"]

    @property
    def metrics(self) -> dict[str, Any]:
        """The mission's metrics."""
        return dict(self.meta["metrics"])

    @property
    def duration_s(self) -> float:
        """Simulated time from the first to the last step [s]."""
        return float(self.t[-1]) if self.t.size else 0.0

    def step_at(self, t: float) -> int:
        """Index of the last step at or before time ``t`` (clipped to the mission)."""
        return _last_at_or_before(self.t, t)

    def belief_frame_at(self, t: float) -> int:
        """Index of the last belief frame at or before time ``t`` (clipped to the mission)."""
        return _last_at_or_before(self.arrays["belief/t"], t)

    def track_rows(self, step: int) -> slice:
        """The rows of the ``tracks`` table recorded at ``step`` (the table is in step order)."""
        lo, hi = np.searchsorted(self.arrays["tracks/step"], [step, step + 1])
        return slice(int(lo), int(hi))

    def cleared_xy(self) -> np.ndarray:
        """(m, 2) where each cleared target was last recorded before it vanished (NaN for a
        target never cleared): where viewers draw its star."""
        txy = self.target_xy
        out = np.full((txy.shape[1], 2), np.nan)
        for k in np.flatnonzero(np.isfinite(self.arrays["targets/clear_s"])).tolist():
            seen = np.flatnonzero(np.isfinite(txy[:, k, 0]))
            if seen.size:
                out[k] = txy[seen[-1], k]
        return out

    def belief_at(self, t: float) -> np.ndarray:
        """(rows, cols) float belief of the last frame at or before ``t``; NaN off free cells."""
        p = self.arrays["belief/p"][self.belief_frame_at(t)].astype(float) / 255.0
        return np.where(self.arrays["belief/cells"], p, np.nan)

    def table(self, name: str) -> pd.DataFrame:
        """Table ``name`` (see :data:`TABLES`) as a pandas DataFrame."""
        import pandas as pd

        if name not in TABLES:
            raise ConfigError(f"no replay table {name!r} (tables: {', '.join(TABLES)})")
        return pd.DataFrame({c: self.arrays[f"{name}/{c}"] for c in TABLES[name]})

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write the replay to ``path`` (compressed zip of ``.npy`` members + ``meta.json``)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".part")
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("meta.json", json.dumps(self.meta, indent=1, default=_json_default))
            for name, arr in self.arrays.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                    np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Replay:
        """Read a replay file.

        Raises:
            ConfigError: no such file, not a replay, another format version, or a damaged
                (e.g. truncated) file.
        """
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"replay file {path} does not exist")
        try:
            with zipfile.ZipFile(path) as zf:
                names = set(zf.namelist())
                if "meta.json" not in names:
                    raise ConfigError(f"{path} is not a searchtrack replay (no meta.json)")
                meta = json.loads(zf.read("meta.json"))
                _check_version(meta, path)
                arrays: dict[str, np.ndarray] = {}
                for name in names - {"meta.json"}:
                    if not name.endswith(".npy"):
                        continue
                    with zf.open(name) as fh:
                        arrays[name[: -len(".npy")]] = np.lib.format.read_array(
                            fh, allow_pickle=False
                        )
        except ConfigError:
            raise
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, ValueError) as exc:
            raise ConfigError(f"replay file {path} is damaged or truncated ({exc})") from None
        except json.JSONDecodeError as exc:
            raise ConfigError(f"replay file {path}: meta.json is not valid JSON ({exc})") from None
        return cls(meta, arrays)

    # ------------------------------------------------------------------ viewers
    def to_html(self, path: str | Path, **kwargs: Any) -> Path:
        """Write the self-contained HTML viewer (see :mod:`searchtrack.viz.html`)."""
        from searchtrack.viz.html import write_html

        return write_html(self, path, **kwargs)

    def to_video(self, path: str | Path, **kwargs: Any) -> Path:
        """Render a video (``.mp4`` or ``.gif``; see :func:`searchtrack.viz.video.write_video`)."""
        from searchtrack.viz.video import write_video

        return write_video(self, path, **kwargs)

    def _repr_html_(self) -> str:
        """Jupyter: the HTML viewer inline (in an iframe, so that its script runs)."""
        from searchtrack.viz.html import iframe_html

        return iframe_html(self)


def _last_at_or_before(times: np.ndarray, t: float) -> int:
    """Index of the last of the sorted ``times`` at or before ``t``, clipped to the array."""
    return int(np.clip(np.searchsorted(times, t + 1e-9, side="right") - 1, 0, len(times) - 1))


def _check_version(meta: Any, path: Path) -> None:
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise ConfigError(f"{path} is not a searchtrack replay")
    version = meta.get("version")
    if version != FORMAT_VERSION:
        raise ConfigError(
            f"{path} is a replay of format version {version}; this searchtrack reads version "
            f"{FORMAT_VERSION} (record the mission again)"
        )


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to meta.json")
