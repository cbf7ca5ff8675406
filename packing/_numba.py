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

Kernels are serial (no ``parallel=True``): a packing is bitwise reproducible for a given seed and
scene whatever the thread count. Ensembles get their parallelism from many processes instead.
"""

from __future__ import annotations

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
