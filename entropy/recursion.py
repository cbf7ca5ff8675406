"""Monte Carlo solution of the recursion for rho(g) and P(f) (paper Sec. V).

The density of single-grain states and the force distribution solve, together,

* Eq. (conneqn): rho(g) = G(theta_1..theta_4) Psi(g) Upsilon(g) exp(-beta_x w_x - beta_y w_y),
* Eq. (colleq):  P(f) = int_S Dg rho(g) delta(f - f(g)),

with Upsilon(g) = prod_i sqrt(P(f_i(g))) the granular stosszahlansatz, Eq. (symmAMC), and the
measure Dg flat in (w_x, w_y, theta_1..theta_4).  :func:`solve_recursion` iterates the pair to a
fixed point; :func:`recursion_step` performs one step from a given P (for checks and
comparisons).

Grain-state convention (shared with ``stats``): g = (w_x, w_y, theta_1..theta_4), theta the
directions of the contact normals, counterclockwise; theta_1 is a distinguished contact uniform on
[0, 2 pi) and the gaps Delta_1..Delta_3 follow counterclockwise (the labelled-first-contact
convention).  w_x = 1/2 sum_i f_i |cos theta_i|, w_y = 1/2 sum_i f_i |sin theta_i|.

How a step works (the kernels are in :mod:`entropy._kernels`):

1. draw an angle set from the fabric G: isotropic (gaps theta_min + (2 pi - 4 theta_min)
   Dirichlet(1,1,1,1) and a uniform rotation, exactly flat on the sterically allowed region),
   or a row of a packing's Z = 4 grains (uniformly, with a random cyclic relabelling);
2. build the cone of balanced non-negative forces, f = a r1 + b r2 (a, b >= 0); the stable
   region S (Psi = 1) is exactly a, b >= 0, and a set with all contacts in a half-plane has no
   cone (Psi = 0, dropped);
3. draw ``loads_per_set`` loads a, b ~ Exp(1/2) each and weight by
   |det d(w_x, w_y)/d(a, b)| Upsilon(f) exp(-beta . w) / q(a, b);
4. histogram the four forces with those weights into the next P, then fix the force scale
   (<f> = 1; see below) and regularise the unresolved far tail for the next Upsilon.

Force scale.  Upsilon carries the force scale: if P is stretched by s, the step's output is
stretched by s with beta replaced by s beta.  With beta_x = beta_y the Boltzmann factor only moves
the scale, and held fixed it makes <f> drift from one iteration to the next.  So every iterate is
rescaled to <f> = 1 (forces are in units of <f> throughout) and beta defaults to 0; beta_x !=
beta_y (in units of 1/<f>) expresses an anisotropic stress.

Fabric weight.  With ``fabric_weight="sampled"`` the sampled fabric *is* G of Eq. (conneqn) (the
paper's flat-measure method for the isotropic case); the solution's own fabric is then G times the
per-set partition function.  With ``"matched"`` each angle set's loads share unit weight, which is
the choice of G that makes the solution's fabric equal to the sampled one (theory and packing share
one fabric; this is the paper's "fabric partition factor" obtained without iterating on it).  Its
per-set self-normalisation has a bias of order 1 / ``loads_per_set``.

Support of P.  Upsilon vanishes wherever P does, so the support of P_{n+1} lies inside that of P_n:
a histogram tail that is empty by chance could never grow back.  For Upsilon (only) the tail beyond
the last bin with relative error <= 25 % is replaced by an exponential fitted to the resolved tail
(decay rate at least 1 per <f>), and unresolved interior bins are interpolated in log P.  The
reported P is the plain histogram.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from scipy.stats import chi2 as _chi2

from entropy import _kernels as K
from entropy import _validate as V

TWO_PI = 2.0 * math.pi

CHUNK_SETS = 16384          # angle sets per chunk (fixed: defines the random streams)
THREADS = None              # threads of a step without executor (None: all usable CPUs)
BLOCK_CHUNKS = 8            # chunks per executor task
LAMBDA = 0.5                # rate of each cone coordinate's Exp proposal (sum f ~ Gamma(2, 2))
PEAK_WIDTH = 0.1            # standard deviation of the "peak" initial P, in units of <f>
RELIABLE = 0.25             # relative error below which a histogram bin counts as resolved
TAIL_MIN_DECAY = 1.0        # the regularised tail decays at least like exp(-f / <f>)
ESS_MIN = 100.0             # below this effective sample size an iteration is "collapsed"
FEW_GRAINS = 20             # fewer fabric rows than this: warn
FLOOR_FACTOR = 1.5          # converged when distance <= max(tol, FLOOR_FACTOR * floor) ...
PATIENCE = 2                # ... on this many consecutive full-size iterations
RAMP_MIN = 250_000          # smallest sample count of the warm-up iterations
RAMP_FACTOR = 4
# coarse bins (units of <f>; the last one takes everything beyond, the grid's overflow too): the
# convergence test and the acceleration look at these, where a slow drift of the shape is far
# above the Monte Carlo noise, unlike the fine-bin L1 distance
COARSE_EDGES = np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.25, 2.5, 3.0,
                         3.5, 4.0, 5.0])
CHI2_QUANTILE = 0.99        # converged: the coarse chi^2 of the residual below this quantile
ANDERSON_M = 3              # Anderson acceleration memory
ANDERSON_GAMMA_MAX = 10.0   # larger combination coefficients: restart with a plain step

INITS = ("exponential", "flat", "peak")
FABRIC_WEIGHTS = ("sampled", "matched")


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


@dataclass(frozen=True)
class _Model:
    logp: np.ndarray           # (nb,) log P at each bin (piecewise constant)
    tail_a: float              # beyond the grid: log P = tail_a + tail_s f
    tail_s: float


def _model_from_hist(p, err, centres):
    """log P for Upsilon from a histogram: resolved bins as they are, the rest regularised."""
    rel = (p > 0) & (err <= RELIABLE * p)
    idx = np.flatnonzero(rel)
    if idx.size == 0:
        return None
    kmode = int(idx[np.argmax(p[idx])])
    kt = kmode
    while kt + 1 < p.size and rel[kt + 1]:
        kt += 1
    sel = idx[idx <= kt]
    logp = np.empty(p.size)
    logp[:kt + 1] = np.interp(centres[:kt + 1], centres[sel], np.log(p[sel]))
    lo = max(kmode, kt - max(8, (kt - kmode) // 3) + 1)
    if kt - lo >= 2:
        x = centres[lo:kt + 1]
        y = logp[lo:kt + 1]
        e = err[lo:kt + 1]
        wts = np.where(e > 0, p[lo:kt + 1] / np.where(e > 0, e, 1.0), 1.0)
        s_fit, a_fit = np.polyfit(x, y, 1, w=wts)
        y_end = a_fit + s_fit * centres[kt]
    else:
        s_fit, y_end = -TAIL_MIN_DECAY, logp[kt]
    s = min(float(s_fit), -TAIL_MIN_DECAY)
    a = float(y_end - s * centres[kt])
    logp[kt + 1:] = a + s * centres[kt + 1:]
    return _Model(np.ascontiguousarray(logp), a, s)


def _init_p(init, centres, h):
    """(P on the bins, its model) for an initial condition; P has <f> = 1."""
    if isinstance(init, str):
        if init == "exponential":
            logp = -centres
            return np.exp(logp), _Model(np.ascontiguousarray(logp), 0.0, -1.0)
        if init == "peak":
            sig = PEAK_WIDTH
            logp = -0.5 * ((centres - 1.0) / sig) ** 2 - math.log(sig * math.sqrt(TWO_PI))
            fe = centres[-1] + 0.5 * h
            s = -(fe - 1.0) / sig ** 2
            a = (-0.5 * ((fe - 1.0) / sig) ** 2 - math.log(sig * math.sqrt(TWO_PI))) - s * fe
            return np.exp(logp), _Model(np.ascontiguousarray(logp), float(a), float(s))
        p = np.where(centres < 2.0, 0.5, 0.0)   # "flat" on [0, 2 <f>]
    else:
        p = init.copy()
        total = p.sum() * h
        p = p / total
        mean = float((p * centres).sum() * h)
        p, _, _ = _rescale(p * h, np.zeros_like(p), 0.0, mean, h)
    return p, _model_from_hist(p, np.zeros_like(p), centres)


def _rescale(mass, var, over, m, h):
    """Express a histogram in units of its mean m: P'(f) = m P(m f), by CDF rebinning.

    mass: (nb,) bin masses; var: (nb,) variance of the density in each bin; over: mass beyond
    the grid.  Returns density, its standard error, and the new overflow mass.
    """
    nb = mass.size
    edges = np.arange(nb + 1) * h
    cdf = np.concatenate([[0.0], np.cumsum(mass)])
    new_cdf = np.interp(m * edges, edges, cdf)
    p = np.diff(new_cdf) / h
    centres = edges[:-1] + 0.5 * h
    err = m * np.sqrt(np.interp(m * centres, centres, var, right=0.0))
    new_over = over + (cdf[-1] - new_cdf[-1])
    return p, err, float(new_over)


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
                 payload["n_sets"], payload["loads_per_set"], payload["chunk_sets"], c0, c1,
                 payload["seed"], payload["iteration"], coarse_of, hist, histc, stat, keep_g,
                 keep_f, keep_w, keep_n)
    return hist, stat, keep_g, keep_f, keep_w, keep_n, histc


def _threads():
    """Threads for a step without executor: THREADS if set, else the CPUs this process may use."""
    if THREADS is not None:
        return int(THREADS)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _coarse_of(centres):
    """Coarse bin of each fine bin (edges COARSE_EDGES in units of <f>, the last one open)."""
    return np.ascontiguousarray(np.searchsorted(COARSE_EDGES, centres, side="right") - 1,
                                dtype=np.int64)


def _mc_pass(fab, model, h, nb, n_sets, loads, seed, iteration, beta, matched, keep, executor):
    nchunks = -(-n_sets // CHUNK_SETS)
    keep_m = 0 if keep <= 0 else int(min(-(-keep // nchunks), CHUNK_SETS * loads))
    log_ref = 2.0 * float(np.max(model.logp))
    payload = dict(kind=fab.kind, rows=fab.rows, theta_min=fab.theta_min, logp=model.logp,
                   inv_h=1.0 / h, tail_a=model.tail_a, tail_s=model.tail_s, beta_x=beta[0],
                   beta_y=beta[1], lam=LAMBDA, log_ref=log_ref, matched=bool(matched),
                   n_sets=int(n_sets), loads_per_set=int(loads), chunk_sets=CHUNK_SETS,
                   seed=int(seed), iteration=int(iteration), keep_m=keep_m,
                   coarse_of=_coarse_of((np.arange(nb) + 0.5) * h))
    if executor is None:
        nthreads = min(_threads(), nchunks)
        if nthreads <= 1:
            blocks = [_run_block(payload, 0, nchunks)]
        else:  # the kernel releases the GIL: one contiguous block of chunks per thread
            cuts = np.linspace(0, nchunks, nthreads + 1).round().astype(int)
            with ThreadPoolExecutor(nthreads) as pool:
                futures = [pool.submit(_run_block, payload, int(a), int(b))
                           for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
                blocks = [fut.result() for fut in futures]
    else:
        futures = [executor.submit(_run_block, payload, c0, min(c0 + BLOCK_CHUNKS, nchunks))
                   for c0 in range(0, nchunks, BLOCK_CHUNKS)]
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
    _, var_coarse = ratio(hists[1])
    mean = s[K.ST_Y] / W
    var_mean = max(s[K.ST_Y2] - 2.0 * mean * s[K.ST_YW] + mean ** 2 * s[K.ST_WSET2], 0.0) / W ** 2
    return dict(mass=mass, var_density=var_mass / h ** 2, var_coarse=var_coarse, over=s[K.ST_OVER] / W, mean=mean,
                mean_err=math.sqrt(var_mean), f2=s[K.ST_F2] / W,
                ess=W ** 2 / s[K.ST_WSAMP2], wx=s[K.ST_WX] / W, wy=s[K.ST_WY] / W)


def _entropy(fab, matched, s, log_ref, beta, loads, summ):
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


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------

def _anderson(hx, hg, hz):
    """Anderson-accelerated next input from the history of inputs x_i and residuals g_i.

    x_new = x_k + g_k - (dX + dG) gamma with gamma = argmin |z_k - dZ gamma|_2, z the residual
    on the coarse bins in units of its Monte Carlo error (fine bins are noise-dominated and
    would steer gamma at random).
    Returns None (caller restarts with a plain step) when the combination is wild
    (|gamma|_1 > ANDERSON_GAMMA_MAX) or leaves too much negative mass.
    """
    X = np.array(hx)
    G = np.array(hg)
    dX = np.diff(X, axis=0).T
    dG = np.diff(G, axis=0).T
    Z = np.array(hz)
    dZ = np.diff(Z, axis=0).T
    # ridge of the size of the noise in a column of dZ (each z has unit variance per coarse
    # bin, a difference twice that): directions that only fit noise are not followed
    mu = 2.0 * dZ.shape[0]
    try:
        gamma = np.linalg.solve(dZ.T @ dZ + mu * np.eye(dZ.shape[1]), dZ.T @ Z[-1])
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(gamma)) or np.abs(gamma).sum() > ANDERSON_GAMMA_MAX:
        return None
    xn = X[-1] + G[-1] - (dX + dG) @ gamma
    neg = -xn[xn < 0].sum()
    tot = xn[xn > 0].sum()
    if not tot > 0 or neg > 0.05 * tot:
        return None
    xn = np.maximum(xn, 0.0)
    return xn * (X[-1].sum() / xn.sum())


def _p_at(f, p, x):
    """P at x (units of <f>) by linear interpolation of bin centres (linear extrapolation from
    the first two bins below the first centre)."""
    x = np.asarray(x, dtype=float)
    out = np.interp(x, f, p)
    lo = x < f[0]
    if np.any(lo):
        slope = (p[1] - p[0]) / (f[1] - f[0])
        out = np.where(lo, p[0] + slope * (x - f[0]), out)
    return out


@dataclass(frozen=True, eq=False)
class RecursionStep:
    """One Monte Carlo step of the recursion (see :func:`recursion_step`).

    Attributes
    ----------
    edges : (nb + 1,) bin edges, in the units of the input P (not rescaled).
    p, p_err : (nb,) the next P(f) (Eq. (colleq)) as a density and its Monte Carlo error.
    p_overflow : mass of P beyond the last edge.
    mean, mean_err : <f> of the next P and its error (input units).
    f2_ratio : <f^2> / <f>^2 of the next P.
    ess : effective sample size (sum w)^2 / sum w^2 over the samples.
    h, h_err : H of Eq. (Hdef) if the input P were the fixed point (nan where G is unknown).
    g, forces, weights : (m, 6), (m, 4), (m,) weighted samples of rho(g) (Eq. (conneqn)):
        g = (w_x, w_y, theta_1..theta_4), their forces, and unnormalised weights.
    n_samples : samples drawn; nocone_fraction : fraction of angle sets with no stable cone;
    singular_fraction : fraction of angle sets on (within 1e-10 of) a singular family;
    zero_fraction : fraction of samples of weight 0; bad_samples : non-finite weights (0 unless
    something is wrong).
    """

    edges: np.ndarray
    p: np.ndarray
    p_err: np.ndarray
    p_overflow: float
    mean: float
    mean_err: float
    f2_ratio: float
    ess: float
    h: float
    h_err: float
    g: np.ndarray
    forces: np.ndarray
    weights: np.ndarray
    n_samples: int
    nocone_fraction: float
    singular_fraction: float
    zero_fraction: float
    bad_samples: int


RESULT_FORMAT = "hgrain-recursion"
RESULT_VERSION = 1


@dataclass(frozen=True, eq=False)
class RecursionResult:
    """Fixed point of the recursion, Eqs. (conneqn) and (colleq), with its diagnostics.

    P(f) is in units of <f> (the mean of every iterate is fixed to 1).

    Attributes
    ----------
    edges : (nb + 1,) bin edges; f : (nb,) bin centres.
    p, p_err : (nb,) P(f) of the last iterate (a density) and its one-step Monte Carlo error.
    p_overflow : mass beyond the last edge.
    mean, mean_err : <f> produced by the last step from an input with <f> = 1 (1 at a fixed point
        of the unscaled map; the drift the scale fixing removes).
    f2_ratio : <f^2>/<f>^2 of the solution.
    converged : the distance reached max(tol, 1.5 floor) on ``PATIENCE`` consecutive iterations at
        the full sample size.  status : "converged", "max_iter" or "ess_zero".
    iterations : steps taken.
    distance : (iterations,) L1 distance int |P_{n+1} - P_n| df between successive iterates.
    floor : (iterations,) expected L1 distance from Monte Carlo noise alone,
        sqrt(2/pi) sum_k sqrt(err_{n,k}^2 + err_{n+1,k}^2) h.
    ess : (iterations,) effective sample size; samples : (iterations,) samples per iteration;
    mean_history : (iterations,) the step means; f2_history : (iterations,) <f^2>/<f>^2;
    chi2 : (iterations,) chi^2 per coarse bin of the residual (about 1 at the fixed point).
    accelerated : (iterations,) whether the next input was an Anderson combination.
    ess_collapsed : some iteration had ess < ESS_MIN (see warnings).
    h, h_err : H of Eq. (Hdef) at the solution (labelled-first-contact convention; nats; nan
        where the fabric density G is not known in closed form, see ``warnings``).
    g, forces, weights : weighted samples of rho(g) from the last step (see RecursionStep).
    fabric, n_grains, few_grains, theta_min, beta, fabric_weight, init, seed, loads_per_set.
    nocone_fraction : fraction of angle sets with no stable cone (Psi = 0) in the last step.
    singular_fraction : fraction of angle sets within 1e-10 (in |det dw/d(a,b)|) of a singular
        family (e.g. theta = (alpha, pi - alpha, pi + alpha, -alpha)): with "sampled" their weight
        is ~0 (the flat measure in w gives them measure zero); "matched" normalises each set's
        loads, so they take part with their full sampled weight.
    warnings : tuple of human-readable warnings.  seconds : wall time.
    """

    edges: np.ndarray
    f: np.ndarray
    p: np.ndarray
    p_err: np.ndarray
    p_overflow: float
    mean: float
    mean_err: float
    f2_ratio: float
    converged: bool
    status: str
    iterations: int
    distance: np.ndarray
    floor: np.ndarray
    ess: np.ndarray
    samples: np.ndarray
    mean_history: np.ndarray
    f2_history: np.ndarray
    chi2: np.ndarray
    accelerated: np.ndarray
    ess_collapsed: bool
    h: float
    h_err: float
    g: np.ndarray
    forces: np.ndarray
    weights: np.ndarray
    fabric: str
    n_grains: int
    few_grains: bool
    theta_min: float
    beta: tuple
    fabric_weight: str
    init: str
    seed: int
    loads_per_set: int
    nocone_fraction: float
    singular_fraction: float
    warnings: tuple = ()
    seconds: float = 0.0

    P_AT = (0.0, 0.5, 1.0, 2.0, 3.0)

    def p_at(self, x):
        """P at f/<f> = x (linear interpolation of the bin centres)."""
        return _p_at(self.f, self.p, x)

    def summary(self) -> dict:
        """Plain dict for JSON output."""
        return {
            "converged": self.converged, "status": self.status, "iterations": self.iterations,
            "final_distance": float(self.distance[-1]) if self.iterations else None,
            "final_floor": float(self.floor[-1]) if self.iterations else None,
            "ess": float(self.ess[-1]) if self.iterations else None,
            "samples": int(self.samples[-1]) if self.iterations else None,
            "mean": self.mean, "mean_err": self.mean_err, "f2_ratio": self.f2_ratio,
            "p_at": {f"{x:g}": float(v) for x, v in zip(self.P_AT, self.p_at(self.P_AT))},
            "h": self.h, "h_err": self.h_err, "fabric": self.fabric,
            "n_grains": self.n_grains, "fabric_weight": self.fabric_weight,
            "theta_min": self.theta_min, "beta": list(self.beta), "init": self.init,
            "seed": self.seed, "ess_collapsed": self.ess_collapsed,
            "nocone_fraction": self.nocone_fraction,
            "singular_fraction": self.singular_fraction,
            "warnings": list(self.warnings), "seconds": self.seconds,
        }

    def save(self, path) -> None:
        """Write the result as a versioned .npz, deterministically and atomically
        (:func:`packing.io.write_npz`)."""
        from packing.io import write_npz

        data = {"format": np.array(RESULT_FORMAT),
                "version": np.array(RESULT_VERSION, dtype=np.int64)}
        for fld in dataclasses.fields(self):
            v = getattr(self, fld.name)
            if fld.name == "warnings":
                v = np.array(list(v), dtype=str)
            data[fld.name] = np.asarray(v)
        write_npz(path, data)

    @classmethod
    def load(cls, path) -> "RecursionResult":
        """Read a file written by :meth:`save`; a bad file raises one-line InputError."""
        from packing.io import read_npz

        z = read_npz(path, "recursion result")
        if "format" not in z or str(z["format"]) != RESULT_FORMAT:
            raise V.InputError(f"{path!r} is not an hgrain recursion result (no "
                               f"'{RESULT_FORMAT}' format tag)")
        ver = z.get("version")
        if ver is None or ver.shape != () or ver.dtype.kind not in "iu" or int(ver) < 1:
            raise V.InputError(f"{path!r} has no valid format version (an integer >= 1)")
        if int(ver) > RESULT_VERSION:
            raise V.InputError(f"{path!r} was written by a newer hgrain (format version "
                               f"{int(ver)}; this one reads <= {RESULT_VERSION}): upgrade hgrain")
        kw = {}
        try:
            for fld in dataclasses.fields(cls):
                if fld.name not in z:
                    raise V.InputError(f"{path!r} is missing the array {fld.name!r}")
                v = z[fld.name]
                if fld.name == "warnings":
                    v = tuple(str(x) for x in v)
                elif fld.name == "beta":
                    v = tuple(float(x) for x in v)
                elif v.ndim == 0:
                    want = {"float": "fiu", "int": "iu", "bool": "b", "str": "U"}.get(fld.type)
                    if want is not None and v.dtype.kind not in want:
                        raise V.InputError(f"{fld.name} in {path!r} must be a {fld.type}, got "
                                           f"{v.item()!r}")
                    v = v.item()
                elif v.dtype.kind not in "fiub":
                    raise V.InputError(f"{fld.name} in {path!r} must be numeric, got dtype "
                                       f"{v.dtype}")
                kw[fld.name] = v
        except (TypeError, ValueError) as exc:
            if isinstance(exc, V.InputError):
                raise
            raise V.InputError(f"{path!r} holds a corrupt recursion result ({exc})") from None
        for name in ("edges", "f", "p", "p_err"):
            arr = np.asarray(kw[name])
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise V.InputError(f"{name} in {path!r} must be a finite 1-D array")
        if kw["edges"].size != kw["p"].size + 1 or kw["f"].size != kw["p"].size:
            raise V.InputError(f"{path!r} holds inconsistent bins (edges {kw['edges'].size}, "
                               f"p {kw['p'].size})")
        return cls(**kw)


# --------------------------------------------------------------------------------------------
# public functions
# --------------------------------------------------------------------------------------------

def _common_args(fabric, theta_min, beta, bins, f_max, loads_per_set, fabric_weight, seed,
                 executor):
    theta_min = V.real("theta_min", theta_min, minimum=0.0)
    if not theta_min < math.pi / 2:
        raise V.InputError(f"theta_min must be < pi/2 (four contacts must fit), got {theta_min!r}")
    beta = V.pair("beta", beta)
    bins = V.integer("bins", bins, minimum=20, maximum=1_000_000)
    f_max = V.real("f_max", f_max, minimum=4.0)
    loads_per_set = V.integer("loads_per_set", loads_per_set, minimum=1, maximum=4096)
    seed = V.integer("seed", seed, minimum=0, maximum=2 ** 63 - 1)
    V.executor("executor", executor)
    fab = _make_fabric(fabric, theta_min)
    if fabric_weight is None:
        fabric_weight = "sampled" if fab.kind == 0 else "matched"
    V.choice("fabric_weight", fabric_weight, FABRIC_WEIGHTS)
    return fab, theta_min, beta, bins, f_max, loads_per_set, fabric_weight, seed


def _fabric_warnings(fab, fabric_weight):
    out = []
    if fab.kind == 1 and fab.n_grains < FEW_GRAINS:
        out.append(f"fabric has only {fab.n_grains} angle sets (< {FEW_GRAINS}): the solution "
                   "samples a very coarse fabric")
    if fab.n_unstable:
        out.append(f"{fab.n_unstable} of {fab.n_grains} fabric angle sets have a gap >= pi and "
                   "carry no stable forces (weight 0)")
    if fab.kind == 1 or fabric_weight == "matched":
        out.append("H is not defined here: it needs the fabric density G in closed form "
                   "(isotropic fabric with fabric_weight='sampled')")
    return out


def recursion_step(p, *, fabric="isotropic", samples=1_000_000, seed=0, f_max=15.0,
                   theta_min=math.pi / 3, beta=(0.0, 0.0), loads_per_set=8, fabric_weight=None,
                   keep=20_000, executor=None, iteration=0) -> RecursionStep:
    """One Monte Carlo step of the recursion from a given P(f).

    Parameters
    ----------
    p : (nb,) array_like
        P(f) as a density on nb equal bins of [0, f_max) (forces in the units of ``f_max``;
        values >= 0, normalised here).  Beyond the grid P is taken as an exponential continuing
        the resolved tail (see the module notes); Upsilon = prod_i sqrt(P(f_i)), Eq. (symmAMC).
    fabric, theta_min, beta, loads_per_set, fabric_weight, executor
        as in :func:`solve_recursion`.
    samples : int
        (angle set, load) samples, rounded up to a multiple of ``loads_per_set``.
    keep : int
        weighted samples of rho(g) to return.
    iteration : int
        selects the random stream (with ``seed``).

    Returns
    -------
    RecursionStep
        The next P (Eq. (colleq)), not rescaled, with its Monte Carlo error and diagnostics.
    """
    p = V.array("p", p, shape=(None,))
    if p.size < 20:
        raise V.InputError(f"p must have at least 20 bins, got {p.size}")
    if np.any(p < 0) or not p.sum() > 0:
        raise V.InputError("p must be >= 0 with a positive sum")
    fab, theta_min, beta, _, f_max, loads, fw, seed = _common_args(
        fabric, theta_min, beta, p.size, f_max, loads_per_set, fabric_weight, seed, executor)
    samples = V.integer("samples", samples, minimum=1000)
    keep = V.integer("keep", keep, minimum=0)
    iteration = V.integer("iteration", iteration, minimum=0)
    nb = p.size
    h = f_max / nb
    centres = (np.arange(nb) + 0.5) * h
    pn = p / (p.sum() * h)
    model = _model_from_hist(pn, np.zeros(nb), centres)
    n_sets = -(-samples // loads)
    hsum, s, log_ref, g, f, w = _mc_pass(fab, model, h, nb, n_sets, loads, seed, iteration,
                                         beta, fw == "matched", keep, executor)
    return _step_result(fab, fw, hsum, s, log_ref, beta, loads, h, nb, g, f, w)


def _step_result(fab, fw, hsum, s, log_ref, beta, loads, h, nb, g, f, w):
    W = s[K.ST_W]
    edges = np.arange(nb + 1) * h
    nsamp = int(s[K.ST_NSAMP])
    common = dict(edges=edges, g=g, forces=f, weights=w, n_samples=nsamp,
                  nocone_fraction=s[K.ST_NOCONE] / s[K.ST_NSETS],
                  singular_fraction=s[K.ST_SING] / s[K.ST_NSETS],
                  zero_fraction=s[K.ST_ZERO] / nsamp, bad_samples=int(s[K.ST_BAD]))
    if not W > 0:
        z = np.zeros(nb)
        return RecursionStep(p=z, p_err=z, p_overflow=math.nan, mean=math.nan,
                             mean_err=math.nan, f2_ratio=math.nan, ess=0.0, h=math.nan,
                             h_err=math.nan, **common)
    summ = _summarise(hsum, s, h)
    hval, herr = _entropy(fab, fw == "matched", s, log_ref, beta, loads, summ)
    return RecursionStep(p=summ["mass"] / h, p_err=np.sqrt(summ["var_density"]),
                         p_overflow=summ["over"], mean=summ["mean"], mean_err=summ["mean_err"],
                         f2_ratio=summ["f2"] / summ["mean"] ** 2, ess=summ["ess"], h=hval,
                         h_err=herr, **common)


def solve_recursion(fabric="isotropic", *, samples=4_000_000, tol=0.0, max_iter=40,
                    init="exponential", seed=0, executor=None, theta_min=math.pi / 3,
                    beta=(0.0, 0.0), bins=600, f_max=15.0, loads_per_set=8, fabric_weight=None,
                    keep=20_000, ramp=True, accelerate=True,
                    progress=False) -> RecursionResult:
    """Iterate Eqs. (conneqn) and (colleq) to a fixed point P(f), rho(g) by Monte Carlo.

    Parameters
    ----------
    fabric : "isotropic", (n, 4) array_like, or an object with an ``.angles`` (n, 4) attribute
        The angle-set distribution: isotropic with steric exclusion (gaps >= ``theta_min``), or
        the ccw angle sets (radians) of a packing's Z = 4 grains, resampled uniformly with a
        random cyclic relabelling.  Fewer than 20 rows work but give a warning.
    samples : int
        (angle set, load) samples per iteration at full size (>= 1000).  With ``ramp`` the first
        iterations use fewer (from max(250 000, samples / 64), x4 whenever the distance reaches
        twice the noise floor).
    tol : float
        absolute L1 distance accepted as converged; the effective threshold is
        max(tol, 1.5 x noise floor), so tol = 0 means "stop at the Monte Carlo floor".
    max_iter : int
        maximum number of steps.
    init : "exponential" | "flat" | "peak" | (bins,) array_like
        initial P(f): e^{-f}, uniform on [0, 2], a Gaussian at 1 of width 0.1, or a density on
        the bins (rescaled to <f> = 1).
    seed : int
        seed of all random streams (same seed, same result, bitwise, whatever the thread count
        or executor).
    executor : concurrent.futures.Executor or None
        if given, each step's chunks are submitted to it in blocks.
    theta_min : float
        steric exclusion angle of the isotropic fabric (radians; pi/3 for equal disks).
    beta : (float, float)
        (beta_x, beta_y) of Eq. (conneqn) in units of 1/<f>; nonzero values with beta_x !=
        beta_y give an anisotropic stress.  The overall scale is fixed by <f> = 1.
    bins, f_max : int, float
        histogram grid: ``bins`` equal bins on [0, f_max) in units of <f>.
    loads_per_set : int
        loads drawn per angle set.
    fabric_weight : None | "sampled" | "matched"
        the sampled fabric is G itself ("sampled", default for isotropic), or G is chosen so the
        solution's fabric equals the sampled one ("matched", default for packing fabrics).
    keep : int
        weighted samples of rho(g) returned.
    ramp : bool
        warm-up iterations with fewer samples.
    accelerate : bool
        Anderson acceleration (memory 3) of the fixed-point iteration; the plain iteration
        contracts slowly (about 0.8 per step for the width of P).
    progress : bool
        a tqdm bar on stderr.

    Returns
    -------
    RecursionResult
    """
    t0 = time.perf_counter()
    fab, theta_min, beta, bins, f_max, loads, fw, seed = _common_args(
        fabric, theta_min, beta, bins, f_max, loads_per_set, fabric_weight, seed, executor)
    samples = V.integer("samples", samples, minimum=1000)
    tol = V.real("tol", tol, nonnegative=True)
    max_iter = V.integer("max_iter", max_iter, minimum=1, maximum=100_000)
    keep = V.integer("keep", keep, minimum=0)
    if isinstance(init, str):
        V.choice("init", init, INITS)
        init_label = init
    else:
        init = V.array("init", init, shape=(bins,))
        if np.any(init < 0) or not init.sum() > 0:
            raise V.InputError("init must be >= 0 with a positive sum")
        init_label = "array"
    matched = fw == "matched"
    warn = _fabric_warnings(fab, fw)

    h = f_max / bins
    centres = (np.arange(bins) + 0.5) * h
    edges = np.arange(bins + 1) * h
    x, model = _init_p(init, centres, h)     # x: the P that enters Upsilon (its histogram)
    err_x = np.zeros(bins)
    coarse_of = _coarse_of(centres)
    nc = int(coarse_of.max()) + 1
    var_cx = np.zeros(nc)
    over_x = 0.0
    chi2_crit = float(_chi2.ppf(CHI2_QUANTILE, nc))
    hx, hg, hz = [], [], []                   # Anderson history: inputs, residuals, coarse z

    n_now = samples if (not ramp or samples <= RAMP_MIN) else max(RAMP_MIN, samples // 64)
    hist_d, hist_floor, hist_ess, hist_n, hist_mean, hist_f2 = [], [], [], [], [], []
    hist_acc, hist_chi2 = [], []
    status, converged, streak = "max_iter", False, 0
    last = None
    collapsed_at = []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=max_iter, desc="recursion", unit="it", leave=False)
    try:
        for it in range(max_iter):
            n_sets = -(-n_now // loads)
            hsum, s, log_ref, g, fs, ws = _mc_pass(fab, model, h, bins, n_sets, loads, seed, it,
                                                   beta, matched, keep, executor)
            if int(s[K.ST_BAD]):
                warn.append(f"iteration {it}: {int(s[K.ST_BAD])} samples had a non-finite or "
                            "overflowing weight and were dropped")
            if not s[K.ST_W] > 0:
                status = "ess_zero"
                warn.append(f"iteration {it}: every sample had weight 0 (effective sample size "
                            "collapsed to 0); stopped with the previous iterate")
                break
            summ = _summarise(hsum, s, h)
            p, err, over = _rescale(summ["mass"], summ["var_density"], summ["over"],
                                    summ["mean"], h)
            # distance of the step: the fixed-point residual |T(x) - x|, L1
            resid = p - x
            d = float(np.abs(resid).sum() * h)
            fl = float(math.sqrt(2.0 / math.pi) * np.sqrt(err ** 2 + err_x ** 2).sum() * h)
            # the same residual on the coarse bins, in units of its Monte Carlo error
            sig_c = np.sqrt(summ["var_coarse"] + var_cx)
            rc = np.bincount(coarse_of, weights=resid * h, minlength=nc)
            rc[-1] += over - over_x
            zc = rc / np.maximum(sig_c, 1e-300)
            chi2 = float(zc @ zc)
            hist_chi2.append(chi2 / nc)
            hist_d.append(d)
            hist_floor.append(fl)
            hist_ess.append(summ["ess"])
            hist_n.append(n_sets * loads)
            hist_mean.append(summ["mean"])
            hist_f2.append(summ["f2"] / summ["mean"] ** 2)
            if summ["ess"] < ESS_MIN:
                collapsed_at.append((it, summ["ess"]))
            hval, herr = _entropy(fab, matched, s, log_ref, beta, loads, summ)
            last = dict(p=p, err=err, over=over, summ=summ, g=g, f=fs, w=ws, h=hval, herr=herr,
                        nocone=s[K.ST_NOCONE] / s[K.ST_NSETS],
                        singular=s[K.ST_SING] / s[K.ST_NSETS])
            if bar is not None:
                bar.update(1)
                bar.set_postfix(d=f"{d:.2e}", floor=f"{fl:.2e}", ess=f"{summ['ess']:.3g}")
            full = n_now >= samples
            if (full and d <= max(tol, FLOOR_FACTOR * fl) and chi2 <= chi2_crit
                    and summ["ess"] >= ESS_MIN):
                streak += 1
                if streak >= PATIENCE:
                    status, converged = "converged", True
                    hist_acc.append(False)
                    break
            else:
                streak = 0
            # next input: a plain step (x <- T(x)) or an Anderson-accelerated one
            x_new = p
            used = False
            if accelerate and summ["ess"] >= ESS_MIN and chi2 > chi2_crit:
                hx.append(x)
                hg.append(resid)
                hz.append(zc)
                del hx[:-(ANDERSON_M + 1)], hg[:-(ANDERSON_M + 1)], hz[:-(ANDERSON_M + 1)]
                if len(hx) >= 2:
                    cand = _anderson(hx, hg, hz)
                    if cand is not None:
                        x_new, used = cand, True
                    else:
                        hx, hg, hz = [x], [resid], [zc]
            else:
                hx, hg, hz = [], [], []
            hist_acc.append(used)
            new_model = _model_from_hist(x_new, err, centres)
            if new_model is None and used:
                x_new, used = p, False
                new_model = _model_from_hist(x_new, err, centres)
            if new_model is not None:
                model = new_model
            else:
                warn.append(f"iteration {it}: no histogram bin resolved to {RELIABLE:.0%}; "
                            "Upsilon kept from the previous iterate")
            x, err_x, var_cx, over_x = x_new, err, summ["var_coarse"], over
            if not full and d <= 2.0 * fl:
                n_now = min(samples, n_now * RAMP_FACTOR)
                hx, hg, hz = [], [], []  # new noise level: restart the Anderson history
    finally:
        if bar is not None:
            bar.close()

    if last is not None and last["singular"] > 0:
        how = ("take part through their normalised load weights" if matched else
               "carry ~0 weight (measure zero under the flat measure in w)")
        warn.append(f"{last['singular']:.1%} of the angle sets lie on a singular family (the "
                    f"naive 4x4 solve fails there); they {how}")
    if collapsed_at:
        worst = min(collapsed_at, key=lambda t: t[1])
        warn.append(f"effective sample size fell below {ESS_MIN:g} in {len(collapsed_at)} "
                    f"iteration(s) (lowest {worst[1]:.3g} at iteration {worst[0]})")
    if status == "max_iter":
        warn.append(f"not converged after {max_iter} iterations")
    if last is None:  # the very first step had no weight at all
        p0 = x
        nanv = math.nan
        last = dict(p=p0, err=np.zeros(bins), over=0.0, g=np.zeros((0, 6)),
                    f=np.zeros((0, 4)), w=np.zeros(0), h=nanv, herr=nanv, nocone=nanv,
                    singular=nanv,
                    summ=dict(mean=nanv, mean_err=nanv, f2=nanv))
    summ = last["summ"]
    for name, arr in (("p", last["p"]), ("p_err", last["err"])):
        if not np.all(np.isfinite(arr)):
            raise FloatingPointError(f"recursion produced a non-finite {name}; please report")
    ratio = summ["f2"] / summ["mean"] ** 2 if summ["mean"] == summ["mean"] else math.nan
    return RecursionResult(
        edges=edges, f=centres, p=last["p"], p_err=last["err"], p_overflow=last["over"],
        mean=float(summ["mean"]), mean_err=float(summ["mean_err"]), f2_ratio=float(ratio),
        converged=converged, status=status, iterations=len(hist_d),
        distance=np.array(hist_d), floor=np.array(hist_floor), ess=np.array(hist_ess),
        samples=np.array(hist_n, dtype=np.int64), mean_history=np.array(hist_mean),
        f2_history=np.array(hist_f2), chi2=np.array(hist_chi2), accelerated=np.array(hist_acc, dtype=bool),
        ess_collapsed=bool(collapsed_at), h=float(last["h"]), h_err=float(last["herr"]),
        g=last["g"], forces=last["f"], weights=last["w"], fabric=fab.label,
        n_grains=fab.n_grains, few_grains=bool(fab.kind == 1 and fab.n_grains < FEW_GRAINS),
        theta_min=theta_min, beta=tuple(beta), fabric_weight=fw, init=init_label, seed=seed,
        loads_per_set=loads, nocone_fraction=float(last["nocone"]),
        singular_fraction=float(last["singular"]), warnings=tuple(warn),
        seconds=time.perf_counter() - t0)
