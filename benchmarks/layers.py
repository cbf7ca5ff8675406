"""Benchmark of ``stats.layer_loads`` and ``stats.layer_entropy``: layer loads and H per layer
for an ensemble of periodic packings, with the estimator's error at that size.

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
honest extrapolation; both are printed.  After the tables, the figure (``--fig``, default
``docs/bench_layers.png``) shows the seconds of each stage and the median jackknife error of H
against the packings pooled.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import tempfile
import time

import numpy as np

from benchmarks._report import add_figure_option, guide, header, table, tidy_log, write_figure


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
    devs = [stats.layer_loads(net, f, axis="x", n_layers=a.layers).max_rel_dev for net, f in items]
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
    add_figure_option(ap, "layers")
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
                          f"{a.layers} layers, {min(a.groups, P)} jackknife groups"
                          + (f" (--groups {a.groups} capped at the {P} packings)"
                             if a.groups > P else ""),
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
    points = []
    for name, res in (("real", real), ("goal size", goal)):
        if res is None:
            continue
        t_layers, _dev, out = res
        le = out["shared"][0]
        points.append([name, le.n_packings, t_layers, out["shared"][1],
                       out["refit"][1] if "refit" in out else None,
                       float(np.median(le.H_err)) if le.H.size else math.nan])
    figure(a.fig, points, t_solve, P, n=a.n, pressure=a.pressure, n_layers=a.layers)


def figure(path, points, t_solve, packings, n, pressure, n_layers):
    """Write the layers figure: stage seconds and the H error bar against packings pooled.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    points : list of list
        One row per measured ensemble: name ("real" or "goal size"), items pooled, seconds of
        layers + W_j check, of layer_entropy (shared replicates), of layer_entropy (refit
        replicates, or None), median jackknife error of H (nats).
    t_solve : float
        Seconds of the force solves of the real packings.
    packings : int
        Real (independent) packings.
    n, pressure, n_layers :
        Disks per packing, pressure and layers per packing (titles).
    """
    return write_figure(path, _draw, points, t_solve, packings, n, pressure, n_layers)


def _draw(plt, points, t_solve, packings, n, pressure, n_layers):
    k = np.array([x[1] for x in points], dtype=float)
    t_lay = np.array([x[2] for x in points], dtype=float)
    t_sh = np.array([x[3] for x in points], dtype=float)
    fig, (ax_t, ax_e) = plt.subplots(1, 2, figsize=(10.5, 4.3))
    ax_t.plot(k, t_lay, "o-", label="layers + W_j check")
    ax_t.plot(k, t_sh, "s-", label="layer_entropy (shared neighbour query)")
    ax_t.plot(k, t_lay + t_sh, "^-", label="layers + H (what an analysis pays)")
    refit = [(x[1], x[4]) for x in points if x[4] is not None]
    if refit:
        r = np.array(refit, dtype=float)
        ax_t.plot(r[:, 0], r[:, 1], "x:", label="layer_entropy (replicates refit)")
    ax_t.plot([packings], [t_solve], "D", color="0.4", label="force solves (not in the goal)")
    ax_t.axhline(60.0, color="C3", lw=0.8, ls="--", label="goal: 60 s at 100 packings")
    ax_t.set_xscale("log")
    ax_t.set_yscale("log")
    ax_t.set_xlabel("packings pooled per layer (beyond the real ones: translated copies)")
    ax_t.set_ylabel("wall time (s)")
    ax_t.set_title(f"layers and H, N = {n}, p = {pressure:.0e}, {n_layers} layers")
    ax_t.legend(fontsize=7, loc="lower right")
    tidy_log(ax_t, k)
    err = np.array([x[5] for x in points], dtype=float)
    real = [i for i, x in enumerate(points) if x[0] == "real"]
    other = [i for i, x in enumerate(points) if x[0] != "real"]
    ax_e.plot(k[real], err[real], "o", ms=7, label="measured, independent packings")
    if other:
        ax_e.plot(k[other], err[other], "s", mfc="none", ms=7,
                  label="measured on translated copies (not independent)")
    if real and np.isfinite(err[real[0]]):
        i = real[0]
        guide(ax_e, [k[i], max(k.max(), 100.0)], -0.5, (k[i], err[i]),
              "guide ∝ packings^-1/2 (the honest extrapolation)")
    ax_e.set_xscale("log")
    ax_e.set_yscale("log")
    ax_e.set_xlabel("packings pooled per layer")
    ax_e.set_ylabel("median jackknife error of H per layer (nats)")
    ax_e.set_title(f"error bar of H, N = {n}, p = {pressure:.0e}")
    ax_e.legend(fontsize=7)
    tidy_log(ax_e, list(k) + [max(k.max(), 100.0)])
    for ax in (ax_t, ax_e):
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
