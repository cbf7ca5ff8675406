"""H of one layer sample: H = E[log ρ(g)] − E[log Υ±(g)] (paper Eq. Hdef, docs/physics.md §8),
with E[log ρ] from :func:`stats.h.grainspace.grain_entropy` and E[log Υ±] from
:func:`stats.h.upsilon.mean_log_upsilon` (paper Eq. pmAMC), and its delete-one-packing
jackknife error bar."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stats import _validate as V
from stats.resampling import Jackknife, jackknife
from stats.h.grainspace import GrainEntropy, grain_entropy
from stats.h.kl import DEFAULT_K, DEFAULT_NORM
from stats.h.upsilon import DEFAULT_K1D, Upsilon, mean_log_upsilon


@dataclass(frozen=True)
class HEstimate:
    """H = E[log ρ] − E[log Υ±] of one sample of Z = 4 grains (paper Eq. Hdef).

    Attributes
    ----------
    H : float
        nats; invariant under a uniform scaling of all forces.
    e_log_rho : float
        E[log ρ(g)] = −h (labelled-first-contact convention, flat measure of docs/physics.md §6).
    e_log_upsilon : float
        E[log Υ±].
    entropy : GrainEntropy
    upsilon : Upsilon
    n_grains : int
    axis : str
    """

    H: float
    e_log_rho: float
    e_log_upsilon: float
    entropy: GrainEntropy = field(repr=False)
    upsilon: Upsilon = field(repr=False)
    n_grains: int = 0
    axis: str = "x"


def layer_h(forces, theta, forward_sample, reverse_sample, *, axis="x", mask=None,
            contacts_in_samples=True, coords="cone", gap_min=0.0, k=DEFAULT_K, norm=DEFAULT_NORM,
            k1d=DEFAULT_K1D, seed=0, workers=1) -> HEstimate:
    """H of one layer sample: H = E[log ρ(g)] − E[log Υ±(g)] (paper Eq. Hdef, docs/physics.md §8).

    Scale invariance (exact): multiplying every force by λ multiplies both loads by λ, so
    ρ(g) -> ρ(g/λ)/λ² and E[log ρ] drops by 2 log λ; each 1-D density P(f) -> P(f/λ)/λ drops
    log P by log λ and Υ± carries four factors √P, so E[log Υ±] also drops by 4 · ½ log λ =
    2 log λ.  H is unchanged; the estimators keep this exactly because they standardise the
    (log) coordinates and k-NN distances in log f do not depend on the unit.

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        The Z = 4 grains of the layer (pooled over packings): forces > 0, contact angles.
    forward_sample, reverse_sample : array_like
        The layer's forward / reverse hemisphere contact forces (see :func:`mean_log_upsilon`).
    axis : {"x", "y"}
        Translation direction.
    mask : array_like of bool, shape (n,), optional
        Grains to use.
    contacts_in_samples : bool or "auto"
        See :func:`mean_log_upsilon`.
    coords, gap_min, k, norm, seed, workers
        See :func:`grain_entropy`.
    k1d : int
        Neighbour order of the 1-D density estimates.

    Returns
    -------
    HEstimate
    """
    f, t = V.grain_arrays(forces, theta)
    sel = V.mask("mask", mask, f.shape[0])
    f, t = f[sel], t[sel]
    ent = grain_entropy(f, t, coords=coords, gap_min=gap_min, k=k, norm=norm, seed=seed,
                        workers=workers)
    ups = mean_log_upsilon(f, t, forward_sample, reverse_sample, axis=axis,
                           contacts_in_samples=contacts_in_samples, k=k1d)
    return HEstimate(-ent.h - ups.mean, -ent.h, ups.mean, ent, ups, f.shape[0], axis)


def layer_h_jackknife(forces, theta, groups, forward_sample, forward_groups, reverse_sample,
                      reverse_groups, **kwargs) -> Jackknife:
    """:func:`layer_h` with a delete-one-packing jackknife error bar.

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        Z = 4 grains of the layer pooled over packings.
    groups : array_like, shape (n,)
        Packing label of each grain.
    forward_sample, reverse_sample : array_like
        Hemisphere force samples pooled over the same packings.
    forward_groups, reverse_groups : array_like
        Packing label of each sample force.
    **kwargs
        Passed to :func:`layer_h` (not ``mask``).

    Returns
    -------
    Jackknife
        ``estimate`` is H on all packings.
    """
    if "mask" in kwargs:
        raise V.InputError("layer_h_jackknife does not take mask; select the grains beforehand")
    f, t = V.grain_arrays(forces, theta)
    g, fs, fg, rs, rg = V.hemisphere_groups(f, groups, forward_sample, forward_groups,
                                            reverse_sample, reverse_groups)

    def stat(drop):
        if drop is None:
            return layer_h(f, t, fs, rs, **kwargs).H
        return layer_h(f[g != drop], t[g != drop], fs[fg != drop], rs[rg != drop], **kwargs).H

    return jackknife(stat, np.unique(g))
