"""Minimum-norm and nearest solutions of a bordered equilibrium system (docs/physics.md §5,
Eqs. 5.4, 5.5 and 5.7): the sparse balance rows factorised once, the dense scale rows bordered
off.  Used by :func:`forces.solve_forces` for hyperstatic backbones."""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from forces import _validate as v

#: κ₁ above which an equilibrium matrix is treated as singular (≈ 1/(2000 ε_machine)): forces
#: computed through it would carry relative errors of order 1 from rounding alone
COND_MAX = 2e12


def _onenormest(op):
    """``scipy.sparse.linalg.onenormest`` made reproducible: it draws random ±1 starting
    columns from numpy's global generator, so that generator is seeded for the call and put
    back as it was afterwards (the same network gives the same estimate)."""
    state = np.random.get_state()
    try:
        np.random.seed(20240607)
        return float(spla.onenormest(op))
    finally:
        np.random.set_state(state)


class _Bordered:
    """Minimum-norm solves of A = [B; S] (B the kept balance rows, S the k dense scale rows).

    The dense scale rows would fill any sparse factorisation of A, so they are bordered off:
    with P = I − Bᵀ(BBᵀ)⁻¹B the orthogonal projector on the null space of B (the balanced
    force networks), Q = P Sᵀ and G = S Q (k × k), the minimum-norm solution of A f = [y_B; y_S]
    is A⁺y = f₀ + Q G⁻¹(y_S − S f₀) with f₀ = Bᵀ(BBᵀ)⁻¹y_B (f₀ ∈ range Bᵀ, Q G⁻¹(…) ∈ null B,
    so the sum lies in range Aᵀ and solves the equations).  BBᵀ (2N′ × 2N′, the sparsity of
    the contact graph) is symmetric positive definite exactly when B has full row rank, i.e.
    when the backbone has no floppy mode; it is factorised once by SuperLU with a symmetric
    minimum-degree ordering and diagonal pivots (a Cholesky-like LU).  Its condition is κ(B)²,
    so projections are refined until B(Pv) stops decreasing (semi-normal equations with
    iterative refinement): the balance residual ends at rounding level.
    """

    def __init__(self, B, S, net, n_rows):
        self.B = B.tocsr()
        self.BT = self.B.T.tocsr()
        self.S = S
        self.m = self.B.shape[0]
        self.lu = None
        if self.m:
            N = (self.B @ self.BT).tocsc()
            try:
                self.lu = spla.splu(N, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                    options=dict(SymmetricMode=True))
            except RuntimeError as exc:
                raise _floppy(net, n_rows, f"the balance rows are rank deficient ({exc})")
        self.Q = self.project(S.T)
        self.G = S @ self.Q
        # G_ii = ‖P S_iᵀ‖²: the part of scale row i that a balanced network can carry
        carried = np.diag(self.G) / np.maximum(np.einsum("ij,ij->i", S, S), 1e-300)
        if (not np.all(np.isfinite(self.G)) or np.any(carried < 1e-12)
                or np.linalg.cond(self.G) > COND_MAX):
            raise v.NotRigidError(
                "the scale row(s) are (nearly) dependent on the balance rows: no balanced, "
                "stressed force network exists on this backbone", n_contacts=net.n_contacts,
                n_equations=n_rows)

    def _y(self, r):
        return self.lu.solve(np.ascontiguousarray(r))

    def project(self, V, refine=True):
        """P V for V (N_c,) or (N_c, q), refined to rounding when ``refine``."""
        V = np.asarray(V, dtype=float)
        if self.m == 0:
            return V.copy()
        out = V - self.BT @ self._y(self.B @ V)
        if not refine:
            return out
        scale = max(float(np.abs(V).max()), 1e-300)
        r = self.B @ out
        size = float(np.abs(r).max()) / scale
        for _ in range(6):  # refine while the balance residual of P v keeps halving
            if size < 1e-15:
                break
            trial = out - self.BT @ self._y(r)
            r_t = self.B @ trial
            size_t = float(np.abs(r_t).max()) / scale
            if not size_t < 0.5 * size:
                break
            out, r, size = trial, r_t, size_t
        return out

    def f0(self, yB, refine=False):
        """Bᵀ(BBᵀ)⁻¹ y_B: the minimum-norm solution of B f = y_B (refined to rounding on the
        residual y_B − B f when ``refine``, as :meth:`project` is)."""
        if self.m == 0:
            return np.zeros((self.B.shape[1],) + np.shape(yB)[1:])
        out = self.BT @ self._y(yB)
        if not refine:
            return out
        scale = max(float(np.abs(yB).max()), 1e-300)
        r = yB - self.B @ out
        size = float(np.abs(r).max()) / scale
        for _ in range(6):
            if size < 1e-15:
                break
            trial = out + self.BT @ self._y(r)
            r_t = yB - self.B @ trial
            size_t = float(np.abs(r_t).max()) / scale
            if not size_t < 0.5 * size:
                break
            out, r, size = trial, r_t, size_t
        return out

    def pinv(self, y):
        """A⁺ y, y of shape (m + k,) or (m + k, q) (unrefined: for the condition estimate)."""
        y = np.asarray(y, dtype=float)
        f = self.f0(y[: self.m])
        return f + self.Q @ np.linalg.solve(self.G, y[self.m:] - self.S @ f)

    def pinv_T(self, u):
        """A⁺ᵀ u = [Xᵀ(u − Sᵀ w); w] with w = G⁻ᵀQᵀu and Xᵀ = (BBᵀ)⁻¹B."""
        u = np.asarray(u, dtype=float)
        w = np.linalg.solve(self.G.T, self.Q.T @ u)
        top = self._y(self.B @ (u - self.S.T @ w)) if self.m else np.zeros((0,) + u.shape[1:])
        return np.concatenate([top, w])

    def normal_solve(self, y):
        """(A Aᵀ)⁻¹ y = [u_B; u_S], y of shape (m + k,): the multipliers whose Aᵀu is A⁺y,
        by block elimination with the factors of BBᵀ and G = S P Sᵀ (the Schur complement of
        BBᵀ in A Aᵀ): u_S = G⁻¹(y_S − S f₀(y_B)), u_B = (BBᵀ)⁻¹(y_B − B Sᵀ u_S)."""
        y = np.asarray(y, dtype=float)
        f0 = self.f0(y[: self.m])
        u_s = np.linalg.solve(self.G, y[self.m:] - self.S @ f0)
        u_b = self._y(y[: self.m] - self.B @ (self.S.T @ u_s)) if self.m else np.zeros(0)
        return np.concatenate([u_b, u_s])

    def solve(self, yB, t, f_ref=None):
        """Minimum-norm solution of B f = y_B, S f = t: f₀ + Q G⁻¹(t − S f₀); or, given f_ref,
        the solution nearest it: with base = f₀ + P f_ref, base + Q G⁻¹(t − S base)."""
        base = self.f0(yB, refine=True) if np.any(yB) else np.zeros(self.B.shape[1])
        if f_ref is not None:
            base = base + self.project(f_ref)
        f = base + self.Q @ np.linalg.solve(self.G, t - self.S @ base)
        return f

    def condition(self, A):
        """κ₁(A) ≈ ‖A‖₁ ‖A⁺‖₁; ‖A⁺‖₁ by onenormest on A⁺ padded to a square N_c × N_c operator
        (acting on the first M entries; the same 1-norm)."""
        m, nc = A.shape

        def fwd(x):
            return self.pinv(np.asarray(x, dtype=float)[:m])

        def bwd(u):
            x = self.pinv_T(u)
            out = np.zeros((nc,) + x.shape[1:])
            out[:m] = x
            return out

        op = spla.LinearOperator((nc, nc), matvec=fwd, rmatvec=bwd, matmat=fwd, rmatmat=bwd,
                                 dtype=float)
        return float(abs(A).sum(axis=0).max() * _onenormest(op))


def _floppy(net, n_rows, why):
    return v.NotRigidError(
        f"{why}: the backbone of {net.n_backbone} disks and {net.n_contacts} contacts has a "
        f"floppy mode (a motion that stretches no contact) and is not rigid (singular)",
        n_contacts=net.n_contacts, n_equations=n_rows)
