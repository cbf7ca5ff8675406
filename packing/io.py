"""Packing files: the .npz master copy, exports to GSD and extended XYZ, and streaming many
packings from files and folders (:func:`iter_packings`).

The .npz is a zip of ``.npy`` arrays (no pickle) with a format tag and version number.  It is
written deterministically (fixed zip timestamps, fixed member order), so the same packing gives
bitwise the same file, and atomically (temporary name, then rename), so an interrupted write
never leaves a partial file.  Loading checks the tag, the version, the shapes and the values and
answers a bad file with one :class:`~packing.validation.InputError` line.
"""

from __future__ import annotations

import io as _io
import json
import math
import os
import zipfile
import zlib
from typing import Iterator

import numpy as np

from packing import validation as v
from packing.atomic import atomic_path
from packing.validation import frozen as _frozen
from packing.convergence import JamStatus, mean_contact_force, status_from_text, verdict
from packing.law import CONTACT_LAWS, DEFAULT_LAW, FORMAT1_NAMES
from packing.packing import Box, Packing
from packing.scene import Scene

FORMAT = "hgrain-packing"
#: 2: the contact-law names of packing.law (``harmonic``/``hertz`` are U = (ε/α)(δ/σ)^α).
#: Files of version 1 were written when those names meant the σ-scaled law: they load as
#: ``harmonic_scaled``/``hertz_scaled`` (packing.law.FORMAT1_NAMES), with their own forces.
#: 3: an optional ``positions_lo`` array, the low parts of double-double centres
#: (:func:`packing.decompress`, :func:`packing.refine`; periodic or walled); files without it
#: load with ``positions_lo = None``.
VERSION = 3
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def _json_safe(obj):
    """``obj`` with non-finite floats as None and dict keys as strings (for strict JSON)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {str(k): _json_safe(x) for k, x in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(x) for x in obj]
    return obj


def write_npz(path, arrays: dict) -> None:
    """Write ``arrays`` (name → ndarray) as a deterministic .npz, atomically."""
    with atomic_path(path, suffix=".npz") as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name in sorted(arrays):
                buf = _io.BytesIO()
                np.lib.format.write_array(buf, np.asarray(arrays[name]), allow_pickle=False)
                info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_TIME)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, buf.getvalue())


def read_npz(path, what="file") -> dict:
    """Read every array of an .npz (no pickle) or raise a one-line InputError."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise v.InputError(f"{what} {path!r} does not exist")
    if os.path.isdir(path):
        raise v.InputError(f"{what} {path!r} is a folder, not an .npz file")
    try:
        data = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise v.InputError(f"{what} {path!r} is not a readable .npz ({_first_line(exc)})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):  # a bare .npy array or a pickle refused
        raise v.InputError(f"{what} {path!r} is not an .npz archive (a single array)")
    try:
        with data:
            return {k: np.array(data[k]) for k in data.files}
    except (zipfile.BadZipFile, zlib.error, NotImplementedError, EOFError, OSError, ValueError,
            KeyError, TypeError) as exc:
        # corrupt deflate data (zlib.error), an unknown compression method
        # (NotImplementedError), CRC mismatches (BadZipFile), truncated members (EOFError)
        raise v.InputError(f"{what} {path!r} is not a readable .npz ({_first_line(exc)})") from None


def _first_line(exc) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def save_packing(p, path) -> None:
    meta = json.dumps(_json_safe(p.meta()), sort_keys=True)
    arrays = dict(
        format=np.array(FORMAT), version=np.array(VERSION, dtype=np.int64),
        positions=np.asarray(p.positions, dtype=np.float64),
        radii=np.asarray(p.radii, dtype=np.float64),
        box=np.array([p.box.Lx, p.box.Ly], dtype=np.float64), meta=np.array(meta),
    )
    if p.positions_lo is not None:
        arrays["positions_lo"] = np.asarray(p.positions_lo, dtype=np.float64)
    write_npz(path, arrays)


def check_format(data, path, fmt: str, newest: int, what: str) -> int:
    """The format version of a file read by :func:`read_npz`, checked; the one format check of
    hgrain's versioned files (packings here, recursion results in :mod:`entropy.recursion.result`).

    Parameters
    ----------
    data : dict of ndarray
        The arrays of the file (:func:`read_npz`).
    path : str or path
        The file, named in the messages.
    fmt : str
        The format tag the file must carry in its ``format`` array (``"hgrain-packing"``).
    newest : int
        The newest version this hgrain reads.
    what : str
        What the file is, for the messages (``"packing file"``).

    Returns
    -------
    int
        The version, 1 … ``newest``.

    Raises
    ------
    InputError
        No or another format tag; no integer version >= 1; a version above ``newest``.
    """
    if "format" not in data or str(data["format"]) != fmt:
        raise v.InputError(f"{path!r} is not an hgrain {what} (no '{fmt}' format tag)")
    ver = data.get("version")
    if ver is None or ver.shape != () or ver.dtype.kind not in "iu" or int(ver) < 1:
        raise v.InputError(f"{path!r} has no valid format version (an integer >= 1)")
    version = int(ver)
    if version > newest:
        raise v.InputError(f"{path!r} was written by a newer hgrain (format version {version}; "
                           f"this one reads <= {newest}): upgrade hgrain")
    return version


def load_packing(path):
    path = os.fspath(path)
    data = read_npz(path, "packing file")
    version = check_format(data, path, FORMAT, VERSION, "packing file")
    for key in ("positions", "radii", "box", "meta"):
        if key not in data:
            raise v.InputError(f"{path!r} is missing the array {key!r}")
    for key in ("positions", "radii", "box"):
        if data[key].dtype.kind not in "fiu":
            raise v.InputError(f"{key} in {path!r} must be real numbers, got dtype "
                               f"{data[key].dtype}")
    try:
        meta = json.loads(str(data["meta"]))
    except json.JSONDecodeError:
        raise v.InputError(f"{path!r} has a corrupt metadata record") from None
    if not isinstance(meta, dict):
        raise v.InputError(f"{path!r} has a corrupt metadata record")
    x = v.array(f"positions in {path!r}", data["positions"], shape=(None, 2))
    n = x.shape[0]
    if n < 2:
        raise v.InputError(f"positions in {path!r} must hold at least 2 disks, got {n}")
    r = v.array(f"radii in {path!r}", data["radii"], shape=(n,), positive=True)
    L = v.array(f"box in {path!r}", data["box"], shape=(2,), positive=True)
    boundary = meta.get("boundary")
    v.choice(f"boundary in {path!r}", boundary, ("periodic", "walls"))
    if boundary == "walls":
        bad = np.flatnonzero(~((x >= 0) & (x <= L)).all(axis=1))
        if bad.size:
            raise v.InputError(f"positions in {path!r} must lie inside the walls, got "
                               f"{tuple(x[bad[0]])} at index {bad[0]}")
    law = meta.get("contact_law", DEFAULT_LAW)
    if version == 1:
        v.choice(f"contact_law in {path!r}", law, tuple(FORMAT1_NAMES))
    else:
        v.choice(f"contact_law in {path!r}", law, CONTACT_LAWS)
    law = format1_law(law) if version == 1 else law
    scene = None
    if meta.get("scene") is not None:
        rec = meta["scene"]
        if version == 1 and isinstance(rec, dict):
            rec = format1_scene(rec)
        try:
            scene = Scene.from_json(json.dumps(rec))
        except (v.InputError, TypeError) as exc:
            raise v.InputError(f"scene record in {path!r}: {_first_line(exc)}") from None
        if scene.n != n or scene.boundary != boundary:
            raise v.InputError(f"{path!r} is inconsistent: its scene has n={scene.n}, "
                               f"boundary={scene.boundary!r} but the file holds {n} disks, "
                               f"boundary={boundary!r}")

    def num(key, default=math.nan, kind=float):
        val = meta.get(key, default)
        if val is None:
            return default
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise v.InputError(f"{key} in {path!r} must be a number, got {val!r}")
        if kind is int and float(val) != int(val):
            raise v.InputError(f"{key} in {path!r} must be an integer, got {val!r}")
        return kind(val)

    converged = meta.get("converged", False)
    if not isinstance(converged, bool):
        raise v.InputError(f"converged in {path!r} must be true or false, got {converged!r}")
    message = str(meta.get("status", ""))
    status = _jam_status(meta, converged, path)
    if status is None:
        status = status_from_text(message, converged)
    wl = meta.get("wall_loads")
    if wl is not None:
        wl = v.array(f"wall_loads in {path!r}", _numbers(wl, "wall_loads", path), shape=(4,))
    lo = _low_parts(data, path, x)
    p = Packing(
        positions=_frozen(x), radii=_frozen(r), box=Box(float(L[0]), float(L[1])),
        boundary=boundary, scene=scene, contact_law=law, pressure=num("pressure"),
        energy=num("energy"), residual=num("residual"), status=status, message=message,
        steps=num("steps", 0, int), seconds=num("seconds", 0.0), ftol=num("ftol"),
        ptol=num("ptol"), wall_loads=None if wl is None else _frozen(wl),
        positions_lo=lo,
    )
    if "jam_status" not in meta and p.converged:
        # written before the status enum, when meeting the tolerances was enough: judge the
        # packing as jam does now (residual against the weakest contact, rigid backbone)
        status, message = verdict(p, mean_contact_force(p))
        if status is not JamStatus.CONVERGED:
            p = p._judged(status, message)
    return p


def _low_parts(data, path, x):
    """The file's ``positions_lo`` (format 3), checked against its positions, or None."""
    if "positions_lo" not in data:
        return None
    lo = data["positions_lo"]
    if lo.dtype.kind != "f":
        raise v.InputError(f"positions_lo in {path!r} must be real numbers, got dtype {lo.dtype}")
    lo = v.array(f"positions_lo in {path!r}", lo, shape=x.shape)
    # a low part is at most half an ulp of its high part (a rounded double-double)
    big = np.abs(lo) > np.spacing(np.abs(x))
    if big.any():
        i = int(np.flatnonzero(big.any(axis=1))[0])
        raise v.InputError(f"positions_lo in {path!r} must be below an ulp of positions, got "
                           f"{tuple(lo[i])} against {tuple(x[i])} at index {i}")
    return _frozen(lo)


def format1_law(name):
    """The contact law that a name of format 1 (packing files, ensemble manifests) meant:
    ``harmonic`` → ``harmonic_scaled``, ``hertz`` → ``hertz_scaled``; other values unchanged
    (for the caller to reject)."""
    return FORMAT1_NAMES.get(name, name) if isinstance(name, str) else name


def format1_scene(rec: dict) -> dict:
    """A scene record of format 1 with its contact law renamed (:func:`format1_law`); a record
    without one had the default of then, the scaled harmonic law."""
    rec = dict(rec)
    rec["contact_law"] = format1_law(rec.get("contact_law", "harmonic"))
    return rec


def _jam_status(meta, converged, path):
    """The file's ``jam_status`` record as a JamStatus, consistent with ``converged``; None for
    files written before it existed (the caller derives it from ``converged`` and the
    message)."""
    if "jam_status" not in meta:
        return None
    raw = meta["jam_status"]
    try:
        js = JamStatus(raw)
    except ValueError:
        allowed = ", ".join(repr(s.value) for s in JamStatus)
        raise v.InputError(f"jam_status in {path!r} must be one of {allowed}, got "
                           f"{raw!r}") from None
    if (js is JamStatus.CONVERGED) != converged:
        raise v.InputError(f"{path!r} is inconsistent: jam_status {raw!r} but converged="
                           f"{str(converged).lower()}")
    return js


def _numbers(value, key, path):
    if not isinstance(value, list) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
        raise v.InputError(f"{key} in {path!r} must be a list of numbers, got {value!r}")
    return value


def write_extxyz(p, path) -> None:
    """Extended XYZ: one frame, Lattice from the box, columns species (A small, B large), pos
    (z = 0), radius, and Z = 0 (the dummy element: ASE takes the atomic numbers from Z, so it
    reads the frame although A is no element)."""
    pbc = "T T F" if p.boundary == "periodic" else "F F F"
    lines = [str(p.n),
             f'Lattice="{p.box.Lx!r} 0.0 0.0 0.0 {p.box.Ly!r} 0.0 0.0 0.0 1.0" '
             f'Properties=species:S:1:pos:R:3:radius:R:1:Z:I:1 pbc="{pbc}"']
    small = float(p.radii.min())
    for (x, y), r in zip(p.positions.tolist(), p.radii.tolist()):
        # .tolist(): Python floats; a numpy 2 scalar's repr is "np.float64(...)", unreadable
        kind = "A" if r <= small * (1 + 1e-9) else "B"
        lines.append(f"{kind} {x!r} {y!r} 0.0 {r!r} 0")
    with atomic_path(path) as tmp:
        with open(tmp, "w") as fh:
            fh.write("\n".join(lines) + "\n")


def write_gsd(p, path) -> None:
    """GSD frame (HOOMD's schema; OVITO reads it).  Needs the optional ``gsd`` package."""
    try:
        import gsd.hoomd
    except ImportError:
        raise v.InputError("GSD export needs the optional 'gsd' package: "
                           "pip install 'hgrain[gsd]'") from None
    frame = gsd.hoomd.Frame()
    frame.configuration.box = [p.box.Lx, p.box.Ly, 0.0, 0.0, 0.0, 0.0]
    frame.configuration.dimensions = 2
    frame.particles.N = p.n
    pos = p.points.astype(np.float32)
    # HOOMD's box is [-L/2, L/2): float32 rounding can carry a centre just below L/2 onto L/2
    half = np.array([p.box.Lx, p.box.Ly], dtype=np.float32) / np.float32(2)
    xy = pos[:, :2]
    if p.boundary == "periodic":
        xy -= np.where(xy >= half, 2 * half, np.float32(0))
    else:
        np.minimum(xy, np.nextafter(half, np.float32(0)), out=xy)
    frame.particles.position = pos
    frame.particles.diameter = (2.0 * p.radii).astype(np.float32)
    small = float(p.radii.min())
    frame.particles.types = ["A", "B"]
    frame.particles.typeid = np.where(p.radii <= small * (1 + 1e-9), 0, 1).astype(np.uint32)
    with atomic_path(path, suffix=".gsd") as tmp:
        with gsd.hoomd.open(tmp, mode="w") as f:
            f.append(frame)


# -- reading many packings ----------------------------------------------------------------
def _expand(paths) -> list[str]:
    if isinstance(paths, (str, bytes)) or hasattr(paths, "__fspath__"):
        paths = [paths]
    try:
        paths = list(paths)
    except TypeError:
        raise v.InputError(f"paths must be a file, a folder or an iterable of them, got "
                           f"{paths!r}") from None
    files = []
    for item in paths:
        try:
            path = os.fspath(item)
        except TypeError:
            raise v.InputError(f"paths must hold file or folder names, got {item!r}") from None
        if isinstance(path, bytes):
            path = os.fsdecode(path)
        if os.path.isdir(path):
            names = sorted(n for n in os.listdir(path)
                           if n.endswith(".npz") and not n.startswith(".")
                           and os.path.isfile(os.path.join(path, n)))
            if not names:
                raise v.InputError(f"folder {path!r} holds no .npz packing files")
            files.extend(os.path.join(path, n) for n in names)
        elif os.path.isfile(path):
            files.append(path)
        else:
            raise v.InputError(f"packing file or folder {path!r} does not exist")
    return files


def iter_packings(paths, *, converged_only: bool = False) -> Iterator:
    """Stream the packings of files and folders, one at a time.

    Parameters
    ----------
    paths : str, path, or iterable of them
        Packing files (``.npz`` written by ``Packing.save``) and folders; a folder stands for its
        ``*.npz`` files in sorted name order (hidden temporary files and the ensemble manifest,
        which is not an .npz, are left out).  Every path is checked when this function is called:
        a missing path, or a folder without packing files, raises :class:`InputError` at once.
    converged_only : bool
        Leave out packings with ``converged=False`` (failed ensemble members).

    Yields
    ------
    Packing
        Loaded lazily: only the current packing is held, so memory stays flat in the number of
        packings.  A file that is not a valid packing raises :class:`InputError` naming it when
        the iteration reaches it.
    """
    if not isinstance(converged_only, bool):
        raise v.InputError(f"converged_only must be True or False, got {converged_only!r}")
    files = _expand(paths)
    return _stream(files, converged_only)


def _is_path(x) -> bool:
    return isinstance(x, (str, bytes)) or hasattr(x, "__fspath__")


def iter_items(items) -> Iterator:
    """The one reader of an ensemble argument: paths become packings, objects pass on.

    Parameters
    ----------
    items : str, path, or iterable
        A packing file or a folder of them, or an iterable whose elements are paths (each a
        file or a folder, read as :func:`iter_packings` reads them) or objects (packings,
        networks, force solutions, (network, forces) pairs, …), passed on unchanged for the
        caller's converter (e.g. :func:`forces.network_and_forces`).  Paths in a list or tuple
        are checked when this function is called; a generator is read lazily.

    Yields
    ------
    object
        Each element in order, a path's packings in the order :func:`iter_packings` gives.

    Raises
    ------
    InputError
        ``items`` is not iterable, holds nothing, or a path is missing or holds no packing.
    """
    if _is_path(items):
        items = [items]
    if isinstance(items, (list, tuple)):
        if len(items) == 0:
            raise v.InputError("packings must hold at least one packing, got none")
        for x in items:
            if _is_path(x):
                _expand(x)  # fail now on a missing path or an empty folder
        return _items(items)
    try:
        it = iter(items)
    except TypeError:
        raise v.InputError(f"packings must be files, folders or an iterable of packings, got "
                           f"{type(items).__name__}") from None
    return _items(it)


def _items(items):
    seen = False
    for x in items:
        if _is_path(x):
            for p in iter_packings(x):
                seen = True
                yield p
        else:
            seen = True
            yield x
    if not seen:
        raise v.InputError("packings must hold at least one packing, got none")


def _stream(files, converged_only):
    for path in files:
        p = Packing.load(path)
        if converged_only and not p.converged:
            continue
        yield p
