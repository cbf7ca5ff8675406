"""The double-precision floor: the lowest pressure that gives rigid, converged packings.

``python -m benchmarks.floor [--n 256 1024 4096] [--seeds 3] [--precision double]
[--boundary periodic]
[--fig docs/bench_floor.png]``

Positions carry rounding errors ~ε·L, so max|F|/⟨f⟩ cannot go below ~4ε·L/⟨f⟩ ∝ L/p_t
(docs/physics.md §3).  ``jam`` calls a packing converged only when its residual is well below the
weakest backbone contact force and its backbone is rigid (:mod:`packing.convergence`); below
some pressure that no longer happens.  For each N this jams periodic 50:50 bidisperse packings
(``jam`` defaults) over seeds at pressures a decade apart, from a decade above the predicted
limit (:func:`packing.convergence.lowest_pressure`) down to a decade below it, and reports per
pressure how many converged, why the others did not, the residual, the excess and the FIRE
steps.  A seed stops at its first failing pressure (lower ones would fail too and cost the most).
The summary gives, per N, the lowest pressure at which every seed converged: the measured limit.
The figure shows the median residual and the converged fraction against p_t.

With ``--precision double-double`` the scenes are ``Scene(precision="double-double")``: FIRE
jams at :func:`packing.convergence.dd_start_pressure` and :func:`packing.decompress` takes the
packing to p_t in double-double.  The pressures then run from the decade of the double limit
down to a decade below the double-double one, :func:`packing.convergence.dd_lowest_pressure`
(the box's rounding, the same for every N), and the default figure is
``docs/bench_floor_dd.png``.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from collections import Counter

import numpy as np

import packing
from benchmarks._report import add_figure_option, header, table, write_figure
from packing.convergence import (dd_lowest_pressure, lowest_pressure, predicted_floor,
                                 residual_bound)

#: the pressure tolerance of ``jam``'s default, which sets the double-double limit
PTOL = 1e-4


def decades(scene, above=1, below=1):
    """Pressures 10^k from ``above`` decades over the predicted limit down to ``below`` under."""
    k = math.floor(math.log10(lowest_pressure(scene)))
    return [10.0 ** j for j in range(k + above, k - below - 1, -1)]


def dd_decades(scene, below=1):
    """Pressures 10^k from the decade of the double limit down to ``below`` decades under the
    double-double one."""
    top = math.floor(math.log10(lowest_pressure(scene)))
    bottom = math.floor(math.log10(dd_lowest_pressure(PTOL))) - below
    return [10.0 ** j for j in range(top, bottom - 1, -1)]


def _tier(caught):
    """What ``jam`` warned before the work: "below" (expect failure), "near" (some seeds fail)
    or "-" (nothing)."""
    text = " ".join(str(w.message) for w in caught
                    if issubclass(w.category, packing.FloorWarning))
    if "is below the lowest pressure" in text:
        return "below"
    return "near" if "within a decade" in text else "-"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[256, 1024, 4096])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--above", type=int, default=1,
                    help="start this many decades above the predicted limit (default 1)")
    ap.add_argument("--precision", default="double", choices=["double", "double-double"])
    ap.add_argument("--boundary", default="periodic", choices=["periodic", "walls"])
    add_figure_option(ap, "floor")
    args = ap.parse_args(argv)
    dd = args.precision == "double-double"
    if dd and args.fig == "docs/bench_floor.png":
        args.fig = "docs/bench_floor_dd.png"
    print(header(f"hgrain {args.precision}-precision floor: lowest pressure with rigid, "
                 f"converged packings", n=" ".join(map(str, args.n)), seeds=args.seeds))
    packing.jam(packing.Scene(n=16, seed=0))  # compile outside the timings
    t0 = time.perf_counter()
    rows, summary = [], []
    for n in args.n:
        base = packing.Scene(n=n, seed=1, precision=args.precision, boundary=args.boundary)
        ps = (dd_decades(base.replace(pressure=1e-6)) if dd
              else decades(base.replace(pressure=1e-6), above=args.above))
        alive = set(range(1, args.seeds + 1))
        lowest = None
        for pt in ps:
            got = []
            for s in sorted(alive):
                with warnings.catch_warnings(record=True) as w:
                    warnings.simplefilter("always", packing.FloorWarning)
                    p = packing.jam(base.replace(pressure=pt, seed=s))
                got.append((s, p, _tier(w)))
            if not got:
                break
            ok = [p for _, p, _ in got if p.converged]
            why = Counter(p.status.value for _, p, _ in got if not p.converged)
            res = np.array([p.residual for _, p, _ in got])
            ex = [p.excess for _, p, _ in got]
            rows.append([n, pt, len(ok), len(got), ", ".join(f"{k} {c}" for k, c in
                                                             sorted(why.items())) or "-",
                         float(np.median(res)), float(res.max()), min(ex), max(ex),
                         float(np.mean([p.steps for _, p, _ in got])),
                         float(np.mean([p.seconds for _, p, _ in got])),
                         max((wn for *_, wn in got), key=len),
                         predicted_floor(base.replace(pressure=pt)), residual_bound(n)])
            print(f"  N={n} p={pt:.0e}: {len(ok)}/{len(got)} converged "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
            if len(ok) == len(got) == args.seeds:
                lowest = pt
            alive = {s for s, p, _ in got if p.converged}
            if not alive:
                break
        predicted = (dd_lowest_pressure(PTOL) if dd
                     else lowest_pressure(base.replace(pressure=1e-6)))
        summary.append([n, predicted, lowest,
                        next((r[9] for r in rows if r[0] == n and r[1] == lowest), None)])
    print(f"\n1. {args.boundary} 50:50 bidisperse 1.4, jam defaults, precision {args.precision}, "
          f"seeds 1..{args.seeds}; a seed stops at its first failing pressure")
    print(table(rows, [("N", "{}"), ("p_t", "{:.0e}"), ("conv", "{}"), ("of", "{}"),
                       ("not converged", "{}"), ("med res", "{:.1e}"), ("max res", "{:.1e}"),
                       ("ex min", "{}"), ("ex max", "{}"), ("steps", "{:.0f}"),
                       ("s/packing", "{:.1f}"), ("warning", "{}"), ("floor pred", "{:.1e}"),
                       ("bound", "{:.0e}")]))
    print("\n2. lowest pressure with every seed rigid and converged (measured), against the "
          "prediction made before the work")
    print(table(summary, [("N", "{}"), ("predicted", "{:.1e}"), ("measured", "{:.0e}"),
                          ("steps there", "{:.0f}")]))
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    figure(args.fig, rows, seeds=args.seeds)


# columns of a row of table 1
_N, _PT, _CONV, _OF, _MED, _STEPS, _BOUND = 0, 1, 2, 3, 5, 9, 13


def figure(path, rows, seeds):
    """Write the floor figure from the rows of table 1.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    rows : list of list
        Table 1 rows: N, p_t, converged, of, reasons, median and max residual, excess min and
        max, mean steps, seconds per packing, the warning jam gave ("below", "near", "-"),
        predicted floor, residual bound.
    seeds : int
        Seeds per pressure (for the title).
    """
    return write_figure(path, _draw, rows, seeds)


def _draw(plt, rows, seeds):
    fig, (ax_r, ax_c, ax_s) = plt.subplots(1, 3, figsize=(13.5, 4.2))
    for k, n in enumerate(sorted({r[_N] for r in rows})):
        sel = [r for r in rows if r[_N] == n]
        p = np.array([r[_PT] for r in sel])
        color = f"C{k}"
        ax_r.loglog(p, [r[_MED] for r in sel], "o-", color=color, label=f"N = {n}")
        ax_r.axhline(sel[0][_BOUND], color=color, ls=":", lw=1)
        ax_c.semilogx(p, [r[_CONV] / r[_OF] for r in sel], "s-", color=color, label=f"N = {n}")
        ax_s.loglog(p, [r[_STEPS] for r in sel], "d-", color=color, label=f"N = {n}")
    ax_r.set_ylabel("median residual max|F| / <f>")
    ax_r.set_title("residual (dotted: 0.1 x typical f_min/<f>)")
    ax_c.set_ylabel("fraction rigid and converged")
    ax_c.set_ylim(-0.05, 1.05)
    ax_c.set_title(f"converged packings ({seeds} seeds; a seed stops at its first failure)")
    ax_s.set_ylabel("FIRE steps per packing (mean)")
    ax_s.set_title("cost")
    for ax in (ax_r, ax_c, ax_s):
        ax.set_xlabel("target pressure p_t (reduced units, ε = d = 1)")
        ax.grid(alpha=0.3, which="both")
        ax.invert_xaxis()
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
