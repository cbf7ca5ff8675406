"""numba kernels: the cone of balanced non-negative forces of a grain with four contacts
(docs/physics.md §6), in its two normalisations (plain arrays in and out, status codes out).

For ccw gaps Δ₁..Δ₄ (sum 2π, every gap < π) the balanced forces f >= 0 form a two-dimensional cone
whose two extreme rays each load three contacts, with forces ∝ the sines of the gaps opposite
them (Lami).  :func:`cone_rays` (a batch of grains, for :mod:`stats.grains`) scales each ray to
unit length and returns the load map K of the cone coordinates.  The recursion sampler has its
own form for one angle set (unit force sum, six trigonometric calls by angle addition;
``entropy.recursion._kernels_cone``); the two agree to rounding (tests/test_recursion.py checks the
sampler's rays against a naive solve) and are kept apart because merging them would change the
last bits of one of their users.
"""

from __future__ import annotations

import math

import numpy as np

from packing.jit import njit
from stats.angles import TWO_PI
from stats._kernels import CONE_NOT_SPANNING, CONE_OK, CONE_SINGULAR, wrap_angle


@njit
def cone_rays(theta_sorted, rays, kmat, detk, status, rtol_singular):
    """Extreme rays of the cone of balanced forces >= 0 for angles (n, 4) in ccw order.

    The rows must be in counterclockwise order starting from any contact (ascending, or the
    labelled-first-contact order); gaps are taken modulo 2π.  With ccw gaps Δ₁..Δ₄
    (Δ₄ = 2π − Δ₁ − Δ₂ − Δ₃), the cone is two-dimensional when every gap is
    < π.  Each extreme ray is the balance of three contacts (Lami: the force on each is ∝ the sine
    of the gap between the other two): ray A on {1, 2, 3} if Δ₁ + Δ₂ > π else on {3, 4, 1};
    ray B on {2, 3, 4} if Δ₂ + Δ₃ > π else on {4, 1, 2}.  Rays are unit vectors in R⁴.  ``kmat``
    (2x2) maps cone coordinates (a, b) to loads: (w_x, w_y) = K (a, b), K = ½ B [r_A r_B];
    ``detk`` is det K (signed).  At a tie (a gap sum exactly π) both choices give the same
    two-contact ray.
    """
    n = theta_sorted.shape[0]
    d = np.empty(4)
    ra = np.empty(4)
    rb = np.empty(4)
    for g in range(n):
        d[0] = wrap_angle(theta_sorted[g, 1] - theta_sorted[g, 0])
        d[1] = wrap_angle(theta_sorted[g, 2] - theta_sorted[g, 1])
        d[2] = wrap_angle(theta_sorted[g, 3] - theta_sorted[g, 2])
        d[3] = TWO_PI - (d[0] + d[1] + d[2])
        dmax = max(max(d[0], d[1]), max(d[2], d[3]))
        for i in range(4):
            ra[i] = 0.0
            rb[i] = 0.0
        if dmax >= math.pi:
            status[g] = CONE_NOT_SPANNING
            for i in range(4):
                rays[g, 0, i] = 0.0
                rays[g, 1, i] = 0.0
            kmat[g, 0, 0] = 0.0
            kmat[g, 0, 1] = 0.0
            kmat[g, 1, 0] = 0.0
            kmat[g, 1, 1] = 0.0
            detk[g] = 0.0
            continue
        if d[0] + d[1] > math.pi:          # triple (1, 2, 3), gaps (Δ1, Δ2, Δ3 + Δ4)
            ra[0] = math.sin(d[1])
            ra[1] = math.sin(d[2] + d[3])
            ra[2] = math.sin(d[0])
        else:                              # triple (3, 4, 1), gaps (Δ3, Δ4, Δ1 + Δ2)
            ra[2] = math.sin(d[3])
            ra[3] = math.sin(d[0] + d[1])
            ra[0] = math.sin(d[2])
        if d[1] + d[2] > math.pi:          # triple (2, 3, 4), gaps (Δ2, Δ3, Δ4 + Δ1)
            rb[1] = math.sin(d[2])
            rb[2] = math.sin(d[3] + d[0])
            rb[3] = math.sin(d[1])
        else:                              # triple (4, 1, 2), gaps (Δ4, Δ1, Δ2 + Δ3)
            rb[3] = math.sin(d[0])
            rb[0] = math.sin(d[1] + d[2])
            rb[1] = math.sin(d[3])
        na = 0.0
        nbn = 0.0
        for i in range(4):
            na += ra[i] * ra[i]
            nbn += rb[i] * rb[i]
        na = math.sqrt(na)
        nbn = math.sqrt(nbn)
        k00 = 0.0
        k01 = 0.0
        k10 = 0.0
        k11 = 0.0
        for i in range(4):
            ra[i] /= na
            rb[i] /= nbn
            rays[g, 0, i] = ra[i]
            rays[g, 1, i] = rb[i]
            ac = abs(math.cos(theta_sorted[g, i]))
            asn = abs(math.sin(theta_sorted[g, i]))
            k00 += 0.5 * ac * ra[i]
            k01 += 0.5 * ac * rb[i]
            k10 += 0.5 * asn * ra[i]
            k11 += 0.5 * asn * rb[i]
        kmat[g, 0, 0] = k00
        kmat[g, 0, 1] = k01
        kmat[g, 1, 0] = k10
        kmat[g, 1, 1] = k11
        det = k00 * k11 - k01 * k10
        detk[g] = det
        scale = k00 * k00 + k01 * k01 + k10 * k10 + k11 * k11
        status[g] = CONE_SINGULAR if abs(det) <= rtol_singular * scale else CONE_OK


@njit
def cone_coordinates(forces_sorted, rays, coords, residual):
    """Least-squares cone coordinates (a, b) with f ≈ a r_A + b r_B, per grain (n, 4) -> (n, 2).

    The 2x2 normal equations [[1, ρ], [ρ, 1]] (a, b) = (r_A·f, r_B·f), ρ = r_A·r_B, are solved
    directly (unit rays; |ρ| < 1 because the two rays have different supports).  ``residual`` is
    |f − a r_A − b r_B|, i.e. the part of f that is not balanced.
    """
    n = forces_sorted.shape[0]
    for g in range(n):
        rho = 0.0
        pa = 0.0
        pb = 0.0
        for i in range(4):
            rho += rays[g, 0, i] * rays[g, 1, i]
            pa += rays[g, 0, i] * forces_sorted[g, i]
            pb += rays[g, 1, i] * forces_sorted[g, i]
        den = 1.0 - rho * rho
        a = (pa - rho * pb) / den
        b = (pb - rho * pa) / den
        coords[g, 0] = a
        coords[g, 1] = b
        r2 = 0.0
        for i in range(4):
            e = forces_sorted[g, i] - a * rays[g, 0, i] - b * rays[g, 1, i]
            r2 += e * e
        residual[g] = math.sqrt(r2)
