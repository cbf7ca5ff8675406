"""``hgrain pack``: jam one packing and save it."""

from __future__ import annotations

import os

from hgrain.commands._common import emit_json, log, save_figure


def add_scene_arguments(p) -> None:
    """The Scene options shared by ``pack``, ``ensemble`` and ``demo``."""
    p.add_argument("--n", type=int, default=1024, help="number of disks (default 1024)")
    p.add_argument("--pressure", type=float, default=None,
                   help="target pressure p_t (default 1e-4)")
    p.add_argument("--stress", type=float, nargs=2, metavar=("SXX", "SYY"), default=None,
                   help="target stress instead of --pressure: the loads per length on the x "
                        "and y walls (walls and the enthalpy protocol only; p_t is their mean)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--boundary", default="periodic", help="periodic (default) or walls")
    p.add_argument("--dispersity", default="bidisperse",
                   help="bidisperse (default, 50:50, ratio 1.4), monodisperse or polydisperse")
    p.add_argument("--ratio", type=float, default=1.4,
                   help="bidisperse diameter ratio (default 1.4)")
    p.add_argument("--spread", type=float, default=0.2,
                   help="polydisperse half-width: diameters uniform on [1, 1+2*spread]")
    p.add_argument("--aspect", type=float, default=1.0, help="Lx/Ly (default 1)")
    p.add_argument("--protocol", default="enthalpy", help="enthalpy (default), bisection or grow")
    p.add_argument("--contact-law", default="harmonic",
                   help="harmonic (default) or hertz: U = (1/alpha)(delta/sigma)^alpha as in "
                        "O'Hern et al. 2003 and jax-md; harmonic_scaled or hertz_scaled: the "
                        "energy times sigma, hgrain's law before file format 2 "
                        "(docs/physics.md section 2)")
    p.add_argument("--gravity", type=float, default=0.0, help="gravity along -y (walls only)")
    p.add_argument("--ftol", type=float, default=None, help="force tolerance (default: jam's)")
    p.add_argument("--ptol", type=float, default=None, help="pressure tolerance (default: jam's)")
    p.add_argument("--precision", default="double",
                   help="double (default) or double-double: below the pressure double precision "
                        "resolves, jam by FIRE above it and decompress to p_t on the contact "
                        "network in double-double (enthalpy protocol, no gravity)")
    p.add_argument("--integrator", default=None,
                   help="FIRE's form: verlet (default; a step from each stage's stiffest mode, "
                        "1.7-2.6x fewer steps) or euler (FIRE 2.0 as published; the default "
                        "and only form under bisection)")


def _pressure_and_ratio(args):
    """(p_t, σ_yy/σ_xx) from --pressure or --stress."""
    from packing.validation import InputError, real

    stress = getattr(args, "stress", None)
    if stress is None:
        return (1e-4 if args.pressure is None else args.pressure), 1.0
    if args.pressure is not None:
        raise InputError("--stress sets the pressure (the mean of its two loads): give --stress "
                         "or --pressure, not both")
    sxx = real("--stress SXX", stress[0], positive=True)
    syy = real("--stress SYY", stress[1], positive=True)
    return 0.5 * (sxx + syy), syy / sxx


def scene_from_args(args):
    from packing import Scene

    pressure, ratio = _pressure_and_ratio(args)
    return Scene(n=args.n, pressure=pressure, stress_ratio=ratio, seed=args.seed,
                 boundary=args.boundary, dispersity=args.dispersity, ratio=args.ratio,
                 spread=args.spread, aspect=args.aspect, protocol=args.protocol,
                 contact_law=args.contact_law, gravity=args.gravity,
                 precision=getattr(args, "precision", "double"))


def jam_options(args) -> dict:
    opts = {}
    if args.ftol is not None:
        opts["ftol"] = args.ftol
    if args.ptol is not None:
        opts["ptol"] = args.ptol
    if getattr(args, "threads", None) is not None:
        opts["threads"] = args.threads
    opts["integrator"] = args.integrator
    return opts


def register(sub) -> None:
    p = sub.add_parser("pack", help="jam a packing at a target pressure and save it (.npz)")
    add_scene_arguments(p)
    p.add_argument("--threads", type=int, default=None,
                   help="threads for FIRE (default 1; same packing, faster from N ~ 4096 on free "
                        "cores)")
    p.add_argument("--out", required=True, help="output .npz file")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("--plot", metavar="FILE", help="save a picture of the packing")
    p.add_argument("--gsd", metavar="FILE", help="also export GSD (needs the gsd extra)")
    p.add_argument("--xyz", metavar="FILE", help="also export extended XYZ")
    p.add_argument("--lammps", metavar="FILE",
                   help="also export a LAMMPS data file, with its input script (the contact "
                        "law's pair style and coefficients) beside it as FILE's name with .in "
                        "for its extension")
    p.set_defaults(func=run)


def check_output_path(path, exts=(".npz",)) -> None:
    from packing import InputError

    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputError(f"output folder {folder!r} does not exist")
    if exts and os.path.splitext(path)[1].lower() not in exts:
        raise InputError(f"output file must end in {' or '.join(exts)}, got {path!r}")


def run(args) -> int:
    import packing
    from packing import InputError

    scene = scene_from_args(args)  # validates every option before any work
    opts = jam_options(args)
    check_output_path(args.out)  # every output path is checked before the jam
    if args.plot:
        check_output_path(args.plot, exts=(".png", ".pdf", ".svg"))
    if args.xyz:
        check_output_path(args.xyz, exts=(".xyz", ".extxyz"))
    if args.lammps:
        from packing import lammps

        check_output_path(args.lammps, exts=())
        if os.path.splitext(args.lammps)[1].lower() == ".in":
            raise InputError(f"--lammps FILE must not end in .in (its input script is written "
                             f"beside it with that extension), got {args.lammps!r}")
        lammps.check_scene(scene)
    if args.gsd:
        check_output_path(args.gsd, exts=(".gsd",))
        try:
            import gsd.hoomd  # noqa: F401
        except ImportError:
            raise InputError("--gsd needs the optional 'gsd' package: pip install 'hgrain[gsd]'") \
                from None
    p = packing.jam(scene, progress=not args.json, **opts)
    p.save(args.out)
    if args.gsd:
        p.to_gsd(args.gsd)
    if args.xyz:
        p.to_extxyz(args.xyz)
    if args.lammps:
        p.to_lammps_data(args.lammps)
    if args.plot:
        import matplotlib.pyplot as plt

        ax = p.plot()
        save_figure(ax.figure, args.plot)
        plt.close(ax.figure)
    s = p.summary()
    if args.json:
        emit_json(s)
    else:
        verdict = ("converged" if p.converged
                   else f"NOT converged ({p.status.value}): {p.message}")
        print(f"{verdict}: N={p.n} "
              f"phi={p.phi:.5f} p={p.pressure:.4e} steps={p.steps} residual={p.residual:.2e} "
              f"N_c={p.n_contacts} N'={p.n_backbone} rattlers={p.n_rattlers} "
              f"excess={p.excess} ({p.seconds:.1f} s) -> {args.out}")
        if p.wall_loads is not None and p.scene.stress_ratio != 1.0:
            sx, sy = p.scene.stress
            print(f"  wall loads per length: x walls {p.wall_loads[0]:.4e} "
                  f"{p.wall_loads[1]:.4e} (target {sx:.4e}), y walls {p.wall_loads[2]:.4e} "
                  f"{p.wall_loads[3]:.4e} (target {sy:.4e})")
        if s["stability"] is not None:
            print(f"  Hessian ({s['stability']['energy']}): {s['stability']['message']}")
        if len(p.stages) > 1:
            print("  stages: " + "; ".join(f"p={st.pressure:.0e} {st.steps} steps "
                                           f"{st.seconds:.1f} s" for st in p.stages))
    if not p.converged:
        log(f"hgrain pack: warning: not converged ({p.status.value}); the file was written "
            f"with converged=False")
        return 1
    return 0
