"""Pictures of force networks (matplotlib imported lazily, here only; Agg backend)."""

from __future__ import annotations

import numpy as np

from forces.network import forces_for, network_arg


def draw_force_chains(network, forces=None, ax=None, *, max_width=4.0, title=None):
    """Draw the disks and the force chains of a network.

    Disks of the backbone are light blue, rattlers grey; each backbone contact is a line from
    the centre of i to the centre of (the image of) j, or to the wall, with line width
    proportional to its force (``max_width`` points for the largest).  Lines of periodic contacts
    that cross the box edge are drawn from both ends, so the picture tiles.

    Parameters
    ----------
    network : ContactNetwork
    forces : ForceSolution or ndarray (m,) or (N_c,), optional
        Default: the network's contact-law forces.
    ax : matplotlib Axes, optional
    max_width : float
        Line width of the largest force, points.

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection, LineCollection

    net = network_arg(network)
    f = net.force if forces is None else forces_for(net, forces)
    Lx, Ly = net.box
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6 * Ly / Lx))
    colors = np.where(net.rattler, "0.8", "#cfe0f3")
    d = 2 * net.radii
    ax.add_collection(EllipseCollection(d, d, np.zeros(net.n), units="xy",
                                        offsets=net.positions, offset_transform=ax.transData,
                                        facecolors=colors, edgecolors="0.4", linewidths=0.2))
    bc = net.backbone_contacts
    fc = np.clip(f[bc], 0.0, None)
    fmax = float(fc.max()) if fc.size and fc.max() > 0 else 1.0
    xa = net.positions[net.i[bc]]
    seg = [np.stack([xa, xa + net.branch[bc]], axis=1)]
    width = [max_width * fc / fmax]
    pair = net.j[bc] >= 0
    crosses = pair & np.any(net.shift[bc] != 0, axis=1)
    if np.any(crosses):  # the same contact seen from the image of i, next to j
        xb = net.positions[net.j[bc][crosses]]
        seg.append(np.stack([xb, xb - net.branch[bc][crosses]], axis=1))
        width.append(max_width * fc[crosses] / fmax)
    ax.add_collection(LineCollection(np.concatenate(seg), linewidths=np.concatenate(width),
                                     colors="crimson", capstyle="round"))
    walls = net.boundary == "walls"
    ax.plot([0, Lx, Lx, 0, 0], [0, 0, Ly, Ly, 0], color="k", lw=1.5 if walls else 0.5,
            ls="-" if walls else "--")
    ax.set_xlim(-0.05 * Lx, 1.05 * Lx)
    ax.set_ylim(-0.05 * Ly, 1.05 * Ly)
    ax.set_aspect("equal")
    ax.set_title(title or f"N={net.n}, N′={net.n_backbone}, N_c={net.n_contacts}, "
                 f"rattlers={net.n_rattlers} (grey); width ∝ f")
    return ax
