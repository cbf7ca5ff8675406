"""The closure's first-order test: the probability integral transform (PIT) of each Z = 4
grain's loads under the theory's conditional density ρ(w | θ) (docs/physics.md §11, "The
closure's first-order test").

Given its four contact angles θ, a grain's loads w = (w_x, w_y) have under Eq. (9.1) the density
ρ(w | θ) ∝ Ψ Υ e^{−β·w} (the fabric factor G cancels).  In the cone coordinates (6.7), with
unit-sum rays, T = a + b the force sum and s = a / T the split along the cone, the flat measure
is dw_x dw_y = |det K| T dT ds with |det K| constant for the set, so

    ρ(T, s | θ) ∝ T Υ(T c(s)) e^{−T β·u(s)},    c(s) = s r₁ + (1 − s) r₂,   T > 0, s ∈ [0, 1].

The Rosenblatt transform u_T = F(T_obs | θ), u_s = F(s_obs | θ, T_obs) maps the loads of a grain
drawn from ρ(w | θ) to two independent uniforms on [0, 1].  Υ is built from a P(f) on bins (the
recursion's fixed point, the packings' own P as a log-spline fit, or a given density) with
the recursion's model of log P (resolved bins, interpolated gaps, an exponential tail; linear
between bin centres, as in the matched weight's quadrature (9.7a)).  The CDFs are exact along
one line per node on that piecewise-linear model and Simpson's rule across
(:mod:`entropy._kernels_closure`); against a fine-grid reference they agree to ~1e-5
(tests/test_closure.py).

Run with the fixed-point P, the test asks whether the whole theory (conditional form and
self-consistency) describes the loads given the angles; with the packings' own P in Υ, whether
the conditional form does once P is right.

Uniformity with the right errors.  The grains of one packing share contacts and are correlated;
the packings (or the strips of :func:`entropy.compare.z4_groups`) are the independent units.
Per coordinate: the share of PITs in the outer deciles (u < 0.1 or u > 0.9) over its uniform
value 0.2, with its delete-one-unit jackknife error and a t test of 1; and the Pearson statistic
of the ten decile shares divided by the design effect estimated from their jackknife
covariance, referred to an F distribution (a Rao–Scott correction; docs/physics.md §11).  The
verdict rejects when the smaller of the two decile p-values, doubled (Bonferroni over u_T and
u_s), is below the level.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy import stats as _sps

import entropy._kernels_closure as KC
from entropy import _validate as V
from entropy.compare import z4_groups
from entropy.recursion._pmodel import _model_from_hist
from entropy.recursion.result import RecursionResult
from packing.validation import frozen
from stats.resampling import jackknife_cov, jackknife_se, sidak

LEVEL = 0.01                # default level of the verdict
DECILES = 10                # bins of the uniformity statistic
OUTER = 0.2                 # uniform share of the outer deciles (u < 0.1 or u > 0.9)
P_SOURCES = ("fixed_point", "packings")
THREADS = None              # threads of the PIT kernel (None: all usable CPUs)
CHUNK = 256                 # grains per kernel call on a thread

#: what the per-grain status codes of :class:`LoadPit` mean
PIT_STATUS = {
    KC.PIT_OK: "ok",
    KC.PIT_NO_CONE: "no cone: a gap between contacts >= pi, no stable forces",
    KC.PIT_OFF_CONE: "off the cone: the forces are not a non-negative balanced set of these "
                     "angles (relative residual > 1e-6)",
    KC.PIT_UNBOUNDED: "unbounded: the density does not decay along T (beta too negative for "
                      "the tail of P), or its integral under- or overflowed",
}


class ClosureVerdict(enum.Enum):
    """What :func:`closure_test` concludes at its level (``ClosureTest.verdict``)."""

    #: neither decile test rejects uniformity at the level (Bonferroni over u_T and u_s)
    CONSISTENT = "consistent with uniform"
    #: a decile test rejects: the loads given the angles do not follow ρ(w | θ)
    REJECTS = "rejects"
    #: fewer than two independent units with grains: no error, no verdict
    UNDETERMINED = "undetermined"


@dataclasses.dataclass(frozen=True, eq=False)
class LoadPit:
    """The Rosenblatt transform of grain loads under ρ(T, s | θ) (:func:`load_pit`).

    Attributes
    ----------
    u_t, u_s : ndarray, shape (n,)
        u_T = F(T_obs | θ) and u_s = F(s_obs | θ, T_obs); nan where ``status`` is not 0.
    t, s : ndarray, shape (n,)
        The cone coordinates of each grain's forces: T = a + b (the force sum, units of the
        forces given) and s = a / T, the share on ray r₁ (the ray that leaves out the first or
        the third contact of the row, counterclockwise from its first column).
    status : ndarray of int64, shape (n,)
        Per grain a code of :data:`PIT_STATUS` (0: ok).
    s_nodes : ndarray of int64, shape (n,)
        Nodes in s of the finest grid the marginal of T needed.
    n_unsettled : int
        Grains whose u_T had not settled to 2e-5 on the finest grid (1025 nodes).
    """

    u_t: np.ndarray
    u_s: np.ndarray
    t: np.ndarray
    s: np.ndarray
    status: np.ndarray
    s_nodes: np.ndarray
    n_unsettled: int

    @property
    def ok(self) -> np.ndarray:
        """Boolean (n,): the grains with a PIT."""
        return self.status == KC.PIT_OK


@dataclasses.dataclass(frozen=True, eq=False)
class PitUniformity:
    """The uniformity test of one PIT coordinate over independent units.

    Attributes
    ----------
    outer : float
        The share of PITs with u < 0.1 or u > 0.9 divided by its uniform value 0.2: 1 is
        calibrated, < 1 means the PITs crowd the middle (the theory's conditional law is too
        broad), > 1 that they crowd the ends (too narrow).
    outer_err : float
        Its delete-one-unit jackknife error.
    outer_p : float
        Two-sided p-value of ``outer`` = 1 (t distribution with m − 1 degrees of freedom).
    deciles, deciles_err : ndarray, shape (10,)
        The pooled shares of the ten deciles and their jackknife errors.
    chi2 : float
        Pearson's X² = N Σ_d (q_d − 0.1)² / 0.1 of the N pooled PITs, as if independent.
    design_effect : float
        tr(D̂) / 9, the mean eigenvalue of the estimated design-effect matrix (1 for independent
        grains; above 1 where the grains of a unit are correlated).
    df_num, df_den : float
        Degrees of freedom ν and ν (m − 1) of the F reference.
    f_stat : float
        X² / tr(D̂).
    p_value : float
        P(F(ν, ν (m − 1)) > f_stat): uniformity of the deciles, calibrated for the grouping.
    """

    outer: float
    outer_err: float
    outer_p: float
    deciles: np.ndarray
    deciles_err: np.ndarray
    chi2: float
    design_effect: float
    df_num: float
    df_den: float
    f_stat: float
    p_value: float

    def summary(self) -> dict:
        out = {k: float(getattr(self, k)) for k in (
            "outer", "outer_err", "outer_p", "chi2", "design_effect", "df_num", "df_den",
            "f_stat", "p_value")}
        out["deciles"] = self.deciles.tolist()
        out["deciles_err"] = self.deciles_err.tolist()
        return out


@dataclasses.dataclass(frozen=True, eq=False)
class ClosureTest:
    """The closure's first-order test (:func:`closure_test`).

    Attributes
    ----------
    u_t, u_s : ndarray, shape (n_grains,)
        Per grain tested: the PIT of its force sum given its angles and of its split given its
        angles and force sum (independent uniforms on [0, 1] under the theory).
    t, s : ndarray, shape (n_grains,)
        Its cone coordinates: force sum T (units of ⟨f⟩) and split s.
    unit : ndarray of int64, shape (n_grains,)
        The independent unit (packing or strip) of each grain, 0 .. n_packings − 1.
    force_sum, split : PitUniformity
        The uniformity tests of u_T and of u_s.
    p_value : float
        min(1, 2 min(p_T, p_s)) of the two decile tests (Bonferroni).
    level : float
    verdict : ClosureVerdict
    message : str
        One line: the verdict, the outer-decile shares with their errors, what they mean.
    p_source : str
        The P in Υ: "fixed_point" (the recursion's), "packings" (the pooled Z = 4 forces'
        fitted P, :func:`packings_p`) or "given" (an array on the recursion's bins).
    edges, p : ndarray
        The bins (units of ⟨f⟩) and the density of that P (the model of Υ is built from it).
    beta : (float, float)
        β of the result, units of 1/⟨f⟩.
    converged : bool
        Whether the recursion result had converged.
    n_grains, n_packings : int
        Grains tested and independent units with at least one of them.
    n_dropped : int
        Z = 4 grains without a PIT (``dropped`` counts them by reason).
    dropped : dict
        {status text: count} of the grains left out.
    n_unsettled : int
        Grains whose u_T had not settled on the finest grid in s.
    """

    u_t: np.ndarray
    u_s: np.ndarray
    t: np.ndarray
    s: np.ndarray
    unit: np.ndarray
    force_sum: PitUniformity
    split: PitUniformity
    p_value: float
    level: float
    verdict: ClosureVerdict
    message: str
    p_source: str
    edges: np.ndarray
    p: np.ndarray
    beta: tuple
    converged: bool
    n_grains: int
    n_packings: int
    n_dropped: int
    dropped: dict
    n_unsettled: int

    def summary(self) -> dict:
        """Plain dict for JSON output (no per-grain arrays)."""
        return dict(verdict=self.verdict.value, message=self.message, p_value=self.p_value,
                    level=self.level, p_source=self.p_source, beta=list(self.beta),
                    converged=self.converged, force_sum=self.force_sum.summary(),
                    split=self.split.summary(), n_grains=self.n_grains,
                    n_packings=self.n_packings, n_dropped=self.n_dropped,
                    dropped=dict(self.dropped), n_unsettled=self.n_unsettled)

    def lines(self) -> list:
        """The test as text lines."""
        out = [f"closure PIT ({self.p_source} P in Upsilon): {self.n_grains} grains, "
               f"{self.n_packings} independent units"]
        for name, t in (("force sum", self.force_sum), ("split", self.split)):
            out.append(f"  {name:<9} outer deciles {t.outer:.3f} +- {t.outer_err:.3f} of "
                       f"uniform (p {t.outer_p:.2g}); deciles F {t.f_stat:.2f} on "
                       f"({t.df_num:.1f}, {t.df_den:.1f}) dof, design effect "
                       f"{t.design_effect:.2f}, p {t.p_value:.2g}")
        out.append(f"  {self.message}")
        return out


# ------------------------------------------------------------------------------------------------
# the per-grain transform
# ------------------------------------------------------------------------------------------------

def _threads():
    """Threads of the PIT kernel: THREADS if set, else the CPUs this process may use."""
    from packing.executors import usable_cores

    return int(THREADS) if THREADS is not None else usable_cores()


def _upsilon_model(edges, p, p_err):
    """(log P per bin, tail_a, tail_s, k_lin, log_ref) of the recursion's model of P for Υ."""
    h = float(edges[1] - edges[0])
    centres = 0.5 * (edges[1:] + edges[:-1])
    model = _model_from_hist(p, p_err, centres)
    if model is None:
        raise V.InputError("P has no bin resolved to 25 % relative error: no model of Upsilon "
                           "can be built from it")
    line = model.tail_a + model.tail_s * centres
    off = np.flatnonzero(np.abs(model.logp - line) > 1e-9 * (1.0 + np.abs(line)))
    k_lin = int(min(off[-1] + 1 if off.size else 0, centres.size - 1))
    return model, h, k_lin, 2.0 * float(np.max(model.logp))


def _equal_bins(edges):
    edges = V.array("edges", edges, shape=(None,))
    if edges.size < 21:
        raise V.InputError(f"edges must hold at least 21 bin edges, got {edges.size}")
    w = np.diff(edges)
    if not (edges[0] == 0.0 and np.all(w > 0) and np.allclose(w, w[0], rtol=1e-9, atol=0.0)):
        raise V.InputError(f"edges must be equal bins from 0 (units of <f>), got "
                           f"[{edges[0]!r}, {edges[1]!r}, ..., {edges[-1]!r}]")
    return edges


def load_pit(forces, angles, edges, p, *, p_err=None, beta=(0.0, 0.0)) -> LoadPit:
    """The Rosenblatt transform (u_T, u_s) of grain loads under ρ(T, s | θ) (module notes).

    ρ(T, s | θ) ∝ T Υ(T c(s)) e^{−T β·u(s)} on T > 0, s ∈ [0, 1] (docs/physics.md §11, "The
    closure's first-order test"), Υ = Π_i √P(f_i) on the recursion's model of ``p``.

    Parameters
    ----------
    forces : array_like, shape (n, 4)
        The four contact forces of each grain, >= 0, in the units of ``edges`` (⟨f⟩).
    angles : array_like, shape (n, 4)
        Their contact angles (radians), each row in counterclockwise cyclic order.
    edges : array_like, shape (nb + 1,)
        Equal bins on [0, f_max), units of ⟨f⟩ (nb >= 20).
    p : array_like, shape (nb,)
        P(f) on those bins, >= 0 (any normalisation).
    p_err : array_like, shape (nb,), optional
        Its error; bins with error > 25 % of their value count as unresolved (interpolated in
        log P, or replaced by the exponential tail).  Default: every bin with p > 0 resolved.
    beta : (float, float)
        (β_x, β_y) of Eq. (9.1), units of 1/⟨f⟩.

    Returns
    -------
    LoadPit

    Raises
    ------
    InputError
        Bad shapes or values, rows not in ccw order, or a P with no resolved bin.
    """
    edges = _equal_bins(edges)
    nb = edges.size - 1
    p = V.array("p", p, shape=(nb,), nonnegative=True)
    if not p.sum() > 0:
        raise V.InputError("p must have a positive sum")
    p_err = (np.zeros(nb) if p_err is None else
             V.array("p_err", p_err, shape=(nb,), nonnegative=True))
    beta = V.pair("beta", beta)
    f = V.array("forces", forces, shape=(None, 4), nonnegative=True)
    rows = V.array("angles", angles, shape=(f.shape[0], 4))
    if rows.shape[0]:
        V.angle_rows("angles", rows)
    model, h, k_lin, log_ref = _upsilon_model(edges, p, p_err)
    n = f.shape[0]
    u_t, u_s, t, s = (np.full(n, np.nan) for _ in range(4))
    status = np.zeros(n, dtype=np.int64)
    nodes = np.zeros(n, dtype=np.int64)

    def run(a, b):
        return KC.pit_rows(rows[a:b], f[a:b], model.logp, 1.0 / h, k_lin, model.tail_a,
                           model.tail_s, beta[0], beta[1], log_ref, u_t[a:b], u_s[a:b],
                           t[a:b], s[a:b], nodes[a:b], status[a:b])

    cuts = list(range(0, n, CHUNK)) + [n]
    spans = list(zip(cuts[:-1], cuts[1:]))
    nthreads = min(_threads(), len(spans))
    if nthreads <= 1:
        counts = [run(a, b) for a, b in spans]
    else:  # the kernel releases the GIL; each chunk writes its own slice
        with ThreadPoolExecutor(nthreads) as pool:
            counts = [fut.result() for fut in [pool.submit(run, a, b) for a, b in spans]]
    unsettled = int(sum(c[1] for c in counts))
    return LoadPit(frozen(u_t), frozen(u_s), frozen(t), frozen(s), frozen(status),
                   frozen(nodes), unsettled)


# ------------------------------------------------------------------------------------------------
# uniformity with errors over units
# ------------------------------------------------------------------------------------------------

def _f_dof(D, m, k):
    """ν of the F reference: tr(D)² / tr(D²) with both estimated without bias from a
    jackknife (Wishart-like) estimate on m − 1 degrees of freedom, clipped to [1, k]."""
    tr = float(np.trace(D))
    tr2 = float(np.sum(D * D))
    n = m - 1
    if n >= 2:
        t2 = n * n / ((n - 1) * (n + 2)) * (tr2 - tr * tr / n)
        tt = tr * tr - 2.0 / n * t2
        nu = tt / t2 if t2 > 0 else float(k)
    else:
        nu = tr * tr / tr2 if tr2 > 0 else 1.0
    return float(min(max(nu, 1.0), float(k)))


def pit_uniformity(u, unit) -> PitUniformity:
    """Uniformity of PIT values grouped in independent units (docs/physics.md §11).

    Parameters
    ----------
    u : array_like, shape (n,)
        PIT values in [0, 1].
    unit : array_like of int, shape (n,)
        The independent unit of each value (packings, or strips of them; any labels).

    Returns
    -------
    PitUniformity
        With fewer than two units every error and p-value is nan.

    Notes
    -----
    With q_d the pooled decile shares, N values and the delete-one-unit jackknife covariance V̂
    of q, the design-effect matrix is D̂ = N V̂ / 0.1 and

        X² = N Σ_d (q_d − 0.1)² / 0.1,    F = X² / tr(D̂),    F ~ F(ν, ν (m − 1)),

    ν = tr(D)² / tr(D²) (Satterthwaite; Rao and Scott 1984), with tr(D) and tr(D²) estimated
    without bias from D̂ as a Wishart matrix on m − 1 degrees of freedom.  Independent values
    give D = I on the nine free directions (ν = 9).
    """
    u = V.array("u", u, shape=(None,))
    lab = np.asarray(unit).reshape(-1)
    if lab.shape != u.shape:
        raise V.InputError(f"unit must have one label per PIT value ({u.size}), got shape "
                           f"{lab.shape}")
    if u.size and (u.min() < 0 or u.max() > 1):
        raise V.InputError(f"u must lie in [0, 1], got values in [{u.min()!r}, {u.max()!r}]")
    _, k = np.unique(lab, return_inverse=True)
    k = np.asarray(k).reshape(-1)
    m = int(k.max()) + 1 if k.size else 0
    d = np.minimum((u * DECILES).astype(np.int64), DECILES - 1)
    counts = np.zeros((max(m, 1), DECILES))
    np.add.at(counts, (k, d), 1.0)
    n_k = counts.sum(axis=1)
    total = counts.sum(axis=0)
    n = float(total.sum())
    q = total / n if n > 0 else np.full(DECILES, np.nan)
    pi = 1.0 / DECILES
    chi2 = n * float(np.sum((q - pi) ** 2 / pi))
    outer = float(q[0] + q[-1]) / OUTER
    nan = math.nan
    if m < 2:
        return PitUniformity(outer, nan, nan, frozen(q), frozen(np.full(DECILES, nan)), chi2,
                             nan, nan, nan, nan, nan)
    reps = (total[:, None] - counts.T) / (n - n_k)[None, :]        # (10, m)
    cov = jackknife_cov(reps)
    q_err = np.sqrt(np.maximum(np.diag(cov), 0.0))
    outer_reps = (reps[0] + reps[-1]) / OUTER
    outer_err = jackknife_se(outer_reps)
    if outer_err > 0:
        outer_p = float(2.0 * _sps.t.sf(abs(outer - 1.0) / outer_err, m - 1))
    else:
        outer_p = 1.0 if outer == 1.0 else 0.0
    dmat = n * cov / pi
    tr = float(np.trace(dmat))
    if not tr > 0:
        return PitUniformity(outer, outer_err, outer_p, frozen(q), frozen(q_err), chi2, 0.0,
                             nan, nan, nan, nan)
    nu = _f_dof(dmat, m, DECILES - 1)
    f_stat = chi2 / tr
    p_value = float(_sps.f.sf(f_stat, nu, nu * (m - 1)))
    return PitUniformity(outer, outer_err, outer_p, frozen(q), frozen(q_err), chi2,
                         tr / (DECILES - 1), nu, nu * (m - 1), f_stat, p_value)


# ------------------------------------------------------------------------------------------------
# the test
# ------------------------------------------------------------------------------------------------

def _groups(forces, angles):
    """Per-unit (n_k, 4) forces and angles from the lists of :func:`entropy.compare.z4_groups`."""
    if isinstance(forces, (str, bytes)) or not hasattr(forces, "__len__"):
        raise V.InputError(f"forces must be a sequence of per-unit force arrays, got "
                           f"{type(forces).__name__}")
    if isinstance(angles, (str, bytes)) or not hasattr(angles, "__len__"):
        raise V.InputError(f"angles must be a sequence of per-unit angle arrays, got "
                           f"{type(angles).__name__}")
    if len(forces) != len(angles):
        raise V.InputError(f"forces and angles must hold the same units, got {len(forces)} and "
                           f"{len(angles)}")
    fs, ts = [], []
    for k, (fk, tk) in enumerate(zip(forces, angles)):
        fk = V.array(f"forces[{k}]", fk, shape=(None,) * max(np.ndim(fk), 1), nonnegative=True)
        if fk.size % 4:
            raise V.InputError(f"forces[{k}] must hold four forces per grain, got {fk.size} "
                               "values")
        fk = fk.reshape(-1, 4)
        if not fk.shape[0] and not np.size(tk):
            tk = np.zeros((0, 4))
        tk = V.array(f"angles[{k}]", tk, shape=(fk.shape[0], 4))
        fs.append(fk)
        ts.append(tk)
    return fs, ts


#: most knots of the packings' own log-spline P (BIC chooses 3 … KNOTS_MAX)
KNOTS_MAX = 20


def _spline_basis(f, knots):
    """(n, K − 1) natural cubic spline basis in f without the constant: f and the K − 2
    differences of truncated cubes, linear beyond the outer knots."""
    f = np.asarray(f, dtype=float)

    def d(k):
        return (np.maximum(f - knots[k], 0.0) ** 3 - np.maximum(f - knots[-1], 0.0) ** 3) \
            / (knots[-1] - knots[k])

    last = d(knots.size - 2)
    return np.stack([f] + [d(k) - last for k in range(knots.size - 2)], axis=1)


def _family_fit(phi_grid, mean_phi):
    """ML coefficients of log P = c·φ − log Z on the grid, and −log L / n less log h: the
    convex problem min_c log Σ_grid e^{c·φ} − c·⟨φ⟩_data, by a trust-region Newton method."""
    from scipy.optimize import minimize
    from scipy.special import logsumexp

    def value(c):
        e = phi_grid @ c
        lz = logsumexp(e)
        return lz - c @ mean_phi, np.exp(e - lz) @ phi_grid - mean_phi

    def hessian(c):
        e = phi_grid @ c
        w = np.exp(e - e.max())
        w /= w.sum()
        m = w @ phi_grid
        return (phi_grid * w[:, None]).T @ phi_grid - np.outer(m, m)

    c0 = np.zeros(phi_grid.shape[1])
    c0[0] = -1.0                             # e^{-f}: a start with the data's mean scale
    r = minimize(value, c0, jac=True, hess=hessian, method="trust-exact",
                 options=dict(gtol=1e-10, maxiter=500))
    return r.x, float(r.fun)


def packings_p(forces, edges):
    """The packings' own P(f) for Υ: a maximum-likelihood log-spline density,

        log P(f) = s(f) − log Z,

    s a natural cubic spline (linear below the first and beyond the last knot: an exponential
    tail) on K knots at the quantiles 0.02 … 1 − max(0.005, 10/n) of the forces, normalised on
    the bins ``edges`` (width h), with K = 3 … :data:`KNOTS_MAX` chosen by the Bayesian
    information criterion 2 n (−log L / n) + (K − 1) ln n (n forces; Kooperberg and Stone's
    log-spline density estimate).

    A histogram is no good here at the sample sizes of a layer: the recursion's model of log P
    turns its sparse high bins into an exponential tail broader than the data's, and the PITs
    of draws from a known theory crowd the middle (docs/physics.md §11, "The closure's
    first-order test").

    Parameters
    ----------
    forces : array_like, shape (n,)
        Forces in units of ⟨f⟩ (n >= 2).
    edges : array_like, shape (nb + 1,)
        Equal bins from 0 (the recursion's).

    Returns
    -------
    (edges, density, error) : ndarray
        ``edges`` itself, the fitted density at the bin centres (normalised on the bins) and
        zeros: the fit is smooth, every bin is taken as resolved.
    """
    edges = _equal_bins(edges)
    f = V.array("forces", forces, shape=(None,), nonnegative=True)
    if f.size < 2:
        raise V.InputError(f"forces must hold at least 2 forces, got {f.size}")
    h = float(edges[1] - edges[0])
    centres = 0.5 * (edges[1:] + edges[:-1])
    top = 1.0 - max(0.005, 10.0 / f.size)
    best = None
    for k in range(3, KNOTS_MAX + 1):
        knots = np.quantile(f, np.linspace(0.02, top, k))
        if not np.all(np.diff(knots) > 0):
            continue
        grid, data = _spline_basis(centres, knots), _spline_basis(f, knots)
        scale = np.max(np.abs(grid), axis=0)
        c, nll = _family_fit(grid / scale, data.mean(axis=0) / scale)
        bic = 2.0 * f.size * (nll + math.log(h)) + (k - 1) * math.log(f.size)
        if best is None or bic < best[0]:
            best = (bic, (grid / scale) @ c)
    if best is None:
        raise V.InputError("the forces have too few distinct values for a density fit")
    e = best[1] - best[1].max()
    dens = np.exp(e)
    dens /= dens.sum() * h
    return edges, dens, np.zeros_like(dens)


def _p_of(result, p, forces_units):
    """(source label, edges, density, error) of the P in Υ."""
    edges = np.asarray(result.edges, dtype=float)
    if isinstance(p, str):
        V.choice("p", p, P_SOURCES)
        if p == "fixed_point":
            return ("fixed_point", edges, np.asarray(result.p, float),
                    np.asarray(result.p_err, float))
        return ("packings",) + packings_p(forces_units, edges)
    arr = V.array("p", p, shape=(edges.size - 1,), nonnegative=True)
    if not arr.sum() > 0:
        raise V.InputError("p must have a positive sum")
    return "given", edges, arr, np.zeros_like(arr)


def _level(level):
    """The verdict's level, in (0, 1)."""
    level = V.real("level", level, minimum=0.0, maximum=1.0, open_min=True)
    if level >= 1.0:
        raise V.InputError(f"level must be < 1, got {level!r}")
    return level


def _both_tests(u_t, u_s, unit):
    """(test of u_T, test of u_s, min(1, 2 min(p_T, p_s))): the two uniformity tests and their
    Bonferroni p-value."""
    t_test, s_test = pit_uniformity(u_t, unit), pit_uniformity(u_s, unit)
    return t_test, s_test, min(1.0, 2.0 * min(t_test.p_value, s_test.p_value))


def _verdict(t_test, s_test, p_value, level, m, p_source, converged):
    where = {"fixed_point": "the fixed-point P", "packings": "the packings' own P",
             "given": "the given P"}[p_source]
    shares = (f"outer-decile share {t_test.outer:.3f} +- {t_test.outer_err:.3f} (force sum), "
              f"{s_test.outer:.3f} +- {s_test.outer_err:.3f} (split) of uniform")
    note = "" if converged else "; the recursion result had not converged"
    if m < 2 or not math.isfinite(p_value):
        return ClosureVerdict.UNDETERMINED, (f"undetermined: {m} independent unit(s) with "
                                             f"grains, at least 2 needed for errors{note}")
    if p_value < level:
        worst = t_test if t_test.p_value <= s_test.p_value else s_test
        name = "force sum" if worst is t_test else "split"
        how = ("too broad (the PITs crowd the middle)" if worst.outer < 1 else
               "too narrow (the PITs crowd the ends)")
        return ClosureVerdict.REJECTS, (
            f"rejects at the {level:g} level (p = {p_value:.2g}) with {where} in Upsilon: "
            f"{shares}; the {name}'s conditional law looks {how}{note}")
    return ClosureVerdict.CONSISTENT, (
        f"consistent with uniform at the {level:g} level (p = {p_value:.2g}) with {where} in "
        f"Upsilon: {shares}{note}")


def _grain_pits(fs, ts, result, p):
    """(LoadPit, unit of each grain, P source, P edges, P density) of grouped grains: forces in
    units of their pooled mean, Υ from the P that ``p`` names."""
    pooled = np.concatenate(fs)
    scale = float(pooled.mean())
    if not scale > 0:
        raise V.InputError("the forces of the Z = 4 grains are all zero")
    source, p_edges, dens, err = _p_of(result, p, pooled.ravel() / scale)
    unit = np.concatenate([np.full(f.shape[0], k, dtype=np.int64) for k, f in enumerate(fs)])
    pit = load_pit(pooled / scale, np.concatenate(ts), p_edges, dens, p_err=err,
                   beta=result.beta)
    return pit, unit, source, p_edges, dens


def closure_test_groups(forces, angles, result, *, p="fixed_point", level=LEVEL) -> ClosureTest:
    """The closure's first-order test on grains grouped in independent units.

    Parameters
    ----------
    forces : sequence of array_like
        Per unit, the forces of its Z = 4 grains, four per grain: shape (4 n_k,) or (n_k, 4),
        >= 0, any common unit (the pooled forces are divided by their mean, as in
        :func:`entropy.compare_forces`).  The first output of :func:`entropy.compare.z4_groups`.
    angles : sequence of array_like
        Per unit, the (n_k, 4) contact angles (radians, each row ccw) of the same grains; the
        second output of :func:`entropy.compare.z4_groups`.
    result : entropy.RecursionResult
        The theory: its bins, its β and (with ``p="fixed_point"``) its P.
    p : "fixed_point" | "packings" | array_like, shape (nb,)
        The P in Υ: the result's fixed point (with its Monte Carlo errors), the pooled forces'
        own P (units of ⟨f⟩; the log-spline fit of :func:`packings_p` on the result's
        bins), or a density on the result's bins (every bin with
        p > 0 taken as resolved).  Each is turned into Υ by the recursion's model of log P.
    level : float
        Level of the verdict, in (0, 1) (default 0.01).

    Returns
    -------
    ClosureTest

    Raises
    ------
    InputError
        A result that is not a RecursionResult, mismatched or bad arrays, no grain with a PIT.
    """
    if not isinstance(result, RecursionResult):
        raise V.InputError(f"result must be an entropy.RecursionResult, got "
                           f"{type(result).__name__}")
    level = _level(level)
    fs, ts = _groups(forces, angles)
    n_all = int(sum(f.shape[0] for f in fs))
    if n_all == 0:
        raise V.InputError("the packings have no Z = 4 grains to test")
    pit, unit, source, p_edges, dens = _grain_pits(fs, ts, result, p)
    ok = pit.ok
    if not ok.any():
        raise V.InputError(f"no Z = 4 grain has a PIT ({n_all} grains: "
                           f"{_dropped(pit.status)})")
    used = unit[ok]
    _, unit_ok = np.unique(used, return_inverse=True)
    unit_ok = np.asarray(unit_ok, dtype=np.int64).reshape(-1)
    m = int(unit_ok.max()) + 1
    t_test, s_test, p_value = _both_tests(pit.u_t[ok], pit.u_s[ok], unit_ok)
    verdict, message = _verdict(t_test, s_test, p_value, level, m, source,
                                bool(result.converged))
    return ClosureTest(
        u_t=frozen(pit.u_t[ok]), u_s=frozen(pit.u_s[ok]), t=frozen(pit.t[ok]),
        s=frozen(pit.s[ok]), unit=frozen(unit_ok), force_sum=t_test, split=s_test,
        p_value=float(p_value), level=level, verdict=verdict, message=message,
        p_source=source, edges=frozen(p_edges), p=frozen(dens),
        beta=tuple(float(b) for b in result.beta), converged=bool(result.converged),
        n_grains=int(ok.sum()), n_packings=m, n_dropped=int(n_all - ok.sum()),
        dropped=_dropped_counts(pit.status), n_unsettled=pit.n_unsettled)


def _dropped_counts(status):
    codes, counts = np.unique(status[status != KC.PIT_OK], return_counts=True)
    return {PIT_STATUS[int(c)]: int(k) for c, k in zip(codes, counts)}


def _dropped(status):
    return "; ".join(f"{k} {v}" for v, k in _dropped_counts(status).items()) or "none"



def closure_test(packings, result, *, p="fixed_point", bulk=4.0, strips=None,
                 level=LEVEL) -> ClosureTest:
    """The closure's first-order test: the PIT of every Z = 4 grain's loads given its angles
    under the theory's ρ(w | θ), and its uniformity over the packings (module notes;
    docs/physics.md §11).

    Parameters
    ----------
    packings : iterable of Packing (or files / folders), ContactNetwork or ForceSolution
        The ensemble, read as :func:`entropy.compare_pf` reads it (forces solved from
        geometry, each Z = 4 grain once, units of the pooled mean force).
    result : entropy.RecursionResult
        The theory (its bins, β, and its P with ``p="fixed_point"``); usually the matched
        solution on the packings' own Z = 4 fabric.
    p : "fixed_point" | "packings" | array_like
        The P in Υ (see :func:`closure_test_groups`): "fixed_point" tests the whole theory,
        "packings" (the pooled Z = 4 forces' own P) its conditional form alone.
    bulk : float
        With walls, only grains more than ``bulk`` small diameters from every wall (paper: 4).
    strips : int or None
        The independent units: each packing cut into this many strips along x
        (:func:`entropy.compare.z4_groups`; default 1 for >= 4 packings, else 8 units).
    level : float
        Level of the verdict (default 0.01).

    Returns
    -------
    ClosureTest

    Raises
    ------
    InputError
        Bad input (one line), or packings without Z = 4 grains.
    """
    if not isinstance(result, RecursionResult):
        raise V.InputError(f"result must be an entropy.RecursionResult, got "
                           f"{type(result).__name__}")
    _level(level)
    if not isinstance(p, str):
        V.array("p", p, shape=(np.asarray(result.edges).size - 1,), nonnegative=True)
    else:
        V.choice("p", p, P_SOURCES)
    fs, angs, _ = z4_groups(packings, bulk=bulk, strips=strips)
    return closure_test_groups(fs, angs, result, p=p, level=level)


# ------------------------------------------------------------------------------------------------
# layer by layer
# ------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class LayerClosure:
    """The closure's first-order test layer by layer (:func:`closure_test_layers`).

    Each layer's grains are transformed under that layer's own solution; under the theory every
    layer's PITs are uniform, so they pool into one test with the ensemble's units.

    Attributes
    ----------
    n_grains : ndarray of int64, shape (m,)
        Grains with a PIT in each layer (0 where none).
    outer_t, outer_t_err, outer_s, outer_s_err : ndarray, shape (m,)
        Per layer: the outer-decile share of u_T and of u_s over its uniform value, with its
        jackknife error over the layer's units (nan with fewer than 2 units).
    p_layer : ndarray, shape (m,)
        Per layer: min(1, 2 min(p_T, p_s)) of its two decile tests (nan where undetermined).
    p_familywise : float
        1 − (1 − min_j p_j)^m', the Šidák-corrected smallest per-layer p-value over the m'
        determined layers: whether any one layer departs.
    force_sum, split : PitUniformity
        The uniformity tests of all layers' PITs pooled, units as given.
    p_value : float
        min(1, 2 min(p_T, p_s)) of the pooled decile tests (Bonferroni).
    level : float
    verdict : ClosureVerdict
        Of the pooled test.
    message : str
        One line, as :attr:`ClosureTest.message`.
    p_source : str
        The P in Υ ("fixed_point", "packings": each layer's own Z = 4 forces' fitted P).
    n_units : int
        Independent units with at least one grain.
    n_dropped : int
        Grains without a PIT, all layers.
    """

    n_grains: np.ndarray
    outer_t: np.ndarray
    outer_t_err: np.ndarray
    outer_s: np.ndarray
    outer_s_err: np.ndarray
    p_layer: np.ndarray
    p_familywise: float
    force_sum: PitUniformity
    split: PitUniformity
    p_value: float
    level: float
    verdict: ClosureVerdict
    message: str
    p_source: str
    n_units: int
    n_dropped: int

    def summary(self) -> dict:
        """Plain dict for JSON output."""
        return dict(verdict=self.verdict.value, message=self.message, p_value=self.p_value,
                    p_familywise=self.p_familywise, level=self.level, p_source=self.p_source,
                    n_units=self.n_units, n_dropped=self.n_dropped,
                    force_sum=self.force_sum.summary(), split=self.split.summary(),
                    n_grains=self.n_grains.tolist(), outer_t=self.outer_t.tolist(),
                    outer_t_err=self.outer_t_err.tolist(), outer_s=self.outer_s.tolist(),
                    outer_s_err=self.outer_s_err.tolist(), p_layer=self.p_layer.tolist())


def _layer_arrays(j, layer):
    """(forces (n, 4), angles (n, 4), units (n,)) of one layer, checked."""
    if not (isinstance(layer, tuple) and len(layer) == 3):
        raise V.InputError(f"layers[{j}] must be a (forces, angles, units) tuple, got "
                           f"{type(layer).__name__}")
    f = V.array(f"layers[{j}] forces", layer[0], shape=(None, 4), nonnegative=True)
    t = V.array(f"layers[{j}] angles", layer[1], shape=(f.shape[0], 4))
    u = np.asarray(layer[2]).reshape(-1)
    if u.shape != (f.shape[0],):
        raise V.InputError(f"layers[{j}] units must hold one label per grain ({f.shape[0]}), "
                           f"got shape {u.shape}")
    return f, t, u


def closure_test_layers(layers, results, *, p="fixed_point", level=LEVEL) -> LayerClosure:
    """The closure's first-order test in every layer under that layer's own solution.

    Parameters
    ----------
    layers : sequence of (forces, angles, units)
        Per layer: the (n_j, 4) forces (>= 0, any unit: each layer's are divided by their
        mean), the (n_j, 4) contact angles (radians, rows ccw) and the (n_j,) independent unit
        of each grain (labels shared by all layers: the same packing group is the same unit).
    results : sequence of entropy.RecursionResult
        One per layer: the theory of that layer (e.g. solved on its own fabric).
    p : "fixed_point" | "packings"
        The P in Υ: each result's fixed point, or each layer's own forces' P
        (:func:`packings_p`).
    level : float
        Level of the verdict (default 0.01).

    Returns
    -------
    LayerClosure

    Raises
    ------
    InputError
        Mismatched lengths, bad arrays, a result that is not a RecursionResult, no grain with a
        PIT in any layer.
    """
    layers, results = list(layers), list(results)
    if not layers or len(layers) != len(results):
        raise V.InputError(f"layers and results must be non-empty and of one length, got "
                           f"{len(layers)} and {len(results)}")
    if not isinstance(p, str):
        raise V.InputError(f"p must be one of {P_SOURCES} (each layer's own P), got "
                           f"{type(p).__name__}")
    V.choice("p", p, P_SOURCES)
    level = _level(level)
    checked = [_layer_arrays(j, la) for j, la in enumerate(layers)]
    labels = np.unique(np.concatenate([u for _, _, u in checked]))
    per = {k: [] for k in ("n", "ot", "ote", "os", "ose", "p")}
    u_t, u_s, unit, dropped, converged, source = [], [], [], 0, True, p
    for j, ((f, t, u), res) in enumerate(zip(checked, results)):
        if not isinstance(res, RecursionResult):
            raise V.InputError(f"results[{j}] must be an entropy.RecursionResult, got "
                               f"{type(res).__name__}")
        fs, ts = [f[u == g] for g in labels], [t[u == g] for g in labels]
        row = [0, math.nan, math.nan, math.nan, math.nan, math.nan]
        if sum(f.shape[0] for f in fs):
            pit, uk, source, _, _ = _grain_pits(fs, ts, res, p)
            ok = pit.ok
            dropped += int((~ok).sum())
            converged &= bool(res.converged)
            if ok.any():
                tt, ts_, pj = _both_tests(pit.u_t[ok], pit.u_s[ok], uk[ok])
                row = [int(ok.sum()), tt.outer, tt.outer_err, ts_.outer, ts_.outer_err, pj]
                u_t.append(pit.u_t[ok])
                u_s.append(pit.u_s[ok])
                unit.append(uk[ok])
        for key, val in zip(per, row):
            per[key].append(val)
    if not u_t:
        raise V.InputError("no layer has a Z = 4 grain with a PIT")
    unit = np.concatenate(unit)
    t_test, s_test, p_value = _both_tests(np.concatenate(u_t), np.concatenate(u_s), unit)
    m_units = int(np.unique(unit).size)
    verdict, message = _verdict(t_test, s_test, p_value, level, m_units, source, converged)
    p_layer = np.asarray(per["p"], dtype=float)
    det = p_layer[np.isfinite(p_layer)]
    p_fw = sidak(det.min(), det.size) if det.size else math.nan
    return LayerClosure(
        n_grains=frozen(np.asarray(per["n"], np.int64)), outer_t=frozen(np.asarray(per["ot"])),
        outer_t_err=frozen(np.asarray(per["ote"])), outer_s=frozen(np.asarray(per["os"])),
        outer_s_err=frozen(np.asarray(per["ose"])), p_layer=frozen(p_layer),
        p_familywise=p_fw, force_sum=t_test, split=s_test, p_value=float(p_value),
        level=level, verdict=verdict, message=message, p_source=source, n_units=m_units,
        n_dropped=dropped)
