"""Decompression in double-double: rigid packings below the double-precision floor, and exactly
isostatic ones, with what they cost.

``python -m benchmarks.decompression [--sizes 256 1024 4096] [--seeds 1 2 3] [--start 1e-7]
[--to 1e-9 1e-10 1e-11 1e-12] [--iso-sizes 256 1024] [--iso-seeds 1 ... 10] [--iso-to 1e-9]
[--fig docs/bench_decompression.png]``

Part 1, the floor moved: for each (N, seed) a periodic packing jammed by FIRE at ``--start``
(default law and protocol), then :func:`packing.decompress` down the pressures of ``--to`` in
turn, each from the last: the verdict of the decompressed packing (the jam's verdict, on
contacts found in double-double), its excess, max|F|/⟨f⟩ in double-double, |p/p_t − 1|, the
contacts opened on the way and the seconds, beside the double-precision floor (3.7) FIRE would
sit on at that pressure.

Part 2, exactly isostatic packings: ``decompress(..., isostatic=True)`` from the same start to
``--iso-to`` and on until the network has excess 0: how many seeds get there, at which pressure,
with how many contacts opened, and how the others end.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure


def _jam(n, p, seed):
    import packing

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", packing.FloorWarning)
        pk = packing.jam(packing.Scene(n=n, pressure=p, seed=seed))
    return pk, time.perf_counter() - t0


def _floor_rows(n, seed, start, targets):
    """Part 1 for one (N, seed): one row per target pressure."""
    import packing
    from packing.convergence import double_precision_floor

    pk, t_jam = _jam(n, start, seed)
    rows, here = [], pk
    for p_t in sorted(targets, reverse=True):
        if not here.converged:
            break
        d = packing.decompress(here, p_t)
        q = d.packing
        fire_floor = double_precision_floor(tuple(q.box), float(np.mean(q.law_forces()[
            q.contacts.backbone])))
        rows.append([n, seed, pk.status.value, t_jam, p_t, d.status.value, q.status.value,
                     q.excess, d.residual, abs(q.pressure / p_t - 1.0), int(d.opened.sum()),
                     d.seconds, fire_floor])
        here = q
    return rows


def _iso_row(n, seed, start, to):
    import packing

    pk, t_jam = _jam(n, start, seed)
    if not pk.converged:
        return [n, seed, pk.status.value, pk.excess, "-", np.nan, np.nan, 0, "-", np.nan, ""]
    d = packing.decompress(pk, to, isostatic=True)
    q = d.packing
    end = float(d.pressures[-1]) if d.pressures.size else np.nan
    return [n, seed, pk.status.value, pk.excess, d.status.value, end,
            int(d.excess[-1]) if d.excess.size else np.nan, int(d.opened.sum()),
            q.status.value if d.converged else "-", d.seconds, d.detail[:60]]


FLOOR_COLUMNS = [("N", "{}"), ("seed", "{}"), ("jam", "{}"), ("jam s", "{:.1f}"),
                 ("p_t", "{:g}"), ("decompress", "{}"), ("verdict", "{}"), ("excess", "{}"),
                 ("max|F|/<f> dd", "{:.2g}"), ("|p/p_t-1|", "{:.1e}"), ("opened", "{}"),
                 ("s", "{:.2f}"), ("FIRE floor (3.7)", "{:.1e}")]
ISO_COLUMNS = [("N", "{}"), ("seed", "{}"), ("jam", "{}"), ("excess at start", "{}"),
               ("decompress", "{}"), ("p at end", "{:.3g}"), ("excess", "{}"),
               ("opened", "{}"), ("verdict", "{}"), ("s", "{:.2f}"), ("why not", "{}")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 1024, 4096])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--start", type=float, default=1e-7)
    ap.add_argument("--to", type=float, nargs="+", default=[1e-9, 1e-10, 1e-11, 1e-12])
    ap.add_argument("--iso-sizes", type=int, nargs="*", default=[256, 1024])
    ap.add_argument("--iso-seeds", type=int, nargs="+", default=list(range(1, 11)))
    ap.add_argument("--iso-to", type=float, default=1e-9)
    add_figure_option(ap, "decompression")
    args = ap.parse_args(argv)
    print(header("hgrain: decompression in double-double",
                 runs=f"N {args.sizes}, seeds {args.seeds}, start {args.start:g}, to "
                      f"{args.to}; isostatic N {args.iso_sizes}, seeds {args.iso_seeds}, "
                      f"to {args.iso_to:g}"), flush=True)
    rows = []
    for n in args.sizes:
        for seed in args.seeds:
            got = _floor_rows(n, seed, args.start, args.to)
            rows += got
            print(f"  N = {n}, seed {seed}: " + ", ".join(
                f"{r[4]:g} {r[6]} ({r[8]:.1g})" for r in got), flush=True)
    iso = []
    for n in args.iso_sizes:
        for seed in args.iso_seeds:
            iso.append(_iso_row(n, seed, args.start, args.iso_to))
            print(f"  isostatic N = {n}, seed {seed}: {iso[-1][4]} {iso[-1][8]}", flush=True)
    print()
    print("the floor moved (each row decompressed from the one above):")
    print(table(rows, FLOOR_COLUMNS))
    if iso:
        print()
        print(f"exactly isostatic (decompress(..., isostatic=True) from p = {args.start:g}):")
        print(table(iso, ISO_COLUMNS))
        for n in args.iso_sizes:
            mine = [r for r in iso if r[0] == n]
            ok = sum(r[4] == "isostatic" and r[8] == "converged" for r in mine)
            print(f"N = {n}: {ok} of {len(mine)} seeds isostatic and converged")
    figure(args.fig, rows)


def figure(path, rows):
    """Write the decompressed packings' residual against pressure, beside FIRE's floor.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    rows : list of list
        Part 1's rows (``FLOOR_COLUMNS``).
    """
    return write_figure(path, _draw, rows)


def _draw(plt, rows):
    fig, ax = plt.subplots(figsize=(5.4, 3.8))
    sizes = sorted({r[0] for r in rows})
    for k, n in enumerate(sizes):
        mine = [r for r in rows if r[0] == n]
        ok = [r for r in mine if r[6] == "converged"]
        bad = [r for r in mine if r[6] != "converged"]
        ax.loglog([r[4] for r in ok], [r[8] for r in ok], "o", ms=4, color=f"C{k}",
                  label=f"N = {n}, decompressed, converged")
        if bad:
            ax.loglog([r[4] for r in bad], [r[8] for r in bad], "x", ms=6, color=f"C{k}",
                      label=f"N = {n}, not converged")
        fl = sorted({(r[4], r[12]) for r in mine})
        ax.loglog([f[0] for f in fl], [f[1] for f in fl], "--", color=f"C{k}", lw=1,
                  label=f"N = {n}, double-precision floor (3.7)")
    ax.set_xlabel("pressure p_t")
    ax.set_ylabel("max|F| / <f>")
    ax.invert_xaxis()
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    ax.set_title("decompression in double-double at the contact network", fontsize=9)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
