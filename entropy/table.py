"""Theory against packings as a 2 x 2 table: fabric {isotropic, the packings' own Z = 4 angle
sets} x weighting {"sampled", "matched"} (docs/physics.md §9, §11).

"sampled" takes G of paper Eq. (conneqn) equal to the sampled fabric, so the solution's fabric is
G Z(theta); "matched" weights each angle set by 1 / Z(theta) (the paper's fabric partition
factor), so the solution's fabric is the sampled one.  Each of the four solutions is compared
with the packings' Z = 4 forces (:func:`entropy.compare.compare_forces`): KS, L1, the tail mass
beyond 2.5 <f>, each with the data's own noise floor from half-splits of the packings.  Nothing
is fitted: the theory has no free parameter once the fabric is chosen.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from entropy.compare import TAIL, PfComparison, compare_forces, z4_groups
from entropy.recursion.solver import RecursionResult, solve_recursion
from entropy.recursion.result import FABRIC_MOMENTS
from packing.validation import InputError, integer, real
from stats.angles import cyclic_gaps

FABRICS = ("isotropic", "packings")
WEIGHTINGS = ("sampled", "matched")


@dataclasses.dataclass(frozen=True)
class TableCell:
    """One cell of the table: a recursion solution and its comparison with the packings."""

    fabric: str              # "isotropic" or "packings"
    weighting: str           # "sampled" or "matched"
    result: RecursionResult
    comparison: PfComparison

    def summary(self) -> dict:
        r, c = self.result, self.comparison
        return dict(fabric=self.fabric, weighting=self.weighting, converged=r.converged,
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
        """Plain dict for JSON output (the four cells, the floors, the ensemble)."""
        return dict(cells=[c.summary() for c in self.cells], ks_floor=self.ks_floor,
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
                f"{'tail diff':>10} {'cos4':>8} {'conv':>5}")]
        for c in self.cells:
            k = c.comparison
            out.append(f"  {c.fabric:<10} {c.weighting:<9} {k.ks:7.4f} +- {k.ks_err:.4f} "
                       f"{k.l1:7.4f} +- {k.l1_err:.4f} {k.tail_theory:12.4f} "
                       f"{k.tail_diff:+10.4f} {c.result.fabric_solution[0]:+8.4f} "
                       f"{'yes' if c.result.converged else 'no':>5}")
        out.append(f"  (cos4 = <cos 4 theta> of the solution's fabric; the packings' "
                   f"{self.packing_fabric_moments[0]:+.4f})")
        return out


def _fabric_moments(angles):
    """FABRIC_MOMENTS of (n, 4) ccw angle sets with a stable cone (every gap < pi)."""
    th = np.asarray(angles, dtype=float)
    gaps = cyclic_gaps(th)
    ok = gaps.max(axis=1) < math.pi
    th, gaps = th[ok], gaps[ok]
    return np.array([np.mean(np.cos(4 * th)), np.mean(np.cos(2 * th)), np.mean(np.sin(2 * th)),
                     np.mean((gaps - 0.5 * math.pi) ** 2)])


def theory_table(packings, *, samples=4_000_000, seed=0, max_iter=40, bulk=4.0, tail=TAIL,
                 strips=None, executor=None, progress=False, **solve_kw) -> TheoryTable:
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
    fs, angs, n_grains = z4_groups(packings, bulk=bulk, strips=strips)
    if not any(a.size for a in angs):
        raise InputError("the packings have no Z = 4 grains to take a fabric from")
    rows = np.concatenate([a for a in angs if a.size])
    cells = []
    for k, (fab, wt) in enumerate([(f, w) for f in FABRICS for w in WEIGHTINGS]):
        res = solve_recursion("isotropic" if fab == "isotropic" else rows, samples=samples,
                              seed=seed + k, max_iter=max_iter, fabric_weight=wt,
                              executor=executor, progress=progress, **solve_kw)
        cmp = compare_forces(res.edges, res.p, fs, p_theory_err=res.p_err,
                             p_overflow=res.p_overflow, f=res.f, tail=tail, n_grains=n_grains)
        cells.append(TableCell(fab, wt, res, cmp))
    c0 = cells[0].comparison
    return TheoryTable(cells=tuple(cells), ks_floor=c0.ks_floor, l1_floor=0.5 * c0.l1_half,
                       tail_floor=c0.tail_floor, packing_fabric_moments=_fabric_moments(rows),
                       n_packings=c0.n_packings, n_grains=n_grains, n_forces=c0.n_forces,
                       samples=int(samples), seconds=time.perf_counter() - t0)
