"""Tests of the closure's first-order test (entropy.closure): the PIT of grain loads under the
theory's ρ(w | θ) and its grouped uniformity test.

Known answers: the quadrature against a plain-numpy fine grid (tests/naive.py) on a noisy
histogram P and against a Monte Carlo of the density in the cone coordinates themselves; grain
states drawn by the recursion's own sampler from ρ(w | θ) give uniform, independent PITs and a
false-alarm rate at the level; correlated PITs grouped in units are calibrated by the design
effect where the i.i.d. statistic is not; broadened loads, a scaled force sum and another P are
rejected.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as st

import entropy
from entropy.closure import (
    LayerClosure, closure_test_layers,
    ClosureTest,
    ClosureVerdict,
    closure_test,
    closure_test_groups,
    load_pit,
    packings_p,
    pit_uniformity,
)
from entropy.recursion._kernels_cone import cone_rays
from entropy.recursion._pmodel import _model_from_hist
from entropy.theory_h import _draw, _pool_arrays
from packing.validation import InputError
from tests import naive

BINS = 150                                   # coarse bins keep the PITs cheap
EDGES = np.linspace(0.0, 15.0, BINS + 1)
CENTRES = 0.5 * (EDGES[1:] + EDGES[:-1])


def _shape(f, m=1.0):
    """A P(f) with P(0) > 0 and an exponential tail, stretched by 1/m."""
    return (0.4 + m * f) * np.exp(-1.4 * m * f)


def _model_fn(p, err, centres):
    """log P of the recursion's model of p, as a function (the closure's smoothing)."""
    model = _model_from_hist(p, err, centres)

    def logp(f):
        return np.where(f <= centres[-1], np.interp(f, centres, model.logp),
                        model.tail_a + model.tail_s * f)

    return model, logp


def _cone_forces(theta, t, s):
    """The forces t (s r1 + (1 - s) r2) of one ccw angle set (the kernel's unit-sum rays)."""
    d = np.mod(np.diff(np.append(theta, theta[0] + 2 * math.pi)), 2 * math.pi)
    r1, r2 = np.empty(4), np.empty(4)
    assert cone_rays(d[0], d[1], d[2], d[3], r1, r2) == 0
    return t * (s * r1 + (1 - s) * r2)


@pytest.fixture(scope="module")
def sampled():
    """Grain states drawn by the recursion's sampler from ρ(w | θ) with Υ from a fixed P.

    One Monte Carlo step (isotropic fabric, matched weighting) from a P stretched so that the
    step's forces have mean 1 in the units of P (the scale a packing's forces are divided
    by); one load per angle set, accepted with probability W_set / max W_set and picked with
    probability w / W_set (entropy.theory_h's draws): exact, independent draws of ρ(w | θ)
    given each θ.  Returns (p, forces, theta, shell), ``shell`` a RecursionResult that only
    supplies the bins and β = 0.
    """
    m = entropy.recursion_step(_shape(CENTRES), fabric="isotropic", fabric_weight="matched",
                               samples=200_000, keep=0, seed=1).mean
    p = _shape(CENTRES, m)
    step = entropy.recursion_step(p, fabric="isotropic", fabric_weight="matched",
                                  samples=96_000, keep=96_000, seed=2)
    assert abs(step.mean - 1.0) < 0.02
    draws = _draw([_pool_arrays(step)], np.random.default_rng(3))
    shell = entropy.solve_recursion(samples=20_000, max_iter=2, bins=BINS, keep=0, ramp=False)
    return p, draws.forces, draws.theta, shell


@pytest.fixture(scope="module")
def sampled_pit(sampled):
    p, f, th, _ = sampled
    return load_pit(f, th, EDGES, p)


# --------------------------------------------------------------------------------------------
# the quadrature
# --------------------------------------------------------------------------------------------

def _noisy_p(rng, n=12_000, edges=np.linspace(0.0, 15.0, 601)):
    """A packing-like histogram: n gamma forces on the recursion's 600 bins, Poisson errors."""
    h = edges[1] - edges[0]
    c, _ = np.histogram(rng.gamma(2.2, 1 / 2.2, n), bins=edges)
    return edges, c / (n * h), np.sqrt(c) / (n * h)


def _grains(rng, k):
    th = naive.iso_angles(rng, k)
    t = rng.gamma(4.0, 1.0, k)
    s = rng.random(k)
    return th, np.array([_cone_forces(th[i], t[i], s[i]) for i in range(k)]), t, s


@pytest.mark.parametrize("beta", [(0.0, 0.0), (0.4, -0.2)])
def test_quadrature_matches_a_fine_grid(beta):
    """Both CDFs against Simpson's rule on 2001 x 401 (and 8001 x 401 beyond T_obs) nodes of
    the same piecewise-linear log P, on the noisiest P a user meets (1.2e4 forces on 600 bins:
    the exponent has a kink at every bin centre each force crosses, and P(0) = 0).  Measured:
    |Δu| <= 7e-6 against 1e-4 required, about the reference's own error (it is within 4e-6 of
    grids three times finer; u_s is exact on the model)."""
    rng = np.random.default_rng(7)
    edges, p, err = _noisy_p(rng)
    model, logp = _model_fn(p, err, 0.5 * (edges[1:] + edges[:-1]))
    th, f, t, s = _grains(rng, 2)
    pit = load_pit(f, th, edges, p, p_err=err, beta=beta)
    np.testing.assert_allclose(pit.t, t, rtol=1e-9)
    np.testing.assert_allclose(pit.s, s, atol=1e-9)
    mu = -0.5 * model.tail_s - 0.5 * (abs(beta[0]) + abs(beta[1]))   # |u_x|, |u_y| <= 1/2
    for k in range(2):
        u_t, u_s, t_ref, s_ref = naive.load_pit(th[k], f[k], logp, mu, beta=beta)
        assert abs(pit.u_t[k] - u_t) <= 1e-4 and abs(pit.u_s[k] - u_s) <= 1e-4, (
            k, pit.u_t[k] - u_t, pit.u_s[k] - u_s)
        assert abs(t_ref - pit.t[k]) < 1e-9 and abs(s_ref - pit.s[k]) < 1e-9


@pytest.mark.slow
def test_quadrature_matches_a_fine_grid_on_many_grains():
    """Twenty grains, three P's (2e3, 1.2e4 and 1e6 forces on 600 bins), one with β: the
    largest difference is within 1e-4 (measured: 1.1e-5)."""
    rng = np.random.default_rng(11)
    worst = 0.0
    for n, beta in ((2000, (0.0, 0.0)), (12_000, (0.3, 0.3)), (1_000_000, (0.0, 0.0))):
        edges, p, err = _noisy_p(rng, n)
        model, logp = _model_fn(p, err, 0.5 * (edges[1:] + edges[:-1]))
        th, f, _, _ = _grains(rng, 20)
        pit = load_pit(f, th, edges, p, p_err=err, beta=beta)
        mu = -0.5 * model.tail_s - 0.5 * (abs(beta[0]) + abs(beta[1]))
        for k in range(20):
            u_t, u_s, _, _ = naive.load_pit(th[k], f[k], logp, mu, beta=beta)
            worst = max(worst, abs(pit.u_t[k] - u_t), abs(pit.u_s[k] - u_s))
    assert worst <= 1e-4, worst


def test_cdfs_match_a_monte_carlo_of_the_density():
    """The density itself, not only its quadrature: the force-sum CDF against a Monte Carlo in
    the cone coordinates (a, b) with the flat measure taken literally (so the Jacobian T of
    (T, s) is not written into the reference), and the split's CDF at fixed T against a Monte
    Carlo along the line; 10⁶ samples each, every difference within 5 standard errors."""
    rng = np.random.default_rng(5)
    beta = (0.3, 0.1)
    th = naive.iso_angles(rng, 1)[0]
    p = _shape(CENTRES)
    _, logp = _model_fn(p, np.zeros_like(p), CENTRES)
    ts = np.array([0.5, 1.5, 3.0, 5.0, 8.0])
    f = np.array([_cone_forces(th, t, 0.4) for t in ts])
    got = load_pit(f, np.tile(th, (ts.size, 1)), EDGES, p, beta=beta).u_t
    ref, err = naive.load_cdf_mc(th, logp, ts, beta=beta, seed=1)
    assert np.all(np.abs(got - ref) < 5 * err + 1e-4), (got - ref, err)
    ss = np.array([0.05, 0.3, 0.6, 0.95])
    f = np.array([_cone_forces(th, 3.0, s) for s in ss])
    got = load_pit(f, np.tile(th, (ss.size, 1)), EDGES, p, beta=beta).u_s
    ref, err = naive.split_cdf_mc(th, logp, 3.0, ss, beta=beta, seed=2)
    assert np.all(np.abs(got - ref) < 5 * err + 1e-4), (got - ref, err)


def test_pit_does_not_depend_on_the_first_contact_but_the_split_flips():
    """A cyclic relabelling by one contact swaps the two rays: u_T stays, u_s becomes 1 − u_s
    (both uniform under the theory; s is the share on the ray that leaves out the first or
    third contact)."""
    rng = np.random.default_rng(2)
    th, f, _, _ = _grains(rng, 4)
    p = _shape(CENTRES)
    a = load_pit(f, th, EDGES, p)
    b = load_pit(np.roll(f, -1, axis=1), np.roll(th, -1, axis=1), EDGES, p)
    np.testing.assert_allclose(b.u_t, a.u_t, atol=1e-9)
    np.testing.assert_allclose(b.u_s, 1.0 - a.u_s, atol=1e-9)


# --------------------------------------------------------------------------------------------
# calibration: draws from the recursion's own sampler
# --------------------------------------------------------------------------------------------

def test_draws_from_the_theory_give_uniform_independent_pits(sampled, sampled_pit):
    """About 9000 exact draws: u_T and u_s uniform (KS) and uncorrelated, outer-decile shares
    1 within their errors (the draws are independent, so i.i.d. errors apply here).  Measured:
    9159 draws, KS p 0.48 and 0.46, outer shares 0.964 and 1.012 (sd 0.047), correlation
    0.005."""
    pit = sampled_pit
    assert pit.ok.all() and pit.n_unsettled == 0
    n = pit.u_t.size
    assert n > 6000
    for u in (pit.u_t, pit.u_s):
        assert st.kstest(u, "uniform").pvalue > 1e-3
        outer = (np.mean(u < 0.1) + np.mean(u > 0.9)) / 0.2
        assert abs(outer - 1.0) < 4 * math.sqrt(0.2 * 0.8 / n) / 0.2
    assert abs(np.corrcoef(pit.u_t, pit.u_s)[0, 1]) < 4 / math.sqrt(n)


def _rate(u_t, u_s, repeats, m, n, level):
    """False-alarm rate of the verdict rule (Bonferroni over the two decile tests) over
    disjoint fake ensembles of m units of n grains."""
    unit = np.repeat(np.arange(m), n)
    hits = 0
    for r in range(repeats):
        sl = slice(r * m * n, (r + 1) * m * n)
        pt = pit_uniformity(u_t[sl], unit).p_value
        ps = pit_uniformity(u_s[sl], unit).p_value
        hits += min(1.0, 2 * min(pt, ps)) < level
    return hits


def test_false_alarm_rate_at_the_level_on_draws_from_the_theory(sampled_pit):
    """100 disjoint fake ensembles of 4 'packings' x 15 grains from the draws, level 0.05.

    Band: at the nominal rate 0.05 the count is Binomial(100, 0.05), P(0) = 0.006 and
    P(>= 12) = 0.004, so [1, 11] fails a calibrated test about 1 % of the time (the rule is
    slightly conservative, 0.043-0.046 on 3000 synthetic repeats of these sizes, which moves
    the failure chance to about 1.2 %); a rate of 0.15 (the i.i.d. statistic on correlated
    grains, below) would pass it with probability 1e-3.  Measured: 6 of 100."""
    hits = _rate(sampled_pit.u_t, sampled_pit.u_s, 100, 4, 15, 0.05)
    assert 1 <= hits <= 11, hits


@pytest.mark.slow
def test_false_alarm_rate_at_the_level_on_many_draws():
    """200 fake ensembles of 6 'packings' x 40 grains (48,000 draws), level 0.05: the count is
    within [3, 18] (P = 0.99 under Binomial(200, 0.05))."""
    m = entropy.recursion_step(_shape(CENTRES), fabric="isotropic", fabric_weight="matched",
                               samples=200_000, keep=0, seed=1).mean
    p = _shape(CENTRES, m)
    step = entropy.recursion_step(p, fabric="isotropic", fabric_weight="matched",
                                  samples=640_000, keep=640_000, seed=4)
    draws = _draw([_pool_arrays(step)], np.random.default_rng(4))
    f, th = draws.forces[:48_000], draws.theta[:48_000]
    pit = load_pit(f, th, EDGES, p)
    hits = _rate(pit.u_t, pit.u_s, 200, 6, 40, 0.05)
    assert 3 <= hits <= 18, hits


@pytest.mark.slow
def test_a_converged_fixed_point_passes_its_own_draws():
    """End to end with p="fixed_point": grain states drawn from a converged recursion solution
    (isotropic, matched) are consistent with uniform, outer shares 1 within 3 errors."""
    res = entropy.solve_recursion(fabric_weight="matched", samples=1_000_000, bins=BINS,
                                  keep=400_000, seed=3)
    assert res.converged
    d = _draw([_pool_arrays(res)], np.random.default_rng(5))
    n = d.forces.shape[0] // 10 * 10
    fs = np.split(d.forces[:n], 10)
    ths = np.split(d.theta[:n], 10)
    ct = closure_test_groups(fs, ths, res, p="fixed_point", level=0.01)
    assert ct.verdict is ClosureVerdict.CONSISTENT, ct.message
    for t in (ct.force_sum, ct.split):
        assert abs(t.outer - 1) < 3 * t.outer_err


def test_grouping_calibrates_correlated_pits():
    """PITs uniform but correlated within blocks of 6 grains (a shared normal component,
    correlation 0.4): the i.i.d. Pearson test rejects far above its level, the grouped test
    (design effect from the jackknife over 8 units of 60) stays near it.  Measured: i.i.d.
    0.165, grouped 0.045, mean design effect 1.28 (400 repeats at level 0.05; sd of a rate
    0.011; the real ensembles of BENCHMARKS.md have design effects 0.9-1.3)."""
    rng = np.random.default_rng(9)
    unit = np.repeat(np.arange(8), 60)
    iid = grouped = 0
    deff = []
    for _ in range(400):
        z = (math.sqrt(0.6) * rng.standard_normal((80, 6))
             + math.sqrt(0.4) * rng.standard_normal((80, 1)))
        res = pit_uniformity(st.norm.cdf(z).ravel(), unit)
        grouped += res.p_value < 0.05
        iid += st.chi2.sf(res.chi2, 9) < 0.05
        deff.append(res.design_effect)
    assert 1.1 < np.mean(deff) < 2, np.mean(deff)
    assert iid / 400 > 0.12, iid
    assert 0.025 <= grouped / 400 <= 0.09, grouped


# --------------------------------------------------------------------------------------------
# the test end to end, and its power
# --------------------------------------------------------------------------------------------

def _units(f, th, m):
    n = f.shape[0] // m * m
    return [x.ravel() for x in np.split(f[:n], m)], np.split(th[:n], m)


def test_closure_test_is_consistent_on_draws_and_reports_its_fields(sampled):
    p, f, th, shell = sampled
    fs, ths = _units(f[:4000], th[:4000], 8)
    ct = closure_test_groups(fs, ths, shell, p=p, level=0.01)
    assert isinstance(ct, ClosureTest)
    assert ct.verdict is ClosureVerdict.CONSISTENT, ct.message
    assert ct.p_source == "given" and ct.n_packings == 8 and ct.n_dropped == 0
    assert ct.u_t.shape == ct.u_s.shape == ct.unit.shape == (ct.n_grains,)
    for t in (ct.force_sum, ct.split):
        assert abs(t.outer - 1) < 3 * t.outer_err
        assert 0.6 < t.design_effect < 1.6
        assert t.deciles.shape == (10,) and abs(t.deciles.sum() - 1) < 1e-12
    assert ct.p_value == min(1.0, 2 * min(ct.force_sum.p_value, ct.split.p_value))
    json.dumps(ct.summary())
    assert any("closure PIT" in line for line in ct.lines())
    assert "had not converged" in ct.message      # the shell is not a converged result


def test_broadened_loads_are_rejected(sampled):
    """Each grain's forces times e^{0.3 z}: the force sums spread wider than the theory's, the
    PITs crowd the ends (outer share > 1) and the verdict rejects."""
    p, f, th, shell = sampled
    rng = np.random.default_rng(4)
    g = f[:3000] * np.exp(0.3 * rng.standard_normal((3000, 1)))
    fs, ths = _units(g, th[:3000], 6)
    ct = closure_test_groups(fs, ths, shell, p=p)
    assert ct.verdict is ClosureVerdict.REJECTS, ct.message
    assert ct.force_sum.outer > 1 + 3 * ct.force_sum.outer_err
    assert "too narrow" in ct.message


def test_a_scaled_force_sum_and_another_p_are_rejected(sampled, sampled_pit):
    """The force sum scaled by 1.3 (in the theory's units, no rescaling), and the draws tested
    against another P (e^{-f}): both rejected by the grouped test."""
    p, f, th, _ = sampled
    unit = np.repeat(np.arange(6), 300)
    scaled = load_pit(1.3 * f[:1800], th[:1800], EDGES, p)
    assert pit_uniformity(scaled.u_t, unit).p_value < 1e-6
    other = load_pit(f[:1800], th[:1800], EDGES, np.exp(-CENTRES))
    assert min(pit_uniformity(other.u_t, unit).p_value,
               pit_uniformity(other.u_s, unit).p_value) < 1e-4


def test_closure_test_on_a_packing(periodic_256_low, sampled):
    """A real packing, both P's: one packing is cut into 8 strips (the compare's units)."""
    shell = sampled[3]
    for p in ("packings", "fixed_point"):
        ct = closure_test([periodic_256_low], shell, p=p)
        assert ct.n_packings == 8 and ct.n_grains > 20
        assert ct.verdict in (ClosureVerdict.CONSISTENT, ClosureVerdict.REJECTS)
        assert np.all((ct.u_t >= 0) & (ct.u_t <= 1) & (ct.u_s >= 0) & (ct.u_s <= 1))
        assert ct.p_source == p


def _ks_to(dens, edges, cdf):
    """sup |F_fit − F_true| at the bin edges."""
    fit = np.concatenate([[0.0], np.cumsum(dens * np.diff(edges))])
    return float(np.max(np.abs(fit - cdf(edges))))


def _ks_empirical(x, edges, cdf):
    """sup |F_n − F_true| of the sample itself at the same edges."""
    return float(np.max(np.abs(np.searchsorted(np.sort(x), edges, side="right") / x.size
                               - cdf(edges))))


def test_packings_p_recovers_known_laws():
    """10^4 forces of a Gamma law (P(0) = 0, the log-spline's hard case) and of
    f^(1/2) e^(-c f^2) (a Gaussian tail): the fit is normalised on the bins and its CDF is
    within 1.36/sqrt(n) = 0.0136 of the true one, the 95 % bound the sample's own empirical CDF
    meets (measured over three seeds: 0.0066-0.0103 and 0.0048-0.0067, the empirical CDF's
    0.0068-0.0099 and 0.0056-0.0068)."""
    rng = np.random.default_rng(0)
    edges = np.linspace(0, 15, 601)
    raw = rng.gamma(3.0, 1 / 3.0, 10_000)
    g = raw / raw.mean()                   # in units of its own mean, as the packings' forces
    e, dens, err = packings_p(g, edges)
    assert np.array_equal(e, edges)
    assert abs(np.sum(dens * np.diff(edges)) - 1) < 1e-12 and np.all(err == 0)

    def true_gamma(x):
        return st.gamma.cdf(x * raw.mean(), 3.0, scale=1 / 3.0)

    bound = 1.36 / np.sqrt(g.size)
    assert _ks_empirical(g, edges, true_gamma) < bound          # the sample is a typical one
    assert _ks_to(dens, edges, true_gamma) < bound
    x = np.sqrt(rng.gamma(0.75, 1.0, 10_000))          # f^2 is Gamma(3/4, 1)
    mx = x.mean()
    _, dens, _ = packings_p(x / mx, edges)

    def true_root(y):
        return st.gamma.cdf((y * mx) ** 2, 0.75)

    assert _ks_to(dens, edges, true_root) < bound


def _fd_histogram(f, edges):
    """The pooled histogram on Freedman-Diaconis bins (a whole number of ``edges``), Poisson
    errors: the representation the log-spline fit is tested against."""
    h = edges[1] - edges[0]
    width = 2 * np.subtract(*np.percentile(f, [75, 25])) * f.size ** (-1 / 3)
    coarse = edges[::max(1, int(round(width / h)))]
    counts, _ = np.histogram(f, bins=coarse)
    hk = coarse[1] - coarse[0]
    return coarse, counts / (f.size * hk), np.sqrt(counts) / (f.size * hk)


@pytest.mark.slow   # a calibration over many draws, kept out of the default run
def test_own_p_on_small_layers_of_draws_is_calibrated(sampled):
    """Eight disjoint layers of 250 draws from the theory, each tested with its own P: with the
    log-spline fit the outer share of u_T averages 1 within 3 errors of the mean (measured:
    1.03 +- 0.025); a histogram on Freedman-Diaconis bins, with the recursion's model of log P
    on it, is biased low on the same layers (its sparse high bins become an exponential tail
    broader than the data's; measured 0.885 +- 0.025), by more than 3 errors of the difference."""
    p, f, th, shell = sampled
    fit, hist = [], []
    for k in range(8):
        sl = slice(250 * k, 250 * (k + 1))
        fu = f[sl] / f[sl].mean()
        unit = np.arange(250) % 10
        for out, own in ((fit, packings_p(fu.ravel(), EDGES)), (hist, _fd_histogram(fu.ravel(),
                                                                                     EDGES))):
            pit = load_pit(fu, th[sl], *own[:2], p_err=own[2])
            out.append(pit_uniformity(pit.u_t[pit.ok], unit[pit.ok]).outer)
    fit, hist = np.asarray(fit), np.asarray(hist)
    assert abs(fit.mean() - 1) < 3 * fit.std(ddof=1) / np.sqrt(fit.size), fit
    diff = fit - hist
    assert diff.mean() > 3 * diff.std(ddof=1) / np.sqrt(diff.size), (fit, hist)


# --------------------------------------------------------------------------------------------
# layer by layer
# --------------------------------------------------------------------------------------------

def _layered(f, th, n_layers=3, per=1500, groups=6):
    """Layers of consecutive draws, grains dealt round-robin to ``groups`` units (the packing
    groups of a layer sample)."""
    return [(f[j * per:(j + 1) * per], th[j * per:(j + 1) * per], np.arange(per) % groups)
            for j in range(n_layers)]


def _with_p(shell, p):
    """The shell result carrying P = ``p`` as its fixed point, every bin resolved."""
    import dataclasses

    return dataclasses.replace(shell, p=p / (p.sum() * (EDGES[1] - EDGES[0])),
                               p_err=np.zeros_like(p))


def test_layers_of_draws_pass_and_each_layer_is_its_own_grouped_test(sampled):
    p, f, th, shell = sampled
    res = _with_p(shell, p)
    layers = _layered(f, th)
    lc = closure_test_layers(layers, [res] * 3, p="fixed_point")
    assert isinstance(lc, LayerClosure)
    assert lc.verdict is ClosureVerdict.CONSISTENT, lc.message
    assert lc.n_units == 6 and lc.n_dropped == 0 and np.all(lc.n_grains == 1500)
    # each layer is the grouped test on its own grains (its forces over their own mean)
    for j, (fj, tj, uj) in enumerate(layers):
        ct = closure_test_groups([fj[uj == g] for g in range(6)],
                                 [tj[uj == g] for g in range(6)], res, p="fixed_point")
        assert lc.outer_t[j] == pytest.approx(ct.force_sum.outer, abs=1e-12)
        assert lc.outer_s_err[j] == pytest.approx(ct.split.outer_err, abs=1e-12)
        assert lc.p_layer[j] == pytest.approx(ct.p_value, abs=1e-12)
    # the pooled test is the uniformity of all PITs with the shared units
    assert lc.p_familywise == pytest.approx(1 - (1 - lc.p_layer.min()) ** 3, abs=1e-12)
    assert lc.p_value == min(1.0, 2 * min(lc.force_sum.p_value, lc.split.p_value))
    json.dumps(lc.summary())


def test_one_broadened_layer_is_found_by_the_layer_tests(sampled):
    """Layer 1's forces times e^{0.4 z} per grain (as in the broadened test above): that
    layer's own test rejects, the other two do not, and the familywise p says one layer
    departs (measured: per-layer p = 1.0, 8e-8, 0.49; outer share of u_T 1.41 +- 0.05 in
    layer 1; familywise 2e-7: the thresholds leave orders of magnitude either side)."""
    p, f, th, shell = sampled
    layers = _layered(f, th)
    g = layers[1][0] * np.exp(0.4 * np.random.default_rng(5).standard_normal((1500, 1)))
    layers[1] = (g, layers[1][1], layers[1][2])
    lc = closure_test_layers(layers, [_with_p(shell, p)] * 3, p="fixed_point")
    assert lc.p_layer[1] < 1e-4 and lc.p_layer[0] > 0.01 and lc.p_layer[2] > 0.01
    assert lc.outer_t[1] > 1 + 3 * lc.outer_t_err[1]
    assert lc.p_familywise < 1e-3


def test_layer_closure_bad_input(sampled):
    p, f, th, shell = sampled
    layers = _layered(f[:600], th[:600], n_layers=2, per=300)
    cases = [
        (lambda: closure_test_layers(layers, [shell]), "one length"),
        (lambda: closure_test_layers([], []), "non-empty"),
        (lambda: closure_test_layers(layers, [shell, "r"]), "results[1]"),
        (lambda: closure_test_layers(layers, [shell] * 2, p=p), "p must be one of"),
        (lambda: closure_test_layers([layers[0], layers[1][:2]], [shell] * 2), "layers[1]"),
        (lambda: closure_test_layers([(f[:5], th[:5], np.zeros(4))], [shell]), "one label"),
        (lambda: closure_test_layers([5], [shell]), "layers[0] must be a (forces, angles"),
        (lambda: closure_test_layers([(np.zeros((0, 4)), np.zeros((0, 4)), np.zeros(0))],
                                     [shell]), "no layer"),
    ]
    for call, text in cases:
        with pytest.raises(InputError) as exc:
            call()
        assert text in str(exc.value) and "\n" not in str(exc.value), (text, str(exc.value))


def test_one_unit_is_undetermined(sampled):
    p, f, th, shell = sampled
    ct = closure_test_groups([f[:200].ravel()], [th[:200]], shell, p=p)
    assert ct.verdict is ClosureVerdict.UNDETERMINED and math.isnan(ct.force_sum.outer_err)


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------

def test_bad_input(sampled):
    p, f, th, shell = sampled
    fs, ths = _units(f[:400], th[:400], 4)
    cases = [
        (lambda: closure_test_groups(fs, ths, "result"), "RecursionResult"),
        (lambda: closure_test_groups(fs, ths, shell, p="own"), "p must be one of"),
        (lambda: closure_test_groups(fs, ths, shell, p=np.ones(7)), "p must have shape"),
        (lambda: closure_test_groups(fs, ths, shell, p=-np.ones(BINS)), "p must be >= 0"),
        (lambda: closure_test_groups(fs, ths, shell, level=1.5), "level"),
        (lambda: closure_test_groups(fs, ths[:3], shell), "same units"),
        (lambda: closure_test_groups([np.ones(5)], [np.zeros((1, 4))], shell), "four forces"),
        (lambda: closure_test_groups([-fs[0]], ths[:1], shell), ">= 0"),
        (lambda: closure_test_groups([fs[0]], [ths[0][:, ::-1]], shell), "counterclockwise"),
        (lambda: closure_test_groups([np.zeros(0)], [np.zeros((0, 4))], shell), "no Z = 4"),
        (lambda: closure_test(42, shell), "iterable"),
        (lambda: closure_test([], shell), "at least one packing"),
        (lambda: load_pit(f[:2], th[:2], EDGES[:10], p[:9]), "edges"),
        (lambda: load_pit(f[:2], th[:2], EDGES, np.zeros(BINS)), "positive sum"),
        (lambda: pit_uniformity([0.5, 1.5], [0, 1]), "[0, 1]"),
    ]
    for call, text in cases:
        with pytest.raises(InputError) as exc:
            call()
        assert text in str(exc.value) and "\n" not in str(exc.value), (text, str(exc.value))
