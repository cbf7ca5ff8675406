"""Session fixtures: small packings built once and shared by every test module."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

import forces
import packing

# The default run is deterministic: hypothesis draws the same examples every time (a test fails on
# every machine or on none).  HYPOTHESIS_PROFILE=explore draws new ones each run, to look for
# cases nobody has tried (it found the collapsing log bins of stats.force_distribution).
settings.register_profile("default", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture(scope="session")
def periodic_256():
    """256 bidisperse disks, periodic, p = 1e-4 (converged, ftol 1e-9)."""
    return packing.jam(packing.Scene(n=256, pressure=1e-4, seed=11))


@pytest.fixture(scope="session")
def periodic_256_low():
    """256 bidisperse disks, periodic, p = 1e-6 (near isostatic)."""
    return packing.jam(packing.Scene(n=256, pressure=1e-6, seed=12), ftol=1e-8)


@pytest.fixture(scope="session")
def walls_128():
    """128 bidisperse disks in a walled box, each piston at p = 1e-4."""
    return packing.jam(packing.Scene(n=128, pressure=1e-4, seed=13, boundary="walls"))


@pytest.fixture(scope="session")
def solved_256(periodic_256):
    """(network, forces.solve_forces) of ``periodic_256``."""
    net = forces.contact_network(periodic_256)
    return net, forces.solve_forces(net)


@pytest.fixture(scope="session")
def solved_256_low(periodic_256_low):
    """(network, forces.solve_forces) of ``periodic_256_low``."""
    net = forces.contact_network(periodic_256_low)
    return net, forces.solve_forces(net)
