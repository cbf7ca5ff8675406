"""packing: jammed 2D frictionless disk packings (docs/physics.md §3).

>>> import packing
>>> p = packing.jam(packing.Scene(n=256, pressure=1e-4, seed=1))
>>> p.converged, p.excess
"""

from packing.validation import InputError
from packing.contacts import Contacts, Psi6, find_contacts, isostatic_count, psi6
from packing.convergence import FloorWarning, JamStatus
from packing.ensembles import EnsembleResult, ensemble
from packing.io import iter_items, iter_packings
from packing.law import CONTACT_LAWS, BalanceStatus, LawBalance, LawWarning
from packing.fire import INTEGRATORS
from packing.protocols import jam
from packing.packing import Box, JamStage, Packing
from packing.scene import Scene
from packing.hessian import Stability, StabilityStatus, stability, unstable_direction
from packing.refinement import Refinement, RefineStatus, refine
from packing.decompression import Decompression, DecompressStatus, decompress

__all__ = ["CONTACT_LAWS", "INTEGRATORS", "BalanceStatus", "Box", "Contacts", "Decompression",
           "DecompressStatus", "EnsembleResult",
           "FloorWarning", "InputError", "JamStage", "JamStatus", "LawBalance", "LawWarning",
           "Packing", "Psi6", "RefineStatus", "Refinement", "Scene", "Stability",
           "StabilityStatus", "decompress", "ensemble", "find_contacts", "isostatic_count",
           "iter_items", "iter_packings", "jam", "psi6", "refine", "stability",
           "unstable_direction"]
