"""Errors of the layer H that are right: the dH/dx and constancy tests on real null ensembles and
on a built gradient, with the jackknife errors and the split-half errors.

``python -m benchmarks.hcalibration --pool DIR [--n 1024] [--pressure 1e-4] [--pool-size 100]
[--null 60] [--null-sizes 10 6] [--gradient 30] [--gradient-sizes 10 6] [--splits 32] [--quick]
[--fig docs/bench_hcalibration.png | --no-fig]``

The packings are jammed once and kept in ``--pool DIR`` (a folder outside the repository; a
later run reuses them):

* a pool of periodic packings (N, p, aspect 2, protocol ``enthalpy``, seeds 1000, 1001, ...);
* packings of the built gradient: positions uniform in the box, each disk large (diameter 1.4)
  with probability x/(2 L_x), so the share of large disks grows from 0 to 1/2 along x (and falls
  back at the periodic seam); jammed from there (``packing.jam(positions=, box=, diameters=)``,
  seeds 2000, 2001, ...).

1. **Null ensembles.**  ``--null`` ensembles of each size in ``--null-sizes``, each drawing that
   many packings of the pool (without replacement) and moving each by a random circular shift
   along x, mirrored in x half the time: a periodic ensemble has the same expected H_j at every
   x (translation symmetry), so every rejection is a false alarm.  Each runs
   :func:`entropy.check_htheorem` once (``errors="split"``, ``--splits`` splits; its layers
   keep the jackknife replicates too), and both ways of finding the errors are tested on the
   same layers: the slope test (t on its dof) and the χ² (F) at 5 % and 1 %, and the check's
   verdict (both at 1 %).  The slope test is also applied to every circular shift of the
   layer order (each a null ensemble too), which resolves its rate more finely.  Table 1 holds
   the per-layer variance each method states against the spread of H_j about their mean
   (its truth under the null), table 2 the false-alarm rates with binomial errors.
2. **Built gradient.**  ``--gradient`` disjoint ensembles of each size in ``--gradient-sizes``
   from the gradient packings: how often each method rejects dH/dx = 0 (table 3).
3. The seconds of one check with each method (table 4).

The figure shows the false-alarm rates beside their levels and the power, per method.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure

PERIODIC_SEED = 1000
GRADIENT_SEED = 2000
ASPECT = 2.0
LARGE = 1.4
LEVELS = (0.05, 0.01)
METHODS = ("jackknife", "split")


# ------------------------------------------------------------------------------ the pools ---
def _folder(root, kind, n, pressure):
    path = os.path.join(root, f"{kind}_n{n}_p{pressure:.0e}")
    os.makedirs(path, exist_ok=True)
    return path


def _jam(kind, n, pressure, seed):
    import packing
    from packing.scene import box_for

    scene = packing.Scene(n=n, pressure=pressure, seed=seed, aspect=ASPECT)
    if kind == "periodic":
        return packing.jam(scene)
    rng = np.random.default_rng([7, seed])
    u = rng.random((n, 2))
    d = np.where(rng.random(n) < 0.5 * u[:, 0], LARGE, 1.0)
    lx, ly = box_for(d, 0.80, ASPECT)
    return packing.jam(scene, positions=u * [lx, ly], box=(lx, ly), diameters=d)


def pool(root, kind, count, n, pressure):
    """Paths of ``count`` converged packings of one kind, jammed where not yet in ``root``
    (seeds from :data:`PERIODIC_SEED` or :data:`GRADIENT_SEED` on; a seed that does not converge
    is skipped)."""
    folder = _folder(root, kind, n, pressure)
    first = PERIODIC_SEED if kind == "periodic" else GRADIENT_SEED
    paths, seed, made, t0 = [], first, 0, time.perf_counter()
    while len(paths) < count:
        path = os.path.join(folder, f"seed_{seed:05d}.npz")
        if not os.path.exists(path):
            pk = _jam(kind, n, pressure, seed)
            made += 1
            if pk.converged:
                pk.save(path)
        if os.path.exists(path):
            paths.append(path)
        seed += 1
    if made:
        print(f"  {kind}: jammed {made} packings in {time.perf_counter() - t0:.0f} s",
              flush=True)
    return paths


def shifted(pk, shift, mirror):
    """The periodic packing moved by ``shift`` along x (after x -> L_x - x when ``mirror``)."""
    pos = np.array(pk.positions, dtype=float)
    lx = float(pk.box.Lx)
    if mirror:
        pos[:, 0] = lx - pos[:, 0]
    pos[:, 0] = np.mod(pos[:, 0] + shift, lx)
    return dataclasses.replace(pk, positions=pos)


# --------------------------------------------------------------------------- one ensemble ---
def evaluate(pks, splits, seed, time_jackknife=False):
    """Both methods on one ensemble: a dict with, per method, the slope's t statistic and dof,
    the χ² p-value, and the variance per grain; the spread of H_j (its truth under the null);
    the layers' arrays for the circular shifts; the seconds of the check (and, with
    ``time_jackknife``, of the check with ``errors="jackknife"``)."""
    import entropy
    import forces
    from entropy.htests.constancy import constancy_test

    pairs = [forces.network_and_forces(p) for p in pks]
    t0 = time.perf_counter()
    hc = entropy.check_htheorem(pairs, errors="split", splits=splits, seed=seed,
                                recursion=None)
    seconds = time.perf_counter() - t0
    seconds_jk = math.nan
    if time_jackknife:
        t0 = time.perf_counter()
        entropy.check_htheorem(pairs, errors="jackknife", seed=seed)
        seconds_jk = time.perf_counter() - t0
    le, b = hc.layers, hc.bulk
    rows = np.flatnonzero(np.isin(le.x[le.layer], b.x))
    n = le.n_grains[le.layer][rows]
    lay = dict(x=b.x, h=b.h, n=n, reps=le.H_replicates[rows], splits=le.H_splits[rows],
               n_packings=le.n_packings)
    jk = constancy_test(b.x, b.h, le.H_err[rows], replicates=lay["reps"], n=n)
    w = n / n.mean()
    num = float(np.sum(w * (b.h - b.mean) ** 2))
    out = dict(m=int(b.x.size), spread=num / (b.x.size - 1), layers=lay, seconds=seconds,
               seconds_jackknife=seconds_jk, ratio=b.variance_ratio, slope=b.slope,
               unsplit=len(le.split_excluded))
    for name, t in (("jackknife", jk), ("split", b)):
        out[name] = dict(t=abs(t.slope) / t.slope_err, dof=t.slope_dof, p=t.pvalue,
                         s2=num / t.chi2, slope_err=t.slope_err)
    return out


def rejections(res, alpha):
    """(slope, χ², verdict) rejections of one ensemble's methods at ``alpha`` (the verdict at
    the check's level, 1 %, whatever ``alpha``)."""
    from scipy import stats as sps

    out = {}
    for name in METHODS:
        r = res[name]
        slope = r["t"] > sps.t.ppf(1 - alpha / 2, r["dof"])
        chi = r["p"] < alpha
        verdict = r["t"] > sps.t.ppf(1 - 0.01 / 2, r["dof"]) or r["p"] < 0.01
        out[name] = (bool(slope), bool(chi), bool(verdict))
    return out


def rotated_slopes(res):
    """Slope-test rejections at 5 % and 1 % over the m − 1 nontrivial circular shifts of the
    layer order, per method, with the sums of b² and of the stated se_b² over them:
    ({method: (rejections (2,), Σ se_b²)}, Σ b², trials)."""
    from scipy import stats as sps

    from entropy.htests.constancy import constancy_test

    lay = res["layers"]
    order = np.argsort(lay["x"])
    m = order.size
    counts = {name: np.zeros(2) for name in METHODS}
    var = {name: 0.0 for name in METHODS}
    b2 = 0.0
    for k in range(1, m):
        idx = np.roll(order, k)
        x = lay["x"][order]
        h, n = lay["h"][idx], lay["n"][idx]
        tests = dict(jackknife=constancy_test(x, h, replicates=lay["reps"][idx], n=n),
                     split=constancy_test(x, h, splits=lay["splits"][idx],
                                          n_packings=lay["n_packings"], n=n))
        b2 += tests["split"].slope ** 2
        for name, t in tests.items():
            z = abs(t.slope) / t.slope_err
            counts[name] += [z > sps.t.ppf(1 - a / 2, t.slope_dof) for a in LEVELS]
            var[name] += t.slope_err ** 2
    return {name: (counts[name], var[name]) for name in METHODS}, b2, m - 1


def rate(k, n):
    """'r ± se' of k rejections in n trials (binomial; se from max(r, 1/n))."""
    r = k / n
    se = math.sqrt(max(r, 1.0 / n) * (1 - r) / n) if n else math.nan
    return f"{r:.3f} ± {se:.3f}"


# ---------------------------------------------------------------------------------- main ---
def main(argv=None):
    import packing

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pool", required=True,
                    help="folder for the packings (jammed once, reused; keep it outside the "
                         "repository)")
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--pressure", type=float, default=1e-4)
    ap.add_argument("--pool-size", type=int, default=100, help="periodic packings in the pool")
    ap.add_argument("--null", type=int, default=60, help="null ensembles per size")
    ap.add_argument("--null-sizes", type=int, nargs="+", default=[10, 6])
    ap.add_argument("--gradient", type=int, default=30, help="gradient ensembles per size")
    ap.add_argument("--gradient-sizes", type=int, nargs="+", default=[10, 6])
    ap.add_argument("--splits", type=int, default=32)
    ap.add_argument("--quick", action="store_true",
                    help="a smoke test: N = 512, 8 + 6 packings, 2 null ensembles of 6, one "
                         "gradient ensemble of 6, 4 splits")
    add_figure_option(ap, "hcalibration")
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.pool_size, args.null, args.null_sizes = 512, 8, 2, [6]
        args.gradient, args.gradient_sizes, args.splits = 1, [6], 4
    print(header("hgrain errors of the layer H: null ensembles and a built gradient",
                 packings=f"N = {args.n}, p = {args.pressure:.0e}, aspect {ASPECT:g}, "
                          f"periodic pool of {args.pool_size}",
                 splits=f"{args.splits} per ensemble"), flush=True)
    periodic = [packing.Packing.load(p) for p in
                pool(args.pool, "periodic", args.pool_size, args.n, args.pressure)]
    n_grad = max(s * args.gradient for s in args.gradient_sizes) if args.gradient else 0
    gradient = pool(args.pool, "gradient", n_grad, args.n, args.pressure) if n_grad else []

    null = {}
    for size in args.null_sizes:
        res = []
        t0 = time.perf_counter()
        for e in range(args.null):
            rng = np.random.default_rng([11, size, e])
            pick = rng.choice(len(periodic), size, replace=False)
            pks = [shifted(periodic[i], rng.random() * periodic[i].box.Lx, rng.random() < 0.5)
                   for i in pick]
            res.append(evaluate(pks, args.splits, seed=e, time_jackknife=e < 3))
        null[size] = res
        print(f"  null, {size} packings: {args.null} ensembles in "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
    grad = {}
    for size in args.gradient_sizes:
        res = []
        for e in range(args.gradient):
            pks = [packing.Packing.load(p) for p in gradient[e * size:(e + 1) * size]]
            res.append(evaluate(pks, args.splits, seed=e))
        grad[size] = res

    var_rows, null_rows, power_rows, cost_rows = report(null, grad)
    figure(args.fig, null_rows, power_rows)
    return var_rows, null_rows, power_rows, cost_rows


def report(null, grad):
    """Print tables 1-4 from the evaluated ensembles; return their rows."""
    var_rows, rotations = [], {}
    for size, res in null.items():
        spread = np.array([r["spread"] for r in res])
        se = spread.std(ddof=1) / math.sqrt(spread.size) if spread.size > 1 else math.nan
        rot = rotations[size] = [rotated_slopes(r) for r in res]
        b2 = sum(b for _, b, _ in rot)
        var_rows.append([size, len(res), spread.mean(), se,
                         np.mean([r["split"]["s2"] for r in res]) / spread.mean(),
                         np.mean([r["jackknife"]["s2"] for r in res]) / spread.mean(),
                         np.mean([r["ratio"] for r in res]),
                         sum(c["split"][1] for c, _, _ in rot) / b2,
                         sum(c["jackknife"][1] for c, _, _ in rot) / b2,
                         np.mean([r["m"] for r in res]), np.mean([r["unsplit"] for r in res])])
    print("\n1. variance on the null ensembles, stated by each method against its truth: per "
          "grain of H_j, against the spread of H_j about their mean; of the slope, against the "
          "mean b^2 over every circular shift of the layer order")
    print(table(var_rows, [("packings", "{}"), ("ensembles", "{}"), ("spread s2", "{:.4f}"),
                           ("+-", "{:.4f}"), ("split / spread", "{:.3f}"),
                           ("jackknife / spread", "{:.3f}"), ("split / jackknife", "{:.3f}"),
                           ("slope: split / b^2", "{:.3f}"), ("jackknife / b^2", "{:.3f}"),
                           ("layers tested", "{:.1f}"), ("not split", "{:.1f}")]))
    null_rows = []
    for size, res in null.items():
        rot = rotations[size]
        trials = sum(t for _, _, t in rot)
        for name in METHODS:
            rj = [[rejections(r, a)[name] for r in res] for a in LEVELS]
            k = {a: np.sum(rj[i], axis=0) for i, a in enumerate(LEVELS)}
            krot = sum(c[name][0] for c, _, _ in rot)
            null_rows.append([size, name, len(res)] +
                             [rate(k[a][0], len(res)) for a in LEVELS] +
                             [rate(k[a][1], len(res)) for a in LEVELS] +
                             [rate(k[LEVELS[0]][2], len(res))] +
                             [rate(krot[i], trials) for i in range(2)])
    print("\n2. false alarms on the null ensembles (rate ± binomial standard error; rotated: "
          "the slope test on every circular shift of the layer order, whose trials are not "
          "independent, so that error is a lower bound)")
    cols = [("packings", "{}"), ("errors", "{}"), ("ensembles", "{}"), ("slope 5%", "{}"),
            ("slope 1%", "{}"), ("chi2 5%", "{}"), ("chi2 1%", "{}"), ("verdict 1%", "{}"),
            ("rotated slope 5%", "{}"), ("rotated slope 1%", "{}")]
    print(table(null_rows, cols))
    power_rows = []
    for size, res in grad.items():
        if not res:
            continue
        for name in METHODS:
            rj = [[rejections(r, a)[name] for r in res] for a in LEVELS]
            k = {a: np.sum(rj[i], axis=0) for i, a in enumerate(LEVELS)}
            power_rows.append([size, name, len(res)] +
                              [rate(k[a][0], len(res)) for a in LEVELS] +
                              [rate(k[a][1], len(res)) for a in LEVELS] +
                              [rate(k[LEVELS[0]][2], len(res)),
                               np.mean([r["slope"] for r in res]),
                               np.median([r[name]["slope_err"] for r in res]),
                               np.median([r[name]["dof"] for r in res])])
    print("\n3. rejections of dH/dx = 0 on the built gradient (share of large disks 0 -> 1/2 "
          "along x)")
    print(table(power_rows, cols[:8] + [("mean dH/dx", "{:+.2e}"), ("median slope err", "{:.1e}"),
                                        ("slope dof", "{:.3g}")]))
    cost_rows = []
    for size, res in null.items():
        jk = [r["seconds_jackknife"] for r in res if math.isfinite(r["seconds_jackknife"])]
        cost_rows.append([size, np.median([r["seconds"] for r in res]),
                          np.median(jk) if jk else math.nan])
    print("\n4. seconds of one check_htheorem per ensemble (forces solved before): "
          "errors='split' (median over the ensembles) and errors='jackknife' (median of the "
          "first three)")
    print(table(cost_rows, [("packings", "{}"), ("split", "{:.1f}"), ("jackknife", "{:.1f}")]))
    return var_rows, null_rows, power_rows, cost_rows


def _value(cell):
    """The rate of a 'r ± se' cell, and its se."""
    r, se = cell.split("±")
    return float(r), float(se)


def figure(path, null_rows, power_rows):
    """Write the figure: false-alarm rates beside their levels (left) and the power on the built
    gradient (right), per method, test and level.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    null_rows, power_rows : list of list
        Rows of tables 2 and 3 (packings, errors, ensembles, then 'rate ± se' cells: slope 5 %,
        slope 1 %, χ² 5 %, χ² 1 %, verdict 1 %, ...).
    """
    return write_figure(path, _draw, null_rows, power_rows)


def _draw(plt, null_rows, power_rows):
    fig, (ax_n, ax_p) = plt.subplots(1, 2, figsize=(12, 4.4))
    labels = ["slope 5%", "slope 1%", "chi2 5%", "chi2 1%", "verdict 1%"]
    levels = [0.05, 0.01, 0.05, 0.01, 0.01]
    for ax, rows, title in ((ax_n, null_rows, "false alarms, periodic null ensembles"),
                            (ax_p, power_rows, "rejections, built gradient")):
        if not rows:
            ax.text(0.5, 0.5, "not measured", ha="center", va="center", transform=ax.transAxes)
            continue
        width = 0.8 / len(rows)
        for k, row in enumerate(rows):
            vals = [_value(c) for c in row[3:8]]
            pos = np.arange(len(labels)) + (k - (len(rows) - 1) / 2) * width
            low = [min(v, e) for v, e in vals]     # a rate is never below 0
            ax.bar(pos, [v for v, _ in vals], width, yerr=[low, [e for _, e in vals]], capsize=2,
                   label=f"{row[1]}, {row[0]} packings")
        if ax is ax_n:
            for i, lev in enumerate(levels):
                ax.hlines(lev, i - 0.45, i + 0.45, colors="k", linestyles=":")
        ax.set_xticks(np.arange(len(labels)), labels)
        ax.set_ylabel("share of ensembles rejecting dH/dx = 0")
        ax.set_title(title)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
