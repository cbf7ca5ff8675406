"""The packing issue's physics checks on real ensembles (slow: ``pytest -m slow``, ~5 min)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import packing

pytestmark = pytest.mark.slow


def test_ten_seeds_n1024_at_1e_minus_6():
    got = [packing.jam(packing.Scene(n=1024, pressure=1e-6, seed=s)) for s in range(1, 11)]
    assert all(p.converged for p in got), [p.message for p in got]
    phi = np.array([p.phi for p in got])
    # O'Hern et al. 2003: phi_J -> 0.842 for N -> inf; finite N jams a little lower with a
    # seed-to-seed spread of a few 1e-3 (docs/literature.md: 0.839-0.842 at N = 1024 from another
    # code).  The mean of 10 seeds has sem ~1e-3, so [0.836, 0.844] is a 3-sigma band around
    # the literature range.
    assert 0.836 < phi.mean() < 0.844, phi
    # backbone <z> = 2 N_c / N' -> 4 near jamming (excess ~ N p^(1/2) ~ 1 contact here)
    z = np.array([p.z_backbone for p in got])
    assert np.all(np.abs(z - 4.0) < 0.02), z
    # rattlers: a few percent (docs/literature.md: 3.6-4.7 % at N = 1024)
    frac = np.mean([p.n_rattlers / p.n for p in got])
    assert 0.02 < frac < 0.07, frac


def test_excess_contacts_grow_like_sqrt_pressure():
    # Goodrich, Liu, Nagel 2012: excess ~ N p^(1/2) for p N^2 >> 1 (here p >= 1e-4 gives
    # p N^2 >= 100).  Four seeds per pressure: the fitted exponent carries ~0.05 of noise;
    # [0.35, 0.65] accepts 1/2 and rejects both p^(1/4) and p^1.
    ps = [1e-2, 1e-3, 1e-4]
    ex = [np.mean([packing.jam(packing.Scene(n=1024, pressure=p, seed=s)).excess
                   for s in range(1, 5)]) for p in ps]
    a = np.polyfit(np.log(ps), np.log(ex), 1)[0]
    assert 0.35 < a < 0.65, (a, ex)


def test_bisection_and_enthalpy_agree_on_phi():
    # the same scenes jammed both ways: the packing fractions must agree statistically
    # (different protocols find different nearby minima, so not seed by seed)
    e, b = [], []
    for s in range(1, 9):
        e.append(packing.jam(packing.Scene(n=256, pressure=1e-4, seed=s)).phi)
        q = packing.jam(packing.Scene(n=256, pressure=1e-4, seed=s, protocol="bisection"))
        assert q.converged, q.message
        b.append(q.phi)
    d = np.array(b) - np.array(e)
    sem = d.std(ddof=1) / math.sqrt(d.size)
    assert abs(d.mean()) < 3 * sem + 1e-3, (d.mean(), sem)


def test_n256_at_lowest_pressure_is_mostly_isostatic():
    got = [packing.jam(packing.Scene(n=256, pressure=1e-7, seed=s)) for s in range(1, 11)]
    assert all(p.converged for p in got)
    ex = [p.excess for p in got]
    assert min(ex) >= 0 and sum(e == 0 for e in ex) > len(ex) / 2, ex
