"""Hard cases for the packing generator: each converges, or says clearly why not; none returns
NaN or a wrong number quietly."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import packing
from packing import JamStatus
from packing.convergence import WEAK_FRACTION, rigidity
from packing.rattlers import gravity_rattlers
from tests import naive_packing as naive


def jam_quiet(scene, **kw):
    """jam with its FloorWarning silenced (the cases below the floor are meant to be there)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", packing.FloorWarning)
        return packing.jam(scene, **kw)


def check_honest(p, ftol):
    """A converged packing must really be a jammed packing: in force balance at its pressure
    (plain numpy), with the residual well below its weakest backbone contact force and a rigid
    backbone; one that is not says why."""
    assert np.all(np.isfinite(p.positions)) and np.isfinite(p.pressure)
    assert p.converged == (p.status is JamStatus.CONVERGED)
    rig = rigidity(p)
    if not p.converged:
        assert p.message != "converged" and p.message  # says why
        return
    k_s = 1.0 if p.contact_law.endswith("_scaled") else 0.0  # docs/physics.md Eq. 2.6
    U, F, W = naive.energy_forces(p.positions, p.radii, tuple(p.box), p.boundary,
                                  alpha=p.scene.law_exponent, gravity=p.scene.gravity,
                                  scaled=k_s == 1.0)
    c = p.contacts
    sig = np.where(c.b >= 0, p.radii[c.a] + p.radii[np.maximum(c.b, 0)], 2 * p.radii[c.a])
    f = sig ** (k_s - 1) * (c.overlap / sig) ** (p.scene.law_exponent - 1)
    fbar = np.mean(f)
    # force residual within ftol of the mean contact force (1 % slack: summation order)
    assert np.abs(F).max() <= 1.01 * ftol * fbar
    np.testing.assert_allclose(np.trace(W) / (2 * p.box.area), p.scene.pressure,
                               rtol=1.01 * p.ptol)
    # the stated bound: the plain-numpy residual below a tenth of the weakest contact force
    # between held disks (1 % slack: summation order of the plain sum against the kernel's)
    held = ~rig["rattler"]
    bb = held[c.a] & ((c.b < 0) | held[np.maximum(c.b, 0)])
    assert np.abs(F).max() <= 1.01 * WEAK_FRACTION * f[bb].min()
    # rigid: at least the isostatic count of contacts, and a backbone at all
    assert rig["excess"] >= 0 and rig["n_backbone"] > 0


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_tiny_periodic_boxes(n):
    # a box only ~1.5 diameters wide: disks touch several images of each other (and, for the
    # large disks of N = 2, nearly their own); explicit image shifts make this exact
    p = packing.jam(packing.Scene(n=n, pressure=1e-3, seed=n))
    check_honest(p, p.ftol)
    assert p.converged, p.message


def test_two_disks_in_walls():
    p = packing.jam(packing.Scene(n=2, pressure=1e-3, seed=1, boundary="walls"))
    check_honest(p, p.ftol)


def test_pressure_1e_minus_7():
    p = packing.jam(packing.Scene(n=256, pressure=1e-7, seed=31))
    check_honest(p, p.ftol)
    assert p.converged, p.message
    # p N^2 ~ 7e-3 << 1: isostatic up to a stray contact or two
    assert 0 <= p.excess <= 2


def test_wide_polydispersity():
    # diameters uniform on [1, 5]: the cell list is sized by the largest disk
    p = packing.jam(packing.Scene(n=128, pressure=1e-4, seed=32, dispersity="polydisperse",
                                  spread=2.0))
    check_honest(p, p.ftol)
    assert p.converged, p.message


def test_huge_initial_overlaps():
    # start at phi = 1.6: mean overlaps of a third of a diameter; the displacement cap keeps
    # the first steps from flinging disks across the box
    p = packing.jam(packing.Scene(n=128, pressure=1e-4, seed=33, phi_init=1.6))
    check_honest(p, p.ftol)
    assert p.converged, p.message
    assert 0.80 < p.phi < 0.87


def test_monodisperse_orders_locally():
    # quenched equal disks form hexagonal patches: local |psi6| above the mixture's for every
    # seed, and by a wide margin on average (measured, seeds 34-41: 0.71-0.91 against
    # 0.55-0.61; mean difference 0.26).  One seed alone is a noisy statistic (seed 34: 0.71 vs
    # 0.61), so the margin is asserted on the mean of four.  Whether one crystal grain spans
    # the box (global psi6 > 0.5, hyperstatic by tens of contacts) depends on the seed.
    mono_local, bi_local = [], []
    for seed in (34, 35, 36, 37):
        mono = packing.jam(packing.Scene(n=100, pressure=1e-4, seed=seed,
                                         dispersity="monodisperse"))
        bi = packing.jam(packing.Scene(n=100, pressure=1e-4, seed=seed))
        check_honest(mono, mono.ftol)
        mono_local.append(mono.psi6()[1])
        bi_local.append(bi.psi6()[1])
        assert mono_local[-1] > bi_local[-1], (seed, mono.psi6(), bi.psi6())
    assert np.mean(mono_local) > np.mean(bi_local) + 0.15, (mono_local, bi_local)


def test_triangular_crystal_is_hyperstatic_by_n_plus_one():
    # a compressed triangular lattice of equal disks: every disk has 6 contacts, N_c = 3N, so
    # the excess over 2(N - 1) + 1 is exactly N + 1; global psi6 = 1
    nx, ny, a = 8, 6, 0.999
    x = np.array([((i + 0.5 * (j % 2)) * a, j * a * np.sqrt(3) / 2)
                  for j in range(ny) for i in range(nx)])
    p = packing.Packing.from_arrays(x + 0.1, np.full(nx * ny, 0.5),
                                    (nx * a, ny * a * np.sqrt(3) / 2))
    assert p.n_rattlers == 0 and p.n_contacts == 3 * p.n
    assert p.excess == p.n + 1
    np.testing.assert_allclose(p.psi6(), (1.0, 1.0), atol=1e-12)
    # a frozen result that unpacks and indexes like the (global, local) tuple it was
    ps = p.psi6()
    glob, loc = ps
    assert isinstance(ps, packing.Psi6) and (glob, loc) == (ps.global_order, ps.local_order)
    assert ps[1] == loc and len(ps) == 2


def test_step_cap_is_reported():
    p = packing.jam(packing.Scene(n=64, pressure=1e-4, seed=35), max_steps=300)
    assert not p.converged and p.message == "step cap reached" and p.steps == 300
    assert np.isfinite(p.residual)


def test_double_precision_floor_is_detected():
    # ftol = 1e-15 is far below the floor ~1e-16 L / p (~1e-11 here): the run must stop by
    # itself as stagnated, not run into the step cap; and it says so before the work
    with pytest.warns(packing.FloorWarning, match=r"ftol = 1e-15 is below the double-precision "
                                                  r"floor for N = 64"):
        p = packing.jam(packing.Scene(n=64, pressure=1e-4, seed=36), ftol=1e-15,
                        stall_steps=3000, max_steps=10**6)
    assert not p.converged
    assert p.message.startswith("stagnated at the double-precision floor"), p.message
    assert p.steps < 10**6


# -- the double-precision floor: converged means jammed ---------------------------------------
def check_below_floor(p):
    """Below the floor a jam may meet its (raised) ftol, but must not be called converged
    unless it is jammed; when not, the status names the failed condition with its numbers."""
    check_honest(p, p.ftol)
    assert not (p.converged and (p.excess < 0 or rigidity(p)["excess"] < 0))
    assert not (p.converged and not p.stability().stable)
    if p.status is JamStatus.NOT_RIGID:
        # the count or the Hessian (packing.hessian) names what failed, with its numbers
        assert p.message.startswith("not rigid") and any(
            why in p.message for why in ("short of the isostatic count", "no backbone",
                                        "negative mode(s), lowest", "zero mode(s)"))
    if p.status is JamStatus.RESIDUAL:
        assert "x the weakest backbone contact force" in p.message


def test_n100_p1e_12_is_not_called_converged():
    # the case: before, converged=True with residual 2e-2 and excess -2 (under the law
    # now called harmonic_scaled; it still ends 2 contacts short there).  The predicted floor
    # here is ~9e-3 max|F|/<f>, above 0.1 x the typical weakest contact force; under the default
    # law this seed ends 5 contacts short with residual 0.31 f_min (measured, FIRE's Euler
    # form, which made the case; the Verlet form lands 2 short, the same verdict): both said
    p = jam_quiet(packing.Scene(n=100, pressure=1e-12, seed=0), integrator="euler")
    check_below_floor(p)
    assert not p.converged and p.status is JamStatus.NOT_RIGID
    # a rattler of the contact rule touches the backbone, so the Hessian decides the rattlers
    # (12, the rule 11): 6 contacts short over its backbone (5 over the rule's), and unstable
    assert p.contacts.rattler_rule == "hessian" and p.n_rattlers == 12
    assert p.excess == -6 and "6 contact(s) short" in p.message and "unstable" in p.message
    assert "residual not resolved" in p.message


def test_n256_p1e_11_fast_equivalent_of_the_n1024_case():
    # N = 256 below its predicted limit (~1.7e-11): the same failure as N = 1024 at
    # p = 1e-10 in a second; over seeds 1-3 none converges (benchmarks/floor.py)
    for seed in (1, 2):
        check_below_floor(jam_quiet(packing.Scene(n=256, pressure=1e-11, seed=seed)))


@pytest.mark.slow
def test_n1024_p1e_10_seed_2_is_not_called_converged():
    # the case: before, converged=True with residual 6.1e-4 and excess -5 (~1 min).  It
    # was made under the law now called harmonic_scaled; under the default law the same seed
    # and p_t make another geometry, which jams rigid and passes the verdict honestly (checked
    # by check_below_floor), so the regression case keeps its own law
    p = jam_quiet(packing.Scene(n=1024, pressure=1e-10, seed=2, contact_law="harmonic_scaled"))
    check_below_floor(p)
    assert not p.converged, p.message


def test_walls_below_the_floor():
    # walled N = 64 (predicted limit ~2e-12): at p = 1e-12 the backbone lacks contacts of the
    # walled count 2N' + 1 for every seed tried (0-2); at 1e-11 some seeds are jammed, some
    # fail the residual bound; none may be called converged unless jammed.  Measured with FIRE's
    # Euler form; the Verlet form jams seed 0 or 1 rigid at 1e-12 (and says so, honestly)
    for seed in (0, 1):
        p = jam_quiet(packing.Scene(n=64, pressure=1e-12, seed=seed, boundary="walls"),
                      integrator="euler")
        check_below_floor(p)
        assert not p.converged
    for seed in (0, 1):
        check_below_floor(jam_quiet(packing.Scene(n=64, pressure=1e-11, seed=seed,
                                                  boundary="walls")))


def test_far_below_the_floor_is_refused_before_any_work():
    # rounding alone would exceed the mean contact force: no run is started (N = 32: predicted
    # floor 5 at p = 1e-15 with <f> = 1.15 p, docs/physics.md Eq. 3.8; lowest pressure
    # p · floor / (0.1 · 2/32) = 8e-13)
    with pytest.raises(packing.InputError, match=r"lowest pressure giving converged packings "
                                                 r"is predicted ~8e-13"):
        packing.jam(packing.Scene(n=32, pressure=1e-15))


def test_gravity_pockets_hold_disks():
    # a disk resting in the pocket of two disks below it is held by its weight; on top of a
    # single disk it is not (exact geometry: normals at +-60 degrees below, and straight down)
    s = np.sqrt(3) / 2
    a = np.array([0, 0])
    b = np.array([1, 2])
    normal = np.array([[-0.5, -s], [0.5, -s]])  # from disk 0 down to disks 1 and 2
    # disks 1 and 2 stand on the floor (wall 2, b = -3) and lean on walls left/right
    a = np.concatenate([a, [1, 1, 2, 2]])
    b = np.concatenate([b, [-3, -1, -3, -2]])
    normal = np.concatenate([normal, [[0, -1], [-1, 0], [0, -1], [1, 0]]])
    assert not gravity_rattlers(3, a, b, normal).any()
    # one contact straight below: free to slide sideways, a rattler (and nothing else changes)
    one = gravity_rattlers(3, a[1:], b[1:], normal[1:])
    assert one.tolist() == [True, False, False]
    # two contacts both above the disk do not hold it against its weight
    flipped = normal.copy()
    flipped[:2, 1] *= -1
    assert gravity_rattlers(3, a, b, flipped)[0]


def test_gravity_packing_is_judged_with_its_weight():
    # g = 1e-4 at p_t = 1e-4: the zero-load rattler rule strips this packing to no backbone at
    # all (every disk "a rattler"), which would make it look unjammed; with the weight the
    # backbone holds nearly every disk and is rigid
    p = packing.jam(packing.Scene(n=64, pressure=1e-4, seed=2, boundary="walls", gravity=1e-4))
    check_honest(p, p.ftol)
    assert p.converged, p.message
    rig = rigidity(p)
    zero_load = packing.find_contacts(p.positions, p.radii, tuple(p.box), p.boundary)
    assert zero_load.n_backbone < 10 and rig["n_backbone"] >= 60 and rig["excess"] >= 0
    # the packing's own counts follow the same (gravity) rule as the verdict
    assert p.n_backbone == rig["n_backbone"] and p.excess == rig["excess"]
