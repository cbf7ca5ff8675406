"""Power laws at the small end of a distribution: the cumulative distribution, the
maximum-likelihood exponent in a window, the window rule, and the bootstrap over groups.

The model is a cumulative distribution F(x) ∝ x^α inside a window [x_lo, x_hi] (density
∝ x^(α−1)).  For the small contact forces of a jammed packing α = 1 + θ, for the gaps between
nearly touching disks α = 1 − γ (docs/physics.md §11).  Only the *shape* inside the window is
fitted: the samples outside it are not used, so the fit does not care how the distribution is
normalised or what it does above x_hi and below x_lo.

**Estimator.**  With t = x/x_hi and t_lo = x_lo/x_hi the samples inside the window have the
density α t^(α−1) / (1 − t_lo^α) on [t_lo, 1], an exponential family in α with sufficient
statistic ln t; the maximum-likelihood α solves E_α[ln t] = mean(ln t), which has one root
(the log-likelihood is concave in α).  For t_lo → 0 it is the Hill estimator
α = −1 / mean(ln t).  (Clauset, Shalizi, Newman, SIAM Rev. 51, 661 (2009), for the tail; here the
same likelihood on a doubly bounded window.)

**Window rule** (:func:`power_law_fit`; no choice by eye).  The power law is an asymptote at
small x, so the window is the *lowest* stretch of the data that the data resolve and that is
consistent with a power law:

1. Floors.  No window starts below the larger of a *precision floor* (``floor``: below it the
   data are not resolved, e.g. ten times the force error of the solve) and a *counting floor*
   (the ``n_floor``-th smallest pooled sample); optionally also a finite-size floor
   (``per_group`` samples per group on average).  No window reaches above ``x_max`` (a cap on
   the asymptotic regime).
2. Candidates.  A window runs from the k-th to the K-th smallest pooled sample with
   K = k·10^``decades``: it spans ``decades`` decades of the cumulative distribution (fewer
   where ``x_max`` cuts it, never fewer than half).  The k tried are spaced evenly in log from
   the floor upwards.  Bounds at order statistics keep the likelihood exact: given the k-th and
   K-th order statistics, the points strictly between them are independent draws from the
   density truncated to [x_(k), x_(K)].
3. Choice.  The window used is the lowest candidate that passes two tests of a constant
   exponent: a Kolmogorov–Smirnov test of the fitted law, √n·D <= ``ks_crit`` (1.224, the
   10 % level; conservative since α is fitted), and a *split test* — α fitted separately on
   the lower and the upper half of the window (equal decades of the cumulative distribution;
   independent given the middle order statistic) must agree, |α₁ − α₂|/√(se₁² + se₂²) <=
   ``split_crit`` (1.645, the two-sided 10 % level; se from the Fisher information).  The
   split test is the one with power against a slow drift of the local slope, which the KS
   test hardly sees.  The lower end x_lo of the window used is the *lower cutoff* of the power
   law: at finite pressure the distribution crosses over to a flatter one below it, and as
   p → 0 it moves down until the floors bind (``at_floor``).  If no candidate passes, the one
   of least √n·D/ks_crit + z/split_crit is used and ``ks_pass`` is False.

**Confidence interval.**  The samples of one packing are correlated (one force network), so the
bootstrap resamples whole *groups* (packings) with replacement and repeats the whole rule — window
included — on each resample; the interval is the 2.5 … 97.5 % percentile range.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from stats import _validate as V

#: exponent search range for the likelihood root (α = 1 + θ or 1 − γ lies well inside)
ALPHA_RANGE = (-20.0, 20.0)
#: √n·D at the 10 % level of the Kolmogorov–Smirnov test (asymptotic: √(−ln(0.05)/2))
KS_CRIT = 1.224
#: |z| at the two-sided 10 % level of a standard normal (the split test of a window)
SPLIT_CRIT = 1.645


@dataclasses.dataclass(frozen=True)
class WindowFit:
    """Maximum-likelihood exponent of F(x) ∝ x^α on one window.

    Attributes
    ----------
    alpha : float
        Exponent of the cumulative distribution in the window.
    alpha_se : float
        Its standard error from the Fisher information, 1/√(n Var_α[ln t]) (independent samples;
        the group bootstrap of :func:`power_law_fit` is the honest error for correlated ones).
    x_lo, x_hi : float
        The window (sample units).
    n : int
        Samples inside it.
    ks : float
        Kolmogorov–Smirnov statistic √n·D between their empirical distribution and the fitted
        one.
    """

    alpha: float
    alpha_se: float
    x_lo: float
    x_hi: float
    n: int
    ks: float


@dataclasses.dataclass(frozen=True)
class PowerLawFit:
    """Exponent of a power-law cumulative distribution, its window and its group bootstrap.

    Attributes
    ----------
    alpha : float
        Exponent α of F(x) ∝ x^α in the chosen window.
    alpha_ci : tuple of float
        (low, high): 2.5 and 97.5 % percentiles of the group-bootstrap α (NaN, NaN when
        ``n_boot`` = 0 or fewer than 2 groups).
    alpha_se : float
        Bootstrap standard deviation of α (NaN without a bootstrap).
    x_lo, x_hi : float
        The window chosen by the rule; x_lo is the lower cutoff of the power law.
    x_floor : float
        The lowest admissible x_lo: the pooled sample at max(counting floor, precision floor).
    at_floor : bool
        The lowest candidate was chosen: the power law reaches down to what the data resolve
        (the true lower cutoff is at or below x_floor).
    ks_pass : bool
        The chosen window passed both tests (False: none did; the least bad is reported).
    n_window : int
        Samples strictly inside the window (those the likelihood uses).
    n_total : int
        All pooled samples (inside the window or not).
    n_groups : int
        Groups (packings) pooled.
    ks : float
        √n·D of the chosen window.
    split : float
        Split statistic of the chosen window (NaN when too short to split).
    candidates, candidate_x_hi : ndarray, shape (k,)
        Lower and upper ends of the windows tried, lowest first.
    candidate_alpha, candidate_ks, candidate_split : ndarray, shape (k,)
        α, √n·D and the split statistic on each.
    boot_alpha : ndarray, shape (n_boot,)
        The bootstrap exponents (NaN where a resample left too few samples to fit).
    boot_x_lo : ndarray, shape (n_boot,)
        The bootstrap lower cutoffs.
    """

    alpha: float
    alpha_ci: tuple
    alpha_se: float
    x_lo: float
    x_hi: float
    x_floor: float
    at_floor: bool
    ks_pass: bool
    n_window: int
    n_total: int
    n_groups: int
    ks: float
    split: float
    candidates: np.ndarray
    candidate_x_hi: np.ndarray
    candidate_alpha: np.ndarray
    candidate_ks: np.ndarray
    candidate_split: np.ndarray
    boot_alpha: np.ndarray
    boot_x_lo: np.ndarray

    def summary(self) -> dict:
        return dict(alpha=self.alpha, alpha_ci=list(self.alpha_ci), alpha_se=self.alpha_se,
                    window=[self.x_lo, self.x_hi], x_floor=self.x_floor,
                    at_floor=self.at_floor, ks_pass=self.ks_pass, n_window=self.n_window,
                    n_total=self.n_total, n_groups=self.n_groups, ks=self.ks, split=self.split)


def _mean_log(alpha, ulo):
    """E_α[ln t] for the density α t^(α−1)/(1 − t_lo^α) on [t_lo, 1], ulo = ln t_lo < 0."""
    y = alpha * ulo
    if abs(y) < 1e-8:
        return 0.5 * ulo
    # −1/α + ulo/(1 − e^{−y}) ... written with expm1 so that no digits are lost near α = 0
    return -1.0 / alpha - ulo / math.expm1(-y)


def _var_log(alpha, ulo):
    """Var_α[ln t] (the Fisher information per sample), same density as :func:`_mean_log`."""
    y = alpha * ulo
    if abs(y) < 1e-6:
        return ulo * ulo / 12.0
    e = math.expm1(-y)
    return 1.0 / alpha ** 2 - ulo * ulo * (e + 1.0) / (e * e)


def mle_exponent(logt, ulo):
    """Maximum-likelihood α from the logs ln(x/x_hi) of the samples inside the window.

    Parameters
    ----------
    logt : ndarray, shape (n,)
        ln(x/x_hi) of the n samples with x_lo <= x <= x_hi (all in [ulo, 0]).
    ulo : float
        ln(x_lo/x_hi) < 0; −inf for no lower bound (Hill estimator).

    Returns
    -------
    (alpha, alpha_se) : (float, float)
        NaN, NaN for fewer than 2 samples.
    """
    n = logt.size
    if n < 2:
        return math.nan, math.nan
    m = float(logt.mean())
    if not math.isfinite(ulo):
        alpha = -1.0 / m if m < 0 else math.nan
        return alpha, (alpha / math.sqrt(n) if math.isfinite(alpha) else math.nan)
    lo, hi = ALPHA_RANGE
    g_lo, g_hi = _mean_log(lo, ulo) - m, _mean_log(hi, ulo) - m
    if g_lo > 0 or g_hi < 0:   # mean(ln t) outside what any α in range gives
        alpha = lo if g_lo > 0 else hi
    else:
        for _ in range(200):    # bisection: E_α[ln t] increases with α
            mid = 0.5 * (lo + hi)
            if _mean_log(mid, ulo) - m > 0:
                hi = mid
            else:
                lo = mid
            if hi - lo < 1e-12:
                break
        alpha = 0.5 * (lo + hi)
    var = _var_log(alpha, ulo)
    return alpha, (1.0 / math.sqrt(n * var) if var > 0 else math.nan)


def _ks(logt_sorted, alpha, ulo):
    """KS distance between sorted ln t (inside the window) and the fitted truncated law."""
    n = logt_sorted.size
    y = alpha * logt_sorted
    y0 = alpha * ulo
    # model CDF (t^α − t_lo^α)/(1 − t_lo^α), written with expm1 for α near 0
    if abs(y0) < 1e-12:
        model = (logt_sorted - ulo) / (-ulo)
    else:
        model = (np.expm1(y) - math.expm1(y0)) / (-math.expm1(y0))
    i = np.arange(1, n + 1)
    return float(max(np.max(i / n - model), np.max(model - (i - 1) / n)))


def window_fit(x, x_lo, x_hi) -> WindowFit:
    """Fit α on the fixed window [x_lo, x_hi] (samples outside are ignored).

    Parameters
    ----------
    x : array_like, shape (n,)
        Samples, > 0 where they fall in the window.
    x_lo, x_hi : float
        0 <= x_lo < x_hi; x_lo = 0 is the Hill estimator (no lower bound).

    Returns
    -------
    WindowFit
    """
    x = V.array("x", x, shape=(None,))
    x_hi = V.real("x_hi", x_hi, positive=True)
    x_lo = V.real("x_lo", x_lo, nonnegative=True)
    if not x_lo < x_hi:
        raise V.InputError(f"x_lo must be < x_hi, got x_lo = {x_lo!r}, x_hi = {x_hi!r}")
    w = np.sort(x[(x >= x_lo) & (x <= x_hi) & (x > 0)])
    if w.size < 2:
        raise V.InputError(f"the window [{x_lo:.3g}, {x_hi:.3g}] holds {w.size} samples; "
                           f"at least 2 are needed")
    logt = np.log(w / x_hi)
    ulo = math.log(x_lo / x_hi) if x_lo > 0 else -math.inf
    alpha, se = mle_exponent(logt, ulo)
    ks = math.sqrt(w.size) * _ks(logt, alpha, ulo if x_lo > 0 else float(logt[0]))
    return WindowFit(alpha=alpha, alpha_se=se, x_lo=x_lo, x_hi=x_hi, n=int(w.size), ks=ks)


def _fit_ranks(w, k, K):
    """(x_lo, x_hi, α, √n·D, n, z) of the window between the k-th and K-th smallest of ``w``
    (1-based ranks), fitted on the points strictly between them; None if degenerate.

    z is the split statistic |α₁ − α₂| / √(se₁² + se₂²) of the two halves [k, m] and [m, K],
    m = √(kK) (equal decades of the cumulative distribution): given the m-th order statistic
    the halves are independent, so z is a standard normal deviate for a pure power law."""
    lo, hi = float(w[k - 1]), float(w[K - 1])
    if not (0 < lo < hi) or K - k < 3:
        return None
    seg = np.log(w[k:K - 1] / hi)
    ulo = math.log(lo / hi)
    a, _ = mle_exponent(seg, ulo)
    z = math.nan
    m = round(math.sqrt(k * K))
    if k + 3 <= m <= K - 3:
        mid = float(w[m - 1])
        a1, s1 = mle_exponent(np.log(w[k:m - 1] / mid), math.log(lo / mid))
        a2, s2 = mle_exponent(np.log(w[m:K - 1] / hi), math.log(mid / hi))
        if math.isfinite(s1) and math.isfinite(s2):
            z = abs(a1 - a2) / math.hypot(s1, s2)
    return lo, hi, a, math.sqrt(seg.size) * _ks(seg, a, ulo), seg.size, z


def _ranks(k_from, k_to, n_candidates):
    if k_to < k_from:
        return []
    return [int(k) for k in np.unique(np.round(np.geomspace(k_from, k_to, n_candidates))
                                      .astype(np.int64))]


def _rule(w, k0, decades, n_candidates, ks_crit, split_crit):
    """The window rule on sorted pooled samples ``w`` (> 0, all <= x_max).

    Returns (scan, index of the window used), the scan an array of rows
    (x_lo, x_hi, α, √n·D, n, z), one per candidate lower end; None when no window fits.
    """
    span = 10.0 ** decades
    rows = []
    for k in _ranks(k0, int(w.size / 10.0 ** (0.5 * decades)), n_candidates):
        r = _fit_ranks(w, k, min(round(k * span), w.size))
        if r is not None:
            rows.append(r)
    if not rows:
        return None
    rows = np.array(rows)
    z = np.where(np.isfinite(rows[:, 5]), rows[:, 5], 0.0)
    ok = np.flatnonzero((rows[:, 3] <= ks_crit) & (z <= split_crit))
    if ok.size:
        return rows, int(ok[0])
    return rows, int(np.argmin(rows[:, 3] / ks_crit + z / split_crit))


def power_law_fit(groups, x_max, *, floor=0.0, n_floor=10, per_group=0.0, decades=2.0,
                  ks_crit=KS_CRIT, split_crit=SPLIT_CRIT, n_candidates=30, n_boot=200,
                  seed=0) -> PowerLawFit:
    """Exponent α of F(x) ∝ x^α at the small end of pooled samples, with the window rule and a
    bootstrap over groups (see the module docstring).

    Parameters
    ----------
    groups : sequence of array_like
        One 1-D array of samples per group (per packing), in the unit of ``x_max``; values
        <= 0 are never in a window.
    x_max : float
        No window reaches above this (> 0): the end of the asymptotic regime.
    floor : float
        Precision floor: no window reaches below it (>= 0).
    n_floor : int
        Counting floor: the lowest window starts at the n_floor-th smallest pooled sample or
        above (>= 1).
    per_group : float
        Optional finite-size floor: no window starts below the (per_group × groups)-th
        smallest pooled sample (>= 0; default 0, off).
    decades : float
        Decades of the cumulative distribution a window spans (> 0; fewer where ``x_max``
        cuts it, never fewer than half).
    ks_crit : float
        Critical value of the KS statistic √n·D (default 1.224, the 10 % level).
    split_crit : float
        Critical value of the split statistic (default 1.645, two-sided 10 % level).
    n_candidates : int
        Lower ends tried (>= 1; ranks spaced evenly in log).
    n_boot : int
        Bootstrap resamples of the groups (0: no interval).
    seed : int
        Seed of the bootstrap (the same seed and data give bitwise the same result).

    Returns
    -------
    PowerLawFit

    Raises
    ------
    InputError
        Bad arguments, or too few samples between the floors and ``x_max`` for one window.
    """
    x_max = V.real("x_max", x_max, positive=True)
    floor = V.real("floor", floor, nonnegative=True)
    n_floor = V.integer("n_floor", n_floor, minimum=1)
    per_group = V.real("per_group", per_group, nonnegative=True)
    decades = V.real("decades", decades, positive=True)
    ks_crit = V.real("ks_crit", ks_crit, positive=True)
    split_crit = V.real("split_crit", split_crit, positive=True)
    n_candidates = V.integer("n_candidates", n_candidates, minimum=1)
    n_boot = V.integer("n_boot", n_boot, minimum=0)
    seed = V.integer("seed", seed, minimum=0)
    if isinstance(groups, np.ndarray) and groups.dtype != object:
        raise V.InputError(f"groups must be a sequence of 1-D arrays (one per packing), got "
                           f"one array of shape {groups.shape}: wrap it as [x]")
    try:
        gs = [V.array(f"groups[{k}]", g, shape=(None,)) for k, g in enumerate(groups)]
    except TypeError:
        raise V.InputError(f"groups must be a sequence of 1-D arrays, got "
                           f"{type(groups).__name__}") from None
    if not gs:
        raise V.InputError("groups must hold at least one group, got none")
    n_total = int(sum(g.size for g in gs))
    below = [g[(g > 0) & (g <= x_max)] for g in gs]

    def run(parts):
        w = np.sort(np.concatenate(parts))
        k0 = max(n_floor, math.ceil(per_group * len(parts)),
                 int(np.searchsorted(w, floor, side="left")) + 1)
        return k0, w, _rule(w, k0, decades, n_candidates, ks_crit, split_crit)

    k0, w, got = run(below)
    if got is None:
        raise V.InputError(f"too few samples for a fit: {w.size} in (0, {x_max:.3g}], of which "
                           f"{max(w.size - k0 + 1, 0)} above the floors (precision "
                           f"{floor:.3g}, counting n_floor = {n_floor}, finite-size "
                           f"{per_group:g} per group); a window of {decades:g} decades needs "
                           f"at least {math.ceil(10 ** (decades / 2)):d} times the floor rank")
    rows, best = got
    boot_a = np.full(n_boot, math.nan)
    boot_x = np.full(n_boot, math.nan)
    if n_boot and len(gs) >= 2:
        rng = np.random.default_rng(seed)
        for b in range(n_boot):
            pick = rng.integers(0, len(gs), len(gs))
            r = run([below[i] for i in pick])[2]
            if r is not None:
                boot_a[b] = r[0][r[1], 2]
                boot_x[b] = r[0][r[1], 0]
    ok = np.isfinite(boot_a)
    if ok.sum() >= 2:
        ci = (float(np.percentile(boot_a[ok], 2.5)), float(np.percentile(boot_a[ok], 97.5)))
        se = float(np.std(boot_a[ok], ddof=1))
    else:
        ci, se = (math.nan, math.nan), math.nan
    cols = [np.ascontiguousarray(rows[:, j]) for j in (0, 1, 2, 3, 5)]
    for arr in (*cols, boot_a, boot_x):
        arr.setflags(write=False)
    lo, hi, alpha, stat, n_in, zs = rows[best]
    return PowerLawFit(alpha=float(alpha), alpha_ci=ci, alpha_se=se, x_lo=float(lo),
                       x_hi=float(hi), x_floor=float(w[k0 - 1]),
                       at_floor=bool(best == 0),
                       ks_pass=bool(stat <= ks_crit and not zs > split_crit),
                       n_window=int(n_in), n_total=n_total, n_groups=len(gs), ks=float(stat),
                       split=float(zs), candidates=cols[0], candidate_x_hi=cols[1],
                       candidate_alpha=cols[2], candidate_ks=cols[3], candidate_split=cols[4],
                       boot_alpha=boot_a, boot_x_lo=boot_x)


def cumulative(x, *, scale=None):
    """Empirical cumulative distribution of pooled samples for a log-log plot.

    Parameters
    ----------
    x : array_like, shape (n,)
        Samples (values <= 0 are dropped: a log axis has no place for them).
    scale : float, optional
        Divide the counts by this (default n, giving F(x) = fraction <= x; for gaps the number
        of disks / 2 gives the mean count of neighbours within x per disk).

    Returns
    -------
    (xs, F) : (ndarray, ndarray), each shape (m,)
        Sorted positive samples and the cumulative count at each, divided by ``scale``.
    """
    x = V.array("x", x, shape=(None,))
    n = x.size
    scale = float(n) if scale is None else V.real("scale", scale, positive=True)
    xs = np.sort(x[x > 0])
    drop = n - xs.size
    return xs, (np.arange(1, xs.size + 1) + drop) / scale
