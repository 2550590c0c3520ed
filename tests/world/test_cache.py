"""The disk cache of map-derived arrays: round trip, keys, damage, unwritable folders."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from searchtrack.sim.world import seal
from searchtrack.world import BeliefGeometry, GridPlanner, OccupancyMap, cache
from searchtrack.world.cache import cache_root, cached_arrays, entry_name
from searchtrack.world.planner import CellGraph


def small_map(res: float = 0.4, origin=(0.0, 0.0)) -> OccupancyMap:
    occ = np.zeros((24, 30), dtype=bool)
    occ[3:18, 10] = True
    occ[np.arange(8) + 12, np.arange(8) + 16] = True
    return OccupancyMap(occ, res, origin, "small")


@pytest.fixture
def cache_dir(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv(cache.ENV_VAR, str(folder))
    return folder


class Counting:
    """A builder that counts its calls."""

    def __init__(self, arrays: dict[str, np.ndarray]) -> None:
        self.arrays, self.calls = arrays, 0

    def __call__(self) -> dict[str, np.ndarray]:
        self.calls += 1
        return {k: v.copy() for k, v in self.arrays.items()}


def arrays_of(obj) -> dict[str, np.ndarray]:
    out = {k: v for k, v in vars(obj).items() if isinstance(v, np.ndarray)}
    if isinstance(obj, GridPlanner):
        out |= {f"graph.{k}": getattr(obj.graph, k) for k in ("data", "indices", "indptr")}
    return out


def assert_same(a, b) -> None:
    x, y = arrays_of(a), arrays_of(b)
    assert x.keys() == y.keys()
    for k in x:
        assert x[k].dtype == y[k].dtype, k
        np.testing.assert_array_equal(x[k], y[k], err_msg=k)


# ---------------------------------------------------------------------- location
def test_location_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path / "here"))
    assert cache_root() == tmp_path / "here"
    for off in ("off", "OFF", "0", "false", "none"):
        monkeypatch.setenv(cache.ENV_VAR, off)
        assert cache_root() is None
    monkeypatch.delenv(cache.ENV_VAR)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "searchtrack"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_root() == tmp_path / "home" / ".cache" / "searchtrack"


# ---------------------------------------------------------------------- round trip
def test_geometry_and_planner_round_trip(cache_dir, monkeypatch):
    m = small_map()
    geom, planner = BeliefGeometry(m, 1.0, 4.0, True), GridPlanner(m, 0.2)
    entries = sorted(p.name.split("-")[0] for p in cache_dir.iterdir())
    assert entries == ["belief", "planner"]

    # A second build reads the entry: building again would fail.
    def no_build(*args):
        raise AssertionError("built although cached")

    monkeypatch.setattr(BeliefGeometry, "_build_arrays", no_build)
    monkeypatch.setattr(GridPlanner, "_build_arrays", staticmethod(no_build))
    m2 = small_map()  # equal content, a new object (no in-process cache)
    geom2, planner2 = BeliefGeometry(m2, 1.0, 4.0, True), GridPlanner(m2, 0.2)
    assert_same(geom, geom2)
    assert_same(planner, planner2)
    assert (geom2.n_cells, geom2.shape, planner2.n_nodes) == (
        geom.n_cells,
        geom.shape,
        planner.n_nodes,
    )
    np.testing.assert_array_equal(geom2.range_cuts([2.0, 4.0]), geom.range_cuts([2.0, 4.0]))
    d1, p1 = planner.distances(np.array([0]), predecessors=True)
    d2, p2 = planner2.distances(np.array([0]), predecessors=True)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(p1, p2)


def test_road_map_round_trip_with_its_detour_edges(cache_dir, monkeypatch):
    """A wall with a 0.4 m door between 1 m belief cells: the road map needs detour edges, and
    the second build reads them back from the entry, the same edges and waypoints."""
    occ = np.zeros((30, 30), dtype=bool)
    occ[:, 14:17] = True
    occ[20, 14:17] = False  # a door one grid cell wide
    m = OccupancyMap(occ, 0.4, (0.0, 0.0), "door")
    planner, geom = GridPlanner(m, 0.2), BeliefGeometry(m, 1.0, 4.0, True)
    graph = CellGraph(planner, geom)
    assert graph.detours
    assert "roadmap" in {p.name.split("-")[0] for p in cache_dir.iterdir()}

    def no_build(*args):
        raise AssertionError("built although cached")

    monkeypatch.setattr(CellGraph, "_build_arrays", no_build)
    m2 = OccupancyMap(occ.copy(), 0.4, (0.0, 0.0), "door")
    graph2 = CellGraph(GridPlanner(m2, 0.2), BeliefGeometry(m2, 1.0, 4.0, True))
    for k in ("data", "indices", "indptr"):
        a, b = getattr(graph.graph, k), getattr(graph2.graph, k)
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    assert graph.detours.keys() == graph2.detours.keys()
    for key, pts in graph.detours.items():
        np.testing.assert_array_equal(pts, graph2.detours[key])
    d1, p1 = graph.distances(np.array([0]), predecessors=True)
    d2, p2 = graph2.distances(np.array([0]), predecessors=True)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(p1, p2)
    far = int(np.argmax(np.where(np.isfinite(d1), d1, -1.0)))
    np.testing.assert_array_equal(
        graph.path(geom.cell_xy[0], p1, far), graph2.path(geom.cell_xy[0], p2, far)
    )


def test_large_arrays_are_memory_mapped_read_only_and_seal(cache_dir, monkeypatch):
    monkeypatch.setattr(cache, "MMAP_MIN_BYTES", 0)
    m = small_map()
    built = BeliefGeometry(m, 1.0, 4.0, True)
    loaded = BeliefGeometry(small_map(), 1.0, 4.0, True)
    planner = GridPlanner(small_map(), 0.2)
    planner = GridPlanner(small_map(), 0.2)
    assert isinstance(loaded.fp_cells.base, np.memmap)
    assert isinstance(planner.graph.indices.base, np.memmap)
    for obj in (built, loaded, planner):
        for name, a in arrays_of(obj).items():
            assert not a.flags.writeable, name
    seal(loaded, planner)  # the engine's sealing accepts memory-mapped arrays
    assert_same(built, loaded)
    with pytest.raises(ValueError):
        loaded.fp_dist[0] = 1.0


def test_cache_off_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.ENV_VAR, "off")
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    builder = Counting({"x": np.arange(5)})
    for _ in range(2):
        out = cached_arrays("test", small_map(), {}, builder)
    assert builder.calls == 2
    np.testing.assert_array_equal(out["x"], np.arange(5))
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------- keys
def test_changed_map_or_parameter_misses(cache_dir, monkeypatch):
    base = small_map()
    params = {"resolution_m": 1.0, "max_range_m": 8.0, "occlusion": True}
    name = entry_name("belief", base, params)
    flipped = base.occupied.copy()
    flipped[0, 0] = True
    others = [
        entry_name("belief", OccupancyMap(flipped, 0.4), params),
        entry_name("belief", OccupancyMap(np.zeros((30, 24), dtype=bool), 0.4), params),
        entry_name("belief", small_map(res=0.5), params),
        entry_name("belief", small_map(origin=(0.0, 1.0)), params),
        entry_name("planner", base, params),
        *(
            entry_name("belief", base, params | {k: v})
            for k, v in (("resolution_m", 0.5), ("max_range_m", 8.0001), ("occlusion", False))
        ),
    ]
    assert len({name, *others}) == len(others) + 1
    # Equal values of another type hit.
    same = {"resolution_m": np.float64(1.0), "max_range_m": 8, "occlusion": np.bool_(True)}
    assert entry_name("belief", base, same) == name
    # Name and source are not content: the same grid under another name hits.
    renamed = OccupancyMap(base.occupied, 0.4, (0.0, 0.0), "other", "elsewhere")
    assert entry_name("belief", renamed, params) == name
    monkeypatch.setattr(cache, "FORMAT_VERSION", cache.FORMAT_VERSION + 1)
    assert entry_name("belief", base, params) != name


def test_builds_happen_once_per_key(cache_dir):
    m = small_map()
    geom = BeliefGeometry(m, 1.0, 4.0, True)
    for args in ((1.0, 4.0, True), (1.0, 4.0, False), (1.0, 5.0, True), (0.8, 4.0, True)):
        other = BeliefGeometry(small_map(), *args)
        if args == (1.0, 4.0, True):
            assert_same(geom, other)
        else:
            assert other.fp_cells.size != geom.fp_cells.size
    GridPlanner(m, 0.2)
    GridPlanner(m, 0.5)
    GridPlanner(small_map(origin=(1.0, 0.0)), 0.2)
    assert len(list(cache_dir.glob("belief-*"))) == 4
    assert len(list(cache_dir.glob("planner-*"))) == 3


# ---------------------------------------------------------------------- damage
def damage_truncate(folder: Path) -> None:
    path = folder / "x.npy"
    path.write_bytes(path.read_bytes()[:-8])


def damage_garbage(folder: Path) -> None:
    (folder / "x.npy").write_bytes(b"not an array at all")


def damage_missing(folder: Path) -> None:
    (folder / "x.npy").unlink()


def damage_meta(folder: Path) -> None:
    (folder / "meta.json").write_text("{")


def damage_shape(folder: Path) -> None:
    np.save(folder / "x.npy", np.arange(3))


@pytest.mark.parametrize(
    "damage", [damage_truncate, damage_garbage, damage_missing, damage_meta, damage_shape]
)
@pytest.mark.parametrize("mmap", [True, False])
def test_damaged_entry_is_rebuilt_and_replaced(cache_dir, monkeypatch, damage, mmap):
    monkeypatch.setattr(cache, "MMAP_MIN_BYTES", 0 if mmap else 1 << 40)
    m = small_map()
    builder = Counting({"x": np.arange(1000, dtype=np.int64), "y": np.ones((3, 4))})
    cached_arrays("test", m, {"p": 1}, builder)
    (folder,) = cache_dir.glob("test-*")
    damage(folder)
    out = cached_arrays("test", m, {"p": 1}, builder)
    assert builder.calls == 2
    np.testing.assert_array_equal(out["x"], np.arange(1000))
    again = cached_arrays("test", m, {"p": 1}, builder)
    assert builder.calls == 2  # the rebuilt entry was stored
    np.testing.assert_array_equal(again["x"], np.arange(1000))
    assert [p.name for p in cache_dir.iterdir()] == [folder.name]  # no leftovers


def test_damaged_geometry_entry_is_rebuilt(cache_dir):
    geom = BeliefGeometry(small_map(), 1.0, 4.0, True)
    (folder,) = cache_dir.glob("belief-*")
    (folder / "fp_cells.npy").write_bytes(b"\x93NUMPY garbage")
    meta = json.loads((folder / "meta.json").read_text())
    assert "fp_cells" in meta["arrays"]
    assert_same(geom, BeliefGeometry(small_map(), 1.0, 4.0, True))


def test_entry_written_meanwhile_by_another_process_is_kept(cache_dir):
    m = small_map()
    builder = Counting({"x": np.arange(4)})
    root = cache_root()
    assert root is not None
    name = entry_name("test", m, {})
    cache._store(root, name, builder())
    before = (root / name / "x.npy").stat().st_mtime_ns
    cache._store(root, name, builder())  # loses the race: keeps the first
    assert (root / name / "x.npy").stat().st_mtime_ns == before
    assert [p.name for p in root.iterdir()] == [name]


# ---------------------------------------------------------------------- unwritable
def test_unwritable_folder_falls_back_to_memory(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv(cache.ENV_VAR, str(blocker / "cache"))  # cannot be created
    m = small_map()
    geom = BeliefGeometry(m, 1.0, 4.0, True)
    planner = GridPlanner(m, 0.2)
    monkeypatch.setenv(cache.ENV_VAR, "off")
    assert_same(geom, BeliefGeometry(small_map(), 1.0, 4.0, True))
    assert_same(planner, GridPlanner(small_map(), 0.2))
    assert blocker.read_text() == ""
