"""packing.hessian: the Hessian verdict, against independent routes (docs/physics.md §4.2).

The dense reference (tests/naive_hessian.py) differentiates a plain-numpy enthalpy gradient by
complex step, sharing no code with the numba assembly; the triangular crystal's spectrum is its
analytic phonons; the unstable cases are built so that their instability is known by hand.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import forces
import packing
from packing import newton
from packing.convergence import JamStatus, mean_contact_force, verdict
from packing.law import force_exponents
from packing.hessian import SOFT, StabilityStatus, energy_dofs
from tests import naive_hessian as NH

DATA = os.path.join(os.path.dirname(__file__), "data")


@pytest.fixture(scope="module")
def small_jams():
    """Small converged jams: periodic (one scale), walls (two pistons), walls + gravity (grow)."""
    scenes = {
        "periodic": packing.Scene(n=32, pressure=1e-4, seed=3),
        "walls": packing.Scene(n=32, pressure=1e-4, seed=4, boundary="walls"),
        "gravity": packing.Scene(n=32, pressure=1e-4, seed=5, boundary="walls", gravity=1e-4,
                                 protocol="grow"),
    }
    return {k: packing.jam(s) for k, s in scenes.items()}


def _reference_spectrum(p, st):
    """Lowest eigenvalues of the dense reference Hessian, in the convention of the module:
    the held disks and load-bearing contacts, box modes weighted by n L_a²/12, translations
    removed, units of the stress scale."""
    L = np.array(tuple(p.box))
    alpha, kexp = force_exponents(p.contact_law)
    mode = energy_dofs(p.scene, p.boundary)
    H, disks = NH.dense_hessian(np.asarray(p.positions), np.asarray(p.radii), L,
                                periodic=p.boundary == "periodic", scale_mode=mode,
                                pressure=p.scene.pressure, alpha=alpha, kexp=kexp,
                                gravity=p.gravity, fmin=st.load_floor)
    n_live = len(disks)
    w = np.ones(H.shape[0])
    if mode == 1:
        w[-1] = n_live * (L[0] ** 2 + L[1] ** 2) / 12.0
    elif mode == 2:
        w[-2:] = n_live * L ** 2 / 12.0
    vals = np.linalg.eigvalsh(H / np.sqrt(np.outer(w, w))) / st.stress_scale
    if p.boundary == "periodic":  # the two translations: the two eigenvalues nearest zero
        vals = np.delete(vals, np.argsort(np.abs(vals))[:2])
    return np.sort(vals)


@pytest.mark.parametrize("case", ["periodic", "walls", "gravity"])
def test_spectrum_matches_the_dense_reference(small_jams, case):
    p = small_jams[case]
    assert p.converged, p.message
    st = p.stability()
    assert st.status is StabilityStatus.STABLE, st.message
    ref = _reference_spectrum(p, st)
    k = min(6, st.eigenvalues.size)
    # both are exact to rounding: entries ~ k_n ~ 1 carry ~1e-16, eigenvalues ~ p = 1e-4 of
    # that, so 1e-10 relative leaves two decades of margin
    np.testing.assert_allclose(st.eigenvalues[:k], ref[:k], rtol=1e-10)
    assert st.lowest == pytest.approx(ref[0], rel=1e-10)


@pytest.mark.parametrize("case", ["periodic", "walls", "gravity"])
def test_sparse_hessian_matches_the_dense_reference(small_jams, case):
    p = small_jams[case]
    L = np.array(tuple(p.box))
    alpha, kexp = force_exponents(p.contact_law)
    mode = energy_dofs(p.scene, p.boundary)
    H, _, dof, box_dof = newton.system(np.asarray(p.positions) / L, L, np.asarray(p.radii),
                                       periodic=p.boundary == "periodic", scale_mode=mode,
                                       pressure=p.scene.pressure, alpha=alpha, kexp=kexp,
                                       gravity=p.gravity, rattler=np.zeros(p.n, bool),
                                       part="backbone", pin=False)
    ref, disks = NH.dense_hessian(np.asarray(p.positions), np.asarray(p.radii), L,
                                  periodic=p.boundary == "periodic", scale_mode=mode,
                                  pressure=p.scene.pressure, alpha=alpha, kexp=kexp,
                                  gravity=p.gravity)
    np.testing.assert_array_equal(np.flatnonzero(dof >= 0), disks)
    order = np.concatenate([np.ravel(np.column_stack([dof[disks], dof[disks] + 1])),
                            np.unique(box_dof[box_dof >= 0])])
    got = H.toarray()[np.ix_(order, order)]
    # rounding of entries up to ~N k_n L² (the box rows): 1e-13 of the largest entry
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def test_triangular_crystal_spectrum_is_its_phonons():
    n_x, n_y, spacing = 6, 6, 0.97
    x, box = NH.triangular_crystal(n_x, n_y, spacing)
    p = packing.Packing.from_arrays(x, np.full(n_x * n_y, 0.5), box)
    st = p.stability()
    assert st.status is StabilityStatus.STABLE, st.message
    assert st.energy == "energy at fixed box"
    assert st.excess == 3 * p.n - (2 * (p.n - 1) + 1)  # hyperstatic: six contacts per disk
    alpha, kexp = force_exponents(p.contact_law)
    phonons = NH.triangular_phonons(n_x, n_y, spacing, 1.0, alpha, kexp)[2:]  # less q = 0
    k = st.eigenvalues.size
    # analytic against numerical: rounding only (the phonons are exact to ~1e-14)
    np.testing.assert_allclose(st.eigenvalues * st.stress_scale, phonons[:k], rtol=1e-9)


def _chain(delta=0.01):
    """Three unit disks in a row between two walls, each contact overlapping by ``delta``:
    balanced by symmetry, and pinched: sideways the tension terms −f/d of the two pair
    contacts give the vertical block −(f/d)·[[1,−1,0],[−1,2,−1],[0,−1,1]], eigenvalues
    −(f/d)·{0, 1, 3}."""
    x1 = 0.5 - delta
    pos = [[x1, 1.5], [x1 + 1 - delta, 1.5], [x1 + 2 - 2 * delta, 1.5]]
    return packing.Packing.from_arrays(pos, [0.5, 0.5, 0.5], (3 - 4 * delta, 3.0), "walls")


def test_pinched_disks_are_unstable():
    p = _chain()
    st = p.stability()
    assert st.status is StabilityStatus.UNSTABLE
    assert st.n_negative == 2 and "unstable" in st.message
    f, d = 0.01, 0.99  # harmonic law, σ = 1: f = δ; the pair distance 1 − δ
    # the two negative eigenvalues are −f/d and −3f/d; λ_σ is ⟨f⟩/⟨d⟩ over pairs.  The
    # positions carry rounding ~1e-16 on forces ~1e-2, and a dense eigensolve adds ~1e-16 of
    # k_n ~ 1: 1e-9 relative on eigenvalues ~1e-2 leaves five decades of margin
    np.testing.assert_allclose(np.sort(st.eigenvalues)[:2] * st.stress_scale,
                               [-3 * f / d, -f / d], rtol=1e-9)


def test_one_contact_short_of_two_pistons_is_unstable():
    """A grown walled packing at excess 0 for one scale (2N′ + 1) is one contact short of two
    pistons (2N′ + 2): judged as held by two pistons, its Hessian must find the soft mode the
    count predicts (the area-preserving piston mode, destabilised by p·V)."""
    for seed in range(1, 40):
        p = packing.jam(packing.Scene(n=48, pressure=1e-5, seed=seed, boundary="walls",
                                      protocol="grow"))
        if p.converged and p.excess == 0:
            break
    else:
        pytest.skip("no grown packing at excess 0 among the seeds tried")
    assert p.stability().stable
    two = dataclasses.replace(p, scene=p.scene.replace(protocol="enthalpy"))
    st = two.stability()
    assert st.energy == "enthalpy, two pistons"
    assert st.excess == -1
    assert st.status in (StabilityStatus.UNSTABLE, StabilityStatus.FLOPPY), st.message


def test_isostatic_count_per_protocol(walls_128, periodic_256):
    grown = packing.jam(packing.Scene(n=64, pressure=1e-4, seed=2, boundary="walls",
                                      protocol="grow"))
    for p, count in ((walls_128, lambda nb: 2 * nb + 2), (grown, lambda nb: 2 * nb + 1),
                     (periodic_256, lambda nb: 2 * (nb - 1) + 1)):
        c = p.contacts
        assert c.isostatic_count == count(c.n_backbone)
        assert p.excess == c.n_contacts - count(c.n_backbone)
        net = forces.contact_network(p)
        assert net.isostatic_count == c.isostatic_count and net.excess == p.excess
        assert p.stability().excess == p.excess


def test_converged_jams_have_no_negative_mode(periodic_256, periodic_256_low, walls_128):
    for p in (periodic_256, periodic_256_low, walls_128):
        st = p.stability()
        assert p.converged and st.stable, st.message
        assert st.n_negative == 0 and st.n_zero == 0 and st.lowest > SOFT


def test_hessian_decides_where_the_rule_cascades():
    """The jam of seed 1049 (N = 4096, p = 1e-6, default scene; re-made by seed in the slow
    test below): one disk pinched between two nearly collinear neighbours carries 3.5e-6 <f>;
    the contact rule drops it, then every disk in turn.  The Hessian has one soft local mode
    on that disk and is positive otherwise."""
    p = packing.Packing.load(os.path.join(DATA, "jam_4096_seed1049.npz"))
    rule = packing.find_contacts(p.positions, p.radii, tuple(p.box), p.boundary)
    assert rule.n_backbone == 0  # the cascade of the contact rule
    st = p.stability()
    assert st.status is StabilityStatus.STABLE, st.message
    assert st.n_rattler_modes == 1 and st.rattler[890]
    assert abs(st.eigenvalues[0]) < SOFT and st.lowest > 0.1
    c = p.contacts
    assert c.rattler_rule == "hessian" and c.n_rattlers == 200 and p.excess >= 0
    js, msg = verdict(p, mean_contact_force(p))
    assert js is JamStatus.CONVERGED and "Hessian" in msg
    net = forces.contact_network(p)
    assert net.n_backbone == c.n_backbone


@pytest.mark.slow
def test_seed_1049_is_remade_and_converges():
    p = packing.jam(packing.Scene(n=4096, pressure=1e-6, seed=1049))
    q = packing.Packing.load(os.path.join(DATA, "jam_4096_seed1049.npz"))
    np.testing.assert_array_equal(p.positions, q.positions)
    assert p.status is JamStatus.CONVERGED, p.status


def test_pack_json_carries_the_stability(tmp_path, capsys):
    import json

    from hgrain.cli import main

    rc = main(["pack", "--n", "64", "--pressure", "1e-4", "--seed", "2", "--json",
               "--out", str(tmp_path / "p.npz")])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["converged"]
    st = s["stability"]
    assert st["status"] == "stable" and st["energy"] == "enthalpy, one scale"
    assert st["n_negative"] == 0 and st["n_zero"] == 0 and st["lowest"] > SOFT
    assert st["excess"] == s["excess"]
    rc = main(["pack", "--n", "64", "--pressure", "1e-4", "--seed", "2", "--out",
               str(tmp_path / "q.npz")])
    out = capsys.readouterr().out
    assert rc == 0 and "Hessian (enthalpy, one scale): stable: lowest mode" in out


@settings(max_examples=8, deadline=None)
@given(dx=st.floats(0.0, 1.0), dy=st.floats(0.0, 1.0))
def test_spectrum_is_translation_invariant(small_jams, dx, dy):
    p = small_jams["periodic"]
    L = np.array(tuple(p.box))
    q = packing.Packing.from_arrays(np.asarray(p.positions) + np.array([dx, dy]) * L, p.radii,
                                    tuple(L), warn=False)
    q = dataclasses.replace(q, scene=p.scene)
    a, b = p.stability(), q.stability()
    assert b.status is a.status and b.n_rattler_modes == a.n_rattler_modes
    # rounding of the shifted positions moves overlaps by ~1e-16 L: eigenvalues ~1e-10 relative
    np.testing.assert_allclose(b.eigenvalues, a.eigenvalues, rtol=1e-8)


def test_the_unstable_direction_is_the_dense_reference_s_lowest_mode(periodic_256):
    # N = 256, seed 9: FIRE at 1.86e-9 (the first stage of a double-double jam) stops on a
    # saddle, one mode at -1.44 <f>/<d>.  The direction is the lowest eigenvector of the
    # complex-step Hessian of the plain-numpy enthalpy (box weighted as the module does),
    # disk components compared up to sign: |cos| = 1 to rounding (measured 1 - 1e-15; the mode
    # is four decades below the next, so no mixing tilts it)
    scene = packing.Scene(n=256, pressure=1e-10, seed=9, precision="double-double")
    p = packing.jam(packing.convergence.fire_scene(scene))
    st = p.stability()
    assert p.status is JamStatus.NOT_RIGID and st.n_negative == 1
    u = packing.unstable_direction(p)
    assert u.shape == (256, 2) and np.max(np.hypot(u[:, 0], u[:, 1])) == pytest.approx(1.0)
    L = np.array(tuple(p.box))
    alpha, kexp = force_exponents(p.contact_law)
    H, disks = NH.dense_hessian(np.asarray(p.positions), np.asarray(p.radii), L,
                                periodic=True, scale_mode=1, pressure=p.scene.pressure,
                                alpha=alpha, kexp=kexp, fmin=st.load_floor)
    w = np.ones(H.shape[0])
    w[-1] = len(disks) * (L[0] ** 2 + L[1] ** 2) / 12.0
    vals, vecs = np.linalg.eigh(H / np.sqrt(np.outer(w, w)))
    assert vals[0] / st.stress_scale == pytest.approx(st.lowest, rel=1e-6)
    ref = np.zeros((256, 2))
    ref[disks, 0], ref[disks, 1] = vecs[0:-1:2, 0], vecs[1:-1:2, 0]
    cos = abs(np.sum(ref * u)) / (np.linalg.norm(ref) * np.linalg.norm(u))
    assert cos > 1.0 - 1e-9
    assert packing.unstable_direction(periodic_256) is None      # a converged jam: none


@pytest.mark.parametrize("protocol, stress_ratio", [("enthalpy", 1.0), ("enthalpy", 1.1),
                                                     ("grow", 1.0)])
def test_the_network_hessian_with_walls_and_pistons_is_the_kernel_hessian(protocol,
                                                                         stress_ratio):
    # a walled packing with low parts takes its Hessian from hessian.network_hessian (numpy,
    # the disk-wall contacts and the box scales added there) instead of the numba kernel of
    # packing.newton.system: two assemblies of one matrix, so one spectrum.  Two pistons
    # (enthalpy) and one common scale (grow); with sigma_xx != sigma_yy it is the Jacobian's
    # symmetric part in both.
    p = packing.jam(packing.Scene(n=128, pressure=1e-4, seed=13, boundary="walls",
                                  protocol=protocol, stress_ratio=stress_ratio))
    q = dataclasses.replace(p, positions_lo=np.zeros_like(p.positions))
    s0, s1 = p.stability(), q.stability()
    assert s0.status is s1.status is packing.StabilityStatus.STABLE
    k = min(10, s0.eigenvalues.size)
    # eigenvalues in units of <f>/<d>, O(1-100): Lanczos to ~1e-10 of the largest
    np.testing.assert_allclose(s1.eigenvalues[:k], s0.eigenvalues[:k], rtol=1e-8, atol=1e-8)
