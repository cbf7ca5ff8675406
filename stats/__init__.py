"""stats: the statistics of packings (docs/physics.md §6–§8, §11).

Four levels, each a few names here:

* arrays -- P(f) (:func:`force_distribution`), the fabric (:func:`angle_histogram`,
  :func:`fabric_tensor`), grain states g = (w_x, w_y, θ₁..θ₄) and the cone of stable forces of
  four contacts (:func:`grain_states`, :func:`cone_coordinates`, :func:`forces_from_state`);
* networks -- populations of contacts and grains of a solved network (Z = 4 grains, bulk,
  hemispheres: :func:`contact_populations`, :func:`network_grains`, :func:`p4theta`) and the
  layers with their conserved load (:func:`layer_loads`);
* H -- of one sample (:func:`sample_h`) and of the layers of an ensemble
  (:func:`layer_entropy`); the estimator's parts are the subpackage :mod:`stats.h`;
* jamming criticality -- :func:`criticality`, :func:`pressure_scaling`; the parts are
  :mod:`stats.jamming`.

Drawing is in :mod:`stats.plot`; error bars over packings are :func:`jackknife`.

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
from stats.h import LayerEntropy, SampleH, layer_entropy, sample_h
from stats.jamming import (Criticality, PackingSample, PressureScaling, criticality,
                           packing_sample, pressure_scaling)
from stats.layers import Layers, cut_load, layer_loads
from stats.network_stats import (ContactEnds, ContactPopulation, NetworkGrains, P4Theta,
                                 ZDistribution, bulk_mask, contact_angles, contact_ends,
                                 contact_populations, grain_states_from_network, network_fabric,
                                 network_grains, p4theta, z_distribution)
from stats.resampling import Jackknife, jackknife

__all__ = [
    # array level: P(f), fabric, grain states and the cone of stable forces
    "AngleHistogram", "CONE_STATUS", "ConeBasis", "ConeCoordinates", "FabricTensor",
    "ForceDistribution", "ForcesFromState", "GrainStates", "INVERSE_STATUS", "InputError",
    "LabelledGrains", "angle_histogram", "cone_basis", "cone_coordinates", "fabric_tensor",
    "force_distribution", "forces_from_state", "grain_states", "labelled_first_contact",
    "mixture_gap_range", "psi", "sorted_gaps", "stable_state", "steric_min_gap",
    # network level (stats.network_stats, stats.layers, stats.correlation)
    "ContactEnds", "ContactPopulation", "CorrelationAccumulator", "ForceAngleCorrelation",
    "Layers", "NetworkGrains", "P4Theta", "ZDistribution", "bulk_mask", "contact_angles",
    "contact_ends", "contact_populations", "cut_load", "force_angle_correlation",
    "grain_states_from_network", "layer_loads", "network_fabric", "network_grains", "p4theta",
    "z_distribution",
    # H of a sample and of the layers of an ensemble (the estimator's parts: stats.h)
    "LayerEntropy", "SampleH", "layer_entropy", "sample_h",
    # jamming criticality (its parts: stats.jamming)
    "Criticality", "PackingSample", "PressureScaling", "criticality", "packing_sample",
    "pressure_scaling",
    # error bars over packings
    "Jackknife", "jackknife",
]
