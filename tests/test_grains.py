"""Tests of stats.grains: the Z = 4 grain-state map in both directions, its singular families,
the cone of non-negative forces, Ψ, the labelling conventions and the steric gaps.

Accuracy arguments used below: eps = 2.2e-16.  The inverse map is a backward-stable 2x2 solve
(pivoted elimination) in an orthonormal basis, so the loads recomputed from the returned forces
differ from the requested ones by a few eps·|f| (g -> f -> g), and recovered forces differ from
the true ones by about eps·|f|/rcond (f -> g -> f), rcond the reciprocal condition number of the
2x2 load map (measured: max |Δw|/|f| = 4.6e-16 and max |Δf|·rcond/|f| = 4.6e-16 over 2e5 grains).
"""

from __future__ import annotations

import math
import pathlib
import sys

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import naive  # noqa: E402

from packing.validation import InputError  # noqa: E402
from stats import _kernels as K  # noqa: E402
from stats import grains as G  # noqa: E402

TWO_PI = 2 * math.pi
EPS = np.finfo(float).eps


def random_angles(rng, n, gap_min=math.pi / 3, theta1=None):
    """Angle sets with gaps flat on the simplex {Δ >= gap_min} and a uniform rotation."""
    gaps = gap_min + (TWO_PI - 4 * gap_min) * rng.dirichlet(np.ones(4), size=n)
    t1 = rng.uniform(0, TWO_PI, n) if theta1 is None else np.full(n, theta1)
    th = t1[:, None] + np.concatenate([np.zeros((n, 1)), np.cumsum(gaps[:, :3], axis=1)], axis=1)
    return np.mod(th, TWO_PI)


def symmetric_family(alpha):
    """θ = (α, π − α, π + α, −α): |cos θ|, |sin θ| equal for all contacts, 2x2 map singular."""
    return np.array([alpha, math.pi - alpha, math.pi + alpha, TWO_PI - alpha])


@st.composite
def stable_angle_sets(draw):
    """Four contact angles, every ccw gap in [0.3, π − 0.05], random rotation and column order."""
    weights = [draw(st.floats(0.05, 1.0)) for _ in range(4)]
    gap_min = draw(st.floats(0.3, math.pi / 3))
    gaps = gap_min + (TWO_PI - 4 * gap_min) * np.array(weights) / sum(weights)
    assume(gaps.max() < math.pi - 0.05)
    rot = draw(st.floats(-10.0, 10.0))
    th = rot + np.concatenate([[0.0], np.cumsum(gaps[:3])])
    perm = draw(st.permutations(range(4)))
    return th[list(perm)]


# ------------------------------------------------------------------------------------------------
# forward map
# ------------------------------------------------------------------------------------------------

def test_forward_matches_naive_loops():
    rng = np.random.default_rng(1)
    f = rng.exponential(size=(500, 4))
    th = rng.uniform(-20, 20, size=(500, 4))
    s = G.grain_states(f, th)
    wx, wy, ts, fs = naive.forward(f, th)
    # same operations in a different order: a few eps relative
    np.testing.assert_allclose(s.wx, wx, rtol=1e-14)
    np.testing.assert_allclose(s.wy, wy, rtol=1e-14)
    np.testing.assert_allclose(s.theta, ts, rtol=0, atol=1e-13)   # |θ| <= 20: fmod error ~1e-15
    np.testing.assert_array_equal(s.forces, fs)
    assert np.all(np.diff(s.theta, axis=1) >= 0)
    assert np.all((s.theta >= 0) & (s.theta < TWO_PI))
    np.testing.assert_array_equal(np.take_along_axis(f, s.order, axis=1), s.forces)


def test_forward_wraps_edge_angles_into_range():
    th = np.array([[-1e-18, TWO_PI, 3 * TWO_PI + 1.0, -math.pi]])
    s = G.grain_states(np.ones((1, 4)), th)
    assert np.all((s.theta >= 0) & (s.theta < TWO_PI))
    # -1e-18 and 2π both map to 0 (the value just below 2π rounds to 2π, which is 0)
    np.testing.assert_array_equal(s.theta[0, :2], [0.0, 0.0])


def test_forward_balance_residual_of_balanced_grain_is_zero():
    th = np.array([[0.0, math.pi / 2, math.pi, 3 * math.pi / 2]])
    s = G.grain_states(np.full((1, 4), 2.0), th)
    assert s.balance[0] < 1e-15 and s.wx[0] == pytest.approx(2.0) and s.wy[0] == pytest.approx(2.0)
    s = G.grain_states(np.array([[1.0, 0, 0, 0]]), th)
    assert s.balance_rel[0] == pytest.approx(1.0)


def test_forward_rejects_tensile_and_bad_shapes():
    th = np.zeros((4, 4))
    f = np.ones((4, 4))
    f[3, 1] = -0.5
    with pytest.raises(InputError, match=r"forces must be >= 0, got -0.5 at index \(3, 1\)"):
        G.grain_states(f, th)
    assert G.grain_states(f, th, allow_tensile=True).n == 4
    with pytest.raises(InputError, match="shape"):
        G.grain_states(np.ones((4, 3)), np.ones((4, 3)))
    with pytest.raises(InputError, match="finite"):
        G.grain_states(np.full((1, 4), np.nan), np.zeros((1, 4)))


# ------------------------------------------------------------------------------------------------
# inverse map off the singular families
# ------------------------------------------------------------------------------------------------

def test_inverse_matches_dense_solve():
    rng = np.random.default_rng(2)
    th = random_angles(rng, 4000)
    wx, wy = rng.exponential(size=4000), rng.exponential(size=4000)
    r = G.forces_from_state(wx, wy, th)
    keep = r.rcond > 1e-3        # off the singular families: both solves good to ~1e3 eps
    assert keep.mean() > 0.9
    fd = naive.dense_inverse(wx[keep], wy[keep], th[keep])
    scale = np.abs(fd).max(axis=1, keepdims=True)
    assert np.max(np.abs(r.forces[keep] - fd) / scale) < 1e-12
    assert np.all(r.status[keep] == K.INV_OK)


@settings(max_examples=300, deadline=None)
@given(stable_angle_sets(), st.floats(1e-3, 1e3), st.floats(1e-3, 1e3))
def test_round_trip_state_forces_state(theta, wx, wy):
    r = G.forces_from_state([wx], [wy], theta[None, :])
    assert np.all(np.isfinite(r.forces))
    if r.status[0] >= K.INV_SINGULAR_CONSISTENT:
        return  # measure zero for random floats; the families are tested explicitly below
    s = G.grain_states(r.forces, theta[None, :], allow_tensile=True)
    fnorm = np.abs(r.forces).sum()
    err = max(abs(s.wx[0] - wx), abs(s.wy[0] - wy))
    # backward stability: |Δw| <= a few eps |f|; 1e-14 |f|_1 leaves a factor 20 of margin
    assert err <= 1e-14 * fnorm
    if r.stable()[0]:
        # inside 𝒮, |f|_1 <= 2 (w_x + w_y) (|cos| + |sin| >= 1), so the error is relative to w
        assert err <= 1e-12 * (wx + wy)
    # the angles come back as the sorted, wrapped input (exactly: sorting only moves them)
    np.testing.assert_array_equal(s.theta, naive.forward(r.forces, theta[None, :])[2])
    assert s.balance[0] <= 1e-14 * fnorm


@settings(max_examples=300, deadline=None)
@given(stable_angle_sets(), st.floats(1e-3, 1e3), st.floats(1e-3, 1e3))
def test_round_trip_forces_state_forces(theta, a, b):
    basis = G.cone_basis(theta[None, :])
    f = basis.forces([a], [b])                 # balanced, >= 0: a stable grain
    s = G.grain_states(f, theta[None, :])
    r = G.forces_from_state(s.wx, s.wy, theta[None, :])
    if r.status[0] >= K.INV_SINGULAR_CONSISTENT:
        return
    err = np.abs(r.forces - f).max()
    # forward error <= cond · backward error; 1e-13/rcond allows ~200x the measured constant
    assert err <= 1e-13 * np.abs(f).max() / r.rcond[0]
    if r.rcond[0] > 1e-2:
        assert err <= 1e-12 * np.abs(f).max()
    assert r.stable(tol=1e-12 * np.abs(f).max() / r.rcond[0])[0]


def test_round_trip_bulk_accuracy():
    """Vectorised round trip over many stable grains (the numbers quoted in the report)."""
    rng = np.random.default_rng(3)
    n = 100_000
    th = random_angles(rng, n)
    basis = G.cone_basis(th)
    f = basis.forces(rng.exponential(size=n), rng.exponential(size=n))
    s = G.grain_states(f, th)
    r = G.forces_from_state(s.wx, s.wy, th)
    s2 = G.grain_states(r.forces, th, allow_tensile=True)
    dw = np.hypot(s2.wx - s.wx, s2.wy - s.wy) / np.hypot(s.wx, s.wy)
    assert dw.max() < 1e-13                               # g -> f -> g
    df = np.abs(r.forces - f).max(axis=1) / np.abs(f).max(axis=1)
    assert np.max(df * r.rcond) < 1e-14                   # f -> g -> f, ~eps/rcond
    assert np.median(df) < 1e-14


# ------------------------------------------------------------------------------------------------
# singular families
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("alpha", [0.3, math.pi / 4, 1.0, 1.3])
def test_exactly_on_symmetric_family_consistent_loads(alpha):
    th = symmetric_family(alpha)[None, :]
    # balanced forces (p, q, p, q); loads (p + q)(cos α, sin α)
    p, q = 0.3, 1.1
    f_true = np.array([[p, q, p, q]])
    s = G.grain_states(f_true, th)
    r = G.forces_from_state(s.wx, s.wy, th)
    assert r.status[0] == K.INV_SINGULAR_CONSISTENT
    assert "singular: loads do not determine the forces" in r.message(0)
    assert np.all(np.isfinite(r.forces)) and r.jacobian[0] < 1e-14
    # minimum-norm member of the solution line p' + q' = p + q: all four equal (p + q)/2
    np.testing.assert_allclose(r.forces[0], np.full(4, (p + q) / 2), rtol=1e-12)
    np.testing.assert_allclose(r.forces, naive.min_norm_balanced(s.wx, s.wy, th), atol=1e-12)
    assert r.load_residual[0] < 1e-14 and r.balance_residual[0] < 1e-14
    assert r.stable()[0]


@pytest.mark.parametrize("alpha", [0.3, 1.0])
def test_exactly_on_symmetric_family_inconsistent_loads(alpha):
    th = symmetric_family(alpha)[None, :]
    wx, wy = np.array([1.0]), np.array([1.0 + 0.7 * math.tan(alpha)])    # not ∝ (cos α, sin α)
    r = G.forces_from_state(wx, wy, th)
    assert r.status[0] == K.INV_SINGULAR_INCONSISTENT
    assert np.all(np.isfinite(r.forces)) and np.abs(r.forces).max() < 10
    # least squares: the same as the SVD-null-space reference, residual = the load component
    # perpendicular to (cos α, sin α)
    np.testing.assert_allclose(r.forces, naive.min_norm_balanced(wx, wy, th), atol=1e-12)
    perp = abs(-math.sin(alpha) * wx[0] + math.cos(alpha) * wy[0])
    assert r.load_residual[0] == pytest.approx(perp, rel=1e-12)
    assert not r.stable()[0]


def test_symmetric_family_under_relabelling_and_rotation_by_pi():
    """The family is closed under permutations of the contacts and under θ -> θ + π."""
    th = symmetric_family(0.7)
    for shift in (0.0, math.pi):
        t = np.mod(th[[2, 0, 3, 1]] + shift, TWO_PI)[None, :]
        r = G.forces_from_state([2 * math.cos(0.7)], [2 * math.sin(0.7)], t)
        assert r.status[0] == K.INV_SINGULAR_CONSISTENT
        np.testing.assert_allclose(r.forces[0], np.ones(4), rtol=1e-12)


@pytest.mark.parametrize("delta", [1e-8, -1e-8])
def test_near_symmetric_family(delta):
    alpha = 0.8
    th = symmetric_family(alpha)
    th[0] += delta
    th = th[None, :]
    basis = G.cone_basis(th)
    f_true = basis.forces([0.7], [1.3])
    s = G.grain_states(f_true, th)
    r = G.forces_from_state(s.wx, s.wy, th)
    # rcond ~ |δ|: flagged, but the forces are the exact (unique) solve
    assert r.status[0] == K.INV_ILL_CONDITIONED
    assert 1e-10 < r.rcond[0] < 1e-6
    # accuracy ~ eps/rcond ~ 2e-8 relative; 1e-6 leaves a factor 50
    np.testing.assert_allclose(r.forces, f_true, atol=1e-6 * np.abs(f_true).max())
    # g -> f -> g stays at rounding level (backward stability)
    s2 = G.grain_states(r.forces, th)
    assert abs(s2.wx[0] - s.wx[0]) + abs(s2.wy[0] - s.wy[0]) < 1e-14 * (s.wx[0] + s.wy[0])
    # arbitrary loads near the family: large but finite forces, flagged, never silent
    r = G.forces_from_state([1.0], [0.2], th)
    assert r.status[0] == K.INV_ILL_CONDITIONED and np.all(np.isfinite(r.forces))
    assert r.load_residual[0] < 1e-14 * np.abs(r.forces).sum()


def _det_along(theta_a, theta_b, s):
    t = (1 - s) * theta_a + s * theta_b
    return G.cone_basis(t[None, :]).det[0]


def test_generic_singular_point_found_by_root_finding():
    """det K = 0 is a hypersurface, not just the symmetric family: find a point on it away from
    that family and check the status logic there."""
    rng = np.random.default_rng(5)
    th = random_angles(rng, 20000, theta1=0.1)      # θ₁ fixed: the ccw order never changes
    det = G.cone_basis(th).det
    neg = th[np.flatnonzero(det < 0)[0]]
    pos = th[np.flatnonzero(det > 0)[0]]
    s0 = brentq(lambda s: _det_along(neg, pos, s), 0.0, 1.0, xtol=1e-16, rtol=4 * EPS)
    t = ((1 - s0) * neg + s0 * pos)[None, :]
    # not the symmetric family: the |cos θ| differ between contacts
    assert np.ptp(np.abs(np.cos(t))) > 1e-2
    basis = G.cone_basis(t)
    assert basis.status[0] == K.CONE_SINGULAR or abs(basis.det[0]) < 1e-13
    f_true = basis.forces([1.0], [0.5])
    s = G.grain_states(f_true, t)
    r = G.forces_from_state(s.wx, s.wy, t)
    assert r.status[0] in (K.INV_ILL_CONDITIONED, K.INV_SINGULAR_CONSISTENT)
    assert np.all(np.isfinite(r.forces))
    s2 = G.grain_states(r.forces, t, allow_tensile=True)
    assert abs(s2.wx[0] - s.wx[0]) + abs(s2.wy[0] - s.wy[0]) < 1e-12 * (s.wx[0] + s.wy[0])
    if r.status[0] == K.INV_SINGULAR_CONSISTENT:
        # a member of the solution line with the smallest norm
        assert np.linalg.norm(r.forces) <= np.linalg.norm(f_true) * (1 + 1e-9)
    else:
        assert np.abs(r.forces - f_true).max() <= 1e-13 / r.rcond[0] * np.abs(f_true).max()


def test_degenerate_collinear_contacts():
    th = np.array([[0.0, 0.0, math.pi, math.pi]])
    r = G.forces_from_state([1.0], [0.0], th)
    assert r.status[0] == K.INV_DEGENERATE
    assert np.all(np.isfinite(r.forces))
    # balanced along x: f1 + f2 = f3 + f4 and loads: f1 + f2 + f3 + f4 = 2 -> min norm: all 1/2
    np.testing.assert_allclose(r.forces[0], np.full(4, 0.5), atol=1e-12)


def test_inverse_validates_loads():
    with pytest.raises(InputError, match="wx must be >= 0"):
        G.forces_from_state([-1.0], [1.0], np.zeros((1, 4)))
    with pytest.raises(InputError, match="one entry per grain"):
        G.forces_from_state([1.0, 2.0], [1.0, 2.0], np.zeros((1, 4)))


# ------------------------------------------------------------------------------------------------
# Ψ and the cone
# ------------------------------------------------------------------------------------------------

def test_psi_and_stable_state_on_the_cross():
    th = np.array([[0.0, math.pi / 2, math.pi, 3 * math.pi / 2]] * 3)
    wx, wy = np.array([1.0, 1.0, 1.0]), np.array([1.0, 0.0, 2.0])
    r = G.forces_from_state(wx, wy, th)
    np.testing.assert_allclose(r.forces, [[1, 1, 1, 1], [1, 0, 1, 0], [1, 2, 1, 2]], atol=1e-15)
    assert np.all(G.stable_state(wx, wy, th, tol=1e-15))
    assert np.array_equal(G.psi(np.array([[1, 0, 1, 0], [1, -1e-3, 1, 1.0]])), [True, False])
    assert np.array_equal(G.psi(np.array([[1, -1e-3, 1, 1.0]]), tol=1e-2), [True])


def test_stable_fraction_matches_cone_membership():
    """Ψ(g) from the inverse map agrees with 'the loads lie in the image of the cone'."""
    rng = np.random.default_rng(6)
    th = random_angles(rng, 5000)
    wx, wy = rng.exponential(size=5000), rng.exponential(size=5000)
    stable = G.stable_state(wx, wy, th)
    basis = G.cone_basis(th)
    ab = np.linalg.solve(basis.kmat, np.stack([wx, wy], axis=1)[..., None])[..., 0]
    in_cone = np.all(ab >= 0, axis=1)
    ok = np.abs(basis.det) > 1e-6           # away from the singular families
    assert np.array_equal(stable[ok], in_cone[ok])
    assert 0.1 < stable.mean() < 0.5


def test_cone_rays_match_enumeration_and_jacobian_identity():
    rng = np.random.default_rng(7)
    th = random_angles(rng, 1000, gap_min=0.4)
    th = th[G.sorted_gaps(np.sort(th, axis=1)).max(axis=1) < math.pi - 0.01][:300]   # spanning
    perm = rng.permuted(np.tile(np.arange(4), (300, 1)), axis=1)
    th = np.take_along_axis(th, perm, axis=1)             # any column order
    basis = G.cone_basis(th)
    assert np.all(basis.status != K.CONE_NOT_SPANNING)
    ref = naive.extreme_rays(th)
    for g in range(300):
        assert len(ref[g]) == 2
        for ray in basis.rays[g]:
            assert min(np.abs(ray - r).max() for r in ref[g]) < 1e-12
            assert np.all(ray >= 0) and np.count_nonzero(ray > 1e-12) == 3
    # each ray is balanced, and K maps cone coordinates to loads
    c, s = np.cos(th), np.sin(th)
    for k in range(2):
        assert np.abs(np.sum(basis.rays[:, k] * c, axis=1)).max() < 1e-15
        assert np.abs(np.sum(basis.rays[:, k] * s, axis=1)).max() < 1e-15
    st_ = G.grain_states(basis.forces(np.full(300, 2.0), np.full(300, 3.0)), th)
    np.testing.assert_allclose(st_.wx, basis.kmat[:, 0] @ [2.0, 3.0], rtol=1e-14)
    np.testing.assert_allclose(st_.wy, basis.kmat[:, 1] @ [2.0, 3.0], rtol=1e-14)
    # |det K| = (orthonormal-basis Jacobian) x |det(N^T R)| = jac · sqrt(1 − (r_A·r_B)²)
    jac = G.forces_from_state(np.ones(300), np.ones(300), th).jacobian
    rho = np.sum(basis.rays[:, 0] * basis.rays[:, 1], axis=1)
    np.testing.assert_allclose(np.abs(basis.det), jac * np.sqrt(1 - rho ** 2), atol=1e-14)


def test_cone_not_spanning_and_coordinates():
    th = np.array([[0.0, 0.5, 1.0, 1.5], [0.0, math.pi / 2, math.pi, 3 * math.pi / 2]])
    basis = G.cone_basis(th)
    assert basis.status[0] == K.CONE_NOT_SPANNING and np.all(basis.rays[0] == 0)
    assert basis.status[1] == K.CONE_OK
    f = basis.forces([0.0, 1.5], [0.0, 0.25])
    cc = G.cone_coordinates(f[1:], th[1:])
    ab, res, _ = cc                       # still unpacks like the tuple it used to be
    assert ab is cc.coords and res is cc.residual and cc.basis.status[0] == K.CONE_OK
    assert cc[1] is cc.residual and len(cc) == 3
    np.testing.assert_allclose(ab[0], [1.5, 0.25], rtol=1e-14)
    assert res[0] < 1e-15


def test_cone_ccw_ordered_follows_labels():
    rng = np.random.default_rng(8)
    th = random_angles(rng, 50)                         # ccw from a random first contact
    sorted_basis = G.cone_basis(th)
    lab_basis = G.cone_basis(th, ccw_ordered=True)
    # same rays as sets; the labels A (contacts 1, 3) / B (2, 4) follow the given first column
    assert np.all(lab_basis.rays[:, 0, 0] > 0) and np.all(lab_basis.rays[:, 0, 2] > 0)
    assert np.all(lab_basis.rays[:, 1, 1] > 0) and np.all(lab_basis.rays[:, 1, 3] > 0)
    np.testing.assert_allclose(np.abs(lab_basis.det), np.abs(sorted_basis.det), rtol=1e-12)
    with pytest.raises(InputError, match="counterclockwise"):
        G.cone_basis(th[:, ::-1], ccw_ordered=True)


# ------------------------------------------------------------------------------------------------
# labelling
# ------------------------------------------------------------------------------------------------

def test_labelled_first_contact_is_a_cyclic_relabelling_with_uniform_theta1():
    from scipy.stats import kstest
    rng = np.random.default_rng(9)
    n = 20000
    th = random_angles(rng, n)
    f = rng.exponential(size=(n, 4))
    s = G.grain_states(f, th)
    lab = G.labelled_first_contact(s, seed=3)
    np.testing.assert_allclose(lab.gaps.sum(axis=1), TWO_PI, rtol=1e-15)
    for g in rng.integers(0, n, 20):
        k = lab.shift[g]
        np.testing.assert_array_equal(lab.theta[g], np.roll(s.theta[g], -k))
        np.testing.assert_array_equal(lab.forces[g], np.roll(s.forces[g], -k))
    np.testing.assert_allclose(np.mod(np.diff(lab.theta, axis=1), TWO_PI), lab.gaps[:, :3],
                               atol=1e-14)
    # θ₁ uniform in the labelled convention, not in the sorted one (θ₁ = min < 2π − 3·π/3 = π)
    assert kstest(lab.theta1 / TWO_PI, "uniform").pvalue > 1e-4
    assert s.theta[:, 0].max() < math.pi
    # seeded: reproducible
    np.testing.assert_array_equal(G.labelled_first_contact(s, seed=3).shift, lab.shift)


# ------------------------------------------------------------------------------------------------
# steric exclusion
# ------------------------------------------------------------------------------------------------

def _gap_by_coordinates(r, ra, rb):
    """Independent route: place the two neighbours touching each other and the centre disk, and
    measure the angle between the centre-to-neighbour vectors with atan2."""
    a, b, c = r + ra, r + rb, ra + rb
    # neighbour A on the x axis at distance a; B at distance b and |AB| = c
    xb = (a * a + b * b - c * c) / (2 * a)
    yb = math.sqrt(b * b - xb * xb)
    return math.atan2(yb, xb)


def test_steric_min_gap():
    assert G.steric_min_gap(0.5, 0.5, 0.5) == pytest.approx(math.pi / 3, rel=1e-15)
    assert G.steric_min_gap(3.0, 3.0, 3.0) == pytest.approx(math.pi / 3, rel=1e-15)
    for r, ra, rb in [(0.5, 0.7, 0.7), (0.7, 0.5, 0.5), (0.5, 0.5, 0.7), (0.6, 0.9, 0.4)]:
        assert G.steric_min_gap(r, ra, rb) == pytest.approx(_gap_by_coordinates(r, ra, rb),
                                                            rel=1e-13)
    lo, hi = G.mixture_gap_range([0.5, 0.7, 0.5])
    # 1:1.4 diameters: large centre with small neighbours 49.25°, small with large 71.37°
    assert math.degrees(lo) == pytest.approx(49.2486, abs=1e-3)
    assert math.degrees(hi) == pytest.approx(71.3707, abs=1e-3)
    arr = G.steric_min_gap(np.array([0.5, 0.7]), 0.5, 0.5)
    assert arr.shape == (2,)
    with pytest.raises(InputError, match="ra must be > 0"):
        G.steric_min_gap(0.5, -1.0, 0.5)
