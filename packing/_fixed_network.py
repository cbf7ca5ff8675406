"""A contact network held fixed, in double-double: the machinery :func:`packing.refine` and
:func:`packing.decompress` share (docs/physics.md §3, "Refinement in double-double").

* :class:`Network` -- the backbone's disk–disk and disk–wall contacts and the rattlers;
* :func:`state` -- its contact forces, net forces, residual and virial at double-double centres;
* :func:`newton_step` -- the Newton correction at the box, or with one or two box scales on the
  enthalpy, solved in double with :func:`packing.hessian.network_hessian`; :func:`moved` adds
  it in double-double; :func:`polish` repeats it at the box;
* :func:`virial`, :func:`axis_virial`, :func:`stress_error`, :func:`wall_loads` -- the stress
  the contacts carry;
* :func:`free_rattlers` -- rattlers moved out of the overlaps the refined backbone made;
* :func:`with_verdict` -- a packing with its energy and the verdict of
  :func:`packing.convergence.verdict`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

import packing._kernels_dd as KD
from packing.contacts import find_contacts, wall_distance
from packing.convergence import verdict
from packing.hessian import network_hessian
from packing.law import contact_sigma, law_energy
from packing.newton import _solve
from packing.packing import Packing
from packing.validation import frozen

STALL_FACTOR = 0.5     # a step must cut the residual at least this much to count as progress
PATIENCE = 2           # steps without progress before polish stops
RATTLER_STEPS = 8      # rounds of moving the rattlers out of new overlaps, at most
CAGE_REACH = 0.05      # pairs within this gap of a caged rattler are watched (small diameters)
CAGE_GAP = 1e-12       # a caged rattler is moved out to this gap (rounding is ~1e-14)

NONE = np.zeros(0, dtype=np.int64)


class Network(NamedTuple):
    """A contact network held fixed: the disk–disk backbone contacts (a, b, shift: the branch
    vector x_b + shift ∘ L − x_a), the rattler mask, and the disk–wall backbone contacts
    (their disk and wall, none in a periodic box)."""

    a: np.ndarray
    b: np.ndarray
    shift: np.ndarray
    rattler: np.ndarray
    wall_disk: np.ndarray = NONE
    wall: np.ndarray = NONE
    periodic: bool = True

    def copy(self) -> "Network":
        """A copy with its own arrays."""
        return Network(self.a.copy(), self.b.copy(), self.shift.copy(), self.rattler.copy(),
                        self.wall_disk.copy(), self.wall.copy(), self.periodic)

    @property
    def size(self) -> int:
        """Contacts held, walls included."""
        return self.a.size + self.wall_disk.size


def boundary(net) -> str:
    return "periodic" if net.periodic else "walls"


def network_of(c):
    """The network of contacts already found (:class:`Contacts`): its backbone's disk–disk
    contacts between distinct disks, its disk–wall contacts (walls), and its rattlers."""
    bb = np.asarray(c.backbone)
    a, b = np.asarray(c.a), np.asarray(c.b)
    keep = bb & (a != b) & (b >= 0)
    pairs = (np.ascontiguousarray(a[keep], dtype=np.int64),
             np.ascontiguousarray(b[keep], dtype=np.int64),
             np.ascontiguousarray(c.shift[keep], dtype=np.int64), np.array(c.rattler))
    if c.periodic:
        return Network(*pairs)
    wall = bb & (b < 0)
    return Network(*pairs, wall_disk=np.ascontiguousarray(a[wall], dtype=np.int64),
                    wall=np.ascontiguousarray(-1 - b[wall], dtype=np.int64), periodic=False)


def state(xh, xl, rad, L, net, law):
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


def newton_step(x, rad, L, net, law, force, contact_f, pressure=None, virial=0.0):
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


def moved(xh, xl, L, step, lam):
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


def virial(xh, L, net, ch):
    """(1/2A) Σ_c f_c r_c over the network (r_c = h for a wall contact), ``ch`` the forces of
    its contacts (pairs, then walls); NaN where there are none."""
    if ch.size == 0 or ch.size != net.size:
        return math.nan
    m = net.a.size
    d = xh[net.b] + net.shift * L - xh[net.a]
    w = float(np.sum(ch[m:] * wall_distance(xh, L, net.wall_disk, net.wall)))
    return (float(np.sum(ch[:m] * np.hypot(d[:, 0], d[:, 1]))) + w) / (2.0 * L[0] * L[1])


def with_verdict(q, mean_force) -> Packing:
    """``q`` with its energy from its (double-double) contacts and the verdict of
    :func:`packing.convergence.verdict`, ``mean_force`` the ⟨f⟩ its residual is relative to."""
    c = q.contacts
    sigma = contact_sigma(c.a, c.b, q.radii)
    q = dataclasses.replace(q, energy=float(np.sum(law_energy(c.overlap, sigma,
                                                              q.contact_law))))
    status, message = verdict(q, mean_force)
    return q._judged(status, message)



def axis_virial(xh, L, net, ch) -> np.ndarray:
    """(W_xx, W_yy): Σ_c f_c d_a²/r_c over the pairs plus Σ f h over the walls on axis a."""
    m = net.a.size
    d = xh[net.b] + net.shift * L - xh[net.a]
    r = np.hypot(d[:, 0], d[:, 1])
    w = np.array([np.sum(ch[:m] * d[:, 0] ** 2 / r), np.sum(ch[:m] * d[:, 1] ** 2 / r)])
    if not net.periodic:
        np.add.at(w, net.wall // 2, ch[m:] * wall_distance(xh, L, net.wall_disk, net.wall))
    return w


def stress_error(xh, L, net, ch, stress) -> float:
    """max over the box scales of |σ/σ_target − 1|: p_v against p_t (one common scale), or
    each W_aa/A against σ_aa (two pistons)."""
    if np.isscalar(stress):
        return abs(virial(xh, L, net, ch) / stress - 1.0)
    w = axis_virial(xh, L, net, ch) / (L[0] * L[1])
    return float(np.max(np.abs(w / np.asarray(stress) - 1.0)))


def bodies(net):
    """(a, b) of every contact of ``net`` in the order of its forces: the pairs, then the
    disk–wall contacts with b = −1 − w."""
    return (np.concatenate([net.a, net.wall_disk]),
            np.concatenate([net.b, -1 - net.wall]))


def wall_loads(L, net, ch):
    """Load per length on each wall (left, right, bottom, top) from the contact forces ``ch``
    (pairs, then walls); None in a periodic box."""
    if net.periodic:
        return None
    load = np.zeros(4)
    np.add.at(load, net.wall, ch[net.a.size:])
    return frozen(load / np.array([L[1], L[1], L[0], L[0]]))



def polish(xh, xl, rad, L, net, law, target, max_iter):
    """Newton steps at the fixed box from (xh, xl), in place, until max|F|/⟨f⟩ <= target,
    ``max_iter`` steps, or PATIENCE steps without progress: (status code, the best iterate
    (res, xh, xl, ch, cl), the residuals)."""
    code, force, ch, cl, res, _ = state(xh, xl, rad, L, net, law)
    history = [res]
    best = (res, xh.copy(), xl.copy(), ch, cl)
    stale = 0
    while code == KD.OK and res > target and len(history) <= max_iter and stale < PATIENCE:
        step = newton_step(xh, rad, L, net, law, force, ch)
        if step is None:
            break
        KD.add_step(xh, xl, step[0])
        code, force, ch, cl, res, _ = state(xh, xl, rad, L, net, law)
        history.append(res)
        stale = stale + 1 if res > STALL_FACTOR * best[0] else 0
        if code == KD.OK and res < best[0]:
            best = (res, xh.copy(), xl.copy(), ch, cl)
    return code, best, history



def free_rattlers(xh, rad, L, rattler, boundary="periodic") -> None:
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


def low_parts(packing) -> np.ndarray:
    """A copy of a packing's low parts of its centres (zeros where it has none)."""
    if packing.positions_lo is None:
        return np.zeros((packing.n, 2))
    return np.array(packing.positions_lo, dtype=float)
