"""Bitwise determinism (DESIGN.md, "Results are bitwise reproducible for a given seed, scene and
thread count"): the same inputs give the same bytes for the packing file, the solved forces and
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
from entropy import recursion as R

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
    assert REC["samples"] // REC.get("loads_per_set", 8) > 2 * R.CHUNK_SETS  # several chunks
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
