"""The theory with a tensor β fitted to the stress against the theory with β = 0, on walled
packings under a chosen stress ratio.

``python -m benchmarks.beta [--count 40] [--n 1024] [--pressure 1e-4] [--ratios 1 1.1 1.2]
[--samples 4000000] [--weighting matched] [--workers 2] [--data DIR]
[--fig docs/bench_beta.png]``

For each ratio r = σ_yy/σ_xx, ``--count`` walled packings (``Scene(boundary="walls",
stress_ratio=r)``, seeds 1 …; kept in ``--data``/r<r> when given, else in a temporary folder)
and their Z = 4 grains more than 4 small diameters from every wall:

1. the packings' mean loads (⟨w_x⟩, ⟨w_y⟩)/⟨f⟩ (:func:`entropy.mean_loads`), split into the
   even-numbered packings (half A) and the odd-numbered ones (half B);
2. the theory with the packings' own fabric (``--weighting``, default matched) at β = 0 and at
   the deviatoric β = (β_dev, −β_dev) fitted to half A's load ratio ⟨w_y⟩/⟨w_x⟩
   (:func:`entropy.fit_beta`);
3. the load test of both on half B, which neither was fitted to (:func:`entropy.load_test`;
   both loads, so the ratio held out and the sum ⟨w_x⟩ + ⟨w_y⟩, which no β was fitted to);
4. what the fit does not touch, on all packings: the closure test (the PIT of each grain's loads
   given its angles, :func:`entropy.closure_test`) with the fixed-point P and with the
   packings' own P, the distances of P(f) (:func:`entropy.compare_pf`) and of P(w_x), P(w_y)
   in units of their means (:func:`entropy.compare_loads`) from the packings' (KS, with the
   data's floor and the paired test of the two theories), and the force-weighted fabric
   ⟨f cos 2θ⟩/⟨f⟩ of the Z = 4 grains (the theory's from its weighted samples).

Figure: the Z = 4 load ratio ⟨w_y⟩/⟨w_x⟩ of the packings and of both theories against r, and
the fitted deviatoric β_dev (β = (β_dev, −β_dev)).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure


def _fcos2(fs, angs):
    """Force-weighted <f cos 2 theta>/<f> of grouped Z = 4 grains, with a jackknife error."""
    num = np.array([float(np.sum(f.reshape(-1, 4) * np.cos(2.0 * a))) for f, a in zip(fs, angs)])
    den = np.array([float(np.sum(f)) for f in fs])
    from stats.resampling import jackknife_se

    reps = (num.sum() - num) / (den.sum() - den)
    return float(num.sum() / den.sum()), jackknife_se(reps)


def _theory_fcos2(res):
    w = np.asarray(res.weights, dtype=float)
    f = np.asarray(res.forces, dtype=float)
    th = np.asarray(res.g, dtype=float)[:, 2:]
    return float(np.sum(w[:, None] * f * np.cos(2.0 * th)) / np.sum(w[:, None] * f))


def _theory_ks_noise(res, axis):
    """The KS distance between the theory's P(w_a)/<w_a> from the even and from the odd
    angle sets of its kept samples, halved: the Monte Carlo noise of its KS against data."""
    w = np.asarray(res.weights, dtype=float)
    v = np.asarray(res.g, dtype=float)[:, axis]
    sets = np.unique(np.asarray(res.g)[:, 2], return_inverse=True)[1] % 2 == 0
    cdfs = []
    for half in (sets, ~sets):
        wh = w * half
        vh = v / (wh @ v / wh.sum())
        cdfs.append(np.cumsum(np.histogram(vh, bins=res.edges, weights=wh / wh.sum())[0]))
    return 0.5 * float(np.max(np.abs(cdfs[0] - cdfs[1])))


def _ensemble(scene, count, folder, workers):
    import packing

    t0 = time.perf_counter()
    ens = packing.ensemble(scene, range(1, count + 1), folder, workers=workers, progress=False)
    return ens.files(), len(ens.failed), time.perf_counter() - t0


def _measure(paths, samples, weighting):
    import entropy
    from entropy.compare import z4_groups

    t0 = time.perf_counter()
    cmp = entropy.beta_comparison(paths, samples=samples, fabric_weight=weighting)
    seconds = time.perf_counter() - t0
    fs, angs, _ = z4_groups(paths)
    out = dict(cmp=cmp, seconds=seconds, fcos2=_fcos2(fs, angs))
    for key, res, test in (("zero", cmp.zero, cmp.test_zero),
                           ("fitted", cmp.fit.result, cmp.test_fitted)):
        out[key] = dict(res=res, test=test,
                        fixed=entropy.closure_test(paths, res, p="fixed_point"),
                        own=entropy.closure_test(paths, res, p="packings"),
                        pf=entropy.compare_pf(res, paths), fcos2=_theory_fcos2(res),
                        wx=entropy.compare_loads(res, paths, axis="x"),
                        wy=entropy.compare_loads(res, paths, axis="y"),
                        noise=(_theory_ks_noise(res, 0), _theory_ks_noise(res, 1)))
    out["paired"] = {k: entropy.paired_difference(out["zero"][k], out["fitted"][k])
                     for k in ("pf", "wx", "wy")}
    return out


def _rows(r, n_ok, m):
    loads_rows, shape_rows = [], []
    for label, ld in (("packings, all", m["cmp"].loads), ("half A (fit)", m["cmp"].fit_half),
                      ("half B (test)", m["cmp"].test_half)):
        loads_rows.append([r, n_ok, label, ld.loads[0], ld.loads[1], ld.ratio, ld.ratio_err,
                           "", "", math.nan, math.nan])
    for key, label in (("zero", "beta = 0"), ("fitted", "fitted beta")):
        t = m[key]["test"]
        res = m[key]["res"]
        beta = res.beta
        loads_rows.append([r, n_ok, label, res.loads[0], res.loads[1],
                           res.loads[1] / res.loads[0], math.nan,
                           f"{beta[0]:+.3f}", f"{beta[1]:+.3f}", t.chi2, t.p_value])
        c_fix, c_own, pf = m[key]["fixed"], m[key]["own"], m[key]["pf"]
        wx, wy = m[key]["wx"], m[key]["wy"]
        shape_rows.append([r, label, c_fix.force_sum.outer, c_fix.force_sum.outer_err,
                           c_fix.p_value, c_own.force_sum.outer, c_own.split.outer,
                           c_own.p_value, pf.ks, pf.ks_err, pf.ks_floor, wx.ks, wx.ks_err,
                           wx.ks_floor, wy.ks, wy.ks_err, wy.ks_floor, m[key]["fcos2"],
                           m["fcos2"][0], m["fcos2"][1]])
    return loads_rows, shape_rows


LOAD_COLUMNS = [("r", "{:g}"), ("packings", "{}"), ("who", "{}"), ("<w_x>/<f>", "{:.4f}"),
                ("<w_y>/<f>", "{:.4f}"), ("ratio", "{:.4f}"), ("+-", "{:.4f}"),
                ("beta_x", "{}"), ("beta_y", "{}"), ("chi2 on B", "{:.3g}"),
                ("p on B", "{:.2g}")]
SHAPE_COLUMNS = [("r", "{:g}"), ("theory", "{}"), ("fixed-P outer", "{:.3f}"),
                 ("+-", "{:.3f}"), ("p", "{:.2g}"), ("own-P outer T", "{:.3f}"),
                 ("split", "{:.3f}"), ("p", "{:.2g}"), ("KS", "{:.4f}"), ("+-", "{:.4f}"),
                 ("floor", "{:.4f}"), ("KS w_x", "{:.4f}"), ("+-", "{:.4f}"),
                 ("floor", "{:.4f}"), ("KS w_y", "{:.4f}"), ("+-", "{:.4f}"),
                 ("floor", "{:.4f}"), ("<f cos2t>/<f>", "{:+.4f}"), ("packings", "{:+.4f}"),
                 ("+-", "{:.4f}")]


def main(argv=None):
    import packing

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=40, help="packings per ratio (default 40)")
    ap.add_argument("--n", type=int, default=1024, help="disks per packing (default 1024)")
    ap.add_argument("--pressure", type=float, default=1e-4,
                    help="mean normal stress (default 1e-4)")
    ap.add_argument("--ratios", type=float, nargs="+", default=[1.0, 1.1, 1.2],
                    help="stress ratios sigma_yy / sigma_xx (default 1 1.1 1.2)")
    ap.add_argument("--samples", type=int, default=4_000_000,
                    help="recursion samples per iteration (default 4e6)")
    ap.add_argument("--weighting", choices=["matched", "sampled"], default="matched",
                    help="fabric weighting of the recursion (default matched: the solution has "
                         "the packings' fabric)")
    ap.add_argument("--workers", type=int, default=None, help="jam processes (default: all)")
    ap.add_argument("--data", metavar="DIR",
                    help="keep (and reuse) the packings in DIR/r<r> (default: a temporary folder)")
    add_figure_option(ap, "beta")
    args = ap.parse_args(argv)
    if args.count < 8:
        ap.error(f"--count must be >= 8 (two halves of at least 4 packings), got {args.count}")
    print(header("hgrain: the theory with a fitted tensor beta against beta = 0",
                 ensemble=f"{args.count} x N = {args.n} per ratio, walls, p = "
                          f"{args.pressure:g}, seeds 1-{args.count}",
                 recursion=f"own fabric, {args.weighting}, {args.samples:g} samples per "
                           f"iteration"),
          flush=True)
    load_rows, shape_rows, paired, fig_rows = [], [], [], []
    for r in args.ratios:
        scene = packing.Scene(n=args.n, boundary="walls", pressure=args.pressure,
                              stress_ratio=r)
        with tempfile.TemporaryDirectory() as tmp:
            folder = os.path.join(args.data, f"r{r:g}") if args.data else tmp
            os.makedirs(folder, exist_ok=True)
            ok, failed, t_jam = _ensemble(scene, args.count, folder, args.workers)
            m = _measure(ok, args.samples, args.weighting)
        fit = m["cmp"].fit
        print(f"  r = {r:g}: {len(ok)}/{args.count} converged ({t_jam:.0f} s to jam); beta "
              f"fit {fit.status.value} in {fit.iterations} solves ({m['seconds']:.0f} s with "
              f"the beta = 0 solve): beta_dev "
              f"= {fit.beta_dev:+.4f} +- {fit.beta_dev_err:.4f} (dR/dbeta_dev = "
              f"{fit.slope:.3f})", flush=True)
        a, b = _rows(r, len(ok), m)
        load_rows += a
        shape_rows += b
        for k, what in (("pf", "P(f)"), ("wx", "P(w_x)"), ("wy", "P(w_y)")):
            pd = m["paired"][k]
            noise = "" if k == "pf" else (
                f"; theory KS noise {m['zero']['noise'][k == 'wy']:.4f} (beta = 0), "
                f"{m['fitted']['noise'][k == 'wy']:.4f} (fitted)")
            paired.append(f"  r = {r:g}, {what:6}: KS(beta = 0) - KS(fitted) = {pd.diff:+.4f} "
                          f"+- {pd.err:.4f} (p = {pd.pvalue:.2g}, {pd.verdict}; a = beta 0, "
                          f"b = fitted){noise}")
        fig_rows.append((r, (m["cmp"].loads.ratio, m["cmp"].loads.ratio_err),
                         m["zero"]["res"].loads[1] / m["zero"]["res"].loads[0],
                         fit.result.loads[1] / fit.result.loads[0], fit.beta_dev,
                         fit.beta_dev_err))
    print("\n[loads] the fit on half A (even seeds), the tests on half B (odd seeds)")
    print(table(load_rows, LOAD_COLUMNS))
    print("\n[what the fit does not touch] all packings")
    print(table(shape_rows, SHAPE_COLUMNS))
    print("\n[paired tests, KS, packings as units: the errors hold the data's variation only; "
          "the theory's own KS noise of P(w_a), from its kept samples split by angle set, "
          "beside them]")
    print("\n".join(paired))
    figure(args.fig, fig_rows, n=args.n, count=args.count, pressure=args.pressure)


def figure(path, fig_rows, *, n, count, pressure):
    """Write the load ratio of packings and theories, and the fitted β, against r.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    fig_rows : list of tuples
        ``(r, (ratio, error) of the packings, ratio at beta = 0, ratio at the fitted beta,
        fitted beta_dev, its error)``.
    n, count : int
        Disks per packing and packings per ratio (for the title).
    pressure : float
        The mean normal stress (for the title).
    """
    return write_figure(path, _draw, fig_rows, n, count, pressure)


def _draw(plt, fig_rows, n, count, pressure):
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(8.4, 3.6))
    r = np.array([x[0] for x in fig_rows])
    pk = np.array([x[1] for x in fig_rows])
    ax.errorbar(r, pk[:, 0], yerr=pk[:, 1], fmt="ko", ms=4, capsize=2, label="packings")
    ax.plot(r, [x[2] for x in fig_rows], "s--", ms=4, label="theory, beta = 0")
    ax.plot(r, [x[3] for x in fig_rows], "^-", ms=4, label="theory, fitted beta")
    ax.set_xlabel("stress ratio r = sigma_yy / sigma_xx")
    ax.set_ylabel("<w_y> / <w_x> of the Z = 4 grains")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    bx.errorbar(r, [x[4] for x in fig_rows], yerr=[x[5] for x in fig_rows], fmt="o-", ms=4,
                capsize=2)
    bx.axhline(0.0, color="k", lw=0.8)
    bx.set_xlabel("stress ratio r")
    bx.set_ylabel("fitted beta_dev = beta_x = -beta_y (1/<f>)")
    bx.grid(alpha=0.3)
    fig.suptitle(f"{count} walled packings per ratio, N = {n}, p = {pressure:g}", fontsize=9)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
