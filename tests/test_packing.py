"""packing: the jammed state, checked against independent routes (tests/naive_packing.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import packing
from packing import _kernels as K
from tests import naive_packing as naive


def kernel_forces(p, alpha=2.0, gravity=0.0, scaled=False):
    L = np.array([p.box.Lx, p.box.Ly])
    s = np.ascontiguousarray(p.positions / L)
    F = np.zeros_like(s)
    out = np.zeros(K.N_OUT)
    K.evaluate(s, L, p.radii, p.boundary == "periodic", gravity > 0, alpha, scaled, gravity, 0.3,
               F, out)
    return F, out


# -- the converged state ------------------------------------------------------------------

def test_periodic_converged_state_matches_plain_numpy(periodic_256):
    p = periodic_256
    assert p.converged, p.message
    U, F, W = naive.energy_forces(p.positions, p.radii, tuple(p.box))
    # mean contact force from the plain reference: f = δ/σ² (the default law, docs/physics.md
    # Eq. 2.2) over overlapping pairs
    c = p.contacts
    sig = p.radii[c.a] + p.radii[c.b]
    fbar = np.mean((sig - c.distance) / sig ** 2)
    # the stopping rule was max|F| <= ftol·<f> with ftol = 1e-9; the plain sum differs from the
    # kernel's only by summation order (rounding ~1e-16 per term), far below 1e-9·<f>
    assert np.abs(F).max() <= 1e-9 * fbar * 1.01 + 1e-15
    # virial pressure (1/2V) tr W equals p_t within ptol = 1e-4
    V = p.box.area
    assert abs(np.trace(W) / (2 * V) - 1e-4) <= 1e-4 * 1e-4 * 1.01
    # and is the pressure the Packing reports (same formula, summed in another order)
    np.testing.assert_allclose(p.pressure, np.trace(W) / (2 * V), rtol=1e-12)
    np.testing.assert_allclose(p.energy, U, rtol=1e-10)


def test_packing_fraction_near_literature(periodic_256):
    # O'Hern 2003: phi_J -> 0.842 as N -> inf; docs/literature.md: N = 256 jams at 0.837-0.841 at
    # p ~ 1e-4..1e-6.  At p = 1e-4 phi exceeds phi_J by ~p/B ~ 2e-4 (bulk modulus B ~ 0.5), so
    # one seed must fall in [0.830, 0.846]: the seed-to-seed spread at N = 256 is ~3e-3 (3 sigma).
    assert 0.830 < periodic_256.phi < 0.846


def test_isostatic_near_jamming(periodic_256_low):
    p = periodic_256_low
    assert p.converged, p.message
    # near jamming (p N^2 ~ 0.07 < 1) the backbone is isostatic or nearly: excess grows like
    # N p^(1/2) ~ 256 * 1e-3 ~ 0.3 contacts, so 0, 1 or 2 are the plausible outcomes
    assert 0 <= p.excess <= 2
    # backbone <z> = 2 N_c / N' -> 4 (2D isostatic), to within 2/N' from the -1 of the count
    assert abs(p.z_backbone - 4.0) < 0.05
    # rattlers: a few percent (docs/literature.md: 3.6-4.7 % at N = 1024)
    assert 0.0 < p.n_rattlers / p.n < 0.12


def test_rattlers_match_plain_rule(periodic_256_low):
    p = periodic_256_low
    ref = naive.rattlers(p.positions, p.radii, tuple(p.box))
    np.testing.assert_array_equal(p.contacts.rattler, ref)


def test_walls_each_load_equals_target(walls_128):
    p = walls_128
    assert p.converged, p.message
    # each piston wall (right, top) is driven to p_t; the fixed walls (left, bottom) carry the
    # same load by force balance of the disks; both within ptol = 1e-4 (plus the force residual)
    np.testing.assert_allclose(p.wall_loads, 1e-4, rtol=2e-4)
    # the naive wall loads from the geometry agree with the reported ones
    U, F, W = naive.energy_forces(p.positions, p.radii, tuple(p.box), boundary="walls")
    np.testing.assert_allclose(np.diag(W) / p.box.area, 1e-4, rtol=2e-4)


def test_gravity_bottom_wall_carries_the_weight():
    g = 1e-4
    p = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=3, boundary="walls", gravity=g),
                    ftol=1e-7)
    assert p.converged, p.message
    weight = np.sum(np.pi * p.radii ** 2) * g
    left, right, bottom, top = p.wall_loads
    # top piston at p_t; bottom = top + weight per length (vertical force balance)
    np.testing.assert_allclose(top, 1e-3, rtol=1e-3)
    np.testing.assert_allclose(bottom, top + weight / p.box.Lx, rtol=1e-4)
    np.testing.assert_allclose(left, right, rtol=1e-4)


def test_grow_keeps_container_shape():
    sc = packing.Scene(n=96, pressure=1e-4, seed=4, boundary="walls", protocol="grow", aspect=1.5)
    p = packing.jam(sc, ftol=1e-7)
    assert p.converged, p.message
    np.testing.assert_allclose(p.box.Lx / p.box.Ly, 1.5, rtol=1e-12)
    # only the mean wall load is fixed (p_t); the x and y loads can differ
    left, right, bottom, top = p.wall_loads
    np.testing.assert_allclose(0.5 * (right + top), 1e-4, rtol=2e-3)


@pytest.mark.parametrize("law", ["harmonic", "hertz", "hertz_scaled"])
def test_bisection_reaches_target(law):
    sc = packing.Scene(n=64, pressure=1e-3, seed=5, protocol="bisection", contact_law=law)
    p = packing.jam(sc, ftol=1e-7, ptol=1e-3)
    assert p.converged, p.message
    alpha = sc.law_exponent
    U, F, W = naive.energy_forces(p.positions, p.radii, tuple(p.box), alpha=alpha,
                                  scaled=law.endswith("_scaled"))
    assert abs(np.trace(W) / (2 * p.box.area) - 1e-3) <= 1e-3 * 1e-3 * 1.01


def test_hertz_forces_follow_the_law():
    p = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=6, contact_law="hertz"), ftol=1e-8)
    assert p.converged, p.message
    U, F, W = naive.energy_forces(p.positions, p.radii, tuple(p.box), alpha=2.5)
    np.testing.assert_allclose(p.pressure, np.trace(W) / (2 * p.box.area), rtol=1e-12)
    np.testing.assert_allclose(p.pressure, 1e-3, rtol=1e-4)


# -- F = -grad U (hypothesis) ---------------------------------------------------------------

@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31), phi=st.floats(0.75, 1.1), walls=st.booleans(),
       alpha=st.sampled_from([2.0, 2.5]), scaled=st.booleans())
def test_forces_are_minus_energy_gradient(seed, phi, walls, alpha, scaled):
    rng = np.random.default_rng(seed)
    n = 12
    r = np.where(rng.random(n) < 0.5, 0.5, 0.7)
    area = np.pi * np.sum(r ** 2)
    Lx = Ly = math.sqrt(area / phi)
    x = rng.random((n, 2)) * [Lx, Ly]
    boundary = "walls" if walls else "periodic"
    p = packing.Packing.from_arrays(x, r, (Lx, Ly), boundary, warn=False)  # random: unbalanced
    F, out = kernel_forces(p, alpha=alpha, scaled=scaled)
    U0, Fn, _ = naive.energy_forces(x, r, (Lx, Ly), boundary, alpha=alpha, scaled=scaled)
    np.testing.assert_allclose(out[K.O_U], U0, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(F, Fn, rtol=1e-9, atol=1e-12)
    # central differences, step 1e-6: truncation error ~h^2 U''' ~ 1e-12 (harmonic U'' jumps at
    # contact onset, so an atol of 1e-6 covers a pair crossing touch within h)
    h = 1e-6
    for i in range(0, n, 3):
        for a in range(2):
            xp = x.copy()
            xp[i, a] += h
            xm = x.copy()
            xm[i, a] -= h
            up = naive.energy_forces(xp, r, (Lx, Ly), boundary, alpha=alpha, scaled=scaled)[0]
            um = naive.energy_forces(xm, r, (Lx, Ly), boundary, alpha=alpha, scaled=scaled)[0]
            assert abs(-(up - um) / (2 * h) - F[i, a]) < 1e-6


def test_translation_leaves_contacts_and_forces_unchanged(periodic_256):
    p = periodic_256
    shift = np.array([3.3, -1.7])
    q = packing.Packing.from_arrays(p.positions + shift, p.radii, tuple(p.box))
    F0, o0 = kernel_forces(p)
    F1, o1 = kernel_forces(q)
    # wrapping shifts each coordinate by rounding (~1e-15 absolute): forces f = δ/σ² move by
    # about the same amount, tiny against the mean force ~1e-4
    np.testing.assert_allclose(F1, F0, atol=1e-12)
    assert q.n_contacts == p.n_contacts and q.n_rattlers == p.n_rattlers


# -- reproducibility and files ---------------------------------------------------------------

def test_same_seed_same_file_bitwise(tmp_path):
    sc = packing.Scene(n=64, pressure=1e-4, seed=21)
    a = packing.jam(sc, ftol=1e-8)
    b = packing.jam(sc, ftol=1e-8)
    a.save(tmp_path / "a.npz")
    b.save(tmp_path / "b.npz")
    da = (tmp_path / "a.npz").read_bytes()
    db = (tmp_path / "b.npz").read_bytes()
    assert a.steps == b.steps and len(da) > 1000
    assert da == db  # wall time is not stored in the file, so nothing may differ
    # a different seed gives a different packing (the comparison above can fail)
    c = packing.jam(sc.replace(seed=22), ftol=1e-8)
    c.save(tmp_path / "c.npz")
    assert (tmp_path / "c.npz").read_bytes() != da


def test_save_load_round_trip(periodic_256, tmp_path):
    path = tmp_path / "p.npz"
    periodic_256.save(path)
    q = packing.Packing.load(path)
    np.testing.assert_array_equal(q.positions, periodic_256.positions)
    np.testing.assert_array_equal(q.radii, periodic_256.radii)
    assert q.box == periodic_256.box and q.scene == periodic_256.scene
    assert q.converged and q.pressure == periodic_256.pressure
    assert not list(tmp_path.glob(".tmp-*"))


def test_exports(periodic_256, tmp_path):
    periodic_256.to_extxyz(tmp_path / "p.xyz")
    lines = (tmp_path / "p.xyz").read_text().splitlines()
    assert int(lines[0]) == 256 and 'Lattice="' in lines[1] and len(lines) == 258
    pts = periodic_256.points
    assert pts.shape == (256, 3) and np.all(pts[:, 2] == 0)
    assert np.all(np.abs(pts[:, :2]) <= 0.5 * np.array(tuple(periodic_256.box)))
    pytest.importorskip("gsd")
    periodic_256.to_gsd(tmp_path / "p.gsd")
    import gsd.hoomd

    with gsd.hoomd.open(tmp_path / "p.gsd") as f:
        fr = f[0]
        assert fr.particles.N == 256
        np.testing.assert_allclose(fr.particles.diameter, 2 * periodic_256.radii, rtol=1e-6)


# -- bad input --------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, words", [
    (dict(n=1), "n must be >= 2, got 1"),
    (dict(pressure=0.0), "pressure must be > 0"),
    (dict(pressure=-1e-4), "pressure must be > 0"),
    (dict(ratio=0.0), "ratio must be > 0"),
    (dict(boundary="box"), "boundary must be one of 'periodic', 'walls', got 'box'"),
    (dict(protocol="anneal"), "protocol must be one of"),
    (dict(gravity=1e-3), "gravity needs boundary='walls'"),
    (dict(contact_law="hooke"), "contact_law must be one of"),
    (dict(pressure=float("nan")), "pressure must be finite"),
])
def test_scene_rejects_bad_values(kw, words):
    with pytest.raises(packing.InputError, match=words.replace("(", r"\(").replace(")", r"\)")):
        packing.Scene(**kw)


def test_from_arrays_rejects_bad_arrays():
    x = np.random.default_rng(0).random((5, 2))
    with pytest.raises(packing.InputError, match="radii must be > 0, got -0.5 at index 3"):
        packing.Packing.from_arrays(x, [0.5, 0.5, 0.5, -0.5, 0.5], (2, 2))
    with pytest.raises(packing.InputError, match="positions must have shape"):
        packing.Packing.from_arrays(x[:, :1], [0.5] * 5, (2, 2))
    bad = x.copy()
    bad[2, 1] = np.nan
    with pytest.raises(packing.InputError,
                       match=r"positions must be finite, got nan at index \(2, 1\)"):
        packing.Packing.from_arrays(bad, [0.5] * 5, (2, 2))
    with pytest.raises(packing.InputError, match="radii must have shape"):
        packing.Packing.from_arrays(x, [0.5] * 4, (2, 2))


@pytest.mark.parametrize("kw, words", [
    (dict(ftol=0.0), "ftol must be > 0"),
    (dict(ftol=2.0), "ftol must be < 1"),
    (dict(ptol=-1.0), "ptol must be > 0"),
    (dict(max_steps=0), "max_steps must be >= 1"),
])
def test_jam_rejects_bad_tolerances(kw, words):
    with pytest.raises(packing.InputError, match=words):
        packing.jam(packing.Scene(n=8), **kw)


def test_loader_rejects_bad_files(periodic_256, tmp_path):
    good = tmp_path / "good.npz"
    periodic_256.save(good)
    data = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "text.npz").write_text("not a packing")
    np.savez(tmp_path / "foreign.npz", x=np.arange(3))
    cases = {"trunc.npz": "not a readable .npz", "text.npz": "not a readable .npz",
             "foreign.npz": "not an hgrain packing file", "missing.npz": "does not exist"}
    for name, words in cases.items():
        with pytest.raises(packing.InputError, match=words):
            packing.Packing.load(tmp_path / name)
    # a file from a newer format version says so
    from packing import io

    arrays = io.read_npz(good)
    arrays["version"] = np.array(io.VERSION + 1)
    io.write_npz(tmp_path / "newer.npz", arrays)
    with pytest.raises(packing.InputError, match="newer hgrain"):
        packing.Packing.load(tmp_path / "newer.npz")
    arrays = io.read_npz(good)
    arrays["positions"][4, 0] = np.inf
    io.write_npz(tmp_path / "inf.npz", arrays)
    with pytest.raises(packing.InputError, match="must be finite, got inf at index"):
        packing.Packing.load(tmp_path / "inf.npz")


# -- the jam status: an enum beside the message, in files too ---------------------------------

def _rewrite_meta(src, dst, **changes):
    """Copy a packing file with its metadata record changed (None: key removed)."""
    import json

    from packing import io

    arrays = io.read_npz(src)
    meta = json.loads(str(arrays["meta"]))
    for k, val in changes.items():
        if val is None:
            meta.pop(k, None)
        else:
            meta[k] = val
    arrays["meta"] = np.array(json.dumps(meta))
    io.write_npz(dst, arrays)


@pytest.fixture(scope="module")
def not_rigid_64():
    """N = 64 periodic below its floor (p = 1e-12, predicted limit ~5e-12): the raised ftol
    is met but the backbone lacks contacts (measured: JamStatus.NOT_RIGID)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", packing.FloorWarning)
        return packing.jam(packing.Scene(n=64, pressure=1e-12, seed=1))


def test_jam_status_enum_beside_the_message(periodic_256, not_rigid_64, tmp_path):
    assert periodic_256.status is packing.JamStatus.CONVERGED and periodic_256.converged
    p = not_rigid_64
    assert p.status is packing.JamStatus.NOT_RIGID and not p.converged
    assert p.message.startswith("not rigid") and p.excess < 0
    assert p.summary()["status"] == "not_rigid"
    # file round trip keeps the enum and the message
    for q, name in ((periodic_256, "good.npz"), (p, "bad.npz")):
        q.save(tmp_path / name)
        r = packing.Packing.load(tmp_path / name)
        assert r.status is q.status and r.message == q.message
        assert r.converged == q.converged
    # a packing made elsewhere is "imported", never converged
    x = packing.Packing.from_arrays(periodic_256.positions, periodic_256.radii,
                                    tuple(periodic_256.box))
    assert x.status is packing.JamStatus.IMPORTED and not x.converged


def test_files_without_the_enum_still_load(periodic_256, not_rigid_64, tmp_path):
    # files written before the enum: converged packings are judged as jam judges now, the
    # other statuses are derived from the message
    periodic_256.save(tmp_path / "good.npz")
    _rewrite_meta(tmp_path / "good.npz", tmp_path / "old-good.npz", jam_status=None)
    assert packing.Packing.load(tmp_path / "old-good.npz").status is packing.JamStatus.CONVERGED
    # an old file that called a non-rigid packing converged (the bug) loads as not converged
    not_rigid_64.save(tmp_path / "bad.npz")
    _rewrite_meta(tmp_path / "bad.npz", tmp_path / "old-bad.npz", jam_status=None,
                  converged=True, status="converged")
    q = packing.Packing.load(tmp_path / "old-bad.npz")
    assert not q.converged and q.status is packing.JamStatus.NOT_RIGID
    assert q.message == not_rigid_64.message
    for status, want in (("step cap reached", "STEP_CAP"), ("stagnated", "STAGNATED"),
                         ("stagnated at the double-precision floor (max|F|/<f> = 1e-9)", "FLOOR"),
                         ("bisection did not bracket p_t in 400 stages", "BISECTION"),
                         ("something else", "OTHER")):
        _rewrite_meta(tmp_path / "bad.npz", tmp_path / "old.npz", jam_status=None,
                      converged=False, status=status)
        assert packing.Packing.load(tmp_path / "old.npz").status.name == want


def test_bad_jam_status_in_a_file_is_refused(periodic_256, tmp_path):
    periodic_256.save(tmp_path / "good.npz")
    _rewrite_meta(tmp_path / "good.npz", tmp_path / "x.npz", jam_status="fine")
    with pytest.raises(packing.InputError, match="jam_status in .* must be one of 'converged'"):
        packing.Packing.load(tmp_path / "x.npz")
    _rewrite_meta(tmp_path / "good.npz", tmp_path / "y.npz", jam_status="not_rigid")
    with pytest.raises(packing.InputError, match="inconsistent: jam_status 'not_rigid' but "
                                                 "converged=true"):
        packing.Packing.load(tmp_path / "y.npz")


def test_floor_warning_comes_before_the_work():
    import warnings

    sc = packing.Scene(n=1024, pressure=1e-10, seed=2)
    # as an error, the warning stops jam before any FIRE step: well under the ~1 min the jam
    # takes (this is also how a caller turns the warning into a refusal)
    with warnings.catch_warnings():
        warnings.simplefilter("error", packing.FloorWarning)
        with pytest.raises(packing.FloorWarning, match=r"p_t = 1e-10 is below the lowest "
                                                       r"pressure .* N = 1024 .*~1e-10"):
            packing.jam(sc)
        # a decade above the limit, where one seed of three failed (benchmarks/floor.py)
        with pytest.raises(packing.FloorWarning, match=r"p_t = 1e-09 is within a decade of "
                                                       r"the lowest pressure"):
            packing.jam(sc.replace(pressure=1e-9))
    # the prediction (floor ~ 4 eps L / <f> against 0.1 x 2/N, <f> = p L^2 / (N <D>) from the
    # virial, docs/physics.md Eq. 3.8) by hand: L = sqrt(N <A> / 0.84), <D> = 1.2
    from packing.convergence import lowest_pressure

    L = math.sqrt(1024 * math.pi / 4 * (1 + 1.4 ** 2) / 2 / 0.84)
    f_over_p = L * L / (1024 * 1.2)
    np.testing.assert_allclose(lowest_pressure(sc),
                               4 * np.finfo(float).eps * L / f_over_p / (0.2 / 1024), rtol=1e-12)
    # a pressure above the limit and a reachable ftol do not warn
    with warnings.catch_warnings():
        warnings.simplefilter("error", packing.FloorWarning)
        packing.jam(packing.Scene(n=32, pressure=1e-6, seed=1), ftol=1e-8)


def test_command_line_warnings_are_one_line(tmp_path, capsys):
    from hgrain.cli import main

    rc = main(["pack", "--n", "64", "--pressure", "1e-12", "--seed", "1", "--json",
               "--out", str(tmp_path / "p.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert err[0].startswith("hgrain pack: warning: p_t = 1e-12 is below the lowest pressure")
    assert err[-1].startswith("hgrain pack: warning: not converged (not_rigid)")
    assert all(line.startswith("hgrain pack: warning: ") for line in err)
    # refused outright where the predicted floor is >= 1: N = 32, L = 6.65, <f> = 1.15 p
    # (docs/physics.md Eq. 3.8) gives floor = 4 eps L / <f> = 5 at p = 1e-15 (0.5 at 1e-14)
    rc = main(["pack", "--n", "32", "--pressure", "1e-15", "--out", str(tmp_path / "q.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("hgrain pack: error: pressure 1e-15")


@pytest.mark.parametrize("law,factor", [("harmonic", 16.0), ("harmonic_scaled", 4.0),
                                        ("hertz", 16.0)])
@pytest.mark.parametrize("boundary,protocol", [("periodic", "enthalpy"), ("walls", "enthalpy"),
                                               ("periodic", "bisection"), ("walls", "grow")])
def test_jam_is_the_same_in_any_length_unit(law, factor, boundary, protocol):
    """Diameters 4d at p_t/16 (default laws: pressure unit ε/ℓ²) or p_t/4 (scaled laws: ε/ℓ) is
    the same physical system as d at p_t; multiplying by powers of two is exact, so the packing
    must be the same scaled by 4 bit for bit, in the same steps (packing.fire.fire_units,
    ladder_start).  Before the units were scaled, diameters of 0.1 took 3 million unstable
    steps."""
    sc = packing.Scene(n=64, pressure=1e-3, seed=3, contact_law=law, boundary=boundary,
                       protocol=protocol)
    d = sc.diameters(np.random.default_rng(3))
    a = packing.jam(sc, diameters=d, ftol=1e-9, stall_steps=50_000)
    b = packing.jam(dataclasses.replace(sc, pressure=1e-3 / factor), diameters=4.0 * d,
                    ftol=1e-9, stall_steps=50_000)
    assert a.converged and b.converged
    assert a.steps == b.steps
    assert np.array_equal(4.0 * np.asarray(a.positions), np.asarray(b.positions))
    assert np.array_equal(4.0 * np.asarray(a.box), np.asarray(b.box))


def test_stages_account_for_every_step_of_the_ladder():
    p = packing.jam(packing.Scene(n=64, pressure=1e-6, seed=2))
    assert [s.pressure for s in p.stages] == pytest.approx([1e-3, 1e-4, 1e-5, 1e-6], rel=1e-12)
    assert sum(s.steps for s in p.stages) == p.steps
    assert all(s.status == "converged" for s in p.stages)
    # stages before the last stop at the ladder's looser tolerance; the last one at the jam's
    assert all(s.residual <= packing.protocols.LADDER_FTOL for s in p.stages[:-1])
    assert p.stages[-1].residual == pytest.approx(p.residual, rel=1e-12)
    assert p.summary()["stages"][-1]["steps"] == p.stages[-1].steps
    b = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=2, protocol="bisection"))
    assert len(b.stages) == len(b.bisection["history"])
    assert sum(s.steps for s in b.stages) == b.steps


def test_default_ftol_and_floor_follow_the_length_unit():
    """The floor prediction assumes a smallest diameter 1; with diameters d/8 at 64 p_t (the same
    system in another unit) the default ftol, raised to the floor at p_t = 1e-7, must be the
    same, and so the packing (scaled by 1/8, bit for bit).  Before, the default stayed at 1e-9
    there, below the floor, and the jam stagnated."""
    sc = packing.Scene(n=64, pressure=1e-7, seed=2)
    d = sc.diameters(np.random.default_rng(2))
    a = packing.jam(sc, diameters=d)
    b = packing.jam(dataclasses.replace(sc, pressure=64e-7), diameters=d / 8.0)
    assert a.ftol > 1e-9 and b.ftol == a.ftol
    assert a.converged and b.converged and a.steps == b.steps
    assert np.array_equal(np.asarray(a.positions) / 8.0, np.asarray(b.positions))
