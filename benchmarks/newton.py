"""Newton polishing benchmark: FIRE steps and seconds per ladder stage, with and without it.

``python -m benchmarks.newton [--cases N,p,seed ...] [--fig docs/bench_newton.png]``

For each case the same scene is jammed twice in one process, ``jam(scene)`` and
``jam(scene, newton=True)`` (docs/physics.md §3, "Newton polishing").  Printed per stage of the
pressure ladder: FIRE steps and seconds; for the polished run also how each Newton try ended,
the iterations and their seconds (a failed try leaves FIRE running as without it).  Then the
converged state
side by side: status, residual, |p − p_t|/p_t, excess contacts, φ; and the ratios
(plain / Newton) of steps and seconds within the run.  Seconds on a shared machine are only
comparable within one run.  The figure (``--fig``) shows the steps per stage of both runs.
"""

from __future__ import annotations

import argparse
import time

from benchmarks._report import add_figure_option, header, table, write_figure

DEFAULT_CASES = ["1024,1e-4,1", "1024,1e-4,2", "1024,1e-6,1", "1024,1e-6,2", "4096,1e-4,1",
                 "4096,1e-6,1"]


def _parse(case):
    try:
        n, p, seed = case.split(",")
        return int(n), float(p), int(seed)
    except ValueError:
        raise SystemExit(f"--cases: expected N,p,seed (e.g. 1024,1e-6,1), got {case!r}")


def measure(scene, newton):
    """Jam ``scene`` and record each FIRE minimisation and each Newton polish on the way.

    Returns (packing, stages) with stages a list of dicts: pressure, FIRE steps and seconds
    (the polish included), and where polishing was tried the Newton statuses of the tries
    (joined by "/"), their iterations and seconds summed.  Records by wrapping
    ``packing.protocols._fire`` and ``packing.newton.polish_state`` for the duration.
    """
    import packing
    from packing import newton as nw
    from packing import protocols

    stages, tries = [], []
    fire0, polish0 = protocols._fire, nw.polish_state

    def fire(s, L, rad, **kw):
        t0 = time.perf_counter()
        run = fire0(s, L, rad, **kw)
        newton = None
        if tries:  # the polishes tried inside this minimisation, in order
            newton = ("/".join(r[0] for r in tries), sum(r[1] for r in tries),
                      sum(r[2] for r in tries))
        tries.clear()
        stages.append(dict(p=kw["pressure"], ftol=kw["ftol"], steps=run.steps,
                           seconds=time.perf_counter() - t0, newton=newton))
        return run

    def polish(*a, **kw):
        t0 = time.perf_counter()
        res = polish0(*a, **kw)
        tries.append((res.status.value, res.iterations, time.perf_counter() - t0))
        return res

    protocols._fire, nw.polish_state = fire, polish
    try:
        p = packing.jam(scene, newton=newton, warn=False)
    finally:
        protocols._fire, nw.polish_state = fire0, polish0
    return p, stages


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=DEFAULT_CASES, help="N,p,seed triples")
    add_figure_option(ap, "newton")
    args = ap.parse_args(argv)
    cases = [_parse(c) for c in args.cases]
    import packing
    from packing import polishing

    print(header("hgrain Newton polishing benchmark",
                 polish=f"last ladder stage: Newton tried once FIRE is within ftol "
                        f"{polishing.NEWTON_FTOL:g}, ptol {polishing.NEWTON_PTOL:g}"))
    packing.jam(packing.Scene(n=64, seed=0), newton=True, warn=False)  # compile first
    stage_rows, state_rows, fig_rows = [], [], []
    for n, pt, seed in cases:
        scene = packing.Scene(n=n, pressure=pt, seed=seed)
        runs = {}
        for label, flag in (("FIRE", False), ("Newton", True)):
            p, stages = measure(scene, flag)
            runs[label] = (p, stages)
            for k, st in enumerate(stages):
                nwt = st["newton"]
                stage_rows.append([f"{n},{pt:.0e},{seed}", label, k, st["p"], st["ftol"],
                                   st["steps"], st["seconds"],
                                   "" if nwt is None else nwt[0], "" if nwt is None else nwt[1],
                                   None if nwt is None else nwt[2]])
            state_rows.append([f"{n},{pt:.0e},{seed}", label, p.message[:30], p.steps, p.seconds,
                               p.residual, abs(p.pressure - pt) / pt, p.excess, p.phi])
        (pf, sf), (pn, sn) = runs["FIRE"], runs["Newton"]
        fig_rows.append([f"N={n}\np={pt:.0e}\nseed {seed}", [s["steps"] for s in sf],
                         [s["steps"] for s in sn], pf.steps / max(pn.steps, 1),
                         pf.seconds / pn.seconds])
        print(f"  {n},{pt:.0e},{seed}: steps {pf.steps} -> {pn.steps} "
              f"({pf.steps / max(pn.steps, 1):.2f}x), seconds ratio {pf.seconds / pn.seconds:.2f}",
              flush=True)
    print("\n1. per ladder stage: FIRE steps, seconds (polishing included) and the polishes "
          "tried (a failed one leaves FIRE running untouched)")
    print(table(stage_rows, [("case", "{}"), ("run", "{}"), ("#", "{}"), ("p_k", "{:.0e}"),
                             ("ftol", "{:.0e}"), ("FIRE steps", "{}"), ("seconds", "{:.2f}"),
                             ("newton tries", "{}"), ("iter", "{}"), ("newton s", "{:.2f}")]))
    print("\n2. the converged state, and the ratios FIRE / Newton within this run")
    print(table(state_rows, [("case", "{}"), ("run", "{}"), ("status", "{}"), ("steps", "{}"),
                             ("seconds", "{:.2f}"), ("max|F|/<f>", "{:.1e}"),
                             ("|dp|/p", "{:.1e}"), ("excess", "{}"), ("phi", "{:.6f}")]))
    print(table([[r[0].replace("\n", " "), r[3], r[4]] for r in fig_rows],
                [("case", "{}"), ("steps ratio", "{:.2f}"), ("seconds ratio", "{:.2f}")]))
    figure(args.fig, fig_rows)


def figure(path, rows):
    """Steps per ladder stage, FIRE and Newton side by side, one group of bars per case.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    rows : list of [label, fire_steps_per_stage, newton_steps_per_stage, steps_ratio,
        seconds_ratio]
    """
    return write_figure(path, _draw, rows)


def _draw(plt, rows):
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(rows)), 4.2))
    for k, (label, sf, sn, rs, rt) in enumerate(rows):
        for off, steps, colour in ((-0.2, sf, "C0"), (0.2, sn, "C1")):
            bottom = 0
            for q, st in enumerate(steps):
                ax.bar(k + off, st, 0.36, bottom=bottom, color=colour,
                       alpha=0.45 + 0.55 * (q + 1) / len(steps), edgecolor="k", lw=0.4)
                bottom += st
        ax.text(k, 1.02 * max(sum(sf), sum(sn)), f"{rs:.2f}x steps\n{rt:.2f}x s",
                ha="center", va="bottom", fontsize=7)
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels([r[0] for r in rows], fontsize=7)
    ax.set_ylabel("FIRE steps (stacked by ladder stage, last on top)")
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color="C0", label="FIRE (jam default)"),
                       Patch(color="C1", label="FIRE + Newton polish (jam(newton=True))")],
              fontsize=8, loc="upper left")
    top = max(max(sum(r[1]), sum(r[2])) for r in rows) if rows else 1
    ax.set_ylim(0, 1.3 * top)
    ax.set_title("steps per ladder stage, and the ratios FIRE / Newton within one run",
                 fontsize=9)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
