"""The contact law (packing.law, docs/physics.md §2): the default O'Hern convention, the scaled
law kept bitwise, force balance under the law of imported packings, files of format 1, and the
virial prediction of the mean contact force (docs/physics.md Eq. 3.8)."""

from __future__ import annotations

import hashlib
import json
import math
import warnings

import numpy as np
import pytest

import forces
import packing
from packing import io as pio
from packing.convergence import mean_contact_force, predicted_mean_force
from packing.law import BalanceStatus, LawWarning
from tests import naive_packing as naive


def digest(p) -> str:
    """First 16 hex digits of the SHA-256 of the positions and the box (the packing's bytes)."""
    raw = np.ascontiguousarray(p.positions).tobytes() + np.array([p.box.Lx, p.box.Ly]).tobytes()
    return hashlib.sha256(raw).hexdigest()[:16]


# -- the scaled law is the law of before, bit for bit ---------------------------------------
#: (scene, FIRE steps, digest) recorded by running these jams with the code of commit 9bea7a4,
#: when "harmonic"/"hertz" named today's "harmonic_scaled"/"hertz_scaled" (ptol 1e-2 for the
#: bisection, defaults otherwise).  The kernels' scaled path must do the same floating-point
#: operations as then, so any change of a bit is a change of behaviour.
BEFORE = [
    (packing.Scene(n=64, pressure=1e-4, seed=5, contact_law="harmonic_scaled"),
     3687, "13b0bbf40496f5e8"),
    (packing.Scene(n=64, pressure=1e-3, seed=6, contact_law="hertz_scaled"),
     2139, "c78348b20181655a"),
    (packing.Scene(n=64, pressure=1e-3, seed=4, boundary="walls", gravity=1e-4,
                   contact_law="harmonic_scaled"), 2312, "e16988b97dfccefb"),
    (packing.Scene(n=64, pressure=1e-3, seed=7, boundary="walls", contact_law="hertz_scaled"),
     2366, "5aaa2bfba7d37a7b"),
    (packing.Scene(n=64, pressure=1e-3, seed=8, boundary="walls", protocol="grow",
                   contact_law="harmonic_scaled"), 3536, "345cbfda36150428"),
    pytest.param(packing.Scene(n=64, pressure=1e-3, seed=5, protocol="bisection",
                               contact_law="harmonic_scaled"), 11475, "e8e1ac00f2d0f64c",
                 marks=pytest.mark.slow),
]


@pytest.mark.parametrize("scene, steps, want", BEFORE,
                         ids=["harmonic", "hertz", "walls+gravity", "hertz walls", "grow",
                              "bisection"])
def test_scaled_law_gives_bitwise_the_packing_of_before(scene, steps, want):
    # the packings of before were made by FIRE's Euler form, then the only one
    p = packing.jam(scene, ptol=1e-2 if scene.protocol == "bisection" else 1e-4,
                    integrator="euler")
    assert p.converged, p.message
    assert p.steps == steps
    assert digest(p) == want


def test_default_law_differs_from_the_scaled_one_on_a_mixture():
    # the check above can fail: the same scene under the default law is another packing
    sc = BEFORE[0][0]
    assert digest(packing.jam(sc.replace(contact_law="harmonic"))) != BEFORE[0][2]


@pytest.mark.parametrize("boundary, law", [("periodic", "harmonic"), ("walls", "hertz")])
def test_monodisperse_packings_are_bitwise_the_same_under_both_conventions(boundary, law):
    # every σ is 1 (pairs: 0.5 + 0.5; walls: the diameter 1), so σ^s = 1 exactly and both
    # kernels' paths give the same bits (docs/physics.md Eq. 2.6)
    sc = packing.Scene(n=64, pressure=1e-3, seed=3, dispersity="monodisperse", boundary=boundary,
                       contact_law=law)
    a = packing.jam(sc)
    b = packing.jam(sc.replace(contact_law=law + "_scaled"))
    assert a.converged and b.converged
    assert a.steps == b.steps and digest(a) == digest(b)
    assert a.pressure == b.pressure and a.energy == b.energy


# -- a packing of the O'Hern convention, made by an independent route ----------------------
@pytest.fixture(scope="module")
def ohern_32():
    """32 bidisperse disks minimised under U = ½(δ/σ)² by tests/naive_packing.fire_minimize.

    The start is hgrain's packing of the *scaled* law at p = 1e-3 (off balance by ~0.5 ⟨f⟩
    under the default law): the plain-numpy FIRE alone decides which law the result is balanced
    under, to max|F|/⟨f⟩ <= 1e-11 (the double-precision floor here is ~1e-12).  Seed 2 is
    isostatic after the relaxation (excess 0), so the geometric solve is unique (FIRE's Euler
    form made it; the Verlet form's seed 2 has excess 2).
    """
    p0 = packing.jam(packing.Scene(n=32, pressure=1e-3, seed=2, contact_law="harmonic_scaled"),
                     integrator="euler")
    x, res, steps = naive.fire_minimize(p0.positions, p0.radii, tuple(p0.box), ftol=1e-11,
                                        max_steps=50_000)
    assert res <= 1e-11, (res, steps)
    return x, p0.radii, tuple(p0.box), res


def test_ohern_packing_imported_with_the_defaults(ohern_32):
    x, r, box, res = ohern_32
    with warnings.catch_warnings():
        warnings.simplefilter("error", LawWarning)  # balanced: no warning
        p = packing.Packing.from_arrays(x, r, box)
    assert p.contact_law == "harmonic"
    lb = p.law_balance
    assert lb.status is BalanceStatus.BALANCED and lb.balanced
    # the balance check and the minimiser measure the same residual (summation order only)
    assert lb.residual == pytest.approx(res, rel=1e-3)
    # the pressure is the O'Hern virial pressure, summed independently over all pairs: the same
    # formula in another order, so rounding only (~1e-15 relative)
    _, _, W = naive.energy_forces(x, r, box, scaled=False)
    np.testing.assert_allclose(p.pressure, np.trace(W) / (2 * box[0] * box[1]), rtol=1e-12)
    # the contact-law forces agree with the geometric solve to the packing's residual.  For an
    # isostatic backbone the solve is A f = b with A square, so f_solve − f_law = A⁻¹ r with r
    # the law forces' balance residual per row: |Δf|∞ <= ‖A⁻¹‖∞ |r|∞, with ‖A⁻¹‖∞ computed
    # densely here (~60 rows) and a factor 2 for the rounding of the solve
    net = forces.contact_network(p)
    assert net.excess == 0
    sol = forces.solve_forces(net)
    assert sol.method == "splu"
    f_law = net.force[net.backbone_contacts]
    B = forces.equilibrium_matrix(net).toarray()[:-2]  # periodic: two rows are redundant
    d = net.distance[net.backbone_contacts]
    A = np.vstack([B, d / (2 * net.volume)])
    rows = A @ f_law - np.append(np.zeros(B.shape[0]), net.pressure)
    bound = 2 * np.abs(np.linalg.inv(A)).sum(axis=1).max() * np.abs(rows).max()
    assert np.abs(sol.forces - f_law).max() <= bound
    assert np.abs(sol.forces - f_law).max() / f_law.mean() < 1e-8  # and small: ~res × cond


def test_ohern_packing_imported_as_the_scaled_law_is_reported(ohern_32):
    x, r, box, res = ohern_32
    with pytest.warns(LawWarning, match=r"not balanced under the contact law 'harmonic_scaled'"
                                        r".*but balanced under 'harmonic'.*jax-md"):
        q = packing.Packing.from_arrays(x, r, box, contact_law="harmonic_scaled")
    lb = q.law_balance
    assert lb.status is BalanceStatus.OTHER_LAW and not lb.balanced
    assert lb.balanced_under[0] == "harmonic"
    # off by far more than the tolerance: the σ spread of each disk's contacts (physics.md §2;
    # measured 0.38 here, 0.5-0.6 at N = 128-256)
    assert lb.residual > 10 * lb.tol
    # its pressure is the scaled law's virial, ~⟨σ⟩ = 1.2 times the O'Hern one (Eq. 2.5)
    _, _, W = naive.energy_forces(x, r, box, scaled=True)
    np.testing.assert_allclose(q.pressure, np.trace(W) / (2 * box[0] * box[1]), rtol=1e-12)
    p = packing.Packing.from_arrays(x, r, box)
    assert 1.1 < q.pressure / p.pressure < 1.4
    # no warning when asked not to; the check is still there
    with warnings.catch_warnings():
        warnings.simplefilter("error", LawWarning)
        s = packing.Packing.from_arrays(x, r, box, contact_law="harmonic_scaled", warn=False)
    assert s.law_balance.status is BalanceStatus.OTHER_LAW


def test_unbalanced_and_contactless_geometries():
    rng = np.random.default_rng(3)
    x = rng.random((40, 2)) * 6.0
    with pytest.warns(LawWarning, match="nor under any other law"):
        p = packing.Packing.from_arrays(x, np.full(40, 0.5), (6.0, 6.0))
    assert p.law_balance.status is BalanceStatus.UNBALANCED and p.law_balance.balanced_under == ()
    # hard disks apart: nothing to check, no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", LawWarning)
        q = packing.Packing.from_arrays([[1.0, 1.0], [3.0, 3.0]], [0.5, 0.5], (6.0, 6.0))
    assert q.law_balance.status is BalanceStatus.NO_CONTACTS and q.law_balance.balanced


@pytest.mark.parametrize("law", ["harmonic", "hertz_scaled"])
def test_balance_of_a_jammed_packing_is_its_residual(law):
    # two routes to max|F|/<f>: the FIRE kernel's last evaluation and the numpy net forces
    p = packing.jam(packing.Scene(n=128, pressure=1e-4, seed=4, contact_law=law))
    lb = p.law_balance
    assert lb.status is BalanceStatus.BALANCED
    assert lb.residual == pytest.approx(p.residual, rel=0.05)
    assert lb.residuals[packing.law.other_convention(law)] > 10 * lb.tol  # measured 0.5, 0.6


def test_gravity_packing_is_balanced_with_its_weights():
    p = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=4, boundary="walls", gravity=1e-4))
    assert p.converged, p.message
    assert p.law_balance.status is BalanceStatus.BALANCED
    # the same geometry without its weights is off balance: the weight is ~g·π/4 ≈ 1e-4 per
    # small disk against <f> ~ 1e-3
    q = packing.Packing.from_arrays(p.positions, p.radii, tuple(p.box), "walls", warn=False)
    assert not q.law_balance.balanced


# -- files ---------------------------------------------------------------------------------
def as_format1(src, dst):
    """Rewrite a packing file as hgrain wrote it in format 1: version 1, and the law names of
    then (the scaled law was called "harmonic"/"hertz")."""
    data = pio.read_npz(src)
    meta = json.loads(str(data["meta"]))
    old = {"harmonic_scaled": "harmonic", "hertz_scaled": "hertz"}
    meta["contact_law"] = old[meta["contact_law"]]
    if meta.get("scene"):
        meta["scene"]["contact_law"] = old[meta["scene"]["contact_law"]]
    data["meta"] = np.array(json.dumps(meta, sort_keys=True))
    data["version"] = np.array(1, dtype=np.int64)
    pio.write_npz(dst, data)


@pytest.mark.parametrize("law", ["harmonic_scaled", "hertz_scaled"])
def test_format1_files_load_with_their_own_law(law, tmp_path):
    p = packing.jam(packing.Scene(n=32, pressure=1e-3, seed=1, contact_law=law))
    p.save(tmp_path / "new.npz")
    as_format1(tmp_path / "new.npz", tmp_path / "old.npz")
    q = packing.Packing.load(tmp_path / "old.npz")
    assert q.contact_law == law and q.scene.contact_law == law
    assert q.converged and q.law_balance.status is BalanceStatus.BALANCED
    assert q.law_forces().tobytes() == p.law_forces().tobytes()
    # written again, it is a file of this format, bitwise the one of the jam
    q.save(tmp_path / "again.npz")
    assert (tmp_path / "again.npz").read_bytes() == (tmp_path / "new.npz").read_bytes()


def test_files_of_format_2_and_later_keep_the_default_law(tmp_path):
    p = packing.jam(packing.Scene(n=32, pressure=1e-3, seed=1))
    p.save(tmp_path / "p.npz")
    assert int(pio.read_npz(tmp_path / "p.npz")["version"]) == pio.VERSION == 3
    q = packing.Packing.load(tmp_path / "p.npz")
    assert q.contact_law == "harmonic" and q.scene.contact_law == "harmonic"
    assert q.law_balance.status is BalanceStatus.BALANCED
    # the same bytes read as format 1 would be the scaled law, off balance: the version matters
    data = pio.read_npz(tmp_path / "p.npz")
    data["version"] = np.array(1, dtype=np.int64)
    pio.write_npz(tmp_path / "v1.npz", data)
    r = packing.Packing.load(tmp_path / "v1.npz")
    assert r.contact_law == "harmonic_scaled" and r.law_balance.status is BalanceStatus.OTHER_LAW


# -- the mean contact force from the virial (docs/physics.md Eq. 3.8) ----------------------
@pytest.mark.parametrize("scene", [
    packing.Scene(n=256, pressure=1e-4, seed=11),
    packing.Scene(n=256, pressure=1e-4, seed=12, contact_law="hertz"),
    packing.Scene(n=256, pressure=1e-5, seed=13, contact_law="harmonic_scaled"),
    packing.Scene(n=128, pressure=1e-4, seed=14, boundary="walls"),
], ids=["harmonic", "hertz", "scaled 1e-5", "walls"])
def test_predicted_mean_force_matches_measured_packings(scene):
    # ⟨f⟩ ≈ p V / (N ⟨D⟩): the neglected rattlers (~5 % of disks) and the spread of φ (±0.005)
    # and of the contact lengths make it good to ~10 % in a periodic box (measured 1.10 … 1.17 p
    # against 1.15 p predicted; the old estimate p/2 is off by a factor 2.3 and fails this).
    # With walls the estimate errs low (the safe side: the floor prediction then errs high):
    # wall contacts have branch length h ≈ r, half a pair's, and the disks next to a wall pack
    # less densely (measured 1.34 p at N = 128), so there only predicted <= measured < 1.25 x
    p = packing.jam(scene)
    assert p.converged, p.message
    got = mean_contact_force(p)
    want = predicted_mean_force(scene, p.pressure)
    if scene.boundary == "periodic":
        assert abs(got / want - 1) < 0.10, (got / p.pressure, want / p.pressure)
    else:
        assert 1.0 <= got / want < 1.25, (got / p.pressure, want / p.pressure)
    assert math.isclose(want / p.pressure, 1.1535, rel_tol=2e-3)  # π·1.48/(4·0.84·1.2)


def test_command_line_contact_law(tmp_path, capsys):
    from hgrain.cli import main

    out = tmp_path / "p.npz"
    assert main(["pack", "--n", "16", "--pressure", "1e-3", "--seed", "1",
                 "--contact-law", "hertz_scaled", "--out", str(out)]) == 0
    p = packing.Packing.load(out)
    assert p.contact_law == "hertz_scaled" and p.scene.contact_law == "hertz_scaled"
    capsys.readouterr()
    assert main(["pack", "--n", "16", "--contact-law", "hooke",
                 "--out", str(tmp_path / "q.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "contact_law must be one of 'harmonic', 'hertz'" in err[0]
    assert not (tmp_path / "q.npz").exists()
