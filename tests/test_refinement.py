"""packing.refinement: positions in double-double brought to balance at a fixed contact network.

The independent routes: the double-double forces against Python's decimal arithmetic at 60
digits (the kernels' own precision is about 32); the residual a refinement reaches against the
one double precision allows on the same packing; the fallbacks against the packing's own
positions, bitwise.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import packing
import packing._kernels_dd as KD
from packing import RefineStatus, refine
from packing.validation import InputError
from tests import naive


def _network(p):
    c = packing.find_contacts(p.positions, p.radii, tuple(p.box), "periodic")
    keep = np.asarray(c.backbone) & (np.asarray(c.a) != np.asarray(c.b))
    return (np.ascontiguousarray(c.a[keep], dtype=np.int64),
            np.ascontiguousarray(c.b[keep], dtype=np.int64),
            np.ascontiguousarray(c.shift[keep], dtype=np.int64))


@pytest.mark.parametrize("alpha, kexp", [(2.0, 0.0), (2.0, 1.0), (2.5, 0.0)])
def test_double_double_forces_agree_with_decimal_arithmetic(periodic_256, alpha, kexp):
    p = periodic_256
    rng = np.random.default_rng(4)
    xh = np.array(p.positions, dtype=float)
    xl = rng.uniform(-1, 1, xh.shape) * np.spacing(xh) * 0.5   # a genuine low part
    rad = np.asarray(p.radii, dtype=float)
    L = np.array(tuple(p.box), dtype=float)
    a, b, shift = _network(p)
    a, b, shift = a[:60], b[:60], shift[:60]            # the decimal loop is slow
    n = xh.shape[0]
    fh, fl, ch, cl = np.empty((n, 2)), np.empty((n, 2)), np.empty(a.size), np.empty(a.size)
    vir = np.empty(2)
    assert KD.net_forces(xh, xl, rad, L, a, b, shift, alpha, kexp, fh, fl, ch, cl, vir) == KD.OK
    net, fc = naive.decimal_net_forces(xh, xl, rad, L, a, b, shift, alpha, kexp)
    from decimal import Decimal
    scale = max(abs(f) for f in fc)
    # relative to the largest force: double-double carries ~106 bits (1.2e-32), and the
    # overlap delta = sigma - r loses log10(sigma / delta) ~ 4 digits to cancellation here
    err_c = max(abs(Decimal(float(h)) + Decimal(float(lo)) - f) for h, lo, f in zip(ch, cl, fc))
    err_n = max(abs(Decimal(float(fh[i, k])) + Decimal(float(fl[i, k])) - net[i][k])
                for i in range(n) for k in range(2))
    assert float(err_c / scale) < 1e-26 and float(err_n / scale) < 1e-26
    # the virial sum f_c r_c against the decimal forces times the double distances (the
    # distances' rounding, ~1e-16 relative, is what this resolves)
    d = xh[b] + shift * L - xh[a]
    ref = sum(float(f) * r for f, r in zip(fc, np.hypot(d[:, 0], d[:, 1])))
    assert abs(vir[0] + vir[1] - ref) <= 1e-14 * abs(ref)
    # and double alone is ~1e-12 off on the same numbers (so the test can tell them apart)
    err_double = max(abs(Decimal(float(h)) - f) for h, f in zip(ch, fc))
    assert float(err_double / scale) > 1e-20


def test_refinement_goes_below_the_double_floor(periodic_256_low):
    p = periodic_256_low
    r = refine(p, target=1e-22)
    assert r.converged, r.message
    assert r.residual <= 1e-22 < 1e-3 * r.residual_start
    # the refined positions keep the network, every backbone contact its overlap, and no pair
    # touches that did not (rattlers included: the backbone moves, they are moved out of it)
    assert np.all(r.forces > 0)
    np.testing.assert_array_equal(r.a, _network(p)[0])

    def pairs(x):
        c = packing.find_contacts(x, p.radii, tuple(p.box), "periodic")
        return set(zip(np.minimum(c.a, c.b).tolist(), np.maximum(c.a, c.b).tolist()))

    assert pairs(r.positions) <= pairs(np.asarray(p.positions))
    # the positions moved by a tiny amount: the residual over the stiffness, not more
    moved = np.abs((r.positions - np.asarray(p.positions)) + r.positions_lo)
    assert np.max(moved) < 1e-6 * np.max(p.radii)
    # the pressure is the packing's to the accuracy it was jammed to
    assert r.pressure == pytest.approx(p.pressure, rel=10 * p.ptol)
    assert np.all(np.diff(r.history) < 0)             # every step gained


def test_refinement_leaves_the_packing_alone_where_it_cannot(periodic_256):
    heavy = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=2, boundary="walls",
                                      gravity=1e-3))
    before = np.array(heavy.positions, copy=True)
    r = refine(heavy)
    assert r.status is RefineStatus.UNSUPPORTED and "gravity" in r.message
    assert r.positions.tobytes() == before.tobytes() and not np.any(r.positions_lo)
    assert np.asarray(heavy.positions).tobytes() == before.tobytes() and r.packing is heavy
    with pytest.raises(InputError, match="packing must be a packing.Packing"):
        refine("p.npz")
    with pytest.raises(InputError, match="target"):
        refine(periodic_256, target=0.0)
    with pytest.raises(InputError, match="max_iter"):
        refine(periodic_256, max_iter=0)


def test_a_rattler_the_backbone_moved_into_is_moved_out():
    # measured: at N = 1024, p = 1e-7, seed 2 the refined backbone closes the gaps to two
    # rattlers (new overlaps 7e-10 and 3.5e-9); the refinement must hand back the same contacts
    p = packing.jam(packing.Scene(n=1024, pressure=1e-7, seed=2))
    r = refine(p)
    assert r.converged, r.message
    c0 = packing.find_contacts(p.positions, p.radii, tuple(p.box), "periodic")
    c1 = packing.find_contacts(r.positions, p.radii, tuple(p.box), "periodic")
    assert np.array_equal(c0.rattler, c1.rattler) and c1.a.size <= c0.a.size
    assert int(c0.backbone.sum()) == int(c1.backbone.sum())
    moved = np.abs(np.asarray(r.positions) - np.asarray(p.positions))
    assert np.any(moved[c0.rattler] > 0)           # some rattler had to move ...
    assert np.max(moved) < 1e-6                     # ... by far less than an overlap


def test_refine_starts_from_the_low_parts_of_a_decompressed_packing():
    # a decompressed packing is already balanced in double-double: refining it from its own
    # centres keeps them (a Newton step of ~residual size), where starting from the high parts
    # alone would move every centre by up to half an ulp and re-solve
    start = packing.jam(packing.Scene(n=64, pressure=1e-7, seed=1))
    q = packing.decompress(start, 1e-10).packing
    r = packing.refine(q)
    assert r.status is packing.RefineStatus.CONVERGED
    assert r.residual_start <= 10.0 * q.residual     # it started where the packing is
    moved = np.abs((r.positions - q.positions) + (r.positions_lo - q.positions_lo))
    assert moved.max() < 1e-25


# --- walls: the disk–wall contacts in double-double, the walls held where the pistons stopped


@pytest.fixture(scope="module")
def walls_low():
    """256 bidisperse disks between walls, each piston at p = 1e-7 (converged, 0.2 s)."""
    return packing.jam(packing.Scene(n=256, pressure=1e-7, seed=3, boundary="walls"))


def _walls(c):
    wall = np.asarray(c.backbone) & (np.asarray(c.b) < 0)
    return (np.ascontiguousarray(c.a[wall], dtype=np.int64),
            np.ascontiguousarray(-1 - c.b[wall], dtype=np.int64))


@pytest.mark.parametrize("alpha, kexp", [(2.0, 1.0), (2.5, 0.0)])
def test_double_double_wall_forces_agree_with_decimal_arithmetic(walls_low, alpha, kexp):
    from decimal import Decimal

    p = walls_low
    rng = np.random.default_rng(5)
    xh = np.array(p.positions, dtype=float)
    xl = rng.uniform(-1, 1, xh.shape) * np.spacing(xh) * 0.5
    rad = np.asarray(p.radii, dtype=float)
    L = np.array(tuple(p.box), dtype=float)
    disk, wall = _walls(p.contacts)
    assert set(wall.tolist()) == {0, 1, 2, 3}
    n = xh.shape[0]
    fh, fl = np.zeros((n, 2)), np.zeros((n, 2))
    ch, cl, load = np.empty(disk.size), np.empty(disk.size), np.empty((4, 2))
    assert KD.wall_forces(xh, xl, rad, L, disk, wall, alpha, kexp, fh, fl, ch, cl,
                          load) == KD.OK
    net, fc = naive.decimal_wall_forces(xh, xl, rad, L, disk, wall, alpha, kexp)
    scale = max(abs(f) for f in fc)
    # the overlap r - h loses log10(L / delta) ~ 9 digits to cancellation at p = 1e-7 and
    # L ~ 20: double-double's 32 leave ~23, double's 16 leave ~7 (told apart below)
    err_c = max(abs(Decimal(float(h)) + Decimal(float(lo)) - f) for h, lo, f in zip(ch, cl, fc))
    err_n = max(abs(Decimal(float(fh[i, k])) + Decimal(float(fl[i, k])) - net[i][k])
                for i in range(n) for k in range(2))
    assert float(err_c / scale) < 1e-20 and float(err_n / scale) < 1e-20
    for w in range(4):                                    # each wall's load is its forces' sum
        ref = sum(f for f, q in zip(fc, wall) if q == w)
        assert float(abs(Decimal(load[w, 0]) + Decimal(load[w, 1]) - ref) / scale) < 1e-20
    # the same forces from the doubles alone (the low parts dropped) are ~1e-8 off
    axis = wall // 2
    h = np.where(wall % 2 == 0, xh[disk, axis], L[axis] - xh[disk, axis])
    q = (rad[disk] - h) / (2 * rad[disk])
    f_double = (q if alpha == 2.0 else q * np.sqrt(q)) / (2 * rad[disk]) ** kexp
    err_double = max(abs(Decimal(float(g)) - f) for g, f in zip(f_double, fc))
    assert float(err_double / scale) > 1e-12


def test_a_walled_packing_is_refined_below_the_double_floor(walls_low):
    from decimal import Decimal

    p = walls_low
    r = refine(p, target=1e-20)
    assert r.converged, r.message
    assert r.residual <= 1e-20 < 1e-10 * r.residual_start
    # the same network, wall contacts included, pair for pair
    c0 = p.contacts
    c1 = packing.find_contacts(r.positions, p.radii, tuple(p.box), "walls",
                               positions_lo=r.positions_lo)
    assert np.array_equal(c0.rattler, c1.rattler)
    key = lambda c: sorted(zip(c.a[c.backbone].tolist(), c.b[c.backbone].tolist()))  # noqa: E731
    assert key(c0) == key(c1)
    assert np.sum(r.b < 0) == np.sum(c0.backbone & (c0.b < 0)) > 0
    # the independent route: every backbone disk's net force from the refined centres in
    # 60-digit decimal arithmetic, pairs and walls (the refinement's own residual is
    # computed in double-double; the two must agree on max|F|/<f> <= 1e-20)
    xh, xl = np.asarray(r.positions), np.asarray(r.positions_lo)
    rad, L = np.asarray(p.radii), np.array(tuple(p.box), dtype=float)
    pair = r.b >= 0
    shift = np.asarray(c0.shift)[c0.backbone & (c0.b >= 0)]
    net_p, fp = naive.decimal_net_forces(xh, xl, rad, L, r.a[pair], r.b[pair], shift, 2.0, 1.0)
    net_w, fw = naive.decimal_wall_forces(xh, xl, rad, L, r.a[~pair], -1 - r.b[~pair], 2.0, 1.0)
    mean = (sum(fp) + sum(fw)) / (len(fp) + len(fw))
    worst = max(float(((net_p[i][0] + net_w[i][0]) ** 2 + (net_p[i][1] + net_w[i][1]) ** 2)
                      .sqrt() / mean) for i in np.flatnonzero(~c0.rattler))
    assert worst <= 1e-20
    assert Decimal(float(r.forces[0])) + Decimal(float(r.forces_lo[0])) == pytest.approx(fp[0])
    # balance makes opposite walls carry the same load; the pistons are held where they
    # stopped, so the load is the target to the jam's ptol, not better
    wl = np.asarray(r.wall_loads)
    assert abs(wl[0] - wl[1]) <= 1e-12 * wl[0] and abs(wl[2] - wl[3]) <= 1e-12 * wl[2]
    np.testing.assert_allclose(wl, 1e-7, rtol=10 * p.ptol)
    assert r.pressure == pytest.approx(1e-7, rel=10 * p.ptol)


def test_a_refined_walled_packing_is_judged_and_keeps_its_low_parts_in_its_file(walls_low,
                                                                              tmp_path):
    r = refine(walls_low)
    q = r.packing
    assert r.source is walls_low and q.converged, q.message
    assert q.residual == r.residual and np.array_equal(q.positions_lo, r.positions_lo)
    assert np.array_equal(q.wall_loads, r.wall_loads) and q.pressure == r.pressure
    path = tmp_path / "walls.npz"
    q.save(path)
    back = packing.Packing.load(path)
    assert np.array_equal(back.positions_lo, q.positions_lo)
    assert back.contacts.n_contacts == walls_low.contacts.n_contacts
    assert back.stability().status is packing.StabilityStatus.STABLE
    # refined again from its own centres: already balanced, so it stays where it is
    again = refine(back)
    assert again.residual_start <= 10 * r.residual


def test_double_double_positions_refuse_gravity():
    heavy = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=2, boundary="walls",
                                      gravity=1e-3))
    with pytest.raises(InputError, match=r"positions_lo \(double-double positions\) needs "
                                         r"gravity 0"):
        dataclasses.replace(heavy, positions_lo=np.zeros_like(heavy.positions))


@pytest.mark.parametrize("stress_ratio", [1.0, 1.1])
def test_the_pistons_are_refined_to_their_targets_as_in_the_enthalpy_protocol(stress_ratio):
    p = packing.jam(packing.Scene(n=256, pressure=1e-7, seed=3, boundary="walls",
                                  stress_ratio=stress_ratio))
    sxx, syy = p.scene.stress if stress_ratio != 1.0 else (1e-7, 1e-7)
    held = refine(p)
    r = refine(p, pressure=(sxx, syy))
    assert r.converged and r.residual <= 1e-20, r.message
    assert r.box != tuple(p.box)                           # the pistons moved ...
    tol = packing.refinement.stress_tolerance(min(sxx, syy))
    assert r.stress_error <= tol                           # ... to their targets
    # the independent route: each wall's load per length from the refined centres and box
    # in 60-digit decimal arithmetic, against the target (the balance leaves opposite walls
    # equal to ~1e-20; the box, a double, holds the target to ~eps/p = 2e-9)
    disk, wall = r.a[r.b < 0], -1 - r.b[r.b < 0]
    _, fw = naive.decimal_wall_forces(np.asarray(r.positions), np.asarray(r.positions_lo),
                                      np.asarray(p.radii), r.box, disk, wall, 2.0, 1.0)
    length = (r.box[1], r.box[1], r.box[0], r.box[0])
    loads = [float(sum(f for f, q in zip(fw, wall) if q == w)) / length[w] for w in range(4)]
    np.testing.assert_allclose(loads, [sxx, sxx, syy, syy], rtol=2 * tol)
    # held pistons miss the target by the stress error the jam and the balance left, which
    # is beyond the tolerance (measured 3.4e-8 here, against 1.1e-10 with the pistons)
    missed = max(abs(np.asarray(held.wall_loads) / [sxx, sxx, syy, syy] - 1))
    assert missed > tol and missed > 10 * r.stress_error
    # the same network, wall contacts included
    c1 = packing.find_contacts(r.positions, p.radii, r.box, "walls", positions_lo=r.positions_lo)
    assert int(c1.backbone.sum()) == int(p.contacts.backbone.sum())
    assert np.array_equal(c1.rattler, p.contacts.rattler)


def test_a_periodic_box_is_refined_to_its_pressure(periodic_256_low):
    p = periodic_256_low
    r = refine(p, pressure=1e-6)
    assert r.converged and r.residual <= 1e-20, r.message
    assert r.box[0] / r.box[1] == pytest.approx(p.box[0] / p.box[1], rel=1e-15)  # one scale
    assert r.stress_error <= packing.refinement.stress_tolerance(1e-6)
    assert abs(r.pressure / 1e-6 - 1) <= packing.refinement.stress_tolerance(1e-6)
    # the virial pressure from the decimal forces at the refined centres and box
    c = packing.find_contacts(r.positions, p.radii, r.box, "periodic",
                              positions_lo=r.positions_lo)
    keep = c.backbone & (c.a != c.b)
    _, fc = naive.decimal_net_forces(np.asarray(r.positions), np.asarray(r.positions_lo),
                                     np.asarray(p.radii), r.box, c.a[keep], c.b[keep],
                                     c.shift[keep], 2.0, 1.0)
    pv = sum(float(f) * d for f, d in zip(fc, c.distance[keep])) / (2 * r.box[0] * r.box[1])
    assert abs(pv / 1e-6 - 1) <= 2 * packing.refinement.stress_tolerance(1e-6)
    with pytest.raises(InputError, match=r"pressure in a periodic box must be one number"):
        refine(p, pressure=(1e-6, 2e-6))
    assert np.isnan(refine(p).stress_error) and refine(p).box == tuple(p.box)
    assert r.packing.converged and tuple(r.packing.box) == r.box, r.packing.message


def test_forces_from_geometry_on_refined_walls_agree_with_the_contact_law(walls_low):
    # the refined walled packing is isostatic (excess 0 with the two stress rows): its forces
    # from geometry alone (forces.refine_forces on the double-double centres) are the
    # contact-law forces of the refined centres.  They agree to ~1e-14 <f>: the stress rows'
    # targets are the law forces' virial stress summed in double (1e-16) and the network's
    # condition (~1.6e3 here) amplifies them (measured 8.6e-15).  On FIRE's own centres the
    # two differ by what the jam's residual leaves, 1.7e-6.
    import forces

    def gap(pk, law_f):
        net = forces.contact_network(pk)
        geo = forces.refine_forces(net)
        c = net.backbone_contacts
        return float(np.max(np.abs(geo.forces[c] - law_f[c])) / np.mean(law_f[c]))

    p = walls_low
    r = refine(p, pressure=1e-7)
    q = r.packing
    assert q.converged and tuple(q.box) == r.box, q.message
    assert q.excess == 0 and q.contacts.n_contacts == p.contacts.n_contacts
    refined, fire = gap(q, q.law_forces()), gap(p, p.law_forces())
    assert refined < 1e-12 and fire > 1e-9


def test_the_refine_command_saves_the_refined_packing_and_nothing_on_a_fallback(walls_low,
                                                                               tmp_path,
                                                                               capsys):
    import json

    from hgrain.cli import main

    src, out = tmp_path / "w.npz", tmp_path / "w-refined.npz"
    walls_low.save(src)
    assert main(["refine", str(src), "--out", str(out), "--pressure", "1e-7", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "converged" and summary["converged"]
    q = packing.Packing.load(out)
    assert q.positions_lo is not None and q.residual <= 1e-20
    assert tuple(q.box) == tuple(summary["box"]) != tuple(walls_low.box)   # the pistons moved
    # gravity is not refined: one line, exit 1, no file
    heavy = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=2, boundary="walls",
                                      gravity=1e-3))
    heavy.save(src)
    none = tmp_path / "none.npz"
    assert main(["refine", str(src), "--out", str(none)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("hgrain refine: ") and "nothing written" in err[-1]
    assert not none.exists()
