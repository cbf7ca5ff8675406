"""Grain states g = (w_x, w_y, θ₁..θ₄) of Z = 4 grains, both directions of the map, and steric gaps.

docs/physics.md §6; paper, Table "convention" and Sec. III
(Eq. conneqn: the stable region 𝒮 and Ψ).  Everything here takes plain arrays with one row per
grain; the contact network that produces those rows comes later.

Conventions (shared with ``entropy``; keep them exactly)
--------------------------------------------------------
* θ is the direction of the contact normal from the grain centre towards the contact, in radians,
  reported in [0, 2π).
* Forces are compressive, >= 0 for a stable grain.
* w_x = ½ Σ f |cos θ|, w_y = ½ Σ f |sin θ| (with force balance, the load carried through the
  grain along x and y).
* **Data labelling** (what :func:`grain_states` returns): the four contacts sorted
  counterclockwise, θ₁ the smallest angle in [0, 2π).
* **Entropy labelling** (what every H / entropy estimate uses): a *labelled first contact* — θ₁ is
  one of the four contacts chosen uniformly at random (seeded cyclic relabelling,
  :func:`labelled_first_contact`), followed by the ccw gaps Δ₁, Δ₂, Δ₃ and Δ₄ = 2π − ΣΔ.  For a
  rotation-invariant fabric θ₁ is then uniform on the circle.  The flat measure
  (docs/physics.md §6) is dw_x dw_y dθ₁..dθ₄ = dw_x dw_y dθ₁ dΔ₁ dΔ₂ dΔ₃ (unit Jacobian).  The
  sorted labelling occupies a quarter of that volume with four times the density, so its
  entropy is log 4 lower and its
  E[log ρ] (hence H) log 4 higher.

The inverse map and its singular families
-----------------------------------------
For fixed angles the balanced forces form a plane (the null space of A = [cos θ; sin θ]) and the
loads are linear on it, so g -> f is a 2x2 solve in an orthonormal basis of that plane
(:func:`stats._kernels.grain_inverse`).  That 2x2 matrix is singular on whole families of angle
sets, e.g. θ = (α, π − α, π + α, −α), where |cos θ| and |sin θ| are the same for all four contacts:
there the loads fix only Σ f, not the forces.  Instead of NaN or huge numbers the map then returns a
status per grain and the minimum-norm balanced forces (loads consistent) or the least-squares ones
(inconsistent), with the residual.  For angle sets with every gap < π, the forces >= 0 form a 2-D
cone with two extreme rays of three contacts each (:func:`cone_basis`); the constant Jacobian
det K between cone coordinates and (w_x, w_y) stays finite and is what a sampler in the cone
weights by (docs/physics.md §9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stats import _kernels as K
from stats import _kernels_cone as KC
from stats import _validate as V
from stats.angles import TWO_PI


#: status codes of :func:`forces_from_state` and what they mean
INVERSE_STATUS = {
    K.INV_OK: "ok: forces unique and well conditioned",
    K.INV_ILL_CONDITIONED: "ill-conditioned: forces unique but near a singular angle family; "
                           "relative accuracy about 1e-16/rcond",
    K.INV_SINGULAR_CONSISTENT: "singular: loads do not determine the forces; loads consistent, "
                               "minimum-norm balanced forces returned (load_residual ~ 0)",
    K.INV_SINGULAR_INCONSISTENT: "singular: loads do not determine the forces and no balanced "
                                 "forces reproduce them; least-squares balanced forces returned, "
                                 "residual in load_residual",
    K.INV_DEGENERATE: "degenerate: all contact directions collinear (balance matrix rank 1); "
                      "minimum-norm least-squares balanced forces returned",
}

#: status codes of :func:`cone_basis`
CONE_STATUS = {
    K.CONE_OK: "ok",
    K.CONE_NOT_SPANNING: "not spanning: a ccw gap >= π, no two-dimensional cone of forces >= 0 "
                         "(the grain cannot be stable with four non-zero forces)",
    K.CONE_SINGULAR: "singular: the two extreme rays carry parallel loads (det K ~ 0); the "
                     "loads do not determine the forces",
}


# ------------------------------------------------------------------------------------------------
# forward map
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GrainStates:
    """Grain states of n Z = 4 grains in the data labelling (ccw sorted, θ₁ smallest).

    Attributes
    ----------
    wx, wy : ndarray, shape (n,)
        Cartesian loads w_x = ½ Σ f |cos θ|, w_y = ½ Σ f |sin θ| (force units).
    theta : ndarray, shape (n, 4)
        Contact angles in [0, 2π), ascending along each row (radians).
    forces : ndarray, shape (n, 4)
        The forces permuted with the angles.
    order : ndarray of int64, shape (n, 4)
        ``order[g, i]`` is the input column of sorted contact i.
    balance : ndarray, shape (n,)
        |Σ f n| per grain (force units): 0 for a balanced grain.
    balance_rel : ndarray, shape (n,)
        ``balance / Σ|f|`` (0 where all forces are 0).
    """

    wx: np.ndarray
    wy: np.ndarray
    theta: np.ndarray
    forces: np.ndarray
    order: np.ndarray
    balance: np.ndarray
    balance_rel: np.ndarray

    @property
    def n(self) -> int:
        return int(self.wx.shape[0])

    @property
    def angles(self) -> np.ndarray:
        """Alias of ``theta`` (the ``.angles`` (n, 4) protocol read by ``entropy``)."""
        return self.theta

    @property
    def gaps(self) -> np.ndarray:
        """Counterclockwise gaps (n, 4): Δᵢ = θᵢ₊₁ − θᵢ, Δ₄ = 2π − (θ₄ − θ₁)."""
        return sorted_gaps(self.theta)


def grain_states(forces, theta, *, allow_tensile=False) -> GrainStates:
    """Forward map forces + angles -> g = (w_x, w_y, θ₁..θ₄) (docs/physics.md §6).

    Parameters
    ----------
    forces : array_like, shape (n, 4)
        Contact force magnitudes (force units), compressive >= 0 unless ``allow_tensile``.
    theta : array_like, shape (n, 4)
        Contact-normal directions (radians, any real value; wrapped to [0, 2π)).
    allow_tensile : bool
        Accept negative forces (e.g. the output of the inverse map outside 𝒮).

    Returns
    -------
    GrainStates
        Loads, sorted angles/forces (data labelling) and the balance residual of each grain.
    """
    f, t = V.grain_arrays(forces, theta, allow_tensile=allow_tensile)
    n = f.shape[0]
    wx = np.empty(n)
    wy = np.empty(n)
    ts = np.empty((n, 4))
    fs = np.empty((n, 4))
    order = np.empty((n, 4), dtype=np.int64)
    bal = np.empty(n)
    K.grain_forward(f, t, wx, wy, ts, fs, order, bal)
    total = np.abs(f).sum(axis=1)
    rel = np.divide(bal, total, out=np.zeros(n), where=total > 0)
    return GrainStates(wx, wy, ts, fs, order, bal, rel)


def sorted_gaps(theta_sorted) -> np.ndarray:
    """Counterclockwise gaps (n, 4) of ascending angles (n, 4) in [0, 2π); they sum to 2π."""
    t = V.array("theta", theta_sorted, shape=(None, 4))
    gaps = np.empty_like(t)
    gaps[:, :3] = np.diff(t, axis=1)
    gaps[:, 3] = TWO_PI - (t[:, 3] - t[:, 0])
    return gaps


# ------------------------------------------------------------------------------------------------
# labelled-first-contact convention
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LabelledGrains:
    """Z = 4 grains in the labelled-first-contact convention (entropy labelling).

    Attributes
    ----------
    theta1 : ndarray, shape (n,)
        Angle of the labelled first contact, [0, 2π).
    gaps : ndarray, shape (n, 4)
        ccw gaps Δ₁..Δ₄ from the first contact (Δ₄ = 2π − Δ₁ − Δ₂ − Δ₃).
    theta, forces : ndarray, shape (n, 4)
        Angles (in [0, 2π)) and forces in the labelled ccw order, θ₁ first.
    shift : ndarray of int64, shape (n,)
        Labelled contact i is sorted contact (i + shift) mod 4.
    wx, wy : ndarray, shape (n,)
        The loads (unchanged by relabelling).
    """

    theta1: np.ndarray
    gaps: np.ndarray
    theta: np.ndarray
    forces: np.ndarray
    shift: np.ndarray
    wx: np.ndarray
    wy: np.ndarray


def labelled_first_contact(states: GrainStates, *, seed=0) -> LabelledGrains:
    """Seeded random cyclic relabelling: data labelling -> labelled-first-contact convention.

    Each grain's first contact becomes sorted contact s, s uniform on {0, 1, 2, 3} (independent
    per grain, ``numpy.random.default_rng(seed)``); the ccw order is kept.  For a fabric that is
    invariant under rotations θ₁ is then uniform on [0, 2π), and entropies computed in these
    coordinates are those docs/physics.md §8 quotes (4.2639 nats for its calibration density).

    Parameters
    ----------
    states : GrainStates
        From :func:`grain_states`.
    seed : int, Generator or None
        Random source of the relabelling (default 0: reproducible).
    """
    if not isinstance(states, GrainStates):
        raise V.InputError(f"states must be a stats.GrainStates (from stats.grain_states), got "
                           f"{type(states).__name__}")
    rng = np.random.default_rng(V.seed(seed))
    n = states.n
    shift = rng.integers(0, 4, size=n).astype(np.int64)
    cols = (np.arange(4)[None, :] + shift[:, None]) % 4
    rows = np.arange(n)[:, None]
    theta = states.theta[rows, cols]
    forces = states.forces[rows, cols]
    gaps = sorted_gaps(states.theta)[rows, cols]
    return LabelledGrains(theta[:, 0].copy(), gaps, theta, forces, shift, states.wx, states.wy)


# ------------------------------------------------------------------------------------------------
# inverse map
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ForcesFromState:
    """The four forces of n Z = 4 grains recovered from g, with a status per grain.

    Attributes
    ----------
    forces : ndarray, shape (n, 4)
        Forces in the column order of the input angles (force units).  Balanced always
        (``balance_residual`` ~ 1e-16 |f|); see ``status`` for how the loads fix them.
    status : ndarray of int8, shape (n,)
        Codes of :data:`INVERSE_STATUS` (0 ok, 1 ill-conditioned, 2 singular & consistent:
        minimum-norm, 3 singular & inconsistent: least squares, 4 degenerate angles).
    jacobian : ndarray, shape (n,)
        |det ∂(w_x, w_y)/∂(c₁, c₂)| for orthonormal coordinates c of the plane of balanced forces
        (dimensionless; independent of the basis chosen); 0 on the singular families.
    rcond : ndarray, shape (n,)
        Reciprocal condition number σ_min/σ_max of that 2x2 load map.
    load_residual : ndarray, shape (n,)
        |w(f) − w| (force units).
    balance_residual : ndarray, shape (n,)
        |Σ f n| (force units).
    """

    forces: np.ndarray
    status: np.ndarray
    jacobian: np.ndarray
    rcond: np.ndarray
    load_residual: np.ndarray
    balance_residual: np.ndarray

    @property
    def determined(self) -> np.ndarray:
        """True where the loads determine the forces uniquely (status 0 or 1)."""
        return self.status <= K.INV_ILL_CONDITIONED

    def stable(self, tol=0.0) -> np.ndarray:
        """Ψ(g): forces consistent with the loads (status 0, 1 or 2) and all four >= −tol."""
        return (self.status <= K.INV_SINGULAR_CONSISTENT) & psi(self.forces, tol=tol)

    def counts(self) -> dict:
        """Number of grains per status message."""
        return {INVERSE_STATUS[c]: int(np.sum(self.status == c)) for c in INVERSE_STATUS}

    def message(self, i) -> str:
        """What the status of grain ``i`` means."""
        return INVERSE_STATUS[int(self.status[i])]


def forces_from_state(wx, wy, theta, *, rcond_singular=1e-14, rcond_ill=1e-6,
                      rtol_consistent=1e-9) -> ForcesFromState:
    """Inverse map g = (w_x, w_y, θ₁..θ₄) -> the four contact forces (docs/physics.md §6).

    Solves Σ f cos θ = 0, Σ f sin θ = 0, Σ f |cos θ| = 2 w_x, Σ f |sin θ| = 2 w_y, vectorised over
    grains and stable on the singular angle families (see the module docstring and
    :func:`stats._kernels.grain_inverse`).

    Parameters
    ----------
    wx, wy : array_like, shape (n,)
        Cartesian loads (force units), >= 0.
    theta : array_like, shape (n, 4)
        Contact angles (radians), any order; the forces come back in the same column order.
    rcond_singular : float
        Below this reciprocal condition number of the 2x2 load map the grain is treated as
        singular (rank-1 pseudo-inverse): the exact solve would carry a relative error
        ~1e-16/rcond, i.e. > 1 % at 1e-14.
    rcond_ill : float
        Below this (and above ``rcond_singular``) the forces are the exact solve but flagged
        ill-conditioned (relative accuracy worse than ~1e-10 at the default 1e-6).
    rtol_consistent : float
        Singular grains whose load residual is <= ``rtol_consistent`` |w| count as consistent.

    Returns
    -------
    ForcesFromState
    """
    t = V.array("theta", theta, shape=(None, 4))
    x, y = V.loads(wx, wy, n=t.shape[0])
    rs = V.real("rcond_singular", rcond_singular, nonnegative=True, maximum=1.0)
    ri = V.real("rcond_ill", rcond_ill, nonnegative=True, maximum=1.0)
    rt = V.real("rtol_consistent", rtol_consistent, positive=True)
    n = t.shape[0]
    forces = np.empty((n, 4))
    status = np.empty(n, dtype=np.int8)
    jac = np.empty(n)
    rc = np.empty(n)
    lres = np.empty(n)
    bres = np.empty(n)
    K.grain_inverse(x, y, t, rs, ri, rt, forces, status, jac, rc, lres, bres)
    return ForcesFromState(forces, status, jac, rc, lres, bres)


def psi(forces, *, tol=0.0) -> np.ndarray:
    """Stable-region indicator Ψ (paper Sec. III, Eq. counting): all four forces >= −tol.

    Parameters
    ----------
    forces : array_like, shape (n, 4)
        Contact forces (force units), e.g. ``forces_from_state(...).forces``.
    tol : float
        Absolute tolerance (force units) for rounding-level negative forces.

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    f = V.array("forces", forces, shape=(None, 4))
    tol = V.real("tol", tol, nonnegative=True)
    return np.all(f >= -tol, axis=1)


def stable_state(wx, wy, theta, *, tol=0.0) -> np.ndarray:
    """Ψ(g) of grain states: the recovered forces are consistent with the loads and >= −tol."""
    return forces_from_state(wx, wy, theta).stable(tol)


# ------------------------------------------------------------------------------------------------
# the cone of non-negative balanced forces
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ConeBasis:
    """Extreme rays of the cone of balanced forces >= 0 for n angle sets.

    Attributes
    ----------
    rays : ndarray, shape (n, 2, 4)
        Unit rays r_A, r_B (>= 0 componentwise), columns in the input column order of the angles.
        Any balanced f >= 0 is a r_A + b r_B with a, b >= 0 (cone coordinates, force units).
    kmat : ndarray, shape (n, 2, 2)
        (w_x, w_y) = K (a, b).
    det : ndarray, shape (n,)
        det K (signed, dimensionless); |det K| is the Jacobian ∂(w_x, w_y)/∂(a, b).
    status : ndarray of int8, shape (n,)
        Codes of :data:`CONE_STATUS`.
    """

    rays: np.ndarray
    kmat: np.ndarray
    det: np.ndarray
    status: np.ndarray

    def forces(self, a, b) -> np.ndarray:
        """Forces (n, 4) of cone coordinates a, b (n,) (in the input column order)."""
        a = V.array("a", a, shape=(self.det.shape[0],))
        b = V.array("b", b, shape=(self.det.shape[0],))
        return a[:, None] * self.rays[:, 0, :] + b[:, None] * self.rays[:, 1, :]


def cone_basis(theta, *, ccw_ordered=False, rtol_singular=1e-14) -> ConeBasis:
    """Extreme rays of the non-negative balanced-force cone and their load map (docs/physics.md §9:
    sample in the cone, weight by the constant Jacobian).

    Ray A always contains the first and third contact of the ccw order, ray B the second and
    fourth.  With ``ccw_ordered=False`` that order is the sorted one (θ₁ smallest); pass angles in
    the labelled-first-contact order with ``ccw_ordered=True`` to make the rays follow the label
    (then (a, b) are continuous functions of the labelled state).

    Parameters
    ----------
    theta : array_like, shape (n, 4)
        Contact angles (radians): any order, or ccw from the first column if ``ccw_ordered``.
    ccw_ordered : bool
        The rows are already in ccw order (from any first contact); do not sort.
    rtol_singular : float
        |det K| <= rtol_singular ||K||_F² is reported as CONE_SINGULAR.

    Returns
    -------
    ConeBasis
    """
    t = V.array("theta", theta, shape=(None, 4))
    rt = V.real("rtol_singular", rtol_singular, nonnegative=True)
    n = t.shape[0]
    if ccw_ordered:
        d = np.mod(np.diff(t, axis=1), TWO_PI).sum(axis=1)
        if n and not np.all(d <= TWO_PI):
            i = int(np.flatnonzero(~(d <= TWO_PI))[0])
            raise V.InputError(f"theta rows must be in counterclockwise order when "
                               f"ccw_ordered=True, got row {i} = {t[i].tolist()} (its ccw steps "
                               f"sum to {d[i]!r} > 2π)")
        tccw = t
        order = np.broadcast_to(np.arange(4), (n, 4))
    else:
        states = grain_states(np.zeros_like(t), t)
        tccw = states.theta
        order = states.order
    rays_ccw = np.empty((n, 2, 4))
    kmat = np.empty((n, 2, 2))
    det = np.empty(n)
    status = np.empty(n, dtype=np.int8)
    KC.cone_rays(tccw, rays_ccw, kmat, det, status, rt)
    rays = np.empty_like(rays_ccw)
    rows = np.arange(n)[:, None]
    rays[rows, 0, order] = rays_ccw[:, 0, :]
    rays[rows, 1, order] = rays_ccw[:, 1, :]
    return ConeBasis(rays, kmat, det, status)


@dataclass(frozen=True)
class ConeCoordinates:
    """Cone coordinates of balanced forces (see :func:`cone_coordinates`).

    Attributes
    ----------
    coords : ndarray, shape (n, 2)
        (a, b) in force units, f ≈ a r_A + b r_B; both > 0 for a grain with four positive
        balanced forces.
    residual : ndarray, shape (n,)
        |f − a r_A − b r_B|: the unbalanced part of f (force units).
    basis : ConeBasis
        The rays and the load map of each grain.

    It unpacks and indexes as ``(coords, residual, basis)``, the tuple this function returned
    before.
    """

    coords: np.ndarray
    residual: np.ndarray
    basis: ConeBasis

    def _astuple(self):
        return (self.coords, self.residual, self.basis)

    def __iter__(self):
        return iter(self._astuple())

    def __getitem__(self, i):
        return self._astuple()[i]

    def __len__(self):
        return 3


def cone_coordinates(forces, theta, *, ccw_ordered=False) -> ConeCoordinates:
    """Cone coordinates (a, b) of balanced forces: f = a r_A + b r_B (least squares).

    Parameters
    ----------
    forces, theta : array_like, shape (n, 4)
        Forces (force units, may be tensile) and angles (radians) in matching column order.
    ccw_ordered : bool
        As in :func:`cone_basis`.

    Returns
    -------
    ConeCoordinates
        ``coords`` (n, 2), ``residual`` (n,) and the ``basis``.
    """
    f, t = V.grain_arrays(forces, theta, allow_tensile=True)
    basis = cone_basis(t, ccw_ordered=ccw_ordered)
    coords = np.empty((f.shape[0], 2))
    res = np.empty(f.shape[0])
    KC.cone_coordinates(f, basis.rays, coords, res)
    return ConeCoordinates(coords=coords, residual=res, basis=basis)


# ------------------------------------------------------------------------------------------------
# steric exclusion
# ------------------------------------------------------------------------------------------------

def steric_min_gap(r, ra, rb):
    """Smallest angle between two contacts of a grain (law of cosines; docs/physics.md §6:
    θ_min from the radii).

    A grain of radius ``r`` touched by neighbours of radii ``ra`` and ``rb`` that at closest also
    touch each other: the triangle of centres has sides r + r_a, r + r_b and r_a + r_b, so
    cos θ_min = ((r+r_a)² + (r+r_b)² − (r_a+r_b)²) / (2 (r+r_a)(r+r_b)).

    Parameters
    ----------
    r, ra, rb : array_like (broadcastable), > 0
        Radii (length units).

    Returns
    -------
    ndarray or float
        θ_min in radians; π/3 for equal disks, 49.2°–71.4° for a 1:1.4 bidisperse mixture.
    """
    r = V.positive("r", np.asarray(r, dtype=np.float64))
    ra = V.positive("ra", np.asarray(ra, dtype=np.float64))
    rb = V.positive("rb", np.asarray(rb, dtype=np.float64))
    for name, arr in (("r", r), ("ra", ra), ("rb", rb)):
        if not np.all(np.isfinite(arr)):
            raise V.InputError(f"{name} must be finite")
    a = r + ra
    b = r + rb
    c = ra + rb
    cosg = (a * a + b * b - c * c) / (2.0 * a * b)
    out = np.arccos(np.clip(cosg, -1.0, 1.0))
    return float(out) if out.ndim == 0 else out


def mixture_gap_range(radii):
    """(smallest, largest) steric minimum gap over all radius triples of a mixture (radians).

    Parameters
    ----------
    radii : array_like, shape (m,)
        The distinct radii of the mixture (or all radii; duplicates are dropped).
    """
    rad = np.unique(V.positive("radii", V.array("radii", radii, shape=(None,))))
    if rad.size == 0:
        raise V.InputError("radii must not be empty")
    g = steric_min_gap(rad[:, None, None], rad[None, :, None], rad[None, None, :])
    g = np.atleast_1d(g)
    return float(g.min()), float(g.max())


InputError = V.InputError
