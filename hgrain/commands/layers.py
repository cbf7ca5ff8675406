"""``hgrain layers FILE``: the conserved load W_j through lines across a packing."""

from __future__ import annotations

import time

from hgrain.commands._common import emit_json, log, save_figure


def register(subparsers):
    p = subparsers.add_parser(
        "layers", help="load W_j through lines across a packing (conserved: sigma L)",
        description="Solve the contact forces of a packing file and compute, for lines across "
                    "the box, the load W_j that the grains cut by the line pass to the grains "
                    "wholly on its +axis side. Force balance makes W_j the same for every line "
                    "(sigma_xx L_y periodic; the wall load with walls). Under gravity, along y, "
                    "W_j "
                    "grows by the weight of the disks above the line: the expected profile and "
                    "the deviation from it are reported.")
    p.add_argument("file", metavar="FILE", help="packing file (.npz)")
    p.add_argument("--axis", choices=["x", "y"], default="x", help="translation axis (default x)")
    p.add_argument("--layers", "-n", type=int, default=100, help="number of lines (default 100)")
    p.add_argument("--forces", choices=["solved", "law"], default="solved",
                   help="solved forces (default) or the contact-law forces of the minimiser")
    p.add_argument("--bulk", type=float, default=4.0,
                   help="bulk distance from walls in small diameters (default 4)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="FILE", help="draw W_j / expected - 1 to this image file")
    p.set_defaults(func=run)


def run(args) -> int:
    import forces
    import stats
    from packing import Packing
    from packing.validation import InputError

    if args.layers < 1:
        raise InputError(f"--layers must be >= 1, got {args.layers}")
    t0 = time.perf_counter()
    pk = Packing.load(args.file)
    net = forces.contact_network(pk)
    fr = forces.solve_forces(net) if args.forces == "solved" else net.force
    ly = stats.layer_loads(net, fr, axis=args.axis, n_layers=args.layers, bulk=args.bulk)
    out = ly.summary()
    out.update(file=args.file, forces=args.forces, seconds=time.perf_counter() - t0)
    if args.forces == "solved":
        out["solve_residual"] = fr.residual
    if args.plot:
        import matplotlib.pyplot as plt

        from stats import plot

        ax = plot.layer_loads(ly)
        save_figure(ax.figure, args.plot)
        plt.close(ax.figure)
        out["plot"] = args.plot
    if args.json:
        emit_json(out)
    else:
        print(f"{args.file}: {ly.n} lines along {ly.axis} ({ly.boundary}), "
              f"{ly.n_grains.mean():.1f} grains per line")
        if ly.gravity > 0 and ly.axis == "y":
            dev = ly.loads - ly.expected_loads
            print(f"gravity g = {ly.gravity:g} along -y: expected W_j = top wall load "
                  f"{ly.expected:.10g} + weight of the backbone disks above the line, from "
                  f"{ly.expected_loads.min():.10g} to {ly.expected_loads.max():.10g} (load "
                  f"change {ly.expected_loads.max() / ly.expected - 1:+.4f} of the top load)")
            print(f"W_j in [{ly.loads.min():.10g}, {ly.loads.max():.10g}]; W_j - expected in "
                  f"[{dev.min():.3g}, {dev.max():.3g}]; max |rel. dev.| {ly.max_rel_dev:.2e}; "
                  f"imbalance bound {ly.imbalance / abs(ly.expected):.2e}")
        else:
            what = "sigma L" if net.periodic else "wall"
            if ly.gravity > 0:
                what += f"; gravity g = {ly.gravity:g} along -y has no x component: conserved"
            print(f"expected load {ly.expected:.10g} ({what}); "
                  f"W_j in [{ly.loads.min():.10g}, {ly.loads.max():.10g}]; "
                  f"max |rel. dev.| {ly.max_rel_dev:.2e}; imbalance bound "
                  f"{ly.imbalance / abs(ly.expected):.2e}")
        if args.plot:
            log(f"wrote {args.plot}")
    return 0
