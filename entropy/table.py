"""Theory against packings as a 2 x 2 table: fabric {isotropic, the packings' own Z = 4 angle
sets} x weighting {"sampled", "matched"} (docs/physics.md §9, §11).

"sampled" takes G of paper Eq. (conneqn) equal to the sampled fabric, so the solution's fabric is
G Z(theta); "matched" weights each angle set by 1 / Z(theta) (the paper's fabric partition
factor), so the solution's fabric is the sampled one.  Each of the four solutions is compared
with the packings' Z = 4 forces (:func:`entropy.compare.compare_forces`): KS, L1, the tail mass
beyond 2.5 <f>, each with the data's own noise floor from half-splits of the packings.  Nothing
is fitted: the theory has no free parameter once the fabric is chosen.

Against what.  Each cell is differenced with a baseline that knows only the data's mean and
width, the moment-matched Gamma law (:mod:`entropy.baselines`), unit by unit
(:func:`entropy.compare.paired_difference`).  A cell *fits* only where it is closer to the
packings than the baseline with p < ``level`` and by more than the KS noise floor; the table
says so per cell in words.  Cells are ranked against each other only by the same paired test.
The tail shape exp(−c f^a) beyond ⟨f⟩ and the law of the gaps between a grain's contact angles
(which sets the width of the matched solutions) are reported beside them.

Why.  The matched solution on the packings' own fabric is also put through the closure's
first-order test (:mod:`entropy.closure`): the PIT of every grain's loads given its angles, once
with the fixed point's P in Υ (the whole theory) and once with the packings' own P (the
conditional form ρ(w | θ) alone), so that a misfit is attributed to the conditional form or to
the self-consistency of its Z = 4 marginal.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from entropy.baselines import (FneBaseline, TailFit, fne_comparison, gamma_comparison,
                               gamma_shape, tail_fit, tail_fit_density)
from entropy.closure import closure_test_groups
from entropy.compare import (TAIL, PairedDifference, PfComparison, compare_forces,
                             paired_difference, z4_groups)
from entropy.recursion.solver import RecursionResult, solve_recursion
from entropy.recursion.result import FABRIC_MOMENTS
from packing.validation import InputError, integer, real
from stats.angles import cyclic_gaps

FABRICS = ("isotropic", "packings")
WEIGHTINGS = ("sampled", "matched")


#: the level of the paired tests of the table
LEVEL = 0.01


@dataclasses.dataclass(frozen=True)
class TableCell:
    """One cell of the table: a recursion solution, its comparison with the packings, and its
    test against the Gamma baseline.

    Attributes
    ----------
    fabric : {"isotropic", "packings"}
    weighting : {"sampled", "matched"}
    result : RecursionResult
    comparison : PfComparison
    vs_baseline : PairedDifference
        KS of this cell minus KS of the moment-matched Gamma law, paired over units.
    vs_fne : PairedDifference or None
        The same against the force network ensemble (None where the table has none).
    fits : bool
        Closer than every baseline of the table with p < ``LEVEL`` and by more than the KS
        noise floor.
    tail : TailFit or None
        exp(−c f^a) fitted to the solution's P(f) beyond ⟨f⟩ (None where too few bins).
    """

    fabric: str
    weighting: str
    result: RecursionResult
    comparison: PfComparison
    vs_baseline: PairedDifference | None = None
    vs_fne: PairedDifference | None = None
    fits: bool = False
    tail: TailFit | None = None

    @property
    def verdict(self) -> str:
        """The cell against the baseline, in words with its numbers."""
        d = self.vs_baseline
        if d is None:
            return "not tested against the baseline (fewer than 2 units)"
        nums = f"KS - KS(Gamma) = {d.diff:+.4f} +- {d.err:.4f}, p = {d.pvalue:.3g}"
        e = self.vs_fne
        if e is not None:
            nums += f"; KS - KS(FNE) = {e.diff:+.4f} +- {e.err:.4f}, p = {e.pvalue:.3g}"
        if self.fits:
            return f"fits: closer to the packings than every baseline ({nums})"
        if e is not None and d.verdict == "a closer" and -d.diff > self.comparison.ks_floor:
            return f"does not fit: closer than the Gamma baseline, not than the FNE ({nums})"
        if d.verdict == "b closer":
            return f"does not fit: the Gamma baseline is closer ({nums})"
        if d.verdict == "a closer":
            return (f"does not fit: closer than the Gamma baseline, but by less than the KS "
                    f"floor ({nums})")
        return f"does not fit: no closer than the Gamma baseline ({nums})"

    def summary(self) -> dict:
        r, c = self.result, self.comparison
        return dict(fabric=self.fabric, weighting=self.weighting, converged=r.converged,
                    fits=self.fits, verdict=self.verdict,
                    vs_baseline=None if self.vs_baseline is None else self.vs_baseline.summary(),
                    vs_fne=None if self.vs_fne is None else self.vs_fne.summary(),
                    tail_fit=None if self.tail is None else self.tail.summary(),
                    iterations=r.iterations, f2_ratio=r.f2_ratio,
                    singular_fraction=r.singular_fraction,
                    fabric_moments=dict(zip(FABRIC_MOMENTS, r.fabric_solution.tolist())),
                    fabric_moments_err=dict(zip(FABRIC_MOMENTS,
                                                r.fabric_solution_err.tolist())),
                    sampled_fabric_moments=dict(zip(FABRIC_MOMENTS, r.fabric_sampled.tolist())),
                    **c.summary())


@dataclasses.dataclass(frozen=True)
class TheoryTable:
    """The 2 x 2 comparison of :func:`theory_table`.

    Attributes
    ----------
    cells : tuple of TableCell
        (isotropic, sampled), (isotropic, matched), (packings, sampled), (packings, matched).
    baseline : PfComparison
        The moment-matched Gamma law (shape ``gamma_shape``) against the same forces.
    gamma_shape : float
        k = 1/(⟨f²⟩/⟨f⟩² − 1) of the packings' forces.
    pairs : tuple of PairedDifference
        KS of each pair of cells (a before b in ``cells`` order), paired over units.
    tail : TailFit or None
        exp(−c f^a) fitted to the packings' forces beyond ⟨f⟩, with its jackknife error.
    fne : FneBaseline or None
        The force network ensemble on the packings' own networks (``fne_samples`` > 0).
    closure : tuple of ClosureTest
        The closure test of the (packings, matched) cell: with its fixed point's P in Υ, then
        with the packings' own P (() with ``closure=False``).
    gap_law : dict
        The packings' gaps between consecutive contact angles of the Z = 4 grains (with a
        stable cone): ``variance`` ⟨(Δ − π/2)²⟩ (rad²), ``below_pi_3`` the share below π/3 (which
        the isotropic fabric at θ_min = π/3 forbids), ``min`` the smallest (rad).
    ks_floor, l1_floor, tail_floor : float
        The data's noise floors (from half-splits of the packings; see
        :mod:`entropy.compare`); l1_floor without the theory's Monte Carlo part, which each
        cell's comparison adds.
    packing_fabric_moments : (4,) moments (:data:`entropy.recursion.result.FABRIC_MOMENTS`) of the
        packings' Z = 4 angle sets with a stable cone.
    n_packings : int
        independent units (packings, or strips of them; see :func:`entropy.compare.z4_groups`).
    n_grains, n_forces : int
    samples : int
        recursion samples per iteration.
    seconds : float
    """

    cells: tuple
    baseline: PfComparison
    gamma_shape: float
    pairs: tuple
    tail: TailFit | None
    fne: FneBaseline | None
    closure: tuple
    gap_law: dict
    ks_floor: float
    l1_floor: float
    tail_floor: float
    packing_fabric_moments: np.ndarray
    n_packings: int
    n_grains: int
    n_forces: int
    samples: int
    seconds: float

    def cell(self, fabric, weighting) -> TableCell:
        """The cell of fabric ("isotropic" | "packings") and weighting ("sampled" | "matched")."""
        for c in self.cells:
            if c.fabric == fabric and c.weighting == weighting:
                return c
        have = [(c.fabric, c.weighting) for c in self.cells]
        raise InputError(f"the table has no cell ({fabric!r}, {weighting!r}); it has {have}")

    def summary(self) -> dict:
        """Plain dict for JSON output (the four cells, the baseline, the paired tests, the
        floors, the ensemble)."""
        return dict(cells=[c.summary() for c in self.cells],
                    baseline=dict(name="gamma", shape=self.gamma_shape,
                                  **self.baseline.summary()),
                    pairs=[dict(cell_a=list(_names(self.cells[i])),
                                cell_b=list(_names(self.cells[j])),
                                **d.summary()) for (i, j), d in zip(_PAIRS, self.pairs)],
                    tail_fit=None if self.tail is None else self.tail.summary(),
                    fne=None if self.fne is None else self.fne.summary(),
                    closure=[dict(p_source=c.p_source, verdict=c.verdict.value,
                                  message=c.message, p_value=c.p_value,
                                  force_sum=c.force_sum.summary(), split=c.split.summary(),
                                  n_grains=c.n_grains, n_dropped=c.n_dropped)
                             for c in self.closure],
                    gap_law=dict(self.gap_law), ks_floor=self.ks_floor,
                    l1_floor=self.l1_floor, tail_floor=self.tail_floor,
                    packing_fabric_moments=dict(zip(FABRIC_MOMENTS,
                                                    self.packing_fabric_moments.tolist())),
                    n_packings=self.n_packings, n_grains=self.n_grains,
                    n_forces=self.n_forces, samples=self.samples, seconds=self.seconds)

    def lines(self) -> list:
        """The table as text lines (distances with jackknife errors, floors, tail masses)."""
        c0 = self.cells[0].comparison
        out = [(f"theory vs the Z = 4 forces ({self.n_grains} grains, {self.n_forces} forces, "
                f"{self.n_packings} independent units), {self.samples:,} samples/iteration"),
               (f"  noise floor (half-splits of the units / 2): KS {self.ks_floor:.4f}, "
                f"L1 {self.l1_floor:.4f}, tail {self.tail_floor:.4f}"),
               (f"  packings: tail mass beyond {c0.tail:g}<f> = {c0.tail_packing:.4f} +- "
                f"{c0.tail_packing_err:.4f}"),
               (f"  {'fabric':<10} {'weighting':<9} {'KS':>15} {'L1':>15} {'tail(theory)':>12} "
                f"{'tail diff':>10} {'tail a':>6} {'cos4':>8} {'gap var':>7} {'conv':>5}")]
        b = self.baseline
        for c in self.cells:
            k = c.comparison
            a = f"{c.tail.a:6.2f}" if c.tail is not None else f"{'-':>6}"
            out.append(f"  {c.fabric:<10} {c.weighting:<9} {k.ks:7.4f} +- {k.ks_err:.4f} "
                       f"{k.l1:7.4f} +- {k.l1_err:.4f} {k.tail_theory:12.4f} "
                       f"{k.tail_diff:+10.4f} {a} {c.result.fabric_solution[0]:+8.4f} "
                       f"{c.result.fabric_solution[3]:7.4f} "
                       f"{'yes' if c.result.converged else 'no':>5}")
        out.append(f"  {'Gamma':<10} {'k = %.2f' % self.gamma_shape:<9} {b.ks:7.4f} +- "
                   f"{b.ks_err:.4f} {b.l1:7.4f} +- {b.l1_err:.4f} {b.tail_theory:12.4f} "
                   f"{b.tail_diff:+10.4f}   (the baseline: the data's mean and width only)")
        if self.fne is not None and self.fne.comparison is not None:
            q = self.fne.comparison
            out.append(f"  {'FNE':<10} {'flat':<9} {q.ks:7.4f} +- {q.ks_err:.4f} {q.l1:7.4f} +- "
                       f"{q.l1_err:.4f} {q.tail_theory:12.4f} {q.tail_diff:+10.4f}   (the "
                       f"packings' own networks, uniform measure: {self.fne.message})")
        elif self.fne is not None:
            out.append(f"  FNE: {self.fne.message}")
        g, t = self.gap_law, self.tail
        pk_a = "-" if t is None else f"{t.a:.2f} +- {t.a_err:.2f}"
        out.append(f"  packings: tail a = {pk_a}, <cos 4 theta> "
                   f"{self.packing_fabric_moments[0]:+.4f}, gap var {g['variance']:.4f} rad^2, "
                   f"{100 * g['below_pi_3']:.1f} % of gaps below pi/3, smallest "
                   f"{g['min']:.3f} rad")
        out.append("  (tail a: P(f) ~ exp(-c f^a) beyond <f>; cos4, gap var: of the solution's "
                   "fabric)")
        for c in self.cells:
            out.append(f"  {c.fabric} {c.weighting}: {c.verdict}")
        for (i, j), d in zip(_PAIRS, self.pairs):
            if d.verdict != "not resolved":
                a, bb = self.cells[i], self.cells[j]
                first, second = (a, bb) if d.verdict == "a closer" else (bb, a)
                out.append(f"  {' '.join(_names(first))} is closer than "
                           f"{' '.join(_names(second))} (KS difference {abs(d.diff):.4f} +- "
                           f"{d.err:.4f}, p = {d.pvalue:.3g})")
        for c in self.closure:
            out.append(f"  closure test (packings matched): {c.message}")
        unresolved = sum(d.verdict == "not resolved" for d in self.pairs)
        if unresolved:
            out.append(f"  {unresolved} of the {len(self.pairs)} pairs of cells are not "
                       f"resolved by the paired test at p < {LEVEL:g}")
        return out


#: the pairs of cells (indices into ``cells``) the table tests
_PAIRS = tuple((i, j) for i in range(4) for j in range(i + 1, 4))


def _names(cell) -> tuple:
    return cell.fabric, cell.weighting


def gap_law(angles) -> dict:
    """The law of the gaps between consecutive contact angles of (n, 4) ccw angle sets with a
    stable cone: ``variance`` ⟨(Δ − π/2)²⟩ (rad²), ``below_pi_3`` the share of gaps below π/3,
    ``min`` the smallest gap (rad), ``n`` the gaps counted."""
    gaps = cyclic_gaps(np.asarray(angles, dtype=float))
    gaps = gaps[gaps.max(axis=1) < math.pi].ravel()
    if gaps.size == 0:
        return dict(variance=math.nan, below_pi_3=math.nan, min=math.nan, n=0)
    return dict(variance=float(np.mean((gaps - 0.5 * math.pi) ** 2)),
                below_pi_3=float(np.mean(gaps < math.pi / 3)), min=float(gaps.min()),
                n=int(gaps.size))


def _fabric_moments(angles):
    """FABRIC_MOMENTS of (n, 4) ccw angle sets with a stable cone (every gap < pi)."""
    th = np.asarray(angles, dtype=float)
    gaps = cyclic_gaps(th)
    ok = gaps.max(axis=1) < math.pi
    th, gaps = th[ok], gaps[ok]
    return np.array([np.mean(np.cos(4 * th)), np.mean(np.cos(2 * th)), np.mean(np.sin(2 * th)),
                     np.mean((gaps - 0.5 * math.pi) ** 2)])


def theory_table(packings, *, samples=4_000_000, seed=0, max_iter=40, bulk=4.0, tail=TAIL,
                 strips=None, fne_samples=0, closure=True, executor=None, progress=False,
                 **solve_kw) -> TheoryTable:
    """Solve the recursion four ways and compare each with the packings' Z = 4 forces.

    Parameters
    ----------
    packings : iterable of Packing (or files / folders), ContactNetwork or ForceSolution
        The ensemble; its Z = 4 grains give both the forces compared and the "packings" fabric
        (their ccw angle sets, resampled with a random cyclic relabelling).  Use near-isostatic
        packings (p <= 1e-6 in units of the contact stiffness) for the paper's comparison.
    samples, seed, max_iter, executor, progress, **solve_kw
        passed to :func:`entropy.solve_recursion` (the four solves use seeds seed .. seed + 3).
    bulk : float
        with walls, only grains more than ``bulk`` small diameters from every wall (paper: 4).
    tail : float
        tail threshold in units of <f>.
    strips : int or None
        independent units for the floors: each packing cut into this many strips along x
        (:func:`entropy.compare.z4_groups`; default 1 for >= 4 packings, else 8 units in all).
    fne_samples : int
        With > 0, also the force network ensemble on each packing's own network, this many
        force networks per packing (:func:`entropy.baselines.fne_comparison`), as a second
        baseline; default 0 (none).
    closure : bool
        Put the (packings, matched) cell through the closure's first-order test, with both
        P's in Υ (:func:`entropy.closure.closure_test_groups`; default True).

    Returns
    -------
    TheoryTable
    """
    import time

    t0 = time.perf_counter()
    for key in ("fabric", "fabric_weight"):
        if key in solve_kw:
            raise InputError(f"theory_table sets {key} itself (all four combinations)")
    tail = real("tail", tail, positive=True)
    seed = integer("seed", seed, minimum=0)
    fne_samples = integer("fne_samples", fne_samples, minimum=0)
    if fne_samples:
        from packing import iter_items

        packings = list(iter_items(packings))  # read twice: the theory's forces, the FNE
    fs, angs, n_grains = z4_groups(packings, bulk=bulk, strips=strips)
    if not any(a.size for a in angs):
        raise InputError("the packings have no Z = 4 grains to take a fabric from")
    rows = np.concatenate([a for a in angs if a.size])
    solved = []
    for k, (fab, wt) in enumerate([(f, w) for f in FABRICS for w in WEIGHTINGS]):
        res = solve_recursion("isotropic" if fab == "isotropic" else rows, samples=samples,
                              seed=seed + k, max_iter=max_iter, fabric_weight=wt,
                              executor=executor, progress=progress, **solve_kw)
        cmp = compare_forces(res.edges, res.p, fs, p_theory_err=res.p_err,
                             p_overflow=res.p_overflow, f=res.f, tail=tail, n_grains=n_grains)
        solved.append((fab, wt, res, cmp))
    c0 = solved[0][3]
    base = gamma_comparison(c0.edges, fs, tail=tail, n_grains=n_grains)
    fne = None
    if fne_samples:
        fne = fne_comparison(packings, c0.edges, fs, samples=fne_samples, bulk=bulk, tail=tail,
                             seed=seed, n_grains=n_grains)
    cells = tuple(_cell(fab, wt, res, cmp, base, None if fne is None else fne.comparison)
                  for fab, wt, res, cmp in solved)
    tests = ()
    if closure:
        own = cells[3].result  # (packings, matched): the theory on the packings' own fabric
        tests = tuple(closure_test_groups(fs, angs, own, p=src, level=LEVEL)
                      for src in ("fixed_point", "packings"))
    pairs = tuple(paired_difference(cells[i].comparison, cells[j].comparison, level=LEVEL)
                  for i, j in _PAIRS) if c0.n_packings >= 2 else ()
    return TheoryTable(cells=cells, baseline=base, gamma_shape=gamma_shape(np.concatenate(fs)),
                       pairs=pairs, tail=_tail_or_none(tail_fit, [g for g in fs if g.size]),
                       fne=fne, closure=tests,
                       gap_law=gap_law(rows), ks_floor=c0.ks_floor, l1_floor=0.5 * c0.l1_half,
                       tail_floor=c0.tail_floor, packing_fabric_moments=_fabric_moments(rows),
                       n_packings=c0.n_packings, n_grains=n_grains, n_forces=c0.n_forces,
                       samples=int(samples), seconds=time.perf_counter() - t0)


def _tail_or_none(fit, *args):
    """A tail fit, or None where the data or the density hold too little beyond ⟨f⟩."""
    try:
        return fit(*args)
    except InputError:
        return None


def _cell(fab, wt, res, cmp, base, fne) -> TableCell:
    """A cell with its paired tests against the baselines and the tail of its solution."""
    d = e = None
    fits = False
    if cmp.n_packings >= 2:
        d = paired_difference(cmp, base, level=LEVEL)
        fits = d.verdict == "a closer" and -d.diff > cmp.ks_floor
        if fne is not None:
            e = paired_difference(cmp, fne, level=LEVEL)
            fits = fits and e.verdict == "a closer" and -e.diff > cmp.ks_floor
    return TableCell(fab, wt, res, cmp, vs_baseline=d, vs_fne=e, fits=fits,
                     tail=_tail_or_none(tail_fit_density, res.edges, res.p))
