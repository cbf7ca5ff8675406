"""H-check benchmark: error bars of H_j and of dH/dx against ensemble size, and their cost.

``python -m benchmarks.hcheck --ensemble DIR [--sizes 3 5 10]``

Uses the first k packings of an ensemble folder (``hgrain ensemble``) for each k, runs
:func:`entropy.check_htheorem` and prints the median per-layer error of H, the slope's standard
error, the constancy p-value and the wall time — what a tighter test of dH/dx = 0 costs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._report import header, table


def main(argv=None):
    import entropy
    import packing

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ensemble", required=True, help="folder of packing files")
    ap.add_argument("--sizes", type=int, nargs="+", default=[3, 5, 10])
    args = ap.parse_args(argv)
    pks = list(packing.iter_packings([args.ensemble], converged_only=True))
    print(header("hgrain H-check error against ensemble size", ensemble=args.ensemble,
                 packings=f"{len(pks)} (N = {pks[0].n}, p = {pks[0].pressure:.1e})"))
    rows = []
    for k in args.sizes:
        if k > len(pks) or k < 2:
            continue
        t0 = time.perf_counter()
        hc = entropy.check_htheorem(pks[:k])
        dt = time.perf_counter() - t0
        b = hc.bulk
        rows.append([k, b.x.size, float(np.median(b.h_err)), b.mean_err, b.slope, b.slope_err,
                     b.pvalue, b.consistent_with_zero, dt])
        print(f"  {k} packings: {dt:.1f} s", flush=True)
    print(table(rows, [("packings", "{}"), ("layers", "{}"), ("median H_err", "{:.3f}"),
                       ("mean H err", "{:.4f}"), ("dH/dx", "{:+.2e}"), ("slope err", "{:.1e}"),
                       ("chi2 p", "{:.2f}"), ("consistent", "{}"), ("seconds", "{:.1f}")]))


if __name__ == "__main__":
    main()
