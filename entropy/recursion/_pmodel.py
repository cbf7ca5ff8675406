"""The model of P(f) that enters Upsilon, its initial forms and rescaling, and the Anderson
acceleration of the fixed-point iteration (helpers of :mod:`entropy.recursion.solver`; see its
module notes "Force scale" and "Support of P")."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stats.angles import TWO_PI

PEAK_WIDTH = 0.1            # standard deviation of the "peak" initial P, in units of <f>
RELIABLE = 0.25             # relative error below which a histogram bin counts as resolved
TAIL_MIN_DECAY = 1.0        # the regularised tail decays at least like exp(-f / <f>)
ANDERSON_M = 3              # Anderson acceleration memory
ANDERSON_GAMMA_MAX = 10.0   # larger combination coefficients: restart with a plain step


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



def _drift(cm, var):
    """Drift statistic of a chain of plain full-size iterates on the coarse bins, Eq. (9.10)
    of docs/physics.md §9.

    Parameters
    ----------
    cm : (W + 1, nc) array
        coarse masses of successive iterates (each the plain output of the step before),
        oldest first; W even.
    var : (W + 1, nc) array
        the one-step Monte Carlo variances of those masses.

    Returns
    -------
    float
        D = sum_k (c_{n,k} - c_{n-W,k})^2 / (W s_k^2), s_k^2 the mean of the two variances
        (bins with s_k = 0 are left out).  Near the fixed point the noise of the iterates is
        autocorrelated (AR(1) with the contraction factors of the map), but for every factor in
        (-1, 1) its W-step change has at most W times the one-step variance (W even), so D is at
        most a chi^2 variable with nc degrees of freedom there; a coherent drift grows D like W.
    """
    cm = np.asarray(cm, dtype=float)
    w = cm.shape[0] - 1
    s2 = 0.5 * (np.asarray(var[-1]) + np.asarray(var[0]))
    ok = s2 > 0
    z = np.where(ok, (cm[-1] - cm[0]) / np.sqrt(np.where(ok, s2, 1.0)), 0.0)
    return float(z @ z) / w
