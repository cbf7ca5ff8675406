"""``hgrain htheorem FILES...``: H_j across the bulk layers of packings and the dH/dx = 0 test."""

from __future__ import annotations

import math

from hgrain.commands._common import emit_json, log, save_figure


def register(sub) -> None:
    p = sub.add_parser("htheorem", help="test dH/dx = 0 across the bulk layers of packings",
                       description="Pool H_j layer by layer over packing files (or folders), "
                                   "fit dH/dx with its confidence interval and test H_j for "
                                   "constancy (chi^2), beside H of the isotropic recursion.")
    p.add_argument("files", metavar="FILE", nargs="+", help="packing files or folders (>= 2)")
    p.add_argument("--axis", default="x", help="translation axis: x (default) or y")
    p.add_argument("--layers", type=int, default=None,
                   help="lines across the box (default: one per largest diameter)")
    p.add_argument("--bulk", type=float, default=4.0,
                   help="bulk layers lie this many small diameters from any wall (default 4)")
    p.add_argument("--recursion-samples", type=int, default=1_000_000,
                   help="samples per iteration of the isotropic recursion for H_recursion "
                        "(0: skip; default 1e6)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="FILE", help="draw H_j along the axis with its band")
    p.set_defaults(func=run)


def run(args) -> int:
    from entropy import check_htheorem, solve_recursion
    from packing._validate import InputError, choice

    choice("--axis", args.axis, ("x", "y"))
    if args.recursion_samples < 0:
        raise InputError(f"--recursion-samples must be >= 0, got {args.recursion_samples}")
    if args.plot:
        from hgrain.commands.pack import check_output_path

        check_output_path(args.plot, exts=(".png", ".pdf", ".svg"))
    rec = None
    if args.recursion_samples:
        rec = solve_recursion(samples=max(args.recursion_samples, 100_000), seed=0)
    hc = check_htheorem(args.files, axis=args.axis, n_layers=args.layers, bulk=args.bulk,
                        recursion=rec)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from stats import plot as splot

        fig, ax = plt.subplots(figsize=(6, 3.5))
        splot.layer_entropy(hc.layers, ax=ax)
        if math.isfinite(hc.h_recursion):
            ax.axhline(hc.h_recursion, color="k", ls=":", label="isotropic recursion")
            ax.legend(fontsize=8)
        save_figure(fig, args.plot)
        plt.close(fig)
    s = hc.summary()
    if args.json:
        emit_json(s)
    else:
        b = hc.bulk
        print(f"H theorem check: {hc.n_packings} packings, {b.x.size} bulk layers "
              f"{'along ' + args.axis}")
        print(f"  dH/dx = {b.slope:+.3e} nats/diameter, {100 * (1 - b.alpha):.0f}% CI "
              f"[{b.slope_ci[0]:+.3e}, {b.slope_ci[1]:+.3e}]")
        print(f"  constancy: chi2 = {b.chi2:.1f} on {b.dof} dof, p = {b.pvalue:.3f}")
        print(f"  mean H = {b.mean:.3f} +- {b.mean_err:.3f} nats; isotropic recursion H = "
              f"{hc.h_recursion:.3f}")
        print(f"  consistent with dH/dx = 0: {'yes' if b.consistent_with_zero else 'NO'}")
        for note in hc.notes:
            log(f"  note: {note}")
    return 0
