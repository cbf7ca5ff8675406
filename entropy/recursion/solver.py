"""Monte Carlo solution of the recursion for rho(g) and P(f) (paper Sec. IV, Eqs. (35)-(36), solved
by Monte Carlo as in its Sec. V; docs/physics.md §9).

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

How a step works (the kernels are in :mod:`entropy.recursion._kernels`):

1. draw an angle set from the fabric G: isotropic (gaps theta_min + (2 pi - 4 theta_min)
   Dirichlet(1,1,1,1) and a uniform rotation, exactly flat on the sterically allowed region),
   or a row of a packing's Z = 4 grains (uniformly, with a random cyclic relabelling);
2. build the cone of balanced non-negative forces, f = a r1 + b r2 (a, b >= 0); the stable
   region S (Psi = 1) is exactly a, b >= 0, and a set with all contacts in a half-plane has no
   cone (Psi = 0, dropped);
3. draw ``loads_per_set`` loads a, b ~ Exp(1/2) each and weight by
   |det d(w_x, w_y)/d(a, b)| Upsilon(f) exp(-beta . w) / q(a, b) ("sampled"), or by that
   divided by the set's partition function Z(theta) ("matched", see below);
4. histogram the four forces with those weights into the next P, then fix the force scale
   (<f> = 1; see below) and regularise the unresolved far tail for the next Upsilon.

Force scale.  Upsilon carries the force scale: if P is stretched by s, the step's output is
stretched by s with beta replaced by s beta.  So a fixed beta makes <f> drift from one iteration
to the next, and every iterate is rescaled to <f> = 1 (forces are in units of <f> throughout);
beta, in units of 1/<f>, defaults to 0.  Its isotropic part is then not a gauge: beta = (b, b)
with b > 0 gives another solution than beta = 0; beta_x != beta_y expresses an anisotropic
stress.

Convergence (docs/physics.md §9).  At the full sample size: the L1 distance of a step at the
Monte Carlo floor, the coarse chi^2 of the residual and the drift over the last DRIFT_WINDOW plain
steps (Eq. (9.10): the iterate against the one W steps earlier on the coarse bins, in units of
sqrt(W) one-step errors, a bound on the autocorrelated noise of a slowly contracting iteration)
below their 99 % quantiles, and ESS >= 100, on PATIENCE consecutive iterations.

Fabric weight (docs/physics.md §9).  The per-set partition function is
Z(theta) = int_{a,b >= 0} Psi Upsilon e^{-beta.w} |det dw/d(a,b)| da db.  With
``fabric_weight="sampled"`` the sampled fabric *is* G of Eq. (conneqn) (the paper's flat-measure
method for the isotropic case), and the solution's own fabric is G Z(theta): for the isotropic G
this is *not* flat, since |det| and Upsilon depend on the gaps and on the set's orientation to the
lab axes (the result reports the solution's fabric moments next to the sampled ones).  With
``"matched"`` each set is weighted by 1 / Z(theta), the choice of G (the paper's "fabric partition
factor") that makes the solution's fabric equal to the sampled one.  Z(theta) = |det| I(theta) is
computed per set by deterministic quadrature (Gauss-Legendre across the cone, generalised
Gauss-Laguerre along each ray; :func:`entropy.recursion._kernels._cone_log_integral`) -- once per
distinct row for packing fabrics, per drawn set for the isotropic one -- so each load's weight
Upsilon e^{-beta.w} / (q K I) has mean exactly 1/K over the loads: no ratio of random sums and
no dependence on ``loads_per_set`` (which only trades variance for speed).  The quadrature
integrates log P interpolated between bin centres; against a Monte Carlo of the histogram's
steps it is exact to ~1e-3 per set.

Support of P.  Upsilon vanishes wherever P does, so the support of P_{n+1} lies inside that of P_n:
a histogram tail that is empty by chance could never grow back.  For Upsilon (only) the tail beyond
the last bin with relative error <= 25 % is replaced by an exponential fitted to the resolved tail
(decay rate at least 1 per <f>), and unresolved interior bins are interpolated in log P.  The
reported P is the plain histogram.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from scipy.stats import chi2 as _chi2

import entropy.recursion._kernels as K
import entropy.recursion._mcpass as P
from entropy import _validate as V
from entropy.recursion._mcpass import (
    COARSE_EDGES,
    _coarse_of,
    _entropy,
    _make_fabric,
    _summarise,
)
from entropy.recursion._pmodel import (
    ANDERSON_M,
    RELIABLE,
    _anderson,
    _drift,
    _init_p,
    _model_from_hist,
    _rescale,
)
from entropy.recursion.result import RecursionResult, RecursionStatus, RecursionStep

THREADS = None              # threads of a step without executor (None: all usable CPUs)
BLOCK_CHUNKS = 8            # chunks per executor task
ESS_MIN = 100.0             # below this effective sample size an iteration is "collapsed"
FEW_GRAINS = 20             # fewer fabric rows than this: warn
SINGULAR_WARN = 0.02        # warn above this fraction of near-singular sets (isotropic: ~0.5 %)
FLOOR_FACTOR = 1.5          # converged when distance <= max(tol, FLOOR_FACTOR * floor) ...
PATIENCE = 2                # ... on this many consecutive full-size iterations
RAMP_MIN = 250_000          # smallest sample count of the warm-up iterations
RAMP_FACTOR = 4
CHI2_QUANTILE = 0.99        # converged: the coarse chi^2 of the residual below this quantile
DRIFT_WINDOW = 4            # ... and the change over this many plain full-size steps (even)

INITS = ("exponential", "flat", "peak")
FABRIC_WEIGHTS = ("sampled", "matched")


def _threads():
    """Threads for a step without executor: THREADS if set, else the CPUs this process may use."""
    from packing.executors import usable_cores

    return int(THREADS) if THREADS is not None else usable_cores()


def _mc_pass(*args):
    """:func:`entropy.recursion._mcpass.mc_pass` with this module's THREADS and BLOCK_CHUNKS."""
    return P.mc_pass(*args, threads=_threads(), block_chunks=BLOCK_CHUNKS)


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
    return _step_result(fab, fw, hsum, s, log_ref, beta, h, nb, g, f, w)


FABRIC_KEYS = ("fabric_solution", "fabric_solution_err", "fabric_sampled", "fabric_sampled_err")


def _step_result(fab, fw, hsum, s, log_ref, beta, h, nb, g, f, w):
    W = s[K.ST_W]
    edges = np.arange(nb + 1) * h
    nsamp = int(s[K.ST_NSAMP])
    cedges = np.append(COARSE_EDGES, np.inf)
    common = dict(edges=edges, g=g, forces=f, weights=w, n_samples=nsamp,
                  nocone_fraction=s[K.ST_NOCONE] / s[K.ST_NSETS],
                  singular_fraction=s[K.ST_SING] / s[K.ST_NSETS],
                  zero_fraction=s[K.ST_ZERO] / nsamp, bad_samples=int(s[K.ST_BAD]),
                  coarse_edges=cedges)
    if not W > 0:
        z = np.zeros(nb)
        nanf = np.full(K.NFAB, np.nan)
        zc = np.zeros(COARSE_EDGES.size)
        return RecursionStep(p=z, p_err=z, p_overflow=math.nan, mean=math.nan,
                             mean_err=math.nan, f2_ratio=math.nan, ess=0.0, h=math.nan,
                             h_err=math.nan, coarse_mass=zc, coarse_err=zc,
                             **{k: nanf for k in FABRIC_KEYS},
                             loads=np.full(2, np.nan), loads_cov=np.full((2, 2), np.nan),
                             **common)
    summ = _summarise(hsum, s, h)
    hval, herr = _entropy(fab, fw == "matched", s, log_ref, beta, summ)
    return RecursionStep(p=summ["mass"] / h, p_err=np.sqrt(summ["var_density"]),
                         p_overflow=summ["over"], mean=summ["mean"], mean_err=summ["mean_err"],
                         f2_ratio=summ["f2"] / summ["mean"] ** 2, ess=summ["ess"], h=hval,
                         h_err=herr, coarse_mass=summ["mass_coarse"],
                         coarse_err=np.sqrt(summ["var_coarse"]),
                         loads=summ["loads"], loads_cov=summ["loads_cov"],
                         **{k: summ[k] for k in FABRIC_KEYS}, **common)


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
        max(tol, 1.5 x noise floor), so tol = 0 means "stop at the Monte Carlo floor".  A run
        also needs the drift over the last ``DRIFT_WINDOW`` (4) plain full-size steps below
        its 99 % quantile (docs/physics.md §9, Eq. (9.10)), which a slowly contracting mode
        fails although each single step is at the floor (with tol > 0 a change per step
        within tol, L1 on the coarse bins, is accepted too): at least 6 full-size iterations.
    max_iter : int
        maximum number of steps (a run that stops here while still drifting says so in a
        warning).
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
        loads drawn per angle set.  The result does not depend on it (beyond Monte Carlo
        error); more loads per set cost less per sample ("matched" computes one cone integral
        per isotropic set) but are correlated.
    fabric_weight : None | "sampled" | "matched"
        "sampled" (default for isotropic): the sampled fabric is G itself, and the solution's
        fabric is G Z(theta) (for the isotropic G not flat: see ``fabric_solution``); "matched"
        (default for packing fabrics): each set is weighted by 1 / Z(theta), computed by
        quadrature, so the solution's fabric is the sampled one (module notes).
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
    coarse_of = _coarse_of(centres)
    nc = int(coarse_of.max()) + 1
    ctx = _Context(fab=fab, beta=beta, bins=bins, loads=loads, seed=seed, matched=matched,
                   keep=keep, executor=executor, samples=samples, tol=tol, h=h,
                   centres=centres, coarse_of=coarse_of, nc=nc,
                   chi2_crit=float(_chi2.ppf(CHI2_QUANTILE, nc)), accelerate=accelerate)
    x, model = _init_p(init, centres, h)     # x: the P that enters Upsilon (its histogram)
    n_now = samples if (not ramp or samples <= RAMP_MIN) else max(RAMP_MIN, samples // 64)
    state = _State(x=x, model=model, err_x=np.zeros(bins), var_cx=np.zeros(nc), over_x=0.0,
                   n_now=n_now)
    steps, last, status = [], None, RecursionStatus.MAX_ITER
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=max_iter, desc="recursion", unit="it", leave=False)
    try:
        for it in range(max_iter):
            out = _iterate(state, it, ctx, warn)
            if out is None:
                status = RecursionStatus.ESS_ZERO
                break
            step, last, nxt = out
            steps.append(step)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(d=f"{step.d:.2e}", floor=f"{step.floor:.2e}",
                                ess=f"{step.ess:.3g}")
            if nxt is None:
                status = RecursionStatus.CONVERGED
                break
            state = nxt
    finally:
        if bar is not None:
            bar.close()
    warn.extend(_closing_warnings(status, steps, last, state, ctx, max_iter))
    return _result(status, steps, last, state, ctx, warn, edges=np.arange(bins + 1) * h,
                   theta_min=theta_min, fw=fw, init_label=init_label, t0=t0)


@dataclasses.dataclass(frozen=True)
class _Context:
    """What every iteration of :func:`solve_recursion` reads and none changes."""

    fab: object
    beta: tuple
    bins: int
    loads: int
    seed: int
    matched: bool
    keep: int
    executor: object
    samples: int
    tol: float
    h: float
    centres: np.ndarray
    coarse_of: np.ndarray
    nc: int
    chi2_crit: float
    accelerate: bool


@dataclasses.dataclass(frozen=True)
class _State:
    """The iterate entering a step: the input P (``x``, its Υ ``model``, its errors), the
    sample size, the Anderson history, the chain of plain full-size iterates of the drift
    test (Eq. 9.10) and the convergence streak."""

    x: np.ndarray
    model: object
    err_x: np.ndarray
    var_cx: np.ndarray
    over_x: float
    n_now: int
    hx: tuple = ()
    hg: tuple = ()
    hz: tuple = ()
    chain_cm: tuple = ()
    chain_var: tuple = ()
    f2_chain: tuple = ()
    chain_ok: bool = False       # the input x is the plain output of a full step
    streak: int = 0


@dataclasses.dataclass(frozen=True)
class _Step:
    """One iteration's record, as the result's histories hold it."""

    d: float
    floor: float
    ess: float
    n: int
    mean: float
    f2: float
    chi2: float
    drift: float
    accelerated: bool


def _iterate(state, it, ctx, warn):
    """One Monte Carlo step from ``state``: (record, the step's output, the next state), the
    next state None when the stopping rule holds; None when every sample had weight 0."""
    h, nc, W = ctx.h, ctx.nc, DRIFT_WINDOW
    n_sets = -(-state.n_now // ctx.loads)
    hsum, s, log_ref, g, fs, ws = _mc_pass(ctx.fab, state.model, h, ctx.bins, n_sets,
                                           ctx.loads, ctx.seed, it, ctx.beta, ctx.matched,
                                           ctx.keep, ctx.executor)
    if int(s[K.ST_BAD]):
        warn.append(f"iteration {it}: {int(s[K.ST_BAD])} samples had a non-finite or "
                    "overflowing weight and were dropped")
    if not s[K.ST_W] > 0:
        warn.append(f"iteration {it}: every sample had weight 0 (effective sample size "
                    "collapsed to 0); stopped with the previous iterate")
        return None
    summ = _summarise(hsum, s, h)
    p, err, over = _rescale(summ["mass"], summ["var_density"], summ["over"], summ["mean"], h)
    # distance of the step: the fixed-point residual |T(x) - x|, L1
    resid = p - state.x
    d = float(np.abs(resid).sum() * h)
    fl = float(math.sqrt(2.0 / math.pi) * np.sqrt(err ** 2 + state.err_x ** 2).sum() * h)
    # the same residual on the coarse bins, in units of its Monte Carlo error
    sig_c = np.sqrt(summ["var_coarse"] + state.var_cx)
    rc = np.bincount(ctx.coarse_of, weights=resid * h, minlength=nc)
    rc[-1] += over - state.over_x
    zc = rc / np.maximum(sig_c, 1e-300)
    chi2 = float(zc @ zc)
    f2 = summ["f2"] / summ["mean"] ** 2
    full = state.n_now >= ctx.samples
    # drift over the last DRIFT_WINDOW plain full-size steps (Eq. (9.10)): the iterate against
    # the one W steps earlier on the coarse bins, which sees a slowly contracting mode that the
    # single-step residual cannot
    cm = np.bincount(ctx.coarse_of, weights=p * h, minlength=nc)
    cm[-1] += over
    if full and state.chain_ok:
        chain = (state.chain_cm, state.chain_var, state.f2_chain)
    else:
        chain = ((), (), ())
    if full:
        chain = ((chain[0] + (cm,))[-(W + 1):], (chain[1] + (summ["var_coarse"],))[-(W + 1):],
                 (chain[2] + (f2,))[-(W + 1):])
    drift, drift_ok = math.nan, False
    if len(chain[0]) > W:
        drift = _drift(list(chain[0]), list(chain[1]))
        # below the quantile, or (tol > 0) a change per step within the absolute tol
        per_step = float(np.abs(chain[0][-1] - chain[0][0]).sum()) / W
        drift_ok = drift <= ctx.chi2_crit or per_step <= ctx.tol
    hval, herr = _entropy(ctx.fab, ctx.matched, s, log_ref, ctx.beta, summ)
    last = dict(p=p, err=err, over=over, summ=summ, g=g, f=fs, w=ws, h=hval, herr=herr,
                nocone=s[K.ST_NOCONE] / s[K.ST_NSETS], singular=s[K.ST_SING] / s[K.ST_NSETS])
    record = dict(d=d, floor=fl, ess=summ["ess"], n=n_sets * ctx.loads, mean=summ["mean"],
                  f2=f2, chi2=chi2 / nc, drift=drift / nc)
    streak = 0
    if (full and d <= max(ctx.tol, FLOOR_FACTOR * fl) and chi2 <= ctx.chi2_crit
            and summ["ess"] >= ESS_MIN and drift_ok):
        streak = state.streak + 1
        if streak >= PATIENCE:
            return _Step(accelerated=False, **record), last, None
    x_new, used, hist = _next_input(state, p, resid, zc, chi2, summ, ctx)
    new_model = _model_from_hist(x_new, err, ctx.centres)
    if new_model is None and used:
        x_new, used = p, False
        new_model = _model_from_hist(x_new, err, ctx.centres)
    resolved = new_model is not None
    if not resolved:
        warn.append(f"iteration {it}: no histogram bin resolved to {RELIABLE:.0%}; "
                    "Upsilon kept from the previous iterate")
        new_model = state.model
    n_now = state.n_now
    if not full and d <= 2.0 * fl:
        n_now = min(ctx.samples, n_now * RAMP_FACTOR)
        hist = ((), (), ())  # new noise level: restart the Anderson history
    nxt = _State(x=x_new, model=new_model, err_x=err, var_cx=summ["var_coarse"], over_x=over,
                 n_now=n_now, hx=hist[0], hg=hist[1], hz=hist[2], chain_cm=chain[0],
                 chain_var=chain[1], f2_chain=chain[2],
                 chain_ok=full and not used and resolved, streak=streak)
    return _Step(accelerated=used, **record), last, nxt


def _next_input(state, p, resid, zc, chi2, summ, ctx):
    """(x_new, accelerated, Anderson history): a plain step x <- T(x) = p, or an Anderson-
    accelerated one while the step is resolved above its noise."""
    if not (ctx.accelerate and summ["ess"] >= ESS_MIN and chi2 > ctx.chi2_crit):
        return p, False, ((), (), ())
    m = ANDERSON_M + 1
    hx = (state.hx + (state.x,))[-m:]
    hg = (state.hg + (resid,))[-m:]
    hz = (state.hz + (zc,))[-m:]
    if len(hx) >= 2:
        cand = _anderson(list(hx), list(hg), list(hz))
        if cand is not None:
            return cand, True, (hx, hg, hz)
        return p, False, ((state.x,), (resid,), (zc,))
    return p, False, (hx, hg, hz)


def _closing_warnings(status, steps, last, state, ctx, max_iter) -> list:
    """The warnings of a finished solve: near-singular angle sets, collapsed iterations, no
    convergence and a drift still under way."""
    out = []
    if last is not None and last["singular"] > SINGULAR_WARN:
        how = ("take part with their sampled weight (|det| cancels in 1/Z)" if ctx.matched else
               "carry weight in proportion to |det| (the flat measure in w gives the family "
               "itself measure zero)")
        out.append(f"{last['singular']:.1%} of the angle sets lie within |det| < "
                   f"{K.SINGULAR_DET:g} of a singular family (the naive 4x4 solve fails "
                   f"there); they {how}")
    collapsed_at = [(i, st.ess) for i, st in enumerate(steps) if st.ess < ESS_MIN]
    if collapsed_at:
        worst = min(collapsed_at, key=lambda t: t[1])
        out.append(f"effective sample size fell below {ESS_MIN:g} in {len(collapsed_at)} "
                   f"iteration(s) (lowest {worst[1]:.3g} at iteration {worst[0]})")
    if status is RecursionStatus.MAX_ITER:
        out.append(f"not converged after {max_iter} iterations")
        nc, crit = ctx.nc, ctx.chi2_crit
        if steps and steps[-1].drift * nc > crit:
            f2c = state.f2_chain
            out.append(f"the iterate still drifts: its change over the last {DRIFT_WINDOW} "
                       f"full-size steps has chi^2/bin {steps[-1].drift:.3g} on the coarse "
                       f"bins (limit {crit / nc:.3g}): a slowly contracting mode, and "
                       f"<f^2>/<f>^2 moved by {f2c[-1] - f2c[0]:+.2g} over those steps; "
                       "raise max_iter")
    return out


def _result(status, steps, last, state, ctx, warn, *, edges, theta_min, fw, init_label,
            t0) -> RecursionResult:
    """The RecursionResult of a finished solve, its histories collected from ``steps``."""
    if last is None:  # the very first step had no weight at all
        nanv = math.nan
        last = dict(p=state.x, err=np.zeros(ctx.bins), over=0.0, g=np.zeros((0, 6)),
                    f=np.zeros((0, 4)), w=np.zeros(0), h=nanv, herr=nanv, nocone=nanv,
                    singular=nanv, summ=dict(mean=nanv, mean_err=nanv, f2=nanv))
    summ = last["summ"]
    for name, arr in (("p", last["p"]), ("p_err", last["err"])):
        if not np.all(np.isfinite(arr)):
            raise FloatingPointError(f"recursion produced a non-finite {name}; please report")
    ratio = summ["f2"] / summ["mean"] ** 2 if summ["mean"] == summ["mean"] else math.nan
    col = {k: [getattr(st, k) for st in steps] for k in _Step.__dataclass_fields__}
    fab = ctx.fab
    return RecursionResult(
        edges=edges, f=ctx.centres, p=last["p"], p_err=last["err"], p_overflow=last["over"],
        mean=float(summ["mean"]), mean_err=float(summ["mean_err"]), f2_ratio=float(ratio),
        status=status, iterations=len(steps),
        distance=np.array(col["d"]), floor=np.array(col["floor"]), ess=np.array(col["ess"]),
        samples=np.array(col["n"], dtype=np.int64), mean_history=np.array(col["mean"]),
        f2_history=np.array(col["f2"]), chi2=np.array(col["chi2"]),
        drift=np.array(col["drift"]), accelerated=np.array(col["accelerated"], dtype=bool),
        ess_collapsed=any(st.ess < ESS_MIN for st in steps), h=float(last["h"]),
        h_err=float(last["herr"]), g=last["g"], forces=last["f"], weights=last["w"],
        fabric=fab.label, n_grains=fab.n_grains,
        few_grains=bool(fab.kind == 1 and fab.n_grains < FEW_GRAINS), theta_min=theta_min,
        beta=tuple(ctx.beta), fabric_weight=fw, init=init_label, seed=ctx.seed,
        loads_per_set=ctx.loads, nocone_fraction=float(last["nocone"]),
        singular_fraction=float(last["singular"]),
        **{k: np.asarray(summ.get(k, np.full(K.NFAB, np.nan)), dtype=float) for k in FABRIC_KEYS},
        loads=np.asarray(summ.get("loads", np.full(2, np.nan)), dtype=float),
        loads_cov=np.asarray(summ.get("loads_cov", np.full((2, 2), np.nan)), dtype=float),
        warnings=tuple(warn),
        seconds=time.perf_counter() - t0)
