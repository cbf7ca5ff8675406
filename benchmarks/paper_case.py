"""The paper's own case: disks grown in a rigid walled box without gravity, theory against Z = 4.

``python -m benchmarks.paper_case [--n 17000] [--ratio 1.5] [--pressure 1e-5] [--out FILE]
[--fig docs/bench_paper_case.png]``

P. T. Metzger's comparison (paper Sec. V, Fig. z4compare): about 17,000 frictionless disks of
size ratio 1.5 grown in a rigid box with walls (no gravity) until jammed; the grains within 4
diameters of a wall are left out, and the Z = 4 grains' contact forces (in units of their mean)
are compared with the recursion's P(f), on a semilog plot.  This script makes that packing
(``protocol="grow"``, ``boundary="walls"``), solves its forces from geometry, and compares it
with the isotropic recursion (sampled weighting, θ_min = π/3 as in the paper) and with the
recursion on the packing's own Z = 4 fabric (matched weighting), printing the KS and L1
distances with the data's noise floor (:func:`entropy.compare_pf`; docs/physics.md §11).

It takes minutes: the 17,000-disk grow alone was about 3 minutes on one idle core; ``--out``
keeps the packing and ``--packing FILE`` compares a kept one again without jamming.  ``--n``
smaller (e.g. 2000) checks the pipeline in seconds.  One packing gives no error bars for the H
tests (they need five or more), so they are not run here.  The comparison's error bars and noise
floors come from 8 strips of the packing along x, wide against the force correlation length and
so nearly independent (:func:`entropy.compare_pf`, ``strips``; docs/physics.md §11).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure


def main(argv=None):
    import entropy
    import forces
    import packing
    import stats

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=17_000, help="disks (paper: about 17,000)")
    ap.add_argument("--ratio", type=float, default=1.5, help="diameter ratio (paper: 1.5)")
    ap.add_argument("--pressure", type=float, default=1e-5, help="target pressure")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--samples", type=int, default=2_000_000,
                    help="recursion samples per iteration")
    ap.add_argument("--out", default=None, help="also save the packing here (.npz)")
    ap.add_argument("--packing", default=None,
                    help="compare this saved packing (.npz) instead of jamming a new one")
    add_figure_option(ap, "paper_case")
    args = ap.parse_args(argv)
    if args.n < 100:
        ap.error(f"--n must be >= 100, got {args.n}")
    t_start = t0 = time.perf_counter()
    if args.packing:
        pk = packing.Packing.load(args.packing)
        print(header("hgrain: the paper's walled case, theory against Z = 4 grains",
                     packing=f"{args.packing}: N = {pk.n}, {pk.boundary}, {pk.message}"))
        if pk.boundary != "walls":
            ap.error(f"--packing must have walls, got boundary {pk.boundary!r}")
    else:
        scene = packing.Scene(n=args.n, ratio=args.ratio, boundary="walls", protocol="grow",
                              pressure=args.pressure, seed=args.seed)
        print(header("hgrain: the paper's walled case, theory against Z = 4 grains",
                     scene=f"N = {args.n}, ratio {args.ratio}, walls, grow, "
                           f"p = {args.pressure:g}"))
        pk = packing.jam(scene, progress=True)
        print(f"  jam: {pk.message}, {pk.steps} steps, {time.perf_counter() - t0:.0f} s",
              flush=True)
    print(f"  phi = {pk.phi:.4f}, pressure = {pk.pressure:.3g}, "
          f"backbone z = {pk.z_backbone:.3f}, rattlers = {pk.n_rattlers}", flush=True)
    if args.out:
        pk.save(args.out)
    net = forces.contact_network(pk)
    sol = forces.solve_forces(net)
    ng = stats.network_grains(net, sol, bulk=4.0)
    print(f"  Z = 4 grains more than 4 diameters from the walls: {ng.n}", flush=True)
    runs = [("isotropic, sampled", {})]
    if ng.n >= 20:
        runs.append(("own fabric, matched",
                     {"fabric": ng.states.theta, "fabric_weight": "matched"}))
    rows, curves = [], []
    for label, kw in runs:
        t0 = time.perf_counter()
        res = entropy.solve_recursion(samples=args.samples, seed=args.seed, **kw)
        cmp = entropy.compare_pf(res, [sol], bulk=4.0)
        rows.append([label, res.converged, cmp.ks, cmp.ks_err, cmp.ks_floor, cmp.l1,
                     cmp.l1_floor, cmp.tail_packing, cmp.tail_theory, cmp.tail_floor,
                     time.perf_counter() - t0])
        curves.append((label, res.f, res.p))
    print(table(rows, [("theory", "{}"), ("converged", "{}"), ("KS", "{:.3f}"),
                       ("KS err", "{:.3f}"), ("KS floor", "{:.3f}"), ("L1", "{:.3f}"),
                       ("L1 floor", "{:.3f}"), (f"tail>{cmp.tail:g} data", "{:.4f}"),
                       ("tail theory", "{:.4f}"), ("tail floor", "{:.4f}"),
                       ("seconds", "{:.0f}")]))
    print(f"  {cmp.n_forces} forces on {cmp.n_grains} Z = 4 grains; "
          f"total {time.perf_counter() - t_start:.0f} s", flush=True)
    figure(args.fig, curves, cmp.edges, cmp.p_packing, cmp.n_forces, cmp.p_packing_err)


def figure(path, curves, edges, p_packing, n_forces, p_packing_err=None):
    """Write the semilog P(f) of the Z = 4 grains with the theory curves over it.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    curves : list of (str, array_like, array_like)
        ``(label, f, p)`` of each recursion solution: bin centres (units of ⟨f⟩) and density.
    edges : array_like, shape (m + 1,)
        Bin edges of the packing histogram (units of ⟨f⟩).
    p_packing : array_like, shape (m,)
        Histogram density of the Z = 4 forces.
    n_forces : int
        Forces in the histogram (for the legend).
    p_packing_err : array_like, shape (m,), optional
        Its Poisson error, drawn as error bars.
    """
    return write_figure(path, _draw, curves, edges, p_packing, n_forces, p_packing_err)


def _draw(plt, curves, edges, p_packing, n_forces, p_packing_err=None):
    edges, p_packing = np.asarray(edges, float), np.asarray(p_packing, float)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    centres = 0.5 * (edges[1:] + edges[:-1])
    ok = p_packing > 0
    err = None if p_packing_err is None else np.asarray(p_packing_err, float)[ok]
    ax.errorbar(centres[ok], p_packing[ok], yerr=err, fmt="o", ms=3, color="k", elinewidth=0.6,
                label=f"Z = 4 grains ({n_forces} forces, bulk)")
    ax.set_yscale("log")
    for label, f, p in curves:
        p = np.asarray(p, float)
        ax.semilogy(f, np.where(p > 0, p, math.nan), label=f"recursion, {label}")
    ax.set_xlabel("f / <f>")
    ax.set_ylabel("P(f)")
    ax.set_xlim(0, 5)
    lo = float(p_packing[ok].min()) if ok.any() else 1e-4
    ax.set_ylim(max(lo / 10.0, 1e-6), 3.0)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
