"""H_j against the distance from a wall, and a wall verdict that is not diluted (docs/physics.md
§10).

A rigid flat wall imposes its own fabric on the grains that touch it: their contact normals at
the wall point exactly along the wall normal.  The theorem (paper Sec. III) says that away from
the wall every layer relaxes to the bulk minimum of H, so H_j, plotted against the distance d of
line j from the nearest wall, should differ near the wall and reach the bulk value a few grains
in.  This module builds that profile and its tests:

* **Folding.**  Line j of n (at the fractional position (j + ½)/n) has rank
  k = min(j, n − 1 − j) from its nearest wall; lines of one rank (the two walls of one axis, and
  the walls of the other axis when both are given) are combined by their inverse-variance
  weighted mean.  Every line is estimated on its own sample of one line's size, so the k-NN bias,
  which depends on the sample size, is the same in every rank and in the reference and cancels in
  the differences.
* **Reference.**  The bulk value is the weighted mean of the ranks whose distance is at least
  ``reference`` (default a quarter of the box length: the central half of the box).
* **Near-wall test.**  The ranks closer than ``near`` (default 4 small diameters, the paper's bulk
  distance) against the reference: χ² with the covariance the shared reference brings,
  C = diag(e_k²) + e_ref², on as many degrees of freedom as near ranks.  Unlike a χ² over all
  layers, flat bulk layers cannot dilute it.
* **Profile fit.**  H(d) = H_bulk + A exp(−(d − d₀)/ℓ), d₀ the first rank's distance, by
  weighted least squares over all ranks with ℓ from a χ² scan (:func:`_exp_fit`): the excess A at
  the wall with its significance A/σ_A, and the relaxation length ℓ with its 1σ interval, or its
  upper bound when the profile has relaxed by the second rank (lines one spacing apart cannot
  resolve a shorter ℓ).
* **Where it reaches the bulk.**  The first rank within ``z_reach`` (default 2) standard errors of
  the reference: the profile reaches the bulk between the previous rank's distance
  (``reach_low``, 0 if it is the first) and this one's (``reach``).
* **Resolution.**  The smallest near-wall difference the first rank resolves at level α with
  80 % power, (z_{1−α/2} + z_{0.8}) σ(h_0 − h_ref), and (errors scaling as 1/√packings) the
  number of packings that would resolve a given difference.

Errors.  Given the lines' jackknife replicates (``replicates``, e.g.
``LayerEntropy.H_replicates``), every error is the delete-one-group jackknife of the folded
combination itself, so the correlation between lines of one packing (lines one largest diameter
apart share no grains, but a packing's lines share its preparation) is included, and the
near-wall test uses the jackknife covariance (Hotelling's T²).  Without them the lines are taken
as independent; the bulk ranks' χ² about the reference (``reference_chi2``, about its dof when
the errors are right) is the check of that.

What it can and cannot show: the profile shows whether and over what distance the wall changes
H_j; it does not say whether the near-wall layers sit at *their* fabric's minimum (that is the
layer-by-layer theory comparison, :mod:`entropy.htests.layers`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import stats as sps

from packing.validation import InputError, integer, real
from stats.resampling import jackknife_cov

#: default level of the near-wall test
ALPHA = 0.01
#: power used for the resolvable difference
POWER = 0.8


@dataclasses.dataclass(frozen=True)
class WallProfile:
    """H against the distance from the nearest wall, folded, with its tests.

    Attributes
    ----------
    rank : ndarray of int64, shape (m,)
        Line rank from the nearest wall (0: the line next to the wall).
    d : ndarray, shape (m,)
        Mean distance of the rank's lines from their wall (small diameters).
    h, h_err : ndarray, shape (m,)
        Inverse-variance weighted mean H of the rank's lines (nats) and its error.
    n_lines : ndarray of int64, shape (m,)
        Lines combined in each rank (2 per axis except a middle line).
    reference, reference_err : float
        Bulk H: weighted mean of the ranks with ``d >= reference_from``, and its error.
    reference_from : float
        Smallest distance of a reference rank (small diameters).
    reference_chi2, reference_dof : float, int
        χ² of the reference ranks about their mean (about ``reference_dof`` when the errors are
        calibrated and the lines independent).
    z : ndarray, shape (m,)
        (h_k − reference) / √(e_k² + e_ref²).
    near : float
        Ranks with ``d < near`` enter the near-wall test.
    near_chi2, near_dof, near_pvalue : float, int, float
        The near-wall χ² (module docstring) and P(χ²_dof ≥ near_chi2).
    wall_effect : bool
        ``near_pvalue < alpha``: the wall changes H.
    fit_bulk, fit_bulk_err, fit_amplitude, fit_amplitude_err : float
        H_bulk and the excess A at the first rank of H(d) = H_bulk + A exp(−(d − d₀)/ℓ), with
        their standard errors at the best ℓ (NaN if the fit failed).
    fit_length, fit_length_err : float
        ℓ (small diameters) and half its 1σ interval; with ``fit_length_is_bound`` ℓ is the
        upper 1σ bound and the error NaN.  ℓ means little when A is not significant.
    fit_length_is_bound : bool
    fit_chi2, fit_dof : float, int
    reach_low, reach : float
        The profile reaches the bulk between these distances (module docstring; NaN if no rank
        is within ``z_reach`` of the reference).
    resolvable : float
        Smallest difference of the first rank from the bulk resolved at level ``alpha`` with
        80 % power (nats).
    n_packings : int
    alpha, z_reach : float
    axes : tuple of str
    near_test : str
        ``"chi2"`` (errors taken as independent) or ``"hotelling"`` (jackknife covariance from
        ``replicates``; ``near_chi2`` is then T²).
    """

    rank: np.ndarray
    d: np.ndarray
    h: np.ndarray
    h_err: np.ndarray
    n_lines: np.ndarray
    reference: float
    reference_err: float
    reference_from: float
    reference_chi2: float
    reference_dof: int
    z: np.ndarray
    near: float
    near_chi2: float
    near_dof: int
    near_pvalue: float
    wall_effect: bool
    fit_bulk: float
    fit_bulk_err: float
    fit_amplitude: float
    fit_amplitude_err: float
    fit_length: float
    fit_length_err: float
    fit_length_is_bound: bool
    fit_chi2: float
    fit_dof: int
    reach_low: float
    reach: float
    resolvable: float
    n_packings: int
    alpha: float
    z_reach: float
    axes: tuple = ("x",)
    near_test: str = "chi2"

    @property
    def amplitude_z(self) -> float:
        """A / σ_A of the profile fit."""
        return self.fit_amplitude / self.fit_amplitude_err if self.fit_amplitude_err > 0 \
            else math.nan

    def packings_for(self, delta) -> int:
        """Packings needed to resolve a near-wall difference ``delta`` (nats) at the same level
        and power, scaling the measured errors as 1/√packings."""
        delta = float(delta)
        if not delta > 0:
            raise InputError(f"delta must be > 0, got {delta!r}")
        return math.ceil(self.n_packings * (self.resolvable / delta) ** 2)

    def summary(self) -> dict:
        return dict(
            axes=list(self.axes), n_packings=self.n_packings, rank=self.rank.tolist(),
            d=self.d.tolist(), H=self.h.tolist(), H_err=self.h_err.tolist(),
            n_lines=self.n_lines.tolist(), z=self.z.tolist(), reference=self.reference,
            reference_err=self.reference_err, reference_from=self.reference_from,
            reference_chi2=self.reference_chi2, reference_dof=self.reference_dof,
            near=self.near, near_chi2=self.near_chi2, near_dof=self.near_dof,
            near_pvalue=self.near_pvalue, near_test=self.near_test,
            wall_effect=self.wall_effect, alpha=self.alpha,
            fit=dict(H_bulk=self.fit_bulk, H_bulk_err=self.fit_bulk_err,
                     A=self.fit_amplitude, A_err=self.fit_amplitude_err,
                     A_z=self.amplitude_z, length=self.fit_length,
                     length_err=self.fit_length_err,
                     length_is_upper_bound=self.fit_length_is_bound, chi2=self.fit_chi2,
                     dof=self.fit_dof),
            reach_low=self.reach_low, reach=self.reach, z_reach=self.z_reach,
            resolvable=self.resolvable, packings_for_0_05=self.packings_for(0.05)
            if self.resolvable > 0 else None)


def _arrays(**named):
    out = []
    shape = None
    for name, a in named.items():
        a = np.asarray(a, dtype=float)
        if a.ndim != 1:
            raise InputError(f"{name} must be 1-D, got shape {a.shape}")
        if shape is not None and a.shape != shape:
            raise InputError(f"{', '.join(named)} must have one length, got {shape} and "
                             f"{a.shape} for {name}")
        shape = a.shape
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise InputError(f"{name} must be finite, got {float(a[bad[0]])!r} at index "
                             f"{bad[0]}")
        out.append(a)
    return out


def fold_lines(rank, d, h, h_err):
    """Combine lines of one rank by their inverse-variance weighted mean.

    Parameters
    ----------
    rank : array_like of int, shape (n,)
        Rank of each line from its nearest wall.
    d, h, h_err : array_like, shape (n,)
        Distance from that wall (small diameters), H (nats) and its 1σ error (> 0).

    Returns
    -------
    rank, d, h, h_err, n_lines : ndarrays, shape (m,)
        One entry per distinct rank, in increasing rank; d is the plain mean distance.
    """
    rk = np.asarray(rank)
    if rk.size == 0:
        raise InputError("rank must hold one entry per line, got none")
    if rk.ndim != 1 or not np.issubdtype(rk.dtype, np.integer):
        raise InputError(f"rank must be a 1-D integer array, got {rk.dtype} of shape "
                         f"{rk.shape}")
    d, h, e = _arrays(d=d, h=h, h_err=h_err)
    if rk.shape != h.shape:
        raise InputError(f"rank must have the length of h, got {rk.shape} and {h.shape}")
    bad = np.flatnonzero(~(e > 0))
    if bad.size:
        raise InputError(f"h_err must be > 0, got {float(e[bad[0]])!r} at index {bad[0]}")
    ranks, inv = np.unique(rk, return_inverse=True)
    w = 1.0 / e ** 2
    W = np.bincount(inv, weights=w)
    hm = np.bincount(inv, weights=w * h) / W
    dm = np.bincount(inv, weights=d) / np.bincount(inv)
    return (ranks.astype(np.int64), dm, hm, np.sqrt(1.0 / W),
            np.bincount(inv).astype(np.int64))


def _exp_fit(d, h, e, *, n_grid=400):
    """H(d) = Hb + A exp(−(d − d₀)/ℓ), d₀ the first distance, by weighted least squares.

    For fixed ℓ the model is linear in (Hb, A); ℓ is found by scanning χ²(ℓ) on a log grid from
    d_min/100 to 2 d_max (a profile likelihood): the 1σ interval is where χ² − χ²_min <= 1, and
    when the minimum sits at the grid's short end (a profile that has relaxed by the second rank)
    ℓ is reported as its upper 1σ bound with ``length_is_bound``.  A is the excess at d₀, so it
    stays well defined however short ℓ is.  Returns (Hb, σ_Hb, A, σ_A, ℓ, σ_ℓ, bound, χ², dof).
    """
    nan = (math.nan,) * 6 + (False, math.nan, 0)
    if d.size < 4:
        return nan
    w = 1.0 / e ** 2
    d0 = float(d[0])
    lo = max(float(np.min(np.diff(d))) if d.size > 1 else 1.0, 1e-6) / 100.0
    grid = np.geomspace(lo, 2.0 * float(d.max()), n_grid)
    # the 2 x 2 normal equations of (Hb, A) at every l of the grid at once
    E = np.exp(-(d[None, :] - d0) / grid[:, None])
    s0 = float(w.sum())
    s1 = E @ w
    s2 = (E * E) @ w
    b0 = float(np.sum(w * h))
    b1 = E @ (w * h)
    det = s0 * s2 - s1 * s1
    good = det > 1e-12 * s0 * np.maximum(s2, 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        hb = (s2 * b0 - s1 * b1) / det
        amp = (s0 * b1 - s1 * b0) / det
        resid = h[None, :] - hb[:, None] - amp[:, None] * E
        chi = np.where(good, (resid * resid) @ w, np.inf)
    q = int(np.argmin(chi))
    if not np.isfinite(chi[q]):
        return nan
    inside = np.flatnonzero(chi <= chi[q] + 1.0)
    lo_ell, hi_ell = float(grid[inside.min()]), float(grid[inside.max()])
    bound = bool(inside.min() == 0)
    if bound:
        ell, ell_err = hi_ell, math.nan
    else:
        ell, ell_err = float(grid[q]), 0.5 * (hi_ell - lo_ell)
    return (float(hb[q]), math.sqrt(s2[q] / det[q]), float(amp[q]), math.sqrt(s0 / det[q]), ell,
            ell_err, bound, float(chi[q]), int(d.size - 3))


def wall_profile(rank, d, h, h_err, *, reference=None, near=4.0, alpha=ALPHA, z_reach=2.0,
                 n_packings=0, axes=("x",), replicates=None) -> WallProfile:
    """The folded wall profile of lines and its tests (module docstring).

    Parameters
    ----------
    rank : array_like of int, shape (n,)
        Rank of each line from its nearest wall (lines of equal rank are folded together).
    d : array_like, shape (n,)
        Distance of each line from its nearest wall (small diameters).
    h, h_err : array_like, shape (n,)
        H of each line (nats) and its 1σ error (> 0).
    reference : float, optional
        Ranks at a distance >= ``reference`` form the bulk reference (default half the largest
        distance, i.e. the central half of the box).
    near : float
        Ranks at ``d < near`` (and below the reference) enter the near-wall test; the first
        rank always does.
    alpha : float
        Level of the near-wall test.
    z_reach : float
        A rank is "at the bulk value" within ``z_reach`` standard errors.
    n_packings : int
        Packings behind the errors (for :meth:`WallProfile.packings_for`).
    axes : tuple of str
        Axes folded (a label).
    replicates : array_like, shape (n, G), optional
        Delete-one-group jackknife replicates of every line's H (``LayerEntropy.H_replicates``,
        the same packing groups for every line).  With them every error comes from the
        jackknife of the folded combination itself, so correlations between lines of one
        packing are included, and the near-wall test is Hotelling's T² on the jackknife
        covariance of the near-wall differences: F = (G − p) T² / (p (G − 1)) against
        F(p, G − p), p near ranks (needs G > p; otherwise the χ² test).

    Returns
    -------
    WallProfile
    """
    alpha = real("alpha", alpha)
    if not 0 < alpha < 1:
        raise InputError(f"alpha must be in (0, 1), got {alpha!r}")
    z_reach = real("z_reach", z_reach, positive=True)
    near = real("near", near, positive=True)
    if reference is not None:
        reference = real("reference", reference, positive=True)
    n_packings = integer("n_packings", n_packings, minimum=0)
    rk, dm, hm, em, nl = fold_lines(rank, d, h, h_err)
    if rk.size < 3:
        raise InputError(f"the wall profile needs at least 3 ranks of lines, got {rk.size}")
    ref_from = 0.5 * float(dm.max()) if reference is None else float(reference)
    ref = dm >= ref_from
    if ref.sum() < 2:
        raise InputError(f"the wall profile needs at least 2 reference ranks (d >= "
                         f"{ref_from:g}), got {int(ref.sum())}")
    # near-wall ranks stop short of the reference (small boxes)
    near_m = (dm < float(near)) & ~ref
    near_m[0] = True
    if ref[0]:
        raise InputError(f"the first rank (d = {dm[0]:g}) lies in the reference (d >= "
                         f"{ref_from:g}): give a larger reference distance")
    rank_rep = None
    if replicates is not None:
        rank_rep, em = _rank_replicates(rank, h, h_err, replicates, rk.size)
    near_dof = int(near_m.sum())
    w = 1.0 / em[ref] ** 2
    href = float(np.sum(w * hm[ref]) / w.sum())
    ref_chi2 = float(np.sum(w * (hm[ref] - href) ** 2))
    r_all = hm - href
    eref, sd, near_chi2, near_p, test = _near_test(r_all, em, w, ref, near_m, rank_rep)
    z = r_all / sd
    fit = _exp_fit(dm, hm, em)
    reach_low, reach = _reach(dm, z, z_reach)
    zq = float(sps.norm.ppf(1.0 - alpha / 2.0) + sps.norm.ppf(POWER))
    resolvable = zq * float(sd[0])
    return WallProfile(rank=rk, d=dm, h=hm, h_err=em, n_lines=nl, reference=href,
                       reference_err=eref, reference_from=ref_from, reference_chi2=ref_chi2,
                       reference_dof=int(ref.sum() - 1), z=z, near=float(near),
                       near_chi2=near_chi2, near_dof=near_dof, near_pvalue=near_p,
                       wall_effect=bool(near_p < alpha), fit_bulk=fit[0], fit_bulk_err=fit[1],
                       fit_amplitude=fit[2], fit_amplitude_err=fit[3], fit_length=fit[4],
                       fit_length_err=fit[5], fit_length_is_bound=fit[6], fit_chi2=fit[7],
                       fit_dof=fit[8], reach_low=reach_low, reach=reach, resolvable=resolvable,
                       n_packings=int(n_packings), alpha=float(alpha), z_reach=float(z_reach),
                       axes=tuple(axes), near_test=test)


def _rank_replicates(rank, h, h_err, replicates, n_ranks):
    """(the folded ranks' replicates (n_ranks, G), their jackknife errors): the lines'
    replicates averaged per rank with the weights of :func:`fold_lines`."""
    rep = np.asarray(replicates, dtype=float)
    if rep.ndim != 2 or rep.shape[0] != np.asarray(h).shape[0] or rep.shape[1] < 2:
        raise InputError(f"replicates must have shape ({np.asarray(h).shape[0]}, G >= 2), "
                         f"got {rep.shape}")
    if not np.all(np.isfinite(rep)):
        raise InputError("replicates must be finite")
    _, inv = np.unique(np.asarray(rank), return_inverse=True)
    wl = 1.0 / np.asarray(h_err, dtype=float) ** 2
    M = np.zeros((n_ranks, inv.size))
    M[inv, np.arange(inv.size)] = wl
    M /= M.sum(axis=1, keepdims=True)
    rank_rep = M @ rep
    em = np.sqrt(np.diag(jackknife_cov(rank_rep)))
    if not np.all(em > 0):
        raise InputError("a rank's replicates do not vary: no jackknife error")
    return rank_rep, em


def _near_test(r_all, em, w, ref, near_m, rank_rep):
    """(reference error, each rank's error of H − H_ref, near-wall χ², its p-value, the test's
    name): independent ranks (χ²) without replicates; with them the replicates' covariance of
    the differences (Hotelling's T² where the replicates outnumber the near ranks)."""
    near_dof = int(near_m.sum())
    if rank_rep is None:
        eref = math.sqrt(1.0 / w.sum())
        sd = np.sqrt(em ** 2 + eref ** 2)
        C = np.diag(em[near_m] ** 2) + eref ** 2
        near_chi2 = float(r_all[near_m] @ np.linalg.solve(C, r_all[near_m]))
        return eref, sd, near_chi2, float(sps.chi2.sf(near_chi2, near_dof)), "chi2"
    ref_rep = (w / w.sum()) @ rank_rep[ref]
    eref = math.sqrt(float(jackknife_cov(ref_rep[None, :])[0, 0]))
    diff_rep = rank_rep - ref_rep[None, :]
    sd = np.sqrt(np.diag(jackknife_cov(diff_rep)))
    G = rank_rep.shape[1]
    C = jackknife_cov(diff_rep[near_m])
    near_chi2 = float(r_all[near_m] @ np.linalg.solve(C, r_all[near_m]))
    if G > near_dof:
        F = (G - near_dof) * near_chi2 / (near_dof * (G - 1))
        return eref, sd, near_chi2, float(sps.f.sf(F, near_dof, G - near_dof)), "hotelling"
    return eref, sd, near_chi2, float(sps.chi2.sf(near_chi2, near_dof)), "chi2"


def _reach(dm, z, z_reach):
    """(reach_low, reach): the first rank within z_reach of the bulk and the one before it."""
    within = np.flatnonzero(np.abs(z) < z_reach)
    if not within.size:
        return math.nan, math.nan
    kk = int(within[0])
    return (float(dm[kk - 1]) if kk else 0.0), float(dm[kk])


def lines_of(layer_entropy, length):
    """(rank, d) of the included lines of a :class:`stats.LayerEntropy` with walls at 0 and
    ``length`` along its axis (d in small diameters, from the first packing's box)."""
    le = layer_entropy
    n = int(le.fraction.size)
    j = np.asarray(le.layer, dtype=np.int64)
    rank = np.minimum(j, n - 1 - j)
    frac = le.fraction[j]
    d = np.minimum(frac, 1.0 - frac) * float(length)
    return rank, d
