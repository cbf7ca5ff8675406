"""Jamming criticality from hgrain's own packings: θ_e, θ_ℓ and γ against the mean-field values,
their lower cutoffs against p, and Δz, φ against p and pN².

    python -m benchmarks.criticality --data DIR              # the record (N = 256, 1024)
    python -m benchmarks.criticality --data DIR --with-4096  # and N = 4096 (p = 1e-5, 1e-7)
    python -m benchmarks.criticality --data DIR --quick      # small ensembles, minutes

Ensembles are jammed with :func:`packing.ensemble` into ``DIR/crit-{N}-{p}`` (seeds 0 … count−1,
resumable: members already there are reused, so a second run only analyses).  Per ensemble the
benchmark prints what it cost (mean jam and solve seconds per packing), Δz = z − z_iso and φ;
for the ensembles with enough forces it fits θ_e, θ_ℓ and γ (:func:`stats.criticality`,
window rule of :mod:`stats.jamming.powerlaw`, bootstrap over packings) and prints the windows,
whose lower ends are the lower cutoffs of the power laws.  For the largest N = 1024 ensemble at
the lowest p (the main one) it also refits with changed window parameters, to show how far the
exponents move.  The p^½ law of Δz and the collapse of N·Δz in pN² (Goodrich, Liu, Nagel 2012)
come from :func:`stats.pressure_scaling`.  After the tables the figure (``--fig``, default
``docs/bench_criticality.png``) shows the cumulative distributions of the main ensemble with the
mean-field slopes, and N·Δz against pN².
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure

#: (N, p, packings) of the record; the last N = 1024 entry is the main ensemble
RECORD = [(256, 1e-3, 10), (256, 1e-4, 10), (256, 1e-5, 10), (256, 1e-6, 10), (256, 1e-7, 10),
          (1024, 1e-3, 10), (1024, 1e-4, 10), (1024, 1e-5, 30), (1024, 1e-6, 30),
          (1024, 1e-7, 100)]
BIG = [(4096, 1e-5, 8), (4096, 1e-7, 16)]
QUICK = [(256, 1e-4, 6), (256, 1e-6, 6), (1024, 1e-5, 6), (1024, 1e-7, 12)]
#: refits of the main ensemble: (label, keyword arguments of stats.criticality)
VARIANTS = [("default", {}), ("decades 1.5", {"decades": 1.5}), ("decades 2.5", {"decades": 2.5}),
            ("n_floor 30", {"n_floor": 30}), ("f_hi 0.2, h_hi 0.02", {"f_hi": 0.2, "h_hi": 0.02}),
            ("per_packing 1", {"per_packing": 1.0}),
            ("rule all (3 contacts/buckler)", {"rule": "all"})]


def folder(data, n, p):
    return os.path.join(data, f"crit-{n}-{p:.0e}".replace("e-0", "e-"))


def make(data, n, p, count, workers):
    import packing

    out = folder(data, n, p)
    r = packing.ensemble(packing.Scene(n=n, pressure=p), range(count), out, workers=workers,
                         progress=False)
    return out, r


def jam_seconds(out):
    """Mean wall seconds of one jam, from the ensemble manifest (the files do not keep it)."""
    import json

    with open(os.path.join(out, "manifest.json")) as fh:
        members = json.load(fh).get("members", {})
    secs = [m["seconds"] for m in members.values() if m.get("seconds") is not None]
    return float(np.mean(secs)) if secs else math.nan


def collect(pks):
    """PackingSamples of the converged, rigid packings, and how many were left out."""
    import forces
    import stats

    out, skipped = [], 0
    for q in pks:
        if not q.converged or q.excess < 0:
            skipped += 1
            continue
        try:
            out.append(stats.packing_sample(q))
        except forces.NotRigidError:
            skipped += 1
    return out, skipped


def fmt_ci(value, ci):
    if not math.isfinite(value):
        return "-"
    return f"{value:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]"


def verdict(ci, theory):
    if not all(math.isfinite(v) for v in ci):
        return "no interval"
    return "agrees" if ci[0] <= theory <= ci[1] else "disagrees"


def main(argv=None):
    import packing
    import stats

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="folder for the ensembles (created)")
    ap.add_argument("--quick", action="store_true", help="small ensembles (a few minutes)")
    ap.add_argument("--with-4096", action="store_true", help="also N = 4096 ensembles")
    ap.add_argument("--workers", type=int, default=1, help="jam processes (default 1)")
    ap.add_argument("--boot", type=int, default=200, help="bootstrap resamples (default 200)")
    add_figure_option(ap, "criticality")
    args = ap.parse_args(argv)
    specs = QUICK if args.quick else RECORD + (BIG if args.with_4096 else [])
    os.makedirs(args.data, exist_ok=True)
    print(header("hgrain jamming criticality: small forces, bucklers and gaps",
                 ensembles=", ".join(f"N={n} p={p:.0e} x{c}" for n, p, c in specs),
                 bootstrap=args.boot))
    rows, crit_rows, states, fits, packs = [], [], [], {}, {}
    for n, p, count in specs:
        t0 = time.perf_counter()
        out, r = make(args.data, n, p, count, args.workers)
        jam_wall = time.perf_counter() - t0
        pks = list(packing.iter_packings(out))[:count]
        jam_s = jam_seconds(out)
        t0 = time.perf_counter()
        samples, skipped = collect(pks)
        st = stats.jamming.ensemble_state(samples)
        states.append(st)
        try:
            fit = stats.criticality(samples, n_boot=args.boot)
        except stats.InputError as exc:
            print(f"  N={n} p={p:.0e}: no exponent fit ({exc})", flush=True)
            fit = None
        analysis = time.perf_counter() - t0
        rows.append([n, p, st.n_packings, skipped, len(r.made), jam_s,
                     float(np.mean([x.seconds for x in samples])), p * n * n, st.dz, st.dz_sem,
                     st.phi, st.phi_sem, max(x.residual for x in samples),
                     max(x.force_error for x in samples),
                     100 * sum(x.n_bucklers for x in samples)
                     / sum(x.n_backbone for x in samples),
                     sum(max(x.n_mismatch, 0) for x in samples)])
        if fit is not None:
            s = fit.summary()
            fits[(n, p)] = fit
            packs[(n, p)] = pks
            crit_rows.append([n, p, st.n_packings, s["n_extended"], s["n_localized"],
                              fmt_ci(fit.theta_e, fit.theta_e_ci), fit.extended.x_lo,
                              fit.extended.x_hi, fmt_ci(fit.theta_l, fit.theta_l_ci),
                              fit.localized.x_lo, fit.localized.x_hi,
                              fmt_ci(fit.gamma, fit.gamma_ci), fit.gaps.x_lo, fit.gaps.x_hi,
                              "".join("F" if f.at_floor else "-" for f in
                                      (fit.extended, fit.localized, fit.gaps))])
        print(f"  N={n} p={p:.0e}: {st.n_packings} packings, jammed {len(r.made)} new in "
              f"{jam_wall:.0f} s, analysed in {analysis:.0f} s", flush=True)

    print("\n1. Ensembles: cost, Δz = z − z_iso, φ, precision (forces in units of <f>)")
    print(table(rows, [("N", "{}"), ("p", "{:.0e}"), ("used", "{}"), ("left out", "{}"),
                       ("new", "{}"), ("jam s/pk", "{:.2f}"), ("solve s/pk", "{:.3f}"),
                       ("pN^2", "{:.3g}"), ("dz", "{:.3e}"), ("sem", "{:.1e}"),
                       ("phi", "{:.5f}"), ("sem", "{:.5f}"), ("max resid", "{:.1e}"),
                       ("force err", "{:.1e}"), ("bucklers %", "{:.1f}"),
                       ("Lami mism.", "{}")]))
    print("\n2. Exponents (95 % bootstrap intervals over packings) and fit windows; x_lo is "
          "the lower cutoff\n   of the power law (F: at the floor, the cutoff is at or below "
          "it); theory θ_e = 0.42311,\n   θ_ℓ = 0.17462, γ = 0.41269")
    print(table(crit_rows, [("N", "{}"), ("p", "{:.0e}"), ("pk", "{}"), ("n_ext", "{}"),
                            ("n_loc", "{}"), ("theta_e", "{}"), ("lo", "{:.2g}"),
                            ("hi", "{:.2g}"), ("theta_l", "{}"), ("lo", "{:.2g}"),
                            ("hi", "{:.2g}"), ("gamma", "{}"), ("lo", "{:.2g}"),
                            ("hi", "{:.2g}"), ("floor", "{}")]))
    # the main ensemble: the lowest pressure of the largest N = 1024 (else any) ensemble fitted
    keys = [k for k in fits if k[0] == 1024] or list(fits)
    main_key = min(keys, key=lambda k: k[1]) if keys else None
    main_fit = fits.get(main_key)
    if main_fit is not None:
        print(f"\n3. Main ensemble N = {main_key[0]}, p = {main_key[1]:.0e}: refits with "
              f"changed windows")
        vrows = []
        for label, kw in VARIANTS:
            # a new localized rule needs the packings again; the others refit the samples
            src = packs[main_key] if "rule" in kw else list(main_fit.samples)
            v = main_fit if not kw else stats.criticality(src, n_boot=args.boot, **kw)
            vrows.append([label, fmt_ci(v.theta_e, v.theta_e_ci),
                          f"{v.extended.x_lo:.2g}-{v.extended.x_hi:.2g}",
                          fmt_ci(v.theta_l, v.theta_l_ci),
                          f"{v.localized.x_lo:.2g}-{v.localized.x_hi:.2g}",
                          fmt_ci(v.gamma, v.gamma_ci), f"{v.gaps.x_lo:.2g}-{v.gaps.x_hi:.2g}"])
        print(table(vrows, [("window rule", "{}"), ("theta_e", "{}"), ("window", "{}"),
                            ("theta_l", "{}"), ("window", "{}"), ("gamma", "{}"),
                            ("window", "{}")]))
        s = main_fit.summary()
        print(f"   default rule against mean field: θ_e {verdict(main_fit.theta_e_ci, 0.42311)}"
              f", θ_ℓ {verdict(main_fit.theta_l_ci, 0.17462)}, "
              f"γ {verdict(main_fit.gamma_ci, 0.41269)}; max residual "
              f"{s['residual_max']:.1e} <f>, force error {s['force_error_max']:.1e} <f>, "
              f"weakest force fitted {min(main_fit.extended.x_lo, main_fit.localized.x_lo):.1e}"
              f" <f>")
    ps = stats.pressure_scaling(states)
    print(f"\n4. Δz against p (pN² >= {ps.pn2_min:g}): Δz ∝ p^{ps.exponent:.3f} ± "
          f"{ps.exponent_se:.3f} (free fit), Δz = {ps.prefactor:.3f} ± {ps.prefactor_se:.3f} "
          f"p^½; φ_J (φ = φ_J + b p): " + ", ".join(
              f"N={n}: {j:.5f} ± {e:.5f}" for n, j, e in zip(ps.sizes, ps.phi_j, ps.phi_j_se)))
    srows = [[int(n), p, x, nd, e] for n, p, x, nd, e in
             zip(ps.n, ps.pressure, ps.pn2, ps.n_dz, ps.n_dz_sem)]
    print(table(srows, [("N", "{}"), ("p", "{:.2e}"), ("pN^2", "{:.3g}"), ("N dz", "{:.3f}"),
                        ("sem", "{:.3f}")]))
    if main_fit is None:
        return
    curves = {}
    for kind, f in (("extended", main_fit.extended), ("localized", main_fit.localized),
                    ("gaps", main_fit.gaps)):
        x, F = main_fit.cdf(kind)
        curves[kind] = dict(x=x, F=F, alpha=f.alpha, ci=f.alpha_ci, x_lo=f.x_lo, x_hi=f.x_hi)
    cut_rows = [[k[0], k[1], f.extended.x_lo, f.localized.x_lo, f.gaps.x_lo]
                for k, f in sorted(fits.items())]
    figure(args.fig, curves, srows, cut_rows, main=main_key)


def figure(path, curves, scaling_rows, cut_rows, main):
    """Write the criticality figure.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    curves : dict
        "extended", "localized", "gaps" → dict(x, F, alpha, ci, x_lo, x_hi): the pooled
        cumulative distribution of the main ensemble and its fit.
    scaling_rows : list of list
        [N, p, pN², N·Δz, sem] per ensemble.
    cut_rows : list of list
        [N, p, x_lo extended, x_lo localized, x_lo gaps] per fitted ensemble.
    main : (int, float)
        (N, p) of the main ensemble, for the titles.
    """
    return write_figure(path, _draw, curves, scaling_rows, cut_rows, main)


def _draw(plt, curves, scaling_rows, cut_rows, main):
    from stats.jamming.exponents import GAMMA, THETA_E, THETA_L
    from stats.plot import fit_curve

    fig, axes = plt.subplots(1, 4, figsize=(18, 4.3))
    ax_f, ax_h, ax_c, ax_x = axes
    for ax, kind, slope, sym, color in ((ax_f, "extended", 1 + THETA_E, "θ_e", "C0"),
                                        (ax_f, "localized", 1 + THETA_L, "θ_ℓ", "C1"),
                                        (ax_h, "gaps", 1 - GAMMA, "γ", "C2")):
        c = curves[kind]
        x, F = np.asarray(c["x"]), np.asarray(c["F"])
        ax.loglog(x, F, ".", ms=1.5, color=color, alpha=0.6, label=f"{kind} (n = {x.size})")
        val = c["alpha"] - 1 if kind != "gaps" else 1 - c["alpha"]
        lo, hi = c["ci"]
        ci = (lo - 1, hi - 1) if kind != "gaps" else (1 - hi, 1 - lo)
        xs, ys = fit_curve(x, F, c["alpha"], c["x_lo"], c["x_hi"])
        ax.plot(xs, ys, color=color, lw=2,
                label=f"fit {sym} = {val:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]")
        xm = math.sqrt(c["x_lo"] * c["x_hi"])      # the guide is pinned mid-window
        km = min(int(np.searchsorted(x, xm)), F.size - 1)
        xt = np.geomspace(max(x[0], c["x_lo"] / 100), c["x_hi"] * 3, 8)
        ax.plot(xt, F[km] * (xt / x[km]) ** slope, "k--", lw=0.8,
                label=f"mean field {sym} = {slope - 1 if kind != 'gaps' else 1 - slope:.5f}")
    ax_f.set_xlabel("f / <f>")
    ax_f.set_ylabel("fraction of forces <= f")
    ax_h.set_xlabel("h = d/σ − 1 (σ = r_i + r_j)")
    ax_h.set_ylabel("gaps <= h per backbone disk")
    for ax in (ax_f, ax_h):
        ax.set_title(f"N = {main[0]}, p = {main[1]:.0e}", fontsize=9)
    r = np.array([row[:5] for row in scaling_rows], dtype=float)
    for k, n in enumerate(sorted(set(r[:, 0]))):
        sel = (r[:, 0] == n) & (r[:, 3] > 0)
        ax_c.errorbar(r[sel, 2], r[sel, 3], yerr=np.nan_to_num(r[sel, 4]), fmt="o-", ms=4,
                      capsize=2, color=f"C{k}", label=f"N = {int(n)}")
    if r.size:
        xs = np.geomspace(max(r[:, 2].min(), 1e-3), r[:, 2].max(), 20)
        top = r[np.argmax(r[:, 2])]
        ax_c.plot(xs, top[3] * np.sqrt(xs / top[2]), "k--", lw=0.8, label="∝ (pN²)^½ (guide)")
    ax_c.set_xscale("log")
    ax_c.set_yscale("log")
    ax_c.set_xlabel("p N²")
    ax_c.set_ylabel("N Δz")
    ax_c.set_title("Goodrich, Liu, Nagel collapse", fontsize=9)
    cr = np.array([row[:5] for row in cut_rows], dtype=float) if cut_rows else np.zeros((0, 5))
    for k, n in enumerate(sorted(set(cr[:, 0]))):
        sel = cr[:, 0] == n
        for j, (name, m) in enumerate((("extended", "o"), ("localized", "s"), ("gaps", "^"))):
            ax_x.loglog(cr[sel, 1], cr[sel, 2 + j], m + "-", color=f"C{j}", ms=4,
                        alpha=1.0 if k == len(set(cr[:, 0])) - 1 else 0.5,
                        label=f"{name}, N = {int(n)}")
    ax_x.set_xlabel("p")
    ax_x.set_ylabel("lower cutoff x_lo (f/<f> or h)")
    ax_x.set_title("where the power laws end", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
