"""``hgrain refine FILE --out OUT``: a packing's positions refined in double-double."""

from __future__ import annotations

from hgrain.commands._common import emit_json, log


def register(subparsers):
    p = subparsers.add_parser(
        "refine", help="refine a packing's positions in double-double at its contact network",
        description="Refine the positions of a packing file (.npz) in double-double at its "
                    "fixed contact network (packing.refine: periodic or walled, no gravity), "
                    "optionally with the box or both pistons moved to a target pressure "
                    "first, and save the refined packing with its low parts (file format 3).")
    p.add_argument("file", metavar="FILE", help="packing file (.npz)")
    p.add_argument("--out", required=True, help="output .npz file (written only where the "
                                                "refinement kept the network)")
    p.add_argument("--target", type=float, default=1e-20,
                   help="max|F|/<f> to reach, in (0, 1) (default 1e-20)")
    p.add_argument("--pressure", type=float, default=None,
                   help="move the box (periodic) or both pistons (walls) to this pressure "
                        "first (default: hold them where the file has them)")
    p.add_argument("--max-iter", type=int, default=30,
                   help="Newton steps at the final box, at most (default 30)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    import packing
    from hgrain.commands.pack import check_output_path
    from packing import Packing, RefineStatus

    check_output_path(args.out)
    pk = Packing.load(args.file)
    r = packing.refine(pk, target=args.target, max_iter=args.max_iter, pressure=args.pressure)
    kept = r.status not in (RefineStatus.NETWORK_CHANGED, RefineStatus.UNSUPPORTED)
    out = dict(file=args.file, out=args.out if kept else None, status=r.status.value,
               message=r.message, residual_start=r.residual_start, residual=r.residual,
               iterations=r.iterations, seconds=r.seconds, pressure=r.pressure,
               stress_error=r.stress_error, box=list(r.box),
               wall_loads=None if r.wall_loads is None else [float(w) for w in r.wall_loads])
    if kept:
        q = r.packing
        q.save(args.out)
        out.update(converged=bool(q.converged), verdict=q.status.value, verdict_message=q.message)
    if args.json:
        emit_json(out)
    else:
        log(f"{args.file}: {r.message}")
        if kept:
            log(f"saved {args.out}: verdict {q.status.value} ({q.message})")
    if not kept:
        log(f"hgrain refine: {r.message}; nothing written")
        return 1
    return 0
