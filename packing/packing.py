"""The :class:`Packing`: a jammed (or imported) configuration of disks, with its diagnostics."""

from __future__ import annotations

import dataclasses
import functools
import json
import math

import numpy as np

from packing import validation as v
from packing.validation import frozen as _frozen
from packing.contacts import Contacts, find_contacts, psi6, with_rattlers
from packing.convergence import JamStatus
from packing.law import DEFAULT_LAW, LawBalance, LawWarning, check_law, contact_sigma, \
    force_balance, law_force
from packing.scene import Scene
from packing.hessian import Stability, StabilityStatus, load_bearing, stability, stress_rows


@dataclasses.dataclass(frozen=True)
class Box:
    """Simulation box in the attribute layout freud and HOOMD read (``freud.Box.from_box``)."""

    Lx: float
    Ly: float
    Lz: float = 0.0
    xy: float = 0.0
    xz: float = 0.0
    yz: float = 0.0
    dimensions: int = 2

    def __iter__(self):  # (Lx, Ly), so that ``Lx, Ly = packing.box`` works
        return iter((self.Lx, self.Ly))

    def __len__(self):  # with __getitem__: the box reads as the sequence (Lx, Ly)
        return 2

    def __getitem__(self, k):
        """``box[0]`` is L_x, ``box[1]`` is L_y (also negative indices and slices)."""
        return (self.Lx, self.Ly)[k]

    def __array__(self, dtype=None, copy=None):
        return np.array([self.Lx, self.Ly], dtype=dtype)

    @property
    def area(self) -> float:
        return self.Lx * self.Ly


@dataclasses.dataclass(frozen=True)
class JamStage:
    """One FIRE minimisation of a jam (a stage of the pressure ladder, or one step of the
    bisection), as :attr:`Packing.stages` lists them.

    Attributes
    ----------
    pressure : float
        The stage's target pressure p_k (units of the Scene's pressure).
    steps : int
        FIRE steps it took.
    seconds : float
        Its wall time.
    contacts : int
        Overlapping pairs at its end (rattlers' included).
    residual : float
        max_i |F_i| / ⟨f⟩ at its end (stages before the last of a ladder stop at the looser
        ``packing.protocols.LADDER_FTOL``).
    status : str
        How the minimisation stopped (``converged``, ``unjammed``, ``stagnated``, …).
    dt_max : float
        FIRE's largest time step in the stage (``jam(integrator="verlet")`` sets it per stage
        from the stiffest mode, :mod:`packing.timestep`).
    """

    pressure: float
    steps: int
    seconds: float
    contacts: int
    residual: float
    status: str
    dt_max: float = math.nan


@dataclasses.dataclass(frozen=True, eq=False)
class Packing:
    """A packing of disks in a periodic box or a walled rectangle.

    Attributes
    ----------
    positions : ndarray, shape (n, 2)
        Disk centres in [0, L_x) × [0, L_y) (real units: small diameter = 1).
    radii : ndarray, shape (n,)
        Disk *radii* (the small disks of the default mixture have radius 0.5).
    box : Box
        ``box.Lx``, ``box.Ly``; walls lie at x = 0, L_x and y = 0, L_y.
    boundary : {"periodic", "walls"}
    scene : Scene or None
        The scene it was jammed from (None for packings made elsewhere).
    contact_law : {"harmonic", "hertz", "harmonic_scaled", "hertz_scaled"}
        The law that turns overlaps into forces (:mod:`packing.law`, docs/physics.md §2):
        ``harmonic`` (default) and ``hertz`` are U = (ε/α)(δ/σ)^α (O'Hern et al. 2003, jax-md),
        the ``_scaled`` ones U = (ε/α) σ (δ/σ)^α.
    pressure : float
        Virial pressure (1/2V) Σ_c f_c d_c (docs/physics.md §1; walls: mean wall load per length).
    energy : float
        Total contact (and gravitational) energy.
    residual : float
        max_i |F_i| / ⟨f⟩ at the end of the minimisation.
    status : JamStatus
        How the jam ended (:class:`~packing.JamStatus`; ``IMPORTED`` for packings made
        elsewhere).  Only ``CONVERGED`` is a jammed packing (:attr:`converged`).
    message : str
        The status in words, with its numbers: ``converged`` or why not (``not rigid: 5
        contacts short of the isostatic count …``, ``stagnated at the double-precision floor
        …``, ``step cap reached``, …).
    steps : int
        FIRE steps taken (all stages).
    seconds : float
        Wall time of ``jam``.
    ftol, ptol : float
        Tolerances it was jammed with (NaN for imported packings).
    wall_loads : ndarray, shape (4,) or None
        Load per length on the left, right, bottom and top walls.
    stages : tuple of JamStage
        Each FIRE minimisation of the jam in order (the pressure ladder's stages, or the
        bisection's steps): where the steps and the seconds went.  Not stored in files (their
        wall times would make the same seed's files differ); () for loaded packings.
    positions_lo : ndarray, shape (n, 2), or None
        Low parts of double-double centres, ``positions + positions_lo`` (a packing taken below
        the double-precision floor by :func:`packing.decompress`; periodic or walled), or
        None.
        Where set, :attr:`contacts` computes every overlap in double-double
        (:func:`packing.find_contacts`), and so do the forces and statistics built on it.
    """

    positions: np.ndarray
    radii: np.ndarray
    box: Box
    boundary: str = "periodic"
    scene: Scene | None = None
    contact_law: str = DEFAULT_LAW
    pressure: float = math.nan
    energy: float = math.nan
    residual: float = math.nan
    status: JamStatus = JamStatus.IMPORTED
    message: str = "imported"
    steps: int = 0
    seconds: float = 0.0
    ftol: float = math.nan
    ptol: float = math.nan
    wall_loads: np.ndarray | None = None
    bisection: dict | None = dataclasses.field(default=None, repr=False)
    stages: tuple = dataclasses.field(default=(), repr=False)
    positions_lo: np.ndarray | None = dataclasses.field(default=None, repr=False)

    def __post_init__(self):
        if not isinstance(self.status, JamStatus):
            raise v.InputError(f"status must be a packing.JamStatus, got {self.status!r}")
        if self.positions_lo is not None and self.gravity != 0.0:
            raise v.InputError("positions_lo (double-double positions) needs gravity 0 (the "
                               f"weights are not carried in double-double), got gravity="
                               f"{self.gravity!r}")

    @property
    def converged(self) -> bool:
        """Whether it is a jammed packing: ``status is JamStatus.CONVERGED`` (the force and
        pressure tolerances met, the residual well below the weakest backbone contact force
        and the backbone rigid; :mod:`packing.convergence`)."""
        return self.status is JamStatus.CONVERGED

    def _judged(self, status, message, *, seconds=None) -> "Packing":
        """This packing with another verdict (the contacts already found are kept)."""
        kw = dict(status=status, message=message)
        if seconds is not None:
            kw["seconds"] = seconds
        q = dataclasses.replace(self, **kw)
        for key in ("contacts", "_stability"):
            if key in self.__dict__:
                q.__dict__[key] = self.__dict__[key]
        return q

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_arrays(cls, positions, radii, box, boundary="periodic", *,
                    contact_law=DEFAULT_LAW, warn=True):
        """Wrap a packing made by another program so the rest of hgrain can analyse it.

        Parameters
        ----------
        positions : array_like, shape (n, 2)
            Disk centres (periodic: any image, wrapped here; walls: inside the box).
        radii : array_like, shape (n,)
            Disk *radii* > 0 (pass diameters / 2 if your program stores diameters).
        box : (L_x, L_y)
        boundary : {"periodic", "walls"}
        contact_law : {"harmonic", "hertz", "harmonic_scaled", "hertz_scaled"}
            The law the packing was minimised with, used to turn overlaps into forces
            (pressure, ``forces.contact_network``).  Default ``harmonic``: U = ½(δ/σ)², as
            jax-md's ``soft_sphere`` with ε = 1 and the O'Hern et al. (2003) papers.
        warn : bool
            Issue a :class:`~packing.law.LawWarning` when the geometry is not force-balanced
            under ``contact_law`` (default True).  The check itself is always made and kept as
            :attr:`law_balance` (which also names the law it is balanced under, if any).

        Warns
        -----
        LawWarning
            Overlapping contacts whose contact-law forces leave some disk off balance by more
            than :data:`packing.law.BALANCE_TOL` of the mean force: the geometry was not
            minimised under this law (e.g. it was under the other convention, which the
            message then names), or not minimised at all.
        """
        x = v.array("positions", positions, shape=(None, 2))
        n = x.shape[0]
        if n < 2:
            raise v.InputError(f"positions must hold at least 2 disks, got {n}")
        r = v.array("radii", radii, shape=(n,), positive=True)
        try:
            L = v.array("box", tuple(box), shape=(2,), positive=True)
        except TypeError:
            raise v.InputError(f"box must be (Lx, Ly), got {box!r}") from None
        v.choice("boundary", boundary, ("periodic", "walls"))
        check_law(contact_law)
        if not isinstance(warn, bool):
            raise v.InputError(f"warn must be True or False, got {warn!r}")
        if boundary == "periodic":
            x = x - np.floor(x / L) * L
            x[x >= L] = 0.0
        else:
            bad = np.flatnonzero(~((x >= 0) & (x <= L)).all(axis=1))
            if bad.size:
                raise v.InputError(f"positions must lie inside the walls [0, Lx] x [0, Ly], got "
                                   f"{tuple(x[bad[0]])} at index {bad[0]}")
        p = cls(positions=_frozen(x), radii=_frozen(r), box=Box(float(L[0]), float(L[1])),
                boundary=boundary, contact_law=contact_law)
        object.__setattr__(p, "pressure", p._virial_pressure())
        if warn and not p.law_balance.balanced:
            import warnings

            warnings.warn(p.law_balance.message, LawWarning, stacklevel=2)
        return p

    @classmethod
    def _from_jam(cls, *, positions, radii, box, wall_loads, scene, **kw):
        wl = None if wall_loads is None else _frozen(np.asarray(wall_loads, dtype=float))
        return cls(positions=_frozen(positions), radii=_frozen(radii), box=Box(*box),
                   boundary=scene.boundary, scene=scene, contact_law=scene.contact_law,
                   wall_loads=wl, **kw)

    # -- geometry ------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(self.positions.shape[0])

    @property
    def diameters(self) -> np.ndarray:
        return 2.0 * self.radii

    @property
    def phi(self) -> float:
        """Packing fraction Σ π r² / (L_x L_y)."""
        return float(math.pi * np.sum(self.radii ** 2) / self.box.area)

    @property
    def points(self) -> np.ndarray:
        """(n, 3) centres with z = 0, shifted to [−L/2, L/2) as freud expects."""
        pts = np.zeros((self.n, 3))
        pts[:, 0] = self.positions[:, 0] - 0.5 * self.box.Lx
        pts[:, 1] = self.positions[:, 1] - 0.5 * self.box.Ly
        return pts

    @property
    def gravity(self) -> float:
        """g along −y the packing was jammed under (its scene's; 0 when none or imported)."""
        return float(self.scene.gravity) if self.scene is not None else 0.0

    @functools.cached_property
    def contacts(self) -> Contacts:
        """Contacts and rattlers (strict overlap; see :func:`packing.contacts.find_contacts`).

        The rattler rule is the scene's contact rule (:mod:`packing.rattlers`: the zero-load
        rule, or under gravity the weight rule) where its backbone is exactly the set of disks
        with a load-bearing contact (:func:`packing.hessian.load_bearing`); elsewhere the
        Hessian decides (:meth:`stability`: a disk is a rattler when it has no load-bearing
        contact or carries a soft local mode, docs/physics.md §4.2), and
        ``contacts.rattler_rule`` is "hessian".  The isostatic
        count is the protocol's (:func:`packing.contacts.isostatic_count`).  The counts
        ``n_rattlers``, ``n_backbone``, ``n_contacts`` and ``excess`` all follow it."""
        c = find_contacts(self.positions, self.radii, tuple(self.box), self.boundary,
                          gravity=self.gravity, stress_rows=stress_rows(self.scene, self.boundary),
                          positions_lo=self.positions_lo)
        if c.n_backbone > 0 and np.array_equal(load_bearing(self, c)[3], ~c.rattler):
            return c  # the rule's backbone is the set of loaded disks: the two agree
        st = self.stability()
        if st.status is StabilityStatus.NO_BACKBONE or np.array_equal(st.rattler, c.rattler):
            return c
        return with_rattlers(c, st.rattler, "hessian")

    def stability(self) -> Stability:
        """The Hessian's verdict on this packing (:func:`packing.hessian.stability`): its
        lowest modes, negative and floppy ones, and the rattlers it finds.  Cached."""
        if "_stability" not in self.__dict__:
            self.__dict__["_stability"] = stability(self)
        return self.__dict__["_stability"]

    @property
    def n_contacts(self) -> int:
        """N_c: backbone contacts (wall contacts included)."""
        return self.contacts.n_contacts

    @property
    def n_backbone(self) -> int:
        """N′: non-rattler disks."""
        return self.contacts.n_backbone

    @property
    def n_rattlers(self) -> int:
        return self.contacts.n_rattlers

    @property
    def excess(self) -> int:
        """N_c − 2(N′ − 1) − 1 in a periodic box (N_c − 2N′ − 1 with walls; under gravity over
        the backbone of the gravity rattler rule, docs/physics.md §4.1)."""
        return self.contacts.excess

    @property
    def z_backbone(self) -> float:
        """Mean coordination of the backbone, 2 N_c / N′ (disk–disk contacts counted twice)."""
        c = self.contacts
        if c.n_backbone == 0:
            return 0.0
        return float(np.sum(c.z[~c.rattler]) / c.n_backbone)

    def psi6(self):
        """(global |⟨ψ6⟩|, mean local |ψ6|) of the backbone: crystallinity of the packing."""
        return psi6(self.positions, self.radii, tuple(self.box), self.boundary,
                    contacts=self.contacts)

    def law_forces(self) -> np.ndarray:
        """Contact-law force of every contact of :attr:`contacts`, from its overlap.

        f = (1/σ)(δ/σ)^(α−1), or (δ/σ)^(α−1) for the ``_scaled`` laws (docs/physics.md Eqs.
        2.2, 2.3; :func:`packing.law.law_force`), σ = r_a + r_b (the diameter 2 r_a for a
        wall), as the FIRE kernel computes it; 0 where δ <= 0.  Shape (m,), aligned with
        ``contacts.a``.
        """
        c = self.contacts
        return law_force(c.overlap, contact_sigma(c.a, c.b, self.radii), self.contact_law)

    @functools.cached_property
    def law_balance(self) -> LawBalance:
        """Is this geometry force-balanced under :attr:`contact_law`?  (:class:`LawBalance`:
        status, max_i |F_i|/⟨f⟩ under every law, the laws it is balanced under, a message.)

        Weights under the scene's gravity are included.  ``Packing.from_arrays`` warns when
        this is not balanced (docs/physics.md §2, Eq. 2.7)."""
        c = self.contacts
        weight = None
        if self.scene is not None and self.scene.gravity > 0:
            weight = math.pi * self.radii ** 2 * self.scene.gravity
        return force_balance(c.a, c.b, c.normal, c.overlap, self.radii, tuple(self.box),
                             self.contact_law, weight=weight)

    def _virial_pressure(self) -> float:
        f = self.law_forces()
        return float(np.sum(f * self.contacts.distance) / (2.0 * self.box.area))

    def summary(self) -> dict:
        """Plain-dict summary (the ``hgrain pack --json`` fields), with the Hessian's verdict
        under ``stability`` (:meth:`Stability.summary`; None for a non-finite state)."""
        return dict(
            n=self.n, boundary=self.boundary, phi=self.phi, pressure=self.pressure,
            target_pressure=None if self.scene is None else self.scene.pressure,
            converged=bool(self.converged), status=self.status.value,
            message=self.message, steps=int(self.steps),
            residual=self.residual, energy=self.energy, n_contacts=self.n_contacts,
            n_backbone=self.n_backbone, n_rattlers=self.n_rattlers,
            rattler_fraction=self.n_rattlers / self.n, excess=self.excess,
            z_backbone=self.z_backbone, box=[self.box.Lx, self.box.Ly],
            wall_loads=None if self.wall_loads is None else [float(w) for w in self.wall_loads],
            seconds=self.seconds,
            stages=[dataclasses.asdict(s) for s in self.stages],
            stability=(None if self.status is JamStatus.NONFINITE
                       else self.stability().summary()),
        )

    # -- files ---------------------------------------------------------------------------
    def save(self, path) -> None:
        """Write the master copy as .npz (no pickle, versioned, atomic)."""
        from packing import io  # lazy: packing.io builds on this module (it makes Packings)

        io.save_packing(self, path)

    @classmethod
    def load(cls, path) -> "Packing":
        """Read a file written by :meth:`save` (checked: format, version, shapes, values)."""
        from packing import io  # lazy: packing.io builds on this module (it makes Packings)

        return io.load_packing(path)

    def to_gsd(self, path) -> None:
        """Export to GSD (HOOMD's format; OVITO reads it).  Needs the ``gsd`` extra."""
        from packing import io  # lazy: packing.io builds on this module (it makes Packings)

        io.write_gsd(self, path)

    def to_extxyz(self, path) -> None:
        """Export to extended XYZ (OVITO, ASE)."""
        from packing import io  # lazy: packing.io builds on this module (it makes Packings)

        io.write_extxyz(self, path)

    def to_lammps_data(self, path) -> str:
        """Export to a LAMMPS data file, with the input script that reproduces the contact law
        written beside it (:func:`packing.lammps.write_lammps_data`); returns the script's
        path.  Raises :class:`InputError` for what LAMMPS cannot represent faithfully (walls
        under a Hertz law, walls with many sizes)."""
        from packing import lammps

        return lammps.write_lammps_data(self, path)

    @classmethod
    def from_lammps(cls, path, *, type_radii=None, boundary=None, contact_law=None, frame=-1,
                    warn=True) -> "Packing":
        """Read a LAMMPS data file (``atom_style sphere`` or ``atomic``) or text dump; the
        arguments and errors are those of :func:`packing.lammps.read_lammps`."""
        from packing import lammps

        return lammps.read_lammps(path, type_radii=type_radii, boundary=boundary,
                                  contact_law=contact_law, frame=frame, warn=warn)

    def plot(self, ax=None, **kw):
        """Draw the disks (rattlers grey); see :func:`packing.plot.draw_packing`."""
        from packing import plot

        return plot.draw_packing(self, ax=ax, **kw)

    def meta(self) -> dict:
        """JSON-able metadata stored beside the arrays.

        Wall time (``seconds``) is left out on purpose: the same seed and scene must give
        bitwise the same file.
        """
        return dict(
            boundary=self.boundary, contact_law=self.contact_law, pressure=self.pressure,
            energy=self.energy, residual=self.residual, converged=bool(self.converged),
            status=self.message, jam_status=self.status.value, steps=int(self.steps),
            ftol=self.ftol, ptol=self.ptol,
            wall_loads=None if self.wall_loads is None else [float(w) for w in self.wall_loads],
            scene=None if self.scene is None else json.loads(self.scene.to_json()),
        )
