"""The finite-size collapse of the small-force and gap distributions across system sizes
(docs/physics.md §11, (11.17)).

In a packing of N disks near jamming the smallest forces are cut off at a finite-size scale:
with F(f) ∝ f^α (α = 1 + θ) the expected number of forces below f in one packing is
n(f) ∝ N f^α, which reaches one at f* ∝ N^(−1/α); below f* a packing holds too few forces for the
power law, and the density crosses over to a finite limit (θ → 0).  A fit in a window above the
precision floor of one N sees this crossover wherever its window reaches near f*.  The
finite-size scaling form

    n_N(f) = Φ(f N^(1/α))                                                  (11.17)

(the count per packing below f, a function of x = f N^(1/α) alone) holds through the crossover,
so the exponent is the α that makes the curves of several N one curve: at each count level n
shared by every N, ln f_N(n) + ln N / α must not depend on N.  Least squares over the levels,
weighted by the counts (Poisson), gives 1/α in closed form (:func:`_best`).  The estimate uses
every N at once, through the crossover, and needs no window above it; its interval comes from
a bootstrap over the packings of each N.  For the gaps h of nearly touching pairs,
Z(h) ∝ h^(1−γ): the same with α = 1 − γ.

Below a precision floor (:func:`stats.jamming.precision_floors`, per N) the values are not
those of the scaling law, for two different reasons.  A force below the force error is a real
force whose value is not known: it is counted, and no level below it is compared.  A gap below
the compression (a few mean overlaps δ/σ) is not a gap of the hard-disk limit: a decompression
leaves the contacts it opened there (``below_floor`` counts them); these are left out of the
counts, which would otherwise carry them as an offset at every level.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from stats import _validate as V
from stats.jamming.sample import precision_floors

#: the kinds of sample collapsed, and how the exponent of the cumulative law maps to θ or γ
KINDS = {"extended": 1.0, "localized": 1.0, "gaps": -1.0}
#: the kinds whose values below the floor are left out of the counts (not only of the levels)
DROPPED = ("gaps",)
#: count levels compared
GRID = 40
#: a fitted α outside this range is no collapse (curves that hardly move with N)
ALPHA_RANGE = (0.1, 10.0)


@dataclasses.dataclass(frozen=True, eq=False)
class SizeCollapse:
    """The exponent that collapses n_N(x) across sizes (:func:`size_collapse`).

    Attributes
    ----------
    kind : {"extended", "localized", "gaps"}
    exponent : float
        θ (forces, α − 1) or γ (gaps, 1 − α) at the least mismatch.
    exponent_ci : (float, float)
        The 2.5 … 97.5 % bootstrap range (NaN without bootstrap).
    alpha : float
        α of the cumulative law, F ∝ x^α.
    sizes : tuple of int
        The N collapsed, increasing.
    n_packings : tuple of int
        Packings per N.
    x_range : (float, float)
        The range of x = value · N^(1/α̂) over which the curves were compared.
    floors : tuple of float
        Per N, the precision floor of the values (:func:`stats.jamming.precision_floors`):
        no level below it is compared, and gaps at or below it are not counted.
    below_floor : tuple of float
        Per N, the values at or below the floor, per packing.
    mismatch : float
        The weighted mean square of ln x about the collapsed curve at α̂ (the spread of the
        curves in ln x; the levels are correlated, so it is a guide, not a test).
    boot : ndarray
        The bootstrap exponents.
    """

    kind: str
    exponent: float
    exponent_ci: tuple
    alpha: float
    sizes: tuple
    n_packings: tuple
    x_range: tuple
    floors: tuple
    below_floor: tuple
    mismatch: float
    boot: np.ndarray


def _pooled(groups, drop=0.0):
    """Sorted pooled values above ``drop`` (and above 0) and the number of groups."""
    vals = [np.asarray(g, dtype=float) for g in groups]
    pooled = np.sort(np.concatenate(vals)) if vals else np.empty(0)
    return pooled[pooled > max(drop, 0.0)], len(vals)


def _curve(pooled, n_groups):
    """(ln value, ln count per group) of the pooled sample: count (k − 1/2)/G at the k-th value
    (the mid-rank: the count below a value is k − 1 just under it and k at it)."""
    k = np.arange(1, pooled.size + 1) - 0.5
    return np.log(pooled), np.log(k / n_groups)


def _best(groups_by_size, sizes, v_hi, n_min, floors, drop):
    """(α̂, mismatch, x range) of the collapse; (NaN, NaN, None) where the sizes share no
    range of counts.

    At a grid of count levels y = ln n common to every size (from the highest of the n_min
    floors and the counts at the first value above each size's precision floor, to the
    smallest count at v_hi), each size gives l_N(y) = ln v at that count (``drop``: counting
    only values above the floor); the
    collapse asks l_N(y) + β ln N to be one curve, β = 1/α.  With the weights w = the pooled
    count there (var l ≈ 1/(α² count)), least squares in β has the closed form
    β = −Σ w (l − l̄)(L − L̄) / Σ w (L − L̄)², L = ln N, bars the weighted means over N at
    each level.
    """
    curves, lo, hi = [], -math.inf, math.inf
    for groups, floor in zip(groups_by_size, floors):
        pooled, G = _pooled(groups, floor if drop else 0.0)
        lv, ly = _curve(pooled, G)
        below, above = lv <= math.log(v_hi), pooled > floor
        if not below.any() or not above.any() or pooled.size < n_min:
            return math.nan, math.nan, None
        lo = max(lo, math.log(n_min / G), ly[above][0])
        hi = min(hi, ly[below][-1])
        curves.append((lv, ly, G))
    if not hi > lo:
        return math.nan, math.nan, None
    levels = np.linspace(lo, hi, GRID)
    lv = np.array([np.interp(levels, ly, v) for v, ly, _ in curves])      # (sizes, GRID)
    w = np.array([G for _, _, G in curves])[:, None] * np.exp(levels)[None, :]
    L = np.log(np.asarray(sizes, dtype=float))[:, None] * np.ones_like(lv)
    lbar = np.sum(w * lv, axis=0) / np.sum(w, axis=0)
    Lbar = np.sum(w * L, axis=0) / np.sum(w, axis=0)
    beta = -float(np.sum(w * (lv - lbar) * (L - Lbar)) / np.sum(w * (L - Lbar) ** 2))
    if not (beta > 0 and ALPHA_RANGE[0] < 1.0 / beta < ALPHA_RANGE[1]):
        return math.nan, math.nan, None
    u = lv + beta * L
    ubar = np.sum(w * u, axis=0) / np.sum(w, axis=0)
    m = float(np.sum(w * (u - ubar) ** 2) / np.sum(w))
    x = np.exp(ubar)
    return 1.0 / beta, m, (float(x.min()), float(x.max()))


def size_collapse(ensembles, *, kind="extended", v_hi=0.1, n_min=10, floor_factor=10.0,
                  n_boot=200, seed=0) -> SizeCollapse:
    """The exponent of the small forces (or gaps) from the finite-size collapse (11.17).

    Parameters
    ----------
    ensembles : mapping of int to sequence of PackingSample
        The packings of each size N (:func:`stats.packing_sample`), at least two sizes; any
        objects with the kind's values, ``precision`` and ``overlap`` will do.
    kind : {"extended", "localized", "gaps"}
        Which sample: extended or localized forces (f/⟨f⟩) or gaps h.
    v_hi : float
        No value above this enters (default 0.1: forces a decade below the mean; pass ~0.01
        for gaps), so the bulk of the distribution does not.
    n_min : int
        Counts below n_min pooled values of a size are left out (>= 1, default 10).
    floor_factor : float
        The precision floors of each size (>= 1, default 10, as in :func:`stats.criticality`):
        forces below ``floor_factor`` × the largest force error of its packings are counted
        but no level below them is compared; gaps below ``floor_factor`` × the largest mean
        overlap are not counted.  The floors are held through the bootstrap.
    n_boot, seed : int
        Bootstrap resamples of the packings within each size, and their seed.

    Returns
    -------
    SizeCollapse

    Raises
    ------
    InputError
        Fewer than two sizes, an unknown kind, or curves that share no range.
    """
    V.choice("kind", kind, tuple(KINDS))
    if not hasattr(ensembles, "items") or len(ensembles) < 2:
        raise V.InputError("ensembles must map at least two sizes N to their PackingSamples")
    sizes = tuple(sorted(int(V.integer("N", n, minimum=2)) for n in ensembles))
    v_hi = V.real("v_hi", v_hi, positive=True)
    n_min = V.integer("n_min", n_min, minimum=1)
    floor_factor = V.real("floor_factor", floor_factor, minimum=1.0)
    n_boot = V.integer("n_boot", n_boot, minimum=0)
    seed = V.integer("seed", seed, minimum=0)
    if any(len(ensembles[n]) == 0 for n in sizes):
        raise V.InputError("every size needs at least one packing")
    groups = [[getattr(s, kind) for s in ensembles[n]] for n in sizes]
    drop = kind in DROPPED
    floors = tuple(precision_floors(ensembles[n], floor_factor)[1 if drop else 0] for n in sizes)
    fit = dict(v_hi=v_hi, n_min=n_min, floors=floors, drop=drop)
    alpha, m, rng = _best(groups, sizes, **fit)
    if rng is None:
        raise V.InputError(f"no collapse of the {kind} curves of N = {list(sizes)}: they share "
                           f"no count range with at least n_min = {n_min} values between the "
                           f"floors ({', '.join(f'{v:.3g}' for v in floors)}) and v_hi = "
                           f"{v_hi:g}, or they do not move to smaller values with N")
    below = tuple(float(sum(np.count_nonzero(np.asarray(v) <= fl) for v in g) / len(g))
                  for g, fl in zip(groups, floors))
    gen = np.random.default_rng(seed)
    boot = []
    for _ in range(n_boot):
        res = [[g[i] for i in gen.integers(0, len(g), len(g))] for g in groups]
        boot.append(_best(res, sizes, **fit)[0])
    boot = np.array(boot)
    sign = KINDS[kind]
    to_exp = (lambda a: a - 1.0) if sign > 0 else (lambda a: 1.0 - a)
    ok = boot[np.isfinite(boot)]
    ci = (tuple(sorted(to_exp(np.percentile(ok, q)) for q in (2.5, 97.5))) if ok.size
          else (math.nan, math.nan))
    return SizeCollapse(kind=kind, exponent=to_exp(alpha), exponent_ci=ci, alpha=alpha,
                        sizes=sizes, n_packings=tuple(len(g) for g in groups), x_range=rng,
                        floors=floors, below_floor=below, mismatch=m, boot=to_exp(boot))


def collapsed_curves(ensembles, collapse):
    """The curves n_N(x) the collapse compared, x = value · N^(1/α̂), for each size.

    Parameters
    ----------
    ensembles : mapping of int to sequence of PackingSample
        As given to :func:`size_collapse`.
    collapse : SizeCollapse
        Its result: α̂, the kind and the floors (gaps at or below the floor are not counted).

    Returns
    -------
    dict of int to (ndarray, ndarray)
        {N: (x, n)}, n the count per packing at or below each value.

    Raises
    ------
    InputError
        ``collapse`` is not a SizeCollapse.
    """
    if not isinstance(collapse, SizeCollapse):
        raise V.InputError(f"collapse must be a SizeCollapse, got {type(collapse).__name__}")
    drop = collapse.kind in DROPPED
    out = {}
    for n, floor in zip(collapse.sizes, collapse.floors):
        pooled, G = _pooled([getattr(s, collapse.kind) for s in ensembles[n]],
                            floor if drop else 0.0)
        lv, ly = _curve(pooled, G)
        out[int(n)] = (np.exp(lv + math.log(n) / collapse.alpha), np.exp(ly))
    return out


@dataclasses.dataclass(frozen=True)
class Relations:
    """The mean-field relations of (11.4) on three collapse exponents (:func:`relations`).

    Attributes
    ----------
    stability : float
        γ(2 + θ_e): 1 in mean field.  Stability against extended soft modes requires
        γ ≥ 1/(2 + θ_e) of the asymptotic exponents, i.e. ``stability`` ≥ 1; exponents measured
        over a finite range that break it are effective exponents of that range.
    stability_ci : (float, float)
        Its 2.5 … 97.5 % range over the bootstrap resamples.
    buckling : float
        1 − 2γ − θ_ℓ: 0 in mean field.
    buckling_ci : (float, float)
    stable : bool or None
        Whether the stability bound is met within the interval (``stability_ci[1]`` ≥ 1); None
        without bootstrap.
    """

    stability: float
    stability_ci: tuple
    buckling: float
    buckling_ci: tuple
    stable: object

    def summary(self) -> dict:
        return dict(stability=self.stability, stability_ci=list(self.stability_ci),
                    buckling=self.buckling, buckling_ci=list(self.buckling_ci),
                    stable=self.stable)


def relations(extended, localized, gaps) -> Relations:
    """γ(2 + θ_e) and 1 − 2γ − θ_ℓ from three collapses, with paired bootstrap intervals.

    The three must have been made on the same packings with the same bootstrap (sizes, packing
    counts, ``n_boot`` and ``seed``): their resamples then drew the same packings, and each
    relation is taken per resample, so its interval carries the correlation of the three.

    Parameters
    ----------
    extended, localized, gaps : SizeCollapse
        :func:`size_collapse` of each kind.

    Returns
    -------
    Relations

    Raises
    ------
    InputError
        A result of the wrong kind, or three that were not bootstrapped alike.
    """
    trio = (extended, localized, gaps)
    for want, c in zip(("extended", "localized", "gaps"), trio):
        if not isinstance(c, SizeCollapse) or c.kind != want:
            got = c.kind if isinstance(c, SizeCollapse) else type(c).__name__
            raise V.InputError(f"{want} must be the SizeCollapse of kind {want!r}, got {got!r}")
    if len({(c.sizes, c.n_packings, c.boot.size) for c in trio}) != 1:
        raise V.InputError("the three collapses must share sizes, packing counts and "
                           "bootstrap resamples (same n_boot and seed) to be paired")
    e, ell, g = (c.boot for c in trio)
    est = (gaps.exponent * (2.0 + extended.exponent),
           1.0 - 2.0 * gaps.exponent - localized.exponent)
    cis = []
    for boot in (g * (2.0 + e), 1.0 - 2.0 * g - ell):
        ok = boot[np.isfinite(boot)]
        cis.append(tuple(float(x) for x in np.percentile(ok, (2.5, 97.5))) if ok.size
                   else (math.nan, math.nan))
    stable = bool(cis[0][1] >= 1.0) if math.isfinite(cis[0][1]) else None
    return Relations(stability=float(est[0]), stability_ci=cis[0], buckling=float(est[1]),
                     buckling_ci=cis[1], stable=stable)
