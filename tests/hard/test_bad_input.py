"""Bad input everywhere: every public function of packing / forces / stats / entropy and every
``hgrain`` subcommand answers a wrong argument with one clear error, never a traceback, a NaN
or a partial file (docs/README.md, "Interfaces").

Library: each case must raise :class:`packing.InputError` (a ``ValueError``) whose message names
the offending argument (``match``).  Command line: each case runs ``python -m hgrain ...`` in a
subprocess and must exit with status 2, write exactly one line to stderr, print no traceback,
and leave no output file (``--out`` / ``--plot`` targets, ``.tmp-*`` temporaries) behind.

Cases marked ``xfail(strict=True)`` are real bugs found by these tests (see the reason); they
turn into failures as soon as the bug is fixed, so the marker must then be removed.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import entropy
import forces
import packing
import stats
from packing import InputError

NAN, INF = math.nan, math.inf
ROOT = Path(__file__).resolve().parents[2]
BUG = "xfail(strict): bug found by the tests/hard robustness tests -- "


def bug(reason):
    return pytest.mark.xfail(strict=True, reason=BUG + reason)


# ------------------------------------------------------------------------------------------------
# library
# ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ctx(periodic_256, walls_128):
    net = forces.contact_network(periodic_256)
    sol = forces.solve_forces(net)
    wnet = forces.contact_network(walls_128)
    rng = np.random.default_rng(5)
    th = np.array([[0.0, 0.5, 1.0, 1.5]]) * np.pi + rng.uniform(0, 0.3, (50, 4))
    f4 = rng.exponential(size=(50, 4))
    # a valid recursion result and theory entropy, so the cases below can get past their first
    # argument (one iteration of 20000 samples and two draws of 30: ~0.2 s)
    rec = entropy.solve_recursion(samples=20_000, max_iter=1, bins=20, seed=0)
    return dict(p=periodic_256, net=net, sol=sol, wnet=wnet, walls=walls_128, th=th, f4=f4, m=net.i.size,
                gs=stats.grain_states(f4, th, allow_tensile=True), pts=rng.normal(size=(100, 3)),
                rec=rec, te=entropy.theory_entropy(rec, 30, replicates=2),
                ls=entropy.LayerSample(0.0, f4, th, np.arange(50) % 2))


S8 = packing.Scene(n=8, pressure=1e-3, seed=1)
REC = dict(samples=1000, max_iter=1, bins=20)   # a recursion that would run in milliseconds

# (id, call(ctx), regex the message must contain, xfail reason or None)
LIB_CASES = [
    # -- packing.Scene / jam ------------------------------------------------------------------
    ("Scene n=0", lambda c: packing.Scene(n=0), r"n must be >= 2, got 0", None),
    ("Scene n=2.5", lambda c: packing.Scene(n=2.5), r"n must be an integer, got 2\.5", None),
    ("Scene pressure nan", lambda c: packing.Scene(pressure=NAN), r"pressure must be finite", None),
    ("Scene pressure -1", lambda c: packing.Scene(pressure=-1.0), r"pressure must be > 0", None),
    ("Scene pressure 5", lambda c: packing.Scene(pressure=5.0), r"pressure must be <= 1", None),
    ("Scene boundary", lambda c: packing.Scene(boundary="torus"), r"boundary .*'torus'", None),
    ("Scene dispersity", lambda c: packing.Scene(dispersity="x"), r"dispersity .*'x'", None),
    ("Scene protocol", lambda c: packing.Scene(protocol="x"), r"protocol .*'x'", None),
    ("Scene law", lambda c: packing.Scene(contact_law="x"), r"contact_law .*'x'", None),
    ("Scene aspect 0", lambda c: packing.Scene(aspect=0.0), r"aspect must be > 0", None),
    ("Scene ratio inf", lambda c: packing.Scene(ratio=INF), r"ratio must be finite", None),
    ("Scene gravity periodic", lambda c: packing.Scene(gravity=1.0), r"gravity", None),
    ("Scene seed -1", lambda c: packing.Scene(seed=-1), r"seed must be >= 0, got -1", None),
    ("Scene phi_init 0", lambda c: packing.Scene(phi_init=0.0), r"phi_init must be > 0", None),
    ("Scene.from_json", lambda c: packing.Scene.from_json("{bad"), r"scene record", None),
    ("Scene.from_json field", lambda c: packing.Scene.from_json('{"m": 1}'), r"unknown fields", None),
    ("jam scene str", lambda c: packing.jam("abc"), r"scene must be a packing\.Scene", None),
    ("jam ftol nan", lambda c: packing.jam(S8, ftol=NAN), r"ftol must be finite", None),
    ("jam ftol -1", lambda c: packing.jam(S8, ftol=-1.0), r"ftol must be > 0", None),
    ("jam ftol 2", lambda c: packing.jam(S8, ftol=2.0), r"ftol must be < 1", None),
    ("jam ptol 0", lambda c: packing.jam(S8, ptol=0.0), r"ptol", None),
    ("jam threads 0", lambda c: packing.jam(S8, threads=0), r"threads must be >= 1, got 0", None),
    ("jam threads 1.5", lambda c: packing.jam(S8, threads=1.5), r"threads must be an integer", None),
    ("jam threads huge", lambda c: packing.jam(S8, threads=10 ** 6), r"threads must be <= \d+ \(numba's thread pool", None),
    ("jam max_steps 0", lambda c: packing.jam(S8, max_steps=0), r"max_steps must be >= 1", None),
    ("jam max_steps 1.5", lambda c: packing.jam(S8, max_steps=1.5), r"max_steps must be an integer", None),
    ("jam positions shape", lambda c: packing.jam(S8, positions=np.zeros((7, 2)), box=(3, 3)),
     r"positions must have shape \(8, 2\)", None),
    ("jam positions nan", lambda c: packing.jam(S8, positions=np.full((8, 2), NAN), box=(3, 3)),
     r"positions must be finite, got nan at index \(0, 0\)", None),
    ("jam box -3", lambda c: packing.jam(S8, positions=np.zeros((8, 2)), box=(-3, 3)),
     r"box must be > 0, got -3\.0", None),
    ("jam diameters -1", lambda c: packing.jam(S8, diameters=-np.ones(8)), r"diameters must be > 0", None),
    ("jam diameters shape", lambda c: packing.jam(S8, diameters=np.ones(7)), r"diameters must have shape", None),
    ("jam diameters too large for p", lambda c: packing.jam(packing.Scene(n=8, pressure=1e-2), diameters=np.full(8, 1000.0)), r"pressure 0.01 with a smallest diameter of 1000 is 1e\+04 in units", None),
    # -- Packing / contacts -------------------------------------------------------------------
    ("from_arrays nan", lambda c: packing.Packing.from_arrays([[NAN, 0], [1, 1]], [0.5, 0.5], (3, 3)),
     r"positions must be finite, got nan", None),
    ("from_arrays shape", lambda c: packing.Packing.from_arrays(np.zeros((3, 3)), [0.5] * 3, (3, 3)),
     r"positions must have shape \(n, 2\), got \(3, 3\)", None),
    ("from_arrays one disk", lambda c: packing.Packing.from_arrays([[0, 0]], [0.5], (3, 3)),
     r"at least 2 disks, got 1", None),
    ("from_arrays radius 0", lambda c: packing.Packing.from_arrays(np.zeros((2, 2)), [0.5, 0], (3, 3)),
     r"radii must be > 0, got 0\.0 at index 1", None),
    ("from_arrays box inf", lambda c: packing.Packing.from_arrays(np.zeros((2, 2)), [.5, .5], (INF, 3)),
     r"box must be finite", None),
    ("from_arrays box 3", lambda c: packing.Packing.from_arrays(np.zeros((2, 2)), [.5, .5], (3, 3, 3)),
     r"box must have shape", None),
    ("from_arrays box scalar", lambda c: packing.Packing.from_arrays(np.zeros((2, 2)), [.5, .5], 3),
     r"box must be \(Lx, Ly\), got 3", None),
    ("from_arrays boundary", lambda c: packing.Packing.from_arrays(np.zeros((2, 2)), [.5, .5], (3, 3), "x"),
     r"boundary .*'x'", None),
    ("from_arrays law", lambda c: packing.Packing.from_arrays(np.zeros((2, 2)), [.5, .5], (3, 3),
                                                              contact_law="x"), r"contact_law", None),
    ("from_arrays warn", lambda c: packing.Packing.from_arrays(np.zeros((2, 2)), [.5, .5], (3, 3),
                                                               warn="yes"), r"warn must be True or False", None),
    ("from_arrays old law name", lambda c: packing.Packing.from_arrays(np.zeros((2, 2)), [.5, .5], (3, 3),
                                                                       contact_law="hooke"),
     r"contact_law must be one of 'harmonic', 'hertz', 'harmonic_scaled', 'hertz_scaled'", None),
    ("law_force law", lambda c: packing.law.law_force(np.ones(2), np.ones(2), "linear"),
     r"contact_law .*'linear'", None),
    ("law_energy law", lambda c: packing.law.law_energy(np.ones(2), np.ones(2), 2.0), r"contact_law", None),
    ("other_convention law", lambda c: packing.law.other_convention("Harmonic"), r"contact_law .*'Harmonic'", None),
    ("kernel_parameters law", lambda c: packing.law.kernel_parameters(None), r"contact_law", None),
    ("force_balance law", lambda c: packing.law.force_balance(
        np.zeros(1, np.int64), np.ones(1, np.int64), np.ones((1, 2)), np.ones(1), np.ones(2), (3, 3), "x"),
     r"contact_law .*'x'", None),
    ("from_arrays outside walls", lambda c: packing.Packing.from_arrays([[5, 1], [1, 1]], [.5, .5], (3, 3),
                                                                        "walls"), r"inside the walls", None),
    ("find_contacts nan", lambda c: packing.find_contacts([[NAN, 0], [1, 1]], [.5, .5], (3, 3)),
     r"positions must be finite", None),
    ("find_contacts gap_tol -1", lambda c: packing.find_contacts([[0, 0], [1, 1]], [.5, .5], (3, 3), gap_tol=-1),
     r"gap_tol must be >= 0", None),
    ("find_contacts box 0", lambda c: packing.find_contacts([[0, 0], [1, 1]], [.5, .5], (0, 3)),
     r"box must be > 0, got 0\.0", None),
    ("find_contacts no disks", lambda c: packing.find_contacts(np.zeros((0, 2)), np.zeros(0), (3, 3)),
     r"positions", None),
    ("psi6 boundary", lambda c: packing.psi6([[0, 0], [1, 1]], [.5, .5], (3, 3), "x"), r"boundary", None),
    ("iter_packings missing", lambda c: list(packing.iter_packings("no-such-file.npz")),
     r"no-such-file\.npz", None),
    ("iter_packings int", lambda c: list(packing.iter_packings(5)), r"paths must be", None),
    ("iter_items int", lambda c: list(packing.iter_items(5)), r"packings must be files, folders or an iterable of packings, got int", None),
    ("iter_items empty", lambda c: list(packing.iter_items([])), r"packings must hold at least one packing, got none", None),
    ("iter_items empty generator", lambda c: list(packing.iter_items(x for x in ())), r"packings must hold at least one packing, got none", None),
    ("iter_items missing", lambda c: packing.iter_items([c["p"], "no-such-file.npz"]), r"packing file or folder 'no-such-file\.npz' does not exist", None),
    ("check_format tag", lambda c: packing.io.check_format({"format": np.array("other")}, "f.npz", "hgrain-packing", 2, "packing file"), r"'f\.npz' is not an hgrain packing file \(no 'hgrain-packing' format tag\)", None),
    ("check_format version", lambda c: packing.io.check_format({"format": np.array("hgrain-packing"), "version": np.array(1.5)}, "f.npz", "hgrain-packing", 2, "packing file"), r"no valid format version \(an integer >= 1\)", None),
    ("check_format newer", lambda c: packing.io.check_format({"format": np.array("hgrain-packing"), "version": np.array(3)}, "f.npz", "hgrain-packing", 2, "packing file"), r"newer hgrain \(format version 3; this one reads <= 2\)", None),
    ("iter_packings converged_only", lambda c: list(packing.iter_packings([], converged_only="y")),
     r"converged_only", None),
    ("ensemble seeds -1", lambda c: packing.ensemble(S8, [-1], "unused-dir"), r"seeds\[0\] must be >= 0", None),
    ("ensemble seeds empty", lambda c: packing.ensemble(S8, [], "unused-dir"), r"at least one seed", None),
    ("ensemble seeds twice", lambda c: packing.ensemble(S8, [1, 1], "unused-dir"), r"distinct", None),
    ("ensemble integrator", lambda c: packing.ensemble(S8, [1], "unused-dir", integrator="leapfrog"), r"integrator must be one of", None),
    ("ensemble verlet bisection", lambda c: packing.ensemble(S8.replace(protocol="bisection"), [1], "unused-dir", integrator="verlet"), r"needs the enthalpy or grow protocol", None),
    ("ensemble seeds str", lambda c: packing.ensemble(S8, "ab", "unused-dir"), r"seeds must be", None),
    ("ensemble workers 0", lambda c: packing.ensemble(S8, [1], "unused-dir", workers=0), r"workers must be >= 1", None),
    ("ensemble executor", lambda c: packing.ensemble(S8, [1], "unused-dir", executor=5), r"executor", None),
    ("ensemble parent", lambda c: packing.ensemble(S8, [1], os.path.join("no-such-dir", "x")),
     r"no-such-dir", None),
    ("ensemble ftol nan", lambda c: packing.ensemble(S8, [1], "unused-dir", ftol=NAN), r"ftol must be finite", None),
    ("ensemble scene", lambda c: packing.ensemble("x", [1], "unused-dir"), r"scene must be", None),
    ("load missing", lambda c: packing.Packing.load("no-such-file.npz"), r"no-such-file\.npz", None),
    # -- forces -------------------------------------------------------------------------------
    ("contact_network str", lambda c: forces.contact_network("x"), r"packing must be a packing\.Packing", None),
    ("contact_network gap nan", lambda c: forces.contact_network(c["p"], gap_tol=NAN), r"gap_tol must be finite", None),
    ("contact_network gap -1", lambda c: forces.contact_network(c["p"], gap_tol=-1), r"gap_tol must be >= 0", None),
    ("contact_network gap 1", lambda c: forces.contact_network(c["p"], gap_tol=1.0), r"gap_tol must be <= 0\.5", None),
    ("solve network str", lambda c: forces.solve_forces("x"), r"network must be", None),
    ("solve method", lambda c: forces.solve_forces(c["net"], method="qr"), r"method .*'qr'", None),
    ("solve pressure nan", lambda c: forces.solve_forces(c["net"], pressure=NAN), r"pressure must be finite", None),
    ("solve pressure 0", lambda c: forces.solve_forces(c["net"], pressure=0), r"pressure must be > 0", None),
    ("solve stress shape", lambda c: forces.solve_forces(c["net"], stress=np.eye(3)), r"stress must have shape", None),
    ("solve stress nan", lambda c: forces.solve_forces(c["net"], stress=[[NAN, 0], [0, 1]]), r"stress must be finite", None),
    ("solve stress asym", lambda c: forces.solve_forces(c["net"], stress=[[1, 1], [0, 1]]), r"symmetric", None),
    ("solve stress tensile", lambda c: forces.solve_forces(c["net"], stress=-np.eye(2)), r"positive trace", None),
    ("solve both", lambda c: forces.solve_forces(c["net"], stress=np.eye(2), pressure=1.0), r"not both", None),
    ("refine network str", lambda c: forces.refine_forces("x"), r"network must be", None),
    ("refine method lsmr", lambda c: forces.refine_forces(c["net"], method="lsmr"), r"method .*'lsmr'", None),
    ("refine max_steps 0", lambda c: forces.refine_forces(c["net"], max_steps=0), r"max_steps must be > 0, got 0", None),
    ("refine pressure -1", lambda c: forces.refine_forces(c["net"], pressure=-1.0), r"pressure must be > 0", None),
    ("solve tol 0", lambda c: forces.solve_forces(c["net"], tol=0), r"tol must be > 0", None),
    ("solve maxiter 0", lambda c: forces.solve_forces(c["net"], method="lsmr", maxiter=0), r"maxiter must be >= 1", None),
    ("equilibrium_matrix str", lambda c: forces.equilibrium_matrix("x"), r"network must be", None),
    ("cartesian_loads length", lambda c: forces.cartesian_loads(c["net"], np.ones(3)), r"forces must have length", None),
    ("cartesian_loads nan", lambda c: forces.cartesian_loads(c["net"], np.full(c["m"], NAN)), r"forces must be finite", None),
    ("force_network_ensemble str", lambda c: forces.force_network_ensemble("x"), r"network must be a forces\.ContactNetwork", None),
    ("force_network_ensemble samples -3", lambda c: forces.force_network_ensemble(c["net"], samples=-3), r"samples must be > 0, got -3", None),
    ("force_network_ensemble thin 0", lambda c: forces.force_network_ensemble(c["net"], thin=0), r"thin must be > 0, got 0", None),
    ("force_network_ensemble burn_in -1", lambda c: forces.force_network_ensemble(c["net"], burn_in=-1), r"burn_in must be >= 0, got -1", None),
    ("force_network_ensemble directions", lambda c: forces.force_network_ensemble(c["net"], directions="x"), r"directions must be one of 'basis', 'sphere', got 'x'", None),
    ("force_network_ensemble seed", lambda c: forces.force_network_ensemble(c["net"], seed=1.5), r"seed must be an integer", None),
    ("force_network_ensemble pressure", lambda c: forces.force_network_ensemble(c["net"], pressure=-1.0), r"pressure must be > 0", None),
    ("virial_stress nan", lambda c: c["net"].virial_stress(np.full(c["m"], NAN)), r"forces must be finite", None),
    ("contact_law_force law", lambda c: forces.contact_law_force(np.ones(3), np.ones(3), "linear"),
     r"contact_law .*'linear'", None),
    ("contact_law_force nan", lambda c: forces.contact_law_force([NAN], [1.0]), r"overlap", None),
    ("contact_law_force shapes", lambda c: forces.contact_law_force(np.ones(3), np.ones(2)), r"sigma", None),
    ("contact_law_force sigma 0", lambda c: forces.contact_law_force(np.ones(3), np.zeros(3)), r"sigma", None),
    ("contact_law_force str", lambda c: forces.contact_law_force("a", np.ones(3)), r"overlap", None),
    # -- stats: arrays --------------------------------------------------------------------------
    ("force_distribution nan", lambda c: stats.force_distribution([1.0, NAN]), r"forces must be finite, got nan at index 1", None),
    ("force_distribution -1", lambda c: stats.force_distribution([1.0, -1.0]), r"forces must be >= 0, got -1\.0", None),
    ("force_distribution bins 0", lambda c: stats.force_distribution([1.0, 2.0], bins=0), r"bins must be >= 1", None),
    ("force_distribution normalize", lambda c: stats.force_distribution([1.0], normalize="max"), r"normalize .*'max'", None),
    ("force_distribution range", lambda c: stats.force_distribution([1.0], range=(3, 1)), r"range", None),
    ("force_distribution empty", lambda c: stats.force_distribution([]), r"forces must not be empty", None),
    ("force_distribution 2d", lambda c: stats.force_distribution(np.ones((2, 2))), r"forces must have shape", None),
    ("force_distribution mask", lambda c: stats.force_distribution([1.0, 2.0], mask=[1, 0]), r"mask must be a boolean", None),
    ("fabric_tensor nan", lambda c: stats.fabric_tensor([0.0, NAN]), r"theta must be finite", None),
    ("fabric_tensor weights", lambda c: stats.fabric_tensor([0.0, 1.0], weights=[1.0]), r"weights", None),
    ("angle_histogram bins", lambda c: stats.angle_histogram([0.0, 1.0], bins=0), r"bins must be >= 1", None),
    ("grain_states shape", lambda c: stats.grain_states(np.ones((5, 3)), np.ones((5, 3))), r"forces must have shape \(n, 4\)", None),
    ("grain_states nan", lambda c: stats.grain_states(np.where(np.eye(50, 4) > 0, NAN, c["f4"]), c["th"]),
     r"forces must be finite, got nan at index \(0, 0\)", None),
    ("grain_states tensile", lambda c: stats.grain_states(-c["f4"], c["th"]), r"forces must be >= 0", None),
    ("grain_states mismatch", lambda c: stats.grain_states(c["f4"], c["th"][:3]), r"same shape", None),
    ("sorted_gaps 1d", lambda c: stats.sorted_gaps(np.ones(4)), r"theta", None),
    ("sorted_gaps nan", lambda c: stats.sorted_gaps(np.full((2, 4), NAN)), r"theta", None),
    ("labelled_first_contact states", lambda c: stats.labelled_first_contact("x"), r"states", None),
    ("labelled_first_contact seed", lambda c: stats.labelled_first_contact(c["gs"], seed=-1), r"seed must be >= 0", None),
    ("forces_from_state nan", lambda c: stats.forces_from_state([NAN], [1.0], c["th"][:1]), r"wx must be finite", None),
    ("forces_from_state -1", lambda c: stats.forces_from_state([-1.0], [1.0], c["th"][:1]), r"wx must be >= 0", None),
    ("forces_from_state shape", lambda c: stats.forces_from_state([1.0, 1.0], [1.0], c["th"][:1]), r"same shape", None),
    ("forces_from_state rcond", lambda c: stats.forces_from_state([1.], [1.], c["th"][:1], rcond_singular=-1),
     r"rcond_singular must be >= 0", None),
    ("psi nan", lambda c: stats.psi(np.array([[1, NAN, 1, 1.0]])), r"forces must be finite", None),
    ("psi tol", lambda c: stats.psi(c["f4"], tol=-1), r"tol must be >= 0", None),
    ("stable_state inf", lambda c: stats.stable_state([INF], [1.0], c["th"][:1]), r"wx must be finite", None),
    ("cone_basis shape", lambda c: stats.cone_basis(np.ones((2, 3))), r"theta must have shape", None),
    ("cone_basis nan", lambda c: stats.cone_basis(np.full((2, 4), NAN)), r"theta must be finite", None),
    ("cone_coordinates mismatch", lambda c: stats.cone_coordinates(c["f4"][:2], c["th"][:3]), r"same shape", None),
    ("steric_min_gap -0.5", lambda c: stats.steric_min_gap(-0.5, 0.5, 0.5), r"r must be > 0, got -0\.5", None),
    ("steric_min_gap nan", lambda c: stats.steric_min_gap(NAN, 0.5, 0.5), r"r must be", None),
    ("mixture_gap_range -0.5", lambda c: stats.mixture_gap_range([-0.5, 0.7]), r"radii must be > 0", None),
    ("mixture_gap_range empty", lambda c: stats.mixture_gap_range([]), r"radii must not be empty", None),
    ("log_unit_ball_volume 0", lambda c: stats.h.log_unit_ball_volume(0), r"d must be >= 1", None),
    ("log_unit_ball_volume norm", lambda c: stats.h.log_unit_ball_volume(3, norm="l7"), r"norm .*'l7'", None),
    ("kl_entropy k 0", lambda c: stats.h.kl_entropy(c["pts"], k=0), r"k must be >= 1", None),
    ("kl_entropy nan", lambda c: stats.h.kl_entropy(np.full((10, 3), NAN)), r"points must be finite", None),
    ("kl_entropy k > n", lambda c: stats.h.kl_entropy(c["pts"], k=1000), r"more than k = 1000", None),
    ("kl_entropy 1d", lambda c: stats.h.kl_entropy(np.ones(10)), r"points must have shape", None),
    ("kl_entropy periods", lambda c: stats.h.kl_entropy(c["pts"], periods=[1.0]), r"periods must have shape", None),
    ("kl_entropy duplicates", lambda c: stats.h.kl_entropy(np.zeros((10, 3))), r"points must be distinct", None),
    ("kl_entropy norm", lambda c: stats.h.kl_entropy(c["pts"], norm="l7"), r"norm .*'l7'", None),
    ("kl_entropy workers 0", lambda c: stats.h.kl_entropy(c["pts"], workers=0), r"workers", None),
    ("grain_coordinates coords", lambda c: stats.h.grain_coordinates(c["f4"], c["th"], coords="polar"), r"coords .*'polar'", None),
    ("grain_coordinates gap_min", lambda c: stats.h.grain_coordinates(c["f4"], c["th"], gap_min=-1.0), r"gap_min must be >= 0", None),
    ("state_entropy gaps", lambda c: stats.h.state_entropy(np.ones(5), np.ones(5), np.ones(5), np.ones((5, 2))),
     r"gaps must have shape", None),
    ("state_entropy nan", lambda c: stats.h.state_entropy(np.full(5, NAN), np.ones(5), np.ones(5), np.ones((5, 3))),
     r"wx must be finite", None),
    ("grain_entropy k 0", lambda c: stats.h.grain_entropy(c["f4"], c["th"], k=0), r"k must be >= 1", None),
    ("log_density_1d nan", lambda c: stats.h.log_density_1d([1.0, NAN, 2.0]), r"sample must be finite", None),
    ("log_density_1d -1", lambda c: stats.h.log_density_1d([1.0, -1.0, 2.0]), r"sample must be > 0", None),
    ("log_density_1d transform", lambda c: stats.h.log_density_1d(np.arange(1.0, 50), transform="sqrt"),
     r"transform .*'sqrt'", None),
    ("log_density_1d at nan", lambda c: stats.h.log_density_1d(np.arange(1.0, 50), at=[NAN]), r"at must be finite", None),
    ("mean_log_upsilon axis", lambda c: stats.h.mean_log_upsilon(c["f4"], c["th"], c["f4"].ravel(), c["f4"].ravel(), axis="z"),
     r"axis .*'z'", None),
    ("mean_log_upsilon nan", lambda c: stats.h.mean_log_upsilon(c["f4"], c["th"], np.full(10, NAN), c["f4"].ravel()),
     r"forward_sample must be finite", None),
    ("sample_h one sample", lambda c: stats.sample_h(c["f4"], c["th"], forward_sample=c["f4"].ravel()),
     r"give both forward_sample and reverse_sample", None),
    ("jackknife one group", lambda c: stats.jackknife(lambda m: 1.0, [0]), r"at least 2 distinct", None),
    ("jackknife statistic", lambda c: stats.jackknife("x", [0, 1, 2]), r"statistic", None),
    ("sample_h group lengths", lambda c: stats.sample_h(
        c["f4"], c["th"], groups=np.arange(3)), r"groups must be non-negative integers of shape", None),
    ("sample_h groups without sample groups", lambda c: stats.sample_h(
        c["f4"], c["th"], forward_sample=c["f4"].ravel(), reverse_sample=c["f4"].ravel(),
        groups=np.arange(50) % 2), r"forward_groups and reverse_groups are needed", None),
    ("default_gap_min radii", lambda c: stats.h.default_gap_min([-0.5, 0.7]), r"radii must be > 0", None),
    ("default_gap_min factor -1", lambda c: stats.h.default_gap_min([0.5, 0.7], factor=-1.0), r"factor", None),
    ("default_gap_min factor nan", lambda c: stats.h.default_gap_min([0.5, 0.7], factor=NAN), r"factor", None),
    # -- stats: networks ----------------------------------------------------------------------
    ("cut_load axis", lambda c: stats.cut_load(c["net"], c["sol"], [1.0], axis="z"), r"axis .*'z'", None),
    ("cut_load edge", lambda c: stats.cut_load(c["net"], c["sol"], [1.0], edge="right"), r"edge .*'right'", None),
    ("cut_load nan", lambda c: stats.cut_load(c["net"], c["sol"], [NAN]), r"positions must be finite", None),
    ("cut_load forces", lambda c: stats.cut_load(c["net"], np.ones(3), [1.0]), r"forces must have length", None),
    ("cut_load network", lambda c: stats.cut_load("x", c["sol"], [1.0]), r"network must be", None),
    ("layers n_layers 0", lambda c: stats.layer_loads(c["net"], c["sol"], n_layers=0), r"n_layers must be >= 1", None),
    ("layers bulk nan", lambda c: stats.layer_loads(c["net"], c["sol"], bulk=NAN), r"bulk must be finite", None),
    ("layers bulk -1", lambda c: stats.layer_loads(c["net"], c["sol"], bulk=-1.0), r"bulk must be >= 0", None),
    ("layers positions empty", lambda c: stats.layer_loads(c["net"], c["sol"], positions=[]), r"positions must not be empty", None),
    ("layers walls outside", lambda c: stats.layer_loads(c["wnet"], forces.solve_forces(c["wnet"]), positions=[-1.0]),
     r"positions must lie inside the walls", None),
    ("layer_entropy n_layers", lambda c: stats.layer_entropy([c["net"]], n_layers=0), r"n_layers must be >= 1", None),
    ("layer_entropy coords", lambda c: stats.layer_entropy([c["net"]], coords="x"), r"coords .*'x'", None),
    ("layer_entropy item", lambda c: stats.layer_entropy([1, 2]), r"each item must be", None),
    ("layer_entropy missing file", lambda c: stats.layer_entropy(["x", "y"]), r"packing file or folder 'x' does not exist", None),
    ("layer_entropy empty", lambda c: stats.layer_entropy([]), r"at least one packing", None),
    ("layer_entropy int", lambda c: stats.layer_entropy(5), r"packings must be files, folders or an iterable of packings, got int", None),
    ("bulk_mask -1", lambda c: stats.bulk_mask(c["net"], -1.0), r"bulk must be >= 0", None),
    ("contact_populations population", lambda c: stats.contact_populations(c["net"], c["sol"], population="all"),
     r"population .*'all'", None),
    ("network_grains z 0", lambda c: stats.network_grains(c["net"], c["sol"], z=0), r"z must be >= 1", None),
    ("network_grains mask", lambda c: stats.network_grains(c["net"], c["sol"], mask=[True]), r"mask must have shape", None),
    ("grain_states_from_network forces", lambda c: stats.grain_states_from_network(c["net"], np.ones(2)),
     r"forces must have length", None),
    ("contact_angles network", lambda c: stats.contact_angles("x"), r"network must be", None),
    ("network_fabric forces", lambda c: stats.network_fabric(c["net"], forces=np.ones(2)), r"forces must have length", None),
    ("z_distribution bulk inf", lambda c: stats.z_distribution(c["net"], bulk=INF), r"bulk must be finite", None),
    ("p4theta forces nan", lambda c: stats.p4theta(c["net"], np.full(c["m"], NAN)), r"forces", None),
    ("force_angle_correlation bins", lambda c: stats.force_angle_correlation(c["net"], c["sol"], bins=0),
     r"bins must be >= 1", None),
    ("contact_ends network", lambda c: stats.contact_ends("x"), r"network must be", None),
    ("CorrelationAccumulator edges", lambda c: stats.CorrelationAccumulator([0.0, 1.0, NAN]), r"edges", None),
    ("sample_h nan", lambda c: stats.sample_h(np.where(np.eye(50, 4) > 0, NAN, c["f4"]), c["th"]),
     r"forces must be finite, got nan at index \(0, 0\)", None),
    ("sample_h k 0", lambda c: stats.sample_h(c["f4"], c["th"], k=0), r"k must be >= 1, got 0", None),
    ("sample_h axis", lambda c: stats.sample_h(c["f4"], c["th"], axis="z"), r"axis must be one of .*'z'", None),
    ("sample_h replicates", lambda c: stats.sample_h(c["f4"], c["th"], replicates="x"), r"replicates must be one of .*'x'", None),
    ("sample_h groups shape", lambda c: stats.sample_h(c["f4"], c["th"], groups=np.zeros(3, int)),
     r"groups must be non-negative integers of shape \(50,\)", None),
    ("sample_h one sample", lambda c: stats.sample_h(c["f4"], c["th"], forward_sample=[1.0]), r"give both forward_sample", None),
    ("split_h sides shape", lambda c: stats.h.split_h(c["f4"], c["th"], np.ones((2, 3), int)), r"sides must be integers of shape \(R, 50\), got shape \(2, 3\)", None),
    ("split_h sides value", lambda c: stats.h.split_h(c["f4"], c["th"], np.full((1, 50), 2)), r"sides must hold \+1, -1 or 0, got 2 at index \(0, 0\)", None),
    ("split_h small half", lambda c: stats.h.split_h(c["f4"], c["th"], np.where(np.arange(50) < 3, 1, -1)[None, :], coords="loads"), r"more than max\(k, 6\) = 6 grains in every replicate, got 3", None),
    ("split_h samples sides", lambda c: stats.h.split_h(c["f4"], c["th"], np.ones((1, 50), int), forward_sample=c["f4"].ravel(), reverse_sample=c["f4"].ravel()), r"forward_sides and reverse_sides are needed", None),
    ("layer_entropy splits few", lambda c: stats.layer_entropy([c["net"]] * 3, splits=4), r"splits need at least 4 packings \(2 in each half\), got 3", None),
    ("layer_entropy splits -1", lambda c: stats.layer_entropy([c["net"]], splits=-1), r"splits must be >= 0, got -1", None),
    ("sample_h no grains", lambda c: stats.sample_h(np.zeros((0, 4)), np.zeros((0, 4))),
     r"forces must hold more than max\(k, 6\) = 6 grains in every replicate, got 0", None),
    ("z4_hemisphere_samples shape", lambda c: stats.h.z4_hemisphere_samples(np.ones((5, 3)), np.ones((5, 3))),
     r"forces must have shape \(n, 4\), got \(5, 3\)", None),
    ("z4_hemisphere_samples -f", lambda c: stats.h.z4_hemisphere_samples(-c["f4"], c["th"]), r"forces must be >= 0", None),
    ("z4_hemisphere_samples axis", lambda c: stats.h.z4_hemisphere_samples(c["f4"], c["th"], axis="z"), r"axis .*'z'", None),
    # -- stats: jamming criticality -----------------------------------------------------------
    ("bucklers network", lambda c: stats.jamming.bucklers("x"), r"network must be a forces\.ContactNetwork, got str", None),
    ("bucklers rule", lambda c: stats.jamming.bucklers(c["net"], c["sol"], rule="x"), r"rule must be one of .*'x'", None),
    ("bucklers forces", lambda c: stats.jamming.bucklers(c["net"], np.ones(3)), r"forces must have shape", None),
    ("contact_gaps network", lambda c: stats.jamming.contact_gaps("x"), r"network must be a forces\.ContactNetwork", None),
    ("contact_gaps h_max -1", lambda c: stats.jamming.contact_gaps(c["net"], h_max=-1), r"h_max must be > 0, got -1\.0", None),
    ("contact_gaps h_max nan", lambda c: stats.jamming.contact_gaps(c["net"], h_max=NAN), r"h_max must be finite", None),
    ("packing_sample str", lambda c: stats.packing_sample("x"), r"packing must be a packing\.Packing", None),
    ("packing_sample rule", lambda c: stats.packing_sample(c["p"], rule="x"), r"rule must be one of .*'x'", None),
    ("packing_sample h_max", lambda c: stats.packing_sample(c["p"], h_max=-1), r"h_max must be > 0", None),
    ("criticality empty", lambda c: stats.criticality([]), r"packings must hold at least one packing, got none", None),
    ("criticality int", lambda c: stats.criticality(5), r"packings must be files, folders or an iterable of packings, got int", None),
    ("criticality missing", lambda c: stats.criticality("no-such-file.npz"), r"no-such-file\.npz", None),
    ("criticality rule", lambda c: stats.criticality([c["p"]], rule="x"), r"rule must be one of .*'x'", None),
    ("criticality f_hi -1", lambda c: stats.criticality([c["p"]], f_hi=-1), r"f_hi must be > 0, got -1\.0", None),
    ("criticality h_hi > h_max", lambda c: stats.criticality([c["p"]], h_hi=0.5, h_max=0.1), r"h_hi must be <= h_max", None),
    # the fit options are checked (under their own names) before any packing is solved
    ("criticality n_boot -1", lambda c: stats.criticality([c["p"]], n_boot=-1), r"^n_boot must be >= 0, got -1$", None),
    ("criticality per_packing", lambda c: stats.criticality([c["p"]], per_packing=-1), r"^per_packing must be >= 0", None),
    ("criticality item", lambda c: stats.criticality([c["p"], 5]), r"each item must be a packing file or folder, a packing\.Packing or a stats\.jamming\.PackingSample, got int", None),
    ("criticality missing file", lambda c: stats.criticality([c["p"], "x.npz"]), r"packing file or folder 'x\.npz' does not exist", None),
    ("ensemble_state empty", lambda c: stats.jamming.ensemble_state([]), r"packings must hold at least one packing", None),
    ("ensemble_state int", lambda c: stats.jamming.ensemble_state(5), r"packings must be files, folders or an iterable of packings", None),
    ("ensemble_state missing", lambda c: stats.jamming.ensemble_state(["no-such-file.npz"]), r"no-such-file\.npz", None),
    ("pressure_scaling empty", lambda c: stats.pressure_scaling([]), r"ensembles must hold at least one ensemble", None),
    ("pressure_scaling int", lambda c: stats.pressure_scaling(5), r"ensembles must be a sequence, got int", None),
    ("pressure_scaling empty ensemble", lambda c: stats.pressure_scaling([[]]), r"packings must hold at least one packing", None),
    ("pressure_scaling pn2_min", lambda c: stats.pressure_scaling([[c["p"]]], pn2_min=NAN), r"pn2_min must be finite", None),
    ("power_law_fit empty", lambda c: stats.jamming.power_law_fit([], 1.0), r"groups must hold at least one group", None),
    ("power_law_fit one array", lambda c: stats.jamming.power_law_fit(np.ones(5), 1.0), r"wrap it as \[x\]", None),
    ("power_law_fit x_max -1", lambda c: stats.jamming.power_law_fit([np.ones(5)], -1.0), r"x_max must be > 0, got -1\.0", None),
    ("power_law_fit nan", lambda c: stats.jamming.power_law_fit([[0.1, NAN]], 1.0), r"groups\[0\] must be finite, got nan at index 1", None),
    ("power_law_fit n_boot", lambda c: stats.jamming.power_law_fit([np.ones(5)], 1.0, n_boot=-1), r"n_boot must be >= 0", None),
    ("power_law_fit decades", lambda c: stats.jamming.power_law_fit([np.ones(5)], 1.0, decades=-1), r"decades must be > 0", None),
    ("window_fit nan", lambda c: stats.jamming.window_fit([0.1, NAN, 0.5], 0.01, 1.0), r"x must be finite, got nan at index 1", None),
    ("window_fit order", lambda c: stats.jamming.window_fit([0.1, 0.2], 1.0, 0.1), r"x_lo must be < x_hi", None),
    ("window_fit x_lo -1", lambda c: stats.jamming.window_fit([0.1, 0.2], -1.0, 1.0), r"x_lo must be >= 0, got -1\.0", None),
    ("window_fit empty", lambda c: stats.jamming.window_fit([], 0.1, 1.0), r"holds 0 samples; at least 2", None),
    # -- entropy ------------------------------------------------------------------------------
    ("solve_recursion fabric", lambda c: entropy.solve_recursion("anisotropic", **REC), r"fabric .*'anisotropic'", None),
    ("solve_recursion fabric shape", lambda c: entropy.solve_recursion(np.ones((5, 3)), **REC), r"shape \(n, 4\)", None),
    ("solve_recursion fabric nan", lambda c: entropy.solve_recursion(np.full((5, 4), NAN), **REC), r"must be finite", None),
    ("solve_recursion fabric empty", lambda c: entropy.solve_recursion(np.zeros((0, 4)), **REC), r"at least one angle set", None),
    ("solve_recursion fabric order", lambda c: entropy.solve_recursion(np.array([[0, 3, 1, 2.0]]), **REC),
     r"counterclockwise", None),
    ("solve_recursion samples", lambda c: entropy.solve_recursion(samples=0, max_iter=1), r"samples must be >= 1000", None),
    ("solve_recursion max_iter", lambda c: entropy.solve_recursion(samples=1000, max_iter=0), r"max_iter must be >= 1", None),
    ("solve_recursion tol nan", lambda c: entropy.solve_recursion(tol=NAN, **REC), r"tol must be finite", None),
    ("solve_recursion init", lambda c: entropy.solve_recursion(init="gauss", **REC), r"init .*'gauss'", None),
    ("solve_recursion init shape", lambda c: entropy.solve_recursion(init=np.ones(7), **REC), r"init must have shape", None),
    ("solve_recursion init -1", lambda c: entropy.solve_recursion(init=-np.ones(20), **REC), r"init must be >= 0", None),
    ("solve_recursion theta_min", lambda c: entropy.solve_recursion(theta_min=2.0, **REC), r"theta_min must be < pi/2", None),
    ("solve_recursion beta", lambda c: entropy.solve_recursion(beta=(1.0,), **REC), r"beta must be a pair", None),
    ("solve_recursion beta nan", lambda c: entropy.solve_recursion(beta=(NAN, 0.0), **REC), r"beta\[0\] must be finite", None),
    ("solve_recursion bins", lambda c: entropy.solve_recursion(samples=1000, max_iter=1, bins=5), r"bins must be >= 20", None),
    ("solve_recursion f_max", lambda c: entropy.solve_recursion(f_max=-1.0, **REC), r"f_max must be >= 4", None),
    ("solve_recursion loads_per_set", lambda c: entropy.solve_recursion(loads_per_set=0, **REC), r"loads_per_set must be >= 1", None),
    ("solve_recursion fabric_weight", lambda c: entropy.solve_recursion(fabric_weight="x", **REC), r"fabric_weight .*'x'", None),
    ("solve_recursion seed", lambda c: entropy.solve_recursion(seed=-1, **REC), r"seed must be >= 0", None),
    ("solve_recursion executor", lambda c: entropy.solve_recursion(executor=5, **REC), r"executor must be", None),
    ("solve_recursion keep", lambda c: entropy.solve_recursion(keep=-1, **REC), r"keep must be >= 0", None),
    ("recursion_step short", lambda c: entropy.recursion_step(np.ones(5), samples=1000), r"at least 20 bins, got 5", None),
    ("recursion_step nan", lambda c: entropy.recursion_step(np.full(30, NAN), samples=1000), r"p must be finite", None),
    ("recursion_step -1", lambda c: entropy.recursion_step(-np.ones(30), samples=1000), r"p must be >= 0", None),
    ("recursion_step 2d", lambda c: entropy.recursion_step(np.ones((30, 2)), samples=1000), r"p must have shape", None),
    ("recursion_step iteration", lambda c: entropy.recursion_step(np.ones(30), samples=1000, iteration=-1),
     r"iteration must be >= 0", None),
    ("constancy_test lengths", lambda c: entropy.constancy_test([1, 2, 3], [1, 2], [1, 1, 1]), r"one length", None),
    ("constancy_test nan", lambda c: entropy.constancy_test([1, 2, 3], [1, NAN, 2], [1, 1, 1]), r"h must be finite", None),
    ("constancy_test err 0", lambda c: entropy.constancy_test([1, 2, 3], [1, 2, 2], [0, 1, 1]), r"h_err must be > 0", None),
    ("constancy_test alpha", lambda c: entropy.constancy_test([1, 2, 3], [1, 2, 2], [1, 1, 1], alpha=1.5), r"alpha", None),
    ("constancy_test 1 layer", lambda c: entropy.constancy_test([1], [1], [1]), r"at least 3 layers", None),
    ("constancy_test replicates shape", lambda c: entropy.constancy_test([1, 2, 3], [1, 2, 2], replicates=np.ones((3, 2))), r"at least 3 groups, got 2", None),
    ("constancy_test n", lambda c: entropy.constancy_test([1, 2, 3], [1, 2, 2], replicates=np.ones((3, 4)), n=[1, 0, 1]), r"n must be > 0, got 0", None),
    ("constancy_test splits no packings", lambda c: entropy.constancy_test([1, 2, 3], [1, 2, 2], splits=np.ones((3, 4, 2))), r"splits need n_packings", None),
    ("constancy_test splits shape", lambda c: entropy.constancy_test([1, 2, 3], [1, 2, 2], splits=np.ones((3, 4)), n_packings=6), r"splits must have shape \(m, R, 2\) with m = 3, got \(3, 4\)", None),
    ("check_htheorem errors", lambda c: entropy.check_htheorem([c["net"], c["net"]], errors="bootstrap"), r"errors must be one of 'split', 'jackknife', got 'bootstrap'", None),
    ("check_htheorem splits 0", lambda c: entropy.check_htheorem([c["net"], c["net"]], splits=0), r"splits must be >= 1, got 0", None),
    ("check_htheorem axis", lambda c: entropy.check_htheorem([c["net"], c["net"]], axis="z"), r"axis .*'z'", None),
    ("check_htheorem spacing", lambda c: entropy.check_htheorem([c["net"], c["net"]], spacing=-1.0), r"spacing must be > 0", None),
    ("check_htheorem n_layers", lambda c: entropy.check_htheorem([c["net"], c["net"]], n_layers=0), r"n_layers must be >= 1", None),
    ("check_htheorem empty", lambda c: entropy.check_htheorem([]), r"at least one packing", None),
    ("check_htheorem path str", lambda c: entropy.check_htheorem("no-such-file.npz"), r"no-such-file\.npz", None),
    ("check_htheorem int", lambda c: entropy.check_htheorem(5), r"packings", None),
    ("compare_pf result", lambda c: entropy.compare_pf("x", [c["sol"]]), r"result", None),
    # result is the first argument and is checked first; a valid one gets to the packings
    ("compare_pf packings", lambda c: entropy.compare_pf(c["rec"], 5), r"packings must be files, folders or an iterable of packings, got int", None),
    ("compare_pf bulk -1", lambda c: entropy.compare_pf(c["rec"], [c["p"]], bulk=-1.0), r"bulk must be >= 0, got -1\.0", None),
    ("compare_pf tail nan", lambda c: entropy.compare_pf(c["rec"], [c["p"]], tail=NAN), r"tail must be finite", None),
    ("compare_pf strips 0", lambda c: entropy.compare_pf(c["rec"], [c["p"]], strips=0), r"strips must be an integer >= 1, got 0", None),
    ("compare_forces edges nan", lambda c: entropy.compare_forces([0, 1, NAN], [1, 1], [np.ones(4)]),
     r"edges must be finite, got nan at index 2", None),
    ("compare_forces edges order", lambda c: entropy.compare_forces([0, 2, 1], [1, 1], [np.ones(4)]),
     r"edges must be strictly increasing, got 1\.0 after 2\.0 at index 2", None),
    ("compare_forces p_theory len", lambda c: entropy.compare_forces([0, 1, 2], [1, 1, 1], [np.ones(4)]),
     r"p_theory must have one value per bin \(2\)", None),
    ("compare_forces p_theory -0.5", lambda c: entropy.compare_forces([0, 1, 2], [-0.5, 0.5], [np.ones(4)]),
     r"p_theory must be >= 0, got -0\.5 at index 0", None),
    ("compare_forces groups nan", lambda c: entropy.compare_forces([0, 1, 2], [.5, .5], [[1.0, NAN]]),
     r"groups\[0\] must be finite, got nan at index 1", None),
    ("compare_forces groups int", lambda c: entropy.compare_forces([0, 1, 2], [.5, .5], 5), r"groups must be a sequence", None),
    ("compare_forces groups empty", lambda c: entropy.compare_forces([0, 1, 2], [.5, .5], []), r"no Z = 4 grains", None),
    ("paired_difference not a comparison", lambda c: entropy.paired_difference(1, 2), r"a must be an entropy\.PfComparison, got int", None),
    ("gamma_shape one force", lambda c: entropy.gamma_shape([1.0]), r"forces must hold at least 2 values, got 1", None),
    ("gamma_shape negative", lambda c: entropy.gamma_shape([1.0, -0.5]), r"forces must be > 0, got -0\.5 at index 1", None),
    ("gamma_density shape 0", lambda c: entropy.gamma_density([0, 1, 2], 0.0), r"shape must be > 0, got 0\.0", None),
    ("gamma_comparison no forces", lambda c: entropy.gamma_comparison([0, 1, 2], [[1.0, 1.0]]), r"no spread", None),
    ("fne_comparison samples", lambda c: entropy.fne_comparison([c["p"]], [0, 1, 2], [[1.0, 2.0]], samples=0), r"samples must be >= 1, got 0", None),
    ("fne_comparison empty", lambda c: entropy.fne_comparison([], [0, 1, 2], [[1.0, 2.0]]), r"packings must hold at least one packing", None),
    ("tail_fit f0", lambda c: entropy.tail_fit([1.0, 2.0], f0=-1.0), r"f0 must be > 0, got -1\.0", None),
    ("tail_fit few", lambda c: entropy.tail_fit([1.0, 2.0, 3.0]), r"a tail fit needs at least 20 forces beyond 1 <f>, got 1", None),
    ("tail_fit_density shape", lambda c: entropy.tail_fit_density([0, 1, 2], [1.0]), r"p must have shape", None),
    ("compare_forces tail -1", lambda c: entropy.compare_forces([0, 1, 2], [.5, .5], [np.ones(4)], tail=-1.0),
     r"tail must be > 0, got -1\.0", None),
    ("compare_forces p_overflow 2", lambda c: entropy.compare_forces([0, 1, 2], [.5, .5], [np.ones(4)], p_overflow=2.0),
     r"p_overflow must be <= 1", None),
    ("theory_table empty", lambda c: entropy.theory_table([]), r"at least one packing", None),
    ("theory_table int", lambda c: entropy.theory_table(5), r"packings must be files, folders or an iterable of packings, got int", None),
    ("theory_table bulk -1", lambda c: entropy.theory_table([c["p"]], bulk=-1.0), r"bulk must be >= 0, got -1\.0", None),
    ("theory_table tail nan", lambda c: entropy.theory_table([c["p"]], tail=NAN), r"tail must be finite", None),
    ("theory_table seed -1", lambda c: entropy.theory_table([c["p"]], seed=-1), r"seed must be >= 0, got -1", None),
    ("theory_table fabric", lambda c: entropy.theory_table([c["p"]], fabric="isotropic"), r"sets fabric itself", None),
    ("closure_test result", lambda c: entropy.closure_test([c["p"]], "x"), r"result must be an entropy\.RecursionResult, got str", None),
    ("closure_test p", lambda c: entropy.closure_test([c["p"]], c["rec"], p="own"), r"p must be one of 'fixed_point', 'packings', got 'own'", None),
    ("closure_test level", lambda c: entropy.closure_test([c["p"]], c["rec"], level=0.0), r"level must be > 0", None),
    ("closure_test int", lambda c: entropy.closure_test(5, c["rec"]), r"packings must be", None),
    ("closure_test_groups units", lambda c: entropy.closure_test_groups([c["f4"]], [c["th"], c["th"]], c["rec"]), r"forces and angles must hold the same units, got 1 and 2", None),
    ("closure_test_layers lengths", lambda c: entropy.closure_test_layers([(c["f4"], c["th"], np.zeros(50))], [c["rec"], c["rec"]]), r"layers and results must be non-empty and of one length, got 1 and 2", None),
    ("closure_test_layers p", lambda c: entropy.closure_test_layers([(c["f4"], c["th"], np.zeros(50))], [c["rec"]], p="own"), r"p must be one of 'fixed_point', 'packings', got 'own'", None),
    ("mean_loads strips", lambda c: entropy.mean_loads([c["p"]], strips=0), r"strips must be an integer >= 1, got 0", None),
    ("MeanLoads unit_sums", lambda c: entropy.MeanLoads.from_unit_sums([[1.0, 1.0, -4.0, 1.0]]), r"unit_sums must be >= 0, got -4\.0 at index \(0, 2\)", None),
    ("load_test target", lambda c: entropy.load_test(c["rec"], (1.2, 1.3)), r"target must be an entropy\.MeanLoads", None),
    ("fit_beta target", lambda c: entropy.fit_beta("isotropic", "x"), r"target must be an entropy\.MeanLoads \(entropy\.mean_loads\), got str", None),
    ("beta_comparison units", lambda c: entropy.beta_comparison([c["p"]], strips=3), r"halves need at least 4 units \(2 per half\), got 3", None),
    ("compare_loads axis", lambda c: entropy.compare_loads(c["rec"], [c["p"]], axis="z"), r"axis must be one of 'x', 'y', got 'z'", None),
    ("refine packing", lambda c: packing.refine("p.npz"), r"packing must be a packing\.Packing, got str", None),
    ("refine target", lambda c: packing.refine(c["p"], target=-1.0), r"target must be > 0", None),
    ("refine pressure", lambda c: packing.refine(c["p"], pressure=-1e-6), r"pressure must be > 0", None),
    ("refine pressure pair", lambda c: packing.refine(c["p"], pressure=(1e-6, 2e-6)), r"pressure in a periodic box must be one number \(one common box scale\), got \(1e-06, 2e-06\)", None),
    ("size_collapse kind", lambda c: stats.jamming.size_collapse({256: [], 1024: []}, kind="big"), r"kind must be one of 'extended', 'localized', 'gaps', got 'big'", None),
    ("size_collapse empty", lambda c: stats.jamming.size_collapse({256: [], 1024: []}), r"every size needs at least one packing", None),
    ("size_collapse floor_factor", lambda c: stats.jamming.size_collapse({256: [], 1024: []}, floor_factor=0.5), r"floor_factor must be >= 1.0, got 0.5", None),
    ("relations not collapses", lambda c: stats.jamming.relations(1, 2, 3), r"extended must be the SizeCollapse of kind 'extended', got 'int'", None),
    ("precision_floors factor", lambda c: stats.jamming.precision_floors([], factor=0), r"factor must be >= 1.0, got 0", None),
    ("decompress packing", lambda c: packing.decompress("p.npz", 1e-8), r"packing must be a packing\.Packing, got str", None),
    ("decompress pressure", lambda c: packing.decompress(c["p"], 1.0), r"pressure must be below the packing's .*, got 1\.0", None),
    ("decompress rungs", lambda c: packing.decompress(c["p"], 1e-9, rungs_per_decade=0), r"rungs_per_decade must be >= 1, got 0", None),
    ("find_contacts positions_lo shape", lambda c: packing.find_contacts(np.zeros((3, 2)), np.ones(3), (5.0, 5.0), positions_lo=np.zeros((2, 2))), r"positions_lo must have shape \(3, 2\)", None),
    ("load_pit angles shape", lambda c: entropy.load_pit(c["f4"], c["th"][:3], np.linspace(0, 15, 21), np.ones(20)), r"angles must have shape \(50, 4\)", None),
    ("load_pit forces -1", lambda c: entropy.load_pit(-c["f4"], c["th"], np.linspace(0, 15, 21), np.ones(20)), r"forces must be >= 0", None),
    ("packings_p one force", lambda c: entropy.packings_p([1.0], np.linspace(0, 15, 21)), r"at least 2 forces, got 1", None),
    ("pit_uniformity labels", lambda c: entropy.pit_uniformity([0.5, 0.2], [0]), r"unit must have one label per PIT value", None),
    ("theory_entropy result", lambda c: entropy.theory_entropy("x", 100), r"result must be an entropy\.RecursionResult", None),
    ("theory_entropy n -1", lambda c: entropy.theory_entropy(c["rec"], -1), r"n must be >= 30, got -1", None),
    ("theory_entropy n 2.5", lambda c: entropy.theory_entropy(c["rec"], 2.5), r"n must be an integer, got 2\.5", None),
    ("theory_entropy rows", lambda c: entropy.theory_entropy(c["rec"], 30, rows="x"), r"rows must be one of .*'x'", None),
    ("theory_entropy replicates 0", lambda c: entropy.theory_entropy(c["rec"], 30, replicates=0),
     r"replicates must be >= 2, got 0", None),
    ("h_difference theory", lambda c: entropy.h_difference((1.0, 0.1, 10), "x"), r"theory must be a TheoryEntropy, got str", None),
    ("h_difference packing", lambda c: entropy.h_difference("x", c["te"]), r"packing must be a stats\.LayerEntropy", None),
    ("h_difference h nan", lambda c: entropy.h_difference((NAN, 0.1, 10), c["te"]), r"packing\[0\] \(h\) must be finite", None),
    ("h_difference err -1", lambda c: entropy.h_difference((1.0, -0.1, 10), c["te"]),
     r"packing\[1\] \(err\) must be >= 0, got -0\.1", None),
    ("wall_profile empty", lambda c: entropy.wall_profile([], [], [], []), r"rank must hold one entry per line, got none", None),
    ("wall_profile lengths", lambda c: entropy.wall_profile([0, 1, 2], [0, 1], [1, 1, 1], [1, 1, 1]), r"one length", None),
    ("wall_profile h nan", lambda c: entropy.wall_profile([0, 1, 2], [0, 1, 2], [1, NAN, 1], [1, 1, 1]),
     r"h must be finite, got nan at index 1", None),
    ("wall_profile h_err 0", lambda c: entropy.wall_profile([0, 1, 2], [0, 1, 2], [1, 1, 1], [0, 1, 1]),
     r"h_err must be > 0, got 0\.0 at index 0", None),
    ("wall_profile near -1", lambda c: entropy.wall_profile([0, 1, 2], [0, 1, 2], [1, 1, 1], [1, 1, 1], near=-1),
     r"near must be > 0, got -1", None),
    ("wall_profile near str", lambda c: entropy.wall_profile([0, 1, 2], [0, 1, 2], [1, 1, 1], [1, 1, 1], near="x"),
     r"near must be a real number, got 'x'", None),
    ("wall_profile reference nan", lambda c: entropy.wall_profile([0, 1, 2], [0, 1, 2], [1, 1, 1], [1, 1, 1],
                                                                  reference=NAN), r"reference must be finite", None),
    ("wall_profile alpha 2", lambda c: entropy.wall_profile([0, 1, 2], [0, 1, 2], [1, 1, 1], [1, 1, 1], alpha=2),
     r"alpha must be in \(0, 1\), got 2", None),
    ("layer_theory empty", lambda c: entropy.layer_theory([]), r"at least one layer sample", None),
    ("layer_theory str", lambda c: entropy.layer_theory("x"), r"samples must be a sequence of entropy\.LayerSample", None),
    ("layer_theory item", lambda c: entropy.layer_theory([c["ls"], 5]), r"samples\[1\] must be an entropy\.LayerSample .*, got int", None),
    ("layer_theory slab 0", lambda c: entropy.layer_theory([c["ls"]], slab=0), r"slab must be >= 1, got 0", None),
    ("layer_theory alpha", lambda c: entropy.layer_theory([c["ls"]], alpha=NAN), r"alpha must be finite", None),
    ("layer_theory min_grains", lambda c: entropy.layer_theory([c["ls"]], min_grains=2), r"min_grains must be >= 8, got 2", None),
    ("layer_theory positions", lambda c: entropy.layer_theory([c["ls"]], positions=[NAN]), r"positions must be finite", None),
    ("pool_layers empty", lambda c: entropy.pool_layers([]), r"at least one packing", None),
    ("pool_layers int", lambda c: entropy.pool_layers(5), r"packings must be files, folders or an iterable of packings, got int", None),
    ("pool_layers item", lambda c: entropy.pool_layers([3.5]), r"each item must be a packing\.Packing", None),
    ("pool_layers missing file", lambda c: entropy.pool_layers(["x"]), r"packing file or folder 'x' does not exist", None),
    ("pool_layers axis", lambda c: entropy.pool_layers([c["p"]], axis="z"), r"axis must be 'x' or 'y', got 'z'", None),
    ("pool_layers n_layers 0", lambda c: entropy.pool_layers([c["p"]], n_layers=0), r"n_layers must be >= 1, got 0", None),
    ("pool_layers bulk -1", lambda c: entropy.pool_layers([c["p"]], bulk=-1.0), r"bulk must be >= 0, got -1\.0", None),
    ("pool_layers spacing nan", lambda c: entropy.pool_layers([c["p"]], spacing=NAN), r"spacing must be finite", None),
    ("pool_layers n_groups 0", lambda c: entropy.pool_layers([c["p"]], n_groups=0), r"n_groups must be >= 1, got 0", None),
    # -- gravity (docs/physics.md §4.1, §5.1) -------------------------------------------------
    ("body_load str", lambda c: forces.body_load("x"), r"network must be a forces\.ContactNetwork", None),
    ("contact_network gravity nan", lambda c: forces.contact_network(c["walls"], gravity=NAN), r"gravity must be finite", None),
    ("contact_network gravity -1", lambda c: forces.contact_network(c["walls"], gravity=-1.0), r"gravity must be >= 0, got -1\.0", None),
    ("contact_network gravity str", lambda c: forces.contact_network(c["walls"], gravity="down"), r"gravity must be a real number", None),
    ("contact_network gravity tilted", lambda c: forces.contact_network(c["walls"], gravity=(1e-6, -1e-5)), r"gravity must point along -y.*tilted", None),
    ("contact_network gravity up", lambda c: forces.contact_network(c["walls"], gravity=(0.0, 1e-5)), r"gravity must point along -y", None),
    ("contact_network gravity shape", lambda c: forces.contact_network(c["walls"], gravity=(0.0, -1e-5, 0.0)), r"gravity must have shape", None),
    ("contact_network gravity periodic", lambda c: forces.contact_network(c["p"], gravity=1e-5), r"gravity needs boundary='walls'", None),
    ("contact_network sheared", lambda c: forces.contact_network(dataclasses.replace(c["walls"], box=packing.Box(*c["walls"].box, xy=0.2))), r"box is sheared", None),
    ("find_contacts gravity -1", lambda c: packing.find_contacts([[1, 1], [2, 1]], [.5, .5], (3, 3), "walls", gravity=-1.0), r"gravity must be >= 0", None),
    ("find_contacts stress_rows 3", lambda c: packing.find_contacts([[1, 1], [2, 1]], [.5, .5], (3, 3), stress_rows=3), r"stress_rows must be one of 1, 2, got 3", None),
    ("kl_entropy_replicates nan", lambda c: stats.h.kl_entropy_replicates(np.full((10, 2), NAN), np.zeros(10, int)), r"points must be finite, got nan at index \(0, 0\)", None),
    ("mean_log_upsilon_replicates axis", lambda c: stats.h.mean_log_upsilon_replicates(np.ones((5, 4)), np.zeros((5, 4)), np.zeros(5, int), np.ones(10), np.zeros(10, int), np.ones(10), np.zeros(10, int), axis="z"), r"axis must be one of 'x', 'y', got 'z'", None),
    ("network_and_forces str list", lambda c: forces.network_and_forces([1, 2, 3]), r"each item must be a packing.Packing, forces.ContactNetwork, forces.ForceSolution or a \(network, forces\) pair, got list", None),
    ("isostatic_count n -1", lambda c: packing.isostatic_count(-1, True), r"n_backbone must be >= 0, got -1", None),
    ("isostatic_count stress_rows 0", lambda c: packing.isostatic_count(10, False, 0), r"stress_rows must be 1 or 2, got 0", None),
    ("stability not a packing", lambda c: packing.stability("p.npz"), r"packing must be a packing.Packing, got str", None),
    ("unstable_direction not a packing", lambda c: packing.unstable_direction("p.npz"), r"packing must be a packing.Packing, got str", None),
    ("find_contacts gravity periodic", lambda c: packing.find_contacts([[1, 1], [2, 1]], [.5, .5], (3, 3), gravity=1e-3), r"gravity needs boundary='walls'", None),
    ("solve gravity periodic", lambda c: forces.solve_forces(dataclasses.replace(c["net"], gravity=1e-5)), r"needs a walled network", None),
    ("solve gravity contact_law pressure", lambda c: forces.solve_forces(forces.contact_network(c["walls"], gravity=1e-7), method="contact_law", pressure=1.0), r"contact_law.* under gravity", None),
    # -- packing.newton (the Newton polisher) and jam's option --------------------------------
    ("jam newton str", lambda c: packing.jam(S8, newton="yes"), r"newton must be True or False, got 'yes'", None),
    ("jam integrator", lambda c: packing.jam(S8, integrator="rk4"), r"integrator must be one of 'euler', 'verlet', got 'rk4'", None),
    ("jam verlet bisection", lambda c: packing.jam(S8.replace(protocol="bisection"), integrator="verlet"), r"needs the enthalpy or grow protocol", None),
    ("newton.system rad -1", lambda c: newton.system(np.full((4, 2), 0.5), (3, 3), [0.5, 0.5, -0.5, 0.5], periodic=True, scale_mode=1, pressure=1e-3, alpha=2.0), r"rad must be > 0, got -0\.5 at index 2", None),
    ("newton.system scale_mode", lambda c: newton.system(np.full((4, 2), 0.5), (3, 3), np.full(4, 0.5), periodic=True, scale_mode=3, pressure=1e-3, alpha=2.0), r"scale_mode must be one of 0, 1, 2, got 3", None),
    ("newton.system part", lambda c: newton.system(np.full((4, 2), 0.5), (3, 3), np.full(4, 0.5), periodic=True, scale_mode=1, pressure=1e-3, alpha=2.0, part="x"), r"part must be one of", None),
    ("newton.polish_state ftol 2", lambda c: newton.polish_state(np.full((4, 2), 0.5), (3, 3), np.full(4, 0.5), periodic=True, scale_mode=1, pressure=1e-3, ftol=2.0, ptol=1e-4, alpha=2.0), r"ftol must be < 1, got 2\.0", None),
    ("newton.polish_state box shape", lambda c: newton.polish_state(np.full((4, 2), 0.5), (3, 3, 3), np.full(4, 0.5), periodic=True, scale_mode=1, pressure=1e-3, ftol=1e-9, ptol=1e-4, alpha=2.0), r"L must have shape \(2\), got \(3,\)", None),
    ("newton.polish_state gravity periodic", lambda c: newton.polish_state(np.full((4, 2), 0.5), (3, 3), np.full(4, 0.5), periodic=True, scale_mode=1, pressure=1e-3, ftol=1e-9, ptol=1e-4, alpha=2.0, gravity=1.0), r"gravity needs walls", None),
    ("newton.polish_state max_iter 0", lambda c: newton.polish_state(np.full((4, 2), 0.5), (3, 3), np.full(4, 0.5), periodic=True, scale_mode=1, pressure=1e-3, ftol=1e-9, ptol=1e-4, alpha=2.0, max_iter=0), r"max_iter must be >= 1, got 0", None),
]


@pytest.mark.parametrize(
    "call, match",
    [pytest.param(call, match, id=name, marks=() if why is None else bug(why))
     for name, call, match, why in LIB_CASES])
def test_library_bad_input(ctx, call, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative names ("unused-dir", "no-such-file.npz") stay here
    with pytest.raises(InputError, match=match) as info:
        call(ctx)
    msg = str(info.value)
    assert "\n" not in msg and msg.strip(), msg
    assert os.listdir(tmp_path) == [], "a refused call left something behind"


@pytest.fixture(scope="module")
def four_packings(periodic_256, periodic_256_low):
    """Enough packings for check_htheorem to reach its end (two more jams of 256 disks, ~1.5 s)."""
    more = [packing.jam(packing.Scene(n=256, pressure=1e-4, seed=s)) for s in (21, 22)]
    return [periodic_256, periodic_256_low, *more]


def test_check_htheorem_validates_recursion(four_packings):
    with pytest.raises(InputError, match="recursion"):
        entropy.check_htheorem(four_packings, recursion="x", min_grains=7, n_groups=2)


def test_check_htheorem_alpha(four_packings):
    with pytest.raises(InputError, match=r"alpha must be in \(0, 1\), got 2\.0"):
        entropy.check_htheorem(four_packings, alpha=2.0, min_grains=7, n_groups=2)


def test_library_cases_cover_every_public_function():
    """Every public callable of the four packages appears in at least one case (by name), so a
    function added to an ``__all__`` without a bad-input case shows up here."""
    import inspect

    src = inspect.getsource(sys.modules[__name__])
    table = src[src.index("LIB_CASES = ["):src.index("@pytest.mark.parametrize")]
    skip = {"InputError", "NotRigidError", "CONE_STATUS", "INVERSE_STATUS"}
    missing = []
    for mod in (packing, forces, stats, stats.h, stats.jamming, entropy, entropy.recursion,
                entropy.htests):
        for name in mod.__all__:
            obj = getattr(mod, name)
            if name in skip or not callable(obj):
                continue
            if inspect.isclass(obj) and name not in ("Scene", "Packing", "CorrelationAccumulator"):
                continue  # result dataclasses: built by the library, not by users
            if (f"{mod.__name__}.{name}(" not in table and f"{mod.__name__}.{name}." not in table
                    and f"{name}(" not in table):
                missing.append(f"{mod.__name__}.{name}")
    assert not missing, missing


def test_library_case_count():
    # the counts stated in the report: keep them honest
    assert len(LIB_CASES) >= 300


# ------------------------------------------------------------------------------------------------
# command line
# ------------------------------------------------------------------------------------------------

#: A fork server for the command line: it imports hgrain and its libraries once, then runs each
#: case in a forked child exactly as ``python -m hgrain ARGS`` would (``hgrain.cli.main``; an
#: exception that escapes it is printed by ``traceback.print_exc`` like the default excepthook,
#: exit status 1; SystemExit keeps its code).  Each case costs a fork (~10 ms) instead of ~1 s
#: of interpreter start and imports, which keeps 60+ cases well inside the time budget on two
#: cores.  A sample of the cases also runs as real ``[sys.executable, "-m", "hgrain", ...]``
#: subprocesses (test_cli_real_subprocess), and the whole table does with ``-m slow``.
FORK_DRIVER = r"""
import json, os, sys, traceback
import matplotlib
matplotlib.use("Agg")
import numpy, scipy.sparse, tqdm
import packing, forces, stats, entropy, hgrain.cli
sys.path[0] = ""
codes = []
for argv, cwd, out, err in json.load(sys.stdin):
    sys.stdout.flush(); sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.chdir(cwd)
            fo = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            fe = os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(fo, 1); os.dup2(fe, 2)
            sys.argv = ["hgrain", *argv]
            try:
                if argv == ["__raise__"]:  # the self-check of test_fork_driver_sees_tracebacks
                    raise ZeroDivisionError("sentinel")
                code = hgrain.cli.main(argv)
                code = 0 if code is None else int(code)
            except SystemExit as exc:
                if exc.code is None:
                    code = 0
                elif isinstance(exc.code, int):
                    code = exc.code
                else:
                    print(exc.code, file=sys.stderr); code = 1
            except BaseException:
                traceback.print_exc(); code = 1
        finally:
            try:
                sys.stdout.flush(); sys.stderr.flush()
            finally:
                os._exit(code)
    _, status = os.waitpid(pid, 0)
    codes.append(os.waitstatus_to_exitcode(status))
print(json.dumps(codes))
"""


def _env():
    env = dict(os.environ)
    env.setdefault("NUMBA_NUM_THREADS", "1")
    env["MPLBACKEND"] = "Agg"
    return env


def run_cli(args, cwd, timeout=300):
    """``python -m hgrain ARGS`` in ``cwd``, a real subprocess."""
    return subprocess.run([sys.executable, "-m", "hgrain", *map(str, args)], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=timeout)


def run_cli_forked(cases, workdir, timeout=300):
    """Run [(args, cwd), ...] through FORK_DRIVER; CompletedProcess-like results in order."""
    import json

    jobs = []
    for k, (args, cwd) in enumerate(cases):
        jobs.append([list(map(str, args)), str(cwd), str(workdir / f".out-{k}"), str(workdir / f".err-{k}")])
    res = subprocess.run([sys.executable, "-c", FORK_DRIVER], input=json.dumps(jobs), cwd=workdir,
                         env=_env(), capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, res.stderr[-3000:]
    codes = json.loads(res.stdout.strip().splitlines()[-1])
    out = []
    for (args, _), (_, _, fo, fe), code in zip(cases, jobs, codes):
        out.append(subprocess.CompletedProcess(args, code, Path(fo).read_text(), Path(fe).read_text()))
        os.unlink(fo)
        os.unlink(fe)
    return out


def check_refused(res, args, outputs=(), folder=None, code=2):
    """Exit ``code``, one stderr line, no traceback anywhere, no output and no temporaries."""
    where = f"hgrain {' '.join(map(str, args))}"
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout, (where, res.stderr)
    assert res.returncode == code, (where, res.returncode, res.stderr)
    lines = res.stderr.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].strip(), (where, res.stderr)
    assert "error" in lines[0], (where, lines[0])
    for out in outputs:
        assert not os.path.exists(out), (where, f"{out} was left behind")
    if folder is not None:
        for dirpath, _, names in os.walk(folder):
            tmp = [n for n in names if n.startswith(".tmp-")]
            assert not tmp, (where, dirpath, tmp)


@pytest.fixture(scope="module")
def cli_files(tmp_path_factory, periodic_256, walls_128):
    d = tmp_path_factory.mktemp("cli")
    periodic_256.save(d / "p.npz")
    walls_128.save(d / "w.npz")
    (d / "empty").mkdir()
    (d / "file.txt").write_text("not a folder\n")
    return d


def _htheorem_available():
    res = run_cli(["htheorem", "--help"], cwd=ROOT)
    return res.returncode == 0


# (id, args, outputs that must not appear, xfail reason or None); {d} is the work folder,
# {p}/{w} a valid periodic/walled packing file there
CLI_CASES = [
    # pack (values checked before any work; a jam of 16 disks takes < 1 s where one runs)
    ("pack n -5", ["pack", "--n", "-5", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack n abc", ["pack", "--n", "abc", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack integrator", ["pack", "--integrator", "rk4", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack precision", ["pack", "--precision", "quad", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack precision gravity", ["pack", "--precision", "double-double", "--boundary", "walls", "--gravity", "1e-3", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack pressure nan", ["pack", "--pressure", "nan", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack pressure -1", ["pack", "--pressure", "-1", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack boundary", ["pack", "--boundary", "torus", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack dispersity", ["pack", "--dispersity", "x", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack ftol 2", ["pack", "--n", "16", "--ftol", "2", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack threads 0", ["pack", "--n", "16", "--threads", "0", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack threads huge", ["pack", "--n", "16", "--threads", "100000", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("pack out ext", ["pack", "--n", "16", "--out", "{o}/o.txt"], ["{o}/o.txt"], None),
    ("pack out folder", ["pack", "--n", "16", "--out", "{o}/no-such/o.npz"], [], None),
    ("pack no out", ["pack", "--n", "16"], [], None),
    ("pack plot ext", ["pack", "--n", "16", "--out", "{o}/o.npz", "--plot", "{o}/o.xyz"],
     ["{o}/o.npz", "{o}/o.xyz"], None),
    ("pack plot folder", ["pack", "--n", "16", "--out", "{o}/o.npz", "--plot", "{o}/no-such/o.png"],
     ["{o}/o.npz"], None),
    ("pack xyz folder", ["pack", "--n", "16", "--out", "{o}/o.npz", "--xyz", "{o}/no-such/o.xyz"],
     ["{o}/o.npz"],
     None),
    # forces
    ("forces missing", ["forces", "{d}/no-such.npz"], [], None),
    ("forces method", ["forces", "{p}", "--method", "qr"], [], None),
    ("forces pressure -1", ["forces", "{p}", "--pressure", "-1"], [], None),
    ("forces gap nan", ["forces", "{p}", "--gap-tol", "nan"], [], None),
    ("forces folder", ["forces", "{d}/empty"], [], None),
    ("forces text file", ["forces", "{d}/file.txt"], [], None),
    ("forces plot folder", ["forces", "{p}", "--plot", "{o}/no-such/f.png"], [], None),
    ("forces plot ext", ["forces", "{p}", "--plot", "{o}/f.xyz"], ["{o}/f.xyz"], None),
    # stats
    ("stats bins 0", ["stats", "{p}", "--bins", "0"], [], None),
    ("stats fmax -1", ["stats", "{p}", "--fmax", "-1"], [], None),
    ("stats missing", ["stats", "{d}/no-such.npz"], [], None),
    ("stats empty folder", ["stats", "{d}/empty"], [], None),
    ("stats bulk abc", ["stats", "{p}", "--bulk", "abc"], [], None),
    # layers
    ("layers n 0", ["layers", "{p}", "--layers", "0"], [], None),
    ("layers axis", ["layers", "{p}", "--axis", "z"], [], None),
    ("layers bulk nan", ["layers", "{w}", "--bulk", "nan"], [], None),
    ("layers forces", ["layers", "{p}", "--forces", "x"], [], None),
    ("layers missing", ["layers", "{d}/no-such.npz"], [], None),
    # htheorem (skipped where the subcommand does not exist)
    ("htheorem axis", ["htheorem", "{p}", "{p}", "--axis", "z", "--recursion-samples", "0"], [], None),
    ("htheorem samples -1", ["htheorem", "{p}", "{p}", "--recursion-samples", "-1"], [], None),
    ("htheorem plot ext", ["htheorem", "{p}", "{p}", "--recursion-samples", "0", "--plot", "{o}/h.txt"],
     ["{o}/h.txt"], None),
    ("htheorem missing", ["htheorem", "{d}/no-such.npz", "{p}", "--recursion-samples", "0"], [], None),
    ("htheorem layers 0", ["htheorem", "{p}", "{p}", "--layers", "0", "--recursion-samples", "0"], [], None),
    ("htheorem theory slab 0", ["htheorem", "{p}", "{p}", "--theory", "--slab", "0",
                                "--recursion-samples", "0"], [], None),
    ("htheorem theory samples 10", ["htheorem", "{p}", "{p}", "--theory", "--theory-samples", "10",
                                    "--recursion-samples", "0"], [], None),
    ("htheorem errors", ["htheorem", "{p}", "{p}", "--errors", "bootstrap", "--recursion-samples", "0"], [], None),
    ("htheorem splits 0", ["htheorem", "{p}", "{p}", "--splits", "0", "--recursion-samples", "0"], [], None),
    ("htheorem near -1", ["htheorem", "{w}", "{w}", "--near", "-1", "--recursion-samples", "0"], [], None),
    ("htheorem near nan", ["htheorem", "{w}", "{w}", "--near", "nan", "--recursion-samples", "0"], [], None),
    # criticality
    ("criticality missing", ["criticality", "{d}/no-such.npz"], [], None),
    ("criticality empty folder", ["criticality", "{d}/empty"], [], None),
    ("criticality rule", ["criticality", "{p}", "--rule", "strongest"], [], None),
    ("criticality text file", ["criticality", "{d}/file.txt"], [], None),
    ("criticality f-hi -1", ["criticality", "{p}", "--f-hi", "-1"], [], None),
    ("criticality boot -1", ["criticality", "{p}", "--boot", "-1"], [], None),
    ("criticality plot ext", ["criticality", "{p}", "--plot", "{o}/c.txt"], ["{o}/c.txt"], None),
    # recursion
    ("recursion samples 10", ["recursion", "--samples", "10", "--out", "{o}/r.npz"], ["{o}/r.npz"], None),
    ("recursion max-iter 0", ["recursion", "--max-iter", "0", "--out", "{o}/r.npz"], ["{o}/r.npz"], None),
    ("recursion theta-min 3", ["recursion", "--theta-min", "3", "--out", "{o}/r.npz"], ["{o}/r.npz"], None),
    ("recursion beta nan", ["recursion", "--beta", "nan", "0", "--out", "{o}/r.npz"], ["{o}/r.npz"], None),
    ("recursion seed -1", ["recursion", "--seed", "-1", "--out", "{o}/r.npz"], ["{o}/r.npz"], None),
    ("recursion fabric missing", ["recursion", "--fabric", "{d}/no-such.npz", "--out", "{o}/r.npz"],
     ["{o}/r.npz"], None),
    ("recursion fabric no folder", ["recursion", "--fabric", "{d}/no-such-dir", "--out", "{o}/r.npz"],
     ["{o}/r.npz"], None),
    ("recursion fabric empty folder", ["recursion", "--fabric", "{d}/empty"], [], None),
    ("recursion fabric empty matched", ["recursion", "--fabric", "{d}/empty", "--fabric-weight", "matched",
                                        "--out", "{o}/r.npz"], ["{o}/r.npz"], None),
    ("recursion fabric file and no folder", ["recursion", "--fabric", "{p}", "{d}/no-such-dir"], [], None),
    ("recursion fabric mixed", ["recursion", "--fabric", "isotropic", "{p}"], [], None),
    ("recursion init", ["recursion", "--init", "gauss"], [], None),
    ("recursion out folder", ["recursion", "--samples", "1000", "--max-iter", "1",
                              "--out", "{o}/no-such/r.npz"], [],
     None),
    ("recursion plot folder", ["recursion", "--samples", "1000", "--max-iter", "1", "--out", "{o}/r.npz",
                               "--plot", "{o}/no-such/r.png"], ["{o}/r.npz"],
     None),
    # ensemble
    ("ensemble count 0", ["ensemble", "--count", "0", "--out", "{o}/ens"], ["{o}/ens"], None),
    ("ensemble seed", ["ensemble", "--count", "1", "--seed", "3", "--out", "{o}/ens"], ["{o}/ens"], None),
    ("ensemble workers 0", ["ensemble", "--count", "1", "--workers", "0", "--out", "{o}/ens"], ["{o}/ens"], None),
    ("ensemble first-seed -1", ["ensemble", "--count", "1", "--first-seed", "-1", "--out", "{o}/ens"],
     ["{o}/ens"], None),
    ("ensemble n 1", ["ensemble", "--count", "1", "--n", "1", "--out", "{o}/ens"], ["{o}/ens"], None),
    ("ensemble out file", ["ensemble", "--count", "1", "--n", "8", "--out", "{d}/file.txt"], [], None),
    ("ensemble out parent", ["ensemble", "--count", "1", "--n", "8", "--out", "{o}/no-such/ens"], [], None),
    # demo (each refused before the report folder is made)
    ("demo count 1", ["demo", "--count", "1", "--out", "{o}/demo"], ["{o}/demo"], None),
    ("demo count 4", ["demo", "--count", "4", "--out", "{o}/demo"], ["{o}/demo"], None),
    ("demo integrator", ["demo", "--integrator", "rk4", "--out", "{o}/demo"], ["{o}/demo"], None),
    ("demo samples 10", ["demo", "--samples", "10", "--out", "{o}/demo"], ["{o}/demo"], None),
    ("demo n 1", ["demo", "--n", "1", "--out", "{o}/demo"], ["{o}/demo"], None),
    ("demo pressure 2", ["demo", "--pressure", "2", "--out", "{o}/demo"], ["{o}/demo"], None),
    ("demo workers 0", ["demo", "--workers", "0", "--out", "{o}/demo"], ["{o}/demo"], None),
    ("demo contact law", ["demo", "--contact-law", "linear", "--out", "{o}/demo"], ["{o}/demo"], None),
    ("demo out file", ["demo", "--n", "16", "--count", "2", "--out", "{d}/file.txt"], [], None),
    # refine (the output path is checked before the file is read)
    ("refine target 2", ["refine", "{p}", "--out", "{o}/o.npz", "--target", "2"], ["{o}/o.npz"], None),
    ("refine pressure -1", ["refine", "{p}", "--out", "{o}/o.npz", "--pressure", "-1"], ["{o}/o.npz"], None),
    ("refine max-iter 0", ["refine", "{p}", "--out", "{o}/o.npz", "--max-iter", "0"], ["{o}/o.npz"], None),
    ("refine out ext", ["refine", "{p}", "--out", "{o}/o.txt"], ["{o}/o.txt"], None),
    ("refine missing file", ["refine", "{d}/no-such.npz", "--out", "{o}/o.npz"], ["{o}/o.npz"], None),
    ("refine no out", ["refine", "{p}"], [], None),
    # top level
    ("unknown command", ["no-such-command"], [], None),
]


def _prepare(case_list, d, have_ht):
    """Fill the placeholders: {d} the shared input folder, {p}/{w} valid periodic / walled
    packing files there, {o} a fresh output folder per case (so no case sees another's files)."""
    out = {}
    for k, (name, args, outs, _) in enumerate(case_list):
        if args[0] == "htheorem" and not have_ht:
            continue
        o = d / f"case-{k:03d}"
        o.mkdir(exist_ok=True)

        def fill(x):
            return (x.replace("{d}", str(d)).replace("{p}", str(d / "p.npz"))
                    .replace("{w}", str(d / "w.npz")).replace("{o}", str(o)))

        out[name] = ([fill(x) for x in args], [fill(x) for x in outs], o, o)
    return out


@pytest.fixture(scope="module")
def cli_results(cli_files):
    """Every command-line case, run once through the fork server."""
    prepared = _prepare(CLI_CASES, cli_files, _htheorem_available())
    prepared["__raise__"] = (["__raise__"], [], cli_files, cli_files)
    names = list(prepared)
    results = run_cli_forked([(prepared[n][0], prepared[n][2]) for n in names], cli_files)
    return {n: (*prepared[n], r) for n, r in zip(names, results)}


def _check_case(name, args, outs, o, res):
    check_refused(res, args, outputs=outs, folder=o)
    # the case's own folder holds nothing new: no partial report, no stray file
    left = sorted(os.listdir(o))
    assert left == [], (name, left)


CLI_PARAMS = [pytest.param(name, id=name, marks=() if why is None else bug(why))
              for name, _, _, why in CLI_CASES]


@pytest.mark.parametrize("name", CLI_PARAMS)
def test_cli_bad_input(cli_results, name):
    if name not in cli_results:
        pytest.skip("hgrain htheorem is not part of this build")
    args, outs, _, o, res = cli_results[name]
    _check_case(name, args, outs, o, res)


#: a few cheap cases also run as real ``python -m hgrain`` processes (the rest with -m slow)
REAL_SAMPLE = ["pack n -5", "forces text file", "layers axis", "unknown command"]


@pytest.mark.parametrize("name", [n for n in REAL_SAMPLE])
def test_cli_real_subprocess(cli_files, tmp_path, name):
    case = next(c for c in CLI_CASES if c[0] == name)
    prepared = _prepare([case], tmp_path, _htheorem_available() if case[1][0] == "htheorem" else True)
    if name not in prepared:
        pytest.skip("hgrain htheorem is not part of this build")
    _run_prepared(name, prepared, cli_files, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name", CLI_PARAMS)
def test_cli_bad_input_real_subprocess(cli_files, tmp_path, name):
    """The whole table as real processes (opt-in: ~1 s each)."""
    case = next(c for c in CLI_CASES if c[0] == name)
    if case[1][0] == "htheorem" and not _htheorem_available():
        pytest.skip("hgrain htheorem is not part of this build")
    _run_prepared(name, _prepare([case], tmp_path, True), cli_files, tmp_path)


def _run_prepared(name, prepared, cli_files, tmp_path):
    """Run one prepared case as a real process in tmp_path, with the fixture files beside it."""
    for f in ("p.npz", "w.npz"):
        os.link(cli_files / f, tmp_path / f)
    (tmp_path / "empty").mkdir()
    (tmp_path / "file.txt").write_text("not a folder\n")
    args, outs, cwd, o = prepared[name]
    _check_case(name, args, outs, o, run_cli(args, cwd))


def test_fork_driver_sees_tracebacks(cli_results):
    """The fork server reports an exception escaping the command as a traceback with status 1,
    like a real process (else the command-line checks above could not fail)."""
    res = cli_results["__raise__"][-1]
    assert res.returncode == 1 and "Traceback" in res.stderr and "ZeroDivisionError" in res.stderr
    with pytest.raises(AssertionError):
        check_refused(res, ["__raise__"])


def test_cli_case_count():
    assert len(CLI_CASES) >= 75
    assert {a[0] for _, a, _, _ in CLI_CASES} >= {"pack", "forces", "stats", "layers", "htheorem",
                                                  "recursion", "ensemble", "demo",
                                                  "criticality"}


# the Newton polisher's cases above call it through this name (resolved when a case runs)
from packing import newton  # noqa: E402
