"""Tests of the baselines (entropy.baselines) and of the paired difference of two comparisons
(entropy.compare.paired_difference).

Known answers: the Gamma law from scipy (its moments and CDF), the tails of the exponential
(a = 1) and the half-normal (a = 2, c = 1/pi in units of the mean) laws, and a null model for
the paired test: two curves at exactly the same KS distance from the law the forces are drawn
from, for which the test's false-alarm rate must be its level.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize
from scipy import stats as st

from entropy.baselines import (gamma_comparison, gamma_density, gamma_shape, tail_fit,
                               tail_fit_density)
from entropy.compare import compare_forces, paired_difference
from packing.validation import InputError

EDGES = np.linspace(0.0, 15.0, 601)
K0 = 2.5


def _groups(rng, m, n, k=K0):
    return [rng.gamma(k, 1.0 / k, n) for _ in range(m)]


def test_gamma_shape_and_density():
    rng = np.random.default_rng(0)
    f = rng.gamma(K0, 3.0 / K0, 400_000)   # any unit: the shape comes from <f^2>/<f>^2
    # the moment estimate of k has a relative sd of about sqrt(2 (k + 1) / n) ~ 0.4 % here
    assert gamma_shape(f) == pytest.approx(K0, rel=0.02)
    p, over = gamma_density(EDGES, K0)
    # the bins' masses and the overflow are the CDF's increments: they sum to 1, the mean
    # (bin centres, width 0.025) is 1 to the midpoint rule's h^2 error
    h = np.diff(EDGES)
    assert np.sum(p * h) + over == pytest.approx(1.0, abs=1e-12)
    assert np.sum(p * h * 0.5 * (EDGES[1:] + EDGES[:-1])) == pytest.approx(1.0, abs=1e-4)
    with pytest.raises(InputError, match="no spread"):
        gamma_shape([2.0, 2.0, 2.0])
    with pytest.raises(InputError, match="forces must be > 0"):
        gamma_shape([1.0, -1.0])


def test_gamma_comparison_sits_at_the_floor_on_gamma_forces():
    """Forces from a Gamma law: the fitted baseline sits at the noise floor.  Against the exact
    curve KS averages 0.94 of its floor with a per-seed scatter of about 0.3
    (tests/test_compare.py), and the fit can only come closer, so 2.5 floors is about 5 sd."""
    rng = np.random.default_rng(1)
    groups = _groups(rng, 8, 2000)
    c = gamma_comparison(EDGES, groups)
    assert c.ks < 2.5 * c.ks_floor, c.summary()
    # the refit moves the replicates: the errors differ from those against a fixed curve
    p, over = gamma_density(EDGES, gamma_shape(np.concatenate(groups)))
    fixed = compare_forces(EDGES, p, groups, p_overflow=over)
    assert fixed.ks == c.ks and not np.array_equal(fixed.replicates, c.replicates)


def test_tail_fit_known_tails():
    rng = np.random.default_rng(2)
    x = rng.exponential(size=200_000)
    t = tail_fit([x[:100_000], x[100_000:]])
    # about 74,000 forces beyond <f>: the ML error of a is ~0.007 (the jackknife agrees)
    assert t.a == pytest.approx(1.0, abs=0.03) and t.c == pytest.approx(1.0, abs=0.05)
    assert 0.002 < t.a_err < 0.02
    y = np.abs(rng.normal(size=200_000))
    g = tail_fit(np.array_split(y, 10))
    # the half-normal in units of its mean sqrt(2/pi): exp(-x^2 / pi), a = 2, c = 1/pi.  Over
    # 12 seeds of 2e5 forces: a 1.999 +- 0.019, pi c 1.002 +- 0.025, and the jackknife error
    # of a 0.024: the bounds are about 3 sd
    assert g.a == pytest.approx(2.0, abs=0.06) and g.c == pytest.approx(1 / math.pi, rel=0.08)
    assert 0.01 < g.a_err < 0.05
    assert math.isnan(tail_fit(y).a_err)   # one unit: no jackknife
    # a density: the exponential's own histogram gives a = 1 (bin centres, width 0.025)
    d = tail_fit_density(EDGES, np.exp(-0.5 * (EDGES[1:] + EDGES[:-1])) / 2.0)
    assert d.a == pytest.approx(1.0, abs=0.01)
    with pytest.raises(InputError, match="at least 20 forces beyond"):
        tail_fit(rng.uniform(0.0, 1.0, 50) * 0.01 + 1.0, f0=3.0)


def _equidistant_pair():
    """Shapes ka > K0 > kb whose Gamma laws are at exactly the same KS distance from K0's."""
    x = np.linspace(0.0, 15.0, 30001)
    f0 = st.gamma.cdf(x, K0, scale=1 / K0)

    def ks(k):
        return float(np.max(np.abs(st.gamma.cdf(x, k, scale=1 / k) - f0)))

    ka = 1.15 * K0
    kb = optimize.brentq(lambda k: ks(k) - ks(ka), 0.6 * K0, 0.999 * K0)
    return ka, kb


@pytest.mark.slow   # a calibration over many draws, kept out of the default run
def test_paired_difference_false_alarm_rate_is_its_level():
    """Null: two curves equally far from the truth.  Over 300 data sets of 10 units x 400
    forces the test at 5 % must reject in 5 % of them: the binomial sd is 1.3 %, so the band
    [1 %, 10 %] is about 3 sd; measured 3.0 % (and 6.0 %, 4.3 % at 6 x 800, 20 x 200).
    An unpaired test (errors of the two distances added in quadrature) would almost never
    reject: its errors count the units' common part twice."""
    ka, kb = _equidistant_pair()
    pa, oa = gamma_density(EDGES, ka)
    pb, ob = gamma_density(EDGES, kb)
    rng = np.random.default_rng(3)
    p = []
    for _ in range(300):
        groups = _groups(rng, 10, 400)
        d = paired_difference(compare_forces(EDGES, pa, groups, p_overflow=oa),
                              compare_forces(EDGES, pb, groups, p_overflow=ob), level=0.05)
        p.append(d.pvalue)
        assert (d.verdict == "not resolved") == (d.pvalue >= 0.05) and d.dof == 9
    rate = float(np.mean(np.array(p) < 0.05))
    assert 0.01 <= rate <= 0.10, rate


def test_paired_difference_finds_the_closer_curve():
    """The exact curve against one 15 % off in shape: resolved at 1 %, and the right way round,
    in nearly every data set of 10 x 2000 forces (measured: 20 of 20; at 10 x 400, 10 of 20)."""
    ka, _ = _equidistant_pair()
    pt, ot = gamma_density(EDGES, K0)
    pa, oa = gamma_density(EDGES, ka)
    rng = np.random.default_rng(4)
    verdicts = []
    for _ in range(20):
        groups = _groups(rng, 10, 2000)
        d = paired_difference(compare_forces(EDGES, pt, groups, p_overflow=ot),
                              compare_forces(EDGES, pa, groups, p_overflow=oa))
        verdicts.append(d.verdict)
        assert d.diff < 0
    assert verdicts.count("a closer") >= 17 and "b closer" not in verdicts


def test_paired_difference_refuses_different_data():
    rng = np.random.default_rng(5)
    p, over = gamma_density(EDGES, K0)
    a = compare_forces(EDGES, p, _groups(rng, 4, 300), p_overflow=over)
    b = compare_forces(EDGES, p, _groups(rng, 4, 300), p_overflow=over)
    with pytest.raises(InputError, match="must compare the same forces"):
        paired_difference(a, b)
    with pytest.raises(InputError, match="metric must be one of"):
        paired_difference(a, a, metric="tail")
    one = compare_forces(EDGES, p, _groups(rng, 1, 300), p_overflow=over)
    with pytest.raises(InputError, match="at least 2 independent units"):
        paired_difference(one, one)
    with pytest.raises(InputError, match="a must be an entropy.PfComparison"):
        paired_difference(3, a)


# -- the force network ensemble as a baseline ----------------------------------------------------

def test_fne_baseline_says_when_there_is_no_freedom():
    """Isostatic networks (N = 64, p = 1e-5, excess 0): the ensemble is the solved forces, the
    baseline says so in one line and returns no comparison."""
    import packing
    from entropy.compare import z4_groups
    from entropy.baselines import fne_comparison

    ps = [packing.jam(packing.Scene(n=64, pressure=1e-5, seed=s)) for s in (0, 1)]
    assert all(p.converged and p.excess == 0 for p in ps)
    fs, _, _ = z4_groups(ps)
    b = fne_comparison(ps, EDGES, fs, samples=5)
    assert b.comparison is None and b.n_sampled == 0 and b.null_dims == (0, 0)
    assert b.message.startswith("no hyperstatic freedom: all 2 networks are isostatic")


def test_fne_baseline_on_hyperstatic_packings(periodic_256):
    """Hyperstatic networks (N = 256, p = 1e-4, excess 5 and 6): the ensemble is sampled on the
    packings' own geometry, so its P(f) is closer to theirs than a curve that knows only the
    mean and width (measured KS 0.017 against the Gamma law's 0.046, 8 strips)."""
    import packing
    from entropy.compare import z4_groups
    from entropy.baselines import fne_comparison

    ps = [periodic_256, packing.jam(packing.Scene(n=256, pressure=1e-4, seed=21))]
    fs, _, n = z4_groups(ps)
    b = fne_comparison(ps, EDGES, fs, samples=50, seed=3)
    assert b.n_sampled == 2 and b.null_dims == tuple(p.excess for p in ps)
    g = gamma_comparison(EDGES, fs)
    assert b.comparison.ks < g.ks and b.comparison.n_forces == g.n_forces
    # the same seed gives the same baseline
    again = fne_comparison(ps, EDGES, fs, samples=50, seed=3)
    assert again.comparison.ks == b.comparison.ks
