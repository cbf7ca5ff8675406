"""Coordinates of the 6-D space of Z = 4 grain states, and the differential entropy of the
grain density ρ(g) in the flat measure dw_x dw_y dθ₁..dθ₄ (docs/physics.md §6, §8).

* :func:`grain_coordinates` -- the better-conditioned coordinates and the exact log Jacobian;
* :func:`grain_entropy` / :func:`state_entropy` -- h of ρ(g), estimated in those coordinates
  with :func:`stats.h.kl.kl_entropy` and mapped back with the Jacobian.

Grain entropies use the labelled-first-contact convention of :mod:`stats.grains` (θ₁ a
uniformly chosen contact, then the ccw gaps); the sorted labelling would be log 4 lower.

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
    the calibration density of docs/physics.md §8.
``"plain"``
    (w_x/⟨w⟩, w_y/⟨w⟩, θ₁, Δ₁, Δ₂, Δ₃) as written in docs/physics.md §8, for comparison
    (boundary biased).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stats import _kernels as Kn
from stats import _validate as V
from stats import grains as G
from stats.angles import TWO_PI
from stats.h.kl import DEFAULT_K, DEFAULT_NORM, KLEntropy, kl_entropy


#: period of θ₁ after scaling (a uniform θ₁ then has unit variance)
THETA_PERIOD = math.sqrt(12.0)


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
    cc = G.cone_coordinates(lab.forces, lab.theta, ccw_ordered=True)
    ab, basis = cc.coords, cc.basis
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
    """h = −E[log ρ(g)] of Z = 4 grains from their forces and contact angles (docs/physics.md §8:
    the first term of H by a k-NN estimate in the 6-D g-space).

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
