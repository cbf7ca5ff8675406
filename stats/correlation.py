"""The force–force correlation of two contacts of one grain against their angular separation,
pooled over networks by a streaming accumulator (docs/physics.md §6; the contact-end
conventions of :mod:`stats.network_stats`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stats import _validate as V
from stats.angles import TWO_PI
from stats.network_stats import (_end_rows, bulk_arg, bulk_mask, contact_ends, forces_arg,
                                 network_arg)


@dataclass(frozen=True)
class ForceAngleCorrelation:
    """Correlation of the forces of two contacts of one grain against their angular separation
    (Silbert, Grest, Landry, PRE 66, 061303, 2002; docs/literature.md).

    C(Δ) = (⟨f_a f_b⟩_Δ − ⟨f⟩²) / (⟨f²⟩ − ⟨f⟩²) over the unordered pairs {a, b} of contact ends
    of one grain with separation Δ ∈ [0, π] in the bin, ⟨f⟩ and ⟨f²⟩ the moments of all ends of
    the selected grains (pooled over networks).  C < 0: anticorrelated.

    Attributes
    ----------
    edges : ndarray, shape (bins + 1,)
        Separation bin edges on [0, π] (radians).
    centres : ndarray, shape (bins,)
    correlation : ndarray, shape (bins,)
        C per bin (0 where a bin has no pair: see ``pairs``).
    error : ndarray, shape (bins,)
        Standard error of C, clustered by grain (the pairs of one grain are not independent):
        se² = Σ_g (S_g − n_g C̄)² / (Σ_g n_g)² with S_g, n_g the sum and count of the normalised
        products of grain g in the bin (0 for bins with fewer than 2 grains).
    pairs : ndarray of int64, shape (bins,)
    n_grains : int
    mean, second_moment : float
        ⟨f⟩ and ⟨f²⟩ of the ends (force units).
    """

    edges: np.ndarray
    centres: np.ndarray
    correlation: np.ndarray
    error: np.ndarray
    pairs: np.ndarray
    n_grains: int
    mean: float
    second_moment: float


class CorrelationAccumulator:
    """Streaming sums for :func:`force_angle_correlation` (memory flat in the number of
    networks): per separation bin the pair count, Σ f_a f_b, and the per-grain sums needed for
    the grain-clustered error, which depends only on the bin mean of the raw products
    (S_g − n_g C̄ = (P_g − n_g P̄)/var)."""

    def __init__(self, edges, *, z=None, bulk=None):
        edges = V.array("edges", edges, shape=(None,))
        if edges.size < 2 or not np.all(np.diff(edges) > 0) or edges[0] < 0 or edges[-1] > math.pi:
            raise V.InputError(f"edges must be at least 2 increasing bin edges within [0, π], got "
                               f"{edges.tolist()}")
        self.edges = edges
        self.z = None if z is None else V.integer("z", z, minimum=1)
        self.bulk = bulk_arg(bulk)
        nb = edges.size - 1
        self.pairs = np.zeros(nb)
        self.p_sum = np.zeros(nb)        # Σ_g P_g
        self.p2_sum = np.zeros(nb)       # Σ_g P_g²
        self.np_sum = np.zeros(nb)       # Σ_g n_g P_g
        self.n2_sum = np.zeros(nb)       # Σ_g n_g²
        self.grains_in_bin = np.zeros(nb)
        self.s1 = self.s2 = 0.0
        self.count = 0
        self.n_grains = 0

    def add(self, network, forces):
        net = network_arg(network)
        f = forces_arg(net, forces)
        ends = contact_ends(net)
        zz_all = np.asarray(net.z)
        sel = ~np.asarray(net.rattler) & bulk_mask(net, self.bulk)
        if self.z is not None:
            sel &= zz_all == self.z
        grains = np.flatnonzero(sel)
        self.n_grains += grains.size
        fe = f[ends.contact]
        edges = self.edges
        nb = edges.size - 1
        for zz in np.unique(zz_all[grains]):
            if zz < 1:
                continue
            gz = grains[zz_all[grains] == zz]
            rows = _end_rows(ends, gz, int(zz))
            ff = fe[rows]
            self.s1 += float(ff.sum())
            self.s2 += float((ff * ff).sum())
            self.count += ff.size
            if zz < 2:
                continue
            a, b = np.triu_indices(int(zz), 1)
            th = ends.theta[rows]
            d = np.abs(th[:, a] - th[:, b])
            d = np.minimum(d, TWO_PI - d).ravel()
            prod = (ff[:, a] * ff[:, b]).ravel()
            gid = np.repeat(np.arange(gz.size), a.size)
            inside = (d >= edges[0]) & (d <= edges[-1])
            k = np.clip(np.searchsorted(edges, d[inside], side="right") - 1, 0, nb - 1)
            prod, gid = prod[inside], gid[inside]
            self.pairs += np.bincount(k, minlength=nb)
            key = k.astype(np.int64) * gz.size + gid
            uk, inv = np.unique(key, return_inverse=True)
            P_g = np.bincount(inv, weights=prod)
            n_g = np.bincount(inv).astype(float)
            kb = uk // gz.size
            self.p_sum += np.bincount(kb, weights=P_g, minlength=nb)
            self.p2_sum += np.bincount(kb, weights=P_g * P_g, minlength=nb)
            self.np_sum += np.bincount(kb, weights=n_g * P_g, minlength=nb)
            self.n2_sum += np.bincount(kb, weights=n_g * n_g, minlength=nb)
            self.grains_in_bin += np.bincount(kb, minlength=nb)

    def result(self) -> "ForceAngleCorrelation":
        if self.count == 0 or not self.pairs.sum() > 0:
            raise V.InputError("no grain with two or more contacts selected (check z and bulk)")
        mean = self.s1 / self.count
        m2 = self.s2 / self.count
        var = m2 - mean * mean
        if not var > 0:
            raise V.InputError("the selected forces are all equal: no correlation to estimate")
        nb = self.edges.size - 1
        have = self.pairs > 0
        pbar = np.divide(self.p_sum, self.pairs, out=np.zeros(nb), where=have)
        corr = np.where(have, (pbar - mean * mean) / var, 0.0)
        ss = self.p2_sum - 2.0 * pbar * self.np_sum + pbar * pbar * self.n2_sum
        ng = self.grains_in_bin
        ok = have & (ng >= 2)
        err = np.zeros(nb)
        err[ok] = (np.sqrt(np.maximum(ss[ok], 0.0) * ng[ok] / (ng[ok] - 1.0))
                   / (self.pairs[ok] * var))
        return ForceAngleCorrelation(self.edges, 0.5 * (self.edges[:-1] + self.edges[1:]), corr,
                                     err, self.pairs.astype(np.int64), int(self.n_grains),
                                     float(mean), float(m2))


def _corr_edges(bins):
    if isinstance(bins, (int, np.integer)) and not isinstance(bins, bool):
        nb = V.integer("bins", bins, minimum=1)
        return np.linspace(0.0, math.pi, nb + 1)
    edges = V.array("bins", bins, shape=(None,))
    if edges.size < 2 or not np.all(np.diff(edges) > 0) or edges[0] < 0 or edges[-1] > math.pi:
        raise V.InputError(f"bins must be increasing edges within [0, π], got {edges.tolist()}")
    return edges


def force_angle_correlation(network, forces=None, *, bins=12, z=None, bulk=None,
                            networks=None) -> ForceAngleCorrelation:
    """Force–force correlation of two contacts of one grain against their angular separation.

    Parameters
    ----------
    network : forces.ContactNetwork, or None with ``networks``
    forces : ForceSolution or array_like
    bins : int or array_like
        Number of equal bins on [0, π], or edges within [0, π].
    z : int, optional
        Only grains with this many contacts (e.g. 4); default all backbone disks.
    bulk : float, optional
        Only disks more than ``bulk`` small diameters from every wall.
    networks : iterable of (network, forces), optional
        Pool several packings instead, consumed one at a time (memory flat).  Pool forces in a
        common unit (e.g. divide each packing's by its mean).

    Returns
    -------
    ForceAngleCorrelation
        Bins without pairs have correlation 0 and error 0: check ``pairs``.
    """
    edges = _corr_edges(bins)
    if z is not None:
        z = V.integer("z", z, minimum=1)
    acc = CorrelationAccumulator(edges, z=z, bulk=bulk_arg(bulk))
    for net, fr in ([(network, forces)] if networks is None else networks):
        acc.add(net, fr)
    return acc.result()
