"""H of one sample of Z = 4 grains, estimated exactly as :func:`stats.layer_entropy` estimates a
layer (paper Eq. Hdef; docs/physics.md §8).

:func:`sample_h` is the one estimator both sides of the theory-against-packings comparison call:
:func:`stats.layer_entropy` applies it to each pooled layer, and :func:`entropy.theory_entropy`
applies it to samples of the same size drawn from the recursion's ρ(g).  Its steps:

1. a seeded random cyclic relabelling to the labelled-first-contact convention
   (:func:`stats.grains.labelled_first_contact`);
2. the 6-D grain coordinates (:func:`stats.h.grain_coordinates`, ``coords``, ``gap_min``) and the
   Kozachenko–Leonenko estimate of E[log ρ] = −h with the exact Jacobian, whitened on the sample;
3. E[log Υ±] from the 1-D k-NN densities of the forward (P′) and reverse (P) hemisphere samples at
   the grains' own forces, each left out of its own estimate.

The hemisphere samples (``upsilon_population``):

``"z4"``
    the contact forces of the same Z = 4 grains as ρ, split by the sign of n_axis
    (:func:`stats.h.upsilon.z4_hemisphere_samples`).  Then H is a functional of one population,
    the grains of ρ, and P, P′ are the hemisphere marginals of that ρ -- what the recursion's
    P(f) = ∫ ρ δ(f − f(g)) is (paper Eq. colleq).  This is the only population a sample drawn
    from the theory has.
``"all"`` (samples given)
    any other samples, e.g. all contact ends of the grains a line cuts (every Z).

With ``groups`` the delete-one-group replicates come from shared neighbour searches
(:mod:`stats.h.replicates`), each equal to a fresh estimate on its points in the full sample's
whitened metric.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stats import _validate as V
from stats import grains as G
import stats.h.grainspace as GS
import stats.h.replicates as R
import stats.h.upsilon as U
from stats.h.kl import DEFAULT_K, DEFAULT_NORM, kl_entropy

UPSILON_POPULATIONS = ("z4", "all")
REPLICATE_MODES = ("shared", "refit")


@dataclass(frozen=True)
class SampleH:
    """H = E[log ρ] − E[log Υ±] of one sample of Z = 4 grains (:func:`sample_h`).

    Attributes
    ----------
    H : float
        nats (labelled-first-contact convention, flat measure of docs/physics.md §6).
    e_log_rho, e_log_upsilon : float
        The two terms.
    n : int
        Grains.
    n_forward, n_reverse : int
        Sizes of the hemisphere samples.
    replicates : ndarray, shape (G, 2) or None
        (E[log ρ], E[log Υ±]) without group g, g = 0..G−1 (None without groups).
    n_fallback : int
        Replicate points re-queried afresh (``"shared"``; see
        :func:`stats.h.replicates.kl_entropy_replicates`).
    upsilon_population : str
        ``"z4"`` or ``"all"``.
    """

    H: float
    e_log_rho: float
    e_log_upsilon: float
    n: int
    n_forward: int
    n_reverse: int
    replicates: np.ndarray | None
    n_fallback: int
    upsilon_population: str

    @property
    def H_replicates(self) -> np.ndarray | None:
        """(G,) H without group g, or None."""
        if self.replicates is None:
            return None
        return self.replicates[:, 0] - self.replicates[:, 1]


def sample_h(forces, theta, *, forward_sample=None, reverse_sample=None, groups=None,
             forward_groups=None, reverse_groups=None, n_groups=None, axis="x", coords="cone",
             gap_min=0.0, k=DEFAULT_K, k1d=U.DEFAULT_K1D, seed=0, workers=1,
             replicates="shared") -> SampleH:
    """H of a sample of Z = 4 grains by the per-layer estimator (module docstring).

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        Forces (> 0; any unit -- H is scale invariant, the layers use units of the mean
        backbone force) and contact angles (radians, any order) of the grains.
    forward_sample, reverse_sample : array_like, optional
        Hemisphere samples of P′ and P that contain every grain's own forces (``"all"``).  Both
        omitted: built from the grains themselves (``"z4"``, after the relabelling).
    groups : array_like of int, shape (n,), optional
        Replicate group of each grain, integers in [0, ``n_groups``); with it the delete-one-group
        replicates are returned.
    forward_groups, reverse_groups : array_like of int, optional
        Groups of the given sample forces (required with samples and groups).
    n_groups : int, optional
        G (default: max(groups) + 1).
    axis : {"x", "y"}
        Translation axis (hemispheres: sign of n_axis).
    coords, gap_min, k, k1d
        Estimator settings (:func:`stats.h.grain_coordinates`, :func:`stats.h.kl_entropy`,
        :func:`stats.h.log_density_1d`).
    seed : int
        Seed of the labelled-first-contact relabelling.
    workers : int
        Threads of the tree queries.
    replicates : {"shared", "refit"}
        How replicates are estimated (see :func:`stats.layer_entropy`).

    Returns
    -------
    SampleH
    """
    f4, t4 = V.grain_arrays(forces, theta)
    V.choice("axis", axis, ("x", "y"))
    V.choice("coords", coords, ("cone", "loads", "plain"))
    V.choice("replicates", replicates, REPLICATE_MODES)
    k = V.integer("k", k, minimum=1)
    k1d = V.integer("k1d", k1d, minimum=1)
    if (forward_sample is None) != (reverse_sample is None):
        raise V.InputError("give both forward_sample and reverse_sample, or neither (then the "
                           "grains' own forces are the samples)")
    population = "z4" if forward_sample is None else "all"
    n = f4.shape[0]
    grp = None
    if groups is not None:
        grp = np.asarray(groups)
        if grp.shape != (n,) or not np.issubdtype(grp.dtype, np.integer) or (n and grp.min() < 0):
            raise V.InputError(f"groups must be non-negative integers of shape ({n},), got "
                               f"shape {grp.shape} dtype {grp.dtype}")
        n_groups = int(grp.max()) + 1 if n_groups is None else V.integer("n_groups", n_groups,
                                                                            minimum=2)
        if n and grp.max() >= n_groups:
            raise V.InputError(f"groups must be < n_groups = {n_groups}, got {int(grp.max())}")
    lab = G.labelled_first_contact(G.grain_states(f4, t4), seed=seed)
    if population == "z4":
        fs, rs, fwd = U.z4_hemisphere_samples(lab.forces, lab.theta, axis=axis)
        if grp is not None:
            gb = np.broadcast_to(grp[:, None], fwd.shape)
            fg, rg = gb[fwd], gb[~fwd]
    else:
        fs = V.array("forward_sample", forward_sample, shape=(None,))
        rs = V.array("reverse_sample", reverse_sample, shape=(None,))
        if grp is not None:
            if forward_groups is None or reverse_groups is None:
                raise V.InputError("forward_groups and reverse_groups are needed with samples "
                                   "and groups")
            fg, rg = np.asarray(forward_groups), np.asarray(reverse_groups)
            for name, lb, arr in (("forward_groups", fg, fs), ("reverse_groups", rg, rs)):
                if lb.shape != arr.shape:
                    raise V.InputError(f"{name} must have shape {arr.shape}, got {lb.shape}")
    gc = GS.grain_coordinates(lab.forces, lab.theta, coords=coords, gap_min=gap_min,
                              labelled=True)
    if grp is None:
        full = _terms(gc, lab, fs, rs, None, None, None, None, axis, k, k1d, workers)
        reps, nfb = None, 0
    elif replicates == "refit":
        full = _terms(gc, lab, fs, rs, None, None, None, None, axis, k, k1d, workers)
        reps = np.array([_terms(gc, lab, fs, rs, grp, fg, rg, d, axis, k, k1d, workers)
                         for d in range(n_groups)])
        nfb = 0
    else:
        full, reps, nfb = _shared_terms(gc, lab, grp, fs, rs, fg, rg, n_groups, axis, k, k1d,
                                        workers)
    return SampleH(full[0] - full[1], full[0], full[1], n, int(fs.size), int(rs.size), reps,
                   int(nfb), population)


def split_h(forces, theta, sides, *, forward_sample=None, reverse_sample=None,
            forward_sides=None, reverse_sides=None, axis="x", coords="cone", gap_min=0.0,
            k=DEFAULT_K, k1d=U.DEFAULT_K1D, seed=0, workers=1, replicates="shared") -> np.ndarray:
    """H of both halves of every split of a sample, by the estimator of :func:`sample_h`.

    The halves of a split are disjoint sets of packings (:func:`stats.resampling.half_splits`);
    each half's H is a fresh estimate on its own grains, at its own size, so that two halves of
    one size carry the same n-dependent bias of the k-NN estimate and it cancels in their
    difference (docs/physics.md §10).  The relabelling is drawn once, with ``seed``, as
    :func:`sample_h` draws it for the full sample.

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        The sample's grains (as in :func:`sample_h`).
    sides : array_like of int, shape (R, n)
        For each split, +1 for the grains of half A, −1 for half B, 0 for grains in neither.
    forward_sample, reverse_sample : array_like, optional
        Given hemisphere samples (``"all"`` population), with ``forward_sides``,
        ``reverse_sides`` of shapes (R, m₊), (R, m₋): the half of every entry.  Omitted: the
        grains' own forces (``"z4"``).
    axis, coords, gap_min, k, k1d, seed, workers
        As in :func:`sample_h`.
    replicates : {"shared", "refit"}
        ``"shared"`` (default): the coordinates are whitened once, on the full sample, and each
        half is estimated in that fixed metric (as the jackknife replicates are); ``"refit"``:
        each half is whitened on its own grains (exactly :func:`sample_h` on the half).

    Returns
    -------
    ndarray, shape (R, 2)
        H (nats) of half A and of half B of every split.

    Raises
    ------
    InputError
        Bad arrays, ``sides`` of the wrong shape or values, or a half with max(k, 6) grains or
        fewer.
    """
    f4, t4 = V.grain_arrays(forces, theta)
    V.choice("axis", axis, ("x", "y"))
    V.choice("coords", coords, ("cone", "loads", "plain"))
    V.choice("replicates", replicates, REPLICATE_MODES)
    k = V.integer("k", k, minimum=1)
    k1d = V.integer("k1d", k1d, minimum=1)
    n = f4.shape[0]
    sd = _sides("sides", sides, n)
    if (forward_sample is None) != (reverse_sample is None):
        raise V.InputError("give both forward_sample and reverse_sample, or neither (then the "
                           "grains' own forces are the samples)")
    lab = G.labelled_first_contact(G.grain_states(f4, t4), seed=seed)
    if forward_sample is None:
        fs, rs, fwd = U.z4_hemisphere_samples(lab.forces, lab.theta, axis=axis)
        sb = np.broadcast_to(sd[:, :, None], (sd.shape[0], n, 4))
        sf, sr = sb[:, fwd], sb[:, ~fwd]
    else:
        fs = V.array("forward_sample", forward_sample, shape=(None,))
        rs = V.array("reverse_sample", reverse_sample, shape=(None,))
        if forward_sides is None or reverse_sides is None:
            raise V.InputError("forward_sides and reverse_sides are needed with samples")
        sf = _sides("forward_sides", forward_sides, fs.size, sd.shape[0])
        sr = _sides("reverse_sides", reverse_sides, rs.size, sd.shape[0])
    gc = GS.grain_coordinates(lab.forces, lab.theta, coords=coords, gap_min=gap_min,
                              labelled=True)
    metric = None
    if replicates == "shared":
        pts, periods, logdet_w, log_scale = GS._whitened_points(
            gc.y[:, :5], gc.y[:, 5], gc.log_jacobian, k=k, whiten=True)
        metric = (pts, periods, logdet_w + log_scale)
    out = np.empty((sd.shape[0], 2))
    for r in range(sd.shape[0]):
        for col, sign in enumerate((1, -1)):
            rho, ups = _terms_on(gc, lab, fs, rs, sd[r] == sign, sf[r] == sign, sr[r] == sign,
                                 axis, k, k1d, workers, metric=metric)
            out[r, col] = rho - ups
    return out


def _sides(name, value, n, rows=None):
    """(R, n) int8 of +1 / −1 / 0, validated."""
    sd = np.asarray(value)
    if (sd.ndim != 2 or sd.shape[1] != n or (rows is not None and sd.shape[0] != rows)
            or not np.issubdtype(sd.dtype, np.integer)):
        want = f"({'R' if rows is None else rows}, {n})"
        raise V.InputError(f"{name} must be integers of shape {want}, got shape {sd.shape} "
                           f"dtype {sd.dtype}")
    bad = ~np.isin(sd, (-1, 0, 1))
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise V.InputError(f"{name} must hold +1, -1 or 0, got {sd[idx]} at index {idx}")
    return sd.astype(np.int8)


def _terms(gc, lab, fs, rs, grp, fg, rg, drop, axis, k, k1d, workers):
    """(E[log ρ], E[log Υ±]) on everything (drop None) or without group ``drop``, fresh."""
    if drop is None:
        return _terms_on(gc, lab, fs, rs, None, None, None, axis, k, k1d, workers)
    return _terms_on(gc, lab, fs, rs, grp != drop, fg != drop, rg != drop, axis, k, k1d, workers)


def _terms_on(gc, lab, fs, rs, keep, keep_f, keep_r, axis, k, k1d, workers, metric=None):
    """(E[log ρ], E[log Υ±]) of the grains ``keep`` (None: all) with the hemisphere sample
    entries ``keep_f``, ``keep_r``: whitened afresh on those grains, or in the fixed ``metric``
    (points, periods, constant log Jacobian) of the full sample."""
    if keep is None:
        keep = np.ones(gc.y.shape[0], bool)
        keep_f = keep_r = slice(None)
    if keep.sum() <= max(k, 6):
        raise V.InputError(f"forces must hold more than max(k, 6) = {max(k, 6)} grains in every "
                           f"replicate, got {int(keep.sum())}")
    if metric is None:
        kl, mlj = GS._whitened_entropy(gc.y[keep, :5], gc.y[keep, 5], gc.log_jacobian[keep],
                                       k=k, norm=DEFAULT_NORM, whiten=True, workers=workers)
    else:
        pts, periods, const = metric
        kl = kl_entropy(pts[keep], k=k, norm=DEFAULT_NORM, periods=periods, workers=workers)
        mlj = float(np.mean(gc.log_jacobian[keep])) + const
    e_rho = -(kl.h - mlj)
    ups = U.mean_log_upsilon(lab.forces[keep], lab.theta[keep], fs[keep_f], rs[keep_r],
                             axis=axis, contacts_in_samples=True, k=k1d)
    return e_rho, ups.mean


def _shared_terms(gc, lab, grp, fs, rs, fg, rg, n_groups, axis, k, k1d, workers):
    """(full, replicates (G, 2), fallbacks) of (E[log ρ], E[log Υ±]) from shared searches."""
    counts = np.bincount(grp, minlength=n_groups)
    if grp.size - int(counts.max()) <= max(k, 6):
        raise V.InputError(f"forces must hold more than max(k, 6) = {max(k, 6)} grains in every "
                           f"replicate, got {grp.size - int(counts.max())}")
    pts, periods, logdet_w, log_scale = GS._whitened_points(
        gc.y[:, :5], gc.y[:, 5], gc.log_jacobian, k=k, whiten=True)
    klr = R.kl_entropy_replicates(pts, grp, k=k, norm=DEFAULT_NORM, periods=periods,
                                  workers=workers)
    # a group without grains in this sample drops none of them: its h is the full one
    h_of = dict(zip(klr.labels.tolist(), klr.h.tolist()))
    lj = gc.log_jacobian
    e_full = -(klr.full.h - (float(np.mean(lj)) + logdet_w + log_scale))
    e_rep = np.array([-(h_of.get(d, klr.full.h)
                        - (float(np.mean(lj[grp != d])) + logdet_w + log_scale))
                      for d in range(n_groups)])
    ups = R.mean_log_upsilon_replicates(lab.forces, lab.theta, grp, fs, fg % n_groups, rs,
                                        rg % n_groups, axis=axis, k=k1d,
                                        labels=np.arange(n_groups))
    return (e_full, ups.mean), np.column_stack([e_rep, ups.replicates]), klr.n_fallback
