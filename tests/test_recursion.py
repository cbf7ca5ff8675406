"""Tests of the recursion solver (entropy.recursion.solver, entropy.recursion._kernels).

The independent route is plain numpy (tests/naive.py): the naive 4x4 solve of
(balance, w_x, w_y) for the forces of a grain state, and a brute-force Monte Carlo of one
recursion step that samples the loads *flat in (w_x, w_y)* inside a box -- the measure Dg of the
paper taken literally -- instead of in cone coordinates with a Jacobian.
"""

from __future__ import annotations

import dataclasses
import json
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from entropy import RecursionResult, RecursionStatus, recursion_step, solve_recursion
import entropy.recursion._kernels as K
import entropy.recursion._kernels_cone as KC
import entropy.recursion.solver as R
from entropy.recursion._mcpass import _make_fabric
from packing.validation import InputError
from tests import naive

TWO_PI = 2.0 * math.pi
F_MAX = 15.0
NB = 600
H = F_MAX / NB
CENTRES = (np.arange(NB) + 0.5) * H


# ----------------------------------------------------------------------------------------------
# plain-numpy reference helpers
# ----------------------------------------------------------------------------------------------

naive_matrix = naive.system_matrix
loads_of = naive.loads
iso_angles = naive.iso_angles


def naive_forces(theta, w):
    """Forces from g = (w, theta) by the naive 4x4 solve (singular on whole families)."""
    return naive.dense_inverse(w[..., 0], w[..., 1], theta)


def naive_step(logp_fn, n, seed, box=14.0, theta_min=math.pi / 3):
    """:func:`tests.naive.brute_step` on this module's grid."""
    return naive.brute_step(logp_fn, n, seed, R._coarse_of(CENTRES), H, F_MAX, box=box,
                            theta_min=theta_min)


def coarse_masses(step):
    coarse = R._coarse_of(CENTRES)
    nc = coarse.max() + 1
    m = np.bincount(coarse, weights=step.p * H, minlength=nc)
    m[-1] += step.p_overflow
    return m


def singular_rows(alphas):
    """The singular family theta = (alpha, pi - alpha, pi + alpha, -alpha) (ccw sorted)."""
    a = np.asarray(alphas)
    return np.mod(np.stack([a, math.pi - a, math.pi + a, TWO_PI - a], axis=1), TWO_PI)


# ----------------------------------------------------------------------------------------------
# force recovery: cone rays against the naive solve, and the singular families
# ----------------------------------------------------------------------------------------------

def _rays(theta):
    gaps = np.mod(np.diff(np.append(theta, theta[0] + TWO_PI)), TWO_PI)
    gaps[3] = TWO_PI - gaps[:3].sum()
    r1, r2 = np.empty(4), np.empty(4)
    status = KC.cone_rays(gaps[0], gaps[1], gaps[2], gaps[3], r1, r2)
    return status, r1, r2


def test_cone_rays_are_balanced_extreme_rays():
    rng = np.random.default_rng(1)
    th = iso_angles(rng, 2000, theta_min=0.2)
    n_ok = 0
    for t in th:
        status, r1, r2 = _rays(t)
        gaps = np.mod(np.diff(np.append(t, t[0])), TWO_PI)
        if gaps.max() >= math.pi:
            assert status == 1  # all contacts in a half-plane: no stable forces (Psi = 0)
            continue
        n_ok += 1
        assert status == 0
        for r in (r1, r2):
            # balance to rounding (unit force sum, so absolute 1e-12 is ~1e4 ulp of headroom)
            assert abs((r * np.cos(t)).sum()) < 1e-12 and abs((r * np.sin(t)).sum()) < 1e-12
            assert np.all(r >= 0) and abs(r.sum() - 1) < 1e-14
            assert np.sum(r == 0) >= 1  # an extreme ray lives on three contacts (or two)
    assert n_ok > 1000


def test_cone_coordinates_match_naive_solve_both_ways():
    """g -> f by the naive solve and by the cone agree; f -> w -> f round trips."""
    rng = np.random.default_rng(2)
    th = iso_angles(rng, 3000)
    w = rng.uniform(0.1, 3.0, (3000, 2))
    f_naive = naive_forces(th, w)
    cond = np.linalg.cond(naive_matrix(th))
    checked = stable = 0
    for t, wi, fn, cn in zip(th, w, f_naive, cond):
        status, r1, r2 = _rays(t)
        assert status == 0
        u = np.array([loads_of(t, r1), loads_of(t, r2)]).T  # columns: loads of each ray
        ab = np.linalg.solve(u, wi)
        f_cone = ab[0] * r1 + ab[1] * r2
        if cn < 1e8:
            checked += 1
            # both solve the same well-posed 4x4 system; error ~ cond * eps
            assert np.allclose(f_cone, fn, rtol=0, atol=1e-6 * max(1.0, abs(fn).max()))
            # stable region S: naive f >= 0 exactly when both cone coordinates are >= 0
            assert (np.all(fn >= -1e-9)) == (ab.min() >= -1e-9)
            stable += ab.min() >= 0
        # f -> w reproduces the loads (the inverse direction), to rounding
        assert np.allclose(loads_of(t, f_cone), wi, rtol=1e-12, atol=1e-12)
    assert checked > 2500 and 0 < stable < checked


@pytest.mark.parametrize("alpha", [0.55, 0.7, math.pi / 4, 1.0])
def test_singular_family_is_finite(alpha):
    t = singular_rows([alpha])[0]
    t = np.sort(t)
    assert np.linalg.cond(naive_matrix(t)) > 1e14  # the naive solve is singular here
    status, r1, r2 = _rays(t)
    assert status == 0 and np.all(np.isfinite(r1)) and np.all(np.isfinite(r2))
    det = np.linalg.det(np.array([loads_of(t, r1), loads_of(t, r2)]))
    assert abs(det) < 1e-15  # Jacobian -> 0: the family has measure zero, weight 0
    # close to the family the rays stay bounded (unit sums) and the Jacobian is small but
    # finite, where the naive solve returns huge forces
    for eps in (1e-9, 1e-6, 1e-3):
        te = t + np.array([eps, 0.0, 0.0, 0.0])
        status, r1, r2 = _rays(te)
        d = np.linalg.det(np.array([loads_of(te, r1), loads_of(te, r2)]))
        assert status == 0 and 0 < abs(d) < 10 * eps
        assert np.all(np.isfinite(r1)) and r1.max() <= 1.0


def test_singular_fabric_is_reported_not_nan():
    rows = singular_rows(np.linspace(0.55, 1.0, 30))
    for mode in ("matched", "sampled"):
        res = solve_recursion(rows, samples=20_000, max_iter=3, seed=1, fabric_weight=mode)
        assert res.singular_fraction == 1.0
        assert any("singular family" in w for w in res.warnings)
        assert np.all(np.isfinite(res.p)) and np.all(np.isfinite(res.p_err))
        assert np.all(np.isfinite(res.forces)) and np.all(np.isfinite(res.weights))
    # "matched": the Jacobian is constant per set and cancels, so singular sets are proper
    # members of the fabric; forces of the kept samples are still balanced
    f, th = res.forces, res.g[:, 2:]
    assert np.all(np.abs((f * np.cos(th)).sum(1)) < 1e-12 * np.maximum(f.max(1), 1))
    # mixed with generic grains under "sampled" the singular ones carry no weight
    rng = np.random.default_rng(3)
    mixed = np.concatenate([rows, iso_angles(rng, 200)])
    step = recursion_step(np.exp(-CENTRES), fabric=mixed, samples=50_000, seed=2,
                          fabric_weight="sampled")
    assert np.all(np.isfinite(step.p)) and step.ess > 1000 and step.bad_samples == 0
    assert 0.05 < step.singular_fraction < 0.25  # 30 of 230 rows


# ----------------------------------------------------------------------------------------------
# one step against the brute-force reference
# ----------------------------------------------------------------------------------------------

def test_step_matches_bruteforce_flat_measure():
    """Cone sampling + Jacobian reproduces the literal flat-measure Monte Carlo of one step
    (next P on coarse bins, <f>, and Z, hence H = -log V - log Z)."""
    def logp(f):  # P = e^{-f}
        return -f

    step = recursion_step(np.exp(-CENTRES), samples=2_000_000, seed=5, keep=0)
    m_ref, e_ref, mean_ref, logz_ref, logz_err = naive_step(logp, 1_200_000, seed=6)
    m = coarse_masses(step)
    # errors: the step's coarse errors are recomputed from a second seed's spread scale; use
    # the reference's (larger) error plus a same-size allowance for the step -> 5 sigma each bin
    z = (m - m_ref) / np.sqrt(2.0 * e_ref ** 2)
    assert np.all(np.abs(z) < 5.0), z
    assert abs(step.mean - mean_ref) < 0.01  # both ~1e-3 statistical
    # H of this (non-fixed-point) density: log Z agrees within 5 combined sigma
    span = TWO_PI - 4 * math.pi / 3
    log_v = math.log(TWO_PI) + 3 * math.log(span) - math.log(6)
    h_ref = -log_v - logz_ref
    assert abs(step.h - h_ref) < 5 * math.hypot(step.h_err, logz_err), (step.h, h_ref)


def test_kept_samples_balance_and_loads():
    step = recursion_step(np.exp(-CENTRES), samples=200_000, seed=7, keep=5000)
    g, f, w = step.g, step.forces, step.weights
    assert g.shape == (5000, 6) and f.shape == (5000, 4) and np.all(w > 0)
    th = g[:, 2:]
    scale = f.max(axis=1)
    # every accepted force set is balanced (to rounding of O(1) numbers) and compressive
    assert np.all(np.abs((f * np.cos(th)).sum(1)) <= 1e-12 * np.maximum(scale, 1))
    assert np.all(np.abs((f * np.sin(th)).sum(1)) <= 1e-12 * np.maximum(scale, 1))
    assert np.all(f >= 0)
    # w reproduces: g holds exactly the loads of its forces
    assert np.allclose(loads_of(th, f), g[:, :2], rtol=1e-12, atol=1e-13)
    # labelled-first-contact convention: ccw order, gaps >= theta_min
    gaps = np.mod(np.diff(np.concatenate([th, th[:, :1]], axis=1), axis=1), TWO_PI)
    assert np.allclose(gaps.sum(1), TWO_PI) and gaps.min() > math.pi / 3 - 1e-12
    # naive solve from g gives the same forces (where it is well conditioned)
    ok = np.linalg.cond(naive_matrix(th)) < 1e8
    assert np.allclose(naive_forces(th[ok], g[ok, :2]), f[ok], atol=1e-7)


def test_anisotropic_beta_tilts_loads():
    p = np.exp(-CENTRES)
    iso = recursion_step(p, samples=200_000, seed=8, beta=(0.0, 0.0))
    ani = recursion_step(p, samples=200_000, seed=8, beta=(1.0, 0.0))
    for s in (iso, ani):
        assert np.all(np.isfinite(s.p))
    def wx(s):
        return (s.weights * s.g[:, 0]).sum() / s.weights.sum()

    def wy(s):
        return (s.weights * s.g[:, 1]).sum() / s.weights.sum()

    assert abs(wx(iso) / wy(iso) - 1) < 0.05  # isotropic: <w_x> = <w_y> to noise (~1 %)
    assert wx(ani) / wy(ani) < 0.9             # beta_x = 1 suppresses the x load (~0.82)


# ----------------------------------------------------------------------------------------------
# the fixed point
# ----------------------------------------------------------------------------------------------

def test_fixed_point_independent_of_initial_p():
    results = {init: solve_recursion(samples=300_000, init=init, seed=11, max_iter=40)
               for init in ("exponential", "flat", "peak")}
    for r in results.values():
        assert r.converged, (r.init, r.message, r.chi2)
        assert r.status is RecursionStatus.CONVERGED
        assert r.distance[-1] <= R.FLOOR_FACTOR * r.floor[-1]
        assert abs(r.mean - 1) < 0.01 and np.all(np.isfinite(r.p))
        assert abs((r.p * r.f).sum() * H - 1) < 0.01  # the scale is fixed: <f> = 1
    assert results["peak"].ess[0] < 0.01 * results["peak"].samples[0]  # the narrow start
    # same fixed point: <f^2>/<f>^2 from three starts agree to a few times the spread that a
    # converged run shows between iterations (~0.005 at 3e5 samples); the starts differ by
    # 2.0 (exponential), 1.33 (flat) and 1.01 (peak)
    f2 = [r.f2_ratio for r in results.values()]
    assert max(f2) - min(f2) < 0.03, f2
    ref = results["exponential"]
    for r in results.values():
        z = (r.p - ref.p) / np.sqrt(r.p_err ** 2 + ref.p_err ** 2 + 1e-300)
        band = (r.f > 0.1) & (r.f < 3.0)
        # fine bins, each ~2-5 % error: the mean square z over the band is ~1 for the same P
        # plus the drift left by stopping at the floor; a different fixed point gives >> 2
        assert np.mean(z[band] ** 2) < 2.0


def _ar1_chains(rng, lam, s, n, window):
    """n stationary AR(1) chains x_k = lam x_{k-1} + s xi_k (per coarse bin), window + 1 long."""
    x = rng.normal(size=(n, s.size)) * s / np.sqrt(1.0 - lam ** 2)
    out = [x]
    for _ in range(window):
        x = lam * x + rng.normal(size=(n, s.size)) * s
        out.append(x)
    return np.stack(out, axis=1)          # (n, window + 1, nc)


def test_drift_statistic_false_alarm_rate_with_autocorrelated_noise():
    """Eq. (9.10) at a fixed point.  Linearised there, the iterates are AR(1) chains
    x_k = lambda x_{k-1} + xi_k per mode, lambda the map's contraction factor, so their noise is
    autocorrelated; the W-step change has variance 2 s^2 (1 + lambda^2 + ... + lambda^(W-2)),
    at most W s^2 for W even.  The drift statistic divides by W s^2, so its false-alarm rate at
    the 99 % quantile is at most 1 % for every lambda in (-1, 1), and close to 1 % as
    lambda -> 1 (a random walk); dividing by 2 s^2, as if successive iterates were independent,
    over-rejects.  20 000 chains: binomial sd of a 1 % rate 0.0007."""
    from scipy.stats import chi2 as chi2_dist

    rng = np.random.default_rng(12)
    nc, w, n = 17, R.DRIFT_WINDOW, 20_000
    crit = chi2_dist.ppf(R.CHI2_QUANTILE, nc)
    s = rng.uniform(0.5, 2.0, nc) * 1e-3              # one-step errors of the coarse masses
    var = np.broadcast_to(s ** 2, (w + 1, nc))
    assert w % 2 == 0
    for lam, lo in ((0.99, 0.007), (0.9, 0.0), (0.0, 0.0), (-0.9, 0.0)):
        cm = _ar1_chains(rng, np.full(nc, lam), s, n, w)
        d = np.array([R._drift(c, var) for c in cm])
        rate = np.mean(d > crit)
        assert lo <= rate <= 0.0125, (lam, rate)      # <= 1 % + 3.5 sd
        if lam == 0.9:
            # the independent-noise normalisation: Var = 2 s^2 (1 + 0.81) taken as 2 s^2
            assert np.mean(d * w / 2 > crit) > 0.2
    # a planted slow mode, contraction 0.9, 40 one-step errors from the fixed point along a
    # smooth direction: each step moves it by only 4 errors (the single-step chi^2 passes),
    # but its change over W = 4 steps is 14 errors, far above the W-step noise
    v = np.linspace(-1.0, 1.0, nc)
    v /= np.linalg.norm(v)
    cm = _ar1_chains(rng, np.full(nc, 0.5), s, n, w)
    cm = cm + 40.0 * (0.9 ** np.arange(w + 1))[None, :, None] * (v * s)[None, None, :]
    d = np.array([R._drift(c, var) for c in cm])
    one_step = (((cm[:, -1] - cm[:, -2]) / s) ** 2).sum(axis=1) / 2.0
    assert np.mean(one_step > crit) < 0.02 and np.mean(d > crit) > 0.95


def test_slow_drift_is_not_declared_converged():
    """The plain iteration (no acceleration) from the narrow peak contracts slowly: after about
    20 steps its single-step residual sits at the noise floor while <f^2>/<f>^2 is still far
    below the fixed point.  The old rule (distance and coarse chi^2, two iterations in a row)
    would stop there; the drift statistic does not let it, and where the run stops it is much
    closer to the fixed point of an independent run (the exponential start, accelerated)."""
    from scipy.stats import chi2 as chi2_dist

    crit = chi2_dist.ppf(R.CHI2_QUANTILE, 17) / 17
    kw = dict(samples=300_000, ramp=False, max_iter=60)
    r = solve_recursion(init="peak", seed=3, accelerate=False, **kw)
    ref = solve_recursion(init="exponential", seed=4, **kw)
    assert r.converged and ref.converged and not r.accelerated.any()
    old = (r.distance <= R.FLOOR_FACTOR * r.floor) & (r.chi2 <= crit)
    k_old = next(k for k in range(1, r.iterations) if old[k - 1] and old[k])
    assert k_old < r.iterations - 1                    # the new rule went on ...
    assert r.drift[k_old] > crit                       # ... because the iterate still drifted
    gap_old = abs(ref.f2_ratio - r.f2_history[k_old])
    gap_new = abs(ref.f2_ratio - r.f2_ratio)
    # f2 of one converged iterate scatters by ~0.001 at 3e5 samples (between seeds and
    # iterations); the early stop was several times that short, the new one much closer
    assert gap_old > 0.005 and gap_new < 0.5 * gap_old, (gap_old, gap_new)
    # an absolute tol that the user accepts: the drift within it per step passes, so the run
    # stops at the first chain of W + 1 plain steps that also meets the single-step tests
    loose = solve_recursion(init="peak", seed=3, accelerate=False, tol=1.0, **kw)
    assert loose.converged and loose.iterations < r.iterations and loose.drift[-1] > crit


def test_drift_at_max_iter_is_reported():
    """Stopped by max_iter while a slow mode still drifts: MAX_ITER, with a warning that says
    so (not only "not converged")."""
    r = solve_recursion(samples=300_000, init="peak", seed=3, accelerate=False, ramp=False,
                        max_iter=24)
    assert r.status is RecursionStatus.MAX_ITER and not r.converged
    assert np.isnan(r.drift[:R.DRIFT_WINDOW]).all() and np.isfinite(r.drift[-1])
    assert any("still drifts" in w for w in r.warnings), r.warnings


def test_ess_collapse_is_reported():
    res = solve_recursion(samples=3000, init="peak", seed=1, max_iter=3, ramp=False)
    assert res.ess_collapsed and any("effective sample size" in w for w in res.warnings)
    assert np.all(np.isfinite(res.p)) and np.all(np.isfinite(res.p_err))


def test_few_grains_warn_and_work():
    rows = iso_angles(np.random.default_rng(4), 6)
    res = solve_recursion(rows, samples=20_000, max_iter=4, seed=2)
    assert res.few_grains and any("only 6" in w for w in res.warnings)
    assert np.all(np.isfinite(res.p)) and res.iterations >= 1
    assert math.isnan(res.h) and any("H is not defined" in w for w in res.warnings)


def test_matched_fabric_keeps_the_given_fabric():
    """'matched': each angle set's loads share unit weight, so every fabric row ends up with
    the weight it was sampled with; 'sampled': rows are weighted by their partition function."""
    class Grains:  # the stats.GrainStates protocol: an .angles (n, 4) attribute
        # a generic set, and one close to the singular family (small Jacobian)
        angles = np.array([[0.1, 1.7, 3.3, 4.9],
                           [0.6, math.pi - 0.55, math.pi + 0.6, TWO_PI - 0.6]])

    out = {}
    for mode in ("matched", "sampled"):
        s = recursion_step(np.exp(-CENTRES), fabric=Grains(), samples=100_000, seed=3,
                           fabric_weight=mode, keep=100_000)
        got = np.sort(np.mod(s.g[:, 2:], TWO_PI), axis=1)
        row0 = np.all(np.abs(got - np.sort(Grains.angles[0])) < 1e-9, axis=1)
        out[mode] = s.weights[row0].sum() / s.weights.sum()
    assert abs(out["matched"] - 0.5) < 0.03   # 12 500 sets: binomial sd 0.0045
    assert out["sampled"] > 0.6   # the near-singular row has a small partition function


@pytest.mark.parametrize("fabric", ["packing", "isotropic"])
def test_matched_does_not_depend_on_loads_per_set(fabric, solved_256_low):
    """'matched' divides each set's weights by its cone integral Z(theta), computed by
    quadrature, not by the sum of its own K loads: one step gives the same next P for K = 8,
    64 and 512 within Monte Carlo error.

    The statistic is chi^2 of the 17 coarse-bin masses (K against K = 512) with their batch-mean
    errors; masses sum to 1, so 16 degrees of freedom, and 39.3 is the 0.999 quantile.  Same
    seeds and inputs with the old self-normalised estimator (weights / their sum over the K
    loads) gave chi^2 = 1756 (packing) and 1682 (isotropic) at K = 8, and 24 / 28 at K = 64 (its
    bias falls as 1/K, so at this sample size only K = 8 resolves it); the new one gives 14 / 20
    at K = 8 and 6 / 15 at K = 64.  Six seeds of K = 512 against K = 512 gave 8-32 (mean 18)."""
    from scipy.stats import chi2 as chi2_dist

    import stats

    if fabric == "packing":
        net, sol = solved_256_low
        fab = stats.network_grains(net, sol, z=4).states.theta   # 111 Z = 4 grains
    else:
        fab = "isotropic"
    # an input P near the shape of a fixed point (P(0) > 0, tail ~ e^{-2 f}); a tail as slow
    # as the proposal's makes the weights heavy-tailed and their batch errors unreliable
    p0 = (0.5 + 3.0 * CENTRES) * np.exp(-2.0 * CENTRES)
    steps = {k: recursion_step(p0, fabric=fab, samples=2 ** 21, seed=1, loads_per_set=k,
                               fabric_weight="matched", keep=0) for k in (8, 64, 512)}
    ref = steps[512]
    assert ref.coarse_mass.size == 17 and abs(ref.coarse_mass.sum() - 1) < 1e-12
    crit = chi2_dist.ppf(0.999, ref.coarse_mass.size - 1)
    for k in (8, 64):
        s = steps[k]
        z = (s.coarse_mass - ref.coarse_mass) / np.hypot(s.coarse_err, ref.coarse_err)
        assert float(z @ z) < crit, (k, float(z @ z), z)
    # the solution keeps the sampled fabric: its moments agree with the sampled ones (the
    # quadrature's ~1e-3 relative error per set is far below the errors, ~3e-3 here)
    for s in steps.values():
        d = (s.fabric_solution - s.fabric_sampled) / np.hypot(s.fabric_solution_err,
                                                               s.fabric_sampled_err)
        assert np.all(np.abs(d) < 4.0), d


def test_matched_cone_integral_matches_monte_carlo():
    """The quadrature of Z(theta) agrees with a brute-force Monte Carlo of the same integral:
    with one fabric row and many loads, the mean 'matched' set weight (expected 1 exactly when
    Z is exact) is 1 within 2e-3 (measured: +2e-4 to +1e-3, MC error 2e-4; the quadrature uses
    log P interpolated between bin centres, the samples the histogram's steps)."""
    rows = iso_angles(np.random.default_rng(5), 3, theta_min=0.7)
    p0 = (0.5 + 3.0 * CENTRES) * np.exp(-2.0 * CENTRES)
    model = R._model_from_hist(p0 / (p0.sum() * H), np.zeros(NB), CENTRES)
    for row in rows:
        fab = _make_fabric(row[None, :], 0.7)
        _, s, _, _, _, _ = R._mc_pass(fab, model, H, NB, 2000, 1000, 3, 0, (0.0, 0.0), True,
                                      0, None)
        assert s[K.ST_NLOGZ] == 0
        mean_w = s[K.ST_W] / s[K.ST_NSETS]
        assert abs(mean_w - 1.0) < 2e-3, mean_w


def test_sampled_isotropic_fabric_is_not_flat():
    """With 'sampled' the solution's fabric is G Z(theta): for the isotropic G its sets are
    reweighted by |det| Upsilon, which depends on their orientation to the lab axes (a
    <cos 4 theta> the sampled fabric does not have) and on their gaps."""
    s = recursion_step(np.exp(-CENTRES), samples=1_000_000, seed=4, keep=0)
    z = (s.fabric_solution - s.fabric_sampled) / np.hypot(s.fabric_solution_err,
                                                          s.fabric_sampled_err)
    assert abs(s.fabric_sampled[0]) < 4 * s.fabric_sampled_err[0]   # flat: <cos 4 theta> = 0
    assert abs(z[0]) > 5 and abs(z[3]) > 5, z                        # solution: not flat
    assert 0.002 < s.singular_fraction < 0.03   # |det| < 1e-3: about 1 % of isotropic sets


# ----------------------------------------------------------------------------------------------
# reproducibility
# ----------------------------------------------------------------------------------------------

def test_bitwise_reproducible_threads_and_executor(monkeypatch):
    kw = dict(samples=400_000, max_iter=2, seed=21, ramp=False)
    monkeypatch.setattr(R, "THREADS", 2)
    a = solve_recursion(**kw)
    monkeypatch.setattr(R, "THREADS", 1)
    b = solve_recursion(**kw)
    monkeypatch.setattr(R, "BLOCK_CHUNKS", 1)  # 4 chunks -> 4 tasks
    with ProcessPoolExecutor(2) as ex:
        c = solve_recursion(executor=ex, **kw)
    for other in (b, c):
        assert np.array_equal(a.p, other.p) and np.array_equal(a.p_err, other.p_err)
        assert np.array_equal(a.distance, other.distance) and a.mean == other.mean
        assert np.array_equal(a.g, other.g)
    d = solve_recursion(**dict(kw, seed=22))
    assert not np.array_equal(a.p, d.p)


@pytest.mark.parametrize("fabric", ["isotropic", "rows"])
def test_matched_bitwise_reproducible_threads(monkeypatch, fabric):
    """'matched' (cone integrals per set, or per row before the chunks) is bitwise the same for
    one thread and two."""
    fab = iso_angles(np.random.default_rng(6), 200) if fabric == "rows" else "isotropic"
    kw = dict(fabric=fab, samples=300_000, max_iter=2, seed=5, ramp=False,
              fabric_weight="matched")
    monkeypatch.setattr(R, "THREADS", 2)
    a = solve_recursion(**kw)
    monkeypatch.setattr(R, "THREADS", 1)
    b = solve_recursion(**kw)
    assert np.array_equal(a.p, b.p) and np.array_equal(a.p_err, b.p_err)
    assert np.array_equal(a.fabric_solution, b.fabric_solution) and np.array_equal(a.g, b.g)


# ----------------------------------------------------------------------------------------------
# input checks, files, command line
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, msg", [
    (dict(samples=10), "samples must be >= 1000, got 10"),
    (dict(init="delta"), "init must be one of"),
    (dict(fabric="aniso"), "fabric must be one of"),
    (dict(fabric=np.zeros((3, 3))), "must have shape (n, 4)"),
    (dict(fabric=np.array([[0.0, 3.0, 2.0, 5.0]])), "counterclockwise"),
    (dict(fabric=np.array([[0.0, 0.5, 1.0, 1.5]])), "no angle set that can carry"),
    (dict(theta_min=1.6), "theta_min must be < pi/2"),
    (dict(beta=(0.0, float("nan"))), "beta[1] must be finite"),
    (dict(executor=3), "executor must be None"),
    (dict(tol=-1.0), "tol must be >= 0"),
    (dict(max_iter=0), "max_iter must be >= 1"),
    (dict(fabric_weight="both"), "fabric_weight must be one of"),
])
def test_bad_input(kw, msg):
    with pytest.raises(InputError) as exc:
        solve_recursion(**kw)
    assert msg in str(exc.value)


def test_save_load_roundtrip(tmp_path):
    r = solve_recursion(samples=20_000, max_iter=2, seed=1)
    path = tmp_path / "rec.npz"
    r.save(path)
    q = RecursionResult.load(path)
    assert np.array_equal(q.p, r.p) and q.warnings == r.warnings and q.beta == r.beta
    assert q.converged == r.converged and q.iterations == r.iterations
    assert np.array_equal(q.drift, r.drift, equal_nan=True) and q.drift.shape == (r.iterations,)
    assert [p.name for p in tmp_path.iterdir()] == ["rec.npz"]  # no temporary left behind
    # a version-2 file (before the drift statistic) reads its drift as nan
    from packing.io import write_npz

    with np.load(path) as z:
        old = {k: z[k] for k in z.files if k != "drift"}
    old["version"] = np.array(2, dtype=np.int64)
    write_npz(tmp_path / "v2.npz", old)
    q2 = RecursionResult.load(tmp_path / "v2.npz")
    assert q2.drift.shape == (r.iterations,) and np.isnan(q2.drift).all()
    assert np.array_equal(q2.p, r.p) and q2.status is r.status
    (tmp_path / "v2.npz").unlink()
    # the status enum: two iterations cannot meet PATIENCE = 2 at full size after a ramp, so the
    # run stops at max_iter; the file stores the text and the enum comes back from it
    assert r.status is RecursionStatus.MAX_ITER and r.message.startswith("max_iter")
    assert not r.converged and q.status is r.status
    with pytest.raises(InputError, match="status must be an entropy.RecursionStatus"):
        dataclasses.replace(r, status="done")
    # a file whose status disagrees with its converged record, or is not a status, is refused
    with np.load(path) as zf:
        z = {k: zf[k] for k in zf.files}
    for status, match in (("converged", "inconsistent: status 'converged' but converged=False"),
                          ("done", "status in .* must be one of")):
        write_npz(tmp_path / "bad.npz", dict(z, status=np.array(status)))
        with pytest.raises(InputError, match=match):
            RecursionResult.load(tmp_path / "bad.npz")


def test_cli_json_out_and_fabric_file(tmp_path, capsys):
    from hgrain.cli import main

    fab = tmp_path / "fab.npz"
    np.savez(fab, angles=iso_angles(np.random.default_rng(9), 300))
    out = tmp_path / "res.npz"
    rc = main(["recursion", "--fabric", str(fab), "--samples", "20000", "--max-iter", "3",
               "--json", "--out", str(out)])
    captured = capsys.readouterr()
    data = json.loads(captured.out)  # stdout holds exactly one JSON object
    assert rc == (0 if data["converged"] else 1)  # 3 iterations: exit 1, "not converged"
    assert not data["converged"] and "not converged after 3 iterations" in captured.err
    for key in ("iterations", "final_distance", "ess", "mean", "p_at", "seconds"):
        assert key in data
    assert set(data["p_at"]) == {"0", "0.5", "1", "2", "3"}
    assert RecursionResult.load(out).n_grains == 300
    rc = main(["recursion", "--samples", "10"])
    assert rc == 2 and "samples must be >= 1000, got 10" in capsys.readouterr().err


def test_plot(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    from entropy.plot import plot_recursion

    r = solve_recursion(samples=20_000, max_iter=2, seed=1)
    fig = plot_recursion(r, compare=np.random.default_rng(0).exponential(size=500))
    assert fig.axes[0].get_yscale() == "log"


@pytest.mark.slow
def test_fixed_point_independent_of_initial_p_large():
    """At 4e6 samples: the three starts agree in <f^2>/<f>^2 to 0.005 and in P at
    f/<f> = 0, 1, 2 within 4 combined one-step errors plus 1 % (the drift left at the floor)."""
    runs = [solve_recursion(samples=4_000_000, init=i, seed=5 + k)
            for k, i in enumerate(("exponential", "flat", "peak"))]
    assert all(r.converged for r in runs)
    f2 = [r.f2_ratio for r in runs]
    assert max(f2) - min(f2) < 0.005, f2
    for x in (0.0, 1.0, 2.0):
        vals = np.array([r.p_at(x) for r in runs])
        errs = np.array([np.interp(x, r.f, r.p_err) for r in runs])
        assert np.ptp(vals) < 4 * np.sqrt(2) * errs.max() + 0.01 * vals.mean(), (x, vals)


@pytest.mark.slow
def test_drift_false_alarm_rate_at_the_fixed_point(monkeypatch):
    """The real iteration at its fixed point (exponential start, stopping disabled, iterations
    25-59 at 1e6 samples, four seeds): the drift statistic is at most chi^2 with 17 dof, so its
    mean per bin is <= 1 (measured 0.71 over eight seeds) and it exceeds the 99 % quantile in
    <= 1 % of the windows (measured 1 of 280).  Windows overlap (three of four steps), so the
    140 here are ~35 independent tests: allow 3 % (a rate of 1 % gives more than 4 in 140 with
    probability ~0.05 even for overlapping windows; independent-noise scaling gives ~14 %)."""
    from scipy.stats import chi2 as chi2_dist

    monkeypatch.setattr(R, "PATIENCE", 10 ** 6)
    crit = chi2_dist.ppf(R.CHI2_QUANTILE, 17) / 17
    d = []
    for seed in (101, 102, 103, 104):
        r = solve_recursion(samples=1_000_000, init="exponential", seed=seed, max_iter=60)
        assert not r.accelerated[25:].any()
        d.append(r.drift[25:])
    d = np.concatenate(d)
    assert np.isfinite(d).all() and d.size == 140
    assert d.mean() < 1.0, d.mean()
    assert np.mean(d > crit) <= 0.03, np.sort(d)[-5:]
