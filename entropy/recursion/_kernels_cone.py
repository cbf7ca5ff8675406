"""numba kernels: the cone of stable forces of one angle set of four contacts, and its
partition-function integral (plain arrays in and out; used by :mod:`entropy.recursion._kernels`).

Force recovery (the stable route).  For contact directions phi_1..phi_4 in counterclockwise order
with gaps D_1..D_4 (D_i from contact i to contact i+1, sum 2 pi), the balanced forces form a 2-D
subspace; its non-negative part is a cone with two extreme rays, each supported on three contacts.
By the identity a (b x c) + b (c x a) + c (a x b) = 0, the three forces of the ray that omits
contact i are the sines of the gaps opposite each contact.  Omitting contact 1 merges D_4 + D_1,
omitting 3 merges D_2 + D_3 (these two sum to 2 pi, so the smaller is <= pi and gives the
admissible ray); likewise contacts 2 / 4 with D_1 + D_2 / D_3 + D_4.  Each ray is scaled to unit
force sum, so f = a r1 + b r2 with a, b >= 0 and sum_i f_i = a + b.  On the singular families
(two antipodal pairs, e.g. theta = (alpha, pi - alpha, pi + alpha, -alpha)) the rays stay finite
and the Jacobian |det dw/d(a,b)| goes to 0 continuously, where the naive 4x4 solve of
(balance, w_x, w_y) is singular.  The rays themselves are :func:`_cone_rays` (their one home:
``stats`` has a batch form scaled to unit length for the cone coordinates).
"""

from __future__ import annotations

import numpy as np

from packing.jit import njit
from stats.angles import TWO_PI


@njit
def _cone_rays(d1, d2, d3, d4, r1, r2, sc):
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


@njit
def cone_rays(d1, d2, d3, d4, r1, r2):
    """:func:`_cone_rays` without the trigonometric scratch output (for tests and callers)."""
    sc = np.empty(6)
    return _cone_rays(d1, d2, d3, d4, r1, r2, sc)


@njit(inline="always")
def _logp_smooth(f, logp, inv_h, tail_a, tail_s):
    """log P at force f for the cone integral: linear between bin centres, constant below the
    first centre, the exponential tail from the last centre on (continuous at the grid edge for
    the models of :mod:`entropy.recursion.solver`, whose last bins already follow the tail)."""
    nb = logp.shape[0]
    x = f * inv_h - 0.5
    if x <= 0.0:
        return logp[0]
    k = int(x)
    if k + 1 < nb:
        t = x - k
        return logp[k] + t * (logp[k + 1] - logp[k])
    return tail_a + tail_s * f


@njit
def _cone_log_integral(r1, r2, u1x, u1y, u2x, u2y, logp, inv_h, tail_a, tail_s, beta_x, beta_y,
                       log_ref, qs_x, qs_w, qt_x, qt_w):
    """log of I(theta) = int_{a, b >= 0} Upsilon(a r1 + b r2) exp(-beta . w) da db - log_ref.

    The per-set partition function is Z(theta) = |det dw/d(a,b)| I(theta).  With a = s T,
    b = (1 - s) T (T = a + b is the force sum, the rays having unit sums), da db = T dT ds and
        I = int_0^1 ds int_0^inf T exp(L(T c(s)) - T beta . u(s)) dT,
    c(s) = s r1 + (1 - s) r2, u(s) = s u1 + (1 - s) u2, L(f) = 1/2 sum_i log P(f_i).  The s
    integral is Gauss-Legendre (nodes ``qs_x`` on [0, 1], weights ``qs_w``); the T integral is
    generalised Gauss-Laguerre with weight T e^{-mu T} (``qt_x``, ``qt_w`` for mu = 1, alpha = 1),
    mu = -tail_s / 2 + beta . u(s) the integrand's decay once every force is in the tail (so the
    remaining factor tends to a constant).  log P is the smoothed model of
    :func:`_logp_smooth`.  Returns -inf when the integral underflows.
    """
    mu_tail = -0.5 * tail_s
    total = 0.0
    for a in range(qs_x.shape[0]):
        s = qs_x[a]
        c0 = s * r1[0] + (1.0 - s) * r2[0]
        c1 = s * r1[1] + (1.0 - s) * r2[1]
        c2 = s * r1[2] + (1.0 - s) * r2[2]
        c3 = s * r1[3] + (1.0 - s) * r2[3]
        bu = beta_x * (s * u1x + (1.0 - s) * u2x) + beta_y * (s * u1y + (1.0 - s) * u2y)
        mu = max(mu_tail + bu, 0.25)
        inv_mu = 1.0 / mu
        inner = 0.0
        for k in range(qt_x.shape[0]):
            t = qt_x[k] * inv_mu
            lp = (_logp_smooth(t * c0, logp, inv_h, tail_a, tail_s)
                  + _logp_smooth(t * c1, logp, inv_h, tail_a, tail_s)
                  + _logp_smooth(t * c2, logp, inv_h, tail_a, tail_s)
                  + _logp_smooth(t * c3, logp, inv_h, tail_a, tail_s))
            e = 0.5 * lp - bu * t + qt_x[k] - log_ref
            if e > -745.0:
                inner += qt_w[k] * np.exp(e)
        total += qs_w[a] * inner * inv_mu * inv_mu
    if not total > 0.0:
        return -np.inf
    return np.log(total)


@njit(inline="always")
def _set_geometry(d1, d2, d3, d4, phi, r1, r2, sc, cs, sn, th, u):
    """Cone rays (into r1, r2), absolute angles th, their cos / sin, and the loads of the rays
    u = (u1x, u1y, u2x, u2y) of one angle set given by its gaps and first angle phi.
    Returns 0, or 1 when the set has no stable cone (see :func:`_cone_rays`).  (:func:`_chunk`
    writes the same steps out inline: as a call there it cost ~10 % of a "sampled" step.)"""
    if _cone_rays(d1, d2, d3, d4, r1, r2, sc) != 0:
        return 1
    th[0] = phi
    th[1] = phi + d1
    th[2] = th[1] + d2
    th[3] = th[2] + d3
    cs[0] = np.cos(phi)
    sn[0] = np.sin(phi)
    for i in range(3):  # rotate by the gaps (angle addition)
        cs[i + 1] = cs[i] * sc[2 * i + 1] - sn[i] * sc[2 * i]
        sn[i + 1] = sn[i] * sc[2 * i + 1] + cs[i] * sc[2 * i]
    u1x = 0.0
    u1y = 0.0
    u2x = 0.0
    u2y = 0.0
    for i in range(4):
        u1x += 0.5 * r1[i] * abs(cs[i])
        u1y += 0.5 * r1[i] * abs(sn[i])
        u2x += 0.5 * r2[i] * abs(cs[i])
        u2y += 0.5 * r2[i] * abs(sn[i])
    u[0] = u1x
    u[1] = u1y
    u[2] = u2x
    u[3] = u2y
    return 0


@njit(nogil=True)
def rows_log_integral(rows, logp, inv_h, tail_a, tail_s, beta_x, beta_y, log_ref, qs_x, qs_w,
                      qt_x, qt_w, out):
    """log I(theta) - log_ref (see :func:`_cone_log_integral`) of every fabric row, into
    ``out`` (n,); rows without a stable cone get nan.  I is invariant under the cyclic
    relabelling that the sampler applies (the cone and its two extreme rays do not depend on
    which contact comes first), so one value per row serves every relabelling.  Returns the
    number of rows whose integral underflowed (-inf)."""
    r1 = np.empty(4)
    r2 = np.empty(4)
    sc = np.empty(6)
    cs = np.empty(4)
    sn = np.empty(4)
    th = np.empty(4)
    u = np.empty(4)
    n_bad = 0
    for r in range(rows.shape[0]):
        a0 = rows[r, 0]
        d1 = (rows[r, 1] - a0) % TWO_PI
        d2 = (rows[r, 2] - rows[r, 1]) % TWO_PI
        d3 = (rows[r, 3] - rows[r, 2]) % TWO_PI
        d4 = TWO_PI - d1 - d2 - d3
        if _set_geometry(d1, d2, d3, d4, a0 % TWO_PI, r1, r2, sc, cs, sn, th, u) != 0:
            out[r] = np.nan
            continue
        v = _cone_log_integral(r1, r2, u[0], u[1], u[2], u[3], logp, inv_h, tail_a, tail_s,
                               beta_x, beta_y, log_ref, qs_x, qs_w, qt_x, qt_w)
        if v == -np.inf:
            n_bad += 1
        out[r] = v
    return n_bad
