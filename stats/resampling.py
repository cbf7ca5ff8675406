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
