"""H-check benchmark: error bars of H_j and of dH/dx against ensemble size, and their cost.

``python -m benchmarks.hcheck --ensemble DIR [--sizes 5 7 10] [--fig docs/bench_hcheck.png]``

Uses the first k packings of an ensemble folder (``hgrain ensemble``) for each k, runs
:func:`entropy.check_htheorem` and prints the median per-layer error of H, the slope's standard
error, the constancy p-value and the wall time — what a tighter test of dH/dx = 0 costs.
Sizes below :data:`entropy.htests.check.MIN_PACKINGS` (5), which the check refuses, are skipped.
The figure (``--fig``, drawn after the table) shows dH/dx with its error bar, the error bars
and the seconds against the packings used.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._report import add_figure_option, guide, header, table, tidy_log, write_figure


def main(argv=None):
    import entropy
    import packing

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ensemble", required=True, help="folder of packing files")
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 7, 10])
    add_figure_option(ap, "hcheck")
    args = ap.parse_args(argv)
    from entropy.htests.check import MIN_PACKINGS

    pks = list(packing.iter_packings([args.ensemble], converged_only=True))
    print(header("hgrain H-check error against ensemble size", ensemble=args.ensemble,
                 packings=f"{len(pks)} (N = {pks[0].n}, p = {pks[0].pressure:.1e})"))
    if len(pks) >= MIN_PACKINGS:  # compile / load the kernels outside the timings
        t0 = time.perf_counter()
        entropy.check_htheorem(pks[:MIN_PACKINGS])
        print(f"  warm-up on {MIN_PACKINGS} packings (not timed below): "
              f"{time.perf_counter() - t0:.1f} s", flush=True)
    rows = []
    for k in args.sizes:
        if k > len(pks) or k < MIN_PACKINGS:
            print(f"  {k} packings: skipped (the check needs {MIN_PACKINGS} to "
                  f"{len(pks)} here)", flush=True)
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
    figure(args.fig, rows, n=pks[0].n, pressure=pks[0].pressure)


def figure(path, rows, n, pressure):
    """Write the H-check figure from the rows of the table.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    rows : list of list
        packings, bulk layers, median H_err, mean H error, dH/dx, its standard error, chi² p,
        consistent with 0, seconds.
    n : int
        Disks per packing (titles).
    pressure : float
        Pressure of the packings (titles).
    """
    return write_figure(path, _draw, rows, n, pressure)


def _draw(plt, rows, n, pressure):
    fig, (ax_s, ax_e, ax_t) = plt.subplots(1, 3, figsize=(13.5, 4.2))
    if not rows:
        for ax in (ax_s, ax_e, ax_t):
            ax.text(0.5, 0.5, "no ensemble size measured", ha="center", va="center",
                    transform=ax.transAxes)
        return fig
    r = np.array([[x[0], x[2], x[3], x[4], x[5], x[8]] for x in rows], dtype=float)
    k = r[:, 0]
    ok = np.array([bool(x[7]) for x in rows])
    ax_s.axhline(0.0, color="0.5", lw=0.8)
    for sel, style, label in ((ok, "o", "consistent with 0"), (~ok, "x", "not consistent")):
        if sel.any():
            ax_s.errorbar(k[sel], r[sel, 3], yerr=r[sel, 4], fmt=style, capsize=4, label=label)
    ax_s.set_xlabel("packings in the ensemble")
    ax_s.set_ylabel("dH/dx ± standard error (nats per small diameter)")
    ax_s.set_title(f"slope of H across bulk layers, N = {n}, p = {pressure:.0e}")
    ax_s.legend(fontsize=7)
    ax_e.loglog(k, r[:, 4], "o-", label="standard error of dH/dx (nats / diameter)")
    ax_e.loglog(k, r[:, 1], "s-", label="median per-layer error of H (nats)")
    guide(ax_e, k, -0.5, (k[-1], r[-1, 4]), "guide ∝ packings^-1/2 (not a fit)")
    ax_e.set_xlabel("packings in the ensemble")
    ax_e.set_ylabel("error bar (nats; slope: nats per small diameter)")
    ax_e.set_title(f"error bars vs ensemble size, N = {n}")
    ax_e.legend(fontsize=7)
    tidy_log(ax_e, k)
    ax_t.plot(k, r[:, 5], "d-")
    ax_t.set_ylim(bottom=0)
    ax_t.set_xlabel("packings in the ensemble")
    ax_t.set_ylabel("wall time of check_htheorem (s)")
    ax_t.set_title(f"cost of the H check, N = {n}")
    for ax in (ax_s, ax_e, ax_t):
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
