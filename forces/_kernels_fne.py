"""numba kernels of the force-network-ensemble sampler (:mod:`forces.fne`; docs/physics.md §5.2).

Plain C-contiguous float64/int64 arrays in and out, counts instead of exceptions, no Python
objects (docs/README.md, "Layout").  Each kernel walks a hit-and-run chain in place: from the
forces ``f`` (N_c,) it moves along a given direction d to a uniform point of the chord
{f + t d : f + t d ≥ 0}.  The random numbers come from the caller (numpy's Generator), so a
chain is fixed by its seed.
"""

from __future__ import annotations

import numpy as np

from packing.jit import njit


@njit
def _chord(f, d):
    """(t_lo, t_hi): the interval of t with f + t d ≥ 0 on every entry (±inf where unbounded)."""
    lo = -np.inf
    hi = np.inf
    for c in range(f.shape[0]):
        dc = d[c]
        if dc > 0.0:
            t = -f[c] / dc
            if t > lo:
                lo = t
        elif dc < 0.0:
            t = -f[c] / dc
            if t < hi:
                hi = t
    return lo, hi


@njit
def _move(f, d, lo, hi, u):
    """f += t d with t = lo + u (hi − lo); returns the chord length hi − lo (in units of |d|),
    or −1 without a move when the chord is empty, infinite or not a number."""
    width = hi - lo
    if not (width > 0.0 and width < np.inf):
        return -1.0
    t = lo + u * width
    for c in range(f.shape[0]):
        f[c] += t * d[c]
    return width


@njit
def walk_basis(f, basis, which, u, chord):
    """Hit-and-run steps along rows of an orthonormal basis.

    Parameters
    ----------
    f : float64 (N_c,)
        The chain's forces, updated in place.
    basis : float64 (k, N_c)
        Orthonormal rows spanning the null space of the balance matrix.
    which : int64 (s,)
        The row of ``basis`` each of the s steps moves along.
    u : float64 (s,)
        Uniform numbers in [0, 1): the position of each step's point on its chord.
    chord : float64 (s,)
        Out: the chord length of each step (force units, the basis rows having norm 1), −1 for a
        step that could not move.

    Returns
    -------
    int
        The number of steps that could not move (0 in a chain that stays inside the polytope).
    """
    stalled = 0
    for s in range(which.shape[0]):
        d = basis[which[s]]
        lo, hi = _chord(f, d)
        chord[s] = _move(f, d, lo, hi, u[s])
        if chord[s] < 0.0:
            stalled += 1
    return stalled


@njit
def walk_sphere(f, basis, g, u, chord):
    """Hit-and-run steps along isotropic directions of the null space: step s moves along
    d = Σ_j g[s, j] basis[j] (g float64 (s, k), standard normal: d is uniform in direction).
    ``f``, ``basis``, ``u``, ``chord`` and the return value as in :func:`walk_basis`; the chord
    length is in force units (|d| times the chord in units of d)."""
    k, nc = basis.shape
    d = np.empty(nc)
    stalled = 0
    for s in range(g.shape[0]):
        d[:] = 0.0
        for j in range(k):
            gj = g[s, j]
            for c in range(nc):
                d[c] += gj * basis[j, c]
        lo, hi = _chord(f, d)
        width = _move(f, d, lo, hi, u[s])
        if width < 0.0:
            chord[s] = -1.0
            stalled += 1
        else:
            chord[s] = width * np.sqrt(np.sum(d * d))
    return stalled


@njit
def project(f, f_star, basis, out):
    """out = f_* + Zᵀ Z (f − f_*) (basis = Z, float64 (k, N_c), orthonormal rows): the point of
    f_* + span(rows) nearest f, by plain loops in a fixed order."""
    k, nc = basis.shape
    for c in range(nc):
        out[c] = f_star[c]
    for j in range(k):
        y = 0.0
        for c in range(nc):
            y += basis[j, c] * (f[c] - f_star[c])
        for c in range(nc):
            out[c] += y * basis[j, c]


@njit
def orthonormalize(rows):
    """Gram–Schmidt twice (classical, row by row, in place) on ``rows`` float64 (k, n): the rows
    become orthonormal and span what they spanned.  Returns the smallest ratio, over the rows,
    of a row's norm after its projection on the earlier rows to its norm before (0 for a row in
    the span of the earlier ones: a rank check)."""
    k, n = rows.shape
    worst = np.inf
    coef = np.empty(k)
    for i in range(k):
        before = np.sqrt(np.sum(rows[i] * rows[i]))
        for _ in range(2):
            for j in range(i):
                acc = 0.0
                for c in range(n):
                    acc += rows[j, c] * rows[i, c]
                coef[j] = acc
            for j in range(i):
                for c in range(n):
                    rows[i, c] -= coef[j] * rows[j, c]
        after = np.sqrt(np.sum(rows[i] * rows[i]))
        ratio = after / before if before > 0.0 else 0.0
        if ratio < worst:
            worst = ratio
        if after > 0.0:
            for c in range(n):
                rows[i, c] /= after
    return worst
