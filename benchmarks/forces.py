"""Benchmark of ``forces``: network construction and force solve against N, and the agreement of
the geometric solution with the contact-law forces against p.

Run ``python -m benchmarks.forces`` from the repository root.  Packings are jammed once and cached
in ``--cache`` (default ``hgrain-bench-forces`` in the system temporary folder): jamming 65536
disks takes minutes, the analysis seconds.  A size whose jam does not converge (FIRE can stagnate
at large N) is replaced by k × k tiles of the largest converged smaller packing — still jammed and
balanced, with the same local structure — and the table says so.  Every time printed is the best
of ``--repeat`` runs, with the condition estimate and the balance residual of that solve beside
it.

    python -m benchmarks.forces                          # scaling table, N = 1024 … 65536
    python -m benchmarks.forces --sizes 1024 4096        # a quick one
    python -m benchmarks.forces --agreement --agree-n 1024 --seeds 4

After the tables the figure (``--fig``, default ``docs/bench_forces.png``) shows the times
against N with the balance residual of each solve, and the agreement against p when measured.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

from benchmarks._report import add_figure_option, guide, header, tidy_log, write_figure


def cached_packing(cache, n, p, seed, log):
    """Jam (or load) a periodic bidisperse packing; the file name records the scene."""
    import packing

    os.makedirs(cache, exist_ok=True)
    path = os.path.join(cache, f"periodic_n{n}_p{p:g}_seed{seed}.npz")
    if os.path.exists(path):
        return packing.Packing.load(path)
    log(f"jamming N={n} p={p:g} seed={seed} (cached in {path}) ...")
    t0 = time.perf_counter()
    pk = packing.jam(packing.Scene(n=n, pressure=p, seed=seed), progress=sys.stderr.isatty())
    pk.save(path)
    log(f"  {time.perf_counter() - t0:.1f} s, {pk.message[:60]}")
    return pk


def tile(pk, k):
    """The periodic packing repeated k × k times: still jammed and balanced (its periodic
    images), with k²·excess − (k² − 1) excess contacts."""
    import packing

    Lx, Ly = pk.box
    xs = [pk.positions + np.array([ix * Lx, iy * Ly]) for ix in range(k) for iy in range(k)]
    return packing.Packing.from_arrays(np.concatenate(xs), np.tile(pk.radii, k * k),
                                       (k * Lx, k * Ly))


def packing_for(args, n, done, log):
    """A jammed packing of n disks and how it was made.  ``--source jam`` jams (cached); when
    that does not converge, or with ``--source tile``, the largest converged smaller packing of
    the run whose size divides n by a square is tiled."""
    if args.source == "jam":
        pk = cached_packing(args.cache, n, args.pressure, args.seed, log)
        if pk.converged:
            return pk, "jammed"
        why = _not_converged(pk)
    else:
        why = "--source tile"
    for m in sorted(done, reverse=True):
        k = int(round((n / m) ** 0.5))
        if k > 1 and k * k * m == n:
            log(f"N={n}: {why}; using {k}x{k} tiles of the N={m} packing")
            return tile(done[m], k), f"{k}x{k} tiles of {m}"
    if args.source == "tile":  # nothing to tile yet (the smallest size): jam it
        pk = cached_packing(args.cache, n, args.pressure, args.seed, log)
        if pk.converged:
            return pk, "jammed"
        why = _not_converged(pk)
    return pk, f"not converged: {why}"


def _not_converged(pk):
    return f"jam did not converge ({pk.message[:40]}, p={pk.pressure:.1e}, r={pk.residual:.1e})"


def best_of(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def scaling(args, log):
    import forces

    # warm the numba kernels of contact detection (compiled or loaded from the cache)
    import packing

    warm = packing.Packing.from_arrays(np.random.default_rng(0).random((64, 2)) * 8,
                                       np.full(64, 0.5), (8.0, 8.0))
    forces.contact_network(warm)
    print(f"## network construction and force solve vs N (periodic, p = {args.pressure:g}, "
          f"seed {args.seed}; best of {args.repeat})")
    cols = ("N", "packing", "N'", "N_c", "excess", "net_s", "solve_s", "total_s", "method",
            "condition", "residual", "rel_diff_law", "minnorm_s", "minnorm_res")
    print(" | ".join(cols))
    print(" | ".join("---" for _ in cols))
    rows = []
    measured = []
    done = {}
    for n in args.sizes:
        pk, jam = packing_for(args, n, done, log)
        if jam == "jammed":
            done[n] = pk
        # a fresh Packing each time, so that its cached contacts are not reused
        fresh = lambda: packing.Packing.from_arrays(pk.positions, pk.radii, tuple(pk.box))  # noqa
        t_net, net = best_of(lambda: forces.contact_network(fresh()), args.repeat)
        try:
            t_sol, sol = best_of(lambda: forces.solve_forces(net), args.repeat)
            t_mn, mn = best_of(lambda: forces.solve_forces(net, method="min_norm"), 1)
        except forces.NotRigidError as exc:
            print(f"{n} | {jam} | {net.n_backbone} | {net.n_contacts} | {net.excess} | "
                  f"{t_net:.3f} | not rigid: {str(exc)[:80]}", flush=True)
            continue
        row = (n, jam, net.n_backbone, net.n_contacts, net.excess, f"{t_net:.3f}",
               f"{t_sol:.3f}", f"{t_net + t_sol:.3f}", sol.method, f"{sol.condition:.3g}",
               f"{sol.residual:.2e}", f"{sol.rel_diff_contact_law:.2e}", f"{t_mn:.3f}",
               f"{mn.residual:.2e}")
        rows.append((net.n_backbone, t_net + t_sol))
        measured.append([n, jam, net.n_backbone, net.n_contacts, net.excess, t_net, t_sol, t_mn,
                         sol.condition, sol.residual, sol.rel_diff_contact_law, mn.residual])
        print(" | ".join(map(str, row)), flush=True)
    if len(rows) > 1:
        x, y = np.log([r[0] for r in rows]), np.log([r[1] for r in rows])
        print(f"# total time ~ N'^{np.polyfit(x, y, 1)[0]:.2f} over this range")
    return measured


def agreement(args, log):
    """RMS and max |f − f_law| / ⟨f_law⟩ of the minimum-norm (geometric) solution against p."""
    import forces

    print(f"\n## agreement of the geometric solve with the contact-law forces vs p "
          f"(N = {args.agree_n}, {args.seeds} converged packings per p; means over them)")
    cols = ("p", "packings (unconverged skipped)", "excess", "null_dim", "rms_minnorm",
            "max_minnorm", "max_nearest", "tensile_mn")
    print(" | ".join(cols))
    print(" | ".join("---" for _ in cols))
    ps, rms_all = [], []
    measured = []
    for p in args.agree_p:
        rec, skipped, seed = [], 0, 0
        while len(rec) < args.seeds and seed < 3 * args.seeds:
            seed += 1
            pk = cached_packing(args.cache, args.agree_n, p, seed, log)
            if not pk.converged:  # an unbalanced packing says nothing about the agreement
                skipped += 1
                log(f"  skipping N={args.agree_n} p={p:g} seed={seed}: {pk.message[:50]}")
                continue
            net = forces.contact_network(pk)
            mn = forces.solve_forces(net, method="min_norm")
            near = forces.solve_forces(net)
            fl = net.force[net.backbone_contacts]
            d = mn.backbone_forces - fl
            rec.append((net.excess, mn.null_dim, np.sqrt(np.mean(d ** 2)) / fl.mean(),
                        np.max(np.abs(d)) / fl.mean(), near.rel_diff_contact_law,
                        mn.n_tensile))
        if not rec:
            print(f"{p:g} | no converged packing in {seed} seeds")
            continue
        r = np.array(rec, dtype=float)
        m = r.mean(axis=0)
        print(f"{p:g} | {len(rec)} ({skipped}) | {m[0]:.1f} | {m[1]:.1f} | {m[2]:.3g} | "
              f"{m[3]:.3g} | {m[4]:.2e} | {m[5]:.1f}", flush=True)
        measured.append([p, len(rec), *m])
        if m[1] >= 1:  # the min-norm solution differs only where the backbone is hyperstatic
            ps.append(p)
            rms_all.append(m[2])
    if len(ps) > 1:
        slope = np.polyfit(np.log(ps), np.log(rms_all), 1)[0]
        print(f"# RMS relative difference ~ p^{slope:.2f} over p = {min(ps):g} … {max(ps):g} "
              f"(hyperstatic packings only)")
    return measured


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.forces", description=__doc__)
    ap.add_argument("--cache", help="folder where jammed packings are cached (default: "
                    "hgrain-bench-forces in the system temporary folder)",
                    default=os.path.join(tempfile.gettempdir(), "hgrain-bench-forces"))
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096, 16384, 65536])
    ap.add_argument("--pressure", type=float, default=1e-4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--source", choices=["jam", "tile"], default="jam",
                    help="jam every size (default; unconverged sizes fall back to tiles of a "
                         "smaller converged packing), or tile the smallest size")
    ap.add_argument("--agreement", action="store_true",
                    help="also measure the agreement with the contact law against p")
    ap.add_argument("--no-scaling", action="store_true", help="skip the scaling table")
    ap.add_argument("--agree-n", type=int, default=1024)
    ap.add_argument("--agree-p", type=float, nargs="+", default=[1e-2, 1e-3, 1e-4, 1e-5, 1e-6])
    ap.add_argument("--seeds", type=int, default=4)
    add_figure_option(ap, "forces")
    args = ap.parse_args(argv)

    def log(*a):
        print(*a, file=sys.stderr, flush=True)

    print(header("hgrain forces benchmark: network + solve vs N"))
    scale_rows = scaling(args, log) if not args.no_scaling else []
    agree_rows = agreement(args, log) if args.agreement else []
    figure(args.fig, scale_rows, agree_rows, pressure=args.pressure, agree_n=args.agree_n)
    return 0


def figure(path, scale_rows, agree_rows=(), pressure=1e-4, agree_n=1024):
    """Write the forces figure from the rows :func:`scaling` and :func:`agreement` return.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    scale_rows : list of list
        N, packing source, N' (backbone disks), N_c, excess, network seconds, solve seconds,
        min-norm solve seconds, condition estimate, balance residual / <f>, relative
        difference from the contact law, min-norm residual.
    agree_rows : list of list, optional
        p, packings, then the means of excess, null-space dimension, RMS and max min-norm
        difference, nearest-law difference, tensile forces.
    pressure : float
        Pressure of the scaling packings (title).
    agree_n : int
        Disks per packing of the agreement rows (title).
    """
    return write_figure(path, _draw, list(scale_rows), list(agree_rows), pressure, agree_n)


def _draw(plt, scale_rows, agree_rows, pressure, agree_n):
    panels = (2 if scale_rows else 0) + (1 if agree_rows else 0)
    fig, axs = plt.subplots(1, max(panels, 1), figsize=(4.6 * max(panels, 1), 4.2),
                            squeeze=False)
    axs = list(axs[0])
    if not panels:
        axs[0].text(0.5, 0.5, "no rows measured", ha="center", va="center")
    if scale_rows:
        r = np.array([[x[0], x[5], x[6], x[7], x[9], x[11], x[8]] for x in scale_rows],
                     dtype=float)
        n = r[:, 0]
        ax = axs.pop(0)
        ax.loglog(n, r[:, 1], "o-", label="contact network")
        ax.loglog(n, r[:, 2], "s-", label="force solve (default)")
        ax.loglog(n, r[:, 1] + r[:, 2], "^-", label="network + solve")
        ax.loglog(n, r[:, 3], "x:", label="min-norm solve")
        guide(ax, n, 1.0, (n[0], r[0, 1] + r[0, 2]), "guide ∝ N (not a fit)")
        tiled = [x[0] for x in scale_rows if x[1] != "jammed"]
        if tiled:
            ax.plot([], [], " ", label="N = " + ", ".join(map(str, tiled)) + ": not jammed "
                    "directly (see table)")
        ax.set_xlabel("N (disks)")
        ax.set_ylabel("wall time, best of repeats (s)")
        ax.set_title(f"network + solve vs N, p = {pressure:.0e}")
        ax.legend(fontsize=7, loc="upper left")
        tidy_log(ax, n)
        ax = axs.pop(0)
        ax.loglog(n, r[:, 4], "s-", label="default solve")
        ax.loglog(n, r[:, 5], "x:", label="min-norm solve")
        ax.set_xlabel("N (disks)")
        ax.set_ylabel("balance residual / <f> (dimensionless)")
        ax.set_title(f"accuracy of the solve, p = {pressure:.0e}")
        ax.legend(fontsize=7)
        tidy_log(ax, n)
    if agree_rows:
        a = np.array([[x[0], x[4], x[5], x[6]] for x in agree_rows], dtype=float)
        ax = axs.pop(0)
        ax.loglog(a[:, 0], a[:, 1], "o-", label="RMS |f_minnorm − f_law| / <f>")
        ax.loglog(a[:, 0], a[:, 2], "s--", label="max |f_minnorm − f_law| / <f>")
        ax.loglog(a[:, 0], a[:, 3], "^-", label="max |f_nearest − f_law| / <f>")
        ax.set_xlabel("pressure p (reduced units, ε = d = 1)")
        ax.set_ylabel("difference from contact-law forces / <f>")
        ax.set_title(f"agreement with the contact law, N = {agree_n}")
        ax.invert_xaxis()
        ax.legend(fontsize=7)
    for ax in fig.axes:
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    raise SystemExit(main())
