"""numba kernels of ``stats``: the Z = 4 grain-state map and the 1-D nearest-neighbour search.

Plain C-contiguous float64/int64 arrays in and out, integer status codes out, no Python objects,
no exceptions (docs/README.md, "Layout").  Angles are radians, forces and loads are in the
caller's force unit.  The public, validated wrappers are in :mod:`stats.grains` and
:mod:`stats.h`; the meaning of every status code is spelled out in
:data:`stats.grains.INVERSE_STATUS` and :data:`stats.grains.CONE_STATUS`.

Conventions (docs/physics.md §6): θ is the direction of the
contact normal from the grain centre towards the contact; forces are compressive and >= 0 for a
stable grain; w_x = ½ Σ f |cos θ|, w_y = ½ Σ f |sin θ|.
"""

from __future__ import annotations

import math

import numpy as np

from packing.jit import njit
from stats.angles import TWO_PI


# --- status codes of grain_inverse ---------------------------------------------------------
INV_OK = 0                      # well conditioned 2x2 load map; unique forces
INV_ILL_CONDITIONED = 1         # unique forces, but rcond < rcond_ill: accuracy ~ eps / rcond
INV_SINGULAR_CONSISTENT = 2     # load map singular, loads consistent: minimum-norm balanced forces
INV_SINGULAR_INCONSISTENT = 3   # load map singular, loads inconsistent: least-squares forces
INV_DEGENERATE = 4              # contact directions collinear: balance matrix has rank 1

# --- status codes of cone_rays ----------------------------------------------------------------
CONE_OK = 0
CONE_NOT_SPANNING = 1           # a ccw gap >= π: no two-dimensional cone of balanced forces >= 0
CONE_SINGULAR = 2               # rays fine, but their loads are parallel: det K ~ 0

# --- status codes of knn1d ----------------------------------------------------------------------
KNN_OK = 0
KNN_SELF_NOT_FOUND = 1          # exclude_self requested but the query value is not in the sample
KNN_TOO_FEW = 2                 # fewer than k other sample points


@njit
def wrap_angle(t):
    """t modulo 2π in [0, 2π) (a value that rounds up to 2π becomes 0)."""
    r = t % TWO_PI          # Python semantics: sign of the divisor
    if r >= TWO_PI:
        r = 0.0
    return r


@njit
def grain_forward(forces, theta, wx, wy, theta_out, forces_out, order, balance):
    """Forces and angles (n, 4) -> loads (n,), ccw-sorted angles/forces (n, 4), balance |Σ f n|.

    Contacts are sorted counterclockwise with θ₁ the smallest angle in [0, 2π) (stable sort: ties
    keep their input order); ``order[g, i]`` is the input column of sorted contact i.
    """
    n = forces.shape[0]
    t = np.empty(4)
    idx = np.empty(4, np.int64)
    for g in range(n):
        for i in range(4):
            t[i] = wrap_angle(theta[g, i])
            idx[i] = i
        # insertion sort of four values, carrying the column index
        for i in range(1, 4):
            tv = t[i]
            iv = idx[i]
            j = i - 1
            while j >= 0 and t[j] > tv:
                t[j + 1] = t[j]
                idx[j + 1] = idx[j]
                j -= 1
            t[j + 1] = tv
            idx[j + 1] = iv
        sx = 0.0
        sy = 0.0
        bx = 0.0
        by = 0.0
        for i in range(4):
            f = forces[g, idx[i]]
            c = math.cos(t[i])
            s = math.sin(t[i])
            theta_out[g, i] = t[i]
            forces_out[g, i] = f
            order[g, i] = idx[i]
            sx += f * abs(c)
            sy += f * abs(s)
            bx += f * c
            by += f * s
        wx[g] = 0.5 * sx
        wy[g] = 0.5 * sy
        balance[g] = math.hypot(bx, by)


@njit
def _svd2(p, q, r, s):
    """Largest singular value and first left singular vector of [[p, q], [r, s]]."""
    e = 0.5 * (p + s)
    f = 0.5 * (p - s)
    g = 0.5 * (r + q)
    h = 0.5 * (r - q)
    sig1 = math.hypot(e, h) + math.hypot(f, g)
    # eigenvector of M M^T = [[p²+q², pr+qs], [pr+qs, r²+s²]] for its largest eigenvalue
    phi = 0.5 * math.atan2(2.0 * (p * r + q * s), p * p + q * q - r * r - s * s)
    return sig1, math.cos(phi), math.sin(phi)


@njit
def grain_inverse(wx, wy, theta, rcond_singular, rcond_ill, rtol_consistent,
                  forces, status, jac, rcond, load_res, balance_res):
    """Loads (n,), angles (n, 4) -> the four contact forces (n, 4) of a Z = 4 grain.

    Solves Σ f cos θ = 0, Σ f sin θ = 0, Σ f |cos θ| = 2 w_x, Σ f |sin θ| = 2 w_y without ever
    forming the 4x4 matrix: N (4x2) is an orthonormal basis of the null space of the balance
    matrix A = [cos θ; sin θ] (built from columns of the projector I - QQ^T), and the balanced
    forces f = N c are fixed by the 2x2 system M c = 2 w with M = B N, B = [|cos θ|; |sin θ|].
    Because N is orthonormal, ||f|| = ||c|| and the pseudo-inverse of M gives the minimum-norm
    balanced forces on the singular families.  ``jac`` = |det(½ M)|, the Jacobian between the
    Euclidean area of the balanced-force plane and (w_x, w_y); it does not depend on which
    orthonormal basis is used.  ``rcond`` = σ_min/σ_max of M.
    """
    n = theta.shape[0]
    c = np.empty(4)
    s = np.empty(4)
    q1 = np.empty(4)
    q2 = np.empty(4)
    nb = np.empty((4, 3))
    proj = np.empty((4, 4))
    for g in range(n):
        for i in range(4):
            c[i] = math.cos(theta[g, i])
            s[i] = math.sin(theta[g, i])
        rhs0 = 2.0 * wx[g]
        rhs1 = 2.0 * wy[g]
        # orthonormal basis of the row space of A, longer row first
        na = 0.0
        ns = 0.0
        for i in range(4):
            na += c[i] * c[i]
            ns += s[i] * s[i]
        na = math.sqrt(na)
        ns = math.sqrt(ns)
        if na >= ns:
            for i in range(4):
                q1[i] = c[i] / na
                q2[i] = s[i]
        else:
            for i in range(4):
                q1[i] = s[i] / ns
                q2[i] = c[i]
        dot = 0.0
        for i in range(4):
            dot += q1[i] * q2[i]
        nv = 0.0
        for i in range(4):
            q2[i] -= dot * q1[i]
            nv += q2[i] * q2[i]
        nv = math.sqrt(nv)
        degenerate = nv < 1e-10
        if not degenerate:
            for i in range(4):
                q2[i] /= nv
        # projector onto the null space of A
        for i in range(4):
            for j in range(4):
                v = -q1[i] * q1[j]
                if not degenerate:
                    v -= q2[i] * q2[j]
                if i == j:
                    v += 1.0
                proj[i, j] = v
        ndim = 3 if degenerate else 2
        # greedy Gram-Schmidt on projector columns (largest remaining norm first), twice
        for k in range(ndim):
            best = -1.0
            jbest = 0
            for j in range(4):
                # squared norm of column j after removing the previous basis vectors
                v = proj[j, j]
                for m in range(k):
                    v -= nb[j, m] * nb[j, m]
                if v > best:
                    best = v
                    jbest = j
            for i in range(4):
                nb[i, k] = proj[i, jbest]
            for _rep in range(2):
                for m in range(k):
                    d = 0.0
                    for i in range(4):
                        d += nb[i, m] * nb[i, k]
                    for i in range(4):
                        nb[i, k] -= d * nb[i, m]
                d1 = 0.0
                d2 = 0.0
                for i in range(4):
                    d1 += q1[i] * nb[i, k]
                    d2 += q2[i] * nb[i, k]
                nn = 0.0
                for i in range(4):
                    nb[i, k] -= d1 * q1[i]
                    if not degenerate:
                        nb[i, k] -= d2 * q2[i]
                    nn += nb[i, k] * nb[i, k]
                nn = math.sqrt(nn)
                for i in range(4):
                    nb[i, k] /= nn
        if degenerate:
            mm = np.zeros((2, 3))
            for k in range(3):
                for i in range(4):
                    mm[0, k] += abs(c[i]) * nb[i, k]
                    mm[1, k] += abs(s[i]) * nb[i, k]
            pinv = np.linalg.pinv(mm)
            coef = np.zeros(3)
            for k in range(3):
                coef[k] = pinv[k, 0] * rhs0 + pinv[k, 1] * rhs1
            for i in range(4):
                v = 0.0
                for k in range(3):
                    v += nb[i, k] * coef[k]
                forces[g, i] = v
            status[g] = INV_DEGENERATE
            jac[g] = 0.0
            rcond[g] = 0.0
        else:
            p = 0.0
            qq = 0.0
            r = 0.0
            ss = 0.0
            for i in range(4):
                p += abs(c[i]) * nb[i, 0]
                qq += abs(c[i]) * nb[i, 1]
                r += abs(s[i]) * nb[i, 0]
                ss += abs(s[i]) * nb[i, 1]
            det = p * ss - qq * r
            sig1, u0, u1 = _svd2(p, qq, r, ss)
            rc = 0.0
            if sig1 > 0.0:
                rc = abs(det) / sig1 / sig1
            jac[g] = 0.25 * abs(det)
            rcond[g] = rc
            if rc < rcond_singular:
                # rank-1 pseudo-inverse: c = v1 (u1 . rhs) / σ1, v1 = M^T u1 / σ1
                c0 = 0.0
                c1 = 0.0
                if sig1 > 0.0:
                    proj_rhs = (u0 * rhs0 + u1 * rhs1) / sig1
                    c0 = (p * u0 + r * u1) / sig1 * proj_rhs
                    c1 = (qq * u0 + ss * u1) / sig1 * proj_rhs
                res0 = p * c0 + qq * c1 - rhs0
                res1 = r * c0 + ss * c1 - rhs1
                if math.hypot(res0, res1) <= rtol_consistent * math.hypot(rhs0, rhs1):
                    status[g] = INV_SINGULAR_CONSISTENT
                else:
                    status[g] = INV_SINGULAR_INCONSISTENT
            else:
                # Gaussian elimination with partial pivoting (backward stable, unlike Cramer)
                if abs(p) >= abs(r):
                    el = r / p
                    c1 = (rhs1 - el * rhs0) / (ss - el * qq)
                    c0 = (rhs0 - qq * c1) / p
                else:
                    el = p / r
                    c1 = (rhs0 - el * rhs1) / (qq - el * ss)
                    c0 = (rhs1 - ss * c1) / r
                status[g] = INV_ILL_CONDITIONED if rc < rcond_ill else INV_OK
            for i in range(4):
                forces[g, i] = nb[i, 0] * c0 + nb[i, 1] * c1
        # residuals of what was returned
        lx = 0.0
        ly = 0.0
        bx = 0.0
        by = 0.0
        for i in range(4):
            f = forces[g, i]
            lx += f * abs(c[i])
            ly += f * abs(s[i])
            bx += f * c[i]
            by += f * s[i]
        load_res[g] = math.hypot(0.5 * lx - wx[g], 0.5 * ly - wy[g])
        balance_res[g] = math.hypot(bx, by)


@njit
def knn1d(sample_sorted, queries, k, exclude_self, dist, status):
    """Distance from each query to its k-th nearest sample point in 1-D (sorted sample).

    Where ``exclude_self[q]`` is true one sample point equal to the query (the query itself, for
    leave-one-out) is skipped; if there is none the status is KNN_SELF_NOT_FOUND.
    """
    m = sample_sorted.shape[0]
    for q in range(queries.shape[0]):
        x = queries[q]
        lo = np.searchsorted(sample_sorted, x)     # first index with value >= x
        skip = -1
        if exclude_self[q]:
            if lo < m and sample_sorted[lo] == x:
                skip = lo
            else:
                status[q] = KNN_SELF_NOT_FOUND
                dist[q] = 0.0
                continue
        left = lo - 1
        right = lo
        if right == skip:
            right += 1
        need = k
        avail = m - (1 if skip >= 0 else 0)
        if avail < k:
            status[q] = KNN_TOO_FEW
            dist[q] = 0.0
            continue
        last = 0.0
        while need > 0:
            dl = math.inf
            dr = math.inf
            if left >= 0:
                dl = x - sample_sorted[left]
            if right < m:
                dr = sample_sorted[right] - x
            if dl <= dr:
                last = dl
                left -= 1
            else:
                last = dr
                right += 1
                if right == skip:
                    right += 1
            need -= 1
        dist[q] = last
        status[q] = KNN_OK



@njit
def _knn1d_walk(sample_sorted, sample_group, x, lo, k, exclude_self, drop, avail_all):
    """(distance, status) of the k-th nearest sample point to x outside group ``drop``.

    The merge walk of :func:`knn1d` from ``lo`` (first index with value >= x), stepping over the
    points of the dropped group; the skipped "self" is the first point equal to x that is not in
    the dropped group.  ``avail_all``: sample points outside the dropped group.
    """
    m = sample_sorted.shape[0]
    skip = -1
    if exclude_self:
        s = lo
        while s < m and sample_sorted[s] == x and sample_group[s] == drop:
            s += 1
        if s < m and sample_sorted[s] == x:
            skip = s
        else:
            return 0.0, KNN_SELF_NOT_FOUND
    avail = avail_all - (1 if skip >= 0 else 0)
    if avail < k:
        return 0.0, KNN_TOO_FEW
    left = lo - 1
    while left >= 0 and sample_group[left] == drop:
        left -= 1
    right = lo
    while right < m and (right == skip or sample_group[right] == drop):
        right += 1
    need = k
    last = 0.0
    while need > 0:
        dl = math.inf
        dr = math.inf
        if left >= 0:
            dl = x - sample_sorted[left]
        if right < m:
            dr = sample_sorted[right] - x
        if dl <= dr:
            last = dl
            left -= 1
            while left >= 0 and sample_group[left] == drop:
                left -= 1
        else:
            last = dr
            right += 1
            while right < m and (right == skip or sample_group[right] == drop):
                right += 1
        need -= 1
    return last, KNN_OK


@njit
def knn1d_groups(sample_sorted, sample_group, queries, query_group, k, exclude_self, n_drop,
                 dist, status):
    """:func:`knn1d` on the full sample (row 0) and without each group r = 0..n_drop−1 (row r+1).

    The same merge walk as :func:`knn1d` over the sorted full sample, stepping over the points of
    the dropped group, so each distance is bit for bit the one :func:`knn1d` returns on the
    reduced sample (a delete-one-group jackknife replicate without re-sorting or re-searching).
    Groups are integers; a query of group r is not estimated in row r + 1 (dist NaN, status
    KNN_OK).  ``dist`` and ``status`` have shape (n_drop + 1, q).
    """
    m = sample_sorted.shape[0]
    avail = np.zeros(n_drop + 1, np.int64)
    for i in range(m):
        avail[0] += 1
        gi = sample_group[i]
        for r in range(n_drop):
            if gi != r:
                avail[r + 1] += 1
    for q in range(queries.shape[0]):
        x = queries[q]
        lo = np.searchsorted(sample_sorted, x)     # first index with value >= x
        for r in range(-1, n_drop):
            if r >= 0 and query_group[q] == r:
                dist[r + 1, q] = math.nan
                status[r + 1, q] = KNN_OK
                continue
            d, st = _knn1d_walk(sample_sorted, sample_group, x, lo, k, exclude_self[q], r,
                                avail[r + 1])
            dist[r + 1, q] = d
            status[r + 1, q] = st
