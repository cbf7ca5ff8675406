"""``hgrain criticality FILES_OR_DIRS``: small-force and gap exponents of an ensemble of packings
(θ_e, θ_ℓ, γ with bootstrap intervals over packings; :mod:`stats.jamming.exponents`)."""

from __future__ import annotations

import math

from hgrain.commands._common import emit_json, log


def register(subparsers):
    p = subparsers.add_parser(
        "criticality", help="jamming criticality: θ_e, θ_ℓ (bucklers) and γ of packings",
        description="Solve the contact forces of packing files (or folders of .npz) one at a "
                    "time, split the forces of bucklers (backbone disks with 3 contacts: their "
                    "weak contact is localized) from the extended ones, collect the gaps of "
                    "nearly touching pairs, and fit the exponents of the cumulative "
                    "distributions F(f) ~ f^(1+θ) and Z(h) ~ h^(1−γ) with confidence "
                    "intervals from a bootstrap over packings.  Packings that are not "
                    "converged or not rigid are left out.")
    p.add_argument("files", metavar="FILE_OR_DIR", nargs="+", help="packing files or folders")
    p.add_argument("--f-hi", type=float, default=0.1,
                   help="no force window above this many <f> (default 0.1)")
    p.add_argument("--h-hi", type=float, default=0.01,
                   help="no gap window above this h (default 0.01)")
    p.add_argument("--decades", type=float, default=2.0,
                   help="decades of the cumulative distribution a window spans (default 2)")
    p.add_argument("--n-floor", type=int, default=10,
                   help="counting floor: no window starts below the n-th smallest pooled "
                        "sample (default 10)")
    p.add_argument("--per-packing", type=float, default=0.0,
                   help="optional finite-size floor: no window starts where the packings hold "
                        "fewer than this many samples each on average (default 0: off)")
    p.add_argument("--rule", default="weakest", choices=("weakest", "all"),
                   help="localized forces: the weak contact of each buckler (default) or all "
                        "three of its contacts")
    p.add_argument("--boot", type=int, default=200,
                   help="bootstrap resamples of the packings (default 200)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    p.add_argument("--collapse", action="store_true",
                   help="also the exponents of the finite-size collapse across the sizes N of "
                        "the packings given (at least two; docs/physics.md (11.17)), and the "
                        "mean-field relations between them")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="FILE", help="draw the log-log cumulative distributions")
    p.set_defaults(func=run)


def _collapse(crit, args) -> dict:
    """The collapse of each sample across the sizes of ``crit.samples``, as JSON."""
    import stats

    by_n = {}
    for s in crit.samples:
        by_n.setdefault(int(s.n), []).append(s)
    out, fits = {}, []
    for kind, key, cap in (("extended", "theta_e", args.f_hi), ("localized", "theta_l", args.f_hi),
                           ("gaps", "gamma", args.h_hi)):
        c = stats.jamming.size_collapse(by_n, kind=kind, v_hi=cap, n_boot=args.boot,
                                        seed=args.seed)
        fits.append(c)
        out[key] = dict(value=c.exponent, ci=list(c.exponent_ci), x_range=list(c.x_range),
                        sizes=list(c.sizes), packings=list(c.n_packings),
                        floors=list(c.floors), below_floor=list(c.below_floor))
    out["relations"] = stats.jamming.relations(*fits).summary()
    return out


def _relations_line(rel) -> str:
    """One line on the collapse exponents against the mean-field relations."""
    lo, hi = rel["stability_ci"]
    reading = {True: "the stability bound is met",
               False: "below 1: effective exponents of the range, not asymptotic ones",
               None: "no interval"}[rel["stable"]]
    return (f"relations: gamma (2 + theta_e) = {rel['stability']:.3f} [{lo:.3f}, {hi:.3f}] "
            f"(mean field 1, stable >= 1: {reading}); 1 - 2 gamma - theta_l = "
            f"{rel['buckling']:.3f} [{rel['buckling_ci'][0]:.3f}, {rel['buckling_ci'][1]:.3f}] "
            f"(mean field 0)")


def run(args) -> int:
    import stats

    if args.plot:  # refuse a bad target before any packing is solved
        from hgrain.commands.pack import check_output_path

        check_output_path(args.plot, exts=(".png", ".pdf", ".svg"))

    def progress(k, s):
        log(f"[{k}] N={s.n} p={s.pressure:.3g} excess={s.excess} bucklers={s.n_bucklers}")

    crit = stats.criticality(args.files, f_hi=args.f_hi, h_hi=args.h_hi, decades=args.decades,
                             n_floor=args.n_floor, per_packing=args.per_packing,
                             rule=args.rule, n_boot=args.boot, seed=args.seed,
                             progress=progress)
    out = crit.summary()
    out["files"] = args.files
    if args.collapse:
        out["collapse"] = _collapse(crit, args)
    if args.plot:
        from hgrain.commands._common import save_figure
        from stats import plot

        fig = plot.criticality(crit)
        save_figure(fig, args.plot)
        import matplotlib.pyplot as plt

        plt.close(fig)
        out["plot"] = args.plot
    if args.json:
        emit_json(out)
        return 0
    print(f"{out['n_packings']} packing(s) used, {out['n_skipped']} left out; "
          f"N = {', '.join(map(str, out['n']))}, <p> = {out['pressure']:.3g}, "
          f"bucklers {100 * out['bucklers_per_disk']:.1f} % of the backbone")
    print(f"forces: {out['n_extended']} extended, {out['n_localized']} localized; "
          f"max residual {out['residual_max']:.2g} <f>, force error {out['force_error_max']:.2g}"
          f" <f>")
    for name, key, fit in (("theta_e", "theta_e", crit.extended),
                           ("theta_l", "theta_l", crit.localized),
                           ("gamma", "gamma", crit.gaps)):
        lo, hi = out[f"{key}_ci"]
        w = out[f"{key}_window"]
        theory = out["theory"][key]
        inside = (lo <= theory <= hi) if math.isfinite(lo) else None
        verdict = {True: "agrees", False: "disagrees", None: "no interval"}[inside]
        print(f"{name:8s} {out[key]:.3f}  95% CI [{lo:.3f}, {hi:.3f}]  theory {theory:.5f} "
              f"({verdict})  window [{w[0]:.3g}, {w[1]:.3g}], {fit.n_window} samples"
              f"{', at the floor' if fit.at_floor else ''}")
    collapse = dict(out.get("collapse", {}))
    rel = collapse.pop("relations", None)
    for key, c in collapse.items():
        theory = out["theory"][key]
        print(f"{key:8s} {c['value']:.3f}  95% CI [{c['ci'][0]:.3f}, {c['ci'][1]:.3f}]  theory "
              f"{theory:.5f}  (collapse of N = {', '.join(map(str, c['sizes']))})")
    if rel is not None:
        print(_relations_line(rel))
    if args.plot:
        log(f"wrote {args.plot}")
    return 0
