"""The result of a force solve: :class:`ForceSolution` and its :class:`ForceStatus`
(docs/physics.md §5; built by :func:`forces.solve_forces`).
"""

from __future__ import annotations

import dataclasses
import enum
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: forces.network imports this module
    from forces.network import ContactNetwork


class ForceStatus(enum.Enum):
    """What kind of system a force solve had (``ForceSolution.status``;
    ``ForceSolution.message`` says what was solved and how).  A hypostatic backbone is not a
    status: it raises :class:`~forces.NotRigidError` (docs/physics.md §5)."""

    #: N_c = M: the equilibrium matrix is square, the forces follow from geometry alone
    ISOSTATIC = "isostatic"
    #: N_c > M: a null space of self-stresses of dimension N_c − M; ``method`` picks one solution
    HYPERSTATIC = "hyperstatic"


@dataclasses.dataclass(frozen=True, eq=False)
class ForceSolution:
    """Contact forces of a backbone and the diagnostics of their solve.

    Attributes
    ----------
    forces : ndarray, shape (m,)
        Force magnitude of every contact of the network (index c as in the network); 0 on
        contacts of rattlers, which carry no force in a balanced rigid backbone.
    status : ForceStatus
        ``ISOSTATIC`` or ``HYPERSTATIC`` (hypostatic networks raise
        :class:`~forces.NotRigidError` instead).
    method : {"splu", "min_norm", "nearest_law", "lsmr", "lsqr", "contact_law"}
        How ``forces`` were obtained: LU of the square equilibrium matrix; the minimum-norm
        solution (semi-normal equations on the balance rows, scale rows bordered off); the
        balanced solution nearest the contact-law forces (same factors); minimum-norm by the
        iterative solver; or the contact-law forces scaled to the target pressure.
    null_dim : int
        Dimension of the space of self-stresses, N_c − M (0 when isostatic).
    n_equations, n_unknowns : int
        M rows and N_c columns of the equilibrium matrix.
    residual : float
        max over all 2N′ balance rows (the dropped disk included) of |Σ_c f_c n_c − w_k| (w the
        weight's reaction under gravity, else 0), divided by the mean backbone force ⟨|f|⟩.
    residual_rms : float
        Root mean square of the same, divided by ⟨|f|⟩.
    row_residual : ndarray, shape (2N′,)
        The balance residual (net force, weight included) of every backbone disk (x, y rows of
        disk ``network.backbone[k]`` at 2k, 2k+1), in force units.
    scale_residual : float
        |S f − target| / |target| of the scale row(s) (max over rows; relative to the largest
        target entry).
    condition : float
        Estimate of the 1-norm condition number κ₁(A) = ‖A‖₁ ‖A⁺‖₁ of the (row-scaled)
        equilibrium matrix, A⁺ its inverse (square) or pseudo-inverse (full row rank).  ‖A⁺‖₁
        comes from the Higham–Tisseur block estimator (``scipy.sparse.linalg.onenormest``) on a
        LinearOperator that applies A⁺ and A⁺ᵀ through the SuperLU factors, so it costs a few
        extra solves and no inverse.  For ``lsmr``/``lsqr`` it is the solver's own estimate of
        the 2-norm (Frobenius-based) condition number instead.
    n_tensile : int
        Backbone forces below −TENSILE_TOL·⟨|f|⟩ (negative: a contact that would have to pull).
    min_force : float
        The smallest backbone force.
    stress : ndarray, shape (2, 2)
        Virial stress σ = (1/V) Σ_c f_c n_c ⊗ r_c of the solution (compression positive).
    pressure : float
        Target pressure tr(σ_target)/2 the scale row(s) imposed.
    mean_force : float
        ⟨|f|⟩ over the backbone contacts.
    rel_diff_contact_law : float
        max_c |f_c − f_c^law| / ⟨f^law⟩ over the backbone, f^law the network's contact-law
        forces scaled to the same pressure (NaN when they are all zero, e.g. touching hard disks).
        Under gravity f^law is not scaled: the weights fix the units.
    wall_loads : ndarray, shape (4,) or None
        Load per length on the left, right, bottom, top walls (walls only).
    converged : bool
        False only when an iterative solve stopped before its tolerance (see ``message``).
    iterations : int
        Iterations of lsmr/lsqr (refinement steps for the direct solves).
    tol : float
        Tolerance of the iterative solve (atol = btol; NaN for the direct ones).
    gravity : float
        g along −y of the network (0: force-free backbone).
    total_weight : float
        Σ m_k g over the backbone disks (force units): what the bottom wall carries beyond the
        top wall's load, at balance.
    message : str
        One line saying what was solved and how (null space, choice made, stop reason).
    seconds : float
        Wall time of the solve (matrix, factorisation, condition estimate, residuals).
    network : ContactNetwork
        The network solved.
    """

    forces: np.ndarray
    status: ForceStatus
    method: str
    null_dim: int
    n_equations: int
    n_unknowns: int
    residual: float
    residual_rms: float
    row_residual: np.ndarray
    scale_residual: float
    condition: float
    n_tensile: int
    min_force: float
    stress: np.ndarray
    pressure: float
    mean_force: float
    rel_diff_contact_law: float
    wall_loads: np.ndarray | None
    converged: bool
    iterations: int
    tol: float
    gravity: float
    total_weight: float
    message: str
    seconds: float
    network: ContactNetwork = dataclasses.field(repr=False)

    @property
    def backbone_forces(self) -> np.ndarray:
        """(N_c,) forces on the backbone contacts, in ``network.backbone_contacts`` order."""
        return self.forces[self.network.backbone_contacts]

    def summary(self) -> dict:
        """Plain-dict summary (the ``hgrain forces --json`` fields)."""
        net = self.network
        return dict(
            n=net.n, boundary=net.boundary, n_backbone=net.n_backbone,
            n_rattlers=net.n_rattlers, n_contacts=net.n_contacts,
            isostatic_count=net.isostatic_count, excess=net.excess, status=self.status.value,
            method=self.method, null_dim=self.null_dim, n_equations=self.n_equations,
            residual=self.residual, residual_rms=self.residual_rms,
            scale_residual=self.scale_residual, condition=self.condition,
            n_tensile=self.n_tensile, min_force=self.min_force,
            sigma=self.stress.tolist(), pressure=self.pressure, mean_force=self.mean_force,
            rel_diff_contact_law=self.rel_diff_contact_law,
            wall_loads=None if self.wall_loads is None else self.wall_loads.tolist(),
            gravity=self.gravity, total_weight=self.total_weight, converged=self.converged,
            iterations=self.iterations, message=self.message, seconds=self.seconds,
        )
