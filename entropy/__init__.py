"""entropy: the recursion solution of rho(g) and P(f), and the H-theorem checks.

Public API of the recursion solver (see :mod:`entropy.recursion`):

* :func:`solve_recursion` -- iterate Eqs. (conneqn) and (colleq) of the paper to a fixed point;
* :func:`recursion_step` -- one Monte Carlo step from a given P(f);
* :class:`RecursionResult`, :class:`RecursionStep` -- their frozen results;
  :class:`RecursionStatus` -- how the iteration ended (``RecursionResult.recursion_status``).

The H-theorem check (see :mod:`entropy.htheorem`) and the theory against packings
(:mod:`entropy.compare`):

* :func:`check_htheorem` -- H_j across bulk layers of an ensemble, slope and chi^2 tests, the
  wall profile (walled ensembles) and the layer-by-layer theory comparison;
* :func:`wall_profile` -- H_j against the distance from a wall, folded, with its near-wall test
  (:mod:`entropy.wallprofile`);
* :func:`layer_theory` -- H_j - H_theory,j with the recursion solved for each layer's own fabric
  (:mod:`entropy.layertheory`);
* :func:`compare_pf` -- the recursion's P(f) against the packings' Z = 4 grains, with the
  data's noise floor and the tail mass (:func:`compare_forces` for plain force groups);
* :func:`theory_table` -- the 2 x 2 of fabric {isotropic, the packings' own} x weighting
  {sampled, matched} against the packings (:mod:`entropy.table`).
"""

from entropy.compare import PfComparison, compare_forces, compare_pf
from entropy.constancy import ConstancyTest, constancy_test
from entropy.htheorem import HCheck, check_htheorem
from entropy.layertheory import LayerSample, LayerTheory, layer_theory, pool_layers
from entropy.htheory import HDifference, TheoryEntropy, h_difference, theory_entropy
from entropy.recursion import RecursionResult, RecursionStep, recursion_step, solve_recursion
from entropy.result import RecursionStatus
from entropy.wallprofile import WallProfile, wall_profile
from entropy.table import TheoryTable, theory_table

__all__ = ["solve_recursion", "recursion_step", "RecursionResult", "RecursionStep",
           "RecursionStatus",
           "check_htheorem", "HCheck", "constancy_test", "ConstancyTest", "compare_pf",
           "PfComparison", "compare_forces", "theory_table", "TheoryTable",
           "theory_entropy", "TheoryEntropy", "h_difference", "HDifference",
           "wall_profile", "WallProfile", "layer_theory", "LayerTheory", "LayerSample",
           "pool_layers"]
