"""Mechanical stability from the Hessian: is a packing a local minimum of its protocol's energy?
(docs/physics.md §4.2)

The contact count of :mod:`packing.contacts` is a necessary condition for rigidity; the test
itself is the Hessian.  :func:`stability` builds the sparse Hessian of the energy the packing was
minimised under (:func:`energy_dofs`: the enthalpy ℋ = U + p_t V with the protocol's box scales,
or U at a fixed box) over the disks that carry a *load-bearing* contact, and finds its lowest
eigenvalues by shift-invert Lanczos (``scipy.sparse.linalg.eigsh``).  Then

* a contact is load-bearing when its contact-law force is at least ``max_i |F_i| / WEAK_FRACTION``
  (:data:`packing.convergence.WEAK_FRACTION`): below that its sign is in doubt (condition (a) of
  the verdict), and a contact that can open costs nothing to open, which a harmonic Hessian
  cannot see; such contacts are left out, as open;
* the two uniform translations of a periodic box, exact zero modes, are projected out of the
  computed modes (Rayleigh–Ritz on the rest);
* a mode softer than ``SOFT``·λ_σ (λ_σ = ⟨f⟩/⟨d⟩, the tension stiffness f/d of a mean
  contact) that lies on single disks (each holding at least ``CARRIER`` of it) is a *rattler
  mode*: those disks hold less than ``SOFT`` of a mean contact's load along a free direction,
  and are rattlers;
* any other mode below ``−ZERO``·λ_σ is an instability, any other within ``ZERO``·λ_σ of zero a
  floppy mode.  A packing is stable when it has neither.

Eigenvalues are reported in units of λ_σ, with unit mass per disk and the affine box modes
weighted by their kinetic metric n L_a²/12 (the inertia of the spectrum, which decides the
verdict, does not depend on these choices).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time

import numpy as np

from packing import newton
from packing.validation import InputError
from packing.contacts import find_contacts, with_rattlers, wall_distance
from packing.law import contact_sigma, force_exponents, law_force, net_forces

#: a local mode softer than SOFT·λ_σ is a rattler's (its disks hold < SOFT of a mean load)
SOFT = 1e-3
#: an extended mode within ZERO·λ_σ of zero is floppy, one below −ZERO·λ_σ unstable
ZERO = 1e-6
#: a disk holding this share of a soft direction carries a rattler mode (a mode on <= 3 disks)
CARRIER = 0.3
#: dense eigensolver below this many degrees of freedom
DENSE_MAX = 400
#: eigenpairs asked for first (doubled while every one found is soft)
K_START = 8
#: what :func:`stability` reads of a packing (a :class:`packing.Packing`)
_PACKING_ATTRS = ("positions", "radii", "box", "boundary", "scene", "contact_law", "gravity",
                  "pressure", "n")


class StabilityStatus(enum.Enum):
    """The Hessian's verdict (``Stability.status``; ``Stability.message`` says it in words)."""

    #: no negative and no floppy mode beyond the rattlers' and the trivial ones
    STABLE = "stable"
    #: a mode below −ZERO·λ_σ that is not a rattler's: not a local minimum
    UNSTABLE = "unstable"
    #: a non-trivial zero mode that is not a rattler's
    FLOPPY = "floppy"
    #: no contact carries a resolved force: nothing to judge
    NO_BACKBONE = "no_backbone"
    #: the eigensolver failed
    UNSOLVED = "unsolved"


@dataclasses.dataclass(frozen=True)
class Stability:
    """The lowest modes of a packing's Hessian and what they say (:func:`stability`).

    Attributes
    ----------
    status : StabilityStatus
    message : str
        The verdict in words, with the numbers.
    energy : str
        The energy whose Hessian it is ("enthalpy, one scale", "enthalpy, two pistons",
        "energy at fixed box").
    box_dofs : int
        Box scales among the degrees of freedom (0, 1 or 2).
    eigenvalues : ndarray
        The lowest eigenvalues found, sorted, in units of ``stress_scale`` (rattler modes
        included, the two translations of a periodic box not).
    lowest : float
        The lowest eigenvalue that is not a rattler mode (units of ``stress_scale``); NaN when
        none was computed.
    n_negative, n_zero : int
        Unstable and floppy modes (rattler modes excluded).
    n_rattler_modes : int
        Soft local modes, each held by the rattlers it marks.
    stress_scale : float
        λ_σ = ⟨f⟩/⟨d⟩ over the load-bearing contacts (force per length).
    load_floor : float
        The force below which a contact is not load-bearing (left out as open).
    rattler : ndarray of bool, shape (n,)
        Disks with no load-bearing contact, and the carriers of rattler modes.
    rule_rattlers : int
        Rattlers by the contact rule of :func:`packing.find_contacts`, for comparison.
    n_backbone, n_contacts, isostatic, excess : int
        N′, N_c, the isostatic count of the protocol and N_c minus it, over the backbone the
        Hessian leaves (:func:`packing.contacts.isostatic_count`).
    seconds : float
        Wall time of the analysis.
    """

    status: StabilityStatus
    message: str
    energy: str
    box_dofs: int
    eigenvalues: np.ndarray
    lowest: float
    n_negative: int
    n_zero: int
    n_rattler_modes: int
    stress_scale: float
    load_floor: float
    rattler: np.ndarray
    rule_rattlers: int
    n_backbone: int
    n_contacts: int
    isostatic: int
    excess: int
    seconds: float

    @property
    def stable(self) -> bool:
        return self.status is StabilityStatus.STABLE

    def summary(self) -> dict:
        """Plain-dict form (``hgrain pack --json``, ensemble manifests)."""
        lowest = None if math.isnan(self.lowest) else float(self.lowest)
        return dict(status=self.status.value, message=self.message, energy=self.energy,
                    lowest=lowest, n_negative=self.n_negative, n_zero=self.n_zero,
                    n_rattler_modes=self.n_rattler_modes,
                    stress_scale=None if math.isnan(self.stress_scale) else self.stress_scale,
                    n_rattlers=int(np.count_nonzero(self.rattler)),
                    rule_rattlers=self.rule_rattlers, excess=self.excess,
                    isostatic=self.isostatic, seconds=self.seconds)


#: the box scales of each protocol's energy (docs/physics.md §3): name, scales, stress rows
_ENERGY = {0: "energy at fixed box", 1: "enthalpy, one scale", 2: "enthalpy, two pistons"}


def energy_dofs(scene, boundary) -> int:
    """Box scales of the energy a packing was minimised under: 2 for the enthalpy protocol with
    walls (two pistons), 1 for ``enthalpy`` in a periodic box and for ``grow`` (one common
    scale), 0 for ``bisection`` and for packings made elsewhere (``scene`` None: fixed box)."""
    if scene is None or scene.protocol == "bisection":
        return 0
    return 2 if (scene.protocol == "enthalpy" and boundary == "walls") else 1


def stress_rows(scene, boundary) -> int:
    """Imposed stress components that the isostatic count adds: 2 for two pistons (σ_xx and
    σ_yy both held), otherwise 1 (the pressure, or the scale at a fixed box)."""
    return 2 if energy_dofs(scene, boundary) == 2 else 1


def stability(packing) -> Stability:
    """The Hessian verdict on a packing (module docstring; docs/physics.md §4.2).

    Parameters
    ----------
    packing : packing.Packing
        Jammed by :func:`packing.jam` (its scene names the protocol) or imported (fixed box).

    Returns
    -------
    Stability
        ``NO_BACKBONE`` when no contact bears load, ``UNSOLVED`` when ARPACK does not converge
        (the counts then over the disks without a load-bearing contact as rattlers).

    Raises
    ------
    InputError
        ``packing`` is not a :class:`packing.Packing`.
    """
    t0 = time.perf_counter()
    p = packing
    L, rad, periodic, mode, c, f, floor, load, held = _setup(p)
    base = dict(energy=_ENERGY[mode], box_dofs=mode, load_floor=floor,
                rule_rattlers=int(np.count_nonzero(c.rattler)))
    if not held.any():
        return _result(StabilityStatus.NO_BACKBONE, "no contact carries a resolved force",
                       c, ~held, t0, eigenvalues=np.empty(0), lowest=math.nan,
                       n_negative=0, n_zero=0, n_rattler_modes=0, stress_scale=math.nan, **base)
    lam_sigma = _stress_scale(c, f, load)
    H, dof = _hessian(p, L, rad, periodic, mode, floor, c, f, load, held)
    try:
        vals, vecs = _lowest_modes(H, lam_sigma)
    except RuntimeError as exc:
        return _result(StabilityStatus.UNSOLVED, f"eigensolver failed: {exc}", c, ~held, t0,
                       eigenvalues=np.empty(0), lowest=math.nan, n_negative=0,
                       n_zero=0, n_rattler_modes=0, stress_scale=lam_sigma, **base)
    cls = _classify(H / lam_sigma, vals / lam_sigma, vecs, dof, p.n, periodic)
    rattler = ~held | cls["carriers"]
    status, message = _message(cls, p, rattler, c)
    return _result(status, message, c, rattler, t0,
                   eigenvalues=cls["vals"], lowest=cls["lowest"],
                   n_negative=cls["n_negative"], n_zero=cls["n_zero"],
                   n_rattler_modes=cls["n_rattler_modes"], stress_scale=lam_sigma, **base)


def _setup(p):
    """What the Hessian of a packing is built from: (L, radii, periodic, box dofs, contacts,
    their forces, the load floor, the load-bearing contacts, the held disks).  InputError
    where ``p`` is not a Packing."""
    if not all(hasattr(p, a) for a in _PACKING_ATTRS):
        raise InputError(f"packing must be a packing.Packing, got {type(p).__name__}")
    L = np.array([p.box.Lx, p.box.Ly], dtype=float)
    rad = np.asarray(p.radii, dtype=float)
    periodic = p.boundary == "periodic"
    mode = energy_dofs(p.scene, p.boundary)
    rows = stress_rows(p.scene, p.boundary)
    c = find_contacts(p.positions, rad, tuple(L), p.boundary, gravity=p.gravity,
                      stress_rows=rows, positions_lo=getattr(p, "positions_lo", None))
    f, floor, load, held = load_bearing(p, c)
    return L, rad, periodic, mode, c, f, floor, load, held


def unstable_direction(packing):
    """The disks' displacement along a packing's lowest extended unstable mode, or None.

    Parameters
    ----------
    packing : packing.Packing

    Returns
    -------
    ndarray, shape (n, 2), or None
        The eigenvector of the lowest eigenvalue of the Hessian of :func:`stability` (the
        protocol's energy; periodic translations projected out), where that eigenvalue is
        below −SOFT·λ_σ (an instability no rattler carries), its disk components scaled to
        max_i |u_i| = 1 (rattlers and the box components dropped); None where there is none
        or the eigensolver fails.  A minimiser that stopped on a saddle goes downhill along it.

    Raises
    ------
    InputError
        ``packing`` is not a :class:`packing.Packing`.
    """
    p = packing
    L, rad, periodic, mode, c, f, floor, load, held = _setup(p)
    if not held.any():
        return None
    lam_sigma = _stress_scale(c, f, load)
    H, dof = _hessian(p, L, rad, periodic, mode, floor, c, f, load, held)
    try:
        vals, vecs = _lowest_modes(H, lam_sigma)
    except RuntimeError:
        return None
    if periodic:
        vals, vecs = _without_translations(H, vals, vecs, dof)
    k = int(np.argmin(vals)) if vals.size else -1
    if k < 0 or not vals[k] < -SOFT * lam_sigma:
        return None
    idx = np.flatnonzero(dof >= 0)
    u = np.zeros((p.n, 2))
    u[idx, 0], u[idx, 1] = vecs[dof[idx], k], vecs[dof[idx] + 1, k]
    return u / float(np.max(np.hypot(u[:, 0], u[:, 1])))


def load_bearing(packing, contacts):
    """Which contacts of a packing bear load (module docstring, docs/physics.md (4.6)).

    Parameters
    ----------
    packing : packing.Packing
    contacts : packing.Contacts
        Its contacts (:func:`packing.find_contacts`; any rattler mask).

    Returns
    -------
    forces : ndarray, shape (m,)
        Contact-law force of every contact (0 where δ <= 0).
    floor : float
        f_* = max_i |F_i| / WEAK_FRACTION (at least 1e-12 ⟨f⟩): below it a contact is in doubt.
    load : ndarray of bool, shape (m,)
        The contacts with force >= f_*.
    held : ndarray of bool, shape (n,)
        The disks with at least one of them.
    """
    from packing.convergence import WEAK_FRACTION

    p, c = packing, contacts
    rad = np.asarray(p.radii, dtype=float)
    f = law_force(c.overlap, contact_sigma(c.a, c.b, rad), p.contact_law)
    weights = math.pi * rad ** 2 * p.gravity if p.gravity > 0 else None
    F = net_forces(c.a, c.b, c.normal, f, p.n, weights)
    touched = _disks_of(c, c.overlap > 0, p.n)
    fmax = float(np.max(np.hypot(F[touched, 0], F[touched, 1]))) if touched.any() else 0.0
    positive = f[f > 0]
    floor = max(fmax / WEAK_FRACTION, 1e-12 * float(positive.mean()) if positive.size else 0.0)
    load = f >= floor if floor > 0 else f > 0
    return f, floor, load, _disks_of(c, load, p.n)


def _disks_of(c, mask, n) -> np.ndarray:
    """Disks with at least one contact in ``mask``."""
    out = np.zeros(n, dtype=bool)
    out[c.a[mask]] = True
    out[c.b[mask & (c.b >= 0)]] = True
    return out


def _stress_scale(c, f, load) -> float:
    """λ_σ = ⟨f⟩/⟨d⟩ over the load-bearing contacts (disk pairs; walls when there are none)."""
    sel = load & (c.b >= 0)
    if not sel.any():
        sel = load
    return float(np.mean(f[sel]) / np.mean(c.distance[sel]))


def _hessian(p, L, rad, periodic, mode, floor, c, f, load, held):
    """Hessian of the protocol's energy over the held disks and load-bearing contacts, box
    modes weighted by their kinetic metric; and the dof index of each disk (−1: none)."""
    import scipy.sparse as sp

    alpha, kexp = force_exponents(p.contact_law)
    pt = p.pressure if p.scene is None else (
        p.scene.pressure if p.scene.stress_ratio == 1.0 else p.scene.stress)
    if getattr(p, "positions_lo", None) is not None:
        H, dof, box_dof = _dd_hessian(p, L, rad, mode, pt, c, f, load, held)
    else:
        H, _, dof, box_dof = newton.system(
            np.asarray(p.positions) / L, L, rad, periodic=periodic, scale_mode=mode,
            pressure=pt if mode else 1.0, alpha=alpha, kexp=kexp, gravity=p.gravity,
            rattler=~held, part="backbone", pin=False, fmin=floor)
    if mode and not np.isscalar(pt):
        # two pistons at σ_xx ≠ σ_yy: H is the Jacobian J of the generalised forces, not
        # symmetric; every eigenvalue λ of J has Re λ >= the lowest eigenvalue of (J + Jᵀ)/2
        # (its numerical range), so a stable symmetric part is sufficient for stability
        H = 0.5 * (H + H.T)
    n_live = int(np.count_nonzero(dof >= 0))
    w = np.ones(H.shape[0])
    if mode == 1:
        w[box_dof[0]] = n_live * float(L[0] ** 2 + L[1] ** 2) / 12.0
    elif mode == 2:
        w[box_dof[0]] = n_live * float(L[0] ** 2) / 12.0
        w[box_dof[1]] = n_live * float(L[1] ** 2) / 12.0
    D = sp.diags(1.0 / np.sqrt(w))
    return (D @ H @ D).tocsc(), dof


def network_hessian(x, rad, L, a, b, shift, law, f, *, delta=None, pressure=None, walls=None):
    """The sparse Hessian of a given contact network (CSC, double).

    Every contact is held, also where it has opened (the law continued, stiffness from |δ|):
    the Hessian of a network, not of the contacts the geometry has now.  The degrees of
    freedom are the displacements u and the log box scales λ of :mod:`packing.newton`
    (x ← (x + u) e^λ, docs/physics.md (3.9)).

    Parameters
    ----------
    x : ndarray, shape (n, 2)
        Real positions (the branch vector is x_b + shift ∘ L − x_a).
    rad : ndarray, shape (n,)
        Radii.
    L : ndarray, shape (2,)
    a, b : ndarray of int64, shape (m,)
        The disks of each pair contact (a != b).
    shift : ndarray of int64, shape (m, 2)
    law : (float, float)
        (α, k) of f = σ^(−k) (δ/σ)^(α−1) (:func:`packing.law.force_exponents`).
    f : ndarray, shape (m,)
        Each pair contact's force (its tension term −f/r (1 − n nᵀ)).
    delta : ndarray, shape (m,), optional
        Each pair contact's overlap, for its stiffness; default σ − r from ``x`` (pass the
        double-double overlap where δ is too small for the double distance to resolve).
    pressure : float or (float, float), optional
        Default None, a fixed box.  A float p_t: ℋ = U + p_t A with one common log box
        scale λ, one more row and column.  A pair (σ_xx, σ_yy): one scale per axis (two
        pistons, walls), two more rows and columns; row λ_a is ∂/∂λ of σ_aa A, so the matrix
        is the Jacobian of the generalised forces, not symmetric where σ_xx ≠ σ_yy
        (docs/physics.md (3.2a)).
    walls : (disk, wall, f, delta), optional
        Disk–wall contacts (walls x = 0, L_x, y = 0, L_y): arrays of shape (m_w,) of the disk,
        its wall (0 left, 1 right, 2 bottom, 3 top), the force and the overlap δ = r − h
        (stiffness from σ = 2r; None: from ``x``, as ``delta``).  A flat wall adds k_n along
        its normal only.

    Returns
    -------
    scipy.sparse.csc_matrix, shape (2n + s, 2n + s)
        Disk i's rows 2i, 2i + 1; the s = 0, 1 or 2 scales last (λ_x before λ_y).
    """
    import scipy.sparse as sp

    alpha, kexp = law
    d = x[b] + shift * L - x[a]
    r = np.hypot(d[:, 0], d[:, 1])
    nrm = d / r[:, None]
    sig = rad[a] + rad[b]
    dl = np.abs(sig - r if delta is None else np.asarray(delta, dtype=float))
    k = _stiffness(dl, sig, alpha, kexp)
    outer = nrm[:, :, None] * nrm[:, None, :]
    K = k[:, None, None] * outer - (f / r)[:, None, None] * (np.eye(2) - outer)
    n = x.shape[0]
    rows, cols, vals = [], [], []
    for p, q, sgn in ((a, a, 1.0), (b, b, 1.0), (a, b, -1.0), (b, a, -1.0)):
        for u in range(2):
            for v in range(2):
                rows.append(2 * p + u)
                cols.append(2 * q + v)
                vals.append(sgn * K[:, u, v])
    wall = _wall_terms(x, rad, L, law, walls)
    rows.append(2 * wall["disk"] + wall["axis"])
    cols.append(2 * wall["disk"] + wall["axis"])
    vals.append(wall["k"])
    m = 2 * n
    if pressure is not None:
        m = _add_scales(rows, cols, vals, m, f, d, nrm, K, k, a, b, wall, pressure, L)
    return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(m, m))


def _stiffness(delta, sig, alpha, kexp):
    """k_n = df/dδ of the law f = σ^(−k) (δ/σ)^(α−1) at overlaps |δ| (arrays)."""
    return sig ** (-kexp) * (alpha - 1.0) * (delta / sig) ** (alpha - 2.0) / sig


def _wall_terms(x, rad, L, law, walls):
    """The disk–wall contacts of :func:`network_hessian` as arrays: disk, axis, the sign
    ∂h/∂u (+1 left and bottom), the distance h, the force and the stiffness."""
    if walls is None:
        none = np.zeros(0)
        return dict(disk=np.zeros(0, np.int64), axis=np.zeros(0, np.int64), sign=none,
                    h=none, f=none, k=none)
    disk, wall, fw, dw = walls
    disk, wall = np.asarray(disk, dtype=np.int64), np.asarray(wall, dtype=np.int64)
    axis = wall // 2
    sign = np.where(wall % 2 == 0, 1.0, -1.0)
    h = wall_distance(x, L, disk, wall)
    dw = rad[disk] - h if dw is None else np.asarray(dw, dtype=float)
    k = _stiffness(np.abs(dw), 2.0 * rad[disk], *law)
    return dict(disk=disk.astype(np.int64), axis=axis.astype(np.int64), sign=sign, h=h,
                f=np.asarray(fw, dtype=float), k=k)


def _add_scales(rows, cols, vals, m, f, d, nrm, K, k, a, b, wall, pressure, L):
    """Append the box-scale rows and columns of :func:`network_hessian` (one common scale
    for a float ``pressure``, one per axis for a pair); returns the new size.

    Per pair, with C_ab = ∂²U/∂u_a∂λ_b at disk b (minus at disk a) and S_ab = ∂²U/∂λ_a∂λ_b
    (docs/physics.md (3.10)): C_ab = −f n_a δ_ab + K_ab d_b, S_ab = K_ab d_a d_b − f n_a d_a δ_ab;
    one common scale sums them, C = (k_n r − f) n and S = k_n r² − f r.  Per wall contact on
    axis a at distance h: ∂²U/∂u_a∂λ_a = ±(k_n h − f), ∂²U/∂λ_a² = k_n h² − f h.  σ_aa A adds
    to every entry of row λ_a."""
    two = not np.isscalar(pressure)
    if two:
        eye = np.eye(2)
        C = -f[:, None, None] * nrm[:, :, None] * eye + K * d[:, None, :]
        S = K * d[:, :, None] * d[:, None, :] - (f[:, None, None] * nrm[:, :, None]
                                                 * d[:, :, None] * eye)
    else:
        r = np.hypot(d[:, 0], d[:, 1])
        C = ((k * r - f)[:, None] * nrm)[:, :, None]
        S = (k * r * r - f * r)[:, None, None]
    box = (m, m + 1) if two else (m,)
    for p, sgn in ((b, 1.0), (a, -1.0)):
        for u in range(2):
            for s_, col in enumerate(box):
                rows += [2 * p + u, np.full(p.size, col)]
                cols += [np.full(p.size, col), 2 * p + u]
                vals += [sgn * C[:, u, s_], sgn * C[:, u, s_]]
    wmix = wall["sign"] * (wall["k"] * wall["h"] - wall["f"])
    wbox = np.asarray(box)[wall["axis"] if two else np.zeros_like(wall["axis"])]
    rows += [2 * wall["disk"] + wall["axis"], wbox]
    cols += [wbox, 2 * wall["disk"] + wall["axis"]]
    vals += [wmix, wmix]
    rows.append(wbox)
    cols.append(wbox)
    vals.append(wall["k"] * wall["h"] ** 2 - wall["f"] * wall["h"])
    if not two:
        rows.append(np.array([m]))
        cols.append(np.array([m]))
        vals.append(np.array([np.sum(S[:, 0, 0]) + 4.0 * pressure * L[0] * L[1]]))
        return m + 1
    area = L[0] * L[1]
    for u in range(2):
        for s_ in range(2):
            rows.append(np.array([box[u]]))
            cols.append(np.array([box[s_]]))
            vals.append(np.array([np.sum(S[:, u, s_]) + float(pressure[u]) * area]))
    return m + 2


def _dd_hessian(p, L, rad, mode, pt, c, f, load, held):
    """The Hessian of ``_hessian`` for a packing with double-double positions: over the
    load-bearing contacts ``c`` found in double-double, their overlaps and forces as found
    (the double distances cannot resolve δ there); the dof layout of :func:`newton.system`."""
    sel = load & (c.b >= 0) & (c.a != c.b)
    wall = load & (c.b < 0)
    pressure = None if mode == 0 else (pt if mode == 1 else np.broadcast_to(pt, 2))
    H = network_hessian(np.asarray(p.positions, dtype=float), rad, L, c.a[sel], c.b[sel],
                        c.shift[sel], force_exponents(p.contact_law), f[sel],
                        delta=c.overlap[sel], pressure=pressure,
                        walls=(c.a[wall], -1 - c.b[wall], f[wall], c.overlap[wall]))
    live = np.flatnonzero(held)
    dof = np.full(p.n, -1, dtype=np.int64)
    dof[live] = 2 * np.arange(live.size)
    idx = np.column_stack([2 * live, 2 * live + 1]).ravel()
    box_dof = np.full(2, -1)
    if mode:
        box_dof[:] = idx.size + np.arange(2) if mode == 2 else idx.size
        idx = np.append(idx, 2 * p.n + np.arange(mode))
    return H[idx][:, idx].tocsc(), dof, box_dof


def _lowest_modes(H, lam_sigma):
    """Eigenpairs of H from the bottom up to past SOFT·λ_σ (dense for small H)."""
    import scipy.sparse.linalg as spla

    m = H.shape[0]
    if m == 0:
        return np.empty(0), np.empty((0, 0))
    if m <= DENSE_MAX:
        vals, vecs = np.linalg.eigh(H.toarray())
        keep = max(int(np.searchsorted(vals, SOFT * lam_sigma, side="right")) + 1, K_START)
        return vals[:keep], vecs[:, :keep]
    v0 = np.random.default_rng(0).standard_normal(m)
    k = min(K_START, m - 2)
    while True:
        try:
            vals, vecs = spla.eigsh(H, k=k, sigma=-0.5 * SOFT * lam_sigma, which="LM", v0=v0)
        except spla.ArpackNoConvergence as exc:
            raise RuntimeError(f"ARPACK did not converge for k = {k}") from exc
        order = np.argsort(vals)
        vals, vecs = vals[order], vecs[:, order]
        if vals[-1] > SOFT * lam_sigma or k >= m - 2:
            return vals, vecs
        k = min(2 * k, m - 2)


def _classify(H, vals, vecs, dof, n, periodic) -> dict:
    """Split the computed modes (eigenvalues in units of λ_σ) into rattler modes, unstable
    and floppy ones, and find the carriers of the rattler modes.

    The soft subspace S (|λ| <= SOFT) is taken whole, since its modes can mix where they are
    degenerate: a disk holding at least ``CARRIER`` of S's weight carries a rattler mode; the
    directions of S that lie mostly off the carriers (singular values of S restricted to the
    other degrees of freedom) are extended, and their Rayleigh quotients say floppy or
    unstable.
    """
    if periodic:
        vals, vecs = _without_translations(H, vals, vecs, dof)
    soft = np.abs(vals) <= SOFT
    idx = np.flatnonzero(dof >= 0)
    carriers = np.zeros(n, dtype=bool)
    ext_vals = vals[vals < -SOFT]
    n_local = 0
    if soft.any():
        V = vecs[:, soft]
        share = (V[dof[idx]] ** 2 + V[dof[idx] + 1] ** 2).sum(axis=1)
        carry = idx[share >= CARRIER]
        carriers[carry] = True
        off = np.ones(V.shape[0], dtype=bool)
        off[dof[carry]] = False
        off[dof[carry] + 1] = False
        _, sv, wt = np.linalg.svd(V[off], full_matrices=False)
        ext = wt[sv ** 2 >= 0.5]
        n_local = int(np.count_nonzero(soft)) - ext.shape[0]
        if ext.size:
            ext_vals = np.concatenate([ext_vals, np.linalg.eigvalsh((ext * vals[soft]) @ ext.T)])
        if n_local == 0:
            carriers[:] = False
    rest = np.concatenate([ext_vals, vals[vals > SOFT]])
    return dict(vals=vals, carriers=carriers, n_rattler_modes=n_local,
                n_negative=int(np.count_nonzero(ext_vals < -ZERO)),
                n_zero=int(np.count_nonzero(np.abs(ext_vals) <= ZERO)),
                lowest=float(rest.min()) if rest.size else math.nan)


def _without_translations(H, vals, vecs, dof):
    """The computed modes with the two uniform translations of a periodic box projected out:
    Rayleigh–Ritz of H on the computed subspace less the translations (exact zero modes)."""
    idx = np.flatnonzero(dof >= 0)
    T = np.zeros((H.shape[0], 2))
    T[dof[idx], 0] = 1.0
    T[dof[idx] + 1, 1] = 1.0
    T /= math.sqrt(max(idx.size, 1))
    W = vecs - T @ (T.T @ vecs)
    u, sv, _ = np.linalg.svd(W, full_matrices=False)
    Q = u[:, sv > 0.5]
    mu, y = np.linalg.eigh(Q.T @ (H @ Q))
    return mu, Q @ y


def _message(cls, p, rattler, c) -> tuple[StabilityStatus, str]:
    """The status and its message."""
    rule = int(np.count_nonzero(c.rattler))
    hess = int(np.count_nonzero(rattler))
    extra = ""
    if cls["n_rattler_modes"]:
        extra += f"; {cls['n_rattler_modes']} soft local mode(s) mark rattlers"
    if hess != rule:
        extra += f"; {hess} rattlers by the Hessian, {rule} by the contact rule"
    if cls["n_negative"]:
        return StabilityStatus.UNSTABLE, (
            f"unstable: {cls['n_negative']} negative mode(s), lowest "
            f"{cls['lowest']:.2g} x <f>/<d>{extra}")
    if cls["n_zero"]:
        return StabilityStatus.FLOPPY, f"floppy: {cls['n_zero']} zero mode(s){extra}"
    return StabilityStatus.STABLE, f"stable: lowest mode {cls['lowest']:.3g} x <f>/<d>{extra}"


def _result(status, message, c, rattler, t0, **kw) -> Stability:
    """The Stability record with the counts over the backbone that ``rattler`` leaves
    (:func:`packing.contacts.with_rattlers`, the protocol's count of ``c``)."""
    cc = with_rattlers(c, rattler, "hessian")
    return Stability(status=status, message=message, rattler=cc.rattler,
                     n_backbone=cc.n_backbone, n_contacts=cc.n_contacts,
                     isostatic=cc.isostatic_count, excess=cc.excess,
                     seconds=time.perf_counter() - t0, **kw)
