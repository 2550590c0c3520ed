"""Map file loaders: MovingAI ``.map``, ROS ``map_server`` YAML + image, and plain PNG/PGM images.

Every loader returns an :class:`~searchtrack.world.grid.OccupancyMap` with row 0 at the bottom of
the map. Anything that does not parse raises :class:`~searchtrack.errors.MapError` naming the
file and, for text formats, the line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from searchtrack.errors import MapError
from searchtrack.world.grid import OccupancyMap

#: MovingAI terrain characters that a ground robot or a walking target can cross.
MOVINGAI_PASSABLE = frozenset(".GS")
#: All characters the MovingAI format defines (anything else is a syntax error).
MOVINGAI_KNOWN = frozenset(".GS@OTW")


def load_movingai(path: str | Path, resolution_m: float, name: str | None = None) -> OccupancyMap:
    """Read a MovingAI benchmark map (``type octile``, ``height``, ``width``, ``map``, rows).

    ``.``, ``G`` and ``S`` are passable; ``@``, ``O``, ``T`` and ``W`` are obstacles (water is
    only passable from water, which no agent here is). CRLF line ends are accepted.

    Args:
        path: the ``.map`` file.
        resolution_m: side of one map cell [m]; the format itself carries no scale.
        name: map name, default the file stem.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("ascii")
    except OSError as exc:
        raise MapError(f"{path}: cannot read map file ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        bad_line = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise MapError(f"{path}:{bad_line}: not a text MovingAI map (non-ASCII byte)") from None
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")

    header: dict[str, tuple[int, str]] = {}
    lineno = 0
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line == "map":
            break
        parts = line.split()
        if len(parts) != 2 or parts[0] not in ("type", "height", "width"):
            raise MapError(
                f"{path}:{lineno}: expected 'type', 'height', 'width' or 'map', got {line!r}"
            )
        header[parts[0]] = (lineno, parts[1])
    else:
        raise MapError(f"{path}: missing the 'map' line that starts the grid")
    for key in ("height", "width"):
        if key not in header:
            raise MapError(f"{path}: header has no '{key}' line")
    size = {}
    for key in ("height", "width"):
        line_of, value = header[key]
        try:
            size[key] = int(value)
        except ValueError:
            raise MapError(f"{path}:{line_of}: {key} must be an integer, got {value!r}") from None
        if size[key] < 2:
            raise MapError(f"{path}:{line_of}: {key} must be at least 2")
    height, width = size["height"], size["width"]

    rows = lines[lineno : lineno + height]
    while rows and len(rows) < height and rows[-1] == "":
        rows.pop()
    if len(rows) < height or any(r == "" for r in rows):
        got = sum(1 for r in rows if r != "")
        raise MapError(f"{path}:{lineno + got + 1}: expected {height} grid rows, found {got}")
    grid = np.empty((height, width), dtype=bool)
    for i, row in enumerate(rows):
        if len(row) != width:
            raise MapError(
                f"{path}:{lineno + i + 1}: row has {len(row)} cells, header says {width}"
            )
        bad = set(row) - MOVINGAI_KNOWN
        if bad:
            raise MapError(f"{path}:{lineno + i + 1}: unknown map character {sorted(bad)[0]!r}")
        grid[i] = [c not in MOVINGAI_PASSABLE for c in row]
    for extra, raw in enumerate(lines[lineno + height :], start=lineno + height + 1):
        if raw.strip():
            raise MapError(f"{path}:{extra}: extra text after the {height} grid rows")
    return OccupancyMap(grid[::-1], resolution_m, (0.0, 0.0), name or path.stem, str(path))


def _read_image(path: Path) -> np.ndarray:
    """Read a PNG/PGM/... image as a float grey array in [0, 1] (top row first)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            img.load()
            if img.mode in ("RGBA", "LA", "PA"):
                arr = np.asarray(img.convert("LA"), dtype=float)
                grey, alpha = arr[..., 0], arr[..., 1]
                # Fully transparent pixels count as free space.
                return np.where(alpha > 0, grey, 255.0) / 255.0
            if img.mode == "I;16" or img.mode == "I":
                arr = np.asarray(img, dtype=float)
                return arr / max(float(arr.max()), 1.0)
            return np.asarray(img.convert("L"), dtype=float) / 255.0
    except FileNotFoundError:
        raise MapError(f"{path}: no such map image") from None
    except (
        UnidentifiedImageError,
        OSError,
        SyntaxError,
        ValueError,
        Image.DecompressionBombError,
    ) as exc:
        # (Pillow raises ValueError for pixel data shorter than a PGM's header says, OSError
        # for a cut PNG, DecompressionBombError for absurd sizes.)
        raise MapError(f"{path}: not a readable image ({exc})") from None


def load_image(
    path: str | Path,
    resolution_m: float,
    occupied_thresh: float = 0.65,
    negate: bool = False,
    origin_m: tuple[float, float] = (0.0, 0.0),
    name: str | None = None,
) -> OccupancyMap:
    """Read an image map: dark pixels are obstacles (as in ROS ``map_server``, trinary mode).

    A pixel is occupied when its occupancy ``1 - grey`` (or ``grey`` with ``negate``) exceeds
    ``occupied_thresh``. Unknown (mid-grey) pixels count as free: targets live there too.
    """
    path = Path(path)
    grey = _read_image(path)
    occ_prob = grey if negate else 1.0 - grey
    grid = occ_prob > occupied_thresh
    if grid.shape[0] < 2 or grid.shape[1] < 2:
        raise MapError(f"{path}: image must be at least 2x2 pixels")
    return OccupancyMap(grid[::-1], resolution_m, origin_m, name or path.stem, str(path))


def load_ros_yaml(path: str | Path, name: str | None = None) -> OccupancyMap:
    """Read a ROS ``map_server`` map: a YAML file naming an image, its resolution and origin.

    Keys used: ``image`` (relative to the YAML file), ``resolution`` [m/pixel], ``origin``
    ``[x, y, yaw]`` [m, m, rad] (yaw must be 0), ``negate`` (0/1), ``occupied_thresh``.
    The YAML subset parsed is the flat ``key: value`` form map_server writes.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise MapError(f"{path}: cannot read map file ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise MapError(f"{path}: not a text YAML file") from None
    meta: dict[str, tuple[int, str]] = {}
    for lineno, raw in enumerate(lines, start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if ":" not in line:
            raise MapError(f"{path}:{lineno}: expected 'key: value', got {line!r}")
        key, value = (s.strip() for s in line.split(":", 1))
        meta[key] = (lineno, value.strip("'\""))
    for key in ("image", "resolution"):
        if key not in meta:
            raise MapError(f"{path}: missing required key '{key}'")

    def number(key: str, default: float) -> float:
        if key not in meta:
            return default
        lineno, value = meta[key]
        try:
            return float(value)
        except ValueError:
            raise MapError(f"{path}:{lineno}: '{key}' must be a number, got {value!r}") from None

    resolution = number("resolution", 0.0)
    if resolution <= 0:
        raise MapError(f"{path}:{meta['resolution'][0]}: 'resolution' must be positive")
    origin = (0.0, 0.0)
    if "origin" in meta:
        lineno, value = meta["origin"]
        try:
            parts = [float(v) for v in value.strip("[]").split(",")]
        except ValueError:
            raise MapError(f"{path}:{lineno}: 'origin' must be [x, y, yaw]") from None
        if len(parts) != 3:
            raise MapError(f"{path}:{lineno}: 'origin' must be [x, y, yaw]")
        if abs(parts[2]) > 1e-9:
            raise MapError(f"{path}:{lineno}: rotated map origins (yaw != 0) are not supported")
        origin = (parts[0], parts[1])
    negate = bool(number("negate", 0.0))
    thresh = number("occupied_thresh", 0.65)
    image = Path(meta["image"][1])
    if not image.is_absolute():
        image = path.parent / image
    grid_map = load_image(image, resolution, thresh, negate, origin, name or path.stem)
    return OccupancyMap(grid_map.occupied, resolution, origin, grid_map.name, str(path))


def load_map(path: str | Path, resolution_m: float | None = None) -> OccupancyMap:
    """Load a map file by its extension (``.map``, ``.yaml``/``.yml``, or an image).

    Args:
        path: the map file.
        resolution_m: cell side [m] for formats without one (MovingAI, plain images); ignored
            for YAML, which states its own. Default 0.4 m for MovingAI (the built-in city maps'
            scale) and 0.1 m for images.
    """
    path = Path(path)
    if not path.exists():
        raise MapError(f"{path}: no such map file")
    if resolution_m is not None and not resolution_m > 0:
        raise MapError(f"{path}: resolution must be positive, got {resolution_m}")
    suffix = path.suffix.lower()
    if suffix == ".map":
        return load_movingai(path, resolution_m or 0.4)
    if suffix in (".yaml", ".yml"):
        return load_ros_yaml(path)
    if suffix in (".png", ".pgm", ".ppm", ".bmp", ".tif", ".tiff", ".jpg", ".jpeg"):
        return load_image(path, resolution_m or 0.1)
    raise MapError(f"{path}: unknown map format {suffix!r} (use .map, .yaml or an image)")
