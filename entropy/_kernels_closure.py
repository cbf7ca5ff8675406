"""numba kernels of the closure's PIT (plain arrays in and out, a status code per grain; used by
:mod:`entropy.closure`, which documents the method).

For one grain (four ccw contact angles and its four forces) and a model of log P, the kernel
returns the Rosenblatt transform of its loads under the conditional density of the theory, in
the cone coordinates of docs/physics.md (6.7) with the recursion's unit-sum rays r1, r2
(:func:`entropy.recursion._kernels_cone._cone_rays`), T = a + b and s = a / T:

    rho(T, s | theta) ∝ T exp(L(T c(s)) - T beta.u(s)),   c(s) = s r1 + (1 - s) r2,

with L(f) = 1/2 sum_i log P(f_i) (Upsilon on the smoothed model of
:func:`entropy.recursion._kernels_cone._logp_smooth`: log P linear between bin centres,
constant below the first, the exponential tail beyond the last) and u(s) the loads of the unit
force set c(s).  u_T = F(T_obs) of the marginal of T, u_s = F(s_obs | T_obs) of the conditional
of s.

Quadrature.  Along any straight line in (T, s) every force f_i is linear in the line's
parameter, so the exponent is piecewise linear in it, with a break wherever some f_i crosses a
bin centre.  :func:`_line_integral` walks those breaks (four sorted arithmetic sequences,
merged) and integrates each piece in closed form: exact on the model, whatever the noise of the
histogram behind it.  The conditional of s is one such line (T = T_obs).  The marginal of T is
exact along T at each node in s, with Simpson's rule across s (nodes crowded towards both ends,
grids halved until u_T settles: :func:`_marginal_t`).  An infinite range ends once a piece
beyond the split adds less than T_STOP of the total while the integrand falls, with the rest
taken at its last decay rate.
"""

from __future__ import annotations

import numpy as np

from entropy.recursion._kernels_cone import TWO_PI, _set_geometry
from packing.jit import njit

S_START = 8           # intervals of the first grid in s (the marginal of T)
S_MAX = 1024          # ... and of the finest
S_TOL = 2e-5          # the grid is halved until u_T changes by at most this, twice running
T_STOP = 1e-7         # a piece adding less than this share of the total ends an infinite range
BALANCE_TOL = 1e-6    # |f - (a r1 + b r2)| / sum f above this: the forces are not in the cone
SERIES = 1e-3         # |x| below this: a piece's integral from its series in x

PIT_OK = 0
PIT_NO_CONE = 1       # a gap >= pi: no stable cone
PIT_OFF_CONE = 2      # the forces are not a non-negative balanced set of this cone
PIT_UNBOUNDED = 3     # the density does not decay along T (beta . u <= -tail decay), or
                      # its integral under- or overflowed


@njit(inline="always")
def _piece(e_a, e_b, x, a, width, m):
    """int_a^{a + width} p^m exp(E(p)) dp for E linear, exp(E) = e_a at a and e_b at
    a + width, x = E(a + width) - E(a) (m = 0 or 1)."""
    if abs(x) < SERIES:  # the series of (e^x - 1) / x and int_0^1 t e^{x t} dt
        p1 = 1.0 + x * (0.5 + x * (1.0 / 6.0 + x / 24.0))
        p2 = 0.5 + x * (1.0 / 3.0 + x * (0.125 + x / 30.0))
        if m == 0:
            return e_a * width * p1
        return e_a * (a * width * p1 + width * width * p2)
    if m == 0:
        return width * (e_b - e_a) / x
    return a * width * (e_b - e_a) / x + width * width * (e_b * (x - 1.0) + e_a) / (x * x)


@njit(inline="always")
def _segment(k, k_lin, f0, df, logp, inv_h, tail_a, tail_s):
    """(A, B) of 1/2 log P(f0 + df p) = A + B p on segment k of the model: -1 below the first
    bin centre (constant), k between centres k and k + 1, k_lin and beyond the tail line (the
    model follows it from centre k_lin on)."""
    if k < 0:
        return 0.5 * logp[0], 0.0
    if k >= k_lin:
        return 0.5 * (tail_a + tail_s * f0), 0.5 * tail_s * df
    slope = (logp[k + 1] - logp[k]) * inv_h
    xk = (k + 0.5) / inv_h
    return 0.5 * (logp[k] + (f0 - xk) * slope), 0.5 * df * slope


@njit(inline="always")
def _next_break(k, k_lin, f0, df, inv_h):
    """The parameter at which f0 + df p leaves segment k (inf if never)."""
    if df > 0.0:
        if k >= k_lin:
            return np.inf
        return ((k + 1.5) / inv_h - f0) / df
    if df < 0.0:
        if k < 0:
            return np.inf
        return ((k + 0.5) / inv_h - f0) / df
    return np.inf


@njit
def _line_integral(f0, df, lam, m, p0, psplit, p1, logp, inv_h, k_lin, tail_a, tail_s,
                   log_ref, seg, a_i, b_i, nxt):
    """(int_{p0}^{psplit}, int_{psplit}^{p1}) of p^m exp(sum_i 1/2 log P(f0_i + df_i p)
    - lam p - log_ref) dp, exact on the piecewise-linear model (module notes); p1 may be inf.

    ``seg``, ``a_i``, ``b_i``, ``nxt`` are (4,) scratch arrays.  Returns (nan, nan) when an
    infinite range does not decay.
    """
    sa = -log_ref
    sb = -lam
    for i in range(4):
        x = (f0[i] + df[i] * p0) * inv_h - 0.5
        if x < 0.0:
            k = -1
        elif x >= k_lin:
            k = k_lin
        else:
            k = int(x)
        seg[i] = k
        a_i[i], b_i[i] = _segment(k, k_lin, f0[i], df[i], logp, inv_h, tail_a, tail_s)
        nxt[i] = _next_break(k, k_lin, f0[i], df[i], inv_h)
        sa += a_i[i]
        sb += b_i[i]
    lo = 0.0
    hi = 0.0
    p = p0
    ea = sa + sb * p
    e_a = np.exp(ea)
    while True:
        j = 0
        for i in range(1, 4):
            if nxt[i] < nxt[j]:
                j = i
        q = nxt[j]
        if p < psplit and q > psplit:
            q = psplit
        if q > p1:
            q = p1
        if q == np.inf:  # every contact in its last segment: the rest in closed form
            if not sb < 0.0:
                return np.nan, np.nan
            hi += e_a * (1.0 / (-sb) if m == 0 else p / (-sb) + 1.0 / (sb * sb))
            break
        if q > p:
            x = sb * (q - p)
            eb = ea + x
            e_b = e_a * np.exp(x) if e_a > 0.0 else np.exp(eb)
            part = _piece(e_a, e_b, x, p, q - p, m)
            if p < psplit:
                lo += part
            else:
                hi += part
                # far out on an infinite range: stop once the rest, at the present decay
                # rate, no longer counts and the integrand falls
                if p1 == np.inf and sb < 0.0 and (m == 0 or sb * q + 1.0 < 0.0):
                    rest = e_b * (1.0 / (-sb) if m == 0 else q / (-sb) + 1.0 / (sb * sb))
                    if rest <= T_STOP * (lo + hi):
                        hi += rest
                        break
            p = q
            ea = eb
            e_a = e_b
        if p >= p1:
            break
        if nxt[j] <= p:  # contact j enters its next segment
            k = seg[j] + (1 if df[j] > 0.0 else -1)
            seg[j] = k
            sa -= a_i[j]
            sb -= b_i[j]
            a_i[j], b_i[j] = _segment(k, k_lin, f0[j], df[j], logp, inv_h, tail_a, tail_s)
            sa += a_i[j]
            sb += b_i[j]
            nxt[j] = _next_break(k, k_lin, f0[j], df[j], inv_h)
            e_new = sa + sb * p
            if abs(e_new - ea) > 1e-12 * (1.0 + abs(ea)) or e_a == 0.0:
                e_a = np.exp(e_new)  # the model jumps here (or underflowed before)
            ea = e_new
    return lo, hi


@njit
def _marginal_t(t, r1, r2, bu1, bu2, logp, inv_h, k_lin, tail_a, tail_s, log_ref, f0, df, seg,
                a_i, b_i, nxt):
    """(int_0^t, int_t^inf) of the marginal density of T (unnormalised), the nodes in s of the
    finest grid, and whether u_T settled: exact along T at each node in s (the line
    f_i = T c_i(s)), Simpson's rule in x, s = (1 - cos(pi x)) / 2, on grids of S_START,
    2 S_START, ... intervals (each reusing the nodes of the one before) until u_T has changed by
    at most S_TOL on two successive halvings.  The map crowds the nodes towards s = 0 and 1,
    where one force of the grain goes to zero and Upsilon follows P near f = 0 (a power of s
    where P(0) = 0)."""
    lo_t = 0.0          # trapezoid sums of the grid before
    hi_t = 0.0
    lo = 0.0            # Simpson's estimates
    hi = 0.0
    u_prev = np.nan
    change_prev = np.inf
    n_int = S_START
    level = 0
    while True:
        step = 1.0 / n_int
        add_lo = 0.0
        add_hi = 0.0
        # the first grid takes every inner node, a finer one its new midpoints (the ends have
        # weight ds/dx = 0)
        for jn in range(1, n_int, 1 if level == 0 else 2):
            x = jn * step
            sv = 0.5 * (1.0 - np.cos(np.pi * x))
            wj = 0.5 * np.pi * np.sin(np.pi * x)
            for i in range(4):
                f0[i] = 0.0
                df[i] = sv * r1[i] + (1.0 - sv) * r2[i]
            lj, hj = _line_integral(f0, df, sv * bu1 + (1.0 - sv) * bu2, 1, 0.0, t, np.inf,
                                    logp, inv_h, k_lin, tail_a, tail_s, log_ref, seg, a_i,
                                    b_i, nxt)
            add_lo += wj * lj
            add_hi += wj * hj
        if level == 0:
            lo_t = step * add_lo
            hi_t = step * add_hi
        else:
            lo_new = 0.5 * lo_t + step * add_lo
            hi_new = 0.5 * hi_t + step * add_hi
            lo = (4.0 * lo_new - lo_t) / 3.0
            hi = (4.0 * hi_new - hi_t) / 3.0
            lo_t = lo_new
            hi_t = hi_new
            u_new = lo / (lo + hi)
            change = abs(u_new - u_prev)
            if level >= 3 and change <= S_TOL and change_prev <= S_TOL:
                return lo, hi, n_int + 1, True
            if n_int >= S_MAX:
                return lo, hi, n_int + 1, False
            u_prev = u_new
            change_prev = change
        level += 1
        n_int *= 2


@njit(nogil=True)
def pit_rows(rows, forces, logp, inv_h, k_lin, tail_a, tail_s, beta_x, beta_y, log_ref, u_t,
             u_s, t_obs, s_obs, s_nodes, status):
    """The Rosenblatt transform (u_T, u_s) of every grain (module notes).

    Parameters
    ----------
    rows : (n, 4) float64
        ccw contact angles of each grain (radians; any first contact).
    forces : (n, 4) float64
        the forces of the contacts of ``rows``, in units of <f>.
    logp : (nb,) float64
        log P at the centres of bins of width 1 / inv_h (the model of Upsilon), beyond the
        last centre log P = tail_a + tail_s f.
    k_lin : int
        the model follows the tail line from bin centre k_lin on (at most nb - 1).
    beta_x, beta_y : float
        the Boltzmann factor exp(-beta . w), units of 1 / <f>.
    log_ref : float
        subtracted from every log integrand (keeps exp() in range).
    u_t, u_s, t_obs, s_obs : (n,) float64, out
        the two PIT values and the grain's cone coordinates T = a + b, s = a / T (nan where
        the status is not PIT_OK).
    s_nodes : (n,) int64, out
        nodes in s of the finest grid the marginal of T used.
    status : (n,) int64, out
        PIT_OK, PIT_NO_CONE, PIT_OFF_CONE or PIT_UNBOUNDED per grain.

    Returns
    -------
    (int, int)
        grains with a status other than PIT_OK, and grains whose u_T had not settled to S_TOL
        on the finest grid (S_MAX intervals).
    """
    r1 = np.empty(4)
    r2 = np.empty(4)
    sc = np.empty(6)
    cs = np.empty(4)
    sn = np.empty(4)
    th = np.empty(4)
    u = np.empty(4)
    f0 = np.zeros(4)
    df = np.empty(4)
    seg = np.empty(4, dtype=np.int64)
    a_i = np.empty(4)
    b_i = np.empty(4)
    nxt = np.empty(4)
    n_bad = 0
    n_rough = 0
    for g in range(rows.shape[0]):
        s_nodes[g] = 0
        u_t[g] = np.nan
        u_s[g] = np.nan
        t_obs[g] = np.nan
        s_obs[g] = np.nan
        a0 = rows[g, 0]
        d1 = (rows[g, 1] - a0) % TWO_PI
        d2 = (rows[g, 2] - rows[g, 1]) % TWO_PI
        d3 = (rows[g, 3] - rows[g, 2]) % TWO_PI
        d4 = TWO_PI - d1 - d2 - d3
        if _set_geometry(d1, d2, d3, d4, a0 % TWO_PI, r1, r2, sc, cs, sn, th, u) != 0:
            status[g] = PIT_NO_CONE
            n_bad += 1
            continue
        # cone coordinates of the forces: least squares f ~ a r1 + b r2
        p11 = 0.0
        p12 = 0.0
        p22 = 0.0
        q1 = 0.0
        q2 = 0.0
        fsum = 0.0
        for i in range(4):
            p11 += r1[i] * r1[i]
            p12 += r1[i] * r2[i]
            p22 += r2[i] * r2[i]
            q1 += r1[i] * forces[g, i]
            q2 += r2[i] * forces[g, i]
            fsum += abs(forces[g, i])
        det = p11 * p22 - p12 * p12
        a = (q1 * p22 - q2 * p12) / det
        b = (q2 * p11 - q1 * p12) / det
        res = 0.0
        for i in range(4):
            d = forces[g, i] - a * r1[i] - b * r2[i]
            res += d * d
        tol = BALANCE_TOL * fsum
        if not (fsum > 0.0 and np.sqrt(res) <= tol and a >= -tol and b >= -tol):
            status[g] = PIT_OFF_CONE
            n_bad += 1
            continue
        a = max(a, 0.0)
        b = max(b, 0.0)
        t = a + b
        s = a / t
        bu1 = beta_x * u[0] + beta_y * u[1]
        bu2 = beta_x * u[2] + beta_y * u[3]
        # the density must decay along T for every s (beta.u(s) is linear in s: its ends decide)
        if not -0.5 * tail_s + min(bu1, bu2) > 0.0:
            status[g] = PIT_UNBOUNDED
            n_bad += 1
            continue
        # conditional of s given T = t: the line f_i = t r2_i + s t (r1_i - r2_i); the factor
        # e^{-t bu2} is common to both parts and left out
        for i in range(4):
            f0[i] = t * r2[i]
            df[i] = t * (r1[i] - r2[i])
        c0, c1 = _line_integral(f0, df, t * (bu1 - bu2), 0, 0.0, s, 1.0, logp, inv_h, k_lin,
                                tail_a, tail_s, log_ref, seg, a_i, b_i, nxt)
        # marginal of T
        lo, hi, nodes, settled = _marginal_t(t, r1, r2, bu1, bu2, logp, inv_h, k_lin, tail_a,
                                             tail_s, log_ref, f0, df, seg, a_i, b_i, nxt)
        s_nodes[g] = nodes
        if not settled:
            n_rough += 1
        total = lo + hi
        if not (c0 + c1 > 0.0 and total > 0.0 and total < np.inf):
            status[g] = PIT_UNBOUNDED
            n_bad += 1
            continue
        u_t[g] = lo / total
        u_s[g] = c0 / (c0 + c1)
        t_obs[g] = t
        s_obs[g] = s
        status[g] = PIT_OK
    return n_bad, n_rough
