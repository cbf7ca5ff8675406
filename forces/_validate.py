"""Input checks for ``forces`` (the one validation helper of this package).

Every public function of ``forces`` validates its arguments here and raises
:class:`packing.validation.InputError` (a ``ValueError``) with a one-line message naming the
argument, the offending value and what is allowed.  A network that cannot carry the load (too few
contacts, a floppy mode, a numerically singular equilibrium matrix) raises :class:`NotRigidError`,
a subclass of ``InputError``: the command line prints it as one line like any other bad input.
"""

from __future__ import annotations

import numpy as np

from packing.validation import InputError, array, choice, integer, real
from packing.packing import Packing

__all__ = ["InputError", "NotRigidError", "array", "choice", "integer", "real", "packing_arg",
           "gap_tol", "method", "pressure", "stress", "tolerance",
           "law_arrays", "count", "seed", "METHODS"]

#: solve_forces methods (see forces.solve.solve_forces)
METHODS = ("auto", "splu", "min_norm", "nearest_law", "lsmr", "lsqr", "contact_law")


class NotRigidError(InputError):
    """The backbone cannot carry the load: hypostatic, floppy, or numerically singular.

    Attributes
    ----------
    n_contacts : int
        Backbone contacts N_c (unknowns).
    n_equations : int
        Independent equations a rigid backbone needs (rows of the equilibrium matrix).
    missing : int or None
        n_equations − n_contacts when the count alone is short; None when the count suffices
        but the matrix is (numerically) singular.
    """

    def __init__(self, message, *, n_contacts=0, n_equations=0, missing=None):
        super().__init__(message)
        self.n_contacts = n_contacts
        self.n_equations = n_equations
        self.missing = missing


def packing_arg(p):
    """The ``packing`` argument of :func:`forces.contact_network`: a packing.Packing with finite
    positions and positive radii."""
    if not isinstance(p, Packing):
        raise InputError(f"packing must be a packing.Packing (use Packing.from_arrays for "
                         f"arrays), got {type(p).__name__}")
    n = p.positions.shape[0] if np.ndim(p.positions) == 2 else -1
    array("packing.positions", p.positions, shape=(None, 2))
    array("packing.radii", p.radii, shape=(n,), positive=True)
    if n < 2:
        raise InputError(f"packing must hold at least 2 disks, got {n}")
    return p


def gap_tol(value):
    value = real("gap_tol", value, nonnegative=True)
    if value > 0.5:
        raise InputError(f"gap_tol must be <= 0.5 (in small-disk diameters; it counts near "
                         f"misses as contacts), got {value!r}")
    return value


def gravity(value, boundary):
    """The ``gravity`` argument of :func:`forces.contact_network`: g >= 0 along −y, given as a
    number or as the body-force acceleration vector (0, −g); walls only."""
    if np.ndim(value) == 1:
        vec = array("gravity", value, shape=(2,))
        if vec[0] != 0.0 or vec[1] > 0.0:
            raise InputError(f"gravity must point along -y, (0, -g) with g >= 0, got "
                             f"({vec[0]!r}, {vec[1]!r}): a tilted body force is not handled "
                             f"(the layer and rattler rules take gravity along -y; rotate the "
                             f"packing instead)")
        value = -float(vec[1])
    g = real("gravity", value, nonnegative=True)
    if g > 0 and boundary != "walls":
        raise InputError(f"gravity needs boundary='walls' (in a periodic box nothing carries the "
                         f"weight), got gravity={g!r} with boundary={boundary!r}")
    return g


def method(value):
    return choice("method", value, METHODS)


def pressure(value):
    if value is None:
        return None
    return real("pressure", value, positive=True)


def stress(value):
    """A symmetric, finite (2, 2) target stress with positive trace, or None."""
    if value is None:
        return None
    s = array("stress", value, shape=(2, 2))
    if abs(s[0, 1] - s[1, 0]) > 1e-12 * max(1.0, float(np.abs(s).max())):
        raise InputError(f"stress must be symmetric, got xy = {s[0, 1]!r} and yx = {s[1, 0]!r}")
    if not s[0, 0] + s[1, 1] > 0:
        raise InputError(f"stress must have a positive trace (compression), got "
                         f"{s[0, 0] + s[1, 1]!r}")
    return s


def tolerance(name, value):
    value = real(name, value, positive=True)
    if value >= 1:
        raise InputError(f"{name} must be < 1, got {value!r}")
    return value


def law_arrays(overlap, sigma):
    """Arguments of :func:`forces.contact_law_force`: finite ``overlap`` (any shape; negative
    values are separations) and finite, positive ``sigma`` of the same shape (or a scalar)."""
    ov = np.asarray(array("overlap", overlap, shape=(None,) * np.ndim(overlap)))
    if np.ndim(overlap) == 0:
        ov = ov.reshape(())
    sg = np.asarray(array("sigma", sigma, shape=(None,) * np.ndim(sigma), positive=True))
    if np.ndim(sigma) == 0:
        sg = sg.reshape(())
    if sg.ndim and sg.shape != ov.shape:
        raise InputError(f"sigma must have the shape of overlap {ov.shape} (or be a scalar), "
                         f"got {sg.shape}")
    return ov, sg


def count(name, value, *, zero=False):
    """An integer > 0 (>= 0 with ``zero``): a number of samples or steps."""
    value = integer(name, value)
    if value < 0 or (value == 0 and not zero):
        raise InputError(f"{name} must be {'>= 0' if zero else '> 0'}, got {value}")
    return value


def seed(value):
    """A seed for ``numpy.random.default_rng``: an int >= 0 or a Generator (used as it is)."""
    if isinstance(value, np.random.Generator):
        return value
    return integer("seed", value, minimum=0)
