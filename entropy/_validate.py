"""Input checks for ``entropy`` (raise :class:`packing.validation.InputError`, one line each)."""

from __future__ import annotations

import math

import numpy as np

from packing.validation import InputError, array, choice, integer, real
from stats.angles import TWO_PI, cyclic_gaps

__all__ = ["InputError", "choice", "integer", "real", "array", "angle_rows", "executor",
           "pair"]



def angle_rows(name, value):
    """Check an (n, 4) array of contact angle sets, each in counterclockwise cyclic order.

    Returns the rows as C-contiguous float64 and a boolean mask of the rows that can carry
    stable forces (every gap < pi).
    """
    rows = array(name, value, shape=(None, 4))
    if rows.shape[0] < 1:
        raise InputError(f"{name} must hold at least one angle set, got 0 rows")
    gaps = cyclic_gaps(rows)
    turns = gaps.sum(axis=1) / TWO_PI
    bad = np.flatnonzero(np.abs(turns - 1.0) > 1e-9)
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{name} rows must be in counterclockwise cyclic order, got "
                         f"{rows[i].tolist()!r} at index {i}")
    stable = gaps.max(axis=1) < math.pi
    if not stable.any():
        raise InputError(f"{name} has no angle set that can carry stable forces (every row has "
                         f"a gap >= pi, all contacts in a half-plane), got {rows.shape[0]} rows")
    return rows, stable


def executor(name, value):
    if value is not None and not callable(getattr(value, "submit", None)):
        raise InputError(f"{name} must be None or a concurrent.futures.Executor, got "
                         f"{type(value).__name__}")
    return value


def pair(name, value):
    try:
        a, b = value
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a pair of real numbers, got {value!r}") from None
    return real(f"{name}[0]", a), real(f"{name}[1]", b)
