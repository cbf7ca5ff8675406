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
