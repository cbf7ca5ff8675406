"""forces.refine_forces: the geometric force solve in double-double (docs/physics.md §5.3)."""

from __future__ import annotations

import dataclasses
from decimal import Decimal, localcontext

import numpy as np
import pytest

import forces
import packing
import packing._kernels_dd as KD
from packing.law import force_exponents
from tests import naive
from tests import naive_hessian as NH


@pytest.fixture(scope="module")
def isostatic_64():
    """64 bidisperse disks jammed at 1e-7, decompressed to exactly isostatic at p = 1e-10."""
    start = packing.jam(packing.Scene(n=64, pressure=1e-7, seed=1))
    dec = packing.decompress(start, 1e-10, isostatic=True)
    assert dec.status is packing.DecompressStatus.ISOSTATIC, dec.message
    return dec.packing


@pytest.fixture(scope="module")
def refined_64(isostatic_64):
    return forces.refine_forces(forces.contact_network(isostatic_64))


def _decimal_error(refined, exact):
    """max_c |f_c − f*_c| / ⟨f⟩ with f_c = hi + lo and f* given as Decimals."""
    with localcontext() as ctx:
        ctx.prec = 60
        err = max(abs(fx - (Decimal(float(h)) + Decimal(float(lo))))
                  for fx, h, lo in zip(exact, refined.backbone_forces,
                                       refined.backbone_forces_lo))
    return float(err) / float(np.mean(np.abs(refined.backbone_forces)))


def test_isostatic_forces_match_a_60_digit_solve_to_1e25(refined_64):
    # the independent route: the same equations on the same double-double centres, built and
    # solved by Gaussian elimination in 60-digit decimal arithmetic (tests/naive.py)
    net = refined_64.network
    bc = net.backbone_contacts
    exact = naive.decimal_geometric_forces(net.positions, net.positions_lo, net.box, net.i[bc],
                                           net.j[bc], net.shift[bc], net.backbone,
                                           refined_64.solution.pressure)
    err = _decimal_error(refined_64, exact)
    assert refined_64.converged, refined_64.message
    assert refined_64.solution.status is forces.ForceStatus.ISOSTATIC
    # double-double carries ~32 digits and κ ≈ 350 here: the error is ~1e-28 or less
    # (measured 1.8e-31, bound 3.9e-28)
    assert err < 1e-25
    # the reported bound must hold; onenormest is a lower estimate of the norm, usually within
    # a factor 3, so the bound is allowed that factor against the true error
    assert err <= 3.0 * refined_64.error_bound
    assert refined_64.error_bound < 1e-25
    # the double solve alone is off by ~1e-14: the refinement gained 13 digits
    assert refined_64.double_error > 1e3 * err


def test_double_centres_are_solved_exactly_as_stored(periodic_256):
    # without positions_lo the centres are the doubles as stored: hyperstatic here, so the
    # square 60-digit solve does not apply; the refined forces must balance to double-double
    # and stay within the double solve's rounding of it, each method with its bound
    net = forces.contact_network(periodic_256)
    ref = forces.refine_forces(net)
    assert net.positions_lo is None
    assert ref.converged, ref.message
    assert ref.solution.status is forces.ForceStatus.HYPERSTATIC
    assert ref.solution.method == "nearest_law" and 0 < ref.error_bound < 1e-12
    assert ref.residual < 1e-26          # measured 3e-28; double's is ~1e-15
    assert ref.solution.residual > 1e3 * ref.residual
    assert ref.double_error < 1e-12
    mn = forces.refine_forces(net, method="min_norm")
    assert mn.converged and 0 < mn.error_bound < 1e-20 and "minimum-norm" in mn.message
    assert mn.double_error < 1e-12       # the double min-norm solve, to its rounding


def _perturbed_crystal(displacement, seed=3):
    """A 6 x 6 periodic triangular crystal of equal disks (spacing 1, diameter 1 + 1e-3): 108
    contacts for 71 equations, 37 self-stresses.  Every centre is moved by ~``displacement``
    (so the contact-law forces do not balance) and given a random low part."""
    x, box = NH.triangular_crystal(6, 6, 1.0)
    rng = np.random.default_rng(seed)
    x = x + rng.normal(size=x.shape) * displacement
    rad = np.full(len(x), 0.5 * (1 + 1e-3))
    p = packing.Packing.from_arrays(x, rad, box, warn=False)
    lo = rng.uniform(-0.5, 0.5, x.shape) * np.spacing(np.asarray(p.positions))
    return dataclasses.replace(p, positions_lo=lo)


def _against_decimal(p):
    """(refine_forces of p, its error and the double solve's against the nearest-law forces
    in 60-digit decimal arithmetic, both relative to <f>)."""
    net = forces.contact_network(p)
    ref = forces.refine_forces(net)
    bc = net.backbone_contacts
    exact = naive.decimal_nearest_forces(np.asarray(p.positions), np.asarray(p.positions_lo),
                                         np.asarray(p.radii), tuple(p.box), net.i[bc],
                                         net.j[bc], net.shift[bc], net.backbone, net.pressure,
                                         2.0, 1.0)
    fbar = float(np.mean(ref.forces[bc]))
    err = max(abs(Decimal(float(ref.forces[c])) + Decimal(float(ref.forces_lo[c])) - e)
              for c, e in zip(bc, exact))
    err_double = max(abs(Decimal(float(ref.solution.forces[c])) - e) for c, e in zip(bc, exact))
    return ref, float(err) / fbar, float(err_double) / fbar


def test_hyperstatic_forces_are_the_nearest_to_the_law_in_double_double_within_their_bound():
    # the exactly known answer: the balanced forces nearest the contact-law forces,
    # f* = f_law + A^T (A A^T)^-1 (b - A f_law), in 60-digit decimal arithmetic on the same
    # double-double centres (tests/naive.py).  The double solve picks the self-stresses with
    # the rounding of f_law in double, ~1e-15 <f> off; the refinement starts from f_law in
    # double-double and projects out the self-stress drift of its corrections, leaving
    # ~eps kappa |f - f_law| (measured 1.1e-24 against 1.5e-15 for the double solve).
    ref, err, err_double = _against_decimal(_perturbed_crystal(1e-12))
    assert ref.converged and ref.solution.method == "nearest_law", ref.message
    assert ref.solution.null_dim == 37
    # the bound holds (its self-stress term, 4 eps kappa |v|, is an estimate: measured 100x
    # the error here) and is far below double's
    assert err <= ref.error_bound < 1e-20
    assert err < 1e-22 and err_double > 1e6 * err
    assert "nearest the contact-law forces" in ref.message


def test_hyperstatic_bound_grows_with_the_imbalance_of_the_law_forces():
    # moved by 1e-7 instead of 1e-12 the law forces are 1e5 times further from balance: the
    # self-stress part of the error is eps kappa |f - f_law|, so error and bound grow with it
    # (measured 8e-20 and 1.1e-17), still far below the double solve's 1.7e-15
    ref, err, err_double = _against_decimal(_perturbed_crystal(1e-7))
    assert err <= ref.error_bound < 1e-15 and err_double > 10 * ref.error_bound
    assert ref.error_bound > 1e3 * _bound_at(1e-12)


def _bound_at(displacement):
    return forces.refine_forces(forces.contact_network(_perturbed_crystal(displacement))
                                ).error_bound


def test_refined_geometric_forces_agree_with_the_double_double_contact_law(isostatic_64,
                                                                        refined_64):
    # a second, physical route: the contact-law forces of the decompressed packing in
    # double-double.  Both solve the same balance: they differ by the law forces' own balance
    # residual times ‖A⁻¹‖ (≲ κ ~ 350), so by ≲ 1e-15 <f> at the residuals decompress reaches
    net = refined_64.network
    bc = net.backbone_contacts
    alpha, kexp = force_exponents(isostatic_64.contact_law)
    fh = np.zeros((net.n, 2))
    fl = np.zeros((net.n, 2))
    ch = np.zeros(bc.size)
    cl = np.zeros(bc.size)
    vir = np.zeros(2)
    KD.net_forces(net.positions, net.positions_lo, net.radii, np.array(net.box, dtype=float),
                  net.i[bc], net.j[bc], net.shift[bc], alpha, kexp, fh, fl, ch, cl, vir)
    with localcontext() as ctx:  # scale the law forces to the solve's pressure in 60 digits
        ctx.prec = 60
        two_v = 2 * Decimal(float(net.box[0])) * Decimal(float(net.box[1]))
        c = Decimal(float(refined_64.solution.pressure)) * two_v / (Decimal(vir[0])
                                                                  + Decimal(vir[1]))
        diff = max(abs(Decimal(float(h)) + Decimal(float(lo))
                       - c * (Decimal(float(gh)) + Decimal(float(gl))))
                   for h, lo, gh, gl in zip(refined_64.backbone_forces,
                                            refined_64.backbone_forces_lo, ch, cl))
    fbar = float(np.mean(refined_64.backbone_forces))
    residual = float(np.max(np.abs(fh + fl))) / float(np.mean(ch))
    # measured: 1.1e-21 law residual, κ 350; the difference must be below κ × residual (times
    # 10 for the norm estimate and the 1-norm/max-norm change) and far below double's 1e-16
    assert float(diff) / fbar <= 10.0 * refined_64.solution.condition * residual
    assert float(diff) / fbar < 1e-17


def test_min_norm_forces_match_a_60_digit_pseudo_inverse_within_their_bound():
    # the exactly known answer: f* = A^T (A A^T)^-1 b in 60-digit decimal arithmetic on the
    # same double-double centres (tests/naive.py).  The double min-norm solve is ~eps kappa
    # off along the self-stresses (measured 1.2e-15); carried as f = A^T u with u and the
    # product in double-double, the refined forces are 4.9e-29 off, bound 1.2e-28
    p = _perturbed_crystal(1e-12)
    net = forces.contact_network(p)
    ref = forces.refine_forces(net, method="min_norm")
    assert ref.converged and ref.solution.null_dim == 37, ref.message
    bc = net.backbone_contacts
    exact = naive.decimal_min_norm_forces(np.asarray(p.positions), np.asarray(p.positions_lo),
                                          tuple(p.box), net.i[bc], net.j[bc], net.shift[bc],
                                          net.backbone, ref.solution.pressure)
    err = _decimal_error(ref, exact)
    err_double = max(abs(Decimal(float(ref.solution.forces[c])) - e) for c, e in zip(bc, exact))
    err_double = float(err_double) / float(np.mean(ref.forces[bc]))
    # onenormest is a lower estimate of the norm (a factor 3, as for the isostatic bound)
    assert err <= 3.0 * ref.error_bound and ref.error_bound < 1e-25
    assert err_double > 1e10 * err


def _decimal_dot(h1, l1, h2, l2):
    with localcontext() as ctx:
        ctx.prec = 60
        return sum((Decimal(float(a)) + Decimal(float(b))) * (Decimal(float(c)) + Decimal(float(d)))
                   for a, b, c, d in zip(h1, l1, h2, l2))


def test_min_norm_forces_between_walls_are_orthogonal_to_the_self_stresses(walls_128):
    # min-norm means f in range A^T, i.e. orthogonal to every self-stress.  The nearest-law
    # forces balance the same equations, so z = f_law* - f_mn is a self-stress (to both
    # residuals, ~1e-30); <f_mn, z> in 60-digit decimal must vanish to double-double rounding
    # times the condition (1e-32 x 430), where the double min-norm solve leaves ~eps kappa
    # (measured 6e-32 and 1.6e-16 of |f| |z|)
    net = forces.contact_network(walls_128)
    mn = forces.refine_forces(net, method="min_norm")
    nl = forces.refine_forces(net, method="nearest_law")
    assert net.stress_rows == 2 and mn.solution.null_dim > 0
    assert mn.converged and nl.converged, (mn.message, nl.message)
    bc = net.backbone_contacts
    fh, fl = mn.forces[bc], mn.forces_lo[bc]
    with localcontext() as ctx:
        ctx.prec = 60
        z = [(Decimal(float(a)) + Decimal(float(b))) - (Decimal(float(c)) + Decimal(float(d)))
             for a, b, c, d in zip(nl.forces[bc], nl.forces_lo[bc], fh, fl)]
        zh = np.array([float(x) for x in z])
        zl = np.array([float(x - Decimal(float(x))) for x in z])
    norm = float(np.linalg.norm(fh)) * float(np.linalg.norm(zh))
    assert float(np.linalg.norm(zh)) > 1e-6 * float(np.linalg.norm(fh))   # a real self-stress
    cos = abs(float(_decimal_dot(fh, fl, zh, zl))) / norm
    cos_double = abs(float(_decimal_dot(mn.solution.forces[bc], np.zeros(bc.size), zh,
                                        zl))) / norm
    assert cos < 1e-24 and cos_double > 1e6 * cos, (cos, cos_double)
    assert 0 < mn.error_bound < 1e-20


def test_walls_with_two_pistons_are_refined_on_their_stress_rows(walls_128):
    net = forces.contact_network(walls_128)
    ref = forces.refine_forces(net)
    assert net.stress_rows == 2
    assert ref.converged, ref.message
    assert ref.residual < 1e-26 and ref.scale_residual < 1e-28
    # the wall loads of the refined forces are the pistons' pressure to double-double
    sigma = net.virial_stress(ref.forces)
    np.testing.assert_allclose(np.diag(sigma), np.diag(ref.solution.stress), rtol=1e-13)


def test_history_falls_and_the_status_is_one_of_the_enum(refined_64):
    h = refined_64.history
    assert len(h) == refined_64.steps + 1
    assert h[-1] < 1e-10 * h[0] or h[0] < 1e-26
    assert refined_64.status in set(forces.RefinedStatus)
    assert set(refined_64.summary()) >= {"status", "residual", "error_bound", "history"}


def test_one_step_cap_can_end_before_the_goal(isostatic_64):
    # max_steps = 1 on a packing whose double solve is ~1e-15 off: one correction gains the
    # ~13 digits κ ε allows, so it converges; the cap is honoured (steps <= 1)
    ref = forces.refine_forces(forces.contact_network(isostatic_64), max_steps=1)
    assert ref.steps <= 1
    assert ref.status in (forces.RefinedStatus.CONVERGED, forces.RefinedStatus.MAX_STEPS)


def test_gravity_is_refused_with_its_reason():
    p = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=2, boundary="walls",
                                  gravity=1e-4))
    net = forces.contact_network(p)
    with pytest.raises(forces.InputError, match="gravity"):
        forces.refine_forces(net)


def _dd_add(h, lo, b):
    """(h + lo) + b in double-double, numpy (two_sum, then renormalised)."""
    s = h + b
    bb = s - h
    e = (h - (s - bb)) + (b - bb) + lo
    hi = s + e
    return hi, e - (hi - s)


def test_translation_leaves_the_refined_forces(isostatic_64, refined_64):
    # a rigid translation of every double-double centre changes no branch vector: the forces
    # are the same to the refinement's own error (~1e-28 <f>); the translation and the wrap
    # into the box are made in double-double so the centres move by exactly dx
    q = isostatic_64
    L = np.array(tuple(q.box))
    h, lo = _dd_add(np.asarray(q.positions), np.asarray(q.positions_lo),
                    np.array([0.3, -0.2]) * L)
    for shift in (-L, L):
        out = (h >= L) if shift[0] < 0 else (h < 0)
        h2, lo2 = _dd_add(h, lo, np.broadcast_to(shift, h.shape))
        h, lo = np.where(out, h2, h), np.where(out, lo2, lo)
    moved = dataclasses.replace(q, positions=h, positions_lo=lo)
    ref = forces.refine_forces(forces.contact_network(moved))
    assert ref.converged
    assert ref.network.n_contacts == refined_64.network.n_contacts

    def by_pair(r):  # contacts matched by their disk pair (no pair touches twice at N = 64)
        net = r.network
        bc = net.backbone_contacts
        key = np.minimum(net.i[bc], net.j[bc]) * net.n + np.maximum(net.i[bc], net.j[bc])
        order = np.argsort(key)
        assert np.unique(key).size == key.size
        return r.backbone_forces[order], r.backbone_forces_lo[order]

    (ah, al), (bh, bl) = by_pair(refined_64), by_pair(ref)
    diff = np.abs((bh - ah) + (bl - al)) / float(np.mean(ah))   # exact hi − hi, then the lows
    assert diff.max() < 1e-24


def test_cli_refine_reports_the_double_double_solve(isostatic_64, tmp_path, capsys):
    import json

    from hgrain.cli import main

    path = tmp_path / "iso.npz"
    isostatic_64.save(path)
    assert main(["forces", str(path), "--refine", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    ref = data["refined"]
    assert ref["status"] == "converged"
    assert ref["residual"] < 1e-26 and 0 < ref["error_bound"] < 1e-25
    assert data["residual"] > 1e3 * ref["residual"]    # the double solve's own, for contrast
    assert main(["forces", str(path), "--refine"]) == 0
    assert "refined in double-double: converged" in capsys.readouterr().out
    # a refusal is one line on stderr and exit 2
    assert main(["forces", str(path), "--refine", "--method", "lsmr"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lsmr" in err[0]


def test_forces_scale_with_the_imposed_pressure_to_double_double(isostatic_64, refined_64):
    # the equations are linear in the pressure row's target: doubling p_t (exact in binary)
    # doubles every refined force to the refinement's error, not just to double's
    p_t = refined_64.solution.pressure
    twice = forces.refine_forces(refined_64.network, pressure=2.0 * p_t)
    a_h, a_l = refined_64.backbone_forces, refined_64.backbone_forces_lo
    b_h, b_l = twice.backbone_forces, twice.backbone_forces_lo
    diff = np.abs((b_h - 2.0 * a_h) + (b_l - 2.0 * a_l)) / float(np.mean(a_h))
    assert twice.converged
    assert diff.max() < 1e-26
