"""Property tests: whatever a user hands the package, the answer is a valid object or one of our
errors (a :class:`SearchtrackError`, one clear line), never anything else.

Random scenario dictionaries go to :meth:`Scenario.build` (keys drawn mostly from the real
schema, so that validation is reached at every depth, and values of every type); random bytes
go to every loader of a file a user may name or copy in: maps (MovingAI, ROS YAML, images),
replayed trajectories, scenario and sweep files, predictor weights and results stores.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from searchtrack.errors import SearchtrackError
from searchtrack.scenario import Scenario, check_memory

SETTINGS = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

scalars = (
    st.none()
    | st.booleans()
    | st.integers(-(10**12), 10**12)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8)
    | st.sampled_from(["open", "city2", "replay", "range", "none", "camera", "iid", "1e9"])
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner),
    max_leaves=6,
)


def _fields(model: type[BaseModel]) -> dict[str, st.SearchStrategy]:
    """A strategy per field of ``model``: sub-models recursively, plain fields any value."""
    out: dict[str, st.SearchStrategy] = {}
    for name, info in model.model_fields.items():
        sub = info.annotation
        if isinstance(sub, type) and issubclass(sub, BaseModel):
            out[name] = _section(sub) | values
        else:
            out[name] = values
    return out


def _section(model: type[BaseModel]) -> st.SearchStrategy:
    fields = _fields(model)
    known = st.fixed_dictionaries({}, optional=fields)
    return st.builds(lambda d, extra: {**d, **extra}, known, st.dictionaries(st.text(), values))


scenario_dicts = st.fixed_dictionaries({}, optional=_fields(Scenario)) | st.builds(
    lambda d, extra: {**d, **extra},
    st.fixed_dictionaries({}, optional=_fields(Scenario)),
    st.dictionaries(st.text(max_size=6), values, max_size=2),
)


@SETTINGS
@given(scenario_dicts)
@example({"map": {"\n": None}})  # once printed a key with its newline, breaking the line
@example({"method": {"params": {"": None}}})  # once written as TOML that could not be read
@example({"method": {"params": {"a b": 'x\ny\x7f"', "c.d": {"": [1.5, float("inf")]}}}})
def test_scenario_build_gives_a_scenario_or_our_error(data):
    try:
        sc = Scenario.build(data)
    except SearchtrackError as exc:
        assert str(exc).strip() and "\n" not in str(exc)
        return
    assert isinstance(sc, Scenario)
    # A valid scenario survives the TOML written beside every result, and its size is judged.
    assert Scenario.build(tomllib.loads(sc.to_toml())) == sc
    try:
        check_memory(sc, (125, 125), (50.0, 50.0), "open")
    except SearchtrackError:
        pass


def _load_map(path: Path):
    from searchtrack.world.loaders import load_map

    return load_map(path, 0.4)


def _load_trajectories(path: Path):
    from searchtrack.targets.motion import load_trajectories

    return load_trajectories(path)


def _load_scenario(path: Path):
    return Scenario.from_toml(path)


def _load_sweep(path: Path):
    from searchtrack.experiments.spec import load_sweep

    return load_sweep(path)


def _load_weights(path: Path):
    from searchtrack.prediction.lstm import LSTMPredictor

    return LSTMPredictor.from_file(path)


def _load_store(path: Path):
    from searchtrack.experiments.store import ResultStore

    with ResultStore(path, create=False) as store:
        return store.rows(), store.invocations()


LOADERS = {
    "map.map": _load_map,
    "map.yaml": _load_map,
    "map.png": _load_map,
    "map.pgm": _load_map,
    "tracks.npz": _load_trajectories,
    "tracks.csv": _load_trajectories,
    "scenario.toml": _load_scenario,
    "sweep.toml": _load_sweep,
    "weights.npz": _load_weights,
    "results.sqlite": _load_store,
}

# Beginnings that get a loader past its first check: file signatures and plausible text.
PREFIXES = [
    b"",
    b"SQLite format 3\x00",
    b"PK\x03\x04",
    b"\x89PNG\r\n\x1a\n",
    b"P5\n4 4\n255\n",
    b"type octile\nheight 2\nwidth 2\nmap\n",
    b"image: map.pgm\nresolution: 0.1\n",
    b"0,0.0,1.0,1.0\n",
    b"seed = 1\n[agents]\n",
    b'methods = ["random"]\n',
]


@pytest.mark.parametrize("name", list(LOADERS))
def test_every_loader_gives_an_object_or_our_error_on_random_bytes(name, tmp_path):
    loader = LOADERS[name]

    @SETTINGS
    @given(st.sampled_from(PREFIXES), st.binary(max_size=600))
    def check(prefix: bytes, body: bytes) -> None:
        path = tmp_path / name
        path.write_bytes(prefix + body)
        for side in tmp_path.glob("results.sqlite-*"):
            side.unlink()
        before = path.read_bytes()
        try:
            loader(path)
        except SearchtrackError as exc:
            assert str(exc).strip() and "\n" not in str(exc)
        assert path.read_bytes() == before  # a loader never changes what it reads

    check()
