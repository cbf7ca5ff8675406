"""Baselines every theory of P(f) must beat: curves that know only the data's mean and width, or
its tail shape (docs/physics.md §11).

A theory that is no closer to the packings' Z = 4 forces than a moment-matched Gamma
distribution carries no information about P(f) beyond ⟨f⟩ and ⟨f²⟩; :func:`gamma_comparison`
puts that curve through the same comparison (:func:`entropy.compare.compare_forces`) as the
theory, with its width refitted in every jackknife replicate, so that
:func:`entropy.compare.paired_difference` can say whether a theory is closer than it.

The tail shape.  Beyond f₀ (default ⟨f⟩) the density is fitted as P(f) ∝ exp(−c f^a) by maximum
likelihood of the truncated law (:func:`tail_fit`): a = 1 is an exponential tail, a = 2 a
Gaussian one (force-network ensembles in 2D: a ≈ 2, van Eerd et al. 2007).  The same fit of a
histogram density (a theory's P(f)) weights each bin centre by its mass.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from entropy.compare import TAIL, PfComparison, compare_forces
from packing.validation import InputError, array, real

#: the tail fit's default lower end, units of ⟨f⟩
TAIL_FROM = 1.0
#: fewest forces beyond f₀ a tail fit needs
MIN_TAIL = 20


# -- the moment-matched Gamma -------------------------------------------------------------------

def gamma_shape(forces) -> float:
    """Shape k of the Gamma law with the forces' mean and ⟨f²⟩/⟨f⟩²: k = 1/(⟨f²⟩/⟨f⟩² − 1).

    Parameters
    ----------
    forces : array_like, shape (n,)
        Forces > 0 in any unit (the ratio does not depend on it).

    Raises
    ------
    InputError
        Fewer than 2 forces, or all equal (no width to match).
    """
    f = array("forces", forces, shape=(None,), positive=True)
    if f.size < 2:
        raise InputError(f"forces must hold at least 2 values, got {f.size}")
    r = float(np.mean(f * f) / np.mean(f) ** 2)
    if not r > 1.0:
        raise InputError(f"forces have no spread (<f^2>/<f>^2 = {r!r}); no Gamma law matches")
    return 1.0 / (r - 1.0)


def gamma_density(edges, shape) -> tuple:
    """(p, overflow): the Gamma law of mean 1 and shape k as a density on the bins ``edges``
    (each bin's mean density, from the CDF) and its mass beyond the last edge.

    P(f) = k^k f^(k−1) e^(−k f) / Γ(k) (mean 1, ⟨f²⟩ = 1 + 1/k).
    """
    from scipy import stats as sps

    e = array("edges", edges, shape=(None,), nonnegative=True)
    k = real("shape", shape, positive=True)
    cdf = sps.gamma.cdf(e, k, scale=1.0 / k)
    return np.diff(cdf) / np.diff(e), float(sps.gamma.sf(e[-1], k, scale=1.0 / k))


def gamma_comparison(edges, groups, *, tail=TAIL, n_grains=None) -> PfComparison:
    """The moment-matched Gamma law against the same forces, as a theory would be compared.

    Parameters
    ----------
    edges : array_like, shape (nb + 1,)
        Bins in units of ⟨f⟩ (a theory's, so that the L1 distances compare).
    groups : sequence of array_like
        Forces of each independent unit (:func:`entropy.compare.z4_groups`).
    tail : float
        Tail threshold, units of ⟨f⟩.
    n_grains : int, optional
        Reported only.

    Returns
    -------
    PfComparison
        With the shape fitted to all units; each replicate refits it without its unit.
    """
    pooled = np.concatenate([np.asarray(g, dtype=float).ravel() for g in groups])
    p, over = gamma_density(edges, gamma_shape(pooled))
    return compare_forces(edges, p, groups, p_overflow=over, tail=tail, n_grains=n_grains,
                          refit=lambda f: gamma_density(edges, gamma_shape(f)))


# -- the tail shape -----------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class TailFit:
    """P(f) ∝ exp(−c f^a) beyond f₀, fitted by maximum likelihood (:func:`tail_fit`).

    Attributes
    ----------
    a, c : float
        Exponent and scale (f in units of ⟨f⟩).
    a_err : float
        Delete-one-unit jackknife error of a (nan for one unit, or a density).
    f0 : float
        Lower end of the fit, units of ⟨f⟩.
    n : float
        Forces beyond f₀ (for a density: the mass beyond f₀).
    """

    a: float
    c: float
    a_err: float
    f0: float
    n: float

    def summary(self) -> dict:
        return dataclasses.asdict(self)


def _neg_loglik(params, x, w, f0):
    """−(mean log-likelihood) of exp(−c x^a) / Z on x > f0, with log c and log a as params."""
    from scipy import special

    c, a = math.exp(params[0]), math.exp(params[1])
    s = 1.0 / a
    # Z = ∫_{f0}^∞ e^{−c x^a} dx = c^{−1/a} Γ(1/a) Q(1/a, c f0^a) / a
    q = special.gammaincc(s, c * f0 ** a)
    if not q > 0:
        return math.inf
    log_z = -s * math.log(c) + special.gammaln(s) + math.log(q) - math.log(a)
    return float(np.sum(w * c * x ** a) / np.sum(w) + log_z)


def _fit(x, w, f0):
    from scipy import optimize

    best = None
    for a0 in (1.0, 2.0):  # two starts: exponential- and Gaussian-like tails
        c0 = 1.0
        res = optimize.minimize(_neg_loglik, [math.log(c0), math.log(a0)], args=(x, w, f0),
                                method="Nelder-Mead",
                                options=dict(xatol=1e-8, fatol=1e-12, maxiter=4000))
        if best is None or res.fun < best.fun:
            best = res
    return math.exp(best.x[1]), math.exp(best.x[0])


def tail_fit(groups, *, f0=TAIL_FROM) -> TailFit:
    """Fit P(f) ∝ exp(−c f^a) to the forces beyond f₀ ⟨f⟩, with a jackknife error over units.

    Parameters
    ----------
    groups : array_like or sequence of array_like
        Forces (> 0, any unit: they are divided by their pooled mean), or one array per
        independent unit (then ``a_err`` is the delete-one-unit jackknife).
    f0 : float
        Lower end in units of ⟨f⟩ (default 1).

    Returns
    -------
    TailFit

    Raises
    ------
    InputError
        Fewer than :data:`MIN_TAIL` forces beyond f₀.
    """
    f0 = real("f0", f0, positive=True)
    one = isinstance(groups, np.ndarray) or (isinstance(groups, (list, tuple)) and len(groups)
                                             and np.isscalar(groups[0]))
    if one:
        units = [array("forces", groups, shape=(None,), positive=True)]
    else:
        units = [array(f"groups[{k}]", g, shape=(None,), positive=True)
                 for k, g in enumerate(groups)]
        if not units:
            raise InputError("groups must hold at least one array of forces, got none")
    scale = float(np.concatenate(units).mean())

    def fit(us):
        x = np.concatenate(us) / scale
        x = x[x > f0]
        if x.size < MIN_TAIL:
            raise InputError(f"a tail fit needs at least {MIN_TAIL} forces beyond {f0:g} <f>, "
                             f"got {x.size}")
        return _fit(x, np.ones_like(x), f0), x.size

    (a, c), n = fit(units)
    a_err = math.nan
    if len(units) >= 2:
        reps = np.array([fit(units[:k] + units[k + 1:])[0][0] for k in range(len(units))])
        m = reps.size
        a_err = math.sqrt((m - 1) / m * float(np.sum((reps - reps.mean()) ** 2)))
    return TailFit(a=a, c=c, a_err=a_err, f0=f0, n=float(n))


def tail_fit_density(edges, p, *, f0=TAIL_FROM) -> TailFit:
    """:func:`tail_fit` of a histogram density on ``edges`` (a theory's P(f), units of ⟨f⟩):
    the bin centres beyond f₀ weighted by their masses."""
    e = array("edges", edges, shape=(None,), nonnegative=True)
    dens = array("p", p, shape=(e.size - 1,), nonnegative=True)
    f0 = real("f0", f0, positive=True)
    x = 0.5 * (e[1:] + e[:-1])
    w = dens * np.diff(e)
    keep = (x > f0) & (w > 0)
    if keep.sum() < 3:
        raise InputError(f"the density has fewer than 3 occupied bins beyond {f0:g} <f>")
    a, c = _fit(x[keep], w[keep], f0)
    return TailFit(a=a, c=c, a_err=math.nan, f0=f0, n=float(w[keep].sum()))
