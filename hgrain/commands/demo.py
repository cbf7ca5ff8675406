"""``hgrain demo``: the main job on a built-in default, written to a report folder."""

from __future__ import annotations

import json
import os
import time

from hgrain.commands._common import log, save_figure


def register(sub) -> None:
    p = sub.add_parser("demo", help="jam a small default packing and write a report folder")
    p.add_argument("--out", default="hgrain-demo", help="report folder (default ./hgrain-demo)")
    p.add_argument("--n", type=int, default=512, help="disks per packing (default 512)")
    p.add_argument("--pressure", type=float, default=1e-5, help="target pressure (default 1e-5)")
    p.add_argument("--seed", type=int, default=1, help="seed (default 1)")
    p.set_defaults(func=run)


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import packing
    from packing._atomic import atomic_path

    scene = packing.Scene(n=args.n, pressure=args.pressure, seed=args.seed)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    log(f"[1] jamming N={scene.n} bidisperse disks at p={scene.pressure:g} (seed {scene.seed})")
    p = packing.jam(scene, progress=True)
    p.save(os.path.join(args.out, "packing.npz"))
    summary = {"packing": p.summary()}
    log(f"    {p.status}: phi={p.phi:.5f} p={p.pressure:.3e} steps={p.steps} "
        f"N_c={p.n_contacts} N'={p.n_backbone} rattlers={p.n_rattlers} excess={p.excess} "
        f"({p.seconds:.1f} s)")
    ax = p.plot(contacts=True)
    save_figure(ax.figure, os.path.join(args.out, "packing.png"))
    plt.close(ax.figure)

    summary["seconds"] = time.perf_counter() - t0
    with atomic_path(os.path.join(args.out, "summary.json")) as tmp:
        with open(tmp, "w") as fh:
            json.dump(summary, fh, indent=2, default=float)
    print(f"hgrain demo: report written to {args.out}/ (packing.png, summary.json) "
          f"in {summary['seconds']:.1f} s")
    return 0 if p.converged else 1
