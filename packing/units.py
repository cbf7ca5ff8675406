"""Units of the smallest diameter ℓ: what makes a jam the same in any length unit
(docs/physics.md §3, "FIRE 2.0").

Under the default laws the contact energy is ε at any σ (U = (ε/α)(δ/σ)^α), so pressures go as
ε/ℓ² and forces as ε/ℓ; under the scaled laws (U ∝ σ) as ε/ℓ and ε.  The floor's predictions
(:mod:`packing.convergence`) and FIRE's settings (:data:`packing.fire.FIRE_DEFAULTS`) are
for ℓ = 1; these functions carry them to any ℓ.
"""

from __future__ import annotations

import dataclasses

from packing import validation as v
from packing.law import kernel_parameters
from packing.scene import Scene


def pressure_unit(diameter, contact_law) -> float:
    """The pressure unit of the smallest diameter ℓ: ε/ℓ² under the default laws (U is an energy
    ε at any σ), ε/ℓ under the scaled ones (U ∝ σ)."""
    _, scaled = kernel_parameters(contact_law)
    ell = float(diameter)
    return 1.0 / (ell if scaled else ell * ell)


def force_unit(diameter, contact_law) -> float:
    """The factor that puts a contact force in the units of the smallest diameter ℓ: ℓ under
    the default laws (their forces scale as ε/ℓ), 1 under the scaled ones (as ε)."""
    _, scaled = kernel_parameters(contact_law)
    return 1.0 if scaled else float(diameter)


def unit_scene(scene, diameter) -> Scene:
    """``scene`` with its pressure in the units of the smallest diameter ``diameter`` (the
    scene itself when that is 1): what the floor's predictions (:func:`default_ftol`,
    :func:`packing.convergence.floor_warnings`) need, since they assume a smallest diameter 1.
    """
    if float(diameter) == 1.0:
        return scene
    p = scene.pressure / pressure_unit(diameter, scene.contact_law)
    if not p <= 1.0:
        raise v.InputError(
            f"pressure {scene.pressure!r} with a smallest diameter of {float(diameter):.6g} is "
            f"{p:.3g} in units of that diameter's pressure ({scene.contact_law} law); it must be "
            f"<= 1 (overlaps comparable to diameters beyond)")
    return dataclasses.replace(scene, pressure=p)
