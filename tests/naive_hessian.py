"""Slow, plain-numpy reference routes for the enthalpy Hessian of a disk packing, for the tests.

The enthalpy ℋ = U + p V and its gradient are written out contact by contact (brute force over
every pair and periodic image, no neighbour list); the dense Hessian is the complex-step
derivative of that analytic gradient, exact to rounding, and the phonons of a triangular crystal
are the eigenvalues of its 2x2 dynamical matrices.  Nothing here imports the library, and in
particular none of it shares code with :mod:`packing._newton_kernels`, which it is there to check.
"""

from __future__ import annotations

import itertools
import math

import numpy as np


def _force(sigma, delta, alpha, kexp):
    """Contact-law force f = σ^(−k) (δ/σ)^(α−1), elementwise and complex-safe."""
    return sigma ** (-kexp) * (delta / sigma) ** (alpha - 1.0)


def _energy(sigma, delta, alpha, kexp):
    """Contact energy σ^(1−k) (δ/σ)^α / α, elementwise and complex-safe."""
    return sigma ** (1.0 - kexp) * (delta / sigma) ** alpha / alpha


def _image_shifts(radii, box, periodic):
    """Integer image shifts (k, 2) that can hold a contact; [(0, 0)] with walls."""
    if not periodic:
        return np.zeros((1, 2))
    reach = [int(math.ceil(2.0 * radii.max() / length)) for length in box]  # |r_a| < 2 r_max
    return np.array(list(itertools.product(*[range(-k, k + 1) for k in reach])), dtype=float)


def _wall_gap(x, box, w):
    """Distance of centres x (..., 2) to wall w (0: x = 0, 1: x = L_x, 2: y = 0, 3: y = L_y)."""
    axis, top = divmod(w, 2)
    return box[axis] - x[..., axis] if top else x[..., axis]


def contact_set(positions, radii, box, *, periodic, alpha, kexp, fmin=0.0):
    """The contacts of a state: overlapping pairs (every image) and walls with force >= fmin.

    Parameters
    ----------
    positions : ndarray, shape (n, 2)
        Real disk centres (periodic: in [0, L_x) x [0, L_y); walls: inside the box).
    radii : ndarray, shape (n,)
    box : array_like, shape (2,)
        (L_x, L_y).
    periodic : bool
        Otherwise four walls x = 0, L_x, y = 0, L_y.
    alpha, kexp : float
        Contact law f = σ^(−k) (δ/σ)^(α−1).
    fmin : float
        Contacts with a force below ``fmin`` are left out.

    Returns
    -------
    dict
        ``i``, ``j`` (c,) int pair indices (i <= j; i == j a disk touching its own image, counted
        once), ``shift`` (c, 2) float integer image of j; ``wall_i``, ``wall_w`` (w,) int disk
        and wall (0 left, 1 right, 2 bottom, 3 top; empty when periodic).
    """
    x, r, L = np.asarray(positions, float), np.asarray(radii, float), np.asarray(box, float)
    pairs = []
    for i, j in itertools.combinations_with_replacement(range(len(r)), 2):
        for m in _image_shifts(r, L, periodic):
            if i == j and not (m[0] > 0 or (m[0] == 0 and m[1] > 0)):
                continue
            d = math.sqrt(float(np.sum((x[j] + m * L - x[i]) ** 2)))
            sigma = r[i] + r[j]
            if 0 < d < sigma and _force(sigma, sigma - d, alpha, kexp) >= fmin:
                pairs.append((i, j, m))
    walls = []
    for i, w in itertools.product(range(len(r)), range(4 if not periodic else 0)):
        h = _wall_gap(x[i], L, w)
        if h < r[i] and _force(2.0 * r[i], r[i] - h, alpha, kexp) >= fmin:
            walls.append((i, w))
    return {"i": np.array([p[0] for p in pairs], dtype=int),
            "j": np.array([p[1] for p in pairs], dtype=int),
            "shift": np.array([p[2] for p in pairs], dtype=float).reshape(-1, 2),
            "wall_i": np.array([w[0] for w in walls], dtype=int),
            "wall_w": np.array([w[1] for w in walls], dtype=int)}


def _state(z, positions, dof_disks, scale_mode):
    """Displaced centres X = x0 + u (n, 2) in the undeformed frame and scales E = e^λ (2,)."""
    z = np.asarray(z)
    X = np.array(positions, dtype=z.dtype)
    k = 2 * len(dof_disks)
    X[dof_disks] += z[:k].reshape(-1, 2)
    lam = np.zeros(2, dtype=z.dtype)
    if scale_mode:
        lam = lam + z[k:k + scale_mode]  # one common scale broadcasts to both axes
    return X, np.exp(lam)


def _pairs(X, E, radii, box, c):
    """Pair vectors r = (X_j − X_i + m L) e^λ (c, 2), their lengths d and σ = r_i + r_j (c,)."""
    rv = (X[c["j"]] - X[c["i"]] + c["shift"] * box) * E
    return rv, np.sqrt(rv[:, 0] * rv[:, 0] + rv[:, 1] * rv[:, 1]), radii[c["i"]] + radii[c["j"]]


def enthalpy(z, positions, radii, box, contacts, dof_disks, *, scale_mode, pressure, alpha,
             kexp, gravity=0.0):
    """ℋ(u, λ) = U + p L_x e^{λ_x} L_y e^{λ_y} on a fixed contact set; complex-safe.

    Parameters
    ----------
    z : ndarray, shape (m,)
        Degrees of freedom: (u_ix, u_iy) of each disk of ``dof_disks`` (real lengths), then the
        log box scales (none, one common λ, or λ_x, λ_y by ``scale_mode``).  Every disk sits at
        (x0_i + u_i) e^λ componentwise, with u_i = 0 off ``dof_disks``.
    positions, radii, box
        The undeformed state, as for :func:`contact_set`.
    contacts : dict
        From :func:`contact_set` at the undeformed state.
    dof_disks : ndarray of int, shape (m_d,)
        Moving disks, ascending.
    scale_mode : {0, 1, 2}
    pressure, alpha, kexp, gravity : float
        p; the contact law; g along −y, weight π r² g per disk (walls only).

    Returns
    -------
    scalar
        ℋ in energy units (complex when z is).
    """
    r, L, c = np.asarray(radii, float), np.asarray(box, float), contacts
    X, E = _state(z, positions, dof_disks, scale_mode)
    _, d, sigma = _pairs(X, E, r, L, c)
    total = np.sum(_energy(sigma, sigma - d, alpha, kexp))
    for i, w in zip(c["wall_i"], c["wall_w"]):
        h = _wall_gap(X[i] * E, L * E, w)
        total = total + _energy(2.0 * r[i], r[i] - h, alpha, kexp)
    total = total + gravity * np.sum(math.pi * r * r * X[:, 1] * E[1])
    return total + pressure * L[0] * L[1] * E[0] * E[1]


def gradient(z, positions, radii, box, contacts, dof_disks, *, scale_mode, pressure, alpha,
             kexp, gravity=0.0):
    """∂ℋ/∂z, shape (m,), analytic and complex-safe; arguments as for :func:`enthalpy`.

    With r = (X_j − X_i + m L) e^λ a pair's vector and ∂U/∂r = −f r/d: ∂/∂u_j = e^λ ∂U/∂r =
    −∂/∂u_i and ∂/∂λ_a = r_a ∂U/∂r_a.  A wall gap h ∝ e^{λ_a} gives ∂U/∂h = −f, ∂h/∂u = ±e^λ,
    ∂/∂λ_a = −f h.  A common scale sums the two λ components.
    """
    r, L, c = np.asarray(radii, float), np.asarray(box, float), contacts
    X, E = _state(z, positions, dof_disks, scale_mode)
    gu = np.zeros(X.shape, dtype=X.dtype)
    rv, d, sigma = _pairs(X, E, r, L, c)
    dU_dr = -(_force(sigma, sigma - d, alpha, kexp) / d)[:, None] * rv
    np.add.at(gu, c["j"], dU_dr * E)
    np.add.at(gu, c["i"], -dU_dr * E)
    glam = np.sum(dU_dr * rv, axis=0)
    for i, w in zip(c["wall_i"], c["wall_w"]):
        axis, top = divmod(w, 2)
        h = _wall_gap(X[i] * E, L * E, w)
        f = _force(2.0 * r[i], r[i] - h, alpha, kexp)
        gu[i, axis] += f * E[axis] if top else -f * E[axis]
        glam[axis] += -f * h
    weight = gravity * math.pi * r * r
    gu[:, 1] += weight * E[1]
    glam[1] += np.sum(weight * X[:, 1] * E[1])
    glam = glam + pressure * L[0] * L[1] * E[0] * E[1]
    box_part = [[], [glam[0] + glam[1]], list(glam)][scale_mode]
    return np.concatenate([gu[dof_disks].ravel(), np.array(box_part, dtype=gu.dtype)])


def dense_hessian(positions, radii, box, *, periodic, scale_mode, pressure, alpha, kexp,
                  gravity=0.0, live=None, fmin=0.0, h=1e-20):
    """Dense Hessian of ℋ at the undeformed state, by the complex step on :func:`gradient`.

    Parameters
    ----------
    positions, radii, box, periodic, alpha, kexp, fmin
        As for :func:`contact_set` (the contact set is fixed at the undeformed state).
    scale_mode : {0, 1, 2}
        Box degrees of freedom: none, one common log scale, λ_x and λ_y.
    pressure, gravity : float
        As for :func:`enthalpy`.
    live : ndarray of bool, shape (n,), optional
        The moving disks; default every disk with a kept contact (walls included).
    h : float
        Complex step (column k is Im ∇ℋ(i h e_k) / h).

    Returns
    -------
    H : ndarray, shape (m, m)
        Symmetrised real Hessian, m = 2 len(dof_disks) + scale_mode; rows (u_ix, u_iy) of each
        dof disk in order, then λ (scale_mode 1) or λ_x, λ_y (2).
    dof_disks : ndarray of int, shape (m_d,)
        The moving disks, ascending.
    """
    if gravity and periodic:
        raise ValueError("gravity needs walls")
    c = contact_set(positions, radii, box, periodic=periodic, alpha=alpha, kexp=kexp, fmin=fmin)
    if live is None:
        live = np.zeros(len(radii), dtype=bool)
        live[np.concatenate([c["i"], c["j"], c["wall_i"]])] = True
    dof_disks = np.flatnonzero(live)
    m = 2 * dof_disks.size + scale_mode
    H = np.empty((m, m))
    for k in range(m):
        z = np.zeros(m, dtype=complex)
        z[k] = 1j * h
        H[:, k] = gradient(z, positions, radii, box, c, dof_disks, scale_mode=scale_mode,
                           pressure=pressure, alpha=alpha, kexp=kexp, gravity=gravity).imag / h
    return 0.5 * (H + H.T), dof_disks


def triangular_crystal(n_x, n_y, spacing):
    """A perfect triangular lattice of n_x n_y sites in a periodic box.

    Parameters
    ----------
    n_x, n_y : int
        Sites per row and rows (n_y even, so that the box is a period of the lattice).
    spacing : float
        Nearest-neighbour distance a.

    Returns
    -------
    positions : ndarray, shape (n_x n_y, 2)
        Row k at y = (k + ½) a √3/2, x = (i + ¼ + ½ (k mod 2)) a: odd rows offset by a/2.
    box : ndarray, shape (2,)
        (n_x a, n_y a √3/2).
    """
    if n_y % 2:
        raise ValueError("n_y must be even")
    k, i = np.divmod(np.arange(n_x * n_y), n_x)
    x = (i + 0.25 + 0.5 * (k % 2)) * spacing
    y = (k + 0.5) * spacing * math.sqrt(3.0) / 2.0
    return np.column_stack([x, y]), np.array([n_x * spacing, n_y * spacing * math.sqrt(3) / 2])


def triangular_phonons(n_x, n_y, spacing, diameter, alpha, kexp):
    """Sorted eigenvalues (2 n_x n_y,) of the fixed-box Hessian of :func:`triangular_crystal`.

    Monodisperse disks of the given diameter σ, a < σ < √3 a (six overlapping neighbours,
    none further), unit masses.  D(q) = Σ_j (1 − cos q·a_j) K_j over the six neighbour vectors,
    K_j = k_n n nᵀ − (f/a)(I − n nᵀ).  Wave vectors: with a_1 = a(1, 0), a_2 = a(½, √3/2) the
    box periods are T_1 = n_x a_1 and T_2 = n_y a_2 − (n_y/2) a_1 (lattice vectors), so a Bloch
    wave e^{iq·R} fits the box iff q = 2π (m_x/L_x, m_y/L_y), integer m.  Two such q give the same
    wave iff they differ by a reciprocal vector, in m: k_1 (n_x, −n_y/2) + k_2 (0, n_y).  In the
    window 0 <= m_x < n_x, 0 <= m_y < n_y a difference has |Δm_x| < n_x, so k_1 = 0, then
    |Δm_y| < n_y, so k_2 = 0: its n_x n_y waves are distinct, one per site, hence all of them.
    """
    a, sigma = float(spacing), float(diameter)
    if not a < sigma < math.sqrt(3.0) * a:
        raise ValueError("need spacing < diameter < sqrt(3) spacing")
    xi = (sigma - a) / sigma
    f = sigma ** (-kexp) * xi ** (alpha - 1.0)
    kn = (alpha - 1.0) * sigma ** (-kexp - 1.0) * xi ** (alpha - 2.0)
    angle = np.pi / 3.0 * np.arange(6)
    nv = np.column_stack([np.cos(angle), np.sin(angle)])
    nn = nv[:, :, None] * nv[:, None, :]
    K = kn * nn - (f / a) * (np.eye(2) - nn)
    _, box = triangular_crystal(n_x, n_y, a)
    mx, my = np.meshgrid(np.arange(n_x), np.arange(n_y), indexing="ij")
    q = 2.0 * np.pi * np.column_stack([mx.ravel() / box[0], my.ravel() / box[1]])
    D = np.einsum("qj,jab->qab", 1.0 - np.cos(a * q @ nv.T), K)
    return np.sort(np.linalg.eigvalsh(D).ravel())
