"""``hgrain demo``: the whole chain on a small default ensemble, into a report folder.

Jam an ensemble of near-isostatic packings (packing.ensemble; p = 1e-6 by default), solve the
forces of each from geometry (forces), pool P(f), the fabric and the layer loads (stats), solve
the recursion four ways -- fabric {isotropic, the packings' own Z = 4 angle sets} x weighting
{sampled, matched} -- and compare each with the packings' Z = 4 forces with the data's noise
floor (entropy.theory_table), and run the H-theorem check (entropy).  Writes figures and
``summary.json`` to the report folder.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np

from hgrain.commands._common import log, save_figure


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the whole chain on a small default ensemble")
    p.add_argument("--out", default="hgrain-demo", help="report folder (default ./hgrain-demo)")
    p.add_argument("--n", type=int, default=1024, help="disks per packing (default 1024)")
    p.add_argument("--count", type=int, default=6, help="packings (default 6)")
    p.add_argument("--pressure", type=float, default=1e-6,
                   help="target pressure (default 1e-6: near isostatic, as the theory assumes)")
    p.add_argument("--samples", type=int, default=2_000_000,
                   help="recursion samples per iteration (default 2e6)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes that jam the packings (default: the usable cores)")
    p.add_argument("--contact-law", default="harmonic",
                   help="harmonic (default, O'Hern et al. 2003 / jax-md), hertz, harmonic_scaled "
                        "or hertz_scaled (docs/physics.md section 2)")
    p.add_argument("--integrator", default=None,
                   help="FIRE's form: verlet (default; a step from each stage's stiffest mode, "
                        "1.7-2.6x fewer steps) or euler (FIRE 2.0 as published; the default "
                        "and only form under bisection)")
    p.set_defaults(func=run)


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import packing

    _check(args)
    scene = packing.Scene(n=args.n, pressure=args.pressure, contact_law=args.contact_law)
    out = args.out
    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter()
    summary = {}
    pks = _pack(args, scene, out, summary)
    sols = _solve(pks, out, summary)
    _statistics(sols, out, summary)
    table = _recursion(args, sols, out, summary)
    hc = _htheorem(sols, table, out, summary)
    _figure(pks[0].plot(contacts=True).figure, out, "packing.png")
    summary["seconds"] = time.perf_counter() - t0
    _write_summary(summary, out)
    cmp_iso = table.cell("isotropic", "sampled").comparison
    cmp_own = table.cell("packings", "matched").comparison
    print(f"hgrain demo: {len(pks)} packings N={scene.n} p={scene.pressure:g}; forces "
          f"{sols[0].status.value}; KS(theory, Z=4) = {cmp_iso.ks:.3f} isotropic sampled, "
          f"{cmp_own.ks:.3f} own fabric matched (floor {table.ks_floor:.3f}); dH/dx "
          f"consistent with 0: {hc.bulk.consistent_with_zero}; report in {out}/ "
          f"({summary['seconds']:.0f} s)")
    print("\n".join(table.lines()))
    return 0


def _check(args) -> None:
    """Refuse bad options before any work."""
    import packing
    from entropy.htests.check import MIN_PACKINGS
    from packing.validation import InputError, choice

    if args.count < MIN_PACKINGS:
        # refused before any work: the H check's jackknife needs this many packings
        raise InputError(f"--count must be >= {MIN_PACKINGS} (the H check needs jackknife error "
                         f"bars over packings), got {args.count}")
    if args.samples < 100_000:
        raise InputError(f"--samples must be >= 100000, got {args.samples}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.integrator is not None:
        choice("--integrator", args.integrator, packing.INTEGRATORS)


def _figure(fig, out, name) -> None:
    """Save a figure into the report folder and close it."""
    import matplotlib.pyplot as plt

    save_figure(fig, os.path.join(out, name))
    plt.close(fig)


def _pack(args, scene, out, summary):
    """[1/5] The ensemble, jammed into ``out/packings``; its converged members."""
    import packing
    from packing.validation import InputError

    log(f"[1/5] jamming {args.count} packings of N={scene.n} at p={scene.pressure:g}")
    ens = packing.ensemble(scene, range(1, args.count + 1), os.path.join(out, "packings"),
                           workers=args.workers, integrator=args.integrator)
    if not ens.ok:
        log(f"      {len(ens.failed)} packings failed: " +
            "; ".join(f"seed {f.seed}: {f.reason}" for f in ens.failed))
    pks = list(packing.iter_packings(ens.files(), converged_only=True))
    if len(pks) < 2:
        raise InputError("fewer than 2 packings converged; nothing to analyse")
    summary["packings"] = [p.summary() for p in pks]
    log(f"      phi = {np.mean([p.phi for p in pks]):.5f}, excess = "
        f"{[p.excess for p in pks]}, rattlers = {[p.n_rattlers for p in pks]}")
    return pks


def _solve(pks, out, summary):
    """[2/5] The contact forces of every packing from its geometry."""
    import forces
    from forces.plot import draw_force_chains

    log("[2/5] contact forces from geometry")
    sols = [forces.solve_forces(forces.contact_network(p)) for p in pks]
    summary["forces"] = [dict(status=s.status.value, null_dim=s.null_dim, residual=s.residual,
                              condition=s.condition, n_tensile=s.n_tensile,
                              rel_diff_contact_law=s.rel_diff_contact_law) for s in sols]
    log(f"      status {[s.status.value for s in sols]}, max residual "
        f"{max(s.residual for s in sols):.1e}, condition <= {max(s.condition for s in sols):.1e}")
    _figure(draw_force_chains(sols[0].network, sols[0]).figure, out, "force_chains.png")
    return sols


def _statistics(sols, out, summary) -> None:
    """[3/5] P(f) of the backbone and of the Z = 4 grains, and the layer loads."""
    import matplotlib.pyplot as plt

    import stats
    from stats import plot as splot

    log("[3/5] statistics: P(f), fabric, layer loads")
    allf = np.concatenate([s.backbone_forces / s.backbone_forces.mean() for s in sols])
    # Z = 4 forces pooled raw and shown in units of their own pooled mean (normalize="mean"),
    # as compare_pf compares them with the theory
    z4 = np.concatenate([stats.contact_populations(s.network, s, population="z4").forces
                         for s in sols])
    dists = [stats.force_distribution(allf, normalize="mean", bins=40, range=(0, 6)),
             stats.force_distribution(z4, normalize="mean", bins=40, range=(0, 6))]
    ly = stats.layer_loads(sols[0].network, sols[0], axis="x", n_layers=100)
    summary["stats"] = dict(f2_ratio_all=dists[0].ratio, f2_ratio_z4=dists[1].ratio,
                            layer_load_max_rel_dev=ly.max_rel_dev)
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
    splot.force_distribution(dists, ax=axs[0], labels=["all backbone", "Z = 4 grains"])
    splot.layer_loads(ly, ax=axs[1])
    _figure(fig, out, "statistics.png")
    log(f"      <f^2>/<f>^2 = {dists[0].ratio:.3f} (all), {dists[1].ratio:.3f} (Z = 4); "
        f"layer load max rel. deviation {ly.max_rel_dev:.1e}")


def _recursion(args, sols, out, summary):
    """[4/5] The four theories against the Z = 4 grains (entropy.theory_table)."""
    from entropy.plot import plot_table
    from entropy.table import theory_table

    log("[4/5] recursion: fabric {isotropic, own} x weighting {sampled, matched} vs Z = 4")
    table = theory_table(sols, samples=args.samples, seed=1, progress=True)
    summary["recursion"] = dict(
        table=table.summary(), isotropic=table.cell("isotropic", "sampled").result.summary(),
        own_fabric=table.cell("packings", "matched").result.summary())
    _figure(plot_table(table), out, "pf_theory_vs_packings.png")  # Z = 4 forces / their mean
    return table


def _htheorem(sols, table, out, summary):
    """[5/5] H_j across layers and the dH/dx = 0 tests."""
    import matplotlib.pyplot as plt

    import entropy
    from stats import plot as splot

    log("[5/5] H theorem: H_j across layers")
    hc = entropy.check_htheorem(sols, recursion=table.cell("isotropic", "sampled").result)
    summary["htheorem"] = hc.summary()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    splot.layer_entropy(hc.layers, ax=ax)
    _figure(fig, out, "h_layers.png")
    b = hc.bulk
    log(f"      dH/dx = {b.slope:+.2e} [{b.slope_ci[0]:+.2e}, {b.slope_ci[1]:+.2e}], "
        f"constancy p = {b.pvalue:.2f}: consistent with 0: {b.consistent_with_zero}")
    return hc


def _write_summary(summary, out) -> None:
    """``summary.json``, written atomically."""
    from hgrain.commands._common import _plain
    from packing.atomic import atomic_path

    with atomic_path(os.path.join(out, "summary.json")) as tmp:
        with open(tmp, "w") as fh:
            json.dump(_plain(summary), fh, indent=2)
