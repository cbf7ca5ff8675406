"""What accuracy costs, as a figure: FIRE time against the force residual reached (N = 1024,
p = 1e-4) and recursion Monte Carlo error against samples and time.

``python -m benchmarks.accuracy [--fig docs/accuracy.png]`` (``--out`` is the same option)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure


def main(argv=None):
    import entropy
    import packing

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_figure_option(ap, "accuracy", default="docs/accuracy.png", aliases=("--out",))
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args(argv)
    print(header("hgrain: what accuracy costs"))
    packing.jam(packing.Scene(n=16, seed=0))
    fire_rows = []
    for ftol in (1e-3, 1e-5, 1e-7, 1e-9, 1e-10):
        for seed in range(1, args.seeds + 1):
            p = packing.jam(packing.Scene(n=1024, pressure=1e-4, seed=seed), ftol=ftol)
            fire_rows.append([ftol, seed, p.residual, p.steps, p.seconds])
    print(table(fire_rows, [("ftol", "{:.0e}"), ("seed", "{}"), ("max|F|/<f>", "{:.1e}"),
                            ("steps", "{}"), ("seconds", "{:.2f}")]))
    ref = entropy.solve_recursion(samples=4_000_000, seed=1)
    mc_rows = []
    for n in (250_000, 1_000_000, 4_000_000, 16_000_000):
        t0 = time.perf_counter()
        st = entropy.recursion_step(ref.p, samples=n, seed=7)
        dt = time.perf_counter() - t0
        h = np.diff(st.edges)
        l1_noise = float(np.sqrt(2 / np.pi) * np.sum(st.p_err * h))
        mc_rows.append([n, dt, l1_noise])
    print(table(mc_rows, [("samples", "{:.1e}"), ("seconds", "{:.2f}"),
                          ("L1 noise", "{:.1e}")]))
    figure(args.fig, fire_rows, mc_rows)


def figure(path, fire_rows, mc_rows):
    """Write the accuracy figure from the two tables.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    fire_rows : list of list
        ftol, seed, max|F|/<f> reached, FIRE steps, seconds (N = 1024, p = 1e-4).
    mc_rows : list of list
        samples, seconds, L1 noise of one recursion step.
    """
    return write_figure(path, _draw, fire_rows, mc_rows)


def _draw(plt, fire_rows, mc_rows):
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.4))
    r = np.array([[x[2], x[4]] for x in fire_rows])
    axs[0].loglog(r[:, 0], r[:, 1], "o")
    axs[0].set_xlabel("max|F| / <f> reached")
    axs[0].set_ylabel("seconds (N = 1024, p = 1e-4)")
    axs[0].invert_xaxis()
    m = np.array([[x[1], x[2]] for x in mc_rows])
    axs[1].loglog(m[:, 0], m[:, 1], "s-")
    axs[1].set_xlabel("seconds of one recursion step")
    axs[1].set_ylabel("Monte Carlo L1 noise of P(f)")
    for ax in axs:
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
