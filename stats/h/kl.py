"""Kozachenko–Leonenko k-nearest-neighbour differential entropy in d dimensions
(docs/physics.md §8; docs/literature.md, "Entropy estimation"), on
:class:`scipy.spatial.cKDTree` with periodic coordinates through ``boxsize``.

All entropies are in nats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import digamma, gammaln

from stats import _validate as V

#: defaults chosen from the calibration (bias table in the docstring of tests/test_stats_h.py):
#: at n = 1e4 in 6-D, k = 1 has a similar bias (6-D normal −0.039 vs −0.064 nats, docs/physics.md §8
#: density −0.028 vs −0.042) but a 1.6x larger spread (sd 0.024 vs 0.015); the max norm is no
#: better than the Euclidean one (−0.066, sd 0.021).  k = 10 for the 1-D densities: bias
#: <= 0.004 nats per contact at n >= 1e4 for exponential, gamma(2) and half-normal P(f).
DEFAULT_K = 4
DEFAULT_NORM = "euclidean"


def log_unit_ball_volume(d, norm="euclidean") -> float:
    """log V_d of the unit ball of the norm in d dimensions.

    ``"euclidean"``: V_d = π^{d/2}/Γ(d/2 + 1) (π³/6 for d = 6); ``"max"``: V_d = 2^d.
    """
    d = V.integer("d", d, minimum=1)
    V.choice("norm", norm, ("euclidean", "max"))
    if norm == "max":
        return d * math.log(2.0)
    return 0.5 * d * math.log(math.pi) - float(gammaln(0.5 * d + 1.0))


# ------------------------------------------------------------------------------------------------
# Kozachenko–Leonenko
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class KLEntropy:
    """Kozachenko–Leonenko entropy estimate.

    Attributes
    ----------
    h : float
        Differential entropy (nats) in the coordinates given.
    n, d, k : int
        Points, dimensions, neighbour order.
    norm : str
        ``"euclidean"`` or ``"max"``.
    log_volume : float
        log V_d of the unit ball of the norm.
    mean_log_eps : float
        (1/n) Σ log ε_i, ε_i the distance to the k-th neighbour.
    """

    h: float
    n: int
    d: int
    k: int
    norm: str
    log_volume: float
    mean_log_eps: float


def _kl_formula(n, k, log_vd, d, mean_log_eps) -> float:
    """Kozachenko–Leonenko: h = ψ(n) − ψ(k) + log V_d + d·⟨log ε_k⟩ (docs/literature.md)."""
    return float(digamma(n) - digamma(k) + log_vd + d * mean_log_eps)


def periodic_tree(x, periods):
    """(k-d tree, boxsize) of the points x (n, d), wrapped in place into [0, period) along the
    columns with a period > 0 (``periods`` (d,) or None; 0 for a non-periodic column; boxsize
    None when no column is periodic)."""
    d = x.shape[1]
    box = None
    if periods is not None:
        per = V.array("periods", periods, shape=(d,))
        V.nonnegative("periods", per)
        if np.any(per > 0):
            box = per
            cols = per > 0
            x[:, cols] = np.mod(x[:, cols], per[cols])
            x[:, cols] = np.where(x[:, cols] >= per[cols], 0.0, x[:, cols])
    return cKDTree(x, boxsize=box), box


def check_distinct(dist):
    """Raise unless every point's nearest other point (column 1 of a self-query) is at a
    distance > 0."""
    if np.any(dist[:, 1] <= 0):
        i = int(np.flatnonzero(dist[:, 1] <= 0)[0])
        raise V.InputError(f"points must be distinct, got a duplicate of row {i} "
                           f"(zero neighbour distance; never resample with replacement for "
                           f"k-NN estimates)")


def kl_entropy(points, *, k=DEFAULT_K, norm=DEFAULT_NORM, periods=None, workers=1) -> KLEntropy:
    """Kozachenko–Leonenko k-NN differential entropy (docs/literature.md, "Entropy estimation").

    h ≈ ψ(n) − ψ(k) + log V_d + (d/n) Σ_i log ε_i, with ε_i the distance from point i to its k-th
    nearest other point in the chosen norm.

    Parameters
    ----------
    points : array_like, shape (n, d)
        Sample; no two points may coincide (duplicates make ε = 0: InputError).
    k : int
        Neighbour order, 1 <= k < n.
    norm : {"euclidean", "max"}
        Distance; V_d is π^{d/2}/Γ(d/2+1) or 2^d.
    periods : array_like, shape (d,), optional
        Period of each coordinate, 0 for a non-periodic one (scipy ``boxsize`` semantics);
        periodic coordinates are wrapped into [0, period).
    workers : int
        Threads for the tree query (-1: all cores).

    Returns
    -------
    KLEntropy
    """
    x = V.array("points", points, shape=(None, None))
    n, d = x.shape
    k = V.integer("k", k, minimum=1)
    V.choice("norm", norm, ("euclidean", "max"))
    workers = V.workers(workers)
    if n <= k:
        raise V.InputError(f"points must have more than k = {k} rows, got {n}")
    if d < 1:
        raise V.InputError("points must have at least one column")
    tree, _ = periodic_tree(x, periods)
    p = 2.0 if norm == "euclidean" else np.inf
    dist, _ = tree.query(x, k=k + 1, p=p, workers=workers)
    # column 0 is the point itself (distance 0); column 1 is 0 only for a duplicate
    check_distinct(dist)
    eps = dist[:, k]
    mean_log_eps = float(np.mean(np.log(eps)))
    logv = log_unit_ball_volume(d, norm)
    h = _kl_formula(n, k, logv, d, mean_log_eps)
    return KLEntropy(h, n, d, k, norm, logv, mean_log_eps)
