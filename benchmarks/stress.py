"""Walled packings under a chosen stress: the targets met per piston, rigidity, and the fabric's
response to the stress ratio.

``python -m benchmarks.stress [--count 20] [--n 1024] [--pressure 1e-4]
[--ratios 1 1.1 1.2 1.3 1.5] [--workers 2] [--fig docs/bench_stress.png]``

For each ratio r = σ_yy/σ_xx, ``--count`` walled packings (``Scene(boundary="walls",
stress_ratio=r)``, the enthalpy protocol with two pistons, mean normal stress ``--pressure``,
seeds 1 …) jammed into a temporary folder, and per packing:

1. the verdict (converged: balanced, pressures on target, rigid by the Hessian of its two-piston
   forces, and not flowed: the container's aspect changed by less than
   :data:`packing.convergence.FLOW_FACTOR`), the largest relative deviation of a wall's load
   per length from its piston's target, the final aspect L_x/L_y (the scene's is 1), and the
   backbone's excess over the isostatic count of the protocol (2N′ + 2);
2. the fabric of the backbone contacts more than 4 small diameters from every wall:
   ⟨cos 2θ⟩ = F_xx − F_yy of the fabric tensor (> 0: more contacts along x), the same weighted
   by the contact forces solved from the geometry (⟨f cos 2θ⟩/⟨f⟩, which the virial ties to the
   stress: (σ_xx − σ_yy)/(σ_xx + σ_yy) for equal branch lengths), and ⟨cos 4θ⟩;
3. the load ratio ⟨w_y⟩/⟨w_x⟩ of the bulk Z = 4 grains (w_a = ½ Σ f |n_a|, the loads the
   recursion's ρ(g) is written in).

Means over the converged packings with their standard errors (a flowed packing has no bulk to
measure); the time is per packing, jam included.
Figure: ⟨cos 2θ⟩ (contacts and force-weighted) against r, with the stress's own
(r − 1)/(r + 1) for reference.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure

BULK = 4.0          # small diameters from every wall, as the paper's bulk


def _measure(path):
    """Per packing: (converged, max load deviation, aspect, excess, cos2, cos2 force-weighted,
    cos4, load ratio, phi); the fabric entries nan where the packing flowed."""
    import forces
    import packing
    import stats

    p = packing.Packing.load(path)
    sx, sy = p.scene.stress
    target = np.array([sx, sx, sy, sy])
    dev = float(np.max(np.abs(p.wall_loads / target - 1.0)))
    head = (bool(p.converged), dev, float(p.box.Lx / p.box.Ly), int(p.excess))
    if not p.converged:
        return head + (math.nan,) * 4 + (float(p.phi),)
    net = forces.contact_network(p)
    sol = forces.solve_forces(net)
    fab = stats.network_fabric(net, bulk=BULK)
    fabw = stats.network_fabric(net, bulk=BULK, forces=sol.forces)
    theta = stats.contact_angles(net, bulk=BULK)
    ng = stats.network_grains(net, sol, z=4, bulk=BULK)
    th, f = ng.states.theta, ng.states.forces
    wx = 0.5 * np.sum(f * np.abs(np.cos(th)), axis=1)
    wy = 0.5 * np.sum(f * np.abs(np.sin(th)), axis=1)
    return head + (float(fab.tensor[0, 0] - fab.tensor[1, 1]),
                   float(fabw.tensor[0, 0] - fabw.tensor[1, 1]),
                   float(np.mean(np.cos(4.0 * theta))), float(wy.sum() / wx.sum()),
                   float(p.phi))


def _mean_se(x):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not x.size:
        return math.nan, math.nan
    return float(x.mean()), (float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan)


def main(argv=None):
    import packing

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=20, help="packings per ratio (default 20)")
    ap.add_argument("--n", type=int, default=1024, help="disks per packing (default 1024)")
    ap.add_argument("--pressure", type=float, default=1e-4,
                    help="mean normal stress (default 1e-4)")
    ap.add_argument("--ratios", type=float, nargs="+", default=[1.0, 1.1, 1.2, 1.3, 1.5],
                    help="stress ratios sigma_yy / sigma_xx (default 1 1.1 1.2 1.3 1.5)")
    ap.add_argument("--workers", type=int, default=None, help="jam processes (default: all)")
    add_figure_option(ap, "stress")
    args = ap.parse_args(argv)
    if args.count < 2:
        ap.error(f"--count must be >= 2 (the errors are over packings), got {args.count}")
    print(header("hgrain: walled packings under a chosen stress",
                 ensemble=f"{args.count} x N = {args.n} per ratio, walls, p = "
                          f"{args.pressure:g}, seeds 1-{args.count}"), flush=True)
    rows, fig_rows = [], []
    for r in args.ratios:
        scene = packing.Scene(n=args.n, boundary="walls", pressure=args.pressure,
                              stress_ratio=r)
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            ens = packing.ensemble(scene, range(1, args.count + 1), tmp, workers=args.workers,
                                   progress=False)
            seconds = (time.perf_counter() - t0) / args.count
            paths = list(ens.files()) + [f.file for f in ens.failed if f.file]
            got = [_measure(f) for f in paths]
            errors = [f for f in ens.failed if not f.file]
        cols = list(zip(*got))
        n_ok = int(sum(cols[0]))
        stats_ = [_mean_se(c) for c in cols[4:]]
        aspect = np.asarray(cols[2])
        rows.append([r, (r - 1) / (r + 1), f"{n_ok}/{args.count}", max(cols[1]),
                     float(aspect.min()), float(aspect.max()), _mean_se(cols[3])[0],
                     *[v for ms in stats_ for v in ms], seconds])
        fig_rows.append((r, stats_[0], stats_[1]))
        reasons = sorted({f.reason.split(":")[0] for f in ens.failed})
        print(f"  r = {r:g}: {n_ok}/{args.count} converged ({seconds:.1f} s per packing)"
              + (f"; failed: {', '.join(reasons)}" if reasons else "")
              + (f"; {len(errors)} raised" if errors else ""), flush=True)
    print()
    print(table(rows, COLUMNS))
    figure(args.fig, fig_rows, n=args.n, count=args.count, pressure=args.pressure)


COLUMNS = [("r", "{:g}"), ("(r-1)/(r+1)", "{:.3f}"), ("converged", "{}"),
           ("max load dev", "{:.1e}"), ("aspect min", "{:.3g}"), ("max", "{:.3g}"),
           ("excess", "{:.1f}"),
           ("<cos 2t>", "{:+.4f}"), ("+-", "{:.4f}"), ("<f cos 2t>/<f>", "{:+.4f}"),
           ("+-", "{:.4f}"), ("<cos 4t>", "{:+.4f}"), ("+-", "{:.4f}"),
           ("<w_y>/<w_x>", "{:.4f}"), ("+-", "{:.4f}"), ("phi", "{:.5f}"), ("+-", "{:.5f}"),
           ("s/packing", "{:.1f}")]


def figure(path, fig_rows, *, n, count, pressure):
    """Write ⟨cos 2θ⟩ of the contacts and force-weighted against the stress ratio.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    fig_rows : list of (float, (float, float), (float, float))
        ``(r, (mean, error) of <cos 2 theta>, (mean, error) of <f cos 2 theta>/<f>)``.
    n, count : int
        Disks per packing and packings per ratio (for the title).
    pressure : float
        The mean normal stress (for the title).
    """
    return write_figure(path, _draw, fig_rows, n, count, pressure)


def _draw(plt, fig_rows, n, count, pressure):
    fig, ax = plt.subplots(figsize=(5.2, 3.6))
    r = np.array([x[0] for x in fig_rows])
    for k, label in ((1, "contacts"), (2, "force-weighted")):
        m = np.array([x[k][0] for x in fig_rows])
        e = np.array([x[k][1] for x in fig_rows])
        ax.errorbar(r, -m, yerr=e, fmt="o-", ms=4, capsize=2, label=f"{label}: -<cos 2 theta>")
    ax.plot(r, (r - 1) / (r + 1), "k--", lw=1, label="(r - 1)/(r + 1) of the stress")
    ax.set_xlabel("stress ratio r = sigma_yy / sigma_xx")
    ax.set_ylabel("fabric anisotropy")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{count} walled packings per ratio, N = {n}, p = {pressure:g}", fontsize=9)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
