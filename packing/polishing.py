"""The Newton hook of ``jam(newton=True)``: when and from which tolerances a FIRE minimisation's
state is polished by :func:`packing.newton.polish_state` (docs/physics.md §3, "Newton
polishing"); :func:`packing.protocols._fire` calls it between kernel chunks.
"""

from __future__ import annotations

import dataclasses

from packing._kernels_fire import _ratio
from packing.law import force_exponents
from packing.validation import pressure_pair

#: Newton polishing (jam(newton=True)): FIRE stops at these looser tolerances, then
#: packing.newton.polish_state takes the state to the stage's own ftol and ptol
NEWTON_FTOL = 1e-5
NEWTON_PTOL = 1e-2


@dataclasses.dataclass(frozen=True)
class _NewtonPlan:
    """Where and from which tolerances the Newton polisher runs (internal)."""

    ftol: float = NEWTON_FTOL
    ptol: float = NEWTON_PTOL


class _Polisher:
    """The Newton hook of one FIRE minimisation (internal; see
    :func:`packing.protocols._fire_polished`).

    After each kernel chunk, :meth:`ready` says whether FIRE's state has reached the plan's loose
    tolerances (and, after a failed try, a residual ``NEWTON_RETRY`` times lower than at that
    try); :meth:`run` polishes a copy of the state.  FIRE's own state is never touched, so where
    every try fails the minimisation is bitwise the one without the hook.
    """

    def __init__(self, *, plan, periodic, scale_mode, pressure, ftol, ptol, scene):
        self.plan = plan
        alpha, kexp = force_exponents(scene.contact_law)
        self.kw = dict(periodic=periodic, scale_mode=scale_mode, pressure=pressure, ftol=ftol,
                       ptol=ptol, alpha=alpha, kexp=kexp, gravity=scene.gravity)
        self.mode = scale_mode
        self.periodic = periodic
        self.gate = 1.0  # residual (relative to the plan's ftol) a try needs
        self.tried = []

    def ready(self, out, L):
        if len(self.tried) >= NEWTON_TRIES:
            return False
        kw = self.kw
        ftol = max(kw["ftol"], self.plan.ftol) * self.gate
        ptol = max(kw["ptol"], self.plan.ptol)
        px, py = pressure_pair("pressure", kw["pressure"])
        return _ratio(out, self.mode, self.periodic, px, py, ftol, ptol, 0.0, 1) <= 1.0

    def run(self, s, L, rad):
        from packing.newton import polish_state

        res = polish_state(s, L, rad, **self.kw)
        self.tried.append(res)
        if not res.converged:
            self.gate = min(self.gate, res.ratios[0] * self.kw["ftol"] / self.plan.ftol) \
                / NEWTON_RETRY
        return res


#: a failed polish is tried again once FIRE's residual is this many times lower, at most
#: NEWTON_TRIES tries per minimisation
NEWTON_RETRY = 10.0
NEWTON_TRIES = 3
