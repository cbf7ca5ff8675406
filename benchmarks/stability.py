"""The Hessian verdict on ensembles of jams: what it changes against the contact count, and what
it costs against N.

``python -m benchmarks.stability [--count 200] [--first-seed 1] [--n 1024] [--pressure 1e-6]
[--walled 50] [--walled-n 256] [--walled-pressure 1e-5] [--cost 1024 4096 16384] [--workers 2]``

1. ``--count`` default periodic jams (seeds 1 …): the verdict of :func:`packing.jam` (the
   Hessian of the protocol's energy and the protocol's count, docs/physics.md §4.2) beside the
   count-only verdict (the contact rule's rattlers, N_iso = 2(N′ − 1) + 1 or 2N′ + 1): how many
   verdicts the Hessian changes, and whether any converged packing has a negative mode.
2. ``--walled`` walled enthalpy jams (two pistons): the same, with the excess under 2N′ + 1 and
   under 2N′ + 2.
3. ``--cost``: seconds of :func:`packing.stability` against N (p = 1e-4), beside the jam's.
"""

from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import packing
from benchmarks._report import add_figure_option, header, table, write_figure
from packing.convergence import WEAK_FRACTION, JamStatus, mean_contact_force
from packing.law import contact_sigma, law_force

#: statuses that reached the verdict (the minimisation met its tolerances)
JUDGED = (JamStatus.CONVERGED, JamStatus.NOT_RIGID, JamStatus.RESIDUAL)


def count_verdict(p, c) -> bool:
    """The verdict before the Hessian: the contact rule's rattlers (``c``, one stress row), and
    the residual against the weakest contact of that backbone."""
    if c.n_backbone == 0 or c.excess < 0:
        return False
    f = law_force(c.overlap, contact_sigma(c.a, c.b, p.radii), p.contact_law)
    fmin = float(np.min(f[c.backbone]))
    return p.residual * mean_contact_force(p) <= WEAK_FRACTION * fmin


def one(task):
    """Jam one scene and read both verdicts (runs in a worker process)."""
    scene = packing.Scene(**task)
    p = packing.jam(scene)
    st = p.stability()
    rule = packing.find_contacts(p.positions, p.radii, tuple(p.box), p.boundary,
                                 gravity=p.gravity)
    return dict(seed=scene.seed, status=p.status.value, judged=p.status in JUDGED,
                new=p.converged, old=p.status in JUDGED and count_verdict(p, rule),
                stability=st.status.value, lowest=st.lowest, n_negative=st.n_negative,
                n_zero=st.n_zero, rattler_modes=st.n_rattler_modes,
                excess_old=rule.excess, excess_new=p.excess, rule=p.contacts.rattler_rule,
                message=p.message, seconds=p.seconds, stab_seconds=st.seconds)


def study(title, tasks, workers):
    """Run the jams and print the comparison of the two verdicts."""
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as ex:
        got = list(ex.map(one, tasks))
    judged = [g for g in got if g["judged"]]
    changed = [g for g in judged if g["new"] != g["old"]]
    conv = [g for g in got if g["new"]]
    lowest = np.array([g["lowest"] for g in conv]) if conv else np.array([math.nan])
    print(f"\n{title}: {len(got)} jams in {time.perf_counter() - t0:.0f} s")
    print(table([[len(got), len(judged), sum(g["old"] for g in judged), len(conv),
                  len(changed), sum(g["n_negative"] > 0 for g in conv),
                  float(np.nanmin(lowest)), float(np.nanmedian(lowest)),
                  sum(g["rattler_modes"] for g in got),
                  float(np.median([g["stab_seconds"] for g in got])),
                  float(np.median([g["seconds"] for g in got]))]],
                [("jams", "{}"), ("judged", "{}"), ("conv (count)", "{}"),
                 ("conv (Hessian)", "{}"), ("changed", "{}"), ("conv w/ neg", "{}"),
                 ("min lowest", "{:.3g}"), ("median lowest", "{:.3g}"),
                 ("rattler modes", "{}"), ("stab s", "{:.3f}"), ("jam s", "{:.1f}")]))
    print("   lowest: the lowest non-trivial, non-rattler eigenvalue in units of <f>/<d>")
    ex_old = np.array([g["excess_old"] for g in got])
    ex_new = np.array([g["excess_new"] for g in got])
    print(f"   excess by the count of before: min {ex_old.min()}, share 0: "
          f"{np.mean(ex_old == 0):.2f}; by the protocol's count: min {ex_new.min()}, share 0: "
          f"{np.mean(ex_new == 0):.2f}")
    for g in changed:
        print(f"   changed: seed {g['seed']}: count {'converged' if g['old'] else 'not'} -> "
              f"{g['status']}: {g['message']}")
    for g in got:
        if not g["judged"]:
            print(f"   not judged: seed {g['seed']}: {g['status']}: {g['message']}")
    return got


def figure(path, lowest, walled_lowest, cost_rows):
    """Write the figure: the lowest non-rattler eigenvalue of each converged jam (periodic and
    walled, units of <f>/<d>) and the seconds of the stability verdict against N.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    lowest, walled_lowest : sequence of float
        The ``lowest`` of each converged jam of studies 1 and 2.
    cost_rows : list of (N, stability seconds, jam seconds)
    """
    return write_figure(path, _draw, lowest, walled_lowest, cost_rows)


def _draw(plt, lowest, walled_lowest, cost_rows):
    from packing.hessian import SOFT

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.5, 3.6))
    for vals, label in ((lowest, "periodic"), (walled_lowest, "walls, two pistons")):
        vals = np.asarray(vals, float)
        vals = vals[vals > 0]
        if vals.size:
            bins = np.logspace(math.log10(min(vals.min(), 10 * SOFT)) - 0.2,
                               math.log10(vals.max()) + 0.2, 30)
            ax1.hist(vals, bins=bins, histtype="step", label=f"{label} ({vals.size})")
    ax1.axvline(SOFT, color="k", ls=":", label="SOFT (rattler modes below)")
    ax1.set_xscale("log")
    ax1.set_xlabel("lowest non-trivial eigenvalue / (<f>/<d>)")
    ax1.set_ylabel("converged jams")
    ax1.legend(fontsize=8)
    if cost_rows:
        n, st, jam = (np.array(col, float) for col in zip(*cost_rows))
        ax2.loglog(n, st, "o-", label="stability verdict")
        ax2.loglog(n, jam, "s--", label="jam")
        ax2.legend(fontsize=8)
    ax2.set_xlabel("N")
    ax2.set_ylabel("seconds")
    fig.tight_layout()
    return fig


def cost(sizes, pressure):
    """Seconds of the stability analysis against N, beside the jam's."""
    rows = []
    for n in sizes:
        p = packing.jam(packing.Scene(n=n, pressure=pressure, seed=1), threads=2)
        t = time.perf_counter()
        st = packing.stability(p)
        rows.append([n, p.status.value, st.status.value, st.lowest,
                     time.perf_counter() - t, p.seconds])
        print(f"  N={n} done", flush=True)
    print(f"\n3. Cost of the stability verdict, p_t = {pressure:g}, seed 1")
    print(table(rows, [("N", "{}"), ("jam", "{}"), ("Hessian", "{}"), ("lowest", "{:.3g}"),
                       ("stability s", "{:.2f}"), ("jam s", "{:.1f}")]))
    return [(r[0], r[4], r[5]) for r in rows]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--first-seed", type=int, default=1, help="seeds first-seed ... (study 1)")
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--pressure", type=float, default=1e-6)
    ap.add_argument("--walled", type=int, default=50)
    ap.add_argument("--walled-n", type=int, default=256)
    ap.add_argument("--walled-pressure", type=float, default=1e-5)
    ap.add_argument("--cost", type=int, nargs="*", default=[1024, 4096, 16384])
    ap.add_argument("--cost-pressure", type=float, default=1e-4)
    ap.add_argument("--workers", type=int, default=2)
    add_figure_option(ap, "stability")
    args = ap.parse_args(argv)
    print(header("hgrain stability verdict", n=args.n, count=args.count, walled=args.walled))
    got, walled, cost_rows = [], [], []
    if args.count:
        first = args.first_seed
        got = study(f"1. N = {args.n}, periodic, p_t = {args.pressure:g}, seeds "
                    f"{first}-{first + args.count - 1}",
                    [dict(n=args.n, pressure=args.pressure, seed=s)
                     for s in range(first, first + args.count)], args.workers)
    if args.walled:
        walled = study(f"2. N = {args.walled_n}, walls (two pistons), p_t = "
                       f"{args.walled_pressure:g}, seeds 1-{args.walled}",
                       [dict(n=args.walled_n, pressure=args.walled_pressure, seed=s,
                             boundary="walls") for s in range(1, args.walled + 1)],
                       args.workers)
    if args.cost:
        cost_rows = cost(args.cost, args.cost_pressure)
    figure(args.fig, [g["lowest"] for g in got if g["new"]],
           [g["lowest"] for g in walled if g["new"]], cost_rows)


if __name__ == "__main__":
    main()
