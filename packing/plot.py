"""Pictures of packings (matplotlib imported lazily, here only)."""

from __future__ import annotations

import numpy as np


def draw_packing(p, ax=None, *, show_rattlers=True, contacts=False, title=None):
    """Draw the disks of packing ``p`` (backbone blue, rattlers grey) and the box.

    With ``contacts=True`` the backbone contact network is drawn on top.
    Returns the matplotlib Axes.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection, LineCollection

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6 * p.box.Ly / p.box.Lx))
    c = p.contacts
    colors = np.where(c.rattler, "0.75", "#4a7ab5") if show_rattlers else "#4a7ab5"
    d = 2 * p.radii
    coll = EllipseCollection(d, d, np.zeros(p.n), units="xy", offsets=p.positions,
                             offset_transform=ax.transData, facecolors=colors,
                             edgecolors="k", linewidths=0.2)
    ax.add_collection(coll)
    if contacts:
        sel = c.backbone & (c.b >= 0)
        xa = p.positions[c.a[sel]]
        seg = np.stack([xa, xa + c.normal[sel] * c.distance[sel, None]], axis=1)
        ax.add_collection(LineCollection(seg, colors="crimson", linewidths=0.6))
    ax.plot([0, p.box.Lx, p.box.Lx, 0, 0], [0, 0, p.box.Ly, p.box.Ly, 0],
            color="k", lw=1.5 if p.boundary == "walls" else 0.5,
            ls="-" if p.boundary == "walls" else "--")
    ax.set_xlim(-0.05 * p.box.Lx, 1.05 * p.box.Lx)
    ax.set_ylim(-0.05 * p.box.Ly, 1.05 * p.box.Ly)
    ax.set_aspect("equal")
    ax.set_title(title or f"N={p.n}, φ={p.phi:.4f}, p={p.pressure:.2e}, "
                 f"rattlers={p.n_rattlers}, excess={p.excess}")
    return ax
