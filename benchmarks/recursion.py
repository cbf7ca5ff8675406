"""Benchmark of the recursion solver: throughput, time to a converged P(f), accuracy vs cost.

Run as ``python -m benchmarks.recursion`` (``--quick`` for a short run, ``--threads N`` for the
threads of a step; default 2, the goal's "2 cores").  Prints one plain-text report:

1. machine, date, versions;
2. throughput: (angle set, load) samples per second of one Monte Carlo step;
3. a converged isotropic P(f) (default 1e8 samples per full-size iteration): time, iterations,
   final distance against the Monte Carlo floor, P(f) at f/<f> = 0, 0.5, 1, 2, 3,
   <f^2>/<f>^2 and H;
4. Monte Carlo error against samples and time: single steps from the converged P.

After the report, the figure (``--fig``, default ``docs/bench_recursion.png``) shows the
errors of 4 against samples and seconds with a samples^-1/2 guide, and the convergence of 3.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from benchmarks._report import add_figure_option, guide, header, tidy_log, write_figure


def _l1_noise(step_or_result):
    """Expected L1 distance of the estimate from the exact P due to noise: sqrt(2/pi) sum err h."""
    h = step_or_result.edges[1] - step_or_result.edges[0]
    return math.sqrt(2.0 / math.pi) * float(np.sum(step_or_result.p_err)) * h


def main(argv=None):
    import entropy.recursion.solver as R
    from entropy import recursion_step, solve_recursion

    ap = argparse.ArgumentParser(prog="python -m benchmarks.recursion", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small sizes (about half a minute)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--samples", type=float, default=None,
                    help="samples per full-size iteration of the converged run (default 1e8, "
                         "1e7 with --quick)")
    add_figure_option(ap, "recursion")
    args = ap.parse_args(argv)
    R.THREADS = args.threads
    print(header("hgrain recursion benchmark", threads=f"{args.threads} per step"), flush=True)

    # warm-up: compile (or load the cache) outside the timings
    p_exp = np.exp(-(np.arange(600) + 0.5) * 0.025)
    recursion_step(p_exp, samples=10_000, keep=0)

    # --- 1. throughput ---------------------------------------------------------------------
    n_thr = 4_000_000 if args.quick else 40_000_000
    print("\n[throughput] one Monte Carlo step, P = exp(-f), keep = 0")
    print(f"{'samples':>12} {'loads/set':>9} {'wall s':>8} {'samples/s':>12} {'cpu ns/sample':>14}")
    for loads in (8, 16):
        t0, c0 = time.perf_counter(), time.process_time()
        recursion_step(p_exp, samples=n_thr, keep=0, loads_per_set=loads)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(f"{n_thr:12.3g} {loads:9d} {wall:8.2f} {n_thr / wall:12.3g} "
              f"{1e9 * cpu / n_thr:14.1f}", flush=True)

    # --- 2. converged isotropic P(f) -----------------------------------------------------------
    n_full = int(args.samples or (1e7 if args.quick else 1e8))
    print(f"\n[fixed point] isotropic fabric, theta_min = pi/3, {n_full:.3g} samples per "
          "full-size iteration, init exponential, seed 1")
    res = solve_recursion(samples=n_full, seed=1, init="exponential")
    total = int(res.samples.sum())
    print(f"status {res.status.value}, {res.iterations} iterations, {res.seconds:.1f} s wall, "
          f"{total:.3g} samples in all ({total / res.seconds:.3g} /s)")
    print(f"final L1 distance {res.distance[-1]:.3g}, floor {res.floor[-1]:.3g} "
          f"(ratio {res.distance[-1] / res.floor[-1]:.2f}), coarse chi2/bin {res.chi2[-1]:.2f}, "
          f"ess {res.ess[-1]:.3g}, step mean {res.mean:.5f} +- {res.mean_err:.1g}")
    print(f"{'f/<f>':>6} {'P(f)':>8} {'+-':>8}")
    err_at = np.interp(res.P_AT, res.f, res.p_err)
    for x, v, e in zip(res.P_AT, res.p_at(res.P_AT), err_at):
        print(f"{x:6.2f} {v:8.4f} {e:8.1e}")
    print(f"<f^2>/<f>^2 = {res.f2_ratio:.4f}   H = {res.h:.4f} +- {res.h_err:.1g} nats "
          "(labelled-first-contact convention)")
    for w in res.warnings:
        print(f"warning: {w}")

    # --- 3. accuracy vs samples and time ----------------------------------------------------
    sizes = [250_000, 1_000_000, 4_000_000] if args.quick else \
        [1_000_000, 4_000_000, 16_000_000, 64_000_000]
    print("\n[accuracy] one step from the converged P: Monte Carlo error against cost")
    print(f"{'samples':>10} {'wall s':>7} {'L1 noise':>9} {'rel err P(1)':>12} "
          f"{'rel err P(3)':>12} {'err <f>':>8} {'err H':>8}")
    acc_rows = []
    for n in sizes:
        t0 = time.perf_counter()
        st = recursion_step(res.p, samples=n, seed=7, keep=0)
        wall = time.perf_counter() - t0
        f = (st.edges[:-1] + st.edges[1:]) / 2
        p1, e1 = np.interp(1.0, f, st.p), np.interp(1.0, f, st.p_err)
        p3, e3 = np.interp(3.0, f, st.p), np.interp(3.0, f, st.p_err)
        print(f"{n:10.3g} {wall:7.2f} {_l1_noise(st):9.3g} {e1 / p1:12.2e} {e3 / p3:12.2e} "
              f"{st.mean_err:8.1e} {st.h_err:8.1e}", flush=True)
        acc_rows.append([n, wall, _l1_noise(st), e1 / p1, e3 / p3, st.mean_err, st.h_err])
    print("(errors are one step's Monte Carlo errors from batch means; they fall like "
          "samples^-1/2)")
    fixed_rows = [[k + 1, int(res.samples[k]), float(res.distance[k]), float(res.floor[k])]
                  for k in range(res.iterations)]
    figure(args.fig, acc_rows, fixed_rows, fixed_seconds=res.seconds, threads=args.threads)


def figure(path, acc_rows, fixed_rows=(), fixed_seconds=None, threads=2):
    """Write the recursion figure from the accuracy rows and the fixed point's history.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    acc_rows : list of list
        One single step each: samples, wall seconds, L1 noise, relative errors of P(1) and
        P(3), errors of <f> and of H (nats).
    fixed_rows : list of list, optional
        One per iteration of the converged run: iteration, samples, L1 distance between
        successive iterates, its Monte Carlo floor.
    fixed_seconds : float, optional
        Wall time of the converged run (title of its panel).
    threads : int
        Threads per step (titles).
    """
    return write_figure(path, _draw, list(acc_rows), list(fixed_rows), fixed_seconds, threads)


def _draw(plt, acc_rows, fixed_rows, fixed_seconds, threads):
    ncol = 3 if fixed_rows else 2
    fig, axs = plt.subplots(1, ncol, figsize=(4.6 * ncol, 4.2))
    a = np.array(acc_rows, dtype=float)
    n, wall = a[:, 0], a[:, 1]
    series = ((2, "o-", "L1 noise of P(f)"), (3, "s-", "relative error of P(1)"),
              (4, "^-", "relative error of P(3)"), (6, "x:", "error of H (nats)"))
    for ax, x, xlabel in ((axs[0], n, "samples in the step"),
                          (axs[1], wall, f"wall time of the step (s, {threads} threads)")):
        for col, style, label in series:
            ax.loglog(x, a[:, col], style, label=label)
        guide(ax, x, -0.5, (x[0], a[0, 2]), "guide ∝ samples^-1/2 (not a fit)"
              if ax is axs[0] else "guide ∝ seconds^-1/2 (not a fit)")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("one-step Monte Carlo error (H: nats; others: relative)")
        ax.legend(fontsize=7)
        tidy_log(ax, x)
    axs[0].set_title("recursion error vs samples")
    axs[1].set_title("recursion error vs time")
    if fixed_rows:
        f = np.array(fixed_rows, dtype=float)
        total = np.cumsum(f[:, 1])
        ax = axs[2]
        ax.loglog(total, f[:, 2], "o-", ms=3, label="L1 distance between iterates")
        ax.loglog(total, f[:, 3], "--", label="Monte Carlo floor of that distance")
        ax.set_xlabel("samples drawn so far (all iterations)")
        ax.set_ylabel("L1 distance (dimensionless)")
        took = f" in {fixed_seconds:.1f} s" if fixed_seconds else ""
        ax.set_title(f"fixed point: {len(f)} iterations{took}")
        ax.legend(fontsize=7)
    for ax in axs:
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("recursion: what Monte Carlo accuracy costs (isotropic, theta_min = pi/3)")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
