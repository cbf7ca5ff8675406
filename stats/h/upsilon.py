"""1-D force densities and the stosszahlansatz factor Υ± of a layer (paper Eq. pmAMC;
docs/physics.md §7-§8).

* :func:`log_density_1d` -- log P(f) at given forces from a sample of forces (1-D k-NN on log f).
* :func:`mean_log_upsilon` -- E[log Υ±] of Z = 4 grains from the hemisphere samples of P′ and P.
* :func:`z4_hemisphere_samples` -- those samples built from the Z = 4 grains themselves (the
  population of ρ), the choice that matches the theory's P(f) (docs/physics.md §8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import digamma

from stats import _kernels as Kn
from stats import _validate as V

#: neighbour order of the 1-D densities (calibration in tests/test_stats_h.py): bias <= 0.004 nats
#: per contact at n >= 1e4 for exponential, gamma(2) and half-normal P(f)
DEFAULT_K1D = 10


@dataclass(frozen=True)
class LogDensity1D:
    """log P(f) at query forces from a sample of forces (1-D k-NN, unbiased in the mean).

    Attributes
    ----------
    log_p : ndarray, shape (q,)
        Estimated log density at each query (log of 1/force units).
    n, k : int
        Sample size and neighbour order.
    transform : str
        ``"log"`` (k-NN on u = log f, log P(f) = log p_u(u) − u) or ``"none"``.
    """

    log_p: np.ndarray
    n: int
    k: int
    transform: str


def log_density_1d(sample, at=None, *, in_sample=None, k=DEFAULT_K1D,
                   transform="log") -> LogDensity1D:
    """log P(f) at the forces ``at`` from the sample of forces ``sample``.

    For a query x independent of the m sample points, the sample mass within the k-th neighbour
    distance ε has E[log mass] = ψ(k) − ψ(m + 1), so log p̂(x) = ψ(k) − ψ(m + 1) − log(2ε) is
    unbiased in the mean over queries in the limit of a locally flat density (the 1-D
    Kozachenko–Leonenko correction).  A query that is itself a sample point (``in_sample``) is
    left out of its own neighbourhood: ψ(k) − ψ(m) − log(2ε).  With ``transform="log"`` the
    neighbours are found in u = log f, where the hard wall f = 0 becomes an exponential tail (and
    a weak-force power law P ~ f^θ a smooth exponential one), and
    log P(f) = log p_u(log f) − log f (exact Jacobian).

    Why k-NN rather than a kernel density estimate: H needs only the *mean* of log P over the
    grains' contacts.  The ψ-corrected k-NN log density is unbiased in that mean up to the
    curvature of P over the k-neighbour interval, O((k/m)²) (measured <= 0.004 nats at m = 1e4,
    k = 10), while a plug-in KDE carries an O(h²) smoothing bias (≈ −h²/2 ≈ −0.016 nats per
    contact for an exponential P(f) with Silverman's bandwidth at m = 1e4) and needs a bandwidth
    choice; leave-one-out is exact and cheap in 1-D (sorted sample, O(log m + k) per query).

    Parameters
    ----------
    sample : array_like, shape (m,)
        Force sample (force units); > 0 for ``transform="log"``, >= 0 otherwise.
    at : array_like, shape (q,), optional
        Query forces; default: the sample itself, each left out of its own estimate.
    in_sample : bool or array_like of bool, shape (q,), optional
        Which queries are members of ``sample`` (each excludes one equal sample value); default
        True when ``at`` is None, else False.
    k : int
        Neighbour order.
    transform : {"log", "none"}

    Returns
    -------
    LogDensity1D
    """
    V.choice("transform", transform, ("log", "none"))
    s = V.array("sample", sample, shape=(None,))
    if at is None:
        q = s.copy()
        ins = np.ones(q.shape[0], dtype=bool) if in_sample is None else in_sample
    else:
        q = V.array("at", at, shape=(None,))
        ins = False if in_sample is None else in_sample
    if isinstance(ins, (bool, np.bool_)):
        ins = np.full(q.shape[0], bool(ins))
    ins = V.mask("in_sample", ins, q.shape[0])
    k = V.integer("k", k, minimum=1)
    if transform == "log":
        V.positive("sample", s, " for transform='log'")
        V.positive("at", q, " for transform='log'")
        su, qu = np.log(s), np.log(q)
    else:
        V.nonnegative("sample", s)
        V.nonnegative("at", q)
        su, qu = s, q
    m = s.shape[0]
    if m - 1 < k:
        raise V.InputError(f"sample must have more than k = {k} forces, got {m}")
    srt = np.ascontiguousarray(np.sort(su))
    dist = np.empty(q.shape[0])
    status = np.empty(q.shape[0], dtype=np.int8)
    Kn.knn1d(srt, np.ascontiguousarray(qu), k, np.ascontiguousarray(ins), dist, status)
    if np.any(status == Kn.KNN_SELF_NOT_FOUND):
        i = int(np.flatnonzero(status == Kn.KNN_SELF_NOT_FOUND)[0])
        raise V.InputError(f"at[{i}] = {float(q[i])!r} is marked in_sample but is not in sample")
    if np.any(status == Kn.KNN_TOO_FEW):
        raise V.InputError(f"sample must have more than k = {k} forces besides the query")
    if np.any(dist <= 0):
        i = int(np.flatnonzero(dist <= 0)[0])
        raise V.InputError(f"sample has more than k = {k} copies of the force {float(q[i])!r} "
                           f"(zero neighbour distance); duplicated forces break the estimate")
    base = np.where(ins, digamma(m), digamma(m + 1))
    log_p = digamma(k) - base - np.log(2.0 * dist)
    if transform == "log":
        log_p = log_p - qu
    return LogDensity1D(log_p, m, k, transform)


@dataclass(frozen=True)
class Upsilon:
    """E[log Υ±] of a sample of Z = 4 grains (paper Eq. pmAMC).

    Attributes
    ----------
    mean : float
        E[log Υ±] over the grains (log of 1/force² units).
    log_upsilon : ndarray, shape (n,)
        log Υ± of each grain: ½ Σ_{η+} log P′(f_η) + ½ Σ_{η−} log P(f_η).
    forward : ndarray of bool, shape (n, 4)
        Which contacts are in the forward hemisphere (n_axis > 0).
    n_forward_sample, n_reverse_sample : int
        Sizes of the samples of P′ and P.
    """

    mean: float
    log_upsilon: np.ndarray
    forward: np.ndarray
    n_forward_sample: int
    n_reverse_sample: int


def _in_sample_flags(values, sample, how):
    """Per query: is it a member of the sample (True / False / "auto": an equal value exists)."""
    if isinstance(how, str):
        if sample.size == 0:
            return np.zeros(values.shape[0], dtype=bool)
        srt = np.sort(sample)
        pos = np.clip(np.searchsorted(srt, values), 0, srt.size - 1)
        return srt[pos] == values
    return np.full(values.shape[0], bool(how))


def mean_log_upsilon(forces, theta, forward_sample, reverse_sample, *, axis="x",
                     contacts_in_samples=True, k=DEFAULT_K1D, transform="log") -> Upsilon:
    """E[log Υ±] with Υ± = Π_{η+} √P′(f_η) Π_{η−} √P(f_η) (paper Eq. pmAMC; docs/physics.md §8).

    η+ are the contacts whose normal points along +axis (n_x > 0 for translation along +x;
    n_x <= 0 is η−), P′ the force distribution of the forward hemisphere of the layer, P that of
    the reverse one, each estimated by :func:`log_density_1d` at the grains' own forces.

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        Forces (> 0 for ``transform="log"``) and contact angles of the Z = 4 grains.
    forward_sample, reverse_sample : array_like, shape (m₊,), (m₋,)
        Forces of the layer's forward- and reverse-hemisphere contacts (all grains of the layer).
    axis : {"x", "y"}
        Translation direction.
    contacts_in_samples : bool or "auto"
        True: every grain contact is a member of its hemisphere's sample and is left out of its own
        density estimate (an InputError if its value is not found); False: the samples are
        independent of the grains; "auto": leave out where an equal value is found.
    k, transform
        As in :func:`log_density_1d`.

    Returns
    -------
    Upsilon
    """
    f, t = V.grain_arrays(forces, theta)
    V.choice("axis", axis, ("x", "y"))
    if not (contacts_in_samples == "auto" or isinstance(contacts_in_samples, (bool, np.bool_))):
        raise V.InputError(f"contacts_in_samples must be True, False or 'auto', got "
                           f"{contacts_in_samples!r}")
    fs = V.array("forward_sample", forward_sample, shape=(None,))
    rs = V.array("reverse_sample", reverse_sample, shape=(None,))
    comp = np.cos(t) if axis == "x" else np.sin(t)
    fwd = comp > 0
    logp = np.empty_like(f)
    for name, sample, sel in (("forward_sample", fs, fwd), ("reverse_sample", rs, ~fwd)):
        vals = f[sel]
        if vals.size == 0:
            continue
        flags = _in_sample_flags(vals, sample, contacts_in_samples)
        try:
            est = log_density_1d(sample, vals, in_sample=flags, k=k, transform=transform)
        except V.InputError as exc:
            raise V.InputError(f"{name}: {exc}") from None
        logp[sel] = est.log_p
    logu = 0.5 * logp.sum(axis=1)
    return Upsilon(float(np.mean(logu)), logu, fwd, fs.shape[0], rs.shape[0])


def z4_hemisphere_samples(forces, theta, *, axis="x"):
    """The forward and reverse hemisphere samples of a set of Z = 4 grains themselves.

    Every contact end of the grains goes to the forward sample (P′) when its normal points along
    +axis (cos θ > 0 for ``"x"``, sin θ > 0 for ``"y"``) and to the reverse one (P) otherwise --
    the split :func:`mean_log_upsilon` applies, so with ``contacts_in_samples=True`` each grain
    finds each of its forces in its own hemisphere's sample.  Both samples are flat arrays in
    the row-major order of ``forces``.

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        Forces (force units) and contact angles (radians) of the grains.
    axis : {"x", "y"}

    Returns
    -------
    forward, reverse : ndarray, shape (m₊,), (m₋,)
        m₊ + m₋ = 4 n.
    forward_mask : ndarray of bool, shape (n, 4)
        Which entries of ``forces`` are in ``forward``.
    """
    f, t = V.grain_arrays(forces, theta)
    V.choice("axis", axis, ("x", "y"))
    comp = np.cos(t) if axis == "x" else np.sin(t)
    fwd = comp > 0
    return f[fwd], f[~fwd], fwd
