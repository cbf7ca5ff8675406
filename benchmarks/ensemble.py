"""Benchmark of ensembles: packings per second with 1 and 2 local worker processes.

Run as ``python -m benchmarks.ensemble`` (``--quick`` for a short run).  Prints one plain-text
report: machine, date, versions; then for each worker count the time to jam the same seeds with
:func:`packing.ensemble` on an already started pool (worker start-up and the loading of numba's
cached kernels are timed separately, since a long ensemble pays them once), the throughput in
packings per second and its ratio to one worker.  Goal: ratio >= 1.8 with 2 workers on 2 cores.

The files of every run are compared byte for byte with those of the first: the worker count must
not change a single bit.  The machine's load average is printed before and after, and a control
is timed the same way: a pure-Python busy loop, which shares nothing between processes.  Its
ratio is what the machine offers at that moment; an ensemble ratio well below the control's
points at hgrain, one close to a low control ratio at the machine (other work on the cores).
After the report, the figure (``--fig``, default ``docs/bench_ensemble.png``) shows the
throughput against workers beside the ideal line, and the ratios beside the control's.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time

from benchmarks._report import add_figure_option, header, tidy_log, write_figure


def _start(workers):
    """A started pool of ``workers`` processes, each with the kernels loaded; and the seconds."""
    import packing
    from packing.executors import _jam_member, local_executor, worker_environment

    t0 = time.perf_counter()
    with worker_environment(workers):
        pool = local_executor(workers)
        tiny = packing.Scene(n=16, pressure=1e-3)
        seen = set()
        for round_ in range(20):  # until every worker has jammed once (loaded the kernels)
            futs = [pool.submit(_jam_member, tiny.replace(seed=round_ * workers + k), {})
                    for k in range(workers)]
            seen |= {f.result()[2] for f in futs}
            if len(seen) >= workers:
                break
    return pool, time.perf_counter() - t0


def _busy(n):
    """Control task: a pure-Python loop (no I/O, no shared state)."""
    s = 0
    for i in range(n):
        s += i
    return s


def _control(pool, tasks=8, n=2_000_000):
    """Seconds for ``tasks`` busy loops on a started pool."""
    t0 = time.perf_counter()
    list(pool.map(_busy, [n] * tasks))
    return time.perf_counter() - t0


def _ideal_ratio(folder, workers):
    """Speed-up ``workers`` idle cores would give with these jam times (from the manifest of a
    run), handing out seeds in order to the first free worker: the bound set by uneven jam times
    alone, with no contention and no overhead."""
    import heapq
    import json

    with open(os.path.join(folder, "manifest.json")) as fh:
        members = json.load(fh)["members"]
    times = [members[k]["seconds"] for k in sorted(members, key=int)]
    free = [0.0] * workers
    for t in times:
        heapq.heapreplace(free, free[0] + t)
    return sum(times) / max(free)


def _files(folder):
    out = {}
    for name in sorted(os.listdir(folder)):
        if name.endswith(".npz"):
            with open(os.path.join(folder, name), "rb") as fh:
                out[name] = fh.read()
    return out


def main(argv=None):
    import packing

    ap = argparse.ArgumentParser(prog="python -m benchmarks.ensemble", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small sizes (about half a minute)")
    ap.add_argument("--n", type=int, default=None, help="disks per packing (default 512)")
    ap.add_argument("--pressure", type=float, default=1e-3, help="target pressure (1e-3)")
    ap.add_argument("--count", type=int, default=None, help="packings per run (default 32)")
    ap.add_argument("--workers", default="1,2", help="worker counts to time (default 1,2)")
    add_figure_option(ap, "ensemble")
    args = ap.parse_args(argv)
    n = args.n or (256 if args.quick else 512)
    count = args.count or (16 if args.quick else 32)
    counts = [int(w) for w in args.workers.split(",")]
    scene = packing.Scene(n=n, pressure=args.pressure)

    print(header("hgrain ensemble throughput benchmark"))
    print(f"ensemble  {count} packings, N={n}, p={args.pressure:g}, {scene.dispersity}, "
          f"{scene.boundary}, seeds 0..{count - 1}")
    print()
    print(f"{'workers':>7} {'start s':>8} {'jam s':>8} {'packings/s':>11} {'ratio':>6}  "
          f"{'steps/s':>10}  bitwise  control")
    base, first_files, ctl_base = None, None, None
    rows = []
    root = tempfile.mkdtemp(prefix="hgrain-bench-ensemble-")
    try:
        for w in counts:
            pool, start_s = _start(w)
            out = os.path.join(root, f"w{w}")
            try:
                ctl = _control(pool)  # just before, on the same pool
                r = packing.ensemble(scene, range(count), out, executor=pool, progress=False)
                ctl += _control(pool)  # and just after
            finally:
                pool.shutdown(wait=True)
            ctl_base = ctl_base or ctl
            thr = count / r.seconds
            base = base or thr
            steps = sum(p.steps for p in packing.iter_packings(out))
            files = _files(out)
            first_files = first_files or files
            same = "yes" if files == first_files else "NO"
            print(f"{w:>7} {start_s:>8.2f} {r.seconds:>8.2f} {thr:>11.3f} {thr / base:>6.2f}  "
                  f"{steps / r.seconds:>10.0f}  {same:>7}  {ctl_base / ctl:>6.2f}x", flush=True)
            rows.append([w, start_s, r.seconds, thr, thr / base, steps / r.seconds, same,
                         ctl_base / ctl])
            if w == counts[0]:
                ideal = {k: _ideal_ratio(out, k) for k in counts}
            if r.failed:
                print(f"        {len(r.failed)} failed: {r.failed[0].reason}")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print()
    print("ideal ratio from the first run's jam times (uneven times only, idle cores): "
          + ", ".join(f"{k} workers {ideal[k]:.2f}" for k in counts))
    print("control: speed-up of pure-Python busy loops on the same pool just before and after "
          "(what the machine offered then)")
    print(f"load after {os.getloadavg()[0]:.2f} (1-min average; > usable cores means the "
          f"timings shared the CPUs)")
    print("goal: ratio >= 1.8 with 2 workers on 2 cores")
    figure(args.fig, rows, ideal, count=count, n=n, pressure=args.pressure)


def figure(path, rows, ideal, count, n, pressure):
    """Write the ensemble figure: packings per second against workers, and the ratios.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    rows : list of list
        One per worker count: workers, start seconds, jam seconds, packings per second, ratio
        to the first count, FIRE steps per second, files identical ("yes"/"NO"), control
        ratio.
    ideal : dict
        Workers -> speed-up the first run's jam times allow on idle cores.
    count, n : int
        Packings per run and disks per packing (titles).
    pressure : float
        Target pressure (titles).
    """
    return write_figure(path, _draw, rows, ideal, count, n, pressure)


def _draw(plt, rows, ideal, count, n, pressure):
    import numpy as np

    r = np.array([[x[0], x[3], x[4], x[7]] for x in rows], dtype=float)
    w = r[:, 0]
    fig, (ax_t, ax_r) = plt.subplots(1, 2, figsize=(10, 4.2))
    per_worker = r[0, 1] / r[0, 0]
    ax_t.plot(w, r[:, 1], "o-", label="measured")
    ax_t.plot(w, per_worker * w, "--", color="0.5",
              label=f"ideal: linear in workers from {r[0, 0]:g} worker(s)")
    ax_t.set_xlabel("worker processes")
    ax_t.set_ylabel("throughput (packings per second)")
    ax_t.set_title(f"{count} packings, N = {n}, p = {pressure:.0e}")
    ax_t.set_ylim(bottom=0)
    ax_t.legend(fontsize=7)
    base = r[0, 0]
    ax_r.plot(w, r[:, 2], "o-", label="ensemble (packings/s ratio)")
    ax_r.plot(w, r[:, 3], "s:", label="control: pure-Python loops, same pool")
    ax_r.plot(w, [ideal.get(int(k), np.nan) / ideal.get(int(base), 1.0) for k in w], "^--",
              label="bound from uneven jam times (idle cores)")
    ax_r.plot(w, w / base, "-", color="0.5", lw=0.8, label="ideal")
    if any(x[6] != "yes" for x in rows):
        ax_r.plot([], [], " ", label="files NOT bitwise identical across worker counts")
    ax_r.set_xlabel("worker processes")
    ax_r.set_ylabel(f"speed-up over {base:g} worker(s) (ratio)")
    ax_r.set_title("scaling with workers (goal: 1.8 at 2 workers, 2 cores)")
    ax_r.legend(fontsize=7)
    for ax in (ax_t, ax_r):
        ax.grid(alpha=0.3)
        tidy_log(ax, w)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
