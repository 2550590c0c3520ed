"""Procedurally generated maps: ``office``, ``warehouse``, ``city`` and ``cave``.

Each kind is a :class:`MapGenerator` with typed parameters (sizes in metres, unknown keys and
out-of-range values rejected); one seed makes one map, the same every time. Every map is
connected for the robot it was made for (see :mod:`searchtrack.world.generators.base`).

    >>> from searchtrack.world.generators import generate
    >>> made = generate("office", seed=7, params={"rooms": 8})
    >>> made.map.name, made.features["rooms"]
    ('office-7-...', 8)

:func:`generated_map` is what scenarios and sweeps use: the map alone, built once per process
for each (kind, seed, parameters).
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from typing import Any

from pydantic import ValidationError

from searchtrack.errors import ConfigError, UnknownNameError
from searchtrack.world.generators.base import (
    GeneratedMap,
    GeneratorParams,
    MapGenerator,
    describe_params,
)
from searchtrack.world.generators.cave import CaveGenerator, CaveParams
from searchtrack.world.generators.city import CityGenerator, CityParams
from searchtrack.world.generators.office import OfficeGenerator, OfficeParams
from searchtrack.world.generators.warehouse import WarehouseGenerator, WarehouseParams
from searchtrack.world.grid import OccupancyMap

GENERATORS: dict[str, type[MapGenerator[Any]]] = {
    g.name: g for g in (OfficeGenerator, WarehouseGenerator, CityGenerator, CaveGenerator)
}
"""Generator classes by name."""

__all__ = [
    "GENERATORS",
    "CaveParams",
    "CityParams",
    "GeneratedMap",
    "GeneratorParams",
    "MapGenerator",
    "OfficeParams",
    "WarehouseParams",
    "describe_params",
    "generate",
    "generated_label",
    "generated_map",
    "generator_params",
]


def generator_class(kind: str) -> type[MapGenerator[Any]]:
    """The generator class of ``kind``; an unknown one is an error listing the known ones."""
    if kind not in GENERATORS:
        raise UnknownNameError("map generator", kind, list(GENERATORS))
    return GENERATORS[kind]


def generator_params(
    kind: str, params: dict[str, Any] | None = None, where: str | None = None
) -> dict[str, Any]:
    """``params`` validated for ``kind``, with every default filled in (the canonical form that
    scenarios and sweeps store, so that two spellings of one map are one map).

    Raises:
        ConfigError: an unknown kind or key, or a value out of range: one line naming it,
            after ``where`` (default ``"<kind> generator"``), e.g. ``params.clutter: ...``.
    """
    cls = generator_class(kind)
    try:
        model = cls.Params.model_validate(dict(params or {}))
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg, field = f"unknown parameter '{field}'", ""
        if where is None:
            raise ConfigError(f"{kind} generator: {field + ': ' if field else ''}{msg}") from None
        raise ConfigError(f"{where}{'.' + field if field else ''}: {msg}") from None
    return model.model_dump()


def generated_label(kind: str, seed: int, params: dict[str, Any] | None = None) -> str:
    """The short name a generated map goes by: ``office-7``, or ``office-7-1a2b3c`` (a hash of
    the parameters) when some parameter differs from its default."""
    full = generator_params(kind, params)
    if full == generator_params(kind):
        return f"{kind}-{seed}"
    digest = hashlib.sha256(json.dumps(full, sort_keys=True).encode()).hexdigest()[:6]
    return f"{kind}-{seed}-{digest}"


def generate(kind: str, seed: int, params: dict[str, Any] | None = None) -> GeneratedMap:
    """Make the ``kind`` map of ``seed`` (parameters as for :func:`generator_params`).

    Raises:
        ConfigError: bad parameters, or a layout that does not fit in the map.
    """
    full = generator_params(kind, params)
    cls = generator_class(kind)
    return cls(cls.Params(**full)).generate(seed, generated_label(kind, seed, full))


def generated_map(kind: str, seed: int, params: dict[str, Any] | None = None) -> OccupancyMap:
    """The map of :func:`generate`, built once per process (the same object every call, so its
    planner and belief geometry are built once too)."""
    full = generator_params(kind, params)
    return _cached(kind, int(seed), json.dumps(full, sort_keys=True))


@lru_cache(maxsize=64)
def _cached(kind: str, seed: int, params_json: str) -> OccupancyMap:
    return generate(kind, seed, json.loads(params_json)).map
