"""FIRE benchmark: what a jammed packing costs, and what accuracy costs.

``python -m benchmarks.fire [--quick] [--max-n N]``

1. time and FIRE steps vs N (256 … 65536) at p = 1e-4 (default ftol);
2. N = 1024 vs target pressure 1e-2 … 1e-7: steps, time, residual, pressure error, excess;
3. N = 1024 at p = 1e-4 vs ftol: time beside the residual, pressure error and excess reached.
Every time is printed beside the accuracy it bought.
"""

from __future__ import annotations

import argparse

import packing
from benchmarks._report import header, table


def _row(p):
    perr = abs(p.pressure - p.scene.pressure) / p.scene.pressure
    return [p.n, p.scene.pressure, p.ftol, p.status[:24], p.steps, p.seconds,
            1e6 * p.seconds / max(p.steps, 1), p.residual, perr, p.excess, p.phi]


COLUMNS = [("N", "{}"), ("p_t", "{:.0e}"), ("ftol", "{:.0e}"), ("status", "{}"),
           ("steps", "{}"), ("seconds", "{:.2f}"), ("us/step", "{:.1f}"),
           ("max|F|/<f>", "{:.1e}"), ("|dp|/p", "{:.1e}"), ("excess", "{}"), ("phi", "{:.5f}")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes only")
    ap.add_argument("--max-n", type=int, default=65536)
    ap.add_argument("--seeds", type=int, default=2, help="seeds per row of tables 2 and 3")
    ap.add_argument("--sweep", action="store_true",
                    help="only the FIRE-parameter sweep behind packing.protocols.FIRE_DEFAULTS")
    args = ap.parse_args(argv)
    if args.sweep:
        return sweep()
    print(header("hgrain FIRE benchmark", kernels="serial numba (thread count irrelevant)"))
    packing.jam(packing.Scene(n=16, seed=0))  # compile outside the timings

    sizes = [256, 1024, 4096] if args.quick else [256, 1024, 4096, 16384, 65536]
    rows = []
    for n in sizes:
        if n > args.max_n:
            continue
        p = packing.jam(packing.Scene(n=n, pressure=1e-4, seed=1))
        rows.append(_row(p))
        print(f"  N={n}: {p.seconds:.1f} s", flush=True)
    print("\n1. time and FIRE steps vs N, p = 1e-4, default ftol")
    print(table(rows, COLUMNS))

    rows = []
    pressures = [1e-2, 1e-4, 1e-6] if args.quick else [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7]
    for pt in pressures:
        for seed in range(1, args.seeds + 1):
            rows.append(_row(packing.jam(packing.Scene(n=1024, pressure=pt, seed=seed))))
    print("\n2. N = 1024 vs target pressure (default ftol: 1e-9 or the double-precision floor)")
    print(table(rows, COLUMNS))

    rows = []
    for ftol in ([1e-4, 1e-7, 1e-10] if args.quick else [1e-3, 1e-5, 1e-7, 1e-9, 1e-10]):
        for seed in range(1, args.seeds + 1):
            rows.append(_row(packing.jam(packing.Scene(n=1024, pressure=1e-4, seed=seed),
                                         ftol=ftol)))
    print("\n3. N = 1024, p = 1e-4 vs ftol: what accuracy costs")
    print(table(rows, COLUMNS))


def sweep():
    """FIRE steps summed over six jams for a few parameter variants (the FIRE_DEFAULTS choice)."""
    from packing import protocols

    print(header("hgrain FIRE parameter sweep"))
    cases = [(1024, 1e-5, 1), (1024, 1e-4, 2), (2048, 1e-4, 1), (4096, 1e-4, 1), (1024, 1e-6, 3),
             (512, 1e-4, 5)]
    base = dict(protocols.FIRE_DEFAULTS)
    variants = [("defaults", {}), ("alpha_start=0.25", dict(alpha_start=0.25)),
                ("box_mass=10", dict(box_mass=10.0)), ("n_delay=5", dict(n_delay=5)),
                ("dt0=0.02", dict(dt0=0.02))]
    rows = []
    try:
        for name, change in variants:
            protocols.FIRE_DEFAULTS.update(base)
            protocols.FIRE_DEFAULTS.update(change)
            got = [packing.jam(packing.Scene(n=n, pressure=p, seed=s)) for n, p, s in cases]
            rows.append([name, sum(g.converged for g in got), sum(g.steps for g in got),
                         sum(g.seconds for g in got), max(g.residual for g in got)])
            print(f"  {name}: {[g.steps for g in got]}", flush=True)
    finally:
        protocols.FIRE_DEFAULTS.clear()
        protocols.FIRE_DEFAULTS.update(base)
    print(table(rows, [("variant", "{}"), ("converged/6", "{}"), ("steps", "{}"),
                       ("seconds", "{:.1f}"), ("worst max|F|/<f>", "{:.1e}")]))


if __name__ == "__main__":
    main()
