"""Nearest-neighbour entropy and density estimates, and the per-layer H (DESIGN.md, "H per layer").

* :func:`kl_entropy` -- Kozachenko–Leonenko k-NN differential entropy in d dimensions
  (LITERATURE.md, "Entropy estimation"), h ≈ ψ(n) − ψ(k) + log V_d + (d/n) Σ log ε_i, on
  :class:`scipy.spatial.cKDTree` with periodic coordinates through ``boxsize``.
* :func:`grain_entropy` / :func:`state_entropy` -- h of the density ρ(g) of Z = 4 grains in the
  flat measure dw_x dw_y dθ₁..dθ₄ of DESIGN.md, estimated in better-conditioned coordinates and
  mapped back with the exact Jacobian.
* :func:`log_density_1d` -- log P(f) at given forces from a sample of forces (1-D k-NN on log f).
* :func:`mean_log_upsilon`, :func:`layer_h` -- E[log Υ±] and H = E[log ρ] − E[log Υ±]
  (paper Eqs. pmAMC and Hdef).
* :func:`jackknife`, :func:`layer_h_jackknife` -- error bars from replicate groups (packings).
* :func:`kl_entropy_replicates`, :func:`mean_log_upsilon_replicates` -- the full-sample estimate
  and every delete-one-group replicate from one shared neighbour search (one k + extra tree query;
  one sort per hemisphere), each replicate equal to a fresh estimate on its points.
  Never bootstrap with replacement: duplicated points give zero neighbour distances and break
  every nearest-neighbour estimator here (they are rejected with an InputError).

All entropies are in nats.  Grain entropies use the labelled-first-contact convention of
:mod:`stats.grains` (θ₁ a uniformly chosen contact, then the ccw gaps); the sorted labelling would
be log 4 lower.

Coordinates for the 6-D grain space (``coords``)
-------------------------------------------------
Every choice is a bijection X -> Y of X = (w_x, w_y, θ₁, Δ₁, Δ₂, Δ₃) (unit Jacobian to
(w_x, w_y, θ₁..θ₄)), and h(X) = h(Y) − E[log |det ∂Y/∂X|] exactly.  θ₁ stays a periodic coordinate
(period 2π, scaled to √12 so that a uniform θ₁ has unit variance); the other five are whitened
(Cholesky of their sample covariance, a constant Jacobian).  The gap simplex
{Δᵢ >= m, ΣΔᵢ = 2π} (m = ``gap_min``) is opened with the additive log-ratio map
xᵢ = (Δᵢ − m)/(2π − 4m), zᵢ = log(xᵢ/x₄), i = 1..3, whose Jacobian is
|∂z/∂Δ| = (2π − 4m)⁻³ / (x₁x₂x₃x₄); it removes the hard edges of the steric limit when m is that
limit (and still opens the simplex at m = 0).

``"cone"`` (default for packings)
    (log a, log b, θ₁, z): a, b are the cone coordinates of the forces, f = a r_A + b r_B
    (:func:`stats.grains.cone_basis`, rays following the labelled order), with
    |∂(a, b)/∂(w_x, w_y)| = 1/|det K(θ)|.  Stable grains fill a wedge of (w_x, w_y) for each θ
    whose edges (a force -> 0) are hard walls of the load density and whose opening closes on
    the singular families; in (log a, log b) both edges go to −∞ and the wedge becomes the plane.
    Needs four positive balanced forces per grain.
``"loads"``
    (log w_x, log w_y, θ₁, z): for any positive loads, e.g. a density not restricted to 𝒮 such as
    the DESIGN.md calibration density.
``"plain"``
    (w_x/⟨w⟩, w_y/⟨w⟩, θ₁, Δ₁, Δ₂, Δ₃) as written in DESIGN.md, for comparison (boundary biased).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import digamma, gammaln

from stats import _kernels as Kn
from stats import _validate as V
from stats import grains as G

TWO_PI = 2.0 * math.pi
#: period of θ₁ after scaling (a uniform θ₁ then has unit variance)
THETA_PERIOD = math.sqrt(12.0)

#: defaults chosen from the calibration (bias table in the docstring of tests/test_knn.py):
#: at n = 1e4 in 6-D, k = 1 has a similar bias (6-D normal −0.039 vs −0.064 nats, DESIGN.md
#: density −0.028 vs −0.042) but a 1.6x larger spread (sd 0.024 vs 0.015); the max norm is no
#: better than the Euclidean one (−0.066, sd 0.021).  k = 10 for the 1-D densities: bias
#: <= 0.004 nats per contact at n >= 1e4 for exponential, gamma(2) and half-normal P(f).
DEFAULT_K = 4
DEFAULT_NORM = "euclidean"
DEFAULT_K1D = 10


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
    """Kozachenko–Leonenko: h = ψ(n) − ψ(k) + log V_d + d·⟨log ε_k⟩ (LITERATURE.md)."""
    return float(digamma(n) - digamma(k) + log_vd + d * mean_log_eps)


def kl_entropy(points, *, k=DEFAULT_K, norm=DEFAULT_NORM, periods=None, workers=1) -> KLEntropy:
    """Kozachenko–Leonenko k-NN differential entropy (LITERATURE.md, "Entropy estimation").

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
    box = None
    if periods is not None:
        per = V.array("periods", periods, shape=(d,))
        V.nonnegative("periods", per)
        if np.any(per > 0):
            box = per
            cols = per > 0
            x[:, cols] = np.mod(x[:, cols], per[cols])
            x[:, cols] = np.where(x[:, cols] >= per[cols], 0.0, x[:, cols])
    tree = cKDTree(x, boxsize=box)
    p = 2.0 if norm == "euclidean" else np.inf
    dist, _ = tree.query(x, k=k + 1, p=p, workers=workers)
    # column 0 is the point itself (distance 0); column 1 is 0 only for a duplicate
    if np.any(dist[:, 1] <= 0):
        i = int(np.flatnonzero(dist[:, 1] <= 0)[0])
        raise V.InputError(f"points must be distinct, got a duplicate of row {i} "
                           f"(zero neighbour distance; never resample with replacement for "
                           f"k-NN estimates)")
    eps = dist[:, k]
    mean_log_eps = float(np.mean(np.log(eps)))
    logv = log_unit_ball_volume(d, norm)
    h = _kl_formula(n, k, logv, d, mean_log_eps)
    return KLEntropy(h, n, d, k, norm, logv, mean_log_eps)


# ------------------------------------------------------------------------------------------------
# 6-D grain entropy
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GrainEntropy:
    """Entropy h = −E[log ρ(g)] of the Z = 4 grain states (flat measure dw_x dw_y dθ₁..dθ₄).

    Attributes
    ----------
    h : float
        Entropy in nats, in the force unit of the input and the labelled-first-contact
        convention.  E[log ρ] = −h.
    kl : KLEntropy
        The raw estimate in the transformed, whitened coordinates Y.
    mean_log_jacobian : float
        E[log |det ∂Y/∂X|] (including whitening and the θ₁ scaling): h = kl.h − this.
    coords : str
        ``"cone"``, ``"loads"`` or ``"plain"``.
    gap_min : float
        Lower end m of the gap simplex used by the log-ratio map (radians).
    n : int
        Grains used.
    """

    h: float
    kl: KLEntropy
    mean_log_jacobian: float
    coords: str
    gap_min: float
    n: int


def _gap_logratio(gaps, gap_min):
    """ALR coordinates z (n, 3) of gaps (n, 4) and log |∂z/∂(Δ₁, Δ₂, Δ₃)| per grain."""
    span = TWO_PI - 4.0 * gap_min
    x = (gaps - gap_min) / span
    if not np.all(x > 0):
        idx, val = V.first_bad(gaps, x > 0)
        raise V.InputError(f"gaps must be > gap_min = {gap_min!r} for the log-ratio map, got "
                           f"{float(val)!r} at index {idx} (lower gap_min)")
    lx = np.log(x)
    z = lx[:, :3] - lx[:, 3:4]
    logjac = -lx.sum(axis=1) - 3.0 * math.log(span)
    return z, logjac


def _whitened_points(y5, theta1, logjac, *, k, whiten):
    """The 6-D points of the KL estimate: whitened y5 (n, 5) and the scaled periodic θ₁.

    Returns (pts (n, 6), periods (6,), logdet_w, log_scale): log |det ∂Z/∂Y| of the whitening
    and log of the θ₁ scale, the constant parts of the log Jacobian (kept apart so that
    ``mean(logjac) + logdet_w + log_scale`` rounds exactly as before).
    """
    n = y5.shape[0]
    if n <= max(k, 6):
        raise V.InputError(f"need more than max(k, 6) = {max(k, 6)} grains, got {n}")
    mu = y5.mean(axis=0)
    yc = y5 - mu
    logdet_w = 0.0
    if whiten:
        cov = np.cov(yc, rowvar=False)
        try:
            chol = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise V.InputError("the grain coordinates are degenerate (singular covariance); "
                               "are the grains all alike?") from None
        zc = np.linalg.solve(chol, yc.T).T              # Z = L^{-1} (Y − μ)
        logdet_w = -float(np.sum(np.log(np.diag(chol))))   # log |det ∂Z/∂Y|
    else:
        zc = yc
    scale = THETA_PERIOD / TWO_PI
    pts = np.empty((n, 6))
    pts[:, :5] = zc
    pts[:, 5] = np.mod(theta1, TWO_PI) * scale
    periods = np.zeros(6)
    periods[5] = THETA_PERIOD
    return pts, periods, logdet_w, math.log(scale)


def _whitened_entropy(y5, theta1, logjac, *, k, norm, whiten, workers):
    """KL entropy of (y5 (n, 5) non-periodic, θ₁ periodic) mapped back: h(X) = h(Z) − E[log J]."""
    pts, periods, logdet_w, log_scale = _whitened_points(y5, theta1, logjac, k=k, whiten=whiten)
    kl = kl_entropy(pts, k=k, norm=norm, periods=periods, workers=workers)
    mean_lj = float(np.mean(logjac)) + logdet_w + log_scale
    return kl, mean_lj


@dataclass(frozen=True)
class GrainCoordinates:
    """Transformed grain coordinates Y (before whitening) and the exact log Jacobian.

    Attributes
    ----------
    y : ndarray, shape (n, 6)
        Columns 0-4 the non-periodic coordinates ((log a, log b) or (log w_x, log w_y) or
        (w_x/⟨w⟩, w_y/⟨w⟩), then z₁..z₃ or Δ₁..Δ₃), column 5 the labelled θ₁ in [0, 2π).
    log_jacobian : ndarray, shape (n,)
        log |det ∂Y/∂X| per grain, X = (w_x, w_y, θ₁, Δ₁, Δ₂, Δ₃).
    coords : str
    gap_min : float
    """

    y: np.ndarray
    log_jacobian: np.ndarray
    coords: str
    gap_min: float


def _check_gap_min(gap_min):
    m = V.real("gap_min", gap_min, nonnegative=True)
    if m >= math.pi / 2:
        raise V.InputError(f"gap_min must be < π/2, got {m!r}")
    return m


def _state_coordinates(x, y, t1, gp, coords, m):
    if coords == "loads":
        V.positive("wx", x, " for coords='loads' (log map)")
        V.positive("wy", y, " for coords='loads' (log map)")
        z, lj = _gap_logratio(gp, m)
        y5 = np.column_stack([np.log(x), np.log(y), z])
        logjac = lj - np.log(x) - np.log(y)
    else:
        V.nonnegative("gaps", gp)
        wbar = 0.5 * (x.mean() + y.mean())
        if not wbar > 0:
            raise V.InputError("loads must not all be 0 for coords='plain'")
        y5 = np.column_stack([x / wbar, y / wbar, gp[:, :3]])
        logjac = np.full(x.shape[0], -2.0 * math.log(wbar))
    return np.column_stack([y5, np.mod(t1, TWO_PI)]), logjac


def _cone_coordinates(lab, m):
    ab, _res, basis = G.cone_coordinates(lab.forces, lab.theta, ccw_ordered=True)
    bad = basis.status == Kn.CONE_NOT_SPANNING
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise V.InputError(f"grain {i} has a ccw contact gap >= π (gaps {lab.gaps[i].tolist()}): "
                           f"it cannot be stable, drop it or use coords='loads'")
    if not np.all(ab > 0):
        idx, val = V.first_bad(ab, ab > 0)
        raise V.InputError(f"cone coordinates must be > 0 for coords='cone', got {float(val)!r} at "
                           f"index {idx} (a force at 0 or an unbalanced grain); use coords='loads'")
    z, lj = _gap_logratio(lab.gaps, m)
    la = np.log(ab)
    logjac = lj - la.sum(axis=1) - np.log(np.abs(basis.det))
    return np.column_stack([la, z, np.mod(lab.theta1, TWO_PI)]), logjac


def _labelled_from_ccw(f, t):
    """LabelledGrains of rows already in ccw order from the labelled first contact."""
    tw = np.mod(t, TWO_PI)
    tw = np.where(tw >= TWO_PI, 0.0, tw)
    gaps = np.empty_like(tw)
    gaps[:, :3] = np.mod(np.diff(tw, axis=1), TWO_PI)
    gaps[:, 3] = TWO_PI - gaps[:, :3].sum(axis=1)
    if tw.shape[0] and not np.all(gaps[:, 3] >= 0):
        i = int(np.flatnonzero(~(gaps[:, 3] >= 0))[0])
        raise V.InputError(f"theta rows must be in ccw order when labelled=True, got row {i} = "
                           f"{t[i].tolist()}")
    wx = 0.5 * np.sum(f * np.abs(np.cos(tw)), axis=1)
    wy = 0.5 * np.sum(f * np.abs(np.sin(tw)), axis=1)
    return G.LabelledGrains(tw[:, 0].copy(), gaps, tw, f, np.zeros(f.shape[0], np.int64), wx, wy)


def grain_coordinates(forces, theta, *, coords="cone", gap_min=0.0, seed=0,
                      labelled=False) -> GrainCoordinates:
    """The coordinates Y in which :func:`grain_entropy` estimates, with log |det ∂Y/∂X|.

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        Forces (> 0 for ``"cone"``) and contact angles of Z = 4 grains.
    coords : {"cone", "loads", "plain"}
    gap_min : float
        Lower end of the gap simplex (radians), 0 <= m < π/2.
    seed : int or Generator
        Random cyclic relabelling (ignored with ``labelled``).
    labelled : bool
        The rows are already in the labelled-first-contact convention (ccw from the first
        column); do not relabel.

    Returns
    -------
    GrainCoordinates
    """
    V.choice("coords", coords, ("cone", "loads", "plain"))
    f, t = V.grain_arrays(forces, theta, strictly_positive=(coords == "cone"),
                          why=" for coords='cone' (log of the cone coordinates)")
    m = _check_gap_min(gap_min)
    if labelled:
        lab = _labelled_from_ccw(f, t)
    else:
        lab = G.labelled_first_contact(G.grain_states(f, t), seed=seed)
    if coords == "cone":
        y, lj = _cone_coordinates(lab, m)
    else:
        y, lj = _state_coordinates(lab.wx, lab.wy, lab.theta1, lab.gaps, coords, m)
    return GrainCoordinates(y, lj, coords, m)


def _entropy_of(gc: GrainCoordinates, *, k, norm, whiten, workers) -> GrainEntropy:
    kl, mlj = _whitened_entropy(gc.y[:, :5], gc.y[:, 5], gc.log_jacobian, k=k, norm=norm,
                                whiten=whiten, workers=workers)
    return GrainEntropy(kl.h - mlj, kl, mlj, gc.coords, gc.gap_min, gc.y.shape[0])


def state_entropy(wx, wy, theta1, gaps, *, coords="loads", gap_min=0.0, k=DEFAULT_K,
                  norm=DEFAULT_NORM, whiten=True, workers=1) -> GrainEntropy:
    """h of grain states given directly in the labelled-first-contact coordinates.

    Parameters
    ----------
    wx, wy : array_like, shape (n,)
        Loads (force units), > 0.
    theta1 : array_like, shape (n,)
        Angle of the labelled first contact (radians).
    gaps : array_like, shape (n, 4) or (n, 3)
        ccw gaps Δ₁..Δ₄ (or Δ₁..Δ₃; then Δ₄ = 2π − ΣΔ), each > ``gap_min``.
    coords : {"loads", "plain"}
        See the module docstring (``"cone"`` needs forces: use :func:`grain_entropy`).
    gap_min : float
        Lower end of the gap simplex, 0 <= m < π/2.
    k, norm, whiten, workers
        As in :func:`kl_entropy`; ``whiten`` decorrelates the five non-periodic coordinates.

    Returns
    -------
    GrainEntropy
    """
    x, y = V.loads(wx, wy)
    n = x.shape[0]
    t1 = V.array("theta1", theta1, shape=(n,))
    gp = V.array("gaps", gaps, shape=(n, None))
    if gp.shape[1] == 3:
        gp = np.concatenate([gp, (TWO_PI - gp.sum(axis=1))[:, None]], axis=1)
    elif gp.shape[1] != 4:
        raise V.InputError(f"gaps must have shape (n, 3) or (n, 4), got {gp.shape}")
    V.choice("coords", coords, ("loads", "plain"))
    m = _check_gap_min(gap_min)
    k = V.integer("k", k, minimum=1)
    yy, lj = _state_coordinates(x, y, t1, gp, coords, m)
    return _entropy_of(GrainCoordinates(yy, lj, coords, m), k=k, norm=norm, whiten=whiten,
                       workers=workers)


def grain_entropy(forces, theta, *, coords="cone", gap_min=0.0, k=DEFAULT_K, norm=DEFAULT_NORM,
                  seed=0, whiten=True, workers=1) -> GrainEntropy:
    """h = −E[log ρ(g)] of Z = 4 grains from their forces and contact angles (DESIGN.md,
    "H per layer": the first term of H by a k-NN estimate in the 6-D g-space).

    The grains are put in the labelled-first-contact convention by a seeded random cyclic
    relabelling (:func:`stats.grains.labelled_first_contact`) before estimating.

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        Contact forces (force units; > 0 for ``coords="cone"``) and contact angles (radians).
    coords : {"cone", "loads", "plain"}
        See the module docstring.
    gap_min : float
        Lower end of the gap simplex for the log-ratio map (radians).  0 is always valid; a value
        just below the smallest gap the steric limit allows (e.g. 0.99 ×
        ``stats.grains.mixture_gap_range(radii)[0]``, less for soft overlaps) removes most of
        the boundary bias of that edge (calibration: +0.20 nats at 0, −0.03 at 0.99 of the
        limit, n = 1e4).  Keep it the same for all layers that are compared.
    seed : int or Generator
        Random source of the relabelling.
    k, norm, whiten, workers
        As in :func:`kl_entropy`.

    Returns
    -------
    GrainEntropy
    """
    k = V.integer("k", k, minimum=1)
    gc = grain_coordinates(forces, theta, coords=coords, gap_min=gap_min, seed=seed)
    return _entropy_of(gc, k=k, norm=norm, whiten=whiten, workers=workers)


# ------------------------------------------------------------------------------------------------
# 1-D densities and Υ±
# ------------------------------------------------------------------------------------------------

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
    """E[log Υ±] with Υ± = Π_{η+} √P′(f_η) Π_{η−} √P(f_η) (paper Eq. pmAMC; DESIGN.md "H per
    layer").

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


# ------------------------------------------------------------------------------------------------
# H per layer
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HEstimate:
    """H = E[log ρ] − E[log Υ±] of one sample of Z = 4 grains (paper Eq. Hdef).

    Attributes
    ----------
    H : float
        nats; invariant under a uniform scaling of all forces.
    e_log_rho : float
        E[log ρ(g)] = −h (labelled-first-contact convention, flat measure of DESIGN.md).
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
    """H of one layer sample: H = E[log ρ(g)] − E[log Υ±(g)] (paper Eq. Hdef, DESIGN.md
    "H per layer").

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


# ------------------------------------------------------------------------------------------------
# jackknife over replicate groups
# ------------------------------------------------------------------------------------------------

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
    se = math.sqrt((gcount - 1) / gcount * float(np.sum((reps - mean) ** 2)))
    return Jackknife(full, se, gcount * full - (gcount - 1) * mean, reps, labels)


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
    g = np.asarray(groups)
    fs = V.array("forward_sample", forward_sample, shape=(None,))
    rs = V.array("reverse_sample", reverse_sample, shape=(None,))
    fg = np.asarray(forward_groups)
    rg = np.asarray(reverse_groups)
    for name, lab, arr in (("groups", g, f), ("forward_groups", fg, fs), ("reverse_groups", rg, rs)):
        if lab.shape != (arr.shape[0],):
            raise V.InputError(f"{name} must have shape ({arr.shape[0]},), got {lab.shape}")

    def stat(drop):
        if drop is None:
            return layer_h(f, t, fs, rs, **kwargs).H
        return layer_h(f[g != drop], t[g != drop], fs[fg != drop], rs[rg != drop], **kwargs).H

    return jackknife(stat, np.unique(g))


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
    box = None
    if periods is not None:
        per = V.array("periods", periods, shape=(d,))
        V.nonnegative("periods", per)
        if np.any(per > 0):
            box = per
            cols = per > 0
            x[:, cols] = np.mod(x[:, cols], per[cols])
            x[:, cols] = np.where(x[:, cols] >= per[cols], 0.0, x[:, cols])
    tree = cKDTree(x, boxsize=box)
    p = 2.0 if norm == "euclidean" else np.inf
    kq = min(k + extra, n - 1)
    dist, ind = tree.query(x, k=kq + 1, p=p, workers=workers)
    if np.any(dist[:, 1] <= 0):
        i = int(np.flatnonzero(dist[:, 1] <= 0)[0])
        raise V.InputError(f"points must be distinct, got a duplicate of row {i} "
                           f"(zero neighbour distance; never resample with replacement for "
                           f"k-NN estimates)")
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
    g = np.asarray(groups)
    fs = V.array("forward_sample", forward_sample, shape=(None,))
    rs = V.array("reverse_sample", reverse_sample, shape=(None,))
    fg = np.asarray(forward_groups)
    rg = np.asarray(reverse_groups)
    for name, lab, arr in (("groups", g, f), ("forward_groups", fg, fs),
                           ("reverse_groups", rg, rs)):
        if lab.shape != (arr.shape[0],):
            raise V.InputError(f"{name} must have shape ({arr.shape[0]},), got {lab.shape}")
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
