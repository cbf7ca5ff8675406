"""The H-theorem check across layers (DESIGN.md, "The H-theorem check").

The paper's theorem (Sec. III, Eqs. (trans2), (Hdef), (equilib)) says that in the bulk of a large
packing H_j sits at its minimum and dH/dx = 0 in every layer.  Measured H_j carry estimator and
sampling noise, so "dH/dx ≈ 0" is a statistical statement, tested two ways here:

* a weighted least-squares slope dH/dx with its confidence interval (consistent with 0 when the
  interval contains 0);
* a χ² test of constancy, H_j against their weighted mean (a slope alone misses a U shape or a
  step), with its p-value.

Both must pass for ``consistent_with_zero``.  Layers used in the tests are spaced at least one
largest diameter apart, so that no grain belongs to two of them: the χ² then adds terms that
share no grains (their forces are still weakly correlated through the network; the remaining
dependence is one reason the test's level is set at 1 %, not 5 %).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import stats as sps

from packing._validate import InputError

#: significance level of both tests (see the module docstring)
ALPHA = 0.01


@dataclasses.dataclass(frozen=True)
class ConstancyTest:
    """Is H_j constant along x?  Weighted slope and χ² constancy test.

    Attributes
    ----------
    x, h, h_err : ndarray, shape (m,)
        The layers tested (positions in small diameters, H in nats, 1σ errors).
    slope, slope_err : float
        dH/dx in nats per small diameter from weighted least squares (weights 1/h_err²) and
        its standard error.
    slope_ci : (float, float)
        Two-sided (1 − ALPHA) confidence interval of the slope (normal quantile).
    mean, mean_err : float
        Weighted mean of H_j and its error.
    chi2, dof, pvalue : float, int, float
        χ² of H_j against the weighted mean, m − 1 degrees of freedom, and P(χ²_dof ≥ chi2).
    slope_consistent, constant : bool
        0 in ``slope_ci``; ``pvalue`` ≥ ALPHA.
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


def constancy_test(x, h, h_err, *, alpha=ALPHA) -> ConstancyTest:
    """Weighted slope and χ² constancy test of H_j(x_j) (see the module docstring).

    Parameters
    ----------
    x, h, h_err : array_like, shape (m,)
        Layer positions, H_j and their 1σ errors (> 0), m >= 3.
    """
    x = np.asarray(x, dtype=float)
    h = np.asarray(h, dtype=float)
    e = np.asarray(h_err, dtype=float)
    if not (x.shape == h.shape == e.shape) or x.ndim != 1:
        raise InputError(f"x, h and h_err must be 1-D arrays of one length, got shapes "
                         f"{x.shape}, {h.shape}, {e.shape}")
    if x.size < 3:
        raise InputError(f"the constancy test needs at least 3 layers, got {x.size}")
    for name, arr in (("x", x), ("h", h), ("h_err", e)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise InputError(f"{name} must be finite, got {float(arr[bad[0]])!r} at index {bad[0]}")
    bad = np.flatnonzero(~(e > 0))
    if bad.size:
        raise InputError(f"h_err must be > 0, got {float(e[bad[0]])!r} at index {bad[0]}")
    if not 0 < alpha < 1:
        raise InputError(f"alpha must be in (0, 1), got {alpha!r}")
    w = 1.0 / e ** 2
    W = w.sum()
    xm = float(np.sum(w * x) / W)
    hm = float(np.sum(w * h) / W)
    sxx = float(np.sum(w * (x - xm) ** 2))
    if not sxx > 0:
        raise InputError("the layers must not all sit at the same x")
    slope = float(np.sum(w * (x - xm) * (h - hm)) / sxx)
    slope_err = math.sqrt(1.0 / sxx)
    zq = float(sps.norm.ppf(1.0 - alpha / 2.0))
    ci = (slope - zq * slope_err, slope + zq * slope_err)
    chi2 = float(np.sum(w * (h - hm) ** 2))
    dof = int(x.size - 1)
    pvalue = float(sps.chi2.sf(chi2, dof))
    slope_ok = bool(ci[0] <= 0.0 <= ci[1])
    const_ok = bool(pvalue >= alpha)
    return ConstancyTest(x=x, h=h, h_err=e, slope=slope, slope_err=slope_err, slope_ci=ci,
                         mean=hm, mean_err=math.sqrt(1.0 / W), chi2=chi2, dof=dof,
                         pvalue=pvalue, slope_consistent=slope_ok, constant=const_ok,
                         consistent_with_zero=slope_ok and const_ok, alpha=alpha)


def spaced_layers(x, spacing, period=None) -> np.ndarray:
    """Indices of a subset of sorted positions ``x`` at least ``spacing`` apart (greedy from the
    first; with ``period`` also across the periodic seam)."""
    x = np.asarray(x, dtype=float)
    keep = []
    for k in np.argsort(x, kind="stable"):
        if not keep or x[k] - x[keep[-1]] >= spacing:
            keep.append(int(k))
    if period is not None and len(keep) > 1 and x[keep[0]] + period - x[keep[-1]] < spacing:
        keep.pop()
    return np.array(keep, dtype=np.int64)
