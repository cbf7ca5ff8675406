"""numba kernels: the splitmix64 random streams of the recursion sampler, one per
(seed, iteration, chunk) (see :mod:`entropy.recursion._kernels` for why per chunk)."""

from __future__ import annotations

import numpy as np

from packing.jit import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_ONE = np.uint64(1)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53


@njit(inline="always")
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(inline="always")
def _uniform(state):
    """splitmix64 step: returns (new state, u) with u uniform on (0, 1]."""
    state = state + _GOLDEN
    z = _mix(state)
    return state, (np.float64(z >> _S11) + 1.0) * _INV53


@njit
def chunk_seed(seed, iteration, chunk):
    """Seed of one chunk's stream from (seed, iteration, chunk) (all non-negative ints)."""
    s = _mix(np.uint64(seed) + _GOLDEN)
    s = _mix(s ^ (np.uint64(iteration) * _M1 + _GOLDEN))
    s = _mix(s ^ (np.uint64(chunk) * _M2 + _GOLDEN))
    return s
