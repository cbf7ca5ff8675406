"""``hgrain forces FILE``: contact network and contact forces of a packing file."""

from __future__ import annotations

import time

from hgrain.commands._common import emit_json, log, save_figure


def register(subparsers):
    p = subparsers.add_parser(
        "forces", help="solve the contact forces of a packing from its geometry",
        description="Build the contact network of a packing (.npz from 'hgrain pack' or "
                    "Packing.save), solve the contact forces from the geometry (sparse "
                    "equilibrium matrix) and report status, residual and condition.")
    p.add_argument("file", metavar="FILE", help="packing file (.npz)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="FILE", help="draw the force chains to this image file")
    p.add_argument("--method", default="auto",
                   choices=["auto", "splu", "min_norm", "nearest_law", "lsmr", "lsqr",
                            "contact_law"],
                   help="solver (default auto: LU when isostatic, nearest balanced solution to "
                        "the contact law when hyperstatic)")
    p.add_argument("--pressure", type=float, default=None,
                   help="target pressure (default: the packing's own contact-law virial)")
    p.add_argument("--gap-tol", type=float, default=0.0,
                   help="count surfaces closer than this (small diameters) as contacts")
    p.add_argument("--refine", action="store_true",
                   help="refine the solve to double-double on the packing's own centres "
                        "(double-double where the file has them) and report the residual "
                        "and error bound (methods auto, splu, min_norm, nearest_law; no "
                        "gravity)")
    p.set_defaults(func=run)


def run(args) -> int:
    import forces
    from packing import Packing

    t0 = time.perf_counter()
    pk = Packing.load(args.file)
    net = forces.contact_network(pk, gap_tol=args.gap_tol)
    t1 = time.perf_counter()
    refined = None
    if args.refine:
        refined = forces.refine_forces(net, method=args.method, pressure=args.pressure)
        sol = refined.solution
    else:
        sol = forces.solve_forces(net, method=args.method, pressure=args.pressure)
    t2 = time.perf_counter()
    out = sol.summary()
    if refined is not None:
        out["refined"] = refined.summary()
    out.update(file=args.file, gap_tol=args.gap_tol, seconds_network=t1 - t0,
               seconds_solve=t2 - t1)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        from forces import plot

        ax = plot.draw_force_chains(net, sol)
        save_figure(ax.figure, args.plot)
        plt.close(ax.figure)
        out["plot"] = args.plot
    if args.json:
        emit_json(out)
    else:
        emit = print
        emit(f"{args.file}: {net.n} disks, {net.n_backbone} in the backbone, "
             f"{net.n_rattlers} rattlers, {net.n_contacts} contacts (excess {net.excess})")
        emit(f"status {sol.status.value} (null space {sol.null_dim}), method {sol.method}")
        emit(f"balance residual max {sol.residual:.2e}, rms {sol.residual_rms:.2e} (of <f>); "
             f"condition ~{sol.condition:.3g}; tensile {sol.n_tensile}")
        s = sol.stress
        emit(f"stress [[{s[0, 0]:.6g}, {s[0, 1]:.6g}], [{s[1, 0]:.6g}, {s[1, 1]:.6g}]], "
             f"p = {sol.pressure:.6g}; max |f - f_law|/<f_law> = {sol.rel_diff_contact_law:.2e}")
        if sol.gravity > 0:
            wl = sol.wall_loads
            emit(f"gravity g = {sol.gravity:g} along -y: backbone weight {sol.total_weight:.6g} "
                 f"in the balance rows; wall loads per length left {wl[0]:.6g}, right "
                 f"{wl[1]:.6g}, bottom {wl[2]:.6g}, top {wl[3]:.6g} (bottom - top = weight/L_x "
                 f"= {sol.total_weight / net.box[0]:.6g}); rattlers by the weight rule")
        if refined is not None:
            emit(f"refined in double-double: {refined.message}")
        if args.plot:
            log(f"wrote {args.plot}")
    return 0
