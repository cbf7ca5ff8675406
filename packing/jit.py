"""The one place where hgrain's numba compilation options live.

Every ``_kernels.py`` in hgrain (``packing``, ``forces``, ``stats``, ``entropy``) decorates its
kernels with :func:`njit` from here, so the options are the same everywhere:

* nopython mode (what ``njit`` means) -- kernels are plain array code, no Python objects;
* ``cache=True`` -- compiled code is cached on disk next to the module, so a second process
  (a test worker, an ensemble worker) does not compile again;
* ``fastmath=False`` -- IEEE semantics are kept: NaN propagates and comparisons keep their
  order, so status codes built on ``x != x`` or ``a < b`` mean what they say;
* ``error_model="numpy"`` -- a division by zero gives inf/NaN (which the kernels check and
  turn into a status code) instead of raising inside compiled code.

Kernels are serial, except the few FIRE passes made twice by :func:`twin`: once serial and
once with ``parallel=True``, from the same source.  Their loops run over a *fixed* number of
chunks (never one per thread) and write one partial sum per chunk, which are then added in chunk
order, so both compiled versions do the same floating-point operations in the same order: a
packing is bitwise the same whatever the thread count, serial or parallel.  Ensembles get their
parallelism from many processes instead.
"""

from __future__ import annotations

import types

import numba

NUMBA_OPTIONS = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)


def njit(func=None, **overrides):
    """``numba.njit`` with hgrain's options (see the module docstring).

    Usable bare (``@njit``) or with overrides (``@njit(inline="always")``).
    """
    options = dict(NUMBA_OPTIONS, **overrides)
    if func is None:
        return lambda f: numba.njit(**options)(f)
    return numba.njit(**options)(func)


def twin(func):
    """(serial, parallel) compilations of one kernel written with ``numba.prange``.

    The parallel one is compiled from a copy of the function under its own name (suffix
    ``_parallel``), so numba's on-disk cache keeps the two apart.
    """
    copy = types.FunctionType(func.__code__, func.__globals__, func.__name__ + "_parallel",
                              func.__defaults__, func.__closure__)
    copy.__qualname__ = func.__qualname__ + "_parallel"
    copy.__doc__ = func.__doc__
    return njit(func), njit(copy, parallel=True)


def variant(func, suffix, **constants):
    """A copy of ``func`` (not yet compiled) that sees module-level names replaced by constants.

    numba freezes global values at compile time, so a branch on such a constant is compiled
    away: one source gives specialised kernels with no test inside their loops.  The copy has
    its own name (``func.__name__ + suffix``), which keeps numba's on-disk cache entries apart.
    """
    env = dict(func.__globals__)
    env.update(constants)
    copy = types.FunctionType(func.__code__, env, func.__name__ + suffix, func.__defaults__,
                              func.__closure__)
    copy.__qualname__ = func.__qualname__ + suffix
    copy.__doc__ = func.__doc__
    return copy
