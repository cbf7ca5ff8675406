"""Refinement below the double-precision floor: a jammed packing's positions carried in
double-double and brought to force balance at its fixed contact network (docs/physics.md §3,
"Refinement in double-double").

FIRE and the Newton polisher stop where double precision does: the net force on a disk is a
sum of contact forces of size ⟨f⟩ ~ p, each with a rounding error of about ε ⟨f⟩ from
positions known to ε L, so max|F|/⟨f⟩ cannot fall much below ε L/δ with δ the typical
overlap.  Here positions are hi + lo double-double numbers (:mod:`packing._kernels_dd`), the
net forces are computed in that precision, and each step is iterative refinement: the Newton
correction solves H Δx = F in double with the sparse Hessian H of the backbone at fixed box,
and Δx is added in double-double.  Each step gains the digits the condition of H allows,
until the force residual reaches ``target`` or stops falling.

What is held fixed: the box (periodic, or the four walls where the pistons stopped) and the
contact network, disk–wall contacts included: every backbone contact must keep a positive
overlap (checked after every step), and at the end the rattlers and the backbone's contacts
are the packing's, pair for pair.  The rattlers carry no force and do not take part; where the
refined backbone has moved into one (by ~1e-9 of a diameter), the rattler is moved out along
the contact normal, and a rattler's touching contact may open, but none may appear.  A
refinement that cannot keep the network returns the packing's own positions, bitwise as they
were.  Gravity is not refined here (:class:`RefineStatus.UNSUPPORTED`): the weights are not
carried in double-double.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import time
from dataclasses import dataclass

import numpy as np

import packing._kernels_dd as KD
from packing import _fixed_network as FN
from packing.contacts import find_contacts
from packing.convergence import JamStatus
from packing.law import force_exponents
from packing.packing import Box, Packing
from packing.validation import InputError, frozen, integer, pressure_pair, real

MAX_ITER = 30          # Newton steps of a refinement, at most (default)
#: with a target stress the box scales move until each |σ_aa/σ_target − 1| is below
#: STRESS_TOL, or STRESS_ROUNDING ε/p_t where that is larger: a box length is a double, so a
#: box step unbalances the disks by ~ε σ/δ ≈ ε/p_t, and the balance at that box moves the
#: stress by as much
STRESS_TOL = 1e-10
STRESS_ROUNDING = 4.0
BOX_STEPS = 12         # Newton steps with the box scales, at most, per round
BOX_CYCLES = 3         # rounds of box steps, then steps at that box, at most


class RefineStatus(enum.Enum):
    """How :func:`refine` ended (``Refinement.status``; ``Refinement.message`` in words)."""

    #: the residual reached the target
    CONVERGED = "converged"
    #: the residual stopped falling above the target (the condition of H; the best iterate kept)
    STALLED = "stalled"
    #: a contact opened or a new pair touched: the packing's own positions are returned
    NETWORK_CHANGED = "network_changed"
    #: gravity (not refined here): the packing's own positions are returned
    UNSUPPORTED = "unsupported"


@dataclass(frozen=True, eq=False)
class Refinement:
    """A packing's positions refined in double-double (:func:`refine`).

    Attributes
    ----------
    positions, positions_lo : (n, 2) ndarray
        High and low parts of the refined positions (the low parts 0 for a fallback, where
        ``positions`` are the packing's own, bitwise).
    residual : float
        max over backbone disks of |F_i| / ⟨f⟩, F_i the net contact force computed in
        double-double from the refined positions, ⟨f⟩ the mean contact force.
    residual_start : float
        The same from the packing's own positions.
    history : (iterations + 1,) ndarray
        The residual before each step and after the last.
    forces, forces_lo : (m,) ndarray
        The backbone contacts' forces in double-double (law units), in the order of ``a``, ``b``.
    a, b : (m,) ndarray of int64
        The bodies of each backbone contact: disks a != b, the disk–disk contacts first, then
        the disk–wall ones with b = −1 − w (wall w: 0 left, 1 right, 2 bottom, 3 top), as in
        :class:`packing.Contacts`.
    pressure : float
        The virial pressure of the refined positions, (1/2A) Σ_c f_c r_c, r_c the centre
        distance (the centre–wall distance for a wall contact; law units).
    status : RefineStatus
    iterations : int
    seconds : float
    """

    positions: np.ndarray
    positions_lo: np.ndarray
    residual: float
    residual_start: float
    history: np.ndarray
    forces: np.ndarray
    forces_lo: np.ndarray
    a: np.ndarray
    b: np.ndarray
    pressure: float
    status: RefineStatus
    iterations: int
    seconds: float = 0.0
    #: walls: the load per length on the left, right, bottom and top walls of the refined
    #: positions (as :attr:`packing.Packing.wall_loads`); None in a periodic box
    wall_loads: np.ndarray | None = None
    #: (L_x, L_y) of the refined positions: the packing's own unless a target ``pressure``
    #: moved the box or the pistons
    box: tuple = ()
    #: with a target ``pressure``, max over the scales of |σ_aa/σ_target − 1| at the end
    #: (σ_aa = W_aa/A; one common scale: p_v/p_t − 1); NaN where the box was held
    stress_error: float = math.nan
    #: the packing refined
    source: Packing | None = dataclasses.field(default=None, repr=False)

    @functools.cached_property
    def packing(self) -> Packing:
        """The refined packing: ``source`` with these positions, low parts, box, pressure,
        residual and wall loads, judged again by :func:`packing.convergence.verdict` on its
        double-double contacts; ``source`` itself for a fallback (its positions unchanged)."""
        if self.status in (RefineStatus.NETWORK_CHANGED, RefineStatus.UNSUPPORTED):
            return self.source
        q = dataclasses.replace(
            self.source, positions=self.positions, positions_lo=self.positions_lo,
            box=Box(*self.box), pressure=self.pressure, residual=self.residual,
            wall_loads=self.wall_loads, seconds=self.source.seconds + self.seconds,
            status=JamStatus.IMPORTED, message="refined")
        return FN.with_verdict(q, float(np.mean(self.forces)))

    @property
    def converged(self) -> bool:
        """Whether the residual reached the target (``status is CONVERGED``)."""
        return self.status is RefineStatus.CONVERGED

    @property
    def message(self) -> str:
        """The status in words."""
        at = f"max|F|/<f> {self.residual_start:.2g} -> {self.residual:.2g} in " \
             f"{self.iterations} steps"
        return {RefineStatus.CONVERGED: f"converged: {at}",
                RefineStatus.STALLED: f"stalled: {at} (the residual stopped falling)",
                RefineStatus.NETWORK_CHANGED: "the contact network changed during refinement; "
                                              "the packing's own positions are kept",
                RefineStatus.UNSUPPORTED: "refinement holds packings without gravity; the "
                                          "weights are not carried in double-double"
                }[self.status]


def stress_tolerance(pressure) -> float:
    """|σ/σ_target − 1| a box scale is moved to at target pressure p_t: STRESS_TOL, or the
    box's rounding STRESS_ROUNDING ε/p_t where that is larger."""
    return max(STRESS_TOL, STRESS_ROUNDING * np.finfo(float).eps / float(pressure))


def refine(packing, *, target=1e-20, max_iter=MAX_ITER, pressure=None) -> Refinement:
    """Refine a jammed packing's positions in double-double at its fixed contact network.

    Parameters
    ----------
    packing : packing.Packing
        A packing without gravity (with gravity ``UNSUPPORTED``), periodic or walled, normally
        one :func:`packing.jam` converged.  The box, or the walls where the pistons stopped,
        is held.  Refinement starts from its double-double centres
        ``positions + positions_lo`` where it has them (a decompressed packing).
    target : float
        The max|F|/⟨f⟩ to reach, in (0, 1) (default 1e-20; double-double resolves about
        1e-32 of a force, so the floor is ~1e-32 times the condition of H).
    max_iter : int
        Most Newton steps at the final box (>= 1).
    pressure : float or (float, float), optional
        Default None: the box (or the walls) is held.  A target p_t > 0: first, Newton
        steps on ℋ = U + p_t V with the box scales as in the enthalpy protocol (periodic: one
        common scale; walls: the two pistons, each at p_t, or at (σ_xx, σ_yy) given as a
        pair), at most BOX_STEPS, until the stress is on target to
        :func:`stress_tolerance`; then the positions at that box, to ``target``.  The box
        lengths are doubles, so the stress reaches p_t to about ε/p_t, not to ``target``
        (``stress_error``).

    Returns
    -------
    Refinement
        The packing itself is never changed; a fallback returns its positions (and low
        parts) bitwise.

    Raises
    ------
    InputError
        If ``packing`` is not a Packing, has no backbone contact, or an option is out of range
        (a pair ``pressure`` in a periodic box, which has one common scale).
    """
    t0 = time.perf_counter()
    if not isinstance(packing, Packing):
        raise InputError(f"packing must be a packing.Packing, got {type(packing).__name__}")
    target = real("target", target, positive=True, maximum=1.0)
    max_iter = integer("max_iter", max_iter, minimum=1, maximum=1000)
    stress = _stress_target(pressure, packing.boundary)
    x0 = np.array(packing.positions, dtype=float)
    rad = np.asarray(packing.radii, dtype=float)
    L = np.array([packing.box.Lx, packing.box.Ly], dtype=float)
    law = force_exponents(packing.contact_law)
    if packing.gravity != 0.0:
        none = FN.Network(FN.NONE, FN.NONE, np.zeros((0, 2), np.int64), np.zeros(x0.shape[0], bool))
        return _fallback(packing, x0, none, np.zeros(0), np.zeros(0), math.nan, [math.nan],
                         RefineStatus.UNSUPPORTED, rad, L, t0)
    net = FN.network_of(find_contacts(x0, rad, tuple(L), packing.boundary))
    if net.size == 0:
        raise InputError("the packing has no backbone contact to refine")
    code, best, history, L_r = _refined(x0.copy(), FN.low_parts(packing), rad, L, net, law,
                                        target, max_iter, stress)
    if code != KD.OK:
        return _fallback(packing, x0, net, best[3], best[4], history[0], history,
                         RefineStatus.NETWORK_CHANGED, rad, L, t0)
    pairs = _pairs(x0, rad, L, net)
    status = RefineStatus.CONVERGED if best[0] <= target else RefineStatus.STALLED
    res, xh, xl, ch, cl = best
    FN.free_rattlers(xh, rad, L_r, net.rattler, FN.boundary(net))
    if not _kept(pairs, _pairs(xh, rad, L_r, net)):
        return _fallback(packing, x0, net, ch, cl, history[0], history,
                         RefineStatus.NETWORK_CHANGED, rad, L, t0)
    a, b = FN.bodies(net)
    return Refinement(positions=frozen(xh), positions_lo=frozen(xl), residual=res,
                      residual_start=history[0], history=frozen(np.array(history)),
                      forces=frozen(ch), forces_lo=frozen(cl), a=frozen(a), b=frozen(b),
                      pressure=FN.virial(xh, L_r, net, ch), status=status,
                      iterations=len(history) - 1, seconds=time.perf_counter() - t0,
                      wall_loads=FN.wall_loads(L_r, net, ch), box=(float(L_r[0]), float(L_r[1])),
                      stress_error=math.nan if stress is None else
                      FN.stress_error(xh, L_r, net, ch, stress), source=packing)


def _refined(xh, xl, rad, L, net, law, target, max_iter, stress):
    """The steps of :func:`refine` from (xh, xl): at the box, or with a target ``stress``
    up to BOX_CYCLES rounds of box steps then steps at that box, until the balanced state's
    stress is on target (the balance moves it by about its residual).  (status code, the best
    iterate (res, xh, xl, ch, cl), the residuals, the box)."""
    history = []
    for _ in range(1 if stress is None else BOX_CYCLES):
        if stress is not None:
            code, L, steps = _box_steps(xh, xl, rad, L, net, law, stress)
            history += steps[:-1] if not history else steps[1:-1]   # no state twice
            if code != KD.OK:
                return code, (steps[-1], xh, xl, np.zeros(0), np.zeros(0)), history + steps, L
        code, best, steps = FN.polish(xh, xl, rad, L, net, law, target, max_iter)
        history += steps
        if stress is None or code != KD.OK or \
                FN.stress_error(best[1], L, net, best[3], stress) <= _tolerance(stress):
            break
        xh, xl = best[1].copy(), best[2].copy()
    return code, best, history, L


def _tolerance(stress) -> float:
    return stress_tolerance(min(np.atleast_1d(stress)))


def _stress_target(pressure, boundary):
    """None (the box held), p_t (periodic: one common scale) or (σ_xx, σ_yy) (walls)."""
    if pressure is None:
        return None
    if boundary == "periodic":
        if isinstance(pressure, (tuple, list, np.ndarray)):
            raise InputError(f"pressure in a periodic box must be one number (one common box "
                             f"scale), got {pressure!r}")
        return real("pressure", pressure, positive=True)
    return pressure_pair("pressure", pressure)


def _box_steps(xh, xl, rad, L, net, law, stress):
    """Newton steps on ℋ = U + σ V with the box scales, in place on (xh, xl), until the stress
    is within :func:`stress_tolerance` of ``stress`` (at most BOX_STEPS, or a singular
    Hessian): (status code, the box, the residuals before each step and after the last)."""
    tol = _tolerance(stress)
    history = []
    for _ in range(BOX_STEPS + 1):
        code, force, ch, _, res, vir = FN.state(xh, xl, rad, L, net, law)
        history.append(res)
        if code != KD.OK or FN.stress_error(xh, L, net, ch, stress) <= tol:
            break
        virial = vir if net.periodic else FN.axis_virial(xh, L, net, ch)
        step = FN.newton_step(xh, rad, L, net, law, force, ch, pressure=stress, virial=virial)
        if step is None:
            break
        L = FN.moved(xh, xl, L, *step)
    return code, L, history


def _pairs(x, rad, L, net) -> tuple:
    """The contacts at positions x in the boundary of ``net``: (the backbone's sorted pair
    keys, the set of the other contacts' keys, the rattler mask); a wall w is body n + w."""
    c = find_contacts(x, rad, tuple(L), FN.boundary(net))
    a, b = np.asarray(c.a), np.asarray(c.b)
    b = np.where(b >= 0, b, rad.size - 1 - b)
    keys = np.minimum(a, b) * (rad.size + 5) + np.maximum(a, b)
    bb = np.asarray(c.backbone)
    return np.sort(keys[bb]), set(keys[~bb].tolist()), np.asarray(c.rattler)


def _kept(before, after) -> bool:
    """Whether the refined contacts are the packing's: the same rattlers and backbone pairs,
    and no new contact with a rattler (one may open: it carries no force)."""
    return (np.array_equal(before[2], after[2]) and np.array_equal(before[0], after[0])
            and after[1] <= before[1])


def _fallback(packing, x0, net, ch, cl, res, history, status, rad, L, t0) -> Refinement:
    return Refinement(positions=frozen(np.array(packing.positions, dtype=float)),
                      positions_lo=frozen(FN.low_parts(packing)), residual=res,
                      residual_start=res,
                      history=frozen(np.array(history)), forces=frozen(ch),
                      forces_lo=frozen(cl), a=frozen(FN.bodies(net)[0]),
                      b=frozen(FN.bodies(net)[1]), pressure=FN.virial(x0, L, net, ch),
                      status=status, iterations=len(history) - 1,
                      seconds=time.perf_counter() - t0,
                      wall_loads=None if ch.size < net.size else FN.wall_loads(L, net, ch),
                      box=(float(L[0]), float(L[1])), source=packing)
