"""Decompression below the double-precision floor: a jammed packing taken down in pressure on
its own contact network, in double-double, to a chosen pressure or to exactly one state of
self-stress (docs/physics.md §3, "Decompression in double-double").

FIRE cannot jam at pressures where its residual, ε L/δ, reaches the weakest contact force
(:mod:`packing.convergence`): there it leaves packings a contact or more short of isostatic.
Decompression starts instead from a packing jammed where double precision resolves it, and
lowers the target pressure by rungs of a factor ``10**(-1/rungs_per_decade)``.  At each rung the
positions (double-double, :mod:`packing._kernels_dd`) and the box scales (one common scale in a
periodic box; between walls the two pistons, each at p_t) follow Newton's method on the
enthalpy ℋ = U + p_t A of the network (:func:`packing._fixed_network.newton_step`): the first
step from the rung above is the network's linear response to the change of pressure.
Disk–wall contacts are contacts of the network like the pairs.
The network is an active set:

* a contact whose force reaches zero **opens**: the rung that finds it in tension is shortened
  to the secant's estimate of where its force vanishes (docs/physics.md (3.14)), and there it
  is removed and the rung solved again;
* a disk left with too few contacts to be held (the zero-load rule of
  :func:`packing.find_contacts`) becomes a **rattler**: its contacts leave the network and it is
  moved out of its overlaps;
* two backbone disks whose overlap (in double-double) appears **close** a new contact.

The box is a double (its low part would be lost in every file), and each rounding of it
unbalances the disks by about ε σ/δ: a rung's Newton steps move the box until |p/p_t − 1| is
at that level, then the positions alone at that box until max|F|/⟨f⟩ <= ``RUNG_RESIDUAL``.
The last rung is refined at its box (:func:`packing.refine`'s loop) to the target residual.
The result is a :class:`packing.Packing` that carries its low parts (``positions_lo``), judged
by the same verdict as a jam (:func:`packing.convergence.verdict`) on contacts found in
double-double.  Where the network cannot go on (it would rearrange: ``UNJAMMED``), a rung does
not settle (``STALLED``) or a rattler stays squeezed in its cage (``RATTLERS``), the packing
itself comes back unchanged, with the last rung settled (``Decompression.last_settled``; for
``RATTLERS`` the last rung before the one that caged the rattler).

The same rung, at the pressure FIRE was asked for, settles a packing FIRE left at its own
double-precision floor short of its tolerances (``_settle_fire_stop``): this is how a
``double-double`` jam goes on where FIRE's stage, or a rearrangement, ends within a decade or
two of that floor.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from dataclasses import dataclass

import numpy as np

import packing._kernels_dd as KD
from packing import _fixed_network as FN
from packing import _kernels as K
from packing import refinement as R
from packing.contacts import WALL_NAMES, WALL_NORMALS, find_contacts, isostatic_count
from packing.convergence import JamStatus
from packing.law import force_exponents
from packing.packing import Box, JamStage, Packing
from packing.validation import InputError, frozen, integer, real

#: a rung is settled when max|F|/⟨f⟩ is below this and |p_v/p_t − 1| below
#: :func:`packing.refinement.stress_tolerance` (the last rung is then refined at its box to
#: the target); the box's own rounding sets |p_v/p_t − 1| ~ ε σ/δ
RUNG_RESIDUAL = 1e-12
#: what _newton says when the network's Hessian is singular
SINGULAR = "the network's Hessian is singular (floppy)"
#: rungs per decade of pressure (default of :func:`decompress`)
RUNGS_PER_DECADE = 2
#: Newton steps per solve of a rung, at most
RUNG_STEPS = 12
#: a contact opens where its force has fallen to a tension below EVENT_TOL ⟨f⟩: the rung that
#: found it in a larger tension is shortened to the secant's estimate of where its force is 0,
#: overshot by EVENT_OVERSHOOT of the rung (an isostatic network amplifies the force it loses
#: by 1/p: it must open where that force is ~0)
EVENT_TOL = 1e-9
EVENT_OVERSHOOT = 1e-6
#: a rung this short (decades), or the EVENT_TRIES-th secant at one event, opens its contact in
#: tension whatever its force (where the pressure is not resolved finely enough to reach
#: EVENT_TOL)
MIN_STEP = 1e-9
EVENT_TRIES = 8
#: changes of the network (contacts opened, closed; rattlers) at one rung, at most
MAX_CHANGES = 64
#: lowest pressure of an isostatic decompression by default: the box, a double, sets p to about
#: 4 ε/p_t ~ 1e-3 of itself there (overlaps still carry ~log10(p/ε_dd) ~ 19 digits)
LOWEST_PRESSURE = 1e-12


class DecompressStatus(enum.Enum):
    """How :func:`decompress` ended (``Decompression.status``; ``message`` in words)."""

    #: the target pressure was reached on a rigid network
    REACHED = "reached"
    #: ``isostatic=True``: the network reached excess 0 (one state of self-stress)
    ISOSTATIC = "isostatic"
    #: ``isostatic=True``: the lowest pressure was reached with contacts in excess
    NOT_ISOSTATIC = "not_isostatic"
    #: the network became floppy (a contact opened with no contact in excess): it unjammed
    UNJAMMED = "unjammed"
    #: a rung's Newton iteration did not settle, or its network kept changing
    STALLED = "stalled"
    #: a rattler could not be moved out of the overlaps the backbone made with it
    RATTLERS = "rattlers"
    #: walls, pistons, gravity, or a packing that is not a converged jam
    UNSUPPORTED = "unsupported"


@dataclass(frozen=True, eq=False)
class Decompression:
    """A packing decompressed in double-double (:func:`decompress`).

    Attributes
    ----------
    packing : packing.Packing
        The decompressed packing (``positions_lo`` set, ``stages`` one per rung, its verdict
        from double-double contacts), or the input packing itself, unchanged, where the
        decompression failed.
    status : DecompressStatus
    pressures : (k,) ndarray
        Target pressure of each rung settled.
    excess : (k,) ndarray of int64
        N_c − N_iso of the network at each rung settled.
    opened, closed : (k,) ndarray of int64
        Contacts opened and closed at each rung.
    residual : float
        max|F|/⟨f⟩ over the backbone in double-double at the end.
    steps : int
        Newton steps in all.
    seconds : float
    detail : str
        What stopped a failed decompression ('' otherwise).
    last_settled : packing.Packing or None
        Where a decompression failed after settling some rung: the packing at the last rung
        settled (double-double, judged; at ``pressures[-1]``, not refined to the target), from
        which a rearrangement can be sought (:func:`packing.jam` with ``positions``).  For
        ``RATTLERS``, the last rung before the one that first caged a rattler (``pressures``
        and the counts end there too).  None otherwise.
    failed_at : float
        The target pressure of the rung that failed, for ``RATTLERS`` the rung that first caged
        the rattler (NaN where none did).
    """

    packing: Packing
    status: DecompressStatus
    pressures: np.ndarray
    excess: np.ndarray
    opened: np.ndarray
    closed: np.ndarray
    residual: float
    steps: int
    seconds: float
    detail: str = ""
    last_settled: Packing | None = None
    failed_at: float = math.nan

    @property
    def converged(self) -> bool:
        """Whether the target was reached and the packing is a converged jam there."""
        return (self.status in (DecompressStatus.REACHED, DecompressStatus.ISOSTATIC)
                and self.packing.converged)

    @property
    def message(self) -> str:
        """The status in words."""
        at = (f"p = {self.pressures[-1]:.3g}, excess {int(self.excess[-1])}, max|F|/<f> "
              f"{self.residual:.2g}" if self.pressures.size else "")
        return {DecompressStatus.REACHED: f"reached {at}",
                DecompressStatus.ISOSTATIC: f"isostatic at {at}",
                DecompressStatus.NOT_ISOSTATIC: f"not isostatic down to {at}",
                DecompressStatus.UNJAMMED: f"unjammed: {self.detail}",
                DecompressStatus.STALLED: f"stalled: {self.detail}",
                DecompressStatus.RATTLERS: f"rattlers: {self.detail}",
                DecompressStatus.UNSUPPORTED: f"unsupported: {self.detail}",
                }[self.status]


@dataclass
class _Run:
    """The state of a decompression: double-double positions, the box, the network."""

    xh: np.ndarray
    xl: np.ndarray
    L: np.ndarray
    rad: np.ndarray
    law: tuple
    net: FN.Network
    steps: int = 0

    def copy(self) -> "_Run":
        return dataclasses.replace(self, xh=self.xh.copy(), xl=self.xl.copy(), L=self.L.copy(),
                                   net=self.net.copy())


def decompress(packing, pressure, *, isostatic=False, rungs_per_decade=RUNGS_PER_DECADE,
               target=1e-20, lowest=LOWEST_PRESSURE) -> Decompression:
    """Decompress a jammed packing in double-double on its contact network.

    Parameters
    ----------
    packing : packing.Packing
        A converged jam without gravity (``packing.converged``), at a pressure above
        ``pressure``: periodic (the box scaled to p_t), or between walls (both pistons moved
        to p_t; the isostatic count has their two rows).
    pressure : float
        The target pressure p_t (the scene's units), below the packing's.
    isostatic : bool
        Go on below ``pressure`` until the network has excess 0, one state of self-stress
        (down to ``lowest``; default False).
    rungs_per_decade : int
        Rungs per decade of pressure (>= 1, default 2).
    target : float
        max|F|/⟨f⟩ the last rung is refined to at its box, in (0, 1) (default 1e-20).
    lowest : float
        Lowest pressure of an ``isostatic`` decompression, or ``pressure`` where that is lower
        (default 1e-12, where the box in double sets p to ~1e-3 of itself).

    Returns
    -------
    Decompression
        With the decompressed packing, or the input packing unchanged and why not.

    Raises
    ------
    InputError
        ``packing`` is not a Packing; ``pressure`` is not positive or not below the packing's;
        an option out of range.
    """
    t0 = time.perf_counter()
    if not isinstance(packing, Packing):
        raise InputError(f"packing must be a packing.Packing, got {type(packing).__name__}")
    pressure = real("pressure", pressure, positive=True)
    if not pressure < packing.pressure:
        raise InputError(f"pressure must be below the packing's {packing.pressure:.6g}, got "
                         f"{pressure!r}")
    rungs_per_decade = integer("rungs_per_decade", rungs_per_decade, minimum=1, maximum=100)
    target = real("target", target, positive=True, maximum=1.0)
    lowest = min(real("lowest", lowest, positive=True), pressure)
    why = _unsupported(packing)
    if why:
        return _failed(packing, DecompressStatus.UNSUPPORTED, why, [], t0)
    run = _start(packing)
    p_cur, rungs, status = float(packing.pressure), [], DecompressStatus.REACHED
    full = step = 1.0 / rungs_per_decade          # the rung, in decades
    tries, caged, event, idle = 0, None, None, 0
    while True:
        status = _done(p_cur, pressure, lowest, isostatic, rungs)
        if status is not None:
            break
        p_t = max(p_cur * 10.0 ** (-step), pressure if p_cur > _ABOVE * pressure else lowest)
        saved, t1 = run.copy(), time.perf_counter()
        settled = _settle(run, p_t, may_open=step <= _finest(p_cur) or tries >= EVENT_TRIES,
                          event=event)
        if isinstance(settled, _Tension):     # a contact opened inside the rung: locate it
            step = _event_step(saved, settled, p_cur, p_t)
            run, tries, event = saved, tries + 1, settled
            continue
        if isinstance(settled, tuple):
            return _failed(packing, *settled, rungs, t0, last=saved, at=p_t)
        rungs.append(dict(settled, pressure=p_t, seconds=time.perf_counter() - t1))
        if caged is None and _stuck_rattler(run):    # the first rung to cage a rattler
            caged = (saved, len(rungs) - 1, p_t)
        idle = idle + 1 if settled["steps"] == 0 and settled["opened"] == 0 else 0
        if idle > EVENT_TRIES:                       # a guard: rungs that change nothing
            return _failed(packing, DecompressStatus.STALLED,
                           f"at p_t = {p_t:.3g}: {idle} rungs in a row changed nothing",
                           rungs, t0, last=saved, at=p_t)
        p_cur = p_t
        step, tries, event = _after_rung(run, event, p_cur, full, tries)
    return _finish(packing, run, rungs, status, target, t0, caged)


def _after_rung(run, event, p_cur, full, tries):
    """(step, tries, event) of the rung after one settled at p_cur: a full rung, or, where
    the rung was shortened to open ``event`` and it is still in the network (the secant
    landed short of its zero: forces are not linear in p), the secant again from here to
    where it was found, with that tension halved (the Illinois rule: a secant kept on one
    side of a root would creep towards it and never cross)."""
    if event is None or event.index_in(run.net) is None or not event.at < p_cur:
        return full, 0, None
    event = dataclasses.replace(event, force=0.5 * event.force)
    return _event_step(run, event, p_cur, event.at), tries + 1, event


def _finest(p) -> float:
    """The shortest rung (decades) that changes the state at pressure p: MIN_STEP, or the
    rung's pressure tolerance where that is coarser (a rung within it takes no Newton step,
    so a contact located closer than that must be opened where it is)."""
    return max(MIN_STEP, _pressure_tol(p) / math.log(10.0))


def _settle_fire_stop(packing, pressure=None, target=1e-20) -> Decompression:
    """Settle in double-double a packing FIRE stopped, at ``pressure`` (default the
    pressure FIRE was asked for): one rung of :func:`decompress` there on the packing's own
    contacts, contacts in tension opened as found, then refined to ``target`` and judged by
    the verdict.  For a stop at FIRE's double-precision floor short of its tolerances
    (``JamStatus.FLOOR``, ``STAGNATED`` or ``RESIDUAL``), and for one FIRE made at or below
    the target of a decompression.  ``REACHED`` with the settled packing, or the packing
    unchanged and why not."""
    t0 = time.perf_counter()
    why = _unsupported(packing, converged=False)
    if not why and pressure is None and packing.scene is None:
        why = "a FIRE stop without its scene names no pressure to settle at"
    if why:
        return _failed(packing, DecompressStatus.UNSUPPORTED, why, [], t0)
    p_t = float(packing.scene.pressure if pressure is None else pressure)
    run = _start(packing)
    settled = _settle(run, p_t, may_open=True)
    if isinstance(settled, tuple):
        return _failed(packing, *settled, [], t0, at=p_t)
    rungs = [dict(settled, pressure=p_t, seconds=time.perf_counter() - t0)]
    return _finish(packing, run, rungs, DecompressStatus.REACHED, target, t0)


def _event_step(saved, tension, p_cur, p_t) -> float:
    """The rung, in decades, that lands on the pressure where the contact in tension at p_t
    opens: the secant between its force at p_cur and at p_t (forces are nearly linear in p
    over a rung), a hair beyond so that it opens there; half the rung where the secant
    fails, or where the contact was closed inside the rung (it has no force at p_cur)."""
    step = math.log10(p_cur / p_t)
    i = tension.index_in(saved.net)
    if i is None:
        return step / 2.0
    f_cur = _forces(saved)[i]
    if not (f_cur > 0.0 and tension.force < 0.0):
        return step / 2.0
    p_s = p_cur + (p_t - p_cur) * f_cur / (f_cur - tension.force)
    return min(max(math.log10(p_cur / p_s) * (1.0 + EVENT_OVERSHOOT), MIN_STEP * 1e-6),
               step / 2.0 if p_s <= p_t else step)


#: a pressure within this factor above the target counts as at it
_ABOVE = 1.0 + 1e-12


def _done(p_cur, pressure, lowest, isostatic, rungs):
    """The status the decompression ends with at p_cur, or None to go on."""
    at_target = p_cur <= _ABOVE * pressure
    if not at_target:
        return None
    if not isostatic:
        return DecompressStatus.REACHED
    if rungs and rungs[-1]["excess"] == 0:
        return DecompressStatus.ISOSTATIC
    if p_cur <= _ABOVE * lowest:
        return DecompressStatus.NOT_ISOSTATIC
    return None


def _unsupported(p, *, converged=True) -> str:
    """Why the decompression cannot hold packing ``p`` ('' where it can); a packing that is not
    a converged jam only where ``converged``."""
    if p.gravity != 0.0:
        return "decompression holds packings without gravity (periodic or walled)"
    if p.scene is not None and p.scene.stress_ratio != 1.0:
        return "decompression holds an isotropic pressure"
    if converged and not p.converged:
        return f"the packing is not a converged jam ({p.message})"
    return ""


def _start(p) -> _Run:
    x = np.array(p.positions, dtype=float)
    lo = FN.low_parts(p)
    rad = np.asarray(p.radii, dtype=float)
    L = np.array([p.box.Lx, p.box.Ly], dtype=float)
    net = FN.network_of(p.contacts)
    return _Run(xh=x, xl=lo, L=L, rad=rad, law=force_exponents(p.contact_law), net=net)


def _excess(net) -> int:
    """Contacts beyond the isostatic count: periodic, one pressure row; walls, the two
    pistons' rows (:func:`packing.contacts.isostatic_count`)."""
    return int(net.size - isostatic_count(int(np.count_nonzero(~net.rattler)), net.periodic,
                                          1 if net.periodic else 2))


def _tension(net, i, force, p_t) -> "_Tension":
    """Contact ``i`` of ``net`` (pairs, then walls) found in tension ``force`` at p_t."""
    if i < net.a.size:
        return _Tension(a=int(net.a[i]), b=int(net.b[i]),
                        shift=(int(net.shift[i, 0]), int(net.shift[i, 1])), force=force, at=p_t)
    k = i - net.a.size
    return _Tension(a=int(net.wall_disk[k]), b=int(-1 - net.wall[k]), shift=(0, 0), force=force,
                    at=p_t)


@dataclass(frozen=True)
class _Tension:
    """A contact found in a tension (its force) beyond EVENT_TOL: its disks and image, which
    name it in any network (the rung may have closed contacts before it was found)."""

    a: int
    b: int
    shift: tuple
    force: float
    #: the rung's target pressure where it was found
    at: float = math.nan

    def index_in(self, net):
        """Its index in the network ``net`` (pairs, then disk–wall contacts, b = −1 − w), or
        None where ``net`` does not hold it."""
        if self.b < 0:
            hit = np.flatnonzero((net.wall_disk == self.a) & (net.wall == -1 - self.b))
            return int(net.a.size + hit[0]) if hit.size else None
        a, b, shift = net.a, net.b, net.shift
        hit = np.flatnonzero((a == self.a) & (b == self.b) & (shift[:, 0] == self.shift[0])
                             & (shift[:, 1] == self.shift[1]))
        return int(hit[0]) if hit.size else None


def _settle(run, p_t, *, may_open, event=None):
    """Settle one rung: Newton on the network, then its changes, until none is left.  A dict
    of the rung's numbers; a :class:`_Tension` where a contact's tension exceeds EVENT_TOL ⟨f⟩
    (unless ``may_open``); or (status, why) where the rung cannot be settled.  ``event``: the
    contact whose zero this rung was shortened to reach; with ``may_open`` it opens here if
    its force is within EVENT_TOL ⟨f⟩ of zero, in tension or not (the rung may be too short
    for the pressure to move it across)."""
    opened, closed, steps = set(), 0, 0
    for _ in range(MAX_CHANGES):
        why, done = _newton(run, p_t)
        steps += done
        if why:
            status = (DecompressStatus.UNJAMMED if why == SINGULAR and opened
                      else DecompressStatus.STALLED)
            return status, f"at p_t = {p_t:.3g}: {why}"
        f = _forces(run)
        i = None if event is None or not may_open else event.index_in(run.net)
        if i is not None and f[i] <= EVENT_TOL * float(np.mean(f)):
            event = None                            # it opens here, once
        else:
            i = int(np.argmin(f)) if f.size and f.min() < 0.0 else None
            if i is not None and not may_open and f[i] < -EVENT_TOL * float(np.mean(f)):
                return _tension(run.net, i, float(f[i]), p_t)
        if i is not None:
            opened.add(_open_one(run, i))
            if _excess(run.net) < 0:
                return DecompressStatus.UNJAMMED, (
                    f"at p_t = {p_t:.3g}: a contact opened with none in excess "
                    f"(excess {_excess(run.net)})")
            continue
        new = _close_new(run)
        if new & opened:
            k = min(new & opened)
            return DecompressStatus.UNJAMMED, (
                f"at p_t = {p_t:.3g}: the contact of {_named(k, run.xh.shape[0])} reached zero "
                f"force, and without it the network is not in equilibrium (the pair overlaps "
                f"again): the packing rearranges here")
        if new:
            closed += len(new)
            continue
        return dict(excess=_excess(run.net), opened=len(opened), closed=closed, steps=steps,
                    contacts=int(run.net.size))
    return DecompressStatus.STALLED, f"at p_t = {p_t:.3g}: the network kept changing"


def _newton(run, p_t) -> tuple[str, int]:
    """Settle the rung at p_t on the network: Newton steps with the box until |p/p_t − 1| is
    within :func:`_pressure_tol`, then at that box until max|F|/⟨f⟩ <= RUNG_RESIDUAL (each
    box step rounds L to a double, which unbalances the disks by ~ε σ/δ).  ('', steps) or
    (why, steps)."""
    ptol = _pressure_tol(p_t)
    steps = 0
    periodic = run.net.periodic
    stress = p_t if periodic else (p_t, p_t)          # walls: both pistons at p_t
    for box in (True, False):
        for it in range(RUNG_STEPS + 1):
            _, force, ch, _, res, vir = FN.state(run.xh, run.xl, run.rad, run.L, run.net,
                                                 run.law)
            prel = (abs(vir / (2.0 * run.L[0] * run.L[1] * p_t) - 1.0) if periodic
                    else FN.stress_error(run.xh, run.L, run.net, ch, stress))
            if (prel <= ptol) if box else (res <= RUNG_RESIDUAL):
                break
            if it == RUNG_STEPS:
                return (f"{RUNG_STEPS} Newton steps {'with' if box else 'at'} the box left "
                        f"max|F|/<f> = {res:.2g}, |p/p_t - 1| = {prel:.2g}"), steps
            virial = vir if periodic else FN.axis_virial(run.xh, run.L, run.net, ch)
            step = FN.newton_step(run.xh, run.rad, run.L, run.net, run.law, force, ch,
                           stress if box else None, virial)
            if step is None:
                return SINGULAR, steps
            run.L = FN.moved(run.xh, run.xl, run.L, *step)
            run.steps += 1
            steps += 1
    return "", steps


def _pressure_tol(p_t) -> float:
    """|p/p_t − 1| a rung settles to (:func:`packing.refinement.stress_tolerance`)."""
    return R.stress_tolerance(p_t)


def _forces(run) -> np.ndarray:
    return FN.state(run.xh, run.xl, run.rad, run.L, run.net, run.law)[2]


def _key(run, a, b):
    """One integer per contact: min·n + max for a pair, −1 − (4·disk + w) for disk–wall
    contact with wall w (:func:`_named` reads it)."""
    n = run.xh.shape[0]
    a, b = np.asarray(a), np.asarray(b)
    return np.where(b >= 0, np.minimum(a, b) * n + np.maximum(a, b), -1 - (4 * a + (-1 - b)))


def _named(k, n) -> str:
    """The contact of key ``k`` (:func:`_key`) in words."""
    if k < 0:
        disk, wall = divmod(-1 - k, 4)
        return f"disk {disk} and the {WALL_NAMES[wall]} wall"
    return f"disks {k // n} and {k % n}"


def _open_one(run, i) -> int:
    """Remove contact ``i`` of the network (the one in the largest tension; pairs first, then
    the disk–wall contacts), and the rattlers it leaves; its key (:func:`_key`)."""
    a, b = FN.bodies(run.net)
    keep = np.ones(a.size, dtype=bool)
    keep[i] = False
    key = int(_key(run, a[i], b[i]))
    _restrict(run, keep)
    return key


def _restrict(run, keep) -> None:
    """Keep the network's contacts ``keep`` (pairs, then walls); disks no longer held become
    rattlers (their contacts leave, they are moved out of their overlaps)."""
    net = run.net
    m = net.a.size
    a, b, shift, rattler = net.a[keep[:m]], net.b[keep[:m]], net.shift[keep[:m]], net.rattler
    wd, ww = net.wall_disk[keep[m:]], net.wall[keep[m:]]
    while True:
        normal = np.concatenate([_normals(run, a, b, shift), WALL_NORMALS[ww]])
        loose, _ = K.rattler_mask(run.xh.shape[0], np.concatenate([a, wd]),
                                  np.concatenate([b, -1 - ww]), np.ascontiguousarray(normal))
        new = loose & ~rattler
        rattler = rattler | loose
        if not new.any():
            break
        stay = ~rattler[a] & ~rattler[b]
        a, b, shift = a[stay], b[stay], shift[stay]
        wd, ww = wd[~rattler[wd]], ww[~rattler[wd]]
    run.net = net._replace(a=np.ascontiguousarray(a), b=np.ascontiguousarray(b),
                           shift=np.ascontiguousarray(shift), rattler=rattler,
                           wall_disk=np.ascontiguousarray(wd), wall=np.ascontiguousarray(ww))
    FN.free_rattlers(run.xh, run.rad, run.L, rattler, FN.boundary(run.net))


def _normals(run, a, b, shift):
    d = run.xh[b] + shift * run.L - run.xh[a]
    return np.ascontiguousarray(d / np.hypot(d[:, 0], d[:, 1])[:, None])


def _close_new(run) -> set:
    """Add the backbone contacts (pairs, and disk–wall contacts with walls) that overlap in
    double-double and are not in the network; push the rattlers out of any overlap.  The
    keys added."""
    net = run.net
    FN.free_rattlers(run.xh, run.rad, run.L, net.rattler, FN.boundary(net))
    c = _dd_contacts(run)
    a, b = FN.bodies(net)
    keys = set(_key(run, a, b).tolist())
    ca, cb = np.asarray(c.a), np.asarray(c.b)
    ck = _key(run, ca, cb)
    held = ~net.rattler[ca] & ((cb < 0) | ~net.rattler[np.maximum(cb, 0)])
    new = np.array([k not in keys for k in ck.tolist()], dtype=bool) & (ca != cb) & held
    if not new.any():
        return set()
    pair, wall = new & (cb >= 0), new & (cb < 0)
    image = _images(run, ca[pair], cb[pair], np.asarray(c.shift)[pair])
    run.net = net._replace(a=np.concatenate([net.a, ca[pair]]),
                           b=np.concatenate([net.b, cb[pair]]),
                           shift=np.concatenate([net.shift, image]),
                           wall_disk=np.concatenate([net.wall_disk, ca[wall]]),
                           wall=np.concatenate([net.wall, -1 - cb[wall]]))
    return set(ck[new].tolist())


def _dd_contacts(run):
    """find_contacts on the run's double-double positions (wrapped into a periodic box)."""
    if not run.net.periodic:
        return find_contacts(run.xh, run.rad, tuple(run.L), "walls", positions_lo=run.xl)
    xh, xl = run.xh.copy(), run.xl.copy()
    KD.wrap(xh, xl, run.L, np.empty(xh.shape, dtype=np.int64))
    return find_contacts(xh, run.rad, tuple(run.L), "periodic", positions_lo=xl)


def _images(run, a, b, shift_wrapped):
    """The periodic images of pairs found on wrapped positions, for the run's unwrapped ones
    (with walls the positions are not wrapped: the shifts as found)."""
    if not run.net.periodic:
        return np.ascontiguousarray(shift_wrapped)
    wrap = np.empty(run.xh.shape, dtype=np.int64)
    KD.wrap(run.xh.copy(), run.xl.copy(), run.L, wrap)
    return np.ascontiguousarray(shift_wrapped - wrap[b] + wrap[a])


def _finish(packing, run, rungs, status, target, t0, caged=None) -> Decompression:
    """Refine the last rung at its box, wrap, judge; the Decompression.  Where a rattler is
    still caged at the end, ``caged`` (the run before the first rung that caged one, that
    rung's index and pressure) is the last state settled and the pressure that failed: a
    rearrangement is sought from there, before the cage closed."""
    _, best, history = FN.polish(run.xh, run.xl, run.rad, run.L, run.net, run.law, target,
                                 R.MAX_ITER)
    run.xh, run.xl = best[1], best[2]
    run.steps += len(history) - 1
    FN.free_rattlers(run.xh, run.rad, run.L, run.net.rattler, FN.boundary(run.net))
    stuck = _stuck_rattler(run)
    if stuck and caged is not None:
        saved, k, p_caged = caged
        return _failed(packing, DecompressStatus.RATTLERS,
                       f"{stuck}; caged from p = {p_caged:.3g}", rungs[:k], t0, last=saved,
                       at=p_caged)
    if stuck:
        return _failed(packing, DecompressStatus.RATTLERS, stuck, rungs, t0, last=run,
                       at=rungs[-1]["pressure"])
    q, res = _settled_packing(packing, run, rungs, t0)
    return Decompression(packing=q, status=status, residual=res, steps=run.steps,
                         seconds=time.perf_counter() - t0, **_record(rungs))


def _stuck_rattler(run) -> str:
    """'' where no rattler overlaps a disk at the end; else which one, and by how much (a
    rattler squeezed between backbone disks that moved toward each other: pushing it out along
    its normals cannot free it)."""
    c = _dd_contacts(run)
    a, b, rattler = np.asarray(c.a), np.asarray(c.b), run.net.rattler
    hit = (rattler[a] | rattler[np.maximum(b, 0)]) & (a != b) & (b >= 0) \
        & (np.asarray(c.overlap) > 0)
    if not hit.any():
        return ""
    k = int(np.flatnonzero(hit)[np.argmax(np.asarray(c.overlap)[hit])])
    r = int(a[k] if rattler[a[k]] else b[k])
    return (f"rattler {r} overlaps disk {int(b[k] if r == a[k] else a[k])} by "
            f"{float(c.overlap[k]):.2g} at the end ({int(np.count_nonzero(hit))} such contact(s)): "
            f"it could not be moved out of its cage")


def _record(rungs) -> dict:
    arr = {key: frozen(np.array([r[key] for r in rungs], dtype=np.int64))
           for key in ("excess", "opened", "closed")}
    return dict(pressures=frozen(np.array([r["pressure"] for r in rungs])), **arr)


def _settled_packing(packing, run, rungs, t0):
    """(the Packing of the run's state, wrapped and judged; its max|F|/⟨f⟩)."""
    _, _, ch, _, res, vir = FN.state(run.xh, run.xl, run.rad, run.L, run.net, run.law)
    run = run.copy()
    if run.net.periodic:
        KD.wrap(run.xh, run.xl, run.L, np.empty(run.xh.shape, dtype=np.int64))
    return _packing(packing, run, rungs, res, vir, ch, t0), res


def _packing(packing, run, rungs, res, vir, ch, t0) -> Packing:
    """The decompressed Packing, with its verdict (contacts in double-double)."""
    p_t = rungs[-1]["pressure"]
    scene = None if packing.scene is None else packing.scene.replace(pressure=p_t)
    stages = tuple(JamStage(pressure=r["pressure"], steps=r["steps"], seconds=r["seconds"],
                            contacts=r["contacts"], residual=math.nan, status="settled")
                   for r in rungs)
    q = dataclasses.replace(
        packing, positions=frozen(run.xh.copy()), positions_lo=frozen(run.xl.copy()),
        box=Box(float(run.L[0]), float(run.L[1])), scene=scene,
        pressure=vir / (2.0 * run.L[0] * run.L[1]), residual=res,
        steps=packing.steps, seconds=packing.seconds + time.perf_counter() - t0,
        stages=packing.stages + stages, status=JamStatus.IMPORTED, message="decompressed",
        wall_loads=FN.wall_loads(run.L, run.net, ch))
    return FN.with_verdict(q, float(np.mean(ch)))


def _failed(packing, status, why, rungs, t0, last=None, at=math.nan) -> Decompression:
    """The packing itself, bitwise, and why; ``last`` the run at the last rung settled, ``at``
    the pressure of the rung that failed."""
    settled = None
    if last is not None and rungs:
        settled = _settled_packing(packing, last, rungs, t0)[0]
    return Decompression(packing=packing, status=status, residual=math.nan,
                         steps=sum(r["steps"] for r in rungs), seconds=time.perf_counter() - t0,
                         detail=why, last_settled=settled, failed_at=at, **_record(rungs))
