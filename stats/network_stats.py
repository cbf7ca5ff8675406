"""Network-level statistics: contact populations, Z = 4 grain states, fabric P₄θ with its steric
bound, and the z distribution (docs/physics.md §6; paper Sec. II, the fabric P₄θ of Eq.
microdos).  The force–angle correlation on a grain is in :mod:`stats.correlation`.

Everything here takes a :class:`forces.ContactNetwork` and its forces (a
:class:`forces.ForceSolution`, an (m,) array over all contacts or an (N_c,) array over the backbone
contacts) and hands plain arrays to the array-level functions of :mod:`stats.grains`,
:mod:`stats.distribution` and :mod:`stats.fabric`.

Conventions
-----------
* A *contact end* is one side of a backbone contact seen from one of its disks: contact c between
  disks i and j has the end (i, c, +1) with outward normal n_c and the end (j, c, −1) with outward
  normal −n_c; a wall contact has only its disk end.  θ of an end is the direction of its outward
  normal (from the grain centre towards the contact), in [0, 2π).  A disk's z is its number of
  ends (``ContactNetwork.z``).
* *Bulk*: a disk whose centre is more than ``bulk`` small-disk diameters (the length unit) from
  every wall of a walled box (the paper drops grains within 4 diameters of the walls).  In a
  periodic box every disk is bulk.  Rattlers are never selected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stats import _validate as V
from stats import grains as G
from stats.angles import wrap


POPULATIONS = ("backbone", "z4", "bulk", "z4_bulk")


# ------------------------------------------------------------------------------------------------
# argument helpers
# ------------------------------------------------------------------------------------------------

def network_arg(network):
    """The ``network`` argument: a forces.ContactNetwork (the check of forces, one home)."""
    from forces.network import network_arg as _network_arg

    return _network_arg(network)


def forces_arg(network, forces):
    """(m,) float64 forces over all contacts of ``network`` (0 off the backbone)."""
    from forces.network import forces_for
    from forces.solution import ForceSolution

    if forces is None:
        raise V.InputError("forces must be given: a forces.ForceSolution or an array of contact "
                           "forces (network.force for the contact-law forces)")
    if isinstance(forces, ForceSolution) and forces.network is not network:
        if forces.forces.shape[0] != network.i.shape[0]:
            raise V.InputError(f"forces is the solution of another network "
                               f"({forces.forces.shape[0]} contacts, this one has "
                               f"{network.i.shape[0]})")
    f = np.array(forces_for(network, forces), dtype=np.float64)
    f[~np.asarray(network.in_backbone)] = 0.0
    return f


def bulk_arg(bulk):
    if bulk is None:
        return None
    return V.real("bulk", bulk, nonnegative=True)


def bulk_mask(network, bulk) -> np.ndarray:
    """(n,) bool: disks whose centre is more than ``bulk`` (small diameters) from every wall.

    All True in a periodic box, and for ``bulk=None``.  Rattlers are not excluded here.
    """
    net = network_arg(network)
    b = bulk_arg(bulk)
    n = net.n
    if b is None or net.periodic:
        return np.ones(n, dtype=bool)
    x, y = net.positions[:, 0], net.positions[:, 1]
    lx, ly = net.box
    return (x > b) & (x < lx - b) & (y > b) & (y < ly - b)


# ------------------------------------------------------------------------------------------------
# contact ends
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ContactEnds:
    """The backbone contact ends of a network, grouped by disk (CSR).

    Attributes
    ----------
    grain : ndarray of int64, shape (e,)
        Disk of each end, non-decreasing.
    contact : ndarray of int64, shape (e,)
        Contact index c of each end.
    sign : ndarray of int64, shape (e,)
        +1 for the i end (outward normal n_c), −1 for the j end (outward normal −n_c).
    partner : ndarray of int64, shape (e,)
        The body on the other side: a disk index, or −1 − w for wall w.
    normal : ndarray, shape (e, 2)
        Outward unit normal sign · n_c.
    theta : ndarray, shape (e,)
        Direction of ``normal`` in [0, 2π) (radians).
    offsets : ndarray of int64, shape (n + 1,)
        Ends of disk k are ``offsets[k]:offsets[k + 1]``.
    """

    grain: np.ndarray
    contact: np.ndarray
    sign: np.ndarray
    partner: np.ndarray
    normal: np.ndarray
    theta: np.ndarray
    offsets: np.ndarray

    @property
    def count(self) -> np.ndarray:
        """(n,) ends per disk (equals ``ContactNetwork.z``)."""
        return np.diff(self.offsets)


def contact_ends(network) -> ContactEnds:
    """The backbone contact ends of ``network`` grouped by disk (see :class:`ContactEnds`)."""
    net = network_arg(network)
    bc = np.asarray(net.backbone_contacts)
    i = np.asarray(net.i)[bc]
    j = np.asarray(net.j)[bc]
    pair = j >= 0
    grain = np.concatenate([i, j[pair]])
    contact = np.concatenate([bc, bc[pair]])
    sign = np.concatenate([np.ones(bc.size, np.int64), -np.ones(int(pair.sum()), np.int64)])
    partner = np.concatenate([j, i[pair]])
    order = np.argsort(grain, kind="stable")
    grain, contact, sign, partner = grain[order], contact[order], sign[order], partner[order]
    normal = np.asarray(net.normal)[contact] * sign[:, None]
    theta = wrap(np.arctan2(normal[:, 1], normal[:, 0]))
    offsets = np.zeros(net.n + 1, dtype=np.int64)
    np.cumsum(np.bincount(grain, minlength=net.n), out=offsets[1:])
    return ContactEnds(grain, contact, sign, partner, normal, theta, offsets)


def _end_rows(ends, grains, z):
    """(len(grains), z) indices into the ends of disks that all have exactly z ends."""
    start = ends.offsets[grains]
    return start[:, None] + np.arange(z)[None, :]


# ------------------------------------------------------------------------------------------------
# populations
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ContactPopulation:
    """A population of contact forces for P(f) (feed ``forces`` to :func:`force_distribution`).

    Attributes
    ----------
    population : str
        ``"backbone"``: every backbone contact once (wall contacts included).  ``"bulk"``:
        backbone contacts between two bulk disks, once each.  ``"z4"``: the forces on the Z = 4
        disks, one per (grain, contact) end — a contact between two Z = 4 disks counts twice, as
        in P(f) = ∫ρ(g) δ(f − f(g)) dg of the paper's Z = 4 comparison.  ``"z4_bulk"``: the same
        for bulk Z = 4 disks.
    forces : ndarray, shape (q,)
        The forces (force units), contact order, each repeated ``multiplicity`` times.
    contacts : ndarray of int64, shape (q,)
        The contact index of each entry of ``forces``.
    mask : ndarray of bool, shape (m,)
        Contacts of the network in the population (multiplicity > 0).
    multiplicity : ndarray of int64, shape (m,)
        0, 1 or 2 (z4 populations) entries per contact.
    bulk : float or None
        The bulk distance used (small diameters).
    n_grains : int
        Disks whose ends were counted (z4 populations; backbone disks otherwise).
    """

    population: str
    forces: np.ndarray
    contacts: np.ndarray
    mask: np.ndarray
    multiplicity: np.ndarray
    bulk: float | None
    n_grains: int


def contact_populations(network, forces, *, population="backbone", bulk=4.0) -> ContactPopulation:
    """Select a population of contacts for P(f) (paper: the Z = 4 grains more than 4 diameters
    from the walls).

    Parameters
    ----------
    network : forces.ContactNetwork
    forces : ForceSolution or array_like, shape (m,) or (N_c,)
        Contact forces (force units).
    population : {"backbone", "z4", "bulk", "z4_bulk"}
        See :class:`ContactPopulation`.
    bulk : float
        Bulk distance in small diameters (used by ``"bulk"`` and ``"z4_bulk"``; in a periodic box
        every disk is bulk).

    Returns
    -------
    ContactPopulation
    """
    net = network_arg(network)
    f = forces_arg(net, forces)
    V.choice("population", population, POPULATIONS)
    b = bulk_arg(bulk)
    use_bulk = population in ("bulk", "z4_bulk")
    inb = bulk_mask(net, b if use_bulk else None)
    m = net.i.shape[0]
    mult = np.zeros(m, dtype=np.int64)
    if population in ("backbone", "bulk"):
        sel = np.asarray(net.in_backbone).copy()
        if use_bulk:
            jj = np.asarray(net.j)
            sel &= inb[net.i] & (jj >= 0) & inb[np.maximum(jj, 0)]
        mult[sel] = 1
        n_grains = int(np.count_nonzero(~net.rattler & inb))
    else:
        ends = contact_ends(net)
        grains = np.flatnonzero((np.asarray(net.z) == 4) & ~net.rattler & inb)
        rows = _end_rows(ends, grains, 4).ravel()
        np.add.at(mult, ends.contact[rows], 1)
        n_grains = int(grains.size)
    contacts = np.repeat(np.arange(m, dtype=np.int64), mult)
    return ContactPopulation(population, f[contacts], contacts, mult > 0, mult, b if use_bulk
                             else None, n_grains)


# ------------------------------------------------------------------------------------------------
# Z = 4 grains
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class NetworkGrains:
    """The Z = 4 backbone disks of a network with their grain states (data labelling).

    Attributes
    ----------
    grains : ndarray of int64, shape (n,)
        Disk indices.
    states : GrainStates
        g = (w_x, w_y, θ₁..θ₄) sorted ccw with θ₁ smallest; θ the direction from the grain to
        each contact.
    contacts : ndarray of int64, shape (n, 4)
        Contact index of each sorted contact.
    partners : ndarray of int64, shape (n, 4)
        The body touched at each sorted contact (disk index, or −1 − w for wall w).
    n_candidates : int
        Z = 4 (bulk) backbone disks before dropping.
    n_nonpositive : int
        Dropped because a force was <= 0 (with ``positive=True``).
    """

    grains: np.ndarray
    states: G.GrainStates
    contacts: np.ndarray
    partners: np.ndarray
    n_candidates: int
    n_nonpositive: int

    @property
    def n(self) -> int:
        return int(self.grains.shape[0])


def network_grains(network, forces, *, z=4, bulk=None, positive=True, mask=None) -> NetworkGrains:
    """Z = 4 backbone disks of a network and their grain states g (docs/physics.md §6).

    Parameters
    ----------
    network : forces.ContactNetwork
    forces : ForceSolution or array_like
        Contact forces (force units).
    z : int
        Must be 4 (the grain state g of the paper is defined for Z = 4).
    bulk : float, optional
        Keep only disks more than ``bulk`` small diameters from every wall.
    positive : bool
        Drop grains with a force <= 0 (they have no cone coordinates; counted in
        ``n_nonpositive``); with False, negative (tensile) forces raise an InputError.
    mask : array_like of bool, shape (n_disks,), optional
        Further restrict the disks (e.g. the grains of a layer).

    Returns
    -------
    NetworkGrains
    """
    net = network_arg(network)
    f = forces_arg(net, forces)
    z = V.integer("z", z, minimum=1)
    if z != 4:
        raise V.InputError(f"z must be 4 (the grain state g = (w_x, w_y, θ₁..θ₄) is defined for "
                           f"Z = 4 grains), got {z}")
    sel = (np.asarray(net.z) == 4) & ~np.asarray(net.rattler) & bulk_mask(net, bulk)
    if mask is not None:
        sel &= V.mask("mask", mask, net.n)
    ends = contact_ends(net)
    grains = np.flatnonzero(sel)
    rows = _end_rows(ends, grains, 4)
    fg = f[ends.contact[rows]] if grains.size else np.zeros((0, 4))
    n_cand = int(grains.size)
    n_bad = 0
    if positive:
        ok = np.all(fg > 0, axis=1)
        n_bad = int(np.count_nonzero(~ok))
        grains, rows, fg = grains[ok], rows[ok], fg[ok]
    th = ends.theta[rows] if grains.size else np.zeros((0, 4))
    states = G.grain_states(fg.reshape(-1, 4), th.reshape(-1, 4))
    r = np.arange(grains.size)[:, None]
    contacts = ends.contact[rows][r, states.order] if grains.size else np.zeros((0, 4), np.int64)
    partners = ends.partner[rows][r, states.order] if grains.size else np.zeros((0, 4), np.int64)
    return NetworkGrains(grains, states, contacts, partners, n_cand, n_bad)


def grain_states_from_network(network, forces, z=4, bulk=None) -> G.GrainStates:
    """Grain states of the Z = 4 backbone disks (θ = direction from the grain to each contact),
    dropping grains with a force <= 0.  See :func:`network_grains` for the indices."""
    return network_grains(network, forces, z=z, bulk=bulk).states


# ------------------------------------------------------------------------------------------------
# fabric
# ------------------------------------------------------------------------------------------------

def contact_angles(network, *, bulk=None) -> np.ndarray:
    """Directions θ (radians, [0, 2π)) of every backbone contact end of (bulk) disks.

    Each disk–disk contact appears twice (θ and θ + π), so the distribution is symmetric under
    θ -> θ + π, as the fabric of a packing must be; wall ends appear once.
    """
    net = network_arg(network)
    ends = contact_ends(net)
    keep = bulk_mask(net, bulk)[ends.grain]
    return ends.theta[keep]


def network_fabric(network, *, bulk=None, forces=None):
    """Fabric tensor F = ⟨n ⊗ n⟩ of the backbone contact ends, its anisotropy and direction
    (:func:`stats.fabric_tensor`); ``forces`` gives the force-weighted fabric."""
    net = network_arg(network)
    from stats.fabric import fabric_tensor

    ends = contact_ends(net)
    keep = bulk_mask(net, bulk)[ends.grain]
    w = None if forces is None else forces_arg(net, forces)[ends.contact[keep]]
    return fabric_tensor(ends.theta[keep], weights=w)


@dataclass(frozen=True)
class ZDistribution:
    """Distribution of the coordination number z of the backbone disks.

    Attributes
    ----------
    z : ndarray of int64, shape (k,)
        The values 0 … max z (0 = rattlers, counted only when ``include_rattlers``).
    counts : ndarray of int64, shape (k,)
    fraction : ndarray, shape (k,)
        counts / Σ counts.
    mean : float
        Mean z over the counted disks.
    n : int
        Disks counted.
    n_rattlers : int
    """

    z: np.ndarray
    counts: np.ndarray
    fraction: np.ndarray
    mean: float
    n: int
    n_rattlers: int


def z_distribution(network, *, bulk=None, include_rattlers=False) -> ZDistribution:
    """Histogram of z over the (bulk) backbone disks (rattlers at z = 0 if asked)."""
    net = network_arg(network)
    keep = bulk_mask(net, bulk)
    if not include_rattlers:
        keep = keep & ~np.asarray(net.rattler)
    zz = np.where(net.rattler, 0, np.asarray(net.z))[keep]
    if zz.size == 0:
        raise V.InputError("no disks to count (all rattlers or none in the bulk)")
    counts = np.bincount(zz).astype(np.int64)
    return ZDistribution(np.arange(counts.size, dtype=np.int64), counts, counts / counts.sum(),
                         float(zz.mean()), int(zz.size), int(np.count_nonzero(net.rattler)))


@dataclass(frozen=True)
class P4Theta:
    """Joint contact-angle fabric P₄θ of the Z = 4 disks: their ccw gaps and orientation, with
    the steric-exclusion bound each gap must respect (paper Sec. II: P₄θ enforces steric
    exclusion in the first coordination shell).

    Attributes
    ----------
    grains : ndarray of int64, shape (n,)
    theta : ndarray, shape (n, 4)
        Contact angles, ccw sorted, θ₁ smallest in [0, 2π) (data labelling).
    gaps : ndarray, shape (n, 4)
        ccw gaps Δᵢ = θᵢ₊₁ − θᵢ, Δ₄ = 2π − (θ₄ − θ₁) (radians; sum 2π).
    orientation : ndarray, shape (n,)
        θ₁, the orientation of the set in the data labelling (radians).
    bound : ndarray, shape (n, 4)
        Steric minimum of each gap for hard disks of the radii involved (law of cosines,
        :func:`stats.steric_min_gap`; a wall neighbour is a disk of infinite radius:
        cos θ_min = (r − r_a)/(r + r_a); two walls: π/2).
    violation : ndarray of bool, shape (n, 4)
        gap < bound (possible with soft overlaps: slightly, of order the overlap).
    violation_fraction : float
        Fraction of the 4n gaps below their bound.
    min_margin : float
        min (gap − bound) over all gaps (radians; negative when some gap violates).
    min_ratio : float
        min gap / bound.
    """

    grains: np.ndarray
    theta: np.ndarray
    gaps: np.ndarray
    orientation: np.ndarray
    bound: np.ndarray
    violation: np.ndarray
    violation_fraction: float
    min_margin: float
    min_ratio: float

    @property
    def n(self) -> int:
        return int(self.grains.shape[0])


def _steric_bound(r, ra, rb, wall_a, wall_b):
    """Steric minimum angle between contacts with bodies a, b of a disk of radius r; a wall is
    the limit of an infinite radius."""
    out = np.empty(np.broadcast(r, ra).shape)
    both = wall_a & wall_b
    one_a = wall_a & ~wall_b
    one_b = wall_b & ~wall_a
    none = ~(wall_a | wall_b)
    if np.any(none):
        out[none] = G.steric_min_gap(r[none], ra[none], rb[none])
    for sel, other in ((one_a, rb), (one_b, ra)):
        if np.any(sel):
            rr, ro = r[sel], other[sel]
            out[sel] = np.arccos(np.clip((rr - ro) / (rr + ro), -1.0, 1.0))
    out[both] = 0.5 * math.pi
    return out


def p4theta(network, forces=None, *, bulk=None) -> P4Theta:
    """The joint fabric P₄θ of the Z = 4 backbone disks with steric checks.

    Parameters
    ----------
    network : forces.ContactNetwork
    forces : optional
        Not needed (angles only); accepted for a uniform call signature.
    bulk : float, optional
        Keep only disks more than ``bulk`` small diameters from every wall.

    Returns
    -------
    P4Theta
    """
    net = network_arg(network)
    if forces is not None:
        forces_arg(net, forces)  # not used, but a bad value is still refused
    # angles only: unit forces on every backbone contact keep every Z = 4 grain
    ng = network_grains(net, np.ones(net.i.shape[0]), bulk=bulk, positive=False)
    th = ng.states.theta
    gaps = G.sorted_gaps(th) if ng.n else np.zeros((0, 4))
    rad = np.asarray(net.radii)
    r = rad[ng.grains][:, None] * np.ones((1, 4))
    part = ng.partners
    wall = part < 0
    rp = np.where(wall, 1.0, rad[np.maximum(part, 0)])
    nxt = np.roll(np.arange(4), -1)
    bound = _steric_bound(r, rp, rp[:, nxt], wall, wall[:, nxt]) if ng.n else np.zeros((0, 4))
    viol = gaps < bound
    margin = gaps - bound
    return P4Theta(ng.grains, th, gaps, th[:, 0].copy() if ng.n else np.zeros(0), bound, viol,
                   float(viol.mean()) if viol.size else 0.0,
                   float(margin.min()) if margin.size else math.inf,
                   float((gaps / bound).min()) if gaps.size else math.inf)
