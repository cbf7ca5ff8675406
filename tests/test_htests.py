"""The H-theorem check's statistics: it must pass on constant H and fail on a built change."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

import packing
from entropy import check_htheorem, compare_pf, solve_recursion
from entropy.htests.constancy import constancy_test
from entropy.htests.check import spaced_layers
from entropy.closure import ClosureVerdict
from entropy.htests.layers import LayerSample, layer_theory
from entropy.htests.walls import fold_lines, lines_of, wall_profile
from packing import InputError
from packing.scene import box_for


def test_spaced_layers_share_no_grains():
    x = np.linspace(0, 10, 101)[:-1]
    k = spaced_layers(x, 1.4, period=10.0)
    d = np.diff(x[k])
    assert np.all(d >= 1.4 - 1e-12) and (x[k[0]] + 10 - x[k[-1]]) >= 1.4 - 1e-12


# -- on packings ------------------------------------------------------------------------------



@pytest.fixture(scope="module")
def periodic_ensemble():
    return [packing.jam(packing.Scene(n=512, pressure=1e-4, seed=s)) for s in range(1, 7)]


@pytest.fixture(scope="module")
def two_halves():
    """Periodic packings whose left half holds the 1:1.4 mixture and right half equal disks
    (which order into hexagonal patches): a fabric, and so an H, that changes along x."""
    out = []
    n = 1024
    # ten packings: the ordered half has few Z = 4 grains per layer, and with six packings its
    # jackknife errors (0.4-0.6 nats) left the step at the edge of detection (chi^2 p ~ 0.08)
    for s in range(1, 11):
        rng = np.random.default_rng(100 + s)
        Lx, Ly = box_for(np.where(np.arange(n) < n // 2, 1.0, 1.4), 0.80, 2.0)
        x = rng.random((n, 2)) * [Lx, Ly]
        d = np.where(x[:, 0] < Lx / 2, np.where(rng.random(n) < 0.5, 1.0, 1.4), 1.0)
        # the scaled contact law, with which these ten were made when the test was written:
        # under the default law FIRE's Euler form stalls for seeds 2 and 10 at
        # max|F|/<f> ≈ 2.4e-8 (a slow mode of the ordered half, 50x above the double-precision
        # floor); the Verlet form converges both (7e-10 and 1e-9 in 32 550 and 107 032 steps,
        # BENCHMARKS.md, before its f_alpha = 0.8)
        out.append(packing.jam(packing.Scene(n=n, pressure=1e-4, seed=s, aspect=2.0,
                                             contact_law="harmonic_scaled"),
                               positions=x, box=(Lx, Ly), diameters=d))
    return out


def test_bulk_of_periodic_packings_is_consistent_with_constant_h(periodic_ensemble):
    assert all(p.converged for p in periodic_ensemble)
    hc = check_htheorem(periodic_ensemble)
    assert hc.bulk.dof + 1 >= 8                     # one layer per largest diameter
    assert np.all(np.diff(hc.bulk.x) >= hc.spacing - 1e-9)
    assert np.all(np.isfinite(hc.bulk.h)) and np.all(hc.bulk.h_err > 0)
    assert hc.consistent_with_zero, hc.summary()


def test_two_differently_prepared_halves_are_found(two_halves):
    assert all(p.converged for p in two_halves)
    hc = check_htheorem(two_halves)
    s = hc.summary()
    assert not hc.consistent_with_zero, s
    assert not hc.bulk.constant  # the chi^2 test sees the step
    # and the ordered (right) half has the larger H: its angles concentrate
    x, h = hc.bulk.x, hc.bulk.h
    L = two_halves[0].box.Lx
    right = (x > 0.6 * L) & (x < 0.9 * L)
    left = (x > 0.1 * L) & (x < 0.4 * L)
    assert h[right].mean() > h[left].mean()


def test_theory_against_packings(periodic_ensemble):
    res = solve_recursion(samples=400_000, seed=3, max_iter=30)
    cmp = compare_pf(res, periodic_ensemble)
    # the packing histogram integrates to the fraction of forces inside the theory's range
    h = np.diff(cmp.edges)
    assert abs(np.sum(cmp.p_packing * h) - 1) < 1e-3
    np.testing.assert_allclose(cmp.forces.mean(), 1.0, rtol=1e-12)
    # the paper's claim, measured: the KS distance between theory and Z = 4 forces is a few
    # percent (0.030 +- 0.003 for 6 x N = 1024 at p = 1e-5); well below the 0.1 that an
    # exponential P(f) would give against the same data
    assert cmp.ks < 0.06
    exp_cdf = 1 - np.exp(-np.sort(cmp.forces))
    emp = np.arange(1, cmp.n_forces + 1) / cmp.n_forces
    assert np.max(np.abs(emp - exp_cdf)) > 2 * cmp.ks
    assert np.isfinite(cmp.ks_err) and np.isfinite(cmp.l1_err)


def test_too_few_packings_are_refused(periodic_ensemble):
    # with 3 jackknife groups the per-layer errors are themselves so uncertain that constant H
    # fails the chi^2 test (benchmarks/hcheck.py); the check refuses rather than mislead
    with pytest.raises(InputError, match="at least 5 packings"):
        check_htheorem(periodic_ensemble[:3])


# -- the wall profile: its verdict can come out either way --------------------------------------



def _walled_lines(n=53, step=1.4, err=0.07, excess=None, seed=0):
    """Lines (j + 1/2) L / n of a walled box: rank from the nearest wall, distance, built H with
    Gaussian errors (the error of one line at 20 packings of N = 4096, 0.07 nats)."""
    rng = np.random.default_rng(seed)
    L = n * step
    j = np.arange(n)
    x = (j + 0.5) * step
    rank = np.minimum(j, n - 1 - j)
    d = np.minimum(x, L - x)
    h = -1.85 + rng.normal(0.0, err, n)
    if excess is not None:
        h = h + excess(d)
    return rank, d, h, np.full(n, err)


def test_folding_is_the_plain_weighted_mean_of_mirror_lines():
    rng = np.random.default_rng(4)
    rank, d, h, _ = _walled_lines(n=12)
    e = rng.uniform(0.03, 0.1, rank.size)
    rk, dm, hm, em, nl = fold_lines(rank, d, h, e)
    assert rk.tolist() == list(range(6)) and nl.tolist() == [2] * 6
    for k in range(6):
        i, j = k, 11 - k              # the mirror pair of rank k
        w = np.array([e[i] ** -2, e[j] ** -2])
        np.testing.assert_allclose(hm[k], (w[0] * h[i] + w[1] * h[j]) / w.sum(), rtol=1e-13)
        np.testing.assert_allclose(em[k], w.sum() ** -0.5, rtol=1e-13)
        np.testing.assert_allclose(dm[k], d[i], rtol=1e-13)


def test_a_built_wall_layer_is_found_where_the_all_layer_chi2_dilutes_it():
    # the measured case in miniature: only the line next to each wall is raised by 0.25 nats
    # (3.5 sigma per line), 51 flat lines.  Expected: the near-wall test (3 ranks, the pair
    # at the wall at 0.25 / sqrt(0.05^2 + 0.014^2) = 4.8 sigma; chi^2 on 3 dof) rejects in
    # about 96 % of the data sets (193 of these 200); the chi^2 over all 53 lines (two excess
    # terms of 12 among 52 dof) in about a third (72 of 200).
    def excess(d):
        return np.where(d < 1.0, 0.25, 0.0)
    found = diluted = 0
    for seed in range(200):
        rank, d, h, e = _walled_lines(excess=excess, seed=seed)
        wp = wall_profile(rank, d, h, e, n_packings=20)
        found += wp.wall_effect
        diluted += not constancy_test(np.arange(d.size), h, e).constant
    assert found >= 180, found          # 5 binomial sigma below the expected 192
    assert diluted <= 100, diluted      # the all-layer test misses it more often than not
    wp = wall_profile(*_walled_lines(excess=excess, seed=1), n_packings=20)
    assert wp.reach_low < 1.0 < wp.reach < 3.0   # back at the bulk by the second line
    assert wp.fit_amplitude > 3 * wp.fit_amplitude_err


def test_no_wall_effect_passes_at_the_nominal_rate():
    # flat H: the near-wall test at alpha = 1 % should reject about 1 % of 400 data sets;
    # Binomial(400, 0.01) exceeds 10 with probability < 0.3 %
    rejected = sum(wall_profile(*_walled_lines(seed=s)).wall_effect for s in range(400))
    assert rejected <= 10, rejected


def test_the_profile_fit_recovers_a_built_exponential():
    # noise-free H = Hb + A exp(-(d - d0)/l) on lines every 0.7 diameters: the chi^2 scan's grid
    # (400 log steps over four decades, 2.3 % apart) bounds the error of l; Hb and A are then
    # exact for that l up to its grid step
    rank, d, _, e = _walled_lines(n=81, step=0.7, err=0.05)
    d0 = d.min()
    h = -1.8 + 0.3 * np.exp(-(d - d0) / 2.0)
    wp = wall_profile(rank, d, h, e)
    assert not wp.fit_length_is_bound
    np.testing.assert_allclose(wp.fit_length, 2.0, rtol=0.025)
    np.testing.assert_allclose(wp.fit_amplitude, 0.3, rtol=0.01)
    np.testing.assert_allclose(wp.fit_bulk, -1.8, atol=1e-3)
    # a step confined to the first rank: l is reported as an upper bound below the spacing
    h = -1.8 + np.where(rank == 0, 0.3, 0.0)
    wp = wall_profile(rank, d, h, e)
    assert wp.fit_length_is_bound and wp.fit_length < 0.7


def test_packings_for_scales_the_errors_as_one_over_sqrt_packings():
    wp = wall_profile(*_walled_lines(seed=3), n_packings=20)
    # (z_0.995 + z_0.8) sqrt(e0^2 + e_ref^2), e0 = 0.07 / sqrt(2) for the two lines of rank 0
    e_ref = wp.reference_err
    np.testing.assert_allclose(wp.resolvable, (2.5758 + 0.8416) * np.hypot(0.07 / 2 ** 0.5,
                                                                          e_ref), rtol=1e-4)
    assert wp.packings_for(wp.resolvable) == 20
    assert wp.packings_for(wp.resolvable / 2) == 80


@pytest.mark.parametrize("kw, words", [
    (dict(reference=100.0), "at least 2 reference ranks"),
    (dict(reference=0.1), "first rank"),
    (dict(near=0.0), "near must be > 0"),
    (dict(alpha=0.0), "alpha"),
])
def test_wall_profile_bad_input(kw, words):
    with pytest.raises(InputError, match=words):
        wall_profile(*_walled_lines(), **kw)


def test_a_periodic_ensemble_folded_about_its_edges_shows_no_wall(periodic_ensemble):
    # translation symmetry: folding a periodic box's lines about x = 0 and x = L as if there
    # were walls must find no "wall effect" (the case without one, on packings)
    import stats

    le = stats.layer_entropy(periodic_ensemble, n_layers=18, bulk=None)
    rank, d = lines_of(le, periodic_ensemble[0].box.Lx)
    wp = wall_profile(rank, d, le.H, le.H_err, n_packings=le.n_packings)
    assert not wp.wall_effect, wp.summary()


# -- layer by layer against the own-fabric theory: its verdict can come out either way ----------



def _draws(step, rng, reweight=None):
    """Independent grain states of the solution's rho(g) from a step's weighted samples, plainly:
    an angle set (its consecutive loads) is accepted with probability W_s / max W, then one of its
    loads with probability w / W_s, so no two states share an angle set.  ``reweight(forces)``
    multiplies the weights: a density that is no longer G Psi Upsilon e^{-beta w}."""
    w = step.weights if reweight is None else step.weights * reweight(step.forces)
    ang = step.g[:, 2:6]
    start = np.r_[True, np.any(ang[1:] != ang[:-1], axis=1)]
    first = np.flatnonzero(start)
    W = np.add.reduceat(w, first)
    acc = np.flatnonzero(rng.random(W.size) * W.max() < W)
    picked = []
    for s in acc:
        lo = first[s]
        hi = first[s + 1] if s + 1 < first.size else w.size
        c = np.cumsum(w[lo:hi])
        picked.append(lo + min(int(np.searchsorted(c, rng.random() * c[-1], side="right")),
                               hi - lo - 1))
    idx = rng.permutation(np.array(picked))
    return step.forces[idx], ang[idx]


@pytest.fixture(scope="module")
def theory_pool():
    """The isotropic solution and 1.5e6 further weighted samples at its P (one weight scale)."""
    from entropy import recursion_step

    iso = solve_recursion(samples=300_000, seed=1, max_iter=30)
    step = recursion_step(iso.p, samples=1_500_000, keep=1_500_000, seed=5)
    return iso, step


def _layers(F, T, n=250, m=3):
    # 10 replicate groups, as 10 packings would give
    return [LayerSample(float(j), F[j * n:(j + 1) * n], T[j * n:(j + 1) * n],
                        np.arange(n, dtype=np.int64) % 10) for j in range(m)]


THEORY = dict(gap_min=0.95 * np.pi / 3, recursion_samples=300_000, replicates=10)


def test_states_drawn_from_the_theory_pass_the_layer_comparison(theory_pool):
    # every layer's rho_j IS the equilibrium form (drawn from the isotropic solution, whose
    # matched own-fabric solution is the same rho), so D_j = 0 in expectation; at fixed seeds
    # the verdict is deterministic (measured: the normal scores' chi^2 p = 0.47 here; a pass
    # has probability 98 %, both tests at 1 %)
    iso, step = theory_pool
    assert iso.converged
    F, T = _draws(step, np.random.default_rng(0))
    lt = layer_theory(_layers(F, T), **THEORY)
    assert lt.dof == 3 and np.all(lt.recursion_converged)
    assert np.all(lt.n == 250) and np.all(lt.diff_err > lt.h_err)
    assert lt.consistent, lt.summary()
    # and the first-order test agrees, with either P in Upsilon
    for src, test in lt.closure.items():
        assert test.verdict is ClosureVerdict.CONSISTENT, (src, test.message)
        assert test.n_grains.tolist() == lt.n.tolist() and test.n_units == 10


def test_a_density_reweighted_off_the_equilibrium_form_fails_it(theory_pool):
    # the same draws reweighted by exp(-10 CV^2) of each grain's four forces: forces inside a
    # grain made more equal than G Psi Upsilon allows at that fabric.  The theorem says H is
    # then above the fabric's minimum: measured D_j > 0 in every layer at z = 2.4 to 3.9
    # per layer of 250 grains; over three layers the normal scores' chi^2 gives p = 2.4e-4
    # (sum z^2 = 30.0; with 10 groups a z of 3.9 is less extreme than the normal's tail says)
    # and the max-|z| rule p = 0.009 (the pass above: p = 0.47)
    _, step = theory_pool
    F, T = _draws(step, np.random.default_rng(0),
                  reweight=lambda f: np.exp(-10.0 * f.var(axis=1) / f.mean(axis=1) ** 2))
    lt = layer_theory(_layers(F, T), **THEORY)
    assert not lt.consistent, lt.summary()
    assert np.all(lt.diff > 0)               # H above the theory's minimum in every layer
    # the first-order test sees the same departure: forces within a grain more equal than
    # the theory's law put the splits along the cone in its middle deciles (outer share < 1)
    test = lt.closure["fixed_point"]
    assert test.verdict is ClosureVerdict.REJECTS, test.message
    assert test.split.outer < 1 - 3 * test.split.outer_err, test.message


def test_layer_theory_bad_input():
    with pytest.raises(InputError, match="at least one layer"):
        layer_theory([])
    tiny = LayerSample(0.0, np.ones((5, 4)), np.zeros((5, 4)), np.zeros(5, np.int64))
    with pytest.raises(InputError, match="no layer has enough"):
        layer_theory([tiny])
    with pytest.raises(InputError, match="slab must be >= 1"):
        layer_theory([tiny], slab=0)


@pytest.mark.slow
def test_the_split_half_calibration_keeps_both_verdicts(theory_pool):
    # calibrate=True replaces the conservative sigma_j by the spread of D_j between the even and
    # odd replicate groups.  Measured on four layers of 300 grains: c = 0.56 +- 0.40 for states
    # of the theory (they share their angle sets with the theory, as a layer does), F(4, 4)
    # p = 0.97; the reweighted states keep failing (p ~ 1e-3), now with z of 5 to 11
    _, step = theory_pool
    def reweight(f):
        return np.exp(-10.0 * f.var(axis=1) / f.mean(axis=1) ** 2)
    for rw, passes in ((None, True), (reweight, False)):
        F, T = _draws(step, np.random.default_rng(0), reweight=rw)
        lt = layer_theory(_layers(F, T, n=300, m=4), calibrate=True, **THEORY)
        assert 0 < lt.calibration < 2 and np.isfinite(lt.calibration_err)
        assert lt.consistent == passes, lt.summary()


def _grouped_lines(excess=None, seed=0, G=20, sd_group=0.07 * 20 ** 0.5, shared=0.0):
    """Walled lines whose H is the mean of G packing-group values, with their delete-one-group
    replicates (leave-one-out means), as LayerEntropy.H_replicates holds them.  ``shared``: a
    per-group offset common to every line (a packing-level fluctuation)."""
    rng = np.random.default_rng(seed)
    rank, d, _, _ = _walled_lines()
    vals = -1.85 + rng.normal(0.0, sd_group, (rank.size, G)) + shared * rng.normal(size=G)
    if excess is not None:
        vals = vals + excess(d)[:, None]
    h = vals.mean(axis=1)
    rep = (vals.sum(axis=1, keepdims=True) - vals) / (G - 1)
    err = np.sqrt((G - 1) / G * np.sum((rep - rep.mean(axis=1, keepdims=True)) ** 2, axis=1))
    return rank, d, h, err, rep


def test_jackknife_profile_errors_include_correlations_between_lines():
    # 20 packings, one jackknife group each.
    # a packing-level offset shared by every line moves the reference with the wall ranks: it
    # inflates each line's own error but cancels in rank - reference, which the jackknife of
    # the difference sees (the independent-lines formula cannot)
    rank, d, h, e, rep = _grouped_lines(seed=5, shared=0.3)
    wp_ind = wall_profile(rank, d, h, e)
    wp_jk = wall_profile(rank, d, h, e, replicates=rep)
    assert wp_jk.near_test == "hotelling" and wp_ind.near_test == "chi2"
    # the shared offset (0.3 / sqrt(G) = 0.067 per line) is as large as each line's own 0.07:
    # sqrt(0.07^2 + 0.067^2) = 0.097 expected
    assert np.median(e) > 0.085
    # rank 0 - reference: the offset cancels, leaving 0.07 / sqrt 2 (two lines) and the
    # reference's 0.07 / sqrt 28: 0.051 expected (a 20-group jackknife is good to ~16 %), while
    # the independent-lines formula adds the offset: sqrt(0.097^2 / 2 + 0.097^2 / 28) = 0.071
    r0 = wp_jk.h[0] - wp_jk.reference
    sd_jk, sd_ind = abs(r0 / wp_jk.z[0]), abs(r0 / wp_ind.z[0])
    assert abs(sd_jk - 0.051) < 0.015 and sd_jk < 0.85 * sd_ind, (sd_jk, sd_ind)
    # two fully correlated lines in one rank keep the error of one line (no 1/sqrt 2)
    rep2 = rep.copy()
    rep2[52] = rep2[0] - h[0] + h[52]              # rank 0's second line moves with the first
    wp2 = wall_profile(rank, d, h, e, replicates=rep2)
    np.testing.assert_allclose(wp2.h_err[0], np.sqrt(19 / 20 * np.sum(
        (rep2[0] - rep2[0].mean()) ** 2)), rtol=1e-10)


def test_hotelling_near_wall_test_both_ways():
    # 20 jackknife groups.  No wall effect: about 1 % of 300 data sets rejected (measured 4;
    # Binomial(300, 0.01) > 9 has p < 0.1 %).  The 0.25-nat step at the wall (3.5 sigma per
    # line): found in 166 of 200 (power 0.83, below the chi^2 test's 0.96: the price of a
    # covariance estimated from 20 groups; with 10 groups, F(3, 7), it falls to 0.68)
    flat = sum(wall_profile(*_grouped_lines(seed=s)[:4],
                            replicates=_grouped_lines(seed=s)[4]).wall_effect
               for s in range(300))
    assert flat <= 9, flat
    def excess(d):
        return np.where(d < 1.0, 0.25, 0.0)
    found = 0
    for s in range(200):
        *a, rep = _grouped_lines(excess=excess, seed=s)
        found += wall_profile(*a, replicates=rep).wall_effect
    assert found >= 150, found          # 3 binomial sigma below the measured 166


# -- the command line -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def walled_dir(tmp_path_factory):
    """Six walled packings of 256 disks (p = 1e-4) in a folder."""
    d = tmp_path_factory.mktemp("walls")
    for s in range(6):
        packing.jam(packing.Scene(n=256, pressure=1e-4, seed=40 + s,
                                  boundary="walls")).save(d / f"p{s}.npz")
    return d


@pytest.mark.slow   # the theory solved per layer twice (~50 s); the CLI has cheaper tests
def test_cli_prints_the_wall_profile_and_the_theory_comparison(walled_dir, capsys):
    import json

    from hgrain.cli import main

    # a box of ~17 diameters: the dH/dx test's bulk layers start 1.5 diameters in
    args = ["htheorem", str(walled_dir), "--recursion-samples", "0", "--bulk", "1.5",
            "--both-axes", "--theory", "--theory-samples", "100000", "--replicates", "4",
            "--theory-beta", "0.1", "-0.1"]
    assert main(args + ["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    w, t = data["wall"], data["theory"]
    assert t["settings"]["beta"] == [0.1, -0.1]      # every layer solved at that beta
    assert w["axes"] == ["x", "y"] and w["n_packings"] == 6
    assert w["n_lines"][0] == 4                      # two walls on each of two axes
    assert w["rank"] == sorted(w["rank"]) and np.all(np.diff(w["d"]) > 0)
    assert isinstance(w["wall_effect"], bool) and 0 <= w["near_pvalue"] <= 1
    assert w["near_test"] == "hotelling"             # replicates came with the layers
    assert t["dof"] == len(t["diff"]) >= 3 and isinstance(t["consistent"], bool)
    np.testing.assert_allclose(np.array(t["H"]) - t["H_theory"], t["diff"], atol=1e-12)
    assert set(data["scope"]) == {"periodic", "walls", "theory"}
    assert main(args[:6] + ["--both-axes"]) == 0
    out = capsys.readouterr().out
    assert "wall profile (x+y" in out and "near-wall test" in out
    assert "--theory" in out                         # points to the test with content
    assert main(["htheorem", str(walled_dir), "--slab", "0"]) == 2
    assert "--slab must be >= 1, got 0" in capsys.readouterr().err


def test_max_z_tail_is_student_t_when_only_the_jackknife_is_noisy():
    # with the whole variance from the jackknife (share 1) z_j is exactly Student's t on G − 1
    # dof; Imhof's integral reproduces scipy's t to quadrature precision (1e-9 relative)
    from entropy.htests.familywise import _p_abs_z

    for c in (0.5, 2.0, 4.55, 6.0):
        for a in (2.0, 5.0, 19.0):
            np.testing.assert_allclose(_p_abs_z(c, 1.0, a, 19.0), 2 * sps.t.sf(c, a),
                                       rtol=1e-9)


def test_max_z_rule_keeps_its_level_with_few_replicate_groups():
    """Null model of the layer-by-layer test: 53 layers, both sides with no true difference,
    σ(H_j) from 6 groups and σ(H_theory,j) from 20 replicates.  At a 1 % level the normal's tail
    (what the rule used before) raises ~20 % false alarms; max_z_test must stay at its level:
    at most 1 % + 3 binomial standard errors (0.9 % on 1000 trials), measured 0.75 %."""
    from entropy.htests.familywise import max_z_test

    rng = np.random.default_rng(7)
    m, g, r, trials, alpha = 53, 6, 20, 1000, 0.01
    new = old = 0
    for _ in range(trials):
        groups = rng.normal(0.0, 1.0, (m, g))
        he = groups.std(1, ddof=1) / np.sqrt(g)            # the mean's jackknife error
        reps = rng.normal(0.0, 0.5 * np.sqrt(r / g), (m, r))
        hte = reps.std(1, ddof=1) / np.sqrt(r)
        z = (groups.mean(1) - reps.mean(1)) / np.sqrt(he ** 2 + hte ** 2)
        zmax, p, share = max_z_test(z, he, hte, np.full(m, g), np.full(m, r))
        assert 0.7 < share < 0.9                          # true share 0.8
        new += p < alpha
        old += -np.expm1(m * np.log1p(-2 * sps.norm.sf(zmax))) < alpha
    se = np.sqrt(alpha * (1 - alpha) / trials)
    assert new / trials <= alpha + 3 * se, new / trials
    assert old / trials > 0.1, old / trials               # the failure the rule fixes


@pytest.mark.slow   # a calibration over many draws, kept out of the default run
def test_chi2_of_normal_scores_keeps_its_level_with_few_replicate_groups():
    """The null model of the max-|z| test above, for the χ² of (10.4): 53 layers, σ(H_j) from 6
    groups, σ(H_theory,j) from 20 replicates.  Σ z_j² against χ²_m raises ~22 % false alarms
    at a 1 % level (E z² = 5/3 for t on 5 dof); the normal scores' χ² must stay at the level:
    at most 1 % + 3 binomial standard errors of 300 trials (2.7 %); measured 0.75 % on 400."""
    from entropy.htests.familywise import chi2_test

    rng = np.random.default_rng(11)
    m, g, r, trials, alpha = 53, 6, 20, 300, 0.01
    new = old = 0
    for _ in range(trials):
        groups = rng.normal(0.0, 1.0, (m, g))
        he = groups.std(1, ddof=1) / np.sqrt(g)
        reps = rng.normal(0.0, 0.5 * np.sqrt(r / g), (m, r))
        hte = reps.std(1, ddof=1) / np.sqrt(r)
        z = (groups.mean(1) - reps.mean(1)) / np.sqrt(he ** 2 + hte ** 2)
        chi2, p, sum_z2 = chi2_test(z, he, hte, np.full(m, g), np.full(m, r))
        np.testing.assert_allclose(sum_z2, np.sum(z ** 2), rtol=1e-12)
        new += p < alpha
        old += sps.chi2.sf(sum_z2, m) < alpha
    se = np.sqrt(alpha * (1 - alpha) / trials)
    assert new / trials <= alpha + 3 * se, new / trials
    assert old / trials > 0.1, old / trials               # the failure the normal scores fix


def test_layer_theory_solves_every_layer_at_its_beta():
    # states drawn from the isotropic-fabric solution at beta = (0.3, -0.3) are at equilibrium
    # in the layer theory at that beta; each layer's first-order test is the one of that layer
    # under its own solution at beta, and differs from the one at beta = 0.  (Neither the H
    # comparison nor the first-order test on 3 x 250 grains resolves this beta from 0: measured
    # chi^2 p = 0.52 and 0.70, closure p = 0.79 and 0.78; two layers are used here.)
    from entropy import closure_test_groups, recursion_step

    beta = (0.3, -0.3)
    sol = solve_recursion(samples=300_000, seed=1, max_iter=30, beta=beta)
    step = recursion_step(sol.p, samples=1_500_000, keep=1_500_000, seed=5, beta=beta)
    F, T = _draws(step, np.random.default_rng(0))
    layers = _layers(F, T, m=2)
    lt = layer_theory(layers, beta=beta, **THEORY)
    assert lt.settings["beta"] == list(beta) and lt.consistent, lt.summary()
    assert lt.closure["fixed_point"].verdict is ClosureVerdict.CONSISTENT
    first = layers[0]
    units = [np.flatnonzero(first.groups == g) for g in np.unique(first.groups)]
    outer = []
    for b in (beta, (0.0, 0.0)):
        res = solve_recursion(fabric=first.theta, fabric_weight="matched",
                              samples=THEORY["recursion_samples"], max_iter=30, seed=0,
                              keep=0, beta=b)
        own = closure_test_groups([first.forces[u] for u in units],
                                  [first.theta[u] for u in units], res)
        outer.append(own.force_sum.outer)
    assert lt.closure["fixed_point"].outer_t[0] == pytest.approx(outer[0], abs=1e-12)
    assert outer[1] != pytest.approx(outer[0], abs=1e-6)
