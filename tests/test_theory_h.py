"""Tests of entropy.theory_h: H of the recursion's ρ(g) by the per-layer estimator at the layer's
sample size, and the cancellation of the estimator's bias in H_packing − H_theory.

The known density throughout is the stable cone density of tests/test_stats_h.py: the first contact
angle uniform, the gaps flat on the simplex with gaps >= π/3, the cone coordinates a, b of the
forces independent with a known law (Exp(1) or Gamma(2)).  Its entropy is
h = h(a) + h(b) + h_θ + E[log |det K(θ)|], so the entropy change from Exp(1) to Gamma(2) loads is
exactly 2 (h_Γ(2) − h_Exp(1)) = 2 (2 − (1 − γ_E) − 1) = 1.1544 nats, the angle part (and its Monte
Carlo error) cancelling exactly.

Every estimate uses ``gap_min = 0.8166`` rad, the packings' default (0.95 × the smallest steric gap
of the 1:1.4 mixture), which lies below these densities' hard edge at π/3: there the estimator's
bias is large at n = 250 (+0.29 nats in h, sd 0.13 of one estimate; benchmarks/knn_bias.py),
the situation the comparison at equal n exists for.
"""

from __future__ import annotations

import dataclasses
import math
import types

import numpy as np
import pytest

import entropy
import stats
import entropy.theory_h as HT
from packing.validation import InputError
from stats import grains as G
from tests import naive

TWO_PI = 2 * math.pi
GAP_EDGE = math.pi / 3
GAP_MIN = 0.8166
EULER = 0.5772156649015329
H_EXP = 1.0                       # differential entropy of Exp(1)
H_GAMMA2 = 2.0 - (1.0 - EULER)    # of Gamma(2, 1): k + log Γ(k) + (1 − k) ψ(k), k = 2


def iso_angles(rng, n):
    """Labelled ccw angle sets: θ₁ uniform, gaps θ_min + (2π − 4θ_min) Dirichlet(1,1,1,1)."""
    return naive.iso_angles(rng, n, GAP_EDGE)


def cone_sample(rng, n, law):
    th = iso_angles(rng, n)
    assert law in ("exp", "gamma2")
    draw = rng.exponential if law == "exp" else (lambda size: rng.gamma(2.0, size=size))
    return G.cone_basis(th).forces(draw(size=n), draw(size=n)), th


def e_log_rho(forces, theta, seed):
    """E[log ρ] by the per-layer estimator (stats.sample_h, as stats.layer_entropy applies it)."""
    return stats.sample_h(forces, theta, gap_min=GAP_MIN, seed=seed).e_log_rho


@pytest.fixture(scope="module")
def angle_part():
    """h_θ + E[log |det K|] of the isotropic angle sets (MC over 4e5 sets, se 0.0015 nats)."""
    th = iso_angles(np.random.default_rng(2000), 400_000)
    h_theta = math.log(TWO_PI) + 3 * math.log(TWO_PI - 4 * GAP_EDGE) - math.log(6)
    return h_theta + float(np.mean(np.log(np.abs(G.cone_basis(th).det))))


def test_bias_cancels_in_the_difference_at_n_250(angle_part):
    """At n = 250 each estimate of E[log ρ] is biased by many of its errors, while the mean
    difference of two same-size estimates is within its error of the exact difference; a
    difference taken at unequal sizes (250 against 1000) is not.

    60 replicates per density: se of a mean 0.016, of the mean difference 0.022.  The single
    biases (benchmarks/knn_bias.py, 200 samples: −0.287 ± 0.009 and −0.260 ± 0.008 nats in
    E[log ρ]) are then ~17 se; the test asks for > 5 se.  The difference is asked to be within
    3 se (0.066) of the exact −1.1544 nats; the benchmark's residual at n = 250 is
    +0.027 ± 0.012 (1.2 se here), a tenth of the single bias.  Comparing the Gamma(2) sample at
    n = 1000 with the Exp(1) one at 250 leaves the bias change 0.29 − 0.19 = 0.10 nats in the
    difference (> 3 se): that must fail the same criterion, so the criterion can fail.
    """
    R, n = 60, 250
    est = {}
    for law, seed, size in (("exp", 31, n), ("gamma2", 32, n), ("gamma2_1000", 33, 1000)):
        rng = np.random.default_rng(seed)
        est[law] = np.array([e_log_rho(*cone_sample(rng, size, law[:6]), seed=r)
                             for r in range(R)])
    truth = {"exp": -(2 * H_EXP + angle_part), "gamma2": -(2 * H_GAMMA2 + angle_part)}
    for law, exact_e in truth.items():
        bias = est[law].mean() - exact_e
        se = est[law].std(ddof=1) / math.sqrt(R)
        assert abs(bias) > 5 * se, (law, bias, se)
    exact = truth["gamma2"] - truth["exp"]
    assert exact == pytest.approx(-2 * (H_GAMMA2 - H_EXP), abs=1e-12)
    for other, should_pass in (("gamma2", True), ("gamma2_1000", False)):
        d = est[other] - est["exp"]
        se_d = d.std(ddof=1) / math.sqrt(R)
        assert (abs(d.mean() - exact) < 3 * se_d) == should_pass, (other, d.mean(), exact, se_d)


def weighted_cone_pool(rng, n_sets, loads_per_set):
    """A recursion-like pool of the Exp(1) cone density: per angle set, ``loads_per_set`` loads
    from the recursion's proposal a, b ~ Exp(rate 1/2), importance weight
    e^{−a−b} / (¼ e^{−(a+b)/2}) -- consecutive rows of one set share their four angles."""
    th = np.repeat(iso_angles(rng, n_sets), loads_per_set, axis=0)
    m = th.shape[0]
    a = rng.exponential(2.0, m)
    b = rng.exponential(2.0, m)
    f = G.cone_basis(th).forces(a, b)
    w = 4.0 * np.exp(-0.5 * (a + b))
    wx = 0.5 * np.sum(f * np.abs(np.cos(th)), axis=1)
    wy = 0.5 * np.sum(f * np.abs(np.sin(th)), axis=1)
    g = np.column_stack([wx, wy, th])
    return types.SimpleNamespace(g=g, forces=f, weights=w, h=math.nan, h_err=math.nan,
                                 fabric_weight="sampled", beta=(0.0, 0.0))


def test_draws_from_a_weighted_pool_are_samples_of_the_target(angle_part):
    """theory_entropy on an importance-weighted pool (8 loads per angle set) gives the same
    E[log ρ] as independent samples of the target density, at the same n and estimator.

    If the draws took two loads of one set (same four angles), or ignored the weights (the
    proposal has entropy 2 (1 + log 2) = 3.39 nats in the loads, 1.39 more than the target), the
    estimates would move by O(0.1–1) nats; the test allows 3 combined se (about 0.05)."""
    pool = weighted_cone_pool(np.random.default_rng(41), 40_000, 8)
    te = entropy.theory_entropy(pool, 250, replicates=30, seed=5, gap_min=GAP_MIN)
    assert te.n == 250 and te.replicates == 30 and te.estimates.shape == (30,)
    assert te.draws >= 250 * 30
    assert 0.1 < te.acceptance < 1 and te.pool_sets == 40_000 and te.pool_samples == 320_000
    assert te.skipped_rows == 0                      # continuous fabric: no row repeats
    rng = np.random.default_rng(42)
    direct = np.array([e_log_rho(*cone_sample(rng, 250, "exp"), seed=r) for r in range(30)])
    se = math.sqrt(te.e_log_rho.var(ddof=1) / 30 + direct.var(ddof=1) / 30)
    assert abs(te.e_log_rho.mean() - direct.mean()) < 3 * se, (te.e_log_rho.mean(),
                                                                direct.mean(), se)
    # the bias relative to the exact value is that of direct sampling (not zero)
    assert te.e_log_rho.mean() - (-(2 * H_EXP + angle_part)) < -5 * se
    # the error fields are what they say
    assert te.h == pytest.approx(te.estimates.mean(), abs=1e-12)
    assert te.h_single_sd == pytest.approx(te.estimates.std(ddof=1), abs=1e-12)
    assert te.h_err == pytest.approx(te.h_single_sd / math.sqrt(30), abs=1e-12)
    # determinism
    again = entropy.theory_entropy(pool, 250, replicates=30, seed=5, gap_min=GAP_MIN)
    assert np.array_equal(again.estimates, te.estimates)


def test_rows_of_a_packing_fabric_never_repeat():
    """A fabric of few rows (as when the recursion resamples a packing's grains): every sample
    holds distinct rows, and with rows="disjoint" no row is in two samples; draws of a taken row
    are discarded and counted."""
    rng = np.random.default_rng(51)
    rows = iso_angles(rng, 400)
    pick = rng.integers(0, 400, 6000)
    shift = rng.integers(0, 4, 6000)                 # random cyclic relabelling, as the kernel
    th = np.take_along_axis(rows[pick], (np.arange(4)[None, :] + shift[:, None]) % 4, axis=1)
    th = np.repeat(th, 2, axis=0)                   # two loads per set
    f = G.cone_basis(th).forces(rng.exponential(size=12000), rng.exponential(size=12000))
    g = np.column_stack([np.ones(12000), np.ones(12000), th])
    pool = types.SimpleNamespace(g=g, forces=f, weights=np.ones(12000), fabric_weight="matched")
    draws = HT._draw([HT._pool_arrays(pool)], np.random.default_rng(1))
    samples, discarded = HT._split(draws, 100, 12)              # default: "per_sample"
    assert len(samples) == 12 and discarded > 0
    for s in samples:
        assert np.unique(draws.row[s]).size == 100
    assert np.unique(draws.row).size <= 400
    assert np.unique(draws.row[np.concatenate(samples)]).size < 1200     # rows shared
    # "disjoint": no row in two samples, so at most 400 / 100 samples
    samples, _ = HT._split(draws, 100, 12, "disjoint")
    assert len(samples) == 4
    assert np.unique(draws.row[np.concatenate(samples)]).size == 400
    # consecutive sets that repeat a row with the same labelling are still two sets (the pool's
    # weight per set is 2 here; one merged run of 4 loads would halve every acceptance)
    assert draws.n_sets == 6000 and draws.acceptance == 1.0
    starts = HT._set_starts(th, None)
    assert int(starts.sum()) == 6000 and np.all(starts[::2])


@pytest.fixture(scope="module")
def iso_solution():
    """A small isotropic "sampled" solution whose pool keeps every sample (50 000 sets)."""
    return entropy.solve_recursion(samples=400_000, keep=400_000, seed=3, max_iter=25)


def test_theory_entropy_on_a_recursion_solution(iso_solution):
    """On the isotropic solution: E[log Υ±] of the samples agrees with the exact value from the
    solution's own P(f) (an independent route: the histogram, not k-NN) within the 1-D
    estimator's bias; H is below the closed-form H by the estimator's bias, which shrinks with n."""
    r = iso_solution
    assert math.isfinite(r.h)
    t250 = entropy.theory_entropy(r, 250, replicates=20, seed=1)
    t2000 = entropy.theory_entropy(r, 2000, replicates=4, seed=2)
    # exact E[log Υ] = E_ρ[½ Σ log P(f_i)] over the pool, P the solution's histogram
    hw = r.edges[1] - r.edges[0]
    k = np.minimum((r.forces / hw).astype(int), r.p.size - 1)
    lp = np.log(np.maximum(r.p[k], 1e-300))
    exact_u = float(np.sum(r.weights * 0.5 * lp.sum(axis=1)) / r.weights.sum())
    # 1-D k-NN bias at ~500 forces per hemisphere, k1d = 10: measured |bias| <= 0.02 nats
    se_u = t250.e_log_upsilon.std(ddof=1) / math.sqrt(20)
    assert abs(t250.e_log_upsilon.mean() - exact_u) < 0.02 + 3 * se_u
    # the 6-D estimator's bias: negative, resolved, smaller at larger n
    assert t250.bias < -5 * t250.bias_err
    assert t2000.bias < 0
    assert t2000.bias - t250.bias > 3 * math.hypot(t250.bias_err, t2000.bias_err)
    assert t250.h_closed_form == r.h and t250.fabric_weight == "sampled"


def test_h_difference_arithmetic():
    """err = sqrt(err_packing² + h_single_sd² / replicates); a LayerEntropy is pooled by its
    jackknife (tests/test_layers.py checks LayerEntropy.pooled)."""
    fake = HT.TheoryEntropy(-1.5, 0.1 / 5, 0.1, 25, 25, np.zeros(25), np.zeros(25), np.zeros(25),
                            math.nan, math.nan, math.nan, math.nan, 0, 0, 0.0, 0.0, 0.0, 0, 0,
                            "", (), {})
    d = entropy.h_difference((-1.0, 0.03, 100), fake)
    assert d.diff == pytest.approx(0.5, abs=1e-12)
    assert d.err == pytest.approx(math.sqrt(0.03 ** 2 + 0.1 ** 2 / 25), abs=1e-12)
    assert d.z == pytest.approx(d.diff / d.err) and d.n_theory == 25 and d.n_packing == 100
    layered = types.SimpleNamespace(pooled=lambda layers=None: (-2.0, 0.04, 150.0))
    assert entropy.h_difference(layered, fake).diff == pytest.approx(-0.5, abs=1e-12)
    # a LayerEntropy-like side whose estimator differs from the theory's is refused
    te = dataclasses.replace(fake, settings=dict(gap_min=0.8166, k=4))
    same = types.SimpleNamespace(pooled=layered.pooled, upsilon_population="all",
                                 estimator_options=lambda: dict(gap_min=0.8166, k=4))
    assert entropy.h_difference(same, te).notes        # Υ from every cut grain: flagged
    other = types.SimpleNamespace(pooled=layered.pooled,
                                  estimator_options=lambda: dict(gap_min=0.9, k=4))
    with pytest.raises(InputError, match="different estimators: gap_min"):
        entropy.h_difference(other, te)


def test_theory_entropy_validation():
    pool = weighted_cone_pool(np.random.default_rng(61), 500, 2)
    with pytest.raises(InputError, match="independent draws"):
        entropy.theory_entropy(pool, 250, replicates=20)
    with pytest.raises(InputError, match="unknown estimator option"):
        entropy.theory_entropy(pool, 50, replicates=2, kk=3)
    with pytest.raises(InputError, match="n must be"):
        entropy.theory_entropy(pool, 10)
    with pytest.raises(InputError, match="rows must be"):
        entropy.theory_entropy(pool, 50, replicates=2, rows="any")
    with pytest.raises(InputError, match="RecursionResult"):
        entropy.theory_entropy(object(), 50)
    with pytest.raises(InputError, match="TheoryEntropy"):
        entropy.h_difference((0.0, 0.1, 10), object())


def test_knn_bias_benchmark_figure(tmp_path):
    """benchmarks/knn_bias.py draws its figure from rows of the structure it builds."""
    from benchmarks import knn_bias

    cal = [["cone Exp(1)", "0.8166", n, 50, 2.6, b, 0.01, 0.1]
           for n, b in ((100, 0.39), (250, 0.29), (1000, 0.19))]
    cal += [["normal 6-D", "-", n, 50, 8.5, b, 0.01, 0.1] for n, b in ((100, 0.05), (250, -0.03))]
    rec = [[n, 40, -1.40, -1.40 + b, b, 0.01, 0.05, 30000] for n, b in ((100, -0.5), (250, -0.4))]
    diffs = [["z4", "isotropic, sampled", -0.12, 0.04, -3.0, -1.40],
             ["z4", "own fabric", -0.02, 0.04, -0.5, math.nan]]
    path = tmp_path / "bench_knn_bias.png"
    assert knn_bias.figure(str(path), cal, rec, diffs) == str(path)
    assert path.stat().st_size > 1000
    assert knn_bias.figure("", cal, rec) is None


def test_sample_h_is_the_layer_estimator_on_its_own_contacts():
    """stats.sample_h with the Z = 4 population equals the array-level composition (relabelling,
    grain coordinates + KL, mean_log_upsilon on the grains' own hemisphere contacts), and its
    shared-search replicates equal fresh estimates on the reduced grains (1-D term exactly)."""
    from stats.h import grainspace as GS

    rng = np.random.default_rng(71)
    f, th = cone_sample(rng, 300, "exp")
    s = stats.sample_h(f, th, gap_min=GAP_MIN, seed=4)
    lab = stats.labelled_first_contact(stats.grain_states(f, th), seed=4)
    gc = stats.h.grain_coordinates(lab.forces, lab.theta, gap_min=GAP_MIN, labelled=True)
    kl, mlj = GS._whitened_entropy(gc.y[:, :5], gc.y[:, 5], gc.log_jacobian, k=4,
                                    norm="euclidean", whiten=True, workers=1)
    fwd = np.cos(lab.theta) > 0
    ups = stats.h.mean_log_upsilon(lab.forces, lab.theta, lab.forces[fwd], lab.forces[~fwd])
    assert s.e_log_rho == -(kl.h - mlj) and s.e_log_upsilon == ups.mean
    assert s.H == s.e_log_rho - s.e_log_upsilon and s.upsilon_population == "z4"
    assert s.n_forward + s.n_reverse == 4 * 300 and s.replicates is None
    fs, rs, mask = stats.h.z4_hemisphere_samples(lab.forces, lab.theta)
    assert np.array_equal(mask, fwd) and fs.size == s.n_forward and rs.size == s.n_reverse
    groups = np.arange(300) % 3
    g = stats.sample_h(f, th, gap_min=GAP_MIN, seed=4, groups=groups)
    assert g.H == s.H and g.replicates.shape == (3, 2)
    for d in range(3):
        keep = groups != d
        ref = stats.h.mean_log_upsilon(lab.forces[keep], lab.theta[keep],
                                       lab.forces[keep][fwd[keep]],
                                       lab.forces[keep][~fwd[keep]]).mean
        assert g.replicates[d, 1] == pytest.approx(ref, abs=1e-12)
    with pytest.raises(InputError, match="both forward_sample and reverse_sample"):
        stats.sample_h(f, th, forward_sample=fs)
    with pytest.raises(InputError, match="groups must be"):
        stats.sample_h(f, th, groups=np.arange(5))
    with pytest.raises(InputError, match="forward_groups and reverse_groups"):
        stats.sample_h(f, th, forward_sample=fs, reverse_sample=rs, groups=groups)
