"""Isostaticity study: φ, rattlers, ⟨z⟩ and the excess contacts of jammed packings vs pressure.

``python -m benchmarks.isostatic [--seeds 10] [--n 1024]``

Reproduces the packing issue's "what it must show": N = 1024 bidisperse periodic packings over
seeds at p = 1e-2 … 1e-6 (all converged? mean φ, backbone ⟨z⟩, rattler fraction, excess) with
the fitted exponent of excess ∝ p^a over the pressures where p·N² ≫ 1 (Goodrich et al. 2012
expect a = 1/2); N = 256 at p = 1e-7 (excess 0 for most seeds); and bisection vs enthalpy on φ
for the same seeds.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import packing
from benchmarks._report import header, table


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
            rows.append([s, proto, p.status[:20], p.steps, p.seconds, p.phi, p.pressure])
    print(f"\n3. bisection vs enthalpy, N = {nb}, p = 1e-4, same seeds")
    print(table(rows, [("seed", "{}"), ("protocol", "{}"), ("status", "{}"), ("steps", "{}"),
                       ("seconds", "{:.2f}"), ("phi", "{:.5f}"), ("p", "{:.4e}")]))
    e, b = np.array(phis["enthalpy"]), np.array(phis["bisection"])
    d = b - e
    print(f"   <phi> enthalpy {e.mean():.5f} ± {e.std(ddof=1) / math.sqrt(len(e)):.5f}, "
          f"bisection {b.mean():.5f} ± {b.std(ddof=1) / math.sqrt(len(b)):.5f}; "
          f"paired difference {d.mean():+.5f} ± {d.std(ddof=1) / math.sqrt(len(d)):.5f}")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
