"""FIRE benchmark: what a jammed packing costs, and what accuracy costs.

``python -m benchmarks.fire [--quick] [--max-n N] [--fig docs/bench_fire.png]``

1. time and FIRE steps vs N (256 … 65536) at p = 1e-4 (default ftol);
2. N = 1024 vs target pressure 1e-2 … 1e-7: steps, time, residual, pressure error, excess;
3. N = 1024 at p = 1e-4 vs ftol: time beside the residual, pressure error and excess reached.

``--stages`` instead: steps and seconds of every stage of the pressure ladder
(``Packing.stages``) for N = 1024 … ``--max-n`` at p = 1e-4 and 1e-6 (``--max-n-low`` caps N at
1e-6), beside the contacts and residual each stage ends with; ``--integrator euler verlet`` runs
both forms of FIRE seed by seed (``jam(integrator=...)``) and prints the ratio of their steps.
Every time is printed beside the accuracy it bought.  The figure (``--fig``, drawn after the
tables) shows 1 as steps, seconds and µs per step against N, and 2 and 3 as seconds against the
residual, pressure error and excess contacts reached.
"""

from __future__ import annotations

import argparse

import packing
from benchmarks._report import (add_figure_option, guide, header, no_data, table, tidy_log,
                                write_figure)


def _row(p, threads=1):
    perr = abs(p.pressure - p.scene.pressure) / p.scene.pressure
    return [p.n, p.scene.pressure, p.ftol, p.message[:24], p.steps, p.seconds,
            1e6 * p.seconds / max(p.steps, 1), p.residual, perr, p.excess, p.phi, threads]


COLUMNS = [("N", "{}"), ("p_t", "{:.0e}"), ("ftol", "{:.0e}"), ("status", "{}"),
           ("steps", "{}"), ("seconds", "{:.2f}"), ("us/step", "{:.1f}"),
           ("max|F|/<f>", "{:.1e}"), ("|dp|/p", "{:.1e}"), ("excess", "{}"), ("phi", "{:.5f}"),
           ("threads", "{}")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes only")
    ap.add_argument("--max-n", type=int, default=65536)
    ap.add_argument("--seeds", type=int, default=2, help="seeds per row of tables 2 and 3")
    ap.add_argument("--sweep", action="store_true",
                    help="only the FIRE-parameter sweep behind packing.fire.FIRE_DEFAULTS")
    ap.add_argument("--min-n", type=int, default=0)
    ap.add_argument("--threads", type=int, nargs="+", default=[1],
                    help="thread counts for table 1 (each N is jammed once per count; the "
                         "packings are bitwise the same, only the time differs)")
    ap.add_argument("--only-n", action="store_true", help="table 1 only")
    ap.add_argument("--stages", action="store_true",
                    help="only the per-stage table of the pressure ladder")
    ap.add_argument("--integrator", nargs="+", default=["verlet"], choices=packing.INTEGRATORS,
                    help="--stages: FIRE's forms to run, interleaved per seed (e.g. euler "
                         "verlet for before and after)")
    ap.add_argument("--max-n-low", type=int, default=16384,
                    help="largest N of the per-stage table at p = 1e-6")
    add_figure_option(ap, "fire")
    args = ap.parse_args(argv)
    if args.sweep:
        return sweep()
    if args.stages:
        return stages(args)
    print(header("hgrain FIRE benchmark",
                 kernels=f"numba; table 1 with threads {args.threads}, tables 2-3 serial"))
    packing.jam(packing.Scene(n=16, seed=0))  # compile outside the timings
    if max(args.threads) > 1:
        packing.jam(packing.Scene(n=16, seed=0), threads=max(args.threads))

    sizes = [256, 1024, 4096] if args.quick else [256, 1024, 4096, 16384, 65536]
    rows = []
    for n in sizes:
        if n > args.max_n or n < args.min_n:
            continue
        for threads in args.threads:
            p = packing.jam(packing.Scene(n=n, pressure=1e-4, seed=1), threads=threads)
            rows.append(_row(p, threads))
            print(f"  N={n}, {threads} thread(s): {p.seconds:.1f} s", flush=True)
    print("\n1. time and FIRE steps vs N, p = 1e-4, default ftol")
    print(table(rows, COLUMNS))
    rows_n = rows
    if args.only_n:
        figure(args.fig, rows_n, [], [])
        return

    rows = []
    pressures = [1e-2, 1e-4, 1e-6] if args.quick else [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7]
    for pt in pressures:
        for seed in range(1, args.seeds + 1):
            rows.append(_row(packing.jam(packing.Scene(n=1024, pressure=pt, seed=seed))))
    print("\n2. N = 1024 vs target pressure (default ftol: 1e-9 or the double-precision floor)")
    print(table(rows, COLUMNS))
    rows_p = rows

    rows = []
    for ftol in ([1e-4, 1e-7, 1e-10] if args.quick else [1e-3, 1e-5, 1e-7, 1e-9, 1e-10]):
        for seed in range(1, args.seeds + 1):
            rows.append(_row(packing.jam(packing.Scene(n=1024, pressure=1e-4, seed=seed),
                                         ftol=ftol)))
    print("\n3. N = 1024, p = 1e-4 vs ftol: what accuracy costs")
    print(table(rows, COLUMNS))
    figure(args.fig, rows_n, rows_p, rows)


def figure(path, rows_n, rows_p, rows_ftol):
    """Write the FIRE figure from the rows of the three tables (:func:`_row` rows).

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    rows_n, rows_p, rows_ftol : list of list
        Rows of table 1 (vs N), 2 (vs target pressure) and 3 (vs ftol), as :func:`_row`
        builds them.
    """
    return write_figure(path, _draw, rows_n, rows_p, rows_ftol)


# column indices of _row
_N, _PT, _FTOL, _STEPS, _SEC, _US, _RES, _PERR, _EXCESS, _THREADS = \
    0, 1, 2, 4, 5, 6, 7, 8, 9, 11


def _draw(plt, rows_n, rows_p, rows_ftol):
    import numpy as np

    fig, axs = plt.subplots(2, 3, figsize=(13.5, 7.6))
    (a_steps, a_sec, a_us), acc = axs
    if rows_n:
        threads = sorted({x[_THREADS] if len(x) > _THREADS else 1 for x in rows_n})
        pt = rows_n[0][_PT]
        for ax, col, ylabel, power, what in (
                (a_steps, 1, "FIRE steps", 0.5, "N^1/2"),
                (a_sec, 2, "wall time (s)", 1.5, "N^3/2"),
                (a_us, 3, "time per FIRE step (µs)", 1.0, "N")):
            for k, th in enumerate(threads):
                r = np.array([[x[_N], x[_STEPS], x[_SEC], x[_US]] for x in rows_n
                              if (x[_THREADS] if len(x) > _THREADS else 1) == th], dtype=float)
                ax.loglog(r[:, 0], r[:, col], "os"[k % 2] + "-",
                          label=f"measured (seed 1), {th} thread{'s' if th > 1 else ''}")
            guide(ax, r[:, 0], power, (r[0, 0], r[0, col]), f"guide ∝ {what} (not a fit)")
            ax.set_xlabel("N (disks)")
            ax.set_ylabel(ylabel)
            ax.set_title(f"jam to p = {pt:.0e}, default ftol")
            ax.legend(fontsize=8)
            tidy_log(ax, xticks=sorted({x[_N] for x in rows_n}))
    else:
        for ax in (a_steps, a_sec, a_us):
            no_data(ax, "table 1 (vs N) not run")

    series = []
    if rows_ftol:
        series.append((rows_ftol, _FTOL, "ftol", "o",
                       f"vs ftol (N = {rows_ftol[0][_N]}, p = {rows_ftol[0][_PT]:.0e})"))
    if rows_p:
        series.append((rows_p, _PT, "p", "s",
                       f"vs target p (N = {rows_p[0][_N]}, default ftol)"))
    n_acc = (rows_ftol or rows_p or [[None]])[0][_N]
    for ax, col, xlabel, xscale, title in (
            (acc[0], _RES, "force residual reached, max|F| / <f>", "log", "time vs residual"),
            (acc[1], _PERR, "pressure error reached, |p - p_t| / p_t", "log",
             "time vs pressure error"),
            (acc[2], _EXCESS, "excess contacts, N_c - N_c,iso", "symlog",
             "time vs excess contacts")):
        if not series:
            no_data(ax, "tables 2 and 3 not run")
            continue
        for rows, key, name, marker, label in series:
            x = np.array([r[col] for r in rows], dtype=float)
            y = np.array([r[_SEC] for r in rows], dtype=float)
            if xscale == "log":
                x = np.where(x > 0, x, np.nan)  # an exact 0 has no place on a log axis
            ax.plot(x, y, marker, ls="none", alpha=0.8, label=label)
            seen = set()
            for xi, yi, r in zip(x, y, rows):
                if r[key] in seen or not np.isfinite(xi):
                    continue
                seen.add(r[key])
                ax.annotate(f"{name}={r[key]:.0e}", (xi, yi), fontsize=6, xytext=(3, 3),
                            textcoords="offset points", color="0.3")
        if xscale == "symlog":
            ax.set_xscale("symlog", linthresh=1.0)
        else:
            ax.set_xscale("log")
            ax.invert_xaxis()  # more accurate to the right
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("wall time per packing (s)")
        ax.set_title(f"N = {n_acc}: {title}")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    for ax in (a_steps, a_sec, a_us):
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("FIRE: cost against N, and what accuracy costs")
    fig.tight_layout()
    return fig


STAGE_COLUMNS = [("N", "{}"), ("p_t", "{:.0e}"), ("seed", "{}"), ("integrator", "{}"),
                 ("threads", "{}"), ("stage", "{}"), ("p_k", "{:.0e}"), ("dt_max", "{:.4f}"),
                 ("steps", "{}"), ("seconds", "{:.2f}"), ("us/step", "{:.1f}"),
                 ("contacts", "{}"), ("max|F|/<f>", "{:.1e}"), ("status", "{}")]


def stages(args):
    """Steps and seconds per ladder stage (Packing.stages), with each stage's end state."""
    threads = max(args.threads)
    print(header("hgrain FIRE benchmark: steps and seconds per stage of the pressure ladder",
                 kernels=f"numba, {threads} thread(s)"))
    packing.jam(packing.Scene(n=16, seed=0), threads=threads)  # compile outside the timings
    rows = []
    totals = []
    for pt, nmax in ((1e-4, args.max_n), (1e-6, min(args.max_n, args.max_n_low))):
        for n in (1024, 4096, 16384, 65536):
            if n > nmax or n < args.min_n:
                continue
            for seed in range(1, args.seeds + 1):
                for integ in args.integrator:   # interleaved, so the load hits both alike
                    p = packing.jam(packing.Scene(n=n, pressure=pt, seed=seed),
                                    threads=threads, integrator=integ)
                    for k, st in enumerate(p.stages):
                        rows.append([n, pt, seed, integ, threads, k + 1, st.pressure,
                                     st.dt_max, st.steps, st.seconds,
                                     1e6 * st.seconds / max(st.steps, 1), st.contacts,
                                     st.residual, st.status[:12]])
                    totals.append([n, pt, seed, integ, p.message[:24], p.steps, p.seconds,
                                   p.residual, p.excess, p.phi])
                    print(f"  N={n}, p={pt:.0e}, seed {seed}, {integ}: {p.steps} steps, "
                          f"{p.seconds:.1f} s", flush=True)
    print("\nper stage (the last stage is held to the jam's ftol and ptol, the others to "
          "LADDER_FTOL and 1e-2)")
    print(table(rows, STAGE_COLUMNS))
    print("\nwhole jams")
    print(table(totals, [("N", "{}"), ("p_t", "{:.0e}"), ("seed", "{}"), ("integrator", "{}"),
                         ("status", "{}"), ("steps", "{}"), ("seconds", "{:.1f}"),
                         ("max|F|/<f>", "{:.1e}"), ("excess", "{}"), ("phi", "{:.5f}")]))
    if len(args.integrator) > 1:
        print(f"\nsteps summed over the seeds, {args.integrator[0]} / each other integrator")
        for n, pt in dict.fromkeys((r[0], r[1]) for r in totals):   # in the order run
            base = sum(r[5] for r in totals if r[:2] == [n, pt] and r[3] == args.integrator[0])
            for integ in args.integrator[1:]:
                other = sum(r[5] for r in totals if r[:2] == [n, pt] and r[3] == integ)
                print(f"  N={n}, p_t={pt:.0e}: {base} / {other} = {base / max(other, 1):.2f}x "
                      f"({integ})")


def sweep():
    """FIRE steps summed over six jams for a few parameter variants (the FIRE_DEFAULTS choice,
    made for the Euler form, which takes them as they are)."""
    from packing import fire as settings

    print(header("hgrain FIRE parameter sweep"))
    cases = [(1024, 1e-5, 1), (1024, 1e-4, 2), (2048, 1e-4, 1), (4096, 1e-4, 1), (1024, 1e-6, 3),
             (512, 1e-4, 5)]
    base = dict(settings.FIRE_DEFAULTS)
    variants = [("defaults", {}), ("alpha_start=0.25", dict(alpha_start=0.25)),
                ("box_mass=10", dict(box_mass=10.0)), ("n_delay=5", dict(n_delay=5)),
                ("dt0=0.02", dict(dt0=0.02))]
    rows = []
    try:
        for name, change in variants:
            settings.FIRE_DEFAULTS.update(base)
            settings.FIRE_DEFAULTS.update(change)
            got = [packing.jam(packing.Scene(n=n, pressure=p, seed=s), integrator="euler")
                   for n, p, s in cases]
            rows.append([name, sum(g.converged for g in got), sum(g.steps for g in got),
                         sum(g.seconds for g in got), max(g.residual for g in got)])
            print(f"  {name}: {[g.steps for g in got]}", flush=True)
    finally:
        settings.FIRE_DEFAULTS.clear()
        settings.FIRE_DEFAULTS.update(base)
    print(table(rows, [("variant", "{}"), ("converged/6", "{}"), ("steps", "{}"),
                       ("seconds", "{:.1f}"), ("worst max|F|/<f>", "{:.1e}")]))


if __name__ == "__main__":
    main()
