"""The Predictor contract, checked on every registered predictor."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.prediction import (
    DT_S,
    FUTURE_STEPS,
    PAST_STEPS,
    PredictionInputError,
    Predictor,
    available_predictors,
    load_predictor,
)

NAMES = available_predictors()


def curved_histories(n: int, seed: int = 0) -> np.ndarray:
    """n walkers on gentle arcs at 0.3–1.2 m/s, anywhere in a 100 m square."""
    rng = np.random.default_rng(seed)
    t = np.arange(PAST_STEPS) * DT_S
    speed = rng.uniform(0.3, 1.2, n)[:, None]
    heading = rng.uniform(-np.pi, np.pi, n)[:, None] + rng.uniform(-0.3, 0.3, n)[:, None] * t
    step = np.stack([np.cos(heading), np.sin(heading)], axis=-1) * (speed * DT_S)[..., None]
    return rng.uniform(-50, 50, (n, 1, 2)) + np.cumsum(step, axis=1)


@pytest.fixture(scope="module", params=NAMES)
def predictor(request) -> Predictor:
    return load_predictor(request.param)


def test_registry_holds_the_required_names():
    assert set(NAMES) >= {
        "lstm",
        "lstm-drift",
        "cv",
        "gp-matern",
        "gp-rbf",
        "gp-rq",
        "gp-exp",
        "gp-linear",
    }


def test_is_a_predictor_with_its_registry_name(predictor):
    assert isinstance(predictor, Predictor)
    assert predictor.name in NAMES


def test_output_shape_and_finiteness(predictor):
    hist = curved_histories(4)
    out = predictor.predict(hist)
    assert out.shape == (4, FUTURE_STEPS, 2)
    assert out.dtype == np.float64
    assert np.isfinite(out).all()


def test_accepts_lists_and_empty_batches(predictor):
    hist = curved_histories(1)
    np.testing.assert_allclose(predictor.predict(hist.tolist()), predictor.predict(hist))
    assert predictor.predict(np.zeros((0, PAST_STEPS, 2))).shape == (0, FUTURE_STEPS, 2)


def test_rows_are_independent(predictor):
    hist = curved_histories(3, seed=1)
    batch = predictor.predict(hist)
    single = predictor.predict(hist[1:2])
    np.testing.assert_allclose(batch[1:2], single, atol=1e-6)


def test_does_not_modify_its_input(predictor):
    hist = curved_histories(2)
    before = hist.copy()
    predictor.predict(hist)
    np.testing.assert_array_equal(hist, before)


def test_translation_equivariant(predictor):
    hist = curved_histories(3, seed=2)
    shift = np.array([37.5, -12.25])
    # The GPs fit the history relative to its last point, rounded to a nanometre, so they
    # see the same data wherever it lies; the LSTM runs in float32: a micrometre.
    np.testing.assert_allclose(
        predictor.predict(hist + shift), predictor.predict(hist) + shift, atol=1e-6
    )


def test_prediction_starts_near_the_last_point(predictor):
    # The first predicted point is 0.2 s ahead: within 2 m/s · 0.2 s of the last observation.
    hist = curved_histories(5, seed=3)
    out = predictor.predict(hist)
    assert np.linalg.norm(out[:, 0] - hist[:, -1], axis=-1).max() < 0.4


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((3, PAST_STEPS, 3)),
        np.zeros((3, PAST_STEPS - 1, 2)),
        np.zeros((PAST_STEPS, 2)),
        np.zeros((2, 3, PAST_STEPS, 2)),
        "not an array",
        [[1, 2], [3]],
    ],
    ids=["3d-points", "9-steps", "no-batch-axis", "4d", "string", "ragged"],
)
def test_bad_shapes_are_rejected(predictor, bad):
    with pytest.raises(PredictionInputError) as info:
        predictor.predict(bad)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_values_are_rejected(predictor, value):
    hist = curved_histories(3)
    hist[1, 4, 0] = value
    with pytest.raises(PredictionInputError, match="NaN or inf values in 1 of 3 rows"):
        predictor.predict(hist)
