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
from typing import NamedTuple

import numpy as np

import packing._kernels_dd as KD
from packing.contacts import find_contacts, wall_distance
from packing.convergence import JamStatus, verdict
from packing.hessian import network_hessian
from packing.law import contact_sigma, force_exponents, law_energy
from packing.newton import _solve
from packing.packing import Box, Packing
from packing.validation import InputError, frozen, integer, pressure_pair, real

STALL_FACTOR = 0.5     # a step must cut the residual at least this much to count as progress
PATIENCE = 2           # steps without progress before the refinement stops
RATTLER_STEPS = 8      # rounds of moving the rattlers out of new overlaps, at most
CAGE_REACH = 0.05      # pairs within this gap of a caged rattler are watched (small diameters)
CAGE_GAP = 1e-12       # a caged rattler is moved out to this gap (rounding is ~1e-14)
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
        return _with_verdict(q, float(np.mean(self.forces)))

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


_NONE = np.zeros(0, dtype=np.int64)


class _Network(NamedTuple):
    """A contact network held fixed: the disk–disk backbone contacts (a, b, shift: the branch
    vector x_b + shift ∘ L − x_a), the rattler mask, and the disk–wall backbone contacts
    (their disk and wall, none in a periodic box)."""

    a: np.ndarray
    b: np.ndarray
    shift: np.ndarray
    rattler: np.ndarray
    wall_disk: np.ndarray = _NONE
    wall: np.ndarray = _NONE
    periodic: bool = True

    def copy(self) -> "_Network":
        """A copy with its own arrays."""
        return _Network(self.a.copy(), self.b.copy(), self.shift.copy(), self.rattler.copy(),
                        self.wall_disk.copy(), self.wall.copy(), self.periodic)

    @property
    def size(self) -> int:
        """Contacts held, walls included."""
        return self.a.size + self.wall_disk.size


def _boundary(net) -> str:
    return "periodic" if net.periodic else "walls"


def _network_of(c):
    """The network of contacts already found (:class:`Contacts`): its backbone's disk–disk
    contacts between distinct disks, its disk–wall contacts (walls), and its rattlers."""
    bb = np.asarray(c.backbone)
    a, b = np.asarray(c.a), np.asarray(c.b)
    keep = bb & (a != b) & (b >= 0)
    pairs = (np.ascontiguousarray(a[keep], dtype=np.int64),
             np.ascontiguousarray(b[keep], dtype=np.int64),
             np.ascontiguousarray(c.shift[keep], dtype=np.int64), np.array(c.rattler))
    if c.periodic:
        return _Network(*pairs)
    wall = bb & (b < 0)
    return _Network(*pairs, wall_disk=np.ascontiguousarray(a[wall], dtype=np.int64),
                    wall=np.ascontiguousarray(-1 - b[wall], dtype=np.int64), periodic=False)


def _state(xh, xl, rad, L, net, law):
    """The network's forces at (xh, xl) in double-double: (status, net forces rounded, contact
    forces hi, lo (the pairs, then the walls), residual max|F|/⟨f⟩ over the backbone, virial
    Σ f r rounded (the centre–wall distance h for a wall))."""
    a, b, shift, rattler = net.a, net.b, net.shift, net.rattler
    n, m = xh.shape[0], a.size
    fh, fl = np.empty((n, 2)), np.empty((n, 2))
    ch, cl = np.empty(m), np.empty(m)
    vir = np.empty(2)
    code = KD.net_forces(xh, xl, rad, L, a, b, shift, law[0], law[1], fh, fl, ch, cl, vir)
    virial = float(vir[0] + vir[1])
    if not net.periodic:
        wh, wl = np.empty(net.wall.size), np.empty(net.wall.size)
        load = np.empty((4, 2))
        code = max(code, KD.wall_forces(xh, xl, rad, L, net.wall_disk, net.wall, law[0],
                                        law[1], fh, fl, wh, wl, load))
        virial += float(np.sum(wh * wall_distance(xh, L, net.wall_disk, net.wall)))
        ch, cl = np.concatenate([ch, wh]), np.concatenate([cl, wl])
    net_f = fh + fl
    mean = float(np.mean(ch)) if ch.size else math.nan
    res = float(np.max(np.hypot(net_f[~rattler, 0], net_f[~rattler, 1]))) / mean \
        if ch.size else 0.0
    return code, net_f, ch, cl, res, virial


def _step(x, rad, L, net, law, force, contact_f, pressure=None, virial=0.0):
    """The Newton correction of the network, one backbone disk pinned in a periodic box (the
    translations): (Δx (n, 2), λ) with H (Δx, λ) = (F, p_v·2A − p_t·2A) for one common scale
    (``pressure`` p_t, ``virial`` Σ f r), H (Δx, λ_x, λ_y) = (F, W_aa − σ_aa A) for two
    (``pressure`` (σ_xx, σ_yy), ``virial`` (W_xx, W_yy)); λ = 0 at a fixed box (``pressure``
    None).  None where the Hessian is singular (a floppy network)."""
    import scipy.sparse.linalg as spla

    m = net.a.size
    walls = None if net.periodic else (net.wall_disk, net.wall, contact_f[m:], None)
    H = network_hessian(x, rad, L, net.a, net.b, net.shift, law, contact_f[:m],
                        pressure=pressure, walls=walls)
    free = np.flatnonzero(~net.rattler)
    dofs = np.column_stack([2 * free, 2 * free + 1]).ravel()
    if net.periodic:
        dofs = dofs[2:]                                      # pin the first disk
    grad = -force.ravel()
    nbox = 0
    if pressure is not None and np.isscalar(pressure):
        nbox = 1
        grad = np.append(grad, 2.0 * L[0] * L[1] * pressure - virial)
    elif pressure is not None:
        nbox = 2
        grad = np.append(grad, L[0] * L[1] * np.asarray(pressure) - np.asarray(virial))
    dofs = np.append(dofs, 2 * x.shape[0] + np.arange(nbox))
    sub = H[dofs][:, dofs].tocsc()
    sol, _ = _solve(spla, sub, grad[dofs], nbox=nbox)
    if sol is None:
        return None
    step = np.zeros(2 * x.shape[0] + max(nbox, 1))
    step[dofs] = sol
    u = step[:2 * x.shape[0]].reshape(-1, 2)
    return u, (step[-2:].copy() if nbox == 2 else float(step[-1]))


def _moved(xh, xl, L, step, lam):
    """The state after a Newton step, in place on (xh, xl): x ← (x + Δx) L'/L with the box
    L' = fl(L e^λ) a double, the reduced coordinates kept in double-double; returns L'."""
    KD.add_step(xh, xl, step)
    if np.isscalar(lam):
        if lam == 0.0:
            return L
        L_new = L * math.exp(lam)
    else:
        L_new = L * np.exp(lam)                      # one scale per axis (two pistons)
    KD.rescale(xh, xl, L, L_new)
    return L_new


def _virial(xh, L, net, ch):
    """(1/2A) Σ_c f_c r_c over the network (r_c = h for a wall contact), ``ch`` the forces of
    its contacts (pairs, then walls); NaN where there are none."""
    if ch.size == 0 or ch.size != net.size:
        return math.nan
    m = net.a.size
    d = xh[net.b] + net.shift * L - xh[net.a]
    w = float(np.sum(ch[m:] * wall_distance(xh, L, net.wall_disk, net.wall)))
    return (float(np.sum(ch[:m] * np.hypot(d[:, 0], d[:, 1]))) + w) / (2.0 * L[0] * L[1])


def _with_verdict(q, mean_force) -> Packing:
    """``q`` with its energy from its (double-double) contacts and the verdict of
    :func:`packing.convergence.verdict`, ``mean_force`` the ⟨f⟩ its residual is relative to."""
    c = q.contacts
    sigma = contact_sigma(c.a, c.b, q.radii)
    q = dataclasses.replace(q, energy=float(np.sum(law_energy(c.overlap, sigma,
                                                              q.contact_law))))
    status, message = verdict(q, mean_force)
    return q._judged(status, message)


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
        none = _Network(_NONE, _NONE, np.zeros((0, 2), np.int64), np.zeros(x0.shape[0], bool))
        return _fallback(packing, x0, none, np.zeros(0), np.zeros(0), math.nan, [math.nan],
                         RefineStatus.UNSUPPORTED, rad, L, t0)
    net = _network_of(find_contacts(x0, rad, tuple(L), packing.boundary))
    if net.size == 0:
        raise InputError("the packing has no backbone contact to refine")
    code, best, history, L_r = _refined(x0.copy(), _low_parts(packing), rad, L, net, law,
                                        target, max_iter, stress)
    if code != KD.OK:
        return _fallback(packing, x0, net, best[3], best[4], history[0], history,
                         RefineStatus.NETWORK_CHANGED, rad, L, t0)
    pairs = _pairs(x0, rad, L, net)
    status = RefineStatus.CONVERGED if best[0] <= target else RefineStatus.STALLED
    res, xh, xl, ch, cl = best
    _free_rattlers(xh, rad, L_r, net.rattler, _boundary(net))
    if not _kept(pairs, _pairs(xh, rad, L_r, net)):
        return _fallback(packing, x0, net, ch, cl, history[0], history,
                         RefineStatus.NETWORK_CHANGED, rad, L, t0)
    a, b = _bodies(net)
    return Refinement(positions=frozen(xh), positions_lo=frozen(xl), residual=res,
                      residual_start=history[0], history=frozen(np.array(history)),
                      forces=frozen(ch), forces_lo=frozen(cl), a=frozen(a), b=frozen(b),
                      pressure=_virial(xh, L_r, net, ch), status=status,
                      iterations=len(history) - 1, seconds=time.perf_counter() - t0,
                      wall_loads=_wall_loads(L_r, net, ch), box=(float(L_r[0]), float(L_r[1])),
                      stress_error=math.nan if stress is None else
                      _stress_error(xh, L_r, net, ch, stress), source=packing)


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
        code, best, steps = _polish(xh, xl, rad, L, net, law, target, max_iter)
        history += steps
        if stress is None or code != KD.OK or \
                _stress_error(best[1], L, net, best[3], stress) <= _tolerance(stress):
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
        code, force, ch, _, res, vir = _state(xh, xl, rad, L, net, law)
        history.append(res)
        if code != KD.OK or _stress_error(xh, L, net, ch, stress) <= tol:
            break
        virial = vir if net.periodic else _axis_virial(xh, L, net, ch)
        step = _step(xh, rad, L, net, law, force, ch, pressure=stress, virial=virial)
        if step is None:
            break
        L = _moved(xh, xl, L, *step)
    return code, L, history


def _axis_virial(xh, L, net, ch) -> np.ndarray:
    """(W_xx, W_yy): Σ_c f_c d_a²/r_c over the pairs plus Σ f h over the walls on axis a."""
    m = net.a.size
    d = xh[net.b] + net.shift * L - xh[net.a]
    r = np.hypot(d[:, 0], d[:, 1])
    w = np.array([np.sum(ch[:m] * d[:, 0] ** 2 / r), np.sum(ch[:m] * d[:, 1] ** 2 / r)])
    if not net.periodic:
        np.add.at(w, net.wall // 2, ch[m:] * wall_distance(xh, L, net.wall_disk, net.wall))
    return w


def _stress_error(xh, L, net, ch, stress) -> float:
    """max over the box scales of |σ/σ_target − 1|: p_v against p_t (one common scale), or
    each W_aa/A against σ_aa (two pistons)."""
    if np.isscalar(stress):
        return abs(_virial(xh, L, net, ch) / stress - 1.0)
    w = _axis_virial(xh, L, net, ch) / (L[0] * L[1])
    return float(np.max(np.abs(w / np.asarray(stress) - 1.0)))


def _bodies(net):
    """(a, b) of every contact of ``net`` in the order of its forces: the pairs, then the
    disk–wall contacts with b = −1 − w."""
    return (np.concatenate([net.a, net.wall_disk]),
            np.concatenate([net.b, -1 - net.wall]))


def _wall_loads(L, net, ch):
    """Load per length on each wall (left, right, bottom, top) from the contact forces ``ch``
    (pairs, then walls); None in a periodic box."""
    if net.periodic:
        return None
    load = np.zeros(4)
    np.add.at(load, net.wall, ch[net.a.size:])
    return frozen(load / np.array([L[1], L[1], L[0], L[0]]))


def _polish(xh, xl, rad, L, net, law, target, max_iter):
    """Newton steps at the fixed box from (xh, xl), in place, until max|F|/⟨f⟩ <= target,
    ``max_iter`` steps, or PATIENCE steps without progress: (status code, the best iterate
    (res, xh, xl, ch, cl), the residuals)."""
    code, force, ch, cl, res, _ = _state(xh, xl, rad, L, net, law)
    history = [res]
    best = (res, xh.copy(), xl.copy(), ch, cl)
    stale = 0
    while code == KD.OK and res > target and len(history) <= max_iter and stale < PATIENCE:
        step = _step(xh, rad, L, net, law, force, ch)
        if step is None:
            break
        KD.add_step(xh, xl, step[0])
        code, force, ch, cl, res, _ = _state(xh, xl, rad, L, net, law)
        history.append(res)
        stale = stale + 1 if res > STALL_FACTOR * best[0] else 0
        if code == KD.OK and res < best[0]:
            best = (res, xh.copy(), xl.copy(), ch, cl)
    return code, best, history


def _pairs(x, rad, L, net) -> tuple:
    """The contacts at positions x in the boundary of ``net``: (the backbone's sorted pair
    keys, the set of the other contacts' keys, the rattler mask); a wall w is body n + w."""
    c = find_contacts(x, rad, tuple(L), _boundary(net))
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


def _free_rattlers(xh, rad, L, rattler, boundary="periodic") -> None:
    """Move each rattler out of the overlaps the refined backbone made with it (or a wall),
    in place: by twice its overlap along each such contact's normal (a rattler carries no
    force, so this changes no balance), at most RATTLER_STEPS times.  A rattler pushed back and
    forth in a cage too narrow for it would see its overlaps grow round by round: where the
    largest overlap has grown past twice the first one, the last round is undone and the
    pushing stops (the caller finds the overlap left)."""
    if not rattler.any():
        return
    first, last = None, None
    for _ in range(RATTLER_STEPS):
        c = find_contacts(xh, rad, tuple(L), boundary)
        a, b = np.asarray(c.a), np.asarray(c.b)
        rb = (b >= 0) & rattler[np.maximum(b, 0)]
        hit = (rattler[a] | rb) & (a != b) & (np.asarray(c.overlap) > 0)
        if not hit.any():
            return
        worst = float(np.max(np.asarray(c.overlap)[hit]))
        first = worst if first is None else first
        if worst > 2.0 * first:
            xh -= last
            break
        a, b, rb = a[hit], b[hit], rb[hit]
        # twice the overlap: out to a gap as wide as the overlap was (an exact push would
        # leave the pair touching to rounding half the time)
        push = 2.0 * np.asarray(c.overlap)[hit][:, None] * np.asarray(c.normal)[hit]
        both = rattler[a] & rb
        share = np.where(both, 0.5, 1.0)[:, None] * push
        move = np.zeros_like(xh)
        np.add.at(move, a[rattler[a]], -share[rattler[a]])
        np.add.at(move, b[rb], share[rb])
        xh += move
        last = move
    _relax_caged(xh, rad, L, rattler, boundary)


#: gradient steps of :func:`_relax_caged`, at most, and their step and momentum
CAGE_STEPS, CAGE_STEP, CAGE_MOMENTUM = 4000, 0.25, 0.9


def _relax_caged(xh, rad, L, rattler, boundary="periodic") -> None:
    """Rattlers that pushing along their normals left overlapping: move them (the others held)
    down the overlap energy ½ Σ (δ + PUSH)² of their contacts by gradient steps with momentum,
    in place, until none overlaps.  Pushing cannot leave a cage sideways; this can, where the
    cage has room.  Pairs are those within CAGE_REACH of touching at the start; with walls a
    rattler is also held CAGE_GAP inside them after every step."""
    c = find_contacts(xh, rad, tuple(L), boundary, gap_tol=CAGE_REACH)
    a, b = np.asarray(c.a), np.asarray(c.b)
    rb = (b >= 0) & rattler[np.maximum(b, 0)]
    hit = (rattler[a] | rb) & (a != b) & (np.asarray(c.overlap) > 0)
    if not hit.any():
        return
    stuck = np.zeros(rattler.size, dtype=bool)
    stuck[a[hit][rattler[a[hit]]]] = True
    stuck[b[hit][rb[hit]]] = True
    near = (stuck[a] | ((b >= 0) & stuck[np.maximum(b, 0)])) & (a != b) & (b >= 0)
    a, b, shift = a[near], b[near], np.asarray(c.shift)[near] * L
    sig = rad[a] + rad[b]
    inside = (rad + CAGE_GAP)[stuck, None], L - (rad + CAGE_GAP)[stuck, None]
    vel = np.zeros_like(xh)
    for _ in range(CAGE_STEPS):
        if boundary == "walls":
            xh[stuck] = np.clip(xh[stuck], *inside)
        d = xh[b] + shift - xh[a]
        r = np.hypot(d[:, 0], d[:, 1])
        over = sig + CAGE_GAP - r
        on = over > 0
        if not on.any():
            return
        f = (over * on / r)[:, None] * d               # pushes b away from a
        g = np.zeros_like(xh)
        np.add.at(g, b, f)
        np.add.at(g, a, -f)
        g[~stuck] = 0.0
        vel = CAGE_MOMENTUM * vel + CAGE_STEP * g
        xh += vel


def _low_parts(packing) -> np.ndarray:
    """A copy of a packing's low parts of its centres (zeros where it has none)."""
    if packing.positions_lo is None:
        return np.zeros((packing.n, 2))
    return np.array(packing.positions_lo, dtype=float)


def _fallback(packing, x0, net, ch, cl, res, history, status, rad, L, t0) -> Refinement:
    return Refinement(positions=frozen(np.array(packing.positions, dtype=float)),
                      positions_lo=frozen(_low_parts(packing)), residual=res,
                      residual_start=res,
                      history=frozen(np.array(history)), forces=frozen(ch),
                      forces_lo=frozen(cl), a=frozen(_bodies(net)[0]),
                      b=frozen(_bodies(net)[1]), pressure=_virial(x0, L, net, ch),
                      status=status, iterations=len(history) - 1,
                      seconds=time.perf_counter() - t0,
                      wall_loads=None if ch.size < net.size else _wall_loads(L, net, ch),
                      box=(float(L[0]), float(L[1])), source=packing)
