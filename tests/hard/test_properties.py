"""Property tests across packages (hypothesis): symmetries the physics has must hold in the code.

* translation invariance: shifting every disk of a periodic packing by one vector changes nothing
  physical: the same contacts, the same solved forces, the same P(f) and layer loads;
* permutation invariance: relabelling the disks permutes contacts and forces and leaves every
  statistic unchanged;
* force balance: after ``forces.solve_forces`` every backbone disk has Σ_c f_c n_c = 0;
* the layer load W_j does not depend on where the line is (``stats.layer_loads``,
  ``stats.cut_load``);
* H per layer is invariant under a uniform scaling of every force.

Tolerance arguments (measured on the session packings, 256 disks, box L ≈ 16–19):

* A shifted packing is wrapped back into [0, L), so every coordinate is rounded once: an absolute
  error of ~eps·L ≈ 4e-15.  Quantities that depend on geometry alone (contact normals, branch
  vectors) move by ~4e-15 / d relative, and the solved forces of a geometric method (``splu`` for
  an isostatic backbone, ``min_norm``) by at most κ·eps ≈ 1e3 · 2e-16 ≈ 2e-13 of ⟨f⟩ with the
  condition numbers κ ~ 1e3 of these networks (measured: ≤ 8e-14).  So 1e-12 · ⟨f⟩.
* The elastic choice ``nearest_law`` also uses the contact-law forces f = δ/σ, and the overlap
  δ = σ − d ~ ⟨f⟩ σ ≈ 1e-4 carries the same 4e-15 absolute rounding: 4e-15/1e-4 = 4e-11 of ⟨f⟩ in
  the worst case (measured: ≤ 1e-12).  So 1e-10 · ⟨f⟩ there.
* A permutation only reorders sums and the sparse factorisation's pivots: the same κ·eps bound.
* A wrong shift convention (an image missed, a normal flipped) changes forces by O(⟨f⟩), a wrong
  contact set changes the key sets; either is far outside these tolerances.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import forces
import packing
import stats

#: hypothesis settings shared by every test here: few examples (each one solves a 256-disk
#: network, ~0.05 s), no deadline (the first example may compile numba kernels)
FEW = settings(max_examples=12, deadline=None,
               suppress_health_check=[HealthCheck.function_scoped_fixture,
                                      HealthCheck.too_slow])

GEOMETRIC_RTOL = 1e-12   # of <f>; see the module docstring
ELASTIC_RTOL = 1e-10     # of <f>, nearest_law (uses overlaps); see the module docstring


def _rebuild(p, positions=None, radii=None):
    """The packing as an imported one (the same construction path for the original and the
    transformed copies; a jammed Packing carries its minimiser diagnostics, an imported one not)."""
    return packing.Packing.from_arrays(p.positions if positions is None else positions,
                                       p.radii if radii is None else radii, tuple(p.box),
                                       p.boundary, contact_law=p.contact_law)


def _keyed(net, f):
    """{(i, j): force} over the backbone contacts (no pair touches twice in these boxes)."""
    bc = net.backbone_contacts
    out = {}
    for a, b, x in zip(net.i[bc], net.j[bc], f[bc]):
        key = (int(a), int(b))
        assert key not in out, f"pair {key} touches through two images: key by image instead"
        out[key] = float(x)
    return out


def _max_rel_diff(A, B, scale):
    assert A.keys() == B.keys()
    return max(abs(A[k] - B[k]) for k in A) / scale


@pytest.fixture(scope="module")
def cases(periodic_256, periodic_256_low):
    """(packing, rebuilt network, pressure) of the two periodic fixtures: hyperstatic (p = 1e-4)
    and isostatic (p = 1e-6)."""
    out = {}
    for name, p in (("p1e-4", periodic_256), ("p1e-6", periodic_256_low)):
        q = _rebuild(p)
        out[name] = (q, forces.contact_network(q), float(p.scene.pressure))
    return out


# ------------------------------------------------------------------------------------------------
# translation
# ------------------------------------------------------------------------------------------------

@FEW
@given(which=st.sampled_from(["p1e-4", "p1e-6"]), method=st.sampled_from(["auto", "min_norm"]),
       sx=st.floats(-50.0, 50.0), sy=st.floats(-50.0, 50.0))
def test_translation_invariance(cases, which, method, sx, sy):
    p, net, pressure = cases[which]
    q = _rebuild(p, positions=p.positions + np.array([sx, sy]))
    nq = forces.contact_network(q)
    # the same contact set (keyed by disk pair) and the same rattlers
    assert np.array_equal(nq.rattler, net.rattler)
    assert nq.n_contacts == net.n_contacts
    s0 = forces.solve_forces(net, method=method, pressure=pressure)
    s1 = forces.solve_forces(nq, method=method, pressure=pressure)
    assert s1.status == s0.status and s1.method == s0.method
    tol = ELASTIC_RTOL if s0.method == "nearest_law" else GEOMETRIC_RTOL
    assert _max_rel_diff(_keyed(net, s0.forces), _keyed(nq, s1.forces), s0.mean_force) <= tol
    # P(f): forces in units of their mean; sorted values agree to the same tolerance, and the
    # histograms agree bin by bin (no force lies within 1e-10 of a bin edge here, see below)
    f0 = np.sort(s0.backbone_forces) / s0.mean_force
    f1 = np.sort(s1.backbone_forces) / s1.mean_force
    np.testing.assert_allclose(f1, f0, rtol=0, atol=10 * tol)
    if f0[0] >= 0:  # min_norm may hold tensile forces, which P(f) refuses
        edges = np.linspace(0.0, 5.0, 26)
        assert np.min(np.abs(f0[:, None] - edges[None, :])) > 100 * tol  # bins are decidable
        d0 = stats.force_distribution(s0.backbone_forces, bins=25, range=(0.0, 5.0))
        d1 = stats.force_distribution(s1.backbone_forces, bins=25, range=(0.0, 5.0))
        assert np.array_equal(d0.counts, d1.counts)
    # layer loads through the same physical lines (shifted with the disks): W_j is a sum of
    # ~100 forces of size <f>, so the same tolerance times 100 on |W| ~ 10 <f> is ample
    L = np.array(tuple(p.box))
    X = (np.arange(8) + 0.5) * L[0] / 8
    l0 = stats.layer_loads(net, s0, positions=X)
    l1 = stats.layer_loads(nq, s1, positions=X + sx)
    np.testing.assert_allclose(l1.loads, l0.loads, rtol=100 * tol)
    np.testing.assert_allclose(l1.expected, l0.expected, rtol=100 * tol)


# ------------------------------------------------------------------------------------------------
# permutation
# ------------------------------------------------------------------------------------------------

@FEW
@given(which=st.sampled_from(["p1e-4", "p1e-6"]), seed=st.integers(0, 2**32 - 1))
def test_permutation_invariance(cases, which, seed):
    p, net, pressure = cases[which]
    perm = np.random.default_rng(seed).permutation(p.n)  # new disk k is old disk perm[k]
    q = _rebuild(p, positions=p.positions[perm], radii=p.radii[perm])
    nq = forces.contact_network(q)
    assert np.array_equal(nq.rattler, net.rattler[perm])
    assert np.array_equal(nq.z, net.z[perm])
    s0 = forces.solve_forces(net, pressure=pressure)
    s1 = forces.solve_forces(nq, pressure=pressure)
    assert s1.status == s0.status and s1.null_dim == s0.null_dim
    A = _keyed(net, s0.forces)
    B = {tuple(sorted((int(perm[a]), int(perm[b])))): x
         for (a, b), x in _keyed(nq, s1.forces).items()}
    tol = ELASTIC_RTOL if s0.method == "nearest_law" else GEOMETRIC_RTOL
    assert _max_rel_diff(A, B, s0.mean_force) <= tol
    # statistics do not know the labels
    assert s1.mean_force == pytest.approx(s0.mean_force, rel=tol)
    np.testing.assert_allclose(s1.stress, s0.stress, rtol=0, atol=tol * np.abs(s0.stress).max())
    z0, z1 = stats.z_distribution(net), stats.z_distribution(nq)
    assert np.array_equal(z0.counts, z1.counts)
    g0, g1 = stats.network_grains(net, s0), stats.network_grains(nq, s1)
    assert g0.n == g1.n
    np.testing.assert_array_equal(np.sort(perm[g1.grains]), np.sort(g0.grains))
    l0 = stats.layer_loads(net, s0, n_layers=10)
    l1 = stats.layer_loads(nq, s1, n_layers=10)
    np.testing.assert_allclose(l1.loads, l0.loads, rtol=100 * tol)
    np.testing.assert_array_equal(np.diff(l1.grain_offsets), np.diff(l0.grain_offsets))


# ------------------------------------------------------------------------------------------------
# force balance of the solved forces
# ------------------------------------------------------------------------------------------------

def _net_forces(net, f):
    """Σ_c (force on each disk) in plain numpy: contact c pushes i by −f n_c and j by +f n_c
    (n_c from i towards j, compressive forces positive); wall contacts push i only."""
    bc = net.backbone_contacts
    fn = f[bc, None] * np.asarray(net.normal)[bc]
    out = np.zeros((net.n, 2))
    np.add.at(out, net.i[bc], -fn)
    j = net.j[bc]
    disk = j >= 0
    np.add.at(out, j[disk], fn[disk])
    return out[net.backbone]


@FEW
@given(which=st.sampled_from(["periodic_256", "periodic_256_low", "walls_128"]),
       method=st.sampled_from(["auto", "min_norm", "nearest_law", "splu"]),
       log_p=st.floats(-8.0, 0.0))
def test_solved_forces_balance_every_backbone_disk(request, which, method, log_p):
    p = request.getfixturevalue(which)
    net = forces.contact_network(p)
    try:
        sol = forces.solve_forces(net, method=method, pressure=10.0 ** log_p)
    except packing.InputError as exc:
        # splu refuses non-square systems: only acceptable for a hyperstatic backbone
        assert method == "splu" and net.excess != 0, exc
        return
    F = _net_forces(net, sol.forces)
    # each disk sums z ~ 4–6 forces of size <f> with relative rounding eps, after a solve with
    # one refinement step: the residual is ~kappa eps <f> <= 1e-13 <f>; 1e-12 argued in the brief
    assert np.abs(F).max() <= 1e-12 * sol.mean_force, np.abs(F).max() / sol.mean_force
    # and the solution's own report agrees with the independent sum
    assert sol.residual <= 1e-12
    assert np.all(np.isfinite(sol.forces))
    # the imposed pressure is met (scale row), to the same relative rounding
    assert sol.pressure == pytest.approx(10.0 ** log_p, rel=1e-12)


# ------------------------------------------------------------------------------------------------
# the layer load does not depend on the line
# ------------------------------------------------------------------------------------------------

@FEW
@given(which=st.sampled_from(["periodic_256", "periodic_256_low", "walls_128"]),
       axis=st.sampled_from(["x", "y"]),
       fracs=st.lists(st.floats(0.001, 0.999), min_size=1, max_size=12))
def test_layer_load_independent_of_line_position(request, which, axis, fracs):
    p = request.getfixturevalue(which)
    net = forces.contact_network(p)
    sol = forces.solve_forces(net)
    L = float(net.box[0 if axis == "x" else 1])
    X = np.asarray(fracs) * L
    ly = stats.layer_loads(net, sol, axis=axis, positions=X)
    # W_j sums O(100) terms of size <f> ~ W/10; rounding gives ~1e-15 relative and the balance
    # residual 1e-13 <f> per disk summed over <= 256 disks ~3e-11 <f> ~ 3e-12 W (see
    # tests/test_layers.py): 1e-10 relative; a definition error shows at ~1e-2
    scale = abs(ly.expected)
    assert scale > 0
    np.testing.assert_allclose(ly.loads, ly.expected, rtol=0, atol=1e-10 * scale)
    # the two crossing-sum routes give the same number wherever the line is
    for edge in ("left", "centre"):
        cl = stats.cut_load(net, sol, X, axis=axis, edge=edge)
        np.testing.assert_allclose(cl, ly.loads, rtol=0, atol=1e-10 * scale)
    if net.periodic:
        # periodic: the same line seen through any image
        k = np.arange(X.size) % 3 - 1
        ly2 = stats.layer_loads(net, sol, axis=axis, positions=X + k * L)
        np.testing.assert_allclose(ly2.loads, ly.loads, rtol=0, atol=1e-10 * scale)


# ------------------------------------------------------------------------------------------------
# H is invariant under a uniform force scaling
# ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def z4_layer(periodic_256, periodic_256_low):
    """Z = 4 grains of both periodic fixtures (forces in units of their mean) and the forward /
    reverse hemisphere samples of their contact ends (n_x > 0 / n_x <= 0)."""
    fs, ths = [], []
    for p in (periodic_256, periodic_256_low):
        net = forces.contact_network(p)
        sol = forces.solve_forces(net)
        ng = stats.network_grains(net, sol, z=4)
        fs.append(np.asarray(ng.states.forces) / sol.mean_force)
        ths.append(np.asarray(ng.states.theta))
    f, th = np.concatenate(fs), np.concatenate(ths)
    fwd = np.cos(th) > 0
    return f, th, f[fwd], f[~fwd]


@FEW
@given(log_lam=st.floats(-6.0, 6.0), coords=st.sampled_from(["cone", "loads"]))
def test_sample_h_invariant_under_force_scaling(z4_layer, log_lam, coords):
    f, th, fw, rv = z4_layer
    assert f.shape[0] >= 60  # enough grains for the 6-D estimate
    lam = math.exp(log_lam)
    h0 = stats.sample_h(f, th, forward_sample=fw, reverse_sample=rv, coords=coords)
    h1 = stats.sample_h(lam * f, th, forward_sample=lam * fw, reverse_sample=lam * rv,
                        coords=coords)
    assert math.isfinite(h0.H)
    # exact identity up to rounding: the k-NN coordinates are standardised log loads / cone
    # coordinates (shift by log lam) and 1-D distances in log f are unchanged; rounding of
    # log(lam f) is ~|log lam| eps ~ 1e-15 relative, magnified at most by 1/(nearest-neighbour
    # distance) ~ 1e3 in the log of a k-NN distance: 1e-9 absolute leaves margin, while a
    # missing normalisation would show as 2|log lam| (up to 12 nats)
    assert h1.H == pytest.approx(h0.H, abs=1e-9)
    assert h1.e_log_rho - h0.e_log_rho == pytest.approx(-2 * log_lam, abs=1e-9)
    assert h1.e_log_upsilon - h0.e_log_upsilon == pytest.approx(-2 * log_lam, abs=1e-9)


def test_sample_h_scaling_check_can_fail(z4_layer):
    """The same comparison detects a non-uniform change: scaling only the forward contacts
    (which unbalances the grains, so the loads are the coordinates)."""
    f, th, _, _ = z4_layer
    h0 = stats.sample_h(f, th, coords="loads")
    h1 = stats.sample_h(np.where(np.cos(th) > 0, 5.0 * f, f), th, coords="loads")
    assert abs(h1.H - h0.H) > 0.1
