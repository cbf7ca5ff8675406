"""Tests of stats.distribution (P(f)) and stats.fabric (fabric tensor, angle histogram)."""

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
from stats.distribution import force_distribution  # noqa: E402
from stats.fabric import angle_histogram, fabric_tensor  # noqa: E402

TWO_PI = 2 * math.pi


# ------------------------------------------------------------------------------------------------
# P(f)
# ------------------------------------------------------------------------------------------------

def test_counts_density_and_errors_match_a_loop():
    rng = np.random.default_rng(1)
    f = rng.exponential(2.0, size=3000)
    d = force_distribution(f, bins=30)
    x = f / f.mean()
    np.testing.assert_array_equal(d.counts, naive.histogram(x, d.edges))
    width = np.diff(d.edges)
    np.testing.assert_allclose(d.density, d.counts / (3000 * width), rtol=1e-15)
    np.testing.assert_allclose(d.density_err, np.sqrt(d.counts) / (3000 * width), rtol=1e-15)
    # default range (0, max): every force inside, the density integrates to 1
    assert d.n == 3000 and d.n_outside == 0
    assert np.sum(d.density * width) == pytest.approx(1.0, rel=1e-13)
    assert d.mean == pytest.approx(f.mean(), rel=1e-15) and d.scale == d.mean
    np.testing.assert_allclose(d.centres, 0.5 * (d.edges[1:] + d.edges[:-1]))


def test_moment_ratio():
    d = force_distribution([1.0, 2.0, 3.0], bins=3)
    assert d.ratio == pytest.approx((14 / 3) / 4, rel=1e-15)        # ⟨f²⟩/⟨f⟩² = 7/6
    rng = np.random.default_rng(2)
    # exponential: ratio 2; sd of the estimate at n = 1e5 is ~0.02 (fourth moment 24) -> 0.1
    assert force_distribution(rng.exponential(size=100_000)).ratio == pytest.approx(2, abs=0.1)


def test_exponential_density_shape():
    rng = np.random.default_rng(3)
    f = rng.exponential(size=200_000)
    d = force_distribution(f, bins=np.linspace(0, 4, 21))
    # P(x) = e^{-x} for x = f/⟨f⟩ (⟨f⟩ ≈ 1 to 0.2 %); bin average of e^{-x} against the data,
    # within 5 Poisson error bars plus 1 % for the normalisation by the sample mean
    lo, hi = d.edges[:-1], d.edges[1:]
    expect = (np.exp(-lo) - np.exp(-hi)) / (hi - lo)
    assert np.all(np.abs(d.density - expect) < 5 * d.density_err + 0.01 * expect)


def test_normalize_none_and_explicit_edges_with_outside():
    f = np.array([0.5, 1.5, 2.5, 10.0])
    d = force_distribution(f, normalize="none", bins=[0.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(d.counts, [1, 1, 1])
    assert d.n_outside == 1 and d.scale == 1.0
    np.testing.assert_allclose(d.density, [0.25, 0.25, 0.25])      # per all 4 forces


def test_empty_bins_are_zero_not_nan():
    d = force_distribution([1.0, 1.0, 5.0], normalize="none", bins=10)
    assert np.any(d.counts == 0)
    for arr in (d.density, d.density_err):
        assert np.all(np.isfinite(arr)) and np.all(arr[d.counts == 0] == 0)


def test_log_bins():
    rng = np.random.default_rng(4)
    f = np.concatenate([rng.exponential(size=5000), [0.0, 0.0]])
    d = force_distribution(f, bins=25, log=True)
    assert d.log and d.n == 5002 and d.n_outside == 2              # the zeros cannot be placed
    ratios = d.edges[1:] / d.edges[:-1]
    np.testing.assert_allclose(ratios, ratios[0], rtol=1e-10)
    np.testing.assert_allclose(d.centres, np.sqrt(d.edges[1:] * d.edges[:-1]))
    assert np.sum(d.density * np.diff(d.edges)) == pytest.approx(5000 / 5002, rel=1e-12)
    with pytest.raises(InputError, match="log=True needs an int"):
        force_distribution(f, bins=[0.1, 1.0], log=True)
    with pytest.raises(InputError, match="low > 0"):
        force_distribution(f, bins=5, log=True, range=(0.0, 2.0))


def test_mask_selects_population():
    rng = np.random.default_rng(5)
    f = rng.exponential(size=1000)
    m = rng.uniform(size=1000) < 0.3
    a = force_distribution(f, mask=m, bins=12)
    b = force_distribution(f[m], bins=12)
    np.testing.assert_array_equal(a.counts, b.counts)
    assert a.n == m.sum() and a.mean == b.mean
    with pytest.raises(InputError, match="boolean"):
        force_distribution(f, mask=np.ones(1000))
    with pytest.raises(InputError, match=r"shape \(1000,\)"):
        force_distribution(f, mask=np.ones(10, bool))


def test_bad_input():
    with pytest.raises(InputError, match="empty"):
        force_distribution([])
    with pytest.raises(InputError, match="empty"):
        force_distribution([1.0, 2.0], mask=np.zeros(2, bool))
    with pytest.raises(InputError, match=r"forces must be >= 0, got -0.5 at index 3"):
        force_distribution([1.0, 2.0, 3.0, -0.5])
    with pytest.raises(InputError, match="all be 0"):
        force_distribution([0.0, 0.0])
    with pytest.raises(InputError, match="finite"):
        force_distribution([1.0, np.nan])
    with pytest.raises(InputError, match="increasing"):
        force_distribution([1.0, 2.0], bins=[0.0, 2.0, 1.0])
    with pytest.raises(InputError, match="normalize"):
        force_distribution([1.0], normalize="max")


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0, 1e6), min_size=1, max_size=50).filter(lambda v: max(v) > 0),
       st.integers(1, 40), st.booleans())
def test_never_nan_and_conserves_counts(values, bins, log):
    if log and not any(v > 0 for v in values):
        return
    try:
        d = force_distribution(values, bins=bins, log=log)
    except InputError as exc:
        # only for subnormal forces: log bins spanning ~600 decades are too narrow to divide by
        assert "too narrow" in str(exc) and log and min(v for v in values if v > 0) < 1e-290
        return
    assert np.all(np.isfinite(d.density)) and np.all(np.isfinite(d.density_err))
    assert np.isfinite(d.ratio) and d.ratio >= 1 - 1e-12       # Cauchy–Schwarz
    assert d.counts.sum() + d.n_outside == d.n == len(values)
    if not log:
        assert d.n_outside == 0


# ------------------------------------------------------------------------------------------------
# fabric
# ------------------------------------------------------------------------------------------------

def test_fabric_tensor_matches_loop_and_known_cases():
    rng = np.random.default_rng(6)
    th = rng.uniform(0, TWO_PI, size=(200, 4))
    w = rng.exponential(size=(200, 4))
    ft = fabric_tensor(th, weights=w)
    np.testing.assert_allclose(ft.tensor, naive.fabric(th, w), rtol=1e-13)
    assert np.trace(ft.tensor) == pytest.approx(1.0, rel=1e-14)
    # all contacts along x: F = diag(1, 0), a = 2, direction 0
    ft = fabric_tensor(np.array([0.0, math.pi, 0.0, math.pi]))
    np.testing.assert_allclose(ft.tensor, [[1, 0], [0, 0]], atol=1e-15)
    assert ft.anisotropy == pytest.approx(2.0) and ft.direction == pytest.approx(0.0, abs=1e-15)
    # the square cross rotated by 30°: isotropic
    ft = fabric_tensor(math.radians(30) + np.arange(4) * math.pi / 2)
    assert ft.anisotropy == pytest.approx(0.0, abs=1e-14)


def test_fabric_anisotropy_of_a_second_order_density():
    """Sample P(θ) = (1 + a cos 2(θ − θ_a))/2π by rejection: the estimator recovers a and θ_a.
    sd of the estimate of a at n = 1e5 is ~sqrt(2/n) = 0.0045 -> tolerance 0.025 (5 sd)."""
    rng = np.random.default_rng(7)
    a, ta = 0.4, 0.3
    cand = rng.uniform(0, TWO_PI, 300_000)
    keep = rng.uniform(0, 1 + a, cand.size) < 1 + a * np.cos(2 * (cand - ta))
    th = cand[keep][:100_000]
    ft = fabric_tensor(th)
    assert ft.anisotropy == pytest.approx(a, abs=0.025)
    assert ft.direction == pytest.approx(ta, abs=0.05)
    assert ft.eigenvalues[0] >= ft.eigenvalues[1]


def test_fabric_mask_and_errors():
    th = np.array([[0.0, 1.0], [2.0, 3.0]])
    m = np.array([[True, False], [True, True]])
    ft = fabric_tensor(th, mask=m)
    np.testing.assert_allclose(ft.tensor, naive.fabric(th[m]), rtol=1e-14)
    assert ft.n == 3
    with pytest.raises(InputError, match="empty"):
        fabric_tensor(th, mask=np.zeros((2, 2), bool))
    with pytest.raises(InputError, match="mask"):
        fabric_tensor(th, mask=np.ones(4, bool))
    with pytest.raises(InputError, match="weights must be >= 0"):
        fabric_tensor(th, weights=-np.ones((2, 2)))


def test_angle_histogram():
    rng = np.random.default_rng(8)
    th = rng.uniform(-10, 10, size=(1000, 4))
    h = angle_histogram(th, bins=24)
    wrapped = np.mod(th.ravel(), TWO_PI)
    np.testing.assert_array_equal(h.counts, naive.histogram(wrapped, h.edges))
    assert np.sum(h.density * np.diff(h.edges)) == pytest.approx(1.0, rel=1e-13)
    # isotropic: 1/2π per radian within 5 Poisson errors
    assert np.all(np.abs(h.density - 1 / TWO_PI) < 5 * h.density_err)
    h = angle_histogram([-1e-18, TWO_PI], bins=4)               # both are angle 0
    np.testing.assert_array_equal(h.counts, [2, 0, 0, 0])


def test_log_bins_of_forces_a_few_ulps_apart_keep_every_count():
    # found by hypothesis: two forces one ulp apart spanned a log range too narrow to split, and
    # the bins collapsed to zero width (an InputError); the range is widened as for equal forces
    d = force_distribution([1e6, 999999.9999999999], bins=2, log=True)
    assert d.counts.sum() == 2 and d.n_outside == 0
    assert np.all(np.diff(d.edges) > 0) and np.all(np.isfinite(d.density))
