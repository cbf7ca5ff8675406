"""Tests of stats.h: the Kozachenko–Leonenko estimator, its calibration on densities with known
entropy, the exact Jacobians of the grain coordinates, the 1-D densities, H and the jackknife.

Calibration numbers (bias = mean(estimate − truth), sd = spread of one estimate; k = 4,
Euclidean norm; measured with 200 / 40 / 8 independent samples at n = 1e3 / 1e4 / 1e5):

=========================================  =================  =================  ================
density, coordinates                        n = 1e3            n = 1e4            n = 1e5
=========================================  =================  =================  ================
6-D standard normal (8.5136), raw           −0.067 (sd 0.061)  −0.064 (sd 0.015)  −0.045 (sd 0.002)
Eq. (8.7) density (4.2639), "loads", m=π/3  −0.023 (sd 0.052)  −0.042 (sd 0.014)  −0.034 (sd 0.006)
stable cone density, "cone", m=π/3          −0.022 (sd 0.056)  −0.040 (sd 0.022)  −0.031 (sd 0.003)
=========================================  =================  =================  ================

At the sizes a pooled layer holds (n = 100–1000) the bias depends on n and on where the density's
hard gap edge lies relative to gap_min: benchmarks/knn_bias.py tabulates it (e.g. the stable cone
density at n = 250: +0.009 ± 0.009 nats with gap_min at the edge π/3, +0.287 ± 0.009 with the
packings' 0.8166), and tests/test_theory_h.py tests its cancellation in same-size differences.

A tolerance below is "measured bias ± 5 sd" of a single estimate unless argued otherwise: a
correct estimator fails it with probability ~1e-6, while the mistakes it is meant to catch shift
h by O(0.1–1) nats (a wrong log V_d: 1.8 nats; ψ(n) − ψ(k) off by one neighbour: 0.25 nats; a
missing Jacobian term: O(1)).
"""

from __future__ import annotations

import math
import pathlib
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import naive  # noqa: E402

from packing.validation import InputError  # noqa: E402
from stats import grains as G  # noqa: E402
from stats.h import grainspace as GS  # noqa: E402
from stats.h import kl as KL  # noqa: E402
from stats.h import sample as HS  # noqa: E402
from stats.h import replicates as REP  # noqa: E402
from stats import resampling as RS  # noqa: E402
from stats.h import upsilon as UPS  # noqa: E402

TWO_PI = 2 * math.pi
GAP_MIN = math.pi / 3

# 6-D standard normal: h = (d/2) log(2πe) = 3 log(2πe) = 8.51363 nats
H_GAUSS6 = 3 * math.log(2 * math.pi * math.e)
# calibration density of docs/physics.md §8, re-derived: w_x, w_y independent Exp(1): h = 1 + 1;
# θ₁ uniform on [0, 2π): log 2π = 1.83788; (Δ₁, Δ₂, Δ₃) flat on {Δᵢ >= π/3, Δ₁+Δ₂+Δ₃ <= 2π − π/3}:
# with yᵢ = Δᵢ − π/3 the region is the simplex {yᵢ >= 0, Σy <= 2π − 4π/3 = 2π/3} of volume
# (2π/3)³/3!, log = 3 log(2π/3) − log 6 = 0.42603.  Total 2 + 1.83788 + 0.42603 = 4.26391 nats.
H_DESIGN = 2 + math.log(2 * math.pi) + 3 * math.log(2 * math.pi / 3) - math.log(6)


def random_angles(rng, n, gap_min=GAP_MIN):
    """Labelled angle sets: θ₁ uniform, gaps flat on the allowed simplex (ccw from θ₁)."""
    gaps = gap_min + (TWO_PI - 4 * gap_min) * rng.dirichlet(np.ones(4), size=n)
    t1 = rng.uniform(0, TWO_PI, n)
    th = t1[:, None] + np.concatenate([np.zeros((n, 1)), np.cumsum(gaps[:, :3], axis=1)], axis=1)
    return np.mod(th, TWO_PI), t1, gaps


def cone_grains(rng, n):
    """Stable grains: angles as above, cone coordinates a, b ~ Exp(1) on unit rays.

    ρ(w, θ) = e^{-a} e^{-b} ρ_θ(θ) / |det K(θ)|, so h = 2 + h_θ + E[log |det K|]."""
    th, _, _ = random_angles(rng, n)
    basis = G.cone_basis(th)
    return basis.forces(rng.exponential(size=n), rng.exponential(size=n)), th


@pytest.fixture(scope="module")
def cone_truth():
    """h of the cone density; E log |det K| by Monte Carlo over 4e5 angle sets
    (sd of log |det K| is 0.95, so the standard error is 0.0015 nats)."""
    rng = np.random.default_rng(1000)
    th, _, _ = random_angles(rng, 400_000)
    eld = float(np.mean(np.log(np.abs(G.cone_basis(th).det))))
    return 2 + math.log(TWO_PI) + 3 * math.log(TWO_PI - 4 * GAP_MIN) - math.log(6) + eld


# ------------------------------------------------------------------------------------------------
# the estimator itself
# ------------------------------------------------------------------------------------------------

def test_log_unit_ball_volume():
    assert KL.log_unit_ball_volume(6) == pytest.approx(math.log(math.pi ** 3 / 6), rel=1e-15)
    assert KL.log_unit_ball_volume(6, "max") == pytest.approx(6 * math.log(2), rel=1e-15)
    assert KL.log_unit_ball_volume(2) == pytest.approx(math.log(math.pi), rel=1e-15)
    assert KL.log_unit_ball_volume(1) == pytest.approx(math.log(2), rel=1e-15)


@pytest.mark.parametrize("norm", ["euclidean", "max"])
@pytest.mark.parametrize("k", [1, 4])
def test_kl_matches_brute_force_with_a_periodic_coordinate(norm, k):
    rng = np.random.default_rng(11)
    x = rng.standard_normal((400, 6))
    x[:, 5] = rng.uniform(0, 1.5, 400)              # periodic coordinate, period 1.5
    periods = np.array([0, 0, 0, 0, 0, 1.5])
    fast = KL.kl_entropy(x, k=k, norm=norm, periods=periods)
    # identical formula, independent neighbour search: equal to rounding
    assert fast.h == pytest.approx(naive.kl_entropy(x, k, norm, periods), abs=1e-12)
    # the period matters (so the comparison above is not vacuous)
    assert abs(naive.kl_entropy(x, k, norm, None) - fast.h) > 1e-3


def test_kl_rejects_duplicates_and_tiny_samples():
    rng = np.random.default_rng(12)
    x = rng.standard_normal((100, 6))
    boot = x[rng.integers(0, 100, 100)]                 # a bootstrap resample has duplicates
    with pytest.raises(InputError, match="duplicate"):
        KL.kl_entropy(boot)
    with pytest.raises(InputError, match="more than k"):
        KL.kl_entropy(x[:4], k=4)


def test_kl_one_dimensional_uniform_and_gaussian():
    rng = np.random.default_rng(13)
    # 1-D: the KL bias is O(1/n)-small; the sd of one estimate at n = 1e4, k = 4 is ~0.006
    h = KL.kl_entropy(rng.uniform(0, 3, (10000, 1))).h
    assert h == pytest.approx(math.log(3), abs=0.03)
    h = KL.kl_entropy(rng.standard_normal((10000, 1))).h
    assert h == pytest.approx(0.5 * math.log(2 * math.pi * math.e), abs=0.03)


def test_calibration_gaussian_6d():
    # measured at n = 1e4: bias −0.064, sd 0.015 -> window [−0.064 − 0.075, −0.064 + 0.075]
    rng = np.random.default_rng(14)
    h = KL.kl_entropy(rng.standard_normal((10000, 6))).h
    assert -0.14 < h - H_GAUSS6 < 0.011


def test_calibration_design_density():
    # measured at n = 1e4: bias −0.042, sd 0.014 -> −0.042 ± 0.07
    rng = np.random.default_rng(15)
    n = 10000
    _, t1, gaps = random_angles(rng, n)
    est = GS.state_entropy(rng.exponential(size=n), rng.exponential(size=n), t1, gaps,
                            coords="loads", gap_min=GAP_MIN)
    assert -0.112 < est.h - H_DESIGN < 0.028


def test_calibration_cone_density(cone_truth):
    # measured at n = 1e4: bias −0.040, sd 0.022 -> −0.040 ± 0.11
    rng = np.random.default_rng(16)
    f, th = cone_grains(rng, 10000)
    est = GS.grain_entropy(f, th, coords="cone", gap_min=GAP_MIN)
    assert -0.15 < est.h - cone_truth < 0.07


def test_cone_coordinates_remove_the_wedge_bias(cone_truth):
    """In (log w_x, log w_y) the stable wedge has hard edges: the same sample is biased by
    +0.75 nats (measured, n = 1e4); the cone coordinates are not.  Guards the default."""
    rng = np.random.default_rng(17)
    f, th = cone_grains(rng, 10000)
    loads = GS.grain_entropy(f, th, coords="loads", gap_min=GAP_MIN).h - cone_truth
    cone = GS.grain_entropy(f, th, coords="cone", gap_min=GAP_MIN).h - cone_truth
    assert loads > 0.4 and abs(cone) < 0.15


# ------------------------------------------------------------------------------------------------
# exact Jacobians of the coordinate maps
# ------------------------------------------------------------------------------------------------

def _y_of_x(x6, coords):
    """X = (w_x, w_y, θ₁, Δ₁, Δ₂, Δ₃) of one grain -> Y, through the inverse map."""
    wx, wy, t1, d1, d2, d3 = x6
    th = np.array([[t1, t1 + d1, t1 + d1 + d2, t1 + d1 + d2 + d3]])
    f = G.forces_from_state([wx], [wy], th).forces
    return GS.grain_coordinates(f, th, coords=coords, gap_min=0.9, labelled=True).y[0]


@pytest.mark.parametrize("coords", ["cone", "loads"])
def test_log_jacobian_against_finite_differences(coords):
    rng = np.random.default_rng(18)
    f, th = cone_grains(rng, 6)
    gc = GS.grain_coordinates(f, th, coords=coords, gap_min=0.9, labelled=True)
    s = G.grain_states(f, th)
    gaps = np.mod(np.diff(th, axis=1), TWO_PI)
    for g in range(6):
        x0 = np.array([s.wx[g], s.wy[g], th[g, 0], *gaps[g]])
        jac = np.empty((6, 6))
        for j in range(6):
            h = 1e-6 * max(1.0, abs(x0[j]))
            xp, xm = x0.copy(), x0.copy()
            xp[j] += h
            xm[j] -= h
            jac[:, j] = (_y_of_x(xp, coords) - _y_of_x(xm, coords)) / (2 * h)
        # central differences: O(h²) truncation, O(eps/h) rounding -> ~1e-8 relative
        assert np.linalg.slogdet(jac)[1] == pytest.approx(gc.log_jacobian[g], abs=1e-6)


def test_coordinates_validate_gap_min_and_positivity():
    rng = np.random.default_rng(19)
    f, th = cone_grains(rng, 20)
    with pytest.raises(InputError, match="gap_min"):
        GS.grain_coordinates(f, th, gap_min=1.2)            # > the gaps (>= π/3)
    f[3, 2] = 0.0
    with pytest.raises(InputError, match="forces must be > 0 for coords='cone'"):
        GS.grain_coordinates(f, th)


# ------------------------------------------------------------------------------------------------
# 1-D densities and Υ±
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("transform", ["log", "none"])
def test_log_density_1d_matches_brute_force(transform):
    rng = np.random.default_rng(20)
    sample = rng.exponential(size=300)
    at = np.concatenate([sample[:50], rng.exponential(size=50)])
    ins = np.r_[np.ones(50, bool), np.zeros(50, bool)]
    fast = UPS.log_density_1d(sample, at, in_sample=ins, k=7, transform=transform).log_p
    np.testing.assert_allclose(fast, naive.log_density_1d(sample, at, ins, 7, transform),
                               rtol=0, atol=1e-12)
    loo = UPS.log_density_1d(sample, k=7, transform=transform).log_p
    np.testing.assert_allclose(loo, naive.log_density_1d(sample, sample, np.ones(300, bool), 7,
                                                         transform), rtol=0, atol=1e-12)


@pytest.mark.parametrize("gen, h", [(lambda r, n: r.exponential(size=n), 1.0),
                                    (lambda r, n: r.gamma(2.0, size=n), 2 - (1 - np.euler_gamma)),
                                    (lambda r, n: np.abs(r.standard_normal(n)),
                                     0.5 * math.log(math.pi * math.e / 2))])
def test_log_density_1d_recovers_minus_entropy(gen, h):
    # E[log P(f)] = −h.  Measured at n = 1e4, k = 10: |bias| <= 0.004, sd 0.011 -> 0.06 (5 sd)
    rng = np.random.default_rng(21)
    sample = gen(rng, 10000)
    assert UPS.log_density_1d(sample).log_p.mean() == pytest.approx(-h, abs=0.06)
    assert UPS.log_density_1d(sample, gen(rng, 10000)).log_p.mean() == pytest.approx(-h, abs=0.06)


def test_log_density_1d_errors():
    s = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    with pytest.raises(InputError, match="marked in_sample but is not in sample"):
        UPS.log_density_1d(s, [2.5], in_sample=True, k=2)
    with pytest.raises(InputError, match="copies"):
        UPS.log_density_1d(np.r_[s, 2.0, 2.0], [2.0], in_sample=False, k=2)
    with pytest.raises(InputError, match="sample must be > 0"):
        UPS.log_density_1d(np.r_[s, 0.0], k=2)


def _layer(rng, n, extra=2000):
    """A synthetic layer: Z = 4 cone grains plus contacts of other grains in both samples."""
    f, th = cone_grains(rng, n)
    fwd = np.cos(th) > 0
    forward = np.concatenate([f[fwd], rng.exponential(size=extra)])
    reverse = np.concatenate([f[~fwd], rng.exponential(size=extra)])
    return f, th, forward, reverse


def test_upsilon_hemispheres_and_leave_one_out():
    rng = np.random.default_rng(22)
    f, th, fwd_s, rev_s = _layer(rng, 500)
    ups = UPS.mean_log_upsilon(f, th, fwd_s, rev_s)
    np.testing.assert_array_equal(ups.forward, np.cos(th) > 0)
    # by hand: forward contacts against the forward sample (left out), the rest against reverse
    lp = np.empty_like(f)
    lp[ups.forward] = naive.log_density_1d(fwd_s, f[ups.forward],
                                           np.ones(ups.forward.sum(), bool), UPS.DEFAULT_K1D)
    lp[~ups.forward] = naive.log_density_1d(rev_s, f[~ups.forward],
                                            np.ones((~ups.forward).sum(), bool), UPS.DEFAULT_K1D)
    np.testing.assert_allclose(ups.log_upsilon, 0.5 * lp.sum(axis=1), atol=1e-11)
    auto = UPS.mean_log_upsilon(f, th, fwd_s, rev_s, contacts_in_samples="auto")
    assert auto.mean == pytest.approx(ups.mean, abs=1e-13)
    # axis="y" uses n_y > 0
    np.testing.assert_array_equal(UPS.mean_log_upsilon(f, th, f.ravel(), f.ravel(), axis="y",
                                                       contacts_in_samples="auto").forward,
                                  np.sin(th) > 0)
    with pytest.raises(InputError, match="forward_sample"):
        UPS.mean_log_upsilon(f, th, rng.exponential(size=100), rev_s)


# ------------------------------------------------------------------------------------------------
# H
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("lam", [8.0, 3.7, 1e-3])
def test_h_invariant_under_uniform_force_scaling(lam):
    """Exact identity (paper Eq. Hdef): scaling every force by λ scales both loads, so the 6-D
    density picks up 1/λ² (E log ρ −2 log λ), while each of the four √P(f) picks up λ^{-1/2}
    (E log Υ± −4·½ log λ).  The estimators keep it to rounding: the loads and log forces are
    standardised, and 1-D neighbour distances in log f do not change."""
    rng = np.random.default_rng(23)
    f, th, fwd_s, rev_s = _layer(rng, 3000)
    h1 = HS.sample_h(f, th, forward_sample=fwd_s, reverse_sample=rev_s)
    h2 = HS.sample_h(lam * f, th, forward_sample=lam * fwd_s, reverse_sample=lam * rev_s)
    assert h2.H == pytest.approx(h1.H, abs=1e-9)
    assert h2.e_log_rho - h1.e_log_rho == pytest.approx(-2 * math.log(lam), abs=1e-9)
    assert h2.e_log_upsilon - h1.e_log_upsilon == pytest.approx(-2 * math.log(lam), abs=1e-9)
    # the same with the grains' own hemispheres as the samples ("z4")
    z1, z2 = HS.sample_h(f, th), HS.sample_h(lam * f, th)
    assert z2.H == pytest.approx(z1.H, abs=1e-9)
    # a non-uniform change (only the forward contacts, n_x > 0, rescaled) does change H; it
    # unbalances the grains, so their loads, not their cone coordinates, are the coordinates
    z1 = HS.sample_h(f, th, coords="loads")
    z3 = HS.sample_h(np.where(np.cos(th) > 0, lam * f, f), th, coords="loads")
    assert abs(z3.H - z1.H) > 0.1


def test_h_against_independent_truth(cone_truth):
    """H of a synthetic layer against a truth computed another way: E log ρ exactly from the
    construction (cone_truth), E log Υ± from the true P(f) estimated by a fine histogram of
    log f over 1e6 independent grains (by rotation symmetry P′ = P here)."""
    rng = np.random.default_rng(24)
    f_big, _ = cone_grains(rng, 1_000_000)
    u = np.log(f_big.ravel())
    edges = np.linspace(u.min(), u.max(), 801)          # Δu ≈ 0.02: bin bias ~1e-4 in E log p
    counts, _ = np.histogram(u, edges)
    centres = 0.5 * (edges[1:] + edges[:-1])
    logp_u = np.log(np.maximum(counts, 1) / (u.size * np.diff(edges)))
    f, th, fwd_s, rev_s = _layer(rng, 20000, extra=0)
    est = HS.sample_h(f, th, forward_sample=fwd_s, reverse_sample=rev_s, gap_min=GAP_MIN)
    lf = np.log(f)
    true_ups = float(np.mean(0.5 * np.sum(np.interp(lf, centres, logp_u) - lf, axis=1)))
    # Υ part: 1-D k-NN bias <= 0.004 per contact, 2 contacts' worth -> 0.03
    assert est.e_log_upsilon == pytest.approx(true_ups, abs=0.03)
    # ρ part: the cone calibration window at n = 2e4
    assert -0.15 < -est.e_log_rho - cone_truth < 0.07
    assert est.H == pytest.approx(-cone_truth - true_ups, abs=0.15 + 0.03)


def test_sample_h_validation():
    rng = np.random.default_rng(25)
    f, th, fwd_s, rev_s = _layer(rng, 600)
    with pytest.raises(InputError, match="axis"):
        HS.sample_h(f, th, forward_sample=fwd_s, reverse_sample=rev_s, axis="z")
    with pytest.raises(InputError, match="give both forward_sample and reverse_sample"):
        HS.sample_h(f, th, forward_sample=fwd_s)


# ------------------------------------------------------------------------------------------------
# jackknife
# ------------------------------------------------------------------------------------------------

@settings(max_examples=50, deadline=None)
@given(st.lists(st.lists(st.floats(-100, 100), min_size=3, max_size=3), min_size=2, max_size=12))
def test_jackknife_of_the_mean_is_the_standard_error(rows):
    """For equal group sizes the delete-one-group jackknife of the mean reproduces the textbook
    standard error of the group means exactly."""
    data = np.array(rows)
    groups = np.repeat(np.arange(len(rows)), 3)
    x = data.ravel()

    def stat(drop):
        return x[groups != drop].mean() if drop is not None else x.mean()

    jk = RS.jackknife(stat, groups)
    gm = data.mean(axis=1)
    se = gm.std(ddof=1) / math.sqrt(len(gm))
    assert jk.se == pytest.approx(se, rel=1e-9, abs=1e-9)
    assert jk.bias_corrected == pytest.approx(x.mean(), rel=1e-9, abs=1e-9)   # mean: unbiased


def test_sample_h_jackknife_over_packings():
    rng = np.random.default_rng(26)
    parts = [_layer(rng, 1500, extra=300) for _ in range(4)]
    f = np.concatenate([p[0] for p in parts])
    th = np.concatenate([p[1] for p in parts])
    groups = np.repeat(np.arange(4), 1500)
    fwd = np.concatenate([p[2] for p in parts])
    rev = np.concatenate([p[3] for p in parts])
    fg = np.concatenate([np.full(p[2].size, i) for i, p in enumerate(parts)])
    rg = np.concatenate([np.full(p[3].size, i) for i, p in enumerate(parts)])
    kw = dict(forward_sample=fwd, reverse_sample=rev)
    s = HS.sample_h(f, th, groups=groups, forward_groups=fg, reverse_groups=rg, **kw)
    assert s.H == HS.sample_h(f, th, **kw).H
    assert s.replicates.shape == (4, 2)
    # the delete-one-packing error: finite, and small against H's spread between estimators
    assert 0 < RS.jackknife_se(s.H_replicates) < 0.5
    with pytest.raises(InputError, match="at least 2"):
        RS.jackknife(lambda d: 0.0, [1])


# ------------------------------------------------------------------------------------------------
# delete-one-group replicates from shared searches (exact: compared with ==, not a tolerance)
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("extra", [0, 1, 4])
def test_kl_replicates_equal_fresh_queries(extra):
    """Every replicate equals kl_entropy on the replicate's points bit for bit: the distances come
    from the same tree arithmetic, and the means run over the same values in the same order.
    extra = 0 forces many fresh queries (any neighbour in the dropped group), extra = 4 few."""
    rng = np.random.default_rng(40)
    n = 1200
    x = rng.standard_normal((n, 6))
    x[:, 5] = rng.uniform(0, 3.0, n)
    per = np.array([0, 0, 0, 0, 0, 3.0])
    groups = rng.integers(0, 7, n) * 10 + 3          # labels need not be 0..G-1
    r = REP.kl_entropy_replicates(x, groups, periods=per, extra=extra)
    full = KL.kl_entropy(x, periods=per)
    assert r.full == full
    assert r.labels.tolist() == sorted(set(groups.tolist()))
    for i, g in enumerate(r.labels):
        fresh = KL.kl_entropy(x[groups != g], periods=per)
        assert r.h[i] == fresh.h and r.mean_log_eps[i] == fresh.mean_log_eps
        assert r.n[i] == fresh.n
    if extra == 0:
        assert r.n_fallback > 100        # ~ (1 − (6/7)^... ) of the points: the fallback ran
    assert r.k_list == KL.DEFAULT_K + extra


def test_kl_replicates_validation():
    x = np.random.default_rng(41).standard_normal((50, 3))
    with pytest.raises(InputError, match="groups must have shape"):
        REP.kl_entropy_replicates(x, np.zeros(49))
    with pytest.raises(InputError, match="distinct"):
        REP.kl_entropy_replicates(np.vstack([x, x[:1]]), np.arange(51) % 2)
    with pytest.raises(InputError, match="replicate without group"):
        REP.kl_entropy_replicates(x, np.r_[np.zeros(47, int), [1, 1, 1]], k=4)


def test_upsilon_replicates_equal_fresh_estimates():
    """Each replicate of mean_log_upsilon_replicates equals mean_log_upsilon on the reduced grains
    and samples bit for bit (the drop-aware walk visits the same neighbours in the same order);
    the samples carry extra forces that are not grain contacts, and equal forces in two
    groups (the self-exclusion must skip an equal value of the kept group)."""
    rng = np.random.default_rng(42)
    f, th, fwd, rev = _layer(rng, 900, extra=400)
    groups = rng.integers(0, 5, 900)
    comp = np.cos(th) > 0
    gg = np.broadcast_to(groups[:, None], f.shape)
    nf = fwd.size - int(comp.sum())
    nr = rev.size - int((~comp).sum())
    fg = np.concatenate([gg[comp], rng.integers(0, 5, nf)])
    rg = np.concatenate([gg[~comp], rng.integers(0, 5, nr)])
    # a tie across groups: the first forward contact's force also appears in another group
    tie_group = (groups[np.flatnonzero(comp.any(axis=1))[0]] + 1) % 5
    fwd = np.concatenate([fwd, [fwd[0]]])
    fg = np.concatenate([fg, [tie_group]])
    r = REP.mean_log_upsilon_replicates(f, th, groups, fwd, fg, rev, rg)
    assert r.mean == UPS.mean_log_upsilon(f, th, fwd, rev).mean
    for i, g in enumerate(r.labels):
        keep = groups != g
        fresh = UPS.mean_log_upsilon(f[keep], th[keep], fwd[fg != g], rev[rg != g]).mean
        assert r.replicates[i] == fresh
    with pytest.raises(InputError, match="forward_groups must have shape"):
        REP.mean_log_upsilon_replicates(f, th, groups, fwd, fg[:-1], rev, rg)


# ------------------------------------------------------------------------------------------------
# slow: the large-n end of the bias table
# ------------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_calibration_at_1e5(cone_truth):
    rng = np.random.default_rng(27)
    n = 100_000
    # measured bias −0.045; sd 0.0017 from 8 samples, taken as 0.0024 (the 1e4 sd / √10 / 2)
    assert -0.057 < KL.kl_entropy(rng.standard_normal((n, 6))).h - H_GAUSS6 < -0.033
    _, t1, gaps = random_angles(rng, n)
    h = GS.state_entropy(rng.exponential(size=n), rng.exponential(size=n), t1, gaps,
                          coords="loads", gap_min=GAP_MIN).h
    assert -0.064 < h - H_DESIGN < -0.004      # −0.034 ± 5 x 0.006
    f, th = cone_grains(rng, n)
    assert -0.056 < GS.grain_entropy(f, th, gap_min=GAP_MIN).h - cone_truth < -0.006   # ±5 x 0.005
