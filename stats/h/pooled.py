"""H_j per layer position pooled over an ensemble of packings, with jackknife error bars
(paper Sec. III, Eqs. pmAMC and Hdef; docs/physics.md §7-§8).

:func:`layer_entropy` cuts every packing with the same lines (:func:`stats.layers.layer_loads`),
pools each line's Z = 4 bulk grains over the packings and estimates H_j of the pool by
:func:`stats.sample_h`; :class:`LayerEntropy` holds the result (both also as
``stats.layer_entropy``, ``stats.LayerEntropy``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import forces as F
from packing import iter_items
from stats import _validate as V
from stats import grains as G
from stats import network_stats as NS
from stats.layers import AXES, _axis, layer_loads

#: the start of the refusal of ``splits`` with fewer than 4 packings
SPLITS_REFUSED = "splits need at least 4 packings (2 in each half),"


@dataclass(frozen=True)
class LayerEntropy:
    """H_j per layer position, pooled over packings (paper Eq. Hdef; docs/physics.md §8).

    H_j = E[log ρ_j(g)] − E[log Υ±_j(g)] over the Z = 4 bulk grains of layer j of every packing
    (the same fractional position x_j/L in each), E[log ρ] by the Kozachenko–Leonenko estimate in
    the 6-D g-space (:mod:`stats.h`, coordinates ``coords``, labelled-first-contact convention,
    one fixed ``gap_min`` for all layers so its bias cancels in dH/dx), E[log Υ±] from the 1-D
    k-NN densities of the layer's forward (P′_j) and reverse (P_j) hemisphere samples at the
    grains' own forces (each left out of its own estimate); the samples hold the contacts of the
    same Z = 4 grains (``upsilon_population="z4"``) or every bulk contact end the line cuts
    (``"all"``).  Both terms come from :func:`stats.sample_h`, the estimator
    :func:`entropy.theory_entropy` applies to samples of the theory.  Forces are in units of each
    packing's mean backbone force (``normalize="mean"``; H itself is scale invariant).

    Layers with too few grains are *excluded*, never NaN: the per-layer result arrays (``H`` …)
    hold only the included layers, in the order of ``layer``; ``excluded`` says why the others
    were left out.

    Attributes
    ----------
    axis : str
    fraction : ndarray, shape (n_layers,)
        Line positions x_j / L of all layers.
    x : ndarray, shape (n_layers,)
        Line positions in length units of the first packing.
    n_grains : ndarray of int64, shape (n_layers,)
        Z = 4 bulk grains pooled in each layer (after dropping, see ``n_dropped``).
    n_forward, n_reverse : ndarray of int64, shape (n_layers,)
        Sizes of the pooled hemisphere samples (of the population ``upsilon_population``).
    bulk : ndarray of bool, shape (n_layers,)
        Line more than ``bulk_distance`` from the walls it runs between (all True periodic).
    included : ndarray of bool, shape (n_layers,)
    layer : ndarray of int64, shape (n_valid,)
        Indices of the included layers.
    H, H_err : ndarray, shape (n_valid,)
        H_j (nats) and its delete-one-group jackknife standard error over packings.
    e_log_rho, e_log_rho_err : ndarray, shape (n_valid,)
        E[log ρ_j] and its jackknife error.
    e_log_upsilon, e_log_upsilon_err : ndarray, shape (n_valid,)
        E[log Υ±_j] and its jackknife error.
    excluded : tuple of (int, str)
        (layer index, reason) of every excluded layer.
    n_packings : int
    n_groups : int
        Jackknife groups (packings assigned round-robin; 0 when fewer than 2 packings, then the
        errors are NaN and ``notes`` says so).
    n_dropped : dict
        Z = 4 grain ends dropped before pooling, by reason (force <= 0, a gap <= gap_min, not a
        spanning cone), summed over layers.
    gap_min : float
        Lower end of the gap simplex used for every layer (radians).
    coords, k, k1d, bulk_distance, normalize
        Estimator settings.
    seconds : float
    notes : tuple of str
    replicates : str
        ``"shared"`` or ``"refit"`` (see :func:`layer_entropy`).
    n_fallback : int
        ``"shared"``: replicate points, summed over layers and replicates, whose k-th neighbour
        outside the dropped group was not in the shared list and was queried afresh.
    upsilon_population : str
        ``"z4"`` or ``"all"`` (see :func:`layer_entropy`).
    H_replicates : ndarray, shape (n_valid, n_groups), or None
        H_j without jackknife group g (None without groups): the replicates behind ``H_err``,
        kept for statistics over several layers (:meth:`pooled`).
    H_splits : ndarray, shape (n_valid, n_splits, 2), or None
        With ``splits``: H_j of half A and of half B of every split, each estimated afresh on
        its own packings (None without splits).
    split_signs : ndarray of int8, shape (n_splits, n_packings), or None
        The splits, the same for every layer: +1 for the packings of half A, −1 for half B, 0
        for the packing left out (odd ensembles) (:func:`stats.resampling.half_splits`).
    split_excluded : tuple of (int, str)
        (layer index, reason) of the included layers that could not be split (a half with too
        few grains): their rows of ``H_splits`` are NaN.
    """

    axis: str
    fraction: np.ndarray
    x: np.ndarray
    n_grains: np.ndarray
    n_forward: np.ndarray
    n_reverse: np.ndarray
    bulk: np.ndarray
    included: np.ndarray
    layer: np.ndarray
    H: np.ndarray
    H_err: np.ndarray
    e_log_rho: np.ndarray
    e_log_rho_err: np.ndarray
    e_log_upsilon: np.ndarray
    e_log_upsilon_err: np.ndarray
    excluded: tuple
    n_packings: int
    n_groups: int
    n_dropped: dict
    gap_min: float
    coords: str
    k: int
    k1d: int
    bulk_distance: float | None
    normalize: str
    seconds: float
    notes: tuple = field(default=())
    replicates: str = "shared"
    n_fallback: int = 0
    upsilon_population: str = "z4"
    H_replicates: np.ndarray | None = field(default=None, repr=False)
    H_splits: np.ndarray | None = field(default=None, repr=False)
    split_signs: np.ndarray | None = field(default=None, repr=False)
    split_excluded: tuple = ()

    @property
    def n_splits(self) -> int:
        """Splits of the packings into halves behind ``H_splits`` (0 without)."""
        return 0 if self.split_signs is None else int(self.split_signs.shape[0])

    @property
    def x_included(self) -> np.ndarray:
        return self.x[self.layer]

    def estimator_options(self) -> dict:
        """The settings that define the estimator (axis, coords, gap_min, k, k1d): pass them to
        :func:`entropy.theory_entropy` so that the theory is measured the same way."""
        return dict(axis=self.axis, coords=self.coords, gap_min=self.gap_min, k=self.k,
                    k1d=self.k1d)

    def pooled(self, *, layers=None) -> tuple:
        """(mean of H_j over layers, its delete-one-group jackknife error, mean grains per layer).

        The mean runs over the included layers (or the positions ``layers`` of ``self.layer``
        given as a boolean mask or indices into the included layers); its error is the jackknife
        over the same packing groups as ``H_err``, so correlations between the layers of one
        packing are in it.  The mean of m layer estimates at about n grains each carries the
        estimator bias at n (docs/physics.md §8), not at m n.
        """
        sel = np.arange(self.layer.size) if layers is None else np.asarray(layers)
        if sel.dtype == bool:
            sel = np.flatnonzero(sel)
        if sel.size == 0:
            raise V.InputError("no layers to pool")
        h = float(np.mean(self.H[sel]))
        if self.H_replicates is None:
            err = math.nan
        else:
            from stats.resampling import jackknife_se
            err = jackknife_se(self.H_replicates[sel].mean(axis=0))
        return h, err, float(np.mean(self.n_grains[self.layer[sel]]))

    def summary(self) -> dict:
        return dict(axis=self.axis, n_layers=int(self.fraction.size), n_packings=self.n_packings,
                    n_groups=self.n_groups, gap_min=self.gap_min, coords=self.coords, k=self.k,
                    k1d=self.k1d, bulk_distance=self.bulk_distance, normalize=self.normalize,
                    layer=self.layer.tolist(), x=self.x_included.tolist(), H=self.H.tolist(),
                    H_err=self.H_err.tolist(), e_log_rho=self.e_log_rho.tolist(),
                    e_log_upsilon=self.e_log_upsilon.tolist(),
                    n_grains=self.n_grains[self.layer].tolist(),
                    excluded=[dict(layer=int(i), reason=r) for i, r in self.excluded],
                    n_dropped=self.n_dropped, seconds=self.seconds, notes=list(self.notes),
                    upsilon_population=self.upsilon_population, n_splits=self.n_splits)


def layer_rows(n, grains, rows, ly, n_layers):
    """Group the grains each line of ``ly`` cuts by line, as rows of a per-grain table.

    Parameters
    ----------
    n : int
        Disks of the network.
    grains, rows : ndarray of int64, shape (m,)
        Disk index of each kept grain and its row in the caller's table (grains not listed are
        left out).
    ly : stats.Layers
        The lines (``ly.grains`` holds the disks each line cuts, line by line).
    n_layers : int

    Returns
    -------
    hr : ndarray of int64
        Rows of the kept grains cut by the lines, line after line.
    bounds : ndarray of int64, shape (n_layers + 1,)
        Line j's rows are ``hr[bounds[j]:bounds[j + 1]]``.
    """
    row_of = -np.ones(n, np.int64)
    row_of[grains] = rows
    lay = np.repeat(np.arange(n_layers), ly.n_grains)
    cut = row_of[ly.grains]
    hit = cut >= 0
    # one sort: the lines are contiguous in ly.grains
    return cut[hit], np.searchsorted(lay[hit], np.arange(n_layers + 1))


def default_gap_min(radii, *, factor=0.95) -> float:
    """``factor`` × the smallest steric gap of the mixture (radians): 0.95 × 49.25° = 0.8166 for
    the 1:1.4 mixture; the 5 % margin is far above the soft-overlap deficit (≈ δ/σ rad)."""
    factor = V.real("factor", factor, nonnegative=True)
    return factor * G.mixture_gap_range(np.unique(np.asarray(radii)))[0]


def layer_entropy(items, *, axis="x", n_layers=20, bulk=4.0, coords="cone", gap_min=None,
                  k=None, k1d=None, n_groups=10, min_grains=30, normalize="mean", seed=0,
                  workers=1, replicates="shared", upsilon_population="z4", splits=0,
                  progress=None) -> LayerEntropy:
    """H_j with jackknife error bars from an ensemble of packings pooled layer by layer.

    Parameters
    ----------
    items : path or iterable
        Packing files or folders, packings, contact networks (forces solved here),
        ForceSolutions or (network, forces) pairs (:func:`packing.iter_items`); consumed one at
        a time (memory: one network plus the pooled layer data).
    axis : {"x", "y"}
        Translation axis.
    n_layers : int
        Lines at x_j = (j + ½) L / n_layers in every packing.
    bulk : float or None
        Only grains (and hemisphere-sample ends) more than ``bulk`` small diameters from every
        wall (default 4, the paper's choice; no effect in a periodic box).
    coords : {"cone", "loads", "plain"}
        Coordinates of the 6-D k-NN estimate (:func:`stats.h.grain_entropy`).
    gap_min : float, optional
        Fixed lower end of the gap simplex (radians) for every layer; default
        :func:`default_gap_min` of the first packing's radii.  Grains with a gap <= gap_min are
        dropped (counted in ``n_dropped``).
    k, k1d : int, optional
        Neighbour orders (defaults of :mod:`stats.h.kl` and :mod:`stats.h.upsilon`).
    n_groups : int
        Jackknife groups of packings (round-robin), at most the number of packings.  Each
        replicate drops one group (never resampling with replacement).
    min_grains : int
        Layers with fewer pooled Z = 4 grains (or a replicate with fewer than 7) are excluded.
    normalize : {"mean", "none"}
        Divide each packing's forces by its mean backbone force before pooling.
    seed : int
        Seed of the labelled-first-contact relabelling (drawn once per layer and kept for every
        jackknife replicate, so the error bars carry no relabelling noise).
    workers : int
        Threads of the k-NN tree queries (scipy ``workers``; -1: all cores).
    replicates : {"shared", "refit"}
        How the jackknife replicates are estimated.  ``"shared"`` (default): the 6-D coordinates
        are whitened once, on the layer's full sample, and every replicate uses that fixed metric;
        one neighbour query of k + :data:`stats.h.replicates.DEFAULT_EXTRA` neighbours serves the
        full sample and all replicates (:func:`stats.h.replicates.kl_entropy_replicates`; the rare
        points whose list falls short are queried afresh), and each hemisphere sample is sorted
        once (:func:`stats.h.replicates.mean_log_upsilon_replicates`).  Every value equals a fresh
        estimate on the replicate's points in that metric, and the full-sample values are those of
        ``"refit"``.  ``"refit"``: each replicate re-whitens its own sample and queries afresh
        (G + 1 full estimates per layer instead of one); its replicates differ
        from ``"shared"`` only through the replicate's whitening, a second-order change of the
        error bars.
    upsilon_population : {"z4", "all"}
        The forces of P′_j and P_j in Υ±.  ``"z4"`` (default): the contacts of the layer's Z = 4
        grains, the population of ρ_j, so that P′_j and P_j are the hemisphere marginals of ρ_j,
        as the theory's P(f) is that of its (all Z = 4) grains (paper Eq. colleq) and as
        :func:`entropy.theory_entropy` estimates it.  ``"all"``: every bulk contact end of the
        grains the line cuts, every Z.  See :mod:`stats.h.sample` and docs/physics.md §8.
    splits : int
        Also estimate H_j afresh on both halves of this many distinct random splits of the
        packings into two halves of ⌊P/2⌋ (:func:`stats.resampling.half_splits`, drawn with
        ``seed``; every split when there are fewer): ``H_splits``, from which
        :func:`entropy.htests.constancy.constancy_test` forms the split-half variance
        (docs/physics.md §10).  2 × ``splits`` more estimates per layer, each on half the
        grains.  0 (default): none.  A layer whose half holds fewer than ``min_grains``/2 Z = 4
        grains keeps its H_j but gets NaN halves (``split_excluded`` says which).
    progress : callable, optional
        Called as ``progress(i)`` after packing i has been read.

    Returns
    -------
    LayerEntropy

    Raises
    ------
    InputError
        A bad option, an unreadable item, or ``splits`` with fewer than 4 packings (a half
        needs 2).
    """
    import time

    from stats.resampling import half_splits

    t0 = time.perf_counter()
    opts = _options(axis, n_layers, bulk, coords, normalize, k, k1d, n_groups, min_grains,
                    seed, workers, replicates, upsilon_population, gap_min)
    n_splits = V.integer("splits", splits, minimum=0)
    pool = _pool(iter_items(items), opts, progress)
    G_used = min(opts["n_groups"], pool.n_pk) if pool.n_pk >= 2 else 0
    notes = []
    if G_used == 0:
        notes.append("one packing: no replicates, so H_err (and the term errors) are NaN")
    signs = None
    if n_splits:
        if pool.n_pk < 4:
            raise V.InputError(f"{SPLITS_REFUSED} got {pool.n_pk}")
        signs = half_splits(pool.n_pk, n_splits, seed=opts["seed"])
    res, counts, excluded, n_fallback, split_excluded = _estimates(pool, opts, G_used, signs)
    nl = opts["nl"]
    if excluded:
        notes.append(f"{len(excluded)} of {nl} layers excluded (see excluded)")
    h_rep = (np.array(res.pop("H_rep"), dtype=float).reshape(-1, G_used) if G_used else None)
    h_split = res.pop("H_split")
    h_split = (np.array(h_split, dtype=float).reshape(-1, signs.shape[0], 2)
               if signs is not None else None)
    arr = {key: np.asarray(v, dtype=np.int64 if key == "layer" else float)
           for key, v in res.items()}
    return LayerEntropy(AXES[opts["ax"]], pool.frac, pool.x_first, *counts, pool.layer_bulk,
                        np.isin(np.arange(nl), arr["layer"]), arr["layer"], arr["H"],
                        arr["H_err"], arr["r"], arr["r_err"], arr["u"], arr["u_err"],
                        tuple(excluded), pool.n_pk, G_used, pool.dropped, float(pool.gap_min),
                        opts["coords"], opts["k"], opts["k1d"], opts["bulk"], opts["normalize"],
                        time.perf_counter() - t0, tuple(notes), opts["replicates"], n_fallback,
                        opts["upsilon_population"], h_rep, h_split, signs, split_excluded)


def _options(axis, n_layers, bulk, coords, normalize, k, k1d, n_groups, min_grains, seed,
             workers, replicates, upsilon_population, gap_min) -> dict:
    """The validated options of :func:`layer_entropy`, defaults resolved."""
    import stats.h.grainspace as GS
    import stats.h.sample as HS
    from stats.h.kl import DEFAULT_K
    from stats.h.upsilon import DEFAULT_K1D

    out = dict(ax=_axis(axis), nl=V.integer("n_layers", n_layers, minimum=1),
               bulk=NS.bulk_arg(bulk))
    out["coords"] = V.choice("coords", coords, ("cone", "loads", "plain"))
    out["normalize"] = V.choice("normalize", normalize, ("mean", "none"))
    out["k"] = DEFAULT_K if k is None else V.integer("k", k, minimum=1)
    out["k1d"] = DEFAULT_K1D if k1d is None else V.integer("k1d", k1d, minimum=1)
    out["n_groups"] = V.integer("n_groups", n_groups, minimum=2)
    out["min_grains"] = V.integer("min_grains", min_grains, minimum=7)
    out["seed"] = V.integer("seed", seed, minimum=0)
    out["workers"] = V.workers(workers)
    out["replicates"] = V.choice("replicates", replicates, ("shared", "refit"))
    out["upsilon_population"] = V.choice("upsilon_population", upsilon_population,
                                         HS.UPSILON_POPULATIONS)
    out["gap_min"] = None if gap_min is None else GS._check_gap_min(gap_min)
    return out


class _Pool:
    """Per-layer lists of an ensemble's Z = 4 grains (forces, angles, packing index) and
    hemisphere contact ends, filled packing by packing (:func:`_pool`)."""

    def __init__(self, nl, gap_min):
        self.frac = (np.arange(nl) + 0.5) / nl
        self.f = [[] for _ in range(nl)]
        self.t = [[] for _ in range(nl)]
        self.g = [[] for _ in range(nl)]
        self.fw_f = [[] for _ in range(nl)]
        self.fw_g = [[] for _ in range(nl)]
        self.rv_f = [[] for _ in range(nl)]
        self.rv_g = [[] for _ in range(nl)]
        self.dropped = {"force <= 0": 0, "gap <= gap_min": 0,
                        "cone not spanning or singular": 0}
        self.x_first = None
        self.layer_bulk = None
        self.n_pk = 0
        self.gap_min = gap_min


def _pool(items, opts, progress) -> _Pool:
    """Read every packing once and pool its Z = 4 grains and contact ends layer by layer."""
    ax, nl, bulk = opts["ax"], opts["nl"], opts["bulk"]
    pool = _Pool(nl, opts["gap_min"])
    for gi, item in enumerate(items):
        net, fr = F.network_and_forces(item)
        f = NS.forces_arg(net, fr)
        if opts["normalize"] == "mean":
            fb = f[net.backbone_contacts]
            scale = float(fb.mean()) if fb.size else 0.0
            if not scale > 0:
                raise V.InputError(f"item {gi}: the mean backbone force is {scale!r}; cannot "
                                   f"normalise")
            f = f / scale
        if pool.gap_min is None:
            pool.gap_min = default_gap_min(net.radii)
        L = float(net.box[ax])
        ly = layer_loads(net, f, axis=AXES[ax], positions=pool.frac * L, bulk=bulk)
        if pool.x_first is None:
            pool.x_first = ly.x.copy()
            pool.layer_bulk = ly.layer_bulk.copy()
        ng = NS.network_grains(net, f, bulk=bulk)
        ok = _usable_grains(ng, pool, opts["coords"])
        _add_packing(pool, gi, net, ng, ok, ly, nl)
        pool.n_pk += 1
        if progress is not None:
            progress(gi)
    return pool


def _usable_grains(ng, pool, coords) -> np.ndarray:
    """Grains whose gaps exceed gap_min (and whose cone spans, for cone coordinates); the
    others are counted in ``pool.dropped``."""
    pool.dropped["force <= 0"] += ng.n_nonpositive
    ok = np.ones(ng.n, bool)
    if ng.n:
        gaps = ng.states.gaps
        small = np.any(gaps <= pool.gap_min, axis=1)
        pool.dropped["gap <= gap_min"] += int(small.sum())
        ok &= ~small
        if coords == "cone":
            cb = G.cone_basis(ng.states.theta)
            badc = (cb.status != 0) & ok
            pool.dropped["cone not spanning or singular"] += int(badc.sum())
            ok &= cb.status == 0
    return ok


def _add_packing(pool, gi, net, ng, ok, ly, nl) -> None:
    """Append packing ``gi``'s grains and hemisphere contact ends to each layer's lists."""
    hr, bounds = layer_rows(net.n, ng.grains[ok], np.flatnonzero(ok), ly, nl)
    ends_layer = np.repeat(np.arange(nl), np.diff(ly.end_offsets))
    esel = ly.end_bulk & (ly.end_force > 0)
    eb = np.searchsorted(ends_layer, np.arange(nl + 1))
    for j in range(nl):
        rr = hr[bounds[j]:bounds[j + 1]]
        if rr.size:
            pool.f[j].append(ng.states.forces[rr])
            pool.t[j].append(ng.states.theta[rr])
            pool.g[j].append(np.full(rr.size, gi, np.int64))
        s = slice(eb[j], eb[j + 1])
        keep = esel[s]
        fwd = ly.end_forward[s] & keep
        rev = ~ly.end_forward[s] & keep
        ff = ly.end_force[s]
        pool.fw_f[j].append(ff[fwd])
        pool.fw_g[j].append(np.full(int(fwd.sum()), gi, np.int64))
        pool.rv_f[j].append(ff[rev])
        pool.rv_g[j].append(np.full(int(rev.sum()), gi, np.int64))


def _cat(lst, w=None):
    """Concatenate a layer's list (an empty (0,) or (0, w) array for none)."""
    return np.concatenate(lst) if lst else np.zeros((0,) if w is None else (0, w))


def _estimates(pool, opts, G_used, signs=None):
    """H_j of every layer with enough grains: (results by column, (n_grains, n_forward,
    n_reverse), the excluded layers with their reasons, the estimator's fallbacks); with
    ``signs`` (splits × packings) also H_j of both halves of every split."""
    import stats.h.sample as HS
    from stats.resampling import jackknife_se

    ax, nl, k1d = opts["ax"], opts["nl"], opts["k1d"]
    n_gr = np.zeros(nl, np.int64)
    n_fw = np.zeros(nl, np.int64)
    n_rv = np.zeros(nl, np.int64)
    res = {key: [] for key in ("layer", "H", "H_err", "r", "r_err", "u", "u_err", "H_rep",
                               "H_split")}
    excluded = []
    split_excluded = []
    n_fallback = 0
    for j in range(nl):
        f4 = _cat(pool.f[j], 4)
        t4 = _cat(pool.t[j], 4)
        g4 = _cat(pool.g[j])
        if opts["upsilon_population"] == "all":
            fs, fg = _cat(pool.fw_f[j]), _cat(pool.fw_g[j])
            rs, rg = _cat(pool.rv_f[j]), _cat(pool.rv_g[j])
            nf, nr = fs.size, rs.size
        else:  # the grains' own contacts, split as mean_log_upsilon splits them
            comp = np.cos(t4) if ax == 0 else np.sin(t4)
            nf = int(np.count_nonzero(comp > 0))
            nr = comp.size - nf
        n_gr[j], n_fw[j], n_rv[j] = f4.shape[0], nf, nr
        if f4.shape[0] < opts["min_grains"]:
            excluded.append((j, f"{f4.shape[0]} Z = 4 grains pooled (< min_grains = "
                                f"{opts['min_grains']})" if f4.shape[0] else "no Z = 4 grains"))
            continue
        if min(nf, nr) <= k1d + 1:
            excluded.append((j, f"hemisphere samples of {nf} / {nr} forces (need more "
                                f"than k1d + 1 = {k1d + 1})"))
            continue
        grp = g4 % G_used if G_used else None
        kw = dict(groups=grp, n_groups=G_used or None, axis=AXES[ax], coords=opts["coords"],
                  gap_min=pool.gap_min, k=opts["k"], k1d=k1d, seed=opts["seed"] + j,
                  workers=opts["workers"], replicates=opts["replicates"])
        if opts["upsilon_population"] == "all":
            kw.update(forward_sample=fs, reverse_sample=rs,
                      forward_groups=fg % G_used if G_used else None,
                      reverse_groups=rg % G_used if G_used else None)
        try:
            est = HS.sample_h(f4, t4, **kw)
            halves = (None if signs is None else
                      _split_estimates(signs, f4, t4, g4, kw, opts["min_grains"],
                                       (fs, fg, rs, rg)
                                       if opts["upsilon_population"] == "all" else None))
        except V.InputError as exc:
            excluded.append((j, f"estimate failed: {exc}"))
            continue
        if isinstance(halves, str):
            split_excluded.append((j, halves))
            halves = np.full((signs.shape[0], 2), math.nan)
        if halves is not None:
            res["H_split"].append(halves)
        n_fallback += est.n_fallback
        if G_used:
            reps = est.replicates
            hrep = reps[:, 0] - reps[:, 1]
            errs = (jackknife_se(hrep), jackknife_se(reps[:, 0]), jackknife_se(reps[:, 1]))
            res["H_rep"].append(hrep)
        else:
            errs = (math.nan,) * 3
        res["layer"].append(j)
        res["H"].append(est.e_log_rho - est.e_log_upsilon)
        res["H_err"].append(errs[0])
        res["r"].append(est.e_log_rho)
        res["r_err"].append(errs[1])
        res["u"].append(est.e_log_upsilon)
        res["u_err"].append(errs[2])
    return res, (n_gr, n_fw, n_rv), excluded, n_fallback, tuple(split_excluded)


def _split_estimates(signs, f4, t4, g4, kw, min_grains, samples):
    """(n_splits, 2) H of half A and half B of every split (:func:`stats.h.sample.split_h`,
    the grains and, ``samples`` = (forward, their packings, reverse, their packings), the
    hemisphere samples of each half's packings); or the reason the layer cannot be split (a
    half with too few grains; other failures raise, and the layer is excluded)."""
    import stats.h.sample as HS

    sides = signs[:, g4]
    need = max(7, min_grains // 2)
    fewest = int(min((sides == 1).sum(axis=1).min(), (sides == -1).sum(axis=1).min()))
    if fewest < need:
        return f"a split half holds {fewest} Z = 4 grains (< min_grains/2 = {need})"
    kw = {key: v for key, v in kw.items()
          if key not in ("groups", "n_groups", "forward_groups", "reverse_groups",
                         "forward_sample", "reverse_sample")}
    if samples is not None:
        fs, fg, rs, rg = samples
        kw.update(forward_sample=fs, reverse_sample=rs, forward_sides=signs[:, fg],
                  reverse_sides=signs[:, rg])
    return HS.split_h(f4, t4, sides, **kw)
