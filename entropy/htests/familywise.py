"""Family-wise tests of many z-scores whose errors were themselves estimated (docs/physics.md
§10, Eq. 10.4): the largest |z| of m layers when each σ is a jackknife over few groups plus the
error of a mean of replicates.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import integrate
from scipy import stats as sps

from stats.resampling import sidak


def _p_abs_z(c, share, a, b):
    """P(|z| > c) for z = N(0, 1) / sqrt(w X_a/a + (1 − w) X_b/b), X_a ~ χ²_a and X_b ~ χ²_b
    independent, w = ``share`` (docs/physics.md Eq. 10.4).

    P(|z| > c) = P(Q > 0) with Q = χ²_1 − c² w X_a/a − c² (1 − w) X_b/b, a linear form of
    independent χ² variables, whose tail is Imhof's (1961) integral
    P(Q > 0) = 1/2 + (1/π) ∫₀^∞ sin θ(u) / (u ρ(u)) du, θ(u) = ½ Σ h_r arctan(λ_r u),
    ρ(u) = Π (1 + λ_r² u²)^(h_r/4), over the weights λ_r of dof h_r.  With w = 1 it is Student's
    t on a degrees of freedom (to 1e-13 at c = 2 … 4.55).
    """
    terms = [(1.0, 1.0), (-c * c * share / a, a), (-c * c * (1.0 - share) / b, b)]
    terms = [(lam, h) for lam, h in terms if lam != 0.0 and math.isfinite(h)]
    if len(terms) == 1:                                   # no estimated variance: normal
        return float(2.0 * sps.norm.sf(c))

    def f(u):
        th = 0.5 * sum(h * math.atan(lam * u) for lam, h in terms)
        lr = sum(0.25 * h * math.log1p((lam * u) ** 2) for lam, h in terms)
        return 0.0 if lr > 700.0 else math.sin(th) / (u * math.exp(lr))

    val = integrate.quad(f, 0.0, math.inf, limit=400, epsabs=1e-14, epsrel=1e-10)[0]
    return float(min(1.0, max(0.0, 0.5 + val / math.pi)))


def _share(h_err, theory_err) -> float:
    """The jackknife's share w of σ_j², pooled over the layers: Σ σ(H_j)² / Σ σ_j²."""
    he2 = np.asarray(h_err, dtype=float) ** 2
    ht2 = np.asarray(theory_err, dtype=float) ** 2
    return float(he2.sum() / (he2 + ht2).sum())


def _dofs(groups, replicates, calibrated_on):
    """Per layer, the dofs (a, b) of the jackknife and the replicate variance (max_z_test)."""
    a = np.asarray(groups, dtype=float) - 1.0
    r = np.asarray(replicates, dtype=float)
    b = np.where(r > 1, r - 1.0, np.inf)
    if calibrated_on is not None:
        a = 1.0 / (1.0 / a + 1.0 / calibrated_on)
        b = 1.0 / (1.0 / b + 1.0 / calibrated_on)
    return a, b


def chi2_test(z, h_err, theory_err, groups, replicates, *, calibrated_on=None):
    """χ² of m z-scores whose errors were estimated, on the null model of
    :func:`max_z_test` (docs/physics.md Eq. 10.4).

    Σ z_j² is not χ²_m when each σ_j is a jackknife over few groups: E z_j² = a/(a − 2) for
    Student's t on a dof (5/3 with 6 groups), so a constant offset of the theory reads as
    significant.  Each |z_j| is mapped through its own tail (:func:`_p_abs_z`, the jackknife's
    share pooled) to the normal score u_j = Φ⁻¹(1 − p_j/2); under the null the u_j are N(0, 1)
    and Σ u_j² is χ²_m.

    Returns
    -------
    (float, float, float)
        Σ u_j², its p-value P(χ²_m ≥ Σ u_j²), and Σ z_j² (for the record).
    """
    za = np.abs(np.asarray(z, dtype=float))
    share = _share(h_err, theory_err)
    a, b = _dofs(groups, replicates, calibrated_on)
    with warnings.catch_warnings():  # quad's roundoff note at |z| ≲ 1e-3, where p ≈ 1 anyway
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        p = np.array([_p_abs_z(float(c), share, float(aj), float(bj))
                      for c, aj, bj in zip(za, a, b)])
    u = sps.norm.isf(np.maximum(p, 1e-300) / 2.0)
    chi2 = float(np.sum(u ** 2))
    return chi2, float(sps.chi2.sf(chi2, za.size)), float(np.sum(za ** 2))


def max_z_test(z, h_err, theory_err, groups, replicates, *, calibrated_on=None):
    """The largest |z_j| and its family-wise p-value over the m layers (docs/physics.md
    Eq. 10.4).

    σ_j² = σ(H_j)² + σ(H_theory,j)² is itself estimated: a delete-one-group jackknife over G_j
    groups (G_j − 1 degrees of freedom) plus the error of a mean of R_j replicate draws
    (R_j − 1).  With few groups, z_j = D_j/σ_j has much heavier tails than the normal, and the
    largest of m of them is then "significant" far more often than the level says (measured
    with 6 groups and 53 layers: 20 % false alarms at a 1 % level under the normal).  Each
    layer's two-sided p-value is therefore the tail of z_j with both variance estimates noisy
    (:func:`_p_abs_z`), with the jackknife's share w of σ_j² pooled over the layers
    (w = Σ σ(H_j)² / Σ σ_j²: one layer's own share is too noisy, and a layer whose jackknife
    happens to come out small would get both a large |z| and too light a tail).  With the
    split-half calibration the dofs a become 1/(1/a + 1/m) (a variance ratio estimated on m
    one-dof terms scales every σ_j).  The smallest p-value is Šidák-corrected,
    1 − (1 − p_min)^m.  Measured on that null model (2000 trials of 53 layers, 1 % level):
    1.3 %, 0.75 % and 0.55 % false alarms with 3, 6 and 20 groups (``tests/test_htests``).

    Parameters
    ----------
    z, h_err, theory_err : array_like, shape (m,)
        z_j, σ(H_j) and σ(H_theory,j).
    groups, replicates : array_like of int, shape (m,)
        G_j (>= 2) and R_j (a single replicate adds no noisy term).
    calibrated_on : int, optional
        m of the calibration, or None without it.

    Returns
    -------
    (float, float, float)
        max |z_j|, the corrected p-value and the pooled share w.
    """
    za = np.abs(np.asarray(z, dtype=float))
    share = _share(h_err, theory_err)
    a, b = _dofs(groups, replicates, calibrated_on)
    m = za.size
    pmin = 1.0
    for aj, bj in set(zip(a.tolist(), b.tolist())):   # the tail falls with |z|: one integral
        c = float(np.max(za[(a == aj) & (b == bj)]))  # per pair of dofs, at its largest |z|
        pmin = min(pmin, _p_abs_z(c, share, aj, bj))
    pmax = sidak(pmin, m)
    return float(np.max(za)), pmax, share
