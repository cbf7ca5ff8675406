"""Results of the recursion solver: :class:`RecursionStep` and :class:`RecursionResult`.

Frozen dataclasses (see :mod:`entropy.recursion.solver` for how they are computed); a result is
saved as a versioned .npz and read back with its format checked.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass

import numpy as np

from entropy import _validate as V

FABRIC_MOMENTS = ("cos4", "cos2", "sin2", "gap_var")


def _p_at(f, p, x):
    """P at x (units of <f>) by linear interpolation of bin centres (linear extrapolation from
    the first two bins below the first centre)."""
    x = np.asarray(x, dtype=float)
    out = np.interp(x, f, p)
    lo = x < f[0]
    if np.any(lo):
        slope = (p[1] - p[0]) / (f[1] - f[0])
        out = np.where(lo, p[0] + slope * (x - f[0]), out)
    return out


@dataclass(frozen=True, eq=False)
class RecursionStep:
    """One Monte Carlo step of the recursion (see :func:`recursion_step`).

    Attributes
    ----------
    edges : (nb + 1,) bin edges, in the units of the input P (not rescaled).
    p, p_err : (nb,) the next P(f) (Eq. (colleq)) as a density and its Monte Carlo error.
    p_overflow : mass of P beyond the last edge.
    mean, mean_err : <f> of the next P and its error (input units).
    f2_ratio : <f^2> / <f>^2 of the next P.
    ess : effective sample size (sum w)^2 / sum w^2 over the samples.
    h, h_err : H of Eq. (Hdef) if the input P were the fixed point (nan where G is unknown).
    g, forces, weights : (m, 6), (m, 4), (m,) weighted samples of rho(g) (Eq. (conneqn)):
        g = (w_x, w_y, theta_1..theta_4), their forces, and unnormalised weights.
    n_samples : samples drawn; nocone_fraction : fraction of angle sets with no stable cone;
    singular_fraction : fraction of angle sets near a singular family (|det dw/d(a,b)| < 1e-3,
        about 1 % of isotropic sets; the largest |det| is 1/4);
    zero_fraction : fraction of samples of weight 0; bad_samples : non-finite weights (0 unless
    something is wrong).
    coarse_edges : (nc + 1,) edges of the coarse bins (the last one open: it holds the overflow);
    coarse_mass, coarse_err : (nc,) the next P's mass in each coarse bin and its Monte Carlo
        error (batch means over angle sets, so the correlation of a set's loads is included).
    fabric_solution, fabric_solution_err, fabric_sampled, fabric_sampled_err : (4,)
        fabric moments (see :data:`FABRIC_MOMENTS` and :class:`RecursionResult`) of the
        solution and of the sampled fabric, with their errors.
    loads : (2,) the mean Cartesian loads (<w_x>, <w_y>) / <f> of rho(g), w_a =
        (1/2) sum_i f_i |n_i,a| (docs/physics.md (6.2)), in units of the step's own mean force
        (ratio estimators); loads_cov : (2, 2) their batch-mean covariance (``loads_err``: the
        square roots of its diagonal).
    """

    edges: np.ndarray
    p: np.ndarray
    p_err: np.ndarray
    p_overflow: float
    mean: float
    mean_err: float
    f2_ratio: float
    ess: float
    h: float
    h_err: float
    g: np.ndarray
    forces: np.ndarray
    weights: np.ndarray
    n_samples: int
    nocone_fraction: float
    singular_fraction: float
    zero_fraction: float
    bad_samples: int
    coarse_edges: np.ndarray
    coarse_mass: np.ndarray
    coarse_err: np.ndarray
    fabric_solution: np.ndarray
    fabric_solution_err: np.ndarray
    fabric_sampled: np.ndarray
    fabric_sampled_err: np.ndarray
    loads: np.ndarray
    loads_cov: np.ndarray

    @property
    def loads_err(self) -> np.ndarray:
        """(2,) standard errors of ``loads``."""
        return np.sqrt(np.diag(self.loads_cov))


class RecursionStatus(enum.Enum):
    """How :func:`entropy.solve_recursion` ended (``RecursionResult.status``;
    ``RecursionResult.message`` says it in words).  Result files store its value as text.

    Only ``CONVERGED`` is a converged result (``RecursionResult.converged``).
    """

    #: the distance reached max(tol, 1.5 floor) with chi^2 and the drift statistic below
    #: their quantiles, on ``PATIENCE`` consecutive iterations at the full sample size
    CONVERGED = "converged"
    #: ``max_iter`` iterations ran first (a warning says so if the iterate was still drifting)
    MAX_ITER = "max_iter"
    #: every sample of an iteration had weight 0 (stopped with the previous iterate)
    ESS_ZERO = "ess_zero"


RESULT_FORMAT = "hgrain-recursion"
RESULT_VERSION = 4   # 2: fabric moments added (a version-1 file reads them as nan); 3: drift
#                      (older files read it as nan); 4: the mean loads (older: nan)


@dataclass(frozen=True, eq=False)
class RecursionResult:
    """Fixed point of the recursion, Eqs. (conneqn) and (colleq), with its diagnostics.

    P(f) is in units of <f> (the mean of every iterate is fixed to 1).

    Attributes
    ----------
    edges : (nb + 1,) bin edges; f : (nb,) bin centres.
    p, p_err : (nb,) P(f) of the last iterate (a density) and its one-step Monte Carlo error.
    p_overflow : mass beyond the last edge.
    mean, mean_err : <f> produced by the last step from an input with <f> = 1 (1 at a fixed point
        of the unscaled map; the drift the scale fixing removes).
    f2_ratio : <f^2>/<f>^2 of the solution.
    status : :class:`RecursionStatus`, how the iteration ended; ``converged`` says whether it
        is ``CONVERGED`` (the distance reached max(tol, 1.5 floor) with chi^2 and the drift
        below their quantiles on ``PATIENCE`` consecutive iterations at the full sample size),
        ``message`` says it in words.
    iterations : steps taken.
    distance : (iterations,) L1 distance int |P_{n+1} - P_n| df between successive iterates.
    floor : (iterations,) expected L1 distance from Monte Carlo noise alone,
        sqrt(2/pi) sum_k sqrt(err_{n,k}^2 + err_{n+1,k}^2) h.
    ess : (iterations,) effective sample size; samples : (iterations,) samples per iteration;
    mean_history : (iterations,) the step means; f2_history : (iterations,) <f^2>/<f>^2;
    chi2 : (iterations,) chi^2 per coarse bin of the residual (about 1 at the fixed point).
    drift : (iterations,) drift statistic per coarse bin (Eq. (9.10) of docs/physics.md §9):
        the change of the iterate's coarse masses over the last ``DRIFT_WINDOW`` (4) plain
        full-size steps, in units of sqrt(4) one-step errors; at most about 1 at the fixed point
        whatever the contraction of the iteration, larger while a slow mode still drifts; nan
        where no such chain of steps precedes (warm-up, Anderson steps).
    accelerated : (iterations,) whether the next input was an Anderson combination.
    ess_collapsed : some iteration had ess < ESS_MIN (see warnings).
    h, h_err : H of Eq. (Hdef) at the solution (labelled-first-contact convention; nats; nan
        where the fabric density G is not known in closed form, see ``warnings``).
    g, forces, weights : weighted samples of rho(g) from the last step (see RecursionStep).
    fabric, n_grains, few_grains, theta_min, beta, fabric_weight, init, seed, loads_per_set.
    nocone_fraction : fraction of angle sets with no stable cone (Psi = 0) in the last step.
    singular_fraction : fraction of angle sets near a singular family (e.g. theta = (alpha,
        pi - alpha, pi + alpha, -alpha)), counted where |det dw/d(a,b)| < 1e-3 (the unit-sum
        rays give |det| <= 1/4; about 1 % of isotropic sets fall below 1e-3): with "sampled" their
        weight is small (the flat measure in w gives the family measure zero); "matched" divides
        by Z(theta), in which |det| cancels, so they take part with their full sampled weight.
    fabric_solution, fabric_solution_err : (4,) the solution's fabric: moments of its angle
        sets, each set weighted by its share of rho (names in :data:`FABRIC_MOMENTS`:
        <cos 4 theta>, <cos 2 theta>, <sin 2 theta> over the four contacts, and the gap spread
        <(Delta - pi/2)^2> in rad^2), with batch-mean errors.
    fabric_sampled, fabric_sampled_err : (4,) the same moments of the sampled fabric (each set
        with a stable cone once).  "matched" makes the two equal (to the quadrature's ~1e-3 per
        set); with "sampled" the solution's fabric is G Z(theta), which for the isotropic G is
        not flat: Z depends on the gaps and on the set's orientation to the lab axes through
        |det| and Upsilon, which shows in <cos 4 theta> and the gap spread.
    loads : (2,) the solution's mean Cartesian loads (<w_x>, <w_y>) / <f>, w_a =
        (1/2) sum_i f_i |n_i,a| (docs/physics.md (6.2)), from the last step in units of that
        step's own mean force (at beta != 0 it is not exactly 1: the scale fixing (9.5));
        loads_cov : (2, 2) their batch-mean covariance (``loads_err``: the square roots of its
        diagonal).  nan in files older than version 4.
    warnings : tuple of human-readable warnings.  seconds : wall time.
    """

    edges: np.ndarray
    f: np.ndarray
    p: np.ndarray
    p_err: np.ndarray
    p_overflow: float
    mean: float
    mean_err: float
    f2_ratio: float
    status: RecursionStatus
    iterations: int
    distance: np.ndarray
    floor: np.ndarray
    ess: np.ndarray
    samples: np.ndarray
    mean_history: np.ndarray
    f2_history: np.ndarray
    chi2: np.ndarray
    drift: np.ndarray
    accelerated: np.ndarray
    ess_collapsed: bool
    h: float
    h_err: float
    g: np.ndarray
    forces: np.ndarray
    weights: np.ndarray
    fabric: str
    n_grains: int
    few_grains: bool
    theta_min: float
    beta: tuple
    fabric_weight: str
    init: str
    seed: int
    loads_per_set: int
    nocone_fraction: float
    singular_fraction: float
    fabric_solution: np.ndarray
    fabric_solution_err: np.ndarray
    fabric_sampled: np.ndarray
    fabric_sampled_err: np.ndarray
    loads: np.ndarray
    loads_cov: np.ndarray
    warnings: tuple = ()
    seconds: float = 0.0

    def __post_init__(self):
        if not isinstance(self.status, RecursionStatus):
            raise V.InputError(f"status must be an entropy.RecursionStatus, got "
                               f"{self.status!r}")

    @property
    def converged(self) -> bool:
        """Whether the iteration reached its fixed point (``status is CONVERGED``)."""
        return self.status is RecursionStatus.CONVERGED

    @property
    def loads_err(self) -> np.ndarray:
        """(2,) standard errors of ``loads``."""
        return np.sqrt(np.diag(self.loads_cov))

    @property
    def message(self) -> str:
        """The status in words, with the last iteration's numbers."""
        n = self.iterations
        if self.status is RecursionStatus.CONVERGED:
            return f"converged in {n} iterations"
        if self.status is RecursionStatus.ESS_ZERO:
            return (f"stopped after {n} iterations: every sample of an iteration had weight 0 "
                    f"(the previous iterate is kept)")
        last = (f"; last distance {self.distance[-1]:.3g} against the floor "
                f"{self.floor[-1]:.3g}" if n else "")
        return f"max_iter: {n} iterations ran without meeting the convergence tests{last}"

    P_AT = (0.0, 0.5, 1.0, 2.0, 3.0)

    def p_at(self, x):
        """P at f/<f> = x (linear interpolation of the bin centres)."""
        return _p_at(self.f, self.p, x)

    def summary(self) -> dict:
        """Plain dict for JSON output."""
        return {
            "converged": self.converged, "status": self.status.value, "message": self.message,
            "iterations": self.iterations,
            "final_distance": float(self.distance[-1]) if self.iterations else None,
            "final_floor": float(self.floor[-1]) if self.iterations else None,
            "final_drift": (float(self.drift[-1]) if self.iterations
                            and np.isfinite(self.drift[-1]) else None),
            "ess": float(self.ess[-1]) if self.iterations else None,
            "samples": int(self.samples[-1]) if self.iterations else None,
            "mean": self.mean, "mean_err": self.mean_err, "f2_ratio": self.f2_ratio,
            "p_at": {f"{x:g}": float(v) for x, v in zip(self.P_AT, self.p_at(self.P_AT))},
            "h": self.h, "h_err": self.h_err, "fabric": self.fabric,
            "n_grains": self.n_grains, "fabric_weight": self.fabric_weight,
            "theta_min": self.theta_min, "beta": list(self.beta), "init": self.init,
            "seed": self.seed, "ess_collapsed": self.ess_collapsed,
            "nocone_fraction": self.nocone_fraction,
            "singular_fraction": self.singular_fraction,
            "fabric_moments": {"names": list(FABRIC_MOMENTS),
                       "solution": [float(x) for x in self.fabric_solution],
                       "solution_err": [float(x) for x in self.fabric_solution_err],
                       "sampled": [float(x) for x in self.fabric_sampled],
                       "sampled_err": [float(x) for x in self.fabric_sampled_err]},
            "loads": [float(x) for x in self.loads],
            "loads_err": [float(x) for x in self.loads_err],
            "loads_cov": [[float(x) for x in row] for row in self.loads_cov],
            "warnings": list(self.warnings), "seconds": self.seconds,
        }

    def save(self, path) -> None:
        """Write the result as a versioned .npz, deterministically and atomically
        (:func:`packing.io.write_npz`)."""
        from packing.io import write_npz

        data = {"format": np.array(RESULT_FORMAT),
                "version": np.array(RESULT_VERSION, dtype=np.int64)}
        data["converged"] = np.asarray(self.converged)
        for fld in dataclasses.fields(self):
            v = getattr(self, fld.name)
            if fld.name == "status":
                v = v.value
            elif fld.name == "warnings":
                v = np.array(list(v), dtype=str)
            data[fld.name] = np.asarray(v)
        write_npz(path, data)

    @classmethod
    def load(cls, path) -> RecursionResult:
        """Read a file written by :meth:`save`; a bad file raises one-line InputError."""
        from packing.io import check_format, read_npz

        z = read_npz(path, "recursion result")
        ver = check_format(z, path, RESULT_FORMAT, RESULT_VERSION, "recursion result")
        kw = {}
        try:
            for fld in dataclasses.fields(cls):
                if fld.name.startswith("fabric_s") and fld.name not in z and int(ver) < 2:
                    kw[fld.name] = np.full(len(FABRIC_MOMENTS), np.nan)
                    continue
                if fld.name == "drift" and fld.name not in z and int(ver) < 3:
                    kw[fld.name] = np.full(np.asarray(z["chi2"]).shape, np.nan)
                    continue
                if fld.name == "loads" and fld.name not in z and int(ver) < 4:
                    kw[fld.name] = np.full(2, np.nan)
                    continue
                if fld.name == "loads_cov" and fld.name not in z and int(ver) < 4:
                    kw[fld.name] = np.full((2, 2), np.nan)
                    continue
                if fld.name not in z:
                    raise V.InputError(f"{path!r} is missing the array {fld.name!r}")
                v = z[fld.name]
                if fld.name == "warnings":
                    v = tuple(str(x) for x in v)
                elif fld.name == "status":
                    v = _status(z, path)
                elif fld.name == "beta":
                    v = tuple(float(x) for x in v)
                elif v.ndim == 0:
                    want = {"float": "fiu", "int": "iu", "bool": "b", "str": "U"}.get(fld.type)
                    if want is not None and v.dtype.kind not in want:
                        raise V.InputError(f"{fld.name} in {path!r} must be a {fld.type}, got "
                                           f"{v.item()!r}")
                    v = v.item()
                elif v.dtype.kind not in "fiub":
                    raise V.InputError(f"{fld.name} in {path!r} must be numeric, got dtype "
                                       f"{v.dtype}")
                kw[fld.name] = v
        except (TypeError, ValueError) as exc:
            if isinstance(exc, V.InputError):
                raise
            raise V.InputError(f"{path!r} holds a corrupt recursion result ({exc})") from None
        for name in ("edges", "f", "p", "p_err"):
            arr = np.asarray(kw[name])
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise V.InputError(f"{name} in {path!r} must be a finite 1-D array")
        if kw["edges"].size != kw["p"].size + 1 or kw["f"].size != kw["p"].size:
            raise V.InputError(f"{path!r} holds inconsistent bins (edges {kw['edges'].size}, "
                               f"p {kw['p'].size})")
        return cls(**kw)


def _status(z, path) -> RecursionStatus:
    """The file's status text as a RecursionStatus, consistent with its ``converged`` record."""
    raw = str(z["status"])
    try:
        status = RecursionStatus(raw)
    except ValueError:
        raise V.InputError(f"status in {path!r} must be one of "
                           f"{[m.value for m in RecursionStatus]}, got {raw!r}") from None
    if "converged" in z and bool(z["converged"]) != (status is RecursionStatus.CONVERGED):
        raise V.InputError(f"{path!r} is inconsistent: status {raw!r} but converged="
                           f"{bool(z['converged'])}")
    return status
