"""Kernel of the refined force solve: the residual of the equilibrium equations in
double-double (docs/physics.md §5.3, Eq. 5.11).

Plain arrays in and out; the arithmetic is :mod:`packing.double_double`.
"""

from __future__ import annotations

from packing.double_double import (branch, dd_add, dd_div, dd_law_force, dd_mul, two_prod,
                                   two_sum, wall_branch)
from packing.jit import njit

OK = 0
#: a contact's branch vector has length 0 (coincident centres): no normal
DEGENERATE = 1


@njit
def balance(xh, xl, L, a, b, shift, ra, rb, fh, fl, targets, bh, bl, babs, vir):
    """Net contact force on every backbone disk and the virial stress, in double-double.

    Parameters
    ----------
    xh, xl : (n, 2) float64
        Centres, high and low parts.
    L : (2,) float64
        Box lengths.
    a, b : (N_c,) int64
        The bodies of each backbone contact: disks a, b (b = −1 − w for wall w); the branch
        vector is x_b + shift ∘ L − x_a.
    shift : (N_c, 2) int64
    ra, rb : (N_c,) int64
        Balance row pair (2k, 2k+1 → k) of a and of b among the backbone disks (rb = −1 for a
        wall).
    fh, fl : (N_c,) float64
        Contact forces, high and low parts (compressive > 0).
    targets : (3,) float64
        Target pressure p_t, σ_xx and σ_yy.
    bh, bl : (2N′,) float64, out
        Σ_c f_c (±n_c) on every backbone disk: x row 2k, y row 2k+1 (zeroed here).
    babs : (2N′,) float64, out
        Σ_c |f_c n_c| of the same rows, in double: the size of the terms, for error bounds.
    vir : (6,) float64, out
        Pairs (difference, size): p(f) − p_t with p(f) = Σ_c f_c d_c / (2V), then
        σ_xx(f) − σ_xx and σ_yy(f) − σ_yy with σ_aa(f) = Σ_c f_c n_a r_a / V, V = L_x L_y
        (each difference computed in double-double, then rounded), each followed by the same
        sum of |terms| in double.

    Returns
    -------
    int
        OK, or DEGENERATE where a branch vector has length 0.
    """
    for k in range(bh.shape[0]):
        bh[k] = 0.0
        bl[k] = 0.0
        babs[k] = 0.0
    status = OK
    wh = 0.0
    wl = 0.0
    xxh = 0.0
    xxl = 0.0
    yyh = 0.0
    yyl = 0.0
    wabs = 0.0
    xxabs = 0.0
    yyabs = 0.0
    for c in range(a.shape[0]):
        i = a[c]
        j = b[c]
        if j >= 0:
            dxh, dxl, dyh, dyl, dh, dl = branch(xh, xl, L, i, j, shift[c, 0], shift[c, 1])
            if not dh > 0.0:
                status = DEGENERATE
                continue
            uh, ul = dd_div(fh[c], fl[c], dh, dl)          # f / d: then f n = (f / d) r
            vxh, vxl = dd_mul(uh, ul, dxh, dxl)
            vyh, vyl = dd_mul(uh, ul, dyh, dyl)
        else:
            nx, ny, dh, dl = wall_branch(xh, xl, L, i, -1 - j)
            vxh, vxl = two_prod(fh[c], nx)
            vyh, vyl = two_prod(fh[c], ny)
            vxl += fl[c] * nx
            vyl += fl[c] * ny
        qh, ql = dd_mul(fh[c], fl[c], dh, dl)
        wh, wl = dd_add(wh, wl, qh, ql)
        wabs += abs(fh[c]) * dh
        # f n_a r_a: the a component of f n times that of the branch vector r = d n
        if j >= 0:
            qh, ql = dd_mul(vxh, vxl, dxh, dxl)
            sh, sl = dd_mul(vyh, vyl, dyh, dyl)
        else:
            qh, ql = dd_mul(vxh, vxl, nx * dh, nx * dl)
            sh, sl = dd_mul(vyh, vyl, ny * dh, ny * dl)
        xxh, xxl = dd_add(xxh, xxl, qh, ql)
        yyh, yyl = dd_add(yyh, yyl, sh, sl)
        xxabs += abs(qh)
        yyabs += abs(sh)
        # the contact pushes a by −f n and b by +f n
        p = 2 * ra[c]
        bh[p], bl[p] = dd_add(bh[p], bl[p], -vxh, -vxl)
        bh[p + 1], bl[p + 1] = dd_add(bh[p + 1], bl[p + 1], -vyh, -vyl)
        babs[p] += abs(vxh)
        babs[p + 1] += abs(vyh)
        if j >= 0:
            q = 2 * rb[c]
            bh[q], bl[q] = dd_add(bh[q], bl[q], vxh, vxl)
            bh[q + 1], bl[q + 1] = dd_add(bh[q + 1], bl[q + 1], vyh, vyl)
            babs[q] += abs(vxh)
            babs[q + 1] += abs(vyh)
    vh, vl = two_prod(L[0], L[1])             # V exactly
    ph, pl = dd_div(wh, wl, 2.0 * vh, 2.0 * vl)
    ph, pl = dd_add(ph, pl, -targets[0], 0.0)
    vir[0] = ph + pl
    vir[1] = wabs / (2.0 * vh)
    ph, pl = dd_div(xxh, xxl, vh, vl)
    ph, pl = dd_add(ph, pl, -targets[1], 0.0)
    vir[2] = ph + pl
    vir[3] = xxabs / vh
    ph, pl = dd_div(yyh, yyl, vh, vl)
    ph, pl = dd_add(ph, pl, -targets[2], 0.0)
    vir[4] = ph + pl
    vir[5] = yyabs / vh
    return status


@njit
def add(xh, xl, step):
    """x ← x + step in double-double ((m,) arrays, step float64), in place."""
    for c in range(xh.shape[0]):
        xh[c], xl[c] = dd_add(xh[c], xl[c], step[c], 0.0)


@njit
def law_forces(xh, xl, rad, L, a, b, shift, alpha, kexp, scale, fh, fl):
    """The contact-law force of every backbone contact in double-double, times ``scale``.

    f = σ^(−k) (δ/σ)^(α−1) (:func:`packing.double_double.dd_law_force`) with δ = r_a + r_b − d
    for a pair and δ = r_a − h, σ = 2 r_a for a wall (b = −1 − w), the distances d, h from the
    double-double centres; ``scale`` a double (the target over the law's own pressure, 1.0
    for none).  Writes (fh, fl), shape (N_c,); returns OK, or DEGENERATE where a branch
    vector has length 0.
    """
    status = OK
    for c in range(a.shape[0]):
        i = a[c]
        j = b[c]
        if j >= 0:
            dxh, dxl, dyh, dyl, dh, dl = branch(xh, xl, L, i, j, shift[c, 0], shift[c, 1])
            if not dh > 0.0:
                status = DEGENERATE
            sh, sl = two_sum(rad[i], rad[j])
            oh, ol = dd_add(sh, sl, -dh, -dl)
        else:
            nx, ny, dh, dl = wall_branch(xh, xl, L, i, -1 - j)
            sh, sl = 2.0 * rad[i], 0.0
            oh, ol = dd_add(rad[i], 0.0, -dh, -dl)
        gh, gl = dd_law_force(oh, ol, sh, sl, alpha, kexp)
        fh[c], fl[c] = dd_mul(gh, gl, scale, 0.0)
    return status


@njit
def transpose(xh, xl, L, a, b, shift, ra, rb, yh, yl, kinds, sh, sl, factor, fh, fl, fabs):
    """Contact forces f = Aᵀ y of multipliers y on the equations, in double-double.

    The transpose of the rows :func:`balance` computes: f_c = n_c · (y_b − y_a) over the
    balance rows (a wall contact: −n_c · y_a), plus Σ_s y_s · factor · S_s,c over the scale
    rows, with S_p,c = d_c / (2V) (the pressure), S_xx,c = n_x r_x / V and S_yy,c = n_y r_y / V
    (r = d n the branch vector; d the centre–wall distance h for a wall), the normals and
    distances from the double-double centres.  A force of this form lies in the row space of
    A, the space of the minimum-norm solution, to double-double rounding.

    Parameters
    ----------
    xh, xl, L, a, b, shift, ra, rb
        As :func:`balance`.
    yh, yl : (2N′,) float64
        Multipliers of the balance rows of every backbone disk (0 on rows not imposed).
    kinds : (k,) int64
        The scale rows: 0 pressure, 1 σ_xx, 2 σ_yy.
    sh, sl : (k,) float64
        Their multipliers.
    factor : float64
        The scale rows' factor (the system's row scaling).
    fh, fl : (N_c,) float64, out
        The forces, high and low parts.
    fabs : (N_c,) float64, out
        Σ |terms| of each force in double: the size of its rounding, for error bounds.

    Returns
    -------
    int
        OK, or DEGENERATE where a branch vector has length 0.
    """
    status = OK
    vh, vl = two_prod(L[0], L[1])             # V exactly
    for c in range(a.shape[0]):
        i = a[c]
        j = b[c]
        p = 2 * ra[c]
        if j >= 0:
            dxh, dxl, dyh, dyl, dh, dl = branch(xh, xl, L, i, j, shift[c, 0], shift[c, 1])
            if not dh > 0.0:
                status = DEGENERATE
                fh[c] = 0.0
                fl[c] = 0.0
                fabs[c] = 0.0
                continue
            q = 2 * rb[c]
            ux, uxl = dd_add(yh[q], yl[q], -yh[p], -yl[p])
            uy, uyl = dd_add(yh[q + 1], yl[q + 1], -yh[p + 1], -yl[p + 1])
            # n · (y_b − y_a) = (d_x u_x + d_y u_y) / d
            qh, ql = dd_mul(dxh, dxl, ux, uxl)
            th, tl = dd_mul(dyh, dyl, uy, uyl)
            qh, ql = dd_add(qh, ql, th, tl)
            gh, gl = dd_div(qh, ql, dh, dl)
            size = (abs(dxh * ux) + abs(dyh * uy)) / dh
            # the branch vector's components times those of the normal: d_a² / d
            nxh, nxl = dd_div(dxh, dxl, dh, dl)
            nyh, nyl = dd_div(dyh, dyl, dh, dl)
            rxh, rxl = dd_mul(nxh, nxl, dxh, dxl)
            ryh, ryl = dd_mul(nyh, nyl, dyh, dyl)
        else:
            nx, ny, dh, dl = wall_branch(xh, xl, L, i, -1 - j)
            gh, gl = dd_add(-nx * yh[p], -nx * yl[p], -ny * yh[p + 1], -ny * yl[p + 1])
            size = abs(nx * yh[p]) + abs(ny * yh[p + 1])
            rxh, rxl = nx * nx * dh, nx * nx * dl
            ryh, ryl = ny * ny * dh, ny * ny * dl
        for s in range(kinds.shape[0]):
            if kinds[s] == 0:
                ch, cl = dd_div(dh, dl, 2.0 * vh, 2.0 * vl)
            elif kinds[s] == 1:
                ch, cl = dd_div(rxh, rxl, vh, vl)
            else:
                ch, cl = dd_div(ryh, ryl, vh, vl)
            ch, cl = dd_mul(ch, cl, factor, 0.0)
            th, tl = dd_mul(ch, cl, sh[s], sl[s])
            gh, gl = dd_add(gh, gl, th, tl)
            size += abs(th)
        fh[c] = gh
        fl[c] = gl
        fabs[c] = size
    return status
