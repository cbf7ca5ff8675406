"""One packing's measurements for jamming criticality (docs/physics.md §4, §11): the bucklers
and the small forces (:func:`bucklers`), the gaps of nearly touching pairs (:func:`contact_gaps`)
and both together with Δz and φ (:func:`packing_sample`), with the floors below which an
ensemble's values are not resolved (:func:`precision_floors`).

Forces are those of :func:`forces.solve_forces`, in units of the packing's mean backbone force
⟨f⟩; gaps h = d/σ − 1 with σ = r_i + r_j the sum of the two *radii*.  The ensemble fits and the
mean-field exponents are in :mod:`stats.jamming.exponents`.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from stats import _validate as V

#: localized-force rules of :func:`bucklers`
RULES = ("weakest", "all")


# ------------------------------------------------------------------------------ bucklers ---
@dataclasses.dataclass(frozen=True)
class Bucklers:
    """The bucklers of a contact network and the split of its backbone forces.

    Attributes
    ----------
    disks : ndarray of int64, shape (b,)
        Bucklers: backbone disks with exactly d + 1 = 3 backbone contacts, increasing.
    contacts : ndarray of int64, shape (b, 3)
        Their three contacts (network contact indices).
    sines : ndarray, shape (b, 3)
        For contact k of a buckler, |sin| of the angle between the normals of the other two:
        by Lami's theorem the balanced forces are f_k = C·sines_k, C > 0.
    weak : ndarray of int64, shape (b,)
        Which of the three (0, 1, 2) is the weak contact: argmin of ``sines``.
    localized : ndarray of int64, shape (k,)
        Backbone contacts whose forces are *localized*, increasing, each once (two bucklers may
        share their weak contact).
    extended : ndarray of int64, shape (m,)
        All other backbone contacts, increasing.
    rule : {"weakest", "all"}
        See :func:`bucklers`.
    n_backbone : int
        N′.
    n_mismatch : int
        Bucklers whose weakest solved force is not on the geometric weak contact (−1 when no
        forces were given).  Lami's theorem makes this 0 for balanced forces up to exact ties.
    """

    disks: np.ndarray
    contacts: np.ndarray
    sines: np.ndarray
    weak: np.ndarray
    localized: np.ndarray
    extended: np.ndarray
    rule: str
    n_backbone: int
    n_mismatch: int

    @property
    def fraction(self) -> float:
        """Bucklers per backbone disk."""
        return self.disks.size / self.n_backbone if self.n_backbone else math.nan

    def summary(self) -> dict:
        return dict(n_bucklers=int(self.disks.size), n_backbone=self.n_backbone,
                    fraction=self.fraction, n_localized=int(self.localized.size),
                    n_extended=int(self.extended.size), rule=self.rule,
                    n_mismatch=self.n_mismatch)


def _network(network):
    from forces import ContactNetwork

    if not isinstance(network, ContactNetwork):
        raise V.InputError(f"network must be a forces.ContactNetwork, got "
                           f"{type(network).__name__}")
    return network


def bucklers(network, forces=None, *, rule="weakest") -> Bucklers:
    """Find the bucklers of a contact network and split its backbone forces.

    A *buckler* (Charbonneau, Corwin, Parisi, Zamponi 2015) is a non-rattler with exactly
    d + 1 = 3 contacts.  Its three contact directions cannot lie in a half-plane (it would be a
    rattler); when two of them are nearly opposite, the disk can buckle sideways across the line
    they form, and the third contact — the one that stops it — carries a weak force.  That
    force is *localized*: its statistics are those of the buckling excitation, not of the
    extended force network.

    Rule implemented (``rule="weakest"``, the default): for each buckler the localized contact
    is the one opposite the most nearly antiparallel pair, i.e. contact k minimising
    |sin ∠(n_i, n_j)| of the other two normals.  For a disk in balance Lami's theorem gives
    f_k ∝ |sin ∠(n_i, n_j)|, so this is exactly the buckler's weakest force (checked:
    ``n_mismatch``); when two contacts are nearly opposite it is also the contact most nearly
    perpendicular to their line.  Every other backbone contact — the two strong contacts of
    each buckler included — is *extended*.  The geometric choice does not read the forces, so
    the split is fixed by the network alone.

    How sure is this reading of the 2015 paper: it identifies bucklers by their d + 1 contacts,
    and its abstract speaks of separating the contribution of the *particles* that give rise to
    localized buckling excitations; we could not check from its text whether only the weak
    contact or all d + 1 contacts of a buckler went into the localized population.  The
    default follows the weak-contact reading (the force the buckling mode acts on);
    ``rule="all"`` counts all three contacts of a buckler as localized (the particle reading).
    The two strong contacts are not always strong in absolute terms — a lightly loaded buckler
    has three small forces — so the choice moves some small forces between the populations,
    and both should be reported (``benchmarks/criticality.py`` does).

    Parameters
    ----------
    network : forces.ContactNetwork
    forces : array_like, shape (m,), optional
        Forces on all m contacts (e.g. ``solve_forces(network).forces``); only used to count
        ``n_mismatch``.
    rule : {"weakest", "all"}

    Returns
    -------
    Bucklers
    """
    net = _network(network)
    V.choice("rule", rule, RULES)
    m = net.i.shape[0]
    f = None
    if forces is not None:
        f = V.array("forces", forces, shape=(m,))
    bc = np.asarray(net.backbone_contacts, dtype=np.int64)
    # incidences (disk, contact, outward normal): i sees n_c, a disk j sees −n_c
    disk_j = net.j[bc] >= 0
    inc_disk = np.concatenate([net.i[bc], net.j[bc][disk_j]])
    inc_c = np.concatenate([bc, bc[disk_j]])
    inc_n = np.concatenate([net.normal[bc], -net.normal[bc][disk_j]])
    order = np.argsort(inc_disk, kind="stable")
    inc_disk, inc_c, inc_n = inc_disk[order], inc_c[order], inc_n[order]
    count = np.bincount(inc_disk, minlength=net.n)
    disks = np.flatnonzero((count == 3) & ~np.asarray(net.rattler)).astype(np.int64)
    start = np.searchsorted(inc_disk, disks)
    rows = start[:, None] + np.arange(3)[None, :]
    contacts = inc_c[rows].reshape(-1, 3)
    nrm = inc_n[rows].reshape(-1, 3, 2)
    a, b = np.roll(nrm, -1, axis=1), np.roll(nrm, -2, axis=1)
    sines = np.abs(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])
    weak = np.argmin(sines, axis=1).astype(np.int64) if disks.size else np.zeros(0, np.int64)
    if rule == "weakest":
        localized = np.unique(contacts[np.arange(disks.size), weak])
    else:
        localized = np.unique(contacts)
    extended = np.setdiff1d(bc, localized)
    n_mismatch = -1
    if f is not None:
        n_mismatch = int(np.count_nonzero(np.argmin(f[contacts], axis=1) != weak)) \
            if disks.size else 0
    out = [disks, contacts, sines, weak, localized.astype(np.int64), extended.astype(np.int64)]
    for arr in out:
        arr.setflags(write=False)
    return Bucklers(*out, rule=rule, n_backbone=net.n_backbone, n_mismatch=n_mismatch)


# ---------------------------------------------------------------------------------- gaps ---
@dataclasses.dataclass(frozen=True)
class Gaps:
    """Gaps of the non-contacting neighbour pairs of backbone disks.

    Attributes
    ----------
    h : ndarray, shape (k,)
        h = d/σ − 1 > 0 (σ = r_i + r_j, the sum of the *radii*; d the centre distance, nearest
        periodic image), for every pair of backbone disks with 0 < h <= h_max that is not a
        contact, increasing.
    i, j : ndarray of int64, shape (k,)
        The two disks of each gap, i < j.
    n_backbone : int
        N′ (the cumulative count per disk is Z(h) = 2·#{gaps <= h}/N′).
    h_max : float
    """

    h: np.ndarray
    i: np.ndarray
    j: np.ndarray
    n_backbone: int
    h_max: float

    def summary(self) -> dict:
        return dict(n_gaps=int(self.h.size), n_backbone=self.n_backbone, h_max=self.h_max,
                    h_min=float(self.h[0]) if self.h.size else math.nan)


def contact_gaps(network, *, h_max=0.5) -> Gaps:
    """Gaps h = d/σ − 1 between backbone disks that nearly touch but are not in contact.

    Parameters
    ----------
    network : forces.ContactNetwork
    h_max : float
        Largest gap kept (0 < h_max <= 2), in units of σ = r_i + r_j (sum of radii).

    Returns
    -------
    Gaps

    Notes
    -----
    Pairs with surface gap d − σ below the network's ``gap_tol`` are contacts and left out.
    Periodic boxes must be wider than twice the search distance (2 r_max (1 + h_max)) so that
    the nearest image is the only one in range.
    """
    from scipy.spatial import cKDTree

    net = _network(network)
    h_max = V.real("h_max", h_max, positive=True, maximum=2.0)
    bb = np.asarray(net.backbone, dtype=np.int64)
    L = np.array(net.box, dtype=float)
    r = np.asarray(net.radii)[bb]
    empty = np.zeros(0, np.int64)
    if bb.size < 2:
        return Gaps(_ro(np.zeros(0)), _ro(empty), _ro(empty.copy()), int(bb.size), h_max)
    cut = 2.0 * float(r.max()) * (1.0 + h_max)
    x = np.asarray(net.positions, dtype=float)[bb]
    if net.periodic:
        if not float(L.min()) > 2.0 * cut:
            raise V.InputError(f"box ({L[0]:.4g}, {L[1]:.4g}) is too small for gaps up to "
                               f"h_max = {h_max:g}: each side must exceed {2 * cut:.4g}")
        x = np.mod(x, L)
        x[x >= L] = 0.0
        tree = cKDTree(x, boxsize=L)
    else:
        tree = cKDTree(x)
    pr = tree.query_pairs(cut, output_type="ndarray")
    pr = pr[np.lexsort((pr[:, 1], pr[:, 0]))] if pr.size else pr.reshape(0, 2)
    dv = x[pr[:, 1]] - x[pr[:, 0]]
    if net.periodic:
        dv -= L * np.round(dv / L)
    d = np.hypot(dv[:, 0], dv[:, 1])
    sig = r[pr[:, 0]] + r[pr[:, 1]]
    h = d / sig - 1.0
    keep = (h > 0) & (h <= h_max) & (d - sig >= net.gap_tol)
    h, ii, jj = h[keep], bb[pr[keep, 0]], bb[pr[keep, 1]]
    lo, hi = np.minimum(ii, jj), np.maximum(ii, jj)
    order = np.lexsort((hi, lo, h))
    return Gaps(_ro(h[order]), _ro(lo[order]), _ro(hi[order]), int(bb.size), h_max)


def _ro(a):
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


# ------------------------------------------------------------------------ one packing -----
@dataclasses.dataclass(frozen=True)
class PackingSample:
    """What the criticality fits need from one packing.

    Attributes
    ----------
    extended, localized : ndarray, shape (m_e,), (m_ℓ,)
        Solved forces f/⟨f⟩ of the extended and localized contacts (⟨f⟩ over the backbone).
    gaps : ndarray, shape (k,)
        h of :func:`contact_gaps`, increasing.
    n, n_backbone, excess : int
        Disks, non-rattlers, N_c − N_iso.
    pressure, phi : float
        Virial pressure and packing fraction of the packing.
    dz : float
        z − z_iso = 2·excess/N′.
    overlap : float
        Mean δ/σ of the backbone contacts (how far the packing is compressed).
    residual : float
        The minimiser's max_i |F_i|/⟨f⟩ (NaN for imported packings).
    force_error : float
        rms over the backbone of |f − f_law|/⟨f⟩, solved against contact-law forces: how well
        the forces are known (NaN without contact-law forces).
    solve_residual : float
        Balance residual of the solve, max|Σ f n|/⟨f⟩ (computed in double-double when
        ``refined``).
    n_bucklers, n_mismatch : int
        See :class:`Bucklers`.
    contact_law, boundary, method : str
    seconds : float
        Wall time of the network, solve, bucklers and gaps.
    refined : bool
        The forces were solved in double-double (:func:`forces.refine_forces`): a packing with
        double-double centres (``positions_lo``).
    """

    extended: np.ndarray
    localized: np.ndarray
    gaps: np.ndarray
    n: int
    n_backbone: int
    excess: int
    pressure: float
    phi: float
    dz: float
    overlap: float
    residual: float
    force_error: float
    solve_residual: float
    n_bucklers: int
    n_mismatch: int
    contact_law: str
    boundary: str
    method: str
    seconds: float
    refined: bool = False

    @property
    def precision(self) -> float:
        """The largest of the force errors known: residual, force_error, solve_residual."""
        vals = [v for v in (self.residual, self.force_error, self.solve_residual)
                if math.isfinite(v)]
        return max(vals) if vals else math.nan


def precision_floors(samples, factor=10.0) -> tuple:
    """The values below which an ensemble's forces and gaps are not resolved.

    Parameters
    ----------
    samples : sequence of PackingSample
        Objects with ``precision`` and ``overlap`` (NaN where not known).
    factor : float
        Safety factor (>= 1, default 10).

    Returns
    -------
    (force_floor, gap_floor) : (float, float)
        ``factor`` × the largest :attr:`PackingSample.precision` (in ⟨f⟩), and ``factor`` × the
        largest mean overlap δ/σ: a gap smaller than the compression is not a gap of the
        hard-disk limit (contacts opened by a decompression sit there).  0 where no sample
        knows its value.
    """
    factor = V.real("factor", factor, minimum=1.0)

    def top(vals):
        vals = [v for v in vals if math.isfinite(v)]
        return factor * max(vals) if vals else 0.0

    return (top([s.precision for s in samples]),
            top([max(s.overlap, 0.0) for s in samples]))


def packing_sample(packing, *, rule="weakest", h_max=0.5) -> PackingSample:
    """Solve the forces of one packing and collect its extended and localized forces and gaps.

    Parameters
    ----------
    packing : packing.Packing
    rule : {"weakest", "all"}
        Localized-force rule of :func:`bucklers`.
    h_max : float
        Largest gap kept (:func:`contact_gaps`).

    Returns
    -------
    PackingSample

    Raises
    ------
    forces.NotRigidError
        The backbone is hypostatic or singular.

    Notes
    -----
    A packing with double-double centres (``positions_lo``: decompressed below the double
    floor) gets its forces from :func:`forces.refine_forces`, so that small forces are not
    lost in the double solve's error (~1e-13 ⟨f⟩ at N = 1024); the others from
    :func:`forces.solve_forces`.
    """
    import forces

    t0 = time.perf_counter()
    net = forces.contact_network(packing)
    refined = net.positions_lo is not None
    if refined:
        ref = forces.refine_forces(net)
        sol, f, solve_residual = ref.solution, np.asarray(ref.forces), ref.residual
    else:
        sol = forces.solve_forces(net)
        f, solve_residual = np.asarray(sol.forces), sol.residual
    bc = np.asarray(net.backbone_contacts)
    mean = float(np.mean(f[bc]))
    bk = bucklers(net, f, rule=rule)
    gp = contact_gaps(net, h_max=h_max)
    law = np.asarray(net.force)[bc]
    err = math.nan
    if net.mean_force > forces.solve.LAW_FLOOR:
        law = law * (sol.pressure / net.pressure)
        err = float(np.sqrt(np.mean((f[bc] - law) ** 2)) / mean)
    ov = np.asarray(net.overlap)[bc] / np.asarray(net.sigma)[bc]
    nb = net.n_backbone
    return PackingSample(
        extended=_ro(f[bk.extended] / mean), localized=_ro(f[bk.localized] / mean),
        gaps=gp.h, n=net.n, n_backbone=nb, excess=int(net.excess),
        pressure=float(sol.pressure), phi=float(packing.phi), dz=2.0 * net.excess / nb,
        overlap=float(ov.mean()), residual=float(getattr(packing, "residual", math.nan)),
        force_error=err, solve_residual=float(solve_residual), n_bucklers=int(bk.disks.size),
        n_mismatch=bk.n_mismatch, contact_law=net.contact_law, boundary=net.boundary,
        method=sol.method, seconds=time.perf_counter() - t0, refined=refined)
