"""What ``converged`` means: the verdict on a jammed packing and the double-precision floor.

A packing is called converged only when it is a jammed packing (docs/physics.md §3, §4):

(a) **force balance resolved**: the largest out-of-balance force is well below the weakest
    contact force of the backbone, max_i |F_i| <= ``WEAK_FRACTION`` · f_min.  Below that no
    contact of the backbone is in doubt: a residual comparable to f_min could still open the
    weakest contact or close a near one, and the contact network (which the force solve and
    every statistic read) would not be the packing's.  Measured on converged periodic
    bidisperse packings (``jam`` defaults, p = 1e-4 and 1e-6; 8 seeds each at N = 256, 5 at
    N = 1024, 2 at N = 4096), f_min/⟨f⟩ is 1.6e-3 … 2.7e-2 at N = 256 (and one seed 3.2e-5),
    4.8e-4 … 6.3e-3 at N = 1024 and 1.1e-4 … 9.1e-4 at N = 4096; walled N = 256, p = 1e-4:
    4.8e-4 … 1.2e-2.  Its median follows f_min/⟨f⟩ ≈ 2/N (7e-3, 2e-3, 5e-4;
    ``TYPICAL_FMIN_N``).  At the default ftol = 1e-9 the bound holds with four decades or more
    to spare even for the outlier, so it binds only near the double-precision floor.  A tenth
    of f_min leaves the weakest contact's force resolved to ~10 % against the out-of-balance
    force on its disks.
(b) **pressure on target**: |p − p_t| <= ptol·p_t (each piston wall with two pistons); the
    FIRE kernel (or the bisection) checks this at its stopping point.
(c) **rigid backbone**: the Hessian of the protocol's energy has no negative and no floppy
    mode beyond the rattlers' (:func:`packing.hessian.stability`, docs/physics.md §4.2), and
    the excess contacts N_c − N_iso >= 0 with the protocol's count: N_iso = 2(N′ − 1) + 1 in a
    periodic box, 2N′ + 1 with walls at a fixed shape, 2N′ + 2 with two pistons
    (:func:`packing.contacts.isostatic_count`).  Where the contact rule's backbone is not the
    set of disks with a load-bearing contact, the Hessian decides which disks are rattlers
    (``Packing.contacts``).  Under
    gravity the zero-load rattler rule of :func:`packing.find_contacts` is wrong: a disk resting
    in a pocket on two contacts is held by its weight, yet has fewer than three contacts; the
    rule then strips whole packings down to no backbone (measured, N = 128, g = 1e-4,
    p_t = 1e-4: all 128 disks "rattlers" for each of 3 seeds).  With gravity the count uses the
    packing's own rule, :mod:`packing.rattlers` (a disk is held when a non-negative set of its
    contact forces balances its weight), through ``p.contacts``.

The status is a :class:`JamStatus` (``Packing.status``) beside its message in words
(``Packing.message``).
"""

from __future__ import annotations

import enum
import math

import numpy as np


#: max|F| must stay below this fraction of the weakest backbone contact force (see (a) above)
WEAK_FRACTION = 0.1
#: the prediction of :func:`predicted_floor` is this many times above the floor FIRE can actually
#: reach, at most (measured at N = 1024: 8e-9 reached at p = 1e-6 against 2.9e-8 predicted,
#: 1e-7 at p = 1e-7 against 2.9e-7): an ftol is reported as out of reach only below
#: predicted / FLOOR_MARGIN
FLOOR_MARGIN = 10.0
#: a jam whose predicted floor is above this fraction of the bound is near the limit: some seeds
#: fail there (benchmarks/floor.py, 3 seeds: one failed, not rigid, at floor/bound = 0.14 for
#: N = 1024, p = 1e-9 and at 0.11 for N = 4096, p = 1e-8; none failed at <= 0.017; ratios with
#: the virial ⟨f⟩ of :func:`predicted_mean_force`, measured under the scaled harmonic law)
NEAR_FLOOR = 0.1
#: median weakest backbone contact force, f_min/⟨f⟩ ≈ TYPICAL_FMIN_N / N (measured, see (a));
#: used only to predict, before a run, the lowest pressure double precision can resolve
TYPICAL_FMIN_N = 2.0
#: a ``double-double`` scene below its start pressure is jammed by FIRE at DD_START times the
#: lowest pressure double precision resolves (every seed of the floor table converged there:
#: 1e-8 at N = 1024, 1e-7 at 4096) and then decompressed (:func:`packing.decompress`)
DD_START = 100.0
#: the box, a double, sets a decompressed packing's pressure to about DD_PRESSURE_ROUNDING ε/p_t
#: of itself (measured at most 0.35 ε/p_t at p_t = 1e-11 and 1e-12, N = 256 … 4096:
#: benchmarks/decompression.py)
DD_PRESSURE_ROUNDING = 0.5


class FloorWarning(RuntimeWarning):
    """A jam asked for more than double precision is predicted to resolve (p_t or ftol too low).

    Issued before the work by :func:`packing.jam` and :func:`packing.ensemble`; the work goes on.
    """


class JamStatus(enum.Enum):
    """How a jam ended (``Packing.status``; ``Packing.message`` says it in words).

    Only ``CONVERGED`` is a jammed packing (``Packing.converged``).  The values are what packing
    files store (``jam_status`` in their metadata).
    """

    #: force and pressure tolerances met, residual well below f_min, backbone rigid
    CONVERGED = "converged"
    #: the FIRE step cap (``max_steps``) was reached first
    STEP_CAP = "step_cap"
    #: no progress within the stall window, above the double-precision floor
    STAGNATED = "stagnated"
    #: stalled at the double-precision floor, ftol out of reach
    FLOOR = "floor"
    #: non-finite forces or box
    NONFINITE = "nonfinite"
    #: too many uphill FIRE steps
    UPHILL = "uphill"
    #: the fixed-box state has no overlaps left (bisection stage)
    UNJAMMED = "unjammed"
    #: the O'Hern bisection did not bracket p_t
    BISECTION = "bisection"
    #: tolerances met but max|F| is not well below the weakest contact force: condition (a)
    RESIDUAL = "residual"
    #: the pressure is off target: condition (b)
    PRESSURE = "pressure"
    #: ``precision="double-double"``: the decompression from the FIRE stage's pressure did not
    #: reach p_t (:class:`packing.DecompressStatus`, in the message)
    DECOMPRESSION = "decompression"
    #: tolerances met but the backbone has fewer contacts than the isostatic count: condition (c)
    NOT_RIGID = "not_rigid"
    #: two pistons at σ_xx ≠ σ_yy deformed the container by more than FLOW_FACTOR: the
    #: packing flowed under a stress ratio it does not hold
    FLOWED = "flowed"
    #: made elsewhere (``Packing.from_arrays``): nothing is known about how it was minimised
    IMPORTED = "imported"
    #: not converged, for a reason an older file records only as text
    OTHER = "other"


def double_precision_floor(L, mean_force) -> float:
    """Smallest attainable max|F| / ⟨f⟩ from rounding alone.

    A position of magnitude ~L carries an absolute rounding error ~ε_mach·L; an overlap δ is
    the difference of two such numbers, so each contact force carries an absolute error of
    order 4·ε_mach·L times the contact stiffness df/dδ (1/σ² … 1/σ for the harmonic laws, of
    order 1 with σ ≈ 1; a few contacts summed per disk).  Relative to the mean force this is the
    floor below which ``ftol`` cannot be met (docs/physics.md §3: overlaps near 1e-16/p
    relative).

    Parameters
    ----------
    L : sequence of float
        Box lengths (L_x, L_y) in small diameters.
    mean_force : float
        Mean contact force ⟨f⟩ (ε = 1 units).
    """
    if not mean_force > 0:
        return math.inf
    return 4.0 * np.finfo(float).eps * float(max(L)) / float(mean_force)


def _predicted_diameters(scene) -> np.ndarray:
    """Representative diameters of the scene's mixture (small diameter 1), without its seed."""
    diam = np.where(np.arange(scene.n) < scene.n // 2, 1.0, scene.ratio)
    if scene.dispersity == "monodisperse":
        diam = np.ones(scene.n)
    elif scene.dispersity == "polydisperse":
        diam = np.full(scene.n, 1.0 + scene.spread)
    return diam / diam.min()


def predicted_box(scene):
    """(L_x, L_y) the scene's box will have near jamming (φ ≈ 0.84), before any run."""
    from packing.scene import box_for

    return box_for(_predicted_diameters(scene), 0.84, scene.aspect)


def predicted_mean_force(scene, pressure=None) -> float:
    """⟨f⟩ a packing of ``scene`` will have at pressure p, before any run (docs/physics.md
    Eq. 3.8).

    From the virial pressure p = (1/2V) Σ_c f_c d_c (Eq. 1.3): with N_c ≈ 2N contacts
    (the isostatic count, rattlers neglected) of mean length d_c ≈ ⟨D⟩ (the mean disk diameter,
    for contacts between disks drawn at random from the mixture), ⟨f⟩ ≈ p V / (N ⟨D⟩), V the
    box area near jamming (:func:`predicted_box`).  Bidisperse 1:1.4: ⟨f⟩ ≈ 1.15 p, against
    1.17 p measured (N = 1024, harmonic) and 1.10 … 1.17 p (N = 256, harmonic and Hertz); it
    holds for either contact law, since the virial relation does not involve the law.
    """
    p = scene.pressure if pressure is None else pressure
    diam = _predicted_diameters(scene)
    Lx, Ly = predicted_box(scene)
    return float(p * Lx * Ly / (scene.n * float(np.mean(diam))))


def predicted_floor(scene, pressure=None) -> float:
    """The double-precision floor of max|F|/⟨f⟩ predicted before a run.

    :func:`double_precision_floor` of :func:`predicted_box` with ⟨f⟩ from the virial relation
    (:func:`predicted_mean_force`, ≈ 1.15 p_t on the default mixture).  It is the level a run
    cannot go below; the default ftol is raised to it.
    """
    return double_precision_floor(predicted_box(scene), predicted_mean_force(scene, pressure))


def residual_bound(n) -> float:
    """The residual max|F|/⟨f⟩ a typical packing of n disks must reach: WEAK_FRACTION·2/N.

    The verdict itself (:func:`verdict`) uses each packing's own f_min; this is its median,
    for predictions made before the work.
    """
    return WEAK_FRACTION * min(1.0, TYPICAL_FMIN_N / max(int(n), 1))


def lowest_pressure(scene) -> float:
    """Lowest p_t at which the predicted floor meets :func:`residual_bound` (N, box, dispersity
    of ``scene``).  The floor scales as 1/p_t, so p_low = p_t · floor(p_t) / bound."""
    return scene.pressure * predicted_floor(scene) / residual_bound(scene.n)


def dd_start_pressure(scene) -> float:
    """Where FIRE jams a ``precision="double-double"`` scene before the decompression:
    max(p_t, DD_START × :func:`lowest_pressure`)."""
    return max(scene.pressure, DD_START * lowest_pressure(scene))


def fire_scene(scene):
    """The scene FIRE jams: ``scene`` itself, or for a ``double-double`` scene below
    :func:`dd_start_pressure` the same scene at that pressure in double (it is then
    decompressed to p_t)."""
    if scene.precision == "double-double" and scene.pressure < dd_start_pressure(scene):
        return scene.replace(pressure=dd_start_pressure(scene), precision="double")
    return scene


def dd_lowest_pressure(ptol) -> float:
    """Lowest p_t a decompression in double-double holds to |p/p_t − 1| <= ptol: the box is a
    double, and its rounding moves p by about DD_PRESSURE_ROUNDING ε/p_t of itself (an
    overlap δ ~ p_t σ changes by ε σ when L changes by ε L)."""
    return DD_PRESSURE_ROUNDING * float(np.finfo(float).eps) / float(ptol)


def check_resolvable(scene) -> None:
    """Refuse (InputError) a p_t so low that rounding alone exceeds the mean contact force.

    There the predicted floor of max|F|/⟨f⟩ is >= 1: no force tolerance below 1 (which
    :func:`packing.jam` requires) can be met, so no run is started.  Above that the jam goes on
    with a :class:`FloorWarning` (see :func:`floor_warnings`).
    """
    from packing.validation import InputError

    floor = predicted_floor(scene)
    if floor >= 1.0:
        raise InputError(
            f"pressure {scene.pressure:.3g} is far below what double precision resolves for "
            f"N = {scene.n} in this box: rounding alone leaves max|F|/<f> ~{floor:.1g}; the "
            f"lowest pressure giving converged packings is predicted ~{lowest_pressure(scene):.0e}")


def floor_warnings(scene, ftol, *, ftol_given, ptol=1e-4) -> list[str]:
    """One-line warnings for a jam that the double-precision floor will likely defeat.

    Parameters
    ----------
    scene : Scene
    ftol : float
        The force tolerance the jam will use.
    ftol_given : bool
        Whether the caller chose ``ftol`` (only then is an ftol below the floor reported: below
        :func:`predicted_floor` / ``FLOOR_MARGIN``, since the prediction errs high).
    ptol : float
        The pressure tolerance (a ``double-double`` scene: below :func:`dd_lowest_pressure`
        the box in double cannot hold p_t to it).

    A ``double-double`` scene is warned of for its FIRE stage (:func:`fire_scene`) and for the
    box's rounding, not for the floor of double precision at p_t.
    """
    if scene.precision == "double-double":
        out = floor_warnings(fire_scene(scene).replace(precision="double"), ftol,
                             ftol_given=ftol_given)
        low = dd_lowest_pressure(ptol)
        if scene.pressure < low:
            out.append(
                f"p_t = {scene.pressure:.3g} is below the lowest pressure a decompression in "
                f"double-double holds to ptol = {ptol:g} (~{low:.1g}: the box is a double, and "
                f"its rounding moves p by ~{DD_PRESSURE_ROUNDING:g} eps/p_t); expect "
                f"converged=False (pressure)")
        return out
    out = []
    floor = predicted_floor(scene)
    bound = residual_bound(scene.n)
    low = lowest_pressure(scene)
    if floor > bound:
        out.append(
            f"p_t = {scene.pressure:.3g} is below the lowest pressure double precision resolves "
            f"for N = {scene.n} in this box (~{low:.1g}: rounding leaves max|F|/<f> "
            f"~{floor:.1e}, above the bound ~{bound:.0e} = {WEAK_FRACTION:g} x the typical "
            f"weakest contact force); expect converged=False")
    elif floor > NEAR_FLOOR * bound:
        out.append(
            f"p_t = {scene.pressure:.3g} is within a decade of the lowest pressure double "
            f"precision resolves for N = {scene.n} in this box (~{low:.1g}); near it some seeds "
            f"come back converged=False (not rigid); all seeds measured at 10x that (~"
            f"{low / NEAR_FLOOR:.0g}) or more converged")
    if ftol_given and ftol < floor / FLOOR_MARGIN:
        out.append(
            f"ftol = {ftol:.3g} is below the double-precision floor for N = {scene.n} at "
            f"p_t = {scene.pressure:.3g} (predicted ~{floor:.1e}, reachable down to about "
            f"{floor / FLOOR_MARGIN:.0e}); the run will likely stop as stagnated at the floor "
            f"(converged=False)")
    return out


# -- rigidity -------------------------------------------------------------------------------
def rigidity(p) -> dict:
    """The counts of condition (c) for a packing ``p`` over the backbone of ``p.contacts`` (the
    contact rule of its scene, or the Hessian's rattlers where they differ) and against the
    isostatic count of its protocol (:func:`packing.contacts.isostatic_count`).

    Returns
    -------
    dict
        ``n_backbone`` (N′), ``n_contacts`` (N_c), ``isostatic`` (N_iso), ``excess``
        (N_c − N_iso), ``rule`` ("zero load", "gravity" or "hessian") and the ``rattler`` mask.
    """
    c = p.contacts
    return dict(n_backbone=c.n_backbone, n_contacts=c.n_contacts, isostatic=c.isostatic_count,
                excess=c.excess, rule=c.rattler_rule, rattler=c.rattler)


def weakest_contact(p, rattler) -> float:
    """f_min: the smallest contact force among contacts between held disks (and walls).

    Forces from the overlaps by the packing's contact law (``Packing.law_forces``, σ = r_a + r_b,
    the diameter 2r for a wall), as the FIRE kernel computes them; NaN when the backbone has no
    contact.
    """
    c = p.contacts
    bb = ~rattler[c.a] & ((c.b < 0) | ~rattler[np.maximum(c.b, 0)])
    if not np.any(bb):
        return math.nan
    return float(np.min(p.law_forces()[bb]))


#: largest change of the container's aspect L_x/L_y (as a factor either way) a packing under two
#: pistons at σ_xx ≠ σ_yy may show and still count as jammed at that stress: the packings that
#: hold their stress ratio deform by less than 2, those that flow end as strips a few diameters
#: thick, deformed by 70 or more (BENCHMARKS.md, "Walled packings under a chosen stress").
FLOW_FACTOR = 4.0


def _flowed(p) -> str:
    """The FLOWED message of a packing whose pistons deformed the container beyond
    FLOW_FACTOR, or '' (isotropic scenes and packings without a scene never flow)."""
    scene = p.scene
    if scene is None or scene.stress_ratio == 1.0:
        return ""
    aspect = float(p.box.Lx / p.box.Ly)
    factor = math.exp(abs(math.log(aspect / scene.aspect)))
    if factor <= FLOW_FACTOR:
        return ""
    return (f"flowed: the pistons at sigma_yy/sigma_xx = {scene.stress_ratio:g} deformed the "
            f"container from aspect {scene.aspect:g} to {aspect:.3g} (a factor {factor:.3g} > "
            f"{FLOW_FACTOR:g}): a frictionless packing does not hold this stress ratio (it "
            f"yields near 1.3; docs/physics.md section 3)")


def verdict(p, mean_force) -> tuple[JamStatus, str]:
    """Judge a packing whose minimisation met its tolerances: (a) residual, (c) rigidity, and
    under two pistons at σ_xx ≠ σ_yy whether it flowed (:data:`FLOW_FACTOR`).

    Parameters
    ----------
    p : Packing
        The minimised packing (its ``residual`` is max|F|/⟨f⟩).
    mean_force : float
        ⟨f⟩ the residual is relative to (the FIRE kernel's mean contact force).

    Returns
    -------
    (JamStatus, str)
        ``CONVERGED`` and "converged", or the failed condition (``NOT_RIGID`` before
        ``RESIDUAL`` when both fail) with a message that says by how much.
    """
    flowed = _flowed(p)
    if flowed:
        return JamStatus.FLOWED, flowed
    rig = rigidity(p)
    stab = p.stability()
    gravity = ", gravity-aware rattlers" if rig["rule"] == "gravity" else ""
    if rig["n_backbone"] == 0:
        fails = [(JamStatus.NOT_RIGID, f"not rigid: no backbone (every disk a rattler{gravity})")]
    else:
        fails = []
        if not stab.stable:
            fails.append((JamStatus.NOT_RIGID, f"not rigid: {stab.message}"))
        if rig["excess"] < 0:
            fails.append((JamStatus.NOT_RIGID,
                          f"not rigid: {-rig['excess']} contact(s) short of the isostatic count "
                          f"(N_c = {rig['n_contacts']} < {rig['isostatic']} for "
                          f"N' = {rig['n_backbone']}{gravity})"))
        fmin = weakest_contact(p, rig["rattler"])
        fmax = p.residual * mean_force
        if not fmax <= WEAK_FRACTION * fmin:
            fails.append((JamStatus.RESIDUAL,
                          f"residual not resolved: max|F| = {p.residual:.2e} <f> is "
                          f"{fmax / fmin if fmin > 0 else math.inf:.2g} x the weakest backbone "
                          f"contact force (f_min = {fmin / mean_force:.2e} <f>; bound "
                          f"{WEAK_FRACTION:g} x f_min)"))
    if not fails:
        if rig["rule"] == "hessian":  # the contact rule and the Hessian disagreed: say so
            return JamStatus.CONVERGED, f"converged ({stab.message})"
        return JamStatus.CONVERGED, "converged"
    msg = "; ".join(m for _, m in fails)
    floor = double_precision_floor(tuple(p.box), mean_force)
    if floor > 0.1 * p.residual:
        msg += f" (double-precision floor here ~{floor:.1e} <f>"
        if p.scene is not None:
            msg += (f"; lowest pressure resolved at N = {p.n} predicted "
                    f"~{lowest_pressure(p.scene):.0e}")
        msg += ")"
    return fails[0][0], msg


def mean_contact_force(p) -> float:
    """⟨f⟩ over the overlapping contacts of ``p`` from its geometry (as the FIRE kernel averages
    it: disk pairs and disk–wall contacts, rattlers included)."""
    f = p.law_forces()[p.contacts.overlap > 0]
    if f.size == 0:
        return math.nan
    return float(np.mean(f))


#: the messages of the FIRE kernel's and the bisection's statuses (files written before the
#: status enum carry only these)
_TEXT = {
    "step cap reached": JamStatus.STEP_CAP,
    "stagnated": JamStatus.STAGNATED,
    "non-finite forces or box": JamStatus.NONFINITE,
    "too many uphill FIRE steps": JamStatus.UPHILL,
    "unjammed": JamStatus.UNJAMMED,
    "imported": JamStatus.IMPORTED,
}


def status_from_text(status: str, converged: bool) -> JamStatus:
    """The :class:`JamStatus` of a file written before the enum existed (message only).

    A file that says ``converged`` is judged again by :func:`verdict` where it is loaded
    (:func:`packing.io.load_packing`); this maps the other messages.
    """
    if converged:
        return JamStatus.CONVERGED
    if status.startswith("stagnated at the double-precision floor"):
        return JamStatus.FLOOR
    if status.startswith("bisection"):
        return JamStatus.BISECTION
    return _TEXT.get(status, JamStatus.OTHER)
