"""stats: force statistics, grain states and the per-layer H estimator (array level).

See docs/physics.md §6 and §8.  Everything here takes
plain arrays (one row per Z = 4 grain, or flat arrays of forces / angles); the contact-network
level selection of populations (Z = 4 grains, bulk, layers, hemispheres) builds on it in
:mod:`stats.network_stats` and :mod:`stats.layers`; the H estimator is the subpackage
:mod:`stats.h`, jamming criticality :mod:`stats.jamming` (drawing: :mod:`stats.plot`).

>>> import numpy as np, stats
>>> th = np.array([[0.0, np.pi / 2, np.pi, 3 * np.pi / 2]])
>>> g = stats.grain_states(np.ones((1, 4)), th)
>>> stats.forces_from_state(g.wx, g.wy, g.theta).forces
array([[1., 1., 1., 1.]])
"""

from packing.validation import InputError
from stats.correlation import (CorrelationAccumulator, ForceAngleCorrelation,
                               force_angle_correlation)
from stats.distribution import ForceDistribution, force_distribution
from stats.fabric import AngleHistogram, FabricTensor, angle_histogram, fabric_tensor
from stats.grains import (CONE_STATUS, INVERSE_STATUS, ConeBasis, ConeCoordinates,
                          ForcesFromState, GrainStates, LabelledGrains, cone_basis,
                          cone_coordinates, forces_from_state, grain_states,
                          labelled_first_contact, mixture_gap_range, psi, sorted_gaps,
                          stable_state, steric_min_gap)
from stats.h import (GrainCoordinates, GrainEntropy, HEstimate, KLEntropy, LayerEntropy,
                     LogDensity1D, SampleH, Upsilon, default_gap_min, grain_coordinates,
                     grain_entropy, kl_entropy, layer_entropy, layer_h, layer_h_jackknife,
                     log_density_1d, log_unit_ball_volume, mean_log_upsilon, sample_h,
                     state_entropy, z4_hemisphere_samples)
from stats.jamming import (GAMMA, THETA_E, THETA_L, Bucklers, Criticality, EnsembleState, Gaps,
                           PackingSample, PowerLawFit, PressureScaling, WindowFit, bucklers,
                           contact_gaps, criticality, ensemble_state, packing_sample,
                           power_law_fit, pressure_scaling, window_fit)
from stats.layers import Layers, cut_load, layer_loads
from stats.network_stats import (ContactEnds, ContactPopulation, NetworkGrains, P4Theta,
                                 ZDistribution, bulk_mask, contact_angles, contact_ends,
                                 contact_populations, grain_states_from_network, network_fabric,
                                 network_grains, p4theta, z_distribution)
from stats.resampling import Jackknife, jackknife

__all__ = [
    "AngleHistogram", "CONE_STATUS", "ConeBasis", "ConeCoordinates", "FabricTensor",
    "ForceDistribution",
    "ForcesFromState", "GrainCoordinates", "GrainEntropy", "GrainStates", "HEstimate",
    "INVERSE_STATUS", "InputError", "Jackknife", "KLEntropy", "LabelledGrains", "LogDensity1D",
    "Upsilon", "angle_histogram", "cone_basis", "cone_coordinates", "fabric_tensor",
    "force_distribution", "forces_from_state", "grain_coordinates", "grain_entropy",
    "grain_states", "jackknife", "kl_entropy", "labelled_first_contact", "layer_h",
    "layer_h_jackknife", "log_density_1d", "log_unit_ball_volume", "mean_log_upsilon",
    "mixture_gap_range", "psi", "sorted_gaps", "stable_state", "state_entropy",
    "steric_min_gap", "SampleH", "sample_h", "z4_hemisphere_samples",
    # network level (stats.network_stats, stats.layers)
    "ContactEnds", "ContactPopulation", "CorrelationAccumulator", "ForceAngleCorrelation",
    "LayerEntropy", "Layers",
    "NetworkGrains", "P4Theta", "ZDistribution", "bulk_mask", "contact_angles", "contact_ends",
    "contact_populations", "cut_load", "default_gap_min", "force_angle_correlation",
    "grain_states_from_network", "layer_entropy", "layer_loads", "network_fabric", "network_grains",
    "p4theta", "z_distribution",
    # jamming criticality (stats.jamming)
    "Bucklers", "Criticality", "EnsembleState", "GAMMA", "Gaps", "PackingSample",
    "PowerLawFit", "PressureScaling", "THETA_E", "THETA_L", "WindowFit", "bucklers",
    "contact_gaps", "criticality", "ensemble_state", "packing_sample", "power_law_fit",
    "pressure_scaling", "window_fit",
]
