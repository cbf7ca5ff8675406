"""Peer comparison against LAMMPS: the cost of a FIRE step, and of a jammed packing.

``python -m benchmarks.peer_lammps [--quick] [--n N] [--fig docs/bench_peer_lammps.png]``

LAMMPS (https://www.lammps.org, ``pip install lammps mpich``) is optional and never a
dependency of hgrain; without it this prints how to install it and exits 0.  It is driven
through its Python module from the files hgrain writes for it (:mod:`packing.lammps`), so both
codes have the same physics: 2D bidisperse 50:50 disks, diameters 1 and 1.4, periodic square
box, hgrain's default law U = ½ (δ/σ)² as ``pair_style harmonic/cut`` (k = 1/(2σ²),
r_c = σ), masses π r² in LAMMPS (hgrain's minimiser: 1).

1. Cost of one FIRE step on a jammed configuration (hgrain's packing at p = 1e-4, seed 0, the
   same positions in the same order), N = 1024 and 4096, fixed box: LAMMPS ``minimize 0 0 S S``
   with ``min_style fire`` (S steps, no stopping test can end it earlier), hgrain
   ``packing._kernels.fire_run`` for the same number of steps (as ``benchmarks.peer_jaxmd``
   times it); runs alternate, best and median of the repeats.
2. The full task: N disks at p_t = 1e-4 with max|F| < 1e-12 and |p − p_t| <= 1e-4 p_t.
   LAMMPS: ``fix box/relax`` refuses the damped-dynamics minimisers, so the O'Hern bisection at
   fixed box is scripted here: from random centres at φ = 0.80 (the diameters of hgrain's
   scene for the seed), ``minimize 0 1e-12`` with ``min_style fire`` and ``min_modify norm max``
   (max over disks of |F|) at each φ, or until U/N < 1e-16 (unjammed, p = 0: ``fix halt``);
   the box rescaled with the centres (``change_box … remap``), its step in ln L 0.02 halved at
   each reversal (hgrain's bisection rule).  A jump of p(φ) across the target (a rearrangement)
   collapses the step onto the jump without ever meeting the tolerance: below ``MIN_STEP`` the
   step is reset to ``REBRACKET`` and the bracket sought anew from the state reached (counted
   in the table).  Time step 0.05, LAMMPS's default ``tmax`` 10, so FIRE's largest step is 0.5:
   on one stage of an N = 256 packing 0.3 … 0.6 converge in ~1500 steps and 0.7 or more take
   ten times as many.  hgrain: ``packing.jam`` with ``protocol="bisection"`` and the default
   ``"enthalpy"``, ftol chosen so that max|F| < 1e-12 absolute.

Every final state of both codes is evaluated again by hgrain (``Packing.from_arrays``: the
virial pressure and the largest net force under the same law), so the accuracy columns compare
like with like.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
import time

import numpy as np

import packing
from benchmarks._report import add_figure_option, header, table, write_figure
from packing import lammps as lmp
from packing.law import net_forces
from packing.scene import box_for

P_T = 1e-4
PTOL = 1e-4
FMAX_ABS = 1e-12          # target max|F| (absolute)
HGRAIN_FTOL = 5e-9        # relative to <f> ≈ 1.2e-4 at p = 1e-4: max|F| ≈ 6e-13 < 1e-12
UNJAM_U = 1e-16           # LAMMPS bisection: energy per disk below this = unjammed
PHI_INIT = 0.80
STEP0 = 0.02              # first step in ln L (hgrain's bisection rule)
MIN_STEP = 1e-12          # a step below this without convergence: the bisection collapsed
REBRACKET = 1e-3          # ... and starts a new bracket with this step
MAX_REBRACKETS = 20
DT = 0.05                 # LAMMPS time step; FIRE's largest is tmax = 10 times it
MAX_STAGE_STEPS = 2_000_000
MAX_STAGES = 400
SEEDS = (0, 1, 2)


# -------------------------------------------------------------------------- helpers --------
def _version(mod):
    try:
        from importlib.metadata import version

        return f"lammps {version('lammps')} (LAMMPS {mod.lammps(cmdargs=_QUIET).version()})"
    except Exception:  # a version string only: never fail the benchmark for it
        return "lammps ?"


_QUIET = ["-log", "none", "-screen", "none", "-nocite"]


def _evaluate(positions, radii, box):
    """(max|F|, p, <f>) of a periodic configuration under hgrain's default law, by hgrain."""
    pk = packing.Packing.from_arrays(positions, radii, box, warn=False)
    c = pk.contacts
    f = pk.law_forces()
    F = net_forces(c.a, c.b, c.normal, f, pk.n)
    on = f > 0
    return (float(np.hypot(F[:, 0], F[:, 1]).max()), pk.pressure,
            float(f[on].mean()) if on.any() else math.nan)


class _Lammps:
    """A LAMMPS instance started from the files hgrain writes for a packing, FIRE set up."""

    def __init__(self, mod, pk, folder):
        path = os.path.join(folder, "start.data")
        pk.to_lammps_data(path)
        self.n = pk.n
        self.lm = mod.lammps(cmdargs=_QUIET)
        cwd = os.getcwd()
        try:
            os.chdir(folder)             # the script names its data file by its base name
            self.lm.file("start.in")
        finally:
            os.chdir(cwd)
        self.lm.commands_string(f"min_style fire\nmin_modify norm max\ntimestep {DT}\n"
                                "variable u equal pe\n"
                                f"fix unjam all halt 25 v_u < {UNJAM_U * pk.n!r} "
                                "error continue\n")

    def steps(self) -> int:
        return int(self.lm.get_thermo("step"))

    def minimise(self, ftol, max_steps):
        self.lm.command(f"minimize 0.0 {ftol!r} {max_steps} {10 * max_steps}")

    def state(self):
        """(positions in the id order, box side, pressure, energy)."""
        lm = self.lm
        ids = lm.numpy.extract_atom("id")[: self.n]
        x = np.array(lm.numpy.extract_atom("x")[: self.n, :2][np.argsort(ids)])
        lo, hi = lm.extract_box()[:2]
        return x - np.array(lo[:2]), hi[0] - lo[0], lm.get_thermo("press"), lm.get_thermo("pe")

    def rescale(self, side):
        self.lm.command(f"change_box all x final 0 {side!r} y final 0 {side!r} remap units box")

    def close(self):
        self.lm.close()


# ------------------------------------------------------------ 1. cost of one FIRE step ------
def step_cost(mod, sizes, reps, steps, folder):
    from benchmarks.peer_jaxmd import _HgrainSteps
    from packing.protocols import _spatial_order

    rows = []
    for n in sizes:
        pk = packing.jam(packing.Scene(n=n, pressure=P_T, seed=0))
        rad = np.asarray(pk.radii)
        L = np.array(tuple(pk.box))
        s = np.asarray(pk.positions) / L
        order = _spatial_order(s, L, float(2.0 * rad.max()))  # hgrain's own ordering, for both
        s, rad = np.ascontiguousarray(s[order]), np.ascontiguousarray(rad[order])
        same = packing.Packing.from_arrays(s * L, rad, tuple(L), warn=False)
        hg = _HgrainSteps(s, L, rad, steps)
        lm = _Lammps(mod, same, folder)

        def lammps_run():
            t0 = time.perf_counter()
            before = lm.steps()
            lm.minimise(0.0, steps)
            dt = time.perf_counter() - t0
            if lm.steps() - before != steps:
                raise RuntimeError(f"LAMMPS ran {lm.steps() - before} of {steps} steps")
            return dt

        hg.run()
        lammps_run()  # warm (caches, neighbour lists) outside the timings
        th, tl = [], []
        for _ in range(reps):      # alternate the codes
            th.append(hg.run())
            tl.append(lammps_run())
        lm.close()
        us_h = [1e6 * t / steps for t in th]
        us_l = [1e6 * t / steps for t in tl]
        rows.append([n, f"{pk.phi:.4f}", steps, reps, min(us_l), statistics.median(us_l),
                     min(us_h), statistics.median(us_h), min(us_l) / min(us_h),
                     statistics.median(us_l) / statistics.median(us_h)])
        print(f"  N={n}: LAMMPS {min(us_l):.1f} us/step, hgrain {min(us_h):.1f} us/step",
              flush=True)
    return rows


STEP_COLUMNS = [("N", "{}"), ("phi", "{}"), ("steps/run", "{}"), ("runs", "{}"),
                ("LAMMPS best us", "{:.1f}"), ("LAMMPS median us", "{:.1f}"),
                ("hgrain best us", "{:.1f}"), ("hgrain median us", "{:.1f}"),
                ("ratio best", "{:.1f}x"), ("ratio median", "{:.1f}x")]


# ------------------------------------------------------------------ 2. the full task -------
def lammps_bisection(mod, n, seed, folder, time_cap):
    """The O'Hern bisection in LAMMPS (module docstring): a result record."""
    diam = packing.Scene(n=n, pressure=P_T, seed=seed).diameters(np.random.default_rng(seed))
    rad = 0.5 * diam
    side = box_for(diam, PHI_INIT, 1.0)[0]
    x = np.random.default_rng(seed).uniform(0.0, side, (n, 2))
    start = packing.Packing.from_arrays(x, rad, (side, side), warn=False)  # random: no balance
    lm = _Lammps(mod, start, folder)
    step, direction, stages, rebrackets = STEP0, 0, 0, 0
    why = f"bisection did not bracket p_t in {MAX_STAGES} stages"
    steps0 = lm.steps()
    t0 = time.perf_counter()
    p = math.nan
    for _ in range(MAX_STAGES):
        if time.perf_counter() - t0 > time_cap:
            why = f"time cap {time_cap:.0f} s"
            break
        before = lm.steps()
        lm.minimise(FMAX_ABS, MAX_STAGE_STEPS)
        stages += 1
        _, side, p, u = lm.state()
        if lm.steps() - before >= MAX_STAGE_STEPS:
            why = "stage step cap"
            break
        if u < UNJAM_U * n:
            p = 0.0
        if abs(p - P_T) <= PTOL * P_T:
            why = "converged"
            break
        want = 1 if p < P_T else -1
        if direction and want != direction:
            step *= 0.5
        direction = want
        if step < MIN_STEP:
            if rebrackets == MAX_REBRACKETS:
                why = f"collapsed {MAX_REBRACKETS + 1} times on a jump of p(phi)"
                break
            rebrackets += 1
            step, direction = REBRACKET, 0
        lm.rescale(side * math.exp(-want * step))
    seconds = time.perf_counter() - t0
    x, side, p_l, _ = lm.state()
    f = lm.lm.numpy.extract_atom("f")[:n, :2]
    fmax = float(np.hypot(f[:, 0], f[:, 1]).max())
    steps = lm.steps() - steps0
    lm.close()
    fmax_h, p_h, _ = _evaluate(x, rad, (side, side))
    return dict(code="LAMMPS", protocol="bisection", seed=seed, n=n, status=why, seconds=seconds,
                steps=steps, stages=stages, rebrackets=rebrackets, fmax=fmax,
                dp=abs(p_l - P_T) / P_T, phi=start.phi * (start.box.Lx / side) ** 2,
                fmax_h=fmax_h, dp_h=abs(p_h - P_T) / P_T)


def hgrain_task(n, seed, protocol):
    pk = packing.jam(packing.Scene(n=n, pressure=P_T, seed=seed, protocol=protocol),
                     ftol=HGRAIN_FTOL, ptol=PTOL)
    fmax_h, p_h, fbar = _evaluate(pk.positions, pk.radii, tuple(pk.box))
    stages = len(pk.bisection["history"]) if protocol == "bisection" and pk.bisection else None
    return dict(code="hgrain", protocol=protocol, seed=seed, n=n,
                status="converged" if pk.converged else "not converged", seconds=pk.seconds,
                steps=pk.steps, stages=stages, rebrackets=None, fmax=pk.residual * fbar,
                dp=abs(pk.pressure - P_T) / P_T, phi=pk.phi, fmax_h=fmax_h,
                dp_h=abs(p_h - P_T) / P_T)


TASK_COLUMNS = [("code", "{}"), ("protocol", "{}"), ("seed", "{}"), ("status", "{}"),
                ("seconds", "{:.2f}"), ("FIRE steps", "{}"), ("us/step", "{:.1f}"),
                ("stages", "{}"), ("re-brackets", "{}"), ("max|F|", "{:.2e}"),
                ("|p-p_t|/p_t", "{:.1e}"), ("phi", "{:.5f}"), ("max|F| hgrain-eval", "{:.2e}"),
                ("|p-p_t|/p_t hgrain-eval", "{:.1e}")]


def _task_row(r):
    return [r["code"], r["protocol"], r["seed"], r["status"], r["seconds"], r["steps"],
            1e6 * r["seconds"] / max(r["steps"], 1), r["stages"], r["rebrackets"], r["fmax"],
            r["dp"], r["phi"], r["fmax_h"], r["dp_h"]]


# ------------------------------------------------------------------------------ main -------
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="fewer repeats, one seed and N = 256 for the task (about a minute)")
    ap.add_argument("--n", type=int, default=1024,
                    help="disks in the full task (default 1024)")
    ap.add_argument("--no-steps", action="store_true",
                    help="skip table 1 (the cost of one FIRE step)")
    add_figure_option(ap, "peer_lammps")
    args = ap.parse_args(argv)
    try:
        mod = lmp.lammps_module()
    except ImportError as exc:
        print(f"LAMMPS is not available ({str(exc).splitlines()[0]}); install it with "
              "`pip install lammps mpich` to run this peer benchmark (skipped).")
        return 0
    quick = args.quick
    reps = 3 if quick else 7
    steps = 2000
    seeds = SEEDS[:1] if quick else SEEDS
    n_task = 256 if quick else args.n
    time_cap = 300.0

    print(header("hgrain vs LAMMPS peer benchmark (2D bidisperse harmonic disks, periodic, "
                 "hgrain's default law)",
                 peer=_version(mod) + ", serial (one MPI rank)",
                 kernels="hgrain: numba, 1 thread; LAMMPS: pair_style harmonic/cut, "
                         "min_style fire, 1 rank"))
    packing.jam(packing.Scene(n=16, seed=0))   # compile numba outside the timings
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        rows = [] if args.no_steps else step_cost(mod, [1024, 4096], reps, steps, folder)
        if rows:
            print(f"\n1. cost of one FIRE step on a jammed packing (hgrain's, p = {P_T:.0e}, "
                  f"seed 0, same positions and order for both; fixed box; {steps} steps per "
                  "run, runs of the two codes alternating, best and median; us = microseconds "
                  "per step; ratio = LAMMPS / hgrain)\n   LAMMPS: minimize 0 0 with min_style "
                  "fire (neighbour list: bin, skin 0.3, checked every step); hgrain: "
                  "packing._kernels.fire_run with the arrays of protocols._fire")
            print(table(rows, STEP_COLUMNS))
        results = []
        for seed in seeds:   # interleave codes seed by seed
            for protocol in ("bisection", "enthalpy"):
                r = hgrain_task(n_task, seed, protocol)
                results.append(r)
                print(f"  hgrain {protocol} seed {seed}: {r['seconds']:.1f} s, {r['steps']} "
                      "steps", flush=True)
            r = lammps_bisection(mod, n_task, seed, folder, time_cap)
            results.append(r)
            print(f"  LAMMPS bisection seed {seed}: {r['seconds']:.1f} s, {r['steps']} steps, "
                  f"{r['status']}", flush=True)
    results.sort(key=lambda r: (r["code"] != "LAMMPS", r["protocol"], r["seed"]))
    print(f"\n2. the full task: N = {n_task}, p_t = {P_T:.0e}, max|F| < {FMAX_ABS:.0e} "
          f"(absolute), |p - p_t| <= {PTOL:.0e} p_t\n   LAMMPS: O'Hern bisection on ln L at "
          f"fixed box per stage (minimize to max|F| < {FMAX_ABS:.0e} or U/N < {UNJAM_U:.0e}, "
          f"time step {DT}, FIRE's largest {10 * DT:g}), re-bracketed after a collapse; "
          "hgrain: packing.jam, protocol bisection and enthalpy")
    print(table([_task_row(r) for r in results], TASK_COLUMNS))

    def med(code, protocol):
        v = [r["seconds"] for r in results if r["code"] == code and r["protocol"] == protocol]
        return statistics.median(v) if v else math.nan

    tl = med("LAMMPS", "bisection")
    for protocol in ("bisection", "enthalpy"):
        th = med("hgrain", protocol)
        print(f"time ratio LAMMPS bisection / hgrain {protocol} (medians over seeds): "
              f"{tl:.2f} s / {th:.2f} s = {tl / th:.1f}x")
    print(f"\nnotes: hgrain jam ftol = {HGRAIN_FTOL:g} (relative to <f>); its max|F| = residual "
          "x <f>. LAMMPS max|F| from its own forces at the end, |p - p_t| from its pressure "
          "(thermo press: the 2D virial over the area, zero velocities). The hgrain-eval "
          "columns re-evaluate every final state with hgrain (Packing.from_arrays). Both "
          "codes' seconds include everything but start-up (numba compiled beforehand; LAMMPS "
          "started from the written files). LAMMPS starts from its own random centres (the "
          "same diameters): per-seed rows are not the same packing across codes.")
    print(f"total benchmark wall time {time.perf_counter() - t_all:.0f} s")
    figure(args.fig, rows, results)
    return 0


# ----------------------------------------------------------------------------- figure -----
def figure(path, step_rows, task_results):
    """Write the peer-comparison figure from the rows of tables 1 and 2.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    step_rows : list of list
        Table 1 rows as :func:`step_cost` builds them (see ``STEP_COLUMNS``); may be empty.
    task_results : list of dict
        Table 2 records as :func:`lammps_bisection` and :func:`hgrain_task` return them (keys
        ``code``, ``protocol``, ``seed``, ``seconds``, ``status``, ``fmax_h``, ``dp_h``).
    """
    return write_figure(path, _draw, list(step_rows), list(task_results))


def _draw(plt, step_rows, task_results):
    """Seconds of the full task per code and protocol, with the µs per FIRE step of table 1
    in the legend (left); the accuracy each run reached, by hgrain's evaluation (right)."""
    fig, (ax_t, ax_a) = plt.subplots(1, 2, figsize=(10.5, 4.3))
    groups = []
    for res in task_results:
        if (res["code"], res["protocol"]) not in groups:
            groups.append((res["code"], res["protocol"]))
    groups.sort(key=lambda g: (g[0] != "LAMMPS", g[1]))
    colors = {("LAMMPS", "bisection"): "C1", ("hgrain", "bisection"): "C0",
              ("hgrain", "enthalpy"): "C2"}
    for i, key in enumerate(groups):
        got = [res for res in task_results if (res["code"], res["protocol"]) == key]
        sec = np.array([res["seconds"] for res in got], dtype=float)
        ok = np.array([res["status"].startswith("converged") for res in got])
        color = colors.get(key, "C4")
        xs = np.full(sec.size, float(i))
        ax_t.plot(xs[ok], sec[ok], "o", color=color, alpha=0.8)
        ax_t.plot(xs[~ok], sec[~ok], "x", color="C3")
        med = float(np.median(sec))
        ax_t.plot([i - 0.25, i + 0.25], [med, med], "-", color=color, lw=2)
        ax_t.annotate(f"{med:.2f} s", (i + 0.28, med), va="center", fontsize=8)
        ax_a.plot([res["fmax_h"] for res in got], [max(res["dp_h"], 1e-16) for res in got],
                  "o" if key[0] == "LAMMPS" else "s", color=color, mfc="none", ms=8,
                  label=f"{key[0]} {key[1]}")
    if groups:
        ax_t.set_xticks(range(len(groups)))
        ax_t.set_xticklabels([f"{c}\n{p}" for c, p in groups])
        ax_t.set_xlim(-0.6, len(groups) - 0.1)
    for r in step_rows:
        ax_t.plot([], [], " ", label=f"N = {r[0]}: {r[4]:.1f} µs (LAMMPS), {r[6]:.1f} µs "
                                     "(hgrain) per FIRE step")
    ax_t.plot([], [], "x", color="C3", label="not converged")
    ax_t.set_yscale("log")
    ax_t.set_ylabel("wall time to a jammed packing (s)")
    sizes = sorted({res["n"] for res in task_results if "n" in res})
    at = f"N = {', '.join(map(str, sizes))}, " if sizes else ""
    ax_t.set_title(f"full task: {at}p_t = {P_T:.0e}, max|F| < {FMAX_ABS:.0e}")
    ax_t.legend(fontsize=7)
    ax_a.axvline(FMAX_ABS, color="0.5", ls=":", lw=1)
    ax_a.axhline(PTOL, color="0.5", ls=":", lw=1)
    ax_a.set_xscale("log")
    ax_a.set_yscale("log")
    ax_a.set_xlabel("max|F| of the final state (hgrain's evaluation)")
    ax_a.set_ylabel("|p − p_t| / p_t (hgrain's evaluation)")
    ax_a.set_title("accuracy reached (dotted: the task's tolerances)")
    ax_a.legend(fontsize=7)
    for ax in (ax_t, ax_a):
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    raise SystemExit(main())
