"""Gravity through the chain: rattlers, forces, layer loads and the H check with body forces
(docs/physics.md §4.1, §5.1, §7.1, §10.1).

Independent routes: a stack of disks resting in a pocket solved by hand (tests/naive.py,
``pocket_stack``), a dense numpy least-squares solve of the same equations assembled by Python
loops (``dense_solve``), the weight above a line summed by a loop (``weight_above``), the
minimiser's own force balance (its contact-law forces must balance the weights the solve puts in
the right-hand side), and global balance (bottom wall − top wall = backbone weight).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import forces
import packing
import stats
from forces import ForceStatus, NotRigidError
from packing import InputError, Packing, Scene
from tests import naive

EPS = np.finfo(float).eps
G, P = 1e-3, 1e-3          # the hand-built stack: weight and pressure of the same order


def stack(height=None, width=None, **kw):
    """(network, hand forces) of the pocket stack; contacts touch to rounding (gap_tol)."""
    pos, rad, box, hand = naive.pocket_stack(g=G, p=P, height=height, **kw)
    if width is not None:
        box = (width, box[1])
    pk = Packing.from_arrays(pos, rad, box, boundary="walls")
    return forces.contact_network(pk, gap_tol=1e-9, gravity=G), hand, (pos, rad, box)


def contact_of(net, a, b):
    hit = np.flatnonzero((net.i == a) & (net.j == b))
    assert hit.size == 1, (a, b)
    return int(hit[0])


@pytest.fixture(scope="module")
def gravity_box():
    """96 disks in a walled box under gravity (weight ~ the piston load), converged."""
    pk = packing.jam(Scene(n=96, pressure=1e-4, seed=4, boundary="walls", gravity=1e-5))
    assert pk.converged, pk.message
    return pk


# -- the rattler rule ------------------------------------------------------------------------
def test_pocket_disks_are_held_and_counts_follow_the_rule():
    net, _, (pos, rad, box) = stack()
    assert net.n_rattlers == 0 and net.n_contacts == 7
    assert net.isostatic_count == 7 and net.excess == 0  # 2N' + 1 over the gravity backbone
    # without the weight the top disk (2 contacts) is a rattler of the zero-load rule
    zero = packing.find_contacts(pos, rad, box, "walls", gap_tol=1e-9)
    assert zero.rattler[2] and zero.n_backbone == 2


def test_weight_rule_cases():
    from packing.rattlers import holds_weight

    s = math.sqrt(3) / 2
    assert holds_weight(np.array([-0.5, 0.5]), np.array([-s, -s]))          # pocket
    assert holds_weight(np.array([0.0, -1.0]), np.array([-1.0, 0.0]))       # corner
    assert not holds_weight(np.array([0.0]), np.array([-1.0]))              # floor only
    assert not holds_weight(np.array([0.0, 0.0]), np.array([-1.0, 1.0]))    # all along y
    assert not holds_weight(np.array([-0.5, 0.5]), np.array([s, s]))        # contacts above
    assert not holds_weight(np.array([-1.0, 1.0]), np.array([0.0, 0.0]))    # level squeeze
    # nearly level: held when the two slopes add to < 0 (the pair forms a V), not otherwise
    assert holds_weight(np.array([-1.0, 1.0]), np.array([-1e-9, 1e-10]))
    assert not holds_weight(np.array([-1.0, 1.0]), np.array([-1e-10, 1e-9]))


def test_gravity_packing_counts_are_one_rule(gravity_box):
    pk = gravity_box
    net = forces.contact_network(pk)
    c = pk.contacts
    assert c.rattler_rule == "gravity"
    np.testing.assert_array_equal(net.rattler, c.rattler)
    assert pk.n_rattlers == net.n_rattlers and pk.excess == net.excess >= 0
    from packing.convergence import rigidity

    assert rigidity(pk)["excess"] == pk.excess


def test_gravity_free_counts_unchanged(walls_128):
    # no gravity: the zero-load kernel rule, exactly as find_contacts without the argument
    c = walls_128.contacts
    ref = packing.find_contacts(walls_128.positions, walls_128.radii, tuple(walls_128.box),
                                "walls")
    assert c.rattler_rule == "zero load"
    np.testing.assert_array_equal(c.rattler, ref.rattler)
    assert forces.contact_network(walls_128).gravity == 0.0


# -- forces ----------------------------------------------------------------------------------
def test_pocket_stack_exact_forces_isostatic():
    net, hand, _ = stack()
    sol = forces.solve_forces(net, pressure=P)
    assert sol.status is ForceStatus.ISOSTATIC and sol.method == "splu" and sol.null_dim == 0
    f = sol.forces
    want = {contact_of(net, 0, 2): hand["pocket"], contact_of(net, 1, 2): hand["pocket"],
            contact_of(net, 0, -3): hand["floor"], contact_of(net, 1, -3): hand["floor"],
            contact_of(net, 0, -1): hand["side"], contact_of(net, 1, -2): hand["side"],
            contact_of(net, 0, 1): hand["middle"]}
    # a 7 x 7 system with condition ~1e2 (sol.condition): a few ulps of the largest force
    scale = max(want.values())
    for c, v in want.items():
        assert abs(f[c] - v) <= 64 * EPS * scale, (c, f[c], v)
    assert sol.residual < 1e-13 and sol.scale_residual < 1e-13
    # walls per length: bottom − top = weight of all three disks / L_x
    wl = sol.wall_loads
    assert wl[2] * net.box[0] == pytest.approx(2 * hand["floor"], rel=1e-13)
    assert wl[3] == 0.0 and sol.total_weight == pytest.approx(
        math.pi * G * np.sum(net.radii ** 2), rel=1e-14)


def test_pocket_stack_hyperstatic_matches_dense_min_norm():
    # a ceiling touching the top disk: one more contact than equations (a self-stress through
    # ceiling - top disk - bottom disks - floor)
    _, _, (pos, rad, box) = stack()
    net, _, _ = stack(height=pos[2, 1] + rad[2])
    assert net.n_contacts == 8 and net.excess == 1
    sol = forces.solve_forces(net, pressure=P, method="min_norm")
    assert sol.status is ForceStatus.HYPERSTATIC and sol.null_dim == 1
    bc = net.backbone_contacts
    ref, A, b = naive.dense_solve(net.positions, net.radii, net.box, net.i[bc], net.j[bc],
                                  net.normal[bc], net.distance[bc], G, P)
    # both are the minimum-norm solution of the same full-row-rank system (κ ~ 1e2)
    np.testing.assert_allclose(sol.backbone_forces, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert np.abs(A @ sol.backbone_forces - b).max() < 1e-13 * np.abs(b).max()
    # and lsmr agrees with both
    it = forces.solve_forces(net, pressure=P, method="lsmr")
    np.testing.assert_allclose(it.backbone_forces, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_pocket_stack_hypostatic():
    # a box 2.5 wide: the right disk no longer touches the right wall, so the horizontal chain
    # wall - disk - disk - wall that carries the pressure is cut -> 6 contacts for 7 equations
    # (every disk still holds its weight: the count, not the rattler rule, fails)
    net, _, _ = stack(width=2.5)
    assert net.n_rattlers == 0
    with pytest.raises(NotRigidError, match=r"hypostatic: 6 contacts for 7 equations") as info:
        forces.solve_forces(net, pressure=P)
    assert info.value.missing == 1


def test_jammed_gravity_packing_solves(gravity_box):
    pk = gravity_box
    net = forces.contact_network(pk)
    sol = forces.solve_forces(net)
    assert sol.status is ForceStatus.HYPERSTATIC and sol.method == "nearest_law"
    assert sol.residual < 1e-12 and sol.n_tensile == 0 and sol.gravity == 1e-5
    # the contact-law forces balance the weights the solve uses to the minimiser's residual:
    # were the weights off (diameter for radius, missing π), the nearest balanced forces would
    # differ from the law's by ~ the weight (1e-5 · π/4 ≈ 8e-6 against ⟨f⟩ ~ 1e-4, ~10 %)
    assert sol.rel_diff_contact_law < 1e-5
    law = forces.solve_forces(net, method="contact_law")
    assert law.residual < 1e-6
    # global balance: bottom − top wall load (per length) = backbone weight / L_x
    wl = sol.wall_loads
    assert (wl[2] - wl[3]) * net.box[0] == pytest.approx(net.backbone_weight, rel=1e-12)
    # every other method balances the same weights
    for method in ("min_norm", "lsmr", "lsqr"):
        other = forces.solve_forces(net, method=method)
        assert other.residual < 1e-9, method
        assert other.pressure == pytest.approx(sol.pressure, rel=1e-12)
    # nearest_law is no farther from the contact law than the minimum-norm choice
    mn = forces.solve_forces(net, method="min_norm")
    assert sol.rel_diff_contact_law <= mn.rel_diff_contact_law


def test_gravity_pressure_and_refusals(gravity_box):
    net = forces.contact_network(gravity_box)
    hi = forces.solve_forces(net, pressure=2 * net.pressure, method="nearest_law")
    assert hi.residual < 1e-12 and hi.pressure == pytest.approx(2 * net.pressure)
    # the weights no longer balance rescaled law forces: refused, not returned unbalanced
    with pytest.raises(InputError, match=r"contact_law.* under gravity"):
        forces.solve_forces(net, method="contact_law", pressure=2 * net.pressure)


def test_tilted_sheared_and_periodic_gravity_refused(gravity_box, periodic_256):
    with pytest.raises(InputError, match=r"tilted body force"):
        forces.contact_network(gravity_box, gravity=(1e-6, -1e-5))
    with pytest.raises(InputError, match=r"gravity needs boundary='walls'"):
        forces.contact_network(periodic_256, gravity=1e-5)
    with pytest.raises(InputError, match=r"gravity needs boundary='walls'"):
        packing.find_contacts(periodic_256.positions, periodic_256.radii,
                              tuple(periodic_256.box), "periodic", gravity=1e-5)
    bad = dataclasses.replace(forces.contact_network(periodic_256), gravity=1e-5)
    with pytest.raises(InputError, match=r"needs a walled network"):
        forces.solve_forces(bad)
    sheared = dataclasses.replace(gravity_box, box=packing.Box(*gravity_box.box, xy=0.1))
    with pytest.raises(InputError, match=r"box is sheared"):
        forces.contact_network(sheared)
    # (0, -g) is the same as g
    a = forces.contact_network(gravity_box, gravity=(0.0, -1e-5))
    assert a.gravity == 1e-5


# -- layers ----------------------------------------------------------------------------------
def test_stack_layer_loads_by_hand():
    net, hand, (pos, rad, box) = stack()
    sol = forces.solve_forces(net, pressure=P)
    M = math.pi * rad[2] ** 2 * G
    # y = 0.3: cuts the bottom disks; the top disk is wholly above: W = T (0) + M g
    # y = 0.95: cuts all three (the top disk's bottom edge is at r + h − R ≈ 0.87): W = T = 0
    ly = stats.layer_loads(net, sol, axis="y", positions=[0.3, 0.95, 1.2])
    np.testing.assert_allclose(ly.expected_loads, [M, 0.0, 0.0], rtol=0, atol=1e-18)
    np.testing.assert_allclose(ly.loads, [M, 0.0, 0.0], rtol=0, atol=16 * EPS * M)
    # across gravity: the side-wall load, at every line
    # (not x = 1: that line passes exactly through the touching point of the bottom disks and
    # cuts no grain, a measure-zero case of the strict |x_i − x_j| < r_i)
    lx = stats.layer_loads(net, sol, axis="x", positions=[0.3, 0.9, 1.7])
    np.testing.assert_allclose(lx.loads, hand["side"], rtol=1e-13)


def test_layer_load_identity_to_machine_precision(gravity_box):
    net = forces.contact_network(gravity_box)
    sol = forces.solve_forces(net)
    ly = stats.layer_loads(net, sol, axis="y", n_layers=60)
    top = sol.wall_loads[3] * net.box[0]
    assert ly.expected == pytest.approx(top, rel=1e-14)
    bb = net.backbone
    hand = np.array([top + naive.weight_above(net.positions[bb], net.radii[bb], net.gravity, y)
                     for y in ly.x])
    np.testing.assert_allclose(ly.expected_loads, hand, rtol=1e-14)
    # W_j − E_j is minus the net y force on the disks above the line: bounded by the summed
    # imbalance (~1e-15 ⟨f⟩ per disk for solved forces) plus the rounding of the ~40-term sums
    dev = np.abs(ly.loads - ly.expected_loads)
    assert np.all(dev <= ly.imbalance + 64 * EPS * ly.expected_loads)
    assert ly.max_rel_dev < 1e-13
    # the load really grows: the weight is comparable to the piston load here
    assert ly.expected_loads.max() / ly.expected_loads.min() > 1.2
    # the centre-segment route against its own profile (centres above the line)
    hand_c = np.array([top + naive.weight_above(net.positions[bb], net.radii[bb], net.gravity, y,
                                                by="centre") for y in ly.x])
    np.testing.assert_allclose(ly.cut_expected, hand_c, rtol=1e-14)
    assert np.max(np.abs(ly.cut_loads - hand_c) / hand_c) < 1e-13
    # across gravity the load is conserved: the right-wall load
    lx = stats.layer_loads(net, sol, axis="x", n_layers=40)
    assert lx.max_rel_dev < 1e-13
    assert lx.expected == pytest.approx(sol.wall_loads[1] * net.box[1], rel=1e-13)


def test_layer_identity_fails_without_the_weight(gravity_box):
    # the same loads against a constant (force-free) expectation are off by the weight: the
    # identity above is not passing for a trivial reason
    net = forces.contact_network(gravity_box)
    sol = forces.solve_forces(net)
    ly = stats.layer_loads(net, sol, axis="y", n_layers=20)
    assert np.max(np.abs(ly.loads - ly.expected)) / ly.expected > 0.1


# -- the H check and the command line ----------------------------------------------------------
@pytest.fixture(scope="module")
def gravity_ensemble():
    """5 walled packings of 256 disks grown under gravity (weight ~ the wall load), ~1 s each."""
    out = []
    for seed in range(5):
        pk = packing.jam(Scene(n=256, pressure=1e-4, seed=seed, boundary="walls", gravity=1e-5,
                               protocol="grow"))
        assert pk.converged, pk.message
        out.append(pk)
    return out


def test_htheorem_states_the_load_change(gravity_ensemble):
    import entropy

    opts = dict(min_grains=8, n_groups=5)
    pairs = [(net, forces.solve_forces(net))
             for net in map(forces.contact_network, gravity_ensemble)]
    along = entropy.check_htheorem(pairs, axis="y", **opts)
    assert along.gravity == 1e-5
    # the load change by hand: top wall load and the weight of the disks wholly above each of
    # the first and last lines (the check's lines (j + ½) L / n_layers)
    n_layers = max(3, int(pairs[0][0].box[1] // (2 * pairs[0][0].radii.max())))
    rel = []
    for net, sol in pairs:
        L = net.box[1]
        y0, y1 = 0.5 * L / n_layers, (n_layers - 0.5) * L / n_layers
        top = sol.wall_loads[3] * net.box[0]
        bb = net.backbone
        w0 = top + naive.weight_above(net.positions[bb], net.radii[bb], net.gravity, y0)
        w1 = top + naive.weight_above(net.positions[bb], net.radii[bb], net.gravity, y1)
        rel.append((w0 - w1) / w1)
    assert along.load_change == pytest.approx(np.mean(rel), rel=1e-12)
    assert along.load_change_err == pytest.approx(np.std(rel, ddof=1) / math.sqrt(5), rel=1e-9)
    assert along.load_change > 0.3
    assert any("gravity" in note and "does not hold" in note for note in along.notes)
    # H comes with error bars along gravity as anywhere
    assert np.all(np.isfinite(along.bulk.h_err)) and np.all(along.bulk.h_err > 0)
    across = entropy.check_htheorem(pairs, axis="x", **opts)
    assert abs(across.load_change) < 1e-12 and across.gravity == 1e-5
    s = across.summary()
    assert s["gravity"] == 1e-5 and "gravity" in s["scope"]


def test_cli_forces_and_layers_on_a_gravity_packing(gravity_box, tmp_path, capsys):
    import json

    from hgrain.cli import main

    def run(*argv):
        rc = main(list(argv))
        return rc, capsys.readouterr().out

    f = tmp_path / "g.npz"
    gravity_box.save(f)
    png = tmp_path / "w.png"
    rc, text = run("forces", str(f), "--json")
    assert rc == 0
    out = json.loads(text)
    assert out["gravity"] == 1e-5 and out["residual"] < 1e-12
    assert out["total_weight"] == pytest.approx(
        forces.contact_network(gravity_box).backbone_weight, rel=1e-12)
    rc, text = run("forces", str(f))
    assert rc == 0 and "backbone weight" in text and "rattlers by the weight rule" in text
    rc, text = run("layers", str(f), "--axis", "y", "--layers", "30", "--json", "--plot", str(png))
    assert rc == 0 and png.stat().st_size > 1000
    out = json.loads(text)
    E, W = np.array(out["expected_loads"]), np.array(out["loads"])
    assert E.max() / E.min() > 1.2 and out["max_rel_dev"] < 1e-13
    np.testing.assert_allclose(W, E, rtol=1e-13)
    rc, text = run("layers", str(f), "--axis", "y", "--layers", "30")
    assert rc == 0 and "weight of the backbone disks above the line" in text
    assert "W_j - expected" in text
    rc, text = run("layers", str(f), "--axis", "x", "--layers", "30")
    assert rc == 0 and "conserved" in text


def test_isostatic_nearest_law_is_the_unique_solution():
    # the stack with radii grown by 1e-6 (relative): every contact overlaps, so the contact-law
    # reference exists; on a square system nearest_law must return the unique solution, which
    # the hand formulas give for the grown radii to O(1e-6) of the geometry (rounding aside)
    pos, rad, box, hand = naive.pocket_stack(g=G, p=P)
    pk = Packing.from_arrays(pos, rad * (1 + 1e-6), box, boundary="walls",
                         warn=False)  # hand-built stack: balance is solved, not minimised
    net = forces.contact_network(pk, gravity=G)
    assert net.n_contacts == 7 and net.excess == 0 and net.mean_force > 0
    lu = forces.solve_forces(net, pressure=P)
    nl = forces.solve_forces(net, pressure=P, method="nearest_law")
    assert lu.status is nl.status is ForceStatus.ISOSTATIC and nl.method == "nearest_law"
    np.testing.assert_allclose(nl.forces, lu.forces, rtol=0, atol=1e-13 * np.abs(lu.forces).max())
    assert nl.residual < 1e-13
    # and it is not the contact-law forces (they do not carry the weight): the diagnostic says so
    assert nl.rel_diff_contact_law > 1.0
    f = lu.forces[contact_of(net, 0, 2)]
    assert f == pytest.approx(hand["pocket"], rel=1e-5)


def test_weight_rule_matches_nnls_fixed_point(gravity_box):
    # the worklist of packing.rattlers against a plain fixed point with an NNLS balance test per
    # disk, on the contacts of a real gravity packing and on the same contacts with half of
    # them removed (which leaves many disks that cannot hold their weight)
    from packing.rattlers import gravity_rattlers

    c = gravity_box.contacts
    ref = naive.weight_rattlers(gravity_box.n, c.a, c.b, c.normal)
    np.testing.assert_array_equal(gravity_rattlers(gravity_box.n, c.a, c.b, c.normal), ref)
    keep = np.random.default_rng(3).random(c.a.size) < 0.5
    sub = naive.weight_rattlers(gravity_box.n, c.a[keep], c.b[keep], c.normal[keep])
    assert 10 < sub.sum() < gravity_box.n
    np.testing.assert_array_equal(
        gravity_rattlers(gravity_box.n, c.a[keep], c.b[keep], c.normal[keep]), sub)


def test_gravity_solve_is_deterministic(gravity_box):
    a = forces.solve_forces(forces.contact_network(gravity_box))
    b = forces.solve_forces(forces.contact_network(gravity_box))
    assert a.forces.tobytes() == b.forces.tobytes() and a.condition == b.condition


@pytest.mark.slow
def test_cli_htheorem_along_gravity(tmp_path, capsys):
    # 6 packings of 1024 disks grown under gravity (~3 s each): the command runs the checks
    # along gravity and states the load change with its error
    from hgrain.cli import main

    files = []
    for seed in range(6):
        pk = packing.jam(Scene(n=1024, pressure=1e-4, seed=seed, boundary="walls",
                               gravity=3e-6, protocol="grow"))
        assert pk.converged, pk.message
        files.append(str(tmp_path / f"g{seed}.npz"))
        pk.save(files[-1])
    assert main(["htheorem", *files, "--axis", "y", "--recursion-samples", "0"]) == 0
    out = capsys.readouterr().out
    assert "gravity g = 3e-06 along -y: load change along y (bottom line vs top line) +" in out
    assert "conservation premise does not hold" in out and "dH/dx" in out
