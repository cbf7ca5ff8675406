"""stats.jamming.collapse: the exponent of small forces from the finite-size collapse (11.17).

The independent route: ensembles drawn from a known law with a known finite-size crossover
(density ∝ f^θ above f* = N^(−1/(1+θ)), constant below), for which the collapse variable is
exact; a window fit at one N, which the crossover biases, beside it.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from stats.jamming import power_law_fit, relations, size_collapse
from stats.jamming.collapse import collapsed_curves
from stats import InputError

SIZES = (256, 1024, 4096)


def _sample(values, *, precision=math.nan, overlap=0.0):
    """A stand-in for a PackingSample: the same values for every kind, with its floors."""
    return types.SimpleNamespace(extended=values, localized=values, gaps=values,
                                 precision=precision, overlap=overlap)


def _draws(theta, counts, *, seed, crossover=True):
    """{N: [sample, ...]}, 2N forces per packing from the law above (``crossover`` False: the
    pure power law F = f^(1+θ) on [0, 1])."""
    rng = np.random.default_rng(seed)
    a = 1.0 + theta
    out = {}
    for n, count in zip(SIZES, counts):
        fs = n ** (-1.0 / a)
        w_lo, w_hi = fs ** a, (1.0 - fs ** a) / a
        groups = []
        for _ in range(count):
            u = rng.random(2 * n) * (w_lo + w_hi)
            low = u < w_lo
            f = np.empty(u.size)
            f[low] = u[low] / fs ** theta
            f[~low] = (fs ** a + a * (u[~low] - w_lo)) ** (1.0 / a)
            if not crossover:
                f = rng.random(2 * n) ** (1.0 / a)
            groups.append(_sample(f))
        out[n] = groups
    return out


#: the collapse's scatter over 20 draws of these ensembles (measured: mean 0.4230 and 0.1737,
#: no bias; the 95 % bootstrap interval held the truth in 16 and 17 of 20)
SPREAD = {0.42311: 0.043, 0.17462: 0.024}


@pytest.mark.parametrize("theta", sorted(SPREAD))
def test_collapse_recovers_the_exponent_through_the_crossover(theta):
    ens = _draws(theta, (200, 60, 16), seed=3)
    c = size_collapse(ens, n_boot=60, seed=1)
    assert abs(c.exponent - theta) < 3 * SPREAD[theta], (c.exponent, c.exponent_ci)
    assert c.exponent_ci[0] < c.exponent < c.exponent_ci[1]
    assert c.sizes == SIZES and c.n_packings == (200, 60, 16)


def test_a_window_at_one_size_is_biased_where_the_collapse_is_not():
    # the per-N window fit reaching down to the counting floor at N = 256 sees the flat
    # density below f*: its exponent falls toward 0, the collapse's does not
    theta = 0.42311
    ens = _draws(theta, (200, 60, 16), seed=5)
    one = power_law_fit([s.extended for s in ens[256]], 1.0 / 256 ** (1 / 1.42311), n_floor=10,
                        n_boot=0)
    c = size_collapse(ens, n_boot=0)
    assert one.alpha - 1.0 < theta - 0.15                  # measured 0.04 (0.09 up to 0.1)
    assert abs(c.exponent - theta) < 3 * SPREAD[0.42311]


def test_a_pure_power_law_collapses_at_its_own_exponent():
    theta = 0.3
    c = size_collapse(_draws(theta, (200, 60, 16), seed=7, crossover=False), n_boot=0)
    # no crossover: the counts per packing scale as N f^alpha, the estimator is unbiased
    assert abs(c.exponent - theta) < 0.04


def test_curves_that_do_not_move_with_n_do_not_collapse():
    # the same 500 forces per packing at every N: nothing shifts with N, no exponent
    rng = np.random.default_rng(2)
    ens = {n: [_sample(rng.random(500) ** (1 / 1.4)) for _ in range(30)] for n in SIZES}
    with pytest.raises(InputError, match=r"no collapse of the extended curves of N = "
                                         r"\[256, 1024, 4096\]"):
        size_collapse(ens, n_boot=0)


def test_collapsed_curves_lie_on_one_curve_at_the_fitted_exponent():
    ens = _draws(0.42311, (200, 60, 16), seed=11)
    c = size_collapse(ens, n_boot=0)
    curves = collapsed_curves(ens, c)
    x0 = np.sqrt(c.x_range[0] * c.x_range[1])                # the middle of the shared range
    at = [np.interp(np.log(x0), np.log(x), np.log(n)) for x, n in curves.values()]
    # counts of a few hundred pooled forces there: Poisson spread ~0.1 in ln n
    assert np.ptp(at) < 0.3


def _with_opened_contacts(ens, overlap, *, seed):
    """Gap ensembles as a decompression leaves them: each packing's mean overlap ``overlap``,
    and 3·10⁻⁴ N (Poisson) just-opened contacts with gaps within 5 overlaps, below the floor."""
    rng = np.random.default_rng(seed)
    out = {}
    for n, group in ens.items():
        out[n] = []
        for s in group:
            opened = overlap * 5.0 * rng.random(rng.poisson(3e-4 * n))
            out[n].append(_sample(np.concatenate([s.gaps, opened]), overlap=overlap))
    return out


def test_gaps_below_the_overlap_floor_are_not_counted():
    # gaps drawn with the collapse exponent 1 - gamma and a finite-size crossover; opened contacts
    # at h <= 5 overlaps add an offset growing with N.  With the default floor (10 overlaps)
    # they are dropped and the collapse is the one of the clean draws, exactly; with the floor
    # at one overlap most of them stay and pull the exponent up (measured here 0.438 against
    # 0.418, deterministic draws; on the packings of benchmarks.collapse 0.412 against 0.360)
    gamma = 0.41269
    clean = _draws(-gamma, (200, 60, 16), seed=13)
    ov = 1e-12
    dirty = _with_opened_contacts(clean, ov, seed=2)
    ref = size_collapse(clean, kind="gaps", v_hi=0.01, n_boot=0)
    got = size_collapse(dirty, kind="gaps", v_hi=0.01, n_boot=0)
    opened = [np.mean([np.count_nonzero(s.gaps <= 10 * ov) for s in dirty[n]]) for n in SIZES]
    assert got.floors == (10 * ov,) * 3
    np.testing.assert_array_equal(got.below_floor, opened)
    assert got.exponent == ref.exponent
    low = size_collapse(dirty, kind="gaps", v_hi=0.01, n_boot=0, floor_factor=1.0)
    assert low.exponent - ref.exponent > 0.01, (low.exponent, ref.exponent)


def test_forces_below_the_precision_floor_are_counted_not_compared():
    # forces below the floor are real forces whose values are unknown: scrambling them within
    # [0, floor] changes nothing above the floor (ranks and counts there are the same), so
    # the collapse with the floor is unchanged; without a floor it is not
    theta = 0.42311
    ens = _draws(theta, (200, 60, 16), seed=17)
    err = 1e-4                                               # floor 1e-3 < f* at N = 4096
    rng = np.random.default_rng(4)

    def scrambled(values):
        v = values.copy()
        low = v <= 10 * err
        v[low] = 10 * err * rng.random(np.count_nonzero(low))
        return v

    held = {n: [_sample(s.extended, precision=err) for s in g] for n, g in ens.items()}
    moved = {n: [_sample(scrambled(s.extended), precision=err) for s in g]
             for n, g in ens.items()}
    a = size_collapse(held, n_boot=0)
    b = size_collapse(moved, n_boot=0)
    assert a.exponent == b.exponent and a.floors == (10 * err,) * 3
    assert abs(a.exponent - theta) < 3 * SPREAD[theta]
    assert a.x_range[0] >= 10 * err * 256 ** (1 / a.alpha) * (1 - 1e-12)
    free = [{n: [_sample(s.extended) for s in g] for n, g in e.items()} for e in (held, moved)]
    assert size_collapse(free[0], n_boot=0).exponent != size_collapse(free[1], n_boot=0).exponent


def test_relations_hold_on_draws_with_the_mean_field_exponents():
    # forces drawn with theta_e and theta_l, gaps with gamma, all three mean field: the
    # stability product is 1 and the buckling relation 0 within their paired intervals, taken
    # per resample (the three bootstraps drew the same packings)
    te, tl, g = 0.42311, 0.17462, 0.41269
    draws = {kind: _draws(t, (200, 60, 16), seed=s)
             for kind, t, s in (("extended", te, 21), ("localized", tl, 22), ("gaps", -g, 23))}
    ens = {n: [types.SimpleNamespace(extended=e.extended, localized=lo.localized, gaps=h.gaps,
                                     precision=math.nan, overlap=0.0)
               for e, lo, h in zip(draws["extended"][n], draws["localized"][n],
                                   draws["gaps"][n])]
           for n in SIZES}
    fits = [size_collapse(ens, kind=k, v_hi=1.0 if k != "gaps" else 0.01, n_boot=60, seed=4)
            for k in ("extended", "localized", "gaps")]
    rel = relations(*fits)
    assert rel.stability_ci[0] <= 1.0 <= rel.stability_ci[1], rel
    assert rel.buckling_ci[0] <= 0.0 <= rel.buckling_ci[1], rel
    assert rel.stable is True
    paired = fits[2].boot * (2 + fits[0].boot)
    np.testing.assert_array_equal(rel.stability_ci, np.percentile(paired, (2.5, 97.5)))
    assert rel.stability == fits[2].exponent * (2 + fits[0].exponent)
    # bootstraps that did not draw alike are not paired
    other = size_collapse(ens, kind="gaps", v_hi=0.01, n_boot=30, seed=4)
    with pytest.raises(InputError, match="must share sizes, packing counts and bootstrap"):
        relations(fits[0], fits[1], other)
    with pytest.raises(InputError, match="gaps must be the SizeCollapse of kind 'gaps', got "
                                         "'extended'"):
        relations(fits[0], fits[1], fits[0])


def test_bad_input():
    ens = _draws(0.4, (10, 5, 2), seed=1)
    with pytest.raises(InputError, match=r"kind must be one of 'extended', 'localized', "
                                         r"'gaps', got 'big'"):
        size_collapse(ens, kind="big")
    with pytest.raises(InputError, match=r"ensembles must map at least two sizes"):
        size_collapse({256: ens[256]})
    with pytest.raises(InputError, match=r"n_min must be >= 1, got 0"):
        size_collapse(ens, n_min=0)
    with pytest.raises(InputError, match=r"floor_factor must be >= 1.0, got 0.5"):
        size_collapse(ens, floor_factor=0.5)
    with pytest.raises(InputError, match=r"collapse must be a SizeCollapse, got float"):
        collapsed_curves(ens, 1.4)
