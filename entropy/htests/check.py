"""The H-theorem checks across layers (docs/physics.md §10).

The paper's theorem (Sec. III, Eqs. (trans2), (Hdef), (equilib)) says that every bulk layer of a
large packing sits at the minimum of H for its own fabric and stress, ρ_j being the equilibrium
form of paper Eq. (conneqn).  Three tests are built on the measured H_j; what each can show:

* **Periodic: dH/dx = 0** (this module, the statistics in :mod:`entropy.htests.constancy`).  A
  weighted least-squares slope dH/dx with its confidence interval (Student's t), and a χ² test
  of H_j against their weighted mean with one variance per grain pooled over the layers (a
  slope alone misses a U shape or a step); both must pass for ``consistent_with_zero``.  The
  errors come from split halves of the packings (``errors="split"``, the default: H_j estimated
  afresh on both halves of random splits) or from the delete-one-packing jackknife
  (``errors="jackknife"``), which overstates the variance of the k-NN H_j and so loses power
  (docs/physics.md §10).  On an ensemble of periodic
  packings the expected H_j is the *same at every x by translation symmetry*, whatever the
  theorem says: a pass there shows only that the error bars are calibrated, never that the
  theorem holds.  It fails on a built change of preparation along x (two differently prepared
  halves), so it can detect a real change of H.
* **Walls: the wall profile** (:mod:`entropy.htests.walls`).  H_j against the distance from the
  nearest wall, both walls (and optionally both axes) folded together, the near-wall ranks tested
  against the bulk value (a test that flat bulk layers cannot dilute), an exponential profile fit
  and where the profile reaches the bulk.  It shows whether and over what distance a wall changes
  H; not whether the changed layers are at their fabric's minimum.
* **Layer by layer: H_j − H_theory,j** (:mod:`entropy.htests.layers`).  The recursion solved for
  each layer's own fabric, its H estimated by the same estimator at the layer's sample size, and a
  χ² and largest-|z| test of the differences.  This is the test with the theorem's content: it
  can fail in a layer whose ρ_j is not the equilibrium form, on periodic, walled and gradient
  ensembles alike.

Under gravity (walled packings, g along −y; docs/physics.md §10.1) the same tests run, and the
check states how the load changes along the axis (``load_change``: the growth of W_j from the
top line to the bottom one, relative to the top, mean and standard error over the packings).
Along y the Cartesian load W_j is not conserved — it grows by the weight above the line — so the
premise of the paper's theorem (a load conserved from layer to layer, paper Sec. II A) fails:
a dH/dy ≠ 0 there is neither a violation nor a confirmation of the theorem, only a measurement
of how H follows the growing load.  Across gravity (lines x = x_j) W_j stays conserved and the
tests mean what they mean for walled packings without gravity.

Layers used in the tests are spaced at least one largest diameter apart, so that no grain belongs
to two of them: the χ² then adds terms that share no grains (their forces are still weakly
correlated through the network: ``ConstancyTest.neighbor_corr`` measures it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from entropy._inputs import first_and_rest as _first_and_rest
from entropy.htests.constancy import ConstancyTest, constancy_test
from entropy.recursion.solver import RecursionResult
from stats.h.pooled import SPLITS_REFUSED
from packing.validation import InputError, choice, integer

#: significance level of both tests (see the module docstring)
ALPHA = 0.01
#: fewest packings (jackknife groups) for the tests: the slope's error is a jackknife on G − 1
#: degrees of freedom, and with 4 its 99 % t quantile is already 4.6 (entropy.htests.constancy; the
#: pooled chi^2 would hold its level with 3, tests/test_constancy.py)
MIN_PACKINGS = 5
#: random splits of the packings into halves behind the default errors (``errors="split"``):
#: with 10 packings their variance has ν = 7.6 degrees of freedom per layer (9 with all 126
#: splits), and each split costs two estimates per layer on half the grains
SPLITS = 32
#: the ways ``check_htheorem`` finds the errors of the dH/dx tests
ERRORS = ("split", "jackknife")
#: most jackknife groups of the wall profile's layers (one per packing up to this): its Hotelling
#: test on 3 near-wall ranks has power 0.83 against a 3.5-sigma wall line with 20 groups and
#: 0.68 with 10 (tests/test_htests.py)
WALL_GROUPS = 20


def spaced_layers(x, spacing, period=None) -> np.ndarray:
    """Indices of a subset of sorted positions ``x`` at least ``spacing`` apart (greedy from the
    first; with ``period`` also across the periodic seam)."""
    x = np.asarray(x, dtype=float)
    keep = []
    for k in np.argsort(x, kind="stable"):
        if not keep or x[k] - x[keep[-1]] >= spacing:
            keep.append(int(k))
    if period is not None and len(keep) > 1 and x[keep[0]] + period - x[keep[-1]] < spacing:
        keep.pop()
    return np.array(keep, dtype=np.int64)


# ------------------------------------------------------------------------------------------------
# the check on packings
# ------------------------------------------------------------------------------------------------

#: what each check can show, printed with its result (module docstring)
SCOPE = {
    "periodic": "periodic ensembles have the same expected H_j at every x by translation "
                "symmetry: a pass shows only that the error bars are calibrated, not that the "
                "theorem holds",
    "walls": "the wall profile shows whether and how far a wall changes H_j, not whether the "
             "changed layers sit at their own fabric's minimum",
    "theory": "H_j - H_theory,j with the theory solved for each layer's own fabric: the test "
              "with the theorem's content (fails where rho_j is not the equilibrium form, or "
              "where the recursion's closure misses the packings' correlations)",
    "gravity": "along gravity the load W_j grows by the weight above each line, so the paper's "
               "conservation premise does not hold: dH/dy is measured, not predicted to be 0; "
               "across gravity W_j is conserved and the tests keep their meaning",
}


@dataclasses.dataclass(frozen=True)
class HCheck:
    """The H-theorem checks on an ensemble (module docstring; docs/physics.md §10).

    Attributes
    ----------
    layers : stats.LayerEntropy
        H_j of every layer with its jackknife error, pooled over the packings (and, with
        ``errors="split"``, the H_j of both halves of every split).
    bulk : ConstancyTest
        The dH/dx = 0 test on the bulk layers (more than ``bulk_distance`` from every wall),
        with the errors ``errors``; ``bulk.method``, ``bulk.variance_ratio`` (the split halves'
        variance over the jackknife's) and its ``variance_ratio_dof``, ``bulk.slope_dof`` and
        ``bulk.variance_dof`` say how they were found.  Periodic: it can only show calibrated
        error bars (``SCOPE``).
    boundary_x, boundary_h, boundary_err : ndarray
        The layers next to walls (empty for periodic packings), shown separately.
    with_boundary : ConstancyTest or None
        The same test on all layers, boundary included (walls only).  A χ² over all layers
        dilutes a change confined to the layers next to the walls (measured: p = 0.04 over 53
        layers of 20 walled packings whose wall layers differ by 5σ); ``wall`` is the test
        for that.
    wall : entropy.htests.walls.WallProfile or None
        The folded wall profile and its near-wall test (walled ensembles).
    theory : entropy.htests.layers.LayerTheory or None
        The layer-by-layer comparison with the own-fabric theory (``theory=True``).
    h_recursion, h_recursion_err : float
        H of a recursion solution supplied by the caller (NaN if none): the theorem says the bulk
        sits at the minimum of H for its fabric.  The isotropic solution's fabric (sampled flat
        above θ_min = π/3, then weighted by each set's partition function, so not flat) is not a
        packing's, and its closed-form H carries none of the k-NN bias of the measured one, so
        the two numbers are shown side by side, not equated (for a like-for-like difference see
        :func:`entropy.theory_entropy` and ``theory=True``).
    """

    layers: object
    bulk: ConstancyTest
    boundary_x: np.ndarray
    boundary_h: np.ndarray
    boundary_err: np.ndarray
    with_boundary: ConstancyTest | None
    h_recursion: float
    h_recursion_err: float
    n_packings: int
    spacing: float
    notes: tuple = ()
    wall: object = None
    theory: object = None
    periodic: bool = True
    #: g along −y of the packings (0 without gravity)
    gravity: float = 0.0
    #: (W_first − W_last) / W_last over the lines along the axis (along y: bottom against top),
    #: mean over the packings and its standard error (NaN without gravity; ~1e-16 across
    #: gravity, where W_j is conserved)
    load_change: float = math.nan
    load_change_err: float = math.nan
    #: how the errors of the dH/dx tests were found: "split" or "jackknife" (the jackknife also
    #: when ``errors="split"`` was asked for but fewer than 3 bulk layers could be split; the
    #: notes then say so)
    errors: str = "split"

    @property
    def consistent_with_zero(self) -> bool:
        return self.bulk.consistent_with_zero

    def summary(self) -> dict:
        b = self.bulk
        out = dict(
            slope=b.slope, slope_err=b.slope_err, slope_ci=list(b.slope_ci),
            slope_dof=b.slope_dof, errors=b.method, n_groups=b.n_groups,
            n_splits=b.n_splits, split_dof=b.split_dof, kappa=b.kappa,
            variance_ratio=b.variance_ratio, variance_ratio_dof=b.variance_ratio_dof,
            constancy_chi2=b.chi2, constancy_dof=b.dof, constancy_pvalue=b.pvalue,
            constancy_variance_dof=b.variance_dof, common_share=b.common_share,
            neighbor_corr=b.neighbor_corr,
            consistent_with_zero=b.consistent_with_zero, alpha=b.alpha,
            n_packings=self.n_packings, n_layers=int(b.x.size), spacing=self.spacing,
            x=b.x.tolist(), H=b.h.tolist(), H_err=b.h_err.tolist(), H_mean=b.mean,
            H_mean_err=b.mean_err, H_recursion=self.h_recursion,
            H_recursion_err=self.h_recursion_err,
            boundary=dict(x=self.boundary_x.tolist(), H=self.boundary_h.tolist(),
                          H_err=self.boundary_err.tolist()),
            notes=list(self.notes), periodic=self.periodic,
            scope={k: t for k, t in SCOPE.items() if k != "gravity" or self.gravity > 0},
            gravity=self.gravity, load_change=self.load_change,
            load_change_err=self.load_change_err,
        )
        if self.wall is not None:
            out["wall"] = self.wall.summary()
        if self.theory is not None:
            out["theory"] = self.theory.summary()
        if self.with_boundary is not None:
            w = self.with_boundary
            out["with_boundary"] = dict(slope=w.slope, slope_ci=list(w.slope_ci),
                                        constancy_pvalue=w.pvalue,
                                        consistent_with_zero=w.consistent_with_zero)
        return out


def _other(axis):
    return "y" if axis == "x" else "x"


def check_htheorem(packings, *, axis="x", n_layers=None, bulk=4.0, spacing=None,
                   recursion=None, alpha=ALPHA, wall_axes=None, near=4.0, theory=False,
                   theory_options=None, errors="split", splits=SPLITS,
                   **layer_options) -> HCheck:
    """H_j across layers of an ensemble and the H-theorem tests (module docstring).

    Parameters
    ----------
    packings : iterable
        Packings (or files / folders of them), networks, ForceSolutions or (network, forces)
        pairs.  At least ``MIN_PACKINGS`` (5) for error bars the tests can trust; 10 or more is
        better.
    axis : {"x", "y"}
    n_layers : int, optional
        Lines across the box; default one per ``spacing`` so that no grain is in two layers.
    bulk : float
        Bulk layers of the dH/dx test lie more than ``bulk`` small diameters from every wall
        (paper: 4).  The wall profile and the theory comparison use every grain.
    spacing : float, optional
        Smallest distance between tested layers; default the largest disk diameter.
    recursion : entropy.RecursionResult, optional
        Its H is reported beside the measured one.
    alpha : float
        Level of every test.
    wall_axes : sequence of {"x", "y"}, optional
        Walled ensembles: the axes whose walls are folded into the wall profile (default
        ``(axis,)``; ``("x", "y")`` doubles the lines per rank).
    near : float
        Ranks of the wall profile closer than this to the wall enter its near-wall test
        (small diameters).
    theory : bool
        Also compare every layer with the theory solved for its own fabric
        (:func:`entropy.htests.layers.layer_theory`; a recursion per layer, seconds each).
    theory_options : dict, optional
        Passed to :func:`entropy.htests.layers.layer_theory` (slab, recursion_samples,
        replicates, min_grains, seed, calibrate, beta).
    errors : {"split", "jackknife"}
        How the dH/dx tests (the bulk test and ``with_boundary``) find their errors.
        ``"split"`` (default): H_j estimated afresh on both halves of ``splits`` random splits
        of the packings (docs/physics.md (10.7)–(10.9)); on periodic ensembles of 5, 6, 8
        and 10 packings both tests stay at or below their level, and at 1 % the check finds a built
        composition gradient in 90 % of ensembles of 10 packings, against 40 % with the
        jackknife (BENCHMARKS.md).
        ``"jackknife"``: the delete-one-packing jackknife (10.1)–(10.2), which overstates the
        variance of the k-NN H_j (conservative).  With ``"split"``, layers whose halves hold
        fewer than ``min_grains``/2 grains are left out of the tests; where fewer than 3 bulk
        layers remain, the tests take the jackknife errors (``HCheck.errors`` and the notes say
        so).  The per-layer ``layers.H_err``, the wall profile and the theory comparison keep
        the jackknife either way.
    splits : int
        Random splits into halves with ``errors="split"`` (>= 1; every distinct split when the
        packings have fewer; 2 estimates per layer each).
    **layer_options
        Passed to :func:`stats.layer_entropy` (coords, gap_min, k, n_groups, …).

    Returns
    -------
    HCheck

    Raises
    ------
    InputError
        Bad options, fewer than ``MIN_PACKINGS`` packings, fewer than 3 bulk layers with
        enough grains.
    """
    from entropy.htests.layers import layer_theory, pool_layers  # lazy: it imports us back

    splits, wall_axes = _check_options(alpha, recursion, axis, errors, splits, layer_options,
                                       wall_axes)
    theory_options = dict(theory_options or {})
    stream, periodic, lengths, spacing, n_layers = _geometry(packings, axis, spacing, n_layers,
                                                             several_passes=theory)
    L = lengths[axis]
    nsplit = splits if errors == "split" else 0
    le = _layer_entropy(stream, axis=axis, n_layers=n_layers, bulk=bulk, splits=nsplit,
                        layer_options=layer_options)
    notes = list(le.notes)
    gravity, load_change, load_change_err = _gravity(stream, periodic, axis, n_layers, notes)
    if le.n_groups < MIN_PACKINGS:
        raise InputError(f"the H check needs jackknife error bars from at least {MIN_PACKINGS} "
                         f"packings (groups), got {le.n_groups}: with fewer, the errors are too "
                         f"uncertain for the chi^2 test")
    keep, used = _tested_layers(le, errors, nsplit, spacing, L if periodic else None, notes)
    btest = _constancy(le, keep, alpha, splits=used == "split")
    if used == "split":
        notes.append(f"dH/dx errors from {btest.n_splits} splits of the {le.n_packings} "
                     f"packings into halves (nu = {btest.split_dof:.3g} per layer); their "
                     f"variance is {btest.variance_ratio:.2f} of the jackknife's")
    wtest = wall = None
    bx = bh = be = np.zeros(0)
    if not periodic:
        bx, bh, be, wtest, wall = _walls(stream, le, axis=axis, n_layers=n_layers, bulk=bulk,
                                         spacing=spacing, lengths=lengths, wall_axes=wall_axes,
                                         near=near, alpha=alpha, layer_options=layer_options,
                                         splits=nsplit)
    lt = None
    if theory:
        samples, _ = pool_layers(stream, axis=axis, n_layers=n_layers,
                                    bulk=None if not periodic else bulk,
                                    gap_min=le.gap_min, n_groups=le.n_groups, spacing=spacing)
        lt = layer_theory(samples, axis=axis, gap_min=le.gap_min, coords=le.coords,
                          alpha=alpha, **theory_options)
    if recursion is not None:
        hr, hre = float(recursion.h), float(recursion.h_err)
    else:
        hr, hre = math.nan, math.nan
    return HCheck(layers=le, bulk=btest, boundary_x=bx, boundary_h=bh,
                  boundary_err=be, with_boundary=wtest, h_recursion=hr,
                  h_recursion_err=hre, n_packings=le.n_packings, spacing=spacing,
                  notes=tuple(notes), wall=wall, theory=lt, periodic=periodic,
                  gravity=gravity, load_change=load_change, load_change_err=load_change_err,
                  errors=used)


def _check_options(alpha, recursion, axis, errors, splits, layer_options, wall_axes):
    """The checked (splits, wall_axes) of :func:`check_htheorem`; InputError on bad options."""
    if not 0 < alpha < 1:
        raise InputError(f"alpha must be in (0, 1), got {alpha!r}")
    if recursion is not None and not isinstance(recursion, RecursionResult):
        raise InputError(f"recursion must be an entropy.RecursionResult or None, got "
                         f"{type(recursion).__name__}")
    if axis not in ("x", "y"):
        raise InputError(f"axis must be 'x' or 'y', got {axis!r}")
    choice("errors", errors, ERRORS)
    splits = integer("splits", splits, minimum=1)
    if "splits" in layer_options:
        raise InputError("give the splits as check_htheorem(splits=...), not as a layer option")
    wall_axes = (axis,) if wall_axes is None else tuple(wall_axes)
    for a in wall_axes:
        if a not in ("x", "y"):
            raise InputError(f"wall_axes must hold 'x' or 'y', got {a!r}")
    if len(set(wall_axes)) != len(wall_axes) or not wall_axes:
        raise InputError(f"wall_axes must name each axis at most once, got {wall_axes!r}")
    return splits, wall_axes


def _geometry(packings, axis, spacing, n_layers, *, several_passes):
    """(stream, periodic, box lengths, spacing, n_layers) of the ensemble, from its first item;
    the stream is solved once into (network, forces) pairs where it is read more than once."""
    from entropy.htests.layers import _pairs  # lazy: it imports us back

    first, stream = _first_and_rest(packings)
    if isinstance(first, tuple):  # (network, forces)
        first = first[0]
    if not hasattr(first, "radii") and hasattr(first, "network"):  # a ForceSolution
        first = first.network
    radii = np.asarray(first.radii)
    box = tuple(first.box)
    lengths = {"x": float(box[0]), "y": float(box[1])}
    spacing = float(2.0 * radii.max()) if spacing is None else float(spacing)
    if not spacing > 0:
        raise InputError(f"spacing must be > 0, got {spacing!r}")
    if n_layers is None:
        n_layers = max(3, int(lengths[axis] // spacing))
    periodic = getattr(first, "boundary", "periodic") == "periodic"
    if not periodic or several_passes:
        stream = _pairs(stream)  # several passes: solve the forces once
    return stream, periodic, lengths, spacing, n_layers


def _layer_entropy(stream, *, axis, n_layers, bulk, splits, layer_options):
    """stats.layer_entropy of the stream, its refusal of too few packings for splits said in the
    H check's words."""
    import stats

    try:
        return stats.layer_entropy(stream, axis=axis, n_layers=n_layers, bulk=bulk,
                                   splits=splits, **layer_options)
    except InputError as exc:
        if splits and str(exc).startswith(SPLITS_REFUSED):
            raise InputError(f"the H check needs at least {MIN_PACKINGS} packings, "
                             f"{str(exc)[len(SPLITS_REFUSED):].strip(' ,')}: split halves of "
                             f"fewer hold too few grains for the split errors") from None
        raise


def _gravity(stream, periodic, axis, n_layers, notes):
    """(g, load change, its error) of a walled ensemble under gravity, with its note."""
    gravity, load_change, load_change_err = 0.0, math.nan, math.nan
    if not periodic:
        gravity = max(float(getattr(net, "gravity", 0.0)) for net, _ in stream)
    if gravity > 0:
        load_change, load_change_err = _load_change(stream, axis, n_layers)
        ends = "top line to the bottom one" if axis == "y" else "right line to the left one"
        notes.append(f"gravity g = {gravity:g} along -y: the load W_j changes by "
                     f"{load_change:+.4g} +- {load_change_err:.2g} of the {ends.split()[0]} "
                     f"line's load from the {ends} ({SCOPE['gravity']})")
    return gravity, load_change, load_change_err


def _tested_layers(le, errors, nsplit, spacing, period, notes):
    """(indices of the bulk layers the dH/dx tests take, the errors they use): split halves
    where at least 3 layers can be split, else the jackknife (with a note)."""
    x = le.x[le.layer]
    inbulk = le.bulk[le.layer]
    keep = _tested(x, inbulk, spacing, period)
    used = errors
    if nsplit:
        split_keep = _tested(x, inbulk & _splittable(le), spacing, period)
        if split_keep.size >= 3:
            keep = split_keep
        elif keep.size >= 3:
            used = "jackknife"
            notes.append(f"only {split_keep.size} bulk layers have split halves with enough "
                         f"grains (LayerEntropy.split_excluded): the dH/dx tests take the "
                         f"jackknife errors")
    if keep.size < 3:
        raise InputError(f"only {keep.size} bulk layers with enough Z = 4 grains: use more or "
                         f"larger packings (see LayerEntropy.excluded)")
    if used == "split" and le.split_excluded:
        notes.append(f"{len(le.split_excluded)} layers whose split halves hold too few grains "
                     f"left out of the dH/dx tests (LayerEntropy.split_excluded)")
    return keep, used



def _walls(stream, le, *, axis, n_layers, bulk, spacing, lengths, wall_axes, near, alpha,
           layer_options, splits=0):
    """The walled ensemble's boundary layers (x, H, error), the constancy test over every
    layer, and the wall profile with its near-wall test (:func:`entropy.wall_profile`)."""
    import stats
    from entropy.htests.walls import lines_of, wall_profile

    L = lengths[axis]
    # every grain, wall neighbours included; a line is a boundary layer when it lies within
    # ``bulk`` of a wall.  One jackknife group per packing (up to WALL_GROUPS): the near-wall
    # test estimates a covariance from the groups, and its power grows with their number
    wall_opts = dict(layer_options)
    wall_opts.setdefault("n_groups", max(2, min(len(stream), WALL_GROUPS)))
    la = stats.layer_entropy(stream, axis=axis, n_layers=n_layers, bulk=None, splits=splits,
                             **wall_opts)
    xa = la.x[la.layer]
    edge = np.minimum(xa, L - xa) <= (bulk or 0.0)
    allk = _tested(xa, _splittable(la), spacing, None)
    split = allk.size >= 3
    if not split:
        allk = _tested(xa, np.ones(xa.size, bool), spacing, None)
    wtest = _constancy(la, allk, alpha, splits=split) if allk.size >= 3 else None
    parts = []
    for a in wall_axes:
        if a == axis:
            lw = la
        else:
            na = max(3, int(lengths[a] // spacing))
            lw = stats.layer_entropy(stream, axis=a, n_layers=na, bulk=None, **wall_opts)
        rk, dd = lines_of(lw, lengths[a])
        parts.append((rk, dd, lw.H, lw.H_err, getattr(lw, "H_replicates", None)))
    reps = [p[4] for p in parts]
    # the jackknife replicates of every line (same packing groups on both axes) carry the
    # correlation between lines of one packing into the profile's errors
    reps = np.concatenate(reps) if all(r is not None for r in reps) else None
    wall = wall_profile(*(np.concatenate([p[i] for p in parts]) for i in range(4)),
                        near=near, alpha=alpha, n_packings=le.n_packings, axes=wall_axes,
                        replicates=reps)
    return xa[edge], la.H[edge], la.H_err[edge], wtest, wall


def _tested(x, usable, spacing, period):
    """Indices of the layers ``usable`` (bool over the included layers) at least ``spacing``
    apart (:func:`spaced_layers`)."""
    rows = np.flatnonzero(usable)
    return rows[spaced_layers(x[rows], spacing, period=period)]


def _splittable(le):
    """(n_valid,) bool: layers with split halves (all True without splits)."""
    if le.H_splits is None:
        return np.ones(le.layer.size, bool)
    return np.all(np.isfinite(le.H_splits), axis=(1, 2))


def _constancy(le, rows, alpha, splits=True):
    """(10.1)–(10.2) on the included layers ``rows`` of a LayerEntropy: errors from its split
    halves (10.7)–(10.9) where it has them and ``splits``, else from its jackknife replicates;
    weights from its grains per layer (entropy.htests.constancy)."""
    x = le.x[le.layer][rows]
    n = le.n_grains[le.layer][rows]
    reps = None if le.H_replicates is None else le.H_replicates[rows]
    if splits and le.H_splits is not None:
        return constancy_test(x, le.H[rows], replicates=reps, splits=le.H_splits[rows],
                              n_packings=le.n_packings, n=n, alpha=alpha)
    return constancy_test(x, le.H[rows], le.H_err[rows], replicates=reps,
                          n=None if reps is None else n, alpha=alpha)


def _load_change(pairs, axis, n_layers):
    """Mean and standard error over packings of (W_first − W_last)/W_last along the axis, the
    lines (j + ½) L/n_layers (first: lowest y or x; W from :func:`stats.layer_loads`)."""
    import stats

    rel = []
    for net, f in pairs:
        ly = stats.layer_loads(net, f, axis=axis, n_layers=n_layers)
        rel.append((ly.loads[0] - ly.loads[-1]) / ly.loads[-1])
    rel = np.asarray(rel)
    err = float(rel.std(ddof=1) / math.sqrt(rel.size)) if rel.size > 1 else math.nan
    return float(rel.mean()), err
