"""numba kernels of the recursion solver (plain arrays in and out, status counters, no objects).

One call of :func:`mc_iterate` performs the Monte Carlo part of one recursion step,
Eqs. (conneqn) and (colleq) of the paper: for every angle set drawn from the fabric it builds the
cone of balanced non-negative forces, draws ``loads_per_set`` points of that cone, weights each by
the stosszahlansatz factor Upsilon = prod_i sqrt(P(f_i)) (Eq. (symmAMC)), the Boltzmann factor
exp(-beta_x w_x - beta_y w_y) and the Jacobian of the cone coordinates, and histograms the four
forces.

Determinism: the samples are cut into chunks of ``chunk_sets`` angle sets.  Chunk ``c`` of
iteration ``it`` draws its random numbers from its own splitmix64 stream seeded by
(seed, it, c), and writes its own histogram row; the caller sums the rows in chunk order
(:func:`sum_rows`).  The result is bitwise the same for a given seed whatever the number of
threads or processes that run the chunks.  The kernels are serial and release the GIL
(``nogil``): the caller runs blocks of chunks on Python threads.  (numba's ``parallel=True``
would pick the GNU OpenMP layer here, which kills any later ``fork`` -- i.e. the default
``ProcessPoolExecutor`` on Linux -- so it is not used.)

The splitmix64 streams are in :mod:`entropy.recursion._kernels_rng`, the cone of stable forces of
one angle set and its integral in :mod:`entropy.recursion._kernels_cone`.
"""

from __future__ import annotations

import numpy as np

from entropy.recursion._kernels_cone import TWO_PI, _cone_log_integral, _cone_rays
from entropy.recursion._kernels_rng import _uniform, chunk_seed
from packing.jit import njit

HALF_PI = 0.5 * np.pi

# columns of the per-chunk statistics array
ST_W = 0          # sum of weights (sample level)
ST_WSET2 = 1      # sum over batches of (sum of the batch's weights)^2
ST_WSAMP2 = 2     # sum of squared sample weights
ST_Y = 3          # sum of y = sum_j w_j * mean_i f_ij
ST_Y2 = 4         # sum over batches of y_batch^2
ST_YW = 5         # sum over batches of y_batch * w_batch
ST_F2 = 6         # sum_j w_j * mean_i f_ij^2
ST_OVER = 7       # histogram mass (weight/4 per force) beyond the grid
ST_WX = 8         # sum_j w_j w_x
ST_WY = 9         # sum_j w_j w_y
ST_NOCONE = 10    # angle sets with no stable force cone (a gap >= pi, or degenerate)
ST_ZERO = 11      # samples whose weight underflowed to 0 (incl. zero Jacobian)
ST_BAD = 12       # samples with a non-finite or overflowing log weight (dropped; must stay 0)
ST_MAXLOG = 13    # largest log weight seen (after the reference shift)
ST_NSETS = 14     # angle sets drawn
ST_NSAMP = 15     # samples (angle set, load) drawn
ST_WN = 16        # sum over batches of W_batch * n_batch (n_batch: samples in the batch)
ST_N2 = 17        # sum over batches of n_batch^2
ST_SING = 18      # angle sets within SINGULAR_DET of a singular family (|det dw/d(a,b)| small)
ST_NLOGZ = 19     # angle sets whose cone integral (matched) was not positive and finite
# fabric moments of each angle set with a cone (see NFAB): the solution's (weighted by the set's
# total weight, batch sums for the errors) and the sampled fabric's (each set once)
NFAB = 4          # mean_i cos 4 theta_i, mean_i cos 2 theta_i, mean_i sin 2 theta_i,
                  # mean_i (Delta_i - pi/2)^2
ST_FAB = 20       # ST_FAB + 3k: sum_b A_bk, sum_b A_bk^2, sum_b A_bk W_b (A_bk = sum w_set m_k)
ST_FABS = ST_FAB + 3 * NFAB   # ST_FABS + 2k: sum over cone sets of m_k and of m_k^2
ST_LOAD = ST_FABS + 2 * NFAB  # ST_LOAD + 0..4: sum_b X_b^2, sum_b X_b y_b, sum_b Y_b^2,
#                               sum_b Y_b y_b, sum_b X_b Y_b (X_b, Y_b: the batch's weighted
#                               sums of w_x, w_y; y_b its weighted sum of the mean force, ST_Y)
NSTAT = ST_LOAD + 5
# |det| of the unit-sum rays' loads is at most 1/4 (equal gaps); about 1 % of isotropic sets have
# |det| < 1e-3 (within a few hundredths of a radian of a singular family), none below 1e-10
SINGULAR_DET = 1e-3
BATCH_SETS = 64   # angle sets per batch (the independent unit of the error estimates)



@njit
def _chunk(chunk, fabric_kind, rows, theta_min, logp, inv_h, tail_a, tail_s, beta_x, beta_y,
           lam, log_ref, matched, row_logi, qs_x, qs_w, qt_x, qt_w, set0, set1,
           loads_per_set, seed, iteration, coarse_of, hist, histc, stat, keep_g, keep_f, keep_w):
    """One chunk of angle sets [set0, set1); see :func:`mc_iterate`.

    Monte Carlo errors come from batch means: the chunk's sets are cut into batches of
    BATCH_SETS; each batch's histogram A_b and weight W_b are independent, and the caller forms
    Var(A/W) ~ sum_b (A_b - p W_b)^2 / W^2 from sum A_b, sum A_b^2 and sum A_b W_b.
    """
    nb = logp.shape[0]
    nc = histc.shape[1]
    K = loads_per_set
    state = chunk_seed(seed, iteration, chunk)
    span = TWO_PI - 4.0 * theta_min
    log_lam2 = 2.0 * np.log(lam)
    r1 = np.empty(4)
    r2 = np.empty(4)
    cs = np.empty(4)
    sn = np.empty(4)
    th = np.empty(4)
    sc = np.empty(6)
    fw = np.empty((K, 4))
    wj = np.empty(K)
    wxj = np.empty(K)
    wyj = np.empty(K)
    bacc = np.zeros(nb)
    bacc_c = np.zeros(nc)
    nkeep_max = keep_w.shape[0]
    nkeep = 0
    maxlog = -np.inf
    n_rows = rows.shape[0]
    # local accumulators (kept in registers, flushed at the end)
    s_w = 0.0
    s_wset2 = 0.0
    s_wsamp2 = 0.0
    s_y = 0.0
    s_y2 = 0.0
    s_yw = 0.0
    s_f2 = 0.0
    s_over = 0.0
    s_wx = 0.0
    s_wy = 0.0
    s_wn = 0.0
    s_n2 = 0.0
    s_lx2 = 0.0
    s_lxy = 0.0
    s_ly2 = 0.0
    s_lyy = 0.0
    s_lxly = 0.0
    n_nocone = 0
    n_sing = 0
    n_zero = 0
    n_bad = 0
    n_logz = 0
    log_k = np.log(K)
    mset = np.empty(NFAB)
    fab_s = np.zeros(NFAB)
    fab_s2 = np.zeros(NFAB)
    fab_a = np.zeros(NFAB)
    fab_aa = np.zeros(NFAB)
    fab_aw = np.zeros(NFAB)
    b_fab = np.zeros(NFAB)
    r = 0
    b_w = 0.0
    b_y = 0.0
    b_wx = 0.0
    b_wy = 0.0
    b_over = 0.0
    in_batch = 0
    for _s in range(set0, set1):
        # ---- angle set --------------------------------------------------------------
        if fabric_kind == 0:
            state, u1 = _uniform(state)
            state, u2 = _uniform(state)
            state, u3 = _uniform(state)
            state, u4 = _uniform(state)
            # sort three uniforms; their spacings are Dirichlet(1,1,1,1)
            if u1 > u2:
                u1, u2 = u2, u1
            if u2 > u3:
                u2, u3 = u3, u2
            if u1 > u2:
                u1, u2 = u2, u1
            d1 = theta_min + span * u1
            d2 = theta_min + span * (u2 - u1)
            d3 = theta_min + span * (u3 - u2)
            d4 = TWO_PI - d1 - d2 - d3
            phi = TWO_PI * u4
        else:
            state, u1 = _uniform(state)
            state, u2 = _uniform(state)
            r = min(int(u1 * n_rows), n_rows - 1)
            st = min(int(u2 * 4.0), 3)
            a0 = rows[r, st]
            a1 = rows[r, (st + 1) % 4]
            a2 = rows[r, (st + 2) % 4]
            a3 = rows[r, (st + 3) % 4]
            d1 = (a1 - a0) % TWO_PI
            d2 = (a2 - a1) % TWO_PI
            d3 = (a3 - a2) % TWO_PI
            d4 = TWO_PI - d1 - d2 - d3
            phi = a0 % TWO_PI
        wset = 0.0
        has_cone = False
        if _cone_rays(d1, d2, d3, d4, r1, r2, sc) != 0:
            n_nocone += 1
            n_zero += K
        else:
            has_cone = True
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
            det = abs(u1x * u2y - u1y * u2x)
            if det < SINGULAR_DET:
                n_sing += 1
            if matched:
                # weight 1 / Z(theta) = 1 / (|det| I(theta)): the Jacobian cancels, and each
                # load gets weight Upsilon e^{-beta.w} / (q(a, b) K I(theta)), whose mean over
                # the loads is exactly 1 / K -- no ratio of random sums, no 1/K bias
                if fabric_kind == 0:
                    logi = _cone_log_integral(r1, r2, u1x, u1y, u2x, u2y, logp, inv_h, tail_a,
                                              tail_s, beta_x, beta_y, log_ref, qs_x, qs_w,
                                              qt_x, qt_w)
                else:
                    logi = row_logi[r]
                lbase = -log_lam2 - log_ref - logi - log_k
                ok = logi > -np.inf and logi < np.inf
                if not ok:
                    n_logz += 1
            else:
                ok = det > 0.0
                lbase = np.log(det) - log_lam2 - log_ref if ok else 0.0
            if not ok:
                n_zero += K
            else:
                # ---- loads in cone coordinates: a, b iid Exp(lam) ---------------------
                for j in range(K):
                    state, v1 = _uniform(state)
                    state, v2 = _uniform(state)
                    state, v3 = _uniform(state)
                    T = -np.log(v1 * v2) / lam
                    a = v3 * T
                    b = T - a
                    lp = 0.0
                    for i in range(4):
                        f = a * r1[i] + b * r2[i]
                        fw[j, i] = f
                        k = int(f * inv_h)
                        if k < nb:
                            lp += logp[k]
                        else:
                            lp += tail_a + tail_s * f
                    wx = a * u1x + b * u2x
                    wy = a * u1y + b * u2y
                    lw = lbase + 0.5 * lp - beta_x * wx - beta_y * wy + lam * T
                    if lw != lw or lw > 700.0:
                        n_bad += 1
                        w = 0.0
                    elif lw < -745.0:
                        w = 0.0
                    else:
                        w = np.exp(lw)
                        if lw > maxlog:
                            maxlog = lw
                    if w == 0.0:
                        n_zero += 1
                    wj[j] = w
                    wxj[j] = wx
                    wyj[j] = wy
                    wset += w
        if has_cone:
            # fabric moments of this set: the sampled fabric's (once) and the solution's
            # (weighted by the set's total weight)
            c4 = 0.0
            c2 = 0.0
            s2 = 0.0
            for i in range(4):
                cc = cs[i] * cs[i] - sn[i] * sn[i]
                ss = 2.0 * cs[i] * sn[i]
                c2 += 0.25 * cc
                s2 += 0.25 * ss
                c4 += 0.25 * (cc * cc - ss * ss)
            q1 = d1 - HALF_PI
            q2 = d2 - HALF_PI
            q3 = d3 - HALF_PI
            q4 = d4 - HALF_PI
            mset[0] = c4
            mset[1] = c2
            mset[2] = s2
            mset[3] = 0.25 * (q1 * q1 + q2 * q2 + q3 * q3 + q4 * q4)
            for k in range(NFAB):
                fab_s[k] += mset[k]
                fab_s2[k] += mset[k] * mset[k]
                b_fab[k] += wset * mset[k]
        if wset > 0.0:
            # ---- accumulate -------------------------------------------------------------
            y = 0.0
            for j in range(K):
                w = wj[j]
                if w == 0.0:
                    continue
                s_wsamp2 += w * w
                s_wx += w * wxj[j]
                s_wy += w * wyj[j]
                b_wx += w * wxj[j]
                b_wy += w * wyj[j]
                sf = 0.0
                sf2 = 0.0
                qw = 0.25 * w
                for i in range(4):
                    f = fw[j, i]
                    sf += f
                    sf2 += f * f
                    k = int(f * inv_h)
                    if k < nb:
                        bacc[k] += qw
                    else:
                        s_over += qw
                        b_over += qw
                y += qw * sf
                s_f2 += qw * sf2
                if nkeep < nkeep_max:
                    keep_g[nkeep, 0] = wxj[j]
                    keep_g[nkeep, 1] = wyj[j]
                    for i in range(4):
                        keep_g[nkeep, 2 + i] = th[i] % TWO_PI
                        keep_f[nkeep, i] = fw[j, i]
                    keep_w[nkeep] = w
                    nkeep += 1
            s_w += wset
            b_w += wset
            b_y += y
        in_batch += 1
        if in_batch == BATCH_SETS or _s == set1 - 1:
            # flush the batch: its histogram and weight are one independent unit
            for k in range(nb):
                x = bacc[k]
                if x != 0.0:
                    hist[0, k] += x
                    hist[1, k] += x * x
                    hist[2, k] += x * b_w
                    bacc_c[coarse_of[k]] += x
                    bacc[k] = 0.0
            bacc_c[nc - 1] += b_over
            b_over = 0.0
            for k in range(nc):
                x = bacc_c[k]
                if x != 0.0:
                    histc[0, k] += x
                    histc[1, k] += x * x
                    histc[2, k] += x * b_w
                    bacc_c[k] = 0.0
            for k in range(NFAB):
                fab_a[k] += b_fab[k]
                fab_aa[k] += b_fab[k] * b_fab[k]
                fab_aw[k] += b_fab[k] * b_w
                b_fab[k] = 0.0
            s_wset2 += b_w * b_w
            s_y += b_y
            s_y2 += b_y * b_y
            s_yw += b_y * b_w
            s_lx2 += b_wx * b_wx
            s_lxy += b_wx * b_y
            s_ly2 += b_wy * b_wy
            s_lyy += b_wy * b_y
            s_lxly += b_wx * b_wy
            b_wx = 0.0
            b_wy = 0.0
            s_wn += b_w * (in_batch * K)
            s_n2 += (in_batch * K) ** 2
            b_w = 0.0
            b_y = 0.0
            in_batch = 0
    stat[ST_W] = s_w
    stat[ST_WSET2] = s_wset2
    stat[ST_WSAMP2] = s_wsamp2
    stat[ST_Y] = s_y
    stat[ST_Y2] = s_y2
    stat[ST_YW] = s_yw
    stat[ST_F2] = s_f2
    stat[ST_OVER] = s_over
    stat[ST_WX] = s_wx
    stat[ST_WY] = s_wy
    stat[ST_NOCONE] = n_nocone
    stat[ST_ZERO] = n_zero
    stat[ST_BAD] = n_bad
    stat[ST_MAXLOG] = maxlog
    stat[ST_SING] = n_sing
    stat[ST_WN] = s_wn
    stat[ST_N2] = s_n2
    stat[ST_NLOGZ] = n_logz
    stat[ST_LOAD] = s_lx2
    stat[ST_LOAD + 1] = s_lxy
    stat[ST_LOAD + 2] = s_ly2
    stat[ST_LOAD + 3] = s_lyy
    stat[ST_LOAD + 4] = s_lxly
    for k in range(NFAB):
        stat[ST_FAB + 3 * k] = fab_a[k]
        stat[ST_FAB + 3 * k + 1] = fab_aa[k]
        stat[ST_FAB + 3 * k + 2] = fab_aw[k]
        stat[ST_FABS + 2 * k] = fab_s[k]
        stat[ST_FABS + 2 * k + 1] = fab_s2[k]
    stat[ST_NSETS] = set1 - set0
    stat[ST_NSAMP] = (set1 - set0) * K
    return nkeep


@njit
def mc_iterate(fabric_kind, rows, theta_min, logp, inv_h, tail_a, tail_s, beta_x, beta_y, lam,
               log_ref, matched, row_logi, qs_x, qs_w, qt_x, qt_w, n_sets, loads_per_set,
               chunk_sets, chunk_start, chunk_stop, seed, iteration, coarse_of, hist, histc, stat,
               keep_g, keep_f, keep_w, keep_n):
    """Monte Carlo of one recursion step over chunks [chunk_start, chunk_stop).

    Parameters
    ----------
    fabric_kind : int
        0 isotropic (gaps theta_min + (2 pi - 4 theta_min) Dirichlet(1,1,1,1), uniform
        rotation); 1 resample ``rows`` uniformly with a random cyclic relabelling.
    rows : (n, 4) float64
        ccw angle sets (radians); unused for kind 0.
    logp : (nb,) float64
        log of the current P(f) on bins [k h, (k+1) h), h = 1 / inv_h, forces in units of <f>;
        beyond the grid log P = tail_a + tail_s f.
    beta_x, beta_y : float
        Boltzmann factor exp(-beta . w) of Eq. (conneqn), in units of 1/<f>.
    lam : float
        rate of the Exp(lam) proposal of each cone coordinate.
    log_ref : float
        constant subtracted from every log weight (keeps exp() in range; Z = e^log_ref * mean w).
    matched : bool
        normalise the weights of each angle set's loads to 1 (the solution's fabric is then the
        sampled one) instead of letting the partition function of the set weight it.
    n_sets, loads_per_set, chunk_sets : int
        angle sets in the whole iteration, loads per set, sets per chunk.
    coarse_of : (nb,) int64
        coarse bin of each fine bin (0..nc-1); forces beyond the grid go to coarse bin nc - 1.
    hist : (nchunks, 3, nb) float64, zeroed
        per chunk and bin: sum over batches of A (= sum of w/4 over the batch's forces in the
        bin), of A^2, and of A * W_batch.
    histc : (nchunks, 3, nc) float64, zeroed
        the same on the coarse bins (their variances include the covariance of fine bins).
    stat : (nchunks, NSTAT) float64, zeroed
        per chunk scalars (see the ST_* columns).
    keep_g : (nchunks, m, 6), keep_f : (nchunks, m, 4), keep_w : (nchunks, m)
        the first m non-zero-weight samples of each chunk: g = (w_x, w_y, theta_1..theta_4),
        the four forces, and the weight; ``keep_n[c]`` says how many were written.
    """
    nchunks = chunk_stop - chunk_start
    for c in range(nchunks):
        chunk = chunk_start + c
        set0 = chunk * chunk_sets
        set1 = min(set0 + chunk_sets, n_sets)
        keep_n[c] = _chunk(chunk, fabric_kind, rows, theta_min, logp, inv_h, tail_a, tail_s,
                           beta_x, beta_y, lam, log_ref, matched, row_logi, qs_x, qs_w, qt_x,
                           qt_w, set0, set1, loads_per_set, seed, iteration, coarse_of, hist[c],
                           histc[c], stat[c], keep_g[c], keep_f[c], keep_w[c])
    return 0


@njit
def sum_rows(a):
    """Sum a (n, m) array over its rows in row order (a fixed summation order)."""
    out = np.zeros(a.shape[1])
    for r in range(a.shape[0]):
        for i in range(a.shape[1]):
            out[i] += a[r, i]
    return out
