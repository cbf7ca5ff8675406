"""entropy.htests: the tests of the H theorem on packings (docs/physics.md §10).

* :mod:`entropy.htests.check` -- :func:`check_htheorem`, the whole check of an ensemble: H_j
  across bulk layers, the dH/dx = 0 tests, the wall profile and the layer-by-layer theory;
* :mod:`entropy.htests.constancy` -- :func:`constancy_test`, the slope and χ² tests of
  dH/dx = 0 with errors from the jackknife replicates;
* :mod:`entropy.htests.walls` -- :func:`wall_profile`, H_j against the distance from a wall;
* :mod:`entropy.htests.layers` -- :func:`layer_theory`, H_j − H_theory,j with the recursion
  solved for each layer's own fabric (:func:`pool_layers` pools the layers of an ensemble);
* :mod:`entropy.htests.familywise` -- the family-wise rules (χ² of normal scores, the largest
  |z|) for many z-scores whose errors were estimated (Eq. 10.4).
"""

from entropy.htests.check import HCheck, check_htheorem
from entropy.htests.constancy import ConstancyTest, constancy_test
from entropy.htests.layers import LayerSample, LayerTheory, layer_theory, pool_layers
from entropy.htests.walls import WallProfile, wall_profile

__all__ = ["ConstancyTest", "HCheck", "LayerSample", "LayerTheory", "WallProfile",
           "check_htheorem", "constancy_test", "layer_theory", "pool_layers", "wall_profile"]
