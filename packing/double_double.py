"""Double-double arithmetic: numbers carried as the unevaluated sum hi + lo of two float64.

With |lo| <= ulp(hi)/2 a double-double number has about 106 significant bits, unit roundoff
``U_DD`` = 2^-104 for the operations below (Dekker 1971; the algorithms of Hida, Li and Bailey
2001).  Every operation is built from error-free transforms: :func:`two_sum`, and
:func:`two_prod` by Veltkamp's splitting.  They hold only under IEEE round-to-nearest without
reassociation, so the functions are compiled with :func:`packing.jit.njit`, whose options
exclude fastmath.

They are numba functions meant to be called from numba kernels (``packing``'s decompression
and contact kernels, ``forces``' refined force solve); each returns its result as a
(hi, lo) pair of floats.
"""

from __future__ import annotations

import math

from packing.jit import njit

#: unit roundoff of the double-double operations (2^-104)
U_DD = 2.0 ** -104
SPLITTER = 134217729.0     # 2^27 + 1: Veltkamp's splitting constant for float64


@njit(inline="always")
def two_sum(a, b):
    """(s, e) with s = fl(a + b) and s + e = a + b exactly."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


@njit(inline="always")
def quick_two_sum(a, b):
    """two_sum for |a| >= |b| (or a = 0)."""
    s = a + b
    return s, b - (s - a)


@njit(inline="always")
def _split(a):
    t = SPLITTER * a
    hi = t - (t - a)
    return hi, a - hi


@njit(inline="always")
def two_prod(a, b):
    """(p, e) with p = fl(a b) and p + e = a b exactly (no overflow assumed)."""
    p = a * b
    ah, al = _split(a)
    bh, bl = _split(b)
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


@njit(inline="always")
def dd_add(ah, al, bh, bl):
    """(a + b) in double-double, the accurate (IEEE) form."""
    s, e = two_sum(ah, bh)
    t, f = two_sum(al, bl)
    e += t
    s, e = quick_two_sum(s, e)
    e += f
    return quick_two_sum(s, e)


@njit(inline="always")
def dd_mul(ah, al, bh, bl):
    """a b in double-double."""
    p, e = two_prod(ah, bh)
    e += ah * bl + al * bh
    return quick_two_sum(p, e)


@njit(inline="always")
def dd_div(ah, al, bh, bl):
    """a / b in double-double (three quotient digits)."""
    q1 = ah / bh
    ph, pl = dd_mul(q1, 0.0, bh, bl)
    rh, rl = dd_add(ah, al, -ph, -pl)
    q2 = rh / bh
    ph, pl = dd_mul(q2, 0.0, bh, bl)
    rh, rl = dd_add(rh, rl, -ph, -pl)
    q3 = rh / bh
    q1, q2 = quick_two_sum(q1, q2)
    return dd_add(q1, q2, q3, 0.0)


@njit(inline="always")
def dd_sqrt(ah, al):
    """sqrt(a) in double-double for a >= 0 (Karp's step from the double root)."""
    if ah <= 0.0:
        return 0.0, 0.0
    x = 1.0 / math.sqrt(ah)
    ax = ah * x
    ph, pl = two_prod(ax, ax)
    dh, dl = dd_add(ah, al, -ph, -pl)
    return two_sum(ax, dh * x * 0.5)


@njit(inline="always")
def branch(xh, xl, L, i, j, sx, sy):
    """The branch vector d = x_j + (sx, sy) ∘ L − x_i and its length, in double-double."""
    dxh, dxl = dd_add(xh[j, 0], xl[j, 0], -xh[i, 0], -xl[i, 0])
    ph, pl = two_prod(float(sx), L[0])
    dxh, dxl = dd_add(dxh, dxl, ph, pl)
    dyh, dyl = dd_add(xh[j, 1], xl[j, 1], -xh[i, 1], -xl[i, 1])
    ph, pl = two_prod(float(sy), L[1])
    dyh, dyl = dd_add(dyh, dyl, ph, pl)
    r2h, r2l = dd_mul(dxh, dxl, dxh, dxl)
    qh, ql = dd_mul(dyh, dyl, dyh, dyl)
    r2h, r2l = dd_add(r2h, r2l, qh, ql)
    rh, rl = dd_sqrt(r2h, r2l)
    return dxh, dxl, dyh, dyl, rh, rl


@njit(inline="always")
def wall_branch(xh, xl, L, i, w):
    """(n_x, n_y, h_hi, h_lo): the unit normal from disk i towards wall w (0 left, 1 right,
    2 bottom, 3 top; the walls at 0 and L) and the centre–wall distance h in double-double."""
    if w == 0:
        return -1.0, 0.0, xh[i, 0], xl[i, 0]
    if w == 1:
        hh, hl = dd_add(L[0], 0.0, -xh[i, 0], -xl[i, 0])
        return 1.0, 0.0, hh, hl
    if w == 2:
        return 0.0, -1.0, xh[i, 1], xl[i, 1]
    hh, hl = dd_add(L[1], 0.0, -xh[i, 1], -xl[i, 1])
    return 0.0, 1.0, hh, hl


@njit(inline="always")
def dd_law_force(dh, dl, sh, sl, alpha, kexp):
    """The contact law f = σ^(−k) (δ/σ)^(α−1) at overlap δ = dh + dl and σ = sh + sl, for
    α in {2, 2.5} and k in {0, 1} (:func:`packing.law.force_exponents`); for δ < 0 the law
    continued with its sign, f = −σ^(−k) |δ/σ|^(α−1) (a tension)."""
    xh, xl = dd_div(dh, dl, sh, sl)
    if alpha == 2.5:
        ah, al = (-xh, -xl) if xh < 0.0 else (xh, xl)
        rh, rl = dd_sqrt(ah, al)
        xh, xl = dd_mul(xh, xl, rh, rl)      # x |x|^(1/2): the sign kept
    if kexp == 1.0:
        xh, xl = dd_div(xh, xl, sh, sl)
    return xh, xl
