"""The H-theorem check's statistics: it must pass on constant H and fail on a built change."""

from __future__ import annotations

import numpy as np
import pytest

from entropy.htheorem import constancy_test, spaced_layers
from packing import InputError


def test_weighted_slope_matches_numpy_polyfit():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 50, 20)
    e = rng.uniform(0.01, 0.05, x.size)
    h = 0.3 + 0.002 * x + rng.normal(0, e)
    t = constancy_test(x, h, e)
    # np.polyfit with weights 1/sigma fits the same weighted least squares
    slope, _ = np.polyfit(x, h, 1, w=1 / e)
    np.testing.assert_allclose(t.slope, slope, rtol=1e-10)
    # chi^2 against the weighted mean, computed plainly
    hm = np.sum(h / e ** 2) / np.sum(1 / e ** 2)
    np.testing.assert_allclose(t.chi2, np.sum(((h - hm) / e) ** 2), rtol=1e-12)


def test_constant_h_passes_at_its_nominal_rate():
    # 400 replicate data sets of constant H with Gaussian errors: the two tests at 1 % each
    # should reject about 2 % (slope and chi^2 are nearly independent); allow 0-5 %
    rng = np.random.default_rng(2)
    x = np.linspace(0, 60, 15)
    e = np.full(x.size, 0.02)
    rejected = sum(not constancy_test(x, 1.0 + rng.normal(0, e), e).consistent_with_zero
                   for _ in range(400))
    assert rejected <= 20, rejected


def test_a_step_is_found_even_without_a_slope():
    # a U shape: symmetric, so the fitted slope is ~0, but chi^2 sees it
    x = np.linspace(0, 60, 21)
    e = np.full(x.size, 0.01)
    h = 1.0 + 0.1 * ((x - 30) / 30) ** 2
    t = constancy_test(x, h, e)
    assert t.slope_consistent and not t.constant and not t.consistent_with_zero
    # a step between two halves: both tests fail
    h = np.where(x < 30, 1.0, 1.08)
    t = constancy_test(x, h, e)
    assert not t.slope_consistent and not t.constant


def test_spaced_layers_share_no_grains():
    x = np.linspace(0, 10, 101)[:-1]
    k = spaced_layers(x, 1.4, period=10.0)
    d = np.diff(x[k])
    assert np.all(d >= 1.4 - 1e-12) and (x[k[0]] + 10 - x[k[-1]]) >= 1.4 - 1e-12


@pytest.mark.parametrize("args, words", [
    (([0, 1], [1, 1], [1, 1]), "at least 3 layers"),
    (([0, 1, 2], [1, np.nan, 1], [1, 1, 1]), "h must be finite"),
    (([0, 1, 2], [1, 1, 1], [1, 0, 1]), "h_err must be > 0, got 0.0 at index 1"),
])
def test_bad_input(args, words):
    with pytest.raises(InputError, match=words):
        constancy_test(*args)


# -- on packings ------------------------------------------------------------------------------

import packing  # noqa: E402
from entropy import check_htheorem, compare_pf, solve_recursion  # noqa: E402
from packing.scene import box_for  # noqa: E402


@pytest.fixture(scope="module")
def periodic_ensemble():
    return [packing.jam(packing.Scene(n=512, pressure=1e-4, seed=s)) for s in range(1, 7)]


@pytest.fixture(scope="module")
def two_halves():
    """Periodic packings whose left half holds the 1:1.4 mixture and right half equal disks
    (which order into hexagonal patches): a fabric, and so an H, that changes along x."""
    out = []
    n = 1024
    # ten packings: the ordered half has few Z = 4 grains per layer, and with six packings its
    # jackknife errors (0.4-0.6 nats) left the step at the edge of detection (chi^2 p ~ 0.08)
    for s in range(1, 11):
        rng = np.random.default_rng(100 + s)
        Lx, Ly = box_for(np.where(np.arange(n) < n // 2, 1.0, 1.4), 0.80, 2.0)
        x = rng.random((n, 2)) * [Lx, Ly]
        d = np.where(x[:, 0] < Lx / 2, np.where(rng.random(n) < 0.5, 1.0, 1.4), 1.0)
        out.append(packing.jam(packing.Scene(n=n, pressure=1e-4, seed=s, aspect=2.0),
                               positions=x, box=(Lx, Ly), diameters=d))
    return out


def test_bulk_of_periodic_packings_is_consistent_with_constant_h(periodic_ensemble):
    assert all(p.converged for p in periodic_ensemble)
    hc = check_htheorem(periodic_ensemble)
    assert hc.bulk.dof + 1 >= 8                     # one layer per largest diameter
    assert np.all(np.diff(hc.bulk.x) >= hc.spacing - 1e-9)
    assert np.all(np.isfinite(hc.bulk.h)) and np.all(hc.bulk.h_err > 0)
    assert hc.consistent_with_zero, hc.summary()


def test_two_differently_prepared_halves_are_found(two_halves):
    assert all(p.converged for p in two_halves)
    hc = check_htheorem(two_halves)
    s = hc.summary()
    assert not hc.consistent_with_zero, s
    assert not hc.bulk.constant  # the chi^2 test sees the step
    # and the ordered (right) half has the larger H: its angles concentrate
    x, h = hc.bulk.x, hc.bulk.h
    L = two_halves[0].box.Lx
    right = (x > 0.6 * L) & (x < 0.9 * L)
    left = (x > 0.1 * L) & (x < 0.4 * L)
    assert h[right].mean() > h[left].mean()


def test_theory_against_packings(periodic_ensemble):
    res = solve_recursion(samples=400_000, seed=3, max_iter=30)
    cmp = compare_pf(res, periodic_ensemble)
    # the packing histogram integrates to the fraction of forces inside the theory's range
    h = np.diff(cmp.edges)
    assert abs(np.sum(cmp.p_packing * h) - 1) < 1e-3
    np.testing.assert_allclose(cmp.forces.mean(), 1.0, rtol=1e-12)
    # the paper's claim, measured: the KS distance between theory and Z = 4 forces is a few
    # percent (0.030 +- 0.003 for 6 x N = 1024 at p = 1e-5); well below the 0.1 that an
    # exponential P(f) would give against the same data
    assert cmp.ks < 0.06
    exp_cdf = 1 - np.exp(-np.sort(cmp.forces))
    emp = np.arange(1, cmp.n_forces + 1) / cmp.n_forces
    assert np.max(np.abs(emp - exp_cdf)) > 2 * cmp.ks
    assert np.isfinite(cmp.ks_err) and np.isfinite(cmp.l1_err)


def test_too_few_packings_are_refused(periodic_ensemble):
    # with 3 jackknife groups the per-layer errors are themselves so uncertain that constant H
    # fails the chi^2 test (benchmarks/hcheck.py); the check refuses rather than mislead
    with pytest.raises(InputError, match="at least 5 packings"):
        check_htheorem(periodic_ensemble[:3])
