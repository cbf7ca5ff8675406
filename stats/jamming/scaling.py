"""Pressure and size dependence near jamming: Δz and φ of ensembles against p and pN²
(docs/physics.md §4, §11).

* Δz = z − z_iso = 2(N_c − N_iso)/N′ (N_iso = 2(N′ − 1) + 1 periodic, 2N′ + 1 with walls;
  docs/physics.md §4).  Goodrich, Liu, Nagel, PRL 109, 095704 (2012): for pN² ≫ 1,
  Δz = A p^½; for pN² ≲ 1 a finite packing sits at the isostatic count, and N·Δz is a
  function of pN² alone — the curves of different N collapse.
* φ − φ_J ∝ p^(1/(α−1)) for the contact law U ∝ δ^α (α = 2 harmonic: φ linear in p;
  α = 5/2 Hertz: p^(2/3)); φ_J is the intercept, per system size.

Each ensemble is reduced to an :class:`EnsembleState` (no force solve: the contact count is the
packing's own); :func:`pressure_scaling` fits the laws over a list of them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from packing.law import LAW_EXPONENT
from stats import _validate as V
from stats.jamming.exponents import Criticality, _packings
from stats.jamming.sample import PackingSample

#: exponent α of U ∝ δ^α of each contact law (packing.law.LAW_EXPONENT)
LAW_ALPHA = LAW_EXPONENT


@dataclasses.dataclass(frozen=True)
class EnsembleState:
    """Mean state of an ensemble of packings at one (N, p).

    Attributes
    ----------
    n : int
        Disks per packing.
    n_packings, n_skipped : int
        Packings used, and left out (not converged, or fewer contacts than N_iso).
    pressure, pressure_sem : float
        Mean virial pressure and its standard error.
    phi, phi_sem : float
        Mean packing fraction and its standard error.
    dz, dz_sem : float
        Mean Δz = 2(N_c − N_iso)/N′ and its standard error.
    excess : float
        Mean N_c − N_iso.
    contact_law, boundary : str
    """

    n: int
    n_packings: int
    n_skipped: int
    pressure: float
    pressure_sem: float
    phi: float
    phi_sem: float
    dz: float
    dz_sem: float
    excess: float
    contact_law: str
    boundary: str

    def summary(self) -> dict:
        return dataclasses.asdict(self)


def _mean_sem(x):
    x = np.asarray(x, dtype=float)
    sem = float(np.std(x, ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan
    return float(x.mean()), sem


def _rows_state(rows, n_skipped):
    if not rows:
        raise V.InputError(f"no usable packing in the ensemble ({n_skipped} left out: not "
                           f"converged or not rigid)")
    ns = sorted({r[0] for r in rows})
    if len(ns) != 1:
        raise V.InputError(f"an ensemble must hold one system size, got N = {ns}")
    laws = sorted({r[5] for r in rows})
    if len(laws) != 1:
        raise V.InputError(f"an ensemble must hold one contact law, got {laws}")
    p, ps = _mean_sem([r[1] for r in rows])
    ph, phs = _mean_sem([r[2] for r in rows])
    dz, dzs = _mean_sem([r[3] for r in rows])
    return EnsembleState(n=ns[0], n_packings=len(rows), n_skipped=n_skipped, pressure=p,
                         pressure_sem=ps, phi=ph, phi_sem=phs, dz=dz, dz_sem=dzs,
                         excess=float(np.mean([r[4] for r in rows])), contact_law=laws[0],
                         boundary=rows[0][6])


def ensemble_state(packings) -> EnsembleState:
    """Mean p, φ and Δz of an ensemble (converged packings with N_c >= N_iso only).

    Parameters
    ----------
    packings : path, iterable of paths, of ``packing.Packing``, of
        :class:`stats.jamming.sample.PackingSample`, or a
        :class:`stats.jamming.exponents.Criticality` (its samples)

    Returns
    -------
    EnsembleState
    """
    skipped = 0
    if isinstance(packings, Criticality):
        skipped = packings.n_skipped
        packings = packings.samples
    rows = []
    for p in _packings(packings):
        if isinstance(p, PackingSample):
            rows.append((p.n, p.pressure, p.phi, p.dz, p.excess, p.contact_law, p.boundary))
        elif not p.converged or p.excess < 0:
            skipped += 1
        else:
            rows.append((p.n, float(p.pressure), float(p.phi), 2.0 * p.excess / p.n_backbone,
                         p.excess, p.contact_law, p.boundary))
    return _rows_state(rows, skipped)


@dataclasses.dataclass(frozen=True)
class PressureScaling:
    """Δz and φ of several ensembles against p, N and pN².

    Attributes
    ----------
    n, pressure, phi, phi_sem, dz, dz_sem : ndarray, shape (k,)
        One entry per ensemble, sorted by (N, p).
    pn2 : ndarray, shape (k,)
        The scaling variable p·N².
    n_dz : ndarray, shape (k,)
        N·Δz (the collapsed ordinate), with ``n_dz_sem``.
    n_dz_sem : ndarray, shape (k,)
    fit : ndarray of bool, shape (k,)
        Ensembles in the p^½ regime used for the fits: pN² >= ``pn2_min`` and Δz > 0.
    pn2_min : float
    exponent, exponent_se : float
        Free fit Δz ∝ p^a over ``fit`` (least squares of ln Δz on ln p weighted by
        (Δz/sem)²; the error from the weighted residuals; NaN with fewer than 2 pressures).
    prefactor, prefactor_se : float
        A of Δz = A p^½ over ``fit`` (weighted mean of Δz/√p).
    sizes : ndarray of int64, shape (s,)
        The distinct N.
    phi_j, phi_j_se, phi_slope : ndarray, shape (s,)
        φ = φ_J + b p^(1/(α−1)) fitted per N over all its ensembles (NaN with fewer than 2
        pressures); ``phi_slope`` is b.
    phi_exponent : float
        1/(α−1) of the contact law.
    """

    n: np.ndarray
    pressure: np.ndarray
    phi: np.ndarray
    phi_sem: np.ndarray
    dz: np.ndarray
    dz_sem: np.ndarray
    pn2: np.ndarray
    n_dz: np.ndarray
    n_dz_sem: np.ndarray
    fit: np.ndarray
    pn2_min: float
    exponent: float
    exponent_se: float
    prefactor: float
    prefactor_se: float
    sizes: np.ndarray
    phi_j: np.ndarray
    phi_j_se: np.ndarray
    phi_slope: np.ndarray
    phi_exponent: float

    def summary(self) -> dict:
        return dict(rows=[dict(n=int(n), pressure=p, pn2=x, dz=d, dz_sem=e, n_dz=nd, phi=f,
                               fit=bool(k))
                          for n, p, x, d, e, nd, f, k in zip(
                              self.n, self.pressure, self.pn2, self.dz, self.dz_sem,
                              self.n_dz, self.phi, self.fit)],
                    pn2_min=self.pn2_min, exponent=self.exponent,
                    exponent_se=self.exponent_se, prefactor=self.prefactor,
                    prefactor_se=self.prefactor_se,
                    phi_j={int(n): [j, e] for n, j, e in zip(self.sizes, self.phi_j,
                                                               self.phi_j_se)},
                    phi_exponent=self.phi_exponent)


def _weights(sem):
    """1/sem² with a floor: an ensemble of identical packings (sem 0 or NaN) gets the largest
    finite weight of the others instead of an infinite one."""
    sem = np.asarray(sem, dtype=float)
    w = np.where(np.isfinite(sem) & (sem > 0), 1.0 / np.maximum(sem, 1e-300) ** 2, np.nan)
    top = np.nanmax(w) if np.any(np.isfinite(w)) else 1.0
    return np.where(np.isfinite(w), w, top)


def pressure_scaling(ensembles, *, pn2_min=10.0) -> PressureScaling:
    """Δz against p (p^½ law, prefactor), N·Δz against pN², and φ against p.

    Parameters
    ----------
    ensembles : sequence of EnsembleState, Criticality, or anything :func:`ensemble_state`
        takes (one entry per (N, p) ensemble), at least 1; one contact law throughout.
    pn2_min : float
        The p^½ fits use the ensembles with pN² >= pn2_min (default 10: well inside the
        large-pN² regime of Goodrich et al. 2012, whose crossover is at pN² ~ 1).

    Returns
    -------
    PressureScaling
    """
    pn2_min = V.real("pn2_min", pn2_min, positive=True)
    if isinstance(ensembles, (str, bytes, EnsembleState, Criticality)):
        ensembles = [ensembles]
    try:
        items = list(ensembles)
    except TypeError:
        raise V.InputError(f"ensembles must be a sequence, got {type(ensembles).__name__}") \
            from None
    if not items:
        raise V.InputError("ensembles must hold at least one ensemble, got none")
    st = [e if isinstance(e, EnsembleState) else ensemble_state(e) for e in items]
    laws = sorted({s.contact_law for s in st})
    if len(laws) != 1:
        raise V.InputError(f"ensembles must share one contact law, got {laws}")
    st.sort(key=lambda s: (s.n, s.pressure))
    col = {k: np.array([getattr(s, k) for s in st], dtype=float)
           for k in ("pressure", "phi", "phi_sem", "dz", "dz_sem")}
    n = np.array([s.n for s in st], dtype=np.int64)
    pn2 = col["pressure"] * n.astype(float) ** 2
    fit = (pn2 >= pn2_min) & (col["dz"] > 0)
    exponent = exponent_se = prefactor = prefactor_se = math.nan
    if np.any(fit):
        d, e, p = col["dz"][fit], col["dz_sem"][fit], col["pressure"][fit]
        w = _weights(e)
        q = d / np.sqrt(p)
        wq = w * p                                    # sem of Δz/√p is sem/√p
        prefactor = float(np.sum(wq * q) / np.sum(wq))
        prefactor_se = float(1.0 / math.sqrt(np.sum(wq)))
        if np.unique(p).size >= 2:
            wl = w * d * d                            # sem of ln Δz is sem/Δz
            X = np.column_stack([np.ones(p.size), np.log(p)])
            A = X.T @ (wl[:, None] * X)
            beta = np.linalg.solve(A, X.T @ (wl * np.log(d)))
            exponent = float(beta[1])
            if p.size > 2:
                res = np.log(d) - X @ beta
                s2 = float(np.sum(wl * res ** 2) / (p.size - 2))
                exponent_se = float(math.sqrt(max(s2, 1e-300) * np.linalg.inv(A)[1, 1]))
    phi_exp = 1.0 / (LAW_ALPHA[laws[0]] - 1.0)
    sizes = np.unique(n)
    pj, pje, pb = (np.full(sizes.size, math.nan) for _ in range(3))
    for k, size in enumerate(sizes):
        sel = n == size
        x = col["pressure"][sel] ** phi_exp
        if np.unique(x).size < 2:
            continue
        X = np.column_stack([np.ones(x.size), x])
        w = _weights(col["phi_sem"][sel])
        A = X.T @ (w[:, None] * X)
        beta = np.linalg.solve(A, X.T @ (w * col["phi"][sel]))
        pj[k], pb[k] = beta
        pje[k] = math.sqrt(np.linalg.inv(A)[0, 0])
    out = dict(n=n, pressure=col["pressure"], phi=col["phi"], phi_sem=col["phi_sem"],
               dz=col["dz"], dz_sem=col["dz_sem"], pn2=pn2, n_dz=n * col["dz"],
               n_dz_sem=n * col["dz_sem"], fit=fit, sizes=sizes, phi_j=pj, phi_j_se=pje,
               phi_slope=pb)
    for a in out.values():
        a.setflags(write=False)
    return PressureScaling(**out, pn2_min=pn2_min, exponent=exponent, exponent_se=exponent_se,
                           prefactor=prefactor, prefactor_se=prefactor_se,
                           phi_exponent=phi_exp)
