"""Is H_j constant across layers?  The slope and χ² tests of dH/dx = 0 (docs/physics.md §10,
Eqs. (10.1)–(10.2), (10.7)–(10.9)).

Three ways to know the errors; :func:`entropy.check_htheorem` uses the first by default:

* **From split halves** (``splits=``, H_j estimated afresh on both halves of R random splits of
  the P packings, shape (m, R, 2)).  Two halves of one size carry the same n-dependent bias of
  the k-NN estimate, which cancels in their difference; with var H_j ∝ 1/P, the contrasts
  c_jr = √(2h/P) (H_j^A − H_j^B)/2 (h = ⌊P/2⌋ packings a half) have the covariance of H_j
  (10.7).  The χ² uses one variance per grain s² pooled over the layers from the contrasts of
  the residuals H_j − H̄ on m ν degrees of freedom, ν of
  :func:`stats.resampling.split_variance_dof`.  The slope's variance is s²/Σ w (x − x̄)²
  times κ, the factor by which the correlation of the residual contrasts of layers up to
  :data:`LAGS` apart changes it (10.8), with Student's t on m ν/(1 + 2 LAGS) degrees of freedom.
  Measured on periodic ensembles of 5-10 packings (BENCHMARKS.md): the delete-one-packing
  jackknife overstates the per-layer variance of the k-NN H_j 1.28-1.43 times, the split halves
  1.05-1.15 times.
* **From the jackknife replicates** (``replicates=``, the H_j of every layer without packing
  group g, shape (m, G)).  The slope's error is the jackknife over the groups of the slope
  itself, and its interval uses Student's t on G − 1 degrees of freedom; the χ² uses one variance
  per grain pooled over the layers, estimated from the replicates of the *residuals*
  H_j − H̄, and is compared with F(m − 1, m(G − 1)).  Calibrated on estimates linear in the
  packings, conservative on the k-NN H_j (its variance overstated): ``method="jackknife"``.
* **As known** (``h_err=`` alone): weights 1/σ_j², a normal interval and χ²_{m − 1}.  Right only
  when the σ_j are exact.  With σ_j from a jackknife over few packings they are not: the largest
  of the weights 1/σ_j² are the layers whose error came out small by chance, and the χ² of 53
  layers whose H is the same everywhere rejects at the 1 % level in 51 % of ensembles of 6
  packings, 20 % with 10 (null model in ``tests/test_htests.py``).  A variance shared by all
  layers of a packing pulls the other way: it is in every σ_j but not in the differences.

What a packing shifts in all its layers at once (its own φ, its pressure, its mean force) moves
H̄ as much as every H_j, so it cancels in both statistics and in their errors, whichever way the
errors are found.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import stats as sps

from packing.validation import InputError, array, integer

#: significance level of both tests
ALPHA = 0.01
#: split halves: correlations of the residuals of layers up to this many tested layers apart
#: enter the slope's variance (10.8); layers one largest diameter apart, so up to about three
#: diameters, the range of the force correlations of these packings
LAGS = 2
#: split halves: smallest correlation factor κ of the slope's variance accepted (10.8); below it
#: the contrasts say the layers are anti-correlated beyond what independent noise gives
MIN_KAPPA = 0.25


@dataclasses.dataclass(frozen=True)
class ConstancyTest:
    """Is H_j constant along x?  Slope and χ² tests (module docstring; docs/physics.md (10.1),
    (10.2)).

    Attributes
    ----------
    x, h, h_err : ndarray, shape (m,)
        The layers tested (positions in small diameters, H in nats, 1σ errors).
    slope, slope_err : float
        dH/dx in nats per small diameter (weighted least squares) and its standard error: from
        the split halves (10.8), the jackknife of the slope over the packing groups, or (errors
        as known) (Σ w_j (x_j − x̄)²)^−½.
    slope_ci : (float, float)
        Two-sided (1 − alpha) interval of the slope: Student's t on ``slope_dof`` degrees of
        freedom (the normal quantile when the errors are taken as known).
    slope_dof : float
        m ν/(1 + 2 LAGS) with split halves, G − 1 with replicates, ``inf`` with known errors.
    mean, mean_err : float
        Weighted mean of H_j and its error (split halves or jackknife).
    chi2, dof, pvalue : float, int, float
        χ² of H_j about the weighted mean on m − 1 degrees of freedom and its p-value:
        P(F(m − 1, ``variance_dof``) ≥ χ²/(m − 1)) with split halves or replicates,
        P(χ²_{m−1} ≥ χ²) with known errors.
    variance_dof : float
        Degrees of freedom of the pooled variance: m ν with split halves, m(G − 1) with
        replicates (``inf`` with known errors).
    method : str
        ``"split"``, ``"jackknife"`` or ``"known errors"``.
    n_groups : int
        G, the jackknife groups (0 without replicates).
    common_share : float
        The part of the layers' variance that all layers of a packing share (it cancels in both
        tests); NaN with known errors.
    neighbor_corr : float
        Correlation of the residual contrasts (split halves) or replicates (jackknife) of
        adjacent tested layers (the tests assume independent layers apart from what ``kappa``
        carries; −1/(m − 1) ± (m ν)^−½ is its value and noise for independent layers); NaN
        with known errors.
    n_splits : int
        R, the splits into halves (0 without).
    split_dof : float
        ν, the degrees of freedom of one layer's split-half variance (NaN without splits).
    kappa : float
        Split halves: the factor (10.8) by which the correlations of layers up to ``LAGS``
        apart change the slope's variance (1 for independent layers); NaN otherwise.
    variance_ratio, variance_ratio_dof : float
        With both splits and replicates: s² of the split halves over s² of the jackknife (the
        jackknife's overstatement is 1/ratio) and the degrees of freedom of the ratio
        (1/(1/(m ν) + 1/(m (G − 1)))); NaN otherwise.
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
    n_splits: int = 0
    split_dof: float = math.nan
    kappa: float = math.nan
    variance_ratio: float = math.nan
    variance_ratio_dof: float = math.nan


def constancy_test(x, h, h_err=None, *, replicates=None, splits=None, n_packings=None, n=None,
                   alpha=ALPHA) -> ConstancyTest:
    """Slope and χ² tests of H_j(x_j) = const (module docstring; docs/physics.md (10.1),
    (10.2), (10.7)–(10.9)).

    Parameters
    ----------
    x, h : array_like, shape (m,)
        Layer positions (small diameters) and H_j (nats), m >= 3.
    h_err : array_like, shape (m,), optional
        1σ errors (> 0).  Without ``replicates`` or ``splits`` they are taken as known (weights
        1/σ_j²); with them they are only reported (default: the errors the replicates or the
        splits give).
    replicates : array_like, shape (m, G), optional
        H_j without packing group g (G >= 3).  Alone, the errors of both tests come from these;
        beside ``splits`` they give only ``variance_ratio`` (the tests use the splits).
    splits : array_like, shape (m, R, 2), optional
        H_j of half A and of half B of R splits of the packings (the same splits for every
        layer, each half estimated afresh at its own size; :attr:`stats.LayerEntropy.H_splits`).
        The errors of both tests come from these (10.7)–(10.9).
    n_packings : int, optional
        P, the packings split (>= 4), with ``splits``: each half held ⌊P/2⌋ of them, the
        splits were distinct and drawn at random (:func:`stats.resampling.half_splits`).
    n : array_like, shape (m,), optional
        Grains per layer (> 0), with ``replicates`` or ``splits``: the weights, var H_j ∝ 1/n_j
        (the k-NN estimator's variance falls as 1/n).  Default: equal weights.
    alpha : float
        Level of both tests.

    Returns
    -------
    ConstancyTest

    Raises
    ------
    InputError
        Arrays of the wrong shape or not finite, errors <= 0, fewer than 3 layers or 3 groups,
        ``splits`` without ``n_packings`` (or more splits than the packings have), contrasts
        with no spread.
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
    if replicates is None and splits is None:
        if e is None:
            raise InputError("the constancy test needs h_err, replicates or splits")
        if n is not None:
            raise InputError("n (the weights) goes with replicates or splits; with h_err alone "
                             "the weights are 1/h_err^2")
        if n_packings is not None:
            raise InputError("n_packings goes with splits")
        return _known_errors(x, h, e, alpha)
    jk = None
    if replicates is not None:
        reps = np.asarray(replicates, dtype=float)
        if reps.ndim != 2 or reps.shape[0] != x.size:
            raise InputError(f"replicates must have shape (m, G) with m = {x.size}, got "
                             f"{reps.shape}")
        if reps.shape[1] < 3:
            raise InputError(f"replicates must hold at least 3 groups, got {reps.shape[1]}")
        reps = array("replicates", reps, shape=reps.shape)
        g = reps.shape[1]
        jk = (math.sqrt((g - 1) / g) * (reps - reps.mean(axis=1, keepdims=True)), g)
    sp = None
    if splits is not None:
        sp = _split_contrasts(splits, n_packings, x.size)
    elif n_packings is not None:
        raise InputError("n_packings goes with splits")
    if n is None:
        w = np.ones(x.size)
    else:
        w = array("n", n, shape=x.shape, positive=True)
        w = w / w.mean()
    return _with_contrasts(x, h, e, w, alpha, jk, sp)


def _split_contrasts(splits, n_packings, m):
    """(contrasts (m, R) whose products average to the covariance of H_j (10.7), R, ν)."""
    from stats.resampling import n_half_splits, split_variance_dof

    sp = np.asarray(splits, dtype=float)
    if sp.ndim != 3 or sp.shape[0] != m or sp.shape[2] != 2:
        raise InputError(f"splits must have shape (m, R, 2) with m = {m}, got {sp.shape}")
    sp = array("splits", sp, shape=sp.shape)
    if n_packings is None:
        raise InputError("splits need n_packings, the number of packings split into halves")
    npk = integer("n_packings", n_packings, minimum=4)
    r = sp.shape[1]
    if not 1 <= r <= n_half_splits(npk):
        raise InputError(f"splits must hold 1 to {n_half_splits(npk)} distinct splits of "
                         f"{npk} packings, got {r}")
    half = npk // 2
    c = math.sqrt(2.0 * half / npk) * (sp[:, :, 0] - sp[:, :, 1]) / 2.0 / math.sqrt(r)
    return c, r, split_variance_dof(npk, r)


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


def _pooled(c, w):
    """Residual contrasts (about each column's weighted mean, common shift removed), their
    variance per layer and the variance per grain s² pooled over the layers (10.2)."""
    W = w.sum()
    res = c - (np.sum(w[:, None] * c, axis=0) / W)[None, :]
    v = np.sum(res ** 2, axis=1)                          # variance of r_j
    # var r_j = s² (1/w_j − 1/W) for var H_j = s²/w_j: one s² pooled over the m layers
    return res, v, float(np.mean(v / (1.0 / w - 1.0 / W)))


def _lag_corr(res, order, lag):
    a, b = res[order[:-lag]], res[order[lag:]]
    den = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
    return float(np.sum(a * b)) / den if den > 0 else math.nan


def _kappa(res, x, w):
    """κ of (10.8): 1 + 2 Σ_ℓ≤LAGS ρ̃_ℓ Σ_j a_j a_j+ℓ/√(w_j w_j+ℓ) / Σ_j a_j²/w_j, a_j = w_j (x_j −
    x̄), ρ̃_ℓ the correlation of the standardised residual contrasts ℓ tested layers apart
    above its value −1/(m − 1) for independent layers."""
    m = x.size
    order = np.argsort(x, kind="stable")
    xs, ws = x[order], w[order]
    a = ws * (xs - np.sum(ws * xs) / ws.sum())
    z = res[order] * np.sqrt(ws)[:, None]
    base = float(np.sum(a * a / ws))
    extra = 0.0
    for lag in range(1, min(LAGS, m - 2) + 1):
        za, zb = z[:-lag], z[lag:]
        den = math.sqrt(float(np.sum(za * za)) * float(np.sum(zb * zb)))
        rho = (float(np.sum(za * zb)) / den if den > 0 else 0.0) + 1.0 / (m - 1)
        extra += 2.0 * rho * float(np.sum(a[:-lag] * a[lag:] / np.sqrt(ws[:-lag] * ws[lag:])))
    return 1.0 + extra / base


def _with_contrasts(x, h, e, w, alpha, jk, sp):
    """Both tests with the covariance of H_j as Σ_k c_k c_kᵀ over contrast columns c_k: the
    split halves' (10.7)–(10.9) when ``sp`` = (c, R, ν) is given, else the jackknife's
    ``jk`` = (c, G) (10.1)–(10.2)."""
    m = x.size
    _, hm, sxx, slope = _fit(x, h, w)
    slope, hm = float(slope), float(hm)
    extra = {}
    if jk is not None:
        res_j, v_j, s2_j = _pooled(jk[0], w)
        extra["n_groups"] = jk[1]
    if sp is not None:
        c, r, nu = sp
        res, v, s2 = _pooled(c, w)
        kappa = _kappa(res, x, w)
        if not kappa >= MIN_KAPPA:
            raise InputError(f"the split contrasts give a slope variance factor kappa = "
                             f"{kappa:.3g} (< {MIN_KAPPA}): the layers' residuals are "
                             f"anti-correlated beyond independent noise; use errors='jackknife'")
        slope_dof = m * nu / (1.0 + 2.0 * min(LAGS, m - 2))
        var_dof = m * nu
        slope_var = s2 * kappa / sxx
        extra.update(method="split", n_splits=r, split_dof=nu, kappa=kappa)
        if jk is not None and s2_j > 0:
            extra.update(variance_ratio=s2 / s2_j,
                         variance_ratio_dof=1.0 / (1.0 / var_dof + 1.0 / (m * (jk[1] - 1))))
    else:
        c, g = jk
        res, v, s2 = res_j, v_j, s2_j
        _, _, _, slope_c = _fit(x, c, w)
        slope_var = float(np.sum(slope_c ** 2))
        slope_dof = float(g - 1)
        var_dof = float(m * (g - 1))
        extra.update(method="jackknife")
    if not s2 > 0:
        raise InputError(f"the {extra['method']} contrasts show no spread of H_j about their "
                         f"mean: the constancy test has no error to test against")
    slope_err = math.sqrt(slope_var)
    tq = float(sps.t.ppf(1.0 - alpha / 2.0, slope_dof))
    ci = (slope - tq * slope_err, slope + tq * slope_err)
    mean_err = math.sqrt(float(np.sum((np.sum(w[:, None] * c, axis=0) / w.sum()) ** 2)))
    r_h = h - hm
    chi2 = float(np.sum(w * r_h ** 2) / s2)
    dof = int(m - 1)
    pvalue = float(sps.f.sf(chi2 / dof, dof, var_dof))
    if e is None:
        e = np.sqrt(np.sum(c ** 2, axis=1))
    total = float(np.sum(c ** 2))
    common = 1.0 - float(np.sum(v / (1.0 - w / w.sum()))) / total if total > 0 else math.nan
    corr = _lag_corr(res, np.argsort(x, kind="stable"), 1)
    return _result(x, h, e, slope, slope_err, ci, hm, mean_err, chi2, dof, pvalue, alpha,
                   slope_dof=float(slope_dof), variance_dof=float(var_dof), common_share=common,
                   neighbor_corr=corr, **extra)


def _result(x, h, e, slope, slope_err, ci, hm, mean_err, chi2, dof, pvalue, alpha, **extra):
    slope_ok = bool(ci[0] <= 0.0 <= ci[1])
    const_ok = bool(pvalue >= alpha)
    return ConstancyTest(x=x, h=h, h_err=e, slope=slope, slope_err=slope_err, slope_ci=ci,
                         mean=hm, mean_err=mean_err, chi2=chi2, dof=dof, pvalue=pvalue,
                         slope_consistent=slope_ok, constant=const_ok,
                         consistent_with_zero=slope_ok and const_ok, alpha=alpha, **extra)
