"""LAMMPS files: a packing written as a LAMMPS data file with the input script that reproduces
its contact law, and packings read from LAMMPS data files and text dumps.

**Writing** (:func:`write_lammps_data`, ``Packing.to_lammps_data``) gives two files:

* the *data file* (``read_data``), ``atom_style sphere``: one ``Atoms`` row ``id type diameter
  density x y z`` per disk, in the packing's order (ids 1 … n), positions and diameters 2r in
  full precision (Python's ``repr``, which reads back bitwise), z = 0, the box
  ``0 L_x xlo xhi``, ``0 L_y ylo yhi``, ``-0.5 0.5 zlo zhi``.  Types number the disk sizes,
  smallest first, when there are at most :data:`MAX_TYPES` of them; otherwise (polydisperse
  packings) every disk has type 1 and its size is its diameter alone.  The density is 3/(4r),
  so that LAMMPS's mass, density × (4/3)π r³ (LAMMPS takes a sphere's volume in 2D too), is
  π r², the mass hgrain's gravity acts on (docs/physics.md §1).  The title line records the
  boundary and the contact law, which :func:`read_lammps` reads back.
* the *input script* beside it (:func:`script_path`: the data file's name with its extension
  replaced by ``.in``; :func:`lammps_input` returns its text): ``units lj``, ``dimension 2``,
  the boundary (``p p p``; walls ``f f p``), ``read_data`` of the data file by its base name,
  the pair style and coefficients of the contact law, the walls and gravity of the packing,
  ``fix enforce2d`` and ``run 0`` with thermo output of the energy, pressure and largest force
  component.  Run it from the folder holding both files (``lmp -in p.in``).

The contact law (docs/physics.md §2) maps onto LAMMPS in lj units with ε = 1, hgrain's unit of
length (the small diameter) as LAMMPS's σ; the two then report the same energies, forces and
pressure, p = (1/2V) Σ f d (docs/physics.md Eq. 1.3) being LAMMPS's 2D virial pressure with the
area as V and zero velocities:

* ``harmonic`` (U = ½ (δ/σ)²) and ``harmonic_scaled`` (U = ½ σ (δ/σ)²) with one type per size:
  ``pair_style harmonic/cut``, E = k (r_c − r)² for r < r_c, one ``pair_coeff i j k r_c`` per
  type pair with r_c = σ_ij = r_i + r_j and k = 1/(2σ_ij²), or 1/(2σ_ij) scaled;
* every other case (``hertz``, ``hertz_scaled``, or more than :data:`MAX_TYPES` sizes):
  ``pair_style lepton/sphere`` (LAMMPS's LEPTON package) with the law written out in the
  disks' own radii, ``s = radi + radj``, e.g. ``0.4*(max(s-r,0)/s)^2.5`` for ``hertz``;
* walls (``boundary f f p``): a disk of radius r touches a wall at centre distance h < r with
  σ = 2r (Eq. 2.4); hgrain's four walls are the box edges, ``fix wall/harmonic`` on the faces
  ``xlo xhi ylo yhi EDGE`` per size (one group per type), E = ε (r_c − h)² with r_c = r and
  ε = 1/(2σ²), or 1/(2σ) scaled; ``fix_modify … energy yes virial yes`` makes the walls part of
  the energy and pressure (the pressure is then the mean wall load per length, as hgrain's).
  Walled packings under the Hertz laws are refused: LAMMPS's only exact wall for them,
  ``fix wall/lepton``, adds its virial with the opposite sign (LAMMPS 2025.7.22), so LAMMPS's
  pressure would not be the packing's.  Walled packings with more than :data:`MAX_TYPES` sizes
  are refused too (one group per size, and LAMMPS allows 32 groups);
* gravity (walls only): ``fix gravity g vector 0 -1 0`` on the masses π r².

**Reading** (:func:`read_lammps`, ``Packing.from_lammps``): a data file of ``atom_style
sphere`` or ``atomic`` (the style from the ``Atoms # style`` comment, else from the number of
columns), or a text dump (``ITEM: ATOMS`` with ``id``, ``type``, ``x y`` or ``xu yu`` or
``xs ys``, and ``radius`` or ``diameter`` where the sizes are not given by type).  Positions
are shifted by ``xlo``, ``ylo``; other sections and columns are skipped.  A file that is not
such a LAMMPS file raises one :class:`~packing.validation.InputError` line naming the file and
what is wrong.
"""

from __future__ import annotations

import math
import os
import re

import numpy as np

from packing import validation as v
from packing.atomic import atomic_path
from packing.law import DEFAULT_LAW, LAW_EXPONENT, SIGMA_SCALED, check_law

#: the most disk sizes written as types of their own (with more, every disk is type 1)
MAX_TYPES = 16
#: LAMMPS's wall faces of hgrain's walls 0 … 3 (left, right, bottom, top)
FACES = ("xlo", "xhi", "ylo", "yhi")
_TITLE = "LAMMPS data file from hgrain:"
_HARMONIC = ("harmonic", "harmonic_scaled")


# -- the types and the contact law ----------------------------------------------------------
def size_types(radii):
    """The LAMMPS type of every disk and the radius of every type.

    Parameters
    ----------
    radii : ndarray, shape (n,)
        Disk radii.

    Returns
    -------
    types : ndarray of int, shape (n,)
        1 … k, the k distinct radii numbered smallest first; all 1 when k > :data:`MAX_TYPES`.
    type_radii : ndarray, shape (k,) or None
        The radius of each type (ascending); None when the types do not carry the sizes.
    """
    radii = np.asarray(radii, dtype=float)
    sizes = np.unique(radii)
    if sizes.size > MAX_TYPES:
        return np.ones(radii.shape, dtype=np.int64), None
    return np.searchsorted(sizes, radii).astype(np.int64) + 1, sizes


def check_writable(boundary, contact_law, n_sizes) -> None:
    """Refuse what the LAMMPS files cannot represent faithfully (see the module docstring).

    Parameters
    ----------
    boundary : {"periodic", "walls"}
    contact_law : str
        One of :data:`packing.law.CONTACT_LAWS`.
    n_sizes : int
        The number of distinct disk radii (an upper bound is enough).

    Raises
    ------
    InputError
        Walls under a Hertz law, or walls with more than :data:`MAX_TYPES` sizes.
    """
    check_law(contact_law)
    if boundary != "walls":
        return
    if contact_law not in _HARMONIC:
        raise v.InputError(f"a walled packing under the contact law {contact_law!r} cannot be "
                           "written for LAMMPS: its exact wall (fix wall/lepton) adds the wall "
                           "virial with the wrong sign, so LAMMPS's pressure would differ")
    if n_sizes > MAX_TYPES:
        raise v.InputError(f"a walled packing with {n_sizes} disk sizes cannot be written for "
                           f"LAMMPS: its walls act per size group, at most {MAX_TYPES} sizes")


def check_scene(scene) -> None:
    """:func:`check_writable` for the packing a :class:`~packing.Scene` will give, before it
    is jammed (``hgrain pack --lammps``); raises :class:`InputError` as that function."""
    sizes = {"monodisperse": 1, "bidisperse": 2}.get(scene.dispersity, scene.n)
    check_writable(scene.boundary, scene.contact_law, sizes)


def _law_expression(law) -> str:
    """The law as a Lepton expression in r and s = radi + radj (docs/physics.md Eqs. 2.2-2.3)."""
    alpha = LAW_EXPONENT[law]
    power = "2" if alpha == 2.0 else "2.5"
    coeff = "0.5" if alpha == 2.0 else "0.4"
    scale = "*s" if SIGMA_SCALED[law] else ""
    return f"{coeff}{scale}*(max(s-r,0)/s)^{power};s=radi+radj"


def _stiffness(sigma, law) -> float:
    """k of E = k (σ − r)² for the harmonic laws: U = ½ (δ/σ)² or ½ σ (δ/σ)²."""
    return 0.5 / sigma if SIGMA_SCALED[law] else 0.5 / (sigma * sigma)


def _pair_lines(law, radii, type_radii) -> list[str]:
    if law in _HARMONIC and type_radii is not None:
        out = ["pair_style      harmonic/cut"]
        sizes = type_radii.tolist()
        for i, ri in enumerate(sizes, 1):
            for j in range(i, len(sizes) + 1):
                sigma = ri + sizes[j - 1]
                out.append(f"pair_coeff      {i} {j} {_stiffness(sigma, law)!r} {sigma!r}")
        return out
    cut = 2.0 * float(np.max(radii))
    return [f"pair_style      lepton/sphere {cut!r}",
            f'pair_coeff      * * "{_law_expression(law)}"']


def _wall_lines(law, type_radii) -> list[str]:
    out = []
    for k, r in enumerate(type_radii.tolist(), 1):
        eps = _stiffness(2.0 * r, law)
        faces = " ".join(f"{face} EDGE {eps!r} 1.0 {r!r}" for face in FACES)
        out += [f"group           size{k} type {k}",
                f"fix             wall{k} size{k} wall/harmonic {faces}",
                f"fix_modify      wall{k} energy yes virial yes"]
    return out


def _checked(packing):
    for attr in ("positions", "radii", "box", "boundary", "contact_law"):
        if not hasattr(packing, attr):
            raise v.InputError(f"packing must be a packing.Packing, got {type(packing).__name__}")
    radii = np.asarray(packing.radii, dtype=float)
    types, type_radii = size_types(radii)
    n_sizes = int(np.unique(radii).size)
    check_writable(packing.boundary, packing.contact_law, n_sizes)
    return radii, types, type_radii


# -- writing ----------------------------------------------------------------------------------
def script_path(path) -> str:
    """The input script written beside the data file ``path``: its extension replaced by
    ``.in`` (``p.data`` → ``p.in``; ``p`` → ``p.in``)."""
    path = os.fspath(path)
    return os.path.splitext(path)[0] + ".in"


def lammps_input(packing, data_file="packing.data") -> str:
    """The LAMMPS input script that reads ``data_file`` and reproduces the packing's physics.

    Parameters
    ----------
    packing : Packing
        The packing the data file holds (its boundary, contact law, sizes and gravity).
    data_file : str or path
        The data file the script reads (``read_data``), as LAMMPS will be given it: written
        next to the script by :func:`write_lammps_data`, which passes its base name.

    Returns
    -------
    str
        The script: units, dimension, boundary, ``read_data``, pair style and coefficients,
        walls and gravity where the packing has them, neighbour settings, ``fix enforce2d``,
        thermo output (step, pe, press, fmax; not normalised) and ``run 0``.

    Raises
    ------
    InputError
        A packing the files cannot represent (:func:`check_writable`).
    """
    radii, _, type_radii = _checked(packing)
    law = packing.contact_law
    walls = packing.boundary == "walls"
    gravity = float(getattr(packing, "gravity", 0.0) or 0.0)
    pressure = float(getattr(packing, "pressure", math.nan))
    lines = [f"# LAMMPS input for the hgrain packing in {os.fspath(data_file)}: "
             f"{radii.size} disks, boundary {packing.boundary}, contact law {law}",
             f"# hgrain's pressure of it: {pressure!r} (docs/physics.md Eq. 1.3)",
             "units           lj",
             "dimension       2",
             f"boundary        {'f f p' if walls else 'p p p'}",
             "atom_style      sphere",
             f"read_data       {os.fspath(data_file)}"]
    lines += _pair_lines(law, radii, type_radii)
    if walls:
        lines += _wall_lines(law, type_radii)
    if gravity > 0:
        lines += [f"fix             weight all gravity {gravity!r} vector 0 -1 0",
                  "fix_modify      weight energy yes"]
    lines += ["neighbor        0.3 bin",
              "neigh_modify    delay 0 every 1 check yes",
              "fix             2d all enforce2d",
              "thermo_style    custom step pe press fmax",
              "thermo_modify   norm no format float %.17g",
              "run             0"]
    return "\n".join(lines) + "\n"


def data_text(packing) -> str:
    """The text of the LAMMPS data file of ``packing`` (module docstring), deterministic: the
    same packing gives the same bytes.

    Raises
    ------
    InputError
        A packing the files cannot represent (:func:`check_writable`).
    """
    radii, types, type_radii = _checked(packing)
    n = radii.size
    Lx, Ly = float(packing.box[0]), float(packing.box[1])
    ntypes = 1 if type_radii is None else type_radii.size
    lines = [f"{_TITLE} n={n} boundary={packing.boundary} contact_law={packing.contact_law}",
             "",
             f"{n} atoms",
             f"{ntypes} atom types",
             "",
             f"0.0 {Lx!r} xlo xhi",
             f"0.0 {Ly!r} ylo yhi",
             "-0.5 0.5 zlo zhi",
             "",
             "Atoms # sphere",
             ""]
    pos = np.asarray(packing.positions, dtype=float)
    # .tolist(): Python floats, whose repr reads back bitwise (a numpy scalar's is np.float64(…))
    for k, ((x, y), r, t) in enumerate(zip(pos.tolist(), radii.tolist(), types.tolist()), 1):
        lines.append(f"{k} {t} {2.0 * r!r} {0.75 / r!r} {x!r} {y!r} 0.0")
    return "\n".join(lines) + "\n"


def write_lammps_data(packing, path) -> str:
    """Write ``packing`` as a LAMMPS data file and its input script beside it (atomically).

    Parameters
    ----------
    packing : Packing
        Periodic with any contact law and any sizes; walled under the harmonic laws with at
        most :data:`MAX_TYPES` sizes (:func:`check_writable`).
    path : str or path
        The data file; the script goes to :func:`script_path` (``path`` with ``.in`` for its
        extension), and names the data file by its base name.

    Returns
    -------
    str
        The path of the input script.

    Raises
    ------
    InputError
        A packing the files cannot represent; a data file name ending in ``.in`` (the script
        would take its place).
    OSError
        The folder does not exist or cannot be written.  Neither file is then left behind.
    """
    path = os.fspath(path)
    script = script_path(path)
    if os.path.abspath(script) == os.path.abspath(path):
        raise v.InputError(f"LAMMPS data file {path!r} must not end in .in: its input script "
                           f"is written beside it as {script!r}")
    data = data_text(packing)
    text = lammps_input(packing, os.path.basename(path))
    with atomic_path(path) as tmp_data, atomic_path(script) as tmp_script:
        with open(tmp_data, "w") as fh:
            fh.write(data)
        with open(tmp_script, "w") as fh:
            fh.write(text)
    return script


# -- reading ----------------------------------------------------------------------------------
def _number(tok):
    try:
        return float(tok)
    except ValueError:
        return None


def _ints(col, what, where):
    """Integers from a float column (ids and types), or an InputError."""
    if not np.all(np.isfinite(col)) or np.any(col != np.round(col)):
        bad = int(np.flatnonzero(~np.isfinite(col) | (col != np.round(col)))[0])
        raise v.InputError(f"{where}: {what} must be integers, got {col[bad]!r} in row {bad + 1}")
    return col.astype(np.int64)


def _id_order(ids, where):
    """The order that sorts the atoms by id; an InputError where an id appears twice."""
    order = np.argsort(ids, kind="stable")
    twice = np.flatnonzero(np.diff(ids[order]) == 0)
    if twice.size:
        raise v.InputError(f"{where}: atom id {int(ids[order][twice[0]])} appears twice")
    return order


def _rows(lines, start, count, where, what):
    """``count`` rows of numbers from ``lines[start:]`` (comments stripped) as a 2D array."""
    rows = []
    for k in range(count):
        if start + k >= len(lines):
            raise v.InputError(f"{where} ends after {k} of its {count} {what} (truncated?)")
        text = lines[start + k].split("#", 1)[0].split()
        vals = [_number(t) for t in text]
        if not vals or any(x is None for x in vals):
            raise v.InputError(f"{where}: line {start + k + 1} is not a row of numbers: "
                               f"{lines[start + k].strip()[:60]!r}")
        rows.append(vals)
    if len({len(r) for r in rows}) > 1:
        raise v.InputError(f"{where}: the {what} rows have different numbers of columns")
    return np.array(rows, dtype=float).reshape(count, -1)


def _sized(where, types, sizes, type_radii):
    """Radii from the file's sizes, or from ``type_radii`` by type."""
    if sizes is not None:
        if type_radii is not None:
            raise v.InputError(f"{where} gives every atom's size: pass type_radii only for files "
                               "without a diameter or radius column")
        return sizes
    if type_radii is None:
        raise v.InputError(f"{where} gives no atom sizes (atom_style atomic, or a dump without "
                           "a radius or diameter column): pass type_radii={type: radius}")
    if not isinstance(type_radii, dict):
        raise v.InputError(f"type_radii must be a dict {{type: radius}}, got {type_radii!r}")
    table = {}
    for t, r in type_radii.items():
        t = v.integer("a type of type_radii", t, minimum=1)
        table[t] = v.real(f"type_radii[{t}]", r, positive=True)
    missing = sorted(set(np.unique(types).tolist()) - set(table))
    if missing:
        raise v.InputError(f"{where}: atom type {missing[0]} has no radius in type_radii "
                           f"(types {', '.join(map(str, sorted(table)))} given)")
    return np.array([table[t] for t in types.tolist()], dtype=float)


def _hgrain_title(title):
    """(boundary, contact_law) recorded by hgrain's data files, or (None, None)."""
    if not title.startswith(_TITLE):
        return None, None
    b = re.search(r"\bboundary=(\S+)", title)
    law = re.search(r"\bcontact_law=(\S+)", title)
    return (b.group(1) if b else None), (law.group(1) if law else None)


def _box_pair(where, text, value):
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise v.InputError(f"{where}: the box line {text!r} must have finite lo < hi")
    return lo, hi


_HEADER = {"atoms": 1, "atom types": 1, "xlo xhi": 2, "ylo yhi": 2, "zlo zhi": 2,
           "xy xz yz": 3}


def _read_data(lines, where, type_radii):
    """Positions, radii, (xlo, xhi), (ylo, yhi) and the title line of a data file."""
    title = lines[0].strip() if lines else ""
    head, k = {}, 1
    while k < len(lines):
        text = lines[k].split("#", 1)[0].strip()
        if not text:
            k += 1
            continue
        words = text.split()
        if _number(words[0]) is None:
            break                                            # the first section
        for key, count in _HEADER.items():
            tail = words[count:]
            if " ".join(tail) == key and all(_number(w) is not None for w in words[:count]):
                head[key] = [float(w) for w in words[:count]]
                break
        k += 1
    if "atoms" not in head:
        raise v.InputError(f"{where} is not a LAMMPS data file (no 'N atoms' header line)")
    n = head["atoms"][0]
    if n != int(n) or n < 2:
        raise v.InputError(f"{where}: the header must give at least 2 atoms, got {n:g}")
    n = int(n)
    for key in ("xlo xhi", "ylo yhi"):
        if key not in head:
            raise v.InputError(f"{where} has no '{key}' header line: the box is missing")
    if "xy xz yz" in head and any(head["xy xz yz"]):
        raise v.InputError(f"{where} has a triclinic box (xy xz yz = "
                           f"{' '.join(f'{t:g}' for t in head['xy xz yz'])}): hgrain's boxes "
                           "are rectangles")
    xb = _box_pair(where, "xlo xhi", head["xlo xhi"])
    yb = _box_pair(where, "ylo yhi", head["ylo yhi"])
    atoms = None
    while k < len(lines):
        raw = lines[k]
        text = raw.split("#", 1)[0].strip()
        if text and _number(text.split()[0]) is None:
            if text == "Atoms":
                if atoms is not None:
                    raise v.InputError(f"{where} has two Atoms sections")
                hint = raw.split("#", 1)[1].strip() if "#" in raw else ""
                atoms = (k, hint)
        k += 1
    if atoms is None:
        raise v.InputError(f"{where} has no Atoms section")
    k, hint = atoms
    k += 1
    while k < len(lines) and not lines[k].split("#", 1)[0].strip():
        k += 1
    rows = _rows(lines, k, n, f"{where}: the Atoms section", "atoms")
    # the section must end here: a further row of numbers means more atoms than the header says
    after = k + n
    if after < len(lines):
        nxt = lines[after].split("#", 1)[0].split()
        if nxt and all(_number(t) is not None for t in nxt):
            raise v.InputError(f"{where}: the Atoms section holds more rows than the header's "
                               f"{n} atoms")
    style = hint.split()[0] if hint else {5: "atomic", 8: "atomic", 7: "sphere",
                                          10: "sphere"}.get(rows.shape[1])
    if style not in ("sphere", "atomic"):
        got = f"atom_style {style}" if style else f"Atoms rows of {rows.shape[1]} columns"
        raise v.InputError(f"{where}: {got} is not read (atom_style sphere or atomic only)")
    width = 7 if style == "sphere" else 5
    if rows.shape[1] not in (width, width + 3):
        raise v.InputError(f"{where}: atom_style {style} rows have {width} columns (or "
                           f"{width + 3} with image flags), got {rows.shape[1]}")
    ids = _ints(rows[:, 0], "atom ids", where)
    types = _ints(rows[:, 1], "atom types", where)
    order = _id_order(ids, where)
    rows, types, ids = rows[order], types[order], ids[order]
    if "atom types" in head and np.any((types < 1) | (types > head["atom types"][0])):
        bad = int(types[(types < 1) | (types > head["atom types"][0])][0])
        raise v.InputError(f"{where}: atom type {bad} is outside the header's "
                           f"{int(head['atom types'][0])} atom types")
    if style == "sphere":
        d = rows[:, 2]
        if not np.all(d > 0):
            bad = int(np.flatnonzero(~(d > 0))[0])
            raise v.InputError(f"{where}: atom {ids[bad]} has diameter {d[bad]!r} "
                               "(disks need diameters > 0)")
        sizes = 0.5 * d
        xyz = rows[:, 4:7]
    else:
        sizes = None
        xyz = rows[:, 2:5]
    _flat(where, xyz[:, 2])
    radii = _sized(where, types, sizes, type_radii)
    return xyz[:, :2], radii, xb, yb, title


def _flat(where, z):
    if z.size and not np.all(z == z[0]):
        raise v.InputError(f"{where}: the atoms lie at different z ({z.min():g} … {z.max():g}): "
                           "not a 2D packing")


_XCOLS = (("x", "y", False), ("xu", "yu", False), ("xs", "ys", True), ("xsu", "ysu", True))


def _read_dump(lines, where, type_radii, frame):
    """Positions, radii, (xlo, xhi), (ylo, yhi) and the boundary of one frame of a text dump."""
    frames, k = [], 0
    current = {}
    while k < len(lines):
        line = lines[k].strip()
        if not line:
            k += 1
            continue
        if not line.startswith("ITEM:"):
            raise v.InputError(f"{where}: line {k + 1} is not an ITEM of a LAMMPS dump: "
                               f"{line[:60]!r}")
        item = line[5:].strip()
        if item.startswith("TIMESTEP"):
            current = {}
            k += 2
        elif item.startswith("NUMBER OF ATOMS"):
            rows = _rows(lines, k + 1, 1, f"{where}: NUMBER OF ATOMS", "lines")
            current["n"] = rows[0, 0]
            k += 2
        elif item.startswith("BOX BOUNDS"):
            flags = item.split()[2:]
            if flags[:3] == ["xy", "xz", "yz"]:
                raise v.InputError(f"{where} has a triclinic box: hgrain's boxes are rectangles")
            current["flags"] = flags
            current["box"] = _rows(lines, k + 1, 3, f"{where}: BOX BOUNDS", "lines")
            k += 4
        elif item.startswith("ATOMS"):
            if "n" not in current or "box" not in current:
                raise v.InputError(f"{where}: an ATOMS item without NUMBER OF ATOMS and BOX "
                                   "BOUNDS before it")
            n = current["n"]
            if n != int(n) or n < 2:
                raise v.InputError(f"{where}: NUMBER OF ATOMS must be at least 2, got {n:g}")
            current["columns"] = item.split()[1:]
            current["start"] = k + 1
            frames.append(current)
            k += 1 + int(n)
        else:
            k += 1
            while k < len(lines) and not lines[k].strip().startswith("ITEM:"):
                k += 1
    if not frames:
        raise v.InputError(f"{where} holds no ATOMS frame")
    frame = v.integer("frame", frame)
    if not -len(frames) <= frame < len(frames):
        raise v.InputError(f"{where} holds {len(frames)} frame(s), got frame={frame}")
    fr = frames[frame]
    n, cols = int(fr["n"]), fr["columns"]
    rows = _rows(lines, fr["start"], n, f"{where}: the ATOMS item", "atoms")
    if rows.shape[1] != len(cols):
        raise v.InputError(f"{where}: ATOMS names {len(cols)} columns, its rows hold "
                           f"{rows.shape[1]}")
    col = {name: rows[:, j] for j, name in enumerate(cols)}
    xb = _box_pair(where, "x bounds", fr["box"][0, :2])
    yb = _box_pair(where, "y bounds", fr["box"][1, :2])
    for xc, yc, scaled in _XCOLS:
        if xc in col and yc in col:
            x, y = col[xc], col[yc]
            if scaled:
                x = xb[0] + x * (xb[1] - xb[0])
                y = yb[0] + y * (yb[1] - yb[0])
            break
    else:
        raise v.InputError(f"{where}: ATOMS has no position columns (x y, xu yu, xs ys or "
                           f"xsu ysu), got {' '.join(cols)}")
    for zc in ("z", "zu", "zs", "zsu"):
        if zc in col:
            _flat(where, col[zc])
            break
    order = np.arange(n)
    if "id" in col:
        order = _id_order(_ints(col["id"], "atom ids", where), where)
    types = _ints(col["type"], "atom types", where)[order] if "type" in col else None
    sizes = col["radius"] if "radius" in col else (0.5 * col["diameter"] if "diameter" in col
                                                  else None)
    if sizes is not None:
        sizes = sizes[order]
        if not np.all(sizes > 0):
            raise v.InputError(f"{where}: atom sizes must be > 0, got {sizes.min()!r}")
    elif types is None:
        raise v.InputError(f"{where}: ATOMS has neither a radius or diameter column nor a type "
                           "column to map to radii")
    radii = _sized(where, types, sizes, type_radii)
    flags = fr["flags"]
    boundary = None
    if len(flags) >= 2:
        periodic = [f == "pp" for f in flags[:2]]
        if periodic[0] != periodic[1]:
            raise v.InputError(f"{where}: the box is periodic along one axis only "
                               f"({' '.join(flags)}): hgrain's boxes are periodic or walled")
        boundary = "periodic" if periodic[0] else "walls"
    return np.column_stack([x, y])[order], radii, xb, yb, boundary


def read_lammps(path, *, type_radii=None, boundary=None, contact_law=None, frame=-1,
                warn=True):
    """Read a packing from a LAMMPS data file or text dump.

    Parameters
    ----------
    path : str or path
        A data file (``atom_style sphere`` or ``atomic``; as :func:`write_lammps_data` or
        LAMMPS's ``write_data`` writes it) or a text dump (``dump custom … id type x y
        radius``, any of the position and size columns of the module docstring).
    type_radii : dict of int to float, optional
        The radius of each atom type (small diameter = 1, so radius 0.5 for the small disks of
        the default mixture), for files without sizes: ``atom_style atomic``, or a dump
        without a ``radius`` or ``diameter`` column.  Refused for files that give sizes.
    boundary : {"periodic", "walls"}, optional
        Default: a dump's box flags (``pp pp`` periodic, anything else walls); for a data file
        the boundary its hgrain title line records, else periodic (a data file does not say).
        Given, it must agree with a dump's flags.
    contact_law : str, optional
        One of :data:`packing.law.CONTACT_LAWS`; default: what an hgrain data file records,
        else ``harmonic`` (``Packing.from_arrays``).
    frame : int
        The frame of a dump with several (default the last); ignored for data files.
    warn : bool
        ``Packing.from_arrays``'s law-balance warning (default True).

    Returns
    -------
    Packing
        Made by ``Packing.from_arrays``: positions shifted by (xlo, ylo), in the atoms' id
        order; radii; box (xhi − xlo, yhi − ylo).  An hgrain data file reads back bitwise.

    Raises
    ------
    InputError
        One line naming the file and what is wrong: missing, not text, not a LAMMPS data file
        or dump, no box, a triclinic or 3D configuration, an atom count that disagrees with the
        header (a truncated file), an atom style other than sphere or atomic, an atom type
        without a radius, a boundary that contradicts the file.
    """
    from packing.packing import Packing  # lazy: packing.packing builds on this module

    path = os.fspath(path)
    where = f"LAMMPS file {path!r}"
    if not os.path.exists(path):
        raise v.InputError(f"{where} does not exist")
    if os.path.isdir(path):
        raise v.InputError(f"{where} is a folder, not a data file or dump")
    if boundary is not None:
        v.choice("boundary", boundary, ("periodic", "walls"))
    if contact_law is not None:
        check_law(contact_law)
    if not isinstance(warn, bool):
        raise v.InputError(f"warn must be True or False, got {warn!r}")
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except UnicodeDecodeError:
        raise v.InputError(f"{where} is not a text file (a binary dump or another format)") \
            from None
    lines = text.splitlines()
    first = next((ln.strip() for ln in lines if ln.strip()), "")
    if not first:
        raise v.InputError(f"{where} is empty")
    if first.startswith("ITEM:"):
        x, radii, xb, yb, found = _read_dump(lines, where, type_radii, frame)
        if boundary is not None and found is not None and boundary != found:
            raise v.InputError(f"{where} has a {found} box, got boundary={boundary!r}")
        boundary = boundary or found or "periodic"
    else:
        x, radii, xb, yb, title = _read_data(lines, where, type_radii)
        b_title, law_title = _hgrain_title(title)
        boundary = boundary or (b_title if b_title in ("periodic", "walls") else "periodic")
        if contact_law is None and law_title is not None:
            contact_law = check_law(law_title, f"contact_law in the title of {where}")
    L = (xb[1] - xb[0], yb[1] - yb[0])
    if xb[0] != 0.0 or yb[0] != 0.0:
        x = x - np.array([xb[0], yb[0]])
    try:
        return Packing.from_arrays(x, radii, L, boundary,
                                   contact_law=contact_law or DEFAULT_LAW, warn=warn)
    except v.InputError as exc:
        raise v.InputError(f"{where}: {exc}") from None


# -- running LAMMPS ---------------------------------------------------------------------------
def lammps_module():
    """LAMMPS's Python module (optional), with the MPI runtime it links loaded.

    The ``lammps`` wheel links the MPI library of the ``mpich`` wheel (``libmpi.so.12``), which
    that wheel installs into the environment's ``lib/``, off the library path.  Where the loader
    cannot find it by name, it is loaded here by its full path first, so that
    ``LD_LIBRARY_PATH`` need not be set.

    Returns
    -------
    module
        ``lammps`` (``lammps_module().lammps(cmdargs=[...])`` starts an instance).

    Raises
    ------
    ImportError
        LAMMPS is not installed (``pip install lammps mpich``), or its MPI runtime is not
        found.
    """
    import ctypes
    import sys
    from importlib.metadata import PackageNotFoundError, distribution

    import lammps

    name = "libmpi.12.dylib" if sys.platform == "darwin" else "libmpi.so.12"
    try:
        ctypes.CDLL(name, mode=ctypes.RTLD_GLOBAL)
    except OSError as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        try:
            files = [f for f in (distribution("mpich").files or []) if f.name == name]
        except PackageNotFoundError:
            files = []
        if not files:
            raise ImportError(f"LAMMPS's MPI runtime is not found ({reason}): pip install "
                              "mpich, or put its lib/ on the library path") from None
        ctypes.CDLL(str(files[0].locate()), mode=ctypes.RTLD_GLOBAL)
    return lammps
