"""Force distribution P(f) from plain arrays of contact forces (docs/physics.md §11:
force statistics P(f); the paper's Fig. z4compare plots it semilog against the theory).

The population (Z = 4 grains only, the bulk region, a hemisphere) is chosen by the caller with a
boolean ``mask``; this module only histograms.  Empty bins have counts 0, density 0 and error 0
(never NaN); empty input is an InputError.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stats import _validate as V


@dataclass(frozen=True)
class ForceDistribution:
    """Histogram estimate of P(f).

    Attributes
    ----------
    edges : ndarray, shape (bins + 1,)
        Bin edges, in units of ``scale`` (i.e. of f/⟨f⟩ for ``normalize="mean"``).
    centres : ndarray, shape (bins,)
        Bin centres (arithmetic; geometric for log bins).
    density : ndarray, shape (bins,)
        counts / (n · width): P(f) per unit of the normalised force; it integrates to the
        fraction of the n forces that fall inside the bins.
    density_err : ndarray, shape (bins,)
        Poisson error √counts / (n · width) (0 for an empty bin: use ``counts`` to spot them).
    counts : ndarray of int64, shape (bins,)
    n : int
        Forces in the population (after the mask), inside the bins or not.
    n_outside : int
        Forces outside the bin range (and, for log bins, forces equal to 0).
    mean : float
        ⟨f⟩ of the population in the input force unit.
    ratio : float
        ⟨f²⟩/⟨f⟩² (2 for an exponential P(f)).
    scale : float
        The unit of ``edges``: ⟨f⟩ for ``normalize="mean"``, 1 for ``"none"``.
    normalize : str
    log : bool
        Logarithmically spaced bins.
    """

    edges: np.ndarray
    centres: np.ndarray
    density: np.ndarray
    density_err: np.ndarray
    counts: np.ndarray
    n: int
    n_outside: int
    mean: float
    ratio: float
    scale: float
    normalize: str
    log: bool


def force_distribution(forces, *, normalize="mean", bins=50, log=False, range=None,
                       mask=None) -> ForceDistribution:
    """Histogram P(f) of contact forces with Poisson error bars.

    Parameters
    ----------
    forces : array_like, shape (n,)
        Contact force magnitudes (force units), >= 0.
    normalize : {"mean", "none"}
        Histogram f/⟨f⟩ (default) or f itself.
    bins : int or array_like
        Number of bins, or the bin edges (increasing, in the normalised unit).
    log : bool
        Logarithmically spaced bins (with an int ``bins``); the density stays per unit force, so
        it plots as P(f) on log axes.  Forces equal to 0 cannot be placed and count in
        ``n_outside``.
    range : (float, float), optional
        (low, high) of the bins for an int ``bins``, in the normalised unit; default (0, max) for
        linear and (min positive, max) for log bins.
    mask : array_like of bool, shape (n,), optional
        The population to histogram (e.g. Z = 4 grains in the bulk).

    Returns
    -------
    ForceDistribution
    """
    f = V.array("forces", forces, shape=(None,))
    V.nonnegative("forces", f)
    sel = V.mask("mask", mask, f.shape[0])
    f = f[sel]
    V.choice("normalize", normalize, ("mean", "none"))
    if f.size == 0:
        raise V.InputError("forces must not be empty (after the mask): no distribution to estimate")
    mean = float(f.mean())
    if not mean > 0:
        raise V.InputError("forces must not all be 0: ⟨f⟩ = 0 gives no distribution")
    ratio = float(np.mean((f / mean) ** 2))      # no under/overflow of f² or ⟨f⟩²
    scale = mean if normalize == "mean" else 1.0
    x = f / scale
    if isinstance(bins, (int, np.integer)) and not isinstance(bins, bool):
        nb = V.integer("bins", bins, minimum=1)
        if range is not None:
            try:
                lo, hi = (float(v) for v in range)
            except (TypeError, ValueError):
                raise V.InputError(f"range must be a pair (low, high), got {range!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise V.InputError(f"range must be finite with high > low, got {range!r}")
            if log and not lo > 0:
                raise V.InputError(f"range must have low > 0 for log bins, got {range!r}")
        elif log:
            pos = x[x > 0]
            lo, hi = float(pos.min()), float(pos.max())
            if hi <= lo * 1.0000001:  # equal, or too close to split: ulps apart gave 0-width bins
                hi = lo * 1.0000001 + 1e-300
        else:
            lo, hi = 0.0, float(x.max())
        edges = np.geomspace(lo, hi, nb + 1) if log else np.linspace(lo, hi, nb + 1)
        if log:
            edges[0], edges[-1] = lo, hi        # geomspace rounding must not drop the extremes
    else:
        if log:
            raise V.InputError("log=True needs an int number of bins (give geometric edges "
                               "directly with log=False)")
        if range is not None:
            raise V.InputError("range is only used with an int number of bins")
        edges = V.array("bins", bins, shape=(None,))
        if edges.size < 2 or not np.all(np.diff(edges) > 0):
            raise V.InputError(f"bins must be increasing edges (at least 2), got {edges.tolist()}")
    counts, _ = np.histogram(x, bins=edges)
    counts = counts.astype(np.int64)
    width = np.diff(edges)
    n = int(f.size)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        density = counts / (n * width)
        err = np.sqrt(counts) / (n * width)
    if not (np.all(np.isfinite(density)) and np.all(np.isfinite(err))):
        i = int(np.flatnonzero(~np.isfinite(density) | ~np.isfinite(err))[0])
        raise V.InputError(f"bin {i} is too narrow for floating point (width {width[i]!r}); "
                           f"give range= or explicit bins")
    centres = np.sqrt(edges[:-1] * edges[1:]) if log else 0.5 * (edges[:-1] + edges[1:])
    return ForceDistribution(edges, centres, density, err, counts, n, n - int(counts.sum()),
                             mean, ratio, scale, normalize, bool(log))
