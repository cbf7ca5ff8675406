"""numba kernels of ``packing``: neighbour lists, contact-law forces, FIRE 2.0.

Plain C-contiguous float64/int64 arrays in and out, integer status codes out, no Python objects
(docs/README.md, "Layout").  Positions are *reduced*: s in [0, 1)² (unwrapped between
neighbour-list rebuilds), real position x = s ∘ L with L = (L_x, L_y).  Sizes are *radii*.

Contact law (docs/physics.md §2, Eq. 2.6): a pair with σ = r_i + r_j at distance d overlaps
by δ = σ − d > 0 and has U = σ^s (1/α) (δ/σ)^α, force magnitude
f = −dU/dd = σ^(s−1) (δ/σ)^(α−1) (ε = 1), α = 2 (harmonic) or 5/2 (Hertz); s = 0 is the
default law (O'Hern et al. 2003), s = 1 the scaled one (``packing.law``).  The kernels take α
and the flag ``scaled`` (s = 1) as plain numbers; the scaled law's arithmetic is the one these
loops had before the default law existed, operation for operation (the harmonic loop is compiled
once per law, ``_pairs_harmonic_scaled`` / ``_default``).  A disk–wall contact uses the same law
with σ replaced by the disk *diameter* 2r and δ = r − (distance from the centre to the wall).

Neighbour-list rows are (i, j, n_x, n_y): the pair of disk i with the image of disk j shifted by
(n_x L_x, n_y L_y).  Explicit image shifts make tiny periodic boxes (a disk touching several
images of a neighbour, or its own image) exact rather than a minimum-image approximation.

Threads: the pair loop and the particle passes of FIRE exist twice, serial and parallel, from
one source (``packing._numba.twin``).  The pair list is grouped so that concurrent groups never
touch the same disk (:func:`group_pairs`), and every sum is formed per fixed group or chunk and
then added in order, so the result is bitwise the same with any thread count.
"""

from __future__ import annotations

import math

import numpy as np

from numba import prange

from packing._numba import njit, twin, variant

#: most slabs of the race-free pair grouping (group_pairs); most chunks of disks for the
#: particle passes (n_chunks).  Both are independent of the thread count (packing/_numba.py).
N_SLAB_MAX = 16
N_CHUNK = 16

# FIRE status codes (returned by fire_run)
CONVERGED = 0
CHUNK_DONE = 1
MAX_STEPS = 2
STAGNATED = 3
NONFINITE = 4
UPHILL = 5
NL_OVERFLOW = 6
UNJAMMED = 7

# integer parameter slots (ipar)
IP_PERIODIC, IP_SCALE_MODE, IP_NDELAY, IP_MAX_STEPS, IP_STALL, IP_NPNEG_MAX, IP_CHUNK, \
    IP_GRAVITY, IP_PARALLEL = range(9)
N_IPAR = 9
# float parameter slots (fpar)
FP_PT, FP_ALPHA_LAW, FP_G, FP_FTOL, FP_PTOL, FP_DT0, FP_DTMAX, FP_DTMIN, FP_FINC, FP_FDEC, \
    FP_ASTART, FP_FALPHA, FP_DMAX, FP_SKIN, FP_MASS, FP_UNJAM, FP_LAW_SCALED = range(17)
N_FPAR = 17
# integer state slots (istate)
IS_STEP, IS_NPOS, IS_NNEG, IS_LAST_IMPROVE, IS_NL_COUNT, IS_REBUILDS = range(6)
N_ISTATE = 6
# float state slots (fstate)
FS_DT, FS_ALPHA, FS_MARK, FS_HMARK = range(4)
N_FSTATE = 4
# output slots (out)
O_U, O_P, O_FMAX, O_FBAR, O_NC, O_WXX, O_WYY, O_WXY, O_WL, O_WR, O_WB, O_WT, O_PX, O_PY, \
    O_GY, O_RATIO = range(16)
N_OUT = 16


@njit
def _law(x, alpha):
    """(force, energy/σ) of the contact law at relative overlap x = δ/σ > 0."""
    if alpha == 2.0:
        return x, 0.5 * x * x
    if alpha == 2.5:
        r = math.sqrt(x)
        return x * r, 0.4 * x * x * r
    return x ** (alpha - 1.0), x ** alpha / alpha


@njit
def build_neighbors(s, L, rad, periodic, skin, nl):
    """Fill ``nl`` (cap, 4) with every pair whose surfaces are closer than ``skin``.

    Returns the number of rows written, or −(rows needed) if ``nl`` is too small.
    Periodic boxes with at least 3 cells per side use a cell list (O(N)); smaller periodic
    boxes enumerate all images explicitly (O(N²), only for tiny systems).  ``s`` must already
    be wrapped into [0, 1) when periodic.
    """
    n = s.shape[0]
    cap = nl.shape[0]
    rmax = 0.0
    for i in range(n):
        if rad[i] > rmax:
            rmax = rad[i]
    rcut = 2.0 * rmax + skin
    count = 0
    ncx = int(L[0] // rcut)
    ncy = int(L[1] // rcut)
    if periodic and (ncx < 3 or ncy < 3):
        kx = int(math.ceil(rcut / L[0])) + 1
        ky = int(math.ceil(rcut / L[1])) + 1
        for i in range(n):
            for j in range(i, n):
                cut = rad[i] + rad[j] + skin
                for nx in range(-kx, kx + 1):
                    for ny in range(-ky, ky + 1):
                        if i == j and (nx < 0 or (nx == 0 and ny <= 0)):
                            continue
                        dx = (s[j, 0] + nx - s[i, 0]) * L[0]
                        dy = (s[j, 1] + ny - s[i, 1]) * L[1]
                        if dx * dx + dy * dy < cut * cut:
                            if count < cap:
                                nl[count, 0] = i
                                nl[count, 1] = j
                                nl[count, 2] = nx
                                nl[count, 3] = ny
                            count += 1
        return count if count <= cap else -count
    if ncx < 1:
        ncx = 1
    if ncy < 1:
        ncy = 1
    head = -np.ones(ncx * ncy, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = int(s[i, 0] * ncx)
        cy = int(s[i, 1] * ncy)
        cx = min(max(cx, 0), ncx - 1)
        cy = min(max(cy, 0), ncy - 1)
        c = cx * ncy + cy
        cell_of[i] = c
        nxt[i] = head[c]
        head[c] = i
    for i in range(n):
        cx = cell_of[i] // ncy
        cy = cell_of[i] % ncy
        for ox in range(-1, 2):
            rx = cx + ox
            if periodic:
                wx = rx % ncx
                sx = (rx - wx) // ncx
            else:
                if rx < 0 or rx >= ncx:
                    continue
                wx = rx
                sx = 0
            for oy in range(-1, 2):
                ry = cy + oy
                if periodic:
                    wy = ry % ncy
                    sy = (ry - wy) // ncy
                else:
                    if ry < 0 or ry >= ncy:
                        continue
                    wy = ry
                    sy = 0
                j = head[wx * ncy + wy]
                while j >= 0:
                    if j > i:
                        dx = (s[j, 0] + sx - s[i, 0]) * L[0]
                        dy = (s[j, 1] + sy - s[i, 1]) * L[1]
                        cut = rad[i] + rad[j] + skin
                        if dx * dx + dy * dy < cut * cut:
                            if count < cap:
                                nl[count, 0] = i
                                nl[count, 1] = j
                                nl[count, 2] = sx
                                nl[count, 3] = sy
                            count += 1
                    j = nxt[j]
    return count if count <= cap else -count


@njit
def group_pairs(s, L, rad, nl, count, skin, pi, pj, px, py, gstart, slab_of):
    """Copy neighbour-list rows into the pair loop's compact form, sorted into race-free groups.

    ``pi``, ``pj`` (uint32) are the disks and ``px``, ``py`` (float64) the image shifts.
    Unsigned indices spare the loop numba's negative-index wraparound test on every load and
    store (with the float shifts, about 20 % off a force evaluation at N = 1024 and 4096).

    Groups: the box is cut into K slabs along x (K even, 4 <= K <= N_SLAB_MAX, each at least
    one cutoff wide and holding about 256 disks or more; K = 1 in small systems), by the disks'
    positions now (``slab_of``).  Group k < K holds the pairs inside slab k, group K + m the
    pairs across the boundary of slabs 2m and 2m + 1, group K + K/2 + m those across 2m + 1 and
    2m + 2 (mod K), group 2K the rest (pairs spanning more than one boundary).  Groups of one
    phase (inside; even boundaries; odd boundaries) touch disjoint sets of disks, so they can be
    summed concurrently; within a group the rows keep the neighbour-list order.  K depends only
    on N, the box and the radii, never on the thread count.  Returns K; ``gstart[g]:gstart[g +
    1]`` are the rows of group g.
    """
    n = s.shape[0]
    rmax = 0.0
    for i in range(n):
        if rad[i] > rmax:
            rmax = rad[i]
    K = int(L[0] // (2.0 * rmax + skin))
    kmax = min(N_SLAB_MAX, n // 256)  # slabs of >= 256 disks: fewer, longer loops at small N
    if K > kmax:
        K = kmax
    K -= K % 2
    if K < 4:
        K = 1
    for i in range(n):
        c = int(s[i, 0] * K)
        slab_of[i] = min(max(c, 0), K - 1)
    ng = 2 * K + 1
    gstart[:] = 0
    for k in range(count):
        g = _group_of(slab_of[nl[k, 0]], slab_of[nl[k, 1]], K)
        gstart[g + 1] += 1
    for g in range(ng):
        gstart[g + 1] += gstart[g]
    for g in range(ng + 1, gstart.shape[0]):
        gstart[g] = gstart[ng]
    fill = gstart[:ng].copy()
    for k in range(count):
        g = _group_of(slab_of[nl[k, 0]], slab_of[nl[k, 1]], K)
        r = fill[g]
        fill[g] += 1
        pi[r] = nl[k, 0]
        pj[r] = nl[k, 1]
        px[r] = nl[k, 2]
        py[r] = nl[k, 3]
    return K


@njit
def _group_of(a, b, K):
    if a == b:
        return a
    if (b - a) % K == 1:
        lo = a
    elif (a - b) % K == 1:
        lo = b
    else:
        return 2 * K
    if lo % 2 == 0:
        return K + lo // 2
    return K + K // 2 + lo // 2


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
#: each copy, see packing._numba.variant; this module-level value is never used)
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
def _box_forces(out, L, mode, pt, Fb):
    """Generalised forces on the log box scales: −∂(U + p_t V)/∂ ln L_a (at fixed s)."""
    V = L[0] * L[1]
    fx = out[O_WXX] - pt * V
    fy = out[O_WYY] + out[O_GY] - pt * V
    if mode == 1:
        Fb[0] = fx + fy
        Fb[1] = 0.0
    elif mode == 2:
        Fb[0] = fx
        Fb[1] = fy
    else:
        Fb[0] = 0.0
        Fb[1] = 0.0


@njit
def _ratio(out, mode, periodic, pt, ftol, ptol, unjam_u, n):
    """Convergence measure r: converged when r <= 1 (and the pressure is on target)."""
    fbar = out[O_FBAR]
    if out[O_NC] == 0:
        if mode == 0:
            return 0.0
        return np.inf
    if mode == 0 and out[O_U] <= unjam_u * n:
        return 0.0
    r = out[O_FMAX] / (ftol * fbar)
    if mode == 1:
        rp = abs(out[O_P] - pt) / (ptol * pt)
        if rp > r:
            r = rp
    elif mode == 2:
        rp = abs(out[O_PX] - pt) / (ptol * pt)
        if rp > r:
            r = rp
        rp = abs(out[O_PY] - pt) / (ptol * pt)
        if rp > r:
            r = rp
    return r


@njit
def _wrap_and_rebuild(s, L, rad, periodic, skin, nl, pi, pj, px, py, gstart, slab_of, s_ref,
                      L_ref, istate):
    """Wrap s into the box, rebuild and group the pair list; returns (rows, K) (rows < 0: the
    list needs −rows rows)."""
    if periodic:
        for i in range(s.shape[0]):
            for a in range(2):
                s[i, a] -= math.floor(s[i, a])
                if s[i, a] >= 1.0:  # floor rounding at −tiny values
                    s[i, a] = 0.0
    count = build_neighbors(s, L, rad, periodic, skin, nl)
    nslab = 1
    if count >= 0:
        nslab = group_pairs(s, L, rad, nl, count, skin, pi, pj, px, py, gstart, slab_of)
    s_ref[:, :] = s
    L_ref[:] = L
    istate[IS_NL_COUNT] = count
    istate[IS_REBUILDS] += 1
    return count, nslab


@njit
def _move_box(L, mode, dt, vb):
    """Move the log box scales by dt·vb (mode 1: one common scale, 2: one per axis)."""
    if mode == 1:
        e = math.exp(dt * vb[0])
        L[0] *= e
        L[1] *= e
    elif mode == 2:
        L[0] *= math.exp(dt * vb[0])
        L[1] *= math.exp(dt * vb[1])


@njit
def _list_valid(L, L_ref, D, sigmax, skin):
    """Is the neighbour list still complete?  D bounds every disk's displacement since the
    build, λ the shrinking of the box: an unlisted pair was at least σ + skin apart, so it can
    now be no closer than λ(σ + skin) − 2D."""
    lam = min(L[0] / L_ref[0], L[1] / L_ref[1])
    return (lam * (sigmax + skin) - sigmax - 2.0 * D >= 0.0) and (lam * skin - 2.0 * D >= 0.0)


def _advance(s, vel, F, s_ref, L, keep, c, dt, hx, hy, part):
    """One pass per chunk of disks: FIRE velocity update and mixing, v <- keep·(v + dt F) + c F,
    then the move s += v·(dt/L) (hx, hy = dt/L); part[chunk] = (max |v|², max |Δx|² since the
    list build)."""
    n = s.shape[0]
    Lx = L[0]  # locals: the compiler cannot tell that stores into s leave L alone
    Ly = L[1]
    nch = n_chunks(n)
    for ch in prange(nch):
        vmax2 = 0.0
        d2max = 0.0
        for i in range(np.uint64(ch * n // nch), np.uint64((ch + 1) * n // nch)):
            vx = keep * (vel[i, 0] + dt * F[i, 0]) + c * F[i, 0]
            vy = keep * (vel[i, 1] + dt * F[i, 1]) + c * F[i, 1]
            vel[i, 0] = vx
            vel[i, 1] = vy
            q = vx * vx + vy * vy
            if q > vmax2:
                vmax2 = q
            s[i, 0] += vx * hx
            s[i, 1] += vy * hy
            dx = (s[i, 0] - s_ref[i, 0]) * Lx
            dy = (s[i, 1] - s_ref[i, 1]) * Ly
            d2 = dx * dx + dy * dy
            if d2 > d2max:
                d2max = d2
        part[ch, 0] = vmax2
        part[ch, 1] = d2max


def _mix(vel, F, keep, c, dt, part):
    """The velocity half of :func:`_advance` alone; part[chunk, 0] = max |v|²."""
    n = vel.shape[0]
    nch = n_chunks(n)
    for ch in prange(nch):
        vmax2 = 0.0
        for i in range(np.uint64(ch * n // nch), np.uint64((ch + 1) * n // nch)):
            vx = keep * (vel[i, 0] + dt * F[i, 0]) + c * F[i, 0]
            vy = keep * (vel[i, 1] + dt * F[i, 1]) + c * F[i, 1]
            vel[i, 0] = vx
            vel[i, 1] = vy
            q = vx * vx + vy * vy
            if q > vmax2:
                vmax2 = q
        part[ch, 0] = vmax2


def _recap(s, vel, s_ref, L, cap, gx, gy, hx, hy, part):
    """Scale the velocities by ``cap`` and move by v·(gx, gy), replacing a move already made with
    (hx, hy) (zero if none); part[chunk, 1] = max |Δx|² since the list build."""
    n = s.shape[0]
    Lx = L[0]
    Ly = L[1]
    nch = n_chunks(n)
    for ch in prange(nch):
        d2max = 0.0
        for i in range(np.uint64(ch * n // nch), np.uint64((ch + 1) * n // nch)):
            vx = vel[i, 0] * cap
            vy = vel[i, 1] * cap
            s[i, 0] += vx * gx - vel[i, 0] * hx
            s[i, 1] += vy * gy - vel[i, 1] * hy
            vel[i, 0] = vx
            vel[i, 1] = vy
            dx = (s[i, 0] - s_ref[i, 0]) * Lx
            dy = (s[i, 1] - s_ref[i, 1]) * Ly
            d2 = dx * dx + dy * dy
            if d2 > d2max:
                d2max = d2
        part[ch, 1] = d2max


_advance_serial, _advance_parallel = twin(_advance)
_mix_serial, _mix_parallel = twin(_mix)
_recap_serial, _recap_parallel = twin(_recap)


@njit(parallel=True)
def probe_parallel(x):
    """A trivial parallel loop: starts numba's threading layer, so that it can be asked which
    layer it is (``packing.protocols.parallel_available``)."""
    for i in prange(x.shape[0]):
        x[i] += 1.0
    return x


@njit
def fire_run(s, L, rad, vel, vb, F, Fb, nl, s_ref, L_ref, ipar, fpar, istate, fstate, out):
    """Run FIRE 2.0 (Guénolé et al. 2020, semi-implicit Euler) on U + p_t·V.

    Degrees of freedom: the disk positions and, by ``ipar[IP_SCALE_MODE]``, none (fixed box),
    one common log scale of both box lengths, or one log scale per axis (walls as pistons).
    Moving a scale keeps the reduced positions s fixed (affine).  Particle mass 1; scale mass
    ``fpar[FP_MASS]``·V.  Runs at most ``ipar[IP_CHUNK]`` steps and returns a status code; all
    state lives in the arrays, so calling again continues bitwise as if uninterrupted.

    Stops when max_i |F_i| <= ftol · (mean contact force) and the pressure (per axis for two
    scales) is within ptol·p_t (status CONVERGED); at a fixed box also when the system has
    unjammed (status UNJAMMED).  Stagnation: if the convergence measure has not halved in
    ``ipar[IP_STALL]`` steps the run stops with STAGNATED (e.g. the double-precision floor).
    """
    n = s.shape[0]
    periodic = ipar[IP_PERIODIC] != 0
    mode = ipar[IP_SCALE_MODE]
    use_gravity = ipar[IP_GRAVITY] != 0
    ndelay = ipar[IP_NDELAY]
    pt = fpar[FP_PT]
    alpha_law = fpar[FP_ALPHA_LAW]
    scaled = fpar[FP_LAW_SCALED] != 0.0
    g = fpar[FP_G]
    ftol = fpar[FP_FTOL]
    ptol = fpar[FP_PTOL]
    skin = fpar[FP_SKIN]
    dmax = fpar[FP_DMAX]
    sigmax = 0.0
    for i in range(n):
        if 2.0 * rad[i] > sigmax:
            sigmax = 2.0 * rad[i]

    par = ipar[IP_PARALLEL] != 0
    cap = nl.shape[0]
    pi = np.empty(cap, dtype=np.uint32)
    pj = np.empty(cap, dtype=np.uint32)
    px = np.empty(cap)
    py = np.empty(cap)
    gstart = np.zeros(2 * N_SLAB_MAX + 2, dtype=np.int64)
    slab_of = np.empty(n, dtype=np.int64)
    work = work_array()
    chunks = work[2 * N_SLAB_MAX + 1:2 * N_SLAB_MAX + 1 + n_chunks(n)]
    count, nslab = _wrap_and_rebuild(s, L, rad, periodic, skin, nl, pi, pj, px, py, gstart,
                                     slab_of, s_ref, L_ref, istate)
    if count < 0:
        return NL_OVERFLOW
    Pp, v2p, f2p = all_forces(s, L, rad, pi, pj, px, py, gstart, nslab, periodic, use_gravity,
                              alpha_law, scaled, g, F, vel, out, work, par)
    _box_forces(out, L, mode, pt, Fb)

    # Each step makes two passes over the disks besides the force loop: (1) max|F|, F·v, |v|²,
    # |F|² (inside all_forces), (2) velocity update and FIRE mixing, position update and the
    # neighbour-list displacement bound; a third only when the displacement cap bites.
    for _ in range(ipar[IP_CHUNK]):
        r = _ratio(out, mode, periodic, pt, ftol, ptol, fpar[FP_UNJAM], n)
        out[O_RATIO] = r
        if not (out[O_FMAX] == out[O_FMAX]) or not math.isfinite(L[0] * L[1]):
            return NONFINITE
        if r <= 1.0:
            if mode == 0 and (out[O_NC] == 0 or out[O_U] <= fpar[FP_UNJAM] * n):
                return UNJAMMED
            return CONVERGED
        step = istate[IS_STEP]
        if step >= ipar[IP_MAX_STEPS]:
            return MAX_STEPS
        # Stagnation: the measure r has not halved within the stall window AND the enthalpy
        # has not gone down by more than rounding over it.  The second condition keeps slow
        # but real progress (a packing creeping along a soft mode, r on a plateau) going; at
        # the double-precision floor both stall.
        Hnow = out[O_U] + (pt * L[0] * L[1] if mode != 0 else 0.0)
        if r < 0.5 * fstate[FS_MARK]:
            fstate[FS_MARK] = r
            fstate[FS_HMARK] = Hnow
            istate[IS_LAST_IMPROVE] = step
        elif step - istate[IS_LAST_IMPROVE] > ipar[IP_STALL]:
            if fstate[FS_HMARK] - Hnow > 1e-13 * abs(Hnow):
                fstate[FS_HMARK] = Hnow
                istate[IS_LAST_IMPROVE] = step
            else:
                return STAGNATED

        V = L[0] * L[1]
        M = fpar[FP_MASS] * V
        dt = fstate[FS_DT]
        a = fstate[FS_ALPHA]
        P = Pp + Fb[0] * vb[0] + Fb[1] * vb[1]
        if P > 0.0:
            istate[IS_NPOS] += 1
            istate[IS_NNEG] = 0
            if istate[IS_NPOS] > ndelay:
                dt = min(dt * fpar[FP_FINC], fpar[FP_DTMAX])
                a *= fpar[FP_FALPHA]
        else:
            istate[IS_NNEG] += 1
            istate[IS_NPOS] = 0
            if istate[IS_NNEG] > ipar[IP_NPNEG_MAX]:
                return UPHILL
            if step >= ndelay:
                if dt * fpar[FP_FDEC] >= fpar[FP_DTMIN]:
                    dt *= fpar[FP_FDEC]
                a = fpar[FP_ASTART]
            # half step back, stop
            for i in range(n):
                s[i, 0] -= 0.5 * dt * vel[i, 0] / L[0]
                s[i, 1] -= 0.5 * dt * vel[i, 1] / L[1]
                vel[i, 0] = 0.0
                vel[i, 1] = 0.0
            if mode == 1:
                e = math.exp(-0.5 * dt * vb[0])
                L[0] *= e
                L[1] *= e
            elif mode == 2:
                L[0] *= math.exp(-0.5 * dt * vb[0])
                L[1] *= math.exp(-0.5 * dt * vb[1])
            vb[0] = 0.0
            vb[1] = 0.0
            Pp = 0.0
            v2p = 0.0
        # semi-implicit Euler: v <- v + dt F, then FIRE mixing v <- (1 - a) v + a |v| F/|F|.
        # |v + dt F|² = |v|² + 2 dt F·v + dt² |F|² from the sums of the force pass.
        v2 = v2p + 2.0 * dt * Pp + dt * dt * f2p
        if v2 < 0.0:
            v2 = 0.0
        f2 = f2p
        for k in range(2):
            vb[k] += dt * Fb[k] / M
            v2 += M * vb[k] * vb[k]
            f2 += Fb[k] * Fb[k] / M
        c = a * math.sqrt(v2 / f2) if f2 > 0.0 else 0.0
        keep = (1.0 - a) if f2 > 0.0 else 1.0
        for k in range(2):
            vb[k] = keep * vb[k] + c * Fb[k] / M
        # Cap the largest displacement of a disk or a box edge at dmax per step.  Far from a
        # start with large overlaps the cap is never hit, so the step is taken in one pass
        # (velocity update + position update) on the bet that it is not; a step that does hit
        # it is then redone from the speculative one in a second pass.  Steps without the cap
        # are bitwise what the two-pass order gives.
        edge = max(abs(vb[0]), abs(vb[1])) * max(L[0], L[1])
        Lx0 = L[0]
        Ly0 = L[1]
        bet = edge * dt <= dmax
        hx = 0.0
        hy = 0.0
        if bet:
            _move_box(L, mode, dt, vb)
            hx = dt / L[0]
            hy = dt / L[1]
            if par:
                _advance_parallel(s, vel, F, s_ref, L, keep, c, dt, hx, hy, chunks)
            else:
                _advance_serial(s, vel, F, s_ref, L, keep, c, dt, hx, hy, chunks)
        else:
            if par:
                _mix_parallel(vel, F, keep, c, dt, chunks)
            else:
                _mix_serial(vel, F, keep, c, dt, chunks)
        vmax2 = 0.0
        d2max = 0.0
        for k in range(chunks.shape[0]):
            vmax2 = max(vmax2, chunks[k, 0])
            d2max = max(d2max, chunks[k, 1])
        vlim = max(math.sqrt(vmax2), edge)
        cap = 1.0
        if vlim * dt > dmax:
            cap = dmax / (vlim * dt)
        if cap < 1.0 or not bet:
            vb[0] *= cap
            vb[1] *= cap
            L[0] = Lx0
            L[1] = Ly0
            _move_box(L, mode, dt, vb)
            if par:
                _recap_parallel(s, vel, s_ref, L, cap, dt / L[0], dt / L[1], hx, hy, chunks)
            else:
                _recap_serial(s, vel, s_ref, L, cap, dt / L[0], dt / L[1], hx, hy, chunks)
            d2max = 0.0
            for k in range(chunks.shape[0]):
                d2max = max(d2max, chunks[k, 1])
        fstate[FS_DT] = dt
        fstate[FS_ALPHA] = a
        istate[IS_STEP] = step + 1

        if not _list_valid(L, L_ref, math.sqrt(d2max), sigmax, skin):
            count, nslab = _wrap_and_rebuild(s, L, rad, periodic, skin, nl, pi, pj, px, py,
                                             gstart, slab_of, s_ref, L_ref, istate)
            if count < 0:
                return NL_OVERFLOW
        Pp, v2p, f2p = all_forces(s, L, rad, pi, pj, px, py, gstart, nslab, periodic,
                                  use_gravity, alpha_law, scaled, g, F, vel, out, work, par)
        _box_forces(out, L, mode, pt, Fb)
    out[O_RATIO] = _ratio(out, mode, periodic, pt, ftol, ptol, fpar[FP_UNJAM], n)
    return CHUNK_DONE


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


@njit
def contact_list(s, L, rad, periodic, gap, nl, count):
    """Contacts among neighbour-list rows: pairs with d < r_i + r_j + gap, and disk–wall
    contacts (walls only) with distance to the wall < r_i + gap/2.

    Returns (a, b, shift, normal, dist) with a, b the disks (b = −1 − w for wall w = 0..3:
    left, right, bottom, top), shift (m, 2) the image of b, normal (m, 2) the unit vector from
    a towards b (towards the wall), dist the centre distance (centre–wall distance for walls).
    """
    m = 0
    sel = np.empty(count, dtype=np.int64)
    for k in range(count):
        i = nl[k, 0]
        j = nl[k, 1]
        dx = (s[j, 0] + nl[k, 2] - s[i, 0]) * L[0]
        dy = (s[j, 1] + nl[k, 3] - s[i, 1]) * L[1]
        cut = rad[i] + rad[j] + gap
        if dx * dx + dy * dy < cut * cut:
            sel[m] = k
            m += 1
    nw = 0
    n = s.shape[0]
    if not periodic:
        for i in range(n):
            for w in range(4):
                h = _wall_distance(s, L, i, w)
                if h < rad[i] + 0.5 * gap:
                    nw += 1
    a = np.empty(m + nw, dtype=np.int64)
    b = np.empty(m + nw, dtype=np.int64)
    shift = np.zeros((m + nw, 2), dtype=np.int64)
    normal = np.empty((m + nw, 2))
    dist = np.empty(m + nw)
    for c in range(m):
        k = sel[c]
        i = nl[k, 0]
        j = nl[k, 1]
        dx = (s[j, 0] + nl[k, 2] - s[i, 0]) * L[0]
        dy = (s[j, 1] + nl[k, 3] - s[i, 1]) * L[1]
        d = math.sqrt(dx * dx + dy * dy)
        a[c] = i
        b[c] = j
        shift[c, 0] = nl[k, 2]
        shift[c, 1] = nl[k, 3]
        if d > 0.0:
            normal[c, 0] = dx / d
            normal[c, 1] = dy / d
        else:
            normal[c, 0] = 1.0
            normal[c, 1] = 0.0
        dist[c] = d
    c = m
    if not periodic:
        for i in range(n):
            for w in range(4):
                h = _wall_distance(s, L, i, w)
                if h < rad[i] + 0.5 * gap:
                    a[c] = i
                    b[c] = -1 - w
                    normal[c, 0] = -1.0 if w == 0 else (1.0 if w == 1 else 0.0)
                    normal[c, 1] = -1.0 if w == 2 else (1.0 if w == 3 else 0.0)
                    dist[c] = h
                    c += 1
    return a, b, shift, normal, dist


@njit
def _wall_distance(s, L, i, w):
    if w == 0:
        return s[i, 0] * L[0]
    if w == 1:
        return L[0] - s[i, 0] * L[0]
    if w == 2:
        return s[i, 1] * L[1]
    return L[1] - s[i, 1] * L[1]


@njit
def rattler_mask(n, a, b, normal):
    """Iteratively mark rattlers (docs/physics.md §4).

    A disk is a rattler if it has fewer than 3 contacts with non-rattlers (walls count), or if
    all those contacts lie in one half-plane (largest gap between contact angles > π).  Removing
    a rattler may make its neighbours rattlers; repeat until nothing changes.
    Returns (mask (n,) bool, iterations).
    """
    m = a.shape[0]
    rattler = np.zeros(n, dtype=np.bool_)
    # contacts per disk (CSR): each contact appears at both of its disk ends
    deg = np.zeros(n + 1, dtype=np.int64)
    for c in range(m):
        deg[a[c] + 1] += 1
        if b[c] >= 0:
            deg[b[c] + 1] += 1
    for i in range(n):
        deg[i + 1] += deg[i]
    fill = deg[:-1].copy()
    other = np.empty(deg[n], dtype=np.int64)
    ang = np.empty(deg[n])
    for c in range(m):
        i = a[c]
        other[fill[i]] = b[c]
        ang[fill[i]] = math.atan2(normal[c, 1], normal[c, 0])
        fill[i] += 1
        j = b[c]
        if j >= 0:
            other[fill[j]] = i
            ang[fill[j]] = math.atan2(-normal[c, 1], -normal[c, 0])
            fill[j] += 1
    iterations = 0
    buf = np.empty(deg[n] + 1)
    changed = True
    while changed:
        changed = False
        iterations += 1
        for i in range(n):
            if rattler[i]:
                continue
            k = 0
            for q in range(deg[i], deg[i + 1]):
                o = other[q]
                if o < 0 or not rattler[o]:
                    buf[k] = ang[q]
                    k += 1
            bad = k < 3
            if not bad:
                t = np.sort(buf[:k])
                gap = t[0] + 2.0 * math.pi - t[k - 1]
                for q in range(1, k):
                    if t[q] - t[q - 1] > gap:
                        gap = t[q] - t[q - 1]
                bad = gap > math.pi
            if bad:
                rattler[i] = True
                changed = True
    return rattler, iterations
