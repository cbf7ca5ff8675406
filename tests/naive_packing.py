"""Slow plain-numpy references for the packing kernels (all pairs, all images)."""

from __future__ import annotations

import itertools

import numpy as np


def _overlapping_pairs(x, r, L, boundary):
    """(i, j, d, dist, σ) of every overlapping pair and periodic image, all pairs, i <= j (a
    disk with its own image too); d is the vector from i to the image of j."""
    images = [(0, 0)]
    if boundary == "periodic":
        k = int(np.ceil(2 * r.max() / L.min())) + 1
        images = list(itertools.product(range(-k, k + 1), repeat=2))
    for i in range(len(r)):
        for j in range(i, len(r)):
            for sx, sy in images:
                if i == j and (sx, sy) <= (0, 0):
                    continue
                d = x[j] + np.array([sx, sy]) * L - x[i]
                dist = np.hypot(*d)
                sig = r[i] + r[j]
                if dist < sig:
                    yield i, j, d, dist, sig


def _wall_overlaps(x, r, L):
    """(i, h, axis, sign) of every disk–wall overlap of a walled box [0, L_x] × [0, L_y]: h the
    distance to the wall, sign the direction of the wall's push along ``axis``."""
    for i in range(len(r)):
        for h, axis, sign in ((x[i, 0], 0, 1), (L[0] - x[i, 0], 0, -1),
                              (x[i, 1], 1, 1), (L[1] - x[i, 1], 1, -1)):
            if h < r[i]:
                yield i, h, axis, sign


def energy_forces(positions, radii, box, boundary="periodic", alpha=2.0, gravity=0.0,
                  scaled=False):
    """U, forces (n, 2), virial (2, 2) by brute force over all pairs and images.

    U = Σ (1/α) (δ/σ)^α (O'Hern et al. 2003), or Σ (1/α) σ (δ/σ)^α when ``scaled``;
    σ = r_i + r_j (walls: σ = 2r, δ = r − h); gravity −π r² g ŷ.
    """
    k_s = 1.0 if scaled else 0.0  # power of σ multiplying each contact's energy
    x = np.asarray(positions, float)
    r = np.asarray(radii, float)
    L = np.asarray(box, float)
    n = len(r)
    U = 0.0
    F = np.zeros((n, 2))
    W = np.zeros((2, 2))
    for i, j, d, dist, sig in _overlapping_pairs(x, r, L, boundary):
        q = (sig - dist) / sig
        f = sig ** (k_s - 1) * q ** (alpha - 1)
        U += sig ** k_s * q ** alpha / alpha
        nvec = d / dist
        F[i] -= f * nvec
        F[j] += f * nvec
        W += f * np.outer(d, d) / dist
    if boundary == "walls":
        for i, h, axis, sign in _wall_overlaps(x, r, L):
            q = (r[i] - h) / (2 * r[i])
            f = (2 * r[i]) ** (k_s - 1) * q ** (alpha - 1)
            U += (2 * r[i]) ** k_s * q ** alpha / alpha
            F[i, axis] += sign * f
            W[axis, axis] += f * h
        m = np.pi * r ** 2
        U += np.sum(m * gravity * x[:, 1])
        F[:, 1] -= m * gravity
        W[1, 1] -= np.sum(m * gravity * x[:, 1])
    return U, F, W


def rattlers(positions, radii, box, boundary="periodic"):
    """Iterative rattler mask by the rule of docs/physics.md §4, written plainly."""
    x = np.asarray(positions, float)
    r = np.asarray(radii, float)
    L = np.asarray(box, float)
    n = len(r)
    dirs = [[] for _ in range(n)]  # (angle, partner) per disk; partner -1 for walls
    images = [(0, 0)]
    if boundary == "periodic":
        k = int(np.ceil(2 * r.max() / L.min())) + 1
        images = list(itertools.product(range(-k, k + 1), repeat=2))
    for i in range(n):
        for j in range(n):
            for sx, sy in images:
                if i == j and (sx, sy) == (0, 0):
                    continue
                d = x[j] + np.array([sx, sy]) * L - x[i]
                if np.hypot(*d) < r[i] + r[j]:
                    dirs[i].append((np.arctan2(d[1], d[0]), j))
        if boundary == "walls":
            for h, ang in ((x[i, 0], np.pi), (L[0] - x[i, 0], 0.0),
                           (x[i, 1], -np.pi / 2), (L[1] - x[i, 1], np.pi / 2)):
                if h < r[i]:
                    dirs[i].append((ang, -1))
    rat = np.zeros(n, bool)
    while True:
        new = rat.copy()
        for i in range(n):
            if rat[i]:
                continue
            angs = sorted(a for a, j in dirs[i] if j < 0 or not rat[j])
            if len(angs) < 3:
                new[i] = True
                continue
            gaps = np.diff(angs + [angs[0] + 2 * np.pi])
            if gaps.max() > np.pi:
                new[i] = True
        if (new == rat).all():
            return rat
        rat = new


def _pair_forces(x, r, L, alpha, scaled):
    """Vectorised all-pairs forces (n, 2), minimum image (needs L > 2 σ_max), and the list of
    overlapping pairs (i, j, f, unit normal i → j, distance)."""
    d = x[None, :, :] - x[:, None, :]
    d -= np.round(d / L) * L
    dist = np.hypot(d[..., 0], d[..., 1])
    sig = r[:, None] + r[None, :]
    iu = np.triu_indices(len(r), 1)
    on = dist[iu] < sig[iu]
    i, j = iu[0][on], iu[1][on]
    dd, sg = dist[i, j], sig[i, j]
    q = (sg - dd) / sg
    f = (sg if scaled else 1.0) / sg * q ** (alpha - 1)
    nv = d[i, j] / dd[:, None]
    F = np.zeros_like(x)
    np.add.at(F, i, -f[:, None] * nv)
    np.add.at(F, j, f[:, None] * nv)
    return F, (i, j, f, nv, dd)


def fire_minimize(positions, radii, box, *, alpha=2.0, scaled=False, ftol=1e-13,
                  max_steps=200_000, dt0=0.02):
    """Plain FIRE (Bitzek et al. 2006, the original rules) at a fixed periodic box, all pairs.

    Minimises U = Σ (1/α) σ^s (δ/σ)^α (s = 1 if ``scaled`` else 0) over the positions until
    max_i |F_i| <= ftol · ⟨f⟩.  Slow and simple on purpose: an independent route to a packing
    balanced under a chosen law.  Returns (positions wrapped into the box, residual
    max|F|/⟨f⟩, steps).
    """
    x = np.array(positions, float)
    r = np.asarray(radii, float)
    L = np.asarray(box, float)
    assert L.min() > 2 * 2 * r.max(), "minimum image needs L > 2 sigma_max"
    v = np.zeros_like(x)
    dt, dtmax, a, npos = dt0, 10 * dt0, 0.1, 0
    F, c = _pair_forces(x, r, L, alpha, scaled)
    res = np.inf
    for step in range(max_steps):
        fbar = c[2].mean() if c[2].size else 0.0
        res = np.abs(np.hypot(F[:, 0], F[:, 1])).max() / fbar if fbar > 0 else np.inf
        if res <= ftol:
            break
        P = np.sum(F * v)
        if P > 0:
            vn, fn = np.linalg.norm(v), np.linalg.norm(F)
            v = (1 - a) * v + a * vn * F / fn
            npos += 1
            if npos > 5:
                dt, a = min(1.1 * dt, dtmax), 0.99 * a
        else:
            v[:] = 0.0
            dt, a, npos = 0.5 * dt, 0.1, 0
        v += dt * F  # semi-implicit Euler, unit mass
        x += dt * v
        F, c = _pair_forces(x, r, L, alpha, scaled)
    return x - np.floor(x / L) * L, float(res), step


def enthalpy_gradient(positions, radii, box, boundary="periodic", alpha=2.0, kexp=0.0,
                      pressure=0.0, gravity=0.0):
    """∂ℋ/∂u_i (n, 2) and ∂ℋ/∂λ_a (2,) of ℋ = U + p V by brute force, for the general law
    f = σ^(−k) (δ/σ)^(α−1) (u: real displacements at fixed box, λ_a: log box scales with the
    disks moving affinely; walls at 0 stay, at L_a move).

    ∂ℋ/∂u_i = −F_i, ∂ℋ/∂λ_a = −Σ_c f r_a²/d (pairs) − Σ f h (walls) + m g y (gravity) + p V.
    """
    x = np.asarray(positions, float)
    r = np.asarray(radii, float)
    L = np.asarray(box, float)
    n = len(r)
    G = np.zeros((n, 2))
    Gb = np.full(2, pressure * L[0] * L[1])
    for i, j, d, dist, sig in _overlapping_pairs(x, r, L, boundary):
        f = sig ** (-kexp) * ((sig - dist) / sig) ** (alpha - 1)
        nvec = d / dist
        G[i] += f * nvec
        G[j] -= f * nvec
        Gb -= f * d * d / dist
    if boundary == "walls":
        for i, h, axis, sign in _wall_overlaps(x, r, L):
            sig = 2 * r[i]
            f = sig ** (-kexp) * ((r[i] - h) / sig) ** (alpha - 1)
            G[i, axis] -= sign * f
            Gb[axis] -= f * h
        m = np.pi * r ** 2
        G[:, 1] += m * gravity
        Gb[1] += np.sum(m * gravity * x[:, 1])
    return G, Gb
