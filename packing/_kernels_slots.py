"""Index and status constants shared by the ``packing`` kernels (:mod:`packing._kernels`).

Status codes of :func:`packing._kernels_fire.fire_run`, the slots of its integer and float
parameter/state arrays (``ipar``, ``fpar``, ``istate``, ``fstate``) and of the ``out`` array of
force sums, and the fixed group and chunk counts that keep every sum thread-count independent.
numba freezes these module-level integers into the compiled kernels as constants.
"""

from __future__ import annotations

#: most slabs of the race-free pair grouping (group_pairs); most chunks of disks for the
#: particle passes (n_chunks).  Both are independent of the thread count (packing/jit.py).
N_SLAB_MAX = 16
N_CHUNK = 16

# FIRE status codes (returned by fire_run)
CONVERGED = 0
CHUNK_DONE = 1
MAX_STEPS = 2
STAGNATED = 3
NONFINITE = 4
UPHILL = 5
NL_OVERFLOW = 6
UNJAMMED = 7

# integer parameter slots (ipar)
IP_PERIODIC, IP_SCALE_MODE, IP_NDELAY, IP_MAX_STEPS, IP_STALL, IP_NPNEG_MAX, IP_CHUNK, \
    IP_GRAVITY, IP_PARALLEL, IP_VERLET = range(10)
N_IPAR = 10
# float parameter slots (fpar)
# FP_PT is the target p_t, or σ_xx with two pistons; FP_PTY is σ_yy (= FP_PT when isotropic)
FP_PT, FP_ALPHA_LAW, FP_G, FP_FTOL, FP_PTOL, FP_DT0, FP_DTMAX, FP_DTMIN, FP_FINC, FP_FDEC, \
    FP_ASTART, FP_FALPHA, FP_DMAX, FP_SKIN, FP_MASS, FP_UNJAM, FP_LAW_SCALED, FP_PTY = range(18)
N_FPAR = 18
# integer state slots (istate)
IS_STEP, IS_NPOS, IS_NNEG, IS_LAST_IMPROVE, IS_NL_COUNT, IS_REBUILDS = range(6)
N_ISTATE = 6
# float state slots (fstate)
FS_DT, FS_ALPHA, FS_MARK, FS_HMARK = range(4)
N_FSTATE = 4
# output slots (out)
O_U, O_P, O_FMAX, O_FBAR, O_NC, O_WXX, O_WYY, O_WXY, O_WL, O_WR, O_WB, O_WT, O_PX, O_PY, \
    O_GY, O_RATIO = range(16)
N_OUT = 16
