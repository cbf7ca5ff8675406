"""Tests of ``forces``: contact networks and contact forces solved from geometry.

Independent routes used throughout: exact lattice and hand-built solutions (derived in the
comments), the contact-law forces of the minimiser against the geometric solve, per-disk force
balance summed here with np.add.at (not through ``equilibrium_matrix``), the virial stress of the
contact law against the stress of the solution, and dense numpy solves of the same equations.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import forces
import packing
from forces import NotRigidError
from packing import InputError, Packing, Scene
from tests import naive


# -- helpers -------------------------------------------------------------------------------
def jam(n, p, seed, integrator=None, **kw):
    pk = packing.jam(Scene(n=n, pressure=p, seed=seed, **kw), integrator=integrator)
    assert pk.converged, pk.message
    return pk


def net_force(net, f):
    """Net contact force on every disk, (n, 2), summed directly from the contact list."""
    F = np.zeros((net.n, 2))
    bc = net.backbone_contacts
    fn = f[bc, None] * net.normal[bc]
    np.add.at(F, net.i[bc], -fn)
    jb = net.j[bc]
    pair = jb >= 0
    np.add.at(F, jb[pair], fn[pair])
    return F


def reduced_matrix(net):
    """Dense A (M × N_c) of the pressure-scaled system, built here from the definition (the
    balance block by tests/naive.py's loop over contacts, not by ``equilibrium_matrix``)."""
    B = naive.balance_matrix(net.backbone, net.backbone_contacts, net.i, net.j, net.normal)
    if net.periodic:
        B = B[:-2]
    d = net.distance[net.backbone_contacts]
    return np.vstack([B, d / (2 * net.volume)])


def law_bound(net, sol_law, sol):
    """Bound on max|f_solve − f_law|/⟨f_law⟩ from the minimiser's residual.

    The contact-law forces solve A f = b + r with r their balance residual (the scale row is met
    exactly by construction), so f_solve − f_law = −A⁺r and
    ‖Δf‖∞ ≤ ‖Δf‖₁ ≤ ‖A⁺‖₁ ‖r‖₁ = (κ₁/‖A‖₁) ‖r‖₁ with κ₁ the solver's condition estimate
    (onenormest can underestimate by a small factor: allow 10).
    """
    B = forces.equilibrium_matrix(net)
    d = net.distance[net.backbone_contacts]
    # ‖A‖₁ of the solver's matrix: balance columns plus the virial row scaled to |r_c|/⟨|r|⟩
    norm1 = float((np.abs(B).sum(axis=0).A1 + d / d.mean()).max())
    r1 = float(np.abs(sol_law.row_residual).sum())
    return 10 * sol.condition / norm1 * r1 / sol_law.mean_force


def tiled(pk, k):
    """The packing repeated k × k times (still jammed and balanced: periodic images)."""
    Lx, Ly = pk.box
    xs = [pk.positions + np.array([ix * Lx, iy * Ly]) for ix in range(k) for iy in range(k)]
    return Packing.from_arrays(np.concatenate(xs), np.tile(pk.radii, k * k), (k * Lx, k * Ly))


def triangular(nx, ny, a=1.0, eps=1e-3):
    """Triangular crystal, spacing a, disks of diameter a(1+eps) in a periodic nx × ny box."""
    h = a * math.sqrt(3) / 2
    x = [((i + 0.5 * (k % 2)) * a, k * h) for k in range(ny) for i in range(nx)]
    return Packing.from_arrays(np.array(x), np.full(nx * ny, 0.5 * a * (1 + eps)),
                               (nx * a, ny * h))


def square(n, boundary, eps=0.0):
    x = np.array([(i + 0.5, k + 0.5) for k in range(n) for i in range(n)])
    return Packing.from_arrays(x, np.full(n * n, 0.5 * (1 + eps)), (n, n), boundary)


# -- module fixtures: packings made once ------------------------------------------------------
@pytest.fixture(scope="module")
def soft():
    """Three N = 256 packings at p = 1e-6 (near isostatic: p N² ≈ 0.07); FIRE's Euler form,
    with which soft[0] is isostatic (excess 0; the Verlet form's seed 1 has excess 1)."""
    return [jam(256, 1e-6, s, integrator="euler") for s in (1, 2, 3)]


@pytest.fixture(scope="module")
def weak():
    return jam(256, 1e-7, 4)


@pytest.fixture(scope="module")
def ladder():
    """N = 256, four seeds at p = 1e-2, 1e-3, 1e-4 (hyperstatic: p N² ≫ 1)."""
    return {p: [jam(256, p, s) for s in (11, 12, 13, 14)] for p in (1e-2, 1e-3, 1e-4)}


@pytest.fixture(scope="module")
def small():
    return jam(64, 1e-4, 5)


@pytest.fixture(scope="module")
def walled():
    return jam(128, 1e-5, 1, boundary="walls")


# -- exact cases ---------------------------------------------------------------------------
def test_triangular_crystal_under_pressure():
    # 6 × 6 triangular crystal, spacing a = 1: every disk has z = 6, N_c = 3N = 108 contacts.
    # Periodic box: M = 2(N − 1) + 1 = 71 rows; the balance operator of the triangular lattice
    # has rank 2N − 2 (two translations) and the virial row is independent of it, so A has full
    # row rank and the self-stress space has dimension 3N − (2N − 1) = N + 1 = 37.
    # Virial: p = (1/2V) Σ_c f a = 3N f a / (2 N a² √3/2) = √3 f / a, so f = a p / √3 for
    # uniform forces.  Uniform forces balance every disk (opposite contacts cancel).  Minimum
    # norm: the min-norm solution is unique, hence invariant under the lattice translations
    # (forces f1, f2, f3 per bond direction) and the mirror x → −x (f2 = f3); minimising
    # f1² + 2 f2² at f1 + 2 f2 = 3f gives f1 = f2 = f.  σ = p·I (σ_xx = (1/V) N f a (1 + 2/4)).
    pk = triangular(6, 6)
    net = forces.contact_network(pk)
    N = pk.n
    assert net.n_rattlers == 0 and np.all(net.z == 6) and net.n_contacts == 3 * N
    assert net.excess == N + 1
    p = 1e-3
    want = p / math.sqrt(3)
    # rounding only: the forces are O(1) combinations of the exact entries, κ₁ ~ 1e2 (below)
    for method in ("min_norm", "lsmr", "nearest_law", "contact_law"):
        sol = forces.solve_forces(net, method=method, pressure=p)
        assert sol.status is forces.ForceStatus.HYPERSTATIC and sol.null_dim == N + 1
        f = sol.backbone_forces
        np.testing.assert_allclose(f, want, rtol=1e-9, err_msg=method)
        np.testing.assert_allclose(sol.stress, p * np.eye(2), atol=1e-9 * p)
        assert sol.n_tensile == 0
    # the contact-law forces themselves (default law, docs/physics.md Eq. 2.2): f = δ/σ² =
    # 1e-3/1.001² on every bond, and their virial pressure is √3 f / a (same derivation)
    f_law = 1e-3 / 1.001 ** 2
    np.testing.assert_allclose(net.force, f_law, rtol=1e-12)
    assert net.pressure == pytest.approx(math.sqrt(3) * f_law, rel=1e-12)
    # Imposed anisotropic stress (periodic: rows xx, yy, xy; null space 3N − (2N − 2 + 3)):
    # the min-norm solution is again uniform per bond direction, f1 at 0°, f2 = f3 at ±60°,
    # with V/N = a²√3/2: σ_yy = (N a/V)(2 f2 · 3/4) = √3 f2 / a and
    # σ_xx = (N a/V)(f1 + 2 f2/4) = (2/(a√3))(f1 + f2/2), σ_xy = 0 for f2 = f3.
    sxx, syy = 3e-3, 1e-3
    sol = forces.solve_forces(net, stress=np.diag([sxx, syy]))
    assert sol.method == "nearest_law" and sol.null_dim == N - 1
    sol = forces.solve_forces(net, method="min_norm", stress=np.diag([sxx, syy]))
    f2 = syy / math.sqrt(3)
    f1 = math.sqrt(3) / 2 * sxx - f2 / 2
    bc = net.backbone_contacts
    horizontal = np.abs(net.normal[bc, 1]) < 0.1
    np.testing.assert_allclose(sol.backbone_forces[horizontal], f1, rtol=1e-9)
    np.testing.assert_allclose(sol.backbone_forces[~horizontal], f2, rtol=1e-9)
    np.testing.assert_allclose(sol.stress, np.diag([sxx, syy]), atol=1e-9 * sxx)
    # Cartesian loads: contacts at 0°, 60°, …, 300°: Σ|cos| = 4, Σ|sin| = 2√3, so
    # w_x = 2f, w_y = √3 f on every disk
    wx, wy = forces.cartesian_loads(net, forces.solve_forces(net, pressure=p))
    np.testing.assert_allclose(wx, 2 * want, rtol=1e-9)
    np.testing.assert_allclose(wy, math.sqrt(3) * want, rtol=1e-9)


def test_square_lattice_walls_anisotropic_stress():
    # n × n square lattice of unit disks touching each other and the four walls (spacing a = 1,
    # contacts counted through gap_tol, contact-law forces 0).  Each row is a chain wall–n
    # disks–wall: x balance makes its n + 1 x-contacts carry one force f_row.  Virial:
    # σ_xx = (1/V) Σ_rows f_row [(n − 1) a + 2 · a/2] = Σ_rows f_row / (n a), V = n² a².
    # Imposing σ_xx, σ_yy (two rows; walls carry no shear): minimum norm of
    # (n + 1) Σ f_row² at fixed Σ f_row gives f_row = σ_xx a; likewise f_col = σ_yy a.
    # Count: N_c = 2n(n − 1) + 4n = 2N + 2n, M = 2N + 2 → null space 2n − 2.
    n = 5
    pk = square(n, "walls")
    net = forces.contact_network(pk, gap_tol=1e-9)
    assert net.n_contacts == 2 * n * n + 2 * n and net.n_rattlers == 0
    sxx, syy = 2e-3, 5e-4
    sol = forces.solve_forces(net, stress=[[sxx, 0.0], [0.0, syy]])
    assert sol.method == "min_norm" and sol.status is forces.ForceStatus.HYPERSTATIC
    assert sol.null_dim == 2 * n - 2
    bc = net.backbone_contacts
    along_x = np.abs(net.normal[bc, 0]) > 0.5
    f = sol.backbone_forces
    # exact numbers of O(1) arithmetic: rounding only
    np.testing.assert_allclose(f[along_x], sxx * 1.0, rtol=1e-10)
    np.testing.assert_allclose(f[~along_x], syy * 1.0, rtol=1e-10)
    np.testing.assert_allclose(sol.stress, np.diag([sxx, syy]), atol=1e-12)
    # load per length on each wall equals the normal stress on it
    np.testing.assert_allclose(sol.wall_loads, [sxx, sxx, syy, syy], rtol=1e-10)
    # under a pressure only (one scale row, null space 2n − 1), the min-norm solution is
    # isotropic: Σ f_row + Σ f_col = 2 n a p, all equal → f = a p
    sol_p = forces.solve_forces(net, pressure=1e-3)
    assert sol_p.null_dim == 2 * n - 1
    np.testing.assert_allclose(sol_p.backbone_forces, 1e-3, rtol=1e-10)
    # no contact-law forces here: pressure=None has nothing to default to
    with pytest.raises(InputError, match="pressure"):
        forces.solve_forces(net)


def test_triangle_in_box_isostatic():
    # Hand-built isostatic network in a container: two floor disks D1, D2 (radius r) touching
    # the side walls and the floor, separated by a gap; D3 on top of both, touching the ceiling.
    # 7 contacts = 2 N′ + 1 with N′ = 3.  With φ the angle of n(D1→D3) above the horizontal:
    # D3 balance → f13 = f23 = f and f_top = 2 f sin φ; D1 → f_left = f cos φ, f_floor = f sin φ
    # (D2 mirrors).  Virial (|r| = 2r for pairs, r for walls):
    # 2Vp = 2 f cos φ r + 2 f sin φ r + 2 f 2r + 2 f sin φ r → f = pV / (r (2 + cos φ + 2 sin φ)).
    r, g = 0.5, 0.2
    Lx = 4 * r + 2 * g
    dx = r + g
    dy = math.sqrt((2 * r) ** 2 - dx ** 2)
    x = np.array([[r, r], [Lx - r, r], [Lx / 2, r + dy]])
    Ly = r + dy + r
    pk = Packing.from_arrays(x, np.full(3, r), (Lx, Ly), "walls")
    net = forces.contact_network(pk, gap_tol=1e-9)
    assert net.n_contacts == 7 and net.n_rattlers == 0
    p = 1e-3
    sol = forces.solve_forces(net, pressure=p)
    assert sol.status is forces.ForceStatus.ISOSTATIC and sol.method == "splu" and sol.null_dim == 0
    phi = math.atan2(dy, dx)
    f = p * Lx * Ly / (r * (2 + math.cos(phi) + 2 * math.sin(phi)))
    want = {}
    for c in range(len(net.i)):
        b = int(net.j[c])
        if b >= 0:
            want[c] = f
        elif b in (-1, -2):  # left / right wall
            want[c] = f * math.cos(phi)
        elif b == -3:  # floor
            want[c] = f * math.sin(phi)
        else:  # ceiling
            want[c] = 2 * f * math.sin(phi)
    got = sol.forces
    for c, w in want.items():
        assert got[c] == pytest.approx(w, rel=1e-10), (c, net.i[c], net.j[c])
    assert sol.residual < 1e-13 and sol.n_tensile == 0


def test_disk_between_walls_zero_force_contact():
    # One disk of radius r touching the left, right and bottom walls (box 2r wide, taller than
    # 2r), the second disk a far-away rattler.  Contact angles π, 0, −π/2: largest gap exactly π,
    # the edge of the rattler rule (not > π).  Balance: f_left = f_right, f_bottom = 0.  Virial:
    # 2Vp = (f_left + f_right) r → f = p V / r = 2 p L_y.  The zero force must come out as 0 (to
    # rounding), not as a tensile force.
    r = 0.5
    Lx, Ly = 2 * r, 4.0
    pk = Packing.from_arrays([[r, r], [r, 3.0]], [r, 0.2], (Lx, Ly), "walls")
    net = forces.contact_network(pk, gap_tol=1e-9)
    assert net.n_backbone == 1 and net.n_contacts == 3
    p = 2e-4
    sol = forces.solve_forces(net, pressure=p)
    assert sol.status is forces.ForceStatus.ISOSTATIC
    by_wall = {int(net.j[c]): sol.forces[c] for c in net.backbone_contacts}
    assert by_wall[-1] == pytest.approx(2 * p * Ly, rel=1e-12)
    assert by_wall[-2] == pytest.approx(2 * p * Ly, rel=1e-12)
    assert abs(by_wall[-3]) < 1e-14 * p
    assert sol.n_tensile == 0


def test_tiny_box_self_images_multigraph():
    # Two disks of diameter σ = 1 + 1e-3 in a periodic box Lx = 0.9, Ly = √(4 − Lx²), B at the
    # centre of A's cell: A and B touch through four images along the diagonals (distance
    # d = √(Lx² + Ly²)/2 = 1), and each disk touches its own x-image (distance Lx < σ).
    # N′ = 2 → M = 2·1 + 1 = 3 rows; N_c = 6 → a null space of 3.  The self-image columns are
    # zero in the balance rows (a disk pushed both ways by its own image).  The virial row is
    # (d, d, d, d, Lx, Lx)/(2V) and itself balances A (the diagonal normals cancel in pairs), so
    # the minimum-norm solution is a multiple λ of it: f_diag = λ d, f_self = λ Lx with
    # λ (4 d² + 2 Lx²) = 2 V p.  (Two disks touching along one line only would be floppy: they
    # could slide past each other; see test_square_lattice_periodic_is_floppy.)
    Lx = 0.9
    Ly = math.sqrt(4 - Lx ** 2)
    x = np.array([[0.2, 0.3], [0.2 + Lx / 2, 0.3 + Ly / 2]])
    pk = Packing.from_arrays(x, [0.5005, 0.5005], (Lx, Ly))
    net = forces.contact_network(pk)
    assert net.n_contacts == 6 and net.n_rattlers == 0
    import networkx as nx

    g = net.to_networkx()
    assert isinstance(g, nx.MultiGraph)
    assert g.number_of_nodes() == 2 and g.number_of_edges() == 6
    assert nx.number_of_selfloops(g) == 2 and g.number_of_edges(0, 1) == 4
    p = 1e-4
    sol = forces.solve_forces(net, method="min_norm", pressure=p)
    assert sol.null_dim == 3
    V = Lx * Ly
    lam = 2 * V * p / (4 * 1.0 + 2 * Lx ** 2)
    bc = net.backbone_contacts
    self_c = net.i[bc] == net.j[bc]
    # d = 1 up to rounding of the construction (≈1e-16)
    np.testing.assert_allclose(sol.backbone_forces[~self_c], lam * 1.0, rtol=1e-12)
    np.testing.assert_allclose(sol.backbone_forces[self_c], lam * Lx, rtol=1e-12)
    B = forces.equilibrium_matrix(net).toarray()
    assert self_c.sum() == 2 and np.all(B[:, self_c] == 0)


# -- rigidity errors -----------------------------------------------------------------------
def test_square_lattice_periodic_is_floppy():
    # Periodic square lattice: N_c = 2N ≥ M = 2N − 1, so the count alone says hyperstatic, but
    # every row of disks can slide rigidly along itself (n − 1 floppy modes per direction):
    # the matrix is singular.  A clear error, never NaN forces.
    net = forces.contact_network(square(6, "periodic", eps=1e-3))
    assert net.excess == 1
    for method in ("auto", "min_norm", "contact_law"):
        with pytest.raises(NotRigidError, match="floppy|singular"):
            forces.solve_forces(net, method=method)


def test_hypostatic_honeycomb_names_missing_constraints():
    # Honeycomb of slightly overlapping disks: z = 3 at 120° (no rattlers by the half-plane
    # rule) but N_c = 3N/2 < M = 2(N − 1) + 1, i.e. N/2 − 1 constraints missing.
    d = 1.0
    s3 = math.sqrt(3)
    cell = [(0, 0), (s3 * d / 2, d / 2), (s3 * d / 2, 3 * d / 2), (0, 2 * d)]
    nx_, ny_ = 3, 2
    x = [(cx + i * s3 * d, cy + k * 3 * d) for i in range(nx_) for k in range(ny_)
         for cx, cy in cell]
    N = len(x)
    pk = Packing.from_arrays(np.array(x), np.full(N, 0.5005), (nx_ * s3 * d, ny_ * 3 * d))
    net = forces.contact_network(pk)
    assert net.n_rattlers == 0 and net.n_contacts == 3 * N // 2
    missing = 2 * (N - 1) + 1 - 3 * N // 2
    with pytest.raises(NotRigidError, match=f"{missing} constraints missing") as err:
        forces.solve_forces(net)
    assert err.value.missing == missing == N // 2 - 1


def test_all_rattlers_is_an_error():
    pk = Packing.from_arrays([[1.0, 1.0], [3.0, 3.0]], [0.5, 0.5], (6.0, 6.0))
    with pytest.raises(NotRigidError, match="rattlers"):
        forces.solve_forces(forces.contact_network(pk))


def test_tiled_isostatic_packing_is_hypostatic(soft):
    # k × k copies of an isostatic periodic packing: N_c = k²(2N′ − 1) against
    # 2(k²N′ − 1) + 1 needed → k² − 1 constraints missing (the Bloch modes of the tiling).
    pk = soft[0]
    net0 = forces.contact_network(pk)
    # precondition (asserted, not skipped): seed 1 at p = 1e-6 jams isostatic (excess 0)
    assert net0.excess == 0, f"soft[0] must be isostatic for this test, excess {net0.excess}"
    k = 2
    with pytest.raises(NotRigidError, match=f"{k * k - 1} constraints missing"):
        forces.solve_forces(forces.contact_network(tiled(pk, k)))


# -- packings from hgrain ------------------------------------------------------------------
def check_packing_solution(pk, net, sol, *, residual=1e-10):
    # count: isostatic, or hyperstatic by exactly the excess the packing reports
    assert sol.null_dim == pk.excess == net.excess
    # the status, decided by the same count N_c − M
    want = forces.ForceStatus.ISOSTATIC if pk.excess == 0 else forces.ForceStatus.HYPERSTATIC
    assert sol.status is want
    # balance residual in units of the mean force; LU is backward stable, so the residual is
    # ~ε·‖A‖‖f‖/⟨f⟩ ~ 1e-15 whatever the condition; 1e-10 is the requirement
    assert sol.residual < residual
    # independent conservation check: Σ f n summed here, on every backbone disk
    F = net_force(net, sol.forces)
    assert np.max(np.abs(F[net.backbone])) < residual * sol.mean_force
    assert sol.n_tensile == 0 and sol.min_force > 0
    # the stress of the solution is the packing's virial: tr σ / 2 = the imposed pressure (by
    # default the backbone contact-law pressure) to rounding, and the backbone contact-law
    # pressure agrees with Packing.pressure (which also counts rattler overlaps, relaxed by FIRE
    # to its residual) to 1e-6 relative
    assert 0.5 * np.trace(sol.stress) == pytest.approx(sol.pressure, rel=1e-12)
    assert net.pressure == pytest.approx(pk.pressure, rel=1e-6)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_soft_packings(soft, k):
    pk = soft[k]
    net = forces.contact_network(pk)
    sol = forces.solve_forces(net)
    check_packing_solution(pk, net, sol)
    assert sol.pressure == net.pressure  # pressure=None: the packing's own virial
    # agreement with the contact-law forces, bounded by the minimiser's own residual
    law = forces.solve_forces(net, method="contact_law")
    bound = law_bound(net, law, sol)
    assert sol.rel_diff_contact_law <= bound
    assert sol.rel_diff_contact_law < 1e-4  # and small in absolute terms (measured ~1e-6)
    # the contact-law virial stress (independent sum) equals the solution's stress
    np.testing.assert_allclose(sol.stress, net.virial_stress(), atol=bound * np.abs(
        net.virial_stress()).max() + 1e-20)
    # the dense route: the same equations solved by numpy give the same forces
    if sol.status is forces.ForceStatus.ISOSTATIC:
        A = reduced_matrix(net)
        b = np.zeros(A.shape[0])
        b[-1] = net.pressure
        f_dense = np.linalg.solve(A, b)
        np.testing.assert_allclose(sol.backbone_forces, f_dense,
                                   atol=1e-10 * sol.mean_force)


def test_soft_packing_iterative_matches_direct(soft):
    net = forces.contact_network(soft[1])
    direct = forces.solve_forces(net, method="min_norm")
    it = forces.solve_forces(net, method="lsmr", tol=1e-14)
    assert it.converged and it.method == "lsmr"
    # both are the minimum-norm solution; lsmr stops at ‖r‖ ≤ 1e-14(‖b‖ + ‖A‖‖x‖), i.e. a
    # forward error ≲ κ·1e-14 ~ 1e-10 relative
    np.testing.assert_allclose(it.forces, direct.forces, atol=1e-8 * direct.mean_force)
    assert it.residual < 1e-10


def test_agreement_with_contact_law_shrinks_with_p(ladder, soft):
    # In a hyperstatic backbone the geometric (minimum-norm) solution differs from the elastic
    # one by a self-stress.  Its size falls with p as the excess contacts disappear; at p = 1e-6
    # (isostatic) the solve is unique and agrees to the minimiser's residual.  Measured on these
    # 4 seeds: RMS |f_min − f_law|/⟨f⟩ = 0.42, 0.30, 0.16 at p = 1e-2, 1e-3, 1e-4 (excess 73,
    # 20, 5), an exponent ≈ 0.21; the benchmark (N = 1024, p = 1e-6 … 1e-2) gives 0.27, close
    # to RMS ≈ 1.4 √(excess/N_c) ∝ ΔZ^½ ∝ p^¼ — not the p^½ one might guess.  The test:
    # monotone decrease of the seed mean and a fitted exponent in (0.05, 0.6), which fails if
    # the minimum-norm solve stops tracking the geometry (returns f_law, or garbage).
    ps = sorted(ladder)
    rms = []
    for p in ps:
        vals = []
        for pk in ladder[p]:
            net = forces.contact_network(pk)
            sol = forces.solve_forces(net, method="min_norm")
            fl = net.force[net.backbone_contacts]
            vals.append(np.sqrt(np.mean((sol.backbone_forces - fl) ** 2)) / fl.mean())
            # the elastic choice among the self-stresses: agrees to the minimiser's residual
            near = forces.solve_forces(net)
            assert near.method == "nearest_law" and near.rel_diff_contact_law < 1e-6
            assert near.n_tensile == 0 and near.residual < 1e-12
        rms.append(np.mean(vals))
    assert rms[0] < rms[1] < rms[2]
    slope = np.polyfit(np.log(ps), np.log(rms), 1)[0]
    assert 0.05 < slope < 0.6, slope
    iso = [forces.solve_forces(forces.contact_network(pk)) for pk in soft]
    assert all(s.rel_diff_contact_law < 1e-4 for s in iso)


def test_weak_forces(weak):
    # p = 1e-7: forces ~1e-7; the solve is linear in the load, so it is scale free: solving at
    # p = 1 and multiplying by 1e-7 must give the same forces to rounding (κ·ε ≈ 1e-12).
    net = forces.contact_network(weak)
    sol = forces.solve_forces(net)
    check_packing_solution(weak, net, sol)
    unit = forces.solve_forces(net, pressure=1.0)
    np.testing.assert_allclose(unit.forces * net.pressure, sol.forces,
                               atol=1e-11 * sol.mean_force)
    law = forces.solve_forces(net, method="contact_law")
    assert sol.rel_diff_contact_law <= law_bound(net, law, sol)


def test_walled_packing(walled):
    net = forces.contact_network(walled)
    assert np.any(net.is_wall & net.in_backbone)
    sol = forces.solve_forces(net)
    check_packing_solution(walled, net, sol)
    # wall loads: left = right and bottom = top by balance; their values are the minimiser's
    # (p on each wall), to the agreement with the contact law (~1e-8 measured; 1e-6 allowed)
    wl = sol.wall_loads
    assert wl[0] == pytest.approx(wl[1], rel=1e-12) and wl[2] == pytest.approx(wl[3], rel=1e-12)
    np.testing.assert_allclose(wl, walled.wall_loads, rtol=1e-6)
    g = net.to_networkx()
    assert "wall:left" in g and g.nodes["wall:left"]["kind"] == "wall"


def test_imported_packing_round_trip(soft, tmp_path):
    # "Another program": a text file with centres in [−L/2, L/2), diameters, 10 significant
    # digits.  The rounding moves centres by up to ~1e-8 (L ≈ 19), so contact distances are
    # perturbed by ~1e-8 while overlaps are ~1e-6 down to ~1e-9 for the weakest contacts:
    # gap_tol = 1e-7 catches contacts that rounding turned into tiny gaps.
    pk = soft[0]
    Lx, Ly = pk.box
    path = tmp_path / "other.txt"
    with open(path, "w") as fh:
        fh.write(f"# box {Lx!r} {Ly!r}\n")
        for (x, y), r in zip(pk.positions, pk.radii):
            fh.write(f"{x - Lx / 2:.9e} {y - Ly / 2:.9e} {2 * r:.9e}\n")
    data = np.loadtxt(path)
    box = [float(t) for t in open(path).readline().split()[2:]]
    imp = Packing.from_arrays(data[:, :2] + np.array(box) / 2, data[:, 2] / 2, box)
    net0 = forces.contact_network(pk)
    net = forces.contact_network(imp, gap_tol=1e-7)
    # same backbone contacts (the same pairs) and the same rattlers.  (Pairs of rattlers pressed
    # together at gaps ~1e-14 can appear as extra, non-backbone contacts.)
    def pairs(n):
        c = n.backbone_contacts
        return list(zip(n.i[c].tolist(), n.j[c].tolist()))

    assert set(pairs(net)) == set(pairs(net0))
    assert np.array_equal(net.rattler, net0.rattler)
    sol0 = forces.solve_forces(net0)
    sol = forces.solve_forces(net, pressure=pk.pressure)
    check_packing_solution(imp, net, sol)
    # forces agree with the original solve: the geometry differs by δx ~ 1e-8, so the matrix by
    # ~1e-8 relative and the forces by ≲ κ·1e-8 ~ 2e-5; allow 1e-4 of ⟨f⟩
    key0 = {k: c for k, c in zip(pairs(net0), net0.backbone_contacts)}
    order = np.array([key0[k] for k in pairs(net)])
    f = sol.backbone_forces
    np.testing.assert_allclose(f, sol0.forces[order], atol=1e-4 * sol0.mean_force)
    # and with the original contact-law forces to the same accuracy
    assert np.max(np.abs(f - net0.force[order])) < 1e-4 * sol0.mean_force


# -- near-singular networks ----------------------------------------------------------------
def _three_contact_disk(net):
    """A backbone disk with exactly three disk–disk contacts (and its contact indices)."""
    bc = net.backbone_contacts
    for k in net.backbone:
        cs = bc[(net.i[bc] == k) | (net.j[bc] == k)]
        if len(cs) == 3 and np.all(net.j[cs] >= 0) and np.all(net.i[cs] != net.j[cs]):
            return int(k), cs
    raise AssertionError("no z = 3 disk")


def _with_directions(net, k, cs, angles):
    """The network with the contacts ``cs`` of disk k pointing (from k) along ``angles``."""
    normal = np.array(net.normal)
    for c, t in zip(cs, angles):
        u = np.array([math.cos(t), math.sin(t)])
        normal[c] = u if net.i[c] == k else -u
    branch = normal * net.distance[:, None]
    return dataclasses.replace(net, normal=normal, branch=branch)


@pytest.mark.parametrize("beta", [1e-2, 1e-3, 1e-4])
def test_nearly_collinear_nearly_rattling_disk(soft, beta):
    # Take a z = 3 disk of an isostatic packing and point its contacts along θ, θ + π − β,
    # θ + π + β: two nearly collinear contacts and a largest gap π − β (nearly a rattler).  Its
    # transverse balance row then has entries ±sin β, so the smallest singular value is ~β and
    # κ₁ grows like 1/β.  The solve must stay accurate to ~κ·ε: compare with numpy's dense
    # solve of the same equations.
    net0 = forces.contact_network(soft[0])
    # precondition (asserted, not skipped): seed 1 at p = 1e-6 jams isostatic (excess 0)
    assert net0.excess == 0, f"soft[0] must be isostatic for this test, excess {net0.excess}"
    k, cs = _three_contact_disk(net0)
    th = 0.3
    net = _with_directions(net0, k, cs, [th, th + math.pi - beta, th + math.pi + beta])
    sol = forces.solve_forces(net, pressure=1e-6)
    assert sol.status is forces.ForceStatus.ISOSTATIC
    base = forces.solve_forces(net0, pressure=1e-6).condition
    # κ ∝ 1/β: at least a tenth of (base/β)·1e-2 and at most 100 times base/β
    assert 0.1 * 1e-2 * base / beta < sol.condition < 100 * base / beta
    A = reduced_matrix(net)
    b = np.zeros(A.shape[0])
    b[-1] = 1e-6
    f_dense = np.linalg.solve(A, b)
    np.testing.assert_allclose(sol.backbone_forces, f_dense,
                               atol=sol.condition * 1e-13 * np.abs(f_dense).mean())
    assert sol.residual < 1e-10 and np.all(np.isfinite(sol.forces))


@pytest.mark.parametrize("beta", [1e-2, 1e-4])
def test_nearly_collinear_disk_hyperstatic(ladder, beta):
    # The same construction in a hyperstatic backbone (p = 1e-4): the minimum-norm solve goes
    # through the normal equations BBᵀ, whose condition is κ², so it relies on the iterative
    # refinement.  Reference: numpy's dense minimum-norm least-squares solution (SVD).
    net0 = forces.contact_network(ladder[1e-4][0])
    assert net0.excess > 0
    k, cs = _three_contact_disk(net0)
    th = 1.1
    net = _with_directions(net0, k, cs, [th, th + math.pi - beta, th + math.pi + beta])
    sol = forces.solve_forces(net, method="min_norm", pressure=1e-4)
    assert sol.status is forces.ForceStatus.HYPERSTATIC and sol.null_dim == net0.excess
    A = reduced_matrix(net)
    b = np.zeros(A.shape[0])
    b[-1] = 1e-4
    f_dense = np.linalg.lstsq(A, b, rcond=None)[0]
    np.testing.assert_allclose(sol.backbone_forces, f_dense,
                               atol=sol.condition * 1e-13 * np.abs(f_dense).mean())
    assert sol.residual < 1e-10


def test_exactly_collinear_disk_is_an_error(soft):
    # β = 0: the disk's three contacts are parallel, its transverse motion stretches none of
    # them (a floppy mode): singular, a NotRigidError; β = 1e-15 is numerically singular.
    net0 = forces.contact_network(soft[0])
    # precondition (asserted, not skipped): seed 1 at p = 1e-6 jams isostatic (excess 0)
    assert net0.excess == 0, f"soft[0] must be isostatic for this test, excess {net0.excess}"
    k, cs = _three_contact_disk(net0)
    for beta in (0.0, 1e-15):
        net = _with_directions(net0, k, cs, [0.0, math.pi - beta, math.pi + beta])
        with pytest.raises(NotRigidError, match="singular"):
            forces.solve_forces(net, pressure=1e-6)


def test_weak_transverse_contacts_resolved():
    # The triangle in a box with D3 nearly level with D1, D2 (φ → 0): D3's two contacts are
    # nearly collinear and its contacts nearly in a half-plane (gap π − 2φ), the ceiling and
    # floor carry the tiny forces 2f sin φ and f sin φ.  The limit φ = 0 is still rigid, so
    # κ stays bounded and the weak forces must come out to full relative accuracy.
    r = 0.5
    for phi in (1e-2, 1e-4, 1e-6):
        dx, dy = 2 * r * math.cos(phi), 2 * r * math.sin(phi)
        Lx = 2 * r + 2 * dx
        x = np.array([[r, r], [Lx - r, r], [Lx / 2, r + dy]])
        Ly = r + dy + r
        net = forces.contact_network(Packing.from_arrays(x, np.full(3, r), (Lx, Ly), "walls"),
                                     gap_tol=1e-9)
        assert net.n_contacts == 7 and net.n_rattlers == 0, phi
        sol = forces.solve_forces(net, pressure=1e-3)
        ph = math.atan2(dy, dx)
        f = 1e-3 * Lx * Ly / (r * (2 + math.cos(ph) + 2 * math.sin(ph)))
        top = [c for c in range(7) if net.j[c] == -4][0]
        floor = [c for c in range(7) if net.j[c] == -3]
        assert sol.forces[top] == pytest.approx(2 * f * math.sin(ph), rel=1e-9)
        for c in floor:
            assert sol.forces[c] == pytest.approx(f * math.sin(ph), rel=1e-9)
        assert sol.condition < 1e3


# -- large N -------------------------------------------------------------------------------
def test_large_tiled_hyperstatic(ladder):
    # 4 × 4 copies of a hyperstatic N = 256 packing at p = 1e-4 (4096 disks): excess
    # 16 e − 15 (16 copies of e, minus the 15 extra translations of the tiles).
    pk = ladder[1e-4][0]
    e = pk.excess
    assert e > 1
    big = tiled(pk, 4)
    net = forces.contact_network(big)
    assert net.excess == 16 * e - 15
    sol = forces.solve_forces(net)
    assert sol.null_dim == 16 * e - 15 and sol.residual < 1e-10 and sol.n_tensile == 0
    # the tiles are identical, so the elastic forces are the small packing's, 16 times over
    small = forces.solve_forces(forces.contact_network(pk))
    assert sol.rel_diff_contact_law < 1e-6
    assert np.sort(sol.backbone_forces)[::16] == pytest.approx(
        np.sort(small.backbone_forces), rel=1e-5)


@pytest.mark.slow
def test_large_jammed_packing():
    pk = jam(4096, 1e-6, 7)
    net = forces.contact_network(pk)
    sol = forces.solve_forces(net)
    check_packing_solution(pk, net, sol)
    assert sol.rel_diff_contact_law < 1e-3


# -- invariants ----------------------------------------------------------------------------
def _by_pair(net, sol):
    return {(int(a), int(b)): f for a, b, f in zip(net.i, net.j, sol.forces)}


@settings(max_examples=15, deadline=None)
@given(t=st.tuples(st.floats(-50, 50), st.floats(-50, 50)))
def test_translation_invariance(small, t):
    # Translating every centre (and wrapping) changes positions by rounding only: the same
    # contacts, and forces equal to ~κ·ε relative (κ ~ 1e3) — 1e-9 allowed.
    net0 = forces.contact_network(small)
    sol0 = forces.solve_forces(net0)
    moved = Packing.from_arrays(small.positions + np.array(t), small.radii, small.box)
    net = forces.contact_network(moved)
    sol = forces.solve_forces(net)
    a, b = _by_pair(net0, sol0), _by_pair(net, sol)
    assert a.keys() == b.keys()
    for key in a:
        assert abs(a[key] - b[key]) < 1e-9 * sol0.mean_force


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_permutation_covariance(small, seed):
    # Relabelling the disks permutes the contacts: new disk q is old disk perm[q].
    perm = np.random.default_rng(seed).permutation(small.n)
    net0 = forces.contact_network(small)
    sol0 = forces.solve_forces(net0)
    pk = Packing.from_arrays(small.positions[perm], small.radii[perm], small.box)
    net = forces.contact_network(pk)
    sol = forces.solve_forces(net)
    a = _by_pair(net0, sol0)
    assert len(a) == len(net.i)
    for q1, q2, f in zip(net.i, net.j, sol.forces):
        o1, o2 = int(perm[q1]), int(perm[q2])
        assert abs(a[(min(o1, o2), max(o1, o2))] - f) < 1e-9 * sol0.mean_force
    assert np.array_equal(net.rattler, net0.rattler[perm])


# -- networkx, loads -----------------------------------------------------------------------
def test_networkx_export(soft):
    import networkx as nx

    net = forces.contact_network(soft[0])
    g = net.to_networkx()
    assert type(g) is nx.Graph
    assert g.number_of_nodes() == net.n and g.number_of_edges() == len(net.i)
    k = int(net.backbone[0])
    assert g.nodes[k]["z"] == net.z[k] and g.nodes[k]["rattler"] is False
    assert g.nodes[k]["position"] == pytest.approx(tuple(net.positions[k]))
    c = int(net.backbone_contacts[0])
    e = g.edges[int(net.i[c]), int(net.j[c])]
    assert e["force"] == net.force[c] and e["normal"] == pytest.approx(tuple(net.normal[c]))
    # degree of the backbone subgraph = z
    sub = g.edge_subgraph([(u, v) for u, v, d in g.edges(data=True) if d["backbone"]])
    assert all(sub.degree[int(i)] == net.z[i] for i in net.backbone)


def test_cartesian_loads_carry_the_load(soft):
    # With balance, Σ_{n_x>0} f n_x = Σ_{n_x<0} f |n_x| on each disk, so both equal w_x: the
    # forward and reverse x-loads through every disk are w_x (to the balance residual).
    net = forces.contact_network(soft[2])
    sol = forces.solve_forces(net)
    wx, wy = forces.cartesian_loads(net, sol)
    assert wx.shape == (net.n_backbone,) and np.all(wx > 0) and np.all(wy > 0)
    fwd = np.zeros(net.n)
    bc = net.backbone_contacts
    f = sol.forces[bc]
    nx_ = net.normal[bc, 0]
    # from disk i the normal is n, from disk j it is −n
    np.add.at(fwd, net.i[bc], np.where(nx_ > 0, f * nx_, 0.0))
    jb = net.j[bc]
    np.add.at(fwd, jb, np.where(-nx_ > 0, -f * nx_, 0.0))
    np.testing.assert_allclose(fwd[net.backbone], wx, atol=1e-12 * sol.mean_force)
    # Σ over disks of w_x = Σ_c f |n_x| (each contact counted at both ends, ½ each)
    assert wx.sum() == pytest.approx(np.sum(f * np.abs(nx_)), rel=1e-12)
    # the backbone-ordered array form gives the same loads
    wx2, _ = forces.cartesian_loads(net, sol.backbone_forces)
    np.testing.assert_array_equal(wx, wx2)
    # a frozen result that still unpacks and indexes like the (wx, wy) tuple it was
    loads = forces.cartesian_loads(net, sol)
    assert isinstance(loads, forces.CartesianLoads) and len(loads) == 2
    assert np.array_equal(loads.wx, wx) and np.array_equal(loads[1], wy) and loads[0] is loads.wx


# -- bad input -----------------------------------------------------------------------------
def test_bad_arguments(soft):
    net = forces.contact_network(soft[0])
    with pytest.raises(InputError, match="packing must be a packing.Packing"):
        forces.contact_network("not a packing")
    with pytest.raises(InputError, match="gap_tol"):
        forces.contact_network(soft[0], gap_tol=-1.0)
    with pytest.raises(InputError, match="method must be one of"):
        forces.solve_forces(net, method="cholesky")
    with pytest.raises(InputError, match="pressure must be > 0"):
        forces.solve_forces(net, pressure=-1.0)
    with pytest.raises(InputError, match="pressure must be finite"):
        forces.solve_forces(net, pressure=float("nan"))
    with pytest.raises(InputError, match="symmetric"):
        forces.solve_forces(net, stress=[[1.0, 0.1], [0.0, 1.0]])
    with pytest.raises(InputError, match="network must be"):
        forces.solve_forces(soft[0])
    with pytest.raises(InputError, match="forces must have length"):
        forces.cartesian_loads(net, np.ones(3))
    with pytest.raises(InputError, match="positions must be finite"):
        Packing.from_arrays([[0.0, float("nan")], [1.0, 1.0]], [0.5, 0.5], (4.0, 4.0))
    if net.excess > 0:
        with pytest.raises(InputError, match="square"):
            forces.solve_forces(net, method="splu")


def _cli(argv, capsys):
    from hgrain.cli import main

    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_json_and_plot(soft, tmp_path, capsys):
    path = tmp_path / "p.npz"
    soft[0].save(path)
    png = tmp_path / "chains.png"
    rc, out, err = _cli(["forces", str(path), "--json", "--plot", str(png)], capsys)
    assert rc == 0
    data = json.loads(out)  # stdout is exactly one JSON object
    for key in ("n_backbone", "n_contacts", "status", "null_dim", "residual", "condition",
                "n_tensile", "sigma", "rel_diff_contact_law"):
        assert key in data, key
    assert data["n_backbone"] == soft[0].n_backbone and len(data["sigma"]) == 2
    assert data["residual"] < 1e-10 and data["n_tensile"] == 0
    assert png.exists() and png.stat().st_size > 1000
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp")]
    rc, out, err = _cli(["forces", str(path)], capsys)
    assert rc == 0 and "status" in out


def test_cli_bad_files(soft, tmp_path, capsys):
    text = tmp_path / "notes.npz"
    text.write_text("this is not a packing\n")
    good = tmp_path / "good.npz"
    soft[0].save(good)
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    nanfile = tmp_path / "nan.npz"
    from packing import io

    x = np.array(soft[0].positions)
    x[3, 1] = np.nan
    io.write_npz(nanfile, dict(format=np.array(io.FORMAT), version=np.array(1),
                               positions=x, radii=np.array(soft[0].radii),
                               box=np.array(tuple(soft[0].box)),
                               meta=np.array(json.dumps(dict(boundary="periodic")))))
    other = tmp_path / "other.npz"
    np.savez(other, a=np.arange(3))
    for bad in (text, trunc, nanfile, other, tmp_path / "missing.npz"):
        rc, out, err = _cli(["forces", str(bad)], capsys)
        assert rc == 2, bad
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("hgrain forces: error:"), err
        assert out == ""
    rc, out, err = _cli(["forces", str(nanfile), "--json"], capsys)
    assert rc == 2 and "finite" in err and out == ""


def test_network_and_contacts_share_box_type_and_names(walls_128):
    """One name for one thing: ``ContactNetwork.box`` is the packing's ``Box`` (it indexes and
    unpacks as (L_x, L_y)); ``i``/``j``/``in_backbone`` and ``a``/``b``/``backbone`` name the
    same contacts in both classes (the aliases are the very arrays, read-only)."""
    net = forces.contact_network(walls_128)
    c = walls_128.contacts
    assert isinstance(net.box, packing.Box) and net.box == walls_128.box
    Lx, Ly = net.box
    assert (net.box[0], net.box[1], net.box[-1]) == (Lx, Ly, Ly) == (walls_128.box.Lx,
                                                                      walls_128.box.Ly, Ly)
    assert len(net.box) == 2 and net.volume == Lx * Ly
    # a tuple given to the constructor becomes a Box with the same numbers
    other = dataclasses.replace(net, box=(Lx, Ly))
    assert isinstance(other.box, packing.Box) and other.box == net.box
    assert net.a is net.i and net.b is net.j
    assert c.i is c.a and c.j is c.b and c.in_backbone is c.backbone
    assert np.array_equal(net.i, c.a) and np.array_equal(net.in_backbone, c.backbone)
    # ``backbone`` is no alias: disk indices on the network, a contact mask on Contacts
    assert np.array_equal(net.backbone, np.flatnonzero(~c.rattler))
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.i = c.b
