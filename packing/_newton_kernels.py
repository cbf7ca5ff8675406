"""numba kernels of the Newton polisher (:mod:`packing.newton`): the enthalpy's gradient and
sparse Hessian on the current contact network.

Plain arrays in and out (docs/README.md, "Layout"), as in :mod:`packing._kernels`.  Positions are
reduced (s, real x = s ∘ L), sizes are *radii*; the contacts are the rows (i, j, n_x, n_y) of a
:func:`packing._kernels.build_neighbors` list built with skin 0, i.e. the overlapping pairs.

Degrees of freedom (docs/physics.md §3, (3.9)): the real displacement u_i of every disk at fixed
box, then the log box scales λ_a (L_a → L_a e^{λ_a}, affine at fixed s).  All derivatives are
taken at u = 0, λ = 0, so the Hessian is that of ℋ = U + p_t V in the current box; a step
(u, λ) moves the state to s ← s + u/L, L ← L e^λ.

Contact law, in the general form f = σ^(−k) (δ/σ)^(α−1) (docs/physics.md §2, (2.3) is k = 0):
U = σ^(1−k) (δ/σ)^α / α and the normal stiffness k_n = df/dδ = (α−1) σ^(−k−1) (δ/σ)^(α−2).
For a pair at distance d along the unit normal n (from i towards j's image), r = d n, the
second derivatives of its energy with respect to the separation are (3.10)

    K = k_n n nᵀ − (f/d) (I − n nᵀ),

the second term negative for repulsive contacts.  With λ the separation moves as r_a e^{λ_a}, so
∂²U/∂r_a∂λ_b = −f n_a δ_ab + K_ab r_b and ∂²U/∂λ_a∂λ_b = K_ab r_a r_b − f n_a r_a δ_ab; p_t V
adds p_t V to every λλ entry.  A wall contact (wall at distance h, σ = 2r, δ = r − h) is the 1D
version with h moving as e^{λ} h; gravity U = m g y adds m g to (u_iy, λ_y) and m g y to (λ_y, λ_y).
"""

from __future__ import annotations

import math

import numpy as np

from packing.jit import njit


@njit
def law(x, sig, alpha, kexp):
    """(f, U, k_n) of the contact law at relative overlap x = δ/σ > 0 and σ.

    f = σ^(−k) x^(α−1), U = σ^(1−k) x^α / α, k_n = df/dδ = (α−1) σ^(−k−1) x^(α−2).
    """
    c = 1.0 if kexp == 0.0 else sig ** (-kexp)
    if alpha == 2.0:
        return c * x, c * sig * 0.5 * x * x, c / sig
    if alpha == 2.5:
        r = math.sqrt(x)
        return c * x * r, c * sig * 0.4 * x * x * r, c * 1.5 * r / sig
    return (c * x ** (alpha - 1.0), c * sig * x ** alpha / alpha,
            c * (alpha - 1.0) * x ** (alpha - 2.0) / sig)


@njit
def _add(rows, cols, vals, m, a, b, v):
    """Append entry (a, b, v) when both indices are live (>= 0); returns the new count."""
    if a >= 0 and b >= 0:
        rows[m] = a
        cols[m] = b
        vals[m] = v
        m += 1
    return m


@njit
def assemble(s, L, rad, nl, count, periodic, alpha, kexp, pt, pty, g, box_dof, dof, gn, fmin,
             rows, cols, vals, grad):
    """Gradient and Hessian (COO, duplicates to be summed) of ℋ on the pair rows ``nl[:count]``.

    Parameters
    ----------
    s : (n, 2) reduced positions;  L : (2,) box;  rad : (n,) radii.
    nl : (cap, 4) int64 pair rows (i, j, n_x, n_y) with their image shifts; count rows used.
        Rows whose disks do not overlap are skipped.
    periodic : bool.  Without it the four walls x = 0, L_x, y = 0, L_y act (σ = 2r).
    alpha, kexp : the contact law f = σ^(−k)(δ/σ)^(α−1).
    pt, pty : target pressure, or σ_xx and σ_yy of two pistons (they enter only the λλ
        entries and the λ gradient: row λ_a is ∂/∂λ of σ_aa V, not symmetric when σ_xx ≠ σ_yy,
        since the pistons' work is then not a potential; physics.md §3).
    g : gravity (walls only; 0 for none).
    box_dof : (2,) int64, the degree of freedom of λ_x and λ_y (the same index for one common
        scale; −1 for a fixed box).
    dof : (n,) int64, index of u_ix (u_iy is dof + 1), or −1 for a disk held fixed.
    gn : (n,) bool, pairs touching a disk with gn[i] get the Gauss–Newton form k_s n nᵀ in
        their disk–disk blocks, with the secant stiffness k_s = f/δ and no tension term
        (rattlers; see :mod:`packing.newton`).
    fmin : contacts (pairs and walls) whose contact-law force is below ``fmin`` are left out,
        as if open (0: every overlapping contact; :mod:`packing.hessian` passes the force
        below which a contact is in doubt).
    rows, cols, vals : output triplets (capacity >= 36·count + 24·n + 8).
    grad : (ndof,) output, ∂ℋ/∂(u, λ) (zeroed here).

    Returns
    -------
    int
        Number of triplets written, or −1 if the capacity was too small.
    """
    n = s.shape[0]
    cap = rows.shape[0]
    if cap < 36 * count + 24 * n + 8:
        return -1
    grad[:] = 0.0
    m = 0
    bx = box_dof[0]
    by = box_dof[1]
    Lx = L[0]
    Ly = L[1]
    for k in range(count):
        i = nl[k, 0]
        j = nl[k, 1]
        rx = (s[j, 0] + nl[k, 2] - s[i, 0]) * Lx
        ry = (s[j, 1] + nl[k, 3] - s[i, 1]) * Ly
        sig = rad[i] + rad[j]
        d2 = rx * rx + ry * ry
        if not d2 < sig * sig or d2 == 0.0:
            continue
        d = math.sqrt(d2)
        f, e, kn = law((sig - d) / sig, sig, alpha, kexp)
        if f < fmin:
            continue
        nx = rx / d
        ny = ry / d
        t = f / d
        # full pair block K and the block used between disks (Gauss-Newton next to rattlers)
        kxx = kn * nx * nx - t * (1.0 - nx * nx)
        kyy = kn * ny * ny - t * (1.0 - ny * ny)
        kxy = kn * nx * ny + t * nx * ny
        if gn[i] or gn[j]:
            # secant stiffness f/δ: the linear model's step then removes a lone overlap
            # exactly (harmonic: f/δ = k_n; Hertz: Newton on k_n would only divide δ by 3)
            ks = f / (sig - d)
            bxx = ks * nx * nx
            byy = ks * ny * ny
            bxy = ks * nx * ny
        else:
            bxx = kxx
            byy = kyy
            bxy = kxy
        di = dof[i]
        dj = dof[j]
        # gradient: ∂U/∂u_i = +f n, ∂U/∂u_j = −f n; ∂U/∂λ_a = −f n_a r_a
        if di >= 0:
            grad[di] += f * nx
            grad[di + 1] += f * ny
        if dj >= 0:
            grad[dj] -= f * nx
            grad[dj + 1] -= f * ny
        if bx >= 0:
            grad[bx] -= f * nx * rx
        if by >= 0:
            grad[by] -= f * ny * ry
        # disk-disk blocks
        for (a, ia) in ((0, di), (1, di + 1)):
            if di < 0:
                break
            for (b, jb) in ((0, dj), (1, dj + 1)):
                if dj < 0:
                    break
                v = bxx if a + b == 0 else (byy if a + b == 2 else bxy)
                m = _add(rows, cols, vals, m, ia, jb, -v)
                m = _add(rows, cols, vals, m, jb, ia, -v)
        if di >= 0:
            m = _add(rows, cols, vals, m, di, di, bxx)
            m = _add(rows, cols, vals, m, di, di + 1, bxy)
            m = _add(rows, cols, vals, m, di + 1, di, bxy)
            m = _add(rows, cols, vals, m, di + 1, di + 1, byy)
        if dj >= 0:
            m = _add(rows, cols, vals, m, dj, dj, bxx)
            m = _add(rows, cols, vals, m, dj, dj + 1, bxy)
            m = _add(rows, cols, vals, m, dj + 1, dj, bxy)
            m = _add(rows, cols, vals, m, dj + 1, dj + 1, byy)
        # disk-scale blocks: C_ab = ∂²U/∂r_a∂λ_b = −f n_a δ_ab + K_ab r_b, at j (+) and i (−)
        cxx = -f * nx + kxx * rx
        cyx = kxy * rx
        cxy = kxy * ry
        cyy = -f * ny + kyy * ry
        for (q, sign) in ((dj, 1.0), (di, -1.0)):
            if q < 0:
                continue
            m = _add(rows, cols, vals, m, q, bx, sign * cxx)
            m = _add(rows, cols, vals, m, bx, q, sign * cxx)
            m = _add(rows, cols, vals, m, q + 1, bx, sign * cyx)
            m = _add(rows, cols, vals, m, bx, q + 1, sign * cyx)
            m = _add(rows, cols, vals, m, q, by, sign * cxy)
            m = _add(rows, cols, vals, m, by, q, sign * cxy)
            m = _add(rows, cols, vals, m, q + 1, by, sign * cyy)
            m = _add(rows, cols, vals, m, by, q + 1, sign * cyy)
        # scale-scale block
        m = _add(rows, cols, vals, m, bx, bx, kxx * rx * rx - f * nx * rx)
        m = _add(rows, cols, vals, m, by, by, kyy * ry * ry - f * ny * ry)
        m = _add(rows, cols, vals, m, bx, by, kxy * rx * ry)
        m = _add(rows, cols, vals, m, by, bx, kxy * rx * ry)
    if not periodic:
        for i in range(n):
            r = rad[i]
            sig = 2.0 * r
            di = dof[i]
            for w in range(4):
                axis = w // 2
                if w == 0:
                    h = s[i, 0] * Lx
                elif w == 1:
                    h = Lx - s[i, 0] * Lx
                elif w == 2:
                    h = s[i, 1] * Ly
                else:
                    h = Ly - s[i, 1] * Ly
                if not h < r:
                    continue
                f, e, kn = law((r - h) / sig, sig, alpha, kexp)
                if f < fmin:
                    continue
                # h = e^λ h0 moves with the scale; ∂h/∂u = +1 (w even) or −1 (w odd)
                sg = 1.0 if w % 2 == 0 else -1.0
                q = di + axis if di >= 0 else -1
                ba = bx if axis == 0 else by
                if q >= 0:
                    grad[q] -= f * sg
                if ba >= 0:
                    grad[ba] -= f * h
                m = _add(rows, cols, vals, m, q, q, kn)
                m = _add(rows, cols, vals, m, q, ba, sg * (kn * h - f))
                m = _add(rows, cols, vals, m, ba, q, sg * (kn * h - f))
                m = _add(rows, cols, vals, m, ba, ba, kn * h * h - f * h)
        if g > 0.0:
            for i in range(n):
                w = math.pi * rad[i] * rad[i] * g
                y = s[i, 1] * Ly
                q = dof[i] + 1 if dof[i] >= 0 else -1
                if q >= 0:
                    grad[q] += w
                if by >= 0:
                    grad[by] += w * y
                m = _add(rows, cols, vals, m, q, by, w)
                m = _add(rows, cols, vals, m, by, q, w)
                m = _add(rows, cols, vals, m, by, by, w * y)
    V = Lx * Ly
    if bx >= 0:
        grad[bx] += pt * V
    if by >= 0:
        grad[by] += pty * V
    m = _add(rows, cols, vals, m, bx, bx, pt * V)
    m = _add(rows, cols, vals, m, by, by, pty * V)
    m = _add(rows, cols, vals, m, bx, by, pt * V)
    m = _add(rows, cols, vals, m, by, bx, pty * V)
    return m


@njit
def contact_keys(s, L, rad, nl, count):
    """Sorted keys i·n + j (i <= j) of the overlapping pairs among ``nl[:count]`` (one per row
    that overlaps, so a pair touching through two images appears twice)."""
    n = s.shape[0]
    keys = np.empty(count, dtype=np.int64)
    m = 0
    for k in range(count):
        i = nl[k, 0]
        j = nl[k, 1]
        rx = (s[j, 0] + nl[k, 2] - s[i, 0]) * L[0]
        ry = (s[j, 1] + nl[k, 3] - s[i, 1]) * L[1]
        sig = rad[i] + rad[j]
        if rx * rx + ry * ry < sig * sig:
            a = min(i, j)
            b = max(i, j)
            keys[m] = a * n + b
            m += 1
    return np.sort(keys[:m])
