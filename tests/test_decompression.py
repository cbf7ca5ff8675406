"""packing.decompression: jammed packings taken below the double-precision floor on their
contact network, and contacts, Hessians and files in double-double.

The independent routes: the decompressed forces balanced when summed plainly in double from
the double-double overlaps (``Packing.law_balance``, not the refinement's own sums), against
the same positions rounded to double, which cannot resolve them; the virial pressure against
its target; the network Hessian against the kernel's Hessian on the same packing; the file
round trip bitwise; the fallbacks against the packing itself.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import packing
from packing import DecompressStatus, decompress
from packing.convergence import double_precision_floor
from packing.validation import InputError


@pytest.fixture(scope="module")
def start():
    """128 bidisperse disks, periodic, p = 1e-6, excess 0 (seed 5)."""
    return packing.jam(packing.Scene(n=128, pressure=1e-6, seed=5))


@pytest.fixture(scope="module")
def deep(start):
    """``start`` decompressed to p = 1e-11, five decades below it."""
    return decompress(start, 1e-11)


def _keys(p):
    c = p.contacts
    a, b = np.asarray(c.a)[c.backbone], np.asarray(c.b)[c.backbone]
    return np.sort(np.minimum(a, b) * p.n + np.maximum(a, b))


def test_decompressed_packing_is_a_converged_jam_below_the_double_floor(start, deep):
    q = deep.packing
    assert deep.status is DecompressStatus.REACHED and deep.converged, deep.message
    assert q.converged, q.message                 # the jam's verdict: balanced, rigid, isostatic
    assert q.excess >= 0 and q.positions_lo is not None and np.any(q.positions_lo != 0)
    mean_f = float(np.mean(q.law_forces()[q.contacts.backbone]))
    floor = double_precision_floor(tuple(q.box), mean_f)
    # double precision sits at ~1e-4 here (3.7); the double-double floor (3.11) is ~1e-20
    assert floor > 1e-6 and q.residual < 1e-18
    # the box is a double: its rounding sets p to ~4 eps / p_t = 9e-5 (PRESSURE_ROUNDING)
    assert abs(q.pressure / 1e-11 - 1.0) < 1e-4
    assert deep.pressures[-1] == 1e-11 and np.all(np.diff(deep.pressures) < 0)
    # nothing opened on the way: the backbone is the start's, pair for pair
    assert deep.opened.sum() == 0 and np.array_equal(_keys(q), _keys(start))


def test_forces_balance_when_summed_in_double_from_the_double_double_overlaps(deep):
    q = deep.packing
    # law_balance sums the contact-law forces of the double-double overlaps in plain double:
    # its residual is rounding of sums of O(1) terms, ~z eps ~ 1e-15
    assert q.law_balance.balanced
    assert q.law_balance.residual < 1e-12
    # the same centres rounded to double cannot resolve overlaps of ~1e-11: off by ~1e-4
    rounded = dataclasses.replace(q, positions_lo=None)
    assert rounded.law_balance.residual > 1e3 * q.law_balance.residual


def test_virial_pressure_of_the_contacts_is_the_packing_pressure(deep):
    q = deep.packing
    c = q.contacts
    f = q.law_forces()
    # (1/2A) sum f r over the double-double contacts, summed in double (relative ~1e-15)
    p = float(np.sum(f * np.asarray(c.distance))) / (2.0 * q.box.area)
    assert abs(p / q.pressure - 1.0) < 1e-12


def test_contacts_with_zero_low_parts_are_the_double_contacts(periodic_256):
    p = periodic_256
    c0 = packing.find_contacts(p.positions, p.radii, tuple(p.box), "periodic")
    c1 = packing.find_contacts(p.positions, p.radii, tuple(p.box), "periodic",
                               positions_lo=np.zeros_like(p.positions))
    assert np.array_equal(c0.a, c1.a) and np.array_equal(c0.b, c1.b)
    assert np.array_equal(c0.shift, c1.shift) and np.array_equal(c0.rattler, c1.rattler)
    # the overlap in double-double, rounded, against r_a + r_b - d in double: the double
    # branch vector is a difference of centres known to ulp(L) each
    np.testing.assert_allclose(c1.overlap, c0.overlap, rtol=0,
                               atol=2 * float(np.spacing(max(tuple(p.box)))))


def test_the_network_hessian_is_the_kernel_hessian(periodic_256):
    # stability() builds its Hessian with packing.newton.system (a numba kernel over the
    # contacts in double) or, with low parts, with hessian.network_hessian (numpy, over the
    # double-double contacts): two assemblies, one spectrum
    p = periodic_256
    q = dataclasses.replace(p, positions_lo=np.zeros_like(p.positions))
    s0, s1 = p.stability(), q.stability()
    assert s0.status is s1.status
    k = min(10, s0.eigenvalues.size)
    # eigenvalues in units of <f>/<d>, O(1-100): Lanczos to ~1e-10 of the largest
    np.testing.assert_allclose(s1.eigenvalues[:k], s0.eigenvalues[:k], rtol=1e-8, atol=1e-8)


def test_isostatic_opens_contacts_until_excess_zero_or_says_why_not():
    p = packing.jam(packing.Scene(n=256, pressure=1e-6, seed=1))
    assert p.converged and p.excess == 1                  # the case: one contact in excess
    d = decompress(p, 1e-8, isostatic=True)
    assert d.status is DecompressStatus.ISOSTATIC, d.message
    assert d.converged and d.packing.excess == 0 and d.excess[-1] == 0
    # the contact in excess opened on the way (none closed): one contact fewer, one excess less
    assert d.opened.sum() - d.closed.sum() == 1
    assert d.packing.contacts.n_contacts == p.contacts.n_contacts - 1


def test_a_hyperstatic_network_down_to_the_lowest_pressure_is_not_isostatic():
    # seed 10 keeps one contact in excess with its weakest force at 2.5e-3 <f> at every
    # pressure (a degenerate local patch of equal disks): it must say so, not loop
    p = packing.jam(packing.Scene(n=128, pressure=1e-6, seed=10))
    assert p.converged and p.excess == 1
    d = decompress(p, 1e-9, isostatic=True, lowest=1e-11)
    assert d.status is DecompressStatus.NOT_ISOSTATIC, d.message
    assert d.excess[-1] == 1 and d.pressures[-1] == pytest.approx(1e-11)
    assert d.packing.converged                     # a rigid, converged packing all the same


def test_file_keeps_the_low_parts_bitwise(deep, tmp_path):
    q = deep.packing
    path = tmp_path / "deep.npz"
    q.save(path)
    r = packing.Packing.load(path)
    assert np.array_equal(r.positions, q.positions)
    assert np.array_equal(r.positions_lo, q.positions_lo)
    assert r.status is q.status and r.residual == q.residual
    assert np.array_equal(_keys(r), _keys(q))


def test_a_file_without_low_parts_loads_without_them(periodic_256, tmp_path):
    path = tmp_path / "plain.npz"
    periodic_256.save(path)
    assert packing.Packing.load(path).positions_lo is None


def test_a_low_part_above_an_ulp_is_refused(deep, tmp_path):
    from packing import io

    q = deep.packing
    bad = dataclasses.replace(q, positions_lo=np.asarray(q.positions_lo) + 1e-9)
    path = tmp_path / "bad.npz"
    io.save_packing(bad, path)
    with pytest.raises(InputError, match=r"positions_lo in .* must be below an ulp of "
                                         r"positions, got .* at index 0"):
        packing.Packing.load(path)


def test_fallbacks_return_the_packing_itself(start):
    heavy = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=2, boundary="walls",
                                      gravity=1e-3))
    d = decompress(heavy, 1e-6)
    assert d.status is DecompressStatus.UNSUPPORTED and d.packing is heavy
    assert not d.converged and "without gravity" in d.message
    unconverged = start._judged(packing.JamStatus.STEP_CAP, "step cap reached")
    d = decompress(unconverged, 1e-8)
    assert d.status is DecompressStatus.UNSUPPORTED and d.packing is unconverged


def test_a_double_double_scene_below_the_floor_is_jammed_converged_and_reproducibly():
    from packing.convergence import dd_start_pressure, lowest_pressure

    scene = packing.Scene(n=256, pressure=1e-11, seed=5, precision="double-double")
    assert scene.pressure < lowest_pressure(scene)       # double alone would not resolve it
    p = packing.jam(scene)
    assert p.converged, p.message
    assert p.scene is scene and p.residual < 1e-18 and abs(p.pressure / 1e-11 - 1) <= p.ptol
    assert p.positions_lo is not None
    # the FIRE stages down to the start pressure, then one stage per rung of the decompression
    rungs = [s for s in p.stages if s.status == "settled"]
    assert rungs and rungs[-1].pressure == 1e-11
    assert min(s.pressure for s in p.stages if s.status != "settled") >= \
        dd_start_pressure(scene) * (1 - 1e-12)
    q = packing.jam(scene)                                # same seed, same scene: bitwise
    assert np.array_equal(q.positions, p.positions)
    assert np.array_equal(q.positions_lo, p.positions_lo)


def test_a_double_double_scene_warns_below_what_its_box_holds():
    scene = packing.Scene(n=64, pressure=1e-14, seed=1, precision="double-double")
    with pytest.warns(packing.FloorWarning, match=r"below the lowest pressure a decompression "
                                                  r"in double-double holds to ptol"):
        p = packing.jam(scene)
    # p carries ~1e-2 of rounding from the box at 1e-14: off target, and said so
    assert p.status is packing.JamStatus.PRESSURE and not p.converged


def test_scene_records_carry_precision_only_where_it_is_not_double():
    s = packing.Scene(n=64, precision="double-double")
    assert packing.Scene.from_json(s.to_json()) == s
    assert "precision" not in packing.Scene(n=64).to_json()   # old records are unchanged
    with pytest.raises(InputError, match=r"precision must be one of 'double', "
                                         r"'double-double', got 'quad'"):
        packing.Scene(precision="quad")
    with pytest.raises(InputError, match=r"precision 'double-double' needs protocol="
                                         r"'enthalpy', no gravity and an isotropic pressure"):
        packing.Scene(precision="double-double", boundary="walls", gravity=1e-3)
    with pytest.raises(InputError, match=r"stress_ratio=1\.1"):
        packing.Scene(precision="double-double", boundary="walls", stress_ratio=1.1)
    packing.Scene(precision="double-double", boundary="walls")     # walls: both pistons


@pytest.fixture(scope="module")
def unjams():
    """N = 1024, seed 5, jammed at p = 1e-7: on its network a contact reaches zero force at
    8.2e-9 with none in excess (benchmarks/decompression.py)."""
    return packing.jam(packing.Scene(n=1024, pressure=1e-7, seed=5))


def test_a_network_that_must_rearrange_stops_unjammed_with_its_last_state(unjams):
    d = decompress(unjams, 1e-9)
    assert d.status is DecompressStatus.UNJAMMED and not d.converged
    assert d.packing is unjams                              # the packing itself, unchanged
    last = d.last_settled
    assert last is not None and last.converged and last.positions_lo is not None
    assert last.scene.pressure == d.pressures[-1] and 1e-9 < d.pressures[-1] < 1e-8
    assert "opened with none in excess" in d.message or "rearranges" in d.message


def _unjams_at_8e9(monkeypatch):
    """Start the FIRE stage of a double-double scene at 1e-7 instead of 100 x the floor, so
    that the decompression of N = 1024, seed 5 meets the event at 8.2e-9."""
    import packing.convergence as conv

    monkeypatch.setattr(conv, "dd_start_pressure", lambda s: max(s.pressure, 1e-7))
    return packing.Scene(n=1024, pressure=1e-9, seed=5, precision="double-double")


def test_a_double_double_jam_settles_the_rearrangement_fire_leaves_at_its_floor(monkeypatch):
    # FIRE, asked to rearrange a rung below the last rung settled (3.2e-9) with the first
    # stage's ftol (2.9e-7, its floor at 1e-7; 30 x below its floor there), stagnates at its
    # floor; that stop, settled in double-double, is decompressed on to p_t
    p = packing.jam(_unjams_at_8e9(monkeypatch))
    assert p.converged and p.residual < 1e-20, p.message
    assert abs(p.pressure / 1e-9 - 1.0) < 1e-4
    i = next(k for k, s in enumerate(p.stages) if s.status == "stagnated")
    assert p.stages[i + 1].status == "settled"
    assert p.stages[i + 1].pressure == p.stages[i].pressure == pytest.approx(3.16e-9, rel=1e-2)


def test_a_double_double_jam_says_when_a_fire_rearrangement_fails(monkeypatch):
    from packing import protocols as P

    # without the settle in double-double, the FIRE stops at the floor end the jam: the last
    # try of the rearrangement, at the pressure where the network failed, says which stage
    # it was and where the decompression stopped
    monkeypatch.setattr(P, "_floor_settled", lambda here: here)
    p = packing.jam(_unjams_at_8e9(monkeypatch))
    assert not p.converged and p.status is packing.JamStatus.FLOOR
    assert p.message.startswith("rearrangement 1 by FIRE at p = 8.22e-09, after the "
                                "decompression stopped (unjammed) at 8.22e-09: "
                                "stagnated at the double-precision floor"), p.message
    assert p.scene.pressure == 1e-9                  # the scene asked for, the state it reached
    assert any(s.status == "settled" for s in p.stages)


def test_an_ensemble_member_is_the_jam_of_its_scene_through_a_rearrangement(monkeypatch,
                                                                              tmp_path):
    import concurrent.futures as cf

    # the ensemble resolves the tolerances once and passes them; the jam's rearrangements use
    # the first stage's too, so the member is the jam, bitwise
    scene = _unjams_at_8e9(monkeypatch)
    with cf.ThreadPoolExecutor(1) as pool:          # in this process: the patch holds
        packing.ensemble(scene.replace(seed=0), [5], tmp_path, executor=pool, progress=False)
    member = next(iter(packing.iter_packings(tmp_path)))
    p = packing.jam(scene)
    assert member.converged and p.converged
    assert np.array_equal(member.positions, p.positions)
    assert np.array_equal(member.positions_lo, p.positions_lo)


def test_a_first_fire_stage_that_is_not_rigid_is_made_again_a_decade_higher():
    from packing.convergence import dd_start_pressure

    # N = 256, seed 9: FIRE at the start pressure (1.86e-9, 100 x the lowest it resolves)
    # stops a contact short, with one unstable mode; a decade higher it jams, and the
    # decompression takes that packing to p_t
    scene = packing.Scene(n=256, pressure=1e-10, seed=9, precision="double-double")
    first = packing.jam(packing.convergence.fire_scene(scene))
    assert first.status is packing.JamStatus.NOT_RIGID
    p = packing.jam(scene)
    assert p.converged and p.residual < 1e-20, p.message
    i = next(k for k, s in enumerate(p.stages) if s.status == "settled")
    assert p.stages[i - 1].pressure == pytest.approx(10 * dd_start_pressure(scene), rel=1e-4)
    # the packing carries the jam's ftol (an ensemble's identity), not the retry's lower one
    assert p.ftol == first.ftol


def test_a_rearrangement_fire_leaves_on_a_saddle_is_moved_off_it(monkeypatch):
    from packing import protocols as P

    # N = 512, seed 235: FIRE's rearrangements stop on a saddle (one unstable mode, -1.6
    # <f>/<d>); moved along it (1000 mean overlaps at 3.4e-9) FIRE jams and the decompression
    # reaches p_t.  Without the move every try stays on the saddle
    scene = packing.Scene(n=512, pressure=1e-10, seed=235, precision="double-double")
    p = packing.jam(scene)
    assert p.converged and p.residual < 1e-20, p.message
    monkeypatch.setattr(P, "DESCENTS", ())
    q = packing.jam(scene)
    assert q.status is packing.JamStatus.NOT_RIGID and "1 negative mode" in q.message


@pytest.mark.slow     # two N = 4096 jams (~90 s)
def test_a_double_double_jam_goes_on_after_fire_rearranged_it():
    # N = 4096, seed 0: its network unjams at 7.9e-8 on the way from 1.2e-7 to 1e-10; FIRE
    # rearranges it there (its stop at its floor settled in double-double) and the
    # decompression goes on
    p = packing.jam(packing.Scene(n=4096, pressure=1e-10, seed=0, precision="double-double"))
    assert p.converged, p.message
    kinds = [s.status for s in p.stages]
    assert any(k != "settled" for k in kinds[kinds.index("settled"):])
    assert p.residual < 1e-18


def test_ladder_from_rejams_by_one_minimisation(deep):
    q = deep.packing
    p = packing.jam(q.scene.replace(pressure=1e-7, precision="double"),
                    positions=np.asarray(q.positions), box=tuple(q.box), ladder_from=1e-7)
    assert p.converged and len(p.stages) == 1 and p.stages[0].pressure == 1e-7


def test_a_rattler_the_pushes_leave_caged_is_moved_out_sideways():
    # N = 512, seed 18: two rattlers share a cage that the decompression narrows; pushed along
    # their normals they stay overlapping (7e-7), the gradient steps of _relax_caged free them
    p = packing.jam(packing.Scene(n=512, pressure=1e-10, seed=18, precision="double-double"))
    assert p.converged, p.message
    c = p.contacts
    a, b, r = np.asarray(c.a), np.asarray(c.b), np.asarray(c.rattler)
    assert not np.any((r[a] | r[b]) & (a != b) & (np.asarray(c.overlap) > 0))


@pytest.mark.slow     # an N = 2048 FIRE stage and its decompression, then the jam (~100 s)
def test_a_rattler_caged_by_the_decompression_is_said_and_fire_rearranges_it():
    # N = 2048, seed 31: the first rung below FIRE's 4.2e-8 leaves a rattler with three
    # overlapping contacts in a cage with no room (it would bear load).  decompress says so
    # and names the rung that caged it; the jam hands that state to FIRE and converges
    from packing.convergence import fire_scene

    scene = packing.Scene(n=2048, pressure=1e-10, seed=31, precision="double-double")
    start = packing.jam(fire_scene(scene))
    d = decompress(start, 1e-10)
    assert d.status is DecompressStatus.RATTLERS and not d.converged and d.packing is start
    assert "rattlers: rattler 1695 overlaps disk" in d.message
    assert "it could not be moved out of its cage; caged from p = 1.33e-08" in d.message
    assert d.last_settled is None and d.failed_at == pytest.approx(1.33e-8, rel=1e-2)
    p = packing.jam(scene)
    assert p.converged, p.message
    fire = [s.pressure for s in p.stages if s.status != "settled"]
    assert any(abs(f / 1.33e-8 - 1.0) < 1e-2 for f in fire)    # FIRE again, where caged
    c = p.contacts
    a, b, r = np.asarray(c.a), np.asarray(c.b), np.asarray(c.rattler)
    assert not np.any((r[a] | r[b]) & (a != b) & (np.asarray(c.overlap) > 0))


def test_the_event_step_finds_the_contact_in_tension_by_its_disks_not_its_index(start):
    # a rung can close contacts before it finds one in tension, so the contact is named by its
    # disks and image: in the saved network it may sit at another index, or not be there at all
    # (closed inside the rung: no force at p_cur, the rung is halved)
    from packing import decompression as D

    saved = D._start(start)
    f = D._forces(saved)
    a, b, shift = saved.net.a, saved.net.b, saved.net.shift
    k = int(np.argmin(f))                       # the weakest contact, at index k
    p_cur, p_t = float(start.pressure), float(start.pressure) * 10 ** -0.5
    tension = D._Tension(a=int(a[k]), b=int(b[k]), shift=(int(shift[k, 0]), int(shift[k, 1])),
                         force=-0.5 * float(f[k]))
    assert tension.index_in(saved.net) == k
    p_s = p_cur + (p_t - p_cur) * f[k] / (f[k] - tension.force)   # the secant, by hand
    expected = math.log10(p_cur / p_s) * (1.0 + D.EVENT_OVERSHOOT)
    assert D._event_step(saved, tension, p_cur, p_t) == pytest.approx(expected, rel=1e-12)
    absent = dataclasses.replace(tension, b=int(a[k]))   # a pair the network does not hold
    assert absent.index_in(saved.net) is None
    assert D._event_step(saved, absent, p_cur, p_t) == pytest.approx(0.25)


@pytest.fixture(scope="module")
def fire_floor():
    """``start``'s scene asked for ftol = 1e-13, four decades below FIRE's floor there (~1e-8):
    FIRE stagnates at the floor (``JamStatus.FLOOR``)."""
    return packing.jam(packing.Scene(n=128, pressure=1e-6, seed=5), ftol=1e-13, warn=False)


def test_a_fire_stop_at_its_floor_is_settled_in_double_double(fire_floor, start):
    from packing import decompression as D

    assert fire_floor.status is packing.JamStatus.FLOOR and not fire_floor.converged
    d = D._settle_fire_stop(fire_floor)
    q = d.packing
    assert d.status is DecompressStatus.REACHED and d.converged and q.converged, d.message
    # refined to decompress's target (1e-20) on the stop's own network, at FIRE's pressure
    # (the box's rounding: 4 eps / p_t ~ 1e-9)
    assert q.residual < 1e-20 and np.array_equal(_keys(q), _keys(fire_floor))
    assert abs(q.pressure / 1e-6 - 1.0) < 1e-8
    # the independent route: the same scene jammed by FIRE to the default ftol (1e-9), where
    # FIRE converges.  A residual r <f> moves the disks by ~ r <f> / lambda_min, about 1e-11
    # here (measured 1e-11); 1e-9 is a hundred times that, and 1e-3 of the overlaps
    assert np.array_equal(_keys(q), _keys(start))
    assert np.max(np.abs(np.asarray(q.positions) - np.asarray(start.positions))) < 1e-9
    # the contact-law forces, summed in double from the double-double overlaps, balance
    assert q.law_balance.balanced and q.law_balance.residual < 1e-12


def test_only_a_fire_stop_at_its_floor_is_handed_to_double_double(fire_floor, start, walls_128):
    from packing import decompression as D
    from packing import protocols as P

    assert P._floor_settled(start) is start                 # converged: as it is
    settled = P._floor_settled(fire_floor)
    assert settled.converged and settled.positions_lo is not None
    not_rigid = dataclasses.replace(fire_floor, status=packing.JamStatus.NOT_RIGID)
    assert P._floor_settled(not_rigid) is not_rigid        # not a floor status: as it is
    d = D._settle_fire_stop(walls_128)                       # walls: settled at p_t as well
    assert d.status is DecompressStatus.REACHED and d.packing.positions_lo is not None
    heavy = packing.jam(packing.Scene(n=64, pressure=1e-3, seed=2, boundary="walls",
                                      gravity=1e-3))
    d = D._settle_fire_stop(heavy)                           # gravity: the packing itself
    assert d.status is DecompressStatus.UNSUPPORTED and d.packing is heavy


@pytest.fixture(scope="module")
def jammed_below():
    """``start``'s scene jammed by FIRE at 1e-7 (the stand-in for a rearrangement below p_t)."""
    return packing.jam(packing.Scene(n=128, pressure=1e-7, seed=5))


def _fail_first_decompression(monkeypatch, status, rearranged):
    """Make FIRE jam a double-double scene at 1e-6, its first decompression end ``status``, and
    every rearrangement return ``rearranged``; the calls to decompress and to _rearranged."""
    import packing.convergence as conv
    from packing import protocols as P

    real, calls = P.decompress, {"decompress": [], "rearranged": 0}

    def fails_once(p, pressure, **kw):
        calls["decompress"].append(pressure)
        d = real(p, pressure, **kw)
        return dataclasses.replace(d, status=status) if len(calls["decompress"]) == 1 else d

    def rearrange(*args):
        calls["rearranged"] += 1
        return rearranged

    monkeypatch.setattr(conv, "dd_start_pressure", lambda s: max(s.pressure, 1e-6))
    monkeypatch.setattr(P, "decompress", fails_once)
    monkeypatch.setattr(P, "_rearranged", rearrange)
    return calls


@pytest.mark.parametrize("status", [DecompressStatus.UNJAMMED, DecompressStatus.RATTLERS,
                                    DecompressStatus.STALLED])
def test_a_decompression_that_must_rearrange_hands_the_state_to_fire(monkeypatch, start,
                                                                    status):
    # ``start`` (FIRE at 1e-6) is the rearrangement: decompressed again from there to 3e-7
    calls = _fail_first_decompression(monkeypatch, status, start)
    p = packing.jam(packing.Scene(n=128, pressure=3e-7, seed=5, precision="double-double"))
    assert calls == {"decompress": [3e-7, 3e-7], "rearranged": 1}
    assert p.converged and p.positions_lo is not None, p.message


def test_a_decompression_that_cannot_go_on_is_not_rearranged(monkeypatch, start):
    calls = _fail_first_decompression(monkeypatch, DecompressStatus.NOT_ISOSTATIC, start)
    p = packing.jam(packing.Scene(n=128, pressure=3e-7, seed=5, precision="double-double"))
    assert calls == {"decompress": [3e-7], "rearranged": 0}
    assert p.status is packing.JamStatus.DECOMPRESSION and not p.converged


def test_a_rearrangement_fire_made_below_the_target_is_settled_at_it(monkeypatch,
                                                                     jammed_below):
    # a rearrangement's first try is a rung below the last rung settled: where the network
    # fails within a rung of p_t, FIRE's packing is below p_t.  decompress refuses to go up;
    # the jam settles that packing at p_t instead (here the "rearrangement" is the scene
    # jammed by FIRE at 1e-7 < p_t = 3e-7)
    calls = _fail_first_decompression(monkeypatch, DecompressStatus.UNJAMMED, jammed_below)
    p = packing.jam(packing.Scene(n=128, pressure=3e-7, seed=5, precision="double-double"))
    assert calls == {"decompress": [3e-7], "rearranged": 1}   # then settled at p_t
    assert p.converged and p.positions_lo is not None, p.message
    # at p_t to the box's rounding (4 eps / p_t ~ 3e-9), refined to decompress's target
    assert abs(p.pressure / 3e-7 - 1.0) < 1e-8 and p.residual < 1e-20


def test_a_rung_shortened_to_a_contacts_zero_opens_that_contact(monkeypatch):
    # a rung shorter than its own pressure resolution takes no Newton step, so the contact it
    # was shortened for keeps its (tiny) force: it must open there, or the decompression
    # would land on it again and again (N = 4096, seed 41 looped so for hours).  Forced here
    # with EVENT_TOL raised to <f> on a network with one contact in excess: the weakest
    # contact, named as the event, opens although it is not in tension (it carries a real
    # force: without it a neighbour becomes a rattler and the excess falls to -1, so the rung
    # says the network unjams there)
    from packing import decompression as D

    p = packing.jam(packing.Scene(n=128, pressure=1e-6, seed=10))
    assert p.excess == 1
    run = D._start(p)
    f = D._forces(run)
    k = int(np.argmin(f))
    event = D._Tension(a=int(run.net.a[k]), b=int(run.net.b[k]),
                       shift=(int(run.net.shift[k, 0]), int(run.net.shift[k, 1])),
                       force=-float(f[k]), at=0.5 * float(p.pressure))
    monkeypatch.setattr(D, "EVENT_TOL", 1.0)
    idle = D._settle(run.copy(), float(p.pressure), may_open=True)
    assert idle["opened"] == 0                          # nothing is in tension ...
    status, why = D._settle(run, float(p.pressure), may_open=True, event=event)
    assert status is DecompressStatus.UNJAMMED and "a contact opened" in why   # ... but it opens


def test_a_secant_that_lands_short_is_taken_again_with_the_tension_halved(start):
    # regula falsi from one side creeps towards a root and never crosses it: after a rung
    # that landed short of its contact's zero, the next rung is the secant again from there
    # with the far end's tension halved (Illinois), not a full rung
    from packing import decompression as D

    run = D._start(start)
    f = D._forces(run)
    k = int(np.argmin(f))
    p_cur = float(start.pressure)
    event = D._Tension(a=int(run.net.a[k]), b=int(run.net.b[k]),
                       shift=(int(run.net.shift[k, 0]), int(run.net.shift[k, 1])),
                       force=-0.5 * float(f[k]), at=0.5 * p_cur)
    step, tries, again = D._after_rung(run, event, p_cur, 0.5, 3)
    assert tries == 4 and again.force == 0.5 * event.force and again.at == event.at
    # the secant from f_k at p_cur to the halved tension at p_cur / 2, by hand
    p_s = p_cur + (event.at - p_cur) * f[k] / (f[k] - again.force)
    assert step == pytest.approx(math.log10(p_cur / p_s) * (1.0 + D.EVENT_OVERSHOOT),
                                 rel=1e-12)
    assert D._after_rung(run, None, p_cur, 0.5, 3) == (0.5, 0, None)   # no event: a full rung
    gone = dataclasses.replace(event, b=int(run.net.a[k]))              # not in the network
    assert D._after_rung(run, gone, p_cur, 0.5, 3) == (0.5, 0, None)


@pytest.mark.slow     # an N = 4096 jam (~80 s)
def test_a_decompression_whose_secants_crept_converges():
    # N = 4096, p = 1e-10, seed 41: from 9.4e-8 every secant on contact 899-1961 landed short
    # of its zero (its force is not linear in p), the pressure crept down by ever smaller
    # rungs, and at 6.75e-8 a rung 1e-12 decades long changed nothing and was repeated
    # without end.  With the Illinois secant the contact is located at 9.2e-8 in six rungs,
    # the network unjams there, FIRE rearranges it, and the jam converges
    p = packing.jam(packing.Scene(n=4096, pressure=1e-10, seed=41, precision="double-double"))
    assert p.converged, p.message
    assert p.residual < 1e-18


# --- walls: the pistons move to each rung's pressure, the disk-wall contacts are in the network


@pytest.fixture(scope="module")
def walls_256():
    """256 bidisperse disks between walls, pistons at p = 1e-7 (seed 1: excess 0)."""
    return packing.jam(packing.Scene(n=256, pressure=1e-7, seed=1, boundary="walls"))


def test_a_walled_packing_is_decompressed_below_the_double_floor(walls_256):
    p = walls_256
    d = decompress(p, 1e-11)
    assert d.status is DecompressStatus.REACHED and d.converged, d.message
    q = d.packing
    assert q.converged and q.positions_lo is not None and q.residual < 1e-18
    # both pistons at p_t to the box's rounding (4 eps / p_t = 8.9e-5 at 1e-11), opposite
    # walls equal to the balance
    tol = packing.refinement.stress_tolerance(1e-11)
    np.testing.assert_allclose(q.wall_loads, 1e-11, rtol=tol)
    assert abs(q.wall_loads[0] - q.wall_loads[1]) <= 1e-15 * q.wall_loads[0]
    # the isostatic count of two pistons, the decompression's own and the packing's
    from packing import decompression as D
    assert D._excess(D._start(q).net) == q.excess == 0
    # forces from geometry on the decompressed centres meet the contact-law forces (the
    # stress rows' targets are summed in double, times the condition: ~1e-14)
    import forces
    net = forces.contact_network(q)
    geo = forces.refine_forces(net)
    law = q.law_forces()
    c = net.backbone_contacts
    assert geo.solution.status is forces.ForceStatus.ISOSTATIC
    assert np.max(np.abs(geo.forces[c] - law[c])) / np.mean(law[c]) < 1e-12


def test_a_walled_packing_is_decompressed_to_one_state_of_self_stress():
    # polydisperse between walls: seed 8 at N = 1024 has one contact in excess at 1e-7, which
    # opens on the way down (measured: isostatic at 1e-9, 7 of 8 seeds; seed 7 unjams)
    p = packing.jam(packing.Scene(n=1024, pressure=1e-7, seed=8, boundary="walls",
                                  dispersity="polydisperse"))
    assert p.excess == 1
    d = decompress(p, 1e-9, isostatic=True)
    assert d.status is DecompressStatus.ISOSTATIC, d.message
    assert d.packing.excess == 0 and d.opened.sum() - d.closed.sum() == 1
    assert d.packing.converged


def test_a_disk_wall_contact_is_opened_and_named_like_a_pair(walls_256):
    from packing import decompression as D

    run = D._start(walls_256)
    m = run.net.a.size
    assert run.net.wall.size > 0
    f = D._forces(run)
    t = D._tension(run.net, m, -float(f[m]), 1e-8)      # the first disk-wall contact
    assert t.b == -1 - int(run.net.wall[0]) and t.index_in(run.net) == m
    disk, wall = int(run.net.wall_disk[0]), int(run.net.wall[0])
    key = D._open_one(run, m)
    assert key < 0 and t.index_in(run.net) is None
    assert D._named(key, walls_256.n) == \
        f"disk {disk} and the {packing.contacts.WALL_NAMES[wall]} wall"
    assert run.net.size < m + len(f)                    # that contact left the network


def test_a_double_double_scene_between_walls_is_jammed_converged_and_reproducibly():
    scene = packing.Scene(n=256, pressure=1e-11, seed=1, boundary="walls",
                          precision="double-double")
    p = packing.jam(scene)
    assert p.converged, p.message
    assert p.positions_lo is not None and p.residual < 1e-18
    # every wall's load on p_t to ptol (the pistons are doubles: 4 eps/p_t = 9e-5 here)
    np.testing.assert_allclose(p.wall_loads, 1e-11, rtol=p.ptol)
    q = packing.jam(scene)
    assert np.array_equal(q.positions, p.positions)
    assert np.array_equal(q.positions_lo, p.positions_lo)
