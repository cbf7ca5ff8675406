"""One Monte Carlo pass of the recursion (docs/physics.md §9): the fabric, the chunks of
angle sets run on threads or an executor, and the summaries of their accumulators.

Private to :mod:`entropy.recursion.solver`, which documents the method; the kernels are in
:mod:`entropy.recursion._kernels`.
"""

from __future__ import annotations

import functools
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.special import roots_genlaguerre as _roots_genlaguerre

import entropy.recursion._kernels as K
from entropy.recursion._kernels_cone import rows_log_integral
from entropy import _validate as V
from stats.angles import TWO_PI

CHUNK_SETS = 16384          # angle sets per chunk (fixed: defines the random streams)
LAMBDA = 0.5                # rate of each cone coordinate's Exp proposal (sum f ~ Gamma(2, 2))
# coarse bins (units of <f>; the last one takes everything beyond, the grid's overflow too): the
# convergence test and the acceleration look at these, where a slow drift of the shape is far
# above the Monte Carlo noise, unlike the fine-bin L1 distance
COARSE_EDGES = np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.25, 2.5, 3.0,
                         3.5, 4.0, 5.0])

QUAD_S = 16                 # Gauss-Legendre nodes across the cone (matched: Z(theta))
QUAD_T = 24                 # generalised Gauss-Laguerre nodes along each ray


# --------------------------------------------------------------------------------------------
# fabric and the model of P used for Upsilon
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Fabric:
    kind: int                  # 0 isotropic, 1 rows
    rows: np.ndarray           # (n, 4) (a dummy (1, 4) for isotropic)
    theta_min: float
    label: str
    n_grains: int              # rows given (0 for isotropic)
    n_unstable: int            # rows that cannot carry stable forces
    log_g: float               # log of the normalised density G (isotropic), else nan


def _make_fabric(fabric, theta_min):
    if isinstance(fabric, str):
        V.choice("fabric", fabric, ("isotropic",))
        span = TWO_PI - 4.0 * theta_min
        # allowed region in (theta_1, Delta_1, Delta_2, Delta_3): 2 pi times a simplex of side span
        log_v = math.log(TWO_PI) + 3.0 * math.log(span) - math.log(6.0)
        return _Fabric(0, np.zeros((1, 4)), theta_min, "isotropic", 0, 0, -log_v)
    value = getattr(fabric, "angles", fabric)
    rows, stable = V.angle_rows("fabric angles", value)
    return _Fabric(1, rows, theta_min, "rows", rows.shape[0], int((~stable).sum()), math.nan)


# --------------------------------------------------------------------------------------------
# one Monte Carlo pass
# --------------------------------------------------------------------------------------------

def _run_block(payload, c0, c1):
    """Run chunks [c0, c1) of one step; top level so that executors can pickle it."""
    nb = payload["logp"].shape[0]
    n = c1 - c0
    m = payload["keep_m"]
    coarse_of = payload["coarse_of"]
    nc = int(coarse_of.max()) + 1
    hist = np.zeros((n, 3, nb))
    histc = np.zeros((n, 3, nc))
    stat = np.zeros((n, K.NSTAT))
    keep_g = np.zeros((n, m, 6))
    keep_f = np.zeros((n, m, 4))
    keep_w = np.zeros((n, m))
    keep_n = np.zeros(n, dtype=np.int64)
    K.mc_iterate(payload["kind"], payload["rows"], payload["theta_min"], payload["logp"],
                 payload["inv_h"], payload["tail_a"], payload["tail_s"], payload["beta_x"],
                 payload["beta_y"], payload["lam"], payload["log_ref"], payload["matched"],
                 payload["row_logi"], *payload["quad"], payload["n_sets"],
                 payload["loads_per_set"], payload["chunk_sets"], c0, c1,
                 payload["seed"], payload["iteration"], coarse_of, hist, histc, stat, keep_g,
                 keep_f, keep_w, keep_n)
    return hist, stat, keep_g, keep_f, keep_w, keep_n, histc



@functools.cache
def _quadrature_cached(ns, nt):
    xs, ws = np.polynomial.legendre.leggauss(ns)
    xt, wt = _roots_genlaguerre(nt, 1.0)
    out = (0.5 * (xs + 1.0), 0.5 * ws, xt, wt)
    for a in out:
        a.setflags(write=False)
    return out


def _quadrature():
    """(s nodes, s weights on [0, 1]; T nodes, T weights for the weight T e^{-T}) of the
    matched weighting's cone integral (see
    :func:`entropy.recursion._kernels._cone_log_integral`)."""
    return tuple(np.ascontiguousarray(a, dtype=np.float64)
                 for a in _quadrature_cached(QUAD_S, QUAD_T))



def _coarse_of(centres):
    """Coarse bin of each fine bin (edges COARSE_EDGES in units of <f>, the last one open)."""
    return np.ascontiguousarray(np.searchsorted(COARSE_EDGES, centres, side="right") - 1,
                                dtype=np.int64)


def mc_pass(fab, model, h, nb, n_sets, loads, seed, iteration, beta, matched, keep, executor, *,
            threads, block_chunks):
    """One Monte Carlo step's accumulators: ``n_sets`` angle sets of ``fab`` with ``loads``
    loads each, weighted with the P model ``model`` (see :mod:`entropy.recursion.solver`).

    The chunks run on ``threads`` Python threads when ``executor`` is None, else in tasks of
    ``block_chunks`` chunks on the executor; the result is the same bitwise either way.
    Returns ((fine, coarse) histogram sums, the summed statistics row, log_ref, and the kept
    samples g, f, w).
    """
    nchunks = -(-n_sets // CHUNK_SETS)
    keep_m = 0 if keep <= 0 else int(min(-(-keep // nchunks), CHUNK_SETS * loads))
    log_ref = 2.0 * float(np.max(model.logp))
    quad = _quadrature()
    row_logi = np.zeros(1)
    if matched and fab.kind == 1:  # one cone integral per distinct row, before the chunks
        row_logi = np.empty(fab.rows.shape[0])
        rows_log_integral(fab.rows, model.logp, 1.0 / h, model.tail_a, model.tail_s,
                            beta[0], beta[1], log_ref, *quad, row_logi)
    payload = dict(row_logi=row_logi, quad=quad, kind=fab.kind, rows=fab.rows,
                   theta_min=fab.theta_min, logp=model.logp,
                   inv_h=1.0 / h, tail_a=model.tail_a, tail_s=model.tail_s, beta_x=beta[0],
                   beta_y=beta[1], lam=LAMBDA, log_ref=log_ref, matched=bool(matched),
                   n_sets=int(n_sets), loads_per_set=int(loads), chunk_sets=CHUNK_SETS,
                   seed=int(seed), iteration=int(iteration), keep_m=keep_m,
                   coarse_of=_coarse_of((np.arange(nb) + 0.5) * h))
    if executor is None:
        nthreads = min(threads, nchunks)
        if nthreads <= 1:
            blocks = [_run_block(payload, 0, nchunks)]
        else:  # the kernel releases the GIL: one contiguous block of chunks per thread
            cuts = np.linspace(0, nchunks, nthreads + 1).round().astype(int)
            with ThreadPoolExecutor(nthreads) as pool:
                futures = [pool.submit(_run_block, payload, int(a), int(b))
                           for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
                blocks = [fut.result() for fut in futures]
    else:
        futures = [executor.submit(_run_block, payload, c0, min(c0 + block_chunks, nchunks))
                   for c0 in range(0, nchunks, block_chunks)]
        blocks = [fut.result() for fut in futures]
    hist = np.concatenate([b[0] for b in blocks])
    stat = np.concatenate([b[1] for b in blocks])
    hsum = K.sum_rows(np.ascontiguousarray(hist.reshape(nchunks, -1))).reshape(3, nb)
    histc = np.concatenate([b[6] for b in blocks])
    csum = K.sum_rows(np.ascontiguousarray(histc.reshape(nchunks, -1))).reshape(3, -1)
    ssum = K.sum_rows(stat)
    ssum[K.ST_MAXLOG] = float(stat[:, K.ST_MAXLOG].max())
    g = np.concatenate([b[2][i, :b[5][i]] for b in blocks for i in range(b[5].size)])[:keep]
    f = np.concatenate([b[3][i, :b[5][i]] for b in blocks for i in range(b[5].size)])[:keep]
    w = np.concatenate([b[4][i, :b[5][i]] for b in blocks for i in range(b[5].size)])[:keep]
    return (hsum, csum), ssum, log_ref, g, f, w


def _summarise(hists, s, h):
    """Histogram mass, density variance, mean force etc. from the summed accumulators.

    Ratio estimators over batches of angle sets (the i.i.d. units): p_k = A_k / W with
    A_k = sum_b A_bk, Var p_k ~ (1/W^2) sum_b (A_bk - p_k W_b)^2 (delta method).
    """
    W = s[K.ST_W]

    def ratio(acc):
        a, aa, aw = acc
        mass = a / W
        return mass, np.maximum(aa - 2.0 * mass * aw + mass ** 2 * s[K.ST_WSET2], 0.0) / W ** 2

    mass, var_mass = ratio(hists[0])
    mass_c, var_coarse = ratio(hists[1])
    mean = s[K.ST_Y] / W
    var_mean = max(s[K.ST_Y2] - 2.0 * mean * s[K.ST_YW] + mean ** 2 * s[K.ST_WSET2], 0.0) / W ** 2
    fab = np.array([s[K.ST_FAB + 3 * k: K.ST_FAB + 3 * k + 3] for k in range(K.NFAB)]).T
    fab_m, fab_var = ratio(fab)
    n_cone = s[K.ST_NSETS] - s[K.ST_NOCONE]
    fs, fs2 = (np.array([s[K.ST_FABS + 2 * k + j] for k in range(K.NFAB)]) for j in (0, 1))
    fs_m = fs / n_cone if n_cone > 0 else np.full(K.NFAB, np.nan)
    fs_err = (np.sqrt(np.maximum(fs2 / n_cone - fs_m ** 2, 0.0) / n_cone) if n_cone > 1
              else np.full(K.NFAB, np.nan))
    # the loads in units of the step's own mean force: ratios of the weighted sums of w_a and
    # of the mean force, their errors by the same batch means (the two are strongly correlated)
    Y = s[K.ST_Y]
    loads = np.array([s[K.ST_WX], s[K.ST_WY]]) / Y
    # Cov(L_a, L_b) ~ sum_batches (A_a - L_a y)(A_b - L_b y) / Y^2
    ay = np.array([s[K.ST_LOAD + 1], s[K.ST_LOAD + 3]])
    aa = np.array([[s[K.ST_LOAD], s[K.ST_LOAD + 4]], [s[K.ST_LOAD + 4], s[K.ST_LOAD + 2]]])
    cov_loads = (aa - np.outer(loads, ay) - np.outer(ay, loads)
                 + np.outer(loads, loads) * s[K.ST_Y2]) / Y ** 2
    cov_loads[np.diag_indices(2)] = np.maximum(np.diag(cov_loads), 0.0)
    return dict(mass=mass, var_density=var_mass / h ** 2, var_coarse=var_coarse,
                mass_coarse=mass_c, over=s[K.ST_OVER] / W, mean=mean,
                mean_err=math.sqrt(var_mean), f2=s[K.ST_F2] / W,
                ess=W ** 2 / s[K.ST_WSAMP2], wx=s[K.ST_WX] / W, wy=s[K.ST_WY] / W,
                loads=loads, loads_cov=cov_loads,
                fabric_solution=fab_m, fabric_solution_err=np.sqrt(fab_var),
                fabric_sampled=fs_m, fabric_sampled_err=fs_err)


def _entropy(fab, matched, s, log_ref, beta, summ):
    """H of Eq. (Hdef) at the fixed point, where rho = G Psi Upsilon e^{-beta.w} / Z, so
    log(rho / Upsilon) = log G - beta.w - log Z and H = E[log G] - beta.E[w] - log Z.

    Z = E_{theta ~ G, (a,b) ~ q}[weight] is the mean weight over all drawn samples.  Needs the
    density G in closed form: defined for the isotropic fabric used as G (``sampled``)."""
    if fab.kind != 0 or matched:
        return math.nan, math.nan
    n = s[K.ST_NSAMP]
    zbar = s[K.ST_W] / n
    if not zbar > 0:
        return math.nan, math.nan
    # batch means: Var(zbar) ~ sum_b (W_b - zbar n_b)^2 / n^2
    var = max(s[K.ST_WSET2] - 2.0 * zbar * s[K.ST_WN] + zbar ** 2 * s[K.ST_N2], 0.0) / n ** 2
    se = math.sqrt(var)
    h = fab.log_g - beta[0] * summ["wx"] - beta[1] * summ["wy"] - (log_ref + math.log(zbar))
    return h, se / zbar
