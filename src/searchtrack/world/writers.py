"""Map file writers: MovingAI ``.map`` and ROS ``map_server`` YAML + PGM, the formats the
loaders read back (:mod:`searchtrack.world.loaders`) to the same grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from searchtrack.errors import ConfigError
from searchtrack.world.grid import OccupancyMap

#: Format names by the file endings they use.
FORMATS = {"movingai": (".map",), "ros": (".yaml", ".yml")}
#: PGM grey values of free and occupied cells (map_server reads 254 as free, 0 as occupied).
PGM_FREE, PGM_OCCUPIED = 254, 0


def format_of(path: str | Path) -> str:
    """The format a file name asks for by its ending (``movingai`` or ``ros``)."""
    suffix = Path(path).suffix.lower()
    for name, suffixes in FORMATS.items():
        if suffix in suffixes:
            return name
    known = ", ".join(s for suffixes in FORMATS.values() for s in suffixes)
    raise ConfigError(f"{path}: unknown map format {suffix or '(no extension)'!r}; use {known}")


def save_movingai(grid_map: OccupancyMap, path: str | Path) -> Path:
    """Write ``grid_map`` as a MovingAI map (``@`` obstacle, ``.`` free; top row first). The
    format has no scale: load it with ``resolution_m`` = the map's cell side."""
    path = Path(path)
    rows = grid_map.occupied[::-1]
    lines = ["".join("@" if v else "." for v in row) for row in rows]
    h, w = grid_map.shape
    text = f"type octile\nheight {h}\nwidth {w}\nmap\n" + "\n".join(lines) + "\n"
    _write(path, text.encode("ascii"))
    return path


def save_ros(grid_map: OccupancyMap, path: str | Path) -> tuple[Path, Path]:
    """Write ``grid_map`` as a ROS ``map_server`` map: the YAML file ``path`` and the PGM image
    beside it (same stem), with the map's resolution and origin. Returns both paths."""
    from PIL import Image

    path = Path(path)
    image = path.with_suffix(".pgm")
    grey = np.where(grid_map.occupied[::-1], PGM_OCCUPIED, PGM_FREE).astype(np.uint8)
    x0, y0 = grid_map.origin_m
    yaml = (
        f"image: {image.name}\n"
        f"resolution: {grid_map.resolution_m!r}\n"
        f"origin: [{float(x0)!r}, {float(y0)!r}, 0.0]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
    )
    try:
        image.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(grey, mode="L").save(image, format="PPM")
    except OSError as exc:
        raise ConfigError(f"{image}: cannot write ({exc.strerror or exc})") from None
    _write(path, yaml.encode())
    return path, image


def _write(path: Path, data: bytes) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write ({exc.strerror or exc})") from None
