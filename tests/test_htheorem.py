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
