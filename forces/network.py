"""The :class:`ContactNetwork` of a packing: contacts, rattlers, contact-law forces
(docs/physics.md §4).

Contact detection and the iterative rattler removal are :func:`packing.find_contacts`; this
module adds what the force analysis needs on top of it: branch vectors, the contact law, the
backbone index arrays and the networkx export.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from forces import _validate as v
from forces.solution import ForceSolution
from packing.contacts import WALL_NAMES, find_contacts, isostatic_count
from packing.validation import frozen as _frozen
from packing.packing import Box
from packing.law import CONTACT_LAWS, law_force


@dataclasses.dataclass(frozen=True, eq=False)
class ContactNetwork:
    """Contacts of a packing with everything the force solve needs.

    Contacts are indexed c = 0 … m−1 in the order of :func:`packing.find_contacts`; the m
    contacts include those of rattlers, and ``in_backbone`` marks the N_c backbone contacts.

    Attributes
    ----------
    positions : ndarray, shape (n, 2)
        Disk centres (small diameter = 1).
    radii : ndarray, shape (n,)
        Disk radii.
    box : packing.Box
        The box, L_x = ``box.Lx`` = ``box[0]``, L_y = ``box.Ly`` = ``box[1]``; unpacks as
        ``Lx, Ly = net.box`` (the same type as ``Packing.box``; a tuple (L_x, L_y) given to
        the constructor is turned into one).
    boundary : {"periodic", "walls"}
    contact_law : {"harmonic", "hertz", "harmonic_scaled", "hertz_scaled"}
        :mod:`packing.law`.
    gap_tol : float
        Surfaces closer than this (small diameters) counted as touching.
    gravity : float
        Gravity g >= 0 along −y (the scene's; 0 for imported packings unless given to
        :func:`contact_network`).  Each backbone disk then carries the weight m g = π r² g
        (unit areal density, as the minimiser applies it; docs/physics.md §5.1).
    i, j : ndarray of int64, shape (m,)
        The bodies of each contact: disks i < j (i == j for a disk touching its own periodic
        image), or j = −1 − w for wall w (0 left, 1 right, 2 bottom, 3 top).
    shift : ndarray of int64, shape (m, 2)
        Periodic image of j: the branch vector is x_j + shift ∘ L − x_i.
    normal : ndarray, shape (m, 2)
        Unit normal n_c from i towards j (towards the wall for wall contacts).
    branch : ndarray, shape (m, 2)
        Branch vector r_c = d_c n_c: centre of i to the centre of the image of j; for a wall
        contact, centre to the foot point on the wall (length h = centre–wall distance).  These
        are the vectors of the virial (docs/physics.md §5).
    distance : ndarray, shape (m,)
        |r_c|.
    sigma : ndarray, shape (m,)
        σ_c = r_i + r_j (2 r_i for walls).
    overlap : ndarray, shape (m,)
        δ_c = σ_c − d_c (r_i − h for walls); may be negative within ``gap_tol``.
    force : ndarray, shape (m,)
        Contact-law force f_c = (1/σ_c)(max(δ_c, 0)/σ_c)^(α−1), without the 1/σ_c for the
        ``_scaled`` laws (ε = 1; α = 2 harmonic, 5/2 Hertz; docs/physics.md Eqs. 2.2, 2.3).
        Compressive forces are positive.
    z : ndarray of int64, shape (n,)
        Contacts of each disk with non-rattlers and walls (0 for rattlers).
    rattler : ndarray of bool, shape (n,)
        Rattlers, those of ``packing.contacts`` (:mod:`packing.rattlers`: without gravity fewer
        than 3 contacts or all in one half-plane; under gravity, no non-negative set of contact
        forces balances the disk's weight; the Hessian's where a rattler of that rule touches a
        disk, docs/physics.md §4.2).
    in_backbone : ndarray of bool, shape (m,)
        Contacts between two non-rattlers (or a non-rattler and a wall).
    backbone : ndarray of int64, shape (N′,)
        Indices of the non-rattler disks, increasing.
    stress_rows : int
        Imposed stress rows of the isostatic count: 2 for a walled packing held by two pistons
        (the enthalpy protocol), else 1 (:func:`packing.isostatic_count`).
    backbone_contacts : ndarray of int64, shape (N_c,)
        Indices of the backbone contacts, increasing.
    positions_lo : ndarray, shape (n, 2), or None
        Low parts of double-double centres (``Packing.positions_lo``: a packing taken below the
        double-precision floor by :func:`packing.decompress`): the centres are
        ``positions + positions_lo``, and ``normal``, ``distance`` and ``overlap`` are their
        double-double values rounded.  None for double positions.
        :func:`forces.refine_forces` solves the forces on the double-double centres.

    Notes
    -----
    The same contacts as :class:`packing.Contacts`, under other names: ``i``, ``j``,
    ``in_backbone`` here are ``a``, ``b``, ``backbone`` there.  ``a`` and ``b`` are read-only
    aliases of ``i`` and ``j`` here; ``backbone`` is *not* an alias: here it holds the indices of
    the non-rattler disks, there the mask of the backbone contacts (``in_backbone`` here).
    """

    positions: np.ndarray
    radii: np.ndarray
    box: Box
    boundary: str
    contact_law: str
    gap_tol: float
    gravity: float
    i: np.ndarray
    j: np.ndarray
    shift: np.ndarray
    normal: np.ndarray
    branch: np.ndarray
    distance: np.ndarray
    sigma: np.ndarray
    overlap: np.ndarray
    force: np.ndarray
    z: np.ndarray
    rattler: np.ndarray
    in_backbone: np.ndarray
    backbone: np.ndarray
    backbone_contacts: np.ndarray
    stress_rows: int = 1
    positions_lo: np.ndarray | None = dataclasses.field(default=None, repr=False)

    def __post_init__(self):
        if not isinstance(self.box, Box):
            Lx, Ly = self.box
            object.__setattr__(self, "box", Box(float(Lx), float(Ly)))

    @property
    def a(self) -> np.ndarray:
        """Alias of ``i`` (the name :class:`packing.Contacts` uses)."""
        return self.i

    @property
    def b(self) -> np.ndarray:
        """Alias of ``j`` (the name :class:`packing.Contacts` uses)."""
        return self.j

    # -- counts ----------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of disks."""
        return int(self.radii.shape[0])

    @property
    def periodic(self) -> bool:
        return self.boundary == "periodic"

    @property
    def volume(self) -> float:
        """Box area V = L_x L_y."""
        return float(self.box[0] * self.box[1])

    @property
    def n_backbone(self) -> int:
        """N′: non-rattler disks."""
        return int(self.backbone.shape[0])

    @property
    def n_contacts(self) -> int:
        """N_c: backbone contacts (wall contacts included)."""
        return int(self.backbone_contacts.shape[0])

    @property
    def n_rattlers(self) -> int:
        return self.n - self.n_backbone

    @property
    def weights(self) -> np.ndarray:
        """(n,) weight m_i g = π r_i² g of every disk (force units; 0 without gravity)."""
        return math.pi * np.asarray(self.radii) ** 2 * self.gravity

    @property
    def backbone_weight(self) -> float:
        """Σ of the weights of the backbone disks (what the walls carry beyond the pistons)."""
        return float(np.sum(self.weights[self.backbone]))

    @property
    def is_wall(self) -> np.ndarray:
        """(m,) bool: disk–wall contacts."""
        return self.j < 0

    @property
    def isostatic_count(self) -> int:
        """Contacts of an isostatic backbone: 2(N′ − 1) + 1 periodic, 2N′ + 1 with walls, 2N′ + 2
        with two pistons (``stress_rows`` 2; docs/physics.md (4.2); the same count as
        ``Packing.excess``)."""
        return isostatic_count(self.n_backbone, self.periodic, self.stress_rows)

    @property
    def excess(self) -> int:
        """N_c minus the isostatic count."""
        return self.n_contacts - self.isostatic_count

    # -- contact-law quantities ------------------------------------------------------------
    def virial_stress(self, forces=None) -> np.ndarray:
        """Virial stress σ = (1/V) Σ_c f_c n_c ⊗ r_c over the backbone contacts, shape (2, 2).

        Compressive stress is positive; p = tr σ / 2 = (1/2V) Σ_c f_c |r_c| (docs/physics.md §5).
        ``forces`` (m,) defaults to the contact-law forces.
        """
        f = self.force if forces is None else forces_for(self, forces)
        c = self.backbone_contacts
        fc = f[c]
        return np.einsum("c,ca,cb->ab", fc, self.normal[c], self.branch[c]) / self.volume

    @property
    def pressure(self) -> float:
        """Virial pressure of the contact-law forces on the backbone, (1/2V) Σ_c f_c |r_c|.

        (``Packing.pressure`` also counts the overlaps of rattlers, which carry no force in a
        balanced backbone; the two agree to the minimiser's residual.)
        """
        c = self.backbone_contacts
        return float(np.sum(self.force[c] * self.distance[c]) / (2.0 * self.volume))

    @property
    def mean_force(self) -> float:
        """⟨f⟩ of the contact-law forces on the backbone contacts."""
        c = self.backbone_contacts
        return float(self.force[c].mean()) if c.size else 0.0

    # -- export ----------------------------------------------------------------------------
    def to_networkx(self):
        """The contact network as a ``networkx`` graph.

        Nodes 0 … n−1 are the disks, with attributes ``position`` (tuple), ``radius``, ``z``,
        ``rattler`` and ``kind="disk"``; walls touched by a disk are nodes named
        ``"wall:left"``, ``"wall:right"``, ``"wall:bottom"``, ``"wall:top"`` with
        ``kind="wall"``.  Every contact (rattler contacts included) is an edge with attributes
        ``contact`` (its index c), ``normal`` and ``branch`` (tuples, oriented from the
        lower-numbered disk to the higher one, or from the disk to the wall), ``distance``,
        ``overlap``, ``force`` (contact law), ``shift`` (periodic image) and ``backbone``.

        Returns a ``networkx.Graph`` when each pair of bodies shares at most one contact.  In
        tiny periodic boxes a disk can touch its own image (a self-loop) or touch another disk
        through two images; then a ``networkx.MultiGraph`` is returned, one edge per contact
        (edge key = the contact index), so no contact is lost.
        """
        import networkx as nx

        ii = self.i.tolist()
        jj = self.j.tolist()
        keys = [(a, b) for a, b in zip(ii, jj)]
        multi = len(set(keys)) < len(keys) or any(a == b for a, b in keys)
        g = nx.MultiGraph() if multi else nx.Graph()
        g.graph.update(box=tuple(self.box), boundary=self.boundary,
                       contact_law=self.contact_law, gap_tol=self.gap_tol)
        for k in range(self.n):
            g.add_node(k, kind="disk", position=tuple(map(float, self.positions[k])),
                       radius=float(self.radii[k]), z=int(self.z[k]),
                       rattler=bool(self.rattler[k]))

        def wall(b):
            name = "wall:" + WALL_NAMES[-1 - b]
            if name not in g:
                g.add_node(name, kind="wall")
            return name

        for c, (a, b) in enumerate(keys):
            attrs = dict(contact=c, normal=tuple(map(float, self.normal[c])),
                         branch=tuple(map(float, self.branch[c])),
                         distance=float(self.distance[c]), overlap=float(self.overlap[c]),
                         force=float(self.force[c]), shift=tuple(map(int, self.shift[c])),
                         backbone=bool(self.in_backbone[c]))
            other = b if b >= 0 else wall(b)
            if multi:
                g.add_edge(a, other, key=c, **attrs)
            else:
                g.add_edge(a, other, **attrs)
        return g

    def summary(self) -> dict:
        return dict(n=self.n, boundary=self.boundary, contact_law=self.contact_law,
                    gap_tol=self.gap_tol, n_backbone=self.n_backbone,
                    n_rattlers=self.n_rattlers, n_contacts=self.n_contacts,
                    n_wall_contacts=int(np.count_nonzero(self.is_wall & self.in_backbone)),
                    isostatic_count=self.isostatic_count, excess=self.excess,
                    pressure=self.pressure, gravity=self.gravity,
                    rattler_rule="gravity" if self.gravity > 0 else "zero load")


def contact_law_force(overlap, sigma, law="harmonic"):
    """Contact-law force magnitude f = −dU/dd, same shape as ``overlap`` (0 where δ <= 0).

    docs/physics.md §2 (:func:`packing.law.law_force`), ε = 1: ``harmonic`` / ``hertz``
    (default convention) U = (1/α)(δ/σ)^α, f = (1/σ)(δ/σ)^(α−1); ``harmonic_scaled`` /
    ``hertz_scaled`` U = (1/α) σ (δ/σ)^α, f = (δ/σ)^(α−1); α = 2 or 5/2.
    """
    law = v.choice("contact_law", law, CONTACT_LAWS)
    overlap, sigma = v.law_arrays(overlap, sigma)
    return law_force(overlap, sigma, law)


def contact_network(packing, *, gap_tol=0.0, gravity=None) -> ContactNetwork:
    """Build the :class:`ContactNetwork` of ``packing``.

    Parameters
    ----------
    packing : packing.Packing
        A jammed packing (``packing.jam``) or an imported one (``Packing.from_arrays``).
    gap_tol : float, optional
        Surfaces closer than ``gap_tol`` (small diameters, 0 ≤ gap_tol ≤ 0.5) count as touching,
        for packings made elsewhere whose contacts touch only to rounding (hard disks).  Default
        0: strict overlap, right for soft packings.  Contacts within the tolerance but not
        overlapping get contact-law force 0 (pass ``pressure=`` to the solve).
    gravity : float or array_like of shape (2,), optional
        Gravity g >= 0 along −y (or the vector (0, −g)); walls only.  Default: the packing's
        own (``packing.gravity``: its scene's, 0 for imported packings).  Give it for a packing
        made elsewhere under gravity; a tilted body force is refused.

    Returns
    -------
    ContactNetwork
        Frozen; see its attributes.  Rattlers are those of :func:`packing.find_contacts`
        under the rule of the gravity (docs/physics.md §4: without gravity fewer than 3
        contacts or all in one half-plane; with it, contacts that cannot balance the weight;
        removed iteratively).
    """
    p = v.packing_arg(packing)
    gap_tol = v.gap_tol(gap_tol)
    own = float(getattr(p, "gravity", 0.0) or 0.0)
    gravity = v.gravity(own if gravity is None else gravity, p.boundary)
    if float(getattr(p.box, "xy", 0.0) or 0.0) != 0.0:
        raise v.InputError(f"the box is sheared (tilt xy = {p.box.xy!r}): contact networks and "
                           f"the balance equations are built for rectangular boxes only")
    box = (float(p.box.Lx), float(p.box.Ly))
    if gap_tol == 0.0 and gravity == own:
        c = p.contacts  # cached on the packing
    else:
        c = find_contacts(p.positions, p.radii, box, p.boundary, gap_tol=gap_tol,
                          gravity=gravity)
    a = np.asarray(c.a, dtype=np.int64)
    b = np.asarray(c.b, dtype=np.int64)
    wall = b < 0
    r = np.asarray(p.radii)
    sigma = np.where(wall, 2.0 * r[a], r[a] + r[np.maximum(b, 0)])
    distance = np.asarray(c.distance, dtype=float)
    normal = np.asarray(c.normal, dtype=float)
    branch = normal * distance[:, None]
    force = contact_law_force(c.overlap, sigma, p.contact_law)
    backbone = np.flatnonzero(~c.rattler).astype(np.int64)
    bc = np.flatnonzero(c.backbone).astype(np.int64)
    return ContactNetwork(
        positions=_frozen(np.asarray(p.positions, dtype=float)), radii=_frozen(r), box=Box(*box),
        boundary=p.boundary, contact_law=p.contact_law, gap_tol=gap_tol, gravity=gravity,
        i=_frozen(a), j=_frozen(b), shift=_frozen(np.asarray(c.shift, dtype=np.int64)),
        normal=_frozen(normal), branch=_frozen(branch), distance=_frozen(distance),
        sigma=_frozen(sigma), overlap=_frozen(np.asarray(c.overlap, dtype=float)),
        force=_frozen(force), z=_frozen(np.asarray(c.z, dtype=np.int64)),
        rattler=_frozen(np.asarray(c.rattler, dtype=bool)),
        in_backbone=_frozen(np.asarray(c.backbone, dtype=bool)), backbone=_frozen(backbone),
        backbone_contacts=_frozen(bc), stress_rows=int(c.stress_rows),
        positions_lo=(None if p.positions_lo is None
                      else _frozen(np.asarray(p.positions_lo, dtype=float))),
    )


def network_arg(net):
    """The ``network`` argument of the force functions: a :class:`ContactNetwork`."""
    if not isinstance(net, ContactNetwork):
        raise v.InputError(f"network must be a forces.ContactNetwork (from "
                           f"forces.contact_network), got {type(net).__name__}")
    return net


def forces_for(net, forces):
    """Forces as an (m,) array over all contacts of ``net`` (accepts a ForceSolution, an (m,)
    array, or an (N_c,) array over the backbone contacts)."""
    m = net.i.shape[0]
    if isinstance(forces, ForceSolution):
        if forces.network is not net and forces.forces.shape[0] != m:
            raise v.InputError(f"forces is the solution of another network "
                               f"({forces.forces.shape[0]} contacts, this one has {m})")
        return np.asarray(forces.forces)
    f = v.array("forces", forces, shape=(None,))
    if f.shape[0] == m:
        return f
    if f.shape[0] == net.n_contacts:
        full = np.zeros(m)
        full[net.backbone_contacts] = f
        return full
    raise v.InputError(f"forces must have length {m} (all contacts) or {net.n_contacts} "
                       f"(backbone contacts), got {f.shape[0]}")
