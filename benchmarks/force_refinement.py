"""Forces from geometry in double-double: what the refined solve gains over the double one,
and what it costs.

``python -m benchmarks.force_refinement [--sizes 256 1024 4096] [--seeds 1 2 3]
[--start 1e-7] [--to 1e-10] [--data DIR ...] [--fig docs/bench_force_refinement.png]``

Part 1, exactly isostatic packings: for each (N, seed) a periodic packing jammed by FIRE at
``--start`` and taken by ``packing.decompress(..., isostatic=True)`` to ``--to`` and on until
excess 0.  On its double-double centres, the double solve (``forces.solve_forces``) and the
refined one (``forces.refine_forces``): seconds of each, the balance residual of each (the
double one computed in double, the refined one in double-double), the refined solve's error
bound (docs/physics.md Eq. 5.12; (5.13) for a hyperstatic backbone, whose refined forces are
the nearest-law ones), how far the double solve was from it, the smallest force with its own
relative bound, and the bound of the minimum-norm refinement (5.14).

Part 2, ensembles on disk (``--data DIR``, e.g. the packings of ``benchmarks.collapse``): the
same two solves on every packing, summarised per directory: the largest balance residual of
each, how far the double forces were from the refined ones (for hyperstatic packings the
refined forces are the nearest-law solution, physics.md (5.13): this measures the double
solve's error, the error the criticality fits must stay above), and the largest error bound.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure

ISO_COLUMNS = [("N", "{}"), ("seed", "{}"), ("decompress", "{}"), ("excess", "{}"),
               ("p", "{:.2g}"), ("cond", "{:.2g}"), ("t double s", "{:.3f}"),
               ("t refined s", "{:.3f}"), ("steps", "{}"), ("res double", "{:.1e}"),
               ("res dd", "{:.1e}"), ("bound", "{:.1e}"), ("double off", "{:.1e}"),
               ("f_min/<f>", "{:.1e}"), ("bound/f_min", "{:.1e}"), ("bound min_norm", "{:.1e}")]
DATA_COLUMNS = [("data", "{}"), ("N", "{}"), ("packings", "{}"), ("isostatic", "{}"),
                ("converged", "{}"), ("t double s", "{:.3f}"), ("t refined s", "{:.3f}"),
                ("max res double", "{:.1e}"), ("max res dd", "{:.1e}"),
                ("max double off", "{:.1e}"), ("median double off", "{:.1e}"),
                ("max bound", "{:.1e}")]


def _solve_both(net):
    """(double solution, refined, seconds double, seconds refined); the refined seconds
    include its own double solve.  Each is timed on a second call (the first compiles)."""
    import forces

    forces.refine_forces(net)
    t0 = time.perf_counter()
    sol = forces.solve_forces(net)
    t1 = time.perf_counter()
    ref = forces.refine_forces(net)
    return sol, ref, t1 - t0, time.perf_counter() - t1


def _iso_row(n, seed, start, to):
    import forces
    import packing

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", packing.FloorWarning)
        pk = packing.jam(packing.Scene(n=n, pressure=start, seed=seed))
    if not pk.converged:
        return None
    d = packing.decompress(pk, to, isostatic=True)
    q = d.packing
    net = forces.contact_network(q)
    sol, ref, t_d, t_r = _solve_both(net)
    f = ref.backbone_forces
    fbar = float(np.mean(f))
    k = int(np.argmin(f))
    f_min = float(f[k]) / fbar
    mn = forces.refine_forces(net, method="min_norm")
    return [n, seed, d.status.value, q.excess, float(q.pressure), sol.condition, t_d, t_r,
            ref.steps, sol.residual, ref.residual, ref.error_bound, ref.double_error, f_min,
            ref.error_bound / f_min if f_min > 0 else math.nan, mn.error_bound]


def _data_row(path):
    import forces
    import packing

    t_d = t_r = 0.0
    res_d, res_r, off, bound = [], [], [], []
    n_iso = n_conv = 0
    sizes = set()
    for p in packing.iter_packings(path, converged_only=True):
        net = forces.contact_network(p)
        sol, ref, a, b = _solve_both(net)
        t_d += a
        t_r += b
        sizes.add(p.n)
        n_iso += sol.status is forces.ForceStatus.ISOSTATIC
        n_conv += ref.converged
        res_d.append(sol.residual)
        res_r.append(ref.residual)
        off.append(ref.double_error)
        bound.append(ref.error_bound)
    if not off:
        return None
    k = len(off)
    return [path, "/".join(str(s) for s in sorted(sizes)), k, n_iso, n_conv, t_d / k, t_r / k,
            max(res_d), max(res_r), max(off), float(np.median(off)), max(bound)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[256, 1024, 4096])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--start", type=float, default=1e-7)
    ap.add_argument("--to", type=float, default=1e-10)
    ap.add_argument("--data", nargs="*", default=[], metavar="DIR",
                    help="directories of packings (hgrain ensemble) to solve both ways")
    add_figure_option(ap, "force_refinement")
    args = ap.parse_args(argv)
    print(header("hgrain: forces from geometry in double-double",
                 runs=f"isostatic N {args.sizes}, seeds {args.seeds}, from {args.start:g} "
                      f"to {args.to:g}; data {len(args.data)} director"
                      f"{'y' if len(args.data) == 1 else 'ies'}"), flush=True)
    rows = []
    for n in args.sizes:
        for seed in args.seeds:
            row = _iso_row(n, seed, args.start, args.to)
            if row is not None:
                rows.append(row)
                print(f"  N = {n}, seed {seed}: {row[2]}, refined residual {row[10]:.1e}, "
                      f"bound {row[11]:.1e}", flush=True)
    data = [r for r in (_data_row(d) for d in args.data) if r is not None]
    print()
    print(f"decompressed towards exactly isostatic (to p = {args.to:g}), both solves on the "
          f"double-double centres:")
    print(table(rows, ISO_COLUMNS))
    if rows:
        ratio = [r[7] / r[6] for r in rows]
        print(f"refined / double time: {min(ratio):.1f} to {max(ratio):.1f}; digits gained "
              f"(log10 of double off / bound): " + ", ".join(
                  f"{math.log10(r[12] / r[11]):.1f}" for r in rows
                  if r[11] > 0 and math.isfinite(r[11])))
    if data:
        print()
        print("ensembles on disk (converged packings):")
        print(table(data, DATA_COLUMNS))
    figure(args.fig, rows)


def figure(path, rows):
    """Write the balance residual and error of the double and refined solves against N.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    rows : list of list
        Part 1's rows (``ISO_COLUMNS``).
    """
    return write_figure(path, _draw, rows)


def _draw(plt, rows):
    from benchmarks._report import no_data

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(8.4, 3.6))
    if not rows:
        no_data(ax)
        no_data(bx)
        return fig
    n = np.array([r[0] for r in rows], dtype=float)
    jit = n * (1.0 + 0.04 * (np.array([r[1] for r in rows]) % 5 - 2))
    for k, (label, marker) in enumerate([("double: balance residual", "s"),
                                         ("double-double: balance residual", "o"),
                                         ("double-double: error bound (5.12), (5.13)", "^"),
                                         ("double solve's distance to it", "v")]):
        y = np.array([r[[9, 10, 11, 12][k]] for r in rows], dtype=float)
        ax.loglog(jit, y, marker, ms=4, color=f"C{k}", label=label, ls="none")
    bx.loglog(jit, [r[6] for r in rows], "s", ms=4, color="C0", label="double solve")
    bx.loglog(jit, [r[7] for r in rows], "o", ms=4, color="C1", label="refined solve")
    for axis, ylabel, title in ((ax, "relative to <f>", "forces decompressed towards "
                                 "isostatic, residual and error"), (bx, "seconds",
                                                                    "what it costs")):
        axis.set_xlabel("N")
        axis.set_ylabel(ylabel)
        axis.set_xscale("log", base=2)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=6)
        axis.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
