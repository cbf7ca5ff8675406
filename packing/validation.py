"""Input checks for ``packing`` (the one validation helper of this package).

Every public function of ``packing`` validates its arguments here before any kernel runs.  A bad
value raises :class:`InputError` (a ``ValueError``) whose message names the argument, the
offending value (and its index for arrays) and what is allowed, e.g.
``radii must be > 0, got -0.5 at index 3``.  The command line prints that one line and exits
non-zero.  Higher packages (``forces``, ``stats``, ``entropy``) raise the same class from their own
validation helpers so callers catch one exception type.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np


class InputError(ValueError):
    """A bad argument or file: the message says which value and what is allowed."""


def choice(name, value, allowed):
    if value not in allowed:
        raise InputError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


def integer(name, value, *, minimum=None, maximum=None):
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise InputError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise InputError(f"{name} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise InputError(f"{name} must be <= {maximum}, got {value}")
    return value


def real(name, value, *, positive=False, nonnegative=False, minimum=None, maximum=None,
         open_min=False):
    if isinstance(value, bool) or not isinstance(value, Real):
        raise InputError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{name} must be finite, got {value!r}")
    if positive and not value > 0:
        raise InputError(f"{name} must be > 0, got {value!r}")
    if nonnegative and value < 0:
        raise InputError(f"{name} must be >= 0, got {value!r}")
    if minimum is not None:
        if open_min and not value > minimum:
            raise InputError(f"{name} must be > {minimum}, got {value!r}")
        if not open_min and value < minimum:
            raise InputError(f"{name} must be >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise InputError(f"{name} must be <= {maximum}, got {value!r}")
    return value


def array(name, value, *, shape, dtype=np.float64, finite=True, positive=False,
          nonnegative=False):
    """Convert to a C-contiguous array of ``dtype`` and check shape and values.

    ``shape`` is a tuple whose entries are ints or ``None`` (any length); ``finite``,
    ``positive`` and ``nonnegative`` ask every entry to be finite, > 0 and >= 0.
    """
    if np.iscomplexobj(value):
        raise InputError(f"{name} must be real numbers, got a complex array")
    try:
        with np.errstate(all="ignore"):
            arr = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{name} must be a numeric array, got {type(value).__name__}: "
                         f"{msg}") from None
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and arr.size and not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr.ravel()))[0]
        idx = tuple(int(k) for k in np.unravel_index(bad, arr.shape))
        idx = idx[0] if len(idx) == 1 else idx
        raise InputError(f"{name} must be finite, got {arr.ravel()[bad].item()!r} at index {idx}")
    if positive and arr.size and not np.all(arr > 0):
        bad = np.flatnonzero(~(arr.ravel() > 0))[0]
        idx = tuple(int(k) for k in np.unravel_index(bad, arr.shape))
        idx = idx[0] if len(idx) == 1 else idx
        raise InputError(f"{name} must be > 0, got {arr.ravel()[bad].item()!r} at index {idx}")
    if nonnegative and arr.size and not np.all(arr >= 0):
        bad = np.flatnonzero(~(arr.ravel() >= 0))[0]
        idx = tuple(int(k) for k in np.unravel_index(bad, arr.shape))
        idx = idx[0] if len(idx) == 1 else idx
        raise InputError(f"{name} must be >= 0, got {arr.ravel()[bad].item()!r} at index {idx}")
    return np.ascontiguousarray(arr)


def frozen(a) -> np.ndarray:
    """A C-contiguous, read-only view of ``a`` (the arrays of hgrain's frozen dataclasses)."""
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def pressure_pair(name, value) -> tuple:
    """(σ_xx, σ_yy) of a pressure target: a float p_t gives (p_t, p_t); a pair is taken as the
    two pistons' loads per length (each > 0, finite)."""
    if isinstance(value, (tuple, list, np.ndarray)):
        if len(value) != 2:
            raise InputError(f"{name} must be a number or a pair (sigma_xx, sigma_yy), got "
                             f"{len(value)} values")
        return (real(f"{name}[0]", value[0], positive=True),
                real(f"{name}[1]", value[1], positive=True))
    p = real(name, value, positive=True)
    return (p, p)
