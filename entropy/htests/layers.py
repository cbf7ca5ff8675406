"""Layer by layer: H_j of the packings against H of the theory solved for that layer's own fabric
(docs/physics.md §10).

The theorem's content is not that H_j is the same in every layer, but that every layer sits at
the minimum of H for its own fabric: ρ_j(g) = G_j Ψ Υ_j e^{−β·w} (paper Eq. conneqn), with G_j
the fabric partition factor that gives the layer's angle sets (paper Sec. V).  So for each layer
j (or slab of adjacent layers):

1. the angle sets of the layer's Z = 4 grains, pooled over the ensemble, are the fabric of a
   recursion solved with ``fabric_weight="matched"`` (:func:`entropy.solve_recursion`; docs/
   physics.md §9): its solution has exactly the layer's fabric;
2. H_theory,j is the H of that solution estimated by the same k-NN estimator on samples of the
   layer's own size n_j (:func:`entropy.theory_h.theory_entropy`), so the estimator's bias, which
   depends on n, cancels in the difference;
3. H_j of the layer's grains is estimated with the same estimator, Υ from the same Z = 4
   population (the grains' own contact forces split by hemisphere), with a delete-one-group
   jackknife error over packings;
4. D_j = H_j − H_theory,j with σ_j² = σ(H_j)² + σ(H_theory,j)², z_j = D_j/σ_j, and the
   verdict, both tests on the tail of z_j with σ_j itself estimated on few replicate groups:
   a χ² of the normal scores of the z_j on m degrees of freedom (m layers;
   :func:`entropy.htests.familywise.chi2_test`; Σ z_j² against χ²_m raised false alarms from 1 % to
   22 % with six groups and 53 layers) and the largest |z_j| with its Šidák-corrected p-value
   1 − (1 − p₁)^m (:func:`entropy.htests.familywise.max_z_test`; the normal's tail: 20 %).  Both at
   ``alpha`` or above: consistent with the theorem.

Alongside, ``offset`` (the weighted mean of D_j): a layer-independent offset is what an
estimator difference between the two sides, or a stress the isotropic-β solution does not carry,
would leave.  Whether D_j follows the profile of H_j is read from the per-layer z_j; no slope
test of D_j is made, since it would have to take the σ_j as known, which raises false alarms
(:mod:`entropy.htests.constancy`).

Calibration.  The two sides of D_j are not independent: the theory is solved on the layer's own
angle sets, so the part of H_j's sampling fluctuation that comes from the fabric is shared, and
σ_j above overstates the spread of D_j (measured: Σ z² = 27 on 53 walled layers, 22 on 53
periodic ones, 18 on 67 layers of a composition gradient) -- the plain test is conservative.
``calibrate=True`` measures the spread instead: the layer's even and odd replicate groups
(disjoint sets of packings) each get their own solution and difference D_A, D_B at their own
size, and var(D_j) is estimated as (D_A − D_B)²/4 (sampling variances scale as 1/n).  The ratio
c of that to σ_j², averaged over the m layers, scales every σ_j; both tests then take z_j/√c
with each variance's dof a replaced by 1/(1/a + 1/m) (c is itself estimated from m one-dof
terms).
Measured (N = 4096, lines along x): c = 0.50 ± 0.10 on 20 walled packings, 0.44 ± 0.09 on 6
periodic ones, 0.27 ± 0.05 on 16 walled packings with a composition gradient.

What it can and cannot show.  Both sides carry the layer's own fabric, so the entropy of the
angle sets themselves cancels in D_j: what is tested is the loads given the angles -- that
ρ_j(w | θ) ∝ Ψ Υ_j e^{−β·w}, with Υ_j = Π √P_j(f_i) and P_j the force distribution of that same
ρ_j -- which is what the theorem adds to the fabric.  A failure says some layer's ρ_j is not the
equilibrium form for its fabric (or that the recursion, the paper's mean-field closure
Υ = Π √P, misses correlations the packings have); a pass at the packings' error bars says the
theorem holds to that precision, layer by layer, whatever H_j itself does along x -- but only to
second order: with the fabric shared and Υ built from each density's own marginal,
H[ρ] − H[ρ*] = KL(ρ‖ρ*) − 2 KL(P_ρ‖P*) (docs/physics.md §10), quadratic in the deviation of ρ_j
from the theory and of either sign, so D_j ≈ 0 does not confirm the closure where a first-order
test (the P(f) comparison, :mod:`entropy.closure`) rejects it.  ``closure=True`` runs that
first-order test here, in each layer: the PIT of each grain's loads given its angles under the
layer's solution, with the fixed-point P in Υ (the whole theory) and with the layer's own P
(the conditional form alone), pooled over layers with the replicate groups as units
(:func:`entropy.closure.closure_test_layers`).  Layers one
largest diameter apart share no grains, so with one recursion per layer (``slab=1``) the D_j are
independent; with slabs the layers of a slab share a solution, whose Monte Carlo noise is small
against σ(H_j) but then correlated.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from packing import iter_items
from packing.validation import InputError, array, integer, real
from entropy._validate import pair
from entropy.closure import P_SOURCES, closure_test_layers
from entropy.htests.familywise import chi2_test, max_z_test

ALPHA = 0.01


@dataclasses.dataclass(frozen=True)
class LayerSample:
    """The Z = 4 grains of one layer, pooled over an ensemble.

    Attributes
    ----------
    x : float
        Line position (length units of the first packing; NaN for built samples).
    forces, theta : ndarray, shape (n, 4)
        Contact forces (units of each packing's mean backbone force) and directions (radians).
    groups : ndarray of int64, shape (n,)
        Replicate group of each grain (the packing index modulo the number of groups).
    """

    x: float
    forces: np.ndarray
    theta: np.ndarray
    groups: np.ndarray

    @property
    def n(self) -> int:
        return int(self.forces.shape[0])


def _pairs(items):
    """(network, forces) of every item: packings get their forces solved once."""
    from forces import network_and_forces

    return [network_and_forces(item) for item in items]


def pool_layers(items, *, axis="x", n_layers=None, bulk=None, gap_min=None, n_groups=10,
                spacing=None):
    """Pool the Z = 4 grains of each line over an ensemble, as :func:`stats.layer_entropy` does.

    The selection is that of :func:`stats.layer_entropy`: lines at the fractional positions
    (j + ½)/n_layers of every packing, backbone Z = 4 grains cut by the line (more than ``bulk``
    small diameters from every wall), forces in units of the packing's mean backbone force,
    grains with a force <= 0, a gap <= ``gap_min`` or no spanning cone dropped.

    Parameters
    ----------
    items : path or iterable
        Packing files or folders, packings, networks, ForceSolutions or (network, forces) pairs
        (:func:`packing.iter_items`).
    axis : {"x", "y"}
    n_layers : int, optional
        Default one line per ``spacing`` (no grain in two lines).
    bulk : float, optional
        Bulk distance (small diameters); None keeps every grain.
    gap_min : float, optional
        Default :func:`stats.h.default_gap_min` of the first packing's radii.
    n_groups : int
        Replicate groups (packings round-robin).
    spacing : float, optional
        Default the largest disk diameter of the first packing.

    Returns
    -------
    samples : list of LayerSample
        One per line, in order of position (lines with no grains have n = 0).
    info : dict
        ``axis``, ``length`` (first packing), ``fraction`` (n_layers,), ``n_packings``,
        ``n_groups``, ``gap_min``, ``spacing``, ``periodic``.
    """
    import stats
    from stats import grains as SG
    from stats.h.pooled import layer_rows

    if axis not in ("x", "y"):
        raise InputError(f"axis must be 'x' or 'y', got {axis!r}")
    ax = 0 if axis == "x" else 1
    if n_layers is not None:
        n_layers = integer("n_layers", n_layers, minimum=1)
    n_groups = integer("n_groups", n_groups, minimum=1)
    if spacing is not None:
        spacing = real("spacing", spacing, positive=True)
    if gap_min is not None:
        gap_min = real("gap_min", gap_min, nonnegative=True)
    if bulk is not None:
        bulk = real("bulk", bulk, nonnegative=True)
    pairs = _pairs(iter_items(items))
    net0 = pairs[0][0]
    L0 = float(net0.box[ax])
    spacing = float(2.0 * np.max(net0.radii)) if spacing is None else spacing
    if n_layers is None:
        n_layers = max(3, int(L0 // spacing))
    if gap_min is None:
        gap_min = stats.h.default_gap_min(net0.radii)
    G_used = max(1, min(n_groups, len(pairs)))
    frac = (np.arange(n_layers) + 0.5) / n_layers
    pf = [[] for _ in range(n_layers)]
    pt = [[] for _ in range(n_layers)]
    pg = [[] for _ in range(n_layers)]
    for gi, (net, fr) in enumerate(pairs):
        f = np.asarray(fr.forces if hasattr(fr, "forces") else fr, dtype=float)
        fb = f[net.backbone_contacts]
        scale = float(fb.mean()) if fb.size else 0.0
        if not scale > 0:
            raise InputError(f"item {gi}: the mean backbone force is {scale!r}; cannot "
                             f"normalise")
        f = f / scale
        L = float(net.box[ax])
        ly = stats.layer_loads(net, f, axis=axis, positions=frac * L, bulk=bulk)
        ng = stats.network_grains(net, f, bulk=bulk)
        if not ng.n:
            continue
        ok = ~np.any(ng.states.gaps <= gap_min, axis=1)
        ok &= SG.cone_basis(ng.states.theta).status == 0
        hr, bounds = layer_rows(net.n, ng.grains[ok], np.flatnonzero(ok), ly, n_layers)
        for j in range(n_layers):
            rr = hr[bounds[j]:bounds[j + 1]]
            if rr.size:
                pf[j].append(ng.states.forces[rr])
                pt[j].append(ng.states.theta[rr])
                pg[j].append(np.full(rr.size, gi % G_used, np.int64))
    samples = []
    for j in range(n_layers):
        if pf[j]:
            f4, t4, g4 = np.concatenate(pf[j]), np.concatenate(pt[j]), np.concatenate(pg[j])
        else:
            f4, t4, g4 = np.zeros((0, 4)), np.zeros((0, 4)), np.zeros(0, np.int64)
        samples.append(LayerSample(float(frac[j] * L0), f4, t4, g4))
    info = dict(axis=axis, length=L0, fraction=frac, n_packings=len(pairs), n_groups=G_used,
                gap_min=float(gap_min), spacing=spacing, periodic=bool(net0.periodic))
    return samples, info


# ------------------------------------------------------------------------------------------------
# the comparison
# ------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class LayerTheory:
    """H_j against H_theory,j layer by layer, with the verdict (module docstring).

    Attributes
    ----------
    x : ndarray, shape (m,)
        Positions of the compared layers (length units; NaN for built samples).
    index : ndarray of int64, shape (m,)
        Their indices in the samples given.
    n : ndarray of int64, shape (m,)
        Z = 4 grains of each layer (the sample size of both estimates).
    h, h_err : ndarray, shape (m,)
        H_j of the layer (nats) and its jackknife error over packing groups.
    h_theory, h_theory_err : ndarray, shape (m,)
        H of the layer's own-fabric solution at sample size n_j, and its error (mean of
        ``replicates`` draws).
    diff, diff_err, z : ndarray, shape (m,)
        D_j = H_j − H_theory,j, its error and D_j / σ_j.
    slab : ndarray of int64, shape (m,)
        The slab (recursion solution) each layer used.
    chi2, dof, pvalue : float, int, float
        Σ u_j² of the normal scores u_j = Φ⁻¹(1 − p_j/2), p_j the tail of |z_j| with its error
        estimated on few groups (:func:`entropy.htests.familywise.chi2_test`), m, and
        P(χ²_m ≥ chi2).
    sum_z2 : float
        Σ z_j², for the record: not χ²_m when the σ_j are estimated (E z² = 5/3 for a jackknife
        over 6 groups).
    max_abs_z, max_z_pvalue : float
        The largest |z| and the Šidák-corrected p-value of the smallest per-layer p-value, each
        from the tail of z_j with its error estimated on few groups
        (:func:`entropy.htests.familywise.max_z_test`).
    consistent : bool
        Both p-values >= ``alpha``.
    offset, offset_err : float
        Weighted mean of D_j and its error.
    excluded : tuple of (int, str)
        Layers left out and why.
    recursion_converged : ndarray of bool, shape (n_slabs,)
    alpha : float
    settings : dict
        Recursion samples, replicates, slab width, estimator settings.
    jackknife_share : float
        Share of Σ σ_j² from the packings' jackknife (the rest from the theory's replicates), with
        which the tails of z_j are taken (:func:`entropy.htests.familywise.max_z_test`).
    n_groups : ndarray of int64, shape (m,)
        Replicate groups of each layer's jackknife (G_j).
    n_theory : ndarray of int64, shape (m,)
        Sample size of the theory estimates: n, or the few fewer rows the solution can draw
        (see :func:`_theory`).
    calibration, calibration_err : float
        With ``calibrate``: the split-half variance of D_j over the stated σ_j² (about 1 when the
        two sides are independent; below 1 when they share the layer's angle sets), and its
        error; ``diff_err`` and the tests are then scaled by it.  NaN otherwise.
    closure : dict or None
        With ``closure``: {"fixed_point": LayerClosure, "packings": LayerClosure}, the closure's
        first-order test per compared layer (in the order of ``index``) under its slab's
        solution, with the fixed-point P and with the layer's own P in Υ.
    """

    x: np.ndarray
    index: np.ndarray
    n: np.ndarray
    h: np.ndarray
    h_err: np.ndarray
    h_theory: np.ndarray
    h_theory_err: np.ndarray
    diff: np.ndarray
    diff_err: np.ndarray
    z: np.ndarray
    slab: np.ndarray
    chi2: float
    dof: int
    pvalue: float
    max_abs_z: float
    max_z_pvalue: float
    consistent: bool
    offset: float
    offset_err: float
    excluded: tuple
    recursion_converged: np.ndarray
    alpha: float
    settings: dict
    calibration: float = math.nan
    calibration_err: float = math.nan
    n_theory: np.ndarray = None
    jackknife_share: float = math.nan
    n_groups: np.ndarray = None
    sum_z2: float = math.nan
    closure: dict = None

    def summary(self) -> dict:
        return dict(
            x=self.x.tolist(), n=self.n.tolist(), H=self.h.tolist(), H_err=self.h_err.tolist(),
            H_theory=self.h_theory.tolist(), H_theory_err=self.h_theory_err.tolist(),
            diff=self.diff.tolist(), diff_err=self.diff_err.tolist(), z=self.z.tolist(),
            slab=self.slab.tolist(), chi2=self.chi2, dof=self.dof, pvalue=self.pvalue,
            sum_z2=self.sum_z2, max_abs_z=self.max_abs_z, max_z_pvalue=self.max_z_pvalue,
            consistent=self.consistent, alpha=self.alpha, offset=self.offset,
            offset_err=self.offset_err,
            excluded=[dict(layer=int(i), reason=r) for i, r in self.excluded],
            recursion_converged=self.recursion_converged.tolist(), settings=dict(self.settings),
            calibration=self.calibration, calibration_err=self.calibration_err,
            n_theory=None if self.n_theory is None else self.n_theory.tolist(),
            jackknife_share=self.jackknife_share,
            n_groups=None if self.n_groups is None else self.n_groups.tolist(),
            closure=None if self.closure is None else
            {k: v.summary() for k, v in self.closure.items()})


def measured_h(sample, *, axis="x", coords="cone", gap_min=0.0, seed=0):
    """(H, jackknife error) of a layer's Z = 4 grains by :func:`stats.sample_h`.

    Υ± comes from the grains' own contact forces split by the sign of n_axis (the Z = 4
    population: the only one a draw from the theory has), so both sides of D_j are one
    functional of one population, estimated by one function.  The error is the delete-one-group
    jackknife over the sample's groups (at least 2).
    """
    import stats
    from stats.resampling import jackknife_se

    g = np.asarray(sample.groups, dtype=np.int64)
    labels, gi = np.unique(g, return_inverse=True)
    s = stats.sample_h(sample.forces, sample.theta, groups=gi.astype(np.int64),
                       n_groups=int(labels.size), axis=axis, coords=coords, gap_min=gap_min,
                       seed=seed)
    return float(s.H), jackknife_se(s.H_replicates)


#: most extra recursion steps pooled for the theory draws of one slab
MAX_STEPS = 12


def _drawable_rows(pool) -> int:
    """Distinct fabric rows (angle sets, sorted, rounded as :mod:`entropy.theory_h` identifies
    them) that hold positive weight somewhere in the pool."""
    from entropy.theory_h import row_keys

    keys = []
    for st in pool:
        w = np.asarray(st.weights)
        ang = np.asarray(st.g)[:, 2:6]
        if not w.size:
            continue
        start = np.r_[True, np.any(ang[1:] != ang[:-1], axis=1)]
        first = np.flatnonzero(start)
        W = np.add.reduceat(w, first)
        sets = ang[first[W > 0]]
        keys.append(row_keys(sets))
    if not keys:
        return 0
    return int(np.unique(np.concatenate(keys), axis=0).shape[0])


def _theory(res, fabric, n, *, samples, replicates, seed, step_seed, estimator, pool):
    """H_theory at sample size n through :func:`entropy.theory_h.theory_entropy`.

    The draws come from ``pool``: :func:`entropy.recursion_step` results at the solution's P
    (one weight scale), each keeping all its samples.  Each angle set gives at most one draw and
    a replicate holds each fabric row at most once, so a layer of n grains drawing on its own n
    rows needs about n ln n draws per replicate; steps are added until the draws suffice.  A row
    the solution gives no weight (measured: about one in a few thousand, e.g. a set whose cone
    the recursion finds degenerate) can never be drawn: the theory's samples then hold the
    drawable rows, a few fewer than n, and ``TheoryEntropy.n`` says how many (the estimator's
    bias changes by a negligible amount between n and n − 1 at n ~ 100–1000).
    """
    import inspect

    from entropy.theory_h import theory_entropy
    from entropy.recursion.solver import recursion_step

    params = inspect.signature(theory_entropy).parameters
    kw = {k: v for k, v in estimator.items() if k in params}
    n = int(n)
    while True:
        if pool:
            try:
                return theory_entropy(list(pool), n, replicates=replicates, seed=seed, **kw)
            except InputError as exc:
                if "independent draws" not in str(exc):
                    raise
                if len(pool) >= 2:
                    # enough draws but not enough distinct rows: some rows never drawn
                    rows = _drawable_rows(pool)
                    if rows < n:
                        n = rows
                        continue
                if len(pool) >= MAX_STEPS:
                    raise
        pool.append(recursion_step(res.p, fabric=fabric, fabric_weight="matched",
                                   samples=samples, keep=samples, seed=step_seed,
                                   iteration=10_000 + len(pool), beta=res.beta))


def _split_halves(members, index, si, *, recursion_samples, max_iter, replicates, seed,
                  estimator, beta):
    """(D_A, D_B) of each layer of a slab: the even and the odd replicate groups, each with the
    theory solved on its own half of the slab's fabric at its own sample size."""
    from entropy.recursion.solver import solve_recursion

    out = [[math.nan, math.nan] for _ in members]
    for half in (0, 1):
        parts = [s.groups % 2 == half for s in members]
        if any(int(p.sum()) < 30 for p in parts):
            raise InputError("calibrate needs at least 30 grains in each half (even and odd "
                             "replicate groups) of every layer")
        fabric = np.concatenate([s.theta[p] for s, p in zip(members, parts)])
        res = solve_recursion(fabric=fabric, fabric_weight="matched",
                              samples=recursion_samples, max_iter=max_iter,
                              seed=seed + 7919 * (half + 1) + si, keep=0, beta=beta)
        pool = []
        for q, (s, p) in enumerate(zip(members, parts)):
            import stats

            hm = stats.sample_h(s.forces[p], s.theta[p], seed=seed + index[q], **estimator).H
            te = _theory(res, fabric, int(p.sum()), samples=recursion_samples,
                         replicates=replicates, seed=seed + index[q],
                         step_seed=seed + 7919 * (half + 1) + si, estimator=estimator,
                         pool=pool)
            out[q][half] = hm - te.h
    return out


def layer_theory(samples, *, axis="x", gap_min=0.0, coords="cone", slab=1,
                 recursion_samples=1_000_000, max_iter=30, replicates=20, min_grains=30,
                 alpha=ALPHA, seed=0, positions=None, calibrate=False,
                 closure=True, beta=(0.0, 0.0)) -> LayerTheory:
    """Compare every layer's H with its own-fabric theory (module docstring).

    Parameters
    ----------
    samples : sequence of LayerSample
        The layers (e.g. from :func:`pool_layers`), in order along the axis.
    axis : {"x", "y"}
        Translation axis (hemispheres of Υ).
    gap_min, coords : float, str
        Estimator settings (the same on both sides).
    slab : int
        Adjacent layers sharing one recursion solution (their fabrics pooled); 1: one solution
        per layer.
    recursion_samples, max_iter : int
        Per solution (:func:`entropy.solve_recursion`, ``fabric_weight="matched"``).
    replicates : int
        Draws of n_j samples for H_theory,j.
    min_grains : int
        Layers with fewer Z = 4 grains are excluded.
    alpha : float
        Level of the χ² and largest-|z| tests.
    seed : int
        Seeds of the recursions and their extra steps (seed + slab), and of the theory draws
        and the measured side's relabelling (seed + layer index).
    positions : array_like, optional
        Layer positions reported as ``x`` (default the samples' ``x``).
    calibrate : bool
        Also measure the spread of D_j by split halves (module docstring, "Calibration"): two
        more solutions per slab, on the fabrics of the even and the odd replicate groups; the
        verdict then uses the calibrated errors.
    closure : bool
        Also run the closure's first-order test in every layer under its slab's solution
        (:func:`entropy.closure.closure_test_layers`), with the fixed-point P and with the
        layer's own P in Υ (module docstring, "What it can and cannot show").
    beta : (float, float)
        (β_x, β_y) of every layer's solution, units of 1/⟨f⟩ (default 0: the theory of an
        isotropic stress; under an anisotropic one, e.g. the β that
        :func:`entropy.fit_beta` fits to the packings' load ratio).

    Returns
    -------
    LayerTheory
    """
    samples = _samples_arg(samples)
    alpha = real("alpha", alpha)
    if not 0 < alpha < 1:
        raise InputError(f"alpha must be in (0, 1), got {alpha!r}")
    slab = integer("slab", slab, minimum=1)
    min_grains = integer("min_grains", min_grains, minimum=8)
    beta = pair("beta", beta)
    xs = np.array([s.x for s in samples], dtype=float) if positions is None else \
        array("positions", positions, shape=(len(samples),))
    use, excluded = _usable_layers(samples, min_grains)
    estimator = dict(axis=axis, coords=coords, gap_min=gap_min)
    rows, converged, theories = _slab_rows(
        samples, use, slab=slab, recursion_samples=recursion_samples, max_iter=max_iter,
        replicates=replicates, seed=seed, estimator=estimator, calibrate=calibrate, beta=beta)
    j = np.asarray(rows["j"], np.int64)
    h, he = np.asarray(rows["h"]), np.asarray(rows["he"])
    ht, hte = np.asarray(rows["ht"]), np.asarray(rows["hte"])
    d = h - ht
    de = np.sqrt(he ** 2 + hte ** 2)
    if not np.all(de > 0):
        raise InputError("a layer's difference has no error bar (one replicate group?)")
    m = int(d.size)
    cal, cal_err = _calibration(rows["split"], de) if calibrate else (math.nan, math.nan)
    if calibrate:
        de = de * math.sqrt(cal)
    z = d / de
    # both verdicts on the null model of estimated errors (docs/physics.md Eq. 10.4); with the
    # calibration every dof a becomes 1/(1/a + 1/m) (c is estimated from m one-dof terms)
    on = m if calibrate else None
    chi2, p, sum_z2 = chi2_test(z, he, hte, rows["k"], rows["r"], calibrated_on=on)
    zmax, pmax, share = max_z_test(z, he, hte, rows["k"], rows["r"], calibrated_on=on)
    w = 1.0 / de ** 2
    settings = dict(slab=slab, recursion_samples=int(recursion_samples),
                    max_iter=int(max_iter), replicates=int(replicates),
                    min_grains=int(min_grains), seed=int(seed), calibrate=bool(calibrate),
                    closure=bool(closure), beta=[float(b) for b in beta], **estimator)
    tests = None
    if closure:
        layers = [(samples[i].forces, samples[i].theta, samples[i].groups) for i in j]
        tests = {src: closure_test_layers(layers, theories, p=src, level=alpha)
                 for src in P_SOURCES}
    return LayerTheory(x=xs[j], index=j, n=np.asarray(rows["n"], np.int64), h=h, h_err=he,
                       h_theory=ht, h_theory_err=hte, diff=d, diff_err=de, z=z,
                       slab=np.asarray(rows["slab"], np.int64), chi2=chi2, dof=m, pvalue=p,
                       max_abs_z=zmax, max_z_pvalue=pmax,
                       consistent=bool(p >= alpha and pmax >= alpha),
                       offset=float(np.sum(w * d) / w.sum()),
                       offset_err=math.sqrt(1.0 / w.sum()),
                       excluded=tuple(excluded), recursion_converged=np.array(converged),
                       alpha=float(alpha), settings=settings, calibration=cal,
                       calibration_err=cal_err, n_theory=np.asarray(rows["nt"], np.int64),
                       jackknife_share=share, n_groups=np.asarray(rows["k"], np.int64),
                       sum_z2=sum_z2, closure=tests)


def _samples_arg(samples):
    """The layer samples as a non-empty list of LayerSample, or one line saying what is wrong."""
    if isinstance(samples, (str, bytes)) or not hasattr(samples, "__iter__"):
        raise InputError(f"samples must be a sequence of entropy.LayerSample (from "
                         f"entropy.pool_layers), got {type(samples).__name__}")
    samples = list(samples)
    if not samples:
        raise InputError("layer_theory needs at least one layer sample")
    for j, s in enumerate(samples):
        if not isinstance(s, LayerSample):
            raise InputError(f"samples[{j}] must be an entropy.LayerSample (from "
                             f"entropy.pool_layers), got {type(s).__name__}")
    return samples


def _usable_layers(samples, min_grains):
    """(indices of the layers compared, [(index, reason)] of those left out)."""
    excluded, use = [], []
    for j, s in enumerate(samples):
        if s.n < min_grains:
            excluded.append((j, f"{s.n} Z = 4 grains (< min_grains = {min_grains})"))
        elif np.unique(s.groups).size < 2:
            excluded.append((j, "grains from fewer than 2 replicate groups"))
        else:
            use.append(j)
    if not use:
        raise InputError("no layer has enough Z = 4 grains for the theory comparison")
    return use, excluded


def _slab_rows(samples, use, *, slab, recursion_samples, max_iter, replicates, seed, estimator,
               calibrate, beta):
    """Per compared layer: H_j with its error and H_theory,j of its slab's own-fabric solution
    (rows keyed j, n, nt, h, he, ht, hte, slab, k, r and, with ``calibrate``, split); the
    slabs' convergence flags; and the solution each layer used."""
    from entropy.recursion.solver import solve_recursion

    rows = {k: [] for k in ("j", "n", "nt", "h", "he", "ht", "hte", "slab", "split", "k", "r")}
    converged, theories = [], []
    for si, start in enumerate(range(0, len(use), slab)):
        members = use[start:start + slab]
        fabric = np.concatenate([samples[j].theta for j in members])
        res = solve_recursion(fabric=fabric, fabric_weight="matched",
                              samples=recursion_samples, max_iter=max_iter, seed=seed + si,
                              keep=0, beta=beta)
        converged.append(bool(res.converged))
        theories.extend([res] * len(members))
        pool = []
        for j in members:
            s = samples[j]
            h, he = measured_h(s, seed=seed + j, **estimator)
            te = _theory(res, fabric, s.n, samples=recursion_samples, replicates=replicates,
                         seed=seed + j, step_seed=seed + si, estimator=estimator, pool=pool)
            for key, val in (("j", j), ("n", s.n), ("nt", te.n), ("h", h), ("he", he),
                             ("ht", te.h), ("hte", te.h_err), ("slab", si),
                             ("k", np.unique(s.groups).size), ("r", te.replicates)):
                rows[key].append(val)
        if calibrate:
            rows["split"].extend(_split_halves(
                [samples[j] for j in members], members, si, recursion_samples=recursion_samples,
                max_iter=max_iter, replicates=replicates, seed=seed, estimator=estimator,
                beta=beta))
    return rows, converged, theories


def _calibration(split, de):
    """(c, its error): the split-half variance (D_A − D_B)²/4 of each layer's difference over
    its stated σ_j², averaged over the m layers (module docstring, "Calibration")."""
    dab = np.asarray(split, dtype=float)
    r = (dab[:, 0] - dab[:, 1]) ** 2 / 4.0 / de ** 2
    cal = float(r.mean())
    if not cal > 0:
        raise InputError("the split-half calibration found no spread of D_j")
    return cal, cal * math.sqrt(2.0 / de.size)
