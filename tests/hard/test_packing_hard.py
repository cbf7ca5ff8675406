"""Hard cases for the packing generator: each converges, or says clearly why not; none returns
NaN or a wrong number quietly."""

from __future__ import annotations

import numpy as np
import pytest

import packing
from tests import naive_packing as naive


def check_honest(p, ftol):
    """A converged packing must really be in force balance at its pressure (plain numpy)."""
    assert np.all(np.isfinite(p.positions)) and np.isfinite(p.pressure)
    if not p.converged:
        assert p.status != "converged" and p.status  # says why
        return
    U, F, W = naive.energy_forces(p.positions, p.radii, tuple(p.box), p.boundary,
                                  alpha=p.scene.law_exponent, gravity=p.scene.gravity)
    c = p.contacts
    sig = np.where(c.b >= 0, p.radii[c.a] + p.radii[np.maximum(c.b, 0)], 2 * p.radii[c.a])
    fbar = np.mean((c.overlap / sig) ** (p.scene.law_exponent - 1))
    # force residual within ftol of the mean contact force (1 % slack: summation order)
    assert np.abs(F).max() <= 1.01 * ftol * fbar
    np.testing.assert_allclose(np.trace(W) / (2 * p.box.area), p.scene.pressure,
                               rtol=1.01 * p.ptol)


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_tiny_periodic_boxes(n):
    # a box only ~1.5 diameters wide: disks touch several images of each other (and, for the
    # large disks of N = 2, nearly their own); explicit image shifts make this exact
    p = packing.jam(packing.Scene(n=n, pressure=1e-3, seed=n))
    check_honest(p, p.ftol)
    assert p.converged, p.status


def test_two_disks_in_walls():
    p = packing.jam(packing.Scene(n=2, pressure=1e-3, seed=1, boundary="walls"))
    check_honest(p, p.ftol)


def test_pressure_1e_minus_7():
    p = packing.jam(packing.Scene(n=256, pressure=1e-7, seed=31))
    check_honest(p, p.ftol)
    assert p.converged, p.status
    # p N^2 ~ 7e-3 << 1: isostatic up to a stray contact or two
    assert 0 <= p.excess <= 2


def test_wide_polydispersity():
    # diameters uniform on [1, 5]: the cell list is sized by the largest disk
    p = packing.jam(packing.Scene(n=128, pressure=1e-4, seed=32, dispersity="polydisperse",
                                  spread=2.0))
    check_honest(p, p.ftol)
    assert p.converged, p.status


def test_huge_initial_overlaps():
    # start at phi = 1.6: mean overlaps of a third of a diameter; the displacement cap keeps
    # the first steps from flinging disks across the box
    p = packing.jam(packing.Scene(n=128, pressure=1e-4, seed=33, phi_init=1.6))
    check_honest(p, p.ftol)
    assert p.converged, p.status
    assert 0.80 < p.phi < 0.87


def test_monodisperse_crystallises_and_is_hyperstatic():
    mono = packing.jam(packing.Scene(n=100, pressure=1e-4, seed=34, dispersity="monodisperse"))
    bi = packing.jam(packing.Scene(n=100, pressure=1e-4, seed=34))
    check_honest(mono, mono.ftol)
    g_mono, l_mono = mono.psi6()
    g_bi, l_bi = bi.psi6()
    # equal disks order locally (hexagonal patches): local |psi6| well above the mixture's
    assert l_mono > l_bi + 0.1, (l_mono, l_bi)
    # a crystal has z = 6 > 4: more contacts than the isostatic count
    assert mono.excess > bi.excess


def test_step_cap_is_reported():
    p = packing.jam(packing.Scene(n=64, pressure=1e-4, seed=35), max_steps=300)
    assert not p.converged and p.status == "step cap reached" and p.steps == 300
    assert np.isfinite(p.residual)


def test_double_precision_floor_is_detected():
    # ftol = 1e-15 is far below the floor ~1e-16 L / p (~1e-11 here): the run must stop by
    # itself as stagnated, not run into the step cap
    p = packing.jam(packing.Scene(n=64, pressure=1e-4, seed=36), ftol=1e-15, stall_steps=3000,
                    max_steps=10**6)
    assert not p.converged
    assert p.status.startswith("stagnated at the double-precision floor"), p.status
    assert p.steps < 10**6
