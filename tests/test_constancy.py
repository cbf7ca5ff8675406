"""The dH/dx = 0 tests (entropy.htests.constancy): with errors as known, and with the errors from
the jackknife replicates, whose level is measured on a null model of the sizes the check runs at."""

from __future__ import annotations

import numpy as np
import pytest

from entropy.htests.constancy import constancy_test
from packing import InputError


def test_weighted_slope_matches_numpy_polyfit():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 50, 20)
    e = rng.uniform(0.01, 0.05, x.size)
    h = 0.3 + 0.002 * x + rng.normal(0, e)
    t = constancy_test(x, h, e)
    assert t.method == "known errors" and t.slope_dof == np.inf
    # np.polyfit with weights 1/sigma fits the same weighted least squares
    slope, _ = np.polyfit(x, h, 1, w=1 / e)
    np.testing.assert_allclose(t.slope, slope, rtol=1e-10)
    # chi^2 against the weighted mean, computed plainly
    hm = np.sum(h / e ** 2) / np.sum(1 / e ** 2)
    np.testing.assert_allclose(t.chi2, np.sum(((h - hm) / e) ** 2), rtol=1e-12)


def test_constant_h_passes_at_its_nominal_rate_with_exact_errors():
    # 400 data sets of constant H with exact Gaussian errors: the two tests at 1 % each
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


# -- errors from the replicates -----------------------------------------------------------------

M, X = 53, np.arange(53) * 1.4          # 53 layers one large diameter apart, as at N = 4096


def _ensemble(rng, g, *, common=0.0, slope=0.0, step=0.0):
    """Per-group layer estimates y_jg (var 1/n_j for the mean over g groups), a shift shared
    by all layers of a group (sd ``common``), an optional true slope or step; returns H_j, the
    delete-one-group replicates, their jackknife errors and n_j."""
    n = rng.integers(60, 120, M)
    y = (rng.normal(0.0, 1.0, (M, g)) * np.sqrt(g / n)[:, None]
         + common * rng.normal(0.0, 1.0, g)[None, :]
         + (slope * X + step * (X > X.mean()))[:, None])
    h = y.mean(axis=1)
    reps = (y.sum(axis=1, keepdims=True) - y) / (g - 1)
    err = np.sqrt((g - 1) / g * np.sum((reps - reps.mean(axis=1, keepdims=True)) ** 2, axis=1))
    return h, reps, err, n


def test_jackknife_statistics_match_a_plain_computation():
    rng = np.random.default_rng(5)
    g = 6
    h, reps, err, n = _ensemble(rng, g, common=0.1, slope=1e-3)
    t = constancy_test(X, h, err, replicates=reps, n=n)
    assert t.method == "jackknife" and t.n_groups == g and t.slope_dof == g - 1
    # slope: the weighted fit of every replicate, then the jackknife of those slopes
    fits = [np.polyfit(X, reps[:, k], 1, w=np.sqrt(n))[0] for k in range(g)]
    se = np.sqrt((g - 1) / g * np.sum((np.array(fits) - np.mean(fits)) ** 2))
    np.testing.assert_allclose(t.slope, np.polyfit(X, h, 1, w=np.sqrt(n))[0], rtol=1e-10)
    np.testing.assert_allclose(t.slope_err, se, rtol=1e-10)
    # chi^2: weighted residuals over one per-grain variance from the residual replicates
    w = n / n.mean()
    r = h - np.sum(w * h) / w.sum()
    s2 = 0.0
    for j in range(M):
        rj = [reps[j, k] - np.sum(w * reps[:, k]) / w.sum() for k in range(g)]
        s2 += (g - 1) / g * np.sum((np.array(rj) - np.mean(rj)) ** 2) / (1 / w[j] - 1 / w.sum())
    np.testing.assert_allclose(t.chi2, np.sum(w * r ** 2) / (s2 / M), rtol=1e-10)
    assert t.variance_dof == M * (g - 1)


def test_a_shift_shared_by_a_packings_layers_changes_neither_test():
    # the same ensemble with each group's layers all shifted by a large common amount
    rng = np.random.default_rng(6)
    h, reps, err, n = _ensemble(rng, 6)
    shift = np.array([0.5, -0.3, 0.8, 0.1, -0.6, 0.2])
    reps2 = reps + shift[None, :]
    h2 = h + shift.mean()
    a = constancy_test(X, h, replicates=reps, n=n)
    b = constancy_test(X, h2, replicates=reps2, n=n)
    # the shift cancels in the slope, its replicates and the residuals (rounding only)
    np.testing.assert_allclose([b.slope, b.slope_err, b.chi2], [a.slope, a.slope_err, a.chi2],
                               rtol=1e-9, atol=1e-12)
    assert b.common_share > 0.9 > a.common_share


@pytest.mark.parametrize("groups", [3, 6, 10, 20])
def test_no_change_of_h_passes_at_the_level_at_few_groups(groups):
    """Null model at the sizes the check runs at: 53 layers, 3-20 packing groups, with and
    without a shift shared by a packing's layers.  At a 1 % level each test must reject at most
    1 % + 3 binomial standard errors of 600 trials (2.2 %); measured 0.7-1.6 % on 1000 trials.
    The errors-as-known rule rejects a constant H in 51 % (chi^2) and 13 % (slope) of the
    ensembles of 6 groups, 24 % and 7 % of those of 10: its failure, kept as the baseline."""
    rng = np.random.default_rng(100 + groups)
    trials, alpha = 600, 0.01
    slope = chi = old = 0
    for k in range(trials):
        h, reps, err, n = _ensemble(rng, groups, common=0.15 if k % 2 else 0.0)
        t = constancy_test(X, h, err, replicates=reps, n=n, alpha=alpha)
        slope += not t.slope_consistent
        chi += not t.constant
        old += not constancy_test(X, h, err, alpha=alpha).constant
    cap = alpha + 3 * np.sqrt(alpha * (1 - alpha) / trials)
    assert slope / trials <= cap, slope / trials
    assert chi / trials <= cap, chi / trials
    if groups <= 10:
        assert old / trials > 0.05, old / trials     # the failure the replicates fix


def test_a_real_change_of_h_is_found():
    # power, same model: a slope of 3 pooled standard errors (2e-3 nats per diameter) is found
    # by the jackknife t in about 55 % of ensembles of 20 groups and 31 % of 6 (the price of
    # t on G - 1 dof; measured on 1000 trials); a step of 0.2 nats between the halves (twice
    # a layer's sigma; 7 sigma for the difference of the halves' means), 10 groups, by the
    # slope or the chi^2 in 99 % (measured on 300; the chi^2 alone 85 %)
    rng = np.random.default_rng(9)
    for groups, low in ((20, 0.40), (6, 0.20)):
        found = 0
        for _ in range(200):
            h, reps, _, n = _ensemble(rng, groups, slope=2e-3)
            found += not constancy_test(X, h, replicates=reps, n=n).slope_consistent
        assert found / 200 >= low, (groups, found / 200)
    step = 0
    for _ in range(100):
        h, reps, _, n = _ensemble(rng, 10, step=0.2)
        step += not constancy_test(X, h, replicates=reps, n=n).consistent_with_zero
    assert step >= 93, step


@pytest.mark.parametrize("kwargs, words", [
    (dict(x=[0, 1], h=[1, 1], h_err=[1, 1]), "at least 3 layers"),
    (dict(x=[0, 1, 2], h=[1, np.nan, 1], h_err=[1, 1, 1]), "h must be finite"),
    (dict(x=[0, 1, 2], h=[1, 1, 1], h_err=[1, 0, 1]), "h_err must be > 0, got 0.0 at index 1"),
    (dict(x=[0, 1, 2], h=[1, 1, 1]), "needs h_err, replicates or splits"),
    (dict(x=[0, 1, 2], h=[1, 1, 1], h_err=[1, 1, 1], n=[5, 5, 5]), "n \\(the weights\\) goes"),
    (dict(x=[0, 1, 2], h=[1, 1, 1], replicates=np.ones((2, 4))), r"shape \(m, G\) with m = 3"),
    (dict(x=[0, 1, 2], h=[1, 1, 1], replicates=np.ones((3, 2))), "at least 3 groups, got 2"),
    (dict(x=[0, 1, 2], h=[1, 1, 1], replicates=[[1, 2, np.inf]] * 3), "replicates must be "
     "finite, got inf at index \\(0, 2\\)"),
    (dict(x=[0, 1, 2], h=[1, 1, 1], replicates=np.ones((3, 4)), n=[5, -1, 5]),
     "n must be > 0, got -1.0 at index 1"),
    (dict(x=[0, 1, 2], h=[1, 1, 1], replicates=np.ones((3, 4))), "no spread"),
])
def test_bad_input(kwargs, words):
    with pytest.raises(InputError, match=words):
        constancy_test(**kwargs)
