"""Benchmark of ``stats.layers`` and ``stats.layer_entropy``: layer loads and H per layer for an
ensemble of periodic packings, with the estimator's error at that size.

    python -m benchmarks.layers                                  # 100 packings, N = 4096, 200 layers
    python -m benchmarks.layers --packings 8 --n 4096 --cache DIR  # measure fewer, extrapolate

Packings are jammed once and cached in ``--cache`` (default ``hgrain-bench-layers`` in the system
temporary folder).  Jamming is not timed.  The timed part is what an analysis run does per
ensemble: contact network + force solve (reported separately), layers along x with the
conservation check, and layer_entropy (KL + 1-D densities + delete-one-group jackknife over
``--groups`` groups of packings).  When fewer than the target number of packings are measured,
the time is extrapolated linearly in the number of packings and the error like 1/√(packings).
The linear extrapolation is a *lower bound* for layer_entropy: its per-layer estimates run on
pooled samples whose k-NN cost grows faster than n (≈ 23x from n = 155 to 2600 grains measured
for the 6-D tree query), and with fewer packings than --groups there are fewer replicates.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time

import numpy as np

from benchmarks._report import header, table


def cached(cache, n, p, seed):
    import packing

    os.makedirs(cache, exist_ok=True)
    path = os.path.join(cache, f"periodic_n{n}_p{p:g}_seed{seed}.npz")
    if os.path.exists(path):
        return packing.Packing.load(path)
    print(f"jamming N={n} p={p:g} seed={seed} ...", file=sys.stderr, flush=True)
    pk = packing.jam(packing.Scene(n=n, pressure=p, seed=seed))
    pk.save(path)
    return pk


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--pressure", type=float, default=1e-5)
    ap.add_argument("--packings", type=int, default=100, help="packings measured")
    ap.add_argument("--target", type=int, default=100, help="packings to extrapolate to")
    ap.add_argument("--layers", type=int, default=200)
    ap.add_argument("--groups", type=int, default=10)
    ap.add_argument("--workers", type=int, default=1, help="threads of the k-NN queries")
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "hgrain-bench-layers"))
    a = ap.parse_args(argv)
    import forces
    import stats

    pks = [cached(a.cache, a.n, a.pressure, s) for s in range(1, a.packings + 1)]
    pks = [p for p in pks if p.converged]
    t0 = time.perf_counter()
    sols = [forces.solve_forces(forces.contact_network(p)) for p in pks]
    t_solve = time.perf_counter() - t0
    t0 = time.perf_counter()
    devs = []
    for s in sols:
        for ax in "xy":
            devs.append(stats.layers(s.network, s, axis=ax, n=a.layers).max_rel_dev)
    t_layers = (time.perf_counter() - t0) / 2
    t0 = time.perf_counter()
    le = stats.layer_entropy(sols, n_layers=a.layers, n_groups=a.groups, bulk=None,
                             workers=a.workers)
    t_h = time.perf_counter() - t0
    P = len(sols)
    f = a.target / P
    err = float(np.median(le.H_err)) if le.H.size else math.nan
    print(header("benchmarks.layers: layer loads and H per layer",
                 ensemble=f"{P} periodic packings, N = {a.n}, p = {a.pressure:g}, "
                          f"{a.layers} layers, {le.n_groups} jackknife groups"))
    rows = [
        ["force solve (not in goal)", t_solve, t_solve * f],
        ["layers + W_j check (x)", t_layers, t_layers * f],
        ["layer_entropy (H_j ± err)", t_h, t_h * f],
        ["layers + H", t_layers + t_h, (t_layers + t_h) * f],
    ]
    print(table(rows, [("stage", None), (f"seconds ({P} pk)", "{:.2f}"),
                       (f"seconds ({a.target} pk, extrap.)", "{:.1f}")]))
    print(f"max |W_j/σL − 1| over all packings and both axes: {max(devs):.2e}")
    print(f"pooled Z = 4 grains per layer: median {int(np.median(le.n_grains))}; "
          f"layers included {le.layer.size}/{a.layers}")
    print(f"H: mean {np.mean(le.H):.3f} nats, spread over layers (sd) {np.std(le.H):.3f}; "
          f"median jackknife error {err:.3f} at {P} packings -> about "
          f"{err * math.sqrt(P / a.target):.3f} at {a.target}")


if __name__ == "__main__":
    main()
