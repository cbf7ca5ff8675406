"""A gravity-loaded box: force chains and the layer load W_j(y) against the weight line.

    python -m benchmarks.gravity_box                       # N = 1024, g = 3e-6, p_t = 1e-4
    python -m benchmarks.gravity_box --n 512 --gravity 1e-5 --protocol enthalpy

One walled packing is jammed under gravity g along −y (protocol ``grow`` by default: disks
inflated in a square container, so the box keeps its shape; ``enthalpy`` lets the pistons set
it).  g is chosen so that the weight per length of the bottom wall, g Σ π r² / L_x ≈ g φ L_y, is
comparable to the wall load p_t.  Its contact forces are solved from the geometry with the
weights in the balance rows (docs/physics.md §5.1), and the layer loads are computed along
gravity (lines y = y_j: W_j = T + the weight of the backbone disks wholly above the line, Eq.
(7.6)) and across it (lines x = x_j: conserved).  The tables say what was expected and how far
the solved loads are from it; the figure (``--fig``, default ``docs/gravity_box.png``) draws the
force chains and W_j(y) against the expected weight line.  A few CPU-seconds at N = 1024.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure


def measure(a):
    """Jam, solve and cut one packing; returns (rows of the tables, chains, profile, info)."""
    import forces
    import packing
    import stats

    scene = packing.Scene(n=a.n, pressure=a.pressure, boundary="walls", gravity=a.gravity,
                          protocol=a.protocol, seed=a.seed)
    t0 = time.perf_counter()
    pk = packing.jam(scene)
    t_jam = time.perf_counter() - t0
    zero = packing.find_contacts(pk.positions, pk.radii, tuple(pk.box), "walls")
    t0 = time.perf_counter()
    net = forces.contact_network(pk)
    sol = forces.solve_forces(net)
    t_solve = time.perf_counter() - t0
    ly = stats.layer_loads(net, sol, axis="y", n_layers=a.layers)
    lx = stats.layer_loads(net, sol, axis="x", n_layers=a.layers)
    Lx, Ly = net.box
    wl = sol.wall_loads
    counts = [["zero-load rule (4.1)", zero.n_rattlers, zero.n_backbone, zero.n_contacts,
               zero.excess],
              ["weight rule (4.5)", net.n_rattlers, net.n_backbone, net.n_contacts, net.excess]]
    walls = [["left", wl[0]], ["right", wl[1]], ["bottom", wl[2]], ["top", wl[3]],
             ["backbone weight / L_x", sol.total_weight / Lx],
             ["bottom − top − weight / L_x", wl[2] - wl[3] - sol.total_weight / Lx]]
    dev_y = ly.loads - ly.expected_loads
    loads = [["y (along gravity)", ly.expected_loads.min(), ly.expected_loads.max(),
              float(np.max(np.abs(dev_y))), ly.max_rel_dev],
             ["x (across gravity)", lx.expected, lx.expected,
              float(np.max(np.abs(lx.loads - lx.expected))), lx.max_rel_dev]]
    bc = net.backbone_contacts
    xa = net.positions[net.i[bc]]
    chains = dict(positions=np.asarray(net.positions), radii=np.asarray(net.radii),
                  rattler=np.asarray(net.rattler), box=(Lx, Ly),
                  segments=np.stack([xa, xa + net.branch[bc]], axis=1),
                  forces=np.asarray(sol.forces[bc]))
    profile = np.stack([ly.x, ly.loads, ly.expected_loads], axis=1)
    info = dict(n=a.n, gravity=a.gravity, pressure=a.pressure, protocol=a.protocol,
                status=pk.message, top=float(wl[3] * Lx), residual=sol.residual,
                solve_status=sol.status.value, null_dim=sol.null_dim, max_rel_dev=ly.max_rel_dev,
                load_change=float(ly.expected_loads.max() / ly.expected - 1.0),
                t_jam=t_jam, t_solve=t_solve, box=(Lx, Ly), phi=pk.phi)
    return (counts, walls, loads), chains, profile, info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--gravity", type=float, default=3e-6)
    ap.add_argument("--pressure", type=float, default=1e-4)
    ap.add_argument("--protocol", choices=["grow", "enthalpy"], default="grow")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--layers", type=int, default=60, help="lines along each axis")
    add_figure_option(ap, "gravity_box", default="docs/gravity_box.png")
    a = ap.parse_args(argv)
    (counts, walls, loads), chains, profile, info = measure(a)
    print(header("benchmarks.gravity_box: forces and layer loads in a gravity-loaded box",
                 packing=f"N = {a.n}, walls, g = {a.gravity:g} along -y, p_t = {a.pressure:g}, "
                         f"protocol {a.protocol}, seed {a.seed}: {info['status']}; box "
                         f"{info['box'][0]:.2f} x {info['box'][1]:.2f}, phi {info['phi']:.4f}",
                 timing=f"jam {info['t_jam']:.1f} s, network + solve {info['t_solve']:.2f} s "
                        f"(contended machine: ratios only)"))
    print("\n1. rattlers and the isostatic count (docs/physics.md §4.1)")
    print(table(counts, [("rule", None), ("rattlers", None), ("N'", None), ("N_c", None),
                         ("excess", None)]))
    print(f"\n2. solved forces: {info['solve_status']} (null space {info['null_dim']}), balance "
          f"residual {info['residual']:.2e} <f>; wall loads per length (docs/physics.md Eq. 5.8)")
    print(table(walls, [("wall", None), ("load / length", "{:.6e}")]))
    print("\n3. layer loads W_j: expected and deviation (docs/physics.md §7.1)")
    print(table(loads, [("lines", None), ("expected min", "{:.6e}"), ("expected max", "{:.6e}"),
                        ("max |W - E|", "{:.2e}"), ("max rel. dev.", "{:.2e}")]))
    print(f"along gravity the load grows by {info['load_change']:+.3f} of the top wall load "
          f"{info['top']:.6e} from the top line to the bottom one")
    figure(a.fig, chains, profile, info)


def figure(path, chains, profile, info):
    """Write the figure: force chains (left) and W_j(y) against the weight line (right).

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    chains : dict
        ``positions`` (n, 2), ``radii`` (n,), ``rattler`` (n,) bool, ``box`` (L_x, L_y),
        ``segments`` (k, 2, 2) contact lines from centre to partner centre (or wall foot) and
        ``forces`` (k,) their forces.
    profile : ndarray, shape (lines, 3)
        y_j, W_j and the expected E_j = T + weight above the line.
    info : dict
        n, gravity, pressure, protocol, top (T), max_rel_dev, load_change (titles).
    """
    return write_figure(path, _draw, chains, profile, info)


def _draw(plt, chains, profile, info):
    from matplotlib.collections import EllipseCollection, LineCollection

    Lx, Ly = chains["box"]
    fig, (ax_c, ax_w) = plt.subplots(1, 2, figsize=(11, 5.2),
                                     gridspec_kw=dict(width_ratios=[Lx / Ly * 1.1, 1]))
    d = 2 * np.asarray(chains["radii"])
    colors = np.where(chains["rattler"], "0.75", "#dbe7f4")
    ax_c.add_collection(EllipseCollection(d, d, np.zeros(d.size), units="xy",
                                          offsets=chains["positions"],
                                          offset_transform=ax_c.transData, facecolors=colors,
                                          edgecolors="0.55", linewidths=0.2))
    f = np.clip(np.asarray(chains["forces"]), 0.0, None)
    fmax = float(f.max()) if f.size and f.max() > 0 else 1.0
    ax_c.add_collection(LineCollection(chains["segments"], linewidths=3.0 * f / fmax,
                                       colors="crimson", capstyle="round"))
    ax_c.plot([0, Lx, Lx, 0, 0], [0, 0, Ly, Ly, 0], color="k", lw=1.5)
    ax_c.set_xlim(-0.03 * Lx, 1.03 * Lx)
    ax_c.set_ylim(-0.03 * Ly, 1.03 * Ly)
    ax_c.set_aspect("equal")
    ax_c.set_title(f"N = {info['n']}, g = {info['gravity']:g} along −y, p_t = "
                   f"{info['pressure']:g} ({info['protocol']}); line width ∝ f", fontsize=9)
    ax_c.set_xlabel("x (small diameters)")
    ax_c.set_ylabel("y (small diameters)")
    y, W, E = profile[:, 0], profile[:, 1], profile[:, 2]
    ax_w.plot(E, y, "-", color="k", lw=1.2,
              label="expected: T + weight of the disks above (7.6)")
    ax_w.plot(W, y, "o", ms=3.5, mfc="none", color="C0", label="W_j from the solved forces")
    ax_w.axvline(info["top"], color="0.5", ls="--", lw=0.8, label="T (no gravity: conserved)")
    ax_w.set_ylim(0, Ly)
    ax_w.set_xlabel("load through the line y = y_j (force units)")
    ax_w.set_ylabel("y_j")
    ax_w.set_title(f"load grows {info['load_change']:+.2f} × T top to bottom; "
                   f"max |W_j − E_j| / max E = {info['max_rel_dev']:.1e}", fontsize=9)
    ax_w.legend(fontsize=8, loc="upper right")
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    return fig


if __name__ == "__main__":
    main()
