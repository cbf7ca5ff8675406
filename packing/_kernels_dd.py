"""Double-double kernels: the contact forces of a packing in extended precision.

Positions are double-double numbers hi + lo, and every force, overlap and virial is computed
with the arithmetic of :mod:`packing.double_double` (about 106 significant bits).

Status codes of :func:`net_forces` and :func:`wall_forces`: 0 ok; 1 a contact of the given
network has no overlap in double-double (its force is then the law continued to δ <= 0 with its
sign: a tension).
"""

from __future__ import annotations

import math

from packing.double_double import (branch, dd_add, dd_div, dd_law_force, dd_mul,
                                   two_prod, two_sum, wall_branch)
from packing.jit import njit

OK = 0
OPENED = 1


@njit
def net_forces(xh, xl, rad, L, a, b, shift, alpha, kexp, fh, fl, ch, cl, vir):
    """The net contact force on every disk, each contact's force and the virial Σ_c f_c r_c,
    in double-double, over a given network (contacts held even where they open).

    Parameters
    ----------
    xh, xl : (n, 2) float64
        Positions, high and low parts.
    rad : (n,) float64
        Radii (exact as stored).
    L : (2,) float64
        Periodic box lengths (exact as stored).
    a, b : (m,) int64
        Disk pairs of the backbone contacts (a != b); the branch vector is
        x_b + shift ∘ L − x_a.
    shift : (m, 2) int64
    alpha, kexp : float
        The law f = σ^(−k) (δ/σ)^(α−1) (α 2 or 2.5, k 0 or 1).
    fh, fl : (n, 2) float64, out
        Net force on each disk (zeroed here).
    ch, cl : (m,) float64, out
        Force of each contact (> 0: repulsive; < 0 the law's continuation where δ < 0).
    vir : (2,) float64, out
        High and low parts of Σ_c f_c r_c, r_c the centre distance.

    Returns
    -------
    int
        OK, or OPENED where some contact's overlap is not positive.
    """
    n = xh.shape[0]
    for i in range(n):
        for k in range(2):
            fh[i, k] = 0.0
            fl[i, k] = 0.0
    status = OK
    wh = 0.0
    wl = 0.0
    for c in range(a.shape[0]):
        i = a[c]
        j = b[c]
        dxh, dxl, dyh, dyl, rh, rl = branch(xh, xl, L, i, j, shift[c, 0], shift[c, 1])
        sh, sl = two_sum(rad[i], rad[j])
        dh, dl = dd_add(sh, sl, -rh, -rl)
        if not dh > 0.0:
            status = OPENED
        gh, gl = dd_law_force(dh, dl, sh, sl, alpha, kexp)
        ch[c] = gh
        cl[c] = gl
        qh, ql = dd_mul(gh, gl, rh, rl)
        wh, wl = dd_add(wh, wl, qh, ql)
        # the force on j is +f n, on i it is -f n, n = d / r
        uh, ul = dd_div(gh, gl, rh, rl)
        vxh, vxl = dd_mul(uh, ul, dxh, dxl)
        vyh, vyl = dd_mul(uh, ul, dyh, dyl)
        fh[j, 0], fl[j, 0] = dd_add(fh[j, 0], fl[j, 0], vxh, vxl)
        fh[j, 1], fl[j, 1] = dd_add(fh[j, 1], fl[j, 1], vyh, vyl)
        fh[i, 0], fl[i, 0] = dd_add(fh[i, 0], fl[i, 0], -vxh, -vxl)
        fh[i, 1], fl[i, 1] = dd_add(fh[i, 1], fl[i, 1], -vyh, -vyl)
    vir[0] = wh
    vir[1] = wl
    return status


@njit
def overlaps(xh, xl, rad, L, a, b, shift, dh_out, dl_out):
    """The overlap δ = r_a + r_b − |x_b + shift ∘ L − x_a| of each pair in double-double
    (high and low parts into ``dh_out``, ``dl_out``, shape (m,))."""
    for c in range(a.shape[0]):
        i = a[c]
        j = b[c]
        dxh, dxl, dyh, dyl, rh, rl = branch(xh, xl, L, i, j, shift[c, 0], shift[c, 1])
        sh, sl = two_sum(rad[i], rad[j])
        dh_out[c], dl_out[c] = dd_add(sh, sl, -rh, -rl)


@njit
def rescale(xh, xl, L_old, L_new):
    """x_k ← x_k (L_new,k / L_old,k) in double-double, in place: the reduced coordinates x/L
    kept to double-double as the box goes from L_old to L_new (both (2,) float64)."""
    for k in range(2):
        ch, cl = dd_div(L_new[k], 0.0, L_old[k], 0.0)
        for i in range(xh.shape[0]):
            xh[i, k], xl[i, k] = dd_mul(xh[i, k], xl[i, k], ch, cl)


@njit
def wrap(xh, xl, L, image):
    """Wrap x into [0, L) in double-double, in place (x ← x − k L, k = floor(x / L)); the
    integers k into ``image`` (n, 2) int64."""
    for i in range(xh.shape[0]):
        for k in range(2):
            q = math.floor(xh[i, k] / L[k])
            if xh[i, k] - q * L[k] >= L[k]:
                q += 1.0
            image[i, k] = int(q)
            if q != 0.0:
                ph, pl = two_prod(q, L[k])
                xh[i, k], xl[i, k] = dd_add(xh[i, k], xl[i, k], -ph, -pl)


@njit
def add_step(xh, xl, step):
    """x ← x + step in double-double (step (n, 2) float64), in place."""
    for i in range(xh.shape[0]):
        for k in range(2):
            xh[i, k], xl[i, k] = dd_add(xh[i, k], xl[i, k], step[i, k], 0.0)


@njit
def wall_forces(xh, xl, rad, L, disk, wall, alpha, kexp, fh, fl, ch, cl, load):
    """Add the forces of given disk–wall contacts to the net forces, in double-double.

    A disk–wall contact has the law of a pair with σ = 2r (the disk's *diameter*) and overlap
    δ = r − h, h the centre–wall distance; the wall pushes the disk along −n, n the normal
    towards the wall (:func:`packing.double_double.wall_branch`).

    Parameters
    ----------
    xh, xl : (n, 2) float64
        Positions, high and low parts (inside the walls x = 0, L_x, y = 0, L_y).
    rad : (n,) float64
        Radii.
    L : (2,) float64
        Box lengths.
    disk, wall : (m,) int64
        The disk of each contact and its wall (0 left, 1 right, 2 bottom, 3 top).
    alpha, kexp : float
        The law, as in :func:`net_forces`.
    fh, fl : (n, 2) float64, in and out
        Net forces, added to (not zeroed: call after :func:`net_forces`).
    ch, cl : (m,) float64, out
        Force of each contact.
    load : (4, 2) float64, out
        High and low parts of each wall's total load Σ f (zeroed here).

    Returns
    -------
    int
        OK, or OPENED where some contact's overlap is not positive.
    """
    for w in range(4):
        load[w, 0] = 0.0
        load[w, 1] = 0.0
    status = OK
    for c in range(disk.shape[0]):
        i = disk[c]
        w = wall[c]
        nx, ny, hh, hl = wall_branch(xh, xl, L, i, w)
        dh, dl = dd_add(rad[i], 0.0, -hh, -hl)
        if not dh > 0.0:
            status = OPENED
        gh, gl = dd_law_force(dh, dl, 2.0 * rad[i], 0.0, alpha, kexp)
        ch[c] = gh
        cl[c] = gl
        load[w, 0], load[w, 1] = dd_add(load[w, 0], load[w, 1], gh, gl)
        # n is ±1 along one axis: the force −f n is exact in double-double
        k = 0 if ny == 0.0 else 1
        sg = nx + ny
        fh[i, k], fl[i, k] = dd_add(fh[i, k], fl[i, k], -sg * gh, -sg * gl)
    return status


@njit
def wall_overlaps(xh, xl, rad, L, disk, wall, dh_out, dl_out):
    """The overlap δ = r − h of each disk–wall pair in double-double (h the centre–wall
    distance; high and low parts into ``dh_out``, ``dl_out``, shape (m,))."""
    for c in range(disk.shape[0]):
        i = disk[c]
        nx, ny, hh, hl = wall_branch(xh, xl, L, i, wall[c])
        dh_out[c], dl_out[c] = dd_add(rad[i], 0.0, -hh, -hl)
