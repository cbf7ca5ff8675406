"""forces: contact networks, contact forces solved from geometry and their force network ensemble
(docs/physics.md §4, §5, §6).

>>> import packing, forces
>>> p = packing.jam(packing.Scene(n=256, pressure=1e-6, seed=1))
>>> net = forces.contact_network(p)
>>> sol = forces.solve_forces(net)
>>> sol.status, sol.residual, sol.condition
"""

from forces._validate import InputError, NotRigidError
from forces.fne import EnsembleStatus, ForceNetworkEnsemble, force_network_ensemble
from forces.network import ContactNetwork, contact_law_force, contact_network
from forces.refined import RefinedForces, RefinedStatus, refine_forces
from forces.solution import ForceSolution, ForceStatus
from forces.solve import (CartesianLoads, body_load, cartesian_loads, equilibrium_matrix,
                          network_and_forces, solve_forces)

__all__ = ["CartesianLoads", "ContactNetwork", "EnsembleStatus", "ForceNetworkEnsemble",
           "ForceSolution", "ForceStatus", "InputError", "NotRigidError", "RefinedForces",
           "RefinedStatus", "body_load", "cartesian_loads", "contact_law_force",
           "contact_network", "equilibrium_matrix", "force_network_ensemble",
           "network_and_forces", "refine_forces", "solve_forces"]
