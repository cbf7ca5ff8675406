"""Tests of stats.network_stats (populations, Z = 4 grain states, fabric, P₄θ and its steric
bound, z distribution, force–angle correlation) and of the ``hgrain stats`` / ``layers`` commands.

Tolerances: solved_256 forces balance every disk to ~1e-15 ⟨f⟩ (ForceSolution.residual), so the
grain balance of a Z = 4 grain recomputed from its four sorted forces is ~1e-15 relative; 1e-12
leaves margin for the sums of four terms.  Soft overlaps δ/σ ~ p = 1e-4 let contact angles come
closer than the hard-disk bound by O(δ/σ) radians, so steric margins are bounded below by
−1e-2 rad (two orders above what overlaps of 1e-4 can produce, and far below the 0.86 rad bound
itself, so a wrong bound would fail).
"""

from __future__ import annotations

import contextlib
import io
import json
import math

import numpy as np
import pytest

import forces
import stats
from packing.validation import InputError


@pytest.fixture(scope="module")
def solved_walls(walls_128):
    net = forces.contact_network(walls_128)
    return net, forces.solve_forces(net)


def test_contact_ends_match_z(solved_256, solved_walls):
    for net, _ in (solved_256, solved_walls):
        ends = stats.contact_ends(net)
        assert np.array_equal(ends.count, np.where(net.rattler, 0, net.z))
        # outward normals: from the grain towards the partner image
        k = ends.partner >= 0
        assert np.allclose(ends.normal[k], net.normal[ends.contact[k]] * ends.sign[k, None])
        assert np.all((ends.theta >= 0) & (ends.theta < 2 * math.pi))


def test_populations(solved_256, solved_walls):
    net, sol = solved_256
    bb = stats.contact_populations(net, sol, population="backbone")
    assert bb.forces.size == net.n_contacts
    z4 = stats.contact_populations(net, sol, population="z4")
    n4 = int(np.sum((net.z == 4) & ~net.rattler))
    assert z4.forces.size == 4 * n4 == 4 * z4.n_grains
    assert set(np.unique(z4.multiplicity)) <= {0, 1, 2}
    # periodic: bulk selects everything
    assert stats.contact_populations(net, sol, population="z4_bulk").forces.size == 4 * n4
    # walls: bulk drops every disk within 4 diameters of a wall, and all wall contacts
    netw, solw = solved_walls
    bw = stats.contact_populations(netw, solw, population="bulk", bulk=4.0)
    i, j = netw.i[bw.mask], netw.j[bw.mask]
    assert np.all(j >= 0)
    for a in (i, j):
        x, y = netw.positions[a].T
        assert np.all((x > 4) & (x < netw.box[0] - 4) & (y > 4) & (y < netw.box[1] - 4))
    assert 0 < bw.forces.size < netw.n_contacts
    with pytest.raises(InputError, match="population"):
        stats.contact_populations(net, sol, population="z5")


def test_grain_states_from_network(solved_256):
    net, sol = solved_256
    ng = stats.network_grains(net, sol)
    g = ng.states
    assert ng.n == int(np.sum((net.z == 4) & ~net.rattler)) - ng.n_nonpositive
    assert np.all(g.balance_rel < 1e-12)
    # θ is the direction from the grain to the contact: independent check from positions
    for row in range(0, ng.n, 7):
        i = ng.grains[row]
        for col in range(4):
            c = ng.contacts[row, col]
            sgn = 1.0 if net.i[c] == i else -1.0
            d = sgn * net.branch[c]
            assert math.isclose(math.atan2(d[1], d[0]) % (2 * math.pi), g.theta[row, col],
                                abs_tol=1e-12)
            assert g.forces[row, col] == sol.forces[c]
    assert stats.grain_states_from_network(net, sol).n == ng.n
    with pytest.raises(InputError, match="z must be 4"):
        stats.network_grains(net, sol, z=5)


def test_fabric_z_and_angles(solved_256):
    net, _ = solved_256
    fab = stats.network_fabric(net)
    assert np.trace(fab.tensor) == pytest.approx(1.0, abs=1e-14)
    assert fab.anisotropy < 0.2          # isotropic jamming: a few percent for 256 disks
    th = stats.contact_angles(net)
    h = stats.angle_histogram(th, bins=8)
    np.testing.assert_array_equal(h.counts[:4], h.counts[4:])   # θ and θ + π both counted
    zd = stats.z_distribution(net)
    assert zd.counts.sum() == net.n_backbone
    assert zd.mean == pytest.approx(2 * net.n_contacts / net.n_backbone)
    assert zd.counts[:3].sum() == 0      # rattler removal: every backbone disk has z >= 3


def test_p4theta_steric(solved_256, solved_walls):
    net, _ = solved_256
    p4 = stats.p4theta(net)
    np.testing.assert_allclose(p4.gaps.sum(axis=1), 2 * math.pi, atol=1e-12)
    lo, hi = stats.mixture_gap_range(np.unique(net.radii))
    assert lo - 1e-12 <= p4.bound.min() and p4.bound.max() <= hi + 1e-12
    assert p4.min_margin > -1e-2
    assert 0.0 <= p4.violation_fraction < 0.5
    assert p4.violation_fraction == pytest.approx(np.mean(p4.gaps < p4.bound))
    # walls: the wall bound arccos((r − r_a)/(r + r_a)) enters and is also respected
    pw = stats.p4theta(solved_walls[0])
    assert pw.min_margin > -1e-2


def test_force_angle_correlation_pattern(solved_256, solved_256_low):
    """Silbert, Grest, Landry 2002: anticorrelated below about π/2, positively correlated above.
    Measured on hgrain packings (see the report): C ≈ −0.6 at 50–70°, crosses 0 near 80–90°,
    ≈ +1 near 180°.  Asserted with two grain-clustered standard errors."""
    items = [(n, s.forces / s.backbone_forces.mean()) for n, s in (solved_256, solved_256_low)]
    c = stats.force_angle_correlation(None, networks=items, bins=[0, 5 * math.pi / 12,
                                                                 7 * math.pi / 12, math.pi])
    assert np.all(np.isfinite(c.correlation)) and np.all(c.error >= 0)
    lo, hi = c.correlation[0], c.correlation[2]
    assert lo + 2 * c.error[0] < 0, (lo, c.error[0])      # below 75°: anticorrelated
    assert hi - 2 * c.error[2] > 0, (hi, c.error[2])      # 105–180°: positively correlated
    # empty bins (below the steric limit ~49°) are 0 with zero pairs, never NaN
    e = stats.force_angle_correlation(*solved_256, bins=18)
    assert e.pairs[0] == 0 and e.correlation[0] == 0.0 and e.error[0] == 0.0
    assert np.all(np.isfinite(e.correlation))


def _run_cli(argv):
    from hgrain.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(argv)
    return rc, buf.getvalue()


def test_cli_layers_and_stats(periodic_256, walls_128, tmp_path):
    f1 = tmp_path / "a.npz"
    f2 = tmp_path / "w.npz"
    periodic_256.save(f1)
    walls_128.save(f2)
    rc, out = _run_cli(["layers", str(f1), "--json", "-n", "20"])
    assert rc == 0
    d = json.loads(out)
    assert len(d["loads"]) == 20 and d["max_rel_dev"] < 1e-10 and d["expected"] > 0
    rc, out = _run_cli(["layers", str(f2), "--json", "--axis", "y", "--plot",
                        str(tmp_path / "l.png")])
    assert rc == 0 and json.loads(out)["max_rel_dev"] < 1e-10
    assert (tmp_path / "l.png").stat().st_size > 0
    rc, out = _run_cli(["stats", str(tmp_path), "--json", "--plot", str(tmp_path / "s.png")])
    assert rc == 0
    d = json.loads(out)
    assert d["n_packings"] == 2
    assert d["pf_z4"]["n"] > 0 and d["z"]["mean"] > 3
    assert 0 <= d["gaps"]["violation_fraction"] < 0.5
    assert (tmp_path / "s.png").stat().st_size > 0
    rc, _ = _run_cli(["layers", str(tmp_path / "missing.npz")])
    assert rc == 2


def test_plots_draw(solved_256, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stats import plot

    net, sol = solved_256
    cp = stats.contact_populations(net, sol, population="z4")
    d = stats.force_distribution(cp.forces, bins=20)
    axes = [plot.force_distribution([d], labels=["z4"]),
            plot.fabric_rose(stats.angle_histogram(stats.contact_angles(net)),
                             fabric=stats.network_fabric(net)),
            plot.gap_distribution(stats.p4theta(net)),
            plot.layer_loads(stats.layer_loads(net, sol, n_layers=20)),
            plot.correlation(stats.force_angle_correlation(net, sol))]
    for k, ax in enumerate(axes):
        ax.figure.savefig(tmp_path / f"p{k}.png")
        plt.close(ax.figure)
        assert (tmp_path / f"p{k}.png").stat().st_size > 0
