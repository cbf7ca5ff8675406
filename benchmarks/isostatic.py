"""Isostaticity study: φ, rattlers, ⟨z⟩ and the excess contacts of jammed packings vs pressure.

``python -m benchmarks.isostatic [--seeds 10] [--n 1024] [--fig docs/bench_isostatic.png]``

Reproduces the packing issue's "what it must show": N = 1024 bidisperse periodic packings over
seeds at p = 1e-2 … 1e-6 (all converged? mean φ, backbone ⟨z⟩, rattler fraction, excess) with
the fitted exponent of excess ∝ p^a over the pressures where p·N² ≫ 1 (Goodrich et al. 2012
expect a = 1/2); N = 256 at p = 1e-7 (excess 0 for most seeds); and bisection vs enthalpy on φ
for the same seeds.  The figure (``--fig``, drawn after the tables) shows the mean excess
against p with the fitted power law, ⟨z⟩ − 4 and the seconds per packing.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import packing
from benchmarks._report import add_figure_option, guide, header, table, write_figure


def fit_exponent(ps, excess):
    """Least-squares slope of log(mean excess) against log p."""
    x = np.log(np.asarray(ps, float))
    y = np.log(np.asarray(excess, float))
    a, b = np.polyfit(x, y, 1)
    return float(a)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--n", type=int, default=1024)
    add_figure_option(ap, "isostatic")
    args = ap.parse_args(argv)
    print(header("hgrain isostaticity study", n=args.n, seeds=args.seeds))
    packing.jam(packing.Scene(n=16, seed=0))
    t0 = time.perf_counter()
    pressures = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6]
    rows = []
    mean_excess = {}
    for pt in pressures:
        got = [packing.jam(packing.Scene(n=args.n, pressure=pt, seed=s))
               for s in range(1, args.seeds + 1)]
        phi = np.array([p.phi for p in got])
        ex = np.array([p.excess for p in got])
        rat = np.array([p.n_rattlers / p.n for p in got])
        z = np.array([p.z_backbone for p in got])
        mean_excess[pt] = ex.mean()
        rows.append([pt, sum(p.converged for p in got), len(got), phi.mean(),
                     phi.std(ddof=1) / math.sqrt(len(got)), phi.min(), phi.max(), z.mean(),
                     100 * rat.mean(), ex.mean(), ex.min(), ex.max(),
                     np.mean([p.seconds for p in got])])
        print(f"  p={pt:.0e} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"\n1. N = {args.n}, periodic, 50:50 bidisperse 1.4, {args.seeds} seeds per pressure")
    print(table(rows, [("p_t", "{:.0e}"), ("conv", "{}"), ("of", "{}"), ("<phi>", "{:.5f}"),
                       ("sem", "{:.5f}"), ("min", "{:.4f}"), ("max", "{:.4f}"),
                       ("<z>bb", "{:.4f}"), ("ratt%", "{:.2f}"), ("<excess>", "{:.1f}"),
                       ("min", "{}"), ("max", "{}"), ("s/packing", "{:.1f}")]))
    pressure_rows = rows
    fit_p = [p for p in pressures if p * args.n ** 2 >= 10 and mean_excess[p] > 0]
    a = fit_exponent(fit_p, [mean_excess[p] for p in fit_p])
    print(f"\nfitted excess ∝ p^a over p in {fit_p} (p·N² ≥ 10): a = {a:.3f} "
          f"(Goodrich, Liu, Nagel 2012: 1/2)")

    got = [packing.jam(packing.Scene(n=256, pressure=1e-7, seed=s))
           for s in range(1, args.seeds + 1)]
    ex = [p.excess for p in got]
    print(f"\n2. N = 256, p = 1e-7: converged {sum(p.converged for p in got)}/{len(got)}, "
          f"excess per seed {ex}, isostatic (excess 0) in {ex.count(0)}/{len(ex)}")

    rows = []
    nb = 256
    phis = {"enthalpy": [], "bisection": []}
    for s in range(1, args.seeds + 1):
        for proto in phis:
            p = packing.jam(packing.Scene(n=nb, pressure=1e-4, seed=s, protocol=proto))
            phis[proto].append(p.phi)
            rows.append([s, proto, p.message[:20], p.steps, p.seconds, p.phi, p.pressure])
    print(f"\n3. bisection vs enthalpy, N = {nb}, p = 1e-4, same seeds")
    print(table(rows, [("seed", "{}"), ("protocol", "{}"), ("status", "{}"), ("steps", "{}"),
                       ("seconds", "{:.2f}"), ("phi", "{:.5f}"), ("p", "{:.4e}")]))
    e, b = np.array(phis["enthalpy"]), np.array(phis["bisection"])
    d = b - e
    print(f"   <phi> enthalpy {e.mean():.5f} ± {e.std(ddof=1) / math.sqrt(len(e)):.5f}, "
          f"bisection {b.mean():.5f} ± {b.std(ddof=1) / math.sqrt(len(b)):.5f}; "
          f"paired difference {d.mean():+.5f} ± {d.std(ddof=1) / math.sqrt(len(d)):.5f}")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    figure(args.fig, pressure_rows, fit_p, a, n=args.n, seeds=args.seeds)


# columns of a pressure row of table 1
_PT, _PHI, _Z, _RATT, _EX, _EXMIN, _EXMAX, _SEC = 0, 3, 7, 8, 9, 10, 11, 12


def figure(path, rows, fit_p, a, n, seeds):
    """Write the isostaticity figure from the rows of table 1 and the fitted exponent.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    rows : list of list
        Table 1 rows: p_t, converged, of, <phi>, sem, min, max, <z>bb, rattler %, <excess>,
        min, max, seconds per packing.
    fit_p : list of float
        The pressures the exponent was fitted over.
    a : float
        Fitted exponent of excess ∝ p^a.
    n, seeds : int
        Disks per packing and seeds per pressure (for the titles).
    """
    return write_figure(path, _draw, rows, fit_p, a, n, seeds)


def _draw(plt, rows, fit_p, a, n, seeds):
    r = np.array([[x[_PT], x[_EX], x[_EXMIN], x[_EXMAX], x[_Z], x[_SEC]] for x in rows],
                 dtype=float)
    p = r[:, 0]
    fig, (ax_ex, ax_z, ax_t) = plt.subplots(1, 3, figsize=(13.5, 4.2))
    pos = r[:, 1] > 0
    ax_ex.errorbar(p[pos], r[pos, 1], yerr=[r[pos, 1] - r[pos, 2], r[pos, 3] - r[pos, 1]],
                   fmt="o", capsize=3, label=f"mean over {seeds} seeds (bars: min, max)")
    fit = [k for k in range(len(p)) if p[k] in set(fit_p) and r[k, 1] > 0]
    if len(fit) >= 2:
        x, y = np.log(p[fit]), np.log(r[fit, 1])
        b = float(np.mean(y - a * x))
        xs = np.geomspace(p[fit].min(), p[fit].max(), 20)
        ax_ex.plot(xs, np.exp(b) * xs ** a, "-", color="C3",
                   label=f"fit: excess ∝ p^{a:.3f} (p·N² ≥ 10)")
        guide(ax_ex, xs, 0.5, (xs[-1], np.exp(b) * xs[-1] ** a),
              "guide ∝ p^1/2 (Goodrich et al. 2012)")
    ax_ex.set_xscale("log")
    ax_ex.set_yscale("log")
    ax_ex.set_xlabel("target pressure p_t (reduced units, ε = d = 1)")
    ax_ex.set_ylabel("excess contacts N_c − N_c,iso")
    ax_ex.set_title(f"excess vs p, N = {n}")
    ax_ex.legend(fontsize=7)
    dz = r[:, 4] - 4.0
    ax_z.loglog(p[dz > 0], dz[dz > 0], "s-")
    ax_z.set_xlabel("target pressure p_t")
    ax_z.set_ylabel("backbone <z> − 4 (contacts per disk)")
    ax_z.set_title(f"distance from isostaticity, N = {n}")
    ax_t.loglog(p, r[:, 5], "d-")
    ax_t.set_xlabel("target pressure p_t")
    ax_t.set_ylabel("wall time per packing (s)")
    ax_t.set_title(f"cost of a jammed packing, N = {n}")
    for ax in (ax_ex, ax_z, ax_t):
        ax.grid(alpha=0.3, which="both")
        ax.invert_xaxis()  # towards jamming to the right
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
