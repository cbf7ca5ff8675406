"""The theory under a stress: the packings' mean loads, a theory's loads tested against them,
and the tensor β fitted to them (docs/physics.md §11, "The theory under an anisotropic stress").

The Boltzmann factor e^{−β·w} of Eq. (9.1) is what carries a stress into the theory: the mean
Cartesian loads (⟨w_x⟩, ⟨w_y⟩) of ρ(g), in units of ⟨f⟩, are functions of β (and of the
fabric).  The packings' Z = 4 grains have their own mean loads,

    ⟨w_a⟩ / ⟨f⟩ = (Σ_grains w_a / n_grains) / (Σ_forces f / n_forces),

a ratio estimator over the independent units (packings, or strips of one packing), with a
delete-one-unit jackknife covariance.  :func:`load_test` asks whether a recursion's mean loads
agree with them (a χ² on two degrees of freedom with both errors).  :func:`fit_beta` finds the
deviatoric part of β whose fixed point carries the packings' load ratio ⟨w_y⟩/⟨w_x⟩, so that
nothing is left free: G from the fabric, β from the stress.  The isotropic part is held at 0:
the mean loads in units of ⟨f⟩ hardly respond to it, and it is what the theory of isotropic
packings uses.  The sum ⟨w_x⟩ + ⟨w_y⟩ is then a prediction; the ratio passes the load test on
the loads it was fitted to by construction, and means something on loads it was not fitted to
(:meth:`MeanLoads.halves`: fit on one half of the units, test on the other).
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import stats as _sps

from entropy import _validate as V
from entropy.closure import _level
from entropy.compare import TAIL, compare_forces, z4_groups
from entropy.recursion import RecursionResult, solve_recursion
from packing.validation import frozen
from stats.resampling import jackknife_cov

LEVEL = 0.01          # default level of the load test's verdict
MAX_STEP = 1.0        # largest change of beta_dev in one fit step (units of 1/<f>)
KEEP = 1_000_000      # weighted samples kept by the comparison's solves (for compare_loads)
FD_STEP = 0.1         # beta_dev step of the load ratio's forward difference (units of 1/<f>)


@dataclass(frozen=True, eq=False)
class MeanLoads:
    """The mean Cartesian loads of the Z = 4 grains of packings, in units of ⟨f⟩.

    Attributes
    ----------
    loads : (2,) ndarray
        (⟨w_x⟩, ⟨w_y⟩) / ⟨f⟩, w_a = ½ Σ_i f_i |n_i,a| (docs/physics.md (6.2)).
    cov : (2, 2) ndarray
        Their delete-one-unit jackknife covariance (nan with fewer than 2 units).
    ratio, ratio_err : float
        ⟨w_y⟩ / ⟨w_x⟩ and its jackknife error.
    unit_sums : (n_units, 4) ndarray
        Per unit: Σ w_x, Σ w_y over its grains (force units), Σ f over their contacts, and
        the number of grains.
    """

    loads: np.ndarray
    cov: np.ndarray
    ratio: float
    ratio_err: float
    unit_sums: np.ndarray = field(repr=False)

    @property
    def loads_err(self) -> np.ndarray:
        """(2,) standard errors of ``loads``."""
        return np.sqrt(np.diag(self.cov))

    @property
    def n_units(self) -> int:
        """Independent units (packings or strips)."""
        return int(self.unit_sums.shape[0])

    @property
    def n_grains(self) -> int:
        """Z = 4 grains over all units."""
        return int(self.unit_sums[:, 3].sum())

    @classmethod
    def from_unit_sums(cls, unit_sums) -> MeanLoads:
        """The mean loads of units given by their sums.

        Parameters
        ----------
        unit_sums : (n_units, 4) array_like
            Per unit: Σ w_x and Σ w_y over its Z = 4 grains, Σ f over their contacts (each
            grain's four forces), and the number of grains (force units; >= 0, finite).

        Raises
        ------
        InputError
            If the array is not (n, 4), finite and >= 0, or holds no grain with a force.
        """
        sums = V.array("unit_sums", unit_sums, shape=(None, 4), nonnegative=True)
        if sums.shape[0] < 1:
            raise V.InputError("unit_sums must hold at least one unit, got 0 rows")
        return _from_sums(sums)

    def subset(self, units) -> MeanLoads:
        """The mean loads of the units with these indices (an integer array or a slice)."""
        sums = np.asarray(self.unit_sums)[units]
        if sums.ndim != 2 or sums.shape[0] < 1:
            raise V.InputError(f"units must select at least one unit of {self.n_units}, got "
                               f"{units!r}")
        return _from_sums(sums)

    def halves(self) -> tuple:
        """(even units, odd units): two disjoint halves, one to fit to, one to test on."""
        if self.n_units < 4:
            raise V.InputError(f"halves need at least 4 units (2 per half), got {self.n_units}")
        return self.subset(slice(0, None, 2)), self.subset(slice(1, None, 2))

    def summary(self) -> dict:
        """Plain dict for JSON output."""
        return {"loads": [float(x) for x in self.loads],
                "loads_err": [float(x) for x in self.loads_err],
                "ratio": self.ratio, "ratio_err": self.ratio_err,
                "n_units": self.n_units, "n_grains": self.n_grains}


def _estimate(s):
    """(⟨w_x⟩/⟨f⟩, ⟨w_y⟩/⟨f⟩, ratio) of summed unit rows s = (Σw_x, Σw_y, Σf, n_grains)."""
    unit_f = s[2] / (4.0 * s[3])
    wx, wy = s[0] / s[3] / unit_f, s[1] / s[3] / unit_f
    return np.array([wx, wy, wy / wx])


def _from_sums(sums) -> MeanLoads:
    sums = np.array(sums, dtype=float)
    total = sums.sum(axis=0)
    if not total[3] > 0 or not total[2] > 0:
        raise V.InputError("the packings hold no Z = 4 grain with a positive force")
    est = _estimate(total)
    k = sums.shape[0]
    if k >= 2:
        reps = np.array([_estimate(total - sums[i]) for i in range(k)]).T
        cov3 = jackknife_cov(reps)
    else:
        cov3 = np.full((3, 3), np.nan)
    return MeanLoads(loads=frozen(est[:2]), cov=frozen(cov3[:2, :2]), ratio=float(est[2]),
                     ratio_err=float(math.sqrt(cov3[2, 2])), unit_sums=frozen(sums))


def _unit_rows(fs, angs) -> list:
    """Per unit of :func:`entropy.compare.z4_groups`: Σ w_x, Σ w_y, Σ f and the grain count."""
    rows = []
    for f, th in zip(fs, angs):
        f4 = np.asarray(f, dtype=float).reshape(-1, 4)
        rows.append((0.5 * float(np.sum(f4 * np.abs(np.cos(th)))),
                     0.5 * float(np.sum(f4 * np.abs(np.sin(th)))),
                     float(f4.sum()), float(f4.shape[0])))
    return rows


def mean_loads(packings, *, bulk=4.0, strips=None) -> MeanLoads:
    """The mean Cartesian loads of the packings' Z = 4 grains, with their jackknife covariance.

    Parameters
    ----------
    packings : iterable of Packing (or files / folders), ContactNetwork or ForceSolution
        Forces are solved from geometry (:func:`forces.solve_forces`).
    bulk : float
        With walls, only grains more than ``bulk`` small diameters from every wall (default 4).
    strips : int or None
        Units of the jackknife: as in :func:`entropy.compare.z4_groups` (default: one unit per
        packing for 4 or more packings, else strips that make 8 units).

    Returns
    -------
    MeanLoads

    Raises
    ------
    InputError
        If the packings hold no Z = 4 grain.
    """
    fs, angs, _ = z4_groups(packings, bulk=bulk, strips=strips)
    rows = _unit_rows(fs, angs)
    return MeanLoads.from_unit_sums(rows)


@dataclass(frozen=True, eq=False)
class LoadTest:
    """A theory's mean loads against the packings' (see :func:`load_test`).

    Attributes
    ----------
    beta : (float, float)
        The theory's β.
    theory, theory_err : (2,) ndarray
        Its (⟨w_x⟩, ⟨w_y⟩) in units of ⟨f⟩ and their Monte Carlo errors.
    target : MeanLoads
        The packings' mean loads.
    difference : (2,) ndarray
        theory − target.
    chi2, p_value : float
        dᵀ (C + diag(σ_theory²))⁻¹ d on 2 degrees of freedom, and its p-value.
    level : float
        Level of the verdict.
    """

    beta: tuple
    theory: np.ndarray
    theory_err: np.ndarray
    target: MeanLoads
    difference: np.ndarray
    chi2: float
    p_value: float
    level: float

    @property
    def rejected(self) -> bool:
        """Whether the theory's loads differ from the packings' at ``level``."""
        return self.p_value < self.level

    @property
    def message(self) -> str:
        """The verdict in words."""
        d = self.difference
        err = self.target.loads_err
        head = "rejects" if self.rejected else "consistent"
        return (f"{head} at the {self.level:g} level (chi2 = {self.chi2:.3g} on 2 dof, "
                f"p = {self.p_value:.2g}): <w_x> {d[0]:+.4f} ({d[0] / err[0]:+.1f} sigma), "
                f"<w_y> {d[1]:+.4f} ({d[1] / err[1]:+.1f} sigma) against the packings")

    def summary(self) -> dict:
        """Plain dict for JSON output."""
        return {"beta": list(self.beta), "theory": [float(x) for x in self.theory],
                "theory_err": [float(x) for x in self.theory_err],
                "target": self.target.summary(),
                "difference": [float(x) for x in self.difference], "chi2": self.chi2,
                "p_value": self.p_value, "level": self.level, "rejected": self.rejected,
                "message": self.message}


def _target(target) -> MeanLoads:
    if not isinstance(target, MeanLoads):
        raise V.InputError(f"target must be an entropy.MeanLoads (entropy.mean_loads), got "
                           f"{type(target).__name__}")
    if not np.all(np.isfinite(target.cov)):
        raise V.InputError(f"target needs a finite covariance: at least 2 units, got "
                           f"{target.n_units}")
    return target


def _result(result) -> RecursionResult:
    if not isinstance(result, RecursionResult):
        raise V.InputError(f"result must be an entropy.RecursionResult, got "
                           f"{type(result).__name__}")
    if not np.all(np.isfinite(result.loads)):
        raise V.InputError("result has no mean loads (a file older than version 4, or a "
                           "solve without weight): solve it again")
    return result


def load_test(result, target, *, level=LEVEL) -> LoadTest:
    """Whether a recursion's mean loads agree with the packings'.

    The statistic is χ² = dᵀ (C + C_MC)⁻¹ d, d = (⟨w_x⟩, ⟨w_y⟩)_theory − (⟨w_x⟩, ⟨w_y⟩)_packings
    (units of ⟨f⟩), C the packings' jackknife covariance and C_MC the theory's Monte Carlo
    covariance (``result.loads_cov``), referred to χ² with 2 degrees of freedom.

    Parameters
    ----------
    result : RecursionResult
        The theory (its ``loads`` and ``loads_err``).
    target : MeanLoads
        The packings' mean loads (:func:`mean_loads`), at least 2 units.
    level : float
        Level of the verdict, in (0, 1) (default 0.01).

    Returns
    -------
    LoadTest

    Raises
    ------
    InputError
        If an argument is not of its type, the target has fewer than 2 units or the result
        no loads.
    """
    result, target = _result(result), _target(target)
    level = _level(level)
    d = np.asarray(result.loads, dtype=float) - target.loads
    cov = target.cov + np.asarray(result.loads_cov, dtype=float)
    chi2 = float(d @ np.linalg.solve(cov, d))
    return LoadTest(beta=tuple(float(b) for b in result.beta), theory=frozen(result.loads),
                    theory_err=frozen(result.loads_err), target=target,
                    difference=frozen(d), chi2=chi2, p_value=float(_sps.chi2.sf(chi2, 2)),
                    level=level)


class BetaFitStatus(enum.Enum):
    """How :func:`fit_beta` ended (``BetaFit.status``; ``BetaFit.message`` says it in words)."""

    #: the solution's load ratio is within the tolerance of the target's
    CONVERGED = "converged"
    #: ``max_iter`` solves ran first
    MAX_ITER = "max_iter"
    #: a recursion solve did not converge (the fit stops with it)
    RECURSION_FAILED = "recursion_failed"


def _ratio(result) -> tuple:
    """(⟨w_y⟩/⟨w_x⟩, its Monte Carlo error) of a recursion result (delta method)."""
    x, y = (float(v) for v in result.loads)
    c = np.asarray(result.loads_cov, dtype=float)
    r = y / x
    grad = np.array([-r / x, 1.0 / x])
    return r, float(math.sqrt(max(grad @ c @ grad, 0.0)))


@dataclass(frozen=True, eq=False)
class BetaFit:
    """The deviatoric β whose fixed point carries the target's load ratio (:func:`fit_beta`).

    Attributes
    ----------
    beta : (float, float)
        The fitted (β_x, β_y) = (β_iso + β_dev, β_iso − β_dev), units of 1/⟨f⟩.
    beta_dev, beta_dev_err : float
        The fitted deviatoric part and its standard error, (σ_R,target² + σ_R,MC²)^½ / |dR/dβ_dev|
        (R = ⟨w_y⟩/⟨w_x⟩).
    beta_iso : float
        The isotropic part, held fixed.
    status : BetaFitStatus
    iterations : int
        Recursion solves made on the way to ``beta`` (the slope's solves not counted).
    result : RecursionResult
        The solution at ``beta``.
    target : MeanLoads
    tol : float
        The accepted |R_theory − R_target|.
    slope : float
        dR/dβ_dev, by a forward difference of :data:`FD_STEP` (measured again at the fitted
        β when the fit moved further than that).
    history : (iterations, 3) ndarray
        β_dev, R and its Monte Carlo error of each solve.
    seconds : float
    """

    beta: tuple
    beta_dev: float
    beta_dev_err: float
    beta_iso: float
    status: BetaFitStatus
    iterations: int
    result: RecursionResult
    target: MeanLoads
    tol: float
    slope: float
    history: np.ndarray
    seconds: float = 0.0

    @property
    def converged(self) -> bool:
        """Whether the fit met its tolerance (``status is CONVERGED``)."""
        return self.status is BetaFitStatus.CONVERGED

    @property
    def message(self) -> str:
        """The status in words."""
        r, _ = _ratio(self.result)
        where = (f"<w_y>/<w_x> = {r:.4f} against the target's {self.target.ratio:.4f} "
                 f"(tolerance {self.tol:.2g})")
        if self.status is BetaFitStatus.CONVERGED:
            return (f"converged in {self.iterations} solves: beta_dev = {self.beta_dev:+.4f} +- "
                    f"{self.beta_dev_err:.4f}, {where}")
        if self.status is BetaFitStatus.MAX_ITER:
            return f"max_iter: {self.iterations} solves without meeting the tolerance; {where}"
        return (f"the recursion at beta = ({self.beta[0]:.4g}, {self.beta[1]:.4g}) did not "
                f"converge: {self.result.message}")

    def summary(self) -> dict:
        """Plain dict for JSON output."""
        r, r_err = _ratio(self.result)
        return {"beta": list(self.beta), "beta_dev": self.beta_dev,
                "beta_dev_err": self.beta_dev_err, "beta_iso": self.beta_iso,
                "status": self.status.value, "converged": self.converged,
                "message": self.message, "iterations": self.iterations,
                "ratio": r, "ratio_err": r_err, "slope": self.slope,
                "loads": [float(x) for x in self.result.loads],
                "loads_err": [float(x) for x in self.result.loads_err],
                "target": self.target.summary(), "seconds": self.seconds}


def _slope(fabric, b, beta_iso, res, kw) -> float:
    """dR/dβ_dev by a forward difference of FD_STEP, solved from ``res``'s P with its seed."""
    other = solve_recursion(fabric, beta=(beta_iso + b + FD_STEP, beta_iso - b - FD_STEP),
                            init=res.p, **kw)
    return (_ratio(other)[0] - _ratio(res)[0]) / FD_STEP


def fit_beta(fabric, target, *, beta_iso=0.0, tol=None, max_iter=8, samples=4_000_000, seed=0,
             fabric_weight=None, theta_min=math.pi / 3, recursion_max_iter=40, executor=None,
             keep=100_000) -> BetaFit:
    """The deviatoric β whose recursion fixed point has the target's load ratio ⟨w_y⟩/⟨w_x⟩.

    β = (β_iso + β_dev, β_iso − β_dev): β_dev > 0 weighs the loads along x down and so carries
    a larger stress along y.  Only β_dev is fitted, to the ratio R = ⟨w_y⟩/⟨w_x⟩.  The isotropic
    part is held (default 0, the theory of an isotropic packing): the mean loads in units of
    ⟨f⟩ hardly respond to it (for the isotropic fabric near β = (0.3, −0.2), ∂⟨w⟩/∂β along
    (1, 1) is ~0.03 against ~0.2 along (1, −1)), so two loads cannot fix two components; the
    sum ⟨w_x⟩ + ⟨w_y⟩ is left as a prediction of the theory, which :func:`load_test` checks.

    Each iteration solves the recursion (:func:`solve_recursion`, from the previous solution's
    P and with the same seed) and takes a Newton step β_dev ← β_dev + (R_target − R)/s with the
    slope s = dR/dβ_dev measured once by a forward difference (:data:`FD_STEP`) at the start;
    a step is capped at :data:`MAX_STEP`.

    Parameters
    ----------
    fabric : "isotropic", (n, 4) array_like, or an object with ``.angles``
        The fabric, as in :func:`solve_recursion` (the packings' own Z = 4 angle sets to leave
        nothing free).
    target : MeanLoads
        The loads to carry (:func:`mean_loads`).
    beta_iso : float
        The isotropic part of β, held fixed (units of 1/⟨f⟩).
    tol : float or None
        Accepted |R_theory − R_target|; None: a quarter of the target's standard error of R.
        Never below twice the solution's Monte Carlo error of R.
    max_iter : int
        Most recursion solves on the way (>= 1).
    samples, seed, fabric_weight, theta_min, executor, keep : see :func:`solve_recursion`.
    recursion_max_iter : int
        ``max_iter`` of each recursion solve.

    Returns
    -------
    BetaFit

    Raises
    ------
    InputError
        If the target is not a MeanLoads with a finite covariance, or an option is out of range.
    """
    t0 = time.perf_counter()
    target = _target(target)
    beta_iso = V.real("beta_iso", beta_iso)
    max_iter = V.integer("max_iter", max_iter, minimum=1, maximum=100)
    keep = V.integer("keep", keep, minimum=0)
    tol = 0.25 * target.ratio_err if tol is None else V.real("tol", tol, positive=True)
    kw = dict(samples=samples, seed=seed, fabric_weight=fabric_weight, theta_min=theta_min,
              max_iter=recursion_max_iter, executor=executor, keep=keep)
    b = 0.0
    res = solve_recursion(fabric, beta=(beta_iso, beta_iso), **kw)
    slope = _slope(fabric, b, beta_iso, res, kw) if res.converged else math.nan
    history = []
    status = BetaFitStatus.MAX_ITER
    while True:
        r, r_err = _ratio(res)
        history.append((b, r, r_err))
        if not res.converged:
            status = BetaFitStatus.RECURSION_FAILED
            break
        if abs(target.ratio - r) <= max(tol, 2.0 * r_err):
            status = BetaFitStatus.CONVERGED
            break
        if len(history) >= max_iter:
            break
        b += float(np.clip((target.ratio - r) / slope, -MAX_STEP, MAX_STEP))
        res = solve_recursion(fabric, beta=(beta_iso + b, beta_iso - b), init=res.p, **kw)
    if status is BetaFitStatus.CONVERGED and abs(b) > FD_STEP:
        slope = _slope(fabric, b, beta_iso, res, kw)     # the error needs the slope at b
    err = math.hypot(target.ratio_err, history[-1][2]) / abs(slope) if slope else math.nan
    return BetaFit(beta=(beta_iso + b, beta_iso - b), beta_dev=b, beta_dev_err=err,
                   beta_iso=beta_iso, status=status, iterations=len(history), result=res,
                   target=target, tol=float(tol), slope=float(slope),
                   history=frozen(np.array(history)), seconds=time.perf_counter() - t0)


@dataclass(frozen=True, eq=False)
class BetaComparison:
    """The theory with β fitted to the stress against β = 0, on loads neither was fitted to
    (:func:`beta_comparison`).

    Attributes
    ----------
    loads : MeanLoads
        All the packings' mean loads.
    fit_half, test_half : MeanLoads
        The even-numbered units (the fit's target) and the odd-numbered ones (the tests').
    fit : BetaFit
        β_dev fitted to ``fit_half``'s load ratio.
    zero : RecursionResult
        The same theory at β = 0.
    test_fitted, test_zero : LoadTest
        Both theories' loads against ``test_half``.
    """

    loads: MeanLoads
    fit_half: MeanLoads
    test_half: MeanLoads
    fit: BetaFit
    zero: RecursionResult
    test_fitted: LoadTest
    test_zero: LoadTest

    @property
    def separated(self) -> bool:
        """Whether the held-out loads reject β = 0 and not the fitted β."""
        return self.test_zero.rejected and not self.test_fitted.rejected

    def lines(self) -> list:
        """The comparison as text lines."""
        ld = self.loads
        out = [f"packings: {ld.n_units} units, {ld.n_grains} Z = 4 grains; <w_x>/<f> = "
               f"{ld.loads[0]:.4f} +- {ld.loads_err[0]:.4f}, <w_y>/<f> = {ld.loads[1]:.4f} +- "
               f"{ld.loads_err[1]:.4f}, <w_y>/<w_x> = {ld.ratio:.4f} +- {ld.ratio_err:.4f}",
               f"fit of beta_dev to the even units' ratio {self.fit_half.ratio:.4f}: "
               f"{self.fit.message}; beta = ({self.fit.beta[0]:+.4f}, {self.fit.beta[1]:+.4f})",
               f"held-out test on the odd units (ratio {self.test_half.ratio:.4f} +- "
               f"{self.test_half.ratio_err:.4f}):"]
        for label, res, t in (("beta = 0", self.zero, self.test_zero),
                              ("fitted beta", self.fit.result, self.test_fitted)):
            out.append(f"  {label:>11}: <w_x> {res.loads[0]:.4f}, <w_y> {res.loads[1]:.4f}, "
                       f"ratio {res.loads[1] / res.loads[0]:.4f}; {t.message}")
        verdict = ("separated: the held-out loads reject beta = 0 and not the fitted beta"
                   if self.separated else "not separated: " + (
                       "both theories are rejected" if self.test_zero.rejected else
                       "beta = 0 is not rejected (the stress is not resolved)"
                       if not self.test_fitted.rejected else
                       "the fitted beta is rejected and beta = 0 is not"))
        out.append(verdict)
        return out

    def summary(self) -> dict:
        """Plain dict for JSON output."""
        return {"loads": self.loads.summary(), "fit_half": self.fit_half.summary(),
                "test_half": self.test_half.summary(), "fit": self.fit.summary(),
                "zero": self.zero.summary(), "test_fitted": self.test_fitted.summary(),
                "test_zero": self.test_zero.summary(), "separated": self.separated}


def beta_comparison(packings, *, samples=4_000_000, seed=0, fabric_weight="matched",
                    max_iter=40, level=LEVEL, bulk=4.0, strips=None,
                    executor=None) -> BetaComparison:
    """Fit β_dev on half of the packings and test it, and β = 0, on the other half.

    The theory is the recursion with the packings' own Z = 4 fabric (all packings), at β = 0 and
    at β = (β_dev, −β_dev) fitted to the load ratio of the even-numbered units
    (:func:`fit_beta`); both are tested with :func:`load_test` on the odd-numbered units.

    Parameters
    ----------
    packings : iterable of Packing (or files / folders), ContactNetwork or ForceSolution
        At least 4 units (packings, or strips: see :func:`mean_loads`).
    samples, seed, fabric_weight : see :func:`solve_recursion` (default weighting "matched":
        the solution has the packings' fabric).
    max_iter : int
        ``max_iter`` of each recursion solve.
    level : float
        Level of the load tests.
    bulk, strips : see :func:`mean_loads`.
    executor : concurrent.futures.Executor or None
        Passed to every recursion solve.

    Returns
    -------
    BetaComparison

    Raises
    ------
    InputError
        If the packings give fewer than 4 units or no Z = 4 grain, or an option is out of range.
    """
    fs, angs, _ = z4_groups(packings, bulk=bulk, strips=strips)
    loads = MeanLoads.from_unit_sums(_unit_rows(fs, angs))
    fit_half, test_half = loads.halves()
    fabric = np.concatenate([a for a in angs if a.size])
    kw = dict(samples=samples, seed=seed, fabric_weight=fabric_weight, executor=executor,
              keep=KEEP)
    fit = fit_beta(fabric, fit_half, recursion_max_iter=max_iter, **kw)
    zero = solve_recursion(fabric, max_iter=max_iter, **kw)
    return BetaComparison(loads=loads, fit_half=fit_half, test_half=test_half, fit=fit, zero=zero,
                          test_fitted=load_test(fit.result, test_half, level=level),
                          test_zero=load_test(zero, test_half, level=level))


def compare_loads(result, packings, *, axis="x", bulk=4.0, strips=None, tail=TAIL):
    """The theory's distribution of the load w_a along one axis against the packings', each in
    units of its own mean ⟨w_a⟩: the shape of P(w_a) beyond the mean that :func:`fit_beta`
    fits.

    The theory's P(w_a) is the histogram of the result's kept weighted samples of ρ(g) on its
    bins, with a Monte Carlo error from their effective sample size, sqrt(m (1 − m) / ESS) / h
    per bin of mass m; the packings' loads are those of their Z = 4 grains, w_a = ½ Σ f |n_a|.
    The distances, floors and errors are those of :func:`entropy.compare_forces`.

    Parameters
    ----------
    result : RecursionResult
        With at least 1000 kept samples (``keep`` of :func:`solve_recursion`).
    packings : iterable of Packing (or files / folders), ContactNetwork or ForceSolution
    axis : {"x", "y"}
    bulk, strips : see :func:`mean_loads`.
    tail : float
        Tail threshold in units of ⟨w_a⟩.

    Returns
    -------
    entropy.PfComparison
        Its "forces" are the loads w_a / ⟨w_a⟩.

    Raises
    ------
    InputError
        If ``result`` is not a RecursionResult with kept samples, or ``axis`` is not x or y.
    """
    result = _result(result)
    k = ("x", "y").index(V.choice("axis", axis, ("x", "y")))
    w = np.asarray(result.weights, dtype=float)
    if w.size < 1000 or not w.sum() > 0:
        raise V.InputError(f"result must keep at least 1000 weighted samples (keep of "
                           f"solve_recursion), got {w.size}")
    w = w / w.sum()
    v = np.asarray(result.g, dtype=float)[:, k]
    v = v / float(w @ v)
    edges = np.asarray(result.edges, dtype=float)
    h = np.diff(edges)
    mass = np.histogram(v, bins=edges, weights=w)[0]
    ess = 1.0 / float(np.sum(w ** 2))
    err = np.sqrt(np.maximum(mass * (1.0 - mass), 0.0) / ess) / h
    fs, angs, n = z4_groups(packings, bulk=bulk, strips=strips)
    trig = np.cos if k == 0 else np.sin
    groups = [0.5 * np.sum(np.asarray(f, dtype=float).reshape(-1, 4) * np.abs(trig(th)), axis=1)
              for f, th in zip(fs, angs)]
    return compare_forces(edges, mass / h, groups, p_theory_err=err,
                          p_overflow=float(w[v >= edges[-1]].sum()), tail=tail, n_grains=n)
