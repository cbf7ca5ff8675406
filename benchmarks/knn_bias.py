"""Bias of the k-NN H estimator at the sample sizes a layer holds, and its cancellation.

``python -m benchmarks.knn_bias [--sizes 100 250 500 1000] [--replicates 200]
[--ensemble DIR] [--fig docs/bench_knn_bias.png | --no-fig]``

1. Calibration on densities with known entropy in the 6-D grain space, at each size n: the
   mean error (bias) of one estimate over independent samples, its standard error and the
   spread (sd) of one estimate.  Cases: the 6-D standard normal (8.5136 nats, raw coordinates);
   the two-Exp(1)-loads density with θ₁ uniform and gaps flat on the simplex, gaps >= π/3
   (4.2639 nats, ``coords="loads"``); the stable cone density (cone coordinates a, b ~ Exp(1),
   same angles; h = 2 + h_θ + E log|det K|, E by Monte Carlo) and its Gamma(2)-load version
   (+1.1544 nats exactly), each with ``gap_min`` at the hard gap edge π/3 and at 0.8166 rad (the
   packings' default, 0.95 × the 1:1.4 mixture's smallest steric gap); and the difference
   Gamma(2) − Exp(1) of two same-size estimates, whose bias is what survives the cancellation.
   Estimates of the grain densities go through :func:`stats.sample_h` (E[log ρ]), the function
   :func:`stats.layer_entropy` applies to each layer.
2. The recursion's isotropic "sampled" solution: :func:`entropy.theory_entropy` at each n
   against the closed-form H of the solution (the bias of the whole H, Υ± included).
3. With ``--ensemble``: pooled-layer H_packing (Υ± from the Z = 4 grains and from all cut
   grains), H_theory at the same n for the isotropic sampled solutions (gaps >= π/3, and gaps >=
   the mixture's smallest steric gap) and for the packings' own
   Z = 4 fabric ("matched", for each ``--loads-per-set``: the unbiased matched weighting does not
   depend on it), and the differences with error bars.

The figure shows the bias against n for every case, and the differences of 3.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure

TWO_PI = 2.0 * math.pi
EDGE = math.pi / 3
PACKING_GAP_MIN = 0.8166
EULER = 0.5772156649015329
H_GAUSS6 = 3.0 * math.log(2.0 * math.pi * math.e)
H_TWO_EXP = 2.0 + math.log(TWO_PI) + 3.0 * math.log(TWO_PI / 3.0) - math.log(6.0)
H_GAMMA2 = 2.0 - (1.0 - EULER)


def _angles(rng, n):
    gaps = EDGE + (TWO_PI - 4 * EDGE) * rng.dirichlet(np.ones(4), size=n)
    t1 = rng.uniform(0, TWO_PI, n)
    th = t1[:, None] + np.concatenate([np.zeros((n, 1)), np.cumsum(gaps[:, :3], axis=1)], axis=1)
    return np.mod(th, TWO_PI), t1, gaps


def _angle_part(rng):
    """h_θ + E log |det K| of the isotropic angle sets (4e5 sets: se 0.0015 nats)."""
    from stats import grains as G

    th, _, _ = _angles(rng, 400_000)
    h_th = math.log(TWO_PI) + 3 * math.log(TWO_PI - 4 * EDGE) - math.log(6)
    return h_th + float(np.mean(np.log(np.abs(G.cone_basis(th).det))))


def calibration(sizes, replicates, seed):
    """Rows: case, gap_min, n, R, truth, bias, se, sd (h = −E[log ρ] in nats)."""
    import stats
    from stats import grains as G

    ap = _angle_part(np.random.default_rng(seed + 999))
    rows = []
    for n in sizes:
        R = max(20, min(replicates, (replicates * 250) // n))
        est = {}
        rng = np.random.default_rng(seed + n)
        est[("normal 6-D", "-")] = (H_GAUSS6, [stats.h.kl_entropy(rng.standard_normal((n, 6))).h
                                               for _ in range(R)])
        for gm in (EDGE, PACKING_GAP_MIN):
            rng = np.random.default_rng(seed + n + 1)
            vals = []
            for _ in range(R):
                _, t1, gaps = _angles(rng, n)
                vals.append(stats.h.state_entropy(rng.exponential(size=n), rng.exponential(size=n),
                                                t1, gaps, coords="loads",
                                                gap_min=gm * (1 - 1e-12)).h)
            est[("two Exp(1) loads", gm)] = (H_TWO_EXP, vals)
            for law, h_load in (("cone Exp(1)", 1.0), ("cone Gamma(2)", H_GAMMA2)):
                rng = np.random.default_rng(seed + n + 2)   # same angle sets for both laws
                vals = []
                for r in range(R):
                    th, _, _ = _angles(rng, n)
                    if law == "cone Exp(1)":
                        a_, b_ = rng.exponential(size=n), rng.exponential(size=n)
                    else:
                        a_, b_ = rng.gamma(2.0, size=n), rng.gamma(2.0, size=n)
                    f = G.cone_basis(th).forces(a_, b_)
                    vals.append(-stats.sample_h(f, th, gap_min=gm * (1 - 1e-12), seed=r).e_log_rho)
                est[(law, gm)] = (2 * h_load + ap, vals)
            a = np.array(est[("cone Gamma(2)", gm)][1]) - np.array(est[("cone Exp(1)", gm)][1])
            est[("difference Gamma(2) - Exp(1)", gm)] = (2 * (H_GAMMA2 - 1.0), list(a))
        for (case, gm), (truth, vals) in est.items():
            v = np.asarray(vals)
            rows.append([case, gm if gm == "-" else f"{gm:.4f}", n, R, truth,
                         float(v.mean() - truth), float(v.std(ddof=1) / math.sqrt(R)),
                         float(v.std(ddof=1))])
        print(f"  n = {n}: {R} samples per case", flush=True)
    return rows


def recursion_rows(sizes, samples, seed):
    """Rows: n, R, closed-form H, theory_entropy H, bias, its error, sd of one estimate."""
    import entropy

    r = entropy.solve_recursion(samples=samples, keep=samples, seed=seed)
    rows = []
    for n in sizes:
        # the pool gives about samples / 8 sets x 0.25 accepted draws; use at most 80 % of them
        R = max(4, min(40, samples // (40 * n)))
        te = entropy.theory_entropy(r, n, replicates=R, seed=seed, gap_min=PACKING_GAP_MIN)
        rows.append([n, R, r.h, te.h, te.bias, te.bias_err, te.h_single_sd, te.draws])
    return r, rows


def ensemble_rows(folder, samples, loads_per_set, replicates, seed, n_layers):
    """H_packing (z4 / all), H_theory (isotropic sampled, own fabric matched), differences."""
    import entropy
    import forces as F
    import packing
    import stats

    pks = list(packing.iter_packings([folder], converged_only=True))
    sols = [F.solve_forces(F.contact_network(p)) for p in pks]
    if n_layers is None:  # the H check's spacing: no grain in two layers
        net = sols[0].network
        n_layers = max(3, int(float(net.box[0]) // (2.0 * float(np.max(net.radii)))))
    rows_t = []
    les = {}
    for pop in ("z4", "all"):
        le = stats.layer_entropy(sols, n_layers=n_layers, n_groups=len(sols),
                                 upsilon_population=pop)
        les[pop] = le
        h, e, n = le.pooled()
        # cross-check of the jackknife (6 packings: few degrees of freedom): the scatter of the
        # layers, which share no grains at this spacing
        scatter = float(np.std(le.H, ddof=1) / math.sqrt(le.H.size))
        rows_t.append([f"packings, Upsilon from {pop}", f"{n:.1f}", h, e,
                       f"{le.layer.size} layers (scatter/sqrt(m) {scatter:.4f})"])
    n = round(les["z4"].pooled()[2])
    opts = les["z4"].estimator_options()
    gm = opts["gap_min"]
    fabric = np.concatenate([stats.network_grains(s.network, s).states.theta for s in sols])
    theories = {}
    t0 = time.perf_counter()
    # isotropic fabrics: equal-disk sterics (gaps >= π/3, the solver's default) and the mixture's
    # smallest steric gap for every gap (flat on the larger simplex)
    mix_min = float(stats.mixture_gap_range(np.unique(np.asarray(sols[0].network.radii)))[0])
    for label, theta_min in (("isotropic, sampled", math.pi / 3),
                             (f"isotropic, sampled, theta_min {mix_min:.4f}", mix_min)):
        iso = entropy.solve_recursion(samples=samples, keep=samples, seed=seed,
                                      theta_min=theta_min)
        theories[label] = (iso.h, entropy.theory_entropy(iso, n, replicates=replicates,
                                                         seed=seed, **opts))
        del iso
    # no grain's row may be drawn twice: aim at ~8 accepted sets per row with few loads per set
    # (set acceptance ~0.25) and 1.5 sets per row with many (acceptance ~1), reaching 78-86 %
    # of the rows, so at most 0.6 rows / n replicates
    rows = fabric.shape[0]
    own_reps = max(2, min(replicates, int(0.6 * rows / n)))
    for K in loads_per_set:
        own_samples = max(samples, int(K * rows * (8 if K <= 64 else 1.5)))
        own = entropy.solve_recursion(fabric=fabric, fabric_weight="matched", loads_per_set=K,
                                      samples=own_samples, keep=own_samples, seed=seed)
        theories[f"own Z = 4 fabric, matched, K = {K}"] = (
            own.h, entropy.theory_entropy(own, n, replicates=own_reps, seed=seed,
                                          rows="disjoint", **opts))
        del own  # the pool's memory (about 90 bytes per kept sample)
    print(f"  recursions and theory samples: {time.perf_counter() - t0:.0f} s", flush=True)
    for name, (_, te) in theories.items():
        rows_t.append([f"theory: {name}", f"{te.n}", te.h, te.h_err, te.replicates])
    rows_d = []
    for pop, le in les.items():
        for name, (h_closed, te) in theories.items():
            d = entropy.h_difference(le, te)
            rows_d.append([pop, name, d.diff, d.err, d.z, h_closed])
    info = dict(packings=len(sols), n=n, gap_min=gm, layers=n_layers,
                z4_grains=int(fabric.shape[0]),
                theories={k: v[1] for k, v in theories.items()})
    return rows_t, rows_d, info


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.knn_bias",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 250, 500, 1000])
    ap.add_argument("--replicates", type=int, default=200,
                    help="independent samples per case at n = 250 (scaled as 1/n, >= 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--recursion-samples", type=int, default=1_000_000)
    ap.add_argument("--ensemble", default=None, help="folder of periodic packings (part 3)")
    ap.add_argument("--loads-per-set", type=int, nargs="+", default=[8, 512],
                    help="loads per angle set of the own-fabric matched solutions")
    ap.add_argument("--theory-replicates", type=int, default=60)
    ap.add_argument("--layers", type=int, default=None,
                    help="lines per packing (default: one per largest diameter, as the H check)")
    add_figure_option(ap, "knn_bias")
    a = ap.parse_args(argv)
    print(header("benchmarks.knn_bias: bias of the k-NN H estimator at layer sample sizes",
                 sizes=" ".join(map(str, a.sizes)), seed=a.seed))
    t0 = time.perf_counter()
    cal = calibration(a.sizes, a.replicates, a.seed)
    print("\n1. known densities: bias = mean(estimate) − exact h, one estimate's sd "
          f"({time.perf_counter() - t0:.0f} s)")
    print(table(cal, [("density", "{}"), ("gap_min", "{}"), ("n", "{}"), ("samples", "{}"),
                      ("exact h", "{:.4f}"), ("bias", "{:+.4f}"), ("± se", "{:.4f}"),
                      ("sd", "{:.3f}")]))
    t0 = time.perf_counter()
    res, rec = recursion_rows(a.sizes, a.recursion_samples, a.seed)
    print(f"\n2. isotropic sampled recursion ({a.recursion_samples:g} samples, converged "
          f"{res.converged}): theory_entropy H at n against the closed form, "
          f"gap_min {PACKING_GAP_MIN} ({time.perf_counter() - t0:.0f} s)")
    print(table(rec, [("n", "{}"), ("samples", "{}"), ("closed-form H", "{:.4f}"),
                      ("H at n", "{:.4f}"), ("bias", "{:+.4f}"), ("± err", "{:.4f}"),
                      ("sd", "{:.3f}"), ("draws", "{}")]))
    ens = None
    if a.ensemble:
        t0 = time.perf_counter()
        rows_t, rows_d, info = ensemble_rows(a.ensemble, a.recursion_samples, a.loads_per_set,
                                             a.theory_replicates, a.seed, a.layers)
        ens = (rows_t, rows_d, info)
        print(f"\n3. {a.ensemble}: {info['packings']} packings, {info['layers']} layers, "
              f"n = {info['n']} Z = 4 grains per pooled layer, gap_min {info['gap_min']:.4f}, "
              f"{info['z4_grains']} Z = 4 grains as the own fabric "
              f"({time.perf_counter() - t0:.0f} s)")
        print(table(rows_t, [("H", "{}"), ("n", "{}"), ("value", "{:.4f}"), ("± err", "{:.4f}"),
                             ("layers / samples", "{}")]))
        print(table(rows_d, [("packing Upsilon", "{}"), ("theory", "{}"),
                             ("H_packing − H_theory", "{:+.4f}"), ("± err", "{:.4f}"),
                             ("z", "{:+.1f}"), ("closed-form H_theory", "{:.4f}")]))
        for name, te in info["theories"].items():
            print(f"  {name}: pool {te.pool_sets} sets, set ESS {te.set_ess:.0f}, acceptance "
                  f"{te.acceptance:.3f}, draws {te.draws}, rows discarded {te.skipped_rows}")
    figure(a.fig, cal, rec, ens[1] if ens else None)


def figure(path, cal, rec, diffs=None):
    """Write the figure: bias against n per case (left), recursion bias (middle), and the
    packing − theory differences (right, if measured).

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    cal : list of list
        Rows of :func:`calibration`.
    rec : list of list
        Rows of :func:`recursion_rows`.
    diffs : list of list, optional
        Difference rows of :func:`ensemble_rows`.
    """
    return write_figure(path, _draw, cal, rec, diffs)


def _draw(plt, cal, rec, diffs):
    fig, axes = plt.subplots(1, 3 if diffs else 2, figsize=(14 if diffs else 10, 4.4))
    ax_c, ax_r = axes[0], axes[1]
    cases = []
    for row in cal:
        key = (row[0], row[1])
        if key not in cases:
            cases.append(key)
    for case, gm in cases:
        sel = [r for r in cal if (r[0], r[1]) == (case, gm)]
        n = np.array([r[2] for r in sel], float)
        style = "--" if case.startswith("difference") else "-"
        ax_c.errorbar(n, [r[5] for r in sel], yerr=[r[6] for r in sel], fmt="o" + style,
                      ms=3, capsize=3, label=f"{case}" + ("" if gm == "-" else f", m = {gm}"))
    ax_c.axhline(0.0, color="0.5", lw=0.8)
    ax_c.set_xscale("log")
    ax_c.set_xlabel("sample size n (grains)")
    ax_c.set_ylabel("bias of one estimate of h (nats)")
    ax_c.set_title("known densities: h estimate − exact")
    ax_c.legend(fontsize=6)
    if rec:
        n = np.array([r[0] for r in rec], float)
        ax_r.errorbar(n, [r[4] for r in rec], yerr=[r[5] for r in rec], fmt="s-", capsize=3,
                      label="theory_entropy − closed form")
    ax_r.axhline(0.0, color="0.5", lw=0.8)
    ax_r.set_xscale("log")
    ax_r.set_xlabel("sample size n (grains)")
    ax_r.set_ylabel("bias of H (nats)")
    ax_r.set_title("isotropic recursion: H at n − exact H")
    ax_r.legend(fontsize=7)
    if diffs:
        ax_d = axes[2]
        y = np.arange(len(diffs))
        ax_d.errorbar([r[2] for r in diffs], y, xerr=[r[3] for r in diffs], fmt="o", capsize=3)
        ax_d.set_yticks(y)
        ax_d.set_yticklabels([f"Υ {r[0]} − {r[1]}" for r in diffs], fontsize=6)
        ax_d.axvline(0.0, color="0.5", lw=0.8)
        ax_d.set_xlabel("H_packing − H_theory at equal n (nats)")
        ax_d.set_title("packings against theory, bias cancelled")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
