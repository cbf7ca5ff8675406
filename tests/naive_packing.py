"""Slow plain-numpy references for the packing kernels (all pairs, all images)."""

from __future__ import annotations

import itertools

import numpy as np


def energy_forces(positions, radii, box, boundary="periodic", alpha=2.0, gravity=0.0):
    """U, forces (n, 2), virial (2, 2) by brute force over all pairs and images.

    U = Σ (1/α) σ (δ/σ)^α, σ = r_i + r_j (walls: σ = 2r, δ = r − h); gravity −π r² g ŷ.
    """
    x = np.asarray(positions, float)
    r = np.asarray(radii, float)
    L = np.asarray(box, float)
    n = len(r)
    U = 0.0
    F = np.zeros((n, 2))
    W = np.zeros((2, 2))
    images = [(0, 0)]
    if boundary == "periodic":
        k = int(np.ceil(2 * r.max() / L.min())) + 1
        images = list(itertools.product(range(-k, k + 1), repeat=2))
    for i in range(n):
        for j in range(i, n):
            for sx, sy in images:
                if i == j and (sx, sy) <= (0, 0):
                    continue
                d = x[j] + np.array([sx, sy]) * L - x[i]
                dist = np.hypot(*d)
                sig = r[i] + r[j]
                if dist < sig:
                    q = (sig - dist) / sig
                    f = q ** (alpha - 1)
                    U += sig * q ** alpha / alpha
                    nvec = d / dist
                    F[i] -= f * nvec
                    F[j] += f * nvec
                    W += f * np.outer(d, d) / dist
    if boundary == "walls":
        for i in range(n):
            for h, axis, sign in ((x[i, 0], 0, 1), (L[0] - x[i, 0], 0, -1),
                                  (x[i, 1], 1, 1), (L[1] - x[i, 1], 1, -1)):
                if h < r[i]:
                    q = (r[i] - h) / (2 * r[i])
                    f = q ** (alpha - 1)
                    U += 2 * r[i] * q ** alpha / alpha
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
    images = [(0, 0)]
    if boundary == "periodic":
        k = int(np.ceil(2 * r.max() / L.min())) + 1
        images = list(itertools.product(range(-k, k + 1), repeat=2))
    for i in range(n):
        for j in range(i, n):
            for sx, sy in images:
                if i == j and (sx, sy) <= (0, 0):
                    continue
                d = x[j] + np.array([sx, sy]) * L - x[i]
                dist = np.hypot(*d)
                sig = r[i] + r[j]
                if dist < sig:
                    f = sig ** (-kexp) * ((sig - dist) / sig) ** (alpha - 1)
                    nvec = d / dist
                    G[i] += f * nvec
                    G[j] -= f * nvec
                    Gb -= f * d * d / dist
    if boundary == "walls":
        for i in range(n):
            sig = 2 * r[i]
            for h, axis, sign in ((x[i, 0], 0, 1), (L[0] - x[i, 0], 0, -1),
                                  (x[i, 1], 1, 1), (L[1] - x[i, 1], 1, -1)):
                if h < r[i]:
                    f = sig ** (-kexp) * ((r[i] - h) / sig) ** (alpha - 1)
                    G[i, axis] -= sign * f
                    Gb[axis] -= f * h
        m = np.pi * r ** 2
        G[:, 1] += m * gravity
        Gb[1] += np.sum(m * gravity * x[:, 1])
    return G, Gb
