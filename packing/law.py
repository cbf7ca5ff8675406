"""The contact law: its names, exponents and conventions, and its forces and energies in numpy.

The one home of the contact law (docs/physics.md §2).  A pair of disks with σ = r_a + r_b at
centre distance d overlaps by δ = σ − d; a disk touching a wall has σ = 2 r_a (its diameter) and
δ = r_a − h, h the distance from its centre to the wall.  Two conventions, each harmonic
(α = 2) or Hertzian (α = 5/2), ε = 1:

``harmonic``, ``hertz`` (the default; O'Hern, Silbert, Liu & Nagel, PRE 68, 011306 (2003), and
jax-md's ``energy.soft_sphere``)
    U = (ε/α) (δ/σ)^α,      f = −dU/dd = (ε/σ) (δ/σ)^(α−1)       (docs/physics.md Eq. 2.2)
``harmonic_scaled``, ``hertz_scaled`` (hgrain's law before file format 2)
    U = (ε/α) σ (δ/σ)^α,    f = ε (δ/σ)^(α−1)                     (docs/physics.md Eq. 2.3)

The scaled law is the default law with the energy of each contact multiplied by its σ, so its
forces are σ_c times larger contact by contact; where every σ is 1 (monodisperse disks of unit
diameter, pairs and walls alike) the two are the same law.  The FIRE kernel
(:mod:`packing._kernels`) receives only the two plain numbers of :func:`kernel_parameters`.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from packing import validation as v

#: every contact law, the default first
CONTACT_LAWS = ("harmonic", "hertz", "harmonic_scaled", "hertz_scaled")
#: exponent α of U ∝ δ^α
LAW_EXPONENT = {"harmonic": 2.0, "hertz": 2.5, "harmonic_scaled": 2.0, "hertz_scaled": 2.5}
#: whether the law's energy carries the extra factor σ (docs/physics.md Eq. 2.3)
SIGMA_SCALED = {"harmonic": False, "hertz": False, "harmonic_scaled": True, "hertz_scaled": True}
#: what the names of files of format 1 (and ensemble manifests of version 1) meant: they were
#: written when ``harmonic`` and ``hertz`` named the scaled law
FORMAT1_NAMES = {"harmonic": "harmonic_scaled", "hertz": "hertz_scaled"}
DEFAULT_LAW = "harmonic"


def check_law(law, what="contact_law") -> str:
    """``law`` if it is one of :data:`CONTACT_LAWS`, else :class:`InputError`."""
    return v.choice(what, law, CONTACT_LAWS)


def other_convention(law: str) -> str:
    """The law of the same exponent in the other convention (``harmonic`` ↔ ``harmonic_scaled``,
    ``hertz`` ↔ ``hertz_scaled``)."""
    law = check_law(law)
    if law.endswith("_scaled"):
        return law[:-len("_scaled")]
    return law + "_scaled"


def kernel_parameters(law: str) -> tuple[float, float]:
    """(α, s) for the FIRE kernel: the exponent, and s = 1.0 for the scaled law, 0.0 for the
    default one (the power of σ multiplying the energy, docs/physics.md Eq. 2.6)."""
    law = check_law(law)
    return LAW_EXPONENT[law], 1.0 if SIGMA_SCALED[law] else 0.0


def force_exponents(law: str) -> tuple[float, float]:
    """(α, k) of f = σ^(−k) (δ/σ)^(α−1), the exponents :func:`packing.newton.system` takes:
    k = 1 − s, s the power of σ in the energy (:func:`kernel_parameters`, Eq. 2.6)."""
    alpha, s = kernel_parameters(law)
    return alpha, 1.0 - s


def law_force(overlap, sigma, law: str = DEFAULT_LAW) -> np.ndarray:
    """Contact-law force magnitude of each contact (docs/physics.md Eqs. 2.2, 2.3).

    Parameters
    ----------
    overlap : ndarray
        δ (small diameters); δ <= 0 (a separation) gives force 0.
    sigma : ndarray or float
        σ of each contact: r_a + r_b, or the diameter 2 r_a for a wall; > 0, same shape.
    law : str
        One of :data:`CONTACT_LAWS`.

    Returns
    -------
    ndarray, shape of ``overlap``
        f >= 0 (compressive positive), ε = 1: (1/σ)(δ/σ)^(α−1), or (δ/σ)^(α−1) scaled.
    """
    alpha = LAW_EXPONENT[check_law(law)]
    x = np.clip(overlap / sigma, 0.0, None)
    f = x if alpha == 2.0 else x ** (alpha - 1.0)
    return f if SIGMA_SCALED[law] else f / sigma


def law_energy(overlap, sigma, law: str = DEFAULT_LAW) -> np.ndarray:
    """Contact energy of each contact, U = (1/α)(δ/σ)^α (× σ for the scaled law), ε = 1;
    0 where δ <= 0.  Arguments as :func:`law_force`."""
    alpha = LAW_EXPONENT[check_law(law)]
    x = np.clip(overlap / sigma, 0.0, None)
    u = x ** alpha / alpha
    return u * sigma if SIGMA_SCALED[law] else u


# -- is a geometry balanced under a law? ---------------------------------------------------
#: a geometry counts as balanced under a law when max_i |F_i| / ⟨f⟩ <= this (or 10× its
#: double-precision floor where that is higher).  Why 1e-2: the same geometry read under the
#: other convention is off balance by the spread of σ among each disk's contacts (the net force
#: Σ_c f_c σ_c^(±1) n_c no longer cancels): 0.4 … 0.7 of ⟨f⟩ on the 50:50 1:1.4 mixture
#: (measured, N = 32 … 256, harmonic and Hertz; tests/test_packing_law.py), 40× the tolerance.  A
#: packing minimised under its law meets it with room to spare even after a trip through a text
#: file: hgrain's default ftol is 1e-9, but positions written with 10 significant digits
#: already leave 1.9e-3 (N = 256, p = 1e-6: overlaps ~1e-6 carry rounding ~1e-9;
#: tests/test_forces.py's import round trip), and fewer digits or lower pressures leave more.
#: A mixture whose contact σ spread by less than ~1 % cannot be told apart, and there the two
#: conventions give forces proportional to within that spread anyway.
BALANCE_TOL = 1e-2


class BalanceStatus(enum.Enum):
    """Whether a geometry is a minimised packing under its contact law (:class:`LawBalance`)."""

    #: max|F|/⟨f⟩ within the tolerance under the packing's law
    BALANCED = "balanced"
    #: not under its law, but under another one (named in ``LawBalance.balanced_under``)
    OTHER_LAW = "other_law"
    #: under no contact law of :data:`CONTACT_LAWS`
    UNBALANCED = "unbalanced"
    #: no overlapping contact: nothing to check (hard disks, or a dilute configuration)
    NO_CONTACTS = "no_contacts"


@dataclasses.dataclass(frozen=True)
class LawBalance:
    """Force balance of a geometry under its contact law, and under the others.

    Attributes
    ----------
    law : str
        The law checked (the packing's ``contact_law``).
    status : BalanceStatus
    residual : float
        max_i |F_i| / ⟨f⟩ under ``law`` (F_i the net contact-law force on disk i, plus its weight
        under gravity; ⟨f⟩ the mean over overlapping contacts); NaN without contacts.
    residuals : dict
        The same for every law of :data:`CONTACT_LAWS`.
    tol : float
        The tolerance applied: max(:data:`BALANCE_TOL`, 10 × the double-precision floor).
    balanced_under : tuple of str
        The laws under which the geometry is balanced, the other convention of ``law`` first.
    message : str
        One line saying the above.
    """

    law: str
    status: BalanceStatus
    residual: float
    residuals: dict
    tol: float
    balanced_under: tuple
    message: str

    @property
    def balanced(self) -> bool:
        """True unless the geometry is off balance under its law (no contacts counts as
        balanced: there is nothing to contradict the law)."""
        return self.status in (BalanceStatus.BALANCED, BalanceStatus.NO_CONTACTS)


def contact_sigma(a, b, radii) -> np.ndarray:
    """σ of each contact: r_a + r_b for a disk pair, the diameter 2 r_a for a wall (b < 0)."""
    return np.where(b >= 0, radii[a] + radii[np.maximum(b, 0)], 2.0 * radii[a])


def net_forces(a, b, normal, f, n, weight=None) -> np.ndarray:
    """Net force (n, 2) on every disk from contact forces ``f`` along ``normal`` (from a towards
    b, compressive f > 0 pushes a away from b), plus ``weight`` (n,) along −y if given."""
    F = np.zeros((n, 2))
    fv = f[:, None] * normal
    np.add.at(F, a, -fv)
    disk = b >= 0
    np.add.at(F, b[disk], fv[disk])
    if weight is not None:
        F[:, 1] -= weight
    return F


def force_balance(a, b, normal, overlap, radii, box, law, *, weight=None) -> LawBalance:
    """Check that a geometry is force-balanced under ``law`` (docs/physics.md §2, Eq. 2.7).

    Parameters
    ----------
    a, b, normal, overlap : ndarray
        Contacts as in :class:`packing.Contacts` (b = −1 − w for wall w); shapes (m,), (m, 2).
    radii : ndarray, shape (n,)
        Disk *radii*.
    box : (L_x, L_y)
        For the double-precision floor 4 ε_mach max(L) / ⟨f⟩ (``packing.convergence``).
    law : str
        One of :data:`CONTACT_LAWS`.
    weight : ndarray, shape (n,), optional
        Weight of each disk along −y (gravity), in force units.

    Returns
    -------
    LawBalance
    """
    law = check_law(law)
    radii = np.asarray(radii, dtype=float)
    n = radii.shape[0]
    sig = contact_sigma(a, b, radii)
    on = overlap > 0
    if not np.any(on):
        return LawBalance(law=law, status=BalanceStatus.NO_CONTACTS, residual=math.nan,
                          residuals={k: math.nan for k in CONTACT_LAWS}, tol=BALANCE_TOL,
                          balanced_under=(), message="no overlapping contacts: force balance "
                          "under the contact law not checked")
    eps = float(np.finfo(float).eps)
    res, tols = {}, {}
    for k in CONTACT_LAWS:
        f = law_force(overlap, sig, k)
        fbar = float(np.mean(f[on]))
        F = net_forces(a, b, normal, f, n, weight)
        res[k] = float(np.max(np.hypot(F[:, 0], F[:, 1]))) / fbar
        tols[k] = max(BALANCE_TOL, 10.0 * 4.0 * eps * float(max(box)) / fbar)
    other = other_convention(law)
    order = [other] + [k for k in CONTACT_LAWS if k not in (law, other)]
    under = tuple(k for k in order if res[k] <= tols[k])
    r, tol = res[law], tols[law]
    if r <= tol:
        status = BalanceStatus.BALANCED
        msg = f"balanced under the contact law {law!r} (max|F|/<f> = {r:.1e})"
    else:
        head = (f"not balanced under the contact law {law!r} (max|F|/<f> = {r:.2g}, tolerance "
                f"{tol:.0e})")
        if under:
            status = BalanceStatus.OTHER_LAW
            best = under[0]
            msg = (f"{head}, but balanced under {best!r} (max|F|/<f> = {res[best]:.1e}): it was "
                   f"minimised with {_FORMULA[best]}; pass contact_law={best!r}")
        else:
            status = BalanceStatus.UNBALANCED
            msg = (f"{head}, nor under any other law ({', '.join(repr(k) for k in order)}): not "
                   f"a minimised soft-disk packing under these laws")
    return LawBalance(law=law, status=status, residual=r, residuals=res, tol=tol,
                      balanced_under=under, message=msg)


_FORMULA = {
    "harmonic": "U = (1/2)(delta/sigma)^2 (O'Hern et al. 2003, jax-md soft_sphere, epsilon = 1)",
    "hertz": "U = (2/5)(delta/sigma)^(5/2) (O'Hern et al. 2003, jax-md soft_sphere, epsilon = 1)",
    "harmonic_scaled": "U = (1/2) sigma (delta/sigma)^2 (energy scaled by sigma)",
    "hertz_scaled": "U = (2/5) sigma (delta/sigma)^(5/2) (energy scaled by sigma)",
}


class LawWarning(UserWarning):
    """A geometry given to hgrain is not force-balanced under the contact law it was given
    (``Packing.from_arrays``); the message names the law under which it is, if any."""
