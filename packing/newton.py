"""Newton polishing of a nearly jammed state on its contact network (docs/physics.md §3).

FIRE's steps grow like the square root of the Hessian's condition number times the decades of
residual asked for; once the contact network has stopped changing, Newton's method on the
enthalpy ℋ = U + p_t V converges quadratically instead.  :func:`polish_state` takes a FIRE state
at a loose tolerance and iterates

    H Δ = −∇ℋ,        (u, λ) ← t·Δ,   t = 1, 1/2, …   (docs/physics.md (3.9)–(3.11))

over the disks' displacements u and the log box scales λ (one common scale in a periodic box or
for ``grow``, the two pistons with walls, none at a fixed box), with the sparse Hessian of the
current contacts (:func:`system`, :mod:`packing._newton_kernels`).  The box scales couple to
every disk; they are eliminated by the Schur complement, and only the sparse disk block is
factorised by SuperLU (``scipy.sparse.linalg.splu``, COLAMD ordering: for a fixed matrix the
same operations in the same order, so the result is bitwise reproducible).

Zero modes.  In a periodic box the two uniform translations leave ℋ unchanged: the first
backbone disk is held fixed (its rows removed), which fixes them without changing the minimum.
Rattlers (docs/physics.md §4; under gravity the weight-aware rule of the verdict) make the
Hessian singular or indefinite (zero, one or two contacts; the tension term −f/d across the
normal), so Newton runs on the backbone alone; then each rattler is carried with its cage and
moved out of the overlaps it was left in by Gauss–Newton steps of the rattlers alone (their pair
blocks k_s n nᵀ with the secant stiffness k_s = f/δ, their diagonal shifted by
``RATTLER_SHIFT``·⟨k_n⟩), which leave the fixed point, zero force, unchanged.

A Newton step is accepted only if it lowers the convergence measure r of the FIRE kernel
(:func:`packing._kernels_fire._ratio`, the same (3.5) as FIRE) and leaves the backbone's contacts as
they were: no new overlapping pair and no lost contact between two backbone disks.  The polished
state must meet (3.5) over all disks with the same backbone.  Otherwise the polisher stops with
a :class:`NewtonStatus` saying why, and :func:`packing.jam` goes on with FIRE from the state FIRE
had reached.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from packing import _kernels as K
from packing import _newton_kernels as NK
from packing._kernels_fire import _box_forces, _ratio
from packing import validation as v

#: rattler diagonal shift, relative to the mean normal stiffness of the contacts
RATTLER_SHIFT = 1e-3
#: step halvings of the line search before giving up
MAX_HALVINGS = 6
#: SuperLU's column ordering for the disk block (COLAMD: 4x faster than minimum degree on A + Aᵀ
#: at N = 4096, measured)
PERMC = "COLAMD"
#: Gauss-Newton steps of the rattlers after each backbone step, at most
RATTLER_STEPS = 8
#: Newton iterations at most (quadratic convergence needs 3-5 from a residual of 1e-4)
MAX_ITER = 12


class NewtonStatus(enum.Enum):
    """How a Newton polish ended (``NewtonResult.status``; ``message`` says it in words)."""

    #: the tolerances (3.5) are met
    CONVERGED = "converged"
    #: SuperLU found the Hessian singular (or the step non-finite)
    SINGULAR = "singular"
    #: the accepted step would open a backbone contact or close a new one
    CONTACTS = "contacts changed"
    #: no step length along the Newton direction lowered the residual
    NO_DECREASE = "no decrease"
    #: the backbone converged, the rattlers could not be placed without overlaps
    RATTLERS = "rattlers"
    #: MAX_ITER iterations without meeting the tolerances
    MAX_ITER = "iteration cap"


@dataclasses.dataclass(frozen=True)
class NewtonResult:
    """Outcome of :func:`polish_state`.

    Attributes
    ----------
    s : ndarray, shape (n, 2)
        Reduced positions (periodic: wrapped into [0, 1)); the input's if nothing was accepted.
    L : ndarray, shape (2,)
        Box lengths.
    status : NewtonStatus
    message : str
    iterations : int
        Accepted Newton steps.
    ratios : tuple of float
        The convergence measure r (r <= 1: converged) before each iteration and at the end.
    out : ndarray, shape (packing._kernels.N_OUT,)
        The FIRE kernel's sums (energy, pressure, max|F|, ⟨f⟩, …) at ``s``, ``L``.
    """

    s: np.ndarray
    L: np.ndarray
    status: NewtonStatus
    message: str
    iterations: int
    ratios: tuple
    out: np.ndarray

    @property
    def converged(self) -> bool:
        return self.status is NewtonStatus.CONVERGED


def _check(s, L, rad, scale_mode, pressure, alpha, kexp, gravity, periodic, ftol=None,
           ptol=None):
    """Validate the arguments of :func:`system` and :func:`polish_state`; returns the arrays."""
    s = v.array("s", s, shape=(None, 2))
    n = s.shape[0]
    if n < 2:
        raise v.InputError(f"s must hold at least 2 disks, got {n}")
    L = v.array("L", L, shape=(2,), positive=True)
    rad = v.array("rad", rad, shape=(n,), positive=True)
    if not isinstance(periodic, bool):
        raise v.InputError(f"periodic must be True or False, got {periodic!r}")
    v.choice("scale_mode", scale_mode, (0, 1, 2))
    px, py = v.pressure_pair("pressure", pressure)
    if px != py and scale_mode != 2:
        raise v.InputError("pressure (sigma_xx, sigma_yy) with sigma_xx != sigma_yy needs "
                           f"scale_mode 2 (two pistons), got scale_mode {scale_mode}")
    v.real("alpha", alpha, minimum=2.0)
    v.real("kexp", kexp)
    v.real("gravity", gravity, nonnegative=True)
    if gravity > 0 and periodic:
        raise v.InputError(f"gravity needs walls (periodic=False), got gravity={gravity!r}")
    for name, tol in (("ftol", ftol), ("ptol", ptol)):
        if tol is not None:
            v.real(name, tol, positive=True)
            if tol >= 1:
                raise v.InputError(f"{name} must be < 1, got {tol!r}")
    return (np.array(s, dtype=float), np.array(L, dtype=float),
            np.ascontiguousarray(rad, dtype=float))


def _evaluate(s, L, rad, periodic, mode, pt, ftol, ptol, alpha, g, kexp):
    """(out, F, r) of the FIRE kernel at (s, L): its sums, forces and convergence measure
    (kexp = 1: the default law; 0: the scaled law, the kernel's ``scaled`` flag)."""
    F = np.zeros_like(s)
    out = np.zeros(K.N_OUT)
    w = _wrapped(s) if periodic else s
    K.evaluate(w, L, rad, periodic, g > 0, alpha, kexp == 0.0, g, 0.3, F, out)
    Fb = np.zeros(2)
    px, py = v.pressure_pair("pressure", pt)
    _box_forces(out, L, mode, px, py, Fb)
    r = _ratio(out, mode, periodic, px, py, ftol, ptol, 0.0, s.shape[0])
    if not np.isfinite(out[K.O_FMAX]):
        r = math.nan
    return out, F, float(r)


def _wrapped(s):
    w = s - np.floor(s)
    w[w >= 1.0] = 0.0
    return w


def _neighbor_rows(s, L, rad, periodic, skin, cap):
    """The kernel's neighbour rows within ``skin`` at a wrapped state, shape (count, 4); the
    buffer grows to the size the kernel asks for (it returns −needed when ``cap`` is short)."""
    while True:
        nl = np.empty((cap, 4), dtype=np.int64)
        count = K.build_neighbors(s, L, rad, periodic, skin, nl)
        if count >= 0:
            return nl[:count].copy()
        cap = -count + 64


def _contacts(s, L, rad, periodic):
    """Neighbour rows of the overlapping pairs (skin 0) at a wrapped state, and their keys."""
    nl = _neighbor_rows(s, L, rad, periodic, 0.0, 8 * s.shape[0] + 64)
    return nl, NK.contact_keys(s, L, rad, nl, nl.shape[0])


def system(s, L, rad, *, periodic, scale_mode, pressure, alpha, kexp=1.0, gravity=0.0,
           rattler=None, part="all", pin=True, fmin=0.0):
    """The Newton system at a state: (H, grad, dof, box_dof) with H a scipy CSC matrix.

    Parameters
    ----------
    s : ndarray, shape (n, 2)
        Reduced positions (wrapped into [0, 1) when periodic).
    L : ndarray, shape (2,)
        Box lengths.
    rad : ndarray, shape (n,)
        Radii.
    periodic : bool
    scale_mode : {0, 1, 2}
        Box degrees of freedom: none, one common log scale, one per axis.
    pressure : float or (float, float)
        p_t of ℋ = U + p_t V, or (σ_xx, σ_yy) of two pistons (``scale_mode`` 2): the λ rows
        are then ∂/∂λ of σ_aa V and the matrix is not symmetric (a Jacobian, not a Hessian).
    alpha, kexp : float
        Contact law f = σ^(−k)(δ/σ)^(α−1) (docs/physics.md §2): k = 1 the default law, k = 0
        the scaled one; any real k for the matrix alone.
    gravity : float
    rattler : ndarray of bool, shape (n,), optional
        The rattlers; default those of the current contacts by the verdict's rule (the
        zero-load rule, or with gravity the weight rule of :mod:`packing.rattlers`).
    part : {"all", "backbone", "rattlers"}
        Which disks move: every disk with a contact (the rattlers' pairs in the Gauss–Newton
        form, their diagonal shifted); the non-rattlers and the box, rattlers held fixed (the
        exact Hessian of that subproblem); or the rattlers alone at a fixed box and backbone
        (Gauss–Newton form, shifted).
    pin : bool or int
        Hold the first non-rattler fixed in a periodic box (removes the translations); an int
        names the disk to hold instead (when it is a degree of freedom).
    fmin : float
        Leave out the contacts whose contact-law force is below ``fmin`` (default 0: all);
        a disk is then a degree of freedom only if one of its contacts is kept.

    Returns
    -------
    H : scipy.sparse.csc_matrix, shape (m, m)
    grad : ndarray, shape (m,)
        ∂ℋ/∂(u, λ): the negated forces on the degrees of freedom.
    dof : ndarray of int64, shape (n,)
        Index of u_ix per disk (−1: held fixed).
    box_dof : ndarray of int64, shape (2,)
        Index of λ_x, λ_y (equal for one common scale, −1 for a fixed box).
    """
    import scipy.sparse as sp

    s, L, rad = _check(s, L, rad, scale_mode, pressure, alpha, kexp, gravity, periodic)
    v.choice("part", part, ("all", "backbone", "rattlers"))
    n = s.shape[0]
    if periodic:
        s = _wrapped(s)
    nl, _ = _contacts(s, L, rad, periodic)
    count = nl.shape[0]
    a, b, _, normal, dist = K.contact_list(s, L, rad, periodic, 0.0, nl, count)
    if rattler is None:
        rattler = _rattlers(n, a, b, normal, gravity)
    touched = np.zeros(n, dtype=bool)
    if fmin > 0:
        kept = contact_force(a, b, dist, rad, alpha, kexp) >= fmin
        a, b = a[kept], b[kept]
    touched[a] = True
    touched[b[b >= 0]] = True
    live = touched.copy()
    gn = np.ascontiguousarray(rattler, dtype=np.bool_)
    if part == "backbone":
        live &= ~rattler
        gn = np.zeros(n, dtype=np.bool_)
    elif part == "rattlers":
        live &= rattler
        gn = np.ones(n, dtype=np.bool_)
        scale_mode = 0
    if pin is not False and periodic and part != "rattlers":
        backbone = np.flatnonzero(live & ~rattler)
        if pin is not True and live[int(pin)]:
            live[int(pin)] = False
        elif backbone.size:
            live[backbone[0]] = False
    dof = np.full(n, -1, dtype=np.int64)
    idx = np.flatnonzero(live)
    dof[idx] = 2 * np.arange(idx.size)
    m = 2 * idx.size
    box_dof = np.full(2, -1, dtype=np.int64)
    if scale_mode == 1:
        box_dof[:] = m
        m += 1
    elif scale_mode == 2:
        box_dof[:] = (m, m + 1)
        m += 2
    cap = 36 * count + 24 * n + 8
    rows = np.empty(cap, dtype=np.int64)
    cols = np.empty(cap, dtype=np.int64)
    vals = np.empty(cap)
    grad = np.zeros(m)
    px, py = v.pressure_pair("pressure", pressure)
    nnz = NK.assemble(s, L, rad, nl, count, periodic, float(alpha), float(kexp),
                      px, py, float(gravity), box_dof, dof, gn, float(fmin),
                      rows, cols, vals, grad)
    H = sp.coo_matrix((vals[:nnz], (rows[:nnz], cols[:nnz])), shape=(m, m)).tocsc()
    shifted = live & gn
    rat_dofs = np.concatenate([dof[shifted], dof[shifted] + 1])
    if rat_dofs.size:
        kmean = _mean_stiffness(s, L, rad, nl, alpha, kexp)
        shift = np.zeros(m)
        shift[rat_dofs] = RATTLER_SHIFT * kmean
        H = (H + sp.diags(shift, format="csc")).tocsc()
    H.sort_indices()
    return H, grad, dof, box_dof


def contact_force(a, b, dist, rad, alpha, kexp):
    """Contact-law force f = σ^(−k)(δ/σ)^(α−1) of contacts (a, b) at centre distances ``dist``
    (b = −1 − w a wall: σ = 2r_a, δ = r_a − dist), as :func:`packing._newton_kernels.law`; 0
    where δ <= 0."""
    wall = b < 0
    sig = np.where(wall, 2.0 * rad[a], rad[a] + rad[np.maximum(b, 0)])
    delta = np.where(wall, rad[a] - dist, sig - dist)
    x = np.clip(delta / sig, 0.0, None)
    return sig ** (-kexp) * x ** (alpha - 1.0)


def _mean_stiffness(s, L, rad, nl, alpha, kexp):
    i, j = nl[:, 0], nl[:, 1]
    r = (s[j] + nl[:, 2:4] - s[i]) * L
    d = np.hypot(r[:, 0], r[:, 1])
    sig = rad[i] + rad[j]
    x = np.clip((sig - d) / sig, 0.0, None)
    kn = (alpha - 1.0) * sig ** (-kexp - 1.0) * np.where(x > 0, x, 0.0) ** (alpha - 2.0)
    return float(np.mean(kn)) if kn.size else 1.0


def polish_state(s, L, rad, *, periodic, scale_mode, pressure, ftol, ptol, alpha, kexp=1.0,
                 gravity=0.0, max_iter=MAX_ITER):
    """Newton iterations from a nearly converged state to the tolerances (3.5).

    Three parts.  (1) Newton on the backbone alone (the rattlers of the start taken out of the
    system, the box free), each step checked against the backbone's contact network, to the
    tolerances.  (2) Each rattler is carried along with its cage (the mean reduced displacement
    of the backbone disks within the neighbour skin), then up to ``RATTLER_STEPS`` Gauss–Newton
    steps of the rattlers alone (backbone and box fixed) move them out of any overlap left.
    (3) The whole system is judged with the FIRE kernel: (3.5) over all disks, the same
    backbone and the same backbone contacts as at the start.

    Parameters
    ----------
    s : ndarray, shape (n, 2)
        Reduced positions (any image).
    L : ndarray, shape (2,)
        Box lengths (L_x, L_y).
    rad : ndarray, shape (n,)
        Disk *radii*.
    periodic : bool
    scale_mode : {0, 1, 2}
        Box degrees of freedom as in :func:`packing._kernels.fire_run`.
    pressure : float or (float, float)
        Target pressure p_t, or (σ_xx, σ_yy) of two pistons (``scale_mode`` 2).
    ftol, ptol : float
        Tolerances of (3.5), as for FIRE.
    alpha, kexp : float
        Contact law f = σ^(−k)(δ/σ)^(α−1) (docs/physics.md §2): k = 1 the default law
        (``harmonic``, ``hertz``), k = 0 the scaled one; the FIRE kernel that judges the result
        knows only these two.
    gravity : float
    max_iter : int
        Newton iterations of part (1) at most.

    Returns
    -------
    NewtonResult
        ``converged`` when (3.5) is met over all disks with the backbone and its contacts
        unchanged; otherwise the input state and why it stopped.
    """
    s, L, rad = _check(s, L, rad, scale_mode, pressure, alpha, kexp, gravity, periodic,
                       ftol, ptol)
    if kexp not in (0.0, 1.0):
        raise v.InputError(f"kexp must be 0 (scaled law) or 1 (default law), got {kexp!r}")
    v.integer("max_iter", max_iter, minimum=1)
    n = s.shape[0]
    if periodic:
        s = _wrapped(s)
    mode = int(scale_mode)
    ev = dict(periodic=periodic, mode=mode, pt=pressure, ftol=ftol, ptol=ptol, alpha=alpha,
              g=gravity, kexp=kexp)
    out0, _, r0 = _evaluate(s, L, rad, **ev)
    nl0, keys0 = _contacts(s, L, rad, periodic)
    a, b, _, normal, _ = K.contact_list(s, L, rad, periodic, 0.0, nl0, nl0.shape[0])
    rattler = _rattlers(n, a, b, normal, gravity)
    bb = np.flatnonzero(~rattler)

    def failed(status, msg, its=0, ratios=()):
        return NewtonResult(s=s, L=L, status=status, message=msg, iterations=its,
                            ratios=(r0,) + tuple(ratios), out=out0)

    if bb.size < 2:
        return failed(NewtonStatus.SINGULAR, "no backbone to polish")
    # (1) the backbone
    sb, Lb, status, msg, its, ratios = _newton_loop(
        s[bb], L, rad[bb], periodic=periodic, mode=mode, pressure=pressure, ftol=ftol,
        ptol=ptol, alpha=alpha, kexp=kexp, gravity=gravity, max_iter=max_iter)
    if status is not NewtonStatus.CONVERGED:
        return failed(status, msg, its, ratios)
    # (2) the rattlers: carried with their cages, then out of their overlaps
    s1 = s.copy()
    ds = sb - s[bb]
    if periodic:
        ds -= np.round(ds)
    s1[bb] = sb
    rat = np.flatnonzero(rattler)
    if rat.size:
        s1[rat] += _cage_shift(s, L, rad, rat, bb, ds, periodic)
        if periodic:
            s1 = _wrapped(s1)
        s1 = _relax_rattlers(s1, Lb, rad, rattler, ev, alpha, kexp, gravity, pressure)
    # (3) the whole system
    out, F, r = _evaluate(s1, Lb, rad, **ev)
    ratios = tuple(ratios) + (r,)
    nl1, keys1 = _contacts(s1, Lb, rad, periodic)
    why = _network_change(keys0, keys1, rattler, n)
    if why is not None:
        return failed(NewtonStatus.CONTACTS, f"the polished state {why}", its, ratios)
    a, b, _, normal, _ = K.contact_list(s1, Lb, rad, periodic, 0.0, nl1, nl1.shape[0])
    moved = np.flatnonzero(_rattlers(n, a, b, normal, gravity) != rattler)
    if moved.size:
        return failed(NewtonStatus.CONTACTS,
                      f"the polished state has another backbone: disk {int(moved[0])} "
                      f"{'joined' if rattler[moved[0]] else 'left'} it", its, ratios)
    if not r <= 1.0:
        return failed(NewtonStatus.RATTLERS,
                      f"the backbone converged but the whole packing did not (r = {r:.3g}; "
                      f"rattler overlaps left)", its, ratios)
    return NewtonResult(s=s1, L=Lb, status=NewtonStatus.CONVERGED, message="converged",
                        iterations=its, ratios=(r0,) + ratios, out=out)


def _rattlers(n, a, b, normal, gravity):
    """Rattlers by the rule the verdict uses (docs/physics.md §3 (3.6c), §4): the zero-load
    rule, or under gravity the rule with the weight as one more constraint (a disk resting on
    two contacts carries its weight and belongs to the backbone)."""
    if gravity > 0:
        from packing.rattlers import gravity_rattlers

        return gravity_rattlers(n, a, b, normal)
    return K.rattler_mask(n, a, b, normal)[0]


def _cage_shift(s, L, rad, rat, bb, ds, periodic):
    """Mean reduced displacement ``ds`` of the backbone disks near each rattler (centres
    closer than σ + 0.3, the FIRE neighbour skin); 0 for a rattler with none."""
    n = s.shape[0]
    nl = _neighbor_rows(s, L, rad, periodic, 0.3, 16 * n + 64)
    pos = np.full(n, -1, dtype=np.int64)
    pos[bb] = np.arange(bb.size)
    acc = np.zeros((n, 2))
    cnt = np.zeros(n)
    for x, y in ((nl[:, 0], nl[:, 1]), (nl[:, 1], nl[:, 0])):
        keep = (pos[x] < 0) & (pos[y] >= 0)
        np.add.at(acc, x[keep], ds[pos[y[keep]]])
        np.add.at(cnt, x[keep], 1.0)
    shift = np.zeros((rat.size, 2))
    c = cnt[rat]
    shift[c > 0] = acc[rat][c > 0] / c[c > 0, None]
    return shift


def _relax_rattlers(s, L, rad, rattler, ev, alpha, kexp, gravity, pressure):
    """Up to RATTLER_STEPS Gauss–Newton steps of the rattlers alone (box and backbone fixed),
    with a backtracking line search on the largest force on any disk (the backbone is
    converged, so what is left sits on the rattlers and their partners)."""
    import scipy.sparse.linalg as spla

    def fmax(F):
        return float(np.sqrt(np.max(F[:, 0] ** 2 + F[:, 1] ** 2)))

    out, F, _ = _evaluate(s, L, rad, **ev)
    goal = 0.1 * ev["ftol"] * out[K.O_FBAR]
    for _q in range(RATTLER_STEPS):
        fr = fmax(F)
        if not fr > goal:
            break
        H, grad, dof, box_dof = system(s, L, rad, periodic=ev["periodic"], scale_mode=0,
                                       pressure=pressure, alpha=alpha, kexp=kexp,
                                       gravity=gravity, rattler=rattler, part="rattlers")
        step, _ = _solve(spla, H, grad)
        if step is None or step.size == 0:
            break
        u, lam = _unpack(step, dof, box_dof, s.shape)
        t = 1.0
        for _h in range(MAX_HALVINGS + 1):
            s_t, _ = _moved(s, L, t * u, lam, ev["periodic"])
            _, F_t, _ = _evaluate(s_t, L, rad, **ev)
            if fmax(F_t) < fr:
                break
            t *= 0.5
        else:
            break
        s, F = s_t, F_t
    return s


def _newton_loop(s, L, rad, *, periodic, mode, pressure, ftol, ptol, alpha, kexp, gravity,
                 max_iter):
    """Newton with a backtracking line search on a system without rattlers (part (1) of
    :func:`polish_state`); returns (s, L, status, message, iterations, ratios)."""
    import scipy.sparse.linalg as spla

    n = s.shape[0]
    ev = dict(periodic=periodic, mode=mode, pt=pressure, ftol=ftol, ptol=ptol, alpha=alpha,
              g=gravity, kexp=kexp)
    _, keys0 = _contacts(s, L, rad, periodic)
    none = np.zeros(n, dtype=bool)
    r = _evaluate(s, L, rad, **ev)[2]
    ratios = []
    for it in range(max_iter + 1):
        ratios.append(r)
        if r <= 1.0:
            return s, L, NewtonStatus.CONVERGED, "converged", it, ratios
        if it == max_iter:
            break
        H, grad, dof, box_dof = system(s, L, rad, periodic=periodic, scale_mode=mode,
                                       pressure=pressure, alpha=alpha, kexp=kexp,
                                       gravity=gravity, rattler=none, part="all")
        step, why = _solve(spla, H, grad, nbox=len(set(int(b) for b in box_dof if b >= 0)))
        if step is None:
            return s, L, NewtonStatus.SINGULAR, why, it, ratios
        u, lam = _unpack(step, dof, box_dof, s.shape)
        t = 1.0
        for _h in range(MAX_HALVINGS + 1):
            s_t, L_t = _moved(s, L, t * u, t * lam, periodic)
            r_t = _evaluate(s_t, L_t, rad, **ev)[2]
            keys_t = _contacts(s_t, L_t, rad, periodic)[1]
            why = _network_change(keys0, keys_t, none, n)
            if why is None and r_t < r:
                break
            if why is not None and t == 1.0:
                return s, L, NewtonStatus.CONTACTS, f"the Newton step {why}", it, ratios
            t *= 0.5
        else:
            return s, L, NewtonStatus.NO_DECREASE, (
                f"no step along the Newton direction lowered the residual measure "
                f"(r = {r:.3g})"), it, ratios
        s, L, r = s_t, L_t, r_t
    return s, L, NewtonStatus.MAX_ITER, (
        f"{max_iter} Newton iterations without meeting the tolerances"), max_iter, ratios


def _solve(spla, H, grad, nbox=0):
    """(−H⁻¹ grad, None), or (None, why) when SuperLU finds H singular or the step is not
    finite.

    The last ``nbox`` degrees of freedom (the box scales) couple to every disk in contact: a
    dense border that would fill the factors.  They are eliminated by the Schur complement
    (3.11): only the sparse disk block A is factorised (ordering ``PERMC``), solved for the
    gradient and the border columns, and the box step solves the small system
    (C − Bᵀ A⁻¹ B) λ = −(g_b − Bᵀ A⁻¹ g_u).
    """
    if grad.size == 0:
        return np.zeros(0), None
    k = grad.size - nbox
    try:
        if nbox == 0:
            step = -spla.splu(H, permc_spec=PERMC).solve(grad)
        else:
            A = H[:k, :k].tocsc()
            B = H[:k, k:].toarray()
            C = H[k:, k:].toarray()
            lu = spla.splu(A, permc_spec=PERMC)
            rhs = np.concatenate([grad[:k, None], B], axis=1)
            sol = lu.solve(np.asfortranarray(rhs))
            ag, ab = sol[:, 0], sol[:, 1:]
            S = C - B.T @ ab
            lam = np.linalg.solve(S, grad[k:] - B.T @ ag)
            step = np.concatenate([-(ag - ab @ lam), -lam])
    except (RuntimeError, np.linalg.LinAlgError) as exc:
        return None, f"singular Hessian ({exc})"
    if not np.all(np.isfinite(step)):
        return None, "non-finite Newton step"
    return step, None


def _unpack(step, dof, box_dof, shape):
    u = np.zeros(shape)
    live = dof >= 0
    u[live, 0] = step[dof[live]]
    u[live, 1] = step[dof[live] + 1]
    lam = np.zeros(2)
    for q in range(2):
        if box_dof[q] >= 0:
            lam[q] = step[box_dof[q]]
    return u, lam


def _moved(s, L, u, lam, periodic):
    """The state after a step: s ← s + u/L, L ← L e^λ (docs/physics.md (3.9))."""
    s_t = s + u / L
    if periodic:
        s_t = _wrapped(s_t)
    return s_t, L * np.exp(lam)


def _network_change(keys0, keys_t, rattler, n):
    """None if the overlapping pairs ``keys_t`` between non-rattlers are those of ``keys0``
    (contacts of rattlers may come and go); otherwise what changed, in words."""
    b0 = _backbone_keys(keys0, rattler, n)
    bt = _backbone_keys(keys_t, rattler, n)
    if b0.size == bt.size and np.array_equal(b0, bt):
        return None
    new = _multiset_minus(bt, b0)
    if new.size:
        k = int(new[0])
        return f"closes a new backbone contact (disks {k // n} and {k % n})"
    k = int(_multiset_minus(b0, bt)[0])
    return f"opens a backbone contact (disks {k // n} and {k % n})"


def _backbone_keys(keys, rattler, n):
    return keys[~rattler[keys // n] & ~rattler[keys % n]]


def _multiset_minus(a, b):
    """Elements of sorted ``a`` not matched by elements of sorted ``b`` (with multiplicity)."""
    ua, ca = np.unique(a, return_counts=True)
    ub, cb = np.unique(b, return_counts=True)
    cnt = ca.copy()
    pos = np.searchsorted(ub, ua)
    ok = (pos < ub.size) & (ub[np.minimum(pos, ub.size - 1)] == ua)
    cnt[ok] -= cb[pos[ok]]
    return np.repeat(ua, np.maximum(cnt, 0))
