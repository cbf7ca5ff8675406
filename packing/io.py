"""Packing files: the .npz master copy, and exports to GSD and extended XYZ.

The .npz is a zip of ``.npy`` arrays (no pickle) with a format tag and version number.  It is
written deterministically (fixed zip timestamps, fixed member order), so the same packing gives
bitwise the same file, and atomically (temporary name, then rename), so an interrupted write
never leaves a partial file.  Loading checks the tag, the version, the shapes and the values and
answers a bad file with one :class:`~packing._validate.InputError` line.
"""

from __future__ import annotations

import io as _io
import json
import math
import os
import zipfile

import numpy as np

from packing import _validate as v
from packing._atomic import atomic_path

FORMAT = "hgrain-packing"
VERSION = 1
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def _json_safe(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(x) for k, x in obj.items()}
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
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: np.array(data[k]) for k in data.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise v.InputError(f"{what} {path!r} is not a readable .npz ({msg})") from None


def save_packing(p, path) -> None:
    meta = json.dumps(_json_safe(p.meta()), sort_keys=True)
    arrays = dict(
        format=np.array(FORMAT), version=np.array(VERSION, dtype=np.int64),
        positions=np.asarray(p.positions, dtype=np.float64),
        radii=np.asarray(p.radii, dtype=np.float64),
        box=np.array([p.box.Lx, p.box.Ly], dtype=np.float64), meta=np.array(meta),
    )
    write_npz(path, arrays)


def load_packing(path):
    from packing.packing import Box, Packing, _frozen
    from packing.scene import Scene

    path = os.fspath(path)
    data = read_npz(path, "packing file")
    if "format" not in data or str(data["format"]) != FORMAT:
        raise v.InputError(f"{path!r} is not an hgrain packing file (no '{FORMAT}' format tag)")
    try:
        version = int(data["version"])
    except (KeyError, TypeError, ValueError):
        raise v.InputError(f"{path!r} has no valid format version") from None
    if version > VERSION:
        raise v.InputError(f"{path!r} was written by a newer hgrain (format version {version}; "
                           f"this one reads <= {VERSION}): upgrade hgrain")
    for key in ("positions", "radii", "box", "meta"):
        if key not in data:
            raise v.InputError(f"{path!r} is missing the array {key!r}")
    try:
        meta = json.loads(str(data["meta"]))
    except json.JSONDecodeError:
        raise v.InputError(f"{path!r} has a corrupt metadata record") from None
    if not isinstance(meta, dict):
        raise v.InputError(f"{path!r} has a corrupt metadata record")
    x = v.array(f"positions in {path!r}", data["positions"], shape=(None, 2))
    n = x.shape[0]
    r = v.array(f"radii in {path!r}", data["radii"], shape=(n,), positive=True)
    L = v.array(f"box in {path!r}", data["box"], shape=(2,), positive=True)
    boundary = meta.get("boundary")
    v.choice(f"boundary in {path!r}", boundary, ("periodic", "walls"))
    law = meta.get("contact_law", "harmonic")
    v.choice(f"contact_law in {path!r}", law, ("harmonic", "hertz"))
    scene = None
    if meta.get("scene") is not None:
        scene = Scene.from_json(json.dumps(meta["scene"]))

    def num(key, default=math.nan):
        val = meta.get(key, default)
        return default if val is None else val

    wl = meta.get("wall_loads")
    return Packing(
        positions=_frozen(x), radii=_frozen(r), box=Box(float(L[0]), float(L[1])),
        boundary=boundary, scene=scene, contact_law=law, pressure=float(num("pressure")),
        energy=float(num("energy")), residual=float(num("residual")),
        converged=bool(meta.get("converged", False)), status=str(meta.get("status", "")),
        steps=int(num("steps", 0)), seconds=float(num("seconds", 0.0)),
        ftol=float(num("ftol")), ptol=float(num("ptol")),
        wall_loads=None if wl is None else _frozen(np.array(wl, dtype=float)),
    )


def write_extxyz(p, path) -> None:
    """Extended XYZ: one frame, Lattice from the box, columns species, pos (z = 0), radius."""
    pbc = "T T F" if p.boundary == "periodic" else "F F F"
    lines = [str(p.n),
             f'Lattice="{p.box.Lx!r} 0.0 0.0 0.0 {p.box.Ly!r} 0.0 0.0 0.0 1.0" '
             f'Properties=species:S:1:pos:R:3:radius:R:1 pbc="{pbc}"']
    small = float(p.radii.min())
    for (x, y), r in zip(p.positions, p.radii):
        kind = "A" if r <= small * (1 + 1e-9) else "B"
        lines.append(f"{kind} {x!r} {y!r} 0.0 {r!r}")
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
    frame.particles.position = p.points.astype(np.float32)
    frame.particles.diameter = (2.0 * p.radii).astype(np.float32)
    small = float(p.radii.min())
    frame.particles.types = ["A", "B"]
    frame.particles.typeid = np.where(p.radii <= small * (1 + 1e-9), 0, 1).astype(np.uint32)
    with atomic_path(path, suffix=".gsd") as tmp:
        with gsd.hoomd.open(tmp, mode="w") as f:
            f.append(frame)
