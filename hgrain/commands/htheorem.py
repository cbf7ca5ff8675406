"""``hgrain htheorem FILES...``: the H-theorem tests across the layers of packings: dH/dx = 0 in
the bulk, the wall profile (walled ensembles) and, with ``--theory``, every layer against the
theory solved for its own fabric (docs/physics.md §10)."""

from __future__ import annotations

import math

from hgrain.commands._common import emit_json, log, save_figure


def register(sub) -> None:
    p = sub.add_parser("htheorem", help="H-theorem tests across the layers of packings",
                       description="Pool H_j layer by layer over packing files (or folders). "
                                   "Bulk: fit dH/dx with its confidence interval and test H_j "
                                   "for constancy (chi^2); on periodic packings this can only "
                                   "show calibrated error bars.  Walls: H_j against the "
                                   "distance from the nearest wall, the near-wall layers "
                                   "against the bulk, the relaxation length.  --theory: "
                                   "H_j - H_theory,j with the recursion solved for each "
                                   "layer's own fabric, the test with the theorem's content.")
    p.add_argument("files", metavar="FILE", nargs="+", help="packing files or folders (>= 5)")
    p.add_argument("--axis", default="x", help="translation axis: x (default) or y")
    p.add_argument("--layers", type=int, default=None,
                   help="lines across the box (default: one per largest diameter)")
    p.add_argument("--bulk", type=float, default=4.0,
                   help="bulk layers of the dH/dx test lie this many small diameters from any "
                        "wall (default 4)")
    p.add_argument("--both-axes", action="store_true",
                   help="walls: fold the walls of both axes into the wall profile")
    p.add_argument("--near", type=float, default=4.0,
                   help="walls: profile ranks closer than this (small diameters) enter the "
                        "near-wall test (default 4)")
    p.add_argument("--theory", action="store_true",
                   help="compare every layer with the recursion solved for its own fabric "
                        "(a recursion per layer: seconds each)")
    p.add_argument("--slab", type=int, default=1,
                   help="--theory: adjacent layers sharing one recursion (default 1)")
    p.add_argument("--theory-samples", type=int, default=1_000_000,
                   help="--theory: samples per recursion iteration (default 1e6)")
    p.add_argument("--replicates", type=int, default=20,
                   help="--theory: theory draws of the layer's size per layer (default 20)")
    p.add_argument("--theory-beta", type=float, nargs=2, default=(0.0, 0.0),
                   metavar=("BX", "BY"),
                   help="--theory: beta_x beta_y of every layer's solution, units of 1/<f> "
                        "(default 0 0; under an anisotropic stress the beta that 'hgrain "
                        "recursion --fabric DIR --fit-beta' fits)")
    p.add_argument("--calibrate", action="store_true",
                   help="--theory: measure the spread of H_j - H_theory,j from split halves of "
                        "the packings (three recursions per layer) and test with it; without "
                        "it the errors are conservative (the two sides share the layer's angle "
                        "sets)")
    p.add_argument("--errors", default="split",
                   help="errors of the dH/dx tests: split (default; H_j estimated afresh on both "
                        "halves of random splits of the packings) or jackknife (delete one "
                        "packing; overstates the variance of the k-NN H_j, so it loses power)")
    p.add_argument("--splits", type=int, default=None,
                   help="--errors split: random splits into halves (default 32)")
    p.add_argument("--recursion-samples", type=int, default=1_000_000,
                   help="samples per iteration of the isotropic recursion for H_recursion "
                        "(0: skip; default 1e6)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="FILE", help="draw H_j along the axis with its band")
    p.set_defaults(func=run)


def _print_wall(w) -> None:
    print(f"wall profile ({'+'.join(w.axes)}, both walls folded; {w.n_packings} packings):")
    print("    d (diam)   H_j (nats)          z vs bulk   lines")
    for k in range(w.d.size):
        print(f"  {w.d[k]:9.2f}   {w.h[k]:+.3f} +- {w.h_err[k]:.3f}   {w.z[k]:+7.2f}   "
              f"{int(w.n_lines[k]):4d}")
    print(f"  bulk (d >= {w.reference_from:.1f}): H = {w.reference:+.3f} +- "
          f"{w.reference_err:.3f} (chi2 {w.reference_chi2:.1f} on {w.reference_dof} dof)")
    verdict = "the wall changes H" if w.wall_effect else "no wall effect resolved"
    stat = ("Hotelling T2 (jackknife covariance)" if w.near_test == "hotelling" else "chi2")
    print(f"  near-wall test (d < {w.near:g}): {stat} = {w.near_chi2:.1f} on {w.near_dof} "
          f"ranks, p = {w.near_pvalue:.2g} -> {verdict}")
    if math.isfinite(w.fit_amplitude):
        ell = (f"l <= {w.fit_length:.2f} (1 sigma bound)" if w.fit_length_is_bound
               else f"l = {w.fit_length:.2f} +- {w.fit_length_err:.2f}")
        print(f"  fit H_bulk + A exp(-(d - d0)/l): A = {w.fit_amplitude:+.3f} +- "
              f"{w.fit_amplitude_err:.3f} ({w.amplitude_z:+.1f} sigma), {ell} diameters")
    if math.isfinite(w.reach):
        print(f"  reaches the bulk (within {w.z_reach:g} sigma) between d = {w.reach_low:.2f} "
              f"and {w.reach:.2f}")
    print(f"  resolves {w.resolvable:.3f} nats at the wall (alpha {w.alpha:g}, 80% power); "
          f"0.05 nats needs ~{w.packings_for(0.05)} packings")


def _print_theory(t) -> None:
    beta = t.settings.get("beta", [0.0, 0.0])
    at = f", beta = ({beta[0]:g}, {beta[1]:g})" if any(beta) else ""
    print(f"layer by layer against the own-fabric theory ({t.dof} layers{at}):")
    pit = t.closure or {}
    head = "  PIT outer u_T: fixed P  own P" if pit else ""
    print("    x        n    H_j               H_theory          H_j - H_theory      z" + head)
    for k in range(t.dof):
        cols = "".join(f"   {c.outer_t[k]:.2f} +- {c.outer_t_err[k]:.2f}" for c in pit.values())
        print(f"  {t.x[k]:7.2f} {int(t.n[k]):5d}  {t.h[k]:+.3f} +- {t.h_err[k]:.3f}   "
              f"{t.h_theory[k]:+.3f} +- {t.h_theory_err[k]:.3f}   {t.diff[k]:+.3f} +- "
              f"{t.diff_err[k]:.3f}  {t.z[k]:+6.2f}{cols}")
    print(f"  chi2 = {t.chi2:.1f} on {t.dof} dof, p = {t.pvalue:.3g}; max |z| = "
          f"{t.max_abs_z:.2f}, p = {t.max_z_pvalue:.3g} (sum z^2 = {t.sum_z2:.1f})")
    if t.n_groups is not None:
        print(f"  (both from the tails of z with errors estimated on {int(t.n_groups.min())} "
              f"packing groups: chi2 of the normal scores, max |z| Sidak-corrected over the "
              f"{t.dof} layers)")
    if math.isfinite(t.calibration):
        print(f"  errors scaled by the split-half calibration: var(D) / sigma^2 = "
              f"{t.calibration:.2f} +- {t.calibration_err:.2f} (both tests' dof reduced)")
    else:
        print("  errors are conservative (both sides share the layer's angle sets; "
              "--calibrate measures them)")
    print(f"  offset (weighted mean) = {t.offset:+.3f} +- {t.offset_err:.3f}")
    print(f"  every layer at its fabric's theory within error: "
          f"{'yes' if t.consistent else 'NO'}")
    print("  (D_j is second order in how far rho_j is from the theory: H - H* = KL(rho||rho*) "
          "- 2 KL(P||P*), of either sign; a pass does not confirm the closure, the P(f) table "
          "and the closure test are first order)")
    for c in pit.values():
        print(f"  closure PIT, all layers: {c.message}; any one layer: Sidak p = "
              f"{c.p_familywise:.2g}")
    if pit:
        print("  (PIT outer: the share of each layer's grains whose loads fall in the outer "
              "deciles of the theory's law given their angles, over its uniform value 0.2; "
              "fixed P tests the whole theory, own P the conditional form alone)")


def run(args) -> int:
    from entropy import check_htheorem, solve_recursion
    from entropy.htests.check import ERRORS, SCOPE, SPLITS
    from packing.validation import InputError, choice

    choice("--axis", args.axis, ("x", "y"))
    choice("--errors", args.errors, ERRORS)
    if args.splits is not None and args.errors != "split":
        raise InputError(f"--splits goes with --errors split, got --errors {args.errors}")
    if args.splits is not None and args.splits < 1:
        raise InputError(f"--splits must be >= 1, got {args.splits}")
    if args.recursion_samples < 0:
        raise InputError(f"--recursion-samples must be >= 0, got {args.recursion_samples}")
    for name in ("slab", "replicates"):
        if getattr(args, name) < 1:
            raise InputError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if not args.near > 0:  # NaN too
        raise InputError(f"--near must be > 0, got {args.near}")
    if args.theory_samples < 1000:
        raise InputError(f"--theory-samples must be >= 1000, got {args.theory_samples}")
    if args.plot:
        from hgrain.commands.pack import check_output_path

        check_output_path(args.plot, exts=(".png", ".pdf", ".svg"))
    rec = None
    if args.recursion_samples:
        rec = solve_recursion(samples=max(args.recursion_samples, 100_000), seed=0)
    wall_axes = ("x", "y") if args.both_axes else None
    hc = check_htheorem(args.files, axis=args.axis, n_layers=args.layers, bulk=args.bulk,
                        recursion=rec, wall_axes=wall_axes, near=args.near,
                        theory=args.theory, errors=args.errors,
                        splits=SPLITS if args.splits is None else args.splits,
                        theory_options=dict(slab=args.slab, replicates=args.replicates,
                                            recursion_samples=args.theory_samples,
                                            calibrate=args.calibrate,
                                            beta=tuple(args.theory_beta)))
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
        return 0
    b = hc.bulk
    print(f"H theorem check: {hc.n_packings} packings, {b.x.size} bulk layers along {args.axis}")
    print(f"  dH/dx = {b.slope:+.3e} +- {b.slope_err:.2e} nats/diameter, "
          f"{100 * (1 - b.alpha):.0f}% CI [{b.slope_ci[0]:+.3e}, {b.slope_ci[1]:+.3e}] "
          f"(errors: {b.method}, t on {b.slope_dof:.3g} dof)")
    if b.method == "split":
        print(f"  errors from {b.n_splits} splits into halves (nu = {b.split_dof:.3g} per "
              f"layer; layer correlation factor kappa = {b.kappa:.2f}); split variance / "
              f"jackknife variance = {b.variance_ratio:.2f} on {b.variance_ratio_dof:.3g} dof")
    print(f"  constancy: chi2 = {b.chi2:.1f} on {b.dof} dof, p = {b.pvalue:.3f} (pooled "
          f"variance on {b.variance_dof:.3g} dof); shared by a packing's layers: "
          f"{b.common_share:.2f} of the variance; neighbour correlation {b.neighbor_corr:+.3f}")
    print(f"  mean H = {b.mean:.3f} +- {b.mean_err:.3f} nats; isotropic recursion H = "
          f"{hc.h_recursion:.3f}")
    print(f"  consistent with dH/dx = 0: {'yes' if b.consistent_with_zero else 'NO'}")
    if hc.gravity > 0:
        ends = "bottom line vs top line" if args.axis == "y" else "left line vs right line"
        print(f"  gravity g = {hc.gravity:g} along -y: load change along {args.axis} ({ends}) "
              f"{hc.load_change:+.4g} +- {hc.load_change_err:.2g} of the "
              f"{'top' if args.axis == 'y' else 'right'} line's load")
        print(f"  (what this shows: {SCOPE['gravity']})")
    if hc.periodic:
        print(f"  (what this shows: {SCOPE['periodic']})")
    if hc.with_boundary is not None:
        w = hc.with_boundary
        print(f"  all layers, wall layers included: chi2 p = {w.pvalue:.3f} (a chi2 over all "
              f"layers dilutes a change at the walls; see the wall profile)")
    if hc.wall is not None:
        _print_wall(hc.wall)
        print(f"  (what this shows: {SCOPE['walls']})")
    if hc.theory is not None:
        _print_theory(hc.theory)
        print(f"  (what this shows: {SCOPE['theory']})")
    elif not args.theory:
        print("  (the test with the theorem's content is --theory: every layer against the "
              "theory solved for its own fabric)")
    for note in hc.notes:
        log(f"  note: {note}")
    return 0
