"""The force network ensemble: the uniform measure on the balanced, compressive force networks
of one contact geometry at a fixed pressure, sampled by hit-and-run (docs/physics.md §5.2).

The ensemble (Snoeijer et al. 2004; Tighe et al. 2008) takes every force network that the
contact geometry allows as equally likely:

    𝒫 = {f ∈ ℝ^{N_c} : A f = b, f ≥ 0},

with A f = b the equations of the force solve (:func:`forces.solve_forces`, docs/physics.md
(5.1), (5.2), (5.6)): force balance on every backbone disk and the imposed scale row(s), the
virial pressure or the virial stress.  𝒫 is a convex polytope of dimension k = N_c − M (the
hyperstatic freedom), bounded because the pressure row fixes Σ_c f_c |r_c| > 0.  Writing
f = f_* + Z x with Z an orthonormal basis of the null space of A, the uniform measure on 𝒫 is
the uniform measure on the polytope {x : f_* + Z x ≥ 0} ⊂ ℝ^k, which a hit-and-run chain (Smith
1984) leaves invariant: from f, take a direction d in the null space, the chord
{f + t d ≥ 0}, and a uniform point on it.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from forces import _kernels_fne as K
from forces import _validate as v
from forces._bordered import _Bordered
from forces.network import ContactNetwork, network_arg
from forces.solve import _system, _targets, solve_forces
from packing.validation import frozen as _ro

#: directions of the hit-and-run steps (:func:`force_network_ensemble`)
DIRECTIONS = ("basis", "sphere")
#: default burn-in, in sweeps of k steps (k the null-space dimension; see the docstring)
BURN_IN_SWEEPS = 500
#: an interior start whose smallest force is below this fraction of ⟨f⟩ counts as no interior
INTERIOR_TOL = 1e-9
#: seed of the Gaussian columns the null-space basis is made from (not the chain's seed)
_BASIS_SEED = 20240607
#: steps drawn at once for ``directions="sphere"`` (a (block, k) array of Gaussian numbers)
_BLOCK = 256


class EnsembleStatus(enum.Enum):
    """How a force-network-ensemble run ended (``ForceNetworkEnsemble.status``; ``message``
    says it in one line)."""

    #: the chain ran: ``samples`` holds its recorded force networks
    SAMPLED = "sampled"
    #: the null space is empty (isostatic): the solved forces are the only force network, and
    #: no sample is returned
    NO_FREEDOM = "no freedom"
    #: the polytope has no interior point: every balanced network at this pressure has a
    #: contact at zero force (or needs a tensile one); no sample is returned
    NO_INTERIOR = "no interior"


@dataclasses.dataclass(frozen=True, eq=False)
class ForceNetworkEnsemble:
    """Samples of the force network ensemble of one contact network, with their diagnostics.

    Forces are over the backbone contacts, in ``network.backbone_contacts`` order (force
    units, compressive > 0).

    Attributes
    ----------
    samples : ndarray, shape (n_samples, N_c)
        The recorded force networks of the chain, one per row; (0, N_c) unless ``status`` is
        ``SAMPLED``.
    status : EnsembleStatus
    message : str
        One line: what was sampled, or why nothing was.
    null_dim : int
        k = N_c − M, the dimension of the polytope (0: isostatic).
    pressure : float
        The imposed pressure tr(σ)/2 (force per length).
    stress : ndarray, shape (2, 2) or None
        The imposed virial stress, where its rows are imposed instead of the pressure.
    start : ndarray, shape (N_c,)
        Where the chain started: the balanced network with the largest smallest force (a linear
        program), or, without freedom, the unique solved forces.
    start_min_force : float
        The smallest force of ``start`` (force units): how deep inside 𝒫 the chain starts.
    residual : ndarray, shape (n_samples,)
        Per sample, max over all 2N′ balance rows (the dropped disk of a periodic box included)
        of |B f − w| / ⟨|f|⟩, as ``ForceSolution.residual``.
    pressure_error : ndarray, shape (n_samples,)
        Per sample, |p(f) − p| / p with p(f) = (1/2V) Σ_c f_c |r_c| (docs/physics.md (1.3)).
    scale_error : ndarray, shape (n_samples,)
        Per sample, max |S f − target| / max |target| over the imposed scale rows (the pressure
        row, or the stress rows), as ``ForceSolution.scale_residual``.
    min_force : ndarray, shape (n_samples,)
        The smallest force of each sample (≥ 0).
    directions : {"basis", "sphere"}
    burn_in, thin : int
        Steps before the first sample, and between samples.
    steps : int
        All steps of the chain, burn_in + n_samples · thin.
    mean_chord : float
        Mean chord length of the steps (force-space norm), in units of ⟨f⟩.
    stalled : int
        Steps that could not move (an empty or unbounded chord); 0 in a healthy chain.
    tau : float
        Integrated autocorrelation time of a single contact force, in recorded samples:
        τ = 1 + 2 Σ_t ρ(t), ρ the autocorrelation of the forces along the chain averaged over
        contacts (weighted by their variances), summed over the self-consistent window
        W ≥ 5 τ(W) (Sokal 1997).  1 for independent samples; NaN with fewer than 8 samples.
    n_effective : float
        n_samples / τ: the number of independent samples the chain is worth for one force.
    seed : int or None
        The seed given (None where a Generator was).
    seconds_setup : float
        Wall time of the force solve, the null-space basis and the interior start.
    seconds : float
        Wall time of the whole call.
    network : ContactNetwork
    """

    samples: np.ndarray
    status: EnsembleStatus
    message: str
    null_dim: int
    pressure: float
    stress: np.ndarray | None
    start: np.ndarray
    start_min_force: float
    residual: np.ndarray
    pressure_error: np.ndarray
    scale_error: np.ndarray
    min_force: np.ndarray
    directions: str
    burn_in: int
    thin: int
    steps: int
    mean_chord: float
    stalled: int
    tau: float
    n_effective: float
    seed: int | None
    seconds_setup: float
    seconds: float
    network: ContactNetwork = dataclasses.field(repr=False)

    @property
    def sampled(self) -> bool:
        """Whether there are samples (``status`` is ``SAMPLED``)."""
        return self.status is EnsembleStatus.SAMPLED

    @property
    def n_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def n_contacts(self) -> int:
        """N_c: backbone contacts (the columns of ``samples``)."""
        return int(self.samples.shape[1])

    @property
    def mean_force(self) -> float:
        """⟨f⟩ over every contact of every sample (NaN without samples)."""
        return float(self.samples.mean()) if self.samples.size else math.nan

    @property
    def ratio(self) -> float:
        """⟨f²⟩/⟨f⟩² over every contact of every sample (NaN without samples)."""
        if not self.samples.size:
            return math.nan
        return float(np.mean(self.samples ** 2) / self.samples.mean() ** 2)

    def pooled(self, normalize=True) -> np.ndarray:
        """Every force of every sample, flat (n_samples · N_c,), in units of ⟨f⟩ (of the force
        unit with ``normalize=False``): the ensemble's P(f) is their histogram
        (``stats.force_distribution``)."""
        f = self.samples.ravel()
        return f / self.mean_force if normalize and f.size else f.copy()

    def summary(self) -> dict:
        """Plain-dict summary of the run (no samples)."""
        def worst(a):
            return float(a.max()) if a.size else math.nan

        return dict(status=self.status.value, message=self.message, null_dim=self.null_dim,
                    n_samples=self.n_samples, n_contacts=self.n_contacts,
                    pressure=self.pressure, directions=self.directions, burn_in=self.burn_in,
                    thin=self.thin, steps=self.steps, mean_chord=self.mean_chord,
                    stalled=self.stalled, tau=self.tau, n_effective=self.n_effective,
                    ratio=self.ratio, max_residual=worst(self.residual),
                    max_pressure_error=worst(self.pressure_error),
                    max_scale_error=worst(self.scale_error),
                    start_min_force=self.start_min_force, seed=self.seed,
                    seconds_setup=self.seconds_setup, seconds=self.seconds)


def force_network_ensemble(network, *, samples=1000, thin=None, burn_in=None, pressure=None,
                           stress=None, directions="basis", seed=0) -> ForceNetworkEnsemble:
    """Sample the force network ensemble of a contact network by hit-and-run.

    The measure is uniform on 𝒫 = {f : A f = b, f ≥ 0}: the backbone forces that balance every
    disk and carry the imposed pressure (or stress), with no tensile contact (docs/physics.md
    §5.2, Eq. 5.9).  With Z (N_c × k) an orthonormal basis of the null space of A, each step
    takes a direction d = Z g in the null space, the chord of 𝒫 through the current forces f,

        t_lo = max_{c: d_c > 0} (−f_c / d_c),   t_hi = min_{c: d_c < 0} (−f_c / d_c),

    and moves to f + t d with t uniform on [t_lo, t_hi] (Eq. 5.10).  Every sample is projected
    back onto A f = b (f ← f_* + Z Zᵀ(f − f_*), f_* the solved forces), so each one balances and
    has the pressure to rounding.

    Parameters
    ----------
    network : ContactNetwork
        From :func:`forces.contact_network`; its backbone must be rigid.
    samples : int
        Force networks recorded (default 1000).
    thin : int, optional
        Steps between recorded samples (default k, one sweep: every basis direction once on
        average).  One force decorrelates in τ ≈ 70 sweeps on the 16 × 16 triangular lattice
        (k = 257), ≈ 20 on jammed packings at p = 1e-4 (N = 256 and 1024, k = 5 and 23): the
        recorded samples are correlated (see ``tau``), which costs storage, not correctness:
        averages over them are still unbiased.
    burn_in : int, optional
        Steps before the first sample (default ``BURN_IN_SWEEPS`` · k = 500 sweeps: seven times
        the τ of one force on the 16 × 16 triangular lattice, and 25 times the ≈ 20 sweeps its
        ⟨f²⟩/⟨f⟩² takes to reach its ensemble value from the start).  τ in sweeps grows about
        linearly with k (≈ 23 at k = 65, ≈ 70 at k = 257): for k much above 257 give a
        burn-in of several τ.
    pressure : float, optional
        Target virial pressure p > 0 (ε per small diameter).  Default: the network's own
        contact-law virial pressure, as in :func:`forces.solve_forces`.
    stress : array_like, shape (2, 2), optional
        Impose the virial stress rows instead (xx, yy, xy periodic; xx, yy with walls); a network
        held by two pistons always has its rows xx and yy, as in :func:`forces.solve_forces`.
    directions : {"basis", "sphere"}
        ``basis`` (default): d is a column of Z chosen uniformly (coordinate hit-and-run in the
        orthonormal basis; a step costs O(N_c)).  ``sphere``: d = Z g with g standard normal in
        ℝ^k, uniform on the unit sphere of the null space (Smith's hit-and-run; a step costs
        O(N_c k)).  Both leave the uniform measure invariant (each step is uniform on a line);
        per step they mix alike (a force's τ agrees within its error on the triangular lattice),
        so ``basis`` is k times cheaper.
    seed : int or numpy.random.Generator
        Seed of ``numpy.random.default_rng`` (default 0), or a Generator to draw from.  The same
        seed and network give bitwise the same samples whatever the number of threads (the
        dense steps are serial loops; the sparse factors are SuperLU's).

    Returns
    -------
    ForceNetworkEnsemble
        ``status`` ``SAMPLED`` with the samples; ``NO_FREEDOM`` when k = 0 (isostatic: "no
        freedom: the network is isostatic, the only force configuration is the solved one") or
        ``NO_INTERIOR`` when no balanced network has every force > 0, both with no samples
        (shape (0, N_c)) and ``start`` the solved forces.

    Raises
    ------
    NotRigidError
        A hypostatic or floppy backbone (from :func:`forces.solve_forces`).
    InputError
        Bad arguments (``samples must be > 0, got -3``), as :func:`forces.solve_forces` for
        ``pressure`` and ``stress``.

    Notes
    -----
    Cost: the basis takes 2k sparse solves with the factors of BBᵀ and Gram–Schmidt on k
    vectors of N_c (O(N_c k²) time, O(N_c k) memory: small for jammed packings, whose k is a few
    percent of N_c; seconds for the 32 × 32 triangular lattice, k = 1025, N_c = 3072); the
    start is one linear program (HiGHS) over the N_c forces; a step is O(N_c) with ``basis``
    directions and O(N_c k) with ``sphere``.  Hit-and-run mixes slowly in high dimension (τ
    above), so a sweep of k steps per sample is O(N_c k).
    """
    t0 = time.perf_counter()
    net = network_arg(network)
    n_samples = v.count("samples", samples)
    directions = v.choice("directions", directions, DIRECTIONS)
    given_seed = v.seed(seed)
    thin = None if thin is None else v.count("thin", thin)
    burn_in = None if burn_in is None else v.count("burn_in", burn_in, zero=True)
    rng = np.random.default_rng(given_seed)
    sol = solve_forces(net, method="min_norm", pressure=pressure, stress=stress)
    p, s, p_target = _targets(net, v.pressure(pressure), v.stress(stress))
    sys_ = _system(net, p, s)
    k = int(sol.null_dim)
    thin = k if thin is None else thin
    burn_in = BURN_IN_SWEEPS * k if burn_in is None else burn_in
    f_star = np.array(sol.backbone_forces, dtype=float)
    rows = _Rows(net, sys_, p_target)
    common = dict(pressure=float(p_target), stress=None if s is None else np.array(s),
                  directions=directions, burn_in=burn_in, thin=thin,
                  seed=None if isinstance(given_seed, np.random.Generator) else given_seed,
                  network=net)
    if k == 0:
        msg = (f"no freedom: the network is isostatic, the only force configuration is the "
               f"solved one ({net.n_contacts} contacts, {sys_.m_rows} equations)")
        return _empty(EnsembleStatus.NO_FREEDOM, msg, f_star, 0, t0, **common)
    basis = _null_basis(sys_, net, k)
    start, depth = _interior(sys_, f_star, basis)
    fbar = float(np.mean(np.abs(f_star)))
    if not depth > INTERIOR_TOL * fbar:
        msg = _no_interior(depth / fbar, "pressure" if s is None else "stress", k, net)
        return _empty(EnsembleStatus.NO_INTERIOR, msg, f_star, k, t0, **common)
    t_setup = time.perf_counter() - t0
    chain = _walk(start, f_star, basis, rng, directions, n_samples, thin, burn_in)
    out = chain.samples
    residual, p_err, s_err = rows.errors(out)
    tau = _tau(out)
    mean = float(out.mean())
    mean_chord = chain.chord_sum / max(chain.moves, 1) / mean
    msg = (f"sampled: {n_samples} force networks of {net.n_contacts} contacts, null space {k}, "
           f"{directions} directions, burn-in {burn_in} and thin {thin} steps; τ of one force "
           f"{tau:.3g} samples; max balance residual {residual.max():.2g} <f>, max pressure error "
           f"{p_err.max():.2g}")
    if chain.stalled:
        msg += f"; {chain.stalled} steps could not move"
    return ForceNetworkEnsemble(
        samples=_ro(out), status=EnsembleStatus.SAMPLED, message=msg, null_dim=k, start=_ro(start),
        start_min_force=float(start.min()), residual=_ro(residual), pressure_error=_ro(p_err),
        scale_error=_ro(s_err), min_force=_ro(out.min(axis=1)), steps=chain.steps,
        mean_chord=float(mean_chord), stalled=chain.stalled, tau=tau,
        n_effective=float(n_samples / tau) if math.isfinite(tau) else math.nan,
        seconds_setup=t_setup, seconds=time.perf_counter() - t0, **common)


# -- the pieces ------------------------------------------------------------------------------
def _no_interior(depth, what, k, net):
    """The message of a polytope without interior, ``depth`` its largest smallest force / ⟨f⟩."""
    if depth < -INTERIOR_TOL:
        why = (f"every balanced network at the imposed {what} needs a tensile force (the best "
               f"one's smallest force is {depth:.3g} <f>)")
    else:
        why = (f"every balanced compressive network at the imposed {what} has a contact at zero "
               f"force (the polytope is flat: largest smallest force {depth:.3g} <f>)")
    return f"no interior: {why}; null space {k}, {net.n_contacts} contacts"


def _empty(status, message, f_star, k, t0, **common):
    """The result of a run with nothing to sample: no samples, the solved forces as ``start``."""
    none = _ro(np.zeros(0))
    return ForceNetworkEnsemble(
        samples=_ro(np.zeros((0, f_star.size))), status=status, message=message, null_dim=k,
        start=_ro(f_star), start_min_force=float(f_star.min()) if f_star.size else math.nan,
        residual=none, pressure_error=none, scale_error=none, min_force=none, steps=0,
        mean_chord=math.nan, stalled=0, tau=math.nan, n_effective=math.nan,
        seconds_setup=time.perf_counter() - t0, seconds=time.perf_counter() - t0, **common)


class _Rows:
    """The balance and scale rows of a network, to measure how well forces satisfy them."""

    def __init__(self, net, sys_, p_target):
        self.B = sys_.B.tocsr()
        self.w = sys_.w_all
        self.S = sys_.S / sys_.factor
        self.target = sys_.target / sys_.factor
        bc = net.backbone_contacts
        self.virial = net.distance[bc] / (2.0 * net.volume)
        self.p = p_target

    def errors(self, F):
        """(residual, pressure_error, scale_error), each (n,), of the forces F (n, N_c)."""
        F = np.atleast_2d(F)
        fbar = np.mean(np.abs(F), axis=1)
        fbar = np.where(fbar > 0, fbar, 1.0)
        res = np.abs(self.B @ F.T - self.w[:, None]).max(axis=0) / fbar
        # sums in numpy's fixed pairwise order, not BLAS: the same bits with any thread count
        p_err = np.abs((F * self.virial).sum(axis=1) - self.p) / self.p
        rows = (F[:, None, :] * self.S[None, :, :]).sum(axis=2)
        s_err = np.abs(rows - self.target).max(axis=1) / np.abs(self.target).max()
        return res, p_err, s_err


def _null_basis(sys_, net, k):
    """(k, N_c): orthonormal rows spanning the null space of A (dimension k = N_c − M; A has
    full row rank, or :func:`solve_forces` would have refused it).

    With Π_B the projector on the null space of the balance rows (``_Bordered``: SuperLU on
    BBᵀ, refined to rounding), Q = Π_B Sᵀ and G = S Q, the projector on the null space of A
    is Π_A = Π_B − Q G⁻¹ Qᵀ.  Π_A applied to k Gaussian vectors (a fixed stream: the basis
    does not depend on the chain's seed) spans that null space; Gram–Schmidt makes them
    orthonormal, and one more pass of Π_A and Gram–Schmidt brings A Z to rounding.  Each vector
    is projected on its own and the dense steps are the plain loops of ``_kernels_fne``, so the
    basis is bitwise the same whatever the number of BLAS threads.  Cost: 2k sparse solves and
    O(N_c k²), against O(N_c² M) for a dense factorisation of A."""
    bord = _Bordered(sys_.keep, sys_.S, net, sys_.m_rows)

    def project(vec):
        vec = bord.project(vec)
        x = np.linalg.solve(bord.G, (bord.Q * vec[:, None]).sum(axis=0))
        return vec - (bord.Q * x).sum(axis=1)

    rows = np.random.default_rng(_BASIS_SEED).standard_normal((k, net.n_contacts))
    for _ in range(2):
        rows = np.ascontiguousarray([project(r) for r in rows])
        worst = K.orthonormalize(rows)
        if not worst > 1e-10:
            raise v.NotRigidError(
                f"the null space of the equilibrium matrix has dimension below N_c - M = {k} "
                f"(Gram-Schmidt norm ratio {worst:.3g}): the backbone of {net.n_backbone} disks "
                f"and {net.n_contacts} contacts is not rigid", n_contacts=net.n_contacts,
                n_equations=sys_.m_rows)
    return rows


def _project(f, f_star, basis):
    """f_* + Z Zᵀ (f − f_*): the point of A f = b nearest f (f_* solves it to rounding)."""
    out = np.empty_like(f_star)
    K.project(np.ascontiguousarray(f, dtype=float), f_star, basis, out)
    return out


def _interior(sys_, f_star, basis):
    """(start, its smallest force): the balanced network that maximises its smallest force,

        max t  subject to  A f = b,  f_c ≥ t  for every c,

    a linear program (HiGHS) in units of ⟨|f_*|⟩, projected back onto A f = b to rounding.
    A smallest force ≤ 0 means 𝒫 has no interior; the solved forces are then returned."""
    scale = float(np.mean(np.abs(f_star)))
    m, nc = sys_.A.shape
    a_eq = sp.hstack([sys_.A, sp.csr_matrix((m, 1))], format="csr")
    a_ub = sp.hstack([-sp.identity(nc, format="csr"), sp.csr_matrix(np.ones((nc, 1)))],
                     format="csr")
    c = np.zeros(nc + 1)
    c[-1] = -1.0
    lp = linprog(c, A_ub=a_ub, b_ub=np.zeros(nc), A_eq=a_eq, b_eq=sys_.rhs / scale,
                 bounds=[(None, None)] * (nc + 1), method="highs")
    if lp.status != 0:
        return f_star.copy(), float(f_star.min())
    start = _project(lp.x[:nc] * scale, f_star, basis)
    if start.min() > f_star.min():
        return start, float(start.min())
    return f_star.copy(), float(f_star.min())


@dataclasses.dataclass
class _Chain:
    samples: np.ndarray
    steps: int
    moves: int
    chord_sum: float
    stalled: int


def _walk(start, f_star, basis, rng, directions, n_samples, thin, burn_in):
    """Run the chain from ``start``: ``burn_in`` steps, then ``n_samples`` samples ``thin``
    steps apart, each projected back onto A f = b to rounding before it is recorded (the chain
    goes on from the projected point, so rounding never accumulates)."""
    f = np.array(start, dtype=float)
    k = basis.shape[0]
    out = np.empty((n_samples, f.size))
    chain = _Chain(samples=out, steps=0, moves=0, chord_sum=0.0, stalled=0)

    def steps(n):
        while n > 0:
            m = n if directions == "basis" else min(n, _BLOCK)
            chord = np.empty(m)
            if directions == "basis":
                which = rng.integers(0, k, size=m)
                stalled = K.walk_basis(f, basis, which, rng.random(m), chord)
            else:
                g = rng.standard_normal((m, k))
                stalled = K.walk_sphere(f, basis, g, rng.random(m), chord)
            ok = chord >= 0
            chain.moves += int(np.count_nonzero(ok))
            chain.chord_sum += float(chord[ok].sum())
            chain.stalled += int(stalled)
            chain.steps += m
            n -= m

    steps(burn_in)
    for r in range(n_samples):
        steps(thin)
        f[:] = _project(f, f_star, basis)
        out[r] = f
    return chain


def _tau(samples):
    """Integrated autocorrelation time of one force along the chain, in samples (NaN with fewer
    than 8): the autocovariances of every contact's series summed over contacts, normalised,
    and summed over the window W ≥ 5 τ(W)."""
    n = samples.shape[0]
    if n < 8:
        return math.nan
    x = samples - samples.mean(axis=0)
    spec = np.fft.rfft(x, 2 * n, axis=0)
    acov = np.fft.irfft(spec * np.conj(spec), 2 * n, axis=0)[:n].sum(axis=1)
    if not acov[0] > 0:
        return math.nan
    rho = acov / acov[0]
    tau = 1.0
    for w in range(1, n):
        tau = 1.0 + 2.0 * float(rho[1: w + 1].sum())
        if w >= 5.0 * tau:
            break
    return max(tau, 1e-12)
