"""Contact forces from geometry in double-double: the force solve refined below double's
rounding, with a bound on its error (docs/physics.md §5.3).

The equations are those of :func:`forces.solve_forces` (balance rows (5.1) and the pressure row
(5.2)), written on the centres as they are stored: double-double centres
``positions + positions_lo`` for a packing taken below the double floor
(:func:`packing.decompress`), the double centres otherwise.  Their residual is computed in
double-double; each correction is solved in double with the factors of the double solve
(iterative refinement in mixed precision: each step gains about −log₁₀(κ ε) digits).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time

import numpy as np
import scipy.sparse.linalg as spla

from forces import _kernels_refine as KR
from forces import _validate as v
from forces._bordered import _Bordered, _onenormest
from forces.network import ContactNetwork, network_arg
from forces.solution import ForceSolution, ForceStatus
from forces.solve import _factor, _system, _targets, solve_forces
from packing.double_double import U_DD
from packing.law import force_exponents

#: the refinement stops once every row's residual is within this many double-double roundings
#: of the size of its terms, max_i |r_i| / (|A||f| + |b|)_i ≤ RESIDUAL_GOAL · U_DD (the
#: residual itself is computed with about ten double-double operations per term, so no smaller
#: one is resolved)
RESIDUAL_GOAL = 64.0
#: rounding of the residual in the error bound: γ = ROUNDING · U_DD per unit of |A||f|, the
#: roundings of the branch vector, the normal and the row sum of at most ~10 terms (5.12)
ROUNDING = 32.0
#: the self-stress part of a ``nearest_law`` refinement is projected in double: its error is
#: about NULL_ROUNDING · ε κ₁ ‖f − f_ref‖_∞ (the projector's rounding on a vector that small)
NULL_ROUNDING = 4.0
EPS = float(np.finfo(float).eps)
#: default cap on refinement steps (at κ ≈ 10⁴ each step gains ~12 digits: 3 steps suffice)
MAX_STEPS = 8
#: the methods whose solution is refined (the contact-law forces are not a solve; lsmr/lsqr
#: choose the minimum-norm solution as min_norm does)
METHODS = ("auto", "splu", "min_norm", "nearest_law")


class RefinedStatus(enum.Enum):
    """How a refined force solve ended (``RefinedForces.status``; ``message`` says more)."""

    #: the residual is within RESIDUAL_GOAL double-double roundings of its terms
    CONVERGED = "converged"
    #: the residual stopped halving above that: the system is too ill-conditioned for
    #: double-double (κ U_DD is not small), the best iterate is returned
    STAGNATED = "stagnated"
    #: ``max_steps`` corrections were made before the residual reached its goal
    MAX_STEPS = "max_steps"


@dataclasses.dataclass(frozen=True, eq=False)
class RefinedForces:
    """Contact forces solved in double-double, with their diagnostics.

    Attributes
    ----------
    forces, forces_lo : ndarray, shape (m,)
        High and low parts of every contact's force, f_c = ``forces[c] + forces_lo[c]``
        (0 on rattlers' contacts); ``forces`` is f rounded to double.
    status : RefinedStatus
    solution : ForceSolution
        The double solve the refinement started from (its method, condition, statuses).
    residual : float
        max over all 2N′ balance rows of |Σ_c f_c (±n_c)| / ⟨|f|⟩, computed in double-double on
        the double-double forces (the dropped periodic disk included).
    scale_residual : float
        |p(f) − p_t| / p_t of the pressure row (max over the rows σ_xx, σ_yy of two pistons,
        relative to the largest target), in double-double.
    backward_error : float
        The componentwise backward error max_i |r_i| / (|A||f| + |b|)_i (Oettli–Prager): each
        row's residual per size of its terms, the quantity the stop rule compares with
        RESIDUAL_GOAL · U_DD.
    error_bound : float
        Bound on max_c |f_c − f*_c| / ⟨|f|⟩, f* the exact solution of the equations on the
        stored centres (5.12): ‖ |A⁻¹| (|r| + γ |A||f|) ‖_∞ / ⟨|f|⟩, its norm estimated like
        the condition number (a lower estimate, usually within a factor 3 of the truth).  For
        a hyperstatic backbone f* is the method's solution, A⁺ takes the place of A⁻¹, and a
        term is added: the rounding of the self-stress projection (``nearest_law``, (5.13)) or
        of forming f = Aᵀu (``min_norm``, (5.14)).
    double_error : float
        max_c |f_c^double − f_c| / ⟨|f|⟩: how far the double solve was from the refined one.
    steps : int
        Corrections made.
    history : tuple of float
        ``residual`` before each correction and at the end (length ``steps`` + 1).
    message : str
        One line: what was refined, how it ended, the bound.
    seconds : float
        Wall time, the double solve included.
    network : ContactNetwork
    """

    forces: np.ndarray
    forces_lo: np.ndarray
    status: RefinedStatus
    solution: ForceSolution = dataclasses.field(repr=False)
    residual: float
    scale_residual: float
    backward_error: float
    error_bound: float
    double_error: float
    steps: int
    history: tuple
    message: str
    seconds: float
    network: ContactNetwork = dataclasses.field(repr=False)

    @property
    def converged(self) -> bool:
        """True when ``status`` is CONVERGED."""
        return self.status is RefinedStatus.CONVERGED

    @property
    def backbone_forces(self) -> np.ndarray:
        """(N_c,) high parts of the backbone forces, in ``network.backbone_contacts`` order."""
        return self.forces[self.network.backbone_contacts]

    @property
    def backbone_forces_lo(self) -> np.ndarray:
        """(N_c,) low parts of the backbone forces, in ``network.backbone_contacts`` order."""
        return self.forces_lo[self.network.backbone_contacts]

    def summary(self) -> dict:
        """Plain-dict summary (the ``hgrain forces --refine --json`` fields)."""
        return dict(status=self.status.value, residual=self.residual,
                    scale_residual=self.scale_residual, backward_error=self.backward_error,
                    error_bound=self.error_bound, double_error=self.double_error,
                    steps=self.steps, history=list(self.history), message=self.message,
                    seconds=self.seconds)


def refine_forces(network, *, method="auto", pressure=None,
                  max_steps=MAX_STEPS) -> RefinedForces:
    """Solve the contact forces of a backbone from its geometry, refined to double-double.

    The double solve of :func:`solve_forces` is corrected by mixed-precision iterative
    refinement (docs/physics.md Eq. 5.11): the residual r = b − A f of the equilibrium
    equations on the stored centres is computed in double-double, the correction A δ = r is
    solved in double with the factors of the double solve, and f ← f + δ in double-double,
    until the residual stops at double-double rounding.  Small forces (10⁻⁶ ⟨f⟩ and below)
    are then resolved to the bound (5.12) that ``error_bound`` reports.

    Parameters
    ----------
    network : ContactNetwork
        From :func:`forces.contact_network`; periodic or walled (one pressure row, or the two
        rows σ_xx, σ_yy of a packing held by two pistons, as :func:`solve_forces` imposes
        them), without gravity.  With ``positions_lo`` (a decompressed packing) the centres
        are double-double.
    method : {"auto", "splu", "min_norm", "nearest_law"}
        The solution refined (:func:`solve_forces`).  An isostatic backbone has one solution,
        whatever the method.  On a hyperstatic one ``nearest_law`` refines the balanced
        forces nearest the contact-law forces computed in double-double (5.13), ``min_norm``
        the minimum-norm balanced forces, carried as f = Aᵀu with u in double-double (5.14).
    pressure : float, optional
        Target virial pressure p_t > 0; default the network's contact-law pressure.
    max_steps : int
        Most corrections (default ``MAX_STEPS`` = 8).

    Returns
    -------
    RefinedForces

    Raises
    ------
    InputError
        Gravity, a method that is not a solve, bad arguments.
    NotRigidError
        As :func:`solve_forces`: a hypostatic or singular backbone.
    """
    t0 = time.perf_counter()
    net = network_arg(network)
    method = v.choice("method", method, METHODS)
    max_steps = v.count("max_steps", max_steps)
    _refuse_unsupported(net)
    sol = solve_forces(net, method=method, pressure=pressure)
    sys_ = _equations(net, v.pressure(pressure))
    square = sol.status is ForceStatus.ISOSTATIC
    solver = _Corrector(sys_.system, net, square)
    geo = _geometry(net)
    nearest = not square and sol.method == "nearest_law"
    if square:
        best, history, status = _iterate(geo, sys_, solver,
                                         np.array(sol.backbone_forces, dtype=float),
                                         np.zeros(geo.a.size), max_steps)
        extra = 0.0
    elif nearest:
        fh, fl = _law_reference(net, geo, v.pressure(pressure))
        ref = (fh.copy(), fl.copy())
        best, history, status = _iterate(geo, sys_, solver, fh, fl, max_steps)
        best, history, status, drift = _nearest(geo, sys_, solver, best, history, ref,
                                                max_steps)
        extra = NULL_ROUNDING * EPS * sol.condition * drift
    else:
        best, history, status, extra = _min_norm(geo, sys_, solver, max_steps)
    fh, fl, r, t = best[:4]
    fbar = float(np.mean(np.abs(fh))) if fh.size else 1.0
    bound = (solver.error_bound(np.abs(r) + ROUNDING * U_DD * t) + extra) / fbar
    return _result(net, sol, best, fbar, bound, history, status, t0)


def _law_reference(net, geo, pressure):
    """(hi, lo): the reference of ``nearest_law`` in double-double, the contact-law forces of
    the stored centres times p_target / p_law (the double solve's scale, bitwise)."""
    _, _, p_target = _targets(net, pressure, None)
    alpha, kexp = force_exponents(net.contact_law)
    fh, fl = np.empty(geo.a.size), np.empty(geo.a.size)
    KR.law_forces(geo.xh, geo.xl, np.ascontiguousarray(net.radii, dtype=float), geo.L, geo.a,
                  geo.b, geo.shift, float(alpha), float(kexp), p_target / net.pressure, fh, fl)
    return fh, fl


def _nearest(geo, sys_, solver, best, history, ref, max_steps):
    """The self-stress part of a ``nearest_law`` refinement: the balanced forces nearest the
    reference f_ref satisfy P_N (f − f_ref) = 0 (P_N the projector on the self-stresses);
    the corrections A⁺r of :func:`_iterate` lie in range Aᵀ only to the double solve's
    rounding, so that component is removed, f ← f − P_N v with v = f − f_ref (small: the
    reference's imbalance, so P_N v in double is accurate to ε κ |v|), and the balance
    refined again.  (best, history, status, ‖v‖_∞)."""
    fh, fl = best[0].copy(), best[1].copy()
    v = (fh - ref[0]) + (fl - ref[1])          # the difference of nearby numbers: exact hi
    drift = v - solver.correct(sys_.system.A @ v)
    KR.add(fh, fl, -drift)
    again, more, status = _iterate(geo, sys_, solver, fh, fl, max_steps)
    return again, history + more[1:], status, float(np.max(np.abs(v))) if v.size else 0.0


def _min_norm(geo, sys_, solver, max_steps):
    """The minimum-norm refinement of a hyperstatic backbone (5.14).  The forces are f = Aᵀu,
    the multipliers u carried in double-double and f formed from them in double-double
    (:func:`forces._kernels_refine.transpose`), so that f lies in the row space of A, where
    f* = A⁺b does, to double-double rounding; u ← u + (A Aᵀ)⁻¹ r with r = b − A f
    (:func:`_residual`) solved in double by the bordered factors (each step gains about
    −log₁₀(ε κ²) digits).  (best, history, status, rounding) as :func:`_iterate`, with
    ``rounding`` = ROUNDING U_DD ‖|Aᵀ||u|‖₂, the bound on the rounding of f = Aᵀu."""
    m = sys_.system.keep.shape[0]
    uh = np.zeros(m + sys_.rows.size)
    ul = np.zeros_like(uh)
    KR.add(uh, ul, solver.bord.normal_solve(sys_.system.rhs))
    best, history, status = _loop(geo, sys_, lambda: _transpose(geo, sys_, uh, ul),
                                  lambda r: KR.add(uh, ul, solver.bord.normal_solve(r)),
                                  max_steps)
    rounding = ROUNDING * U_DD * float(np.linalg.norm(best[6]))
    return best[:6], history, status, rounding


def _transpose(geo, sys_, uh, ul):
    """(f hi, f lo, Σ|terms|) of f = Aᵀu, u = uh + ul (the kept balance rows, then the scale
    rows), in double-double."""
    m = sys_.system.keep.shape[0]
    yh, yl = np.zeros(geo.n_rows), np.zeros(geo.n_rows)
    yh[:m], yl[:m] = uh[:m], ul[:m]
    fh, fl, size = np.empty(geo.a.size), np.empty(geo.a.size), np.empty(geo.a.size)
    if KR.transpose(geo.xh, geo.xl, geo.L, geo.a, geo.b, geo.shift, geo.ra, geo.rb, yh, yl,
                    sys_.rows // 2, np.ascontiguousarray(uh[m:]), np.ascontiguousarray(ul[m:]),
                    float(sys_.system.factor), fh, fl, size) != KR.OK:
        raise v.NotRigidError("a backbone contact joins two coincident centres: it has no "
                              "normal", n_contacts=fh.size, n_equations=sys_.system.m_rows)
    return fh, fl, size


def _refuse_unsupported(net):
    if net.gravity > 0:
        raise v.InputError(f"refine_forces solves force-free backbones only, got gravity = "
                           f"{float(net.gravity)!r} (its weights would need double-double "
                           f"masses): use solve_forces")


@dataclasses.dataclass(frozen=True)
class _Equations:
    """The system of :func:`solve_forces` (``system``) with what the double-double residual
    needs: which of the kernel's stress rows are imposed (0 the pressure; 2, 4 σ_xx, σ_yy)
    and their targets (p_t, σ_xx, σ_yy)."""

    system: object
    rows: np.ndarray
    targets: np.ndarray


def _equations(net, pressure) -> _Equations:
    pressure, stress, p_target = _targets(net, pressure, None)
    system = _system(net, pressure, stress)
    if stress is None:
        return _Equations(system, np.array([0]), np.array([p_target, 0.0, 0.0]))
    return _Equations(system, np.array([2, 4]),
                      np.array([p_target, float(stress[0, 0]), float(stress[1, 1])]))


@dataclasses.dataclass(frozen=True)
class _Geometry:
    """The arrays of the double-double residual kernel."""

    xh: np.ndarray
    xl: np.ndarray
    L: np.ndarray
    a: np.ndarray
    b: np.ndarray
    shift: np.ndarray
    ra: np.ndarray
    rb: np.ndarray
    n_rows: int


def _geometry(net) -> _Geometry:
    bc = net.backbone_contacts
    row_of = -np.ones(net.n, dtype=np.int64)
    row_of[net.backbone] = np.arange(net.n_backbone)
    a = np.ascontiguousarray(net.i[bc], dtype=np.int64)
    b = np.ascontiguousarray(net.j[bc], dtype=np.int64)
    rb = np.where(b >= 0, row_of[np.maximum(b, 0)], -1).astype(np.int64)
    xh = np.ascontiguousarray(net.positions, dtype=float)
    xl = (np.zeros_like(xh) if net.positions_lo is None
          else np.ascontiguousarray(net.positions_lo, dtype=float))
    return _Geometry(xh=xh, xl=xl, L=np.array([float(net.box[0]), float(net.box[1])]), a=a,
                     b=b, shift=np.ascontiguousarray(net.shift[bc], dtype=np.int64),
                     ra=row_of[a], rb=rb, n_rows=2 * net.n_backbone)


def _residual(geo, sys_, fh, fl):
    """(r, t, balance, scale): the residual b − A f of the row-scaled kept rows and the sizes
    |A||f| of their terms (both rounded from double-double), the net force B f on all 2N′
    backbone rows, and the scale rows' residual relative to their largest target."""
    bh = np.empty(geo.n_rows)
    bl = np.empty(geo.n_rows)
    babs = np.empty(geo.n_rows)
    vir = np.empty(6)
    if KR.balance(geo.xh, geo.xl, geo.L, geo.a, geo.b, geo.shift, geo.ra, geo.rb, fh, fl,
                  sys_.targets, bh, bl, babs, vir) != KR.OK:
        raise v.NotRigidError("a backbone contact joins two coincident centres: it has no "
                              "normal", n_contacts=fh.size, n_equations=sys_.system.m_rows)
    balance = bh + bl
    keep = sys_.system.keep.shape[0]
    factor = sys_.system.factor
    rows = sys_.rows            # 0: the pressure row; 2, 4: σ_xx, σ_yy
    r = np.concatenate([-balance[:keep], -vir[rows] * factor])
    target = sys_.targets[rows // 2]
    t = np.concatenate([babs[:keep], (vir[rows + 1] + np.abs(target)) * factor])
    scale = float(np.max(np.abs(vir[rows])) / np.max(np.abs(target)))
    return r, t, balance, scale


def _iterate(geo, sys_, solver, fh, fl, max_steps):
    """Refine (fh, fl) in place: (best, history, status), best = (fh, fl, r, t, balance,
    scale) of the iterate with the smallest residual (:func:`_residual`'s terms)."""
    best, history, status = _loop(geo, sys_, lambda: (fh.copy(), fl.copy(), None),
                                  lambda r: KR.add(fh, fl, solver.correct(r)), max_steps)
    return best[:6], history, status


def _loop(geo, sys_, iterate, correct, max_steps):
    """The refinement's loop: the residual of ``iterate()`` = (f hi, f lo, extra), then
    ``correct(r)``, until the backward error reaches RESIDUAL_GOAL · U_DD, stops halving, or
    ``max_steps`` corrections were made.  (best, history, status): best = (fh, fl, r, t,
    balance, scale, extra) of the iterate with the smallest backward error."""
    history = []
    best = None
    status = RefinedStatus.MAX_STEPS
    for step in range(max_steps + 1):
        fh, fl, extra = iterate()
        r, t, balance, scale = _residual(geo, sys_, fh, fl)
        omega = _backward(r, t)
        history.append(float(np.max(np.abs(balance))) / max(float(np.mean(np.abs(fh))), 1e-300))
        if best is not None and not omega < 0.5 * best[0]:
            status = RefinedStatus.STAGNATED
            break
        best = (omega, fh, fl, r, t, balance, scale, extra)
        if omega <= RESIDUAL_GOAL * U_DD:
            status = RefinedStatus.CONVERGED
            break
        if step == max_steps:
            break
        correct(r)
    return best[1:], tuple(history), status


def _backward(r, t):
    """max_i |r_i| / t_i: the componentwise backward error (t_i the size of row i's terms)."""
    if not r.size:
        return 0.0
    return float(np.max(np.abs(r) / np.maximum(t, np.finfo(float).tiny)))


class _Corrector:
    """The correction δ of A δ = r in double: LU of the square matrix, or the minimum-norm
    solution of a hyperstatic one through the bordered factors."""

    def __init__(self, system, net, square):
        if square:
            self.lu = _factor(system.A, "equilibrium matrix", net, system.m_rows)
            self.correct = self.lu.solve
        else:
            self.bord = _Bordered(system.keep, system.S, net, system.m_rows)
            self.correct = self.bord.pinv

    def error_bound(self, g):
        """‖ |A⁻¹| g ‖_∞ = ‖diag(g) A⁻ᵀ‖₁ for g >= 0, estimated by onenormest (5.12); for a
        hyperstatic A, ‖ |A⁺| g ‖_∞ = ‖diag(g) A⁺ᵀ‖₁ the same way (the operator padded to
        N_c × N_c with zero rows)."""
        n = g.size
        if n == 0:
            return 0.0
        if hasattr(self, "lu"):
            lu = self.lu
            op = spla.LinearOperator(
                (n, n), dtype=float,
                matvec=lambda y: g * lu.solve(np.ravel(y), trans="T"),
                rmatvec=lambda y: lu.solve(g * np.ravel(y)))
            return _onenormest(op)
        bord = self.bord
        nc = bord.B.shape[1]

        def fwd(u):
            out = np.zeros(nc)
            out[:n] = g * bord.pinv_T(np.ravel(u))
            return out

        op = spla.LinearOperator((nc, nc), dtype=float, matvec=fwd,
                                 rmatvec=lambda x: bord.pinv(g * np.ravel(x)[:n]))
        return _onenormest(op)


def _result(net, sol, best, fbar, bound, history, status, t0):
    """The RefinedForces of the best iterate of :func:`_iterate`."""
    fh, fl, r, t, balance, scale_residual = best
    m = net.i.shape[0]
    full_h = np.zeros(m)
    full_l = np.zeros(m)
    bc = net.backbone_contacts
    full_h[bc] = fh
    full_l[bc] = fl
    residual = float(np.max(np.abs(balance))) / fbar if balance.size else 0.0
    backward = _backward(r, t)
    double_error = float(np.max(np.abs((sol.backbone_forces - fh) - fl))) / fbar
    steps = len(history) - 1
    where = "double-double centres" if net.positions_lo is not None else "double centres"
    if sol.status is ForceStatus.ISOSTATIC:
        what = "isostatic: the unique solution"
    elif sol.method == "nearest_law":
        what = (f"hyperstatic ({sol.null_dim} self-stresses): the balanced forces nearest the "
                f"contact-law forces, both in double-double")
    else:
        what = (f"hyperstatic ({sol.null_dim} self-stresses): the minimum-norm balanced "
                f"forces, in double-double")
    bound_str = f", error bound {bound:.2g} <f>" if math.isfinite(bound) else ""
    message = (f"{status.value} after {steps} correction{'s' if steps != 1 else ''} on the "
               f"{where}; {what}; residual {residual:.2g} <f>{bound_str}; the double solve "
               f"was off by {double_error:.2g} <f>")
    for arr in (full_h, full_l):
        arr.setflags(write=False)
    return RefinedForces(forces=full_h, forces_lo=full_l, status=status, solution=sol,
                         residual=residual, scale_residual=float(scale_residual),
                         backward_error=backward, error_bound=float(bound),
                         double_error=double_error, steps=steps, history=tuple(history),
                         message=message, seconds=time.perf_counter() - t0, network=net)
