"""Command-line sub-app for maps: ``maps`` (list), ``maps generate`` and ``maps show``.

Mounted on the main app as the ``maps`` group; ``searchtrack maps`` alone (or ``maps list``)
lists the built-in environments. Bad input raises :class:`~searchtrack.errors.SearchtrackError`,
which the main entry point turns into one line on stderr and exit code 2.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypedDict

import typer

from searchtrack.errors import ConfigError

if TYPE_CHECKING:
    from searchtrack.world.grid import OccupancyMap
    from searchtrack.world.map_stats import MapStats

app = typer.Typer(
    help="Maps: list the built-in environments (the default), generate maps, draw them.",
    no_args_is_help=False,
    invoke_without_command=True,
)


# ---------------------------------------------------------------------------------- list
class _EnvRow(TypedDict):
    """One built-in environment as listed by ``searchtrack maps``."""

    name: str
    width_m: float
    height_m: float
    cells: str
    resolution_m: float
    obstacle_share: float
    in_experiments: bool
    description: str


JsonOpt = Annotated[bool, typer.Option("--json", help="Print as JSON.")]


@app.callback()
def maps_group(ctx: typer.Context, as_json: JsonOpt = False) -> None:
    """List the built-in environments with their size and obstacle share (the default), or
    generate and draw maps (see the commands below)."""
    if ctx.invoked_subcommand is None:
        _list(as_json)


@app.command("list")
def list_cmd(as_json: JsonOpt = False) -> None:
    """List the built-in environments with their size and obstacle share."""
    _list(as_json)


def _list(as_json: bool) -> None:
    from searchtrack.world.builtin import BUILTIN_ENVS, load_env

    rows: list[_EnvRow] = []
    for name, info in BUILTIN_ENVS.items():
        m = load_env(name)
        w, h = m.size_m
        rows.append(
            {
                "name": name,
                "width_m": w,
                "height_m": h,
                "cells": f"{m.shape[1]}x{m.shape[0]}",
                "resolution_m": m.resolution_m,
                "obstacle_share": round(m.obstacle_fraction, 4),
                "in_experiments": info.in_experiments,
                "description": info.description,
            }
        )
    if as_json:
        typer.echo(json.dumps(rows))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title="built-in environments (generated maps: searchtrack maps generate)")
    for col in ("name", "size", "cells", "m/cell", "obstacles", "description"):
        table.add_column(col)
    for r in rows:
        table.add_row(
            r["name"],
            f"{r['width_m']:.1f} x {r['height_m']:.1f} m",
            r["cells"],
            f"{r['resolution_m']}",
            f"{100 * r['obstacle_share']:.1f} %",
            r["description"],
        )
    Console().print(table)


# ---------------------------------------------------------------------------------- options
def _help(flag: str) -> str:
    """Help text of a generator parameter's option: what it is for each kind that has it, its
    bounds and defaults."""
    from searchtrack.world.generators import GENERATORS, describe_params

    field = PARAM_OPTIONS[flag]
    infos = {
        kind: info
        for kind, cls in GENERATORS.items()
        if (info := describe_params(cls.Params).get(field)) is not None
    }
    texts = {info["description"] for info in infos.values()}
    if len(texts) == 1:
        text = texts.pop()
    else:
        text = "; ".join(f"{kind}: {info['description']}" for kind, info in infos.items())
    defaults = ", ".join(f"{kind} {info['default']:g}" for kind, info in infos.items())
    return f"{text}{_bounds(field)} (default: {defaults})."


def _bounds(field: str) -> str:
    from searchtrack.world.generators import GENERATORS, describe_params

    for cls in GENERATORS.values():
        info = describe_params(cls.Params).get(field)
        if info is not None:
            lo = (
                f"{info['ge']:g} ≤ "
                if "ge" in info
                else f"{info['gt']:g} < "
                if "gt" in info
                else ""
            )
            hi = f" ≤ {info['le']:g}" if "le" in info else ""
            return f"; {lo}value{hi}" if lo or hi else ""
    return ""


#: Option → generator parameter.
PARAM_OPTIONS: dict[str, str] = {
    "--rooms": "rooms",
    "--corridor-m": "corridor_m",
    "--door-m": "door_m",
    "--wall-m": "wall_m",
    "--clutter": "clutter",
    "--aisle-m": "aisle_m",
    "--shelf-depth-m": "shelf_depth_m",
    "--shelf-length-m": "shelf_length_m",
    "--cross-aisle-m": "cross_aisle_m",
    "--margin-m": "margin_m",
    "--gaps": "gaps",
    "--block-m": "block_m",
    "--street-m": "street_m",
    "--alley-m": "alley_m",
    "--park-share": "park_share",
    "--fill": "fill",
    "--smoothing": "smoothing",
    "--feature-m": "feature_m",
    "--passage-m": "passage_m",
    "--min-cavern-m2": "min_cavern_m2",
}

SeedOpt = Annotated[int, typer.Option(min=0, help="Seed of the generated map.")]
SizeOpt = Annotated[
    str | None,
    typer.Option(
        "--size",
        metavar="WxH",
        help="Map width x height in metres, e.g. 50x40 (defaults: office 50x40, warehouse "
        "60x40, city 60x60, cave 60x50).",
    ),
]
ResolutionOpt = Annotated[
    float | None,
    typer.Option(
        help="Cell side in metres (generated maps: default 0.4, as the built-in MovingAI maps; "
        "map files: MovingAI default 0.4, images 0.1)."
    ),
]
RadiusOpt = Annotated[
    float | None,
    typer.Option(
        "--robot-radius",
        help="Radius of the largest robot the map must let through, in metres: doors and "
        "passages are wider than its diameter and the free space is one component after "
        "obstacles are inflated by it (default 0.2, the scenario's agents.radius_m).",
    ),
]


# One option per generator parameter (help texts from the parameters' own descriptions).
RoomsOpt = Annotated[int | None, typer.Option("--rooms", help=_help("--rooms"))]
CorridorOpt = Annotated[float | None, typer.Option("--corridor-m", help=_help("--corridor-m"))]
DoorOpt = Annotated[float | None, typer.Option("--door-m", help=_help("--door-m"))]
WallOpt = Annotated[float | None, typer.Option("--wall-m", help=_help("--wall-m"))]
ClutterOpt = Annotated[float | None, typer.Option("--clutter", help=_help("--clutter"))]
AisleOpt = Annotated[float | None, typer.Option("--aisle-m", help=_help("--aisle-m"))]
ShelfDepthOpt = Annotated[
    float | None, typer.Option("--shelf-depth-m", help=_help("--shelf-depth-m"))
]
ShelfLengthOpt = Annotated[
    float | None, typer.Option("--shelf-length-m", help=_help("--shelf-length-m"))
]
CrossAisleOpt = Annotated[
    float | None, typer.Option("--cross-aisle-m", help=_help("--cross-aisle-m"))
]
MarginOpt = Annotated[float | None, typer.Option("--margin-m", help=_help("--margin-m"))]
GapsOpt = Annotated[float | None, typer.Option("--gaps", help=_help("--gaps"))]
BlockOpt = Annotated[float | None, typer.Option("--block-m", help=_help("--block-m"))]
StreetOpt = Annotated[float | None, typer.Option("--street-m", help=_help("--street-m"))]
AlleyOpt = Annotated[float | None, typer.Option("--alley-m", help=_help("--alley-m"))]
ParkOpt = Annotated[float | None, typer.Option("--park-share", help=_help("--park-share"))]
FillOpt = Annotated[float | None, typer.Option("--fill", help=_help("--fill"))]
SmoothingOpt = Annotated[int | None, typer.Option("--smoothing", help=_help("--smoothing"))]
FeatureOpt = Annotated[float | None, typer.Option("--feature-m", help=_help("--feature-m"))]
PassageOpt = Annotated[float | None, typer.Option("--passage-m", help=_help("--passage-m"))]
CavernOpt = Annotated[float | None, typer.Option("--min-cavern-m2", help=_help("--min-cavern-m2"))]


def _given(values: dict[str, Any]) -> dict[str, Any]:
    """Option flag → value of a command's generator-parameter options (its parameters are
    named as the generator's parameters)."""
    return {flag: values[name] for flag, name in PARAM_OPTIONS.items()}


def parse_size(text: str) -> tuple[float, float]:
    """``"50x40"`` → (50.0, 40.0) [m]."""
    match = re.fullmatch(r"\s*([0-9.eE+-]+)\s*[xX×]\s*([0-9.eE+-]+)\s*", text)
    try:
        if match is None:
            raise ValueError
        return float(match[1]), float(match[2])
    except ValueError:
        raise ConfigError(
            f"--size expects WIDTHxHEIGHT in metres, e.g. 50x40, got {text!r}"
        ) from None


def generator_options(
    kind: str,
    size: str | None,
    resolution: float | None,
    robot_radius: float | None,
    given: dict[str, Any],
) -> dict[str, Any]:
    """The generator parameters the options name (``given``: option flag → value or None);
    an option the kind does not have is an error listing the ones it has."""
    from searchtrack.world.generators import generator_class

    fields = generator_class(kind).Params.model_fields
    params: dict[str, Any] = {}
    if size is not None:
        params["width_m"], params["height_m"] = parse_size(size)
    if resolution is not None:
        params["resolution_m"] = resolution
    if robot_radius is not None:
        params["robot_radius_m"] = robot_radius
    for flag, value in given.items():
        if value is None:
            continue
        name = PARAM_OPTIONS[flag]
        if name not in fields:
            own = [f for f, n in PARAM_OPTIONS.items() if n in fields]
            raise ConfigError(
                f"{flag} does not apply to the {kind} generator (its options: "
                f"{', '.join(own)}, --size, --resolution, --robot-radius)"
            )
        params[name] = value
    return params


# ---------------------------------------------------------------------------------- generate
@app.command("generate")
def generate_cmd(
    kind: Annotated[
        str, typer.Argument(help="Generator: office, warehouse, city or cave.", metavar="KIND")
    ],
    seed: SeedOpt = 0,
    size: SizeOpt = None,
    resolution: ResolutionOpt = None,
    robot_radius: RadiusOpt = None,
    rooms: RoomsOpt = None,
    corridor_m: CorridorOpt = None,
    door_m: DoorOpt = None,
    wall_m: WallOpt = None,
    clutter: ClutterOpt = None,
    aisle_m: AisleOpt = None,
    shelf_depth_m: ShelfDepthOpt = None,
    shelf_length_m: ShelfLengthOpt = None,
    cross_aisle_m: CrossAisleOpt = None,
    margin_m: MarginOpt = None,
    gaps: GapsOpt = None,
    block_m: BlockOpt = None,
    street_m: StreetOpt = None,
    alley_m: AlleyOpt = None,
    park_share: ParkOpt = None,
    fill: FillOpt = None,
    smoothing: SmoothingOpt = None,
    feature_m: FeatureOpt = None,
    passage_m: PassageOpt = None,
    min_cavern_m2: CavernOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            help="Write the map here: FILE.map (MovingAI) or FILE.yaml (ROS map_server, with "
            "FILE.pgm beside it); checked before the map is made. Without it only the "
            "statistics are printed."
        ),
    ] = None,
    fmt: Annotated[
        str | None,
        typer.Option(
            "--format",
            help="movingai or ros (default: from the --out file's ending; it must agree).",
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the statistics as one JSON object.")
    ] = False,
) -> None:
    """Generate a map from a seed, print its statistics and optionally write it to a file.

    Statistics: free area, obstacle share, mean corridor width (the free space's local width,
    the diameter of the widest free disc holding a point, averaged over the free area), the
    generator's counts (rooms, racks, blocks, caverns), the map's fingerprint (a hash of the
    grid, as results record it) and whether the free space is one component for the robot.
    """
    from searchtrack.files import check_output_file
    from searchtrack.world.generators import generate
    from searchtrack.world.map_stats import map_stats
    from searchtrack.world.writers import FORMATS, format_of, save_movingai, save_ros

    given = _given(locals())
    params = generator_options(kind, size, resolution, robot_radius, given)
    target = None
    if fmt is not None and fmt not in FORMATS:
        raise ConfigError(f"--format {fmt!r}: known formats are {', '.join(FORMATS)}")
    if out is not None:
        suffixes = [s for f, ss in FORMATS.items() for s in ss if fmt in (None, f)]
        target = check_output_file(out, "--out", suffixes)
        fmt = format_of(target)
    elif fmt is not None:
        raise ConfigError("--format needs --out")
    made = generate(kind, seed, params)
    grid_map = made.map
    stats = map_stats(grid_map, made.params.robot_radius_m)
    written: list[Path] = []
    if target is not None:
        written = (
            [save_movingai(grid_map, target)]
            if fmt == "movingai"
            else list(save_ros(grid_map, target))
        )
    if as_json:
        h, w = grid_map.shape
        typer.echo(
            json.dumps(
                {
                    "name": grid_map.name,
                    "kind": kind,
                    "seed": seed,
                    "params": made.params.model_dump(),
                    "fingerprint": grid_map.fingerprint(),
                    "cells": f"{w}x{h}",
                    **stats.as_dict(),
                    "features": made.features,
                    "filled_cells": made.filled_cells,
                    "files": [str(p) for p in written],
                }
            )
        )
        return
    for line in describe_map(grid_map, stats, made.features):
        typer.echo(line)
    if written:
        note = (
            f" (MovingAI has no scale: load it with --resolution {grid_map.resolution_m:g})"
            if fmt == "movingai"
            else ""
        )
        typer.echo(f"wrote {', '.join(str(p) for p in written)}{note}")


def describe_map(
    grid_map: OccupancyMap, stats: MapStats, features: dict[str, int] | None = None
) -> list[str]:
    """The lines ``maps generate`` prints about a map."""
    h, w = grid_map.shape
    lines = [
        f"{grid_map.name}: {stats.width_m:g} x {stats.height_m:g} m ({w} x {h} cells of "
        f"{grid_map.resolution_m:g} m), fingerprint {grid_map.fingerprint()}",
        f"  free area            {stats.free_area_m2:.1f} m²",
        f"  obstacles            {100 * stats.obstacle_share:.1f} %",
        f"  mean corridor width  {stats.mean_corridor_width_m:.2f} m (local width, mean over the "
        "free area)",
    ]
    for name, count in (features or {}).items():
        lines.append(f"  {name:<20} {count}")
    joined = (
        "yes: one free component"
        if stats.components == 1
        else f"no: {stats.components} free components"
    )
    lines.append(f"  connected            {joined} for a robot of radius {stats.radius_m:g} m")
    return lines


# ---------------------------------------------------------------------------------- show
@app.command("show")
def show_cmd(
    source: Annotated[
        str,
        typer.Argument(
            help="A map file (.map, .yaml, image), a built-in environment name (see "
            "'searchtrack maps') or a generator (office, warehouse, city, cave; with --seed "
            "and its options). 'warehouse' alone is the built-in environment; with --seed "
            "or a generator option, the generator's map.",
            metavar="FILE|ENV|GENERATOR",
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            help="The picture: FILE.png, .pdf or .svg, or a folder (it gets map.png); checked "
            "before the map is loaded or made."
        ),
    ],
    seed: Annotated[
        int | None, typer.Option(min=0, help="Seed of a generated map [default: 0].")
    ] = None,
    size: SizeOpt = None,
    resolution: ResolutionOpt = None,
    robot_radius: RadiusOpt = None,
    rooms: RoomsOpt = None,
    corridor_m: CorridorOpt = None,
    door_m: DoorOpt = None,
    wall_m: WallOpt = None,
    clutter: ClutterOpt = None,
    aisle_m: AisleOpt = None,
    shelf_depth_m: ShelfDepthOpt = None,
    shelf_length_m: ShelfLengthOpt = None,
    cross_aisle_m: CrossAisleOpt = None,
    margin_m: MarginOpt = None,
    gaps: GapsOpt = None,
    block_m: BlockOpt = None,
    street_m: StreetOpt = None,
    alley_m: AlleyOpt = None,
    park_share: ParkOpt = None,
    fill: FillOpt = None,
    smoothing: SmoothingOpt = None,
    feature_m: FeatureOpt = None,
    passage_m: PassageOpt = None,
    min_cavern_m2: CavernOpt = None,
) -> None:
    """Draw a map with a scale bar in metres: a map file, a built-in environment, or a
    generated map. Obstacles are dark; light grey marks what the planner keeps a robot of
    --robot-radius (default 0.2 m) out of."""
    from searchtrack.world.builtin import BUILTIN_ENVS, load_env
    from searchtrack.world.generators import GENERATORS, generate
    from searchtrack.world.loaders import load_map
    from searchtrack.world.picture import draw_map, picture_path

    given = _given(locals())
    target = picture_path(out)
    generator_only = [f for f, v in given.items() if v is not None]
    generator_only += [f for f, v in (("--seed", seed), ("--size", size)) if v is not None]
    # A name that is both a built-in environment and a generator (warehouse) means the
    # environment unless a generator option says otherwise.
    if source in GENERATORS and (source not in BUILTIN_ENVS or generator_only):
        params = generator_options(source, size, resolution, robot_radius, given)
        made = generate(source, seed or 0, params)
        grid_map, radius = made.map, made.params.robot_radius_m
    else:
        if generator_only:
            raise ConfigError(
                f"{', '.join(generator_only)}: only for generated maps "
                f"({', '.join(GENERATORS)}), not {source!r}"
            )
        radius = 0.2 if robot_radius is None else robot_radius
        if source in BUILTIN_ENVS:
            if resolution is not None:
                raise ConfigError("--resolution applies to map files and generated maps only")
            grid_map = load_env(source)
        elif Path(source).exists() or Path(source).suffix:
            grid_map = load_map(source, resolution)
        else:
            raise ConfigError(
                f"unknown map {source!r}: not a file, a built-in environment "
                f"({', '.join(BUILTIN_ENVS)}) or a generator ({', '.join(GENERATORS)})"
            )
    w_m, h_m = grid_map.size_m
    title = f"{grid_map.name}: {w_m:g} x {h_m:g} m, fingerprint {grid_map.fingerprint()}"
    written = draw_map(grid_map, target, title, blocked=grid_map.inflated(radius))
    typer.echo(f"picture written to {written}")
