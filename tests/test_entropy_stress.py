"""entropy.stress: the packings' mean loads, the load test and the tensor β fit.

The independent routes: the mean loads against their definition computed plainly from the Z = 4
grains' forces and angles; the fit against grains drawn from a recursion solved at a known β
(the fit must find that β again, and β = 0 for grains drawn at β = 0); the load test against
the same draws (it accepts the β they were drawn at and rejects β = 0 where the draws carry a
stress).
"""

from __future__ import annotations

import numpy as np
import pytest

import entropy
from entropy.compare import z4_groups
from packing.validation import InputError

SAMPLES = 200_000          # recursion samples per iteration: loads to ~2e-3 (err ~ 0.6/sqrt(ess))
BETA_DEV = 0.25            # a deviatoric stress well resolved by the draws below
BETA_STAR = (BETA_DEV, -BETA_DEV)   # (R - 1 ~ 0.08 against errors ~ 3e-3)
UNITS, PER_UNIT = 20, 2000  # draws: 40 000 grains, loads to ~4e-3, beta to ~0.03


@pytest.fixture(scope="module")
def at_star():
    return entropy.solve_recursion(samples=SAMPLES, beta=BETA_STAR, keep=200_000, seed=5)


@pytest.fixture(scope="module")
def at_zero():
    return entropy.solve_recursion(samples=SAMPLES, keep=200_000, seed=6)


def _draws(result, seed):
    """Unit sums of grains drawn from the solution's weighted samples (with replacement)."""
    rng = np.random.default_rng(seed)
    w = np.asarray(result.weights) / np.sum(result.weights)
    rows = []
    for _ in range(UNITS):
        idx = rng.choice(w.size, size=PER_UNIT, p=w)
        g, f = result.g[idx], result.forces[idx]
        rows.append((g[:, 0].sum(), g[:, 1].sum(), f.sum(), PER_UNIT))
    return entropy.MeanLoads.from_unit_sums(rows)


def test_recursion_loads_are_the_weighted_mean_of_its_samples(at_star):
    # with every sample kept the step's load accumulators and the kept samples are the same sums
    res = entropy.solve_recursion(samples=20_000, beta=BETA_STAR, keep=10 ** 6, seed=2)
    w = res.weights / res.weights.sum()
    unit = w @ res.forces.mean(axis=1)     # the step's own mean force
    np.testing.assert_allclose(res.loads, w @ res.g[:, :2] / unit, rtol=1e-12)
    # the batch-mean error against the delta-method error over an effective sample size of
    # independent grains: loads_per_set = 8 loads share each angle set, so the batch error is
    # the larger, and not by more than sqrt(8)
    ess = 1.0 / np.sum(w ** 2)
    resid = res.g[:, :2] / unit - res.loads[None, :] * res.forces.mean(axis=1)[:, None] / unit
    naive = np.sqrt(w @ resid ** 2 / ess)
    assert np.all(res.loads_err >= 0.8 * naive) and np.all(res.loads_err <= 4.0 * naive), \
        (res.loads_err, naive)
    assert np.all(np.isfinite(at_star.loads)) and at_star.summary()["loads"] == list(at_star.loads)


def test_recursion_loads_are_saved_and_old_files_read_nan(tmp_path, at_star):
    at_star.save(tmp_path / "r.npz")
    back = entropy.RecursionResult.load(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.loads, at_star.loads)
    np.testing.assert_array_equal(back.loads_cov, at_star.loads_cov)
    z = dict(np.load(tmp_path / "r.npz"))
    del z["loads"], z["loads_cov"]
    z["version"] = np.array(3)
    np.savez(tmp_path / "old.npz", **z)
    old = entropy.RecursionResult.load(tmp_path / "old.npz")
    assert np.all(np.isnan(old.loads)) and np.all(np.isnan(old.loads_cov))
    with pytest.raises(InputError, match="no mean loads"):
        entropy.load_test(old, _draws(at_star, 1))


def test_mean_loads_follow_their_definition(periodic_256):
    packs = [periodic_256, periodic_256]
    got = entropy.mean_loads(packs, strips=1)
    fs, angs, _ = z4_groups(packs)
    f = np.concatenate(fs).reshape(-1, 4)
    th = np.concatenate(angs)
    unit = f.mean()
    want = [0.5 * np.mean(np.sum(f * np.abs(np.cos(th)), axis=1)) / unit,
            0.5 * np.mean(np.sum(f * np.abs(np.sin(th)), axis=1)) / unit]
    np.testing.assert_allclose(got.loads, want, rtol=1e-12)
    assert got.ratio == pytest.approx(want[1] / want[0], rel=1e-12)
    assert got.n_grains == f.shape[0]
    # two copies of one packing: every jackknife replicate is the full estimate
    np.testing.assert_allclose(got.cov, 0.0, atol=1e-24)


def test_halves_partition_the_units():
    rng = np.random.default_rng(0)
    sums = np.column_stack([rng.uniform(50, 60, 9), rng.uniform(55, 65, 9),
                            rng.uniform(180, 200, 9), np.full(9, 40.0)])
    ml = entropy.MeanLoads.from_unit_sums(sums)
    a, b = ml.halves()
    assert a.n_units == 5 and b.n_units == 4
    np.testing.assert_array_equal(np.vstack([a.unit_sums, b.unit_sums]),
                                  sums[np.r_[0:9:2, 1:9:2]])
    one = ml.subset([3])
    unit_f = sums[3, 2] / (4 * sums[3, 3])
    np.testing.assert_allclose(one.loads, sums[3, :2] / sums[3, 3] / unit_f, rtol=1e-14)
    assert np.all(np.isnan(one.cov))
    with pytest.raises(InputError, match="at least 4 units"):
        ml.subset([0, 1, 2]).halves()


def test_load_test_accepts_the_drawn_beta_and_rejects_beta_zero(at_star, at_zero):
    target = _draws(at_star, 11)
    ok = entropy.load_test(at_star, target)
    assert not ok.rejected, ok.message
    bad = entropy.load_test(at_zero, target)
    # at_zero misses the loads by ~0.1 against errors ~4e-3
    assert bad.rejected and bad.p_value < 1e-6, bad.message
    assert "rejects" in bad.message and bad.summary()["rejected"]


def test_fit_finds_the_beta_the_grains_were_drawn_at(at_star):
    target = _draws(at_star, 12)
    fit = entropy.fit_beta("isotropic", target, samples=SAMPLES, seed=7)
    assert fit.converged, fit.message
    # the fitted beta carries the target's load ratio ...
    r = fit.result.loads[1] / fit.result.loads[0]
    assert abs(r - target.ratio) <= max(fit.tol, 3 * target.ratio_err)
    # ... and is the (deviatoric) beta of the draws: within the fit's error plus that of the
    # solution the draws came from (its own Monte Carlo error of R), 4 sigma
    src = entropy.stress._ratio(at_star)[1] / abs(fit.slope)
    assert abs(fit.beta_dev - BETA_DEV) <= 4 * np.hypot(fit.beta_dev_err, src), \
        (fit.beta_dev, fit.beta_dev_err, src)
    assert fit.beta == (fit.beta_dev, -fit.beta_dev) and 0 < fit.beta_dev_err < 0.1
    assert fit.history.shape == (fit.iterations, 3)
    # the loads it was not fitted to: another draw, and the sum <w_x> + <w_y> in both
    assert not entropy.load_test(fit.result, _draws(at_star, 13)).rejected


def test_fit_to_grains_without_a_stress_is_beta_zero(at_zero):
    fit = entropy.fit_beta("isotropic", _draws(at_zero, 14), samples=SAMPLES, seed=8)
    assert fit.converged, fit.message
    src = entropy.stress._ratio(at_zero)[1] / abs(fit.slope)
    assert abs(fit.beta_dev) <= 4 * np.hypot(fit.beta_dev_err, src), \
        (fit.beta_dev, fit.beta_dev_err)


def test_fit_statuses(at_star):
    target = _draws(at_star, 15)
    short = entropy.fit_beta("isotropic", target, samples=SAMPLES, seed=7, max_iter=1)
    assert short.status is entropy.BetaFitStatus.MAX_ITER and not short.converged
    assert short.iterations == 1 and "max_iter" in short.message
    failed = entropy.fit_beta("isotropic", target, samples=SAMPLES, seed=7,
                              recursion_max_iter=1)
    assert failed.status is entropy.BetaFitStatus.RECURSION_FAILED
    assert "did not converge" in failed.message


@pytest.mark.parametrize("call, match", [
    (lambda t, r: entropy.load_test(r, (1.2, 1.3)), "target must be an entropy.MeanLoads"),
    (lambda t, r: entropy.load_test("x", t), "result must be an entropy.RecursionResult"),
    (lambda t, r: entropy.load_test(r, t, level=1.5), "level"),
    (lambda t, r: entropy.load_test(r, t.subset([0])), "finite covariance"),
    (lambda t, r: entropy.fit_beta("isotropic", t, tol=-1.0), "tol must be > 0"),
    (lambda t, r: entropy.fit_beta("isotropic", t, max_iter=0), "max_iter"),
    (lambda t, r: entropy.fit_beta("isotropic", t, beta_iso=float("nan")), "beta_iso"),
    (lambda t, r: entropy.MeanLoads.from_unit_sums([[1.0, 1.0, -4.0, 1.0]]), "must be >= 0"),
    (lambda t, r: entropy.MeanLoads.from_unit_sums([[1.0, 1.0, 4.0]]), r"shape \(n, 4\)"),
    (lambda t, r: entropy.MeanLoads.from_unit_sums([[0.0, 0.0, 0.0, 0.0]]), "no Z = 4 grain"),
])
def test_bad_input_is_one_line(at_star, call, match):
    with pytest.raises(InputError, match=match) as info:
        call(_draws(at_star, 16), at_star)
    assert "\n" not in str(info.value)


def test_beta_comparison_from_the_cli_on_an_isotropic_packing(tmp_path, capsys, periodic_256):
    import json

    from hgrain.cli import main

    path = tmp_path / "p.npz"
    periodic_256.save(path)
    rc = main(["recursion", "--fabric", str(path), "--fit-beta", "--samples", str(SAMPLES),
               "--seed", "3", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc == (0 if data["fit"]["converged"] else 1)
    # one packing: 8 strips as the units (z4_groups), 4 to fit on and 4 to test on
    assert data["loads"]["n_units"] == 8
    assert data["fit_half"]["n_units"] == data["test_half"]["n_units"] == 4
    # an isotropic packing: beta = 0 is not rejected, so the comparison cannot separate
    assert not data["test_zero"]["rejected"], data["test_zero"]["message"]
    assert not data["separated"]
    for argv, match in ((["--fabric", "isotropic", "--fit-beta"], "needs packings"),
                        (["--fabric", str(path), "--fit-beta", "--beta", "0.1", "0"],
                         "cannot be combined with --beta")):
        assert main(["recursion", *argv]) == 2
        err = capsys.readouterr().err
        assert match in err and len(err.strip().splitlines()) == 1


def test_compare_loads_holds_the_loads_in_units_of_their_mean(at_zero, periodic_256):
    cmp = entropy.compare_loads(at_zero, [periodic_256], axis="y", strips=4)
    fs, angs, n = z4_groups([periodic_256], strips=4)
    f = np.concatenate(fs).reshape(-1, 4)
    wy = 0.5 * np.sum(f * np.abs(np.sin(np.concatenate(angs))), axis=1)
    np.testing.assert_allclose(np.sort(cmp.forces), np.sort(wy / wy.mean()), rtol=1e-12)
    assert cmp.n_grains == n and cmp.n_packings == 4
    # the theory's histogram is a density of its kept samples' w_y / <w_y>, mass 1 in all
    h = np.diff(cmp.edges)
    assert np.sum(cmp.p_theory * h) == pytest.approx(1.0, abs=1e-3)
    mean = np.sum(cmp.f * cmp.p_theory * h)
    assert mean == pytest.approx(1.0, abs=0.01)      # bin centres: O(h) from the exact 1
    assert np.all(cmp.p_theory_err[cmp.p_theory > 0] > 0)
    with pytest.raises(InputError, match="axis must be one of"):
        entropy.compare_loads(at_zero, [periodic_256], axis="z")
