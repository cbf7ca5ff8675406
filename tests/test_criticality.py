"""Jamming criticality: the power-law fit and its window rule, bucklers, gaps, the p and N
scaling helpers and ``hgrain criticality``.

Independent routes: exponents of samples drawn from a known law (inverse-CDF sampling), the
likelihood maximised by scipy on the same window, Lami's theorem for a hand-built buckler, a
brute-force pair loop for the gaps, and exact power laws for Δz and φ.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import forces
import packing
import stats
from hgrain.cli import main
from stats.jamming.powerlaw import power_law_fit, window_fit


# ------------------------------------------------------------------ synthetic samples -----
def sample_law(rng, n, alpha, x_c, x_top=1.0):
    """n samples with F(x) ∝ x^α on [x_c, x_top] and a flat density below x_c (the density is
    continuous at x_c): the shape of small forces at finite pressure, with a lower cutoff."""
    # density ∝ x_c^(α−1) on [0, x_c), ∝ x^(α−1) on [x_c, x_top]
    m_low = x_c ** alpha                       # α × mass below x_c (∝ x_c^(α−1) · x_c)
    m_high = x_top ** alpha - x_c ** alpha     # α × mass above
    u = rng.random(n) * (m_low + m_high)
    low = u < m_low
    x = np.empty(n)
    x[low] = u[low] / m_low * x_c
    x[~low] = (x_c ** alpha + (u[~low] - m_low)) ** (1.0 / alpha)
    return x


def groups_of(seed, n_groups, size, alpha, x_c):
    rng = np.random.default_rng(seed)
    return [sample_law(rng, size, alpha, x_c) for _ in range(n_groups)]


ALPHA = 1.42311   # 1 + θ_e


def test_fit_recovers_exponent_above_cutoff():
    # 40 groups × 5000 samples with a cutoff at 1e-2, far above the counting floor (the 10th
    # smallest sample is near 2e-4): ~300 samples lie in the flat part, so the rule must move
    # the window up towards the cutoff.  A window of two decades then holds a few thousand
    # samples: the bootstrap sd of α is ≈ 0.04, and the 95 % interval must contain the true α.
    g = groups_of(1, 40, 5000, ALPHA, 1e-2)
    fit = power_law_fit(g, 0.5, n_boot=100, seed=3)
    lo, hi = fit.alpha_ci
    assert lo <= ALPHA <= hi
    assert abs(fit.alpha - ALPHA) < 3 * fit.alpha_se
    assert 0.01 < fit.alpha_se < 0.1
    # the window starts within a decade of the cutoff (the flat part just below it is a small
    # fraction of a window; deeper down it would show in the split test) and above the floor
    assert fit.x_lo > 1e-3 and not fit.at_floor and fit.ks_pass
    assert fit.n_groups == 40 and fit.n_total == 200_000


def test_plain_mle_is_biased_by_the_cutoff():
    # the same data fitted from the counting floor up over two decades, without the rule: the
    # flat part pulls α down by more than 2.5 bootstrap sd (≈ 0.04) — the failure the rule
    # exists to avoid
    g = groups_of(1, 40, 5000, ALPHA, 1e-2)
    x = np.sort(np.concatenate(g))
    w = window_fit(x, x[9], x[999])
    assert w.alpha < ALPHA - 0.09


def test_window_fit_matches_scipy_likelihood():
    rng = np.random.default_rng(5)
    x = sample_law(rng, 4000, 0.6, 1e-6)
    lo, hi = 1e-3, 0.2
    fit = window_fit(x, lo, hi)
    w = x[(x >= lo) & (x <= hi)]

    def nll(a):   # −log-likelihood of the density a x^(a−1) / (hi^a − lo^a) on [lo, hi]
        return -(w.size * math.log(a) + (a - 1) * np.log(w).sum()
                 - w.size * math.log(hi ** a - lo ** a))

    ref = minimize_scalar(nll, bounds=(0.05, 5.0), method="bounded",
                          options=dict(xatol=1e-10)).x
    assert fit.alpha == pytest.approx(ref, abs=1e-6)
    assert fit.n == w.size
    # Hill estimator (no lower bound) against its closed form
    hill = window_fit(x, 0.0, hi)
    assert hill.alpha == pytest.approx(-1.0 / np.mean(np.log(x[x <= hi] / hi)), rel=1e-12)


@pytest.mark.parametrize("change", [dict(decades=1.5), dict(decades=2.5), dict(n_floor=40),
                                    dict(x_max=0.015), dict(floor=2e-3)])
def test_exponent_stays_inside_its_interval_when_the_window_changes(change):
    # a power law above a cutoff at 3e-4: every admissible window sees the same law, so the
    # default window's estimate must stay inside the 95 % interval of the changed window, and
    # that interval must still cover the truth.  (The reverse, the changed estimate inside the
    # default interval, is not required: a shorter window has the larger spread.)
    g = groups_of(7, 40, 5000, ALPHA, 3e-4)
    base = power_law_fit(g, 0.5, n_boot=100, seed=1)
    kw = dict(x_max=0.5, n_boot=100, seed=1)
    kw.update(change)
    other = power_law_fit(g, **kw)
    assert other.alpha_ci[0] <= base.alpha <= other.alpha_ci[1]
    assert other.alpha_ci[0] <= ALPHA <= other.alpha_ci[1]
    assert (other.x_lo, other.x_hi) != (base.x_lo, base.x_hi)


def test_fit_is_deterministic():
    g = groups_of(2, 10, 3000, 1.2, 1e-3)
    a = power_law_fit(g, 0.5, n_boot=30, seed=4)
    b = power_law_fit(g, 0.5, n_boot=30, seed=4)
    assert a.alpha == b.alpha and np.array_equal(a.boot_alpha, b.boot_alpha, equal_nan=True)


def test_fit_bad_input():
    with pytest.raises(stats.InputError, match="one per packing"):
        power_law_fit(np.linspace(0.01, 1, 100), 0.5)
    with pytest.raises(stats.InputError, match="x_max must be > 0"):
        power_law_fit([np.ones(10)], -1.0)
    with pytest.raises(stats.InputError, match="too few samples"):
        power_law_fit([np.linspace(0.01, 1, 50)], 0.5)
    with pytest.raises(stats.InputError, match="groups must hold at least one group"):
        power_law_fit([], 0.5)
    with pytest.raises(stats.InputError, match=r"groups\[1\] must be finite"):
        power_law_fit([np.ones(5), np.array([1.0, np.nan])], 0.5)
    with pytest.raises(stats.InputError, match="x_lo must be < x_hi"):
        window_fit(np.ones(10), 0.5, 0.1)


# ------------------------------------------------------------------------------ bucklers --
def hand_network(centres, radii, pairs, rattler=()):
    """A ContactNetwork built by hand (walled box 100 × 100, every listed pair a contact)."""
    x = np.asarray(centres, float)
    r = np.asarray(radii, float)
    i = np.array([a for a, _ in pairs], np.int64)
    j = np.array([b for _, b in pairs], np.int64)
    br = x[j] - x[i]
    d = np.hypot(br[:, 0], br[:, 1])
    sig = r[i] + r[j]
    rat = np.zeros(len(r), bool)
    rat[list(rattler)] = True
    inb = ~rat[i] & ~rat[j]
    z = np.zeros(len(r), np.int64)
    np.add.at(z, i[inb], 1)
    np.add.at(z, j[inb], 1)
    return forces.ContactNetwork(
        positions=x, radii=r, box=(100.0, 100.0), boundary="walls", contact_law="harmonic",
        gap_tol=0.0, gravity=0.0, i=i, j=j, shift=np.zeros((len(i), 2), np.int64),
        normal=br / d[:, None], branch=br, distance=d, sigma=sig, overlap=sig - d,
        force=np.clip((sig - d) / sig, 0, None), z=z, rattler=rat, in_backbone=inb,
        backbone=np.flatnonzero(~rat).astype(np.int64),
        backbone_contacts=np.flatnonzero(inb).astype(np.int64))


def ring(c, angles_deg, dist=0.999):
    return [(c[0] + dist * math.cos(math.radians(a)), c[1] + dist * math.sin(math.radians(a)))
            for a in angles_deg]


def hand_grain():
    """Disk 0: three contacts at 0°, 175°, 265° (two nearly opposite: a buckler whose weak
    contact is the one at 265°).  Disk 4: four contacts (not a buckler).  Disk 9: three
    contacts but a rattler (not a buckler)."""
    c0, c4, c9 = (20.0, 20.0), (40.0, 20.0), (60.0, 20.0)
    centres = [c0, *ring(c0, [0, 175, 265]), c4, *ring(c4, [10, 100, 190, 280]), c9,
               *ring(c9, [0, 120, 240])]
    pairs = [(0, 1), (0, 2), (0, 3), (4, 5), (4, 6), (4, 7), (4, 8), (9, 10), (9, 11), (9, 12)]
    return hand_network(centres, [0.5] * len(centres), pairs, rattler=(9, 10, 11, 12))


def lami_forces(net, disk):
    """Balanced forces of a disk's three contacts: the null vector of the 2 × 3 balance matrix
    (an independent route to Lami's theorem), scaled to sum 1."""
    cs = np.flatnonzero((net.i == disk) | (net.j == disk))
    n = np.where((net.i[cs] == disk)[:, None], net.normal[cs], -net.normal[cs])
    f = np.linalg.svd(n.T)[2][-1]
    return cs, f / f.sum()


def test_buckler_on_a_hand_built_grain():
    net = hand_grain()
    cs, f = lami_forces(net, 0)
    assert np.all(f > 0)                            # a stable 3-contact disk
    full = np.zeros(net.i.size)
    full[cs] = f
    bk = stats.jamming.bucklers(net, full)
    assert bk.disks.tolist() == [0]                 # not 4 (z = 4) nor 9 (a rattler)
    assert bk.localized.tolist() == [2]             # the contact at 265° (pair (0, 3))
    assert np.argmin(f) == 2                        # ... which carries the weakest force
    assert bk.n_mismatch == 0
    # Lami: forces ∝ sines of the angles between the other two normals
    sine = dict(zip(bk.contacts[0].tolist(), bk.sines[0].tolist()))
    s = np.array([sine[c] for c in cs.tolist()])
    np.testing.assert_allclose(f, s / s.sum(), rtol=1e-12)
    backbone = set(net.backbone_contacts.tolist())
    assert set(bk.extended.tolist()) == backbone - {2}
    assert s.min() == pytest.approx(math.sin(math.radians(5)), rel=1e-12)
    every = stats.jamming.bucklers(net, rule="all")
    assert every.localized.tolist() == [0, 1, 2] and every.n_mismatch == -1


def test_bucklers_share_a_weak_contact_once():
    # disks 0 and 1 touch; each has two other, nearly opposite contacts, perpendicular to the
    # 0–1 line: both are bucklers whose weak contact is the shared one
    c0, c1 = (20.0, 20.0), (20.999, 20.0)
    centres = [c0, c1, *ring(c0, [88, 272]), *ring(c1, [92, 268])]
    net = hand_network(centres, [0.5] * 6, [(0, 1), (0, 2), (0, 3), (1, 4), (1, 5)])
    bk = stats.jamming.bucklers(net)
    assert bk.disks.tolist() == [0, 1]
    assert bk.localized.tolist() == [0]
    assert bk.extended.tolist() == [1, 2, 3, 4]


def test_bucklers_of_a_packing_match_a_loop(solved_256_low):
    net, sol = solved_256_low
    bk = stats.jamming.bucklers(net, sol.forces)
    assert bk.n_mismatch == 0          # Lami holds for the solved (balanced) forces
    weak = set()
    for d in np.flatnonzero(~net.rattler):
        cs = [c for c in net.backbone_contacts if d in (net.i[c], net.j[c])]
        if len(cs) == 3:
            weak.add(min(cs, key=lambda c: sol.forces[c]))
    assert set(bk.localized.tolist()) == weak
    assert bk.disks.size == np.count_nonzero((net.z == 3) & ~net.rattler)
    assert bk.localized.size + bk.extended.size == net.n_contacts


# ---------------------------------------------------------------------------------- gaps --
def test_gaps_match_brute_force(periodic_256):
    net = forces.contact_network(periodic_256)
    gp = stats.jamming.contact_gaps(net, h_max=0.3)
    L = np.array(net.box)
    bb = net.backbone
    ref = []
    for a in range(bb.size):
        for b in range(a + 1, bb.size):
            i, j = bb[a], bb[b]
            dv = net.positions[j] - net.positions[i]
            dv -= L * np.round(dv / L)
            h = math.hypot(*dv) / (net.radii[i] + net.radii[j]) - 1.0
            if 0 < h <= 0.3:
                ref.append(h)
    np.testing.assert_allclose(gp.h, np.sort(ref), rtol=0, atol=1e-13)
    assert np.all(gp.i < gp.j) and gp.n_backbone == bb.size
    assert not np.any(net.rattler[gp.i]) and not np.any(net.rattler[gp.j])


def test_gaps_bad_input(periodic_256):
    net = forces.contact_network(periodic_256)
    with pytest.raises(stats.InputError, match="h_max must be <= 2"):
        stats.jamming.contact_gaps(net, h_max=3.0)
    with pytest.raises(stats.InputError, match="network must be a forces.ContactNetwork"):
        stats.jamming.contact_gaps(periodic_256)
    with pytest.raises(stats.InputError, match="rule must be one of"):
        stats.jamming.bucklers(net, rule="strongest")


# ------------------------------------------------------------------- ensembles and CLI -----
@pytest.fixture(scope="module")
def two_packings(tmp_path_factory, periodic_256, periodic_256_low):
    folder = tmp_path_factory.mktemp("crit")
    periodic_256.save(folder / "packing-000000.npz")
    periodic_256_low.save(folder / "packing-000001.npz")
    return folder


# the two packings hold ~1000 forces and ~170 localized ones: wide windows, short decades
SMALL = dict(f_hi=1.0, h_hi=0.5, decades=1.0, n_boot=20)


def test_criticality_on_packings(two_packings, periodic_256, periodic_256_low):
    crit = stats.criticality(two_packings, **SMALL)
    assert len(crit.samples) == 2 and crit.n_skipped == 0
    s = crit.summary()
    nets = [forces.contact_network(p) for p in (periodic_256, periodic_256_low)]
    assert s["n_extended"] + s["n_localized"] == sum(n.n_contacts for n in nets)
    assert s["n_mismatch"] == 0
    for smp, net in zip(crit.samples, nets):
        assert smp.dz == pytest.approx(2 * net.excess / net.n_backbone)
        # forces are in units of the packing's mean backbone force
        allf = np.concatenate([smp.extended, smp.localized])
        assert allf.mean() == pytest.approx(1.0, rel=1e-12)
    x, F = crit.cdf("gaps")
    assert F[-1] == pytest.approx(2 * x.size / sum(n.n_backbone for n in nets))
    # refitting from the samples gives the same numbers without solving again
    again = stats.criticality(list(crit.samples), **SMALL)
    assert again.theta_e == crit.theta_e and again.gamma_ci == crit.gamma_ci


def test_precision_floors_are_the_largest_error_and_overlap(two_packings):
    crit = stats.criticality(two_packings, **SMALL)
    smp = crit.samples
    force_floor, gap_floor = stats.jamming.precision_floors(smp, 3.0)
    assert force_floor == 3.0 * max(s.precision for s in smp)
    assert gap_floor == 3.0 * max(s.overlap for s in smp)
    # the fit used the same floors (factor 10 by default)
    assert (crit.force_floor, crit.gap_floor) == stats.jamming.precision_floors(smp)
    # nothing known: no floor
    blank = dataclasses.replace(smp[0], residual=math.nan, force_error=math.nan,
                                solve_residual=math.nan, overlap=math.nan)
    assert stats.jamming.precision_floors([blank]) == (0.0, 0.0)


def test_cli_json_keys(two_packings, capsys):
    rc = main(["criticality", str(two_packings), "--json", "--f-hi", "1", "--h-hi", "0.5",
               "--decades", "1", "--boot", "20"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("theta_e", "theta_e_ci", "theta_l", "theta_l_ci", "gamma", "gamma_ci",
                "theta_e_window", "theta_l_window", "gamma_window", "n_packings",
                "n_extended", "n_localized"):
        assert key in out
    for key in ("theta_e_ci", "theta_l_ci", "gamma_ci", "gamma_window"):
        assert len(out[key]) == 2
    assert out["n_packings"] == 2
    assert out["theta_e_ci"][0] <= out["theta_e_ci"][1]


def test_cli_plot(two_packings, tmp_path, capsys):
    path = tmp_path / "crit.png"
    rc = main(["criticality", str(two_packings), "--plot", str(path), "--f-hi", "1",
               "--h-hi", "0.5", "--decades", "1", "--boot", "0"])
    assert rc == 0 and path.stat().st_size > 1000
    assert "theta_e" in capsys.readouterr().out


def test_cli_bad_input(tmp_path, capsys):
    assert main(["criticality", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0]
    with pytest.raises(SystemExit):
        main(["criticality", str(tmp_path), "--rule", "nope"])


def test_criticality_bad_input(two_packings):
    with pytest.raises(stats.InputError, match="h_hi must be <= h_max"):
        stats.criticality(two_packings, h_hi=0.8, h_max=0.5)
    with pytest.raises(stats.InputError, match="packings must hold at least one packing"):
        stats.criticality([])
    with pytest.raises(stats.InputError, match="extended: too few samples"):
        stats.criticality(two_packings, f_hi=0.01, n_boot=0)


# ------------------------------------------------------------------------ p and N scaling --
def state(n, p, dz, phi):
    return stats.jamming.EnsembleState(n=n, n_packings=10, n_skipped=0, pressure=p,
                                       pressure_sem=0.0, phi=phi, phi_sem=1e-4, dz=dz,
                                       dz_sem=0.01 * dz, excess=0.0, contact_law="harmonic",
                                       boundary="periodic")


def test_pressure_scaling_recovers_exact_laws():
    # Δz = 3 p^½ above pN² = 10, Δz = 0.7/N below; φ = φ_J(N) + 0.5 p
    states = []
    for n, phij in ((256, 0.838), (1024, 0.841)):
        for p in (1e-2, 1e-3, 1e-4, 1e-5, 1e-7):
            dz = 3 * math.sqrt(p) if p * n * n >= 10 else 0.7 / n
            states.append(state(n, p, dz, phij + 0.5 * p))
    ps = stats.pressure_scaling(states[::-1])
    assert ps.prefactor == pytest.approx(3.0, rel=1e-12)
    assert ps.exponent == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(ps.phi_j, [0.838, 0.841], atol=1e-12)
    np.testing.assert_allclose(ps.phi_slope, [0.5, 0.5], rtol=1e-8)
    assert ps.n.tolist() == sorted(ps.n.tolist())
    assert np.array_equal(ps.fit, ps.pn2 >= 10)
    np.testing.assert_allclose(ps.n_dz, ps.n * ps.dz)


def test_ensemble_state_of_packings(periodic_256, periodic_256_low):
    st = stats.jamming.ensemble_state([periodic_256, periodic_256_low])
    ex = [periodic_256.excess, periodic_256_low.excess]
    nb = [periodic_256.n_backbone, periodic_256_low.n_backbone]
    assert st.dz == pytest.approx(np.mean([2 * e / b for e, b in zip(ex, nb)]))
    assert st.phi == pytest.approx((periodic_256.phi + periodic_256_low.phi) / 2)
    assert st.n == 256 and st.n_packings == 2
    small = packing.jam(packing.Scene(n=32, pressure=1e-3, seed=1))
    with pytest.raises(stats.InputError, match="one system size"):
        stats.jamming.ensemble_state([periodic_256, small])
    with pytest.raises(stats.InputError, match="share one contact law"):
        stats.pressure_scaling([state(256, 1e-3, 0.1, 0.84),
                                dataclasses.replace(state(256, 1e-4, 0.03, 0.84),
                                                    contact_law="hertz")])


def test_cli_collapse_across_two_sizes(two_packings, tmp_path, capsys):
    # two sizes: the two N = 256 packings and one N = 128 periodic one; the collapse's JSON
    # carries an exponent and interval per sample, over the sizes given
    small = packing.jam(packing.Scene(n=128, pressure=1e-6, seed=5))
    small.save(tmp_path / "small.npz")
    rc = main(["criticality", str(two_packings), str(tmp_path / "small.npz"), "--json",
               "--f-hi", "1", "--h-hi", "0.5", "--decades", "1", "--boot", "10",
               "--collapse"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("theta_e", "theta_l", "gamma"):
        c = out["collapse"][key]
        assert c["sizes"] == [128, 256] and c["packings"] == [1, 2]
        assert np.isfinite(c["value"]) and len(c["ci"]) == 2
    rel = out["collapse"]["relations"]
    col = out["collapse"]
    assert rel["stability"] == pytest.approx(col["gamma"]["value"]
                                             * (2 + col["theta_e"]["value"]), rel=1e-12)
    assert rel["buckling"] == pytest.approx(1 - 2 * col["gamma"]["value"]
                                            - col["theta_l"]["value"], rel=1e-12, abs=1e-12)
    # the text form names the relation and what its side of 1 means
    rc = main(["criticality", str(two_packings), str(tmp_path / "small.npz"), "--f-hi", "1",
               "--h-hi", "0.5", "--decades", "1", "--boot", "10", "--collapse"])
    assert rc == 0 and "relations: gamma (2 + theta_e) = " in capsys.readouterr().out


def test_packing_sample_solves_double_double_packings_in_double_double(periodic_256):
    # a decompressed packing's forces come from the refined solve: balanced in double-double,
    # the same forces as the double solve to its error (~1e-14 <f> at N = 64), and the
    # precision that floors the windows is the law forces' double rounding, not the solve's
    start = packing.jam(packing.Scene(n=64, pressure=1e-7, seed=1))
    q = packing.decompress(start, 1e-10).packing
    s = stats.jamming.packing_sample(q)
    assert s.refined and s.solve_residual < 1e-28
    assert s.precision < 1e-14
    sol = forces.solve_forces(forces.contact_network(q))
    net = forces.contact_network(q)
    bk = stats.jamming.bucklers(net, sol.forces)
    mean = float(np.mean(sol.forces[net.backbone_contacts]))
    np.testing.assert_allclose(s.extended, sol.forces[bk.extended] / mean, rtol=0, atol=1e-12)
    assert not stats.jamming.packing_sample(periodic_256).refined
