"""Jam a :class:`~packing.Scene` into a :class:`~packing.Packing` (docs/physics.md §3).

Three protocols share one FIRE 2.0 kernel (:func:`packing._kernels.fire_run`):

``enthalpy`` (default)
    FIRE on H = U + p_t·V with the box scale as an extra degree of freedom (periodic: one common
    log scale of L_x and L_y at fixed aspect; walls: the two wall positions x = L_x and y = L_y as
    pistons, the walls at x = 0 and y = 0 fixed).  Reaches p_t in one minimisation.
``bisection``
    O'Hern et al. (PRE 68, 011306, 2003): minimise U at fixed φ, compress while p < p_t and
    decompress while p > p_t, halving the step in log φ at each reversal, until
    |p − p_t| <= ptol·p_t.  The cross-check of ``enthalpy``.
``grow``
    Inflate the disks in a container of fixed shape (one common scale of all lengths), as the
    simulation of the paper did (rigid walls, no gravity).  In reduced units growing the disks
    at fixed box and growing the box at fixed disks are the same motion; what differs from
    ``enthalpy`` with walls is that the container keeps its shape, so the two wall loads may
    differ and only their mean equals p_t.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import numba
import numpy as np

from packing import _kernels as K
from packing import validation as v
from packing.polishing import _NewtonPlan, _Polisher
from packing.units import force_unit, pressure_unit, unit_scene
from packing.convergence import (FloorWarning, JamStatus, check_resolvable, fire_scene,
                                  double_precision_floor, floor_warnings, predicted_floor,
                                  status_from_text, verdict)
from packing.scene import Scene, box_for
from packing.decompression import (_ABOVE, RUNGS_PER_DECADE, DecompressStatus,
                                   _settle_fire_stop, decompress)
from packing.hessian import unstable_direction
from packing.fire import (UNJAM_ENERGY, fire_parameters, fire_units, form_settings,
                          resolve_integrator)
from packing.timestep import stage_fire

#: pressure ladder (see _ladder): first stage and the force tolerance of intermediate stages
LADDER_START = 1e-3
LADDER_FTOL = 1e-4
STATUS_TEXT = {
    K.CONVERGED: "converged",
    K.MAX_STEPS: "step cap reached",
    K.STAGNATED: "stagnated",
    K.NONFINITE: "non-finite forces or box",
    K.UPHILL: "too many uphill FIRE steps",
    K.UNJAMMED: "unjammed",
}


@dataclasses.dataclass(frozen=True)
class _Run:
    """Outcome of one FIRE minimisation (internal)."""

    s: np.ndarray
    L: np.ndarray
    status: int
    steps: int
    out: np.ndarray
    rebuilds: int
    newton: tuple = ()  # NewtonResult of each polish tried (packing.newton)


def ladder_start(diameter, contact_law) -> float:
    """The pressure ladder's first stage, ``LADDER_START`` in :func:`pressure_unit`: the same
    dimensionless pressure in any length unit (:func:`packing.fire.fire_units`)."""
    return LADDER_START * pressure_unit(diameter, contact_law)


def _fire(s, L, rad, *, periodic, scale_mode, scene, pressure, ftol, ptol, max_steps, stall,
          fire, progress_cb=None, parallel=False, polish=None, stages=None):
    """One FIRE minimisation from (s, L); appends its :class:`packing.packing.JamStage` to
    ``stages`` when given."""
    t0 = time.perf_counter()
    n = s.shape[0]
    # Work in a spatially sorted order (cells of about one large diameter, rows within a
    # column of cells by y): neighbours sit close in memory, which makes the force loop
    # cache-friendly at large N.  The order is a pure function of the input, so runs stay
    # bitwise reproducible; results are put back in the caller's order at the end.
    order = _spatial_order(s, L, float(2.0 * rad.max()))
    s = np.ascontiguousarray(s[order])
    rad = np.ascontiguousarray(rad[order])
    ipar, fpar = fire_parameters(periodic=periodic, scale_mode=scale_mode,
                                 contact_law=scene.contact_law, gravity=scene.gravity,
                                 pressure=pressure, ftol=ftol, ptol=ptol, max_steps=max_steps,
                                 stall=stall, fire=fire, parallel=parallel,
                                 unjam_energy=fire.get("unjam_energy", UNJAM_ENERGY))
    dt0 = fire["dt0"]
    istate = np.zeros(K.N_ISTATE, dtype=np.int64)
    fstate = np.array([dt0, fire["alpha_start"], np.inf, np.inf])
    out = np.zeros(K.N_OUT)
    vel = np.zeros_like(s)
    vb = np.zeros(2)
    F = np.zeros_like(s)
    Fb = np.zeros(2)
    s_ref = np.empty_like(s)
    L_ref = np.empty(2)
    nl = np.empty((12 * n + 64, 4), dtype=np.int64)
    while True:
        status = K.fire_run(s, L, rad, vel, vb, F, Fb, nl, s_ref, L_ref, ipar, fpar, istate,
                            fstate, out)
        if status == K.NL_OVERFLOW:
            nl = np.empty((2 * nl.shape[0] + abs(int(istate[K.IS_NL_COUNT])), 4), dtype=np.int64)
            continue
        if progress_cb is not None:
            progress_cb(int(istate[K.IS_STEP]), float(out[K.O_RATIO]))
        if status != K.CHUNK_DONE:
            break
        if polish is not None and polish.ready(out, L):  # Newton on a copy; FIRE's state kept
            res = polish.run(s.copy(), L.copy(), rad)
            if res.converged:
                s, out, status = res.s, res.out.copy(), K.CONVERGED
                L[:] = res.L
                break
    if periodic:
        s -= np.floor(s)
        s[s >= 1.0] = 0.0
    unsorted = np.empty_like(s)
    unsorted[order] = s
    s = unsorted
    if stages is not None:
        from packing.packing import JamStage  # lazy: packing.packing's jam() imports this module

        fbar = float(out[K.O_FBAR])
        stages.append(JamStage(
            pressure=float(np.mean(pressure)), steps=int(istate[K.IS_STEP]),
            dt_max=float(fire["dt0"] * fire["dt_max_factor"]),
            seconds=time.perf_counter() - t0, contacts=int(out[K.O_NC]),
            residual=float(out[K.O_FMAX]) / fbar if fbar > 0 else math.inf,
            status=STATUS_TEXT.get(int(status), f"status {int(status)}")))
    return _Run(s=s, L=L, status=int(status), steps=int(istate[K.IS_STEP]), out=out.copy(),
                rebuilds=int(istate[K.IS_REBUILDS]),
                newton=() if polish is None else tuple(polish.tried))


def _spatial_order(s, L, cell):
    """Permutation sorting reduced positions s by column of cells of width ``cell``, then y."""
    ncx = max(1, int(L[0] // cell))
    w = s - np.floor(s) if np.any((s < 0) | (s >= 1)) else s
    col = np.minimum((w[:, 0] * ncx).astype(np.int64), ncx - 1)
    return np.lexsort((w[:, 1], col))


def check_threads(threads) -> int:
    """Validate a thread count: 1 … numba's thread pool size (NUMBA_NUM_THREADS)."""
    threads = v.integer("threads", threads, minimum=1)
    pool = numba.config.NUMBA_NUM_THREADS
    if threads > pool:
        raise v.InputError(f"threads must be <= {pool} (numba's thread pool, NUMBA_NUM_THREADS), "
                           f"got {threads}")
    return threads


_parallel_state = {"pid": None, "layer": None, "warned": False}


def parallel_available() -> bool:
    """Can this process run the parallel FIRE passes?  Probes numba's threading layer once.

    False (with one warning) under the ``workqueue`` layer, whose parallel regions cost more
    than the FIRE passes they split (a step has five), and in a process forked from one that
    had started GNU OpenMP threads, where a parallel region would abort the process.  Serial
    results are bitwise the same, so falling back changes only the time.
    """
    import os
    import warnings

    state = _parallel_state
    why = None
    if state["pid"] is None:
        K.probe_parallel(np.zeros(4))
        state["pid"] = os.getpid()
        state["layer"] = numba.threading_layer()
    if state["layer"] == "workqueue":
        why = ("numba's workqueue threading layer is too slow for per-step parallel regions; "
               "install tbb (pip install tbb) or make the omp layer available")
    elif state["pid"] != os.getpid() and state["layer"] == "omp":
        why = ("this process was forked from one that used OpenMP threads (not fork-safe); "
               "use the 'spawn' start method for parallel jams in worker processes")
    if why is None:
        return True
    if not state["warned"]:
        warnings.warn(f"threads > 1 ignored, running serially (same result): {why}",
                      RuntimeWarning, stacklevel=3)
        state["warned"] = True
    return False


def _check_tolerances(ftol, ptol, max_steps, stall):
    v.real("ftol", ftol, positive=True)
    if ftol >= 1:
        raise v.InputError(f"ftol must be < 1 (relative to the mean contact force), got {ftol!r}")
    v.real("ptol", ptol, positive=True)
    if ptol >= 1:
        raise v.InputError(f"ptol must be < 1 (relative to the target pressure), got {ptol!r}")
    v.integer("max_steps", max_steps, minimum=1)
    v.integer("stall_steps", stall, minimum=100)


def resolved_tolerances(scene, ftol, ptol, max_steps, stall_steps):
    """What :func:`jam` and :func:`packing.ensemble` both settle before any work: refuse an
    unresolvable p_t (:func:`packing.convergence.check_resolvable`), fill in the default ftol
    and stall window, check the tolerances, all for the scene FIRE jams
    (:func:`packing.convergence.fire_scene`).  Returns (ftol, ftol_given, stall_steps)."""
    scene = fire_scene(scene)
    check_resolvable(scene)
    ftol_given = ftol is not None
    if ftol is None:
        ftol = default_ftol(scene)
    if stall_steps is None:
        stall_steps = default_stall(scene)
    _check_tolerances(ftol, ptol, max_steps, stall_steps)
    return ftol, ftol_given, stall_steps


def default_ftol(scene: Scene) -> float:
    """The default force tolerance: 1e-9, or the double-precision floor where that is higher.

    The floor is estimated before the run from the box the scene will have near jamming
    (φ ≈ 0.84) and the mean contact force the virial relation gives (≈ 1.15 p_t on the default
    mixture), with :func:`packing.convergence.predicted_floor`; the estimate is about three
    times the floor measured at N = 1024 (2.9e-8 against 8e-9 at p = 1e-6, 2.9e-7 against 1e-7
    at p = 1e-7), so the default can be met.
    Meeting it does not by itself make a packing converged: see :func:`jam`, Returns.
    """
    return max(1e-9, predicted_floor(scene))


def default_stall(scene: Scene) -> int:
    """Default stall window: max(50 000, 10·N) FIRE steps, capped at 400 000."""
    return min(400_000, max(50_000, 10 * scene.n))


def jam(scene: Scene | None = None, *, ftol: float | None = None, ptol: float = 1e-4,
        max_steps: int = 5_000_000, stall_steps: int | None = None, progress: bool = False,
        positions=None, box=None, diameters=None, threads: int = 1, warn: bool = True,
        newton: bool = False, integrator: str | None = None, ladder_from: float | None = None):
    """Jam ``scene`` at its target pressure and return the :class:`~packing.Packing`.

    Parameters
    ----------
    scene : Scene
        What to jam (default ``Scene()``: 1024 bidisperse disks, periodic, p_t = 1e-4).
    ftol : float, optional
        Force tolerance: the minimisation stops when max_i |F_i| <= ftol × (mean contact
        force).  Default :func:`default_ftol` (1e-9, or the predicted double-precision floor
        where that is higher).  Below the floor (:func:`double_precision_floor`, ~1e-16·L/p) it
        cannot be met: the run then stops as ``stagnated`` with ``converged=False`` and its
        residual.
    ptol : float
        Pressure tolerance: |p − p_t| <= ptol·p_t (per wall with two pistons).
    max_steps : int
        Cap on FIRE steps in total (all bisection stages together).
    stall_steps : int, optional
        Stop as ``stagnated`` when the convergence measure has not halved in this many steps.
        Default max(50 000, 10·N) capped at 400 000: large packings relax their long-wavelength
        modes slowly and plateau for tens of thousands of steps before converging.
    progress : bool
        Show a tqdm progress bar on stderr.
    positions, box : array_like, optional
        Start from these *real* positions (n, 2) and box (L_x, L_y) instead of a random state
        (e.g. to re-jam a packing at another pressure).  Radii come from the scene's seed.
    diameters : array_like, shape (n,), optional
        Disk *diameters* to use instead of the scene's size distribution (e.g. a packing whose
        two halves hold different mixtures).  The scene's dispersity is then only a label.
    threads : int
        Threads for the force loop and the particle passes of FIRE (default 1).  The packing is
        bitwise the same for every value (:mod:`packing.jit`); only the time differs (where it
        pays, and why the default is 1: BENCHMARKS.md).  Needs numba's ``omp`` or ``tbb``
        threading layer; with ``workqueue`` (or in a child forked from a process that already
        used GNU OpenMP, which is not fork-safe) it warns and runs serially.
    warn : bool
        Issue the :class:`~packing.FloorWarning` below (default True; ``packing.ensemble`` warns
        once for all its members and jams them with False).
    newton : bool
        Polish the last stage of the pressure ladder (``enthalpy`` and ``grow``) with Newton
        steps on the enthalpy once FIRE is within ftol 1e-5 / ptol 1e-2 (:mod:`packing.newton`,
        docs/physics.md §3).  A try that fails (contacts change, no decrease, singular Hessian,
        rattlers not placed) leaves FIRE running as without it, so the result is then bitwise
        the plain one.  Default False.
    integrator : {"verlet", "euler"}, optional
        FIRE's form (docs/physics.md §3, (3.12)–(3.13)).  ``"verlet"``, the default under the
        enthalpy and grow protocols: the power F·v and the mixing on the synchronous velocity,
        each ladder stage at Δt_max = 0.88·2/√λ_max of the state it starts from
        (:mod:`packing.timestep`), α decaying as :data:`packing.fire.VERLET_SETTINGS` says.
        ``"euler"``, the default and the only form under bisection: FIRE 2.0's semi-implicit
        Euler form, Δt_max = 10·Δt₀.  The two forms follow different trajectories, so they give
        different packings of the same ensemble; each is deterministic.
    ladder_from : float, optional
        The pressure the ladder starts from (enthalpy and grow protocols; the scene's units):
        stages at p_t·10^k from the first at or above it.  Default ``LADDER_START``
        (:func:`ladder_start`).  With ``positions`` of a packing near p_t, ``ladder_from=p_t``
        re-jams it by one FIRE minimisation at p_t, without compressing it first.

    Returns
    -------
    Packing
        With ``status`` (:class:`~packing.JamStatus`), ``message`` (the status in words),
        ``converged``, ``steps``, ``residual`` (max|F|/⟨f⟩), ``seconds`` and ``stages`` (each FIRE
        minimisation's steps, seconds and end state, :class:`~packing.JamStage`).
        ``converged`` means a jammed packing (:mod:`packing.convergence`, docs/physics.md
        (3.6)): ftol and ptol met, max|F| <= 0.1 × the weakest backbone contact force
        (``JamStatus.RESIDUAL`` otherwise), and a rigid backbone: the Hessian of the protocol's
        energy stable and the contacts at least the protocol's isostatic count
        (``JamStatus.NOT_RIGID`` otherwise; :meth:`Packing.stability`).

    Raises
    ------
    InputError
        Bad arguments, and a p_t so far below the floor that rounding alone exceeds the mean
        contact force (:func:`packing.convergence.check_resolvable`): nothing could be jammed.

    Warns
    -----
    FloorWarning
        Before any work, one line each: when the predicted double-precision floor at this N,
        box and p_t is above the residual a typical packing needs (p_t below
        :func:`packing.convergence.lowest_pressure`) or within a decade of it (where some
        seeds fail), and when an ``ftol`` the caller gave is below the floor (a tenth of the
        prediction, which errs high).  The jam then goes on, since the prediction is
        statistical and the verdict after the run is the one that counts (docs/physics.md,
        "The double-precision floor"); ``warnings.simplefilter("error",
        packing.FloorWarning)`` turns it into a refusal.
    """
    from packing.packing import Packing

    scene = Scene() if scene is None else scene
    if not isinstance(scene, Scene):
        raise v.InputError(f"scene must be a packing.Scene, got {type(scene).__name__}")
    if fire_scene(scene) is not scene:
        return _jam_and_decompress(scene, dict(
            ftol=ftol, ptol=ptol, max_steps=max_steps, stall_steps=stall_steps,
            progress=progress, positions=positions, box=box, diameters=diameters,
            threads=threads, warn=warn, newton=newton, integrator=integrator,
            ladder_from=ladder_from))
    rng = np.random.default_rng(scene.seed)
    diam = scene.diameters(rng)
    if diameters is not None:
        diam = v.array("diameters", diameters, shape=(scene.n,), positive=True)
    # the Scene's mixtures are drawn with their smallest possible diameter as the unit (1), so
    # only explicit diameters bring another unit; ensemble() relies on this (it has no diameters)
    ell = 1.0 if diameters is None else float(diam.min())
    units = unit_scene(scene, ell)  # the floor's predictions are made in units of ell
    ftol, ftol_given, stall_steps = resolved_tolerances(units, ftol, ptol, max_steps,
                                                        stall_steps)
    threads = check_threads(threads)
    if not isinstance(warn, bool):
        raise v.InputError(f"warn must be True or False, got {warn!r}")
    if not isinstance(newton, bool):
        raise v.InputError(f"newton must be True or False, got {newton!r}")
    integrator = resolve_integrator(integrator, scene.protocol)
    for msg in floor_warnings(units, ftol, ftol_given=ftol_given) if warn else ():
        warnings.warn(msg, FloorWarning, stacklevel=2)
    t0 = time.perf_counter()
    rad = 0.5 * diam
    s, L = _start(scene, diam, rng, positions, box)
    periodic = scene.boundary == "periodic"
    fire = fire_units(form_settings(integrator), ell, scene.contact_law)
    stages = []
    common = dict(periodic=periodic, scene=scene, ftol=ftol, ptol=ptol, stall=stall_steps,
                  fire=fire, parallel=threads > 1 and parallel_available(), stages=stages)
    if ladder_from is not None:
        ladder_from = v.real("ladder_from", ladder_from, positive=True)
    run, total_steps, bisect_info = _minimise(s, L, rad, scene=scene, ptol=ptol, ell=ell,
                                              ladder_from=ladder_from,
                                              max_steps=max_steps, newton=newton,
                                              threads=threads, progress=progress, common=common)
    out = run.out
    residual = float(out[K.O_FMAX] / out[K.O_FBAR]) if out[K.O_FBAR] > 0 else math.inf
    status, message = _stop_status(run, scene, bisect_info, residual, ell)
    walls = None
    if not periodic:
        walls = np.array([out[K.O_WL] / run.L[1], out[K.O_WR] / run.L[1],
                          out[K.O_WB] / run.L[0], out[K.O_WT] / run.L[0]])
    p = Packing._from_jam(
        positions=run.s * run.L, radii=rad, box=(float(run.L[0]), float(run.L[1])),
        scene=scene, pressure=float(out[K.O_P]), energy=float(out[K.O_U]), residual=residual,
        status=status, message=message, steps=total_steps, seconds=0.0,
        ftol=ftol, ptol=ptol, wall_loads=walls, bisection=bisect_info, stages=tuple(stages),
    )
    if status is JamStatus.CONVERGED:  # tolerances met: is it a jammed packing?
        status, message = verdict(p, float(out[K.O_FBAR]))
    return p._judged(status, message, seconds=time.perf_counter() - t0)


#: FIRE rearrangements a ``double-double`` jam lets happen during its decompression, at most
REARRANGEMENTS = 4
#: how a decompression ends where the network must rearrange: it unjams, a rattler is caged, or
#: a rung's Newton iteration does not settle (the rung's state is far from the last one's)
REARRANGE = (DecompressStatus.UNJAMMED, DecompressStatus.RATTLERS, DecompressStatus.STALLED)
#: decades the first FIRE stage of a ``double-double`` jam goes up where it is not converged
START_RETRIES = 2


def _jam_and_decompress(scene, options):
    """A ``double-double`` scene below its start pressure: FIRE at
    :func:`packing.convergence.dd_start_pressure`, then :func:`packing.decompress` to p_t.
    Where the network would rearrange (``UNJAMMED``), a rattler is left caged by the disks
    around it (``RATTLERS``) or a rung does not settle (``STALLED``), FIRE rearranges it from
    the last rung settled (before the cage closed; :func:`_rearranged`), and the decompression
    goes on (up to REARRANGEMENTS times).
    A FIRE stage that stops at its double-precision floor short of its tolerances is settled
    in double-double at its pressure (:func:`_floor_settled`); a first stage that is not a
    converged jam is made again a decade higher (:func:`_first_stage`).  The packing carries
    ``scene``; a failure says which stage failed, with the packing of the last FIRE stage."""
    from packing.convergence import floor_warnings

    t0 = time.perf_counter()
    start = fire_scene(scene)
    ftol, ftol_given, stall = resolved_tolerances(scene, options["ftol"], options["ptol"],
                                                  options["max_steps"], options["stall_steps"])
    if options["warn"]:
        for msg in floor_warnings(scene, ftol, ftol_given=ftol_given, ptol=options["ptol"]):
            warnings.warn(msg, FloorWarning, stacklevel=3)
    # every FIRE stage, the rearrangements too, with the tolerances of the first (those that
    # packing.ensemble resolves and passes: a member is the jam of its scene, bitwise)
    options = dict(options, ftol=ftol, stall_steps=stall)
    start, here, steps = _first_stage(start, options)
    prior, d = (), None
    for k in range(REARRANGEMENTS + 1):
        if not here.converged:
            stage = (f"jammed by FIRE at p = {here.pressure:.3g} before the decompression"
                     if d is None else
                     f"rearrangement {k} by FIRE at p = {here.pressure:.3g}, after the "
                     f"decompression stopped ({d.status.value}) at {d.failed_at:.3g}")
            return _failed_stage(scene, ftol, here, prior, steps, t0,
                                 f"{stage}: {here.message}")
        if here.pressure > _ABOVE * scene.pressure:
            d = decompress(here, scene.pressure)
        else:          # FIRE rearranged it at or below p_t (a failure near p_t): settle it there
            d = _settle_fire_stop(here, scene.pressure)
        if d.status not in REARRANGE:
            break
        prior += here.stages if d.last_settled is None else d.last_settled.stages
        here = _rearranged(start, d, here, options)
        steps += here.steps
    if d.status is not DecompressStatus.REACHED:
        return _failed_stage(scene, ftol, here, prior, steps, t0,
                             f"decompression from p = {here.pressure:.3g}: {d.message}",
                             JamStatus.DECOMPRESSION)
    q = dataclasses.replace(d.packing, scene=scene, ftol=ftol, ptol=options["ptol"],
                            steps=steps, stages=prior + d.packing.stages)
    off = abs(q.pressure / scene.pressure - 1.0)
    if q.converged and not off <= options["ptol"]:
        return q._judged(JamStatus.PRESSURE, f"pressure off target after the decompression: "
                         f"|p/p_t - 1| = {off:.1e} > ptol = {options['ptol']:g}",
                         seconds=time.perf_counter() - t0)
    return q._judged(q.status, q.message, seconds=time.perf_counter() - t0)


def _first_stage(start, options):
    """(the scene FIRE jammed, its packing, FIRE steps in all): FIRE at ``start``'s pressure,
    and where that packing is not a converged jam (FIRE near its floor can stop a contact
    short), again a decade higher, up to START_RETRIES times, with ftol the lower of the
    stage's and the default there (:func:`default_ftol`: the floor falls as 1/p)."""
    steps = 0
    for k in range(START_RETRIES + 1):
        scene = start if k == 0 else start.replace(pressure=10.0 ** k * start.pressure)
        ftol = min(options["ftol"], default_ftol(scene))
        here = _floor_settled(jam(scene, **dict(options, ftol=ftol, warn=False)))
        steps += here.steps
        if here.converged:
            break
    return scene, here, steps


def _rearranged(start, d, here, options):
    """FIRE from the last rung a decompression settled (``here``, where it settled none), one
    minimisation without a ladder: the packing after the rearrangement the network could not
    make.  Tried in turn, until one converges (else the last): a rung below the last rung
    settled, a rung below the pressure where the network failed, and that pressure itself
    (below the event it is passed; at it FIRE may stop on the marginal state itself).  Below a
    few times FIRE's floor a try stops there; that stop is settled in double-double
    (:func:`_floor_settled`)."""
    last = here if d.last_settled is None else d.last_settled
    rung = 10.0 ** (-1.0 / RUNGS_PER_DECADE)
    tries = [float(last.pressure) * rung, float(d.failed_at) * rung, float(d.failed_at)]
    for p_next in tries:
        here = jam(start.replace(pressure=p_next), **dict(
            options, warn=False, positions=np.asarray(last.positions), box=tuple(last.box),
            ladder_from=p_next))
        here = _descended(_floor_settled(here), start.replace(pressure=p_next), options)
        if here.converged:
            break
    return here


#: a FIRE stop on a saddle is moved along its unstable mode by each of DESCENTS × its mean
#: overlap in turn (measured: N = 512, seed 235, p = 3.4e-9: 10 stays on the saddle, 1000
#: leaves it and converges)
DESCENTS = (10.0, 1000.0)


def _descended(here, scene, options):
    """``here`` as it is, unless FIRE stopped on a saddle (``NOT_RIGID``, or at its floor and
    not settled, with an unstable mode, :func:`packing.hessian.unstable_direction`): then FIRE
    at ``scene`` again from ``here`` moved along that mode by DESCENTS mean overlaps, until
    one converges."""
    if here.status not in (JamStatus.NOT_RIGID,) + AT_FLOOR:
        return here
    u = unstable_direction(here)
    c = here.contacts
    overlap = np.asarray(c.overlap)[np.asarray(c.backbone)]
    if u is None or not overlap.size:
        return here
    for amplitude in DESCENTS:
        x = np.asarray(here.positions) + amplitude * float(np.mean(overlap)) * u
        q = _floor_settled(jam(scene, **dict(options, warn=False, positions=x,
                                             box=tuple(here.box), ladder_from=scene.pressure)))
        if q.converged:
            return q
    return here


#: how FIRE ends at its double-precision floor, short of its tolerances: such a stop is settled
#: in double-double (:func:`_floor_settled`)
AT_FLOOR = (JamStatus.FLOOR, JamStatus.STAGNATED, JamStatus.RESIDUAL)


def _floor_settled(here):
    """``here`` as it is, unless FIRE stopped at its floor (AT_FLOOR): then that stop settled
    in double-double at FIRE's pressure, where that gives a converged jam (else ``here``)."""
    if here.status not in AT_FLOOR:
        return here
    d = _settle_fire_stop(here)
    return d.packing if d.converged else here


def _failed_stage(scene, ftol, here, prior, steps, t0, message, status=None):
    """The packing of the last FIRE stage, carrying ``scene`` and the jam's tolerances (a stage
    may have run with a lower ftol), with a failure's status."""
    return dataclasses.replace(here, scene=scene, steps=steps, ftol=ftol,
                               stages=prior + here.stages)._judged(
        here.status if status is None else status, message, seconds=time.perf_counter() - t0)


def _start(scene, diam, rng, positions, box):
    """(s, L): reduced start positions and box, random at ``scene.phi_init`` (walls: centres
    kept 2 % of the box from each wall) or the caller's *real* positions and box."""
    if positions is None:
        Lx, Ly = box_for(diam, scene.phi_init, scene.aspect)
        s = rng.random((scene.n, 2))
        if scene.boundary == "walls":  # keep centres inside the container
            s = 0.02 + 0.96 * s
        return s, np.array([Lx, Ly])
    L = v.array("box", box, shape=(2,), positive=True)
    x = v.array("positions", positions, shape=(scene.n, 2))
    return x / L, L


def _minimise(s, L, rad, *, scene, ptol, ell, max_steps, newton, threads, progress, common,
              ladder_from=None):
    """Run the scene's protocol (the pressure ladder, or bisection) with the thread count and
    progress bar set for it: (run, total steps, bisection record or None)."""
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=None, desc=f"jam N={scene.n}", unit="step", leave=False)
    tally = {"base": 0, "last": 0}

    def cb(steps, ratio):  # steps restart at 0 in each stage of a ladder or bisection
        if steps < tally["last"]:
            tally["base"] += tally["last"]
        tally["last"] = steps
        if bar is not None:
            bar.n = tally["base"] + steps
            bar.set_postfix_str(f"r={ratio:.2e}", refresh=True)

    common = dict(common, progress_cb=cb)
    parallel = common["parallel"]
    saved_threads = numba.get_num_threads()
    if parallel:
        numba.set_num_threads(threads)
    try:
        if scene.protocol in ("enthalpy", "grow"):
            mode = 2 if (scene.protocol == "enthalpy" and not common["periodic"]) else 1
            run, total_steps = _ladder(s, L, rad, scale_mode=mode, pressure=scene.pressure,
                                       axes=_stress_axes(scene),
                                       max_steps=max_steps, common=common,
                                       newton=_NewtonPlan() if newton else None,
                                       start=(ladder_start(ell, scene.contact_law)
                                              if ladder_from is None
                                              else ladder_from))
            return run, total_steps, None
        return _bisection(s, L, rad, scene=scene, ptol=ptol, max_steps=max_steps,
                          common=common)
    finally:
        if parallel:
            numba.set_num_threads(saved_threads)
        if bar is not None:
            bar.close()


def _stop_status(run, scene, bisect_info, residual, ell):
    """(JamStatus, message) of how the minimisation stopped, before the verdict: the kernel's
    code, a failed bisection's reason, or a stall at the double-precision floor."""
    status = _KERNEL_STATUS.get(run.status, JamStatus.OTHER)
    message = STATUS_TEXT.get(run.status, f"status {run.status}")
    if scene.protocol == "bisection" and bisect_info is not None and not bisect_info["ok"]:
        message = bisect_info["why"]
        status = status_from_text(message, False)
    out = run.out
    floor = double_precision_floor(run.L / ell, out[K.O_FBAR] * force_unit(ell, scene.contact_law))
    if status is JamStatus.STAGNATED and residual < 100 * floor:
        status = JamStatus.FLOOR
        # the floor is an estimate good to a factor of a few (docs/physics.md §3): anything
        # within 100x of it counts, and the message says how far above it the run stopped
        message = (f"stagnated at the double-precision floor (max|F|/<f> = {residual:.2e}, "
                   f"{residual / floor:.2g}x the floor estimate ~{floor:.1e} for this box and "
                   f"pressure; raise ftol to about the residual reached, or the pressure)")
    return status, message


#: the FIRE kernel's stopping codes as :class:`JamStatus`
_KERNEL_STATUS = {
    K.CONVERGED: JamStatus.CONVERGED,
    K.MAX_STEPS: JamStatus.STEP_CAP,
    K.STAGNATED: JamStatus.STAGNATED,
    K.NONFINITE: JamStatus.NONFINITE,
    K.UPHILL: JamStatus.UPHILL,
    K.UNJAMMED: JamStatus.UNJAMMED,
}


def _stress_axes(scene):
    """None for an isotropic target, else (σ_xx, σ_yy) / p_t of the scene's two pistons."""
    if scene.stress_ratio == 1.0:
        return None
    sx, sy = scene.stress
    return (sx / scene.pressure, sy / scene.pressure)


def _ladder(s, L, rad, *, scale_mode, pressure, max_steps, common, newton=None,
            start=LADDER_START, axes=None):
    """Enthalpy minimisations at p_t·10^k, k = K … 0, each started from the last.

    A random start relaxed directly at a very low p_t overshoots below jamming (the box and the
    disks carry momentum when the packing unjams) and then recompresses under a force ∝ p_t,
    which takes ~1/√p_t steps.  Coming down a decade at a time from ``start`` (``LADDER_START``
    in the units of the smallest diameter, :func:`ladder_start`) keeps every
    stage jammed; intermediate stages stop at the looser ``LADDER_FTOL``.  Only the last stage is
    held to the caller's ftol and ptol.  With ``axes`` (a_x, a_y) each stage's two pistons are
    held at (a_x p_k, a_y p_k).
    """
    stages = []
    p = pressure
    while p < start * (1 - 1e-12):
        stages.append(p)
        p *= 10.0
    stages.append(p)
    stages.reverse()
    total = 0
    run = None
    for k, pk in enumerate(stages):
        last = k == len(stages) - 1
        opts = dict(common)
        # the Verlet form's Δt_max from the state this stage starts at
        opts["fire"] = stage_fire(common["fire"], s, L, rad, periodic=common["periodic"],
                                  scene=common["scene"])
        if not last:
            opts["ftol"] = max(common["ftol"], LADDER_FTOL)
            opts["ptol"] = max(common["ptol"], 1e-2)
        target = pk if axes is None else (pk * axes[0], pk * axes[1])
        if newton is not None and last:
            run = _fire_polished(s, L, rad, scale_mode=scale_mode, pressure=target,
                                 max_steps=max_steps - total, opts=opts, newton=newton)
        else:
            run = _fire(s, L, rad, scale_mode=scale_mode, pressure=target,
                        max_steps=max_steps - total, **opts)
        total += run.steps
        s, L = run.s, run.L
        if run.status != K.CONVERGED:
            break
    return run, total


def _fire_polished(s, L, rad, *, scale_mode, pressure, max_steps, opts, newton):
    """One ladder stage as FIRE to the stage's tolerances with the Newton hook (:class:`_Polisher`,
    :mod:`packing.newton`): once FIRE is within the plan's loose tolerances, a converged polish
    ends the stage; a failed one leaves FIRE running as if nothing had been tried."""
    ftol, ptol = opts["ftol"], opts["ptol"]
    if max(ftol, newton.ftol) == ftol and max(ptol, newton.ptol) == ptol:
        return _fire(s, L, rad, scale_mode=scale_mode, pressure=pressure, max_steps=max_steps,
                     **opts)
    hook = _Polisher(plan=newton, periodic=opts["periodic"], scale_mode=scale_mode,
                     pressure=pressure, ftol=ftol, ptol=ptol, scene=opts["scene"])
    return _fire(s, L, rad, scale_mode=scale_mode, pressure=pressure, max_steps=max_steps,
                 polish=hook, **opts)


def _bisection(s, L, rad, *, scene, ptol, max_steps, common):
    """O'Hern-style compress/decompress on φ at fixed box (see the module docstring)."""
    pt = scene.pressure
    area = math.pi * float(np.sum(rad ** 2))
    phi = area / (L[0] * L[1])
    # log-φ step: start coarse, halve at each reversal of direction
    step = 0.02
    direction = 0
    total = 0
    history = []
    run = None
    for _ in range(400):
        budget = max_steps - total
        if budget <= 0:
            return run, total, dict(ok=False, why="step cap reached", history=history)
        run = _fire(s, L, rad, scale_mode=0, pressure=pt, max_steps=budget, **common)
        total += run.steps
        s, L = run.s, run.L
        if run.status not in (K.CONVERGED, K.UNJAMMED):
            return run, total, dict(ok=False, why=STATUS_TEXT.get(run.status, "failed"),
                                    history=history)
        p = float(run.out[K.O_P]) if run.status == K.CONVERGED else 0.0
        history.append((phi, p, run.steps))
        if abs(p - pt) <= ptol * pt:
            return run, total, dict(ok=True, why="converged", history=history)
        want = 1 if p < pt else -1  # +1: compress
        if direction and want != direction:
            step *= 0.5
        direction = want
        if step < 1e-15:
            return run, total, dict(ok=False, why="bisection step below double precision",
                                    history=history)
        factor = math.exp(-want * step)  # box length factor per axis for Δ ln φ = 2·step
        phi *= factor ** -2
        L = L * factor
    return run, total, dict(ok=False, why="bisection did not bracket p_t in 400 stages",
                            history=history)
