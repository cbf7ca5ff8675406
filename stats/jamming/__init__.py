"""stats.jamming: jamming criticality measured on packings (docs/physics.md §4, §11).

* :mod:`stats.jamming.sample` -- the measurements of one packing: bucklers, the small forces of
  the extended and the localized populations, the gaps of nearly touching pairs
  (:func:`packing_sample`, :func:`bucklers`, :func:`contact_gaps`), and the floors below which
  an ensemble's values are not resolved (:func:`precision_floors`);
* :mod:`stats.jamming.powerlaw` -- maximum-likelihood power-law fits in a window chosen by a
  fixed rule (:func:`power_law_fit`, :func:`window_fit`);
* :mod:`stats.jamming.exponents` -- θ_e, θ_ℓ and γ of an ensemble with bootstrap intervals
  over packings, against their mean-field values (:func:`criticality`);
* :mod:`stats.jamming.scaling` -- Δz and φ against pressure and size
  (:func:`ensemble_state`, :func:`pressure_scaling`);
* :mod:`stats.jamming.collapse` -- the exponents of small forces and gaps from the finite-size
  collapse across N (:func:`size_collapse`), and the mean-field relations between them
  (:func:`relations`).
"""

from stats.jamming.collapse import Relations, SizeCollapse, relations, size_collapse
from stats.jamming.exponents import GAMMA, THETA_E, THETA_L, Criticality, criticality
from stats.jamming.powerlaw import PowerLawFit, WindowFit, power_law_fit, window_fit
from stats.jamming.sample import (Bucklers, Gaps, PackingSample, bucklers, contact_gaps,
                                  packing_sample, precision_floors)
from stats.jamming.scaling import EnsembleState, PressureScaling, ensemble_state, pressure_scaling

__all__ = ["GAMMA", "THETA_E", "THETA_L", "Bucklers", "Criticality", "EnsembleState", "Gaps",
           "PackingSample", "PowerLawFit", "PressureScaling", "Relations", "SizeCollapse",
           "WindowFit",
           "bucklers", "contact_gaps", "criticality", "ensemble_state", "packing_sample",
           "power_law_fit", "precision_floors", "pressure_scaling", "relations", "size_collapse",
           "window_fit"]
