"""Jamming exponents where they are defined: packings below the double-precision floor, windows
above the finite-size scale of each N, and the finite-size collapse across N as the estimator.

``python -m benchmarks.collapse --data DIR [--sizes 256 512 1024 2048 4096]
[--count 1000 750 450 170 41] [--pressure 1e-10] [--boot 200] [--workers 1]
[--fig docs/bench_collapse.png]``

Ensembles ``DIR/dd-{N}`` of periodic bidisperse packings at ``--pressure`` with
``Scene(precision="double-double")`` (jammed by FIRE above the floor and decompressed in
double-double, :func:`packing.decompress`), made with :func:`packing.ensemble` where missing
(resumable).  Per packing the forces are solved from geometry (:func:`stats.packing_sample`).
Printed: per N the cost, the precision (the largest force error), the finite-size scale
f* = (count per packing)^(−1/(1+θ)) of the extended and the localized forces (θ mean-field), and
the decades from the localized f* to the collapse's cap (the range a power law has); per N the
exponents of the window rule (:func:`stats.criticality`) with its default floors and with the
finite-size floor (``per_packing=1``: no window below the force where a packing holds one
sample, over one decade of the cumulative distribution, all that is left above it); and the
exponents of the collapse (:func:`stats.jamming.size_collapse`) of the extended forces, the
localized forces and the gaps across all N, with 95 % bootstrap intervals over packings, beside
the mean-field values; then the collapse of each pair of adjacent sizes and of all but the
smallest, whose drift with N shows the corrections to scaling; each collapse with its cap
moved (forces 0.3 … 0.01 ⟨f⟩, gaps h = 0.01 … 3·10⁻⁴: an effective exponent moves with it);
and the mean-field relations γ(2 + θ_e) = 1 and θ_ℓ = 1 − 2γ on the collapse exponents, per
bootstrap resample.  Figure: the collapsed curves.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure

MEAN_FIELD = {"extended": 0.42311, "localized": 0.17462, "gaps": 0.41269}
#: the collapse's cap on the values: forces a decade below the mean, gaps a hundredth of σ
CAPS = {"extended": 0.1, "localized": 0.1, "gaps": 0.01}
#: the window rule per N: its default floors (2 decades of the cumulative distribution), and
#: with the finite-size floor (one sample per packing), where only one decade is left
PER_N = [("default floors", {}),
         ("finite-size floor, 1 decade", {"per_packing": 1.0, "decades": 1.0})]


def _ensemble(data, n, count, pressure, workers):
    import packing

    out = os.path.join(data, f"dd-{n}")
    t0 = time.perf_counter()
    scene = packing.Scene(n=n, pressure=pressure, precision="double-double")
    packing.ensemble(scene, range(count), out, workers=workers, progress=False)
    return out, time.perf_counter() - t0


def _samples(out, count):
    import packing
    import stats

    t0 = time.perf_counter()
    got, skipped = [], 0
    for p in list(packing.iter_packings(out))[:count]:
        if not p.converged:
            skipped += 1
            continue
        got.append(stats.packing_sample(p))
    return got, skipped, time.perf_counter() - t0


def _ci(v, ci):
    return f"{v:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]" if math.isfinite(v) else "-"


def _jam_seconds(out):
    import json

    with open(os.path.join(out, "manifest.json")) as fh:
        members = json.load(fh).get("members", {})
    secs = [m["seconds"] for m in members.values() if m.get("seconds") is not None]
    return float(np.mean(secs)) if secs else math.nan


def main(argv=None):
    import stats

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="folder of the ensembles (created)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024, 2048, 4096])
    ap.add_argument("--count", type=int, nargs="+", default=[1000, 750, 450, 170, 41])
    ap.add_argument("--pressure", type=float, default=1e-10)
    ap.add_argument("--boot", type=int, default=200)
    ap.add_argument("--workers", type=int, default=1)
    add_figure_option(ap, "collapse")
    args = ap.parse_args(argv)
    if len(args.count) != len(args.sizes):
        ap.error("--count needs one number per size")
    os.makedirs(args.data, exist_ok=True)
    print(header("hgrain: jamming exponents from the finite-size collapse",
                 runs=f"N {args.sizes}, packings {args.count}, p {args.pressure:g}, "
                      f"double-double, bootstrap {args.boot}"), flush=True)
    ens, rows = {}, []
    for n, count in zip(args.sizes, args.count):
        out, wall = _ensemble(args.data, n, count, args.pressure, args.workers)
        got, skipped, t_an = _samples(out, count)
        ens[n] = got
        f_star = {kind: np.mean([getattr(s, kind).size for s in got])
                  ** (-1 / (1 + MEAN_FIELD[kind])) for kind in ("extended", "localized")}
        rows.append([n, len(got), skipped, _jam_seconds(out), t_an / max(len(got), 1),
                     max(s.precision for s in got), f_star["extended"], f_star["localized"],
                     math.log10(CAPS["localized"] / f_star["localized"]),
                     float(np.mean([s.pressure for s in got]))])
        print(f"  N = {n}: {len(got)} packings ({skipped} left out), {wall:.0f} s to make, "
              f"{t_an:.0f} s to solve", flush=True)
    print()
    print("1. Ensembles")
    print(table(rows, [("N", "{}"), ("packings", "{}"), ("left out", "{}"),
                       ("jam s/pk", "{:.2f}"), ("solve s/pk", "{:.3f}"),
                       ("largest force error", "{:.1e}"), ("f* (extended)", "{:.1e}"),
                       ("f* (localized)", "{:.1e}"), ("decades f*-cap (loc)", "{:.2f}"),
                       ("p", "{:.3g}")]))
    per_n = []
    for n in args.sizes:
        for label, kw in PER_N:
            try:
                c = stats.criticality(ens[n], n_boot=args.boot, **kw)
            except stats.InputError as exc:
                per_n.append([n, label, f"no fit: {str(exc)[:60]}", "", "", "", "", ""])
                continue
            per_n.append([n, label, _ci(c.theta_e, c.theta_e_ci),
                          f"{c.extended.x_lo:.2g}-{c.extended.x_hi:.2g}",
                          _ci(c.theta_l, c.theta_l_ci),
                          f"{c.localized.x_lo:.2g}-{c.localized.x_hi:.2g}",
                          _ci(c.gamma, c.gamma_ci), f"{c.gaps.x_lo:.2g}-{c.gaps.x_hi:.2g}"])
    print("\n2. Per N: the window rule (95 % bootstrap over packings)")
    print(table(per_n, [("N", "{}"), ("floors", "{}"), ("theta_e", "{}"), ("window", "{}"),
                        ("theta_l", "{}"), ("window", "{}"), ("gamma", "{}"),
                        ("window", "{}")]))
    coll, crows = {}, []
    for kind in ("extended", "localized", "gaps"):
        c = stats.jamming.size_collapse(ens, kind=kind, v_hi=CAPS[kind], n_boot=args.boot)
        coll[kind] = c
        lo, hi = c.exponent_ci
        crows.append([kind, _ci(c.exponent, c.exponent_ci), f"{(hi - lo) / 2:.3f}",
                      MEAN_FIELD[kind], "inside" if lo <= MEAN_FIELD[kind] <= hi else "outside",
                      f"{c.x_range[0]:.2g}-{c.x_range[1]:.2g}", f"{max(c.floors):.1e}",
                      "/".join(f"{b:.2g}" for b in c.below_floor), f"{c.mismatch:.2g}"])
    print("\n3. The collapse across N (theta_e, theta_l from the forces, gamma from the gaps)")
    print(table(crows, [("sample", "{}"), ("exponent [95 %]", "{}"), ("half width", "{}"),
                        ("mean field", "{:.5f}"), ("mean field is", "{}"),
                        ("x = v N^(1/alpha) range", "{}"), ("floor", "{}"),
                        ("below floor per packing", "{}"), ("spread ln x", "{}")]))
    print("\n4. Corrections to scaling: the collapse of adjacent sizes, and without the smallest")
    print(table(_pairs(ens, args.sizes, args.boot),
                [("sizes", "{}"), ("theta_e", "{}"), ("theta_l", "{}"), ("gamma", "{}")]))
    print("\n5. The exponents against the cap: the range moved toward 0")
    print(table(_caps(ens, args.sizes, args.boot),
                [("sample", "{}"), ("cap", "{:g}"), ("sizes", "{}"), ("exponent [95 %]", "{}"),
                 ("x range", "{}")]))
    print("\n6. The mean-field relations on the collapse exponents (paired bootstrap)")
    print(table(_relations(coll), [("relation", "{}"), ("mean field", "{}"),
                                   ("measured [95 %]", "{}")]))
    figure(args.fig, ens, coll)


#: table 5: the caps of each sample, from above the default down to where the smallest N still
#: collapses (forces in ⟨f⟩, gaps in σ)
CAP_SERIES = {"extended": (0.3, 0.1, 0.03, 0.01), "localized": (0.3, 0.1, 0.03, 0.01),
              "gaps": (0.01, 3e-3, 1e-3, 3e-4)}


def _caps(ens, sizes, n_boot):
    """Rows of table 5: the collapse of all sizes and of the largest two at each cap.  An
    exponent that moves as the cap comes down is an effective exponent of its range, not the
    asymptote."""
    import stats

    rows = []
    for kind, caps in CAP_SERIES.items():
        for cap in caps:
            for group in (tuple(sizes), tuple(sizes[-2:])):
                try:
                    c = stats.jamming.size_collapse({n: ens[n] for n in group}, kind=kind,
                                                    v_hi=cap, n_boot=n_boot)
                    rows.append([kind, cap, "/".join(map(str, group)),
                                 _ci(c.exponent, c.exponent_ci),
                                 f"{c.x_range[0]:.2g}-{c.x_range[1]:.2g}"])
                except stats.InputError:
                    rows.append([kind, cap, "/".join(map(str, group)), "no collapse", ""])
    return rows


def _relations(coll):
    """Rows of table 6: γ(2 + θ_e) (mean field 1; marginal stability against extended modes
    needs ≥ 1) and 1 − 2γ − θ_ℓ (mean field 0), per bootstrap resample
    (:func:`stats.jamming.relations`)."""
    import stats

    rel = stats.jamming.relations(coll["extended"], coll["localized"], coll["gaps"])
    return [["gamma (2 + theta_e)", "1 (>= 1 stable)", _ci(rel.stability, rel.stability_ci)],
            ["1 - 2 gamma - theta_l", "0", _ci(rel.buckling, rel.buckling_ci)]]


def _pairs(ens, sizes, n_boot):
    """Rows of table 4: the collapse of each pair of adjacent sizes, and of all but the
    smallest sizes (each set of three or more that leaves out one more): an exponent that
    drifts with N is a correction to scaling the all-N collapse averages over."""
    import stats

    groups = [tuple(sizes[k:k + 2]) for k in range(len(sizes) - 1)]
    groups += [tuple(sizes[k:]) for k in range(1, len(sizes) - 2)]
    rows = []
    for group in groups:
        row = ["/".join(map(str, group))]
        for kind in ("extended", "localized", "gaps"):
            try:
                c = stats.jamming.size_collapse({n: ens[n] for n in group}, kind=kind,
                                                v_hi=CAPS[kind], n_boot=n_boot)
                row.append(_ci(c.exponent, c.exponent_ci))
            except stats.InputError:
                row.append("no collapse")
        rows.append(row)
    return rows


def figure(path, ens, coll):
    """Write the collapsed curves n_N(x) of each sample.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    ens : dict of int to list of PackingSample
    coll : dict of str to SizeCollapse
    """
    return write_figure(path, _draw, ens, coll)


def _draw(plt, ens, coll):
    from stats.jamming.collapse import collapsed_curves

    kinds = list(coll)
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.0 * len(kinds), 3.6))
    axes = np.atleast_1d(axes)
    for ax, kind in zip(axes, kinds):
        c = coll[kind]
        curves = collapsed_curves(ens, c)
        for k, (n, (x, y)) in enumerate(curves.items()):
            ax.loglog(x, y, "-", color=f"C{k}", lw=1, label=f"N = {n}")
        x0, x1 = c.x_range
        xs = np.geomspace(x0, x1, 20)
        mf = 1.0 + MEAN_FIELD[kind] if kind != "gaps" else 1.0 - MEAN_FIELD[kind]
        mid = np.sqrt(x0 * x1)
        ymid = np.exp(np.mean([np.interp(np.log(mid), np.log(x), np.log(y))
                               for x, y in curves.values()]))
        ax.loglog(xs, ymid * (xs / mid) ** mf, "k--", lw=1, label="mean-field slope")
        ax.axvspan(x0, x1, color="0.9", zorder=0)
        ax.set_xlabel("x = value N^(1/alpha)")
        ax.set_ylabel("count per packing below")
        ax.set_title(f"{kind}: {c.exponent:.3f} [{c.exponent_ci[0]:.3f}, "
                     f"{c.exponent_ci[1]:.3f}]", fontsize=8)
        ax.legend(fontsize=6, loc="upper left")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
