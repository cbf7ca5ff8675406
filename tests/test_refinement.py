"""packing.refinement: positions in double-double brought to balance at a fixed contact network.

The independent routes: the double-double forces against Python's decimal arithmetic at 60
digits (the kernels' own precision is about 32); the residual a refinement reaches against the
one double precision allows on the same packing; the fallbacks against the packing's own
positions, bitwise.
"""

from __future__ import annotations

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


def test_refinement_leaves_the_packing_alone_where_it_cannot(walls_128, periodic_256):
    before = np.array(walls_128.positions, copy=True)
    r = refine(walls_128)
    assert r.status is RefineStatus.UNSUPPORTED and "walls" in r.message
    assert r.positions.tobytes() == before.tobytes() and not np.any(r.positions_lo)
    assert np.asarray(walls_128.positions).tobytes() == before.tobytes()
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
