"""``hgrain recursion``: solve the recursion for P(f) and rho(g) (entropy.solve_recursion)."""

from __future__ import annotations

import math

import numpy as np

from hgrain.commands._common import emit_json, log, save_figure


def register(subparsers):
    p = subparsers.add_parser(
        "recursion", help="Monte Carlo fixed point of the recursion for P(f) (paper Sec. IV-V)",
        description="Iterate rho(g) = G Psi Upsilon exp(-beta.w) and P(f) = int rho delta(f - "
                    "f(g)) to a fixed point; P(f) is reported in units of <f>.  Exit status 0 "
                    "when converged, 1 when not (the result is still written), 2 on bad input.")
    p.add_argument("--fabric", nargs="+", default=["isotropic"], metavar="isotropic|FILE|DIR",
                   help="'isotropic' (default); .npz files holding an 'angles' (n, 4) array of "
                        "ccw contact angle sets (rows pooled); or hgrain packings (files or "
                        "folders): then the theory is solved four ways -- fabric {isotropic, "
                        "the packings' Z = 4 angle sets} x weighting {sampled, matched} -- and "
                        "each compared with the packings' Z = 4 forces (KS, L1, tail beyond "
                        "2.5<f>, the data's noise floor); with --fabric-weight only the "
                        "packings' own fabric is solved")
    p.add_argument("--samples", type=int, default=4_000_000,
                   help="(angle set, load) samples per iteration (default 4e6)")
    p.add_argument("--max-iter", type=int, default=40, help="maximum iterations (default 40)")
    p.add_argument("--tol", type=float, default=0.0,
                   help="accepted L1 distance; 0 (default) stops at the Monte Carlo floor")
    p.add_argument("--init", default="exponential", choices=["exponential", "flat", "peak"],
                   help="initial P(f) (default exponential)")
    p.add_argument("--theta-min", type=float, default=math.pi / 3,
                   help="steric exclusion angle of the isotropic fabric, radians (default pi/3)")
    p.add_argument("--beta", type=float, nargs=2, default=(0.0, 0.0), metavar=("BX", "BY"),
                   help="beta_x beta_y in units of 1/<f> (anisotropic stress; default 0 0)")
    p.add_argument("--fabric-weight", choices=["sampled", "matched"], default=None,
                   help="sampled: G is the sampled fabric, so the solution's fabric is G times "
                        "the per-set partition function Z(theta) (for 'isotropic' not flat: Z "
                        "depends on the gaps and the orientation to the axes); matched: each set "
                        "is weighted by 1/Z(theta), so the solution has the sampled fabric "
                        "(default for files)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--fne", type=int, default=0, metavar="K",
                   help="with packings: also the force network ensemble on each packing's own "
                        "network, K force networks per packing, as a second baseline "
                        "(default 0: none)")
    p.add_argument("--fit-beta", action="store_true",
                   help="with packings: instead of the table, fit the deviatoric beta = "
                        "(b, -b) to the load ratio <w_y>/<w_x> of the even-numbered packings "
                        "(the packings' own fabric) and test it, and beta = 0, on the mean loads "
                        "of the odd-numbered ones (at least 4 packings)")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.add_argument("--out", metavar="F", help="write the full result as .npz")
    p.add_argument("--plot", metavar="F", help="write the semilog P(f) figure")
    p.set_defaults(func=run)


def _packing_items(items):
    """True when every --fabric item is a folder or an hgrain packing file (table mode)."""
    import os

    from packing.io import FORMAT, read_npz

    if items == ["isotropic"]:
        return False
    for item in items:
        if os.path.isdir(item):
            continue
        if item == "isotropic":
            return False
        if not os.path.exists(item):
            from packing.validation import InputError

            raise InputError(f"--fabric: {item!r} is not 'isotropic' and no such file or folder "
                             f"exists")
        data = read_npz(item, "--fabric file")
        if not ("format" in data and str(data["format"]) == FORMAT):
            return False
    return True


def _run_table(args) -> int:
    from entropy.table import theory_table
    from packing.validation import InputError

    if args.out:
        raise InputError("--out writes one recursion result; with packings (four solutions) "
                         "use --json")
    if args.fne < 0:
        raise InputError(f"--fne must be >= 0, got {args.fne}")
    tab = theory_table(args.fabric, samples=args.samples, seed=args.seed, max_iter=args.max_iter,
                       tol=args.tol, init=args.init, theta_min=args.theta_min,
                       beta=tuple(args.beta), fne_samples=args.fne, progress=True)
    if args.plot:
        from entropy.plot import plot_table

        save_figure(plot_table(tab), args.plot)
    for c in tab.cells:
        for w in c.result.warnings:
            log(f"warning ({c.fabric}, {c.weighting}): {w}")
    if args.json:
        emit_json(tab.summary())
    else:
        print("\n".join(tab.lines()))
    return 0 if all(c.result.converged for c in tab.cells) else 1


def _run_fit_beta(args, packings) -> int:
    from entropy import beta_comparison
    from packing.validation import InputError

    if not packings:
        raise InputError("--fit-beta needs packings (hgrain packing files or folders) as "
                         "--fabric")
    if tuple(args.beta) != (0.0, 0.0):
        raise InputError(f"--fit-beta fits beta: it cannot be combined with --beta "
                         f"{args.beta[0]:g} {args.beta[1]:g}")
    if args.fne:
        raise InputError("--fne is a row of the table of packings, not of --fit-beta")
    cmp = beta_comparison(args.fabric, samples=args.samples, seed=args.seed,
                          fabric_weight=args.fabric_weight or "matched", max_iter=args.max_iter)
    if args.out:
        cmp.fit.result.save(args.out)
    if args.plot:
        from entropy.plot import plot_recursion

        save_figure(plot_recursion(cmp.fit.result), args.plot)
    if args.json:
        emit_json(cmp.summary())
    else:
        print("\n".join(cmp.lines()))
    return 0 if cmp.fit.converged else 1


def _load_fabric(items):
    from packing.validation import InputError

    if items == ["isotropic"]:
        return "isotropic"
    import os

    rows = []
    for item in items:
        if item == "isotropic":
            raise InputError("--fabric: 'isotropic' cannot be combined with files")
        if os.path.isdir(item):  # a folder of packings: the Z = 4 grains of all of them
            from entropy.compare import z4_groups

            rows.extend(a for a in z4_groups([item])[1] if a.size)
        else:
            rows.append(_angles_of(item))
    return np.concatenate(rows) if len(rows) > 1 else rows[0]


def _angles_of(path):
    """(n, 4) ccw angle sets from an .npz holding ``angles``, or the Z = 4 grains of an hgrain
    packing file (forces solved from geometry; bulk grains only with walls)."""
    from packing.validation import InputError
    from packing.io import FORMAT, read_npz

    data = read_npz(path, "--fabric file")
    if "angles" in data:
        a = np.asarray(data["angles"], dtype=float)
        if a.ndim != 2 or a.shape[1] != 4:
            raise InputError(f"--fabric {path!r}: 'angles' must have shape (n, 4), got {a.shape}")
        return a
    if "format" in data and str(data["format"]) == FORMAT:
        import forces
        import stats

        net, sol = forces.network_and_forces(path)
        ng = stats.network_grains(net, sol, z=4, bulk=4.0 if net.boundary == "walls" else None)
        return np.asarray(ng.states.theta, dtype=float)
    raise InputError(f"--fabric {path!r} is neither an hgrain packing nor an .npz with an "
                     f"'angles' (n, 4) array")


def run(args) -> int:
    from entropy import solve_recursion
    from hgrain.commands.pack import check_output_path

    if args.out:  # every output path is checked before the solve
        check_output_path(args.out)
    if args.plot:
        check_output_path(args.plot, exts=(".png", ".pdf", ".svg"))
    packings = _packing_items(args.fabric)
    if args.fit_beta:
        return _run_fit_beta(args, packings)
    if args.fabric_weight is None and packings:
        return _run_table(args)
    if args.fne:
        from packing.validation import InputError

        raise InputError(f"--fne {args.fne}: the force network ensemble is a row of the table "
                         f"of packings (--fabric DIR without --fabric-weight)")
    fabric = _load_fabric(args.fabric)
    res = solve_recursion(fabric, samples=args.samples, tol=args.tol, max_iter=args.max_iter,
                          init=args.init, seed=args.seed, theta_min=args.theta_min,
                          beta=tuple(args.beta), fabric_weight=args.fabric_weight,
                          progress=True)
    if args.out:
        res.save(args.out)
    if args.plot:
        from entropy.plot import plot_recursion

        save_figure(plot_recursion(res), args.plot)
    for w in res.warnings:
        log(f"warning: {w}")
    if args.json:
        emit_json(res.summary())
    else:
        s = res.summary()
        print(f"recursion: {s['status']} after {s['iterations']} iterations "
              f"({s['seconds']:.1f} s), {s['samples']:,} samples/iteration")
        print(f"  distance {s['final_distance']:.3g} (floor {s['final_floor']:.3g}), "
              f"ess {s['ess']:.3g}, step mean {s['mean']:.4f}, <f^2>/<f>^2 "
              f"{s['f2_ratio']:.4f}, H {s['h']:.4f} +- {s['h_err']:.1g}")
        print("  f/<f>   P(f)")
        for x, v in s["p_at"].items():
            print(f"  {float(x):5.2f}  {v:.4f}")
    return 0 if res.converged else 1
