"""The sort-based ``np.unique`` of integer arrays returns what ``np.unique`` does."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.arrays import unique_ints, unique_ints_first, unique_ints_inverse


def _cases():
    rng = np.random.default_rng(3)
    yield np.zeros(0, dtype=np.int64)
    yield np.array([7])
    yield np.array([5, 5, 5, 5], dtype=np.int32)
    yield np.arange(20)[::-1].copy()
    for n, hi in ((10, 4), (100, 50), (1000, 10**6), (3000, 300)):
        yield rng.integers(-hi, hi, n)
        yield rng.integers(0, hi, n).astype(np.int32)


@pytest.mark.parametrize("a", list(_cases()))
def test_sort_based_unique_equals_numpy(a):
    want = np.unique(a)
    got = unique_ints(a)
    assert got.dtype == want.dtype
    np.testing.assert_array_equal(got, want)

    values, inverse = unique_ints_inverse(a)
    want_v, want_inv = np.unique(a, return_inverse=True)
    np.testing.assert_array_equal(values, want_v)
    np.testing.assert_array_equal(inverse, want_inv)
    np.testing.assert_array_equal(values[inverse], a)

    values, first = unique_ints_first(a)
    want_v, want_first = np.unique(a, return_index=True)
    np.testing.assert_array_equal(values, want_v)
    np.testing.assert_array_equal(first, want_first)  # the first occurrence of each value
