"""The delete-one-group jackknife (docs/physics.md §8): error bars from replicate groups
(packings), in one place for every package.

With G groups and θ₍ᵢ₎ the statistic without group i, the standard error is
sqrt((G−1)/G Σᵢ (θ₍ᵢ₎ − θ̄)²) (:func:`jackknife_se`) and the covariance of p statistics
(G−1)/G Σᵢ (θ₍ᵢ₎ − θ̄)(θ₍ᵢ₎ − θ̄)ᵀ (:func:`jackknife_cov`); :func:`jackknife` evaluates a
statistic on every replicate.  Never bootstrap with replacement: duplicated points give zero
neighbour distances and break every nearest-neighbour estimator of :mod:`stats`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stats import _validate as V


def jackknife_se(values) -> float:
    """Delete-one-group jackknife standard error sqrt((G−1)/G Σ (θ₍ᵢ₎ − θ̄)²).

    Parameters
    ----------
    values : array_like, shape (G,)
        The replicates θ₍ᵢ₎ (the statistic without group i).
    """
    v = np.asarray(values, dtype=float)
    g = v.shape[0]
    return math.sqrt((g - 1) / g * float(np.sum((v - v.mean()) ** 2)))


def jackknife_cov(values) -> np.ndarray:
    """Delete-one-group jackknife covariance (G−1)/G Σᵢ (θ₍ᵢ₎ − θ̄)(θ₍ᵢ₎ − θ̄)ᵀ.

    Parameters
    ----------
    values : ndarray, shape (p, G)
        Replicates of p statistics, one column per dropped group.

    Returns
    -------
    ndarray, shape (p, p)
    """
    g = values.shape[1]
    c = values - values.mean(axis=1, keepdims=True)
    return (g - 1) / g * (c @ c.T)


@dataclass(frozen=True)
class Jackknife:
    """Delete-one-group jackknife of a statistic.

    Attributes
    ----------
    estimate : float
        The statistic on all groups.
    se : float
        Jackknife standard error sqrt((G−1)/G Σ (θ₍ᵢ₎ − θ̄)²).
    bias_corrected : float
        G θ − (G−1) θ̄ (first-order bias correction; note the k-NN bias does not scale like 1/n,
        so prefer ``estimate`` with the bias table of the estimator).
    replicates : ndarray, shape (G,)
        θ₍ᵢ₎, the statistic without group i.
    groups : ndarray, shape (G,)
        The group labels, in the order of ``replicates``.
    """

    estimate: float
    se: float
    bias_corrected: float
    replicates: np.ndarray
    groups: np.ndarray

    @property
    def n_groups(self) -> int:
        return int(self.groups.shape[0])



def jackknife(statistic: Callable, groups) -> Jackknife:
    """Delete-one-group jackknife: error bars from independent replicates (packings).

    Parameters
    ----------
    statistic : callable
        ``statistic(drop)`` returns the statistic (float) computed without group ``drop``, and
        on everything for ``drop=None``.
    groups : array_like, shape (G,)
        The distinct group labels (G >= 2), e.g. ``numpy.unique(packing_id)``.

    Returns
    -------
    Jackknife
    """
    V.callable_arg("statistic", statistic)
    labels = np.unique(np.asarray(groups))
    gcount = labels.shape[0]
    if gcount < 2:
        raise V.InputError(f"groups must hold at least 2 distinct labels, got {gcount}")
    full = float(statistic(None))
    reps = np.array([float(statistic(g)) for g in labels])
    if not (np.isfinite(full) and np.all(np.isfinite(reps))):
        raise V.InputError("statistic returned a non-finite value")
    mean = reps.mean()
    return Jackknife(full, jackknife_se(reps), gcount * full - (gcount - 1) * mean, reps, labels)


# ------------------------------------------------------------------------------------------------
# split halves: the delete-half jackknife (docs/physics.md §10)
# ------------------------------------------------------------------------------------------------

def sidak(p_min, m) -> float:
    """The Šidák-corrected smallest of m independent p-values: 1 − (1 − p_min)^m, computed as
    −expm1(m log1p(−p_min)) so that a tiny p_min keeps its digits (m p_min to first order)."""
    p_min = float(p_min)
    if p_min >= 1.0:
        return 1.0
    return float(-np.expm1(int(m) * np.log1p(-p_min)))


def n_half_splits(n_units) -> int:
    """Number of distinct splits of ``n_units`` into two unordered halves of ⌊n/2⌋ units each
    (odd n: one unit left out): C(n, n/2)/2, or n C(n − 1, (n − 1)/2)/2 for odd n."""
    n = V.integer("n_units", n_units, minimum=2)
    if n % 2:
        return n * math.comb(n - 1, (n - 1) // 2) // 2
    return math.comb(n, n // 2) // 2


def half_splits(n_units, n_splits, *, seed=0) -> np.ndarray:
    """Distinct random splits of ``n_units`` units (packings) into two halves of equal size.

    Each split puts h = ⌊n/2⌋ units in half A and h in half B (with odd n the unit left out
    is drawn too).  A split and its mirror (A and B swapped) count as one; no split is drawn
    twice, and when ``n_splits`` is at least :func:`n_half_splits` every split is returned.

    Parameters
    ----------
    n_units : int
        Units to split (>= 4, so that each half holds at least 2).
    n_splits : int
        Splits wanted (>= 1).
    seed : int
        Seed of the draw.

    Returns
    -------
    ndarray of int8, shape (R, n_units)
        +1 for the units of half A, −1 for half B, 0 for the unit left out; R =
        min(n_splits, n_half_splits(n_units)).

    Raises
    ------
    InputError
        ``n_units`` < 4 or ``n_splits`` < 1.
    """
    import itertools

    n = V.integer("n_units", n_units, minimum=4)
    want = V.integer("n_splits", n_splits, minimum=1)
    seed = V.integer("seed", seed, minimum=0)
    h = n // 2
    total = n_half_splits(n)
    rng = np.random.default_rng([0x5A17, seed])
    if want >= total:
        out = []
        for left in (range(n) if n % 2 else [None]):
            units = [u for u in range(n) if u != left]
            first = units[0]
            for rest in itertools.combinations(units[1:], h - 1):  # half A holds ``first``
                s = -np.ones(n, np.int8)
                s[[first, *rest]] = 1
                if left is not None:
                    s[left] = 0
                out.append(s)
        return np.array(out, dtype=np.int8)
    seen, out = set(), []
    while len(out) < want:
        perm = rng.permutation(n)
        s = np.zeros(n, np.int8)
        s[perm[:h]] = 1
        s[perm[h:2 * h]] = -1
        if s[np.flatnonzero(s)[0]] < 0:  # the mirror image: half A holds the first unit used
            s = -s
        key = s.tobytes()
        if key not in seen:
            seen.add(key)
            out.append(s)
    return np.array(out, dtype=np.int8)


def split_variance_dof(n_units, n_splits) -> float:
    """Degrees of freedom of the split-half variance of a statistic averaged over ``n_splits``
    distinct splits of ``n_units`` units.

    For a statistic linear in iid units of normal law, v = (2h/n) (1/R) Σ_r (S_A,r − S_B,r)²/4
    (h = ⌊n/2⌋ units a half) is unbiased for its variance, and averaged over all splits it is
    the sample variance, on n − 1 degrees of freedom.  Over R distinct splits drawn from the
    N_s of :func:`n_half_splits` (without replacement) its variance adds the spread between
    splits, each one a χ²₁ term:

        1/ν = 1/(n − 1) + (1 − 1/(n − 1)) (N_s − R) / (R (N_s − 1)),

    matched to a scaled χ²_ν (2 E[v]² / var v).  ν = n − 1 with every split, 1 with one.

    Parameters
    ----------
    n_units : int
        Units split (>= 4).
    n_splits : int
        Distinct splits averaged (1 <= R <= N_s).

    Returns
    -------
    float
        ν.
    """
    n = V.integer("n_units", n_units, minimum=4)
    total = n_half_splits(n)
    r = V.integer("n_splits", n_splits, minimum=1, maximum=total)
    spread = (total - r) / (r * (total - 1)) if total > 1 else 0.0
    return 1.0 / (1.0 / (n - 1) + (1.0 - 1.0 / (n - 1)) * spread)
