"""stats.h: the per-layer H estimator (docs/physics.md §8), one concept in one place.

H = E[log ρ] − E[log Υ±] of a sample of Z = 4 grains, estimated by nearest neighbours:

* :mod:`stats.h.kl` -- :func:`kl_entropy`, the Kozachenko–Leonenko k-NN differential entropy in
  d dimensions, h ≈ ψ(n) − ψ(k) + log V_d + (d/n) Σ log ε_i, with periodic coordinates;
* :mod:`stats.h.grainspace` -- :func:`grain_coordinates`, :func:`grain_entropy`,
  :func:`state_entropy`: h of the density ρ(g) of Z = 4 grains in the flat measure
  dw_x dw_y dθ₁..dθ₄ (docs/physics.md §6), estimated in better-conditioned coordinates and mapped
  back with the exact Jacobian;
* :mod:`stats.h.upsilon` -- :func:`log_density_1d` (log P(f), 1-D k-NN on log f) and
  :func:`mean_log_upsilon` (E[log Υ±]) with the Z = 4 hemisphere samples;
* :mod:`stats.h.replicates` -- every delete-one-group replicate of the two terms from one shared
  neighbour search (never a bootstrap with replacement: duplicated points give zero neighbour
  distances, rejected with an InputError);
* :mod:`stats.h.sample` -- :func:`sample_h`, the one estimator of H of a sample, with the Υ
  population chosen (the grains' own hemispheres or given samples) and its delete-one-packing
  replicates; :func:`split_h`, the same estimator on both halves of splits of the packings;
* :mod:`stats.h.pooled` -- :func:`layer_entropy`, H_j of the layers of an ensemble of packings.

The jackknife itself is :mod:`stats.resampling`.  All entropies are in nats.
"""

from stats.h.grainspace import (GrainCoordinates, GrainEntropy, grain_coordinates,
                                grain_entropy, state_entropy)
from stats.h.kl import KLEntropy, kl_entropy, log_unit_ball_volume
from stats.h.pooled import LayerEntropy, default_gap_min, layer_entropy
from stats.h.replicates import (KLReplicates, UpsilonReplicates, kl_entropy_replicates,
                                mean_log_upsilon_replicates)
from stats.h.sample import SampleH, sample_h, split_h
from stats.h.upsilon import (LogDensity1D, Upsilon, log_density_1d, mean_log_upsilon,
                             z4_hemisphere_samples)

__all__ = ["GrainCoordinates", "GrainEntropy", "KLEntropy", "KLReplicates",
           "LayerEntropy", "LogDensity1D", "SampleH", "Upsilon", "UpsilonReplicates",
           "default_gap_min", "grain_coordinates", "grain_entropy", "kl_entropy",
           "kl_entropy_replicates", "layer_entropy", "log_density_1d", "log_unit_ball_volume",
           "mean_log_upsilon", "mean_log_upsilon_replicates", "sample_h", "split_h",
           "state_entropy", "z4_hemisphere_samples"]
