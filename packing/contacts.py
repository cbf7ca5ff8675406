"""Contacts, rattlers and the isostatic count of a packing (docs/physics.md §4).

This is the geometric contact detection that ``forces.contact_network`` builds on; it lives here
so that a :class:`~packing.Packing` can report its own isostaticity.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from packing import _kernels as K
from packing import _kernels_dd as KD
from packing import validation as v
from packing.rattlers import gravity_rattlers

WALL_NAMES = ("left", "right", "bottom", "top")
#: the unit normal from a disk towards each wall (in the order of WALL_NAMES)
WALL_NORMALS = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
WALL_NORMALS.setflags(write=False)


def wall_distance(x, L, disk, wall) -> np.ndarray:
    """h, the centre–wall distance of each disk–wall contact (``disk``, ``wall``: arrays of
    the disk and its wall, 0 left, 1 right, 2 bottom, 3 top) for centres ``x`` (n, 2) in the
    box ``L`` = (L_x, L_y), the walls at 0 and L: x, L_x − x, y or L_y − y."""
    axis = np.asarray(wall) // 2
    pos = x[disk, axis]
    return np.where(np.asarray(wall) % 2 == 0, pos, L[axis] - pos)


@dataclasses.dataclass(frozen=True)
class Contacts:
    """Geometric contacts of a packing.

    Attributes
    ----------
    a, b : ndarray of int64, shape (m,)
        The two bodies of each contact: disks a < b (a == b for a disk touching its own periodic
        image), or b = −1 − w for wall w (0 left, 1 right, 2 bottom, 3 top).
    shift : ndarray of int64, shape (m, 2)
        Periodic image of b: the branch vector is x_b + shift ∘ L − x_a.
    normal : ndarray, shape (m, 2)
        Unit contact normal from a towards b (towards the wall for wall contacts).
    distance : ndarray, shape (m,)
        Centre–centre distance (centre–wall distance for wall contacts).
    overlap : ndarray, shape (m,)
        δ = r_a + r_b − d (r_a − d for walls); negative within ``gap_tol`` of touching.
    rattler : ndarray of bool, shape (n,)
        Rattlers, removed iteratively (:mod:`packing.rattlers`): without gravity fewer than 3
        contacts or all in one half-plane; with gravity, no non-negative set of contact forces
        balances the disk's weight.
    z : ndarray of int64, shape (n,)
        Contacts of each disk with non-rattlers and walls (0 for rattlers).
    backbone : ndarray of bool, shape (m,)
        Contacts between non-rattlers (or a non-rattler and a wall).

    Notes
    -----
    :class:`forces.ContactNetwork` holds the same contacts under other names: ``a``, ``b``,
    ``backbone`` here are ``i``, ``j``, ``in_backbone`` there, and ``i``, ``j``, ``in_backbone``
    are read-only aliases here.  There, ``backbone`` means the indices of the non-rattler disks.
    """

    a: np.ndarray
    b: np.ndarray
    shift: np.ndarray
    normal: np.ndarray
    distance: np.ndarray
    overlap: np.ndarray
    rattler: np.ndarray
    z: np.ndarray
    backbone: np.ndarray
    periodic: bool
    gap_tol: float
    #: gravity g along −y the rattler rule used (0: the zero-load rule)
    gravity: float = 0.0
    #: imposed stress rows of the isostatic count (2: two pistons; :func:`isostatic_count`)
    stress_rows: int = 1
    #: which rule made ``rattler``: "zero load", "gravity" or "hessian" (:mod:`packing.hessian`)
    rule: str = ""

    @property
    def i(self) -> np.ndarray:
        """Alias of ``a`` (the name :class:`forces.ContactNetwork` uses)."""
        return self.a

    @property
    def j(self) -> np.ndarray:
        """Alias of ``b`` (the name :class:`forces.ContactNetwork` uses)."""
        return self.b

    @property
    def in_backbone(self) -> np.ndarray:
        """Alias of ``backbone``, the mask of backbone contacts (the name
        :class:`forces.ContactNetwork` uses)."""
        return self.backbone

    @property
    def rattler_rule(self) -> str:
        """"zero load" or "gravity" (the rules of :mod:`packing.rattlers`), or "hessian" where
        the Hessian decided (:func:`packing.hessian.stability`)."""
        if self.rule:
            return self.rule
        return "gravity" if self.gravity > 0 else "zero load"

    @property
    def n_backbone(self) -> int:
        """N′: disks that are not rattlers."""
        return int(np.count_nonzero(~self.rattler))

    @property
    def n_contacts(self) -> int:
        """N_c: contacts of the backbone (wall contacts included)."""
        return int(np.count_nonzero(self.backbone))

    @property
    def n_rattlers(self) -> int:
        return int(np.count_nonzero(self.rattler))

    @property
    def isostatic_count(self) -> int:
        """Contacts an isostatic backbone has (:func:`isostatic_count` with ``stress_rows``)."""
        return isostatic_count(self.n_backbone, self.periodic, self.stress_rows)

    @property
    def excess(self) -> int:
        """N_c minus the isostatic count (0 for an isostatic backbone)."""
        return self.n_contacts - self.isostatic_count


def isostatic_count(n_backbone: int, periodic: bool, stress_rows: int = 1) -> int:
    """Contacts an isostatic backbone of ``n_backbone`` disks has (docs/physics.md (4.2); the
    one home of the count, used by :class:`Contacts`, ``forces.ContactNetwork``, the verdict and
    :mod:`packing.hessian`).

    N_c,iso = 2N′ − t + s: 2N′ balance rows, less the t = 2 global translations of a periodic
    box (t = 0 with walls, which take the net force), plus s imposed stress rows: s = 1 for a
    fixed box or one common scale (the pressure fixes the force scale), s = 2 for two pistons
    (the enthalpy protocol with walls holds σ_xx and σ_yy).  0 for an empty backbone.

    Parameters
    ----------
    n_backbone : int
        N′ >= 0.
    periodic : bool
    stress_rows : {1, 2}
        s above (:func:`packing.hessian.stress_rows` gives it for a scene).
    """
    n_backbone = v.integer("n_backbone", n_backbone, minimum=0)
    if isinstance(stress_rows, bool) or stress_rows not in (1, 2):
        raise v.InputError(f"stress_rows must be 1 or 2, got {stress_rows!r}")
    if n_backbone == 0:
        return 0
    return 2 * n_backbone - (2 if periodic else 0) + stress_rows


def find_contacts(positions, radii, box, boundary="periodic", *, gap_tol=0.0,
                  gravity=0.0, stress_rows=1, positions_lo=None) -> Contacts:
    """Contacts (overlapping pairs and disk–wall overlaps) and rattlers.

    Parameters
    ----------
    positions : array_like, shape (n, 2)
        Real disk centres (periodic: any image; walls: inside [0, L_x] × [0, L_y]).
    radii : array_like, shape (n,)
        Disk *radii*, > 0.
    box : (L_x, L_y)
    boundary : {"periodic", "walls"}
    gap_tol : float
        Pairs with surface gap below ``gap_tol`` (in small diameters) count as contacts, so that
        hard-disk packings made by other programs, whose contacts touch to rounding, can be
        read.  Default 0: strict overlap, as for soft packings.
    gravity : float
        Gravity g >= 0 along −y (walls only).  g > 0 selects the gravity rattler rule of
        :mod:`packing.rattlers` (a disk is held when its contacts can balance its weight);
        0 the zero-load rule.
    stress_rows : {1, 2}
        Imposed stress rows of the isostatic count (:func:`isostatic_count`): 2 for a walled
        packing held by two pistons, default 1.
    positions_lo : array_like, shape (n, 2), optional
        Low parts of double-double positions (:func:`packing.refine`,
        :func:`packing.decompress`): the centres are ``positions + positions_lo``, and each
        contact's overlap and distance (pair or disk–wall) are computed in double-double and
        then rounded, so an overlap keeps its relative precision however small it is against
        L (docs/physics.md (3.11)).  Contacts within ``DD_MARGIN`` of touching in double are
        the candidates.
    """
    x = v.array("positions", positions, shape=(None, 2))
    n = x.shape[0]
    if n < 1:
        raise v.InputError("positions must hold at least 1 disk, got 0")
    r = v.array("radii", radii, shape=(n,), positive=True)
    L = v.array("box", box, shape=(2,), positive=True)
    v.choice("boundary", boundary, ("periodic", "walls"))
    gap_tol = v.real("gap_tol", gap_tol, nonnegative=True)
    gravity = v.real("gravity", gravity, nonnegative=True)
    v.choice("stress_rows", stress_rows, (1, 2))
    periodic = boundary == "periodic"
    if gravity > 0 and periodic:
        raise v.InputError(f"gravity needs boundary='walls' (in a periodic box nothing carries "
                           f"the weight), got gravity={gravity!r} with boundary='periodic'")
    s = x / L
    if periodic:
        s = s - np.floor(s)
        s[s >= 1.0] = 0.0
    s = np.ascontiguousarray(s)
    lo = None
    if positions_lo is not None:
        lo = v.array("positions_lo", positions_lo, shape=(n, 2))
    cap = 16 * n + 64
    while True:
        nl = np.empty((cap, 4), dtype=np.int64)
        count = K.build_neighbors(s, L, r, periodic, max(gap_tol, 1e-12), nl)
        if count >= 0:
            break
        cap = -count + 64
    if lo is None:
        a, b, shift, normal, dist = K.contact_list(s, L, r, periodic, gap_tol, nl, count)
        rb = np.where(b >= 0, r[np.maximum(b, 0)], 0.0)
        overlap = r[a] + rb - dist
    else:
        a, b, shift, normal, dist, overlap = _dd_contacts(x, lo, s, L, r, periodic, gap_tol, nl,
                                                          count)
    if gravity > 0:
        rattler = gravity_rattlers(n, a, b, normal)
    else:
        rattler, _ = K.rattler_mask(n, a, b, normal)
    backbone, z = _backbone(a, b, rattler)
    for arr in (a, b, shift, normal, dist, overlap, rattler, z, backbone):
        arr.setflags(write=False)
    return Contacts(a=a, b=b, shift=shift, normal=normal, distance=dist, overlap=overlap,
                    rattler=rattler, z=z, backbone=backbone, periodic=periodic, gap_tol=gap_tol,
                    gravity=float(gravity), stress_rows=stress_rows)


#: a pair within this gap in double (small diameters) is recomputed in double-double: far above
#: the rounding of a double centre distance (~1e-14 for L ~ 100), far below any overlap resolved
DD_MARGIN = 1e-10


def _dd_contacts(x, lo, s, L, r, periodic, gap_tol, nl, count):
    """The contact list of double-double positions x + lo: candidates within DD_MARGIN in
    double, overlaps and distances recomputed in double-double (pairs and disk–wall
    contacts)."""
    a, b, shift, normal, _ = K.contact_list(s, L, r, periodic, gap_tol + DD_MARGIN, nl, count)
    x, lo = np.ascontiguousarray(x), np.ascontiguousarray(lo)
    image = shift
    if periodic:
        # the neighbour search wrapped s = x/L into [0, 1): the images refer to the wrapped
        # centres
        wrap = np.floor(x / L).astype(np.int64)
        wrap[(x / L - np.floor(x / L)) >= 1.0] += 1
        image = np.ascontiguousarray(shift - wrap[np.maximum(b, 0)] + wrap[a])
    pair = b >= 0
    ph, pl = np.empty(int(pair.sum())), np.empty(int(pair.sum()))
    KD.overlaps(x, lo, r, L, np.ascontiguousarray(a[pair]), np.ascontiguousarray(b[pair]),
                np.ascontiguousarray(image[pair]), ph, pl)
    wh, wl = np.empty(a.size - ph.size), np.empty(a.size - ph.size)
    KD.wall_overlaps(x, lo, r, L, np.ascontiguousarray(a[~pair]),
                     np.ascontiguousarray(-1 - b[~pair]), wh, wl)
    dh = np.empty(a.size)
    dh[pair], dh[~pair] = ph, wh
    keep = dh > -gap_tol
    a, b, shift, normal = a[keep], b[keep], np.ascontiguousarray(shift[keep]), normal[keep]
    overlap = dh[keep]           # the double-double overlap rounded (|lo| <= ulp(hi)/2)
    rb = np.where(b >= 0, r[np.maximum(b, 0)], 0.0)
    dist = (r[a] + rb) - overlap
    return a, b, shift, np.ascontiguousarray(normal), dist, overlap


def _backbone(a, b, rattler):
    """(backbone contact mask, coordination z per disk) of contacts (a, b) given the rattlers:
    contacts between non-rattlers or a non-rattler and a wall."""
    backbone = ~rattler[a] & ((b < 0) | ~rattler[np.maximum(b, 0)])
    z = np.zeros(rattler.shape[0], dtype=np.int64)
    np.add.at(z, a[backbone], 1)
    bb = b[backbone]
    np.add.at(z, bb[bb >= 0], 1)
    return backbone, z


def with_rattlers(contacts: Contacts, rattler, rule: str) -> Contacts:
    """``contacts`` with another rattler mask (``z`` and ``backbone`` follow it), named ``rule``.

    Parameters
    ----------
    contacts : Contacts
    rattler : array_like of bool, shape (n,)
    rule : str
        The rule's name, as ``Contacts.rattler_rule`` reports it (e.g. "hessian").
    """
    c = contacts
    rattler = np.array(rattler, dtype=bool)
    if rattler.shape != c.rattler.shape:
        raise v.InputError(f"rattler must have shape {c.rattler.shape}, got {rattler.shape}")
    backbone, z = _backbone(c.a, c.b, rattler)
    for arr in (rattler, z, backbone):
        arr.setflags(write=False)
    return dataclasses.replace(c, rattler=rattler, z=z, backbone=backbone, rule=rule)


@dataclasses.dataclass(frozen=True)
class Psi6:
    """Bond-orientational order (:func:`psi6`); unpacks and indexes like the tuple
    ``(global_order, local_order)`` it replaces (``glob, loc = packing.psi6(...)``).

    Attributes
    ----------
    global_order : float
        |⟨ψ6_i⟩|, the modulus of the mean over disks.
    local_order : float
        ⟨|ψ6_i|⟩, the mean of the moduli.
    """

    global_order: float
    local_order: float

    def __iter__(self):
        return iter((self.global_order, self.local_order))

    def __len__(self):
        return 2

    def __getitem__(self, k):
        return (self.global_order, self.local_order)[k]


def psi6(positions, radii, box, boundary="periodic", *, contacts: Contacts | None = None) -> Psi6:
    """Bond-orientational order of the contact network.

    ψ6_i = (1/z_i) Σ_c exp(6iθ_c) over disk i's contacts with other disks (rattlers excluded).
    Returns :class:`Psi6` (|⟨ψ6⟩| global, ⟨|ψ6_i|⟩ local; unpacks as that pair): both near 1
    for a triangular crystal, near 0 / ~0.3–0.5 for an amorphous packing.
    """
    c = contacts if contacts is not None else find_contacts(positions, radii, box, boundary)
    n = len(c.rattler)
    sel = c.backbone & (c.b >= 0) & (c.a != c.b)
    th = np.arctan2(c.normal[sel, 1], c.normal[sel, 0])
    e = np.exp(6j * th)
    acc = np.zeros(n, dtype=complex)
    cnt = np.zeros(n)
    np.add.at(acc, c.a[sel], e)
    np.add.at(acc, c.b[sel], e)  # exp(6i(θ+π)) = exp(6iθ)
    np.add.at(cnt, c.a[sel], 1)
    np.add.at(cnt, c.b[sel], 1)
    ok = cnt > 0
    if not np.any(ok):
        return Psi6(global_order=0.0, local_order=0.0)
    local = acc[ok] / cnt[ok]
    return Psi6(global_order=float(abs(local.mean())), local_order=float(np.abs(local).mean()))
