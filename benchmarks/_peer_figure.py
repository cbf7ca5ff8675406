"""The figure of the jax-md peer comparison (``python -m benchmarks.peer_jaxmd --fig``), drawn
from the rows of its two tables; kept apart so that the comparison itself reads in one sitting."""

from __future__ import annotations

import numpy as np

from benchmarks._report import tidy_log


def draw_peer(plt, step_rows, task_results, *, p_t, fmax_abs):
    """Draw the figure of :func:`benchmarks.peer_jaxmd.figure`: µs per FIRE step of both codes
    against N (left), seconds of the full task per code and protocol (right); ``p_t`` and
    ``fmax_abs`` are the task's target pressure and force threshold, for the titles."""
    fig, (ax_s, ax_t) = plt.subplots(1, 2, figsize=(10.5, 4.3))
    if step_rows:
        r = np.array([[x[0], x[4], x[5], x[6], x[7]] for x in step_rows], dtype=float)
        n = r[:, 0]
        ax_s.loglog(n, r[:, 1], "o-", color="C1", label="jax-md, best of runs")
        ax_s.loglog(n, r[:, 2], "o", mfc="none", color="C1", label="jax-md, median")
        ax_s.loglog(n, r[:, 3], "s-", color="C0", label="hgrain, best of runs")
        ax_s.loglog(n, r[:, 4], "s", mfc="none", color="C0", label="hgrain, median")
        two = np.array([x[11] if len(x) > 11 else np.nan for x in step_rows], dtype=float)
        if np.isfinite(two).any():
            ax_s.loglog(n, two, "D-", color="C2", label="hgrain, 2 threads, best")
        for k in range(len(n)):
            ax_s.annotate(f"jax-md / hgrain {r[k, 1] / r[k, 3]:.1f}x",
                          (n[k], np.sqrt(r[k, 1] * r[k, 3])), ha="center", fontsize=8,
                          color="0.3")
        ax_s.set_xlabel("N (disks)")
        ax_s.set_ylabel("time per FIRE step (µs)")
        ax_s.set_title(f"one FIRE step, jammed packing, p = {p_t:.0e}")
        ax_s.legend(fontsize=7)
        tidy_log(ax_s, n)
    else:
        ax_s.text(0.5, 0.5, "table 1 not run", ha="center", va="center",
                  transform=ax_s.transAxes)
    groups = []
    for res in task_results:
        key = (res["code"], res["protocol"])
        if key not in groups:
            groups.append(key)
    groups.sort(key=lambda g: (g[0] != "jax-md", g[1]))
    for i, (code, protocol) in enumerate(groups):
        got = [res for res in task_results if (res["code"], res["protocol"]) == (code, protocol)]
        sec = np.array([res["seconds"] for res in got], dtype=float)
        ok = np.array([res["status"].startswith("converged") for res in got])
        color = "C1" if code == "jax-md" else "C0"
        x = np.full(sec.size, float(i))
        ax_t.plot(x[ok], sec[ok], "o", color=color, alpha=0.8)
        ax_t.plot(x[~ok], sec[~ok], "x", color="C3")
        med = float(np.median(sec))
        ax_t.plot([i - 0.25, i + 0.25], [med, med], "-", color=color, lw=2)
        ax_t.annotate(f"{med:.2f} s", (i + 0.28, med), va="center", fontsize=8)
    if groups:
        ax_t.set_xticks(range(len(groups)))
        ax_t.set_xticklabels([f"{c}\n{p}" for c, p in groups])
        ax_t.set_xlim(-0.6, len(groups) - 0.1)
    ax_t.plot([], [], "x", color="C3", label="not converged")
    ax_t.plot([], [], "-", color="0.3", lw=2, label="median over seeds")
    ax_t.set_yscale("log")
    ax_t.set_ylabel("wall time to a jammed packing (s, compile excluded)")
    ax_t.set_title(f"full task: N = 1024, p_t = {p_t:.0e}, max|F| < {fmax_abs:.0e}")
    ax_t.legend(fontsize=7)
    for ax in (ax_s, ax_t):
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig
