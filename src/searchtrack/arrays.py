"""``np.unique`` of integer arrays by a sort, for the hot paths.

Since NumPy 2.3, ``np.unique`` without ``return_index``/``return_inverse`` finds the distinct
values by hashing and sorts them afterwards; on the arrays the engine handles (tens to a few
thousand cell indices) that takes 10–15 times as long as sorting them (NumPy 2.4: 88 µs against
6 µs for 1000 values). The functions here return exactly what ``np.unique`` returns for a 1-D
integer array, found by ``np.sort`` / ``np.argsort``.
"""

from __future__ import annotations

import numpy as np


def _distinct(s: np.ndarray) -> np.ndarray:
    """Mask of the first of each run of equal values in sorted ``s``."""
    keep = np.empty(s.size, dtype=bool)
    if s.size:
        keep[0] = True
        np.not_equal(s[1:], s[:-1], out=keep[1:])
    return keep


def unique_ints(a: np.ndarray) -> np.ndarray:
    """``np.unique(a)`` of an integer array: its distinct values, increasing (1-D)."""
    s = np.sort(np.asarray(a).ravel())
    return s[_distinct(s)]


def unique_ints_inverse(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, return_inverse=True)`` of a 1-D integer array: the distinct values and,
    for each entry of ``a``, the index of its value among them."""
    a = np.asarray(a)
    order = np.argsort(a)
    s = a[order]
    keep = _distinct(s)
    inverse = np.empty(a.size, dtype=np.intp)
    inverse[order] = np.cumsum(keep) - 1
    return s[keep], inverse


def unique_ints_first(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, return_index=True)`` of a 1-D integer array: the distinct values and the
    index of each one's first occurrence in ``a``."""
    a = np.asarray(a)
    order = np.argsort(a, kind="stable")
    s = a[order]
    keep = _distinct(s)
    return s[keep], order[keep]
