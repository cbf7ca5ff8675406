"""Jamming criticality from packings: bucklers, small forces, gaps, and the pressure and size
dependence of Δz and φ (docs/physics.md §4, §11).

Mean-field theory of jamming, confirmed down to d = 2 once localized buckling excitations are
separated (Charbonneau, Corwin, Parisi, Zamponi, PRL 114, 125504 (2015); Lerner, Düring, Wyart,
Soft Matter 9, 8252 (2013)), predicts near jamming

* extended forces: P(f) ~ f^θ_e, cumulative F(f) ~ f^(1+θ_e), θ_e = 0.42311;
* localized forces (the weak contact of a buckler): F(f) ~ f^(1+θ_ℓ), θ_ℓ = 0.17462;
* gaps h = d/σ − 1 of nearly touching pairs: g(h) ~ h^−γ, cumulative Z(h) ~ h^(1−γ),
  γ = 0.41269;

tied by γ = 1/(2 + θ_e) and θ_ℓ = 1 − 2γ.  Here σ = r_i + r_j is the sum of the two *radii*.

Forces are those of :func:`forces.solve_forces` (balanced on every backbone disk to rounding),
in units of the packing's mean backbone force ⟨f⟩.  Exponents are fitted by
:func:`stats.jamming.powerlaw.power_law_fit` (maximum likelihood in a window chosen by a fixed rule,
bootstrap over packings); its docstring states the rule.

Pressure and size dependence: Δz = z − z_iso = 2(N_c − N_iso)/N′ against p, the p^½ law for
pN² ≫ 1 and the collapse of N·Δz against pN² (Goodrich, Liu, Nagel, PRL 109, 095704 (2012)),
and φ against p (φ − φ_J ∝ p^(1/(α−1)) for the contact law U ∝ δ^α).

The measurements of one packing are in :mod:`stats.jamming.sample`.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from stats import _validate as V
from stats.jamming.sample import RULES, PackingSample, packing_sample, precision_floors
from stats.jamming.powerlaw import PowerLawFit, cumulative, power_law_fit

#: mean-field exponents (Charbonneau et al. 2015, quoting the infinite-d solution)
THETA_E = 0.42311
THETA_L = 0.17462
GAMMA = 0.41269


# --------------------------------------------------------------------------- ensembles ----
def _packings(packings):
    """Packings or :class:`PackingSample` objects, from paths (:func:`packing.iter_items`) or
    an iterable of them."""
    from packing import Packing, iter_items

    for p in iter_items(packings):
        if not isinstance(p, (Packing, PackingSample)):
            raise V.InputError(f"each item must be a packing file or folder, a packing.Packing "
                               f"or a stats.jamming.PackingSample, got {type(p).__name__}")
        yield p


@dataclasses.dataclass(frozen=True)
class Criticality:
    """Small-force and gap exponents of an ensemble (see :func:`criticality`).

    Attributes
    ----------
    extended, localized : PowerLawFit
        Fits of F(f) ~ f^(1+θ) of the extended and localized forces (f in units of ⟨f⟩).
    gaps : PowerLawFit
        Fit of Z(h) ~ h^(1−γ).
    samples : tuple of PackingSample
        The packings used (their forces and gaps), in input order.
    n_skipped : int
        Packings left out: not converged, fewer contacts than the isostatic count, or a
        backbone the force solve found not rigid.
    force_floor, gap_floor : float
        Precision floors the windows respected: ``floor_factor`` × the largest force error of
        any packing (:attr:`PackingSample.precision`), and ``floor_factor`` × the largest mean
        overlap δ/σ (a gap smaller than the compression is not a hard-disk gap).
    options : dict
        The arguments of the fit (windows, floors, bootstrap).
    seconds : float
    """

    extended: PowerLawFit
    localized: PowerLawFit
    gaps: PowerLawFit
    samples: tuple
    n_skipped: int
    force_floor: float
    gap_floor: float
    options: dict
    seconds: float

    @property
    def theta_e(self) -> float:
        return self.extended.alpha - 1.0

    @property
    def theta_e_ci(self) -> tuple:
        return tuple(a - 1.0 for a in self.extended.alpha_ci)

    @property
    def theta_l(self) -> float:
        return self.localized.alpha - 1.0

    @property
    def theta_l_ci(self) -> tuple:
        return tuple(a - 1.0 for a in self.localized.alpha_ci)

    @property
    def gamma(self) -> float:
        return 1.0 - self.gaps.alpha

    @property
    def gamma_ci(self) -> tuple:
        lo, hi = self.gaps.alpha_ci
        return (1.0 - hi, 1.0 - lo)

    def cdf(self, kind):
        """(x, F) of the pooled cumulative distribution: ``kind`` "extended" or "localized"
        (fraction of the population with f/⟨f⟩ <= x), or "gaps" (Z(h): mean number of gaps
        <= h per backbone disk)."""
        V.choice("kind", kind, ("extended", "localized", "gaps"))
        x = np.concatenate([getattr(s, kind) for s in self.samples])
        if kind == "gaps":
            return cumulative(x, scale=0.5 * sum(s.n_backbone for s in self.samples))
        return cumulative(x)

    def summary(self) -> dict:
        s = self.samples
        return dict(
            theta_e=self.theta_e, theta_e_ci=list(self.theta_e_ci),
            theta_e_window=[self.extended.x_lo, self.extended.x_hi],
            theta_l=self.theta_l, theta_l_ci=list(self.theta_l_ci),
            theta_l_window=[self.localized.x_lo, self.localized.x_hi],
            gamma=self.gamma, gamma_ci=list(self.gamma_ci),
            gamma_window=[self.gaps.x_lo, self.gaps.x_hi],
            theory=dict(theta_e=THETA_E, theta_l=THETA_L, gamma=GAMMA),
            n_packings=len(s), n_skipped=self.n_skipped,
            n_extended=int(sum(x.extended.size for x in s)),
            n_localized=int(sum(x.localized.size for x in s)),
            n_gaps=int(sum(x.gaps.size for x in s)),
            n_window=dict(extended=self.extended.n_window, localized=self.localized.n_window,
                          gaps=self.gaps.n_window),
            at_floor=dict(extended=self.extended.at_floor, localized=self.localized.at_floor,
                          gaps=self.gaps.at_floor),
            n=sorted({x.n for x in s}), pressure=float(np.mean([x.pressure for x in s])),
            phi=float(np.mean([x.phi for x in s])), dz=float(np.mean([x.dz for x in s])),
            excess_min=int(min(x.excess for x in s)),
            bucklers_per_disk=float(sum(x.n_bucklers for x in s)
                                    / sum(x.n_backbone for x in s)),
            n_mismatch=int(sum(max(x.n_mismatch, 0) for x in s)),
            residual_max=_nanmax([x.residual for x in s]),
            force_error_max=_nanmax([x.force_error for x in s]),
            force_floor=self.force_floor, gap_floor=self.gap_floor,
            min_extended=float(min(x.extended.min() for x in s if x.extended.size)),
            min_localized=float(min((x.localized.min() for x in s if x.localized.size),
                                    default=math.nan)),
            options=self.options, seconds=self.seconds)


def _nanmax(vals):
    vals = [v for v in vals if math.isfinite(v)]
    return max(vals) if vals else math.nan


def criticality(packings, *, f_hi=0.1, h_hi=0.01, h_max=0.5, rule="weakest", n_floor=10,
                per_packing=0.0, decades=2.0, floor_factor=10.0, n_boot=200, seed=0,
                progress=None) -> Criticality:
    """θ_e, θ_ℓ and γ of an ensemble of packings, with bootstrap intervals over packings.

    Parameters
    ----------
    packings : path, iterable of paths, of ``packing.Packing`` or of :class:`PackingSample`
        Files and folders of packings, packings, or samples already collected (to refit with
        other windows without solving again).  Packings that are not converged, have fewer
        contacts than the isostatic count, or whose backbone the solve finds not rigid are left
        out and counted (``n_skipped``).
    f_hi : float
        Cap: no force window reaches above this, in ⟨f⟩ (default 0.1, a decade below the
        mean).
    h_hi : float
        Cap of the gap windows (default 0.01 of σ).
    h_max : float
        Largest gap collected (for the plotted Z(h); >= h_hi).
    rule : {"weakest", "all"}
        Localized-force rule (:func:`bucklers`).
    n_floor, per_packing, decades : int, float, float
        Counting floor, optional finite-size floor (``per_group``) and the decades of the
        cumulative distribution a window spans (:func:`stats.jamming.powerlaw.power_law_fit`).
    floor_factor : float
        Precision floors: forces ``floor_factor`` × the largest force error of a packing
        (:attr:`PackingSample.precision`); gaps ``floor_factor`` × the largest mean overlap
        δ/σ of a packing.
    n_boot, seed : int
        Bootstrap resamples of the packings and their seed.
    progress : callable, optional
        Called as ``progress(k, sample)`` after each packing is solved.

    Returns
    -------
    Criticality
    """
    t0 = time.perf_counter()
    f_hi = V.real("f_hi", f_hi, positive=True)
    h_hi = V.real("h_hi", h_hi, positive=True)
    h_max = V.real("h_max", h_max, positive=True, maximum=2.0)
    if h_hi > h_max:
        raise V.InputError(f"h_hi must be <= h_max, got h_hi = {h_hi!r} > h_max = {h_max!r}")
    V.choice("rule", rule, RULES)
    floor_factor = V.real("floor_factor", floor_factor, minimum=1.0)
    # the fit options too, before any packing is solved (and named as here, not as in the fit)
    n_floor = V.integer("n_floor", n_floor, minimum=1)
    n_boot = V.integer("n_boot", n_boot, minimum=0)
    per_packing = V.real("per_packing", per_packing, nonnegative=True)
    decades, seed = V.real("decades", decades, positive=True), V.integer("seed", seed, minimum=0)
    if progress is not None:
        V.callable_arg("progress", progress)
    import forces

    samples, skipped = [], 0
    for p in _packings(packings):
        if isinstance(p, PackingSample):
            s = p
        else:
            if not p.converged or p.excess < 0:
                skipped += 1
                continue
            try:
                s = packing_sample(p, rule=rule, h_max=h_max)
            except forces.NotRigidError:
                skipped += 1
                continue
        samples.append(s)
        if progress is not None:
            progress(len(samples), s)
    if not samples:
        raise V.InputError(f"no usable packing among the inputs ({skipped} left out: not "
                           f"converged or not rigid)")
    force_floor, gap_floor = precision_floors(samples, floor_factor)
    opts = dict(n_floor=n_floor, per_group=per_packing, decades=decades, n_boot=n_boot,
                seed=seed)
    fits = {}
    for kind, hi, fl in (("extended", f_hi, force_floor), ("localized", f_hi, force_floor),
                         ("gaps", h_hi, gap_floor)):
        try:
            fits[kind] = power_law_fit([getattr(s, kind) for s in samples], hi, floor=fl,
                                       **opts)
        except V.InputError as exc:
            raise V.InputError(f"{kind}: {exc}") from None
    options = dict(f_hi=f_hi, h_hi=h_hi, h_max=h_max, rule=rule, floor_factor=floor_factor,
                   **opts)
    return Criticality(extended=fits["extended"], localized=fits["localized"],
                       gaps=fits["gaps"], samples=tuple(samples), n_skipped=skipped,
                       force_floor=force_floor, gap_floor=gap_floor, options=options,
                       seconds=time.perf_counter() - t0)
