"""entropy.recursion: the recursion (Monte Carlo) solution of ρ(g) and P(f) (docs/physics.md §9).

* :mod:`entropy.recursion.solver` -- :func:`solve_recursion`, which iterates Eqs. (9.1) and (9.2) to
  a fixed point, and :func:`recursion_step`, one Monte Carlo step from a given P(f);
* :mod:`entropy.recursion.result` -- the frozen results (:class:`RecursionResult`,
  :class:`RecursionStep`), :class:`RecursionStatus`, and the versioned result file.

The numba kernels (the cone of stable forces of four contacts, the sampler's pass, the random
streams) are private to this subpackage.
"""

from entropy.recursion.result import RecursionResult, RecursionStatus, RecursionStep
from entropy.recursion.solver import recursion_step, solve_recursion

__all__ = ["RecursionResult", "RecursionStatus", "RecursionStep", "recursion_step",
           "solve_recursion"]
