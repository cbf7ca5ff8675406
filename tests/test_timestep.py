"""FIRE's Verlet form (jam(integrator="verlet"), the default) and its step from the stiffest
mode (packing.timestep): the same converged packings as the Euler form, bitwise repeatable."""

from __future__ import annotations

import numpy as np
import pytest

from tests import naive
import packing
from packing import InputError, Scene, jam
from packing.fire import FIRE_DEFAULTS
from packing.timestep import (VERLET_CAP, VERLET_GRID, VERLET_SAFETY, largest_eigenvalue,
                              stage_fire)


@pytest.fixture(scope="module")
def jammed():
    return jam(Scene(n=128, pressure=1e-4, seed=3))


def test_largest_eigenvalue_is_the_plain_hessians(jammed):
    # independent route: the dense Hessian of the default law summed pair by pair; the library's
    # matrix gives the rattlers' pairs without their tension term and shifted by 1e-3 <k>, and
    # the tension terms are ~δ/σ ~ 1e-4 of the stiffness here: 1e-3 relative is ample
    p = jammed
    x, rad, box = np.asarray(p.positions), np.asarray(p.radii), np.asarray(tuple(p.box))
    lam = largest_eigenvalue(x / box, box, rad, periodic=True, scene=p.scene)
    dense = np.linalg.eigvalsh(naive.harmonic_hessian(x, rad, box))[-1]
    np.testing.assert_allclose(lam, dense, rtol=1e-3)
    assert 3.0 < lam < 8.0   # a disk with ~4 contacts of stiffness 1/σ² ≤ 1


def test_stage_step_is_the_rounded_stability_bound(jammed):
    p = jammed
    x, rad, box = np.asarray(p.positions), np.asarray(p.radii), np.asarray(tuple(p.box))
    fire = dict(FIRE_DEFAULTS)
    assert stage_fire(fire, x / box, box, rad, periodic=True, scene=p.scene) is fire  # euler
    fire["verlet"] = True
    got = stage_fire(fire, x / box, box, rad, periodic=True, scene=p.scene)
    lam = largest_eigenvalue(x / box, box, rad, periodic=True, scene=p.scene)
    dt = got["dt0"] * got["dt_max_factor"]
    bound = VERLET_SAFETY * 2.0 / np.sqrt(lam)
    q = fire["dt0"] / VERLET_GRID
    assert bound - q < dt <= bound and dt <= VERLET_CAP * fire["dt0"]
    np.testing.assert_allclose(dt / q, round(dt / q), atol=1e-9)   # on the grid
    # no contacts at all: the default step
    far = np.array([[0.1, 0.1], [0.6, 0.6]])
    two = stage_fire(fire, far, np.array([10.0, 10.0]), np.array([0.5, 0.5]), periodic=True,
                     scene=Scene(n=2))
    assert two is fire


CASES = {
    "periodic 1e-6": Scene(n=256, pressure=1e-6, seed=1),
    "walls": Scene(n=256, pressure=1e-4, seed=2, boundary="walls"),
    "walls, gravity": Scene(n=256, pressure=1e-4, seed=2, boundary="walls", gravity=1e-4),
    "monodisperse crystal": Scene(n=256, pressure=1e-3, seed=1, dispersity="monodisperse"),
    "hertz": Scene(n=256, pressure=1e-4, seed=1, contact_law="hertz"),
    "scaled law": Scene(n=256, pressure=1e-4, seed=1, contact_law="harmonic_scaled"),
    "grow": Scene(n=256, pressure=1e-4, seed=1, boundary="walls", protocol="grow"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_the_verlet_form_jams_every_kind_of_scene(name):
    # the same acceptance as the default form: tolerances met, then the verdict (rigid,
    # rattlers, the isostatic count) -- converged is True only if all of it holds
    sc = CASES[name]
    a = jam(sc, integrator="verlet")
    assert a.converged, (name, a.message)
    assert abs(a.pressure - sc.pressure) <= 1e-4 * sc.pressure or sc.protocol == "grow"
    assert all(st.dt_max > 0 for st in a.stages)
    b = jam(sc, integrator="verlet")                      # same seed, same bits
    np.testing.assert_array_equal(np.asarray(a.positions), np.asarray(b.positions))
    assert a.steps == b.steps


def test_the_step_follows_the_stiffest_mode():
    # equal disks are stiffer (λ_max ≈ 7.9 at the random start, ≈ 6 as a crystal) than the
    # mixture (≈ 5.8 and ≈ 5): their stages run at a smaller step, and none goes above the cap
    mono = jam(Scene(n=256, pressure=1e-4, seed=1, dispersity="monodisperse"),
               integrator="verlet")
    mix = jam(Scene(n=256, pressure=1e-4, seed=1), integrator="verlet")
    assert len(mono.stages) == len(mix.stages) == 2
    for a, b in zip(mono.stages, mix.stages):
        assert a.dt_max < b.dt_max, (a, b)
    dt0 = FIRE_DEFAULTS["dt0"]
    assert all(s.dt_max <= VERLET_CAP * dt0 for s in mono.stages + mix.stages)
    # the Euler form keeps its fixed step
    assert {s.dt_max for s in jam(Scene(n=256, pressure=1e-3, seed=1),
                                  integrator="euler").stages} == \
        {FIRE_DEFAULTS["dt_max_factor"] * dt0}


@pytest.mark.skipif(not packing.protocols.parallel_available(), reason="no threading layer")
def test_the_verlet_form_is_the_same_on_two_threads():
    sc = Scene(n=1024, pressure=1e-5, seed=4)
    a = jam(sc, integrator="verlet")
    b = jam(sc, integrator="verlet", threads=2)
    np.testing.assert_array_equal(np.asarray(a.positions), np.asarray(b.positions))


def test_the_same_ensemble_by_both_forms():
    # eight seeds each at N = 256, p = 1e-4: a different trajectory lands in a different packing
    # of the same ensemble.  φ_J scatters by ~2e-3 from seed to seed at this N, so the means
    # of eight differ by ~1e-3 by chance; a form that changed the ensemble would shift φ (as
    # starting the ladder at 1e-2 does, +1.4e-3 at N = 4096) or the excess contacts
    e = [jam(Scene(n=256, pressure=1e-4, seed=s), integrator="euler") for s in range(1, 9)]
    v = [jam(Scene(n=256, pressure=1e-4, seed=s), integrator="verlet") for s in range(1, 9)]
    assert all(p.converged for p in e + v)
    pe, pv = np.array([p.phi for p in e]), np.array([p.phi for p in v])
    se = np.sqrt(pe.var(ddof=1) / 8 + pv.var(ddof=1) / 8)
    assert abs(pe.mean() - pv.mean()) < 3.5 * se, (pe.mean(), pv.mean(), se)
    xe, xv = np.array([p.excess for p in e]), np.array([p.excess for p in v])
    # the same 3.5 standard errors; the excess is an integer, and the 0.25 (the variance of a
    # unit rounding step) keeps two samples without spread from being held to equal means
    assert abs(xe.mean() - xv.mean()) <= 3.5 * np.sqrt(xe.var(ddof=1) / 8 + xv.var(ddof=1) / 8
                                                       + 0.25)


def test_the_default_form_is_verlet_except_under_bisection(monkeypatch):
    # jam() without integrator= is the Verlet form, bit for bit, with its own f_alpha
    sc = Scene(n=128, pressure=1e-4, seed=3)
    a, b = jam(sc), jam(sc, integrator="verlet")
    np.testing.assert_array_equal(np.asarray(a.positions), np.asarray(b.positions))
    assert a.steps == b.steps and a.stages[0].dt_max > 10 * FIRE_DEFAULTS["dt0"]
    # the Verlet form's settings reach the kernel: with FIRE 2.0's f_alpha it is another run
    monkeypatch.setitem(packing.fire.VERLET_SETTINGS, "f_alpha", FIRE_DEFAULTS["f_alpha"])
    c = jam(sc)
    assert c.steps != a.steps or not np.array_equal(c.positions, a.positions)
    monkeypatch.undo()
    # bisection's default is the Euler form (the Verlet form is refused there)
    sb = Scene(n=64, pressure=1e-4, seed=3, protocol="bisection")
    c, d = jam(sb), jam(sb, integrator="euler")
    np.testing.assert_array_equal(np.asarray(c.positions), np.asarray(d.positions))
    assert packing.fire.default_integrator("grow") == "verlet"


def test_bad_integrator():
    with pytest.raises(InputError, match="integrator must be one of 'euler', 'verlet', got 'rk4'"):
        jam(Scene(n=16), integrator="rk4")
    # bisection's fixed-box stages pass through unjammed states (measured: it stagnates)
    with pytest.raises(InputError, match="needs the enthalpy or grow protocol"):
        jam(Scene(n=16, protocol="bisection"), integrator="verlet")
