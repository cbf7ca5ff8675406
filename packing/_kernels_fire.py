"""FIRE 2.0 with box degrees of freedom: the minimiser of the ``packing`` kernels.

:func:`fire_run` runs a chunk of steps on plain arrays (parameter and state slots in
:mod:`packing._kernels_slots`) and returns a status code; the particle passes exist serial and
parallel from one source (``packing.jit.twin``) with bitwise the same result
(:mod:`packing._kernels`).  Convergence measure and stagnation: docs/physics.md §3.
"""

from __future__ import annotations

import math

import numpy as np

from numba import prange

from packing.jit import njit, twin
from packing._kernels_slots import (N_SLAB_MAX, CONVERGED, CHUNK_DONE, MAX_STEPS, STAGNATED,
                                    NONFINITE, UPHILL, NL_OVERFLOW, UNJAMMED, IP_PERIODIC,
                                    IP_SCALE_MODE, IP_NDELAY, IP_MAX_STEPS, IP_STALL, IP_NPNEG_MAX,
                                    IP_CHUNK, IP_GRAVITY, IP_PARALLEL, IP_VERLET, FP_PT, FP_PTY,
                                    FP_ALPHA_LAW, FP_G,
                                    FP_FTOL, FP_PTOL, FP_DTMAX, FP_DTMIN, FP_FINC, FP_FDEC,
                                    FP_ASTART, FP_FALPHA, FP_DMAX, FP_SKIN, FP_MASS, FP_UNJAM,
                                    FP_LAW_SCALED, IS_STEP, IS_NPOS, IS_NNEG, IS_LAST_IMPROVE,
                                    IS_NL_COUNT, IS_REBUILDS, FS_DT, FS_ALPHA, FS_MARK, FS_HMARK,
                                    O_U, O_P, O_FMAX, O_FBAR, O_NC, O_WXX, O_WYY, O_PX, O_PY, O_GY,
                                    O_RATIO)
from packing._kernels_forces import all_forces, n_chunks, work_array
from packing._kernels_nl import build_neighbors, group_pairs


@njit
def _box_forces(out, L, mode, pt, pty, Fb):
    """Generalised forces on the log box scales: −∂(U + p_t V)/∂ ln L_a (at fixed s); with two
    pistons at σ_xx = pt, σ_yy = pty, W_aa − σ_aa V (docs/physics.md §3)."""
    V = L[0] * L[1]
    fx = out[O_WXX] - pt * V
    fy = out[O_WYY] + out[O_GY] - pty * V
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
def _ratio(out, mode, periodic, pt, pty, ftol, ptol, unjam_u, n):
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
        rp = abs(out[O_PY] - pty) / (ptol * pty)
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
    pty = fpar[FP_PTY]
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
    verlet = ipar[IP_VERLET] != 0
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
    _box_forces(out, L, mode, pt, pty, Fb)

    # Each step makes two passes over the disks besides the force loop: (1) max|F|, F·v, |v|²,
    # |F|² (inside all_forces), (2) velocity update and FIRE mixing, position update and the
    # neighbour-list displacement bound; a third only when the displacement cap bites.
    for _ in range(ipar[IP_CHUNK]):
        r = _ratio(out, mode, periodic, pt, pty, ftol, ptol, fpar[FP_UNJAM], n)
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
        Hnow = out[O_U] + (0.5 * (pt + pty) * L[0] * L[1] if mode != 0 else 0.0)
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
        # the kick before the mixing: ½Δt_old (Verlet form: power and mixing on the synchronous
        # velocity v + ½Δt_old F, docs/physics.md (3.12)); the Euler form's is set below
        h = 0.5 * dt
        if verlet:
            P += h * (f2p + (Fb[0] * Fb[0] + Fb[1] * Fb[1]) / M)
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
            if verlet:
                h = 0.0
        # semi-implicit Euler: v <- v + dt F, then FIRE mixing v <- (1 - a) v + a |v| F/|F|.
        # |v + dt F|² = |v|² + 2 dt F·v + dt² |F|² from the sums of the force pass.
        if not verlet:
            h = dt
        v2 = v2p + 2.0 * h * Pp + h * h * f2p
        if v2 < 0.0:
            v2 = 0.0
        f2 = f2p
        for k in range(2):
            vb[k] += h * Fb[k] / M
            v2 += M * vb[k] * vb[k]
            f2 += Fb[k] * Fb[k] / M
        c = a * math.sqrt(v2 / f2) if f2 > 0.0 else 0.0
        keep = (1.0 - a) if f2 > 0.0 else 1.0
        if verlet:
            c += 0.5 * dt  # the second half kick, with the new Δt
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
                _advance_parallel(s, vel, F, s_ref, L, keep, c, h, hx, hy, chunks)
            else:
                _advance_serial(s, vel, F, s_ref, L, keep, c, h, hx, hy, chunks)
        else:
            if par:
                _mix_parallel(vel, F, keep, c, h, chunks)
            else:
                _mix_serial(vel, F, keep, c, h, chunks)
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
        _box_forces(out, L, mode, pt, pty, Fb)
    out[O_RATIO] = _ratio(out, mode, periodic, pt, pty, ftol, ptol, fpar[FP_UNJAM], n)
    return CHUNK_DONE
