"""``hgrain stats FILES...``: P(f), z, fabric and gap statistics of packings (streamed)."""

from __future__ import annotations

import math
import time

import numpy as np

from hgrain.commands._common import emit_json, log, save_figure


def register(subparsers):
    p = subparsers.add_parser(
        "stats", help="force distribution, z, fabric and contact gaps of packings",
        description="Solve the contact forces of packing files (or folders of .npz) one at a "
                    "time and pool: P(f) of all backbone contacts and of the Z = 4 grains, the "
                    "distribution of z, the fabric tensor, the gap statistics of the Z = 4 "
                    "grains against their steric bound, and the force-angle correlation.")
    p.add_argument("files", metavar="FILE", nargs="+", help="packing files or folders")
    p.add_argument("--bulk", type=float, default=4.0,
                   help="drop grains within this many small diameters of a wall (default 4)")
    p.add_argument("--bins", type=int, default=40, help="bins of P(f) (default 40)")
    p.add_argument("--fmax", type=float, default=6.0, help="upper end of P(f) in <f> (default 6)")
    p.add_argument("--all", action="store_true",
                   help="also use packings that did not converge (left out by default)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="FILE", help="draw P(f), rose, gaps and correlation here")
    p.set_defaults(func=run)


def run(args) -> int:
    import forces
    import stats
    from packing import iter_packings
    from packing.validation import InputError

    if args.bins < 1:
        raise InputError(f"--bins must be >= 1, got {args.bins}")
    if not args.fmax > 0:
        raise InputError(f"--fmax must be > 0, got {args.fmax}")
    t0 = time.perf_counter()
    edges = np.linspace(0.0, args.fmax, args.bins + 1)
    pooled = {"backbone": [], "z4": []}      # f / <f> of each packing's population
    zc = np.zeros(1, np.int64)
    angles = []
    gap_edges = np.linspace(0.0, math.pi, 91)
    gap_counts = np.zeros(90, np.int64)
    n_gaps = n_viol = 0
    min_margin = math.inf
    min_bound = math.inf
    corr_acc = None
    n_pk = 0
    for pk in iter_packings(args.files, converged_only=not args.all):
        net = forces.contact_network(pk)
        sol = forces.solve_forces(net)
        mean_f = float(sol.backbone_forces.mean())
        bulk = None if net.periodic else args.bulk
        for name, pop in (("backbone", "bulk" if bulk else "backbone"),
                          ("z4", "z4_bulk" if bulk else "z4")):
            cp = stats.contact_populations(net, sol, population=pop, bulk=args.bulk)
            pooled[name].append(cp.forces / mean_f)
        zd = stats.z_distribution(net, bulk=bulk)
        if zd.counts.size > zc.size:
            zc = np.pad(zc, (0, zd.counts.size - zc.size))
        zc[:zd.counts.size] += zd.counts
        angles.append(stats.contact_angles(net, bulk=bulk))
        p4 = stats.p4theta(net, bulk=bulk)
        gap_counts += np.histogram(p4.gaps.ravel(), bins=gap_edges)[0]
        n_gaps += p4.gaps.size
        n_viol += int(p4.violation.sum())
        if p4.n:
            min_margin = min(min_margin, p4.min_margin)
            min_bound = min(min_bound, float(p4.bound.min()))
        if corr_acc is None:
            corr_acc = stats.CorrelationAccumulator(np.linspace(0.0, math.pi, 13),
                                                  bulk=args.bulk)
        corr_acc.add(net, sol.forces / mean_f)
        n_pk += 1
        log(f"[{n_pk}] {getattr(pk, 'message', '')[:40]} N={net.n}")
    if n_pk == 0:
        raise InputError("no converged packing among the files")
    corr = corr_acc.result()
    out = dict(files=args.files, n_packings=n_pk, bulk=args.bulk, edges=edges)
    n_all = {}
    for name, parts in pooled.items():
        x = np.concatenate(parts)
        n_all[name] = x.size
        if x.size:
            pf = stats.force_distribution(x, normalize="none", bins=edges)
            out[f"pf_{name}"] = dict(n=pf.n, density=pf.density, counts=pf.counts, mean=pf.mean,
                                     ratio=pf.ratio)
        else:  # no such grain in any packing
            out[f"pf_{name}"] = dict(n=0, density=np.zeros(args.bins),
                                     counts=np.zeros(args.bins, np.int64), mean=math.nan,
                                     ratio=None)
    out["z"] = dict(values=list(range(zc.size)), counts=zc, fraction=zc / max(zc.sum(), 1),
                    mean=float(np.dot(np.arange(zc.size), zc) / max(zc.sum(), 1)))
    th = np.concatenate(angles)
    fab = stats.fabric_tensor(th)
    out["fabric"] = dict(tensor=fab.tensor, eigenvalues=fab.eigenvalues,
                         anisotropy=fab.anisotropy, n=fab.n,
                         angle_counts=stats.angle_histogram(th, bins=36).counts)
    out["gaps"] = dict(edges=gap_edges, counts=gap_counts, n=n_gaps,
                       violation_fraction=n_viol / max(n_gaps, 1), min_margin=min_margin,
                       min_bound=min_bound)
    out["correlation"] = dict(centres=corr.centres, correlation=corr.correlation,
                              error=corr.error, pairs=corr.pairs)
    out["seconds"] = time.perf_counter() - t0
    if args.plot:
        _plot(args.plot, out, corr)
        out["plot"] = args.plot
    if args.json:
        emit_json(out)
    else:
        print(f"{n_pk} packing(s); backbone forces {n_all['backbone']}, Z = 4 ends {n_all['z4']}")
        print(f"<f^2>/<f>^2: all {out['pf_backbone']['ratio']:.3f}, Z = 4 "
              f"{out['pf_z4']['ratio']:.3f}")
        print("z distribution: " + ", ".join(f"{z}: {c}" for z, c in enumerate(zc) if c))
        print(f"fabric anisotropy {out['fabric']['anisotropy']:.4f}")
        print(f"gaps below steric bound: {100 * out['gaps']['violation_fraction']:.2f} %, "
              f"smallest margin {min_margin:.3g} rad")
        print("force-angle correlation: " + ", ".join(
            f"{math.degrees(c):.0f}°: {v:+.2f}" for c, v, n in
            zip(corr.centres, corr.correlation, corr.pairs) if n))
        if args.plot:
            log(f"wrote {args.plot}")
    return 0


def _plot(path, out, corr):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from stats import plot

    fig = plt.figure(figsize=(10, 8))
    ax = fig.add_subplot(221)
    edges = out["edges"]
    c = 0.5 * (edges[:-1] + edges[1:])
    for name in ("pf_backbone", "pf_z4"):
        d = out[name]
        ok = d["counts"] > 0
        ax.semilogy(c[ok], d["density"][ok], "o-", ms=3, label=f"{name[3:]} (n = {d['n']})")
    ax.set_xlabel("f / <f>")
    ax.set_ylabel("P(f)")
    ax.legend(fontsize=8)
    ax = fig.add_subplot(222, projection="polar")
    ac = out["fabric"]["angle_counts"]
    ed = np.linspace(0, 2 * math.pi, 37)
    ax.bar(0.5 * (ed[:-1] + ed[1:]), ac / max(ac.sum(), 1) / np.diff(ed), width=np.diff(ed),
           alpha=0.6)
    ax.set_title(f"fabric anisotropy {out['fabric']['anisotropy']:.3f}", fontsize=9)
    ax = fig.add_subplot(223)
    g = out["gaps"]
    ge = np.degrees(g["edges"])
    ax.bar(0.5 * (ge[:-1] + ge[1:]), g["counts"], width=np.diff(ge))
    ax.axvline(math.degrees(g["min_bound"]), color="r", lw=0.8)
    ax.set_xlabel("gap (degrees)")
    ax.set_title(f"{100 * g['violation_fraction']:.2f} % below steric bound", fontsize=9)
    plot.correlation(corr, ax=fig.add_subplot(224))
    save_figure(fig, path)
    plt.close(fig)
