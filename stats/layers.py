"""Layers and the conserved load (docs/physics.md §7, (7.1)–(7.6); paper Sec. II A).

A layer j is the line x = x_j across the box, perpendicular to the translation axis (``axis="x"``;
``"y"``: y = y_j).  Its grains S_j are the backbone disks the line intersects, (7.1), and its load
W_j the x-force they exert on the bodies wholly beyond the line, decided per periodic image,
(7.2).  At force balance W_j is the same for every line, exactly: σ_xx L_y in a periodic box, the
right-wall load with walls, (7.3), and under gravity the top-wall load plus the weight of the
backbone disks wholly above, (7.6); with a residual it changes between two lines by at most the
net x-force of the disks between them, (7.4).  :func:`layer_loads` returns W_j with its expected
value and deviation, and the hemisphere samples of each layer; :func:`cut_load` computes the same
load independently from the contacts whose edge (or centre) segment crosses the line.  Boxes
shorter than 2 max r + max |r_x| are refused (there the per-image rule cannot hold).

Hemispheres: the contact ends of S_j grains with cos θ > 0 (sin θ > 0 along y) form the forward
sample (P′_j), the others the reverse one (P_j) -- the criterion of
:func:`stats.h.mean_log_upsilon`, so every Z = 4 grain of the layer finds its own forces in its
hemisphere samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stats import _validate as V
from stats import network_stats as NS

AXES = ("x", "y")


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------

def _axis(axis):
    return AXES.index(V.choice("axis", axis, AXES))


def _line_positions(net, ax, n, positions, name="n"):
    L = float(net.box[ax])
    if positions is None:
        n = V.integer(name, n, minimum=1)
        return (np.arange(n) + 0.5) * (L / n)
    x = V.array("positions", positions, shape=(None,))
    if x.size == 0:
        raise V.InputError("positions must not be empty")
    if net.periodic:
        x = np.mod(x, L)
        x = np.where(x >= L, 0.0, x)
    elif not np.all((x > 0) & (x < L)):
        idx, val = V.first_bad(x, (x > 0) & (x < L))
        raise V.InputError(f"positions must lie inside the walls, 0 < x < {L!r}, got "
                           f"{float(val)!r} at index {idx}")
    return x


def _check_box(net, ax):
    L = float(net.box[ax])
    if not net.periodic:
        return
    bc = net.backbone_contacts
    reach = 2.0 * float(np.max(net.radii)) + (float(np.max(np.abs(net.branch[bc, ax])))
                                              if bc.size else 0.0)
    if not L > reach:
        raise V.InputError(f"the box is too short along the axis for layers: L = {L!r} must "
                           f"exceed 2 max r + max |r_axis| = {reach!r}")


def _membership(xg, rg, X, L, periodic):
    """(layer, grain_pos, image m) of every grain interval (x − r, x + r) containing a line.

    ``xg`` (g,) coordinates in [0, L) (periodic) or inside the box; X (n,) line positions.
    Image m: the image of the grain at x + m L is the one intersected.
    """
    order = np.argsort(X, kind="stable")
    Xs = X[order]
    lay, gp, img = [], [], []
    shifts = (-1, 0, 1) if periodic else (0,)
    for m in shifts:
        lo = np.searchsorted(Xs, xg - rg + m * L, side="right")   # X > x − r + mL
        hi = np.searchsorted(Xs, xg + rg + m * L, side="left")    # X < x + r + mL
        cnt = np.maximum(hi - lo, 0)
        tot = int(cnt.sum())
        if tot == 0:
            continue
        g = np.repeat(np.arange(xg.size), cnt)
        start = np.repeat(lo, cnt)
        within = np.arange(tot) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        lay.append(order[start + within])
        gp.append(g)
        img.append(np.full(tot, m, dtype=np.int64))
    if not lay:
        return (np.zeros(0, np.int64),) * 3
    lay = np.concatenate(lay)
    gp = np.concatenate(gp)
    img = np.concatenate(img)
    o = np.lexsort((gp, lay))
    return lay[o], gp[o], img[o]


# ------------------------------------------------------------------------------------------------
# layers
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Layers:
    """The layers of one network: grains, the conserved load and the hemisphere samples.

    Ragged per-layer data are CSR: the entries of layer j are ``[offsets[j], offsets[j+1])``.

    Attributes
    ----------
    axis : str
        Translation axis ("x": lines x = x_j).
    x : ndarray, shape (n,)
        Line positions (length units), in the order given (default (j + ½) L/n).
    length : float
        Box length L along the axis; ``x / length`` is the fractional position.
    width : float
        Box length perpendicular to the axis (the length of a line).
    loads : ndarray, shape (n,)
        W_j (force units): see the module docstring.
    expected : float
        Periodic: σ_aa L_⊥ with σ the virial stress of the forces.  Walls: the total force on
        the wall at x = L (``"x"``) or y = L_y (``"y"``; under gravity the load at the top).
    stress_load : float
        σ_aa L_⊥ in both cases.
    max_rel_dev : float
        max_j |W_j − expected| / |expected|; under gravity along the axis
        max_j |W_j − E_j| / max_j |E_j|, E = ``expected_loads``.
    spread : float
        (max_j W_j − min_j W_j) / |expected| (under gravity along the axis: the spread of
        W_j − E_j).
    cut_loads : ndarray, shape (n,)
        The same load by the centre-segment crossing sum (:func:`cut_load`), a second route.
    imbalance : float
        Σ over backbone disks of |net force along the axis| (weight included; force units): the
        bound on |(W_j − E_j) − (W_k − E_k)| for unbalanced forces (0 to rounding for solved
        forces).
    grain_offsets : ndarray of int64, shape (n + 1,)
    grains : ndarray of int64
        Disk indices of S_j (backbone disks intersected by line j).
    grain_image : ndarray of int64
        The periodic image m (x_i + m L) of each grain entry that the line intersects.
    boundary_offsets : ndarray of int64, shape (n + 1,)
    boundary_contacts : ndarray of int64
        Contacts from S_j to bodies wholly on the +x side (the contacts of W_j).
    boundary_fx : ndarray
        f_c n_x(i → k) of each boundary contact (force units); their per-layer sum is W_j.
    end_offsets : ndarray of int64, shape (n + 1,)
    end_grain, end_contact : ndarray of int64
        Every backbone contact end of the S_j grains (grain, contact).
    end_force : ndarray
        Its force (force units).
    end_theta : ndarray
        Direction of its outward normal in [0, 2π).
    end_forward : ndarray of bool
        cos θ > 0 (``"x"``) or sin θ > 0 (``"y"``): forward hemisphere; else reverse.
    end_bulk : ndarray of bool
        The end's grain is in the bulk (``bulk`` small diameters from every wall).
    bulk : float or None
        The bulk distance used for ``end_bulk`` and ``layer_bulk``.
    layer_bulk : ndarray of bool, shape (n,)
        Line more than ``bulk`` from the walls it runs between (True when periodic or bulk=None).
    boundary : str
    expected_loads : ndarray, shape (n,)
        E_j, what W_j must be at balance: ``expected`` at every line, except under gravity
        along the axis ("y"), where E_j = T + (weight of the backbone disks wholly above line j)
        (module docstring; docs/physics.md Eq. 7.6).
    cut_expected : ndarray, shape (n,)
        The same for ``cut_loads`` (under gravity: the weight of the disks whose centre is
        above the line).
    gravity : float
        g along −y of the network.
    """

    axis: str
    x: np.ndarray
    length: float
    width: float
    loads: np.ndarray
    expected: float
    stress_load: float
    max_rel_dev: float
    spread: float
    cut_loads: np.ndarray
    imbalance: float
    grain_offsets: np.ndarray
    grains: np.ndarray
    grain_image: np.ndarray
    boundary_offsets: np.ndarray
    boundary_contacts: np.ndarray
    boundary_fx: np.ndarray
    end_offsets: np.ndarray
    end_grain: np.ndarray
    end_contact: np.ndarray
    end_force: np.ndarray
    end_theta: np.ndarray
    end_forward: np.ndarray
    end_bulk: np.ndarray
    bulk: float | None
    layer_bulk: np.ndarray
    boundary: str
    expected_loads: np.ndarray = None
    cut_expected: np.ndarray = None
    gravity: float = 0.0

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    @property
    def n_grains(self) -> np.ndarray:
        """(n,) grains per layer."""
        return np.diff(self.grain_offsets)

    def layer_grains(self, j) -> np.ndarray:
        return self.grains[self.grain_offsets[j]:self.grain_offsets[j + 1]]

    def samples(self, j, *, bulk_only=True):
        """(forward, reverse) force samples of layer j (ends of bulk grains if ``bulk_only``)."""
        s = slice(self.end_offsets[j], self.end_offsets[j + 1])
        keep = self.end_bulk[s] if bulk_only else np.ones(s.stop - s.start, bool)
        fw = self.end_forward[s]
        f = self.end_force[s]
        return f[keep & fw], f[keep & ~fw]

    def summary(self) -> dict:
        return dict(axis=self.axis, boundary=self.boundary, n_layers=self.n, length=self.length,
                    width=self.width, x=self.x.tolist(), loads=self.loads.tolist(),
                    expected=self.expected, stress_load=self.stress_load,
                    max_rel_dev=self.max_rel_dev, spread=self.spread,
                    cut_loads=self.cut_loads.tolist(),
                    cut_max_rel_dev=float(np.max(np.abs(self.cut_loads - self.cut_expected))
                                          / np.max(np.abs(self.cut_expected)))
                    if np.any(self.cut_expected) else None,
                    imbalance=self.imbalance, n_grains=self.n_grains.tolist(),
                    gravity=self.gravity, expected_loads=self.expected_loads.tolist(),
                    cut_expected=self.cut_expected.tolist())


def _weight_above(low, mg, X):
    """(n,) Σ of ``mg`` over the disks with ``low`` > X_j, for every line X_j (sorted sums)."""
    order = np.argsort(low, kind="stable")
    tail = np.concatenate([np.cumsum(mg[order][::-1])[::-1], [0.0]])
    return tail[np.searchsorted(low[order], X, side="right")]


def cut_load(network, forces, positions, *, axis="x", edge="centre") -> np.ndarray:
    """Load through lines as the signed crossing sum of contact segments (a second route).

    W(X) = Σ_c f_c n_a,c · N_c(X), N_c(X) the signed number of images X + kL inside the segment
    of contact c along the axis: from x_i to x_i + r_a (``edge="centre"``) or from x_i − r_i to
    x_i + r_a − r_k (``edge="left"``, identical to the grain-set definition of :func:`layers`).
    Both are partitions of the disks into a left and a right set and equal W_j exactly at force
    balance.  Wall contacts: the wall at x = L counts as a point at x = L (walls at 0 and the side
    walls add nothing).

    Parameters
    ----------
    network, forces
        As in :func:`layers`.
    positions : array_like, shape (n,)
        Line positions (length units).
    axis : {"x", "y"}
    edge : {"centre", "left"}

    Returns
    -------
    ndarray, shape (n,)
    """
    net = NS.network_arg(network)
    f = NS.forces_arg(net, forces)
    ax = _axis(axis)
    V.choice("edge", edge, ("centre", "left"))
    X = V.array("positions", positions, shape=(None,))
    L = float(net.box[ax])
    bc = net.backbone_contacts
    i = net.i[bc]
    j = net.j[bc]
    wall = j < 0
    xi = np.asarray(net.positions)[i, ax]
    if net.periodic:
        xi = np.mod(xi, L)
    ra = np.asarray(net.branch)[bc, ax]
    w = f[bc] * np.asarray(net.normal)[bc, ax]
    rad = np.asarray(net.radii)
    start = xi.copy()
    end = xi + ra
    if edge == "left":
        start = start - rad[i]
        end = end - np.where(wall, 0.0, rad[np.maximum(j, 0)])
    # walls are points on the axis: the far wall at x = L, the near one at 0; the side walls have
    # n_a = 0 and add nothing
    code = -1 - j
    far = wall & (code == (1 if ax == 0 else 3))
    near = wall & (code == (0 if ax == 0 else 2))
    end = np.where(far, L, np.where(near, 0.0, end))
    out = np.empty(X.size)
    for q, xq in enumerate(X):
        if net.periodic:
            # signed count of k with X + kL in [start, end): ceil((e−X)/L) − ceil((s−X)/L), which
            # is also −#{k: X + kL in [end, start)} when end < start
            cnt = np.ceil((end - xq) / L) - np.ceil((start - xq) / L)
        else:
            cnt = ((start <= xq) & (xq < end)).astype(float) - ((end <= xq) & (xq < start))
        out[q] = float(np.sum(w * cnt))
    return out


def _expected_loads(net, f, ax, X, W_perp):
    """(σ_aa W_perp, T, E_j, E_j of the cut route, g): the load the virial stress gives, the
    load T every line carries (periodic: the virial's; walls: the far wall's), and per line
    what it should carry -- T, plus under gravity along y the weight of the backbone disks
    wholly above the line (centre above for the cut route)."""
    stress_load = float(net.virial_stress(f)[ax, ax]) * W_perp
    if net.periodic:
        expected = stress_load
    else:
        w = np.asarray(net.is_wall) & np.asarray(net.in_backbone) & (-1 - np.asarray(net.j)
                                                                     == (1 if ax == 0 else 3))
        expected = float(np.sum(f[w]))
    gravity = float(getattr(net, "gravity", 0.0))
    exp_loads = np.full(X.size, expected)
    cut_exp = np.full(X.size, expected)
    if gravity > 0 and ax == 1:
        bb = np.asarray(net.backbone)
        pos, rad = np.asarray(net.positions, dtype=float), np.asarray(net.radii)
        mg = np.asarray(net.weights)[bb]
        exp_loads = expected + _weight_above(pos[bb, 1] - rad[bb], mg, X)
        cut_exp = expected + _weight_above(pos[bb, 1], mg, X)
    return stress_load, expected, exp_loads, cut_exp, gravity


def _deviation(loads, expected, exp_loads, *, along_gravity):
    """(largest |W_j − E_j| relative, spread of W_j − E_j relative to T)."""
    if along_gravity:
        scale = float(np.max(np.abs(exp_loads)))  # E_j can be 0 (no top load, nothing above)
        max_rel = float(np.max(np.abs(loads - exp_loads)) / scale) if scale > 0 else math.inf
        d = loads - exp_loads
        spread = float((d.max() - d.min()) / abs(expected)) if expected != 0 else math.inf
    else:
        dev = np.abs(loads - expected)
        max_rel = float(dev.max() / abs(expected)) if expected != 0 else math.inf
        spread = float((loads.max() - loads.min()) / abs(expected)) if expected != 0 else math.inf
    return max_rel, spread


def _imbalance(net, f, ends, ax, gravity):
    """Σ over backbone disks of |net force along the axis|, weight included (the bound of the
    load's constancy for unbalanced forces)."""
    net_f = np.zeros(net.n)
    np.add.at(net_f, ends.grain, -f[ends.contact] * ends.normal[:, ax])
    if ax == 1 and gravity > 0:
        net_f -= np.asarray(net.weights)
    return float(np.sum(np.abs(net_f[np.asarray(net.backbone)])))


def layer_loads(network, forces, *, axis="x", n_layers=100, positions=None,
                bulk=None) -> Layers:
    """Layers of a network: grains S_j, the load W_j and the hemisphere samples (module
    docstring; docs/physics.md §7).

    Parameters
    ----------
    network : forces.ContactNetwork
    forces : ForceSolution or array_like, shape (m,) or (N_c,)
        Contact forces (force units).
    axis : {"x", "y"}
        Translation axis.
    n_layers : int
        Number of evenly spaced lines, x_j = (j + ½) L/n_layers (ignored with ``positions``);
        the name :func:`stats.layer_entropy` uses.
    positions : array_like, shape (n_lines,), optional
        Line positions (length units): periodic ones are wrapped into [0, L); with walls they
        must lie strictly between the walls.
    bulk : float, optional
        Bulk distance (small diameters) for ``end_bulk`` and ``layer_bulk``; the load always
        uses every grain.

    Returns
    -------
    Layers
    """
    net = NS.network_arg(network)
    f = NS.forces_arg(net, forces)
    ax = _axis(axis)
    bulk = NS.bulk_arg(bulk)
    _check_box(net, ax)
    X = _line_positions(net, ax, n_layers, positions, "n_layers")
    L = float(net.box[ax])
    W_perp = float(net.box[1 - ax])
    periodic = net.periodic
    pos = np.asarray(net.positions, dtype=float)
    rad = np.asarray(net.radii)
    xs = np.mod(pos[:, ax], L) if periodic else pos[:, ax].copy()
    if periodic:
        xs = np.where(xs >= L, 0.0, xs)
    bb = np.asarray(net.backbone)
    ends = NS.contact_ends(net)
    nl = X.size

    lay, gpos, img = _membership(xs[bb], rad[bb], X, L, periodic)
    grains = bb[gpos]
    grain_offsets = np.zeros(nl + 1, np.int64)
    np.cumsum(np.bincount(lay, minlength=nl), out=grain_offsets[1:])

    # expand memberships over the contact ends of each grain
    cnt = ends.offsets[grains + 1] - ends.offsets[grains]
    tot = int(cnt.sum())
    e_layer = np.repeat(lay, cnt)
    e_img = np.repeat(img, cnt)
    e_rows = np.repeat(ends.offsets[grains], cnt) + (np.arange(tot) - np.repeat(np.cumsum(cnt)
                                                                                - cnt, cnt))
    e_grain = ends.grain[e_rows]
    e_contact = ends.contact[e_rows]
    e_partner = ends.partner[e_rows]
    e_normal = ends.normal[e_rows]
    e_force = f[e_contact]
    e_theta = ends.theta[e_rows]
    # partner wholly on the +x side, in the frame of the intersected image of the grain
    branch_a = np.asarray(net.branch)[e_contact, ax] * ends.sign[e_rows]
    is_wall = e_partner < 0
    far_wall = is_wall & (-1 - e_partner == (1 if ax == 0 else 3))
    pr = np.where(is_wall, 0.0, rad[np.maximum(e_partner, 0)])
    left_edge = xs[e_grain] + e_img * L + branch_a - pr
    Xl = X[e_layer]
    outside = np.where(is_wall, far_wall, left_edge > Xl)
    fx = e_force * e_normal[:, ax]
    loads = np.bincount(e_layer[outside], weights=fx[outside], minlength=nl)
    boundary_offsets = np.zeros(nl + 1, np.int64)
    np.cumsum(np.bincount(e_layer[outside], minlength=nl), out=boundary_offsets[1:])

    comp = np.cos(e_theta) if ax == 0 else np.sin(e_theta)
    forward = comp > 0
    inb = NS.bulk_mask(net, bulk)
    end_offsets = np.zeros(nl + 1, np.int64)
    np.cumsum(np.bincount(e_layer, minlength=nl), out=end_offsets[1:])

    stress_load, expected, exp_loads, cut_exp, gravity = _expected_loads(net, f, ax, X, W_perp)
    max_rel, spread = _deviation(loads, expected, exp_loads, along_gravity=gravity > 0 and ax == 1)
    imbalance = _imbalance(net, f, ends, ax, gravity)
    if bulk is None or periodic:
        layer_bulk = np.ones(nl, bool)
    else:
        layer_bulk = (X > bulk) & (X < L - bulk)
    cut = cut_load(net, f, X, axis=AXES[ax], edge="centre")
    return Layers(AXES[ax], X, L, W_perp, loads, expected, stress_load, max_rel, spread, cut,
                  imbalance, grain_offsets, grains, img, boundary_offsets, e_contact[outside],
                  fx[outside], end_offsets, e_grain, e_contact, e_force, e_theta, forward,
                  inb[e_grain], bulk, layer_bulk, net.boundary, exp_loads, cut_exp, gravity)
