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
    ax.plot(ly.x, ly.loads / ly.expected_loads - 1.0, "o-", ms=2)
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


def _power_guide(ax, x0, y0, x1, slope, **style):
    """A straight line of ``slope`` on log-log axes from (x0, y0) to abscissa x1."""
    xs = np.geomspace(x0, x1, 8)
    ax.plot(xs, y0 * (xs / x0) ** slope, **style)


def fit_curve(x, F, alpha, x_lo, x_hi, points=30):
    """The fitted law of a window drawn over a cumulative distribution (x, F) (sorted x):
    F(x_lo) + [F(x_hi) − F(x_lo)]·(x^α − x_lo^α)/(x_hi^α − x_lo^α) on [x_lo, x_hi], the
    truncated power law the likelihood fitted, placed at the counts of the data.

    Returns (xs, ys), arrays of shape (points,).
    """
    x, F = np.asarray(x), np.asarray(F)
    f_lo = F[min(int(np.searchsorted(x, x_lo)), F.size - 1)]
    f_hi = F[min(int(np.searchsorted(x, x_hi, side="right")) - 1, F.size - 1)]
    xs = np.geomspace(x_lo, x_hi, points)
    t = (xs ** alpha - x_lo ** alpha) / (x_hi ** alpha - x_lo ** alpha)
    return xs, f_lo + (f_hi - f_lo) * t


def _anchor(x, F, x_lo, x_hi):
    """(x, F) of the data at the geometric middle of a window (where guides are pinned)."""
    xm = math.sqrt(x_lo * x_hi)
    k = min(int(np.searchsorted(np.asarray(x), xm)), len(F) - 1)
    return float(x[k]), float(F[k])


def criticality(crit, axes=None):
    """Log-log cumulative distributions of a :class:`stats.Criticality`: extended and localized
    forces F(f/⟨f⟩), and gaps Z(h), each with its fit over the chosen window (solid) and the
    mean-field slope drawn from the window's lower end (dashed): 1 + θ_e, 1 + θ_ℓ, 1 − γ.

    ``axes`` is a pair of axes (a new two-panel figure when None); returns the figure.
    """
    from stats.jamming.exponents import GAMMA, THETA_E, THETA_L

    if axes is None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    ax_f, ax_h = axes
    panels = ((ax_f, "extended", crit.extended, 1 + THETA_E, "θ_e", "C0"),
              (ax_f, "localized", crit.localized, 1 + THETA_L, "θ_ℓ", "C1"),
              (ax_h, "gaps", crit.gaps, 1 - GAMMA, "γ", "C2"))
    for ax, kind, fit, slope, sym, color in panels:
        x, F = crit.cdf(kind)
        ax.loglog(x, F, ".", ms=1.5, color=color, alpha=0.6,
                  label=f"{kind} (n = {x.size})")
        val = fit.alpha - 1 if kind != "gaps" else 1 - fit.alpha
        lo, hi = fit.alpha_ci
        ci = (lo - 1, hi - 1) if kind != "gaps" else (1 - hi, 1 - lo)
        xs, ys = fit_curve(x, F, fit.alpha, fit.x_lo, fit.x_hi)
        ax.plot(xs, ys, color=color, lw=2.0,
                label=f"fit {sym} = {val:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]")
        theory = slope - 1 if kind != "gaps" else 1 - slope
        xa, ya = _anchor(x, F, fit.x_lo, fit.x_hi)
        x0 = max(float(x[0]), fit.x_lo * 1e-2)
        _power_guide(ax, x0, ya * (x0 / xa) ** slope, fit.x_hi * 3, slope, color="k", ls="--",
                     lw=0.8, label=f"mean field {sym} = {theory:.5f}")
        ax.axvline(fit.x_lo, color=color, lw=0.5, ls=":")
    ax_f.set_xlabel("f / ⟨f⟩")
    ax_f.set_ylabel("F(f): fraction of forces ≤ f")
    ax_h.set_xlabel("h = d/σ − 1 (σ = r_i + r_j)")
    ax_h.set_ylabel("Z(h): gaps ≤ h per backbone disk")
    n = len(crit.samples)
    p = float(np.mean([s.pressure for s in crit.samples]))
    sizes = sorted({s.n for s in crit.samples})
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper left")
        ax.set_title(f"{n} packings, N = {', '.join(map(str, sizes))}, p = {p:.2g}",
                     fontsize=9)
    fig = ax_f.figure
    fig.tight_layout()
    return fig


def pressure_scaling(ps, axes=None):
    """Δz against p with the p^½ fit, and the collapse N·Δz against pN² of a
    :class:`stats.PressureScaling` (one marker colour per N); returns the figure."""
    if axes is None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    ax_p, ax_c = axes
    for k, size in enumerate(ps.sizes):
        sel = (ps.n == size) & (ps.dz > 0)
        style = dict(fmt="o", ms=4, capsize=2, color=f"C{k}", label=f"N = {size}")
        ax_p.errorbar(ps.pressure[sel], ps.dz[sel], yerr=np.nan_to_num(ps.dz_sem[sel]),
                      **style)
        ax_c.errorbar(ps.pn2[sel], ps.n_dz[sel], yerr=np.nan_to_num(ps.n_dz_sem[sel]), **style)
    if math.isfinite(ps.prefactor) and np.any(ps.fit):
        xs = np.geomspace(ps.pressure.min(), ps.pressure.max(), 20)
        ax_p.plot(xs, ps.prefactor * np.sqrt(xs), "k--", lw=0.8,
                  label=f"Δz = {ps.prefactor:.2f} p^½ (pN² ≥ {ps.pn2_min:g})")
    ax_p.set_xlabel("p")
    ax_p.set_ylabel("Δz = z − z_iso")
    ax_c.set_xlabel("p N²")
    ax_c.set_ylabel("N Δz")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig = ax_p.figure
    fig.tight_layout()
    return fig
