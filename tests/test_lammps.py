"""LAMMPS files both ways (packing.lammps): the data file and its input script round trip
bitwise, bad and foreign files give one InputError line, ``hgrain pack --lammps`` writes them,
and LAMMPS itself, started from hgrain's files, reports the packing's pressure, energy, forces
and wall loads.

The LAMMPS tests skip, saying so, only where the ``lammps`` module is not installed; CI
installs it with the ``interop`` extra, so there they run.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import packing
from packing import lammps as lmp
from packing.law import net_forces
from packing.validation import InputError


@pytest.fixture(scope="module")
def poly_64():
    """64 polydisperse disks (64 sizes: more than MAX_TYPES), periodic, p = 1e-4."""
    return packing.jam(packing.Scene(n=64, pressure=1e-4, seed=3, dispersity="polydisperse"))


@pytest.fixture(scope="module")
def hertz_64():
    """64 bidisperse disks under the default Hertz law, periodic, p = 1e-4."""
    return packing.jam(packing.Scene(n=64, pressure=1e-4, seed=3, contact_law="hertz"))


@pytest.fixture(scope="module")
def gravity_64():
    """64 bidisperse disks in a walled box under gravity g = 1e-4, pistons at p = 1e-3."""
    return packing.jam(packing.Scene(n=64, pressure=1e-3, seed=3, boundary="walls",
                                     gravity=1e-4))


def same(p, q):
    """Positions, radii and box bitwise equal, boundary and contact law the same."""
    np.testing.assert_array_equal(q.positions, p.positions)
    np.testing.assert_array_equal(q.radii, p.radii)
    assert (q.box.Lx, q.box.Ly) == (p.box.Lx, p.box.Ly)
    assert q.boundary == p.boundary and q.contact_law == p.contact_law


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


# -- writing and reading back ----------------------------------------------------------------

@pytest.mark.parametrize("which", ["periodic_256", "poly_64", "walls_128", "hertz_64"])
def test_round_trip_is_bitwise(which, request, tmp_path):
    p = request.getfixturevalue(which)
    script = p.to_lammps_data(tmp_path / "p.data")
    assert script == str(tmp_path / "p.in") and os.path.isfile(script)
    q = packing.Packing.from_lammps(tmp_path / "p.data")
    same(p, q)
    assert q.pressure == pytest.approx(p.pressure, rel=1e-10)
    # no temporary file is left beside the two
    assert sorted(os.listdir(tmp_path)) == ["p.data", "p.in"]


def test_files_are_deterministic(periodic_256, tmp_path):
    periodic_256.to_lammps_data(tmp_path / "a.data")
    periodic_256.to_lammps_data(tmp_path / "b.lmp")
    assert (tmp_path / "a.data").read_bytes() == (tmp_path / "b.lmp").read_bytes()
    a = (tmp_path / "a.in").read_text().replace("a.data", "X")
    assert a == (tmp_path / "b.in").read_text().replace("b.lmp", "X")


def test_data_file_layout(periodic_256, tmp_path):
    p = periodic_256
    p.to_lammps_data(tmp_path / "p.data")
    lines = (tmp_path / "p.data").read_text().splitlines()
    assert lines[0] == ("LAMMPS data file from hgrain: n=256 boundary=periodic "
                        "contact_law=harmonic")
    assert "256 atoms" in lines and "2 atom types" in lines and "Atoms # sphere" in lines
    assert f"0.0 {p.box.Lx!r} xlo xhi" in lines and "-0.5 0.5 zlo zhi" in lines
    rows = np.array([r.split() for r in lines[lines.index("Atoms # sphere") + 2:]], dtype=float)
    assert rows.shape == (256, 7)
    np.testing.assert_array_equal(rows[:, 0], np.arange(1, 257))
    np.testing.assert_array_equal(rows[:, 1], np.where(p.radii == 0.5, 1, 2))   # small first
    np.testing.assert_array_equal(rows[:, 2], 2 * p.radii)                       # diameters
    # density 3/(4r): LAMMPS's mass density × (4/3)π r³ is π r², hgrain's mass under gravity
    np.testing.assert_allclose(rows[:, 3] * 4 / 3 * math.pi * p.radii ** 3,
                               math.pi * p.radii ** 2, rtol=1e-15)
    assert np.all(rows[:, 6] == 0)


def test_script_holds_the_harmonic_coefficients(periodic_256, tmp_path):
    """harmonic/cut E = k (r_c − r)², r_c = σ_ij and k = 1/(2σ_ij²): U = ½ (δ/σ)²."""
    periodic_256.to_lammps_data(tmp_path / "p.data")
    text = (tmp_path / "p.in").read_text()
    assert "read_data       p.data" in text and "boundary        p p p" in text
    assert "pair_style      harmonic/cut" in text
    coeffs = [ln.split()[1:] for ln in text.splitlines() if ln.startswith("pair_coeff")]
    got = {(int(i), int(j)): (float(k), float(rc)) for i, j, k, rc in coeffs}
    assert got == {(1, 1): (0.5, 1.0), (1, 2): (0.5 / 1.2 ** 2, 1.2),
                   (2, 2): (0.5 / 1.4 ** 2, 1.4)}
    assert text.rstrip().endswith("run             0")


def test_script_of_many_sizes_and_other_laws_is_lepton_sphere(poly_64, hertz_64, walls_128):
    t = lmp.lammps_input(poly_64, "p.data")
    assert "pair_style      lepton/sphere" in t
    assert 'pair_coeff      * * "0.5*(max(s-r,0)/s)^2;s=radi+radj"' in t
    types, type_radii = lmp.size_types(poly_64.radii)
    assert type_radii is None and np.all(types == 1)
    t = lmp.lammps_input(hertz_64, "p.data")
    assert '"0.4*(max(s-r,0)/s)^2.5;s=radi+radj"' in t
    # walls: one group and one fix wall/harmonic per size, ε = 1/(2(2r)²), r_c = r
    t = lmp.lammps_input(walls_128, "p.data")
    assert "boundary        f f p" in t
    assert ("fix             wall1 size1 wall/harmonic xlo EDGE 0.5 1.0 0.5 xhi EDGE 0.5 1.0 0.5 "
            "ylo EDGE 0.5 1.0 0.5 yhi EDGE 0.5 1.0 0.5") in t
    assert f"wall2 size2 wall/harmonic xlo EDGE {0.5 / 1.4 ** 2!r} 1.0 0.7" in t
    assert t.count("energy yes virial yes") == 2


def test_what_lammps_cannot_represent_is_refused(tmp_path):
    hertz_walls = packing.Packing.from_arrays([[1.0, 1.0], [2.5, 1.0]], [0.5, 0.7], (4.0, 2.0),
                                              "walls", contact_law="hertz", warn=False)
    with pytest.raises(InputError, match="walled packing under the contact law 'hertz'"):
        hertz_walls.to_lammps_data(tmp_path / "p.data")
    r = 0.5 + 0.01 * np.arange(lmp.MAX_TYPES + 1)
    x = np.column_stack([1.0 + 2.0 * np.arange(r.size), np.ones(r.size)])
    many = packing.Packing.from_arrays(x, r, (2.0 * r.size + 1, 2.0), "walls", warn=False)
    with pytest.raises(InputError, match="17 disk sizes"):
        many.to_lammps_data(tmp_path / "p.data")
    with pytest.raises(InputError, match="must not end in .in"):
        many.to_lammps_data(tmp_path / "p.in")
    assert os.listdir(tmp_path) == []
    for scene in (packing.Scene(n=8, boundary="walls", contact_law="hertz_scaled"),
                  packing.Scene(n=64, boundary="walls", dispersity="polydisperse")):
        with pytest.raises(InputError, match="cannot be written for LAMMPS"):
            lmp.check_scene(scene)
    lmp.check_scene(packing.Scene(n=64, boundary="walls"))  # bidisperse walls: fine


# -- reading LAMMPS's own formats -------------------------------------------------------------

def atomic_file(p, tmp_path, *, header_n=None, rows=None, box=True):
    """``p`` as an atom_style atomic data file (types 1 small, 2 large; no sizes)."""
    n = p.n if header_n is None else header_n
    lines = ["a LAMMPS data file", "", f"{n} atoms", "2 atom types", ""]
    if box:
        lines += [f"0.0 {p.box.Lx!r} xlo xhi", f"0.0 {p.box.Ly!r} ylo yhi"]
    lines += ["-0.5 0.5 zlo zhi", "", "Masses", "", "1 1.0", "2 1.96", "", "Atoms # atomic", ""]
    types = np.where(p.radii == 0.5, 1, 2)
    body = [f"{k} {t} {x!r} {y!r} 0.0 0 0 0"
            for k, ((x, y), t) in enumerate(zip(p.positions.tolist(), types.tolist()), 1)]
    lines += body[:rows]
    return write(tmp_path, "atomic.data", "\n".join(lines) + "\n")


def test_atomic_data_file_maps_types_to_radii(periodic_256, tmp_path):
    path = atomic_file(periodic_256, tmp_path)
    q = packing.Packing.from_lammps(path, type_radii={1: 0.5, 2: 0.7})
    same(periodic_256, q)
    with pytest.raises(InputError, match="atom type 2 has no radius") as e:
        packing.Packing.from_lammps(path, type_radii={1: 0.5})
    assert repr(str(path)) in str(e.value)
    with pytest.raises(InputError, match=r"gives no atom sizes .*type_radii"):
        packing.Packing.from_lammps(path)


def test_dump_with_scaled_positions_diameters_and_frames(periodic_256, tmp_path):
    p = periodic_256
    L = np.array(tuple(p.box))
    frames = []
    for step, shift in ((0, 0.0), (100, 0.25)):
        s = (p.positions / L + shift) % 1.0
        rows = [f"{k} {t} {a!r} {b!r} 0 {2 * r!r}" for k, ((a, b), r, t) in
                enumerate(zip(s.tolist(), p.radii.tolist(), [1] * p.n), 1)][::-1]  # ids reversed
        frames += ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(p.n),
                   "ITEM: BOX BOUNDS pp pp pp", f"0 {p.box.Lx!r}", f"0 {p.box.Ly!r}", "-0.5 0.5",
                   "ITEM: ATOMS id type xs ys zs diameter", *rows]
    path = write(tmp_path, "d.dump", "\n".join(frames) + "\n")
    q = packing.Packing.from_lammps(path, frame=0)
    # xs L rounds once: within an ulp of L, and the same packing
    np.testing.assert_allclose(q.positions, p.positions, rtol=0, atol=4 * np.spacing(L.max()))
    np.testing.assert_array_equal(q.radii, p.radii)
    last = packing.Packing.from_lammps(path)  # the last frame: shifted by a quarter box
    d = last.positions - p.positions - 0.25 * L
    d -= L * np.round(d / L)
    assert np.abs(d).max() < 1e-12 and last.pressure == pytest.approx(p.pressure, rel=1e-6)
    with pytest.raises(InputError, match=r"holds 2 frame\(s\), got frame=2"):
        packing.Packing.from_lammps(path, frame=2)
    with pytest.raises(InputError, match="has a periodic box, got boundary='walls'"):
        packing.Packing.from_lammps(path, boundary="walls")


def test_dump_without_sizes_and_walled_flags(walls_128, tmp_path):
    p = walls_128
    types = np.where(p.radii == 0.5, 1, 2)
    rows = [f"{k} {t} {x!r} {y!r}" for k, ((x, y), t) in
            enumerate(zip(p.positions.tolist(), types.tolist()), 1)]
    text = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", str(p.n),
            "ITEM: BOX BOUNDS ff ff pp", f"0 {p.box.Lx!r}", f"0 {p.box.Ly!r}", "-0.5 0.5",
            "ITEM: ATOMS id type x y", *rows]
    path = write(tmp_path, "w.dump", "\n".join(text) + "\n")
    same(p, packing.Packing.from_lammps(path, type_radii={1: 0.5, 2: 0.7}))
    with pytest.raises(InputError, match="atom type 1 has no radius"):
        packing.Packing.from_lammps(path, type_radii={2: 0.7})


# -- bad and foreign files ---------------------------------------------------------------------

def one_line_error(path, **kw):
    with pytest.raises(InputError) as e:
        packing.Packing.from_lammps(path, **kw)
    msg = str(e.value)
    assert "\n" not in msg and repr(str(path)) in msg
    return msg


def test_truncated_and_miscounted_data_files(periodic_256, tmp_path):
    p = periodic_256
    p.to_lammps_data(tmp_path / "p.data")
    text = (tmp_path / "p.data").read_text()
    cut = write(tmp_path, "cut.data", text[: len(text) // 2])
    assert "truncated" in one_line_error(cut)
    fewer = atomic_file(p, tmp_path, header_n=p.n + 1)
    assert "ends after 256 of its 257 atoms" in one_line_error(fewer, type_radii={1: .5, 2: .7})
    more = atomic_file(p, tmp_path, header_n=p.n - 1)
    assert "more rows than the header's 255 atoms" in one_line_error(more,
                                                                     type_radii={1: .5, 2: .7})
    half_row = write(tmp_path, "row.data", text.rstrip("\n").rsplit(" ", 3)[0] + "\n")
    assert "columns" in one_line_error(half_row)


def test_missing_box_and_other_bad_headers(periodic_256, tmp_path):
    nobox = atomic_file(periodic_256, tmp_path, box=False)
    assert "no 'xlo xhi' header line: the box is missing" in one_line_error(
        nobox, type_radii={1: 0.5, 2: 0.7})
    periodic_256.to_lammps_data(tmp_path / "p.data")
    text = (tmp_path / "p.data").read_text()
    tri = write(tmp_path, "tri.data", text.replace("-0.5 0.5 zlo zhi",
                                                   "-0.5 0.5 zlo zhi\n0.3 0.0 0.0 xy xz yz"))
    assert "triclinic" in one_line_error(tri)
    full = write(tmp_path, "full.data", text.replace("Atoms # sphere", "Atoms # full"))
    assert "atom_style full is not read" in one_line_error(full)
    flat = text.splitlines()
    flat[-1] = flat[-1].rsplit(" ", 1)[0] + " 0.25"
    assert "not a 2D packing" in one_line_error(write(tmp_path, "z.data", "\n".join(flat)))
    rows = text.splitlines()
    first = rows.index("Atoms # sphere") + 2          # the row of atom 1, then atom 2
    dup = rows[:first + 1] + ["1" + rows[first + 1][1:]] + rows[first + 2:]
    assert "atom id 1 appears twice" in one_line_error(write(tmp_path, "dup.data",
                                                             "\n".join(dup)))
    typed = rows[:first] + ["1 3" + rows[first][3:]] + rows[first + 1:]
    assert "atom type 3 is outside the header's 2 atom types" in one_line_error(
        write(tmp_path, "t.data", "\n".join(typed)))
    with pytest.raises(InputError, match="gives every atom's size"):
        packing.Packing.from_lammps(tmp_path / "p.data", type_radii={1: 0.5, 2: 0.7})


def test_foreign_and_missing_files(tmp_path):
    assert "does not exist" in one_line_error(tmp_path / "none.data")
    assert "is a folder" in one_line_error(tmp_path)
    assert "is empty" in one_line_error(write(tmp_path, "empty.data", "\n\n"))
    assert "not a LAMMPS data file" in one_line_error(
        write(tmp_path, "csv.data", "x,y,r\n1,2,3\n"))
    binary = tmp_path / "b.bin"
    binary.write_bytes(bytes(range(256)) * 4)
    assert "not a text file" in one_line_error(binary)
    assert "has no Atoms section" in one_line_error(
        write(tmp_path, "h.data", "title\n\n2 atoms\n0 1 xlo xhi\n0 1 ylo yhi\n\nMasses\n\n1 1\n"))
    assert "not an ITEM" in one_line_error(write(tmp_path, "d.dump", "ITEM: TIMESTEP\n0\nhi\n"))
    assert "holds no ATOMS frame" in one_line_error(
        write(tmp_path, "e.dump", "ITEM: TIMESTEP\n0\n"))


# -- the command line --------------------------------------------------------------------------

def test_pack_writes_the_lammps_files(tmp_path, capsys):
    from hgrain.cli import main

    out = tmp_path / "p.npz"
    assert main(["pack", "--n", "32", "--pressure", "1e-3", "--seed", "1", "--out", str(out),
                 "--lammps", str(tmp_path / "p.data")]) == 0
    same(packing.Packing.load(out), packing.Packing.from_lammps(tmp_path / "p.data"))
    assert (tmp_path / "p.in").is_file()
    capsys.readouterr()
    for bad, why in ((tmp_path / "no" / "q.data", "does not exist"),
                     (tmp_path / "q.in", "must not end in .in")):
        assert main(["pack", "--n", "32", "--out", str(tmp_path / "q.npz"),
                     "--lammps", str(bad)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and why in err[0]
    assert main(["pack", "--n", "32", "--boundary", "walls", "--contact-law", "hertz",
                 "--out", str(tmp_path / "q.npz"), "--lammps", str(tmp_path / "q.data")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot be written for LAMMPS" in err[0]
    assert sorted(os.listdir(tmp_path)) == ["p.data", "p.in", "p.npz"]  # nothing jammed


# -- LAMMPS itself -----------------------------------------------------------------------------

def need_lammps():
    """LAMMPS's Python module, or skip, naming the extra that installs it."""
    try:
        return lmp.lammps_module()
    except ImportError as exc:
        pytest.skip(f"LAMMPS is not available ({str(exc).splitlines()[0]}): "
                    "pip install -e '.[interop]' (CI installs it)")


def run_lammps(p, tmp_path):
    """Start LAMMPS from the files hgrain writes for ``p``; its state after ``run 0``."""
    mod = need_lammps()
    p.to_lammps_data(tmp_path / "p.data")
    cwd = os.getcwd()
    lm = mod.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        os.chdir(tmp_path)          # the script names the data file by its base name
        lm.file("p.in")
        ids = lm.numpy.extract_atom("id")[: p.n]
        order = np.argsort(ids)
        out = dict(press=lm.get_thermo("press"), pe=lm.get_thermo("pe"),
                   x=np.array(lm.numpy.extract_atom("x")[: p.n, :2][order]),
                   f=np.array(lm.numpy.extract_atom("f")[: p.n, :2][order]),
                   mass=np.array(lm.numpy.extract_atom("rmass")[: p.n][order]))
        if p.boundary == "walls":
            ntypes = int(lm.extract_global("ntypes"))
            out["walls"] = sum(np.array([lm.extract_fix(f"wall{k}", 0, 1, j) for j in range(4)])
                               for k in range(1, ntypes + 1))
        lm.command("write_data again.data")
        lm.command("dump d all custom 1 again.dump id type x y z radius")
        lm.command("dump_modify d format float %.17g")
        lm.command("run 0")
    finally:
        os.chdir(cwd)
        lm.close()
    return out


def force_bound(p):
    """How far two codes' net forces on one disk may differ from rounding alone: each of up to
    z_max contacts moves by ~2√2 eps L in distance, times the stiffness df/dδ <= 1/σ_min² (or
    1/σ_min scaled; Hertz is softer at these overlaps)."""
    c = p.contacts
    z_max = int(np.bincount(c.a, minlength=p.n).max() + np.bincount(
        c.b[c.b >= 0], minlength=p.n).max())
    sig = 2.0 * float(p.radii.min())
    return z_max * 2 * math.sqrt(2) * np.finfo(float).eps * max(tuple(p.box)) * max(
        1 / sig ** 2, 1 / sig)


@pytest.mark.parametrize("which", ["periodic_256", "poly_64", "hertz_64", "walls_128",
                                   "gravity_64"])
def test_lammps_reads_the_packing_and_reports_its_pressure_and_forces(which, request, tmp_path):
    p = request.getfixturevalue(which)
    got = run_lammps(p, tmp_path)
    np.testing.assert_array_equal(got["x"], p.positions)      # LAMMPS read every digit
    np.testing.assert_allclose(got["mass"], math.pi * p.radii ** 2, rtol=1e-15)
    # energy: the contact law (and the walls, and gravity's m g y) in LAMMPS's terms
    assert got["pe"] == pytest.approx(p.energy, rel=1e-10)
    # forces: LAMMPS's net force on each disk is hgrain's to rounding, so max|F| is the
    # packing's residual
    c = p.contacts
    weight = math.pi * p.radii ** 2 * p.gravity if p.gravity else None
    F = net_forces(c.a, c.b, c.normal, p.law_forces(), p.n, weight)
    bound = force_bound(p)
    assert np.abs(got["f"] - F).max() <= bound
    f = p.law_forces()
    fbar = float(f[f > 0].mean())
    assert abs(np.hypot(*got["f"].T).max() / fbar - p.residual) <= bound / fbar
    assert p.converged and p.residual < 1e-8
    if p.gravity == 0:
        # the pressure: LAMMPS's 2D virial pressure (area V, zero velocities; walls part of the
        # virial) is the packing's p = (1/2V) Σ f d, docs/physics.md Eq. 1.3
        assert got["press"] == pytest.approx(p.pressure, rel=1e-10)
    if p.boundary == "walls":
        # LAMMPS's total force on each wall, per length: the packing's wall loads
        length = np.array([p.box.Ly, p.box.Ly, p.box.Lx, p.box.Lx])
        np.testing.assert_allclose(np.abs(got["walls"]) / length, p.wall_loads, rtol=1e-10)
    # and what LAMMPS writes itself reads back: a custom dump at 17 digits bitwise; write_data
    # (velocities, image flags, pair coefficients) with every coordinate, but diameters at 16
    # digits, within 2 ulp of 2r
    # (an imported packing knows no gravity: its disks' weights leave it off balance)
    q = packing.Packing.from_lammps(tmp_path / "again.dump", boundary=p.boundary,
                                    contact_law=p.contact_law, warn=p.gravity == 0)
    same(p, q)
    q = packing.Packing.from_lammps(tmp_path / "again.data", boundary=p.boundary,
                                    contact_law=p.contact_law, warn=False)
    np.testing.assert_array_equal(q.positions, p.positions)
    assert np.abs(q.radii - p.radii).max() <= 2 * np.spacing(p.radii.max())
