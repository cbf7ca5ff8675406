"""The README's main command, ``hgrain demo``, end to end on a small ensemble.

Nothing else in the default suite runs the whole chain as a user does (jam an ensemble, solve the
forces, pool the statistics, solve the recursion four ways against the packings, run the H check,
write the report).  Two runs with the same arguments must write the same report, bitwise apart
from the wall times (same seeds, same scene, one worker each: the determinism the README
promises).
"""

from __future__ import annotations

import json

import numpy as np

from hgrain.cli import main

ARGS = ["demo", "--n", "256", "--count", "5", "--pressure", "1e-4", "--samples", "100000",
        "--workers", "1"]
FIGURES = ("force_chains.png", "h_layers.png", "packing.png", "pf_theory_vs_packings.png",
           "statistics.png")


def _run(out):
    assert main(ARGS + ["--out", str(out)]) == 0
    with open(out / "summary.json") as fh:
        return json.load(fh)


def _without_times(obj):
    if isinstance(obj, dict):
        return {k: _without_times(v) for k, v in obj.items() if "seconds" not in k}
    if isinstance(obj, list):
        return [_without_times(v) for v in obj]
    return obj


def test_demo_runs_the_whole_chain_and_is_reproducible(tmp_path):
    a = _run(tmp_path / "a")
    for name in FIGURES:
        assert (tmp_path / "a" / name).stat().st_size > 0, name
    assert len(a["packings"]) == 5 and all(p["converged"] for p in a["packings"])
    # forces from geometry balance every disk to rounding (docs/physics.md §5)
    assert max(f["residual"] for f in a["forces"]) < 1e-12
    # the layer load is conserved on solved forces (docs/physics.md §7): to rounding
    assert a["stats"]["layer_load_max_rel_dev"] < 1e-12
    table = a["recursion"]["table"]
    cells = {(c["fabric"], c["weighting"]) for c in table["cells"]}
    assert cells == {(f, w) for f in ("isotropic", "packings") for w in ("sampled", "matched")}
    assert all(c["converged"] for c in table["cells"])
    # the table's force count is the Z = 4 grains' four contacts each
    assert table["n_forces"] == 4 * table["n_grains"]
    assert all(c["ks"] > 0 and np.isfinite(c["ks_err"]) for c in table["cells"])
    assert table["ks_floor"] > 0
    assert np.isfinite(a["htheorem"]["slope"]) and a["htheorem"]["slope_err"] > 0
    b = _run(tmp_path / "b")
    assert _without_times(a) == _without_times(b)
