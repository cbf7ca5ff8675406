"""Errors of the layer H from split halves (docs/physics.md (10.7)-(10.9)): the splits, the
degrees of freedom of their variance, its bias on layers of known variance, the false-alarm rate
of both tests on a null model, the option of ``check_htheorem`` and ``hgrain htheorem``, and bad
input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import entropy
import packing
import stats
from entropy.htests.constancy import constancy_test
from packing import InputError
from stats.resampling import half_splits, n_half_splits, split_variance_dof

M, X = 37, np.arange(37) * 1.4      # the tested layers of a periodic N = 1024 box of aspect 2


# -- the splits -------------------------------------------------------------------------------

@pytest.mark.parametrize("n", [4, 5, 6, 9, 10])
def test_every_split_once_when_asked_for_more_than_there_are(n):
    s = half_splits(n, 10 ** 6)
    assert s.shape == (n_half_splits(n), n)
    assert np.all((s == 1).sum(axis=1) == n // 2) and np.all((s == -1).sum(axis=1) == n // 2)
    assert np.all((s == 0).sum(axis=1) == n % 2)
    # a split and its mirror are one split: each appears once, with half A on the first unit used
    keys = {tuple(r) for r in s} | {tuple(-r) for r in s}
    assert len(keys) == 2 * s.shape[0]
    first = s[np.arange(s.shape[0]), np.argmax(s != 0, axis=1)]
    assert np.all(first == 1)


def test_random_splits_are_distinct_balanced_and_seeded():
    a = half_splits(10, 32, seed=3)
    assert a.shape == (32, 10) and a.dtype == np.int8
    assert len({r.tobytes() for r in a}) == 32 and np.all(a.sum(axis=1) == 0)
    np.testing.assert_array_equal(a, half_splits(10, 32, seed=3))
    assert not np.array_equal(a, half_splits(10, 32, seed=4))


def test_split_dof_runs_from_one_split_to_the_sample_variance():
    assert split_variance_dof(10, 1) == pytest.approx(1.0)
    assert split_variance_dof(10, 126) == pytest.approx(9.0)
    assert split_variance_dof(7, n_half_splits(7)) == pytest.approx(6.0)
    nus = [split_variance_dof(10, r) for r in (1, 4, 16, 32, 64, 126)]
    assert np.all(np.diff(nus) > 0)


# -- known variance: a linear model of the packings' layers ------------------------------------

def _ensemble(rng, p, signs, *, common=0.0, slope=0.0):
    """H_j of m layers as the mean over p packings of values of variance p s^2/w_j (s = 0.15,
    so var H_j = s^2/w_j), a shift shared by all layers of a packing (sd ``common``) and a slope;
    the delete-one replicates and the halves of every split."""
    n = rng.integers(70, 110, M)
    w = n / n.mean()
    y = (rng.normal(0.0, 1.0, (M, p)) * (0.15 * np.sqrt(p / w))[:, None]
         + common * rng.normal(0.0, 1.0, p)[None, :] + (slope * X)[:, None])
    h = y.mean(axis=1)
    reps = (y.sum(axis=1, keepdims=True) - y) / (p - 1)
    halves = np.stack([y @ (signs == side).T / (signs == side).sum(axis=1)
                       for side in (1, -1)], axis=2)
    return h, reps, halves, n


@pytest.mark.parametrize("p, r", [(10, 32), (7, 12)])
def test_split_variance_is_unbiased_on_layers_of_known_variance(p, r):
    """E s^2 = 0.15^2 exactly in this model, for even and odd ensembles (one packing left out
    of each split): 200 trials of m nu ~ 220-280 dof each put the mean within 3 % at 5 of its
    standard errors (0.6 %); the spread of s^2 gives its dof, which must be m nu within 20 %
    (its own standard error is 10 %).  The jackknife is unbiased here too: the statistic is
    linear in the packings."""
    rng = np.random.default_rng(20 + p)
    s2, s2j, nu = [], [], None
    for k in range(200):
        signs = half_splits(p, r, seed=k)
        h, reps, halves, n = _ensemble(rng, p, signs, common=0.1)
        t = constancy_test(X, h, replicates=reps, splits=halves, n_packings=p, n=n)
        s2.append(float(np.sum((n / n.mean()) * (h - t.mean) ** 2)) / t.chi2)
        s2j.append(s2[-1] / t.variance_ratio)
        nu = t.split_dof
    s2, s2j = np.array(s2), np.array(s2j)
    assert nu == pytest.approx(split_variance_dof(p, r))
    assert s2.mean() == pytest.approx(0.15 ** 2, rel=0.03)
    assert s2j.mean() == pytest.approx(0.15 ** 2, rel=0.03)
    dof = 2 * s2.mean() ** 2 / s2.var(ddof=1)
    assert dof == pytest.approx(M * nu, rel=0.2)


def test_split_slope_error_matches_the_spread_of_the_slope():
    rng = np.random.default_rng(8)
    b, v, kappa = [], [], []
    for k in range(200):
        signs = half_splits(10, 32, seed=k)
        h, reps, halves, n = _ensemble(rng, 10, signs, common=0.2)
        t = constancy_test(X, h, splits=halves, n_packings=10, n=n)
        b.append(t.slope)
        v.append(t.slope_err ** 2)
        kappa.append(t.kappa)
    # independent layers: kappa ~ 1 (sd 0.13 per trial), and the mean variance the spread of
    # the slopes (the spread of 200 slopes is known to 10 %)
    assert np.mean(kappa) == pytest.approx(1.0, abs=0.04)
    assert np.mean(v) == pytest.approx(np.var(b), rel=0.25)


@pytest.mark.parametrize("p, r", [(10, 32), (6, 10)])
def test_no_change_of_h_passes_at_the_level_with_split_errors(p, r):
    """Null model: both tests at 5 % and 1 % within 3 binomial standard errors of 1500 trials
    (5 +- 1.7 %, 1 +- 0.8 %), both ways: a rule that drifts conservative fails too.  Measured
    4.9 / 5.5 % and 0.7 / 1.3 % (slope / chi^2) with 10 packings; 5.0 / 5.0 % and 1.1 % (chi^2)
    on 6000 trials with 6."""
    from scipy import stats as sps

    rng = np.random.default_rng(300 + p)
    trials = 1500
    rej = np.zeros((2, 2))
    for k in range(trials):
        signs = half_splits(p, r, seed=k)
        h, reps, halves, n = _ensemble(rng, p, signs, common=0.15 if k % 2 else 0.0)
        t = constancy_test(X, h, splits=halves, n_packings=p, n=n)
        for i, alpha in enumerate((0.05, 0.01)):
            tq = sps.t.ppf(1 - alpha / 2, t.slope_dof)
            rej[i] += (abs(t.slope) > tq * t.slope_err, t.pvalue < alpha)
    rate = rej / trials
    for i, alpha in enumerate((0.05, 0.01)):
        band = 3 * math.sqrt(alpha * (1 - alpha) / trials)
        assert np.all(np.abs(rate[i] - alpha) <= band), (alpha, rate[i])


def test_a_slope_is_found_more_often_than_by_the_jackknife():
    # a slope of 3 pooled standard errors at 10 packings: the split halves' t has about 60 dof
    # where the jackknife's has 9 (measured: found in 65 % and 50 % of 300 ensembles)
    rng = np.random.default_rng(12)
    found = np.zeros(2)
    se = 0.15 / math.sqrt(np.sum((X - X.mean()) ** 2))
    for k in range(200):
        signs = half_splits(10, 32, seed=k)
        h, reps, halves, n = _ensemble(rng, 10, signs, slope=3 * se)
        found += (not constancy_test(X, h, splits=halves, n_packings=10, n=n).slope_consistent,
                  not constancy_test(X, h, replicates=reps, n=n).slope_consistent)
    assert found[0] > found[1] + 15, found


# -- the real k-NN statistic -------------------------------------------------------------------

@pytest.mark.slow
def test_split_variance_of_the_knn_h_is_right_where_the_jackknife_overstates_it():
    """Layers of iid grains (the stable-cone density of tests/test_stats_h.py) pooled from 10
    "packings" of about 10 grains: the spread of H_j about their mean over 40 ensembles of 12
    layers (440 dof, standard error 8 %) against the split halves' variance and the
    jackknife's.  Measured: split / spread 1.18, jackknife / spread 1.54 (the k-NN variance
    falls faster than 1/n between 50 and 100 grains, so the halves overstate it too, less)."""
    from tests.test_stats_h import cone_grains

    rng = np.random.default_rng(4)
    m, p = 12, 10
    spread, split, jack = [], [], []
    for t in range(40):
        signs = half_splits(p, 16, seed=t)
        H, R, S, N = [], [], [], []
        for j in range(m):
            g = np.repeat(np.arange(p), rng.poisson(9, p) + 1)
            f, th = cone_grains(rng, g.size)
            est = stats.sample_h(f, th, groups=g, n_groups=p, gap_min=math.pi / 3, seed=j)
            H.append(est.H)
            R.append(est.H_replicates)
            S.append(stats.h.split_h(f, th, signs[:, g], gap_min=math.pi / 3, seed=j))
            N.append(g.size)
        h, n = np.array(H), np.array(N)
        c = constancy_test(np.arange(m) * 1.4, h, replicates=np.array(R), splits=np.array(S),
                           n_packings=p, n=n)
        num = float(np.sum((n / n.mean()) * (h - c.mean) ** 2))
        spread.append(num / (m - 1))
        split.append(num / c.chi2)
        jack.append(split[-1] / c.variance_ratio)
    truth = np.mean(spread)
    assert 0.9 < np.mean(split) / truth < 1.35
    assert np.mean(jack) / truth > np.mean(split) / truth + 0.15


# -- on packings: the option of check_htheorem and of the command line --------------------------

@pytest.fixture(scope="module")
def ensemble_dir(tmp_path_factory):
    """Six periodic packings of 512 disks (p = 1e-4), as files."""
    d = tmp_path_factory.mktemp("hcal")
    for s in range(1, 7):
        packing.jam(packing.Scene(n=512, pressure=1e-4, seed=s)).save(d / f"p{s}.npz")
    return d


def test_check_htheorem_reports_how_its_errors_were_found(ensemble_dir):
    pks = list(packing.iter_packings([ensemble_dir]))
    sp = entropy.check_htheorem(pks, splits=8)
    jk = entropy.check_htheorem(pks, errors="jackknife")
    b = sp.bulk
    assert sp.errors == "split" and b.method == "split" and b.n_splits == 8
    assert b.split_dof == pytest.approx(split_variance_dof(6, 8))
    assert b.variance_dof == pytest.approx(b.x.size * b.split_dof)
    assert 0 < b.variance_ratio < 2 and math.isfinite(b.variance_ratio_dof) and b.kappa > 0
    assert sp.layers.H_splits.shape == (sp.layers.layer.size, 8, 2)
    assert jk.errors == "jackknife" and jk.bulk.method == "jackknife" and jk.bulk.n_splits == 0
    assert jk.layers.H_splits is None and math.isnan(jk.bulk.variance_ratio)
    # the same H_j, slope and chi^2 numerator; only the errors differ
    np.testing.assert_allclose(jk.bulk.h, b.h)
    assert jk.bulk.slope == pytest.approx(b.slope)
    s = sp.summary()
    assert s["errors"] == "split" and s["n_splits"] == 8 and s["variance_ratio"] == b.variance_ratio
    assert any("splits of the 6 packings" in note for note in sp.notes)


def test_too_few_splittable_layers_fall_back_to_the_jackknife_and_say_so():
    # five walled packings of 256 disks: halves of 2 packings hold fewer than 7 grains a line
    pks = [packing.jam(packing.Scene(n=256, pressure=1e-4, seed=s, boundary="walls"))
           for s in range(1, 6)]
    hc = entropy.check_htheorem(pks, min_grains=8, n_groups=5, splits=4)
    assert hc.errors == "jackknife" and hc.bulk.method == "jackknife"
    assert hc.summary()["errors"] == "jackknife"
    assert any("take the jackknife errors" in note for note in hc.notes)
    assert len(hc.layers.split_excluded) > 0


def test_cli_errors_flag(ensemble_dir, capsys):
    from hgrain.cli import main

    base = ["htheorem", str(ensemble_dir), "--recursion-samples", "0"]
    assert main(base + ["--splits", "6", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["errors"] == "split" and s["n_splits"] == 6 and s["split_dof"] > 1
    assert main(base + ["--errors", "jackknife", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["errors"] == "jackknife" and s["n_splits"] == 0
    assert main(base + ["--splits", "6"]) == 0
    out = capsys.readouterr().out
    assert "errors: split" in out and "errors from 6 splits into halves" in out


@pytest.mark.parametrize("argv, words", [
    (["--errors", "bootstrap"], "--errors must be one of 'split', 'jackknife', got 'bootstrap'"),
    (["--errors", "jackknife", "--splits", "4"], "--splits goes with --errors split"),
    (["--splits", "0"], "--splits must be >= 1, got 0"),
])
def test_cli_bad_errors_options(ensemble_dir, capsys, argv, words):
    from hgrain.cli import main

    code = main(["htheorem", str(ensemble_dir), "--recursion-samples", "0", *argv])
    err = capsys.readouterr().err
    assert code != 0 and words in err and len(err.strip().splitlines()) == 1, err


# -- bad input ----------------------------------------------------------------------------------

def test_bad_input_of_the_library(ensemble_dir):
    pks = list(packing.iter_packings([ensemble_dir]))
    with pytest.raises(InputError, match="errors must be one of 'split', 'jackknife', got 'x'"):
        entropy.check_htheorem(pks, errors="x")
    with pytest.raises(InputError, match="splits must be >= 1, got 0"):
        entropy.check_htheorem(pks, splits=0)
    with pytest.raises(InputError, match="at least 5 packings, got 3"):
        entropy.check_htheorem(pks[:3])
    with pytest.raises(InputError, match=r"splits need at least 4 packings \(2 in each half\), "
                                         r"got 3"):
        stats.layer_entropy(pks[:3], splits=4)
    with pytest.raises(InputError, match="n_units must be >= 4, got 3"):
        half_splits(3, 5)
    with pytest.raises(InputError, match="n_splits must be >= 1, got 0"):
        half_splits(6, 0)
    h = np.zeros(3)
    with pytest.raises(InputError, match="splits need n_packings"):
        constancy_test([0, 1, 2], h, splits=np.ones((3, 2, 2)))
    with pytest.raises(InputError, match=r"splits must have shape \(m, R, 2\) with m = 3"):
        constancy_test([0, 1, 2], h, splits=np.ones((3, 2)), n_packings=6)
    with pytest.raises(InputError, match="splits must hold 1 to 10 distinct splits of 6"):
        constancy_test([0, 1, 2], h, splits=np.ones((3, 11, 2)), n_packings=6)
    with pytest.raises(InputError, match="n_packings goes with splits"):
        constancy_test([0, 1, 2], h, replicates=np.ones((3, 4)), n_packings=6)


def test_sidak_against_its_closed_form():
    """1 - (1 - p)^m where that is well conditioned, m p to first order where it is not (the
    closed form in floating point loses every digit below 1e-16), and 1 at p = 1."""
    from stats.resampling import sidak

    for p, m in ((0.01, 1), (0.01, 53), (0.3, 4)):
        assert sidak(p, m) == pytest.approx(1 - (1 - p) ** m, rel=1e-13)
    assert sidak(1e-20, 5) == pytest.approx(5e-20, rel=1e-12)
    assert sidak(1.0, 7) == 1.0
