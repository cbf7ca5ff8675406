"""Slow, plain-numpy reference implementations for the tests of ``stats`` and ``forces``.

Each one takes a different route from the fast code: explicit Python loops, a dense 4x4 solve,
SVD null spaces, brute-force O(n²) distances.  None of them imports the library.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.linalg import null_space
from scipy.special import digamma, gamma

TWO_PI = 2.0 * math.pi


def forward(forces, theta):
    """Loads and ccw-sorted angles/forces by Python loops (θ wrapped with math.fmod)."""
    n = len(forces)
    wx = np.zeros(n)
    wy = np.zeros(n)
    ts = np.zeros((n, 4))
    fs = np.zeros((n, 4))
    for g in range(n):
        rows = []
        for f, t in zip(forces[g], theta[g]):
            t = math.fmod(t, TWO_PI)
            if t < 0:
                t += TWO_PI
            if t >= TWO_PI:
                t = 0.0
            rows.append((t, f))
            wx[g] += 0.5 * f * abs(math.cos(t))
            wy[g] += 0.5 * f * abs(math.sin(t))
        rows.sort(key=lambda r: r[0])
        ts[g] = [r[0] for r in rows]
        fs[g] = [r[1] for r in rows]
    return wx, wy, ts, fs


def system_matrix(theta):
    """The 4x4 matrices M = [cos θ; sin θ; |cos θ|; |sin θ|] (..., 4, 4) of angle sets (..., 4):
    M f = (0, 0, 2 w_x, 2 w_y) for balanced forces f with loads w."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c, s, np.abs(c), np.abs(s)], axis=-2)


def loads(theta, f):
    """(w_x, w_y) = ½ Σ f |cos θ|, ½ Σ f |sin θ| (..., 2) of forces f at angles theta (..., 4)."""
    return np.stack([0.5 * (f * np.abs(np.cos(theta))).sum(-1),
                     0.5 * (f * np.abs(np.sin(theta))).sum(-1)], axis=-1)


def iso_angles(rng, n, theta_min=math.pi / 3):
    """Isotropic angle sets (n, 4), ccw from a uniform first contact, flat gaps >= theta_min:
    gaps theta_min + (2π − 4 theta_min) Dirichlet(1, 1, 1, 1), wrapped to [0, 2π)."""
    span = TWO_PI - 4 * theta_min
    gaps = theta_min + span * rng.dirichlet(np.ones(4), size=n)
    th = rng.uniform(0, TWO_PI, n)[:, None] + np.concatenate(
        [np.zeros((n, 1)), np.cumsum(gaps[:, :3], axis=1)], axis=1)
    return np.mod(th, TWO_PI)


def brute_step(logp_fn, n, seed, coarse, h, f_max, box=14.0, theta_min=math.pi / 3):
    """One recursion step by brute force: theta ~ G (isotropic), (w_x, w_y) ~ U[0, box]², the dense
    4x4 solve, keep f >= 0 (Psi), weight Upsilon = Π sqrt(P(f_i)) (paper Eqs. (conneqn),
    (colleq); the measure Dg taken literally, flat in the loads).

    ``coarse`` (nb,) is the coarse bin of each fine bin of width ``h`` on [0, f_max) (the last
    coarse bin also takes f >= f_max).  Returns the coarse-bin masses of the next P, their errors,
    <f>, and log Z with its error, Z = E_theta ∫ Psi Upsilon dw (box area times the mean weight).
    """
    rng = np.random.default_rng(seed)
    nb = coarse.size
    out = []
    for _ in range(n // 200_000):
        th = iso_angles(rng, 200_000, theta_min)
        w = rng.uniform(0, box, (200_000, 2))
        f = dense_inverse(w[:, 0], w[:, 1], th)
        ok = np.all(f >= 0, axis=1)
        wt = np.where(ok, np.exp(0.5 * logp_fn(np.where(ok[:, None], f, 0.0)).sum(1)), 0.0)
        out.append((f, wt))
    f = np.concatenate([o[0] for o in out])
    wt = np.concatenate([o[1] for o in out])
    nc = coarse.max() + 1
    kf = np.minimum((f / h).astype(np.int64), nb - 1)
    cb = np.where(f < f_max, coarse[np.clip(kf, 0, nb - 1)], nc - 1)
    # per-sample contributions to each coarse bin (ratio estimator, iid samples)
    a = np.zeros((f.shape[0], nc))
    for i in range(4):
        np.add.at(a, (np.arange(f.shape[0]), cb[:, i]), 0.25 * wt)
    W = wt.sum()
    mass = a.sum(0) / W
    err = np.sqrt(((a - mass * wt[:, None]) ** 2).sum(0)) / W
    mean = (wt * f.mean(1)).sum() / W
    zs = wt * box * box
    logz = math.log(zs.mean())
    logz_err = zs.std() / math.sqrt(zs.size) / zs.mean()
    return mass, err, mean, logz, logz_err


def dense_inverse(wx, wy, theta):
    """Forces from g by numpy.linalg.solve of the 4x4 system (only off the singular families)."""
    a = system_matrix(theta)
    rhs = np.stack([np.zeros_like(wx), np.zeros_like(wx), 2 * wx, 2 * wy], axis=1)
    return np.linalg.solve(a, rhs[..., None])[..., 0]


def min_norm_balanced(wx, wy, theta, rcond=1e-10):
    """Minimum-norm least-squares balanced forces: f = N c, N = SVD null space of the balance
    rows, c = lstsq(B N, 2w).  One grain at a time."""
    out = np.zeros((len(wx), 4))
    for g in range(len(wx)):
        c, s = np.cos(theta[g]), np.sin(theta[g])
        nb = null_space(np.vstack([c, s]))
        b = np.vstack([np.abs(c), np.abs(s)])
        coef = np.linalg.lstsq(b @ nb, 2 * np.array([wx[g], wy[g]]), rcond=rcond)[0]
        out[g] = nb @ coef
    return out


def extreme_rays(theta):
    """Extreme rays of {f >= 0 : A f = 0} by enumerating the four 3-contact circuits (SVD null
    vector of each 2x3 block) and keeping those that can be made >= 0.  Returns a list per grain of
    unit 4-vectors."""
    out = []
    for g in range(len(theta)):
        c, s = np.cos(theta[g]), np.sin(theta[g])
        rays = []
        for triple in itertools.combinations(range(4), 3):
            idx = list(triple)
            v = null_space(np.vstack([c[idx], s[idx]]))
            if v.shape[1] != 1:
                continue
            v = v[:, 0]
            if np.all(v <= 1e-12):
                v = -v
            if np.all(v >= -1e-12):
                full = np.zeros(4)
                full[idx] = v
                rays.append(full / np.linalg.norm(full))
        out.append(rays)
    return out


def kl_entropy(points, k, norm="euclidean", periods=None):
    """Kozachenko–Leonenko entropy with brute-force O(n²) minimum-image distances."""
    x = np.asarray(points, dtype=float)
    n, d = x.shape
    per = np.zeros(d) if periods is None else np.asarray(periods, dtype=float)
    eps = np.empty(n)
    for i in range(n):
        diff = np.abs(x - x[i])
        for j in range(d):
            if per[j] > 0:
                diff[:, j] = np.minimum(diff[:, j] % per[j], per[j] - diff[:, j] % per[j])
        if norm == "euclidean":
            dist = np.sqrt(np.sum(diff * diff, axis=1))
        else:
            dist = np.max(diff, axis=1)
        dist = np.sort(np.delete(dist, i))
        eps[i] = dist[k - 1]
    if norm == "euclidean":
        logv = math.log(math.pi ** (d / 2) / gamma(d / 2 + 1))
    else:
        logv = d * math.log(2.0)
    return digamma(n) - digamma(k) + logv + d * np.mean(np.log(eps))


def log_density_1d(sample, at, in_sample, k, transform="log"):
    """1-D k-NN log density by sorting all distances for each query."""
    s = np.log(sample) if transform == "log" else np.asarray(sample, float)
    q = np.log(at) if transform == "log" else np.asarray(at, float)
    m = len(s)
    out = np.empty(len(q))
    for i, x in enumerate(q):
        d = np.abs(s - x)
        if in_sample[i]:
            j = int(np.flatnonzero(s == x)[0])
            d = np.delete(d, j)
            base = digamma(m)
        else:
            base = digamma(m + 1)
        eps = np.sort(d)[k - 1]
        out[i] = digamma(k) - base - math.log(2 * eps) - (x if transform == "log" else 0.0)
    return out


def histogram(values, edges):
    """Counts per bin by a Python loop (last bin closed, like numpy.histogram)."""
    counts = np.zeros(len(edges) - 1, dtype=np.int64)
    for v in values:
        for b in range(len(edges) - 1):
            last = b == len(edges) - 2
            if edges[b] <= v < edges[b + 1] or (last and v == edges[b + 1]):
                counts[b] += 1
                break
    return counts


def fabric(theta, weights=None):
    """⟨n ⊗ n⟩ by a Python loop."""
    t = np.ravel(theta)
    w = np.ones_like(t) if weights is None else np.ravel(weights)
    m = np.zeros((2, 2))
    for ti, wi in zip(t, w):
        n = np.array([math.cos(ti), math.sin(ti)])
        m += wi * np.outer(n, n)
    return m / w.sum()


# -- forces under gravity (tests/test_gravity.py) ---------------------------------------------
def pocket_stack(r=0.5, R=0.5, g=1e-3, p=1e-3, height=None):
    """Hand-solved forces of two disks of radius ``r`` on the floor of a box of width 4r (each
    touching a side wall and the other) and a disk of radius ``R`` resting in their pocket.

    Derivation (gravity g along −y, masses m = π r², top disk M = π R²; h = √((r+R)² − r²) the
    height of the top centre above the bottom centres; c the force between the two bottom
    disks, a the x part of a pocket contact):
      top disk:  2 f h/(r+R) = M g                 -> f = M g (r+R) / (2h)
      bottom:    floor F = m g + f h/(r+R) = m g + M g/2;  side wall S = c + a, a = f r/(r+R)
      virial:    2 p V = r (2S + 2F) + 2r c + 2 f (r+R)   (|r_c| = r for wall contacts)
                 -> c = (2pV − 2r a − 2r F − 2f(r+R)) / (4r)
    Returns (positions (3, 2), radii (3,), box, forces dict by name).  ``height`` is the box
    height (default: 1 above the top disk, so that the top wall is not touched).
    """
    h = math.sqrt((r + R) ** 2 - r ** 2)
    pos = np.array([[r, r], [3 * r, r], [2 * r, r + h]])
    rad = np.array([r, r, R])
    Ly = (r + h + R + 1.0) if height is None else height
    box = (4 * r, Ly)
    m, M = math.pi * r * r * g, math.pi * R * R * g
    f = M * (r + R) / (2 * h)
    F = m + M / 2
    a = f * r / (r + R)
    V = box[0] * box[1]
    c = (2 * p * V - 2 * r * a - 2 * r * F - 2 * f * (r + R)) / (4 * r)
    return pos, rad, box, dict(pocket=f, floor=F, side=c + a, middle=c)


def dense_solve(positions, radii, box, i, j, normal, distance, gravity, pressure):
    """Minimum-norm forces of a walled network under gravity by a dense ``numpy.linalg.lstsq``.

    The equilibrium matrix is assembled here by Python loops from its definition: for every
    contact c (disks i < j, or j = −1 − w for wall w) with unit normal n from i to j, disk i is
    pushed by −f n and disk j by +f n; each disk k must be pushed up by its weight π r_k² g;
    one more row fixes the virial pressure (1/2V) Σ_c f_c d_c.  Every disk listed must be held
    (callers pass backbone disks only).  Returns (forces (m,), A (M, m), b (M,)).
    """
    n = len(radii)
    m = len(i)
    A = np.zeros((2 * n + 1, m))
    b = np.zeros(2 * n + 1)
    for c in range(m):
        for ax in range(2):
            A[2 * i[c] + ax, c] -= normal[c][ax]
            if j[c] >= 0:
                A[2 * j[c] + ax, c] += normal[c][ax]
        A[2 * n, c] = distance[c] / (2.0 * box[0] * box[1])
    for k in range(n):
        b[2 * k + 1] = math.pi * radii[k] ** 2 * gravity
    b[2 * n] = pressure
    f = np.linalg.lstsq(A, b, rcond=None)[0]
    return f, A, b


def weight_above(positions, radii, gravity, y, *, by="bottom"):
    """Σ π r² g over the disks wholly above the line y (bottom edge y_k − r_k > y), or with the
    centre above it (``by="centre"``), by a Python loop."""
    tot = 0.0
    for (x, yk), rk in zip(positions, radii):
        low = yk - rk if by == "bottom" else yk
        if low > y:
            tot += math.pi * rk * rk * gravity
    return tot


def weight_rattlers(n, a, b, normal, tol=1e-12):
    """Rattlers under gravity along −y by non-negative least squares, repeated over all disks
    until nothing changes: disk i is held when nnls finds f >= 0 with Σ_c f_c (−n_c) = ŷ to
    ``tol`` over its contacts with held disks and walls, and not all of them have n_x = 0."""
    from scipy.optimize import nnls

    rattler = np.zeros(n, dtype=bool)
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if rattler[i]:
                continue
            dirs = []
            for c in range(len(a)):
                if a[c] == i and (b[c] < 0 or not rattler[b[c]]):
                    dirs.append(-np.asarray(normal[c], dtype=float))
                elif b[c] == i and not rattler[a[c]]:
                    dirs.append(np.asarray(normal[c], dtype=float))
            held = bool(dirs) and any(d[0] != 0.0 for d in dirs)
            if held:
                _, res = nnls(np.array(dirs).T, np.array([0.0, 1.0]))
                held = res < tol
            if not held:
                rattler[i] = True
                changed = True
    return rattler


def balance_matrix(backbone, contacts, i, j, normal):
    """Dense force-balance matrix (2 N', N_c) by a Python loop over the contacts.

    Row 2k (2k + 1) is the x (y) net force on disk ``backbone[k]``, column q the force of contact
    ``contacts[q]`` between disks ``i[c]`` and ``j[c]`` (``j[c] < 0``: a wall) with unit normal
    ``normal[c]`` pointing from i to j.  A compressive force f pushes i by −f n and j by +f n
    (docs/physics.md §5); a disk touching its own periodic image gets both (a zero column).
    """
    row = {}
    for k, d in enumerate(backbone):
        row[int(d)] = k
    B = np.zeros((2 * len(backbone), len(contacts)))
    for q, c in enumerate(contacts):
        nx, ny = float(normal[c][0]), float(normal[c][1])
        a = row.get(int(i[c]))
        if a is not None:
            B[2 * a, q] -= nx
            B[2 * a + 1, q] -= ny
        if j[c] >= 0:
            b = row.get(int(j[c]))
            if b is not None:
                B[2 * b, q] += nx
                B[2 * b + 1, q] += ny
    return B


def fne_polytope_sample(A, b, n, rng, tol=1e-12):
    """n independent uniform draws (n, N_c) from the polytope {f : A f = b, f ≥ 0} of dimension
    k = 1 or 2 (A dense, M × N_c, full row rank), by exact geometry and rejection.

    The null space Z of A (SVD, scipy's ``null_space``) and the least-squares solution f₀ write
    the polytope as {x ∈ ℝ^k : f₀ + Z x ≥ 0}.  Its vertices are the feasible points where k of
    the lines f₀_c + Z_c x = 0 meet (each line alone for k = 1, every pair for k = 2); x is
    drawn uniformly in their bounding box and kept where every force is ≥ 0.
    """
    Z = null_space(A)
    k = Z.shape[1]
    assert k in (1, 2), k
    f0 = np.linalg.lstsq(A, b, rcond=None)[0]
    scale = np.abs(f0).max()
    vertices = []
    for rows in itertools.combinations(range(Z.shape[0]), k):
        M = Z[list(rows)]
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        x = np.linalg.solve(M, -f0[list(rows)])
        if np.all(f0 + Z @ x >= -tol * scale):
            vertices.append(x)
    vertices = np.array(vertices)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    out = []
    while sum(len(o) for o in out) < n:
        x = lo + (hi - lo) * rng.random((4 * n, k))
        f = f0 + x @ Z.T
        out.append(f[np.all(f >= 0, axis=1)])
    return np.concatenate(out)[:n]

def harmonic_hessian(positions, radii, box):
    """Dense Hessian (2n, 2n) of U = Σ ½ (δ/σ)² (the default law) over the overlapping pairs of
    a periodic packing, plain loops: K = n nᵀ/σ² − δ/(σ² r) (I − n nᵀ) per contact."""
    x = np.asarray(positions, float)
    n = x.shape[0]
    L = np.asarray(box, float)
    H = np.zeros((2 * n, 2 * n))
    for i in range(n):
        for j in range(i + 1, n):
            d = x[j] - x[i]
            d -= L * np.round(d / L)
            r = math.hypot(d[0], d[1])
            sig = radii[i] + radii[j]
            if r >= sig:
                continue
            u = d / r
            nn = np.outer(u, u)
            K = nn / sig ** 2 - (sig - r) / (sig ** 2 * r) * (np.eye(2) - nn)
            a, b = slice(2 * i, 2 * i + 2), slice(2 * j, 2 * j + 2)
            H[a, a] += K
            H[b, b] += K
            H[a, b] -= K
            H[b, a] -= K
    return H


def unit_rays(theta):
    """The two extreme rays of one angle set's cone (:func:`extreme_rays`) scaled to unit force
    sum: (r1, r2), r1 the ray that leaves out the first or the third contact of ``theta``."""
    rays = [r / r.sum() for r in extreme_rays(np.asarray(theta, float)[None, :])[0]]
    r1 = next(r for r in rays if abs(r[0]) < 1e-9 or abs(r[2]) < 1e-9)
    r2 = next(r for r in rays if abs(r[1]) < 1e-9 or abs(r[3]) < 1e-9)
    return r1, r2


def load_pit(theta, forces, logp_fn, mu, beta=(0.0, 0.0), nt=2001, ns=401):
    """The Rosenblatt transform (u_T, u_s) of one grain's loads under ρ(T, s | θ) ∝
    T Υ(T c(s)) e^{−T β·u(s)} by Simpson's rule on fine uniform grids (T to T_obs + 50/μ,
    μ the slowest decay of the integrand along T).

    The rays are :func:`unit_rays`; ``logp_fn`` maps forces to log P.  At the default grids the
    result is within ~1e-5 of grids three times finer.
    """
    from scipy.integrate import simpson

    theta = np.asarray(theta, float)
    r1, r2 = unit_rays(theta)
    ab = np.linalg.lstsq(np.stack([r1, r2], axis=1), np.asarray(forces, float), rcond=None)[0]
    t_obs = float(ab.sum())
    s_obs = float(ab[0] / t_obs)
    c, s = np.abs(np.cos(theta)), np.abs(np.sin(theta))
    bu1 = beta[0] * 0.5 * (r1 @ c) + beta[1] * 0.5 * (r1 @ s)
    bu2 = beta[0] * 0.5 * (r2 @ c) + beta[1] * 0.5 * (r2 @ s)

    def log_f(t, sv):
        t, sv = np.meshgrid(t, sv, indexing="ij")
        out = -t * (sv * bu1 + (1 - sv) * bu2)
        for i in range(4):
            out += 0.5 * logp_fn(t * (sv * r1[i] + (1 - sv) * r2[i]))
        return out

    def g_of_t(t):  # ∫ ds over [0, 1] at each t, in chunks
        sv = np.linspace(0.0, 1.0, ns)
        return np.concatenate([simpson(np.exp(log_f(t[k:k + 500], sv)), x=sv, axis=1)
                               for k in range(0, t.size, 500)])

    t_lo = np.linspace(0.0, t_obs, nt)
    t_hi = np.linspace(t_obs, t_obs + 50.0 / mu, 4 * nt + 1)
    lo = simpson(t_lo * g_of_t(t_lo), x=t_lo)
    hi = simpson(t_hi * g_of_t(t_hi), x=t_hi)
    s_lo = np.linspace(0.0, s_obs, ns)
    s_hi = np.linspace(s_obs, 1.0, ns)
    c0 = simpson(np.exp(log_f(np.array([t_obs]), s_lo))[0], x=s_lo)
    c1 = simpson(np.exp(log_f(np.array([t_obs]), s_hi))[0], x=s_hi)
    return lo / (lo + hi), c0 / (c0 + c1), t_obs, s_obs


def load_cdf_mc(theta, logp_fn, t_values, beta=(0.0, 0.0), n=1_000_000, seed=0):
    """Monte Carlo of the force-sum CDF F(T ≤ t | θ) at ``t_values``, in the cone coordinates
    (a, b) themselves: a, b ~ Exp(½) i.i.d., weight Υ(a r1 + b r2) e^{−β·w} / q(a, b), the flat
    measure dw_x dw_y ∝ da db taken literally (no Jacobian T written out).  Returns the
    estimates and their standard errors (delta method of the weighted mean)."""
    rng = np.random.default_rng(seed)
    theta = np.asarray(theta, float)
    r1, r2 = unit_rays(theta)
    c, s = np.abs(np.cos(theta)), np.abs(np.sin(theta))
    lam = 0.5
    a = rng.exponential(1 / lam, n)
    b = rng.exponential(1 / lam, n)
    f = a[:, None] * r1 + b[:, None] * r2
    wx, wy = 0.5 * f @ c, 0.5 * f @ s
    logw = 0.5 * logp_fn(f).sum(axis=1) - beta[0] * wx - beta[1] * wy + lam * (a + b)
    w = np.exp(logw - logw.max())
    est, err = [], []
    for t in np.atleast_1d(t_values):
        x = (a + b <= t).astype(float)
        m = float(np.sum(w * x) / np.sum(w))
        est.append(m)
        err.append(float(np.sqrt(np.sum((w * (x - m)) ** 2)) / np.sum(w)))
    return np.array(est), np.array(err)


def split_cdf_mc(theta, logp_fn, t, s_values, beta=(0.0, 0.0), n=1_000_000, seed=0):
    """Monte Carlo of the split's CDF F(s ≤ s₀ | θ, T = t) at ``s_values``: s uniform on [0, 1]
    weighted by Υ(t c(s)) e^{−β·w}, with standard errors."""
    rng = np.random.default_rng(seed)
    theta = np.asarray(theta, float)
    r1, r2 = unit_rays(theta)
    c, s = np.abs(np.cos(theta)), np.abs(np.sin(theta))
    sv = rng.random(n)
    f = t * (sv[:, None] * r1 + (1 - sv)[:, None] * r2)
    logw = 0.5 * logp_fn(f).sum(axis=1) - beta[0] * 0.5 * f @ c - beta[1] * 0.5 * f @ s
    w = np.exp(logw - logw.max())
    est, err = [], []
    for s0 in np.atleast_1d(s_values):
        x = (sv <= s0).astype(float)
        m = float(np.sum(w * x) / np.sum(w))
        est.append(m)
        err.append(float(np.sqrt(np.sum((w * (x - m)) ** 2)) / np.sum(w)))
    return np.array(est), np.array(err)


def decimal_net_forces(xh, xl, radii, box, a, b, shift, alpha, kexp, digits=60):
    """Net contact forces in Python's ``decimal`` arithmetic at ``digits`` significant digits,
    from positions given as hi + lo pairs: the law f = σ^(−k) (δ/σ)^(α−1), plain loops.

    Returns (net (n, 2) as Decimal lists, contact forces (m,) as Decimals)."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = digits
        x = [[Decimal(float(xh[i, k])) + Decimal(float(xl[i, k])) for k in range(2)]
             for i in range(len(xh))]
        L = [Decimal(float(v)) for v in box]
        net = [[Decimal(0), Decimal(0)] for _ in range(len(xh))]
        fc = []
        for c in range(len(a)):
            i, j = int(a[c]), int(b[c])
            d = [x[j][k] - x[i][k] + int(shift[c][k]) * L[k] for k in range(2)]
            r = (d[0] * d[0] + d[1] * d[1]).sqrt()
            sig = Decimal(float(radii[i])) + Decimal(float(radii[j]))
            q = (sig - r) / sig
            f = q if alpha == 2.0 else q * q.sqrt()
            if kexp == 1.0:
                f = f / sig
            fc.append(f)
            for k in range(2):
                net[j][k] += f * d[k] / r
                net[i][k] -= f * d[k] / r
        return net, fc


def decimal_wall_forces(xh, xl, radii, box, disk, wall, alpha, kexp, digits=60):
    """Disk–wall contact forces in ``decimal`` arithmetic, as :func:`decimal_net_forces`:
    walls x = 0, L_x, y = 0, L_y (wall 0 left, 1 right, 2 bottom, 3 top), σ = 2r,
    δ = r − h with h the centre–wall distance; the wall pushes the disk away from it.

    Returns (the forces' contribution to the net force (n, 2) as Decimal lists, contact
    forces (m,) as Decimals)."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = digits
        L = [Decimal(float(v)) for v in box]
        net = [[Decimal(0), Decimal(0)] for _ in range(len(xh))]
        fc = []
        for c in range(len(disk)):
            i, w = int(disk[c]), int(wall[c])
            axis = w // 2
            x = Decimal(float(xh[i, axis])) + Decimal(float(xl[i, axis]))
            h = x if w % 2 == 0 else L[axis] - x
            rad = Decimal(float(radii[i]))
            sig = 2 * rad
            q = (rad - h) / sig
            f = q if alpha == 2.0 else q * q.sqrt()
            if kexp == 1.0:
                f = f / sig
            fc.append(f)
            net[i][axis] += f if w % 2 == 0 else -f
        return net, fc


def decimal_geometric_forces(xh, xl, box, a, b, shift, backbone, pressure, digits=60):
    """Contact forces of an isostatic periodic backbone from its geometry alone, in Python's
    ``decimal`` arithmetic: the balance rows of every backbone disk but the last, the virial
    pressure row Σ f d / (2V) = p, solved by dense Gaussian elimination with partial pivoting.

    Positions are hi + lo pairs; ``a``, ``b``, ``shift`` the backbone contacts; ``backbone``
    the backbone disks in row order.  Returns the forces as a list of Decimals."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = digits
        A, _ = _decimal_equations(xh, xl, box, a, b, shift, backbone)
        if len(A) != len(a):
            raise ValueError(f"not square: {len(A)} equations, {len(a)} contacts")
        rhs = [Decimal(0)] * len(A)
        rhs[-1] = Decimal(float(pressure))
        return _decimal_solve(A, rhs)


def decimal_nearest_forces(xh, xl, radii, box, a, b, shift, backbone, pressure, alpha, kexp,
                           digits=60):
    """The balanced forces of a periodic backbone nearest its contact-law forces, in
    ``decimal`` arithmetic: f* = f_law + Aᵀ (A Aᵀ)⁻¹ (b − A f_law), with A and b the equations
    of :func:`decimal_geometric_forces` (any number of contacts ≥ equations: a hyperstatic
    backbone has many solutions, and this is the one nearest f_law in the Euclidean norm),
    f_law = σ^(−k) (δ/σ)^(α−1) from the same centres.  Returns the forces as Decimals."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = digits
        A, r = _decimal_equations(xh, xl, box, a, b, shift, backbone)
        law = []
        for c in range(len(a)):
            sig = Decimal(float(radii[int(a[c])])) + Decimal(float(radii[int(b[c])]))
            q = (sig - r[c]) / sig
            f = q if alpha == 2.0 else q * q.sqrt()
            law.append(f / sig if kexp == 1.0 else f)
        m, nc = len(A), len(a)
        rhs = [-sum(A[q][c] * law[c] for c in range(nc)) for q in range(m)]
        rhs[-1] += Decimal(float(pressure))
        normal = [[sum(A[p][c] * A[q][c] for c in range(nc)) for q in range(m)]
                  for p in range(m)]
        mu = _decimal_solve(normal, rhs)
        return [law[c] + sum(A[q][c] * mu[q] for q in range(m)) for c in range(nc)]


def decimal_min_norm_forces(xh, xl, box, a, b, shift, backbone, pressure, digits=60):
    """The minimum-norm balanced forces of a periodic backbone in ``decimal`` arithmetic:
    f* = Aᵀ (A Aᵀ)⁻¹ b with A and b the equations of :func:`decimal_geometric_forces` (any
    number of contacts ≥ equations; the minimum-norm solution does not depend on how the rows
    are scaled).  Returns the forces as Decimals."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = digits
        A, _ = _decimal_equations(xh, xl, box, a, b, shift, backbone)
        m, nc = len(A), len(a)
        rhs = [Decimal(0)] * (m - 1) + [Decimal(float(pressure))]
        normal = [[sum(A[p][c] * A[q][c] for c in range(nc)) for q in range(m)]
                  for p in range(m)]
        mu = _decimal_solve(normal, rhs)
        return [sum(A[q][c] * mu[q] for q in range(m)) for c in range(nc)]


def _decimal_equations(xh, xl, box, a, b, shift, backbone):
    """(A, r): the rows of :func:`decimal_geometric_forces` as lists of Decimals (the balance
    rows of every backbone disk but the last, then the pressure row), and each contact's
    centre distance.  Call inside a decimal context."""
    from decimal import Decimal

    x = {int(i): [Decimal(float(xh[i, k])) + Decimal(float(xl[i, k])) for k in range(2)]
         for i in backbone}
    L = [Decimal(float(v)) for v in box]
    row = {int(i): q for q, i in enumerate(backbone)}
    nc = len(a)
    n_bal = 2 * (len(backbone) - 1)
    A = [[Decimal(0)] * nc for _ in range(n_bal + 1)]
    V2 = 2 * L[0] * L[1]
    rs = []
    for c in range(nc):
        i, j = int(a[c]), int(b[c])
        d = [x[j][k] - x[i][k] + int(shift[c][k]) * L[k] for k in range(2)]
        r = (d[0] * d[0] + d[1] * d[1]).sqrt()
        for disk, sign in ((i, -1), (j, 1)):
            for k in range(2):
                q = 2 * row[disk] + k
                if q < n_bal:
                    A[q][c] += sign * d[k] / r
        A[n_bal][c] = r / V2
        rs.append(r)
    return A, rs


def _decimal_solve(A, rhs):
    """Solve the square system A x = rhs (lists of Decimals, changed in place) by Gaussian
    elimination with partial pivoting."""
    from decimal import Decimal

    n = len(A)
    for col in range(n):
        piv = max(range(col, n), key=lambda q: abs(A[q][col]))
        A[col], A[piv] = A[piv], A[col]
        rhs[col], rhs[piv] = rhs[piv], rhs[col]
        for q in range(col + 1, n):
            if A[q][col] != 0:
                m = A[q][col] / A[col][col]
                for k in range(col, n):
                    A[q][k] -= m * A[col][k]
                rhs[q] -= m * rhs[col]
    x = [Decimal(0)] * n
    for q in range(n - 1, -1, -1):
        s = rhs[q] - sum(A[q][k] * x[k] for k in range(q + 1, n))
        x[q] = s / A[q][q]
    return x
