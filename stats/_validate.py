"""Input checks for ``stats`` (the one validation helper of this package).

Every public function of ``stats`` validates its arguments here before any kernel runs and raises
:class:`packing.validation.InputError` (a ``ValueError``) with a one-line message naming the
argument, the offending value (with its index for arrays) and what is allowed, e.g.
``forces must be >= 0, got -0.5 at index (3, 1)``.  The generic helpers of
:mod:`packing.validation` are re-exported so the modules of ``stats`` import from one place.
"""

from __future__ import annotations

import numpy as np

from packing.validation import InputError, array, choice, integer, real

__all__ = ["InputError", "array", "choice", "integer", "real", "first_bad", "nonnegative",
           "positive", "mask", "grain_arrays", "loads", "seed", "workers", "callable_arg",
           "hemisphere_groups"]


def first_bad(arr, ok):
    """(index, value) of the first element of ``arr`` where the boolean array ``ok`` is False."""
    bad = np.flatnonzero(~np.asarray(ok).ravel())[0]
    idx = np.unravel_index(bad, arr.shape)
    idx = int(idx[0]) if len(idx) == 1 else tuple(int(i) for i in idx)
    return idx, arr.ravel()[bad]


def nonnegative(name, arr):
    """Raise unless every entry of ``arr`` is >= 0 (returns ``arr``)."""
    if arr.size and not np.all(arr >= 0):
        idx, val = first_bad(arr, arr >= 0)
        raise InputError(f"{name} must be >= 0, got {float(val)!r} at index {idx}")
    return arr


def positive(name, arr, why=""):
    """Raise unless every entry of ``arr`` is > 0 (returns ``arr``)."""
    if arr.size and not np.all(arr > 0):
        idx, val = first_bad(arr, arr > 0)
        raise InputError(f"{name} must be > 0{why}, got {float(val)!r} at index {idx}")
    return arr


def mask(name, value, n):
    """A boolean selection of length ``n`` (None selects everything)."""
    if value is None:
        return np.ones(n, dtype=bool)
    arr = np.asarray(value)
    if arr.dtype != bool:
        raise InputError(f"{name} must be a boolean array, got dtype {arr.dtype}")
    if arr.shape != (n,):
        raise InputError(f"{name} must have shape ({n},) like the data it selects, got {arr.shape}")
    return arr


def grain_arrays(forces, theta, *, forces_name="forces", theta_name="theta", allow_tensile=False,
                 strictly_positive=False, why=""):
    """Forces and contact angles of Z = 4 grains: two finite float64 arrays of shape (n, 4)."""
    f = array(forces_name, forces, shape=(None, 4))
    t = array(theta_name, theta, shape=(None, 4))
    if f.shape != t.shape:
        raise InputError(f"{forces_name} and {theta_name} must have the same shape, got {f.shape} "
                         f"and {t.shape}")
    if strictly_positive:
        positive(forces_name, f, why)
    elif not allow_tensile:
        nonnegative(forces_name, f)
    return f, t


def loads(wx, wy, n=None):
    """Cartesian loads: two finite, non-negative float64 arrays of equal shape (n,)."""
    x = nonnegative("wx", array("wx", wx, shape=(None,)))
    y = nonnegative("wy", array("wy", wy, shape=(None,)))
    if x.shape != y.shape:
        raise InputError(f"wx and wy must have the same shape, got {x.shape} and {y.shape}")
    if n is not None and x.shape[0] != n:
        raise InputError(f"wx and wy must have one entry per grain ({n}), got {x.shape[0]}")
    return x, y


def seed(value):
    """A seed for numpy.random.default_rng: None, an int >= 0 or a Generator."""
    if value is None or isinstance(value, np.random.Generator):
        return value
    return integer("seed", value, minimum=0)


def workers(value):
    """Threads of a scipy k-NN query: -1 (all cores) or an int >= 1."""
    value = integer("workers", value, minimum=-1)
    if value == 0:
        raise InputError("workers must be -1 (all cores) or >= 1, got 0")
    return value


def callable_arg(name, value):
    """Raise unless ``value`` is callable (returns it)."""
    if not callable(value):
        raise InputError(f"{name} must be callable, got {type(value).__name__}")
    return value


def hemisphere_groups(f, groups, forward_sample, forward_groups, reverse_sample, reverse_groups):
    """Check the group label of each grain row of ``f`` (n, 4) and of each hemisphere sample force.

    Returns (groups, forward_sample, forward_groups, reverse_sample, reverse_groups) as arrays:
    the samples as float64 (m,), the labels as given, each of the length of what it labels.
    """
    g = np.asarray(groups)
    fs = array("forward_sample", forward_sample, shape=(None,))
    rs = array("reverse_sample", reverse_sample, shape=(None,))
    fg = np.asarray(forward_groups)
    rg = np.asarray(reverse_groups)
    for name, lab, arr in (("groups", g, f), ("forward_groups", fg, fs),
                           ("reverse_groups", rg, rs)):
        if lab.shape != (arr.shape[0],):
            raise InputError(f"{name} must have shape ({arr.shape[0]},), got {lab.shape}")
    return g, fs, fg, rs, rg
