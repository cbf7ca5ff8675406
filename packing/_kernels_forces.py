"""Pair, wall and gravity forces of the ``packing`` kernels, and their sums.

Contact law (docs/physics.md §2, Eq. 2.6): a pair with σ = r_i + r_j at distance d overlaps
by δ = σ − d > 0 and has U = σ^s (1/α) (δ/σ)^α, force magnitude
f = −dU/dd = σ^(s−1) (δ/σ)^(α−1) (ε = 1), α = 2 (harmonic) or 5/2 (Hertz); s = 0 is the
default law (O'Hern et al. 2003), s = 1 the scaled one (``packing.law``).  The kernels take α
and the flag ``scaled`` (s = 1) as plain numbers; the scaled law's arithmetic is the one these
loops had before the default law existed, operation for operation (the harmonic loop is compiled
once per law, ``_pairs_harmonic_scaled`` / ``_default``).  A disk–wall contact uses the same law
with σ replaced by the disk *diameter* 2r and δ = r − (distance from the centre to the wall).

The pair loop and the particle sums exist twice, serial and parallel, from one source
(``packing.jit.twin``); sums are formed per fixed group or chunk and added in order, so the
result is bitwise the same with any thread count (:mod:`packing._kernels`).

``_pairs_harmonic`` is copied by ``packing.jit.variant`` with this module's globals at the
moment of the copy, so every name its body uses must be defined above that line.
"""

from __future__ import annotations

import math

import numpy as np

from numba import prange

from packing.jit import njit, twin, variant
from packing._kernels_slots import (N_SLAB_MAX, N_CHUNK, O_U, O_P, O_FMAX, O_FBAR, O_NC, O_WXX,
                                    O_WYY, O_WXY, O_WL, O_PX, O_PY, O_GY)
from packing._kernels_nl import build_neighbors, group_pairs


@njit
def _law(x, alpha):
    """(force, energy/σ) of the contact law at relative overlap x = δ/σ > 0."""
    if alpha == 2.0:
        return x, 0.5 * x * x
    if alpha == 2.5:
        r = math.sqrt(x)
        return x * r, 0.4 * x * x * r
    return x ** (alpha - 1.0), x ** alpha / alpha


def _pair_phase(s, L, rad, pi, pj, px, py, gstart, g0, ng, alpha, scaled, F, part):
    """Pair forces of groups g0 … g0 + ng − 1 (one phase; see :func:`group_pairs`), each group's
    sums into its row of ``part`` (U, W_xx, W_yy, W_xy, Σf, n_c)."""
    for q in prange(ng):
        g = g0 + q
        if alpha == 2.0 and scaled:
            U, wxx, wyy, wxy, fsum, nc = _pairs_harmonic_scaled(s, L, rad, pi, pj, px, py,
                                                                gstart[g], gstart[g + 1], F)
        elif alpha == 2.0:
            U, wxx, wyy, wxy, fsum, nc = _pairs_harmonic_default(s, L, rad, pi, pj, px, py,
                                                                 gstart[g], gstart[g + 1], F)
        else:
            U, wxx, wyy, wxy, fsum, nc = _pairs_general(s, L, rad, pi, pj, px, py, gstart[g],
                                                        gstart[g + 1], alpha, scaled, F)
        part[g, 0] = U
        part[g, 1] = wxx
        part[g, 2] = wyy
        part[g, 3] = wxy
        part[g, 4] = fsum
        part[g, 5] = nc


_pair_phase_serial, _pair_phase_parallel = twin(_pair_phase)


@njit
def pair_forces(s, L, rad, pi, pj, px, py, gstart, nslab, alpha, scaled, F, out, part, par):
    """Add pair forces to F (n, 2); fill energy, virial and contact sums into ``out``.

    The pairs are the grouped compact rows of :func:`group_pairs` (``nslab`` = its K), summed
    phase by phase (inside slabs, even boundaries, odd boundaries, the rest), in parallel when
    ``par``; per-group sums are added in group order, so the result is bitwise the same either
    way.  out[O_WXX], out[O_WYY], out[O_WXY] receive Σ_c f d_a d_b / d (the virial, = V σ_ab);
    out[O_FBAR] receives Σ_c f, out[O_NC] the number of overlapping pairs.  The harmonic law has
    its own loop: without the general power law in its body the compiled loop is ~30 % faster.
    """
    K = nslab
    for ph in range(4):
        if ph == 0:
            g0, ng = 0, K
        elif ph == 1:
            g0, ng = K, K // 2
        elif ph == 2:
            g0, ng = K + K // 2, K // 2
        else:
            g0, ng = 2 * K, 1
        if ng == 0:
            continue
        if par and ng > 1:
            _pair_phase_parallel(s, L, rad, pi, pj, px, py, gstart, g0, ng, alpha, scaled, F, part)
        else:
            _pair_phase_serial(s, L, rad, pi, pj, px, py, gstart, g0, ng, alpha, scaled, F, part)
    for g in range(2 * K + 1):
        out[O_U] += part[g, 0]
        out[O_WXX] += part[g, 1]
        out[O_WYY] += part[g, 2]
        out[O_WXY] += part[g, 3]
        out[O_FBAR] += part[g, 4]
        out[O_NC] += part[g, 5]


#: which harmonic law a compiled copy of _pairs_harmonic computes (a compile-time constant of
#: each copy, see packing.jit.variant; this module-level value is never used)
_SCALED = False


def _pairs_harmonic(s, L, rad, pi, pj, px, py, k0, k1, F):
    """Harmonic pair loop over rows k0 … k1 − 1: f = δ/σ², U = δ²/(2σ²) (default law), or
    f = δ/σ, U = δ²/(2σ) (scaled); one division per contact (q = f/d).  Compiled twice, with
    ``_SCALED`` a constant, so neither copy tests the law per contact; the scaled copy does the
    operations of the loop before the default law existed."""
    U = 0.0
    wxx = 0.0
    wyy = 0.0
    wxy = 0.0
    fsum = 0.0
    nc = 0
    Lx = L[0]
    Ly = L[1]
    for k in range(np.uint64(k0), np.uint64(k1)):  # unsigned: no wraparound test
        i = pi[k]
        j = pj[k]
        dx = (s[j, 0] + px[k] - s[i, 0]) * Lx
        dy = (s[j, 1] + py[k] - s[i, 1]) * Ly
        sig = rad[i] + rad[j]
        d2 = dx * dx + dy * dy
        if d2 < sig * sig:
            # coincident centres (a measure-zero start) are pushed apart along x.  Written as
            # max/select rather than a branch: the branch kept LLVM from scheduling the loop
            # well and cost ~20 % of the loop (measured, N = 1024); for d2 > 0 both are no-ops.
            d = max(math.sqrt(d2), 1e-300)
            dx = dx + (1e-300 if d2 == 0.0 else 0.0)
            delta = sig - d
            den = sig * d
            if not _SCALED:  # a constant: the branch is compiled away
                den = den * sig
            q = delta / den
            f = q * d
            U += 0.5 * f * delta
            fx = q * dx
            fy = q * dy
            F[i, 0] -= fx
            F[i, 1] -= fy
            F[j, 0] += fx
            F[j, 1] += fy
            wxx += fx * dx
            wyy += fy * dy
            wxy += fx * dy
            fsum += f
            nc += 1
    return U, wxx, wyy, wxy, fsum, nc


_pairs_harmonic_scaled = njit(variant(_pairs_harmonic, "_scaled", _SCALED=True))
_pairs_harmonic_default = njit(variant(_pairs_harmonic, "_default", _SCALED=False))


@njit
def _pairs_general(s, L, rad, pi, pj, px, py, k0, k1, alpha, scaled, F):
    """Pair loop over rows k0 … k1 − 1 for any exponent α (Hertz: α = 5/2), via :func:`_law`.
    """
    U = 0.0
    wxx = 0.0
    wyy = 0.0
    wxy = 0.0
    fsum = 0.0
    nc = 0
    Lx = L[0]
    Ly = L[1]
    for k in range(np.uint64(k0), np.uint64(k1)):  # unsigned: no wraparound test
        i = pi[k]
        j = pj[k]
        dx = (s[j, 0] + px[k] - s[i, 0]) * Lx
        dy = (s[j, 1] + py[k] - s[i, 1]) * Ly
        sig = rad[i] + rad[j]
        d2 = dx * dx + dy * dy
        if d2 < sig * sig:
            d = max(math.sqrt(d2), 1e-300)  # see _pairs_harmonic
            dx = dx + (1e-300 if d2 == 0.0 else 0.0)
            f, e = _law((sig - d) / sig, alpha)
            if scaled:
                U += sig * e
            else:
                f = f / sig
                U += e
            q = f / d
            fx = q * dx
            fy = q * dy
            F[i, 0] -= fx
            F[i, 1] -= fy
            F[j, 0] += fx
            F[j, 1] += fy
            wxx += fx * dx
            wyy += fy * dy
            wxy += fx * dy
            fsum += f
            nc += 1
    return U, wxx, wyy, wxy, fsum, nc


@njit
def wall_forces(s, L, rad, alpha, scaled, F, out):
    """Add the forces of the four flat frictionless walls x = 0, L_x, y = 0, L_y.

    The virial gets f·(distance from centre to wall) per contact (so that, at mechanical
    equilibrium, W_xx = L_x × (load on the right wall)); out[O_WL..O_WT] receive the total
    load on the left, right, bottom and top walls.
    """
    U = 0.0
    wxx = 0.0
    wyy = 0.0
    fsum = 0.0
    nc = 0
    for i in range(s.shape[0]):
        r = rad[i]
        sig = 2.0 * r
        for w in range(4):
            if w == 0:
                h = s[i, 0] * L[0]
            elif w == 1:
                h = L[0] - s[i, 0] * L[0]
            elif w == 2:
                h = s[i, 1] * L[1]
            else:
                h = L[1] - s[i, 1] * L[1]
            if h < r:
                f, e = _law((r - h) / sig, alpha)
                if scaled:
                    U += sig * e
                else:
                    f = f / sig
                    U += e
                if w == 0:
                    F[i, 0] += f
                    wxx += f * h
                elif w == 1:
                    F[i, 0] -= f
                    wxx += f * h
                elif w == 2:
                    F[i, 1] += f
                    wyy += f * h
                else:
                    F[i, 1] -= f
                    wyy += f * h
                out[O_WL + w] += f
                fsum += f
                nc += 1
    out[O_U] += U
    out[O_WXX] += wxx
    out[O_WYY] += wyy
    out[O_FBAR] += fsum
    out[O_NC] += nc


@njit
def gravity_forces(s, L, rad, g, F, out):
    """Add gravity −m g ŷ with m = π r² (unit areal density); out[O_GY] gets Σ F_y·y."""
    U = 0.0
    gy = 0.0
    for i in range(s.shape[0]):
        m = math.pi * rad[i] * rad[i]
        y = s[i, 1] * L[1]
        F[i, 1] -= m * g
        U += m * g * y
        gy -= m * g * y
    out[O_U] += U
    out[O_GY] += gy


@njit
def n_chunks(n):
    """Chunks of disks in the particle passes: about 256 disks or more each, at most N_CHUNK."""
    return max(1, min(N_CHUNK, n // 256))


def _particle_sums(F, vel, part):
    """Per chunk of disks (:func:`n_chunks`): max|F_i|², Σ F_i·v_i, Σ |v_i|², Σ |F_i|²."""
    n = F.shape[0]
    nch = n_chunks(n)
    for c in prange(nch):
        fmax2 = 0.0
        P = 0.0
        v2 = 0.0
        f2 = 0.0
        for i in range(np.uint64(c * n // nch), np.uint64((c + 1) * n // nch)):
            fx = F[i, 0]
            fy = F[i, 1]
            vx = vel[i, 0]
            vy = vel[i, 1]
            a = fx * fx + fy * fy
            if a > fmax2 or a != a:
                fmax2 = a
            f2 += a
            P += fx * vx + fy * vy
            v2 += vx * vx + vy * vy
        part[c, 0] = fmax2
        part[c, 1] = P
        part[c, 2] = v2
        part[c, 3] = f2


_particle_sums_serial, _particle_sums_parallel = twin(_particle_sums)


@njit
def all_forces(s, L, rad, pi, pj, px, py, gstart, nslab, periodic, use_gravity, alpha, scaled,
               g, F, vel, out, work, par):
    """Zero F and ``out``; evaluate every force term the scene has (pairs: the grouped compact
    rows of :func:`group_pairs`).  ``work`` is scratch (:func:`work_array`); ``par`` runs the
    pair phases and the particle sums in parallel, with bitwise the same result.

    Also returns the particle sums FIRE needs next, in the same pass as max|F_i|:
    (Σ F_i·v_i, Σ |v_i|², Σ |F_i|²) for the velocities ``vel``.
    """
    F[:, :] = 0.0
    out[:] = 0.0
    pair_forces(s, L, rad, pi, pj, px, py, gstart, nslab, alpha, scaled, F, out,
                work[:2 * N_SLAB_MAX + 1], par)
    if not periodic:
        wall_forces(s, L, rad, alpha, scaled, F, out)
    if use_gravity:
        gravity_forces(s, L, rad, g, F, out)
    sums = work[2 * N_SLAB_MAX + 1:2 * N_SLAB_MAX + 1 + n_chunks(F.shape[0])]
    if par:
        _particle_sums_parallel(F, vel, sums)
    else:
        _particle_sums_serial(F, vel, sums)
    fmax2 = 0.0
    P = 0.0
    v2 = 0.0
    f2 = 0.0
    for c in range(sums.shape[0]):
        if sums[c, 0] > fmax2 or sums[c, 0] != sums[c, 0]:
            fmax2 = sums[c, 0]
        P += sums[c, 1]
        v2 += sums[c, 2]
        f2 += sums[c, 3]
    out[O_FMAX] = math.sqrt(fmax2)
    if out[O_NC] > 0:
        out[O_FBAR] = out[O_FBAR] / out[O_NC]
    V = L[0] * L[1]
    out[O_PX] = out[O_WXX] / V
    out[O_PY] = (out[O_WYY] + out[O_GY]) / V
    out[O_P] = 0.5 * (out[O_PX] + out[O_PY])
    return P, v2, f2


@njit
def work_array():
    """Scratch of :func:`all_forces` and :func:`fire_run`: per-group pair sums (2·N_SLAB_MAX + 1
    rows) then per-chunk particle sums (N_CHUNK rows), 6 columns."""
    return np.zeros((2 * N_SLAB_MAX + 1 + N_CHUNK, 6))


@njit
def evaluate(s, L, rad, periodic, use_gravity, alpha, scaled, g, skin, F, out):
    """Forces and sums at one configuration (builds its own neighbour list).  ``scaled``
    (bool): the scaled contact law.  Returns the neighbour list actually used (rows, 4)."""
    cap = 16 * s.shape[0] + 64
    while True:
        nl = np.empty((cap, 4), dtype=np.int64)
        count = build_neighbors(s, L, rad, periodic, skin, nl)
        if count >= 0:
            break
        cap = -count + 64
    pi = np.empty(count, dtype=np.uint32)
    pj = np.empty(count, dtype=np.uint32)
    px = np.empty(count)
    py = np.empty(count)
    gstart = np.zeros(2 * N_SLAB_MAX + 2, dtype=np.int64)
    nslab = group_pairs(s, L, rad, nl, count, skin, pi, pj, px, py, gstart,
                        np.empty(s.shape[0], dtype=np.int64))
    all_forces(s, L, rad, pi, pj, px, py, gstart, nslab, periodic, use_gravity, alpha, scaled,
               g, F, np.zeros_like(F), out, work_array(), False)
    return nl[:count].copy()
