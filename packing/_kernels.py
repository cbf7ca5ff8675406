"""numba kernels of ``packing``: neighbour lists, contact-law forces, FIRE 2.0, contacts.

Plain C-contiguous float64/int64 arrays in and out, integer status codes out, no Python objects
(docs/README.md, "Layout").  Positions are *reduced*: s in [0, 1)² (unwrapped between
neighbour-list rebuilds), real position x = s ∘ L with L = (L_x, L_y).  Sizes are *radii*.

This module is the one name the rest of hgrain uses (``from packing import _kernels as K``);
the kernels live in the modules next to it, one concept each:

* :mod:`packing._kernels_slots` -- status codes, parameter/state/output slots, group and chunk
  counts;
* :mod:`packing._kernels_nl` -- neighbour lists and the race-free pair grouping;
* :mod:`packing._kernels_forces` -- pair, wall and gravity forces under the contact law
  (docs/physics.md §2, Eq. 2.6), their sums, and :func:`evaluate`;
* :mod:`packing._kernels_fire` -- the FIRE 2.0 minimiser with box degrees of freedom;
* :mod:`packing._kernels_contacts` -- contacts and rattlers (docs/physics.md §4).

Threads: the pair loop and the particle passes of FIRE exist twice, serial and parallel, from
one source (``packing.jit.twin``).  The pair list is grouped so that concurrent groups never
touch the same disk (:func:`group_pairs`), and every sum is formed per fixed group or chunk and
then added in order, so the result is bitwise the same with any thread count.
"""

from __future__ import annotations

from packing._kernels_slots import (N_SLAB_MAX, N_CHUNK, CONVERGED, CHUNK_DONE, MAX_STEPS,
                                    STAGNATED, NONFINITE, UPHILL, NL_OVERFLOW, UNJAMMED,
                                    IP_PERIODIC, IP_SCALE_MODE, IP_NDELAY, IP_MAX_STEPS, IP_STALL,
                                    IP_NPNEG_MAX, IP_CHUNK, IP_GRAVITY, IP_PARALLEL, IP_VERLET,
                                    N_IPAR, FP_PT, FP_PTY,
                                    FP_ALPHA_LAW, FP_G, FP_FTOL, FP_PTOL, FP_DT0, FP_DTMAX,
                                    FP_DTMIN, FP_FINC, FP_FDEC, FP_ASTART, FP_FALPHA, FP_DMAX,
                                    FP_SKIN, FP_MASS, FP_UNJAM, FP_LAW_SCALED, N_FPAR, IS_STEP,
                                    IS_NPOS, IS_NNEG, IS_LAST_IMPROVE, IS_NL_COUNT, IS_REBUILDS,
                                    N_ISTATE, FS_DT, FS_ALPHA, FS_MARK, FS_HMARK, N_FSTATE, O_U,
                                    O_P, O_FMAX, O_FBAR, O_NC, O_WXX, O_WYY, O_WXY, O_WL, O_WR,
                                    O_WB, O_WT, O_PX, O_PY, O_GY, O_RATIO, N_OUT)
from packing._kernels_nl import build_neighbors, group_pairs
from packing._kernels_forces import (pair_forces, wall_forces, gravity_forces, n_chunks, all_forces,
                                     work_array, evaluate)
from packing._kernels_fire import probe_parallel, fire_run
from packing._kernels_contacts import contact_list, rattler_mask

__all__ = ["N_SLAB_MAX", "N_CHUNK", "CONVERGED", "CHUNK_DONE", "MAX_STEPS", "STAGNATED",
           "NONFINITE", "UPHILL", "NL_OVERFLOW", "UNJAMMED", "IP_PERIODIC", "IP_SCALE_MODE",
           "IP_NDELAY", "IP_MAX_STEPS", "IP_STALL", "IP_NPNEG_MAX", "IP_CHUNK", "IP_GRAVITY",
           "IP_PARALLEL", "IP_VERLET", "N_IPAR", "FP_PT", "FP_PTY", "FP_ALPHA_LAW", "FP_G",
           "FP_FTOL", "FP_PTOL", "FP_DT0",
           "FP_DTMAX", "FP_DTMIN", "FP_FINC", "FP_FDEC", "FP_ASTART", "FP_FALPHA", "FP_DMAX",
           "FP_SKIN", "FP_MASS", "FP_UNJAM", "FP_LAW_SCALED", "N_FPAR", "IS_STEP", "IS_NPOS",
           "IS_NNEG", "IS_LAST_IMPROVE", "IS_NL_COUNT", "IS_REBUILDS", "N_ISTATE", "FS_DT",
           "FS_ALPHA", "FS_MARK", "FS_HMARK", "N_FSTATE", "O_U", "O_P", "O_FMAX", "O_FBAR", "O_NC",
           "O_WXX", "O_WYY", "O_WXY", "O_WL", "O_WR", "O_WB", "O_WT", "O_PX", "O_PY", "O_GY",
           "O_RATIO", "N_OUT", "build_neighbors", "group_pairs", "pair_forces", "wall_forces",
           "gravity_forces", "n_chunks", "all_forces", "work_array", "probe_parallel", "fire_run",
           "evaluate", "contact_list", "rattler_mask"]
