"""The benchmarks' figures: every benchmark draws one from the rows it measured, writes it
atomically, and prints its tables before drawing (a plotting failure loses nothing measured).

The figure functions are fed small synthetic rows with the structure each benchmark builds, so
these tests measure nothing and need neither jax-md nor an ensemble on disk.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import types

import numpy as np
import pytest

from benchmarks import (_report, accuracy, beta, closure, collapse, criticality, decompression,
                        ensemble, fire, floor, force_refinement,
                        forces, gravity_box, hcalibration, hcheck, isostatic, knn_bias, layers,
                        newton, paper_case, peer_jaxmd, peer_lammps, recursion, refinement,
                        stability, stress)
from packing import JamStatus

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def assert_only_png(folder, name):
    """``folder`` holds exactly ``name``, a non-empty PNG (no temporary file left beside it)."""
    assert sorted(os.listdir(folder)) == [name]
    path = os.path.join(folder, name)
    assert os.path.getsize(path) > 1000
    with open(path, "rb") as fh:
        assert fh.read(8) == PNG_MAGIC


# ------------------------------------------------------------------ synthetic rows ---------
def _collapse_ensembles():
    """{N: samples} as ``benchmarks.collapse`` collects them: 2N forces per packing with the
    finite-size scale N^(-1/1.42), and gaps alike."""
    rng = np.random.default_rng(0)
    out = {}
    for n in (256, 1024):
        out[n] = [types.SimpleNamespace(extended=rng.random(2 * n) ** (1 / 1.42),
                                        localized=rng.random(n // 4) ** (1 / 1.17),
                                        gaps=0.01 * rng.random(2 * n) ** (1 / 0.59),
                                        precision=1e-15, overlap=1e-10)
                  for _ in range(8)]
    return out


def _collapse_fits():
    import stats

    ens = _collapse_ensembles()
    return {kind: stats.jamming.size_collapse(ens, kind=kind, v_hi=1.0 if kind != "gaps" else
                                              0.01, n_boot=0)
            for kind in ("extended", "localized", "gaps")}


def test_collapse_relations_are_taken_per_resample():
    import stats
    from benchmarks import collapse

    ens = _collapse_ensembles()
    coll = {kind: stats.jamming.size_collapse(ens, kind=kind, v_hi=1.0 if kind != "gaps" else
                                              0.01, n_boot=20)
            for kind in ("extended", "localized", "gaps")}
    rows = collapse._relations(coll)
    g, e, ell = (coll[k].exponent for k in ("gaps", "extended", "localized"))
    assert rows[0][2].startswith(f"{g * (2 + e):.3f} [")
    assert rows[1][2].startswith(f"{1 - 2 * g - ell:.3f} [")
    # the same packings were drawn for each kind: the resample's relation, not a mix
    lo, hi = (float(x) for x in rows[0][2].split("[")[1].rstrip("]").split(","))
    paired = coll["gaps"].boot * (2 + coll["extended"].boot)
    assert (lo, hi) == tuple(float(f"{x:.3f}") for x in np.percentile(paired, (2.5, 97.5)))


def fire_row(n, pt, ftol, steps, seconds, residual, perr, excess):
    """A row as ``benchmarks.fire._row`` builds it."""
    return [n, pt, ftol, "converged", steps, seconds, 1e6 * seconds / steps, residual, perr,
            excess, 0.842]


FIRE_N = [fire_row(256, 1e-4, 1e-9, 8862, 0.11, 9.7e-10, 2.8e-12, 6),
          fire_row(1024, 1e-4, 1e-9, 27205, 1.48, 9.4e-10, 2.4e-13, 29),
          fire_row(4096, 1e-4, 1e-9, 72854, 16.1, 1.0e-9, 3.7e-13, 106)]
FIRE_P = [fire_row(1024, 1e-2, 1e-9, 4839, 0.26, 4.9e-10, 5.3e-14, 288),
          fire_row(1024, 1e-4, 1e-9, 27205, 1.38, 9.4e-10, 0.0, 29),
          fire_row(1024, 1e-6, 7e-8, 60645, 3.36, 6.1e-8, 2.2e-10, 0)]
FIRE_F = [fire_row(1024, 1e-4, 1e-3, 16374, 0.84, 9.6e-4, 4.3e-7, 15),
          fire_row(1024, 1e-4, 1e-7, 26369, 1.35, 9.9e-8, 1.0e-10, 29),
          fire_row(1024, 1e-4, 1e-10, 28054, 1.52, 9.5e-11, 1.1e-12, 29)]

CASES = {
    "fire": lambda p: fire.figure(p, FIRE_N, FIRE_P, FIRE_F),
    "newton": lambda p: newton.figure(
        p, [["N=1024\np=1e-04\nseed 1", [25533, 8982], [25533, 6100], 1.2, 1.1],
            ["N=4096\np=1e-06\nseed 1", [18435, 17846, 49491, 179138],
             [18435, 17846, 49491, 176000], 1.02, 1.0]]),
    "stability": lambda p: stability.figure(p, [0.5, 1.2, 3.0, 8.0], [2.0, 5.0],
                                            [(1024, 0.05, 4.0), (4096, 0.4, 40.0)]),
    "isostatic": lambda p: isostatic.figure(
        p, [[1e-2, 3, 3, 0.868, 4e-4, 0.866, 0.87, 4.57, 0.85, 292.4, 283, 309, 0.3],
            [1e-3, 3, 3, 0.844, 3e-4, 0.843, 0.846, 4.17, 3.0, 86.4, 80, 91, 0.9],
            [1e-4, 3, 3, 0.842, 2e-4, 0.841, 0.843, 4.05, 4.4, 23.5, 18, 28, 1.6],
            [1e-6, 3, 3, 0.842, 2e-4, 0.841, 0.843, 4.00, 4.9, 0.0, 0, 0, 4.0]],
        [1e-2, 1e-3, 1e-4], 0.56, n=1024, seeds=3),
    "forces": lambda p: forces.figure(
        p, [[1024, "jammed", 990, 2100, 29, 0.002, 0.015, 0.03, 2.0e3, 1.6e-15, 1e-8, 2e-15],
            [4096, "2x2 tiles of 1024", 3960, 8400, 113, 0.007, 0.06, 0.2, 2.6e3, 1.9e-15,
             1e-8, 3e-15]],
        [[1e-2, 2, 294, 294, 0.43, 1.8, 1.7e-9, 0], [1e-4, 2, 21, 21, 0.16, 0.74, 3.2e-8, 0]],
        pressure=1e-4, agree_n=1024),
    "layers": lambda p: layers.figure(
        p, [["real", 12, 0.4, 2.2, 8.2, 0.088], ["goal size", 100, 3.1, 20.2, None, 0.034]],
        1.3, 12, n=4096, pressure=1e-4, n_layers=200),
    "hcheck": lambda p: hcheck.figure(
        p, [[5, 53, 0.143, 0.014, 7.1e-4, 6.5e-4, 0.81, True, 0.9],
            [10, 53, 0.097, 0.012, 1.1e-3, 5.8e-4, 0.89, True, 1.8],
            [20, 53, 0.070, 0.010, 2.0e-3, 4.0e-4, 0.01, False, 3.5]],
        n=4096, pressure=1e-4),
    "hcalibration": lambda p: hcalibration.figure(
        p, [[10, "jackknife", 60, "0.000 ± 0.017", "0.000 ± 0.017", "0.000 ± 0.017",
             "0.000 ± 0.017", "0.000 ± 0.017"],
            [10, "split", 60, "0.017 ± 0.017", "0.000 ± 0.017", "0.033 ± 0.023",
             "0.000 ± 0.017", "0.000 ± 0.017"]],
        [[10, "jackknife", 30, "0.867 ± 0.062", "0.400 ± 0.089", "0.200 ± 0.073",
          "0.000 ± 0.033", "0.400 ± 0.089"],
         [10, "split", 30, "0.900 ± 0.055", "0.900 ± 0.055", "0.600 ± 0.089",
          "0.367 ± 0.088", "0.900 ± 0.055"]]),
    "recursion": lambda p: recursion.figure(
        p, [[250_000, 0.02, 1.1e-2, 1.3e-2, 3.8e-2, 1e-3, 3.6e-3],
            [1_000_000, 0.05, 5.5e-3, 6.4e-3, 1.9e-2, 5e-4, 1.8e-3],
            [4_000_000, 0.17, 2.8e-3, 3.1e-3, 9.5e-3, 2.5e-4, 9.2e-4]],
        [[k + 1, 10_000_000, 0.3 * 0.5 ** k + 2e-3, 2.4e-3] for k in range(12)],
        fixed_seconds=4.2, threads=2),
    "ensemble": lambda p: ensemble.figure(
        p, [[1, 0.84, 8.64, 3.705, 1.0, 44148, "yes", 1.0],
            [2, 0.90, 4.45, 7.196, 1.94, 85750, "yes", 2.04]],
        {1: 1.0, 2: 1.97}, count=32, n=512, pressure=1e-3),
    "peer_jaxmd": lambda p: peer_jaxmd.figure(
        p, [[1024, "0.8425", 1000, 3, 189.3, 189.5, 44.7, 44.8, 4.2, 4.2, 1.2],
            [4096, "0.8411", 1000, 3, 811.2, 818.6, 194.5, 195.0, 4.2, 4.2, 1.1]],
        [dict(code="jax-md", protocol="bisection", seed=1, status="converged", seconds=38.9),
         dict(code="jax-md", protocol="bisection", seed=2, status="time cap 120 s",
              seconds=120.0),
         dict(code="hgrain", protocol="bisection", seed=1, status="converged", seconds=4.94),
         dict(code="hgrain", protocol="enthalpy", seed=1, status="converged", seconds=1.24)]),
    "peer_lammps": lambda p: peer_lammps.figure(
        p, [[1024, "0.8404", 2000, 3, 85.5, 118.9, 33.9, 36.9, 2.5, 3.2]],
        [dict(code="LAMMPS", protocol="bisection", seed=0, status="converged", seconds=16.2,
              fmax_h=9.9e-13, dp_h=4.9e-5),
         dict(code="LAMMPS", protocol="bisection", seed=1, status="time cap 300 s",
              seconds=300.0, fmax_h=3e-9, dp_h=2e-3),
         dict(code="hgrain", protocol="bisection", seed=0, status="converged", seconds=4.9,
              fmax_h=5.9e-13, dp_h=3.8e-5),
         dict(code="hgrain", protocol="enthalpy", seed=0, status="converged", seconds=1.2,
              fmax_h=5.6e-13, dp_h=0.0)]),
    "floor": lambda p: floor.figure(
        p, [[256, 1e-10, 3, 3, "-", 2.1e-4, 2.4e-4, 0, 1, 61000, 2.0, "near", 2.1e-4, 7.8e-4],
            [256, 1e-11, 0, 3, "not_rigid 3", 2.1e-3, 2.4e-3, -3, -1, 90000, 3.0, "below", 2.1e-3,
             7.8e-4],
            [1024, 1e-9, 3, 3, "-", 6.6e-5, 6.7e-5, 0, 1, 150000, 30.0, "near", 6.7e-5, 2e-4]],
        seeds=3),
    "criticality": lambda p: criticality.figure(
        p, {k: dict(x=[1e-3, 1e-2, 0.1, 1.0], F=[1e-4, 3e-3, 0.08, 1.0], alpha=a,
                    ci=(a - 0.1, a + 0.1), x_lo=1e-3, x_hi=0.1)
            for k, a in (("extended", 1.42), ("localized", 1.17), ("gaps", 0.59))},
        [[256, 1e-4, 6.55, 12.3, 1.7], [1024, 1e-7, 0.105, 0.38, 0.38],
         [1024, 1e-5, 10.5, 14.2, 1.8]],
        [[1024, 1e-7, 9e-3, 3e-3, 5e-5], [1024, 1e-5, 9e-3, 4e-3, 1e-4]], main=(1024, 1e-7)),
    "knn_bias": lambda p: knn_bias.figure(
        p, [["normal 6-D", "-", 100, 80, 8.5136, -0.21, 0.02, 0.18],
            ["normal 6-D", "-", 250, 40, 8.5136, -0.12, 0.02, 0.12],
            ["cone Exp(1)", "1.0472", 100, 80, 4.10, 0.15, 0.02, 0.2],
            ["cone Exp(1)", "1.0472", 250, 40, 4.10, 0.08, 0.02, 0.13],
            ["difference Gamma(2) - Exp(1)", "0.8166", 100, 80, 1.1544, 0.01, 0.03, 0.25],
            ["difference Gamma(2) - Exp(1)", "0.8166", 250, 40, 1.1544, 0.004, 0.02, 0.17]],
        [[100, 40, 3.91, 4.05, 0.14, 0.02, 0.15, 4000],
         [250, 16, 3.91, 3.99, 0.08, 0.02, 0.1, 4000]],
        [["z4", "isotropic, sampled", 0.12, 0.03, 4.0, 3.91],
         ["all", "own Z = 4 fabric, matched, K = 8", -0.02, 0.03, -0.7, 3.85]]),
    "paper_case": lambda p: paper_case.figure(
        p, [("isotropic, sampled", [0.05, 0.5, 1.5, 3.0, 4.5], [0.6, 0.9, 0.3, 0.04, 0.004]),
            ("own fabric, matched", [0.05, 0.5, 1.5, 3.0, 4.5], [0.5, 1.0, 0.3, 0.03, 0.002])],
        [0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0], [0.7, 0.8, 0.4, 0.06, 0.0, 0.003], 4100,
        [0.03, 0.03, 0.02, 0.006, 0.0, 0.001]),
    "gravity_box": lambda p: gravity_box.figure(
        p, dict(positions=np.array([[0.5, 0.5], [1.5, 0.5], [1.0, 1.37]]),
                radii=np.full(3, 0.5), rattler=np.zeros(3, bool), box=(2.0, 2.4),
                segments=np.array([[[1.0, 1.37], [0.5, 0.5]], [[1.0, 1.37], [1.5, 0.5]],
                                   [[0.5, 0.5], [0.5, 0.0]], [[1.5, 0.5], [1.5, 0.0]]]),
                forces=np.array([1.0, 1.0, 1.5, 1.5])),
        np.array([[0.3, 0.8, 0.8], [1.2, 0.0, 0.0], [2.0, 0.0, 0.0]]),
        dict(n=3, gravity=1e-3, pressure=1e-3, protocol="grow", top=0.0, max_rel_dev=1e-15,
             load_change=0.8)),
    "closure": lambda p: closure.figure(
        p, [("fixed_point", np.full(10, 0.1), np.full(10, 0.01), np.full(10, 0.1),
             np.full(10, 0.01)),
            ("packings", np.linspace(0.08, 0.12, 10), np.full(10, 0.01), np.full(10, 0.1),
             np.full(10, 0.01))], n_grains=2428, n_units=6),
    "stress": lambda p: stress.figure(
        p, [(1.0, (0.0, 0.002), (-0.002, 0.004)), (1.2, (-0.035, 0.002), (-0.080, 0.004)),
            (1.5, (float("nan"), float("nan")), (float("nan"), float("nan")))],
        n=1024, count=20, pressure=1e-4),
    "beta": lambda p: beta.figure(
        p, [(1.0, (0.998, 0.005), 1.002, 0.999, -0.02, 0.03),
            (1.2, (1.118, 0.005), 1.081, 1.115, 0.19, 0.04)], n=1024, count=40, pressure=1e-4),
    "refinement": lambda p: refinement.figure(
        p, [(256, 1e-7, 1, np.array([1e-7, 1e-15, 1e-24])),
            (256, 1e-7, 2, np.array([2e-7, 3e-15, 2e-24])),
            (1024, 1e-9, 1, np.array([3e-5, 7e-3, 4e-10, 4e-16, 5e-22]))]),
    "collapse": lambda p: collapse.figure(p, _collapse_ensembles(), _collapse_fits()),
    "decompression": lambda p: decompression.figure(
        p, [[256, 1, "converged", 0.5, 1e-9, "reached", "converged", 0, 2e-22, 1e-8, 0, 0.1,
             1.4e-5],
            [256, 1, "converged", 0.5, 1e-11, "reached", "converged", 0, 2e-20, 1e-6, 0, 0.1,
             1.4e-3],
            [1024, 2, "converged", 2.0, 1e-11, "reached", "not_rigid", -1, 7e-20, 2e-6, 1, 0.2,
             2.9e-3]]),
    "force_refinement": lambda p: force_refinement.figure(
        p, [[256, 1, "isostatic", 0, 1e-10, 1.2e3, 0.005, 0.02, 1, 1.3e-15, 9e-29, 7e-27,
             3e-14, 1e-2, 7e-25],
            [1024, 2, "not_isostatic", 2, 1e-10, 3.8e3, 0.03, 0.06, 2, 1.7e-15, 1e-31,
             float("nan"), 2e-13, 1e-3, float("nan")]]),
    "accuracy": lambda p: accuracy.figure(
        p, [[1e-3, 1, 9.6e-4, 16374, 1.29], [1e-9, 1, 9.4e-10, 27205, 2.07]],
        [[250_000, 0.02, 1.1e-2], [1_000_000, 0.09, 5.5e-3]]),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_figure_written_atomically(name, tmp_path, capsys):
    path = tmp_path / f"bench_{name}.png"
    assert CASES[name](str(path)) == str(path)
    assert_only_png(tmp_path, path.name)
    assert f"figure: {path}" in capsys.readouterr().out


def test_empty_path_draws_nothing(tmp_path, capsys):
    assert CASES["hcheck"]("") is None
    assert os.listdir(tmp_path) == []
    assert "figure" not in capsys.readouterr().out


def test_missing_folder_is_created(tmp_path):
    path = tmp_path / "docs" / "bench_ensemble.png"
    CASES["ensemble"](str(path))
    assert_only_png(tmp_path / "docs", path.name)


def test_failure_leaves_nothing_and_exits_1(tmp_path, capsys):
    def broken(plt):
        plt.figure()
        raise ValueError("no good")

    with pytest.raises(SystemExit) as exc:
        _report.write_figure(str(tmp_path / "x.png"), broken)
    assert exc.value.code == 1
    assert os.listdir(tmp_path) == []
    assert "figure not written: ValueError: no good" in capsys.readouterr().err


def test_figure_options():
    ap = argparse.ArgumentParser()
    _report.add_figure_option(ap, "fire")
    assert ap.parse_args([]).fig == os.path.join("docs", "bench_fire.png")
    assert ap.parse_args(["--fig", "x.png"]).fig == "x.png"
    assert ap.parse_args(["--fig", ""]).fig == ""
    assert ap.parse_args(["--no-fig"]).fig == ""
    ap = argparse.ArgumentParser()
    _report.add_figure_option(ap, "accuracy", default="docs/accuracy.png", aliases=("--out",))
    assert ap.parse_args([]).fig == "docs/accuracy.png"
    assert ap.parse_args(["--out", "y.png"]).fig == "y.png"


# ------------------------------- benchmark mains on a stand-in for packing.jam -------------
def _fake_jam(scene, ftol=1e-9, **_):
    """What ``packing.jam`` returns, as far as the fire and isostatic benchmarks read it (no
    FIRE run: these tests check the order of tables and figure, not the physics)."""
    steps = int(30 * scene.n ** 0.75)
    excess = int(scene.n * scene.pressure ** 0.5 + 0.5 * (scene.seed or 0))
    return types.SimpleNamespace(
        n=scene.n, scene=scene, ftol=ftol, status=JamStatus.CONVERGED, message="converged",
        converged=True, steps=steps,
        seconds=2e-8 * steps * scene.n, residual=0.9 * ftol, pressure=scene.pressure * (1 + 1e-12),
        excess=excess, phi=0.842 + 1e-4 * (scene.seed or 0), n_rattlers=scene.n // 20,
        z_backbone=4.0 + 2 * excess / scene.n,
        stages=tuple(types.SimpleNamespace(pressure=pk, steps=steps // 2, seconds=1e-8 * steps,
                                           contacts=2 * scene.n, residual=0.9 * ftol,
                                           status="converged", dt_max=0.5)
                     for pk in (1e-3, scene.pressure)))


@pytest.fixture
def fake_jam(monkeypatch):
    import packing

    monkeypatch.setattr(packing, "jam", _fake_jam)


def test_fire_main_prints_tables_then_draws(fake_jam, tmp_path, capsys):
    path = tmp_path / "bench_fire.png"
    fire.main(["--quick", "--seeds", "1", "--fig", str(path)])
    out = capsys.readouterr().out
    assert out.index("3. N = 1024, p = 1e-4 vs ftol") < out.index(f"figure: {path}")
    assert_only_png(tmp_path, path.name)


def test_fire_main_keeps_tables_when_plotting_fails(fake_jam, tmp_path, capsys, monkeypatch):
    def broken(plt, *rows):
        raise RuntimeError("plotting broke")

    monkeypatch.setattr(fire, "_draw", broken)
    with pytest.raises(SystemExit) as exc:
        fire.main(["--quick", "--seeds", "1", "--fig", str(tmp_path / "bench_fire.png")])
    assert exc.value.code == 1
    got = capsys.readouterr()
    assert "3. N = 1024, p = 1e-4 vs ftol" in got.out and "converged" in got.out
    assert "figure not written: RuntimeError: plotting broke" in got.err
    assert os.listdir(tmp_path) == []


def test_fire_main_no_fig(fake_jam, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fire.main(["--quick", "--seeds", "1", "--no-fig"])
    assert "figure:" not in capsys.readouterr().out
    assert os.listdir(tmp_path) == []


def test_fire_stages_prints_every_stage_of_every_jam(fake_jam, capsys):
    fire.main(["--stages", "--max-n", "4096", "--seeds", "1"])
    out = capsys.readouterr().out
    per_stage = out[out.index("per stage"):out.index("whole jams")]
    rows = [ln.split() for ln in per_stage.splitlines() if ln[:4].strip().isdigit()]
    # N = 1024 and 4096 at p = 1e-4 and 1e-6, two stages each in the stand-in
    assert [(r[0], r[1], r[5]) for r in rows] == [
        (n, p, k) for p in ("1e-04", "1e-06") for n in ("1024", "4096") for k in ("1", "2")]


def test_fire_stages_runs_both_integrators_seed_by_seed(fake_jam, capsys):
    fire.main(["--stages", "--max-n", "1024", "--seeds", "1", "--integrator", "euler", "verlet"])
    out = capsys.readouterr().out
    per_stage = out[out.index("per stage"):out.index("whole jams")]
    rows = [ln.split() for ln in per_stage.splitlines() if ln[:4].strip().isdigit()]
    assert [(r[1], r[3], r[5]) for r in rows] == [
        (p, i, k) for p in ("1e-04", "1e-06") for i in ("euler", "verlet") for k in ("1", "2")]
    # the stand-in takes the same steps either way
    assert "N=1024, p_t=1e-04: 5430 / 5430 = 1.00x (verlet)" in out


def test_isostatic_main_draws_table_1(fake_jam, tmp_path, capsys):
    path = tmp_path / "bench_isostatic.png"
    isostatic.main(["--seeds", "2", "--n", "256", "--fig", str(path)])
    out = capsys.readouterr().out
    assert out.index("3. bisection vs enthalpy") < out.index(f"figure: {path}")
    assert_only_png(tmp_path, path.name)


def test_matplotlib_imported_lazily():
    code = ("import sys\n"
            "import benchmarks._report, benchmarks.fire, benchmarks.isostatic, "
            "benchmarks.hcalibration, "
            "benchmarks.forces, benchmarks.layers, benchmarks.hcheck, benchmarks.recursion, "
            "benchmarks.ensemble, benchmarks.peer_jaxmd, benchmarks.peer_lammps, "
            "benchmarks.accuracy, benchmarks.floor, "
            "benchmarks.criticality, benchmarks.knn_bias, benchmarks.paper_case, "
            "benchmarks.gravity_box, benchmarks.newton\n"
            "assert 'matplotlib' not in sys.modules, 'matplotlib imported at import time'\n")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)


# ------------------------------------ how benchmarks run, and who may import them ----------
def benchmark_names():
    import pkgutil

    import benchmarks

    return sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__)
                  if not m.name.startswith("_"))


def test_every_benchmark_is_registered_here():
    """A new benchmark module must get a figure case above (and so be imported by this file)."""
    assert benchmark_names() == sorted(CASES)


def test_every_benchmark_runs_as_python_m_from_the_root():
    """``python -m benchmarks.NAME --help`` from the root of a checkout, for every benchmark.

    One interpreter for all of them (each alone pays ~1 s of imports): ``runpy.run_module``
    with ``alter_sys=True`` and ``run_name="__main__"`` is what ``python -m`` runs, with the
    working directory first on sys.path as ``python -m`` puts it.  ``--help`` exercises the
    module's ``__main__`` block and its parser, and measures nothing.
    """
    code = (
        "import contextlib, io, runpy, sys\n"
        "for name in sys.argv[1:]:\n"
        "    sys.argv = [name, '--help']\n"
        "    out = io.StringIO()\n"
        "    with contextlib.redirect_stdout(out):\n"
        "        try:\n"
        "            runpy.run_module('benchmarks.' + name, run_name='__main__', alter_sys=True)\n"
        "        except SystemExit as exc:\n"
        "            assert exc.code in (0, None), (name, exc.code)\n"
        "        else:\n"
        "            raise AssertionError(name + ': --help did not exit')\n"
        "    assert out.getvalue().startswith('usage:'), (name, out.getvalue()[:200])\n"
        "    print(name, 'ok')\n")
    names = benchmark_names()
    env = dict(os.environ, MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-c", code, *names], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.split() == [w for n in names for w in (n, "ok")]


def installed_packages():
    """The top-level packages pyproject.toml installs (``[tool.setuptools] packages``)."""
    import re

    with open(os.path.join(ROOT, "pyproject.toml")) as fh:
        text = fh.read()
    m = re.search(r"^packages\s*=\s*\[([^\]]*)\]", text, flags=re.M)
    assert m, "no [tool.setuptools] packages list in pyproject.toml"
    names = re.findall(r'"([^"]+)"', m.group(1))
    return sorted({n.split(".")[0] for n in names})


#: the layers, lowest first: a module may import its own layer and those before it only
LAYERS = ["packing", "forces", "stats", "entropy", "hgrain"]


def imported_names(path):
    """Absolute module names a source file imports anywhere (module level or inside functions,
    ``import x``, ``from x import y``, ``importlib.import_module("x")`` with a literal)."""
    import ast

    with open(path, encoding="utf-8") as fh:
        tree = ast.parse(fh.read(), filename=path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.lineno, node.module
        elif (isinstance(node, ast.Call) and node.args
              and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            yield node.lineno, node.args[0].value


def test_installed_packages_never_import_benchmarks_and_go_one_way():
    """Imports go one way: packing <- forces <- stats <- entropy <- hgrain, with benchmarks on
    top of everything and imported by none of the installed packages (a static scan of every
    module, lazy imports included)."""
    pkgs = installed_packages()
    assert pkgs == sorted(LAYERS)
    bad, scanned = [], 0
    for pkg in pkgs:
        for folder, _, files in os.walk(os.path.join(ROOT, pkg)):
            for f in sorted(files):
                if not f.endswith(".py"):
                    continue
                path = os.path.join(folder, f)
                scanned += 1
                for line, name in imported_names(path):
                    top = name.split(".")[0]
                    if top == "benchmarks" or (top in LAYERS
                                               and LAYERS.index(top) > LAYERS.index(pkg)):
                        bad.append(f"{os.path.relpath(path, ROOT)}:{line} imports {name}")
    assert scanned > 30
    assert bad == []


def _package_import_edges(pkg):
    """(module, imported module, lazy, documented) for the imports between modules of ``pkg``:
    ``lazy`` when inside a function, ``documented`` when the line says why (``# lazy: ...``).
    Imports under ``if TYPE_CHECKING:`` are for annotations only and are left out."""
    import ast

    files = {}
    for folder, _, names in os.walk(os.path.join(ROOT, pkg)):
        for f in names:
            if f.endswith(".py"):
                mod = os.path.relpath(os.path.join(folder, f), ROOT)[:-3].replace(os.sep, ".")
                files[mod[:-len(".__init__")] if mod.endswith(".__init__") else mod] = \
                    os.path.join(folder, f)
    edges = []
    for mod, path in files.items():
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
        lines = text.splitlines()
        tree = ast.parse(text, filename=path)
        skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                and "TYPE_CHECKING" in ast.unparse(node.test) for n in ast.walk(node)}
        lazy = {id(n) for node in ast.walk(tree)
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                for n in ast.walk(node)}
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            else:
                continue
            documented = "# lazy:" in " ".join(lines[node.lineno - 1:node.end_lineno])
            for t in targets:
                if t in files and t not in (mod, pkg):
                    edges.append((mod, t, id(node) in lazy, documented))
    return files, edges


def test_imports_inside_each_package_go_one_way():
    """Within a package the module-level imports form no cycle (forces/_validate once imported
    forces.network and forces.solve back, packing.io and packing.packing each other), and an
    import inside a function that closes a cycle says why on its line (``# lazy: ...``)."""
    import networkx as nx

    bad = []
    for pkg in LAYERS:
        files, edges = _package_import_edges(pkg)
        assert len(files) > 3
        top = nx.DiGraph([(a, b) for a, b, lazy, _ in edges if not lazy])
        bad += [f"module-level cycle {c}" for c in nx.simple_cycles(top)]
        undocumented = nx.DiGraph([(a, b) for a, b, lazy, doc in edges if not (lazy and doc)])
        bad += [f"cycle {c} through an undocumented lazy import"
                for c in nx.simple_cycles(undocumented)]
    assert bad == []


def test_importing_every_installed_module_loads_no_benchmark():
    """The same at run time: import every module of the installed packages and build the
    command line's parser (which imports every subcommand); benchmarks stays unloaded."""
    code = ("import importlib, pkgutil, sys\n"
            "n = 0\n"
            "for top in sys.argv[1:]:\n"
            "    pkg = importlib.import_module(top)\n"
            "    for m in pkgutil.walk_packages(pkg.__path__, top + '.'):\n"
            "        if not m.name.endswith('.__main__'):  # that one runs the command line\n"
            "            importlib.import_module(m.name); n += 1\n"
            "import hgrain.cli\n"
            "hgrain.cli.build_parser()\n"
            "assert n > 30, n\n"
            "loaded = sorted(m for m in sys.modules if m.split('.')[0] == 'benchmarks')\n"
            "assert not loaded, loaded\n"
            "assert 'hgrain.commands.bench' not in sys.modules\n")
    res = subprocess.run([sys.executable, "-c", code, *installed_packages()], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]


def test_every_module_imports_as_a_module_and_no_function_shadows_one():
    """``importlib.import_module`` of every module of the installed packages gives a module, and
    no package has a function under the name of one of its own submodules (``stats.layers`` and
    ``packing.ensemble`` once were both: the package's function hid the module of that name, so
    ``import stats.layers; stats.layers.X`` failed; the functions are now ``stats.layer_loads``
    and ``packing.ensemble``, the modules ``stats.layers`` and ``packing.ensembles``)."""
    code = ("import importlib, inspect, pkgutil, sys, types\n"
            "bad, n = [], 0\n"
            "for top in sys.argv[1:]:\n"
            "    pkgs = [importlib.import_module(top)]\n"
            "    for m in pkgutil.walk_packages(pkgs[0].__path__, top + '.'):\n"
            "        if m.name.endswith('.__main__'):  # that one runs the command line\n"
            "            continue\n"
            "        mod = importlib.import_module(m.name); n += 1\n"
            "        if not isinstance(mod, types.ModuleType):\n"
            "            bad.append(f'{m.name} imports as {type(mod).__name__}')\n"
            "        if m.ispkg:\n"
            "            pkgs.append(mod)\n"
            "    for pkg in pkgs:\n"
            "        for m in pkgutil.iter_modules(pkg.__path__):\n"
            "            obj = getattr(pkg, m.name, None)\n"
            "            if inspect.isfunction(obj) or inspect.isbuiltin(obj):\n"
            "                bad.append(f'{pkg.__name__}.{m.name} is a function and a module')\n"
            "assert n > 30, n\n"
            "assert not bad, bad\n")
    res = subprocess.run([sys.executable, "-c", code, *installed_packages()], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]


def test_hgrain_has_no_bench_command():
    """Benchmarks are run as python -m benchmarks.NAME; the command line does not offer them."""
    from hgrain.cli import COMMANDS, build_parser

    assert "bench" not in COMMANDS
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["bench", "fire"])
    assert exc.value.code == 2
