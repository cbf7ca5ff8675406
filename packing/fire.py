"""FIRE's settings: its parameters, its two forms, and the parameter arrays of the kernel
(docs/physics.md §3, "FIRE 2.0" and "The Verlet form").

:data:`FIRE_DEFAULTS` are for a smallest diameter 1; :func:`fire_units` puts them in the units of
another, and :func:`fire_parameters` turns them, with a minimisation's target and tolerances, into
the ``(ipar, fpar)`` arrays of :func:`packing._kernels.fire_run`.
"""

from __future__ import annotations

import math

import numpy as np

from packing import _kernels as K
from packing import validation as v
from packing.law import kernel_parameters

#: FIRE 2.0 parameters (Guénolé et al., Comput. Mater. Sci. 175, 109584, 2020; time unit
#: sqrt(m/ε) with m = 1 and ε = 1).  Deviations from their Table 1, measured on jammed bidisperse
#: disks here (``python -m benchmarks.fire --sweep``): α_start = 0.1 (Bitzek et al. 2006's
#: value; 0.25 took about 1.9× the FIRE steps summed over six N = 512 … 4096 jams at
#: p = 1e-4 … 1e-6), dt0 = 0.05 with dt_max = 10·dt0 (dt0 = 0.1 made runs stall, 0.02 doubled
#: the steps); the box-scale mass is box_mass·V, so the box mode's frequency does not depend on N.
FIRE_DEFAULTS = dict(
    dt0=0.05, dt_max_factor=10.0, dt_min_factor=0.02, n_delay=20, f_inc=1.1, f_dec=0.5,
    alpha_start=0.1, f_alpha=0.99, n_uphill_max=2000, dmax=0.1, skin=0.3, box_mass=1.0,
)
#: FIRE's two forms (jam(integrator=...)): "euler", FIRE 2.0's semi-implicit Euler at
#: Δt_max = 10·Δt₀; "verlet", power and mixing on the synchronous velocity, Δt_max from each
#: stage's stiffest mode (packing.timestep)
INTEGRATORS = ("euler", "verlet")
#: the Verlet form's settings over FIRE_DEFAULTS.  α decays faster after the delay (f_α = 0.8,
#: FIRE 2.0's is 0.99): measured 1.11× fewer steps over 48 seeds at N = 1024 and 1.16× over 20
#: at N = 4096 (p = 1e-6, periodic), 1.14× with walls and 1.40× under gravity (steps summed),
#: the same φ and
#: excess within their errors; a floor on α or a viscous damping instead made it 1.5–10× slower
#: (BENCHMARKS.md, "The Verlet form")
VERLET_SETTINGS = dict(f_alpha=0.8)


def default_integrator(protocol: str) -> str:
    """The form :func:`packing.jam` uses when none is named: ``"verlet"``, except under the
    bisection protocol (``"euler"``: its fixed-box stages pass through unjammed states, whose
    stiffest mode understates the one to come, so the Verlet form's step cannot be set)."""
    return "euler" if protocol == "bisection" else "verlet"


def resolve_integrator(integrator, protocol: str) -> str:
    """``integrator`` checked against :data:`INTEGRATORS` and ``protocol``, or the protocol's
    default (:func:`default_integrator`) when None.  The Verlet form is refused under bisection
    (see :func:`default_integrator`)."""
    if integrator is None:
        return default_integrator(protocol)
    integrator = v.choice("integrator", integrator, INTEGRATORS)
    if integrator == "verlet" and protocol == "bisection":
        raise v.InputError("integrator='verlet' needs the enthalpy or grow protocol, got "
                           "protocol='bisection': its fixed-box stages pass through unjammed "
                           "states, whose stiffest mode understates the one to come")
    return integrator


def form_settings(integrator: str) -> dict:
    """:data:`FIRE_DEFAULTS` with the settings of ``integrator`` over them (in units of a
    smallest diameter 1; :func:`fire_units` converts) and the kernel's flag ``verlet``."""
    out = dict(FIRE_DEFAULTS)
    if integrator == "verlet":
        out.update(VERLET_SETTINGS)
    out["verlet"] = integrator == "verlet"
    return out
#: steps per kernel call: fixed, so that the result never depends on how it is reported
CHUNK_STEPS = 2000
#: energy per disk below which a fixed-box state counts as unjammed (U = 0 up to rounding)
UNJAM_ENERGY = 1e-28


def fire_units(fire, diameter, contact_law) -> dict:
    """FIRE's settings in the units of the smallest diameter ℓ (docs/physics.md §3).

    :data:`FIRE_DEFAULTS` are for ℓ = 1.  The lengths (``dmax``, ``skin``) scale with ℓ, and the
    time step with the period of the stiffest contacts: the contact stiffness is ∝ 1/σ² under
    the default laws (ε/σ² at unit relative overlap, unit disk mass), so Δt ∝ ℓ, and ∝ 1/σ under
    the scaled ones, so Δt ∝ √ℓ; the unjamming energy per disk scales with the energy unit (1,
    or ℓ under the scaled laws).  With it the minimisation is the same in any length unit: a
    packing jammed with diameters 4d at p_t/16 (default laws; p_t/4 scaled) is the packing of d
    at p_t scaled by 4, bit for bit, in the same number of steps, by every protocol
    (``tests/test_packing``; the ladder starts at :func:`packing.protocols.ladder_start`).
    Without it, diameters of 0.1 made every step unstable (3 million steps, then a stall) and
    diameters of 10 rebuilt the neighbour list at a skin of 0.03 diameters.
    """
    _, scaled = kernel_parameters(contact_law)
    ell = float(diameter)
    out = dict(fire)
    out["dt0"] = fire["dt0"] * (math.sqrt(ell) if scaled else ell)
    out["dmax"] = fire["dmax"] * ell
    out["skin"] = fire["skin"] * ell
    out["unjam_energy"] = UNJAM_ENERGY * (ell if scaled else 1.0)  # the energy unit
    return out


def fire_parameters(*, periodic, scale_mode, contact_law, gravity, pressure, ftol, ptol,
                    max_steps, stall, fire, chunk=CHUNK_STEPS, n_uphill_max=None,
                    unjam_energy=UNJAM_ENERGY, parallel=False):
    """The (ipar, fpar) arrays of :func:`packing._kernels.fire_run` for these settings.

    ``contact_law`` is a name of :data:`packing.law.CONTACT_LAWS`; the kernel gets its exponent
    and σ-scaling flag as plain numbers (:func:`packing.law.kernel_parameters`).
    """
    alpha, scaled = kernel_parameters(contact_law)
    ipar = np.zeros(K.N_IPAR, dtype=np.int64)
    ipar[K.IP_PERIODIC] = 1 if periodic else 0
    ipar[K.IP_SCALE_MODE] = scale_mode
    ipar[K.IP_NDELAY] = fire["n_delay"]
    ipar[K.IP_MAX_STEPS] = max_steps
    ipar[K.IP_STALL] = stall
    ipar[K.IP_NPNEG_MAX] = fire["n_uphill_max"] if n_uphill_max is None else n_uphill_max
    ipar[K.IP_CHUNK] = chunk
    ipar[K.IP_GRAVITY] = 1 if gravity > 0 else 0
    ipar[K.IP_PARALLEL] = 1 if parallel else 0
    ipar[K.IP_VERLET] = 1 if fire.get("verlet", False) else 0
    fpar = np.zeros(K.N_FPAR)
    fpar[K.FP_PT], fpar[K.FP_PTY] = v.pressure_pair("pressure", pressure)
    fpar[K.FP_ALPHA_LAW] = alpha
    fpar[K.FP_LAW_SCALED] = scaled
    fpar[K.FP_G] = gravity
    fpar[K.FP_FTOL] = ftol
    fpar[K.FP_PTOL] = ptol
    dt0 = fire["dt0"]
    fpar[K.FP_DT0] = dt0
    fpar[K.FP_DTMAX] = dt0 * fire["dt_max_factor"]
    fpar[K.FP_DTMIN] = dt0 * fire["dt_min_factor"]
    fpar[K.FP_FINC] = fire["f_inc"]
    fpar[K.FP_FDEC] = fire["f_dec"]
    fpar[K.FP_ASTART] = fire["alpha_start"]
    fpar[K.FP_FALPHA] = fire["f_alpha"]
    fpar[K.FP_DMAX] = fire["dmax"]
    fpar[K.FP_SKIN] = fire["skin"]
    fpar[K.FP_MASS] = fire["box_mass"]
    fpar[K.FP_UNJAM] = unjam_energy
    return ipar, fpar
