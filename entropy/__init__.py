"""entropy: the recursion solution of rho(g) and P(f), and the H-theorem checks.

Public API of the recursion solver (see :mod:`entropy.recursion`):

* :func:`solve_recursion` -- iterate Eqs. (conneqn) and (colleq) of the paper to a fixed point;
* :func:`recursion_step` -- one Monte Carlo step from a given P(f);
* :class:`RecursionResult`, :class:`RecursionStep` -- their frozen results.
"""

from entropy.recursion import RecursionResult, RecursionStep, recursion_step, solve_recursion

__all__ = ["solve_recursion", "recursion_step", "RecursionResult", "RecursionStep"]
