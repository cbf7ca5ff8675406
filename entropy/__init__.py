"""entropy: the recursion solution of rho(g) and P(f), and the H-theorem checks.

The recursion solver (the subpackage :mod:`entropy.recursion`):

* :func:`solve_recursion` -- iterate Eqs. (conneqn) and (colleq) of the paper to a fixed point;
* :func:`recursion_step` -- one Monte Carlo step from a given P(f);
* :class:`RecursionResult`, :class:`RecursionStep` -- their frozen results;
  :class:`RecursionStatus` -- how the iteration ended (``RecursionResult.status``).

The H tests (the subpackage :mod:`entropy.htests`), H of the theory (:mod:`entropy.theory_h`)
and the theory against packings (:mod:`entropy.compare`):

* :func:`check_htheorem` -- H_j across bulk layers of an ensemble, slope and chi^2 tests, the
  wall profile (walled ensembles) and the layer-by-layer theory comparison;
* :func:`wall_profile` -- H_j against the distance from a wall, folded, with its near-wall test
  (:mod:`entropy.htests.walls`);
* :func:`layer_theory` -- H_j - H_theory,j with the recursion solved for each layer's own fabric
  (:mod:`entropy.htests.layers`);
* :func:`compare_pf` -- the recursion's P(f) against the packings' Z = 4 grains, with the
  data's noise floor and the tail mass (:func:`compare_forces` for plain force groups);
* :func:`paired_difference` -- whether one curve is closer to the same forces than another,
  tested unit by unit (:mod:`entropy.compare`);
* :func:`gamma_comparison`, :func:`fne_comparison`, :func:`tail_fit` -- the baselines a theory
  must beat: the moment-matched Gamma law, the force network ensemble on the packings' own
  networks, and the tail shape exp(-c f^a) (:mod:`entropy.baselines`);
* :func:`theory_table` -- the 2 x 2 of fabric {isotropic, the packings' own} x weighting
  {sampled, matched} against the packings and the baseline (:mod:`entropy.table`);
* :func:`closure_test` -- the closure's first-order test: the PIT of each Z = 4 grain's loads
  given its angles under the theory's rho(w | theta), with the fixed-point P or the packings'
  own P in Upsilon, and its uniformity over the packings (:mod:`entropy.closure`;
  :func:`closure_test_groups` for grains already grouped, :func:`closure_test_layers` layer
  by layer, :func:`load_pit` per grain).

The theory under a stress (:mod:`entropy.stress`):

* :func:`mean_loads` -- the packings' mean Cartesian loads (⟨w_x⟩, ⟨w_y⟩)/⟨f⟩ with their
  jackknife covariance (:class:`MeanLoads`, with halves to fit on one and test on the other);
* :func:`load_test` -- a recursion's mean loads against the packings' (:class:`LoadTest`);
* :func:`fit_beta` -- the deviatoric β whose fixed point carries a given load ratio
  (:class:`BetaFit`, :class:`BetaFitStatus`);
* :func:`beta_comparison` -- β fitted on half of the packings against β = 0, both tested on the
  other half's loads (:class:`BetaComparison`);
* :func:`compare_loads` -- the theory's P(w_x) or P(w_y), in units of its mean, against the
  packings'.
"""

from entropy.baselines import (FneBaseline, TailFit, fne_comparison, gamma_comparison,
                               gamma_density, gamma_shape, tail_fit, tail_fit_density)
from entropy.closure import (ClosureTest, ClosureVerdict, LayerClosure, LoadPit, PitUniformity,
                              closure_test, closure_test_groups, closure_test_layers, load_pit,
                              packings_p, pit_uniformity)
from entropy.compare import (PairedDifference, PfComparison, compare_forces, compare_pf,
                             paired_difference)
from entropy.htests import (ConstancyTest, HCheck, LayerSample, LayerTheory, WallProfile,
                            check_htheorem, constancy_test, layer_theory, pool_layers,
                            wall_profile)
from entropy.recursion import (RecursionResult, RecursionStatus, RecursionStep, recursion_step,
                               solve_recursion)
from entropy.stress import (BetaComparison, BetaFit, BetaFitStatus, LoadTest, MeanLoads,
                            beta_comparison, compare_loads, fit_beta, load_test, mean_loads)
from entropy.table import TheoryTable, theory_table
from entropy.theory_h import HDifference, TheoryEntropy, h_difference, theory_entropy

__all__ = ["solve_recursion", "recursion_step", "RecursionResult", "RecursionStep",
           "RecursionStatus",
           "check_htheorem", "HCheck", "constancy_test", "ConstancyTest", "compare_pf",
           "PfComparison", "compare_forces", "theory_table", "TheoryTable",
           "theory_entropy", "TheoryEntropy", "h_difference", "HDifference",
           "wall_profile", "WallProfile", "layer_theory", "LayerTheory", "LayerSample",
           "pool_layers", "paired_difference", "PairedDifference", "gamma_comparison",
           "gamma_density", "gamma_shape", "tail_fit", "tail_fit_density", "TailFit",
           "fne_comparison", "FneBaseline", "closure_test", "closure_test_groups",
           "closure_test_layers", "LayerClosure",
           "ClosureTest", "ClosureVerdict", "PitUniformity", "pit_uniformity", "LoadPit",
           "load_pit", "packings_p", "mean_loads", "MeanLoads", "load_test", "LoadTest",
           "fit_beta", "BetaFit", "BetaFitStatus", "beta_comparison", "BetaComparison",
           "compare_loads"]
