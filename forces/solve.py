"""Contact forces from geometry by sparse linear algebra (docs/physics.md §5).

Unknowns: one magnitude f_c per backbone contact (wall contacts included; compressive > 0).
Equations, in this order:

* force balance Σ_c f_c (±n_c) = w_k on each backbone disk k, two rows per disk (x, y), w the
  load the contacts must carry: 0 without body forces; under gravity (walls only) the weight's
  reaction w = (0, m_k g), m_k = π r_k² (docs/physics.md §5.1).  In a periodic box the 2N′ rows
  sum to zero (each contact pushes its two disks oppositely), so the two rows of one disk (the
  last backbone disk) are dropped.  With walls nothing is dropped: the walls take the net force
  (and, under gravity, the whole weight).
* the scale: the virial pressure p = (1/2V) Σ_c f_c |r_c| (one row), or, with ``stress=``, the
  virial stress σ_ab = (1/V) Σ_c f_c n_a r_b (rows xx, yy, xy periodic; xx, yy with walls, whose
  frictionless contacts carry no shear).  For wall contacts r_c is the vector from the centre to
  the wall, so at balance σ_xx = (load on the right wall)/L_y: imposing the pressure fixes the
  wall loads.  Each scale row is multiplied by V/⟨|r_c|⟩ so that its entries are O(1) like the
  balance rows; residuals are reported unscaled.  Under gravity the weights fix the force unit
  (forces are in ε units, not relative), yet a closed box can still carry any confining pressure
  on top of its weight, so the scale row stays: it fixes the contact virial pressure, which then
  includes the weight's share (docs/physics.md §5.1, Eq. 5.8).

With M rows and N_c unknowns: N_c < M is hypostatic (an error naming the missing count); N_c = M
and nonsingular is isostatic (unique forces, SuperLU); N_c > M with full row rank is hyperstatic
(a null space of self-stresses of dimension N_c − M; the caller chooses the minimum-norm solution
or the contact-law forces).  A singular matrix — a floppy mode — is an error, never NaN forces.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from forces import _validate as v
from forces._bordered import COND_MAX, _Bordered, _floppy, _onenormest
from forces.network import ContactNetwork, forces_for, network_arg
from forces.solution import ForceSolution, ForceStatus

#: forces below −TENSILE_TOL·⟨|f|⟩ count as tensile (rounding noise of a zero force is smaller)
TENSILE_TOL = 1e-9
#: mean contact-law force below which a network counts as touching (no elastic forces): the
#: overlaps that rounding leaves at touching contacts of O(10)-sized coordinates are ~1e-15
LAW_FLOOR = 1e-12



# -- matrices ------------------------------------------------------------------------------
def equilibrium_matrix(network) -> sp.csr_matrix:
    """The force-balance block B of the equilibrium matrix, shape (2N′, N_c), CSR.

    Row 2k (2k+1) is the x (y) component of the net contact force on backbone disk
    ``network.backbone[k]``; column q is backbone contact ``network.backbone_contacts[q]``.
    A compressive contact c between i and j (normal n_c from i to j) pushes i by −f_c n_c and
    j by +f_c n_c (docs/physics.md §5); a wall contact pushes its disk by
    −f_c n_c.  A disk touching its own periodic image gets both and its column is zero.
    ``B @ f_backbone`` is the net force on every backbone disk.
    """
    net = network_arg(network)
    nb = net.n_backbone
    bc = net.backbone_contacts
    row_of = -np.ones(net.n, dtype=np.int64)
    row_of[net.backbone] = np.arange(nb)
    a = row_of[net.i[bc]]
    jb = net.j[bc]
    b = np.where(jb >= 0, row_of[np.maximum(jb, 0)], -1)
    n = net.normal[bc]
    col = np.arange(bc.size)
    pair = b >= 0
    rows = np.concatenate([2 * a, 2 * a + 1, 2 * b[pair], 2 * b[pair] + 1])
    cols = np.concatenate([col, col, col[pair], col[pair]])
    vals = np.concatenate([-n[:, 0], -n[:, 1], n[pair, 0], n[pair, 1]])
    B = sp.csr_matrix((vals, (rows, cols)), shape=(2 * nb, bc.size))
    B.sum_duplicates()
    B.eliminate_zeros()
    return B


def body_load(network) -> np.ndarray:
    """The right-hand side w of the balance rows, shape (2N′,): B f = w at balance.

    Row 2k+1 is m_k g = π r_k² g for backbone disk ``network.backbone[k]`` (the contacts must
    push it up by its weight; docs/physics.md §5.1, Eq. 5.6), every other row 0.  All zero
    without gravity.
    """
    net = network_arg(network)
    w = np.zeros(2 * net.n_backbone)
    if net.gravity > 0:
        w[1::2] = net.weights[net.backbone]
    return w


def _scale_rows(net, pressure, stress):
    """(S, target, labels): scale rows (k, N_c) with their targets, entries O(1)."""
    bc = net.backbone_contacts
    V = net.volume
    d = net.distance[bc]
    rbar = float(d.mean()) if d.size else 1.0
    if stress is None:
        S = (d / (2.0 * V))[None, :]
        target = np.array([pressure])
        labels = ["p"]
    else:
        n = net.normal[bc]
        r = net.branch[bc]
        comps = [(0, 0, "xx"), (1, 1, "yy")] + ([(0, 1, "xy")] if net.periodic else [])
        S = np.stack([n[:, a] * r[:, b] / V for a, b, _ in comps])
        target = np.array([stress[a, b] for a, b, _ in comps])
        labels = ["sigma_" + lab for _, _, lab in comps]
    factor = V / rbar
    return S * factor, target * factor, labels, factor


def _cond_square(A, lu):
    """κ₁(A) ≈ ‖A‖₁ · onenormest(A⁻¹) with A⁻¹ applied through the SuperLU factors."""
    n = A.shape[0]
    if n == 0:
        return 1.0
    op = spla.LinearOperator((n, n), matvec=lu.solve, rmatvec=lambda y: lu.solve(y, trans="T"),
                             matmat=lu.solve, rmatmat=lambda y: lu.solve(y, trans="T"),
                             dtype=float)
    return float(abs(A).sum(axis=0).max() * _onenormest(op))


def _factor(M, what, net, n_rows):
    try:
        return spla.splu(M.tocsc(), permc_spec="COLAMD")
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise _floppy(net, n_rows, f"the {what} is singular ({exc})") from None


def _check_cond(cond, net, n_rows):
    if not (math.isfinite(cond) and cond <= COND_MAX):
        raise v.NotRigidError(
            f"the equilibrium matrix is numerically singular (condition estimate {cond:.3g} > "
            f"{COND_MAX:.0e}): the backbone of {net.n_backbone} disks and {net.n_contacts} "
            f"contacts has a floppy or nearly floppy mode and is not rigid",
            n_contacts=net.n_contacts, n_equations=n_rows)


# -- the solve -----------------------------------------------------------------------------
def solve_forces(network, *, method="auto", pressure=None, stress=None, tol=1e-14,
                 maxiter=None) -> ForceSolution:
    """Solve the contact forces of a backbone from its geometry.

    Parameters
    ----------
    network : ContactNetwork
        From :func:`forces.contact_network`.
    method : {"auto", "splu", "min_norm", "nearest_law", "lsmr", "lsqr", "contact_law"}
        ``auto``: isostatic → ``splu``; hyperstatic → ``nearest_law`` when every backbone
        contact overlaps (a soft packing: contact-law forces all > 0), else ``min_norm``
        (touching hard disks, contacts within ``gap_tol``).

        ``splu``: the unique solution of a square (isostatic) system by sparse LU (SuperLU,
        COLAMD ordering, one step of iterative refinement); refused for other systems.
        ``min_norm``: the minimum-norm solution, min ‖f‖₂ subject to A f = b — the geometric
        choice among the self-stresses — computed by bordering off the dense scale rows and
        projecting on the null space of the balance rows with a SuperLU factorisation of BBᵀ
        (see ``_Bordered``; for a square system, the LU of A).  ``nearest_law``: the solution
        of the equations nearest the contact-law forces f_law (scaled to the target pressure),
        min ‖f − f_law‖₂ subject to A f = b — the elastic choice: it balances every disk to
        rounding and differs from f_law only by the minimiser's residual.  ``lsmr`` /
        ``lsqr``: the minimum-norm solution by the iterative solver started from 0, to
        atol = btol = ``tol`` (they cannot see floppy modes the load does not excite; use a
        direct method for the diagnosis).  ``contact_law``: the network's contact-law forces
        scaled to the target pressure, unchanged, with the diagnostics of the direct
        factorisation (status, null space, condition) and their own balance residual.

        Under gravity (walled networks with ``network.gravity`` > 0) the weights enter the
        right-hand side of the balance rows (:func:`body_load`) and every method solves
        A f = [w; target].  The contact-law forces are then the reference unscaled (the weights
        fix the units): ``contact_law`` refuses a pressure other than the network's own, and
        ``nearest_law`` at another pressure returns the balanced forces at that pressure nearest
        the packing's own contact-law forces.
    pressure : float, optional
        Target virial pressure p > 0 (units of ε per small diameter).  Default: the network's
        own contact-law virial pressure (:attr:`ContactNetwork.pressure`).  Under gravity this
        is the virial of the contact forces, which includes the weight's share: at balance
        σ_yy = (top wall load + Σ_k m_k g y_k / L_y)/L_x (docs/physics.md Eq. 5.8); a pressure
        below the weight's share gives tensile forces (``n_tensile``).
    stress : array_like, shape (2, 2), optional
        Impose the virial stress tensor instead of the pressure: rows xx, yy, xy periodic (a
        fixed box then needs 2(N′−1)+3 contacts), xx, yy with walls (2N′+2).  A network held
        by two pistons (``network.stress_rows`` 2: the enthalpy protocol with walls) always
        has its rows xx and yy: σ = diag(p, p) for a given ``pressure``, and by default the
        diagonal of its own contact-law virial stress.
    tol : float
        Relative tolerance of ``lsmr``/``lsqr``, atol = btol (default 1e-14: they stop when
        ‖Af − b‖ ≤ tol (‖b‖ + ‖A‖‖f‖), which leaves a balance residual of ~1e-12 ⟨f⟩ on
        packings of a few hundred disks).
    maxiter : int, optional
        Iteration cap of ``lsmr``/``lsqr`` (default max(20 N_c, 1000)).

    Returns
    -------
    ForceSolution

    Raises
    ------
    NotRigidError
        Hypostatic count (the message names how many constraints are missing), or a singular /
        numerically singular equilibrium matrix (floppy mode).
    InputError
        Bad arguments, no backbone, gravity in a periodic box, no contact-law pressure to default
        to.
    """
    t0 = time.perf_counter()
    net = network_arg(network)
    method = v.method(method)
    pressure = v.pressure(pressure)
    stress = v.stress(stress)
    tol = v.tolerance("tol", tol)
    if pressure is not None and stress is not None:
        raise v.InputError("give pressure or stress, not both")
    if net.gravity > 0 and net.periodic:
        raise v.InputError(f"gravity = {float(net.gravity)!r} needs a walled network: in a "
                           f"periodic box the balance rows sum to the total weight, which "
                           f"nothing carries")
    if net.n_backbone == 0:
        raise v.NotRigidError(f"the packing has no backbone: all {net.n} disks are rattlers",
                              n_contacts=0, n_equations=0, missing=None)
    pressure, stress, p_target = _targets(net, pressure, stress)
    maxiter = max(20 * net.n_contacts, 1000) if maxiter is None else maxiter
    maxiter = v.integer("maxiter", maxiter, minimum=1)
    sys_ = _system(net, pressure, stress)
    f_ref, law_ok = _reference(net, method, p_target)
    method = _choose(method, sys_, net, law_ok)
    if method in ("lsmr", "lsqr"):
        f, cond, iterations, used_tol, converged, how = _iterative(sys_, method, tol, maxiter,
                                                                   net)
    else:
        f, method, cond, how = _direct(sys_, method, f_ref, net)
        iterations, used_tol, converged = 1, math.nan, True
    if not np.all(np.isfinite(f)):
        raise v.NotRigidError(f"the force solve gave non-finite forces ({method}): the "
                              f"equilibrium matrix is numerically singular, not rigid",
                              n_contacts=net.n_contacts, n_equations=sys_.m_rows)
    return _solution(net, sys_, f, f_ref, law_ok, p_target, method=method, cond=cond, how=how,
                     iterations=iterations, tol=used_tol, converged=converged, t0=t0)


def _targets(net, pressure, stress):
    """(pressure, stress, p_target): the imposed scale rows, defaults resolved (docstring of
    :func:`solve_forces`)."""
    if stress is None:
        if pressure is None:
            pressure = net.pressure
            if not net.mean_force > LAW_FLOOR:
                raise v.InputError(f"pressure=None needs overlapping contacts for the "
                                   f"contact-law virial pressure, but the backbone's mean "
                                   f"contact-law force is {net.mean_force:.3g} (touching "
                                   f"contacts): pass pressure=")
            if net.stress_rows == 2:  # two pistons: both wall loads are the packing's own
                stress = np.diag(np.diag(net.virial_stress()))
        elif net.stress_rows == 2:  # two pistons at one pressure: σ_xx = σ_yy = p
            stress = pressure * np.eye(2)
    if stress is None:
        return pressure, stress, pressure
    return pressure, stress, 0.5 * float(stress[0, 0] + stress[1, 1])


@dataclasses.dataclass(frozen=True)
class _System:
    """The equilibrium system A f = b of a network: balance rows ``keep`` (of B), scale rows
    ``S`` with their ``target`` (scaled by ``factor``), loads ``w_all`` / ``w_keep``."""

    B: object
    keep: object
    S: np.ndarray
    target: np.ndarray
    labels: list
    factor: float
    A: object
    w_all: np.ndarray
    w_keep: np.ndarray
    rhs: np.ndarray
    counted: str

    @property
    def m_rows(self) -> int:
        return self.A.shape[0]

    def null_dim(self, nc) -> int:
        return nc - self.m_rows


def _system(net, pressure, stress) -> _System:
    """Assemble A (M × N_c) and b; hypostatic counts are refused here (NotRigidError)."""
    nb, nc = net.n_backbone, net.n_contacts
    B = equilibrium_matrix(net)
    keep = B[: 2 * (nb - 1)] if net.periodic else B
    S, target, labels, factor = _scale_rows(net, pressure, stress)
    A = sp.vstack([keep, sp.csr_matrix(S)], format="csc")
    w_all = body_load(net)
    w_keep = w_all[: keep.shape[0]]
    counted = (f"{keep.shape[0]} balance rows ({'2(N′−1)' if net.periodic else '2N′'} with "
               f"N′ = {nb}) + {len(labels)} scale row{'s' if len(labels) > 1 else ''}")
    out = _System(B=B, keep=keep, S=S, target=target, labels=labels, factor=factor, A=A,
                  w_all=w_all, w_keep=w_keep, rhs=np.concatenate([w_keep, target]),
                  counted=counted)
    m_rows = out.m_rows
    if nc < m_rows:
        raise v.NotRigidError(
            f"the backbone is hypostatic: {nc} contacts for {m_rows} equations ({counted}); "
            f"{m_rows - nc} constraint{'s' if m_rows - nc > 1 else ''} missing, not rigid",
            n_contacts=nc, n_equations=m_rows, missing=m_rows - nc)
    return out


def _reference(net, method, p_target):
    """(f_ref, law_ok): the contact-law forces at the target pressure (as they are under
    gravity, whose weights fix the units), and whether the network has elastic forces."""
    p_law = net.pressure
    f_law = net.force[net.backbone_contacts]
    law_ok = p_law > 0 and net.mean_force > LAW_FLOOR
    if method in ("contact_law", "nearest_law") and not law_ok:
        raise v.InputError(f"method {method!r} needs overlapping contacts, but the backbone's "
                           f"mean contact-law force is {net.mean_force:.3g}: use 'min_norm'")
    if net.gravity > 0:
        f_ref = f_law.copy() if law_ok else None
        if method == "contact_law" and abs(p_target - p_law) > 1e-12 * p_law:
            raise v.InputError(f"method 'contact_law' under gravity cannot rescale the contact-law "
                               f"forces to pressure {p_target!r} (their own is {p_law!r}): the "
                               f"weights would no longer balance; use 'nearest_law'")
        return f_ref, law_ok
    return (f_law * (p_target / p_law) if law_ok else None), law_ok


def _choose(method, sys_, net, law_ok) -> str:
    """The method ``auto`` resolves to; ``splu`` refused on a hyperstatic system."""
    nc = net.n_contacts
    square = nc == sys_.m_rows
    if method == "splu" and not square:
        raise v.InputError(f"method 'splu' needs a square (isostatic) system, but the backbone "
                           f"is hyperstatic ({nc} contacts, {sys_.m_rows} equations; null space "
                           f"{sys_.null_dim(nc)}): use 'min_norm', 'lsmr', 'lsqr' or "
                           f"'contact_law'")
    if method == "auto":
        # the elastic choice needs elastic forces on every contact: a soft packing (all
        # backbone contacts overlap); touching or gap_tol contacts → the geometric choice
        elastic = law_ok and bool(np.all(net.force[net.backbone_contacts] > 0))
        method = "splu" if square else ("nearest_law" if elastic else "min_norm")
    return method


def _iterative(sys_, method, tol, maxiter, net):
    """The minimum-norm solution by LSMR or LSQR: (f, cond, iterations, tol, converged, how)."""
    solver = spla.lsmr if method == "lsmr" else spla.lsqr
    cap = {"maxiter": maxiter} if method == "lsmr" else {"iter_lim": maxiter}
    out = solver(sys_.A, sys_.rhs, atol=tol, btol=tol, conlim=COND_MAX, **cap)
    f = out[0]
    istop, iterations = int(out[1]), int(out[2])
    cond = float(out[6])  # lsmr: conda, lsqr: acond (both at index 6)
    converged = istop in (1, 2, 4, 5)
    _check_cond(cond, net, sys_.m_rows)
    how = (f"minimum-norm solution by {method} (atol = btol = {tol:g}): stop {istop} after "
           f"{iterations} iterations" + ("" if converged else " — NOT converged"))
    return f, cond, iterations, tol, converged, how


def _direct(sys_, method, f_ref, net):
    """SuperLU on the square matrix, or the semi-normal equations of a hyperstatic one (the
    minimum-norm solution, or the balanced forces nearest ``f_ref``): (f, method, cond, how)."""
    A, rhs, m_rows = sys_.A, sys_.rhs, sys_.m_rows
    square = net.n_contacts == m_rows
    if square:
        lu = _factor(A, "equilibrium matrix", net, m_rows)
        cond = _cond_square(A, lu)
        _check_cond(cond, net, m_rows)

        def min_norm(b):  # the unique solution, with one step of iterative refinement
            x = lu.solve(b)
            return x + lu.solve(b - A @ x)
    else:
        bord = _Bordered(sys_.keep, sys_.S, net, m_rows)
        cond = bord.condition(A)
        _check_cond(cond, net, m_rows)
    null_dim = sys_.null_dim(net.n_contacts)
    sstr = f"{null_dim} independent self-stress{'es' if null_dim != 1 else ''}"
    if method == "contact_law":
        return (f_ref, method, cond,
                "contact-law forces scaled to the target pressure (not re-balanced)")
    if square and method == "nearest_law":  # unique solution: nearest = the solution
        return (f_ref + min_norm(rhs - A @ f_ref), method, cond,
                "unique solution (LU of the square matrix), as a correction to f_law")
    if square:
        return min_norm(rhs), "splu", cond, "unique solution (LU of the square matrix)"
    if method == "nearest_law":
        return (bord.solve(sys_.w_keep, sys_.target, f_ref), method, cond,
                f"balanced forces nearest the contact-law forces of a backbone with {sstr} "
                f"(semi-normal equations, SuperLU on BBᵀ)")
    return (bord.solve(sys_.w_keep, sys_.target), "min_norm", cond,
            f"minimum-norm solution of a backbone with {sstr} (semi-normal equations, "
            f"SuperLU on BBᵀ)")


def _solution(net, sys_, f, f_ref, law_ok, p_target, *, method, cond, how, iterations, tol,
              converged, t0) -> ForceSolution:
    """The ForceSolution of backbone forces ``f``, with its diagnostics."""
    nc, m_rows = net.n_contacts, sys_.m_rows
    square = nc == m_rows
    status = ForceStatus.ISOSTATIC if square else ForceStatus.HYPERSTATIC
    full = np.zeros(net.i.shape[0])
    full[net.backbone_contacts] = f
    fbar = float(np.mean(np.abs(f))) if nc else 0.0
    res = sys_.B @ f - sys_.w_all
    scale = fbar if fbar > 0 else 1.0
    residual = float(np.max(np.abs(res)) / scale) if res.size else 0.0
    residual_rms = float(np.sqrt(np.mean(res ** 2)) / scale) if res.size else 0.0
    s_res = (sys_.S @ f - sys_.target) / sys_.factor
    t_scale = float(np.max(np.abs(sys_.target / sys_.factor)))
    scale_residual = float(np.max(np.abs(s_res)) / t_scale)
    sigma = net.virial_stress(full)
    n_tensile = int(np.count_nonzero(f < -TENSILE_TOL * scale))
    rel = float(np.max(np.abs(f - f_ref)) / np.mean(f_ref)) if law_ok else math.nan
    wall_loads = None
    if not net.periodic:
        wall_loads = np.zeros(4)
        w = net.is_wall & net.in_backbone
        np.add.at(wall_loads, -1 - net.j[w], full[w])
        wall_loads /= np.array([net.box[1], net.box[1], net.box[0], net.box[0]])
    gravity = float(net.gravity)
    total_weight = float(np.sum(sys_.w_all))
    message = f"{status.value}: {nc} contacts, {m_rows} equations ({sys_.counted}); {how}"
    if gravity > 0:
        message += (f"; gravity g = {gravity:g} along -y, backbone weight {total_weight:.6g} in "
                    f"the balance rows")
    for arr in (full, res, sigma):
        arr.setflags(write=False)
    if wall_loads is not None:
        wall_loads.setflags(write=False)
    return ForceSolution(
        forces=full, status=status, method=method,
        null_dim=sys_.null_dim(nc), n_equations=m_rows, n_unknowns=nc, residual=residual,
        residual_rms=residual_rms, row_residual=res, scale_residual=scale_residual,
        condition=cond, n_tensile=n_tensile, min_force=float(f.min()) if nc else math.nan,
        stress=sigma, pressure=float(p_target), mean_force=fbar, rel_diff_contact_law=rel,
        wall_loads=wall_loads, converged=converged, iterations=iterations, tol=tol,
        gravity=gravity, total_weight=total_weight, message=message,
        seconds=time.perf_counter() - t0, network=net)


def network_and_forces(item):
    """(network, forces) of one ensemble member: the one way in for "force solutions".

    Parameters
    ----------
    item : packing.Packing, ContactNetwork, ForceSolution, (network, forces) pair, or path
        A packing (or a path to a packing file) or a bare network gets its forces solved with
        the defaults of :func:`solve_forces`; a solution brings its own network; a pair is
        taken as it is (``forces`` anything :func:`solve_forces`' callers accept: a
        ForceSolution, or an (m,) or (N_c,) array).

    Returns
    -------
    (ContactNetwork, ForceSolution or array)

    Raises
    ------
    InputError
        Any other kind of item.
    """
    import os

    from forces.network import contact_network
    from packing.packing import Packing

    if isinstance(item, tuple) and len(item) == 2:
        return network_arg(item[0]), item[1]
    if isinstance(item, ForceSolution):
        return item.network, item
    if isinstance(item, (str, bytes)) or hasattr(item, "__fspath__"):
        item = Packing.load(os.fspath(item))
    if isinstance(item, Packing):
        item = contact_network(item)
    if isinstance(item, ContactNetwork):
        return item, solve_forces(item)
    raise v.InputError(f"each item must be a packing.Packing, forces.ContactNetwork, "
                       f"forces.ForceSolution or a (network, forces) pair, got "
                       f"{type(item).__name__}")


@dataclasses.dataclass(frozen=True, eq=False)
class CartesianLoads:
    """Cartesian loads of the backbone disks (:func:`cartesian_loads`); unpacks and indexes
    like the tuple ``(wx, wy)`` it replaces (``wx, wy = forces.cartesian_loads(...)``).

    Attributes
    ----------
    wx, wy : ndarray, shape (N′,)
        w_x and w_y of each backbone disk, in ``network.backbone`` order (force units).
    """

    wx: np.ndarray
    wy: np.ndarray

    def __iter__(self):
        return iter((self.wx, self.wy))

    def __len__(self):
        return 2

    def __getitem__(self, k):
        return (self.wx, self.wy)[k]


def cartesian_loads(network, forces) -> CartesianLoads:
    """Cartesian loads of every backbone disk (docs/physics.md §6):
    w_x = ½ Σ_c f_c |cos θ_c|, w_y = ½ Σ_c f_c |sin θ_c| over the disk's backbone
    contacts (walls included), θ_c the direction of its contact normal.

    Parameters
    ----------
    network : ContactNetwork
    forces : ForceSolution or ndarray, shape (m,) or (N_c,)
        Forces of all contacts, or of the backbone contacts in ``backbone_contacts`` order.

    Returns
    -------
    CartesianLoads
        ``wx``, ``wy`` (it unpacks as ``w_x, w_y = ...``): ndarrays, shape (N′,), in the order
        of ``network.backbone`` (force units).  With force balance, w_x is the load the disk
        carries through itself in x.
    """
    net = network_arg(network)
    f = forces_for(net, forces)
    row_of = -np.ones(net.n, dtype=np.int64)
    row_of[net.backbone] = np.arange(net.n_backbone)
    bc = net.backbone_contacts
    fc = f[bc]
    cx = 0.5 * fc * np.abs(net.normal[bc, 0])
    cy = 0.5 * fc * np.abs(net.normal[bc, 1])
    wx = np.zeros(net.n_backbone)
    wy = np.zeros(net.n_backbone)
    a = row_of[net.i[bc]]
    np.add.at(wx, a, cx)
    np.add.at(wy, a, cy)
    jb = net.j[bc]
    pair = jb >= 0
    b = row_of[jb[pair]]
    np.add.at(wx, b, cx[pair])
    np.add.at(wy, b, cy[pair])
    return CartesianLoads(wx=wx, wy=wy)
