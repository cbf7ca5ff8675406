"""H of the recursion's ρ(g) measured the way a layer is measured (docs/physics.md §8, §11).

The measured H_j of a layer is a k-NN estimate on the n ≈ 100–1000 Z = 4 grains the layer pools,
and a k-NN estimate at that n is biased by a few hundredths of a nat or more (benchmarks/
knn_bias.py).  The closed-form H of the recursion (``RecursionResult.h``, from its partition
function) has no such bias.  So the two are compared here through the *same* estimator:
:func:`theory_entropy` draws samples of the layer's size from the solution's weighted samples and
applies :func:`stats.sample_h` -- the function :func:`stats.layer_entropy` applies to each layer
-- to each; :func:`h_difference` gives H_packing − H_theory, in which the estimator's bias at that
n cancels, with an error bar.

Drawing from the weighted samples without duplicates
---------------------------------------------------
``result.g``, ``.forces``, ``.weights`` hold, for each angle set the recursion drew, the loads
it drew for that set (consecutive rows with the same four angles, at most ``loads_per_set`` of
them) with importance weights w.
Duplicated or near-duplicated points break nearest-neighbour estimators, and the loads of one
set share all four angles, so a sample takes at most one load from any set:

1. a set s (total weight W_s) is accepted with probability W_s / max_s W_s (rejection sampling
   at the level of sets: the accepted sets are independent draws of the solution's fabric);
2. from an accepted set, one load is picked with probability w / W_s.

Step 1 then step 2 give each (set, load) the probability w / max W: independent, exact draws from
ρ(g) as the pool represents it (with ``fabric_weight="matched"`` every W_s = 1 and every set is
used).  What remains is the pool's own Monte Carlo error (the weights are a finite importance
sample; ``pool_ess``, ``set_ess``) and the cap: a set heavier than every set in the pool cannot
be represented -- the usual importance-sampling truncation, of relative size about 1 / set_ess.
Each accepted draw is used once (the replicates are independent).  With a packing's fabric, many
sets reuse one packing grain's angles (rows are resampled); no sample holds two draws of one row
(rows are exchangeable, so each sample is still an independent sample of the fabric), as a layer
never holds one grain twice, and with ``rows="disjoint"`` no row is in two samples (as the layers
of the H check share no grain); ``skipped_rows`` counts the draws discarded for that.

Hemispheres.  The theory's ρ is symmetric under rotating a grain by π (the loads use |cos θ|,
|sin θ|; balance and Ψ are unchanged), so its forward and reverse hemisphere force distributions
are the same P(f), for β_x != β_y as well.  The estimator still estimates P′ and P separately
from the two halves of each sample's own contacts (Υ± from the Z = 4 population, as
``stats.layer_entropy(upsilon_population="z4")``), because that is what the layer estimate does
and what gives it its bias at n.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from entropy import _validate as V
from stats.angles import TWO_PI

#: decimals of the angle key that identifies one packing row across the sets that reuse it
ROW_DECIMALS = 9


def row_keys(angles):
    """(n, 4) keys of angle sets (radians) that identify one packing row whatever its cyclic
    relabelling: the angles wrapped to [0, 2π), sorted, rounded to ROW_DECIMALS."""
    return np.round(np.sort(np.mod(angles, TWO_PI), axis=1), ROW_DECIMALS)


@dataclass(frozen=True)
class TheoryEntropy:
    """H of the recursion's ρ(g) by the per-layer k-NN estimator at sample size n.

    Attributes
    ----------
    h : float
        Mean over ``replicates`` independent size-n estimates (nats).
    h_err : float
        Standard error of that mean, ``h_single_sd / sqrt(replicates)``.
    h_single_sd : float
        Spread (sample standard deviation) of one size-n estimate.
    n : int
        Grains per sample.
    replicates : int
        Independent samples.
    estimates, e_log_rho, e_log_upsilon : ndarray, shape (replicates,)
        H, E[log ρ] and E[log Υ±] of each sample.
    h_closed_form, h_closed_form_err : float
        The solution's own H from its partition function (``result.h``; nan where not known,
        e.g. a packing fabric or matched weighting).
    bias : float
        h − h_closed_form: the estimator's bias at n on this ρ (nan without a closed form), with
        error ``bias_err`` = sqrt(h_err² + h_closed_form_err²).
    bias_err : float
    pool_samples, pool_sets : int
        Weighted samples and angle sets in the pool.
    pool_ess, set_ess : float
        (Σ w)² / Σ w² over samples and over sets.
    acceptance : float
        Fraction of the sets accepted (mean W / max W).
    draws : int
        Independent draws the pool gave; n × replicates of them were used.
    skipped_rows : int
        Draws discarded because their angle-set row was already taken (packing fabrics; see
        ``rows``).
    fabric_weight : str
    beta : tuple
    settings : dict
        The estimator settings (axis, coords, gap_min, k, k1d, seed).
    """

    h: float
    h_err: float
    h_single_sd: float
    n: int
    replicates: int
    estimates: np.ndarray
    e_log_rho: np.ndarray
    e_log_upsilon: np.ndarray
    h_closed_form: float
    h_closed_form_err: float
    bias: float
    bias_err: float
    pool_samples: int
    pool_sets: int
    pool_ess: float
    set_ess: float
    acceptance: float
    draws: int
    skipped_rows: int
    fabric_weight: str
    beta: tuple
    settings: dict

    def summary(self) -> dict:
        out = {k: getattr(self, k) for k in (
            "h", "h_err", "h_single_sd", "n", "replicates", "h_closed_form",
            "h_closed_form_err", "bias", "bias_err", "pool_samples", "pool_sets", "pool_ess",
            "set_ess", "acceptance", "draws", "skipped_rows", "fabric_weight")}
        out["beta"] = list(self.beta)
        out["settings"] = dict(self.settings)
        out["estimates"] = self.estimates.tolist()
        return out


@dataclass(frozen=True)
class _Draws:
    forces: np.ndarray      # (D, 4)
    theta: np.ndarray       # (D, 4)
    row: np.ndarray         # (D,) angle-set identity (rows reused by a packing fabric)
    n_samples: int
    n_sets: int
    ess: float
    set_ess: float
    acceptance: float


def _pool_arrays(result):
    g = np.asarray(getattr(result, "g", None), dtype=float)
    f = np.asarray(getattr(result, "forces", None), dtype=float)
    w = np.asarray(getattr(result, "weights", None), dtype=float)
    if g.ndim != 2 or g.shape[1] != 6 or f.shape != (g.shape[0], 4) or w.shape != (g.shape[0],):
        raise V.InputError("result must be an entropy.RecursionResult or RecursionStep with "
                           "g (m, 6), forces (m, 4) and weights (m,)")
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(f)) and np.all(np.isfinite(w))):
        raise V.InputError("result's weighted samples must be finite")
    if np.any(w < 0):
        raise V.InputError("result's weights must be >= 0")
    k = getattr(result, "loads_per_set", None)
    return g, f, w, (None if k is None else V.integer("loads_per_set", k, minimum=1))


def _set_starts(ang, loads_per_set):
    """Boolean (m,): row i starts a new angle set.

    A set's loads are consecutive rows with the same four angles.  Two consecutive sets can
    carry identical angles (a packing row drawn twice in a row with the same labelling), so a run
    longer than ``loads_per_set`` (default: the most common run length) is cut every
    ``loads_per_set`` rows, the kernel having written the loads set by set.
    """
    m = ang.shape[0]
    start = np.ones(m, bool)
    start[1:] = np.any(ang[1:] != ang[:-1], axis=1)
    first = np.flatnonzero(start)
    length = np.diff(np.append(first, m))
    K = loads_per_set
    if K is None:
        vals, counts = np.unique(length, return_counts=True)
        K = int(vals[np.argmax(counts)])
    long_runs = np.flatnonzero(length > K)
    for r in long_runs:
        start[first[r]:first[r] + length[r]:K] = True
    return start


def _draw(pools, rng):
    """Independent draws of ρ(g) from the pools (module docstring), in a random order."""
    fs, ts, keys = [], [], []
    n_samp = n_sets = 0
    sw = sw2 = sW2 = 0.0
    acc_num = acc_den = 0.0
    for g, f, w, loads_per_set in pools:
        m = w.shape[0]
        if m == 0:
            continue
        ang = g[:, 2:6]
        start = _set_starts(ang, loads_per_set)
        first = np.flatnonzero(start)
        sid = np.cumsum(start) - 1
        W = np.bincount(sid, weights=w)
        wmax = float(W.max())
        if not wmax > 0:
            continue
        n_samp += m
        n_sets += W.size
        sw += float(w.sum())
        sw2 += float(np.sum(w * w))
        sW2 += float(np.sum(W * W))
        acc_den += W.size
        acc = np.flatnonzero(rng.random(W.size) * wmax < W)
        acc_num += acc.size
        # one load of each accepted set, with probability w / W_s: inverse CDF inside the set
        cw = np.cumsum(w)
        before = np.where(first[acc] > 0, cw[np.maximum(first[acc] - 1, 0)], 0.0)
        target = before + rng.random(acc.size) * W[acc]
        last = np.append(first[1:], m) - 1
        # the first load whose cumulative weight exceeds the target has w > 0; the clip only
        # catches a target rounded onto the set's upper end
        idx = np.clip(np.searchsorted(cw, target, side="right"), first[acc], last[acc])
        fs.append(f[idx])
        ts.append(ang[idx])
        keys.append(row_keys(ang[idx]))
    if not fs:
        raise V.InputError("the result holds no weighted samples with positive weight (solve "
                           "with keep > 0)")
    F = np.concatenate(fs)
    T = np.concatenate(ts)
    _, row = np.unique(np.concatenate(keys), axis=0, return_inverse=True)
    order = rng.permutation(F.shape[0])
    return _Draws(F[order], T[order], np.asarray(row).reshape(-1)[order], n_samp, n_sets,
                  sw * sw / sw2 if sw2 > 0 else 0.0, sw * sw / sW2 if sW2 > 0 else 0.0,
                  acc_num / acc_den if acc_den else 0.0)


def _split(draws, n, replicates, rows="per_sample"):
    """Index arrays of ``replicates`` samples of n draws each (see ``theory_entropy(rows=)``).

    Draws are taken in their (random) order.  ``rows="disjoint"``: no angle-set row appears
    twice in the whole estimate, so the samples share no grain's angles (independent given the
    fabric); ``"per_sample"``: no row twice within one sample.  A draw whose row is taken is
    discarded (not moved to a later sample, which would correlate the samples).
    Returns (samples, discarded).
    """
    out, cur, seen = [], [], set()
    discarded = 0
    for i, r in enumerate(draws.row.tolist()):
        if r in seen:
            discarded += 1
            continue
        cur.append(i)
        seen.add(r)
        if len(cur) == n:
            out.append(np.array(cur))
            if len(out) == replicates:
                break
            cur = []
            if rows == "per_sample":
                seen = set()
    return out, discarded


def theory_entropy(result, n, *, replicates=20, seed=0, rows="per_sample",
                   **estimator_options) -> TheoryEntropy:
    """H of the recursion solution's ρ(g) by the per-layer estimator on samples of size n.

    Each replicate draws n independent grains from the solution's weighted samples (module
    docstring: at most one load per angle set, exact rejection at the level of sets, no angle
    set twice in a sample) and applies :func:`stats.sample_h` -- literally the function
    :func:`stats.layer_entropy` applies to a layer, with the Z = 4 hemisphere samples -- so the
    result carries the estimator's bias at n and H_packing − H_theory at equal n does not.

    Parameters
    ----------
    result : entropy.RecursionResult or entropy.RecursionStep, or a sequence of them
        The solution's weighted samples ``g``, ``forces``, ``weights``.  Solve with ``keep``
        large enough for ``n × replicates`` draws: each angle set gives at most one draw, and
        with "sampled" weighting only a fraction ``acceptance`` of the sets does (about 0.25 for
        the isotropic fabric), so e.g. ``keep = samples`` with ``samples / loads_per_set`` sets.
        Several results (e.g. further :func:`entropy.recursion_step` calls at the solution's P
        with other seeds) are pooled; their weights must share one scale (the same input P).
    n : int
        Grains per sample (>= 30): the layer's pooled Z = 4 count (e.g.
        ``LayerEntropy.pooled()[2]``, rounded).
    replicates : int
        Independent samples (>= 2).
    seed : int
        Seed of the draws; replicate r is relabelled with seed ``seed + r``.
    rows : {"per_sample", "disjoint"}
        With a fabric of rows (a packing's grains, resampled), whether a row may appear in more
        than one sample.  ``"per_sample"`` (default): no row twice within a sample, as a layer
        never holds a grain twice; samples may share rows, so with a fabric of about n rows
        (one layer's own grains) every sample holds the same angle sets with fresh loads and
        ``h_err`` is the load noise given those angles -- the error of a comparison with the
        layer whose grains they are, but it understates the error of H_theory for the fabric's
        population.  ``"disjoint"``: no row twice in the whole estimate, so the samples share
        no angle set and ``h_err`` is the error of their mean given the fabric (needs n ×
        replicates distinct rows: at most rows / n replicates).  No effect for a continuous
        fabric.
    **estimator_options
        ``axis`` ("x"), ``coords`` ("cone"), ``gap_min`` (0.95 × the smallest gap of the drawn
        angle sets; pass the packing side's ``LayerEntropy.gap_min`` to compare), ``k``, ``k1d``,
        ``workers`` -- as for :func:`stats.layer_entropy`.

    Returns
    -------
    TheoryEntropy
    """
    import stats

    n = V.integer("n", n, minimum=30)
    replicates = V.integer("replicates", replicates, minimum=2)
    seed = V.integer("seed", seed, minimum=0)
    allowed = {"axis", "coords", "gap_min", "k", "k1d", "workers"}
    bad = sorted(set(estimator_options) - allowed)
    if bad:
        raise V.InputError(f"unknown estimator option {bad[0]!r}; allowed: {sorted(allowed)}")
    results = list(result) if isinstance(result, (list, tuple)) else [result]
    if not results:
        raise V.InputError("result must not be an empty sequence")
    pools = [_pool_arrays(r) for r in results]
    rng = np.random.default_rng(seed)
    draws = _draw(pools, rng)
    need = n * replicates
    V.choice("rows", rows, ("disjoint", "per_sample"))
    groups, skipped = _split(draws, n, replicates, rows)
    if len(groups) < replicates:
        raise V.InputError(
            f"the weighted samples give {draws.forces.shape[0]} independent draws "
            f"({draws.n_sets} angle sets, acceptance {draws.acceptance:.3f}), fewer than "
            f"n x replicates = {need} usable ones: solve with a larger keep (and samples), or "
            f"pool further recursion_step results")
    opts = dict(axis="x", coords="cone", k=stats.h.kl.DEFAULT_K, k1d=stats.h.upsilon.DEFAULT_K1D,
                workers=1)
    opts.update(estimator_options)
    if "gap_min" not in estimator_options or opts["gap_min"] is None:
        t = draws.theta
        gaps = np.mod(np.diff(np.concatenate([t, t[:, :1] + TWO_PI], axis=1), axis=1), TWO_PI)
        opts["gap_min"] = 0.95 * float(gaps.min())
    # forces as the solution holds them, in units of its <f> (the layers use each packing's mean
    # backbone force): H is exactly scale invariant, E[log ρ] and E[log Υ±] each shift by
    # −2 log λ under f -> λ f
    est = np.empty(replicates)
    er = np.empty(replicates)
    eu = np.empty(replicates)
    for r, idx in enumerate(groups):
        s = stats.sample_h(draws.forces[idx], draws.theta[idx], seed=seed + r, **opts)
        est[r], er[r], eu[r] = s.H, s.e_log_rho, s.e_log_upsilon
    h = float(est.mean())
    sd = float(est.std(ddof=1))
    herr = sd / math.sqrt(replicates)
    r0 = results[0]
    hc = float(getattr(r0, "h", math.nan)) if len(results) == 1 else math.nan
    hce = float(getattr(r0, "h_err", math.nan)) if len(results) == 1 else math.nan
    settings = dict(opts)
    settings["seed"] = seed
    return TheoryEntropy(h, herr, sd, n, replicates, est, er, eu, hc, hce, h - hc,
                         math.sqrt(herr ** 2 + hce ** 2), draws.n_samples, draws.n_sets,
                         draws.ess, draws.set_ess, draws.acceptance, int(draws.forces.shape[0]),
                         int(skipped), str(getattr(r0, "fabric_weight", "")),
                         tuple(getattr(r0, "beta", ())), settings)


@dataclass(frozen=True)
class HDifference:
    """H_packing − H_theory at equal sample size (the estimator's bias cancelled).

    Attributes
    ----------
    diff, err : float
        H_packing − H_theory (nats) and sqrt(err_packing² + h_err_theory²).
    h_packing, h_packing_err : float
    h_theory, h_theory_err : float
    n_packing : float
        Mean pooled Z = 4 grains per layer on the packing side.
    n_theory : int
        Sample size of the theory estimates.
    z : float
        diff / err.
    notes : tuple of str
        Caveats (e.g. a packing side with Υ± from every cut grain).
    """

    diff: float
    err: float
    h_packing: float
    h_packing_err: float
    h_theory: float
    h_theory_err: float
    n_packing: float
    n_theory: int
    z: float
    notes: tuple = ()


def h_difference(packing, theory: TheoryEntropy, *, layers=None) -> HDifference:
    """H_packing − H_theory with an error bar.

    Parameters
    ----------
    packing : stats.LayerEntropy or (h, err, n)
        The measured side: a LayerEntropy is pooled over its included layers (or ``layers``)
        with the jackknife over packings (:meth:`stats.LayerEntropy.pooled`); its estimator
        settings must be the theory's (else InputError).
    theory : TheoryEntropy
        At the packing side's n (same estimator settings and ``gap_min``).

    Returns
    -------
    HDifference
        err = sqrt(err_packing² + h_single_sd² / replicates); the two sides are independent
        estimates, except that with the packings' own fabric the theory's angle sets are the
        packings' grains, which correlates them positively and makes this error conservative.
    """
    if not isinstance(theory, TheoryEntropy):
        raise V.InputError(f"theory must be a TheoryEntropy, got {type(theory).__name__}")
    notes = []
    if hasattr(packing, "estimator_options"):
        for key, val in packing.estimator_options().items():
            if key in theory.settings and theory.settings[key] != val:
                raise V.InputError(f"the two sides use different estimators: {key} = {val!r} "
                                   f"for the packings, {theory.settings[key]!r} for the theory "
                                   f"(pass **layer_entropy.estimator_options() to "
                                   f"theory_entropy)")
        if getattr(packing, "upsilon_population", "z4") != "z4":
            notes.append("the packing side builds Upsilon from every cut grain ('all'), the "
                         "theory from its Z = 4 grains: the 1-D term's population differs")
    if hasattr(packing, "pooled"):
        hp, ep, npk = packing.pooled(layers=layers)
    else:
        try:
            hp, ep, npk = (float(v) for v in packing)
        except (TypeError, ValueError):
            raise V.InputError("packing must be a stats.LayerEntropy or (h, err, n)") from None
        hp = V.real("packing[0] (h)", hp)
        ep = V.real("packing[1] (err)", ep, nonnegative=True)
    d = hp - theory.h
    e = math.sqrt(ep ** 2 + theory.h_err ** 2)
    return HDifference(d, e, hp, ep, theory.h, theory.h_err, npk, theory.n,
                       d / e if e > 0 else math.nan, tuple(notes))
