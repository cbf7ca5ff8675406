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


# -- the force network ensemble -----------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class FneBaseline:
    """P(f) of the force network ensemble on the packings' own contact networks
    (:func:`fne_comparison`).

    Attributes
    ----------
    comparison : PfComparison or None
        The ensemble's Z = 4 P(f) against the packings' (None where no packing has freedom).
    message : str
        One line: how many packings were sampled, their null-space dimensions, or why none was.
    null_dims : tuple of int
        Null-space dimension k of each packing's network (0: isostatic).
    n_sampled : int
        Packings whose ensemble was sampled (the others, isostatic, contribute their solved
        forces: their ensemble is that one point).
    samples : int
        Force networks drawn per sampled packing.
    """

    comparison: PfComparison | None
    message: str
    null_dims: tuple
    n_sampled: int
    samples: int

    def summary(self) -> dict:
        return dict(message=self.message, null_dims=list(self.null_dims),
                    n_sampled=self.n_sampled, samples=self.samples,
                    comparison=None if self.comparison is None else self.comparison.summary())


def fne_comparison(packings, edges, groups, *, samples=200, bulk=4.0, tail=TAIL, seed=0,
                   n_grains=None) -> FneBaseline:
    """The force network ensemble's P(f) of Z = 4 grains against the packings' own.

    Each packing's backbone forces are sampled uniformly on {balanced, compressive, at the
    packing's pressure} (:func:`forces.force_network_ensemble`, docs/physics.md §5.2); the
    Z = 4 grains' forces of every sample are pooled (each packing with ``samples`` networks, an
    isostatic one with its single solved network repeated), put in units of their mean and
    histogrammed on ``edges``, and compared with ``groups`` (:func:`entropy.compare.z4_groups`
    of the same packings) as a theory would be.  The ensemble knows the packings' contact
    geometry, not only the moments of P(f): a theory closer than it describes the forces better
    than geometry plus a flat measure.

    Parameters
    ----------
    packings : path or iterable
        The packings (:func:`packing.iter_items`; networks or solutions too).
    edges : array_like, shape (nb + 1,)
        Bins in units of ⟨f⟩.
    groups : sequence of array_like
        The packings' Z = 4 forces per independent unit.
    samples : int
        Force networks per packing (default 200).
    bulk : float
        With walls, grains more than ``bulk`` small diameters from every wall.
    tail : float
        Tail threshold, units of ⟨f⟩.
    seed : int
        Seed of the first packing's sampler (seed + k for the k-th).

    Returns
    -------
    FneBaseline
        With ``comparison`` None and the message "no hyperstatic freedom: …" where every
        network is isostatic (the ensemble is then the solved forces, nothing to sample).
    """
    import forces
    import stats
    from packing import iter_items
    from packing.validation import integer

    samples = integer("samples", samples, minimum=1)
    seed = integer("seed", seed, minimum=0)
    bulk = real("bulk", bulk, nonnegative=True)
    pooled, dims, n_sampled = [], [], 0
    for k, item in enumerate(iter_items(packings)):
        net, sol = forces.network_and_forces(item)
        keep = bulk if net.boundary == "walls" else None
        ens = forces.force_network_ensemble(net, samples=samples, seed=seed + k)
        dims.append(int(ens.null_dim))
        if ens.sampled:
            n_sampled += 1
            for row in ens.samples:
                pooled.append(np.asarray(stats.network_grains(net, row, z=4, bulk=keep)
                                         .states.forces, dtype=float).ravel())
        else:
            f = np.asarray(stats.network_grains(net, sol, z=4, bulk=keep).states.forces,
                           dtype=float).ravel()
            pooled.extend([f] * samples)
    if n_sampled == 0:
        return FneBaseline(None, f"no hyperstatic freedom: all {len(dims)} networks are "
                           f"isostatic, so the force network ensemble is the solved forces",
                           tuple(dims), 0, samples)
    f = np.concatenate(pooled)
    f = f / f.mean()
    e = array("edges", edges, shape=(None,), nonnegative=True)
    counts, _ = np.histogram(f, bins=e)
    dens = counts / (f.size * np.diff(e))
    err = np.sqrt(counts) / (f.size * np.diff(e))
    over = float(np.mean(f > e[-1]))
    cmp = compare_forces(e, dens, groups, p_theory_err=err, p_overflow=over, tail=tail,
                         n_grains=n_grains)
    msg = (f"sampled {n_sampled} of {len(dims)} networks ({samples} each; null space "
           f"{min(d for d in dims if d)}-{max(dims)})")
    if n_sampled < len(dims):
        msg += ", the rest isostatic (their solved forces)"
    return FneBaseline(cmp, msg, tuple(dims), n_sampled, samples)
