"""Interop, read back by the other programs themselves: freud (neighbours, ψ6), GSD through
``gsd.hoomd``, extended XYZ through ASE, and the networkx export of the contact network.

Each test skips, saying which package is missing, only when that package is not installed; CI
installs all of them (the ``interop`` and ``gsd`` extras), so there they all run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import forces
import packing

WALL_NORMALS = {"left": (-1.0, 0.0), "right": (1.0, 0.0), "bottom": (0.0, -1.0),
                "top": (0.0, 1.0)}


def need(module, extra="interop"):
    """Import ``module`` or skip, naming the extra that installs it."""
    return pytest.importorskip(module, reason=f"{module} is not installed: "
                               f"pip install -e '.[{extra}]' (CI installs it)")


def min_image(p, i, j):
    """Plain-numpy separation vectors x_j − x_i, nearest periodic image, float64 (n_pairs, 2)."""
    L = np.array([p.box.Lx, p.box.Ly])
    d = p.positions[j] - p.positions[i]
    return d - L * np.round(d / L)


def disk_pairs(p):
    """hgrain's disk–disk contacts (a < b, a real other disk) as a set of pairs."""
    c = p.contacts
    sel = (c.b >= 0) & (c.a != c.b)
    return {(int(a), int(b)) for a, b in zip(c.a[sel], c.b[sel])}


# -- freud ----------------------------------------------------------------------------------

def test_freud_box_holds_the_centred_points(periodic_256, walls_128):
    freud = need("freud")
    for p in (periodic_256, walls_128):
        b = freud.box.Box.from_box(p.box)
        assert b.is2D and b.Lx == pytest.approx(p.box.Lx) and b.Ly == pytest.approx(p.box.Ly)
        assert b.xy == 0 and b.Lz == 0
        # Packing.points are in freud's centred box [-L/2, L/2)
        assert b.contains(p.points).all()
        np.testing.assert_allclose(b.wrap(p.points), p.points, atol=1e-5)


def test_freud_neighbours_give_the_same_contacts(periodic_256):
    """freud's AABB tree, an independent neighbour search, finds exactly hgrain's contacts."""
    freud = need("freud")
    p = periodic_256
    b = freud.box.Box.from_box(p.box)
    # every pair closer than the largest contact distance 2 r_max, with margin: freud holds
    # float32 points (errors ~1e-6, below), so the margin 1e-3 cannot lose a pair
    r_cut = 2.0 * float(p.radii.max()) + 1e-3
    nl = freud.locality.AABBQuery(b, p.points).query(
        p.points, dict(r_max=r_cut, exclude_ii=True)).toNeighborList()
    i = np.asarray(nl.query_point_indices, dtype=np.int64)
    j = np.asarray(nl.point_indices, dtype=np.int64)
    assert nl.vectors.shape == (len(i), 3) and np.all(nl.vectors[:, 2] == 0)
    # float32 positions of |x| <= L/2 ≈ 9.4 round by <= 4.8e-7 per coordinate, so a vector is
    # off by <= ~1.4e-6 (measured 1.4e-6): 1e-5 is the float32 bound with a factor 7 to spare
    d64 = min_image(p, i, j)
    assert np.abs(nl.vectors[:, :2] - d64).max() < 1e-5
    # the overlapping pairs among freud's candidates, with float64 distances: hgrain's contacts
    # (the strict-overlap rule of docs/physics.md §4), no more and no fewer
    dist = np.hypot(d64[:, 0], d64[:, 1])
    touch = dist < p.radii[i] + p.radii[j]
    freud_pairs = {(int(a), int(bb)) for a, bb in zip(i[touch], j[touch]) if a < bb}
    assert freud_pairs == disk_pairs(p)
    assert len(freud_pairs) > 1.5 * p.n  # z ≈ 4: about 2N contacts are compared, not a few
    # and freud's distance of each contact equals hgrain's to the float32 bound above
    c = p.contacts
    got = {(int(a), int(bb)): float(x) for a, bb, x in zip(i, j, nl.distances)}
    sel = (c.b >= 0) & (c.a != c.b)
    for a, bb, x in zip(c.a[sel], c.b[sel], c.distance[sel]):
        assert abs(got[(int(a), int(bb))] - x) < 1e-5


def test_freud_hexatic_equals_psi6(periodic_256):
    """freud's ψ6 (its own bond vectors, from its float32 points) on hgrain's backbone contacts
    equals hgrain's ``psi6`` (angles of hgrain's contact normals)."""
    freud = need("freud")
    p = periodic_256
    b = freud.box.Box.from_box(p.box)
    c = p.contacts
    nl = freud.locality.AABBQuery(b, p.points).query(
        p.points, dict(r_max=2.0 * float(p.radii.max()) + 1e-3, exclude_ii=True)).toNeighborList()
    # keep freud's bonds that are backbone disk-disk contacts (both directions, so each disk
    # sums over all its bonds); the bond vectors stay freud's
    sel = c.backbone & (c.b >= 0) & (c.a != c.b)
    bonds = {(int(a), int(bb)) for a, bb in zip(c.a[sel], c.b[sel])}
    bonds |= {(bb, a) for a, bb in bonds}
    keep = np.array([(int(a), int(bb)) in bonds
                     for a, bb in zip(nl.query_point_indices, nl.point_indices)])
    assert keep.sum() == len(bonds)
    nl = nl.copy().filter(keep)
    hexatic = freud.order.Hexatic(k=6, weighted=False)
    hexatic.compute(system=(b, p.points), neighbors=nl)
    counts = np.asarray(nl.neighbor_counts)
    local = np.asarray(hexatic.particle_order)[counts > 0]
    glob, loc = p.psi6()
    # a bond angle from float32 points is off by <= ~1.4e-6 rad (vector error / length ~1), so
    # each e^{6iθ} by <= ~8e-6 and every average too: 1e-4 leaves a factor 10
    assert abs(abs(local.mean()) - glob) < 1e-4
    assert abs(np.abs(local).mean() - loc) < 1e-4
    # a glass, not a crystal: the comparison is not between two numbers that are trivially 1
    assert glob < 0.2 and 0.2 < loc < 0.8


# -- GSD --------------------------------------------------------------------------------------

def read_gsd(p, path):
    gsd_hoomd = need("gsd.hoomd", extra="gsd")
    p.to_gsd(path)
    with gsd_hoomd.open(path, mode="r") as f:
        assert len(f) == 1
        return f[0]


@pytest.mark.parametrize("which", ["periodic_256", "walls_128"])
def test_gsd_read_back_with_gsd_hoomd(which, request, tmp_path):
    p = request.getfixturevalue(which)
    fr = read_gsd(p, tmp_path / "p.gsd")
    L32 = np.float32([p.box.Lx, p.box.Ly])
    # box: HOOMD's [Lx, Ly, Lz, xy, xz, yz], Lz = 0 for a 2D system
    np.testing.assert_array_equal(fr.configuration.box,
                                  np.float32([p.box.Lx, p.box.Ly, 0, 0, 0, 0]))
    assert fr.configuration.dimensions == 2
    assert fr.particles.N == p.n
    # positions: HOOMD's centred box, x − L/2, rounded once to float32, z = 0
    pos = fr.particles.position
    assert pos.dtype == np.float32 and pos.shape == (p.n, 3) and np.all(pos[:, 2] == 0)
    np.testing.assert_array_equal(pos[:, :2], (p.positions - 0.5 * np.array(tuple(p.box)))
                                  .astype(np.float32))
    assert np.all(pos[:, :2] >= -L32 / 2) and np.all(pos[:, :2] < L32 / 2)
    # HOOMD stores diameters, hgrain radii
    np.testing.assert_array_equal(fr.particles.diameter, (2 * p.radii).astype(np.float32))
    # types: A the small disks, B the large ones
    assert list(fr.particles.types) == ["A", "B"]
    small = p.radii == p.radii.min()
    np.testing.assert_array_equal(fr.particles.typeid, np.where(small, 0, 1))
    assert set(np.unique(p.radii[small])) == {0.5} and set(np.unique(p.radii[~small])) == {0.7}
    # the file holds the configuration only: no bonds standing for contacts
    assert fr.bonds.N == 0


@pytest.mark.parametrize("boundary", ["periodic", "walls"])
def test_gsd_positions_stay_inside_the_hoomd_box(boundary, tmp_path):
    """A centre a hair below L is x − L/2 just below L/2, which float32 rounds onto L/2: outside
    HOOMD's half-open box, where HOOMD refuses the file.  The export wraps it (periodic) or
    keeps it on the box side (walls)."""
    L = (7.3, 6.1)
    x = np.array([[L[0] - 1e-9, L[1] - 1e-12], [1e-12, L[1] - 1e-9], [2.0, 2.0], [4.5, 3.5]])
    p = packing.Packing.from_arrays(x, [0.5, 0.5, 0.7, 0.7], L, boundary=boundary,
                                    warn=False)  # a hand-placed geometry, not minimised
    pos = read_gsd(p, tmp_path / "edge.gsd").particles.position[:, :2]
    half = np.float32(L) / 2
    assert np.all(pos >= -half) and np.all(pos < half)
    # each centre is still where it was, up to float32 rounding and the periodic image
    d = pos.astype(float) - (p.positions - np.array(L) / 2)
    if boundary == "periodic":
        d -= np.array(L) * np.round(d / np.array(L))
    assert np.abs(d).max() < 1e-6


# -- extended XYZ through ASE -----------------------------------------------------------------

@pytest.mark.parametrize("which", ["periodic_256", "walls_128"])
def test_extxyz_read_back_with_ase(which, request, tmp_path):
    need("ase")
    import ase.io

    p = request.getfixturevalue(which)
    path = tmp_path / "p.xyz"
    p.to_extxyz(path)
    atoms = ase.io.read(path, format="extxyz")
    assert len(atoms) == p.n
    # positions and radii in full precision (Python's repr round-trips a float exactly)
    np.testing.assert_array_equal(atoms.positions[:, :2], p.positions)
    assert np.all(atoms.positions[:, 2] == 0)
    np.testing.assert_array_equal(atoms.arrays["radius"], p.radii)
    # the cell: L_x, L_y and a unit third axis; periodic in x and y only when periodic
    np.testing.assert_array_equal(atoms.cell[:], np.diag([p.box.Lx, p.box.Ly, 1.0]))
    periodic = p.boundary == "periodic"
    assert list(atoms.pbc) == [periodic, periodic, False]
    assert set(atoms.numbers) == {0}  # ASE's dummy element X: disks are no atoms
    # the species column (ASE keeps Z instead): A small, B large
    rows = path.read_text().splitlines()[2:]
    kinds = np.array([r.split()[0] for r in rows])
    np.testing.assert_array_equal(kinds, np.where(p.radii == p.radii.min(), "A", "B"))
    if periodic:
        # ASE's own minimum image through the cell and pbc gives hgrain's contact distances
        # (both float64 differences of the same numbers: 1e-12 is rounding at |x| <= L ≈ 19)
        c = p.contacts
        sel = (c.b >= 0) & (c.a != c.b)
        d = np.array([atoms.get_distance(int(a), int(b), mic=True)
                      for a, b in zip(c.a[sel], c.b[sel])])
        assert np.abs(d - c.distance[sel]).max() < 1e-12


# -- networkx -------------------------------------------------------------------------------

def graph_of(p):
    nx = need("networkx")
    net = forces.contact_network(p)
    g = net.to_networkx()
    assert isinstance(g, nx.Graph) and not g.is_multigraph()
    return nx, net, g


def edge_data(g):
    """(i, other, attrs) per contact, i the disk the edge's normal starts from."""
    out = []
    for u, w, a in g.edges(data=True):
        if isinstance(u, str) or (not isinstance(w, str) and w < u):
            u, w = w, u
        out.append((u, w, a))
    return sorted(out, key=lambda e: e[2]["contact"])


@pytest.mark.parametrize("which", ["periodic_256", "walls_128"])
def test_networkx_nodes_and_edges_are_the_documented_ones(which, request):
    p = request.getfixturevalue(which)
    nx, net, g = graph_of(p)
    L = np.array(tuple(p.box))
    assert g.graph["box"] == tuple(p.box) and g.graph["boundary"] == p.boundary
    assert g.graph["contact_law"] == p.contact_law
    # disk nodes: 0 … n−1 with their position, radius, z and rattler flag
    disks = [k for k, kind in g.nodes(data="kind") if kind == "disk"]
    assert disks == list(range(p.n))
    for k in range(p.n):
        a = g.nodes[k]
        assert a["position"] == tuple(p.positions[k]) and a["radius"] == p.radii[k]
        assert a["z"] == p.contacts.z[k] and a["rattler"] == p.contacts.rattler[k]
    # one edge per contact, rattlers' contacts included
    edges = edge_data(g)
    assert [e[2]["contact"] for e in edges] == list(range(len(net.i)))
    walls = sorted(k for k, kind in g.nodes(data="kind") if kind == "wall")
    for i, other, a in edges:
        r_i = p.radii[i]
        if isinstance(other, str):
            # a wall node wall:NAME; normal towards the wall, branch to the foot point
            side = other.split(":", 1)[1]
            n = np.array(WALL_NORMALS[side])
            x = p.positions[i]
            h = {"left": x[0], "right": L[0] - x[0], "bottom": x[1], "top": L[1] - x[1]}[side]
            sigma, backbone = 2 * r_i, not g.nodes[i]["rattler"]
        else:
            rij = min_image(p, [i], [other])[0]
            h = math.hypot(*rij)
            n = rij / h
            sigma = r_i + p.radii[other]
            backbone = not (g.nodes[i]["rattler"] or g.nodes[other]["rattler"])
        np.testing.assert_allclose(a["normal"], n, atol=1e-12)
        np.testing.assert_allclose(a["branch"], h * n, atol=1e-12)
        assert a["distance"] == pytest.approx(h, abs=1e-12)
        overlap = (r_i - h) if isinstance(other, str) else (sigma - h)
        assert a["overlap"] == pytest.approx(overlap, abs=1e-12) and overlap > 0
        # the contact-law force of that overlap (docs/physics.md §2)
        assert a["force"] == pytest.approx(
            float(forces.contact_law_force(np.array([overlap]), np.array([sigma]),
                                           p.contact_law)[0]), rel=1e-9)
        assert a["force"] > 0 and a["backbone"] == backbone
    if p.boundary == "periodic":
        assert walls == []
    else:
        # every wall touched, and only wall nodes that carry contacts
        assert walls == ["wall:bottom", "wall:left", "wall:right", "wall:top"]
        assert all(g.degree(w) > 0 for w in walls)


@pytest.mark.parametrize("which", ["periodic_256", "walls_128"])
def test_networkx_forces_balance_on_every_disk(which, request):
    """The edge attributes alone balance: Σ_edges f n on each disk vanishes to the packing's
    residual (a flipped normal or a misplaced force would leave an imbalance ~⟨f⟩)."""
    p = request.getfixturevalue(which)
    nx, net, g = graph_of(p)
    total = np.zeros((p.n, 2))
    fs = []
    for i, other, a in edge_data(g):
        fn = a["force"] * np.array(a["normal"])
        total[i] -= fn  # the contact pushes disk i away from the body it touches
        if not isinstance(other, str):
            total[other] += fn
        fs.append(a["force"])
    mean_f = float(np.mean(fs))
    worst = np.hypot(total[:, 0], total[:, 1]).max() / mean_f
    # p.residual is max|F_i| / ⟨f⟩ at the minimiser's end, ⟨f⟩ over the contacts with a force.
    # Periodic: the same quantity on the same positions, except that the stored positions are
    # the minimiser's box-scaled coordinates times L, rounded once: each centre moves by up to
    # eps·L per coordinate, each contact force by up to k·2√2·eps·L (k = df/dδ <= 1/σ_min for
    # either harmonic convention), a disk's net force by z_max times that.  At residuals ~1e-10
    # this is ~10 % of the residual itself (measured 14 % under the default law), so the bound is
    # computed, not a relative tolerance.  Walls: the last piston move shifts it (measured
    # 1.1 %): 5 %.  A flipped normal or a misplaced force would leave an imbalance ~1.
    if p.boundary == "periodic":
        sig_min = 2.0 * float(p.radii.min())
        z_max = int(np.bincount(np.concatenate([net.i, net.j[net.j >= 0]])).max())
        bound = (z_max * 2.0 * np.sqrt(2.0) * np.finfo(float).eps * max(p.box.Lx, p.box.Ly)
                 / sig_min / mean_f)
        assert abs(worst - p.residual) <= bound, (worst, p.residual, bound)
    else:
        assert worst == pytest.approx(p.residual, rel=0.05)
    assert p.residual < 1e-8
    # and the virial of the edges is the packing's pressure, (1/2V) Σ f d (docs/physics.md §1)
    virial = sum(a["force"] * a["distance"] for *_, a in edge_data(g)) / (2 * p.box.area)
    assert virial == pytest.approx(p.pressure, rel=1e-12)


@pytest.mark.parametrize("which", ["periodic_256", "walls_128"])
def test_networkx_degree_and_rattlers_from_graph_algorithms(which, request):
    """Independent checks with networkx's own algorithms: the degree in the backbone subgraph
    is each disk's contact count z, and peeling the rattlers off the full contact graph with the
    rule of docs/physics.md §4 (fewer than 3 contacts, or all in one half-plane; repeated)
    leaves exactly the disks hgrain calls non-rattlers, in one connected backbone."""
    p = request.getfixturevalue(which)
    nx, net, g = graph_of(p)
    bb = g.edge_subgraph([(u, w) for u, w, b in g.edges(data="backbone") if b])
    for k in range(p.n):
        assert (bb.degree(k) if k in bb else 0) == g.nodes[k]["z"]
    h = g.copy()
    while True:
        drop = []
        for k in [x for x in h.nodes if not isinstance(x, str)]:
            normals = []
            for w in h.neighbors(k):
                n = np.array(h.edges[k, w]["normal"])
                normals.append(n if (isinstance(w, str) or k < w) else -n)
            if len(normals) < 3 or _one_half_plane(normals):
                drop.append(k)
        if not drop:
            break
        h.remove_nodes_from(drop)
    kept = {x for x in h.nodes if not isinstance(x, str)}
    assert kept == {k for k in range(p.n) if not g.nodes[k]["rattler"]}
    assert 0 < p.n - len(kept) < p.n // 5  # some rattlers, as in every jammed packing
    assert nx.is_connected(h)
    assert h.number_of_edges() == net.n_contacts


def _one_half_plane(normals):
    """All directions within one closed half-plane: some angular gap between consecutive
    directions is at least π."""
    th = np.sort(np.arctan2([n[1] for n in normals], [n[0] for n in normals]))
    gaps = np.diff(np.concatenate([th, th[:1] + 2 * np.pi]))
    return gaps.max() >= np.pi
