"""The closure's first-order test on an ensemble: the PIT of every Z = 4 grain's loads given its
angles under the own-fabric matched solution, with the fixed-point P and with the packings' own
P in Υ.

``python -m benchmarks.closure [--count 6] [--first-seed 1] [--n 1024] [--pressure 1e-6]
[--samples 2000000] [--seed 4] [--ensemble DIR] [--workers 1] [--sweep-units K]
[--fig docs/bench_closure.png]``

1. ``--count`` periodic packings (seeds ``--first-seed`` …, jammed into a temporary folder, or
   the packings of ``--ensemble DIR``), their Z = 4 grains and forces from geometry
   (:func:`entropy.compare.z4_groups`, each packing one independent unit).
2. The recursion on their own Z = 4 fabric with matched weighting (the cell ``packings,
   matched`` of :func:`entropy.theory_table`; the demo solves it with seed 4 at 2e6 samples).
3. :func:`entropy.closure_test_groups` with ``p="fixed_point"`` (the whole theory) and with
   ``p="packings"`` (the conditional form alone): the outer-decile shares of u_T and u_s over
   their uniform value with jackknife errors over the packings, the design-corrected decile
   tests and the verdict at 1 % (docs/physics.md §11, "The closure's first-order test").
4. The packings' own P against how it is represented: the same test with the pooled histogram
   on 1, 2, 3, 4 and 8 of the recursion's bins (0.025 ⟨f⟩ each), Poisson errors, the
   recursion's model of log P; the row marked * is the log-spline fit that ``p="packings"``
   takes (:func:`entropy.packings_p`).  ``--sweep-units K`` runs it on the first K units only (the
   histogram and the PITs of those units; 0 skips the sweep).

Figure: the decile shares of u_T and u_s with their jackknife errors, for both P's, against the
uniform 0.1.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure


def main(argv=None):
    import entropy
    import packing
    from entropy.compare import z4_groups

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=6, help="packings to jam (default 6)")
    ap.add_argument("--first-seed", type=int, default=1, help="first seed (default 1)")
    ap.add_argument("--n", type=int, default=1024, help="disks per packing (default 1024)")
    ap.add_argument("--pressure", type=float, default=1e-6, help="target pressure (1e-6)")
    ap.add_argument("--samples", type=int, default=2_000_000,
                    help="recursion samples per iteration (default 2e6, as the demo)")
    ap.add_argument("--seed", type=int, default=4,
                    help="recursion seed (default 4: the demo's own-fabric matched cell)")
    ap.add_argument("--ensemble", default=None,
                    help="use the packings of this folder instead of jamming new ones")
    ap.add_argument("--workers", type=int, default=1, help="jam processes (default 1)")
    ap.add_argument("--sweep-units", type=int, default=None,
                    help="units (packings) of the bin-width sweep (default all; 0: no sweep)")
    add_figure_option(ap, "closure")
    args = ap.parse_args(argv)
    if args.count < 2 and not args.ensemble:
        ap.error(f"--count must be >= 2 (the packings are the units of the errors), got "
                 f"{args.count}")
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        if args.ensemble:
            files = [args.ensemble]
            what = f"the packings of {args.ensemble}"
        else:
            scene = packing.Scene(n=args.n, pressure=args.pressure)
            seeds = range(args.first_seed, args.first_seed + args.count)
            ens = packing.ensemble(scene, seeds, tmp, workers=args.workers)
            files = [str(f) for f in ens.files()]
            what = (f"{len(files)} x N = {args.n} periodic, p = {args.pressure:g}, seeds "
                    f"{seeds.start}-{seeds.stop - 1}")
        print(header("hgrain: the closure's first-order test (PIT of the loads given the "
                     "angles)", ensemble=what), flush=True)
        fs, angs, n_grains = z4_groups(files)
    print(f"  {n_grains} Z = 4 grains in {len(fs)} units, {sum(f.size for f in fs)} forces "
          f"({time.perf_counter() - t_start:.0f} s)", flush=True)
    rows = np.concatenate([a for a in angs if a.size])
    t0 = time.perf_counter()
    res = entropy.solve_recursion(rows, samples=args.samples, seed=args.seed,
                                  fabric_weight="matched")
    print(f"  recursion, own fabric, matched: converged {res.converged}, {res.iterations} "
          f"iterations, <f^2>/<f>^2 = {res.f2_ratio:.4f} ({time.perf_counter() - t0:.0f} s)",
          flush=True)
    out, shares = [], []
    for p in ("fixed_point", "packings"):
        t0 = time.perf_counter()
        ct = entropy.closure_test_groups(fs, angs, res, p=p)
        out.append(_row(p, ct, time.perf_counter() - t0))
        shares.append((p, ct.force_sum.deciles, ct.force_sum.deciles_err, ct.split.deciles,
                       ct.split.deciles_err))
        print(f"  {p}: {ct.message}", flush=True)
    print()
    print(table(out, COLUMNS))
    print()
    k = len(fs) if args.sweep_units is None else max(0, min(args.sweep_units, len(fs)))
    if k:
        t0 = time.perf_counter()
        print(f"the packings' own P against its representation (histogram bins x 0.025 <f>, "
              f"or the fit), {k} units:")
        print(table(_bin_sweep(fs[:k], angs[:k], res), SWEEP_COLUMNS))
        print(f"  ({time.perf_counter() - t0:.0f} s)")
    print(f"\n  total {time.perf_counter() - t_start:.0f} s", flush=True)
    figure(args.fig, shares, n_grains=out[0][1], n_units=out[0][2])


COLUMNS = [("P in Upsilon", "{}"), ("grains", "{}"), ("units", "{}"),
           ("u_T outer", "{:.3f}"), ("+-", "{:.3f}"), ("p", "{:.2g}"), ("deciles p", "{:.2g}"),
           ("deff", "{:.2f}"), ("u_s outer", "{:.3f}"), ("+-", "{:.3f}"), ("p", "{:.2g}"),
           ("deciles p", "{:.2g}"), ("deff", "{:.2f}"), ("verdict (1 %)", "{}"),
           ("seconds", "{:.0f}")]

SWEEP_COLUMNS = [("bins", "{}"), ("width", "{:.3f}"), ("tail slope", "{:.2f}"),
                 ("<f^2>/<f>^2", "{:.3f}"), ("u_T outer", "{:.3f}"), ("+-", "{:.3f}"),
                 ("u_s outer", "{:.3f}"), ("+-", "{:.3f}")]


def _row(p, ct, seconds):
    t, s = ct.force_sum, ct.split
    return [p, ct.n_grains, ct.n_packings, t.outer, t.outer_err, t.outer_p, t.p_value,
            t.design_effect, s.outer, s.outer_err, s.outer_p, s.p_value, s.design_effect,
            ct.verdict.value, seconds]


def _bin_sweep(fs, angs, res):
    """The closure test with the packings' own P as histograms of k recursion bins, k = 1 .. 8,
    and as the log-spline fit that ``p="packings"`` takes (the row marked *)."""
    import entropy
    from entropy.recursion._pmodel import _model_from_hist

    f4 = [f.reshape(-1, 4) for f in fs]
    pooled = np.concatenate(f4)
    forces = pooled / pooled.mean()
    theta = np.concatenate(angs)
    unit = np.concatenate([np.full(f.shape[0], k) for k, f in enumerate(f4)])
    h = float(res.edges[1] - res.edges[0])
    out = []
    for k in (1, 2, 3, 4, 8, None):
        if k is None:
            edges, dens, err = entropy.packings_p(forces.ravel(), res.edges)
            label, hk = "fit *", h
        else:
            edges = res.edges[::k]
            hk = float(edges[1] - edges[0])
            counts, _ = np.histogram(forces.ravel(), bins=edges)
            dens = counts / (forces.size * hk)
            err = np.sqrt(counts) / (forces.size * hk)
            label = str(k)
        centres = 0.5 * (edges[1:] + edges[:-1])
        model = _model_from_hist(dens, err, centres)
        pm = np.exp(model.logp)
        ratio = float((pm * centres ** 2).sum() * (pm.sum()) / (pm * centres).sum() ** 2)
        pit = entropy.load_pit(forces, theta, edges, dens, p_err=err, beta=res.beta)
        ok = pit.ok
        t = entropy.pit_uniformity(pit.u_t[ok], unit[ok])
        s = entropy.pit_uniformity(pit.u_s[ok], unit[ok])
        out.append([label, hk, model.tail_s, ratio, t.outer, t.outer_err, s.outer,
                    s.outer_err])
    return out


def figure(path, shares, *, n_grains, n_units):
    """Write the decile shares of u_T and u_s of each P against the uniform 0.1.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    shares : list of (str, array_like, array_like, array_like, array_like)
        ``(P source, deciles of u_T, their errors, deciles of u_s, their errors)``, ten each.
    n_grains, n_units : int
        Grains tested and independent units (for the title).
    """
    return write_figure(path, _draw, shares, n_grains, n_units)


def _draw(plt, shares, n_grains, n_units):
    fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.6), sharey=True)
    x = np.arange(10) * 0.1 + 0.05
    for ax, k, name in ((axes[0], 1, "force sum, u_T"), (axes[1], 3, "split, u_s")):
        for j, row in enumerate(shares):
            off = (j - 0.5 * (len(shares) - 1)) * 0.02
            ax.errorbar(x + off, np.asarray(row[k], float), yerr=np.asarray(row[k + 1], float),
                        fmt="o-", ms=3, lw=1, capsize=2, label=f"{row[0]} P in Upsilon")
        ax.axhline(0.1, color="0.4", ls="--", lw=1, label="uniform")
        ax.set_xlabel(f"{name} (decile)")
        ax.set_xlim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("share of grains")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"closure PIT: {n_grains} Z = 4 grains, {n_units} packings (errors: jackknife)",
                 fontsize=9)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
