"""What refinement in double-double costs: time and steps against N and pressure, and the
residual bought.

``python -m benchmarks.refinement [--sizes 256 1024 4096] [--pressures 1e-7 1e-9]
[--seeds 1 2 3] [--boundary periodic] [--fig docs/bench_refinement.png]``

For each (N, p, seed): a packing jammed by FIRE (``packing.jam``, the default law and the
enthalpy protocol; periodic, or between walls with two pistons), its verdict, then
:func:`packing.refine` to 1e-30 (its floor, about 4 ε_dd L/⟨f⟩, docs/physics.md (3.11), stops
it first) at the box or walls FIRE left: the residual max|F|/⟨f⟩ before (in double-double,
from FIRE's positions) and after, the Newton steps, the seconds of the jam and of the
refinement, and the largest position change relative to the small radius.  Then the same with
the box or the pistons moved to p (``refine(pressure=p)``): the stress error
max |σ_aa/p − 1| held and moved (held: the virial pressure, or each wall's load per length),
and that refinement's residual, steps and seconds.
Figure: the residual after each step at the held box, one line per (N, p).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure


def _run(n, p, seed, boundary):
    import packing

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", packing.FloorWarning)
        pk = packing.jam(packing.Scene(n=n, pressure=p, seed=seed, boundary=boundary))
    t_jam = time.perf_counter() - t0
    r = packing.refine(pk, target=1e-30, max_iter=12)
    moved = np.max(np.abs(np.asarray(r.positions) - np.asarray(pk.positions)
                          + np.asarray(r.positions_lo))) / float(np.min(pk.radii))
    held = (abs(r.pressure / p - 1.0) if r.wall_loads is None
            else float(np.max(np.abs(np.asarray(r.wall_loads) / p - 1.0))))
    free = packing.refine(pk, target=1e-30, max_iter=12, pressure=p)
    return [n, p, seed, pk.status.value, t_jam, r.residual_start, r.residual, r.iterations,
            r.seconds, moved, r.status.value, held, free.stress_error, free.residual,
            free.iterations, free.seconds, free.status.value], np.asarray(r.history)


COLUMNS = [("N", "{}"), ("p", "{:g}"), ("seed", "{}"), ("jam verdict", "{}"),
           ("jam s", "{:.1f}"), ("max|F|/<f> FIRE", "{:.2g}"), ("refined", "{:.2g}"),
           ("steps", "{}"), ("refine s", "{:.2f}"), ("max move / r_min", "{:.1e}"),
           ("refine status", "{}"), ("stress err held", "{:.1e}"),
           ("stress err moved", "{:.1e}"), ("moved: refined", "{:.2g}"), ("steps", "{}"),
           ("s", "{:.2f}"), ("status", "{}")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 1024, 4096])
    ap.add_argument("--pressures", type=float, nargs="+", default=[1e-7, 1e-9])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--boundary", choices=("periodic", "walls"), default="periodic")
    add_figure_option(ap, "refinement")
    args = ap.parse_args(argv)
    print(header("hgrain: refinement in double-double",
                 runs=f"N {args.sizes}, p {args.pressures}, seeds {args.seeds}, "
                      f"{args.boundary}"), flush=True)
    rows, curves = [], []
    for n in args.sizes:
        for p in args.pressures:
            for seed in args.seeds:
                row, hist = _run(n, p, seed, args.boundary)
                rows.append(row)
                curves.append((n, p, seed, hist))
                print(f"  N = {n}, p = {p:g}, seed {seed}: {row[3]}, {row[5]:.2g} -> "
                      f"{row[6]:.2g} in {row[7]} steps, {row[8]:.2f} s", flush=True)
    print()
    print(table(rows, COLUMNS))
    figure(args.fig, curves)


def figure(path, curves):
    """Write the residual after each refinement step.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    curves : list of (int, float, int, ndarray)
        ``(N, p, seed, residual before each step and after the last)``.
    """
    return write_figure(path, _draw, curves)


def _draw(plt, curves):
    fig, ax = plt.subplots(figsize=(5.4, 3.8))
    colours = {}
    for n, p, _, hist in curves:
        first = (n, p) not in colours
        colours.setdefault((n, p), f"C{len(colours)}")
        ax.semilogy(np.arange(len(hist)), hist, "o-", ms=3, color=colours[(n, p)],
                    label=f"N = {n}, p = {p:g}" if first else None)
    ax.axhline(2.2e-16, color="k", lw=0.8, ls=":", label="double precision epsilon")
    ax.set_xlabel("Newton step in double-double")
    ax.set_ylabel("max|F| / <f>")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("refinement at the fixed contact network", fontsize=9)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
