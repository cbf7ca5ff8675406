"""Bitwise determinism (docs/README.md, "Reproducibility"):
the same inputs give the same bytes for the packing file, the solved forces and
the recursion result -- and a different thread count changes nothing, because the numba kernels
are serial (packing, forces, stats) and the recursion's threaded blocks have fixed random
streams and a fixed reduction order.

Each test also shows it can fail: a different seed gives different bytes.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import entropy
import forces
import packing
import entropy.recursion.solver as R
from entropy.recursion._mcpass import CHUNK_SETS

SCENE = packing.Scene(n=64, pressure=1e-4, seed=5)
#: 400 000 samples without the ramp: 4 chunks of CHUNK_SETS angle sets per step, so a step is
#: really split over threads / executor tasks (a single chunk would make the thread count moot)
REC = dict(samples=400_000, max_iter=2, bins=60, seed=4, keep=100, ramp=False)
REC_FIELDS = ("p", "p_err", "edges", "distance", "floor", "ess", "mean_history", "f2_history",
              "g", "forces", "weights")


def rec_bytes(res) -> bytes:
    return b"".join(np.ascontiguousarray(getattr(res, k)).tobytes() for k in REC_FIELDS)


def test_packing_file_is_bitwise_reproducible(tmp_path):
    a, b = packing.jam(SCENE), packing.jam(SCENE)
    a.save(tmp_path / "a.npz")
    b.save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert a.positions.tobytes() == b.positions.tobytes()
    # save -> load -> save is a fixed point of the bytes too
    packing.Packing.load(tmp_path / "a.npz").save(tmp_path / "c.npz")
    assert (tmp_path / "c.npz").read_bytes() == (tmp_path / "a.npz").read_bytes()
    # the check can fail: another seed, other bytes
    packing.jam(SCENE.replace(seed=6)).save(tmp_path / "d.npz")
    assert (tmp_path / "d.npz").read_bytes() != (tmp_path / "a.npz").read_bytes()


@pytest.mark.parametrize("method", ["auto", "min_norm", "lsmr"])
def test_force_solve_is_bitwise_reproducible(periodic_256, tmp_path, method):
    periodic_256.save(tmp_path / "p.npz")
    sols = []
    for _ in range(2):
        p = packing.Packing.load(tmp_path / "p.npz")  # a fresh packing: no cached contacts
        sols.append(forces.solve_forces(forces.contact_network(p), method=method))
    s0, s1 = sols
    assert s0.forces.tobytes() == s1.forces.tobytes()
    assert s0.row_residual.tobytes() == s1.row_residual.tobytes()
    assert s0.stress.tobytes() == s1.stress.tobytes()
    # the same forces as from the in-memory fixture (the file holds the exact positions)
    s2 = forces.solve_forces(forces.contact_network(periodic_256), method=method)
    assert s2.forces.tobytes() == s0.forces.tobytes()
    # can fail: another target pressure changes the bytes
    s3 = forces.solve_forces(forces.contact_network(periodic_256), method=method,
                             pressure=2 * s0.pressure)
    assert s3.forces.tobytes() != s0.forces.tobytes()


def test_recursion_is_bitwise_reproducible(monkeypatch):
    assert REC["samples"] // REC.get("loads_per_set", 8) > 2 * CHUNK_SETS  # several chunks
    a = entropy.solve_recursion(**REC)
    b = entropy.solve_recursion(**REC)
    assert rec_bytes(a) == rec_bytes(b)
    assert a.h == b.h or (np.isnan(a.h) and np.isnan(b.h))
    # the thread count of a step and an executor change nothing
    monkeypatch.setattr(R, "THREADS", 1)
    c = entropy.solve_recursion(**REC)
    monkeypatch.setattr(R, "THREADS", 3)
    d = entropy.solve_recursion(**REC)
    with cf.ThreadPoolExecutor(2) as ex:
        e = entropy.solve_recursion(executor=ex, **REC)
    assert rec_bytes(c) == rec_bytes(a)
    assert rec_bytes(d) == rec_bytes(a)
    assert rec_bytes(e) == rec_bytes(a)
    # can fail: another seed, other samples
    f = entropy.solve_recursion(**dict(REC, seed=5))
    assert rec_bytes(f) != rec_bytes(a)


CHILD = textwrap.dedent("""
    import sys, numba, numpy as np
    import packing, forces, entropy
    assert numba.config.NUMBA_NUM_THREADS == int(sys.argv[2]), numba.config.NUMBA_NUM_THREADS
    out = sys.argv[1]
    p = packing.jam(packing.Scene(n=64, pressure=1e-4, seed=5))
    p.save(out + "/child.npz")
    sol = forces.solve_forces(forces.contact_network(p))
    open(out + "/forces.bin", "wb").write(sol.forces.tobytes())
    res = entropy.solve_recursion(samples=400_000, max_iter=2, bins=60, seed=4, keep=100,
                                  ramp=False)
    open(out + "/rec.bin", "wb").write(np.ascontiguousarray(res.p).tobytes()
                                      + np.ascontiguousarray(res.forces).tobytes())
""")


def test_other_numba_thread_count_in_a_subprocess(tmp_path):
    import numba

    here = int(numba.config.NUMBA_NUM_THREADS)
    other = 1 if here > 1 else 2
    env = dict(os.environ, NUMBA_NUM_THREADS=str(other))
    res = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path), str(other)], env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    p = packing.jam(SCENE)
    p.save(tmp_path / "here.npz")
    assert (tmp_path / "child.npz").read_bytes() == (tmp_path / "here.npz").read_bytes()
    sol = forces.solve_forces(forces.contact_network(p))
    assert (tmp_path / "forces.bin").read_bytes() == sol.forces.tobytes()
    rec = entropy.solve_recursion(**REC)
    assert (tmp_path / "rec.bin").read_bytes() == (np.ascontiguousarray(rec.p).tobytes()
                                                   + np.ascontiguousarray(rec.forces).tobytes())


# --- threads > 1: the parallel FIRE passes (packing/_numba.py, "twin") -------------------------

needs_two = pytest.mark.skipif(
    __import__("numba").config.NUMBA_NUM_THREADS < 2, reason="numba has one thread here")


def _grouped(p):
    """Reduced positions, box and the grouped compact pair list of packing p:
    (s, L, pi, pj, px, py, gstart, K), K the slab count (1: no parallel phases)."""
    from packing import _kernels as K

    L = np.array([p.box.Lx, p.box.Ly])
    s = p.positions / L
    s = s - np.floor(s) if p.boundary == "periodic" else s
    nl = np.empty((16 * p.n + 64, 4), dtype=np.int64)
    count = K.build_neighbors(s, L, p.radii, p.boundary == "periodic", 0.3, nl)
    pi, pj = np.empty(count, np.uint32), np.empty(count, np.uint32)
    px, py = np.empty(count), np.empty(count)
    gstart = np.zeros(2 * K.N_SLAB_MAX + 2, np.int64)
    ns = K.group_pairs(s, L, p.radii, nl, count, 0.3, pi, pj, px, py, gstart,
                       np.empty(p.n, np.int64))
    return s, L, pi, pj, px, py, gstart, ns


@needs_two
@pytest.mark.parametrize("scene", [
    packing.Scene(n=1100, pressure=1e-3, seed=3),
    packing.Scene(n=1100, pressure=1e-3, seed=4, boundary="walls", gravity=1e-4),
    packing.Scene(n=1100, pressure=1e-3, seed=5, contact_law="hertz"),
    pytest.param(packing.Scene(n=1100, pressure=1e-3, seed=5, protocol="bisection"),
                 marks=pytest.mark.slow),  # ~30 s: the fixed-box stages of a bisection
], ids=["periodic", "walls+gravity", "hertz", "bisection"])
def test_threads_give_bitwise_the_same_packing(scene, tmp_path):
    # the parallel passes sum fixed groups and chunks in a fixed order, so two threads must
    # reproduce the serial run to the last bit -- steps, box and positions alike (ptol 1e-2
    # keeps the bisection to a few stages; the comparison is bitwise whatever the tolerance)
    a = packing.jam(scene, threads=1, ptol=1e-2)
    b = packing.jam(scene, threads=2, ptol=1e-2)
    assert _grouped(a)[-1] >= 4  # the pair loop really was split into concurrent groups
    assert a.converged and b.converged
    assert a.steps == b.steps
    assert a.positions.tobytes() == b.positions.tobytes()
    assert (a.box.Lx, a.box.Ly) == (b.box.Lx, b.box.Ly)
    # can fail: another seed moves the disks
    c = packing.jam(scene.replace(seed=scene.seed + 10), threads=2, ptol=1e-2)
    assert c.positions.tobytes() != a.positions.tobytes()


@needs_two
def test_parallel_forces_equal_serial_and_naive():
    # one force evaluation through both compiled versions of the pair phases and particle sums,
    # and against the plain-numpy pair sum of tests/naive_packing.py
    from scipy.spatial import cKDTree

    from packing import _kernels as K

    p = packing.jam(packing.Scene(n=1200, pressure=1e-3, seed=8), ftol=1e-3)
    s, L, pi, pj, px, py, gstart, ns = _grouped(p)
    assert ns >= 4
    got = []
    for par in (False, True):
        F, out = np.zeros_like(s), np.zeros(K.N_OUT)
        K.all_forces(s, L, p.radii, pi, pj, px, py, gstart, ns, True, False, 2.0, False, 0.0,
                     F, np.zeros_like(s), out, K.work_array(), par)
        got.append((F, out))
    assert got[0][0].tobytes() == got[1][0].tobytes()
    assert got[0][1].tobytes() == got[1][1].tobytes()
    # independent route: scipy's periodic k-d tree finds the pairs, numpy sums the harmonic
    # forces f = δ/σ² of the default law (the boxes are many diameters wide, so the minimum
    # image is exact)
    x = p.positions - np.floor(p.positions / L) * L
    tree = cKDTree(x, boxsize=L * (1 + 1e-15))
    ij = tree.query_pairs(2 * p.radii.max(), output_type="ndarray")
    d = x[ij[:, 1]] - x[ij[:, 0]]
    d -= np.round(d / L) * L
    dist = np.hypot(d[:, 0], d[:, 1])
    sig = p.radii[ij[:, 0]] + p.radii[ij[:, 1]]
    on = dist < sig
    f = ((sig - dist) / sig ** 2)[on]
    fv = (f / dist[on])[:, None] * d[on]
    ref = np.zeros_like(x)
    np.add.at(ref, ij[on, 0], -fv)
    np.add.at(ref, ij[on, 1], fv)
    # the kernel works in reduced coordinates: differences of s carry ~eps*L absolute error in
    # the separation, i.e. ~1e-14 of a diameter here -- far below 1e-9 of the mean force
    np.testing.assert_allclose(got[1][0], ref, rtol=0, atol=1e-9 * got[1][1][K.O_FBAR])
    assert got[1][1][K.O_NC] == on.sum()


def test_bad_thread_counts_are_refused():
    import numba

    for bad in (0, -1, 1.5, True, numba.config.NUMBA_NUM_THREADS + 1):
        with pytest.raises(packing.InputError, match="threads must"):
            packing.jam(packing.Scene(n=16, seed=0), threads=bad)


@needs_two
def test_unsafe_parallel_falls_back_to_serial_with_a_warning(monkeypatch):
    # a child forked from a process that started GNU OpenMP must not enter a parallel region:
    # pretend this process is such a child (the state names another pid); the jam warns once,
    # runs serially and gives the same bytes
    from packing import protocols

    scene = packing.Scene(n=1100, pressure=1e-3, seed=3)
    ref = packing.jam(scene)
    monkeypatch.setitem(protocols._parallel_state, "pid", os.getpid() + 1)
    monkeypatch.setitem(protocols._parallel_state, "layer", "omp")
    monkeypatch.setitem(protocols._parallel_state, "warned", False)
    with pytest.warns(RuntimeWarning, match="forked"):
        got = packing.jam(scene, threads=2)
    assert got.positions.tobytes() == ref.positions.tobytes()
    monkeypatch.setitem(protocols._parallel_state, "layer", "workqueue")
    monkeypatch.setitem(protocols._parallel_state, "warned", False)
    with pytest.warns(RuntimeWarning, match="workqueue"):
        packing.jam(packing.Scene(n=64, seed=1), threads=2)
