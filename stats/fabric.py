"""Fabric of contact directions from plain arrays of contact angles (docs/physics.md §6:
the contact-angle fabric).

θ is the direction of the contact normal (radians, any real value).  The fabric tensor is
F = ⟨n ⊗ n⟩ (trace 1); its anisotropy a and direction θ_a are those of the second-order Fourier
form of the angle density, P(θ) ≈ (1/2π) [1 + a cos 2(θ − θ_a)], for which F = ½ I +
(a/4) [[cos 2θ_a, sin 2θ_a], [sin 2θ_a, −cos 2θ_a]], i.e. a = 2 (λ₁ − λ₂).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stats import _validate as V
from stats.angles import TWO_PI



@dataclass(frozen=True)
class FabricTensor:
    """Fabric tensor of a set of contact directions.

    Attributes
    ----------
    tensor : ndarray, shape (2, 2)
        F = Σ wᵢ nᵢ ⊗ nᵢ / Σ wᵢ (dimensionless, trace 1).
    eigenvalues : ndarray, shape (2,)
        λ₁ >= λ₂.
    anisotropy : float
        a = 2 (λ₁ − λ₂) / (λ₁ + λ₂) (0 isotropic; <= 1 for a non-negative second-order density;
        2 when all directions are parallel).
    direction : float
        θ_a in [0, π): the principal direction of λ₁ (radians).
    n : int
        Directions used.
    """

    tensor: np.ndarray
    eigenvalues: np.ndarray
    anisotropy: float
    direction: float
    n: int


def _angles(theta, mask):
    t = V.array("theta", theta, shape=(None,) * np.ndim(theta)) if np.ndim(theta) else None
    if t is None:
        raise V.InputError("theta must be an array of angles, got a scalar")
    if mask is not None:
        m = np.asarray(mask)
        if m.dtype != bool or m.shape != t.shape:
            raise V.InputError(f"mask must be a boolean array of shape {t.shape}, got "
                               f"{m.dtype} {m.shape}")
        t = t[m]
    return t.ravel()


def fabric_tensor(theta, *, weights=None, mask=None) -> FabricTensor:
    """Fabric tensor ⟨n ⊗ n⟩ of contact directions, its anisotropy and principal direction.

    Parameters
    ----------
    theta : array_like, any shape
        Contact-normal angles (radians), e.g. (n, 4) of Z = 4 grains or a flat contact list.
    weights : array_like, same shape as theta, optional
        Non-negative weights (e.g. forces for the force-weighted fabric); default 1.
    mask : array_like of bool, same shape as theta, optional
        Contacts to use.

    Returns
    -------
    FabricTensor
    """
    t = _angles(theta, mask)
    if weights is None:
        w = np.ones_like(t)
    else:
        wa = V.array("weights", weights, shape=(None,) * np.ndim(theta))
        if wa.shape != np.shape(theta):
            raise V.InputError(f"weights must have the shape of theta {np.shape(theta)}, got "
                               f"{wa.shape}")
        V.nonnegative("weights", wa)
        w = (wa[np.asarray(mask)] if mask is not None else wa).ravel()
    if t.size == 0:
        raise V.InputError("theta must not be empty (after the mask)")
    wsum = float(w.sum())
    if not wsum > 0:
        raise V.InputError("weights must not all be 0")
    c, s = np.cos(t), np.sin(t)
    xx = float(np.sum(w * c * c)) / wsum
    yy = float(np.sum(w * s * s)) / wsum
    xy = float(np.sum(w * c * s)) / wsum
    tensor = np.array([[xx, xy], [xy, yy]])
    half_diff = math.hypot(0.5 * (xx - yy), xy)
    mid = 0.5 * (xx + yy)
    lam = np.array([mid + half_diff, mid - half_diff])
    direction = (0.5 * math.atan2(2.0 * xy, xx - yy)) % math.pi
    if direction >= math.pi:        # −tiny % π rounds to π, which is direction 0
        direction = 0.0
    return FabricTensor(tensor, lam, 2.0 * (lam[0] - lam[1]) / (lam[0] + lam[1]), direction,
                        int(t.size))


@dataclass(frozen=True)
class AngleHistogram:
    """Histogram of contact angles on [0, 2π).

    Attributes
    ----------
    edges : ndarray, shape (bins + 1,)
        0 .. 2π (radians).
    centres : ndarray, shape (bins,)
    density : ndarray, shape (bins,)
        Per radian; integrates to 1 (1/2π everywhere for an isotropic fabric).
    density_err : ndarray, shape (bins,)
        Poisson error √counts / (n · width).
    counts : ndarray of int64, shape (bins,)
    n : int
    """

    edges: np.ndarray
    centres: np.ndarray
    density: np.ndarray
    density_err: np.ndarray
    counts: np.ndarray
    n: int


def angle_histogram(theta, *, bins=36, mask=None) -> AngleHistogram:
    """Histogram of contact-normal angles wrapped to [0, 2π).

    Parameters
    ----------
    theta : array_like, any shape
        Angles (radians).
    bins : int
        Equal bins on [0, 2π).
    mask : array_like of bool, same shape as theta, optional

    Returns
    -------
    AngleHistogram
    """
    t = _angles(theta, mask)
    nb = V.integer("bins", bins, minimum=1)
    if t.size == 0:
        raise V.InputError("theta must not be empty (after the mask)")
    t = np.mod(t, TWO_PI)
    t = np.where(t >= TWO_PI, 0.0, t)
    edges = np.linspace(0.0, TWO_PI, nb + 1)
    counts = np.histogram(t, bins=edges)[0].astype(np.int64)
    width = np.diff(edges)
    n = int(t.size)
    return AngleHistogram(edges, 0.5 * (edges[:-1] + edges[1:]), counts / (n * width),
                          np.sqrt(counts) / (n * width), counts, n)
