"""Nearest-neighbour entropy and density estimates, and the per-layer H (docs/physics.md §8):
one place to import them from; each lives in its own module.

* :mod:`stats.kl` -- :func:`kl_entropy`, the Kozachenko–Leonenko k-NN differential entropy in d
  dimensions (docs/literature.md, "Entropy estimation"),
  h ≈ ψ(n) − ψ(k) + log V_d + (d/n) Σ log ε_i, on :class:`scipy.spatial.cKDTree` with periodic
  coordinates through ``boxsize``;
* :mod:`stats.grainspace` -- :func:`grain_coordinates`, :func:`grain_entropy` /
  :func:`state_entropy`: h of the density ρ(g) of Z = 4 grains in the flat measure
  dw_x dw_y dθ₁..dθ₄ (docs/physics.md §6), estimated in better-conditioned coordinates and mapped
  back with the exact Jacobian;
* :mod:`stats.upsilon` -- :func:`log_density_1d` (log P(f) from a sample of forces, 1-D k-NN on
  log f), :func:`mean_log_upsilon` (E[log Υ±], paper Eq. pmAMC) and the Z = 4 hemisphere samples;
* :mod:`stats.hlayer` -- :func:`layer_h`, H = E[log ρ] − E[log Υ±] of one sample (paper Eq. Hdef),
  and :func:`layer_h_jackknife`;
* :mod:`stats.resampling` -- :func:`jackknife` (error bars from replicate groups, i.e. packings);
* :mod:`stats.replicates` -- :func:`kl_entropy_replicates`, :func:`mean_log_upsilon_replicates`
  (every delete-one-group replicate from one shared neighbour search).  Never bootstrap with
  replacement: duplicated points give zero neighbour distances and break every nearest-neighbour
  estimator here (they are rejected with an InputError).

All entropies are in nats.
"""

# re-exports only: nothing in the library imports this module
from stats.resampling import Jackknife, jackknife  # noqa: F401
from stats.grainspace import (THETA_PERIOD, GrainCoordinates, GrainEntropy,  # noqa: F401
                              _check_gap_min, _whitened_entropy, _whitened_points,
                              grain_coordinates, grain_entropy, state_entropy)
from stats.hlayer import HEstimate, layer_h, layer_h_jackknife  # noqa: F401
from stats.kl import (DEFAULT_K, DEFAULT_NORM, KLEntropy, _kl_formula,  # noqa: F401
                      kl_entropy, log_unit_ball_volume)
from stats.replicates import (DEFAULT_EXTRA, KLReplicates, UpsilonReplicates,  # noqa: F401
                              kl_entropy_replicates, mean_log_upsilon_replicates)
from stats.upsilon import (DEFAULT_K1D, LogDensity1D, Upsilon, log_density_1d,  # noqa: F401
                           mean_log_upsilon)
