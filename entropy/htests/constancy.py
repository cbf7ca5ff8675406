"""Is H_j constant across layers?  The slope and χ² tests of dH/dx = 0 (docs/physics.md §10,
Eqs. (10.1)–(10.2)).

Two ways to know the errors, and why the first is the one :func:`entropy.check_htheorem` uses:

* **From the jackknife replicates** (``replicates=``, the H_j of every layer without packing
  group g, shape (m, G)).  The slope's error is the jackknife over the groups of the slope
  itself, and its interval uses Student's t on G − 1 degrees of freedom; the χ² uses one variance
  per grain pooled over the layers, estimated from the replicates of the *residuals*
  H_j − H̄, and is compared with F(m − 1, m(G − 1)).  What a packing shifts in all its layers
  at once (its own φ, its pressure, its mean force) moves H̄ as much as every H_j, so it
  cancels in both statistics and in their errors.
* **As known** (``h_err=`` alone): weights 1/σ_j², a normal interval and χ²_{m − 1}.  Right only
  when the σ_j are exact.  With σ_j from a jackknife over few packings they are not: the largest
  of the weights 1/σ_j² are the layers whose error came out small by chance, and the χ² of 53
  layers whose H is the same everywhere rejects at the 1 % level in 51 % of ensembles of 6
  packings, 20 % with 10 (null model in ``tests/test_htests.py``).  A variance shared by all
  layers of a packing pulls the other way: it is in every σ_j but not in the differences.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import stats as sps

from packing.validation import InputError, array

#: significance level of both tests
ALPHA = 0.01


@dataclasses.dataclass(frozen=True)
class ConstancyTest:
    """Is H_j constant along x?  Slope and χ² tests (module docstring; docs/physics.md (10.1),
    (10.2)).

    Attributes
    ----------
    x, h, h_err : ndarray, shape (m,)
        The layers tested (positions in small diameters, H in nats, 1σ errors).
    slope, slope_err : float
        dH/dx in nats per small diameter (weighted least squares) and its standard error: the
        jackknife of the slope over the packing groups, or (errors as known) (Σ w_j (x_j − x̄)²)^−½.
    slope_ci : (float, float)
        Two-sided (1 − alpha) interval of the slope: Student's t on ``slope_dof`` degrees of
        freedom (the normal quantile when the errors are taken as known).
    slope_dof : float
        G − 1 with replicates, ``inf`` with known errors.
    mean, mean_err : float
        Weighted mean of H_j and its error (jackknife with replicates).
    chi2, dof, pvalue : float, int, float
        χ² of H_j about the weighted mean on m − 1 degrees of freedom and its p-value:
        P(F(m − 1, ``variance_dof``) ≥ χ²/(m − 1)) with replicates, P(χ²_{m−1} ≥ χ²) with
        known errors.
    variance_dof : float
        Degrees of freedom of the pooled variance, m(G − 1) (``inf`` with known errors).
    method : str
        ``"jackknife"`` or ``"known errors"``.
    n_groups : int
        G, the jackknife groups (0 with known errors).
    common_share : float
        The part of the layers' jackknife variance that all layers of a packing group share
        (it cancels in both tests); NaN with known errors.
    neighbor_corr : float
        Correlation of the residual replicates of adjacent tested layers (the tests assume
        independent layers; ±(m − 1)^−½ (G − 1)^−½ is its noise); NaN with known errors.
    slope_consistent, constant : bool
        0 in ``slope_ci``; ``pvalue`` ≥ alpha.
    consistent_with_zero : bool
        Both.
    """

    x: np.ndarray
    h: np.ndarray
    h_err: np.ndarray
    slope: float
    slope_err: float
    slope_ci: tuple
    mean: float
    mean_err: float
    chi2: float
    dof: int
    pvalue: float
    slope_consistent: bool
    constant: bool
    consistent_with_zero: bool
    alpha: float = ALPHA
    slope_dof: float = math.inf
    variance_dof: float = math.inf
    method: str = "known errors"
    n_groups: int = 0
    common_share: float = math.nan
    neighbor_corr: float = math.nan


def constancy_test(x, h, h_err=None, *, replicates=None, n=None,
                   alpha=ALPHA) -> ConstancyTest:
    """Slope and χ² tests of H_j(x_j) = const (module docstring; docs/physics.md (10.1),
    (10.2)).

    Parameters
    ----------
    x, h : array_like, shape (m,)
        Layer positions (small diameters) and H_j (nats), m >= 3.
    h_err : array_like, shape (m,), optional
        1σ errors (> 0).  Without ``replicates`` they are taken as known (weights 1/σ_j²);
        with them they are only reported (default: the replicates' jackknife errors).
    replicates : array_like, shape (m, G), optional
        H_j without packing group g (G >= 3): the errors of both tests come from these.
    n : array_like, shape (m,), optional
        Grains per layer (> 0), with ``replicates``: the weights, var H_j ∝ 1/n_j (the k-NN
        estimator's variance falls as 1/n).  Default: equal weights.
    alpha : float
        Level of both tests.
    """
    x = np.asarray(x, dtype=float)
    h = np.asarray(h, dtype=float)
    if x.shape != h.shape or x.ndim != 1:
        raise InputError(f"x and h must be 1-D arrays of one length, got shapes {x.shape}, "
                         f"{h.shape}")
    if x.size < 3:
        raise InputError(f"the constancy test needs at least 3 layers, got {x.size}")
    x = array("x", x, shape=x.shape)
    h = array("h", h, shape=x.shape)
    if not 0 < alpha < 1:
        raise InputError(f"alpha must be in (0, 1), got {alpha!r}")
    e = None
    if h_err is not None:
        e = array("h_err", h_err, shape=x.shape, positive=True)
    if replicates is None:
        if e is None:
            raise InputError("the constancy test needs h_err or replicates")
        if n is not None:
            raise InputError("n (the weights) goes with replicates; with h_err alone the "
                             "weights are 1/h_err^2")
        return _known_errors(x, h, e, alpha)
    reps = np.asarray(replicates, dtype=float)
    if reps.ndim != 2 or reps.shape[0] != x.size:
        raise InputError(f"replicates must have shape (m, G) with m = {x.size}, got "
                         f"{reps.shape}")
    if reps.shape[1] < 3:
        raise InputError(f"replicates must hold at least 3 groups, got {reps.shape[1]}")
    reps = array("replicates", reps, shape=reps.shape)
    if n is None:
        w = np.ones(x.size)
    else:
        w = array("n", n, shape=x.shape, positive=True)
        w = w / w.mean()
    return _jackknife(x, h, e, reps, w, alpha)


def _fit(x, h, w):
    """Weighted mean x̄, H̄, Σ w (x − x̄)², the slope; h of shape (m,) or (m, G)."""
    W = w.sum()
    xm = float(np.sum(w * x) / W)
    sxx = float(np.sum(w * (x - xm) ** 2))
    if not sxx > 0:
        raise InputError("the layers must not all sit at the same x")
    wx = (w * (x - xm))[:, None] if h.ndim == 2 else w * (x - xm)
    ww = w[:, None] if h.ndim == 2 else w
    hm = np.sum(ww * h, axis=0) / W
    slope = np.sum(wx * (h - hm), axis=0) / sxx
    return xm, hm, sxx, slope


def _known_errors(x, h, e, alpha):
    w = 1.0 / e ** 2
    _, hm, sxx, slope = _fit(x, h, w)
    slope, hm = float(slope), float(hm)
    slope_err = math.sqrt(1.0 / sxx)
    zq = float(sps.norm.ppf(1.0 - alpha / 2.0))
    ci = (slope - zq * slope_err, slope + zq * slope_err)
    chi2 = float(np.sum(w * (h - hm) ** 2))
    dof = int(x.size - 1)
    pvalue = float(sps.chi2.sf(chi2, dof))
    return _result(x, h, e, slope, slope_err, ci, hm, math.sqrt(1.0 / w.sum()), chi2, dof,
                   pvalue, alpha)


def _jackknife(x, h, e, reps, w, alpha):
    m, g = reps.shape
    jk = (g - 1) / g
    _, hm, _, slope = _fit(x, h, w)
    _, hm_g, _, slope_g = _fit(x, reps, w)
    slope, hm = float(slope), float(hm)
    slope_err = math.sqrt(jk * float(np.sum((slope_g - slope_g.mean()) ** 2)))
    tq = float(sps.t.ppf(1.0 - alpha / 2.0, g - 1))
    ci = (slope - tq * slope_err, slope + tq * slope_err)
    mean_err = math.sqrt(jk * float(np.sum((hm_g - hm_g.mean()) ** 2)))
    # residuals about the weighted mean, and their replicates: a shift common to all layers of
    # a group moves H̄_g with them and drops out
    c = reps - hm_g[None, :]
    c = c - c.mean(axis=1, keepdims=True)
    v = jk * np.sum(c ** 2, axis=1)                        # jackknife variance of r_j
    # var r_j = s² (1/w_j − 1/W) for var H_j = s²/w_j: one s² pooled over the m layers
    s2 = float(np.mean(v / (1.0 / w - 1.0 / w.sum())))
    if not s2 > 0:
        raise InputError("the replicates show no spread of H_j about their mean: the "
                         "constancy test has no error to test against")
    r = h - hm
    chi2 = float(np.sum(w * r ** 2) / s2)
    dof = int(m - 1)
    nu = float(m * (g - 1))
    pvalue = float(sps.f.sf(chi2 / dof, dof, nu))
    if e is None:
        d = reps - reps.mean(axis=1, keepdims=True)
        e = np.sqrt(jk * np.sum(d ** 2, axis=1))
    total = float(np.sum(e ** 2))
    common = 1.0 - float(np.sum(v / (1.0 - w / w.sum()))) / total if total > 0 else math.nan
    order = np.argsort(x, kind="stable")
    a, b = c[order[:-1]], c[order[1:]]
    den = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
    corr = float(np.sum(a * b)) / den if den > 0 else math.nan
    return _result(x, h, e, slope, slope_err, ci, hm, mean_err, chi2, dof, pvalue, alpha,
                   slope_dof=float(g - 1), variance_dof=nu, method="jackknife", n_groups=g,
                   common_share=common, neighbor_corr=corr)


def _result(x, h, e, slope, slope_err, ci, hm, mean_err, chi2, dof, pvalue, alpha, **extra):
    slope_ok = bool(ci[0] <= 0.0 <= ci[1])
    const_ok = bool(pvalue >= alpha)
    return ConstancyTest(x=x, h=h, h_err=e, slope=slope, slope_err=slope_err, slope_ci=ci,
                         mean=hm, mean_err=mean_err, chi2=chi2, dof=dof, pvalue=pvalue,
                         slope_consistent=slope_ok, constant=const_ok,
                         consistent_with_zero=slope_ok and const_ok, alpha=alpha, **extra)
