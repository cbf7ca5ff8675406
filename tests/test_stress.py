"""Packings under a chosen stress: two pistons at σ_xx ≠ σ_yy (Scene.stress_ratio).

The independent routes: the walls' loads per length against the targets (force balance on each
wall), the virial stress of the solved contact forces against the same loads, the Jacobian of
the generalised forces against central differences of a brute-force gradient
(tests/naive_packing.py), and the x <-> y mirror of the target.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import forces
import packing
from packing import _kernels as K
from packing import _kernels_fire as KF
from packing import newton as NW
from packing.validation import InputError
from tests import naive_packing as naive
from tests.test_newton import _moved, _random_state

RATIOS = (1.2, 1 / 1.2, 1.25)


@pytest.fixture(scope="module")
def sheared():
    """Walled N = 256 packings at p = 1e-3 (the mean normal stress) and sigma_yy / sigma_xx =
    1.2, 1/1.2 and 1.25, one seed: ratios a frictionless packing holds (it yields near 1.3)."""
    return {r: packing.jam(packing.Scene(n=256, boundary="walls", pressure=1e-3,
                                         stress_ratio=r, seed=3)) for r in RATIOS}


def test_isotropic_ratio_is_the_default_scene():
    sc = packing.Scene(boundary="walls", pressure=2e-4)
    assert sc.stress == (2e-4, 2e-4)
    assert "stress_ratio" not in json.loads(sc.to_json())       # files of such scenes unchanged
    an = packing.Scene(boundary="walls", pressure=2e-4, stress_ratio=3.0)
    sx, sy = an.stress
    assert sy / sx == pytest.approx(3.0, rel=1e-15)
    assert 0.5 * (sx + sy) == pytest.approx(2e-4, rel=1e-15)
    assert packing.Scene.from_json(an.to_json()) == an


@pytest.mark.parametrize("r", RATIOS)
def test_each_wall_carries_its_target_load(sheared, r):
    """The kernel's pressure check per piston: |p_a - sigma_aa| <= ptol sigma_aa on both walls of
    each axis (x walls: the first two loads, y walls: the last two)."""
    p = sheared[r]
    assert p.converged, p.message
    sx, sy = p.scene.stress
    np.testing.assert_allclose(p.wall_loads[:2], sx, rtol=p.ptol)
    np.testing.assert_allclose(p.wall_loads[2:], sy, rtol=p.ptol)


@pytest.mark.parametrize("r", RATIOS)
def test_virial_stress_of_the_solved_forces_is_the_wall_loads(sheared, r):
    """Forces solved from the geometry alone: their virial stress (disk-disk and disk-wall
    contacts) has the walls' loads on its diagonal, to the solve's residual (1e-6 relative: the
    packing is balanced to ftol ~1e-9 of <f>).  Off the diagonal sigma_xy is the torque the rigid
    frictionless walls carry per area, a fluctuation of a few % of p at N = 256 (measured
    0.013 p at r = 1.2), bounded here by 0.05 p."""
    p = sheared[r]
    net = forces.contact_network(p)
    sol = forces.solve_forces(net)
    sig = net.virial_stress(sol.forces)
    sx, sy = p.scene.stress
    assert sig[0, 0] == pytest.approx(sx, rel=1e-6)
    assert sig[1, 1] == pytest.approx(sy, rel=1e-6)
    assert sig[0, 1] == pytest.approx(sig[1, 0], rel=1e-12)     # central forces
    assert abs(sig[0, 1]) < 0.05 * p.scene.pressure


@pytest.mark.parametrize("axis", ["x", "y"])
def test_layer_load_is_conserved_along_each_axis_at_its_own_value(sheared, axis):
    """Solved forces from the geometry: the load W_j carried across every line is the same to
    rounding along each axis (1e-10 relative over 41 lines), and it is that axis's own piston
    load sigma_aa L_b -- different on the two axes, by the ratio r L_x / L_y."""
    import stats

    p = sheared[1.25]
    net = forces.contact_network(p)
    sol = forces.solve_forces(net)
    ly = stats.layer_loads(net, sol, axis=axis, n_layers=41)
    ax = "xy".index(axis)
    sigma = p.scene.stress[ax]
    assert ly.expected == pytest.approx(sigma * net.box[1 - ax], rel=1e-6)
    assert ly.max_rel_dev < 1e-10, ly.max_rel_dev


def test_the_mirror_target_gives_the_mirror_loads(sheared):
    """r and 1/r exchange the roles of the axes: the targets are mirrors to rounding, and the
    loads of the x walls at r = 1.2 are those of the y walls at r = 1/1.2 (each within ptol of
    its target)."""
    a, b = sheared[1.2], sheared[1 / 1.2]
    np.testing.assert_allclose(a.scene.stress, b.scene.stress[::-1], rtol=1e-15)
    np.testing.assert_allclose(a.wall_loads[:2], b.wall_loads[2:], rtol=2 * a.ptol)
    np.testing.assert_allclose(a.wall_loads[2:], b.wall_loads[:2], rtol=2 * a.ptol)


@pytest.mark.parametrize("r", RATIOS)
def test_rigid_with_both_pistons(sheared, r):
    st = sheared[r].stability()
    assert st.box_dofs == 2
    assert st.stable, st.message


def test_a_ratio_the_packing_does_not_hold_flows_and_says_so():
    """At r = 2 the pistons squeeze the packing into a strip a few diameters thick (aspect ~70
    from 1): not a jammed packing at that stress, and the verdict says why in one line."""
    p = packing.jam(packing.Scene(n=256, boundary="walls", pressure=1e-3, stress_ratio=2.0,
                                  seed=3))
    assert p.status is packing.JamStatus.FLOWED and not p.converged
    assert p.message.startswith("flowed: the pistons at sigma_yy/sigma_xx = 2 deformed")
    assert "\n" not in p.message


def _naive_aniso_grad(x, L, rad, sigma, dof, box_dof, scale=(1.0, 1.0)):
    """The generalised forces' negative, brute force: -F_i on the disks, and on the log box
    scales ∂U/∂λ_a + σ_aa V (the pistons' loads)."""
    G, Gb = naive.enthalpy_gradient(x, rad, L, "walls", alpha=2.0, kexp=1.0, pressure=0.0)
    G = G * np.asarray(scale)
    Gb = Gb + np.asarray(sigma) * L[0] * L[1]
    out = np.zeros(int(max(dof.max() + 2, box_dof.max() + 1)))
    live = dof >= 0
    out[dof[live]] = G[live, 0]
    out[dof[live] + 1] = G[live, 1]
    for a, b in enumerate(box_dof):
        out[b] += Gb[a]
    return out


def test_jacobian_of_two_pistons_matches_finite_differences():
    """With sigma_xx != sigma_yy the matrix of packing.newton.system is the Jacobian of the
    generalised forces, not symmetric: central differences of the brute-force field (truncation
    ~h^2, rounding ~1e-16/h, both below 1e-6 of the largest entry) agree, and the asymmetry is
    exactly (sigma_xx - sigma_yy) V in the two box entries."""
    n = 14
    s, L, rad = _random_state(n, "walls", seed=7)
    sigma = (0.004, 0.012)
    H, grad, dof, box_dof = NW.system(s, L, rad, periodic=False, scale_mode=2, pressure=sigma,
                                      alpha=2.0, kexp=1.0, rattler=np.zeros(n, bool), pin=False)
    ref = _naive_aniso_grad(s * L, L, rad, sigma, dof, box_dof)
    np.testing.assert_allclose(grad, ref, rtol=0, atol=1e-13)
    Hd = H.toarray()
    fd = np.zeros_like(Hd)
    h = 1e-6
    for q in range(grad.size):
        z = np.zeros(grad.size)
        z[q] = h
        xp, Lp, ep = _moved(s, L, z, dof, box_dof)
        z[q] = -h
        xm, Lm, em = _moved(s, L, z, dof, box_dof)
        fd[:, q] = (_naive_aniso_grad(xp, Lp, rad, sigma, dof, box_dof, ep)
                    - _naive_aniso_grad(xm, Lm, rad, sigma, dof, box_dof, em)) / (2 * h)
    assert np.abs(Hd - fd).max() <= 1e-6 * np.abs(Hd).max(), np.abs(Hd - fd).max()
    bx, by = box_dof
    asym = Hd[bx, by] - Hd[by, bx]
    assert asym == pytest.approx((sigma[0] - sigma[1]) * L[0] * L[1], rel=1e-12)


def test_box_forces_are_wall_virials_less_the_targets():
    """The FIRE kernel's generalised force on each log scale: W_aa - sigma_aa V."""
    s, L, rad = _random_state(30, "walls", seed=5)
    out = np.zeros(K.N_OUT)
    F = np.zeros_like(s)
    K.evaluate(s, L, rad, False, False, 2.0, False, 0.0, 0.3, F, out)
    Fb = np.zeros(2)
    KF._box_forces(out, L, 2, 0.002, 0.005, Fb)
    V = L[0] * L[1]
    assert Fb[0] == pytest.approx(out[K.O_WXX] - 0.002 * V, rel=1e-14)
    assert Fb[1] == pytest.approx(out[K.O_WYY] - 0.005 * V, rel=1e-14)


def test_saved_and_loaded(sheared, tmp_path):
    p = sheared[1.2]
    path = tmp_path / "a.npz"
    p.save(path)
    q = packing.Packing.load(path)
    assert q.scene == p.scene and q.scene.stress_ratio == 1.2
    assert q.converged                   # judged again on loading, two pistons included
    np.testing.assert_array_equal(q.positions, p.positions)


@pytest.mark.parametrize("kw, text", [
    (dict(stress_ratio=0.0), "stress_ratio must be > 0, got 0.0"),
    (dict(stress_ratio=float("nan")), "stress_ratio must be finite"),
    (dict(stress_ratio=5.0), "stress_ratio must be in [0.25, 4]"),
    (dict(stress_ratio=2.0), "needs boundary='walls' and protocol='enthalpy'"),
    (dict(stress_ratio=2.0, boundary="walls", protocol="grow"), "protocol='grow'"),
    (dict(stress_ratio=2.0, protocol="bisection"), "boundary='periodic'"),
])
def test_bad_stress(kw, text):
    with pytest.raises(InputError) as exc:
        packing.Scene(**kw)
    assert text in str(exc.value) and "\n" not in str(exc.value)


def test_cli_pack_with_a_stress(tmp_path, capsys):
    from hgrain.cli import main

    out = tmp_path / "a.npz"
    args = ["pack", "--n", "128", "--boundary", "walls", "--stress", "9e-4", "1.1e-3",
            "--out", str(out)]
    assert main(args + ["--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["converged"]
    p = packing.Packing.load(out)
    assert p.scene.stress_ratio == pytest.approx(1.1e-3 / 9e-4, rel=1e-15)
    assert p.scene.pressure == pytest.approx(1e-3, rel=1e-15)
    np.testing.assert_allclose(p.wall_loads, [9e-4, 9e-4, 1.1e-3, 1.1e-3], rtol=p.ptol)
    bad = [(["--pressure", "1e-3"], "give --stress or --pressure, not both"),
           (["--stress", "0", "1e-3"], "--stress SXX must be > 0, got 0.0")]
    for extra, text in bad:
        cmd = ["pack", "--n", "64", "--boundary", "walls", "--out", str(tmp_path / "b.npz")]
        if extra[0] == "--pressure":
            cmd += ["--stress", "5e-4", "1.5e-3"]
        assert main(cmd + extra) == 2
        err = capsys.readouterr().err
        assert text in err and err.count("\n") == 1, err
    assert main(["pack", "--n", "64", "--stress", "5e-4", "1.5e-3",
                 "--out", str(tmp_path / "c.npz")]) == 2
    assert "needs boundary='walls'" in capsys.readouterr().err
    assert not (tmp_path / "b.npz").exists() and not (tmp_path / "c.npz").exists()
