"""Tests of stats.layer_loads: the conserved layer load W_j, its independent routes, and H per
layer.

Tolerance arguments.  W_j is a sum of O(100) terms f_c n_x of size O(⟨f⟩) that all have the same
sign pattern up to a few cancellations, so rounding alone leaves |ΔW|/W of a few 1e-16 per term
times √(terms), i.e. ~1e-15.  On solved forces the balance residual is ~1e-15 ⟨f⟩ per disk
(ForceSolution.residual); summed over the ≤ 256 disks between two lines that is ≤ ~3e-13 ⟨f⟩,
while W ~ 10 ⟨f⟩.  So 1e-10 (the brief's bound) leaves three orders of margin and still catches
any definition error, which shows up at O(1/grains per layer) ~ 1e-2 (see
test_wrong_definition_is_not_conserved).  Contact-law forces are unbalanced by the minimiser's
residual; the exact bound on |W_j − W_k| is the sum of |net axial force| over the disks between
the lines, which Layers.imbalance (the sum over all disks) bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import forces
import stats
from packing.validation import InputError


@pytest.fixture(scope="module")
def ensemble_400():
    """Three periodic packings of 400 disks (p = 1e-4): ~10 Z = 4 grains per line each."""
    import packing

    out = []
    for seed in (21, 22, 23):
        net = forces.contact_network(packing.jam(packing.Scene(n=400, pressure=1e-4, seed=seed)))
        out.append((net, forces.solve_forces(net)))
    return out


@pytest.fixture(scope="module")
def solved_walls(walls_128):
    net = forces.contact_network(walls_128)
    return net, forces.solve_forces(net)


def reference_load(net, f, X, axis=0, rule="left_edge"):
    """Plain-Python layer load by the paper's recipe, grain by grain.

    For every backbone disk i the line X intersects (periodic distance < r_i), take the image of
    i that the line cuts; for each of its contacts find the touched body in that frame and, if
    it lies wholly on the +axis side (left edge x_k − r_k > X; the far wall), add the axial
    component of the force i exerts on it.  ``rule="centre"`` (partner centre beyond the line)
    is a deliberately wrong variant.
    """
    L = net.box[axis]
    total = 0.0
    bc = set(net.backbone_contacts.tolist())
    far = 1 if axis == 0 else 3
    for i in net.backbone.tolist():
        xi = net.positions[i, axis] % L if net.periodic else net.positions[i, axis]
        ri = net.radii[i]
        img = None
        for m in ((-1, 0, 1) if net.periodic else (0,)):
            if abs(xi + m * L - X) < ri:
                img = m
        if img is None:
            continue
        x_img = xi + img * L
        for c in bc:
            a, b = int(net.i[c]), int(net.j[c])
            for me, other, sgn in ((a, b, 1.0), (b, a, -1.0)):
                if me != i:
                    continue
                n_out = sgn * net.normal[c]
                if other < 0:
                    if sgn > 0 and -1 - other == far:
                        total += f[c] * n_out[axis]
                    continue
                xk = x_img + sgn * net.branch[c, axis]
                edge = xk - net.radii[other] if rule == "left_edge" else xk
                if edge > X:
                    total += f[c] * n_out[axis]
    return total


@pytest.mark.parametrize("axis", ["x", "y"])
def test_load_conserved_periodic_solved(solved_256, axis):
    net, sol = solved_256
    assert sol.residual < 1e-12
    ly = stats.layer_loads(net, sol, axis=axis, n_layers=97)
    ax = "xy".index(axis)
    sigmaL = sol.stress[ax, ax] * net.box[1 - ax]
    assert ly.expected == pytest.approx(sigmaL, rel=1e-14)
    assert ly.max_rel_dev < 1e-10, ly.max_rel_dev
    assert np.all(np.abs(ly.cut_loads - sigmaL) < 1e-10 * sigmaL)   # centre-segment route
    assert np.all(ly.n_grains > 0)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_load_conserved_walls_equals_wall_load(solved_walls, axis):
    net, sol = solved_walls
    ly = stats.layer_loads(net, sol, axis=axis, n_layers=41)
    ax = "xy".index(axis)
    wall = sol.wall_loads[1 if ax == 0 else 3] * net.box[1 - ax]   # load per length × length
    assert ly.expected == pytest.approx(wall, rel=1e-12)
    assert ly.max_rel_dev < 1e-10, ly.max_rel_dev
    # the opposite wall carries the same load (balance of the whole packing)
    assert sol.wall_loads[0 if ax == 0 else 2] * net.box[1 - ax] == pytest.approx(wall, rel=1e-10)
    assert ly.stress_load == pytest.approx(wall, rel=1e-10)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_reference_implementation_contact_law_forces(solved_256, axis):
    """The vectorised load equals the plain grain-by-grain recipe on *unbalanced* forces (where
    different definitions of the load give different numbers) to rounding."""
    net, _ = solved_256
    f = np.asarray(net.force)
    X = np.array([0.37, 3.1, 7.77, 11.0]) * net.box["xy".index(axis)] / 12.0
    ly = stats.layer_loads(net, f, axis=axis, positions=X)
    ref = np.array([reference_load(net, f, x, "xy".index(axis)) for x in X])
    np.testing.assert_allclose(ly.loads, ref, rtol=1e-13)
    # the left-edge crossing formula is the same definition, also off balance
    np.testing.assert_allclose(stats.cut_load(net, f, X, axis=axis, edge="left"), ly.loads,
                               rtol=1e-13)


def test_contact_law_forces_agree_to_the_residual(solved_256):
    net, _ = solved_256
    for axis in "xy":
        ly = stats.layer_loads(net, net.force, axis=axis, n_layers=64)
        # exact bound: |W_j − W_k| <= Σ |net axial force| <= imbalance; and the mean over lines
        # differs from σL by at most Σ r_i |F_i| / L <= max r · imbalance / L
        bound = ly.imbalance * (1.0 + float(net.radii.max()) / ly.length)
        assert np.max(np.abs(ly.loads - ly.loads[0])) <= ly.imbalance
        assert np.max(np.abs(ly.loads - ly.expected)) <= bound + 1e-14 * ly.expected
        assert ly.imbalance / ly.expected < 1e-5   # the minimiser did balance the disks


def test_wrong_definition_is_not_conserved(solved_256):
    """The test can fail: classifying partners by their centre instead of their left edge breaks
    the conservation at the 1e-3 level or worse."""
    net, sol = solved_256
    f = sol.forces
    X = np.linspace(0.5, net.box[0] - 0.5, 9)
    good = np.array([reference_load(net, f, x) for x in X])
    bad = np.array([reference_load(net, f, x, rule="centre") for x in X])
    assert np.ptp(good) / good.mean() < 1e-10
    assert np.ptp(bad) / good.mean() > 1e-3


@settings(max_examples=25, deadline=None)
@given(st.floats(0.0, 1.0, allow_nan=False, exclude_max=True), st.sampled_from(["x", "y"]))
def test_property_load_independent_of_line_position(solved_256, frac, axis):
    net, sol = solved_256
    L = net.box["xy".index(axis)]
    ly = stats.layer_loads(net, sol, axis=axis, positions=[frac * L, (frac * L + 0.123) % L])
    assert ly.max_rel_dev < 1e-10


def test_layer_samples_and_grains(solved_256):
    net, sol = solved_256
    ly = stats.layer_loads(net, sol, n_layers=10)
    for j in range(ly.n):
        g = ly.layer_grains(j)
        d = np.abs((net.positions[g, 0] - ly.x[j] + 0.5 * ly.length) % ly.length
                   - 0.5 * ly.length)
        assert np.all(d < net.radii[g])
        assert not np.any(net.rattler[g])
        fw, rv = ly.samples(j)
        # every contact end of the layer's grains is in exactly one hemisphere sample
        assert fw.size + rv.size == int(np.sum(net.z[g]))


def test_bad_input(solved_walls, solved_256):
    net, sol = solved_walls
    with pytest.raises(InputError, match="positions"):
        stats.layer_loads(net, sol, positions=[-1.0])
    with pytest.raises(InputError, match="axis"):
        stats.layer_loads(net, sol, axis="z")
    with pytest.raises(InputError, match="n_layers must be"):
        stats.layer_loads(net, sol, n_layers=0)


# ------------------------------------------------------------------------------------------------
# H per layer
# ------------------------------------------------------------------------------------------------

def test_h_invariant_under_force_scaling(ensemble_400):
    """Exact identity: all forces × λ leaves H unchanged and shifts E[log ρ] by −2 log λ."""
    items = ensemble_400
    lam = 37.5
    kw = dict(n_layers=3, min_grains=12, normalize="none", n_groups=3)
    a = stats.layer_entropy([(n, s.forces) for n, s in items], **kw)
    b = stats.layer_entropy([(n, lam * s.forces) for n, s in items], **kw)
    assert a.layer.size >= 2, a.excluded
    assert np.array_equal(a.layer, b.layer)
    # rounding only: coordinates shift by log λ, whitening and log-f distances are unchanged
    np.testing.assert_allclose(b.H, a.H, atol=1e-9)
    np.testing.assert_allclose(b.e_log_rho - a.e_log_rho, -2 * math.log(lam), atol=1e-9)
    np.testing.assert_allclose(b.e_log_upsilon - a.e_log_upsilon, -2 * math.log(lam), atol=1e-9)
    np.testing.assert_allclose(b.H_err, a.H_err, atol=1e-9)
    assert np.all(np.isfinite(a.H)) and np.all(np.isfinite(a.H_err)) and np.all(a.H_err > 0)


def test_h_matches_array_level_estimator(ensemble_400):
    """One layer pooled over three packings: H equals the array-level estimators (grain
    coordinates + KL, mean_log_upsilon) on the same grains and samples, same relabelling --
    with Υ± from every contact end the line cuts ("all") and from the Z = 4 grains' own
    contacts ("z4", the default), whose hemisphere samples are built here by hand."""
    le = stats.layer_entropy(ensemble_400, n_layers=1, min_grains=7, seed=5, n_groups=3,
                             upsilon_population="all")
    z4 = stats.layer_entropy(ensemble_400, n_layers=1, min_grains=7, seed=5, n_groups=3)
    assert le.layer.size == z4.layer.size == 1, (le.excluded, z4.excluded)
    assert le.upsilon_population == "all" and z4.upsilon_population == "z4"
    lab, _, fw, _, rv, _ = _pooled_layer(ensemble_400, seed=5)
    gc = stats.h.grain_coordinates(lab.forces, lab.theta, gap_min=le.gap_min, labelled=True)
    from stats.h import grainspace as GS
    from stats.h import kl as KL

    kl, mlj = GS._whitened_entropy(gc.y[:, :5], gc.y[:, 5], gc.log_jacobian, k=KL.DEFAULT_K,
                                    norm="euclidean", whiten=True, workers=1)
    ups = stats.h.mean_log_upsilon(lab.forces, lab.theta, fw, rv)
    assert le.H[0] == pytest.approx(-(kl.h - mlj) - ups.mean, abs=1e-12)
    assert le.n_grains[0] == lab.forces.shape[0]
    # "z4": the same ρ term, Υ± from the grains' own contacts split by the sign of cos θ
    fwd = np.cos(lab.theta) > 0
    ups4 = stats.h.mean_log_upsilon(lab.forces, lab.theta, lab.forces[fwd], lab.forces[~fwd])
    assert z4.e_log_rho[0] == le.e_log_rho[0]
    assert z4.H[0] == pytest.approx(-(kl.h - mlj) - ups4.mean, abs=1e-12)
    assert (z4.n_forward[0], z4.n_reverse[0]) == (int(fwd.sum()), int((~fwd).sum()))
    assert z4.n_forward[0] + z4.n_reverse[0] == 4 * lab.forces.shape[0]
    # the populations differ (so the comparison above is not vacuous): the line also cuts
    # grains with Z != 4, whose contacts only "all" counts
    assert le.n_forward[0] > z4.n_forward[0]
    assert abs(ups4.mean - ups.mean) > 1e-3
    # one packing: no replicates, the error is NaN and the notes say so
    one = stats.layer_entropy(ensemble_400[:1], n_layers=1, min_grains=7)
    assert one.n_groups == 0
    assert any("one packing" in s for s in one.notes)
    assert np.all(np.isnan(one.H_err))


def test_layers_without_z4_grains_are_excluded_not_nan(solved_walls):
    """Walls with bulk = 4: layers within 4 diameters of the x-walls have no bulk grains; they
    are excluded with a reason and the result arrays hold no NaN."""
    net, sol = solved_walls
    le = stats.layer_entropy([solved_walls, (net, sol.forces * 1.0)], n_layers=12, bulk=4.0,
                             min_grains=8, n_groups=2)
    excl = dict(le.excluded)
    near = np.flatnonzero(~le.bulk)
    assert near.size >= 2
    assert set(near.tolist()) <= set(excl)
    assert all("no Z = 4 grains" in excl[j] for j in near)
    assert np.all(np.isfinite(le.H))
    assert le.H.size == le.layer.size == int(le.included.sum())
    # nothing at all qualifies: empty, flagged, no NaN
    none = stats.layer_entropy([solved_walls], n_layers=4, min_grains=10 ** 6)
    assert none.H.size == 0 and len(none.excluded) == 4


def test_layer_entropy_bad_items():
    with pytest.raises(InputError, match="each item"):
        stats.layer_entropy([object()])
    with pytest.raises(InputError, match="at least one"):
        stats.layer_entropy([])


def _pooled_layer(ensemble, seed):
    """Grains and hemisphere samples of the single mid-box layer pooled over the ensemble, with
    packing labels, built from the array-level functions (as in layer_entropy, n_layers=1)."""
    f4, t4, g4, fw, fwg, rv, rvg = [], [], [], [], [], [], []
    for i, (net, sol) in enumerate(ensemble):
        f = sol.forces / sol.backbone_forces.mean()
        ly = stats.layer_loads(net, f, positions=[0.5 * net.box[0]])
        ng = stats.network_grains(net, f)
        sel = np.isin(ng.grains, ly.layer_grains(0))
        f4.append(ng.states.forces[sel])
        t4.append(ng.states.theta[sel])
        g4.append(np.full(int(sel.sum()), i))
        a, b = ly.samples(0)
        fw.append(a)
        rv.append(b)
        fwg.append(np.full(a.size, i))
        rvg.append(np.full(b.size, i))
    cat = np.concatenate
    lab = stats.labelled_first_contact(stats.grain_states(cat(f4), cat(t4)), seed=seed)
    return lab, cat(g4), cat(fw), cat(fwg), cat(rv), cat(rvg)


def test_shared_replicates_equal_fresh_estimates_on_a_real_layer(ensemble_400):
    """layer_entropy's default ("shared") jackknife on a real pooled layer: the full-sample values
    are those of the per-replicate path ("refit") exactly, and every replicate equals a fresh
    KL query on the replicate's points in the full sample's whitened metric plus a fresh
    mean_log_upsilon on the replicate's grains and samples -- so the error bars, rebuilt here
    from those fresh estimates, agree to rounding of the final sum (1e-12)."""
    from stats.h import grainspace as GS
    from stats.h import kl as KL
    from stats.h import upsilon as UPS

    kw = dict(n_layers=1, min_grains=7, seed=5, n_groups=3, upsilon_population="all")
    le = stats.layer_entropy(ensemble_400, **kw)
    ref = stats.layer_entropy(ensemble_400, replicates="refit", **kw)
    assert le.layer.size == ref.layer.size == 1, (le.excluded, ref.excluded)
    assert le.replicates == "shared" and ref.replicates == "refit"
    for a in ("H", "e_log_rho", "e_log_upsilon"):
        np.testing.assert_array_equal(getattr(le, a), getattr(ref, a))
    lab, g, fw, fwg, rv, rvg = _pooled_layer(ensemble_400, seed=5)
    gc = stats.h.grain_coordinates(lab.forces, lab.theta, gap_min=le.gap_min, labelled=True)
    pts, per, logdet_w, log_scale = GS._whitened_points(gc.y[:, :5], gc.y[:, 5],
                                                         gc.log_jacobian, k=4, whiten=True)
    reps = []
    for d in range(3):
        keep = g != d
        kl = KL.kl_entropy(pts[keep], periods=per)
        e_rho = -(kl.h - (float(np.mean(gc.log_jacobian[keep])) + logdet_w + log_scale))
        u = UPS.mean_log_upsilon(lab.forces[keep], lab.theta[keep], fw[fwg != d],
                                 rv[rvg != d]).mean
        reps.append((e_rho, u))
    reps = np.array(reps)

    def se(v):
        return math.sqrt(2 / 3 * float(np.sum((v - v.mean()) ** 2)))

    assert le.e_log_rho_err[0] == pytest.approx(se(reps[:, 0]), abs=1e-12)
    assert le.e_log_upsilon_err[0] == pytest.approx(se(reps[:, 1]), abs=1e-12)
    assert le.H_err[0] == pytest.approx(se(reps[:, 0] - reps[:, 1]), abs=1e-12)
    # the 1-D term has no whitening: its replicates are the refit ones exactly
    assert le.e_log_upsilon_err[0] == ref.e_log_upsilon_err[0]
    with pytest.raises(InputError, match="replicates"):
        stats.layer_entropy(ensemble_400, replicates="bootstrap", **kw)


def test_z4_replicates_and_pooled_layers(ensemble_400):
    """Default ("z4") Υ±: the shared-search replicates equal the refit ones for the 1-D term
    exactly, and LayerEntropy.pooled is the jackknife of the layer-mean over the same groups."""
    kw = dict(n_layers=3, min_grains=12, seed=2, n_groups=3)
    le = stats.layer_entropy(ensemble_400, **kw)
    ref = stats.layer_entropy(ensemble_400, replicates="refit", **kw)
    assert le.layer.size >= 2, le.excluded
    np.testing.assert_array_equal(le.H, ref.H)
    np.testing.assert_array_equal(le.e_log_upsilon_err, ref.e_log_upsilon_err)
    assert le.H_replicates.shape == (le.layer.size, 3)
    se = np.sqrt(2 / 3 * np.sum((le.H_replicates - le.H_replicates.mean(axis=1, keepdims=True))
                                ** 2, axis=1))
    np.testing.assert_allclose(se, le.H_err, atol=1e-12)
    h, err, n = le.pooled()
    reps = le.H_replicates.mean(axis=0)
    assert h == pytest.approx(float(le.H.mean()), abs=1e-12)
    assert err == pytest.approx(math.sqrt(2 / 3 * float(np.sum((reps - reps.mean()) ** 2))),
                                abs=1e-12)
    assert n == pytest.approx(float(le.n_grains[le.layer].mean()))
    assert le.pooled(layers=[0])[0] == le.H[0]
    assert le.estimator_options() == dict(axis="x", coords="cone", gap_min=le.gap_min, k=4,
                                          k1d=10)
    with pytest.raises(InputError, match="upsilon_population"):
        stats.layer_entropy(ensemble_400, upsilon_population="z3", **kw)



def test_import_stats_layers_gives_the_module():
    """``import stats.layers`` is the module of the layer loads, not a function (the function is
    ``stats.layer_loads``; docs/README.md, one name for one thing)."""
    import importlib
    import types

    mod = importlib.import_module("stats.layers")
    assert isinstance(mod, types.ModuleType)
    assert mod.layer_loads is stats.layer_loads and mod.Layers is stats.Layers
