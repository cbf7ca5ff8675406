"""The recursion's P(f) against the packings' Z = 4 grains (the paper's Fig. z4compare), with the
data's own noise floor (docs/physics.md §11).

Distances.  Both sides are in units of their own mean force.  KS = sup |F_packing - F_theory|;
L1 = int |P_packing - P_theory| df on the theory's bins; the tail is the mass beyond
``tail`` <f> (2.5 by default).

Noise floor.  The forces of one packing are correlated, so the packings are the independent
units.  Every split of the packings into two halves (all of them for up to 12 packings, else 64
drawn with a fixed seed) gives the distance between the halves' force distributions.  For a
sample of n forces the noise part of KS or L1 against an exact curve scales as 1/sqrt(n), and
two halves of n/2 differ by sqrt(2) x sqrt(2) = 2 times that, so the floor of the whole ensemble
against a noise-free curve is half the mean half-split distance (one half against the exact curve
would be 1/sqrt(2) of it).  A distance well above its floor is a real difference between theory
and packings; one at the floor is all the data can resolve.  The theory's own Monte Carlo error
adds to the L1 floor (in quadrature, sqrt(2/pi) sum_k sigma_k h_k).
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from entropy._inputs import first_and_rest as _first_and_rest
from entropy.recursion.solver import RecursionResult
from packing.validation import InputError, array, real

TAIL = 2.5            # tail mass beyond this many <f>
MAX_SPLITS = 64       # half-splits used when the packings allow more


# ------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class PfComparison:
    """P(f) of the recursion solution against the packings' Z = 4 grains (the paper's Fig.
    z4compare), both in units of their mean force.

    Attributes
    ----------
    edges, f : ndarray
        The recursion's bins (units of ⟨f⟩) and their centres.
    p_theory, p_theory_err : ndarray
    p_packing, p_packing_err : ndarray
        Histogram density of the packings' Z = 4 forces (each contact once per Z = 4 grain it
        touches) and its Poisson error.
    forces : ndarray
        The pooled packing forces in units of their mean.
    ks, ks_err : float
        Kolmogorov–Smirnov distance sup |F_packing − F_theory| and its jackknife error over
        packings (forces of one packing are correlated, so no iid p-value is given).
    l1, l1_err : float
        ∫ |P_packing − P_theory| df on the theory's bins and its jackknife error.
    l1_noise : float
        The L1 distance expected from the packing histogram's counting noise alone
        (√(2/π) Σ σ_k h_k), as if the forces were independent.
    ks_half, l1_half, tail_half : float
        Mean distance between two halves of the packings (KS, L1, |tail difference|) over the
        half-splits (nan for fewer than 2 packings).
    ks_floor, l1_floor, tail_floor : float
        The noise floor of ks, l1 and tail_diff against a noise-free curve: half the half-split
        distance (l1_floor also holds the theory's own Monte Carlo error).  Distances well above
        their floor are real differences.
    n_splits : int
        Half-splits used.
    tail : float
        The tail threshold (units of ⟨f⟩).
    tail_theory, tail_packing, tail_packing_err : float
        Mass beyond ``tail`` ⟨f⟩ of the theory (overflow included) and of the packings, with the
        packings' jackknife error.
    tail_diff : float
        tail_packing − tail_theory.
    n_forces, n_grains : int
    n_packings : int
        Independent units compared: packings, or strips of packings (see :func:`z4_groups`).
    replicates : ndarray, shape (n_packings, 3)
        (KS, L1, tail mass of the packings) without unit k, k = 0..n_packings−1: the
        jackknife's replicates, kept so that two comparisons of the same data can be
        differenced unit by unit (:func:`paired_difference`); shape (0, 3) for one unit.
    """

    edges: np.ndarray
    f: np.ndarray
    p_theory: np.ndarray
    p_theory_err: np.ndarray
    p_packing: np.ndarray
    p_packing_err: np.ndarray
    forces: np.ndarray
    ks: float
    ks_err: float
    l1: float
    l1_err: float
    l1_noise: float
    ks_half: float
    l1_half: float
    tail_half: float
    ks_floor: float
    l1_floor: float
    tail_floor: float
    n_splits: int
    tail: float
    tail_theory: float
    tail_packing: float
    tail_packing_err: float
    tail_diff: float
    n_forces: int
    n_grains: int
    n_packings: int
    replicates: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)),
                                               repr=False)

    def summary(self) -> dict:
        return dict(ks=self.ks, ks_err=self.ks_err, ks_floor=self.ks_floor, l1=self.l1,
                    l1_err=self.l1_err, l1_floor=self.l1_floor, l1_noise=self.l1_noise,
                    ks_half=self.ks_half, l1_half=self.l1_half, tail=self.tail,
                    tail_theory=self.tail_theory, tail_packing=self.tail_packing,
                    tail_packing_err=self.tail_packing_err, tail_diff=self.tail_diff,
                    tail_half=self.tail_half, tail_floor=self.tail_floor,
                    n_splits=self.n_splits, n_forces=self.n_forces, n_grains=self.n_grains,
                    n_packings=self.n_packings)


def _ks_two(a, b):
    """Two-sample KS distance sup |F_a - F_b| (a, b sorted)."""
    x = np.concatenate([a, b])
    fa = np.searchsorted(a, x, side="right") / a.size
    fb = np.searchsorted(b, x, side="right") / b.size
    return float(np.max(np.abs(fa - fb)))


def _distances(f_units, edges, p_th):
    """(KS, L1) of a force sample (units of its mean) against a histogram density p_th."""
    h = np.diff(edges)
    counts, _ = np.histogram(f_units, bins=edges)
    n = f_units.size
    dens = counts / (n * h)
    l1 = float(np.sum(np.abs(dens - p_th) * h))
    cdf_th = np.concatenate([[0.0], np.cumsum(p_th * h)])
    xs = np.sort(f_units)
    inside = xs <= edges[-1]
    th_at = np.interp(xs, edges, cdf_th)
    emp_hi = np.arange(1, n + 1) / n
    emp_lo = np.arange(0, n) / n
    ks = float(max(np.max(np.abs(emp_hi - th_at)[inside], initial=0.0),
                   np.max(np.abs(emp_lo - th_at)[inside], initial=0.0)))
    return ks, l1, dens, counts


def _tail_theory(edges, p, overflow, tail):
    """Mass of a histogram density beyond ``tail`` (linear within the bin that holds it)."""
    h = np.diff(edges)
    cdf = np.concatenate([[0.0], np.cumsum(p * h)])
    return float(cdf[-1] - np.interp(tail, edges, cdf) + overflow)


def _pooled(groups):
    f = np.concatenate(groups)
    return f / f.mean()


def _splits(m):
    """Index sets of one half for the half-splits of m groups (each split once)."""
    half = m // 2
    if math.comb(m, half) // (2 if 2 * half == m else 1) <= MAX_SPLITS:
        out = []
        for c in itertools.combinations(range(m), half):
            if 2 * half == m and 0 not in c:
                continue  # the complement was listed already
            out.append(c)
        return out
    rng = np.random.default_rng(12345)
    return [tuple(sorted(rng.choice(m, half, replace=False))) for _ in range(MAX_SPLITS)]


def _half_split(groups, edges, tail):
    """Mean (KS, L1, |tail difference|) between two halves of the groups over the splits."""
    m = len(groups)
    if m < 2:
        return math.nan, math.nan, math.nan, 0
    h = np.diff(edges)
    vals = []
    for c in _splits(m):
        a = _pooled([groups[i] for i in c])
        b = _pooled([groups[i] for i in range(m) if i not in c])
        ca, _ = np.histogram(a, bins=edges)
        cb, _ = np.histogram(b, bins=edges)
        l1 = float(np.sum(np.abs(ca / (a.size * h) - cb / (b.size * h)) * h))
        tail_d = abs(float(np.mean(a > tail)) - float(np.mean(b > tail)))
        vals.append((_ks_two(np.sort(a), np.sort(b)), l1, tail_d))
    v = np.mean(np.array(vals), axis=0)
    return float(v[0]), float(v[1]), float(v[2]), len(vals)


def compare_forces(edges, p_theory, groups, *, p_theory_err=None, p_overflow=0.0, f=None,
                   tail=TAIL, n_grains=None, refit=None) -> PfComparison:
    """Compare a theory P(f) (a density on bins, units of ⟨f⟩) with groups of forces.

    Parameters
    ----------
    edges : (nb + 1,) array_like
        bin edges in units of ⟨f⟩; ``p_theory`` (nb,) the density on them (``p_theory_err`` its
        Monte Carlo error, ``p_overflow`` its mass beyond the last edge).
    groups : sequence of (m_k,) array_like
        forces of each independent unit (one packing each), any common unit: the pooled forces
        are divided by their mean.
    tail : float
        threshold of the tail mass, units of ⟨f⟩.
    n_grains : int, optional
        Z = 4 grains behind the forces (reported only).
    refit : callable, optional
        For a curve fitted to these forces (a baseline, :mod:`entropy.baselines`): called with
        the pooled forces of each delete-one-unit replicate (units of their mean), it returns
        that replicate's ``(p_theory, p_overflow)``, so the fit's own variance is in the
        errors.  Default: every replicate is compared with ``p_theory``.

    Returns
    -------
    PfComparison
    """
    edges = array("edges", edges, shape=(None,))
    if edges.size < 2:
        raise InputError(f"edges must hold at least 2 bin edges, got {edges.size}")
    if not np.all(np.diff(edges) > 0):
        k = int(np.flatnonzero(~(np.diff(edges) > 0))[0]) + 1
        raise InputError(f"edges must be strictly increasing, got {float(edges[k])!r} after "
                         f"{float(edges[k - 1])!r} at index {k}")
    p_th = np.asarray(p_theory, dtype=float)
    if p_th.shape != (edges.size - 1,):
        raise InputError(f"p_theory must have one value per bin ({edges.size - 1}), got shape "
                         f"{p_th.shape}")
    p_th = array("p_theory", p_th, shape=(edges.size - 1,), nonnegative=True)
    p_err = np.zeros_like(p_th) if p_theory_err is None else array(
        "p_theory_err", p_theory_err, shape=(edges.size - 1,), nonnegative=True)
    p_overflow = real("p_overflow", p_overflow, minimum=0.0, maximum=1.0)
    tail = real("tail", tail, positive=True)
    if isinstance(groups, (str, bytes)) or not hasattr(groups, "__iter__"):
        raise InputError(f"groups must be a sequence of force arrays, got {type(groups).__name__}")
    groups = [array(f"groups[{k}]", g, shape=(None,) * np.ndim(g)).ravel()
              for k, g in enumerate(groups)]
    groups = [g for g in groups if g.size]
    if not groups:
        raise InputError("the packings have no Z = 4 grains with positive forces to compare")
    fu = _pooled(groups)
    # every group in the pooled unit, so the halves and the jackknife see the same scale
    scale = np.concatenate(groups).mean()
    groups_u = [g / scale for g in groups]
    ks, l1, dens, counts = _distances(fu, edges, p_th)
    h = np.diff(edges)
    err = np.sqrt(counts) / (fu.size * h)
    t_th = _tail_theory(edges, p_th, p_overflow, tail)
    t_pk = float(np.mean(fu > tail))
    m = len(groups_u)
    reps = np.zeros((0, 3))
    if m >= 2:
        reps = []
        for k in range(m):
            rest = _pooled(groups_u[:k] + groups_u[k + 1:])
            p_k = p_th if refit is None else np.asarray(refit(rest)[0], dtype=float)
            reps.append(_distances(rest, edges, p_k)[:2] + (float(np.mean(rest > tail)),))
        reps = np.array(reps)
        ks_err, l1_err, t_err = (float(x) for x in _jackknife_se(reps))
    else:
        ks_err = l1_err = t_err = math.nan
    reps.setflags(write=False)
    ks_half, l1_half, t_half, n_splits = _half_split(groups_u, edges, tail)
    th_noise = float(math.sqrt(2.0 / math.pi) * np.sum(p_err * h))
    noise = float(math.sqrt(2.0 / math.pi) * np.sum(err * h))
    return PfComparison(
        edges=edges, f=(0.5 * (edges[1:] + edges[:-1]) if f is None else np.asarray(f, float)),
        p_theory=p_th, p_theory_err=p_err, p_packing=dens, p_packing_err=err, forces=fu, ks=ks,
        ks_err=ks_err, l1=l1, l1_err=l1_err, l1_noise=noise, ks_half=ks_half, l1_half=l1_half,
        tail_half=t_half, ks_floor=0.5 * ks_half, l1_floor=math.hypot(0.5 * l1_half, th_noise),
        tail_floor=0.5 * t_half, n_splits=n_splits, tail=float(tail), tail_theory=t_th,
        tail_packing=t_pk, tail_packing_err=t_err, tail_diff=t_pk - t_th,
        n_forces=int(fu.size), n_grains=int(n_grains if n_grains is not None else 0),
        n_packings=m, replicates=reps)


def _jackknife_se(reps) -> np.ndarray:
    """Delete-one-unit jackknife errors of the columns of ``reps`` (m, c)."""
    m = reps.shape[0]
    return np.sqrt((m - 1) / m * np.sum((reps - reps.mean(axis=0)) ** 2, axis=0))


#: the distances :func:`paired_difference` can difference, with their replicate column
METRICS = {"ks": 0, "l1": 1}


@dataclasses.dataclass(frozen=True)
class PairedDifference:
    """d = D_a − D_b of two P(f) comparisons of the same forces (:func:`paired_difference`).

    Attributes
    ----------
    metric : {"ks", "l1"}
    a, b : float
        The two distances D_a, D_b.
    diff, err : float
        d = D_a − D_b and its delete-one-unit jackknife error, the same unit left out of both.
    t : float
        d / err.
    dof : int
        Units − 1 (the Student t the p-value uses).
    pvalue : float
        Two-sided p of d = 0.
    level : float
        The level of ``verdict``.
    verdict : str
        ``"a closer"``, ``"b closer"`` (p < level) or ``"not resolved"``.
    """

    metric: str
    a: float
    b: float
    diff: float
    err: float
    t: float
    dof: int
    pvalue: float
    level: float
    verdict: str

    def summary(self) -> dict:
        return dataclasses.asdict(self)


def paired_difference(a: PfComparison, b: PfComparison, *, metric="ks",
                      level=0.01) -> PairedDifference:
    """Whether curve a or curve b is closer to the same packings' forces, as a tested statement.

    Both comparisons must be of the same forces in the same units (e.g. two cells of
    :func:`entropy.theory_table`, or a cell and a baseline).  The error of d = D_a − D_b is the
    delete-one-unit jackknife of the paired replicates d₍ₖ₎ = D_a,₍ₖ₎ − D_b,₍ₖ₎: the forces of
    one unit move both distances together, so the pairing removes their common part, which the
    errors of D_a and D_b taken apart would count twice (docs/physics.md §11).  The p-value is
    two-sided, from Student's t with (units − 1) degrees of freedom.

    Parameters
    ----------
    a, b : PfComparison
    metric : {"ks", "l1"}
    level : float
        Level of the verdict, in (0, 1); default 0.01.

    Returns
    -------
    PairedDifference

    Raises
    ------
    InputError
        Not comparisons, not of the same forces, or fewer than 2 units.
    """
    from scipy import stats as sps

    for name, c in (("a", a), ("b", b)):
        if not isinstance(c, PfComparison):
            raise InputError(f"{name} must be an entropy.PfComparison, got {type(c).__name__}")
    if metric not in METRICS:
        raise InputError(f"metric must be one of {sorted(METRICS)}, got {metric!r}")
    level = real("level", level, positive=True, maximum=1.0)
    if a.forces.shape != b.forces.shape or not np.array_equal(a.forces, b.forces) \
            or a.n_packings != b.n_packings:
        raise InputError("a and b must compare the same forces (the same packings, bulk and "
                         "units)")
    m = a.n_packings
    if m < 2 or a.replicates.shape[0] != m or b.replicates.shape[0] != m:
        raise InputError(f"a paired difference needs at least 2 independent units with their "
                         f"replicates, got {m}")
    col = METRICS[metric]
    da, db = float(getattr(a, metric)), float(getattr(b, metric))
    d = da - db
    err = float(_jackknife_se((a.replicates[:, col] - b.replicates[:, col])[:, None])[0])
    t = d / err if err > 0 else (0.0 if d == 0 else math.copysign(math.inf, d))
    p = float(2.0 * sps.t.sf(abs(t), m - 1)) if math.isfinite(t) else 0.0
    verdict = "not resolved" if not p < level else ("a closer" if d < 0 else "b closer")
    return PairedDifference(metric=metric, a=da, b=db, diff=d, err=err, t=float(t), dof=m - 1,
                            pvalue=p, level=float(level), verdict=verdict)


def z4_groups(packings, *, bulk=4.0, strips=None):
    """(forces, angles, n_grains) of the Z = 4 grains, one group per independent unit.

    forces : list of (4 n_k,) arrays (each contact once per Z = 4 grain it touches); angles :
    list of (n_k, 4) ccw angle sets (radians).  Forces are solved from geometry
    (:func:`forces.solve_forces`); with walls only grains more than ``bulk`` small diameters from
    every wall are kept (paper: 4).  A unit is one packing, or, with ``strips`` = s > 1, one of s
    equal strips along x of a packing (by grain centre): strips wider than the force correlation
    length (a few diameters) are nearly independent, which gives a noise floor for one large
    packing.  ``strips=None``: 1 for 4 or more packings, else enough to make 8 units."""
    import stats
    from forces import network_and_forces

    bulk = real("bulk", bulk, nonnegative=True)
    if strips is not None:  # checked before any force is solved
        try:
            ok = not isinstance(strips, bool) and int(strips) == strips and strips >= 1
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"strips must be an integer >= 1, got {strips!r}")
        strips = int(strips)
    _, stream = _first_and_rest(packings)
    per = []
    n = 0
    for item in stream:
        net, sol = network_and_forces(item)
        ng = stats.network_grains(net, sol, z=4, bulk=bulk if net.boundary == "walls" else None)
        n += ng.n
        x = np.asarray(net.positions, dtype=float)[ng.grains, 0]
        lo, width = (0.0, float(net.box[0])) if net.boundary == "periodic" else (
            float(x.min()) if x.size else 0.0, float(np.ptp(x)) if x.size else 1.0)
        per.append((np.asarray(ng.states.forces, dtype=float).reshape(-1, 4),
                    np.asarray(ng.states.theta, dtype=float).reshape(-1, 4),
                    (x - lo) / max(width, 1e-300)))
    if strips is None:
        strips = 1 if len(per) >= 4 else -(-8 // len(per))
    fs, angs = [], []
    for f4, th, u in per:
        k = np.minimum((np.mod(u, 1.0) * strips).astype(np.int64), strips - 1) if strips > 1 \
            else np.zeros(f4.shape[0], dtype=np.int64)
        for j in range(int(strips)):
            sel = k == j
            fs.append(f4[sel].ravel())
            angs.append(th[sel])
    return fs, angs, n


def compare_pf(result, packings, *, bulk=4.0, tail=TAIL, strips=None) -> PfComparison:
    """Compare a recursion P(f) with the Z = 4 grains of packings (paper Fig. z4compare), with
    the data's noise floor and the tail mass (module notes; docs/physics.md §11).

    Parameters
    ----------
    result : entropy.RecursionResult
    packings : iterable of Packing (or files / folders), ContactNetwork or ForceSolution
        Forces are solved from geometry (:func:`forces.solve_forces`).
    bulk : float
        Only grains more than ``bulk`` small diameters from every wall (paper: 4).
    tail : float
        Tail threshold in units of ⟨f⟩.
    strips : int or None
        cut each packing into this many strips along x as the independent units of the floor
        and the jackknife (:func:`z4_groups`; default: 1 for >= 4 packings, else enough strips
        to make 8 units).  ``n_packings`` of the result counts the units.
    """
    if not isinstance(result, RecursionResult):
        raise InputError(f"result must be an entropy.RecursionResult, got "
                         f"{type(result).__name__}")
    real("tail", tail, positive=True)
    fs, _, n = z4_groups(packings, bulk=bulk, strips=strips)
    return compare_forces(result.edges, result.p, fs, p_theory_err=result.p_err,
                          p_overflow=result.p_overflow, f=result.f, tail=tail, n_grains=n)
