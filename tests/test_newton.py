"""The Newton polisher (packing.newton): its Hessian, its fallbacks, its determinism.

The Hessian is checked against central differences of a brute-force gradient written
independently in tests/naive_packing.py (all pairs, all images, plain numpy), for the general
law f = σ^(−k)(δ/σ)^(α−1) with k = 0 and k = 1, harmonic and Hertz, periodic and walled, one and
two box scales; the gradient also against the FIRE kernel's own forces.
"""

from __future__ import annotations

import numpy as np
import pytest

import packing
from packing import _kernels as K
from packing import _kernels_fire as KF
from packing import newton as NW
from packing import polishing
from tests import naive_packing as naive


def _random_state(n, boundary, seed, phi=1.0):
    """Disks of diameters 1 and 1.4 at random in a box of packing fraction phi (many overlaps)."""
    rng = np.random.default_rng(seed)
    rad = np.where(np.arange(n) % 2 == 0, 0.5, 0.7)
    side = np.sqrt(np.pi * np.sum(rad ** 2) / phi)
    L = np.array([side * 1.1, side / 1.1])
    s = rng.random((n, 2))
    if boundary == "walls":
        s = 0.05 + 0.9 * s
    return s, L, rad


def _moved(s, L, z, dof, box_dof):
    """The state at (u, λ) = z: x' = (x + u) e^λ, L' = L e^λ (docs/physics.md (3.9))."""
    x = s * L
    u = np.zeros_like(x)
    live = dof >= 0
    u[live, 0] = z[dof[live]]
    u[live, 1] = z[dof[live] + 1]
    lam = np.array([z[b] if b >= 0 else 0.0 for b in box_dof])
    e = np.exp(lam)
    return (x + u) * e, L * e, e


def _naive_grad(x, L, rad, boundary, alpha, kexp, pt, g, dof, box_dof, scale=(1.0, 1.0)):
    """∂ℋ/∂(u, λ) at x' = (x + u) e^λ: the brute-force ∂ℋ/∂x' times ∂x'/∂u = e^λ (``scale``),
    and the log-scale derivatives at x' (scales compose: ∂/∂λ at λ is the one at x')."""
    G, Gb = naive.enthalpy_gradient(x, rad, L, boundary, alpha=alpha, kexp=kexp, pressure=pt,
                                    gravity=g)
    G = G * np.asarray(scale)
    m = int(max(dof.max() + 2, box_dof.max() + 1))
    out = np.zeros(m)
    live = dof >= 0
    out[dof[live]] = G[live, 0]
    out[dof[live] + 1] = G[live, 1]
    for a, b in enumerate(box_dof):
        if b >= 0:
            out[b] += Gb[a]
    return out


CASES = [("periodic", 1, 2.0, 0.0, 0.0), ("periodic", 2, 2.5, 0.0, 0.0),
         ("periodic", 1, 2.5, 1.0, 0.0), ("walls", 2, 2.0, 0.0, 0.0),
         ("walls", 2, 2.5, 1.0, 0.0), ("walls", 1, 2.0, 0.0, 0.3),
         ("walls", 2, 2.0, 1.0, 0.2)]


@pytest.mark.parametrize("boundary, mode, alpha, kexp, g", CASES)
def test_hessian_matches_finite_differences_of_naive_gradient(boundary, mode, alpha, kexp, g):
    n = 14
    s, L, rad = _random_state(n, boundary, seed=int(10 * alpha + 3 * mode + kexp))
    pt = 0.01
    H, grad, dof, box_dof = NW.system(s, L, rad, periodic=boundary == "periodic",
                                      scale_mode=mode, pressure=pt, alpha=alpha, kexp=kexp,
                                      gravity=g, rattler=np.zeros(n, bool), pin=False)
    ref = _naive_grad(s * L, L, rad, boundary, alpha, kexp, pt, g, dof, box_dof)
    assert grad.size == ref.size
    # the same sums in another order: rounding of the largest terms (~1)
    np.testing.assert_allclose(grad, ref, rtol=0, atol=1e-13)
    Hd = H.toarray()
    assert np.abs(Hd - Hd.T).max() <= 1e-13 * np.abs(Hd).max()
    h = 1e-6
    fd = np.zeros_like(Hd)
    for q in range(grad.size):
        z = np.zeros(grad.size)
        z[q] = h
        xp, Lp, ep = _moved(s, L, z, dof, box_dof)
        z[q] = -h
        xm, Lm, em = _moved(s, L, z, dof, box_dof)
        fd[:, q] = (_naive_grad(xp, Lp, rad, boundary, alpha, kexp, pt, g, dof, box_dof, ep)
                    - _naive_grad(xm, Lm, rad, boundary, alpha, kexp, pt, g, dof, box_dof, em)
                    ) / (2 * h)
    # central differences: truncation ~h²·|g'''| (overlaps here >= ~1e-3 σ, so |g'''| <~ 1e3
    # for Hertz) plus rounding ~1e-16/h: both below 1e-6 of the largest entry (~1)
    assert np.abs(Hd - fd).max() <= 1e-6 * np.abs(Hd).max(), np.abs(Hd - fd).max()


@pytest.mark.parametrize("kexp", [0.0, 1.0])
@pytest.mark.parametrize("boundary, mode", [("periodic", 1), ("walls", 2)])
def test_gradient_is_the_fire_kernels_forces(boundary, mode, kexp):
    """k = 1 is the default law's kernel (scaled = False), k = 0 the scaled law's."""
    n = 30
    s, L, rad = _random_state(n, boundary, seed=5)
    periodic = boundary == "periodic"
    pt = 0.003
    _, grad, dof, box_dof = NW.system(s, L, rad, periodic=periodic, scale_mode=mode,
                                      pressure=pt, alpha=2.0, kexp=kexp,
                                      rattler=np.zeros(n, bool), pin=False)
    F = np.zeros_like(s)
    out = np.zeros(K.N_OUT)
    K.evaluate(s, L, rad, periodic, False, 2.0, kexp == 0.0, 0.0, 0.3, F, out)
    Fb = np.zeros(2)
    KF._box_forces(out, L, mode, pt, pt, Fb)
    live = dof >= 0
    np.testing.assert_allclose(grad[dof[live]], -F[live, 0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(grad[dof[live] + 1], -F[live, 1], rtol=0, atol=1e-14)
    for q in range(1 if mode == 1 else 2):
        assert grad[box_dof[q]] == pytest.approx(-Fb[q], rel=1e-12, abs=1e-14)


def test_law_general_exponent():
    """f, U, k_n of the general law against their definitions (U' = f, f' = k_n by FD)."""
    from packing import _newton_kernels as NK

    for alpha in (2.0, 2.5, 3.0):
        for kexp in (0.0, 1.0):
            sig, x, h = 1.2, 0.01, 1e-7
            f, U, kn = NK.law(x, sig, alpha, kexp)
            assert f == pytest.approx(sig ** -kexp * x ** (alpha - 1), rel=1e-14)
            up = NK.law(x + h / sig, sig, alpha, kexp)
            um = NK.law(x - h / sig, sig, alpha, kexp)
            assert (up[1] - um[1]) / (2 * h) == pytest.approx(f, rel=1e-7)  # dU/dδ = f
            assert (up[0] - um[0]) / (2 * h) == pytest.approx(kn, rel=1e-7)  # df/dδ = k_n


# --------------------------------------------------------------- the polisher on packings ---
def _fire_state(scene, ftol):
    """A FIRE state at a loose ftol (the polisher's start) and the scene's radii."""
    p = packing.jam(scene, ftol=ftol, ptol=1e-2)
    L = np.array(tuple(p.box))
    return p.positions / L, L, p.radii.copy()


@pytest.fixture(scope="module")
def start_256():
    # FIRE to ftol 1e-5, where jam(newton=True) first tries (polishing.NEWTON_FTOL); from 1e-4
    # the default law's step closes a near contact on this seed (contacts changed: refused)
    return _fire_state(packing.Scene(n=256, pressure=1e-3, seed=4), 1e-5)


def _polish(start, **kw):
    s, L, rad = start
    opts = dict(periodic=True, scale_mode=1, pressure=1e-3, ftol=1e-10, ptol=1e-6, alpha=2.0)
    opts.update(kw)
    return NW.polish_state(s, L, rad, **opts)


def test_polish_converges_quadratically_on_the_same_network(start_256):
    s, L, rad = start_256
    res = _polish(start_256)
    assert res.converged, res.message
    # quadratic: from r ~ 1e5 (residual 1e-5 against ftol 1e-10) in a handful of iterations
    assert res.iterations <= 6
    # the same backbone contacts as at the start (checked inside too: here from the outside)
    c0 = packing.Packing.from_arrays(s * L, rad, tuple(L)).contacts
    c1 = packing.Packing.from_arrays(res.s * res.L, rad, tuple(res.L)).contacts
    def key(c):
        return sorted(zip(np.minimum(c.a, c.b)[c.backbone], np.maximum(c.a, c.b)[c.backbone]))
    assert key(c0) == key(c1)
    # independently: the naive forces at the result meet the tolerance
    G, Gb = naive.enthalpy_gradient(res.s * res.L, rad, res.L, pressure=1e-3, kexp=1.0)
    fbar = res.out[K.O_FBAR]
    assert np.abs(G).max() <= 1e-10 * fbar * 1.01
    assert abs(res.out[K.O_P] - 1e-3) <= 1e-6 * 1e-3


def test_polish_is_bitwise_deterministic(start_256):
    a = _polish(start_256)
    b = _polish(start_256)
    assert a.converged
    assert np.array_equal(a.s, b.s) and np.array_equal(a.L, b.L)
    assert a.ratios == b.ratios


def test_jam_newton_lands_in_the_same_state_as_fire():
    sc = FALLBACK_SCENE  # a seed on which the polish is tried (see there)
    f = packing.jam(sc, integrator=FORM)
    n1 = packing.jam(sc, newton=True, integrator=FORM)
    n2 = packing.jam(sc, newton=True, integrator=FORM)
    assert f.converged and n1.converged
    assert not np.array_equal(n1.positions, f.positions)  # the polish did end the jam
    assert np.array_equal(n1.positions, n2.positions)  # deterministic through jam
    assert n1.n_contacts == f.n_contacts and n1.excess == f.excess
    # the two minimisers stop at residuals <= ftol·<f> on the same network: the states differ
    # by at most ~residual / (lowest stiffness) (~1e-9 / 1e-4 relative here)
    assert n1.phi == pytest.approx(f.phi, rel=1e-7)
    assert n1.residual <= n1.ftol


# ------------------------------------------------------------------------ fallbacks -------
def _spy_polishes(monkeypatch):
    """Record every NewtonResult that jam's polisher returns (the list fills as jam runs)."""
    seen = []
    real = NW.polish_state

    def spy(*a, **k):
        r = real(*a, **k)
        seen.append(r)
        return r

    monkeypatch.setattr(NW, "polish_state", spy)
    return seen


def _jam_with(monkeypatch, name, fake):
    monkeypatch.setattr(NW, name, fake)
    seen = _spy_polishes(monkeypatch)
    p = packing.jam(FALLBACK_SCENE, newton=True, integrator=FORM)
    # every try failed: FIRE ran on untouched, so the packing is bitwise the plain one
    assert np.array_equal(p.positions, PLAIN[0].positions) and p.steps == PLAIN[0].steps
    assert p.converged
    return p, seen


# a seed whose jam reaches the polisher's gate at a chunk end (seed 2 did under the scaled law;
# under the default law it passes the gate within one chunk and no polish is tried), in FIRE's
# Euler form (the Verlet form, faster, passes the gate within a chunk here too)
FALLBACK_SCENE = packing.Scene(n=256, pressure=1e-4, seed=3)
FORM = "euler"
PLAIN = []


@pytest.fixture(autouse=True, scope="module")
def _plain_jam():
    PLAIN.append(packing.jam(FALLBACK_SCENE, integrator=FORM))
    yield
    PLAIN.clear()


def test_fallback_singular(monkeypatch):
    p, seen = _jam_with(monkeypatch, "_solve",
                        lambda spla, H, g, nbox=0: (None, "singular Hessian (x)"))
    assert seen and seen[0].status is NW.NewtonStatus.SINGULAR
    assert p.converged  # FIRE took over


def test_fallback_singular_from_superlu(start_256):
    """A Hessian with a zero row (a translation left unpinned) is refused by SuperLU."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    H = sp.csc_matrix(np.diag([1.0, 0.0, 2.0]))
    step, why = NW._solve(spla, H, np.ones(3))
    assert step is None and "singular" in why


def test_fallback_no_decrease(monkeypatch):
    real = NW._solve

    def uphill(spla, H, g, nbox=0):
        step, why = real(spla, H, g, nbox)
        return (None if step is None else -step), why

    p, seen = _jam_with(monkeypatch, "_solve", uphill)
    assert seen and seen[0].status is NW.NewtonStatus.NO_DECREASE
    assert p.converged


def test_fallback_contacts(monkeypatch):
    p, seen = _jam_with(monkeypatch, "_network_change",
                        lambda k0, kt, rat, n: "closes a new backbone contact (disks 1 and 2)")
    assert seen and seen[0].status is NW.NewtonStatus.CONTACTS
    assert p.converged
    # retried only a decade of residual lower each time, at most NEWTON_TRIES times
    assert 1 <= len(seen) <= polishing.NEWTON_TRIES
    for a, b in zip(seen, seen[1:]):
        assert b.ratios[0] <= a.ratios[0] / polishing.NEWTON_RETRY


def test_fallback_rattlers(monkeypatch):
    p, seen = _jam_with(monkeypatch, "_relax_rattlers",
                        lambda s, *a: s + np.where(np.arange(len(s))[:, None] % 7 == 0, 1e-3, 0))
    assert seen and seen[0].status in (NW.NewtonStatus.RATTLERS, NW.NewtonStatus.CONTACTS)
    assert p.converged


def test_network_change_detection():
    n = 10
    rat = np.zeros(n, bool)
    rat[9] = True
    k0 = np.sort(np.array([0 * n + 1, 1 * n + 2, 2 * n + 9]))
    assert NW._network_change(k0, k0, rat, n) is None
    assert NW._network_change(k0, k0[k0 != 2 * n + 9], rat, n) is None  # a rattler's contact
    assert "opens" in NW._network_change(k0, k0[k0 != 1 * n + 2], rat, n)
    assert "closes" in NW._network_change(k0, np.sort(np.append(k0, 3 * n + 4)), rat, n)
    # the same pair touching through a second image is a new contact too
    assert "closes" in NW._network_change(k0, np.sort(np.append(k0, 1)), rat, n)


# seeds on which the polish is tried at all (FIRE can pass from above the polisher's gate to
# the final tolerance within one 2000-step chunk, and then no polish is tried): asserted below
@pytest.mark.parametrize("kw, seed", [(dict(contact_law="hertz"), 3), (dict(boundary="walls"), 3),
                                      (dict(boundary="walls", protocol="grow"), 1),
                                      (dict(boundary="walls", gravity=1e-6), 1)],
                         ids=["hertz", "walls", "walls-grow", "walls-gravity"])
def test_jam_newton_other_scenes(kw, seed, monkeypatch):
    """Hertz, walls with two pistons, walls with one common scale, gravity: the polish converges
    (it is not a fallback) and lands on FIRE's network and φ."""
    seen = _spy_polishes(monkeypatch)
    sc = packing.Scene(n=512, pressure=1e-4, seed=seed, **kw)
    f = packing.jam(sc)
    n = packing.jam(sc, newton=True)
    assert f.converged and n.converged, (f.message, n.message)
    assert seen, "no polish was tried on this seed (precondition of the test)"
    assert seen[-1].converged, seen[-1].message
    assert n.n_contacts == f.n_contacts and n.excess == f.excess
    # both stop within ftol on one network: φ agrees to ~residual / lowest stiffness
    assert n.phi == pytest.approx(f.phi, rel=1e-6)
    if n.wall_loads is not None and kw.get("protocol") != "grow":
        # every piston on target (the gravity case: the top wall carries p_t)
        assert abs(n.wall_loads[1] - 1e-4) <= n.ptol * 1e-4
        assert abs(n.wall_loads[3] - 1e-4) <= n.ptol * 1e-4


def test_jam_newton_threads_bitwise():
    """The polish is serial; FIRE is bitwise the same with any thread count, so is the result."""
    import warnings

    sc = packing.Scene(n=256, pressure=1e-4, seed=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # serial fallback of threads, if any
        a = packing.jam(sc, newton=True, threads=1)
        b = packing.jam(sc, newton=True, threads=2)
    assert a.converged
    assert np.array_equal(a.positions, b.positions) and a.box == b.box and a.steps == b.steps


def test_system_takes_the_weight_rule_for_its_default_rattlers_under_gravity():
    # a walled packing under gravity: the weight holds disks the zero-load rule calls rattlers
    # (2 against 9 here); system(rattler=None) must use the rule the verdict uses
    from packing.rattlers import gravity_rattlers

    p = packing.jam(packing.Scene(n=128, boundary="walls", gravity=1e-5, pressure=1e-4, seed=1))
    assert p.converged
    L = np.array(p.box)
    s = np.asarray(p.positions) / L
    rad = np.asarray(p.radii)
    nl, _ = NW._contacts(s, L, rad, False)
    a, b, _, normal, _ = K.contact_list(s, L, rad, False, 0.0, nl, nl.shape[0])
    weight = gravity_rattlers(128, a, b, normal)
    zero_load = K.rattler_mask(128, a, b, normal)[0]
    assert weight.sum() < zero_load.sum()
    kw = dict(periodic=False, scale_mode=2, pressure=1e-4, alpha=2.0, kexp=1.0, gravity=1e-5,
              part="backbone")
    dof = NW.system(s, L, rad, **kw)[2]
    np.testing.assert_array_equal(dof, NW.system(s, L, rad, rattler=weight, **kw)[2])
    assert not np.array_equal(dof, NW.system(s, L, rad, rattler=zero_load, **kw)[2])
