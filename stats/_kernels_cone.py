"""numba kernels: the cone of balanced non-negative forces of a grain with four contacts
(docs/physics.md §6), in its two normalisations (plain arrays in and out, status codes out).

For ccw gaps Δ₁..Δ₄ (sum 2π, every gap < π) the balanced forces f >= 0 form a two-dimensional cone
whose two extreme rays each load three contacts, with forces ∝ the sines of the gaps opposite
them (Lami).  :func:`cone_rays` (a batch of grains, for :mod:`stats.grains`) scales each ray to
unit length and returns the load map K of the cone coordinates; :func:`cone_rays_unit_sum` (one
angle set, the inner loop of the recursion sampler, :mod:`entropy._kernels`) scales each ray to
unit force sum and takes its sines from six trigonometric calls by angle addition.  The two agree
to rounding (tests/test_recursion.py checks the sampler's rays against a naive solve); they are
kept apart because merging them would change the last bits of one of their users.
"""

from __future__ import annotations

import math

import numpy as np

from packing._numba import njit
from stats._angles import TWO_PI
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


@njit
def cone_rays_unit_sum(d1, d2, d3, d4, r1, r2, sc):
    """Extreme rays of the stable force cone from the four ccw gaps (radians).

    Writes the two rays (unit force sum) into ``r1``, ``r2`` (contact order 1..4) and
    (sin, cos) of d1, d2, d3 into ``sc`` (for the caller's absolute angles); returns 0, or 1 when
    there is no two-dimensional stable cone (a gap >= pi, or a degenerate set whose ray
    vanishes).  Only six trigonometric calls: the other sines follow by angle addition.
    """
    if d1 >= np.pi or d2 >= np.pi or d3 >= np.pi or d4 >= np.pi:
        return 1
    s1 = np.sin(d1)
    c1 = np.cos(d1)
    s2 = np.sin(d2)
    c2 = np.cos(d2)
    s3 = np.sin(d3)
    c3 = np.cos(d3)
    sc[0] = s1
    sc[1] = c1
    sc[2] = s2
    sc[3] = c2
    sc[4] = s3
    sc[5] = c3
    s12 = s1 * c2 + c1 * s2          # sin(d1 + d2)
    c12 = c1 * c2 - s1 * s2
    s23 = s2 * c3 + c2 * s3          # sin(d2 + d3)
    s4 = -(s12 * c3 + c12 * s3)      # sin(d4) = -sin(d1 + d2 + d3)
    if d4 + d1 <= d2 + d3:  # omit contact 1: merged gap d4 + d1, sin = -sin(d2 + d3)
        r1[0] = 0.0
        r1[1] = s3
        r1[2] = max(-s23, 0.0)
        r1[3] = s2
    else:                   # omit contact 3: merged gap d2 + d3
        r1[0] = max(s23, 0.0)
        r1[1] = s4
        r1[2] = 0.0
        r1[3] = s1
    if d1 + d2 <= d3 + d4:  # omit contact 2: merged gap d1 + d2
        r2[0] = s3
        r2[1] = 0.0
        r2[2] = s4
        r2[3] = max(s12, 0.0)
    else:                   # omit contact 4: merged gap d3 + d4, sin = -sin(d1 + d2)
        r2[0] = s2
        r2[1] = max(-s12, 0.0)
        r2[2] = s1
        r2[3] = 0.0
    t1 = r1[0] + r1[1] + r1[2] + r1[3]
    t2 = r2[0] + r2[1] + r2[2] + r2[3]
    if not (t1 > 1e-12 and t2 > 1e-12):
        return 1
    for i in range(4):
        r1[i] /= t1
        r2[i] /= t2
    return 0
