"""The :class:`Scene`: what system to jam, naming only the effects it wants.

Units (docs/physics.md §1): lengths in units of the small-disk *diameter*;
contact stiffness ε = 1; forces and pressure in those units.  Sizes are given as *diameters*
here and stored as *radii* in a :class:`~packing.Packing`.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from packing import validation as v
from packing.law import DEFAULT_LAW, LAW_EXPONENT, check_law

DISPERSITIES = ("bidisperse", "monodisperse", "polydisperse")
BOUNDARIES = ("periodic", "walls")
PROTOCOLS = ("enthalpy", "bisection", "grow")
PRECISIONS = ("double", "double-double")


@dataclasses.dataclass(frozen=True)
class Scene:
    """A system to jam and the effects it has; nothing else enters the simulation.

    Parameters
    ----------
    n : int
        Number of disks, >= 2.
    dispersity : {"bidisperse", "monodisperse", "polydisperse"}
        ``bidisperse``: 50:50 mixture of diameters 1 and ``ratio`` (O'Hern et al. 2003).
        ``monodisperse``: all diameters 1 (crystallises; see ``Packing.psi6``).
        ``polydisperse``: diameters uniform on [1, 1 + 2·``spread``] ... i.e. mean 1 + spread,
        half-width ``spread`` relative to the smallest possible diameter 1.
    ratio : float
        Large-to-small diameter ratio of the bidisperse mixture, > 0 (default 1.4).
    spread : float
        Polydisperse half-width, >= 0 (diameters uniform on [1, 1 + 2·spread]).
    boundary : {"periodic", "walls"}
        Periodic box, or a rectangle of flat, rigid, frictionless walls.
    aspect : float
        L_x / L_y of the box or container, > 0.
    pressure : float
        Target pressure p_t > 0 in units of ε per small diameter (virial pressure in a periodic
        box; the load per length on each wall with walls).  With ``stress_ratio`` r ≠ 1 it is
        the mean normal stress (σ_xx + σ_yy)/2.
    stress_ratio : float
        σ_yy / σ_xx of the target stress, r in [1/4, 4] (default 1: isotropic).  The walls
        then carry σ_xx = 2 p_t/(1 + r) (the walls at x = 0, L_x) and σ_yy = 2 p_t r/(1 + r)
        (at y = 0, L_y) per length.  Only with ``boundary="walls"`` and the ``enthalpy``
        protocol, whose two pistons move independently (:attr:`stress`).  A frictionless
        packing holds r only up to about 1.3 (or down to 1/1.3); beyond, it flows and the jam
        ends ``JamStatus.FLOWED`` (docs/physics.md §3).
    contact_law : {"harmonic", "hertz", "harmonic_scaled", "hertz_scaled"}
        ``harmonic`` (default) and ``hertz``: U = (ε/α)(δ/σ)^α with α = 2 or 5/2, σ = r_i + r_j,
        δ = σ − d (O'Hern et al. 2003; jax-md's ``soft_sphere``; docs/physics.md Eq. 2.2).
        ``harmonic_scaled``, ``hertz_scaled``: U = (ε/α) σ (δ/σ)^α, hgrain's law before file
        format 2 (Eq. 2.3).  :mod:`packing.law`.
    gravity : float
        Acceleration g >= 0 along −y acting on disks of unit areal mass density (m = π r²).
        Only with walls.
    protocol : {"enthalpy", "bisection", "grow"}
        How p_t is reached: FIRE on U + p_t·V with the box scale (walls: both wall positions) as
        extra degrees of freedom; O'Hern compress/decompress bisection on φ at fixed box;
        inflate the disks in a container of fixed shape (one scale degree of freedom).
    phi_init : float
        Packing fraction of the random initial state (0 < phi_init < 2; above ~0.84 the start
        has large overlaps, which is fine).
    seed : int
        Seed of the random initial state (numpy PCG64).  Same seed, scene → bitwise same packing.
    precision : {"double", "double-double"}
        ``double`` (default): FIRE in double precision, whose floor (docs/physics.md (3.7))
        sets the lowest pressure it resolves.  ``double-double``: below that pressure the scene
        is jammed by FIRE where double resolves it (:func:`packing.convergence.dd_start_pressure`)
        and decompressed to p_t on its contact network in double-double
        (:func:`packing.decompress`); the packing carries its low parts.  Periodic or walled
        (both pistons at p_t), enthalpy protocol, isotropic pressure, no gravity.
    """

    n: int = 1024
    dispersity: str = "bidisperse"
    ratio: float = 1.4
    spread: float = 0.2
    boundary: str = "periodic"
    aspect: float = 1.0
    pressure: float = 1e-4
    stress_ratio: float = 1.0
    contact_law: str = DEFAULT_LAW
    gravity: float = 0.0
    protocol: str = "enthalpy"
    phi_init: float = 0.80
    seed: int = 0
    precision: str = "double"

    def __post_init__(self):
        v.integer("n", self.n, minimum=2)
        v.choice("dispersity", self.dispersity, DISPERSITIES)
        v.real("ratio", self.ratio, positive=True)
        v.real("spread", self.spread, nonnegative=True)
        if self.dispersity == "polydisperse" and self.spread > 10:
            raise v.InputError(f"spread must be <= 10 (diameters 1 … 21), got {self.spread!r}")
        if self.dispersity == "bidisperse" and not (0.1 <= self.ratio <= 10):
            raise v.InputError("ratio must be in [0.1, 10] for a bidisperse mixture, got "
                               f"{self.ratio!r}")
        v.choice("boundary", self.boundary, BOUNDARIES)
        v.real("aspect", self.aspect, positive=True)
        if not (0.01 <= self.aspect <= 100):
            raise v.InputError(f"aspect must be in [0.01, 100], got {self.aspect!r}")
        v.real("pressure", self.pressure, positive=True)
        if self.pressure > 1.0:
            raise v.InputError("pressure must be <= 1 (overlaps comparable to diameters "
                               f"beyond), got {self.pressure!r}")
        v.real("stress_ratio", self.stress_ratio, positive=True)
        if not (0.25 <= self.stress_ratio <= 4.0):
            raise v.InputError(f"stress_ratio must be in [0.25, 4] (sigma_yy / sigma_xx), got "
                               f"{self.stress_ratio!r}")
        if self.stress_ratio != 1.0 and (self.boundary != "walls" or self.protocol != "enthalpy"):
            raise v.InputError(
                f"stress_ratio {self.stress_ratio!r} needs boundary='walls' and "
                f"protocol='enthalpy' (two pistons that move independently), got "
                f"boundary={self.boundary!r}, protocol={self.protocol!r}: a periodic box here "
                f"keeps its aspect, bisection and grow keep the container's shape")
        check_law(self.contact_law)
        v.real("gravity", self.gravity, nonnegative=True)
        if self.gravity > 0 and self.boundary != "walls":
            raise v.InputError(f"gravity needs boundary='walls', got gravity={self.gravity!r} "
                               f"with boundary={self.boundary!r}")
        v.choice("protocol", self.protocol, PROTOCOLS)
        v.real("phi_init", self.phi_init, positive=True, maximum=2.0)
        v.integer("seed", self.seed, minimum=0, maximum=2**63 - 1)
        v.choice("precision", self.precision, PRECISIONS)
        if self.precision == "double-double" and (self.protocol != "enthalpy"
                                                  or self.gravity != 0.0
                                                  or self.stress_ratio != 1.0):
            raise v.InputError(
                f"precision 'double-double' needs protocol='enthalpy', no gravity and an "
                f"isotropic pressure (the decompression moves the box or both pistons to p_t "
                f"without weights), got protocol={self.protocol!r}, gravity={self.gravity!r}, "
                f"stress_ratio={self.stress_ratio!r}")

    # -- derived -------------------------------------------------------------------------
    @property
    def law_exponent(self) -> float:
        """α of the contact law (2 harmonic, 2.5 Hertz, either convention)."""
        return LAW_EXPONENT[self.contact_law]

    def diameters(self, rng: np.random.Generator) -> np.ndarray:
        """Draw the N disk *diameters* (shape (n,), small diameter 1) for this scene.

        Bidisperse: exactly n//2 small and n − n//2 large, in random order.
        """
        n = self.n
        if self.dispersity == "monodisperse":
            return np.ones(n)
        if self.dispersity == "bidisperse":
            d = np.ones(n)
            d[n // 2:] = self.ratio
            rng.shuffle(d)
            # the small-disk diameter is the unit even when ratio < 1
            return d / d.min()
        return 1.0 + 2.0 * self.spread * rng.random(n)

    @property
    def stress(self) -> tuple:
        """(σ_xx, σ_yy) of the target: (2 p_t/(1 + r), 2 p_t r/(1 + r)), r = ``stress_ratio``
        ((p_t, p_t) when r = 1, exactly)."""
        r = self.stress_ratio
        if r == 1.0:
            return (self.pressure, self.pressure)
        return (2.0 * self.pressure / (1.0 + r), 2.0 * self.pressure * r / (1.0 + r))

    def to_json(self) -> str:
        data = dataclasses.asdict(self)
        if self.stress_ratio == 1.0:      # an isotropic record carries no stress_ratio key
            del data["stress_ratio"]
        if self.precision == "double":    # nor a double-precision one a precision key
            del data["precision"]
        return json.dumps(data, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "Scene":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise v.InputError(f"scene record is not valid JSON: {exc}") from None
        if not isinstance(data, dict):
            raise v.InputError("scene record must be a JSON object")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise v.InputError(f"scene record has unknown fields {unknown}; "
                               f"allowed: {sorted(known)}")
        return cls(**data)

    def replace(self, **changes) -> "Scene":
        return dataclasses.replace(self, **changes)


def box_for(diameters: np.ndarray, phi: float, aspect: float) -> tuple[float, float]:
    """(L_x, L_y) of a box of aspect L_x/L_y holding disks of these *diameters* at fraction φ."""
    area = math.pi * float(np.sum(diameters ** 2)) / 4.0
    ly = math.sqrt(area / (phi * aspect))
    return aspect * ly, ly
