"""Figures of ``stats`` (matplotlib imported lazily, Agg backend unless one is already chosen).

Each function draws on ``ax`` (a new figure when None) and returns the axes.
"""

from __future__ import annotations

import math

import numpy as np


def _axes(ax, polar=False):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if ax is None:
        fig = plt.figure(figsize=(5, 4))
        ax = fig.add_subplot(111, projection="polar" if polar else None)
    return ax


def force_distribution(dists, ax=None, labels=None):
    """Semilog P(f) with Poisson bars; ``dists`` one :class:`stats.ForceDistribution` or a list.
    Empty bins are not drawn (a log axis has no 0)."""
    ax = _axes(ax)
    dists = dists if isinstance(dists, (list, tuple)) else [dists]
    labels = labels or [None] * len(dists)
    for d, lab in zip(dists, labels):
        ok = d.counts > 0
        ax.errorbar(d.centres[ok], d.density[ok], yerr=d.density_err[ok], fmt="o-", ms=3,
                    capsize=2, label=lab if lab is None else f"{lab} (n = {d.n})")
    ax.set_yscale("log")
    ax.set_xlabel("f / ⟨f⟩" if dists[0].normalize == "mean" else "f")
    ax.set_ylabel("P(f)")
    if any(labels):
        ax.legend(fontsize=8)
    return ax


def fabric_rose(hist, ax=None, fabric=None):
    """Rose of the contact-angle density (a :class:`stats.AngleHistogram`) with the second-order
    Fourier form of the fabric tensor when ``fabric`` is given."""
    ax = _axes(ax, polar=True)
    width = np.diff(hist.edges)
    ax.bar(hist.centres, hist.density, width=width, alpha=0.6, edgecolor="k", linewidth=0.3)
    if fabric is not None:
        t = np.linspace(0, 2 * math.pi, 361)
        ax.plot(t, (1 + fabric.anisotropy * np.cos(2 * (t - fabric.direction))) / (2 * math.pi),
                "r-", lw=1, label=f"a = {fabric.anisotropy:.3f}")
        ax.legend(fontsize=8, loc="lower left")
    ax.set_title("contact angles", fontsize=9)
    return ax


def gap_distribution(p4, ax=None, bins=60):
    """Histogram of the ccw gaps of the Z = 4 grains (:class:`stats.P4Theta`) with the range of
    the steric bounds and the violation count."""
    ax = _axes(ax)
    g = np.degrees(p4.gaps.ravel())
    ax.hist(g, bins=bins, density=True, alpha=0.7)
    lo, hi = np.degrees(p4.bound.min()), np.degrees(p4.bound.max())
    ax.axvspan(lo, hi, color="r", alpha=0.15, label=f"steric bounds {lo:.1f}–{hi:.1f}°")
    ax.set_xlabel("gap Δ (degrees)")
    ax.set_ylabel("density")
    ax.set_title(f"{p4.n} Z = 4 grains; {100 * p4.violation_fraction:.2f} % of gaps below "
                 f"bound (min margin {math.degrees(p4.min_margin):.2g}°)", fontsize=8)
    ax.legend(fontsize=8)
    return ax


def layer_loads(ly, ax=None):
    """W_j along the axis against the expected σ L (:class:`stats.Layers`)."""
    ax = _axes(ax)
    ax.plot(ly.x, ly.loads / ly.expected - 1.0, "o-", ms=2)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel(ly.axis)
    ax.set_ylabel("W_j / expected − 1")
    ax.set_title(f"max |rel. dev.| = {ly.max_rel_dev:.2e}", fontsize=9)
    return ax


def layer_entropy(le, ax=None):
    """H_j with its jackknife band (:class:`stats.LayerEntropy`); excluded layers are marked."""
    ax = _axes(ax)
    x = le.x[le.layer]
    ax.plot(x, le.H, "o-", ms=3, label="H_j")
    if le.n_groups:
        ax.fill_between(x, le.H - le.H_err, le.H + le.H_err, alpha=0.3, label="± jackknife s.e.")
    bad = [i for i, _ in le.excluded]
    if bad:
        for xb in le.x[bad]:
            ax.axvline(xb, color="0.8", lw=0.5)
    ax.set_xlabel(le.axis)
    ax.set_ylabel("H (nats)")
    ax.set_title(f"{le.n_packings} packings, {len(bad)} layers excluded", fontsize=9)
    ax.legend(fontsize=8)
    return ax


def correlation(corr, ax=None):
    """Force–angle correlation C(Δ) with error bars (:class:`stats.ForceAngleCorrelation`)."""
    ax = _axes(ax)
    ok = corr.pairs > 0
    ax.errorbar(np.degrees(corr.centres[ok]), corr.correlation[ok], yerr=corr.error[ok], fmt="o-",
                capsize=2)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.axvline(90.0, color="0.6", lw=0.5, ls="--")
    ax.set_xlabel("angular separation (degrees)")
    ax.set_ylabel("C(Δ)")
    return ax
