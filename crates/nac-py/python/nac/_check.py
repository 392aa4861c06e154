"""Argument checking: the one place where Python values become float64 arrays.

Lists, tuples and integer or float arrays of any memory layout are accepted; other dtypes
(complex, bool, strings, objects) raise ``TypeError`` and a wrong number of dimensions
raises ``ValueError``, both naming the argument. Shapes and values (NaN, ±inf) are checked
by the Rust side, which names the argument too.
"""

from __future__ import annotations

import numbers

import numpy as np

from ._native import NacError


def array(name: str, value, ndim: int) -> np.ndarray:
    """``value`` as a float64 array with ``ndim`` dimensions, or a named error."""
    if value is None:
        raise TypeError(f"{name}: expected an array, got None")
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name}: cannot be read as an array ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name}: expected real numbers, got an array of dtype {arr.dtype}")
    if arr.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-D array, got {arr.ndim}-D with shape {arr.shape}")
    return np.asarray(arr, dtype=np.float64)


def matrix(name: str, value) -> np.ndarray:
    """A 2-D float64 array (a scalar system's 1×1 matrices may be given as ``[[a]]``)."""
    return array(name, value, 2)


def vector(name: str, value) -> np.ndarray:
    """A 1-D float64 array."""
    return array(name, value, 1)


def optional_matrix(name: str, value):
    return None if value is None else matrix(name, value)


def optional_vector(name: str, value):
    return None if value is None else vector(name, value)


def real(name: str, value) -> float:
    """A real number (not a bool), or a named ``TypeError``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected a real number, got {type(value).__name__}")
    return float(value)


def count(name: str, value, minimum: int = 0) -> int:
    """A whole number ≥ ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name}: expected an integer, got {type(value).__name__}")
    if value < minimum:
        raise NacError(f"{name}: must be at least {minimum}, got {value}")
    return int(value)


def seed(name: str, value) -> int:
    """A seed: a whole number in [0, 2**64)."""
    value = count(name, value, 0)
    if value >= 2**64:
        raise NacError(f"{name}: must be below 2**64, got {value}")
    return value
