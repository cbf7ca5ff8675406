"""Tests of the theory-against-packings comparison (entropy.compare, entropy.table).

Known answers: forces drawn from the theory's own P (a gamma density, exact CDF from scipy) must
sit at the noise floor that the half-splits predict; forces from another P must sit well above
it; the tail mass is checked against the gamma's survival function.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as st

from entropy.compare import _splits, compare_forces
from entropy.table import theory_table
from packing.validation import InputError

EDGES = np.linspace(0.0, 15.0, 601)
CENTRES = 0.5 * (EDGES[1:] + EDGES[:-1])
SHAPE = 3.0
P_GAMMA = st.gamma.pdf(CENTRES, SHAPE, scale=1.0 / SHAPE)   # mean 1


def _groups(rng, m, n, shape=SHAPE):
    return [rng.gamma(shape, 1.0 / shape, n) for _ in range(m)]


def test_floor_matches_the_distance_of_samples_from_the_truth():
    """Eight 'packings' of 2000 forces from the theory's own P: KS and L1 against the exact
    curve average to the floor (half the half-split distance).  Measured over 20 seeds:
    mean KS / mean floor 0.94, L1 0.98 (and 1.05, 1.00 with 6 x 6000).  The ratio of means over
    20 seeds scatters by ~0.07 (KS, sd ~0.3 of its mean per seed) and ~0.02 (L1), so the bounds
    are about 3 sd; a floor off by the sqrt(2) of one half against the truth would fail."""
    ks, ksf, l1, l1f = [], [], [], []
    for seed in range(20):
        c = compare_forces(EDGES, P_GAMMA, _groups(np.random.default_rng(seed), 8, 2000))
        ks.append(c.ks)
        ksf.append(c.ks_floor)
        l1.append(c.l1)
        l1f.append(c.l1_floor)
        assert c.n_splits == 35 and c.n_packings == 8 and c.n_forces == 16000
    assert 0.75 < np.mean(ks) / np.mean(ksf) < 1.3, (np.mean(ks), np.mean(ksf))
    assert 0.9 < np.mean(l1) / np.mean(l1f) < 1.1, (np.mean(l1), np.mean(l1f))
    # iid forces: the counting-noise estimate agrees with the half-split floor too (packings
    # with correlated forces are where the two part).  Measured over 20 seeds: ratio
    # 1.01 +- 0.03 (0.96-1.07), so 0.15 is about 5 sd
    assert abs(c.l1_noise / c.l1_floor - 1) < 0.15


def test_a_different_distribution_is_well_above_the_floor():
    """Forces from a gamma of shape 2.5 against the shape-3 theory: KS 0.034 against a floor of
    0.0036, L1 0.107 against 0.044 (measured, 6 x 6000)."""
    c = compare_forces(EDGES, P_GAMMA, _groups(np.random.default_rng(1), 6, 6000, shape=2.5))
    assert c.ks > 5 * c.ks_floor and c.l1 > 1.8 * c.l1_floor, c.summary()
    assert c.tail_diff > 5 * c.tail_floor   # the wider P has more mass beyond 2.5 <f>


def test_tail_mass():
    rng = np.random.default_rng(2)
    groups = _groups(rng, 4, 3000)
    c = compare_forces(EDGES, P_GAMMA, groups, tail=2.5)
    # density at bin centres integrated on bins of 0.025: error O(h^2 P'') ~ 1e-5
    assert abs(c.tail_theory - st.gamma.sf(2.5, SHAPE, scale=1.0 / SHAPE)) < 1e-4
    pooled = np.concatenate(groups)
    assert c.tail_packing == np.mean(pooled / pooled.mean() > 2.5)
    assert c.tail_diff == c.tail_packing - c.tail_theory
    # the theory's overflow (mass beyond the grid) belongs to the tail
    c2 = compare_forces(EDGES, P_GAMMA, groups, p_overflow=0.01)
    assert math.isclose(c2.tail_theory, c.tail_theory + 0.01, rel_tol=1e-12)
    # the jackknife error of the tail is about the binomial one for iid forces.  With 4 groups
    # the jackknife has 3 degrees of freedom, so the ratio scatters like sqrt(chi2_3 / 3):
    # 0.4 and 2.5 are its 7.7 % and 99.97 % points (measured over 20 seeds: 0.90 +- 0.36,
    # 0.37-1.80).  The bound catches an error off by a factor of a few (e.g. a variance taken
    # for a standard deviation), not a 30 % mistake
    binom = math.sqrt(c.tail_packing * (1 - c.tail_packing) / pooled.size)
    assert 0.4 < c.tail_packing_err / binom < 2.5


def test_splits_and_single_packing():
    assert len(_splits(6)) == 10 and len(_splits(7)) == 35 and len(_splits(14)) == 64
    for m in (4, 5, 6):
        halves = _splits(m)
        assert len(set(halves)) == len(halves)  # each split once
    c = compare_forces(EDGES, P_GAMMA, [np.random.default_rng(3).gamma(3, 1 / 3, 500)])
    assert c.n_splits == 0 and math.isnan(c.ks_floor) and math.isnan(c.ks_err)
    with pytest.raises(InputError, match="one value per bin"):
        compare_forces(EDGES, P_GAMMA[:-1], [np.ones(10)])
    with pytest.raises(InputError, match="no Z = 4 grains"):
        compare_forces(EDGES, P_GAMMA, [np.zeros(0)])


@pytest.fixture(scope="module")
def small_table(periodic_256, periodic_256_low):
    return theory_table([periodic_256, periodic_256_low], samples=20_000, max_iter=3, seed=1)


def test_theory_table_structure(small_table):
    t = small_table
    assert [(c.fabric, c.weighting) for c in t.cells] == [
        ("isotropic", "sampled"), ("isotropic", "matched"), ("packings", "sampled"),
        ("packings", "matched")]
    assert t.cell("packings", "matched").result.fabric == "rows"
    assert t.cell("isotropic", "sampled").result.fabric == "isotropic"
    with pytest.raises(InputError, match=r"no cell \('packings', 'flat'\)"):
        t.cell("packings", "flat")
    for c in t.cells:
        # two packings: each cut into 4 strips along x, 8 units, C(8, 4) / 2 = 35 half-splits
        assert c.comparison.n_packings == 8 and c.comparison.n_splits == 35
        assert c.comparison.n_forces == t.n_forces and c.result.fabric_weight == c.weighting
        assert np.isfinite(c.comparison.ks) and c.comparison.ks_floor == t.ks_floor
    # the packings' fabric as the kernel sees it (each row once) equals the table's moments
    pm = t.cell("packings", "sampled").result.fabric_sampled
    assert np.allclose(pm, t.packing_fabric_moments, atol=5 * np.max(
        t.cell("packings", "sampled").result.fabric_sampled_err))
    lines = t.lines()
    assert "noise floor" in lines[1] and lines[8].lstrip().startswith("Gamma")
    # every cell is tested against the Gamma baseline on the same units, and says so in words
    for c in t.cells:
        d = c.vs_baseline
        assert d.a == c.comparison.ks and d.b == t.baseline.ks and d.dof == 7
        assert c.fits == (d.verdict == "a closer" and -d.diff > t.ks_floor)
        assert c.verdict.startswith("fits" if c.fits else "does not fit")
        assert any(ln.strip() == f"{c.fabric} {c.weighting}: {c.verdict}" for ln in lines)
    assert len(t.pairs) == 6 and t.baseline.n_packings == 8
    assert t.gap_law["n"] > 0 and 0 < t.gap_law["min"] < math.pi / 2
    # the isotropic fabric's gap spread in closed form: theta_min + (2 pi - 4 theta_min) Beta(1,
    # 3), variance (2 pi / 3)^2 * 3/80 = pi^2/60 at theta_min = pi/3 (5 batch-mean errors)
    iso = t.cell("isotropic", "matched").result
    assert abs(iso.fabric_sampled[3] - math.pi ** 2 / 60) < 5 * iso.fabric_sampled_err[3]
    s = json.loads(json.dumps(t.summary()))
    assert len(s["cells"]) == 4 and {"ks", "ks_floor", "tail_diff", "fabric_moments", "fits",
                                     "verdict", "vs_baseline"} <= set(s["cells"][0])
    assert s["baseline"]["name"] == "gamma" and len(s["pairs"]) == 6
    # the own-fabric matched cell through the closure test, with both P's in Upsilon
    assert [c.p_source for c in t.closure] == ["fixed_point", "packings"]
    assert all(c.n_packings == 8 and c.n_grains > 0 for c in t.closure)
    assert [c["p_source"] for c in s["closure"]] == ["fixed_point", "packings"]
    assert sum("closure test (packings matched)" in ln for ln in lines) == 2
    assert s["pairs"][0]["cell_a"] == ["isotropic", "sampled"]
    with pytest.raises(InputError, match="sets fabric_weight itself"):
        theory_table([], fabric_weight="matched")


def test_cli_recursion_table(tmp_path, capsys, periodic_256, periodic_256_low):
    from hgrain.cli import main

    for k, p in enumerate((periodic_256, periodic_256_low)):
        p.save(tmp_path / f"packing-{k}.npz")
    rc = main(["recursion", "--fabric", str(tmp_path), "--samples", "20000", "--max-iter", "2",
               "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc in (0, 1) and len(data["cells"]) == 4 and data["n_packings"] == 8
    rc = main(["recursion", "--fabric", str(tmp_path), "--samples", "20000", "--max-iter", "2"])
    out = capsys.readouterr().out
    assert "noise floor" in out and out.count("matched") >= 2
    assert main(["recursion", "--fabric", str(tmp_path), "--fne", "-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--fne must be >= 0, got -1" in err


def test_strips_of_one_packing(periodic_256, periodic_256_low):
    """One packing cut into strips gives units (and so a floor); the pooled comparison itself
    does not depend on the cut."""
    from entropy.compare import z4_groups

    f1, a1, n1 = z4_groups([periodic_256_low], strips=1)
    f4, a4, n4 = z4_groups([periodic_256_low], strips=4)
    assert len(f1) == 1 and len(f4) == 4 and n1 == n4
    assert np.array_equal(np.sort(np.concatenate(f4)), np.sort(f1[0]))
    assert sum(a.shape[0] for a in a4) == a1[0].shape[0]
    assert len(z4_groups([periodic_256, periodic_256_low])[0]) == 8   # the default
    assert len(z4_groups([periodic_256] * 4)[0]) == 4                 # >= 4 packings: as they are
    c1 = compare_forces(EDGES, P_GAMMA, f1)
    c4 = compare_forces(EDGES, P_GAMMA, f4)
    assert math.isclose(c1.ks, c4.ks, rel_tol=1e-12) and math.isnan(c1.ks_floor)
    assert c4.ks_floor > 0
    with pytest.raises(InputError, match="strips must be an integer >= 1"):
        z4_groups([periodic_256], strips=0)


def test_theory_table_with_the_force_network_ensemble(periodic_256):
    """fne_samples > 0 adds the ensemble on the packings' own network as a second baseline:
    every cell is tested against it too, and fits only where it beats both."""
    t = theory_table([periodic_256], samples=20_000, max_iter=2, seed=2, fne_samples=10)
    assert t.fne.n_sampled == 1 and t.fne.comparison.n_packings == 8
    assert any(ln.lstrip().startswith("FNE") for ln in t.lines())
    for c in t.cells:
        assert c.vs_fne.b == t.fne.comparison.ks and c.vs_fne.a == c.comparison.ks
        if c.fits:
            assert c.vs_fne.verdict == "a closer" and c.vs_baseline.verdict == "a closer"
    s = json.loads(json.dumps(t.summary()))
    assert s["fne"]["n_sampled"] == 1 and s["cells"][0]["vs_fne"]["metric"] == "ks"
    with pytest.raises(InputError, match="fne_samples must be >= 0"):
        theory_table([periodic_256], fne_samples=-1)
