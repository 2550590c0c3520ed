"""Disk cache of map-derived arrays: built once per map and machine, shared by processes.

What depends only on a map and a few parameters (the planner's graph, the belief grid's cells
and visibility footprints, the belief cells' road map) is stored the first time it is built and
read back afterwards; every process of a sweep then maps the same files instead of building its
own copy.

Location:
    ``$SEARCHTRACK_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/searchtrack``, else
    ``~/.cache/searchtrack``. ``SEARCHTRACK_CACHE_DIR=off`` (or ``0``, ``false``, ``no``,
    ``none``) turns the cache off. Deleting the folder is always safe.

Invalidation:
    An entry's name is a hash of its kind, the map's content (:meth:`OccupancyMap.fingerprint`:
    obstacle cells, shape, resolution, origin), every parameter that shapes the arrays, the
    numpy and scipy versions and :data:`FORMAT_VERSION`, which is bumped whenever an algorithm
    that fills the cache changes. A changed map or parameter therefore simply misses.

Layout and safety:
    ``<root>/<kind>-<hash>/`` holds one ``.npy`` file per array and ``meta.json``. An entry is
    written in a temporary folder beside it and renamed into place, so a reader never sees half
    an entry. Arrays of at least :data:`MMAP_MIN_BYTES` are memory-mapped read-only (processes
    share the pages); smaller ones are read into memory. Every array handed out is read-only.
    An unreadable or inconsistent entry is rebuilt and replaced; a folder that cannot be
    written leaves the arrays built in memory. The cache never raises.
"""

from __future__ import annotations

import hashlib
import json
import logging
import numbers
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import scipy

from searchtrack.world.grid import OccupancyMap

#: Bump when an algorithm whose output is cached changes: older entries then miss.
FORMAT_VERSION = 1
#: Environment variable naming the cache folder, or turning the cache off.
ENV_VAR = "SEARCHTRACK_CACHE_DIR"
#: Values of :data:`ENV_VAR` (any case) that turn the cache off.
OFF_VALUES = frozenset({"off", "0", "false", "no", "none"})
#: Arrays at least this large [bytes] are memory-mapped rather than read.
MMAP_MIN_BYTES = 1 << 20

_META = "meta.json"
_log = logging.getLogger(__name__)

Arrays = dict[str, np.ndarray]


def cache_root() -> Path | None:
    """The cache folder (not necessarily existing yet), or None when the cache is off."""
    value = os.environ.get(ENV_VAR, "").strip()
    if value.lower() in OFF_VALUES:
        return None
    if value:
        return Path(value).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "searchtrack"


def entry_name(kind: str, grid_map: OccupancyMap, params: Mapping[str, object]) -> str:
    """Folder name of the entry for ``kind`` on ``grid_map`` with ``params``."""
    ident = {
        "kind": kind,
        "format": FORMAT_VERSION,
        "map": grid_map.fingerprint(),
        "params": {k: _canonical(v) for k, v in sorted(params.items())},
        "numpy": np.__version__,
        "scipy": scipy.__version__,
    }
    digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:32]
    return f"{kind}-{digest}"


def _canonical(value: object) -> str:
    """A parameter as text that depends only on its value (1, 1.0 and np.float64(1) agree)."""
    if isinstance(value, bool | np.bool_):
        return str(bool(value))
    if isinstance(value, numbers.Real):
        return float(value).hex()
    return repr(value)


def cached_arrays(
    kind: str,
    grid_map: OccupancyMap,
    params: Mapping[str, object],
    build: Callable[[], Mapping[str, np.ndarray]],
) -> Arrays:
    """The arrays ``build()`` returns for this map and ``params``: read from the cache when an
    entry exists, else built and stored. All returned arrays are read-only.

    ``params`` must name every value besides the map that changes what ``build`` returns.
    """
    root = cache_root()
    name = entry_name(kind, grid_map, params) if root is not None else ""
    if root is not None:
        loaded = _load(root / name)
        if loaded is not None:
            return loaded
    arrays = {k: np.asarray(v) for k, v in build().items()}
    for a in arrays.values():
        a.flags.writeable = False
    if root is not None:
        _store(root, name, arrays)
    return arrays


def _load(folder: Path) -> Arrays | None:
    """The entry in ``folder``, or None when it is missing or cannot be read whole."""
    try:
        meta = json.loads((folder / _META).read_text())
        if meta["format"] != FORMAT_VERSION:
            return None
        out: Arrays = {}
        for key, (dtype, shape) in meta["arrays"].items():
            path = folder / f"{key}.npy"
            nbytes = np.dtype(dtype).itemsize * int(np.prod(shape))
            a = np.load(path, mmap_mode="r" if nbytes >= MMAP_MIN_BYTES else None)
            if a.dtype != np.dtype(dtype) or list(a.shape) != list(shape):
                return None
            if isinstance(a, np.memmap):
                a = a.view(np.ndarray)
            a.flags.writeable = False
            out[key] = a
        return out
    except FileNotFoundError:
        return None
    except Exception as exc:  # any damage: rebuild
        _log.debug("ignoring unreadable cache entry %s: %s", folder, exc)
        return None


def _store(root: Path, name: str, arrays: Arrays) -> None:
    """Write ``arrays`` as entry ``name`` under ``root``; give up quietly on any error."""
    tmp: Path | None = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=root))
        for key, a in arrays.items():
            np.save(tmp / f"{key}.npy", a, allow_pickle=False)
        meta = {
            "format": FORMAT_VERSION,
            "arrays": {k: [a.dtype.str, list(a.shape)] for k, a in arrays.items()},
        }
        (tmp / _META).write_text(json.dumps(meta))
        final = root / name
        try:
            os.replace(tmp, final)
        except OSError:
            # An entry is there already: one another process has just written (keep it) or a
            # damaged one (move it aside and put ours in its place).
            if _load(final) is not None:
                return
            aside = Path(tempfile.mkdtemp(prefix=f".{name}.old.", dir=root))
            os.replace(final, aside / "entry")
            shutil.rmtree(aside, ignore_errors=True)
            os.replace(tmp, final)
        tmp = None
    except Exception as exc:  # unwritable folder, full disk, a race lost: keep going
        _log.debug("could not store cache entry %s under %s: %s", name, root, exc)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
