"""Benchmark of ``stats.layers`` and ``stats.layer_entropy``: layer loads and H per layer for an
ensemble of periodic packings, with the estimator's error at that size.

    python -m benchmarks.layers                          # goal: 100 packings, N = 4096, 200 layers
    python -m benchmarks.layers --packings 12            # jam 12, reach 100 by translated copies
    python -m benchmarks.layers --packings 12 --compare  # also time replicates="refit" (before)

Packings are jammed once with :func:`packing.ensemble` (``--jam-workers`` processes) into
``--cache`` (default ``hgrain-bench-layers-n{N}-p{p}`` in the system temporary folder) and reused.
Jamming is not timed.  The timed part is what an analysis run does per ensemble: layers along x
with the conservation check, and layer_entropy (6-D KL + 1-D densities + delete-one-group
jackknife over ``--groups`` groups of packings).  The force solve is reported separately.

Reaching the goal's size without jamming 100 packings.  The cost of layer_entropy is set by the
pooled sample of each layer (≈ 26 Z = 4 grains per packing and layer at N = 4096, so ≈ 2600 at
100 packings; the 6-D k-NN query cost grows faster than the pool).  With fewer packings P than
``--target``, each packing also enters translated along x by s L/S, s = 1..S−1
(S = ceil(target / P) copies, positions shifted, forces and contacts unchanged; the first
``target`` of the P·S items are used).  Line j of a copy lies L/S (≈ 7 diameters at S = 9) or
more from the same line of every other copy of its packing, so a pooled layer then holds the
grains of ``target`` disjoint strips, the goal's pool size, and the whole run (layers and
layer_entropy, per-item work included) is timed at the goal's size: *measured*, not
extrapolated.  The copies are strips of the same packings, not independent packings, so the
error bar at that size is also given as the real ensemble's error scaled by √(P / target), the
honest extrapolation; both are printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import tempfile
import time

import numpy as np

from benchmarks._report import header, table


def ensemble_packings(cache, n, p, count, workers):
    import packing

    scene = packing.Scene(n=n, pressure=p)
    packing.ensemble(scene, range(1, count + 1), cache, workers=workers, progress=False)
    pks = list(packing.iter_packings(cache, converged_only=True))
    return pks[:count]


def translated(sol, frac):
    """(network, forces) of ``sol`` with every disk moved by ``frac`` of the box along x."""
    net = sol.network
    pos = np.asarray(net.positions, dtype=float).copy()
    pos[:, 0] += frac * float(net.box[0])
    return dataclasses.replace(net, positions=pos), sol.forces


def run(items, a):
    import stats

    t0 = time.perf_counter()
    devs = [stats.layers(net, f, axis="x", n=a.layers).max_rel_dev for net, f in items]
    t_layers = time.perf_counter() - t0
    out = {}
    for mode in (("shared", "refit") if a.compare else ("shared",)):
        t0 = time.perf_counter()
        le = stats.layer_entropy(items, n_layers=a.layers, n_groups=a.groups, bulk=None,
                                 workers=a.workers, replicates=mode)
        out[mode] = (le, time.perf_counter() - t0)
    return t_layers, max(devs), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--pressure", type=float, default=1e-4)
    ap.add_argument("--packings", type=int, default=100, help="packings jammed and measured")
    ap.add_argument("--target", type=int, default=100, help="packings of the goal")
    ap.add_argument("--layers", type=int, default=200)
    ap.add_argument("--groups", type=int, default=10)
    ap.add_argument("--workers", type=int, default=1, help="threads of the k-NN queries")
    ap.add_argument("--jam-workers", type=int, default=2, help="processes jamming the ensemble")
    ap.add_argument("--compare", action="store_true",
                    help="also time replicates='refit' (the per-replicate path)")
    ap.add_argument("--cache", default=None)
    a = ap.parse_args(argv)
    import forces

    cache = a.cache or os.path.join(tempfile.gettempdir(),
                                    f"hgrain-bench-layers-n{a.n}-p{a.pressure:g}")
    pks = ensemble_packings(cache, a.n, a.pressure, a.packings, a.jam_workers)
    t0 = time.perf_counter()
    sols = [forces.solve_forces(forces.contact_network(p)) for p in pks]
    t_solve = time.perf_counter() - t0
    P = len(sols)
    S = max(1, math.ceil(a.target / P))
    load = os.getloadavg()
    print(header("benchmarks.layers: layer loads and H per layer",
                 ensemble=f"{P} periodic packings, N = {a.n}, p = {a.pressure:g}, "
                          f"{a.layers} layers, {a.groups} jackknife groups",
                 load=f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on "
                      f"{os.cpu_count()} cores at start"))
    real = run([(s.network, s.forces) for s in sols], a)
    goal = None
    if S > 1:
        items = [translated(s, c / S) for c in range(S) for s in sols][:a.target]
        goal = run(items, a)
    rows = [["force solve (not in goal)", f"{P}", t_solve]]
    for name, res, size in (("real", real, P), ("goal size", goal, min(P * S, a.target))):
        if res is None:
            continue
        t_layers, _dev, out = res
        rows.append([f"layers + W_j check ({name})", f"{size}", t_layers])
        for mode, (le, t) in out.items():
            rows.append([f"layer_entropy {mode} ({name})", f"{size}", t])
            rows.append([f"layers + H, {mode} ({name})", f"{size}", t_layers + t])
    print(table(rows, [("stage", None), ("packings", None), ("seconds", "{:.2f}")]))
    le_real = real[2]["shared"][0]
    err_real = float(np.median(le_real.H_err)) if le_real.H.size else math.nan
    print(f"max |W_j/σL − 1| over all packings: {real[1]:.2e}")
    print(f"real ensemble: pooled Z = 4 grains per layer median {int(np.median(le_real.n_grains))}"
          f", layers included {le_real.layer.size}/{a.layers}; H mean {np.mean(le_real.H):.3f} "
          f"nats, sd over layers {np.std(le_real.H):.3f}; median jackknife error "
          f"{err_real:.3f} at {P} packings -> {err_real * math.sqrt(P / a.target):.3f} at "
          f"{a.target} (extrapolated as 1/√packings)")
    if goal is not None:
        le_g, t_g = goal[2]["shared"]
        err_g = float(np.median(le_g.H_err)) if le_g.H.size else math.nan
        print(f"goal size ({le_g.n_packings} items: {P} packings in up to {S} translated "
              f"copies): pooled grains per layer median "
              f"{int(np.median(le_g.n_grains))}; layers + H measured {goal[0] + t_g:.1f} s "
              f"(goal < 60 s); median jackknife error {err_g:.3f} (copies are strips of the same "
              f"packings, not independent: compare the extrapolation above); fresh 6-D queries "
              f"{le_g.n_fallback}")
    if a.compare:
        for name, res in (("real", real), ("goal size", goal)):
            if res is None:
                continue
            sh, rf = res[2]["shared"][0], res[2]["refit"][0]
            same = (np.array_equal(sh.H, rf.H) and np.array_equal(sh.e_log_rho, rf.e_log_rho)
                    and np.array_equal(sh.e_log_upsilon, rf.e_log_upsilon))
            rel = np.abs(sh.H_err / rf.H_err - 1)
            print(f"{name}: shared vs refit: H identical {same}; H_err relative difference "
                  f"median {np.median(rel):.3f}, max {np.max(rel):.3f} (replicate whitening "
                  f"only); speed-up {res[2]['refit'][1] / res[2]['shared'][1]:.1f}x")


if __name__ == "__main__":
    main()
