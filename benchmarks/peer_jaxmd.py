"""Peer comparison against jax-md: the cost of a FIRE step, and of a jammed packing.

``python -m benchmarks.peer_jaxmd [--quick] [--tune] [--law LAW] [--fig docs/bench_peer_jaxmd.png]``

jax-md (https://github.com/jax-md/jax-md) is optional and never a dependency of hgrain; without
it this prints how to install it and exits 0.

Same physics in both codes: 2D bidisperse 50:50 disks, diameters 1 and 1.4, periodic square box,
harmonic contacts.  jax-md's ``soft_sphere`` is U = (ε/α)(1 − d/σ)^α.  ``--law harmonic`` (the
default): hgrain's default law U = ½ (δ/σ)², jax-md's stock ``soft_sphere`` with ε = 1.
``--law harmonic_scaled``: U = ½ σ (δ/σ)², jax-md with ε_ij = σ_ij per species pair (the law the
first timings were measured with).  The script checks energy and forces of both codes on one
packing.  jax-md runs in float64.

1. Cost of one FIRE step on a jammed configuration (hgrain's packing at p = 1e-4, both codes
   given the same positions in the same order), N = 1024 and 4096, fixed box.
   jax-md: ``minimize.fire_descent`` + ``partition.neighbor_list`` (OrderedSparse,
   dr_threshold 0.3, updated every step) inside one jitted ``lax.fori_loop``; compile excluded.
   hgrain: ``packing._kernels.fire_run`` for the same number of steps, arrays set up as
   ``packing.protocols._fire`` does (fixed box; one neighbour-list build per call included).
   Runs of the two codes alternate; best and median of the repeats are printed.
2. The full task: N = 1024 at p_t = 1e-4 with max|F| < 1e-12 and |p − p_t| <= 1e-4 p_t.
   jax-md: O'Hern compress/decompress bisection on ln φ from a random start (φ = 0.80, the same
   diameters), ``fire_descent`` at each φ until max|F| < 1e-12 or energy per disk < 1e-16
   (unjammed, p = 0), step in ln L 0.02 halved at each reversal (hgrain's bisection rule).
   The box changes between stages without a recompile: fractional coordinates,
   ``space.periodic_general(side, fractional_coordinates=True)`` with the box side passed at
   call time.  hgrain: ``packing.jam`` with ``protocol="bisection"`` and the default
   ``"enthalpy"``, ftol chosen so that max|F| < 1e-12 absolute.

3. With ``--tune``, jax-md in the best configuration found as well: the start φ and FIRE's
   dt_max of ``TUNE_GRID`` are tried on seed 1, and the fastest converged one runs the task on
   every seed ("bisection tuned").  hgrain keeps its defaults.

After the tables, the figure (``--fig``) shows the µs per FIRE step of both codes against N and
the seconds of the full task per code and protocol.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numba
import numpy as np

import packing
from benchmarks._peer_figure import draw_peer
from benchmarks._report import add_figure_option, header, table, write_figure
from packing import _kernels as K
from packing.law import kernel_parameters, law_force
from packing.fire import FIRE_DEFAULTS, fire_parameters
from packing.protocols import _spatial_order, parallel_available
from packing.scene import box_for

P_T = 1e-4
#: the contact law of both codes (``--law``): "harmonic" is jax-md's soft_sphere with ε = 1,
#: "harmonic_scaled" with ε_ij = σ_ij (see the module docstring)
LAW = "harmonic"
FMAX_ABS = 1e-12          # target max|F| (absolute)
HGRAIN_FTOL = 5e-9        # relative to <f> ≈ 1.2e-4 at p = 1e-4: max|F| ≈ 6e-13 < 1e-12
PTOL = 1e-4
UNJAM_U = 1e-16           # jax-md bisection: energy per disk below this = unjammed
SKIN = 0.3                # jax-md dr_threshold (hgrain's skin is 0.3 too)
CHUNK = 25                # jax-md bisection: steps between convergence checks
PHI_INIT = 0.80
#: ``--tune``: jax-md configurations tried on seed 1, (start φ, dt_max), dt_start 0.1; 0.84 is
#: near φ_J of this mixture, and FIRE's semi-implicit limit is 2/sqrt(λ_max) ≈ 0.9
TUNE_GRID = [(phi, dt) for phi in (0.80, 0.84) for dt in (0.4, 0.6, 0.8)]
SIGMA = np.array([[1.0, 1.2], [1.2, 1.4]])  # σ_ij = r_i + r_j for diameters 1 and 1.4


# -------------------------------------------------------------------------- helpers --------
def _versions():
    from importlib.metadata import PackageNotFoundError, version

    out = []
    for name in ("jax", "jaxlib", "jax-md"):
        try:
            out.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            out.append(f"{name} ?")
    return ", ".join(out)


def _epsilon(sig):
    """jax-md's ε_ij for ``LAW``: 1 (the default law) or σ_ij (the scaled one)."""
    return sig if LAW == "harmonic_scaled" else 1.0


def _species(rad):
    return (rad > 0.6).astype(np.int32)  # radii 0.5 (small) and 0.7 (large)


def _mean_contact_force(pk) -> float:
    """⟨f⟩ over overlapping pairs under ``LAW`` (δ/σ² default, δ/σ scaled), from
    ``pk.contacts``."""
    c = pk.contacts
    disk = c.b >= 0
    sig = pk.radii[c.a[disk]] + pk.radii[c.b[disk]]
    f = law_force(c.overlap[disk], sig, LAW)
    f = f[f > 0]
    return float(f.mean()) if f.size else math.nan


def _hgrain_eval(x, L, rad):
    """(max|F|, p, U) of real positions x by hgrain's own force kernel."""
    F = np.zeros_like(x)
    out = np.zeros(K.N_OUT)
    s = np.ascontiguousarray((x / L) % 1.0)
    scaled = bool(kernel_parameters(LAW)[1])
    K.evaluate(s, np.array(L, dtype=float), np.ascontiguousarray(rad), True, False, 2.0, scaled,
               0.0, FIRE_DEFAULTS["skin"], F, out)
    return float(out[K.O_FMAX]), float(out[K.O_P]), float(out[K.O_U]), F


# ------------------------------------------------------------ 1. cost of one FIRE step ------
class _HgrainSteps:
    """``fire_run`` for a fixed number of steps at a fixed box, set up as ``_fire`` does."""

    def __init__(self, s, L, rad, steps, threads=1):
        n = s.shape[0]
        self.s0, self.L0, self.rad = s.copy(), L.copy(), rad
        self.threads = threads
        fire = FIRE_DEFAULTS
        # fixed box like jax-md's fire_descent; never converges or stalls: always `steps` steps
        self.ipar, self.fpar = fire_parameters(
            periodic=True, scale_mode=0, contact_law=LAW, gravity=0.0, pressure=P_T,
            ftol=1e-300, ptol=PTOL, max_steps=10 ** 12, stall=10 ** 12, fire=fire, chunk=steps,
            n_uphill_max=10 ** 12, unjam_energy=0.0, parallel=threads > 1)
        self.nl = np.empty((12 * n + 64, 4), dtype=np.int64)
        self.steps = steps

    def run(self) -> float:
        s, L = self.s0.copy(), self.L0.copy()
        fire = FIRE_DEFAULTS
        istate = np.zeros(K.N_ISTATE, dtype=np.int64)
        fstate = np.array([fire["dt0"], fire["alpha_start"], np.inf, np.inf])
        out = np.zeros(K.N_OUT)
        vel, F = np.zeros_like(s), np.zeros_like(s)
        vb, Fb = np.zeros(2), np.zeros(2)
        s_ref, L_ref = np.empty_like(s), np.empty(2)
        saved = numba.get_num_threads()
        numba.set_num_threads(self.threads)
        try:
            t0 = time.perf_counter()
            status = K.fire_run(s, L, self.rad, vel, vb, F, Fb, self.nl, s_ref, L_ref,
                                self.ipar, self.fpar, istate, fstate, out)
            dt = time.perf_counter() - t0
        finally:
            numba.set_num_threads(saved)
        if status != K.CHUNK_DONE or istate[K.IS_STEP] != self.steps:
            raise RuntimeError(f"hgrain fire_run: status {status}, {istate[K.IS_STEP]} steps")
        return dt


def _jax_system(L, rad):
    """jax-md's periodic space and harmonic soft-sphere energy with a neighbour list for these
    radii (species by size, SIGMA their contact distances): (shift, neighbor_fn, energy_fn)."""
    import jax.numpy as jnp
    from jax_md import energy, partition, space

    box = jnp.asarray(L)
    disp, shift = space.periodic(box)
    sig = jnp.asarray(SIGMA)
    neighbor_fn, energy_fn = energy.soft_sphere_neighbor_list(
        disp, box, species=jnp.asarray(_species(rad)), sigma=sig, epsilon=_epsilon(sig),
        alpha=2.0, dr_threshold=SKIN, format=partition.OrderedSparse)
    return shift, neighbor_fn, energy_fn


class _JaxSteps:
    """jax-md ``fire_descent`` with a neighbour list updated every step, ``steps`` per call."""

    def __init__(self, x, L, rad, steps):
        import jax
        import jax.numpy as jnp
        from jax_md import minimize

        shift, neighbor_fn, energy_fn = _jax_system(L, rad)
        init_fn, apply_fn = minimize.fire_descent(energy_fn, shift)
        R = jnp.asarray(x)
        self.nbrs0 = neighbor_fn.allocate(R)
        self.state0 = jax.jit(init_fn)(R, neighbor=self.nbrs0)
        self.energy_fn = energy_fn

        def loop(state, nbrs):
            def body(i, carry):
                st, nb = carry
                st = apply_fn(st, neighbor=nb)
                nb = nb.update(st.position)
                return st, nb
            return jax.lax.fori_loop(0, steps, body, (state, nbrs))

        t0 = time.perf_counter()
        self.loop = jax.jit(loop).lower(self.state0, self.nbrs0).compile()
        self.compile_s = time.perf_counter() - t0
        self.steps = steps

    def run(self) -> float:
        import jax

        t0 = time.perf_counter()
        st, nb = self.loop(self.state0, self.nbrs0)
        jax.block_until_ready(st.position)
        dt = time.perf_counter() - t0
        if bool(nb.did_buffer_overflow):
            raise RuntimeError("jax-md neighbour list overflowed in the timing loop")
        return dt


def _physics_check(pk):
    """max |F_jax − F_hgrain|, relative energy difference, on one packing."""
    import jax
    import jax.numpy as jnp

    x, rad, L = np.asarray(pk.positions), np.asarray(pk.radii), np.array(tuple(pk.box))
    _, nfn, efn = _jax_system(L, rad)
    R = jnp.asarray(x)
    nb = nfn.allocate(R)
    Uj = float(efn(R, neighbor=nb))
    Fj = -np.asarray(jax.grad(efn)(R, neighbor=nb))
    _, _, Uh, Fh = _hgrain_eval(x, L, rad)
    return float(np.abs(Fj - Fh).max()), abs(Uj - Uh) / Uh, Uh, float(np.abs(Fh).max())


def step_cost(sizes, reps, steps):
    rows = []
    for n in sizes:
        pk = packing.jam(packing.Scene(n=n, contact_law=LAW, pressure=P_T, seed=1))
        rad = np.asarray(pk.radii)
        L = np.array(tuple(pk.box))
        s = np.asarray(pk.positions) / L
        order = _spatial_order(s, L, float(2.0 * rad.max()))  # hgrain's own ordering, for both
        s, rad = np.ascontiguousarray(s[order]), np.ascontiguousarray(rad[order])
        hg = _HgrainSteps(s, L, rad, steps)
        two = numba.config.NUMBA_NUM_THREADS >= 2 and parallel_available()
        hg2 = _HgrainSteps(s, L, rad, steps, threads=2) if two else None
        jx = _JaxSteps(s * L, L, rad, steps)
        hg.run()
        jx.run()  # warm (caches, thread pool) outside the timings
        if two:
            hg2.run()
        th, tj, th2 = [], [], []
        for _ in range(reps):      # alternate the codes
            th.append(hg.run())
            tj.append(jx.run())
            if two:
                th2.append(hg2.run())
        us_h = [1e6 * t / steps for t in th]
        us_j = [1e6 * t / steps for t in tj]
        us_2 = [1e6 * t / steps for t in th2] or [math.nan]
        rows.append([n, f"{pk.phi:.4f}", steps, reps, min(us_j), statistics.median(us_j),
                     min(us_h), statistics.median(us_h), min(us_j) / min(us_h),
                     statistics.median(us_j) / statistics.median(us_h), jx.compile_s,
                     min(us_2), min(us_j) / min(us_2)])
        print(f"  N={n}: jax-md {min(us_j):.1f} us/step, hgrain {min(us_h):.1f} us/step "
              f"(1 thread), {min(us_2):.1f} us/step (2 threads)", flush=True)
    return rows, pk


STEP_COLUMNS = [("N", "{}"), ("phi", "{}"), ("steps/run", "{}"), ("runs", "{}"),
                ("jax-md best us", "{:.1f}"), ("jax-md median us", "{:.1f}"),
                ("hgrain best us", "{:.1f}"), ("hgrain median us", "{:.1f}"),
                ("ratio best", "{:.1f}x"), ("ratio median", "{:.1f}x"),
                ("jax compile s", "{:.1f}"), ("hgrain 2 threads best us", "{:.1f}"),
                ("ratio 2 threads", "{:.1f}x")]


# ------------------------------------------------------------------ 2. the full task -------
class _JaxBisection:
    """O'Hern bisection on ln φ with jax-md's fire_descent (fractional coordinates)."""

    def __init__(self, max_stage_steps, phi_init=PHI_INIT, dt_start=0.1, dt_max=0.4,
                 label="bisection"):
        import jax
        import jax.numpy as jnp
        from jax_md import energy, minimize, partition, space

        self.jax, self.jnp = jax, jnp
        self.energy, self.partition, self.space, self.minimize = energy, partition, space, minimize
        self.max_stage_steps = max_stage_steps
        self.phi_init, self.dt_start, self.dt_max = phi_init, dt_start, dt_max
        self.label = label

    @property
    def config(self) -> str:
        return f"phi_init {self.phi_init:g}, dt_start {self.dt_start:g}, dt_max {self.dt_max:g}"

    def _build(self, n, species, R, side, alloc_side):
        jax, jnp = self.jax, self.jnp
        # a second build from equal inputs (the same seed again, as --tune does) otherwise trips
        # jax's trace cache on the neighbour list's static fields (jax 0.10.2, jax-md 0.2.29)
        jax.clear_caches()
        disp, shift = self.space.periodic_general(side, fractional_coordinates=True)
        sig = jnp.asarray(SIGMA)
        neighbor_fn, energy_fn = self.energy.soft_sphere_neighbor_list(
            disp, side, species=jnp.asarray(species), sigma=sig, epsilon=_epsilon(sig),
            alpha=2.0, dr_threshold=SKIN, format=self.partition.OrderedSparse,
            fractional_coordinates=True)
        init_fn, apply_fn = self.minimize.fire_descent(energy_fn, shift, dt_start=self.dt_start,
                                                       dt_max=self.dt_max)
        max_steps = self.max_stage_steps

        def stage(R, side, nbrs):
            # force a rebuild at the new box: move the reference positions half a box away
            nbrs = nbrs.set(reference_position=jnp.mod(R + 0.5, 1.0))
            nbrs = neighbor_fn.update(R, nbrs, box=side)
            st = init_fn(R, neighbor=nbrs, box=side)

            def measures(st, nb):
                fmax = jnp.sqrt(jnp.max(jnp.sum(st.force ** 2, axis=1)))
                return fmax, energy_fn(st.position, neighbor=nb, box=side)

            def cond(c):
                _, _, k, fmax, u = c
                return (k < max_steps) & (fmax >= FMAX_ABS) & (u >= UNJAM_U * n)

            def body(c):
                st, nb, k, _, _ = c

                def inner(i, sc):
                    s_, n_ = sc
                    s_ = apply_fn(s_, neighbor=n_, box=side)
                    n_ = neighbor_fn.update(s_.position, n_, box=side)
                    return s_, n_

                st, nb = jax.lax.fori_loop(0, CHUNK, inner, (st, nb))
                fmax, u = measures(st, nb)
                return st, nb, k + CHUNK, fmax, u

            fmax, u = measures(st, nbrs)
            st, nbrs, k, fmax, u = jax.lax.while_loop(cond, body, (st, nbrs, 0, fmax, u))
            # virial pressure p = −∂U/∂V at fixed fractional positions, V = side²
            dUds = jax.grad(lambda b: energy_fn(st.position, neighbor=nbrs, box=b))(side)
            p = -dUds / (2.0 * side)
            return st.position, nbrs, k, fmax, u, p

        # cells sized for the smallest box the bisection may reach (φ <= 0.95), so that the
        # cell list stays valid as the box shrinks
        nbrs = neighbor_fn.allocate(R, box=alloc_side)
        t0 = time.perf_counter()
        fn = jax.jit(stage).lower(R, side, nbrs).compile()
        return fn, nbrs, neighbor_fn, time.perf_counter() - t0

    def run(self, n, seed, time_cap):
        jax, jnp = self.jax, self.jnp
        diam = packing.Scene(n=n, pressure=P_T, seed=seed).diameters(np.random.default_rng(seed))
        rad = 0.5 * diam
        species = _species(rad)
        area = math.pi * float(np.sum(rad ** 2))
        side = box_for(diam, self.phi_init, 1.0)[0]
        alloc_side = box_for(diam, 0.95, 1.0)[0]
        R = jax.random.uniform(jax.random.PRNGKey(seed), (n, 2), dtype=jnp.float64)
        side_j = jnp.asarray(side, dtype=jnp.float64)
        fn, nbrs, neighbor_fn, compile_s = self._build(n, species, R, side_j, alloc_side)
        recompiles = 0
        step, direction, total, stages = 0.02, 0, 0, 0
        why = "bisection did not bracket p_t in 400 stages"
        t0 = time.perf_counter()
        fmax = p = math.nan
        for _ in range(400):
            if time.perf_counter() - t0 > time_cap:
                why = f"time cap {time_cap:.0f} s"
                break
            side_j = jnp.asarray(side, dtype=jnp.float64)
            out = fn(R, side_j, nbrs)
            R2, nbrs2, k, fmax, u, p = out
            if bool(nbrs2.did_buffer_overflow):   # reallocate (and recompile), redo the stage
                fn, nbrs, neighbor_fn, c = self._build(n, species, R, side_j, alloc_side)
                recompiles += 1
                compile_s += c
                t0 += c  # compile time is reported apart
                continue
            R, nbrs = R2, nbrs2
            k, fmax, u, p = int(k), float(fmax), float(u), float(p)
            total += k
            stages += 1
            if k >= self.max_stage_steps:
                why = "stage step cap"
                break
            if u < UNJAM_U * n:
                p = 0.0
            if abs(p - P_T) <= PTOL * P_T:
                why = "converged"
                break
            want = 1 if p < P_T else -1
            if direction and want != direction:
                step *= 0.5
            direction = want
            if step < 1e-15:
                why = "bisection step below double precision"
                break
            side *= math.exp(-want * step)
        seconds = time.perf_counter() - t0
        x = np.asarray(R) * side
        fmax_h, p_h, _, _ = _hgrain_eval(x, np.array([side, side]), rad)
        return dict(code="jax-md", protocol=self.label, seed=seed, status=why,
                    seconds=seconds, steps=total, stages=stages, fmax=fmax,
                    dp=abs(p - P_T) / P_T, phi=area / side ** 2, compile_s=compile_s,
                    fmax_h=fmax_h, p_h=p_h, recompiles=recompiles)


def _hgrain_task(n, seed, protocol):
    pk = packing.jam(packing.Scene(n=n, contact_law=LAW, pressure=P_T, seed=seed,
                                   protocol=protocol),
                     ftol=HGRAIN_FTOL, ptol=PTOL)
    fbar = _mean_contact_force(pk)
    stages = len(pk.bisection["history"]) if protocol == "bisection" and pk.bisection else None
    fmax_h, p_h, _, _ = _hgrain_eval(np.asarray(pk.positions), np.array(tuple(pk.box)),
                                     np.asarray(pk.radii))
    return dict(code="hgrain", protocol=protocol, seed=seed, status=pk.message[:24],
                seconds=pk.seconds, steps=pk.steps, stages=stages, fmax=pk.residual * fbar,
                dp=abs(pk.pressure - P_T) / P_T, phi=pk.phi, compile_s=None,
                fmax_h=fmax_h, p_h=p_h)


TASK_COLUMNS = [("code", "{}"), ("protocol", "{}"), ("seed", "{}"), ("status", "{}"),
                ("seconds", "{:.2f}"), ("FIRE steps", "{}"), ("us/step", "{:.1f}"),
                ("stages", "{}"), ("max|F|", "{:.2e}"), ("|p-p_t|/p_t", "{:.1e}"),
                ("phi", "{:.5f}"), ("max|F| hgrain-eval", "{:.2e}"), ("compile s", "{:.1f}")]


def _task_row(r):
    return [r["code"], r["protocol"], r["seed"], r["status"], r["seconds"], r["steps"],
            1e6 * r["seconds"] / max(r["steps"], 1), r["stages"], r["fmax"], r["dp"], r["phi"],
            r["fmax_h"], r["compile_s"]]


# ------------------------------------------------------------------------------ main -------
def _tune(seeds, time_cap, results):
    """Search TUNE_GRID on seed 1, print it, run the fastest converged configuration on every
    seed (appended to ``results`` as protocol "bisection tuned"); return its description."""
    rows, best = [], None
    for phi, dt in TUNE_GRID:
        bis = _JaxBisection(max_stage_steps=2_000_000, phi_init=phi, dt_start=0.1, dt_max=dt)
        r = bis.run(1024, 1, time_cap)
        rows.append([phi, dt, r["status"], r["seconds"], r["steps"], r["stages"], r["phi"]])
        print(f"  tune jax-md {bis.config}: {r['seconds']:.1f} s, {r['steps']} steps, "
              f"{r['status']}", flush=True)
        if r["status"] == "converged" and (best is None or r["seconds"] < best[0]):
            best = (r["seconds"], phi, dt)
    print("\n   jax-md configurations on seed 1 (N = 1024, the same task; dt_start 0.1)")
    print(table(rows, [("phi_init", "{}"), ("dt_max", "{}"), ("status", "{}"),
                       ("seconds", "{:.2f}"), ("FIRE steps", "{}"), ("stages", "{}"),
                       ("phi", "{:.5f}")]))
    if best is None:
        print("   no configuration converged; no tuned run")
        return None
    bis = _JaxBisection(max_stage_steps=2_000_000, phi_init=best[1], dt_start=0.1,
                        dt_max=best[2], label="bisection tuned")
    for seed in seeds:
        r = bis.run(1024, seed, time_cap)
        results.append(r)
        print(f"  jax-md bisection tuned seed {seed}: {r['seconds']:.1f} s, {r['steps']} steps, "
              f"{r['status']}", flush=True)
    return bis.config + " (fastest converged on seed 1; one seed picks it, so the other seeds "\
        "are the fair test)"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="fewer repeats and one seed (about 2 minutes)")
    ap.add_argument("--law", choices=("harmonic", "harmonic_scaled"), default="harmonic",
                    help="contact law of both codes (default: hgrain's default, jax-md's stock "
                         "soft_sphere with epsilon = 1)")
    ap.add_argument("--tune", action="store_true",
                    help="also search jax-md's start phi and dt_max (TUNE_GRID, seed 1) and run "
                         "the full task with the fastest configuration found (about 6 minutes "
                         "more)")
    add_figure_option(ap, "peer_jaxmd")
    args = ap.parse_args(argv)
    global LAW
    LAW = args.law
    try:
        import jax
        import jax_md
    except ImportError:
        print("jax-md is not installed; install it with `pip install jax-md` to run this "
              "peer benchmark (skipped).")
        return 0
    del jax_md  # imported above only to learn that it is installed
    jax.config.update("jax_enable_x64", True)

    quick = args.quick
    reps = 3 if quick else 7
    steps = 1000
    seeds = [1] if quick else [1, 2, 3]
    time_cap = 120.0 if quick else 240.0

    print(header(f"hgrain vs jax-md peer benchmark (2D bidisperse harmonic disks, periodic, "
                 f"law {LAW})",
                 peer=_versions() + f"; jax backend {jax.default_backend()}, float64, "
                 f"{jax.device_count()} device(s)",
                 kernels="hgrain: numba, 1 thread (default) and 2 threads (jam(threads=2)); "
                         "jax-md: XLA CPU (uses all cores)"))
    packing.jam(packing.Scene(n=16, contact_law=LAW, seed=0))  # compile numba outside the timings
    t_all = time.perf_counter()

    rows, _ = step_cost([1024, 4096], reps, steps)
    print(f"\n1. cost of one FIRE step on a jammed packing (hgrain's, p = {P_T:.0e}, seed 1, "
          f"same positions and order for both; fixed box; {steps} steps per run, runs of the "
          "two codes alternating, best and median of the runs; us = microseconds per step; "
          "ratio = jax-md / hgrain)\n   jax-md: fire_descent + neighbor_list (OrderedSparse, "
          f"dr_threshold {SKIN}, updated every step) in one jitted lax.fori_loop, space.periodic; "
          "hgrain: packing._kernels.fire_run with the arrays of protocols._fire (one list "
          "build per run included)")
    print(table(rows, STEP_COLUMNS))

    pk = packing.jam(packing.Scene(n=1024, contact_law=LAW, pressure=P_T, seed=1))
    dF, dU, U, Fmax = _physics_check(pk)
    print(f"\nsame physics: on that N = 1024 packing |U_jax − U_hgrain|/U = {dU:.1e}, "
          f"max|F_jax − F_hgrain| = {dF:.1e} (max|F| = {Fmax:.1e})")

    results = []
    bis = _JaxBisection(max_stage_steps=2_000_000)
    for seed in seeds:   # interleave codes seed by seed
        for protocol in ("bisection", "enthalpy"):
            r = _hgrain_task(1024, seed, protocol)
            results.append(r)
            print(f"  hgrain {protocol} seed {seed}: {r['seconds']:.1f} s, {r['steps']} steps",
                  flush=True)
        r = bis.run(1024, seed, time_cap)
        results.append(r)
        print(f"  jax-md bisection seed {seed}: {r['seconds']:.1f} s, {r['steps']} steps, "
              f"{r['status']}", flush=True)
    tuned = _tune(seeds, time_cap, results) if args.tune else None
    results.sort(key=lambda r: (r["code"] != "jax-md", r["protocol"], r["seed"]))
    print(f"\n2. the full task: N = 1024, p_t = {P_T:.0e}, max|F| < {FMAX_ABS:.0e} (absolute), "
          f"|p - p_t| <= {PTOL:.0e} p_t\n   jax-md: O'Hern bisection on ln phi (fire_descent at "
          f"each phi to max|F| < {FMAX_ABS:.0e} or U/N < {UNJAM_U:.0e} = unjammed), fractional "
          "coordinates with the box side passed at call time (one compile per seed); hgrain: "
          "packing.jam, protocol bisection and enthalpy")
    print(table([_task_row(r) for r in results], TASK_COLUMNS))

    def med(code, protocol, key="seconds"):
        v = [r[key] for r in results if r["code"] == code and r["protocol"] == protocol]
        return statistics.median(v) if v else math.nan

    for jax_protocol in ("bisection", "bisection tuned") if tuned else ("bisection",):
        tj = med("jax-md", jax_protocol)
        for protocol in ("bisection", "enthalpy"):
            th = med("hgrain", protocol)
            print(f"time ratio jax-md {jax_protocol} / hgrain {protocol} (medians over seeds): "
                  f"{tj:.2f} s / {th:.2f} s = {tj / th:.1f}x")
    if tuned:
        print(f"jax-md 'bisection tuned': {tuned}")
    print(f"\nnotes: hgrain jam ftol = {HGRAIN_FTOL:g} (relative to <f>); its max|F| = "
          f"residual x <f>, <f> from packing.contacts overlaps under the law {LAW}. jax-md max|F| "
          "from its own forces at the end; 'max|F| hgrain-eval' re-evaluates every final state "
          "with hgrain's force kernel. jax-md: fire_descent defaults (dt_start 0.1, dt_max 0.4, "
          f"original FIRE), convergence checked every {CHUNK} steps (counted steps include up to "
          f"{CHUNK - 1} surplus per stage), a fresh fire_descent state at each phi; its seconds "
          "exclude the jit compile (column 'compile s'). hgrain seconds include everything "
          "(numba compiled beforehand). jax-md starts from its own random state (same "
          "diameters): per-seed rows are not the same packing across codes.")
    print(f"total benchmark wall time {time.perf_counter() - t_all:.0f} s")
    figure(args.fig, rows, results)
    return 0


# ----------------------------------------------------------------------------- figure -----
def figure(path, step_rows, task_results):
    """Write the peer-comparison figure from the rows of tables 1 and 2.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    step_rows : list of list
        Table 1 rows as :func:`step_cost` builds them (see ``STEP_COLUMNS``).
    task_results : list of dict
        Table 2 records as ``_JaxBisection.run`` and ``_hgrain_task`` return them (keys
        ``code``, ``protocol``, ``seed``, ``seconds``, ``status`` at least).
    """
    return write_figure(path, draw_peer, list(step_rows), list(task_results), p_t=P_T,
                        fmax_abs=FMAX_ABS)


if __name__ == "__main__":
    raise SystemExit(main())
