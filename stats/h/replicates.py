"""Every delete-one-group replicate of the k-NN estimates from one shared neighbour search
(docs/physics.md §8).

* :func:`kl_entropy_replicates`, :func:`mean_log_upsilon_replicates` -- the full-sample estimate
  and every delete-one-group replicate from one shared neighbour search (one k + extra tree query;
  one sort per hemisphere), each replicate equal to a fresh estimate on its points.

The jackknife itself is in :mod:`stats.resampling`; :func:`stats.h.sample_h` returns the
replicates of H.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import digamma

from stats import _kernels as Kn
from stats import _validate as V
from stats.h.kl import (DEFAULT_K, DEFAULT_NORM, KLEntropy, _kl_formula, check_distinct,
                      log_unit_ball_volume, periodic_tree)
from stats.h.upsilon import DEFAULT_K1D


# ------------------------------------------------------------------------------------------------
# delete-one-group replicates from shared neighbour searches
# ------------------------------------------------------------------------------------------------

#: extra neighbours of the shared 6-D query of :func:`kl_entropy_replicates`: a replicate reads
#: its k-th neighbour outside the dropped group off a list of k + DEFAULT_EXTRA neighbours.  With
#: G equal groups a listed neighbour is in the dropped group with probability ≈ 1/G, so the list
#: falls short (more than ``extra`` of its k + extra entries dropped) for a fraction
#: P(Bin(k + extra, 1/G) > extra) of the points: ≈ 2e-4 for k = 4, extra = 4, G = 10, i.e. about
#: half a fresh query per replicate of 2600 points; those few are re-queried exactly.
DEFAULT_EXTRA = 4


@dataclass(frozen=True)
class KLReplicates:
    """Kozachenko–Leonenko entropy of a sample and of its delete-one-group replicates.

    Attributes
    ----------
    full : KLEntropy
        The estimate on all points (identical to :func:`kl_entropy`).
    labels : ndarray, shape (G,)
        Group labels, in the order of the replicate arrays.
    h, mean_log_eps : ndarray, shape (G,)
        The estimate without group ``labels[i]``: identical to :func:`kl_entropy` on those
        points (same coordinates, same metric).
    n : ndarray of int64, shape (G,)
        Points in each replicate.
    k_list : int
        Neighbours per point in the shared query (besides the point itself).
    n_fallback : int
        Replicate points, summed over replicates, whose k-th neighbour outside the dropped group
        was not in the shared list and came from a fresh query of the replicate.
    """

    full: KLEntropy
    labels: np.ndarray
    h: np.ndarray
    mean_log_eps: np.ndarray
    n: np.ndarray
    k_list: int
    n_fallback: int


def kl_entropy_replicates(points, groups, *, k=DEFAULT_K, norm=DEFAULT_NORM, periods=None,
                          extra=DEFAULT_EXTRA, workers=1) -> KLReplicates:
    """:func:`kl_entropy` of all points and of every delete-one-group replicate, from one query.

    One tree query of the k + ``extra`` nearest neighbours of every point serves all replicates:
    without group g, the k-th nearest neighbour of a point outside g is the k-th entry of its
    list that is not in g, whenever the list holds at least k such entries (every unlisted point
    is at least as far as the last listed one).  The few points whose list falls short are
    queried afresh in a tree of the replicate.  Every value is therefore the one
    :func:`kl_entropy` returns on the same points; the coordinates are *not* re-derived per
    replicate (callers that whiten should whiten once, on the full sample).

    Parameters
    ----------
    points : array_like, shape (n, d)
        Sample; no two points may coincide.
    groups : array_like, shape (n,)
        Group label of each point (e.g. packing id).
    k, norm, periods, workers
        As in :func:`kl_entropy`.
    extra : int
        Neighbours beyond k in the shared list (>= 0; larger: fewer fresh queries, a slower
        shared one).

    Returns
    -------
    KLReplicates
    """
    x = V.array("points", points, shape=(None, None))
    n, d = x.shape
    k = V.integer("k", k, minimum=1)
    extra = V.integer("extra", extra, minimum=0)
    V.choice("norm", norm, ("euclidean", "max"))
    workers = V.workers(workers)
    grp = np.asarray(groups)
    if grp.shape != (n,):
        raise V.InputError(f"groups must have shape ({n},), got {grp.shape}")
    labels, gid = np.unique(grp, return_inverse=True)
    gid = gid.astype(np.int64).reshape(-1)
    if n <= k:
        raise V.InputError(f"points must have more than k = {k} rows, got {n}")
    tree, box = periodic_tree(x, periods)
    p = 2.0 if norm == "euclidean" else np.inf
    kq = min(k + extra, n - 1)
    dist, ind = tree.query(x, k=kq + 1, p=p, workers=workers)
    check_distinct(dist)
    logv = log_unit_ball_volume(d, norm)
    mle = float(np.mean(np.log(dist[:, k])))
    full = KLEntropy(_kl_formula(n, k, logv, d, mle), n, d, k, norm, logv, mle)
    # column 0 is the point itself (distinct points: the only one at distance 0)
    nb_grp = gid[ind[:, 1:]]
    nd = dist[:, 1:]
    G_ = labels.shape[0]
    h = np.empty(G_)
    mles = np.empty(G_)
    nrep = np.empty(G_, np.int64)
    n_fb = 0
    for g in range(G_):
        keep = gid != g
        m = int(keep.sum())
        nrep[g] = m
        if m <= k:
            raise V.InputError(f"the replicate without group {labels[g]!r} has {m} points, "
                               f"need more than k = {k}")
        outside = nb_grp[keep] != g
        cum = np.cumsum(outside, axis=1)
        ok = cum[:, -1] >= k
        col = np.argmax(cum >= k, axis=1)
        eps = nd[keep][np.arange(m), col]
        if not np.all(ok):
            bad = np.flatnonzero(~ok)
            xr = x[keep]
            fd, _ = cKDTree(xr, boxsize=box).query(xr[bad], k=k + 1, p=p, workers=workers)
            eps[bad] = fd[:, k]
            n_fb += bad.size
        mles[g] = float(np.mean(np.log(eps)))
        h[g] = _kl_formula(m, k, logv, d, mles[g])
    return KLReplicates(full, labels, h, mles, nrep, kq, n_fb)


@dataclass(frozen=True)
class UpsilonReplicates:
    """E[log Υ±] of a sample of grains and of its delete-one-group replicates.

    Attributes
    ----------
    mean : float
        E[log Υ±] on everything (identical to :func:`mean_log_upsilon`).
    labels : ndarray, shape (G,)
    replicates : ndarray, shape (G,)
        E[log Υ±] without group ``labels[i]`` (its grains and its sample forces): identical to
        :func:`mean_log_upsilon` on the reduced arrays.
    """

    mean: float
    labels: np.ndarray
    replicates: np.ndarray


def mean_log_upsilon_replicates(forces, theta, groups, forward_sample, forward_groups,
                                reverse_sample, reverse_groups, *, axis="x", k=DEFAULT_K1D,
                                transform="log", labels=None) -> UpsilonReplicates:
    """:func:`mean_log_upsilon` (``contacts_in_samples=True``) of all grains and of every
    delete-one-group replicate, sorting each hemisphere sample once.

    Each replicate walks the sorted full sample stepping over the dropped group's forces
    (:func:`stats._kernels.knn1d_groups`, one pass for all replicates), which gives exactly the
    neighbour distances of a fresh estimate on the reduced sample.

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        Z = 4 grains; each contact force is a member of its hemisphere's sample.
    groups : array_like, shape (n,)
        Group of each grain.
    forward_sample, reverse_sample : array_like
        Hemisphere force samples (see :func:`mean_log_upsilon`).
    forward_groups, reverse_groups : array_like
        Group of each sample force.
    axis, k, transform
        As in :func:`mean_log_upsilon`.
    labels : array_like, optional
        The groups to drop, in order (default: the distinct labels of ``groups``).

    Returns
    -------
    UpsilonReplicates
    """
    f, t = V.grain_arrays(forces, theta)
    V.choice("axis", axis, ("x", "y"))
    V.choice("transform", transform, ("log", "none"))
    k = V.integer("k", k, minimum=1)
    g, fs, fg, rs, rg = V.hemisphere_groups(f, groups, forward_sample, forward_groups,
                                            reverse_sample, reverse_groups)
    labels = np.unique(g) if labels is None else np.asarray(labels)
    # integer codes: labels[i] -> i, anything else -> -2 (never dropped); -1 means "drop none"
    lorder = np.argsort(labels, kind="stable")
    lsorted = labels[lorder]

    def code(lab):
        if labels.size == 0:
            return np.full(lab.shape, -2, np.int64)
        pos = np.clip(np.searchsorted(lsorted, lab), 0, labels.size - 1)
        return np.where(lsorted[pos] == lab, lorder[pos], -2).astype(np.int64)

    gc_ = code(g)
    comp = np.cos(t) if axis == "x" else np.sin(t)
    fwd = comp > 0
    G_ = labels.shape[0]
    logp = np.empty((G_ + 1,) + f.shape)          # row 0: everything; row r + 1: without r
    for name, sample, sgrp, sel in (("forward_sample", fs, code(fg), fwd),
                                    ("reverse_sample", rs, code(rg), ~fwd)):
        vals = f[sel]
        if vals.size == 0:
            continue
        if transform == "log":
            V.positive(name, sample, " for transform='log'")
            V.positive("forces", vals, " for transform='log'")
            su, qu = np.log(sample), np.log(vals)
        else:
            V.nonnegative(name, sample)
            su, qu = sample, vals
        order = np.argsort(su, kind="stable")
        srt = np.ascontiguousarray(su[order])
        sg = np.ascontiguousarray(sgrp[order])
        qu = np.ascontiguousarray(qu)
        qg = np.ascontiguousarray(np.broadcast_to(gc_[:, None], f.shape)[sel])
        ins = np.ones(qu.shape[0], dtype=bool)
        # sample sizes of the full sample and of each replicate
        msz = np.concatenate([[sample.shape[0]],
                              sample.shape[0] - np.bincount(sg[sg >= 0], minlength=G_)[:G_]])
        if msz.min() - 1 < k:
            r = int(np.argmin(msz))
            without = "" if r == 0 else f" without group {labels[r - 1]!r}"
            raise V.InputError(f"{name}: sample must have more than k = {k} forces, got "
                               f"{int(msz[r])}{without}")
        dist = np.empty((G_ + 1, qu.shape[0]))
        status = np.empty((G_ + 1, qu.shape[0]), dtype=np.int8)
        Kn.knn1d_groups(srt, sg, qu, qg, k, ins, G_, dist, status)
        if np.any(status == Kn.KNN_SELF_NOT_FOUND):
            i = int(np.flatnonzero((status == Kn.KNN_SELF_NOT_FOUND).any(axis=0))[0])
            raise V.InputError(f"{name}: contact force {float(vals[i])!r} is not in the sample")
        if np.any(status == Kn.KNN_TOO_FEW):
            raise V.InputError(f"{name}: sample must have more than k = {k} forces besides the "
                               f"query")
        if np.any(dist <= 0):
            i = int(np.flatnonzero((dist <= 0).any(axis=0))[0])
            raise V.InputError(f"{name}: sample has more than k = {k} copies of the force "
                               f"{float(vals[i])!r} (zero neighbour distance); duplicated forces "
                               f"break the estimate")
        # as log_density_1d with every query in the sample: ψ(k) − ψ(m) − log(2ε) [− u]
        lp = digamma(k) - digamma(msz)[:, None] - np.log(2.0 * dist)
        if transform == "log":
            lp = lp - qu
        logp[:, sel] = lp
    logu = 0.5 * logp[0].sum(axis=1)
    reps = np.empty(G_)
    for r in range(G_):
        keep = gc_ != r
        reps[r] = float(np.mean(0.5 * logp[r + 1][keep].sum(axis=1)))
    return UpsilonReplicates(float(np.mean(logu)), labels, reps)
