"""Tests of ``forces.force_network_ensemble``: the force network ensemble by hit-and-run.

Independent routes: the published FNE force distribution of the triangular lattice (van Eerd et
al. 2007: P(f) ~ exp(−c f^α) with α ≈ 2.0 in two dimensions), the exact polytope of tiny
networks (tests/naive.py: its vertices by brute force, uniform draws by rejection), the
conservation law of the pressure row, and force balance summed here through tests/naive.py's
loop over the contacts (not through ``equilibrium_matrix``).
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from scipy.optimize import curve_fit
from scipy.stats import ks_2samp

import forces
import packing
import stats
from forces import EnsembleStatus
from packing import InputError, Packing
from tests import naive
from tests import naive_hessian as NH


# -- helpers -------------------------------------------------------------------------------
def lattice(n, eps=1e-3):
    """The periodic n × n triangular crystal of equal disks (spacing 1, diameter 1 + eps)."""
    x, box = NH.triangular_crystal(n, n, 1.0)
    return forces.contact_network(Packing.from_arrays(x, np.full(len(x), 0.5 * (1 + eps)),
                                                      tuple(box)))


def dense_system(net, pressure):
    """(A, b) of the pressure-scaled equations, built here: the balance rows by naive's loop
    (the last disk's two rows dropped in a periodic box) and the virial row d/(2V)."""
    B = naive.balance_matrix(net.backbone, net.backbone_contacts, net.i, net.j, net.normal)
    if net.periodic:
        B = B[:-2]
    d = net.distance[net.backbone_contacts]
    A = np.vstack([B, d / (2 * net.volume)])
    b = np.zeros(A.shape[0])
    b[-1] = pressure
    return A, b


def tail_exponent(samples, lo=2.0, width=0.1, batches=10, min_count=20):
    """(α, σ_α, f_max) of the fit ln P(f) = a − c f^α to the histogram of f/⟨f⟩ beyond ``lo``.

    Bins of ``width`` from ``lo`` on, those that keep ``min_count`` forces with any one batch
    left out, up to f_max (their last centre); least squares weighted by the counts (Poisson
    shape).  σ_α is the delete-one-batch jackknife (``stats.jackknife``) over ``batches``
    consecutive pieces of the chain: it carries the correlations along the chain, between the
    forces of one network and between neighbouring bins, which a per-bin error would not.
    """
    F = np.asarray(samples)
    x = F / F.mean()
    edges = np.arange(lo, x.max() + width, width)
    size = F.shape[0] // batches
    counts = np.array([np.histogram(x[b * size:(b + 1) * size], edges)[0]
                       for b in range(batches)])
    total = counts.sum(axis=0)
    keep = total - counts.max(axis=0) >= min_count
    keep &= np.cumprod(keep).astype(bool)  # the contiguous run of bins from lo
    centres = 0.5 * (edges[1:] + edges[:-1])[keep]

    def model(f, a, c, alpha):
        return a - c * f ** alpha

    def fit(n):
        p, _ = curve_fit(model, centres, np.log(n), p0=(0.0, 0.5, 2.0), sigma=1 / np.sqrt(n),
                         maxfev=20000)
        return float(p[2])

    jk = stats.jackknife(lambda b: fit((total if b is None else total - counts[b])[keep]),
                         np.arange(batches))
    return jk.estimate, jk.se, float(centres[-1])


def jam(n, p, seed):
    pk = packing.jam(packing.Scene(n=n, pressure=p, seed=seed))
    assert pk.converged, pk.status
    return pk


# -- the triangular lattice -----------------------------------------------------------------
@pytest.fixture(scope="module")
def crystal():
    return lattice(16)


@pytest.fixture(scope="module")
def crystal_fne(crystal):
    # 2000 samples one sweep (k = 257 steps) apart after the default burn-in of 500 sweeps
    return forces.force_network_ensemble(crystal, samples=2000, seed=0)


def test_lattice_samples_balance_at_the_pressure(crystal, crystal_fne):
    # 16 × 16 crystal: N = 256, z = 6, N_c = 3N = 768, M = 2(N − 1) + 1, so k = N + 1 = 257
    # (tests/test_forces.py derives the count).
    net, res = crystal, crystal_fne
    N = net.n
    assert res.status is EnsembleStatus.SAMPLED and res.sampled
    assert res.null_dim == N + 1 and res.n_contacts == 3 * N and res.n_samples == 2000
    assert res.samples.shape == (2000, 3 * N) and not res.samples.flags.writeable
    assert res.stalled == 0 and res.min_force.min() >= 0 and np.all(res.samples >= 0)
    p = net.pressure
    # Balance summed here for every sample; rounding: each row adds six forces of a few ⟨f⟩
    # with O(1) coefficients (≈ 1e-15), and the projection back onto A f = b adds the rounding
    # of a k-term product (measured ≤ 3e-14 ⟨f⟩ on this lattice): 1e-13 is rounding.
    A, b = dense_system(net, p)
    B = naive.balance_matrix(net.backbone, net.backbone_contacts, net.i, net.j, net.normal)
    F = np.asarray(res.samples)
    fbar = F.mean(axis=1)
    assert np.max(np.abs(B @ F.T) / fbar) < 1e-13
    assert res.residual.max() < 1e-13
    assert np.max(np.abs(F @ A[-1] - p) / p) < 1e-14 and res.pressure_error.max() < 1e-14
    assert res.scale_error.max() < 1e-14
    # The conservation law: every branch has length a = 1, so the pressure row fixes the sum of
    # the forces, Σ_c f_c = 2Vp/a, and ⟨f⟩ = 2Vp/(N_c a) = a p/√3 (V = N a² √3/2) on every
    # sample, not only on average.
    np.testing.assert_allclose(fbar, p / math.sqrt(3), rtol=1e-13)
    assert res.mean_force == pytest.approx(p / math.sqrt(3), rel=1e-13)
    assert res.pooled().mean() == pytest.approx(1.0, rel=1e-13)
    # the start is the uniform network (the largest smallest force: every force at ⟨f⟩)
    np.testing.assert_allclose(res.start, p / math.sqrt(3), rtol=1e-9)
    # diagnostics of the chain
    assert 1 < res.tau < res.n_samples / 10 and res.n_effective == pytest.approx(2000 / res.tau)
    assert res.burn_in == 500 * 257 and res.thin == 257 and res.steps == 500 * 257 + 2000 * 257
    assert res.mean_chord > 0 and res.message.startswith("sampled: 2000 force networks")


def test_lattice_tail_is_gaussian(crystal_fne):
    # Published check (van Eerd, Ellenbroek, van Hecke, Snoeijer, Vlugt, PRE 75, 060302 (2007);
    # Snoeijer et al., PRL 92, 054302 (2004) for the triangular lattice): the FNE P(f) of
    # two-dimensional packings has a peak near ⟨f⟩ and a tail exp(−c f^α) with α ≈ 2.0.
    # Fit from 2⟨f⟩, well past the peak (0.7⟨f⟩ here; the form does not hold near it), to
    # ≈ 4.2⟨f⟩ (the last bin with 20 forces whichever batch is left out).  Tolerance: 3σ_α, σ_α
    # the fit's own jackknife error over ten batches of the chain (0.12–0.2 at 2000 samples).
    # That error is calibrated: over fourteen chains (seeds 0–13) the spread of α, 0.19, matches
    # the quoted errors (χ²/dof 1.1; the slow test checks eight), and their mean is
    # 2.07 ± 0.05.  The band excludes an exponential tail (α = 1) by more than 5σ.
    alpha, err, f_max = tail_exponent(crystal_fne.samples)
    assert 0.05 < err < 0.4, err
    assert f_max > 3.5, f_max
    assert abs(alpha - 2.0) < 3 * err, (alpha, err)
    assert alpha - 3 * err > 1.0, (alpha, err)
    # the peak is where the published P(f) has it, near ⟨f⟩ (0.7 here), and P(0) > 0: a finite
    # density of zero forces, no gap
    pf = stats.force_distribution(crystal_fne.pooled(), normalize="none", bins=40, range=(0, 4))
    peak = pf.centres[np.argmax(pf.density)]
    assert 0.5 < peak < 1.0, peak
    assert pf.density[0] > 0.3 * pf.density.max()


def test_sphere_directions_sample_the_same_measure():
    # Smith's isotropic directions and the basis directions leave the same uniform measure
    # invariant: on the 8 × 8 crystal their ⟨f²⟩/⟨f⟩² agree within the batch-means error of
    # the difference (10 batches each).
    net = lattice(8)
    out = {}
    for d in ("basis", "sphere"):
        res = forces.force_network_ensemble(net, samples=2000, directions=d, seed=3)
        assert res.status is EnsembleStatus.SAMPLED and res.directions == d
        assert res.residual.max() < 1e-13 and res.pressure_error.max() < 1e-14
        F = np.asarray(res.samples)
        q = np.array([np.mean(b ** 2) / np.mean(b) ** 2 for b in np.split(F, 10)])
        out[d] = (q.mean(), q.std(ddof=1) / math.sqrt(10))
    (qa, ea), (qb, eb) = out["basis"], out["sphere"]
    assert abs(qa - qb) < 4 * math.hypot(ea, eb), out
    assert 1.3 < qa < 1.5


def test_same_seed_same_samples():
    net = lattice(6)
    a = forces.force_network_ensemble(net, samples=50, seed=7)
    b = forces.force_network_ensemble(net, samples=50, seed=7)
    c = forces.force_network_ensemble(net, samples=50, seed=8)
    assert np.array_equal(a.samples, b.samples) and a.seed == 7
    assert not np.array_equal(a.samples, c.samples)
    g = forces.force_network_ensemble(net, samples=50, seed=np.random.default_rng(7))
    assert g.seed is None and np.array_equal(g.samples, a.samples)


def test_same_samples_with_one_blas_thread():
    # The dense steps are serial loops (tests of the basis, the projections, the steps), so a
    # child with one BLAS thread gives the bytes of this process, whatever its thread count.
    code = textwrap.dedent("""
        import hashlib, sys
        import numpy as np
        import forces
        from tests.test_fne import lattice
        for d in ("basis", "sphere"):
            res = forces.force_network_ensemble(lattice(6), samples=30, directions=d, seed=5)
            print(hashlib.sha256(np.ascontiguousarray(res.samples).tobytes()).hexdigest())
    """)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    child = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True,
                           text=True, check=True).stdout.split()
    here = [hashlib.sha256(np.ascontiguousarray(forces.force_network_ensemble(
        lattice(6), samples=30, directions=d, seed=5).samples).tobytes()).hexdigest()
        for d in ("basis", "sphere")]
    assert child == here


# -- the exact polytope of tiny networks ------------------------------------------------------
@pytest.mark.parametrize("n, seed, k", [(8, 0, 1), (12, 2, 2)])
def test_tiny_network_marginals_match_the_exact_polytope(n, seed, k):
    # Jammed at p = 1e-2, these backbones have 1 and 2 contacts more than isostatic: the FNE is
    # uniform on a segment or a polygon.  tests/naive.py finds the polygon's vertices by brute
    # force and draws from it by rejection (SVD null space, no chain).  Each of the four most
    # variable forces has the same marginal in both (two-sample KS; 10 steps between samples
    # leave the chain's samples nearly independent, τ ≈ 1, checked).
    net = forces.contact_network(jam(n, 1e-2, seed))
    assert net.excess == k
    res = forces.force_network_ensemble(net, samples=5000, thin=10, seed=1)
    assert res.null_dim == k and res.tau < 2
    A, b = dense_system(net, net.pressure)
    ref = naive.fne_polytope_sample(A, b, 20000, np.random.default_rng(2))
    F = np.asarray(res.samples)
    for c in np.argsort(ref.std(axis=0))[::-1][:4]:
        ks = ks_2samp(F[:, c], ref[:, c])
        assert ks.pvalue > 1e-3, (c, ks)
        assert F[:, c].mean() == pytest.approx(ref[:, c].mean(), rel=0.02)
    assert res.residual.max() < 1e-13 and res.pressure_error.max() < 1e-14


def test_isostatic_network_has_no_freedom():
    # The triangle in a box of tests/test_forces.py: 7 contacts = 2N′ + 1, isostatic.
    r, g = 0.5, 0.2
    Lx = 4 * r + 2 * g
    dx = r + g
    dy = math.sqrt((2 * r) ** 2 - dx ** 2)
    x = np.array([[r, r], [Lx - r, r], [Lx / 2, r + dy]])
    net = forces.contact_network(Packing.from_arrays(x, np.full(3, r), (Lx, r + dy + r),
                                                     "walls"), gap_tol=1e-9)
    res = forces.force_network_ensemble(net, pressure=1e-3)
    assert res.status is EnsembleStatus.NO_FREEDOM and not res.sampled
    assert res.message.startswith("no freedom: the network is isostatic, the only force "
                                  "configuration is the solved one")
    assert res.null_dim == 0 and res.samples.shape == (0, 7) and res.residual.size == 0
    sol = forces.solve_forces(net, pressure=1e-3)
    np.testing.assert_allclose(res.start, sol.backbone_forces, rtol=1e-14)
    assert math.isnan(res.mean_force) and math.isnan(res.tau) and res.pooled().size == 0


def test_no_interior_is_said_not_sampled():
    # σ_yy = 0 on the crystal: every inclined bond has n_y ≠ 0, so σ_yy = (1/V) Σ f n_y r_y = 0
    # with f ≥ 0 forces them all to zero: the polytope is flat (no point with every f > 0).
    # σ_yy < 0 needs tension.  Both say so and return no sample.
    net = lattice(6)
    flat = forces.force_network_ensemble(net, stress=np.diag([1e-3, 0.0]))
    assert flat.status is EnsembleStatus.NO_INTERIOR and flat.samples.shape == (0, 108)
    assert "zero force" in flat.message and flat.null_dim == 108 - (2 * 35 + 3)
    pulled = forces.force_network_ensemble(net, stress=np.diag([1e-3, -1e-4]))
    assert pulled.status is EnsembleStatus.NO_INTERIOR and "tensile" in pulled.message
    # an isotropic stress is fine: three scale rows, k = N_c − (2(N − 1) + 3)
    iso = forces.force_network_ensemble(net, stress=np.diag([1e-3, 1e-3]), samples=20)
    assert iso.sampled and iso.null_dim == 108 - 73
    assert iso.scale_error.max() < 1e-14
    for f in iso.samples:
        np.testing.assert_allclose(net.virial_stress(f), 1e-3 * np.eye(2), atol=1e-17)


# -- jammed packings ---------------------------------------------------------------------------
def test_jammed_packing_at_p_1e4(solved_256):
    # N = 256 at p = 1e-4 (the session's packing): a few excess contacts, a small polytope
    # around the solved forces.  The P(f) of the ensemble, in units of ⟨f⟩, is that of the
    # pooled samples.
    net, sol = solved_256
    assert net.excess > 0
    res = forces.force_network_ensemble(net, samples=400, seed=0)
    assert res.sampled and res.null_dim == net.excess
    assert res.residual.max() < 1e-13 and res.pressure_error.max() < 1e-14
    assert res.min_force.min() >= 0 and res.start_min_force > 0
    x = res.pooled()
    assert x.size == 400 * net.n_contacts and x.mean() == pytest.approx(1.0)
    pf = stats.force_distribution(x, normalize="none", bins=30, range=(0, 4))
    assert np.sum(pf.density * np.diff(pf.edges)) == pytest.approx(1.0, abs=0.01)
    solved = sol.backbone_forces / sol.backbone_forces.mean()
    assert res.ratio == pytest.approx(np.mean(solved ** 2), abs=0.05)
    assert ks_2samp(x, solved).statistic < 0.05
    s = res.summary()
    assert s["status"] == "sampled" and s["n_samples"] == 400 and "samples" not in s


def test_walled_packing_two_pistons(walls_128):
    # Walls held by two pistons: the rows σ_xx and σ_yy are both imposed (stress_rows 2), as
    # in the force solve; each sample carries the packing's own wall stresses.
    net = forces.contact_network(walls_128)
    assert net.stress_rows == 2
    res = forces.force_network_ensemble(net, samples=50)
    assert res.sampled and res.stress is not None and res.null_dim == net.excess
    assert res.scale_error.max() < 1e-13 and res.residual.max() < 1e-13
    want = np.diag(np.diag(net.virial_stress()))
    for f in res.samples[::10]:
        s = net.virial_stress(f)
        np.testing.assert_allclose(np.diag(s), np.diag(want), rtol=1e-12)


def test_bad_input():
    net = lattice(4)
    cases = [
        (dict(samples=-3), r"samples must be > 0, got -3"),
        (dict(samples=0), r"samples must be > 0, got 0"),
        (dict(samples=2.5), r"samples must be an integer"),
        (dict(thin=0), r"thin must be > 0, got 0"),
        (dict(burn_in=-1), r"burn_in must be >= 0, got -1"),
        (dict(directions="random"), r"directions must be one of 'basis', 'sphere'"),
        (dict(seed=-1), r"seed must be >= 0"),
        (dict(pressure=0.0), r"pressure must be > 0"),
        (dict(pressure=1.0, stress=np.eye(2)), r"not both"),
    ]
    for kw, match in cases:
        with pytest.raises(InputError, match=match):
            forces.force_network_ensemble(net, **kw)
    with pytest.raises(InputError, match="network must be a forces.ContactNetwork"):
        forces.force_network_ensemble("x")


# -- slow: the error of the tail fit, and a larger packing -----------------------------------
@pytest.mark.slow
def test_lattice_tail_error_is_calibrated(crystal):
    # Eight chains (seeds 0–7) of 2000 samples on the 16 × 16 crystal.  (1) The jackknife error
    # of each chain's α is right: the chains' α about their mean have χ²/dof in [0.2, 2.6] (the
    # 99 % range for 7 degrees of freedom; measured 0.66), and each chain is within 3σ of 2.
    # (2) Their mean (2.13 ± 0.04 here, 2.07 ± 0.05 over seeds 0–13) is within 0.2 of the
    # asymptotic α = 2.0: a window over [2, 4.2]⟨f⟩ measures a local exponent, which falls as
    # the window moves out (over seeds 0–13: 2.14 ± 0.02 from 1.5⟨f⟩, 2.07 from 2⟨f⟩,
    # 2.01 ± 0.13 from 2.5⟨f⟩), so its distance from the asymptotic value is of the order of
    # that drift, ≈ 0.13 per ⟨f⟩ of window start; 0.2 allows for it.
    fits = [tail_exponent(forces.force_network_ensemble(crystal, samples=2000, seed=s).samples)
            for s in range(8)]
    alpha = np.array([a for a, _, _ in fits])
    err = np.array([e for _, e, _ in fits])
    for a, e, _ in fits:
        assert abs(a - 2.0) < 3 * e, fits
    chi2 = float(np.sum(((alpha - alpha.mean()) / err) ** 2) / 7)
    assert 0.2 < chi2 < 2.6, (chi2, fits)
    assert abs(alpha.mean() - 2.0) < 0.2, fits


@pytest.mark.slow
def test_jammed_packing_1024():
    # N = 1024 at p = 1e-4: tens of excess contacts; the ensemble stays close to the solved
    # forces (the polytope is small around them), every sample balanced to rounding.
    net = forces.contact_network(jam(1024, 1e-4, 1))
    sol = forces.solve_forces(net)
    res = forces.force_network_ensemble(net, samples=1000, seed=0)
    assert res.sampled and res.null_dim == net.excess > 10
    assert res.residual.max() < 1e-13 and res.pressure_error.max() < 1e-14
    solved = sol.backbone_forces / sol.backbone_forces.mean()
    assert res.ratio == pytest.approx(np.mean(solved ** 2), abs=0.05)
    assert ks_2samp(res.pooled(), solved).statistic < 0.05
