"""The manifest of an ensemble folder: what was made and how (:func:`packing.ensemble`).

``out_dir/manifest.json`` records the scene (apart from the seed), the tolerances, one record per
member (file, state, jam status, steps, residual, pressure, worker, time), the errors, and one
record per run (executor, workers, versions).  The functions here name the member files, read and
check an existing manifest and member files against the requested ensemble (refusing a folder
that holds another one), and build the records; :func:`packing.ensemble` writes the manifest
atomically after each packing.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import math
import os
import platform

from packing import validation as v
from packing.convergence import JamStatus
from packing.io import format1_scene
from packing.scene import Scene


MANIFEST = "manifest.json"
MANIFEST_FORMAT = "hgrain-ensemble"
#: 2: scene records name the contact laws of packing.law; a version-1 manifest's scene is read
#: with packing.io.format1_scene (its ``harmonic`` was today's ``harmonic_scaled``)
MANIFEST_VERSION = 2
FILE_PREFIX = "packing-"


def member_filename(seed: int) -> str:
    """File name of the packing of ``seed`` inside an ensemble folder (``packing-000042.npz``)."""
    return f"{FILE_PREFIX}{int(seed):06d}.npz"


def _versions() -> dict:
    import numba
    import numpy

    from packing import io

    try:
        from importlib.metadata import version

        hgrain = version("hgrain")
    except Exception:  # not installed (running from a source tree)
        hgrain = "unknown"
    return dict(hgrain=hgrain, packing_file_format=io.VERSION, python=platform.python_version(),
                numpy=numpy.__version__, numba=numba.__version__)


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _scene_record(scene: Scene) -> dict:
    rec = json.loads(scene.to_json())
    rec.pop("seed")
    return rec


def _finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _different(what, have, want, out_dir) -> v.InputError:
    return v.InputError(
        f"{out_dir!r} holds a different ensemble ({what}: the folder has {have}, requested "
        f"{want}); nothing was overwritten: choose another output folder")


def _scene_difference(have: dict, want: dict) -> str:
    keys = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
    return ", ".join(f"{k}={have.get(k)!r}" for k in keys), \
        ", ".join(f"{k}={want.get(k)!r}" for k in keys)


def _read_manifest(path: str, out_dir: str, scene_rec: dict, ftol: float, ptol: float):
    try:
        with open(path) as fh:
            man = json.load(fh)
    except (OSError, ValueError) as exc:
        raise v.InputError(f"ensemble manifest {path!r} is not readable JSON ({exc}); remove it "
                           f"to rebuild it from the packing files") from None
    if not isinstance(man, dict) or man.get("format") != MANIFEST_FORMAT:
        raise v.InputError(f"{path!r} is not an hgrain ensemble manifest (no '{MANIFEST_FORMAT}' "
                           f"format tag); nothing was overwritten: choose another output folder")
    if int(man.get("version", 0)) > MANIFEST_VERSION:
        raise v.InputError(f"{path!r} was written by a newer hgrain (manifest version "
                           f"{man.get('version')}): upgrade hgrain")
    if int(man.get("version", 0)) < 2 and isinstance(man.get("scene"), dict):
        man["scene"] = format1_scene(man["scene"])  # written before packing.law's names
    man["version"] = MANIFEST_VERSION
    if man.get("scene") != scene_rec:
        have, want = _scene_difference(man.get("scene") or {}, scene_rec)
        raise _different("scene", have, want, out_dir)
    tol = man.get("tolerances") or {}
    if tol.get("ftol") != ftol or tol.get("ptol") != ptol:
        raise _different("tolerances", f"ftol={tol.get('ftol')!r}, ptol={tol.get('ptol')!r}",
                         f"ftol={ftol!r}, ptol={ptol!r}", out_dir)
    man.setdefault("members", {})
    man.setdefault("runs", [])
    man.setdefault("seeds", [])
    return man


def _check_member(path: str, scene: Scene, ftol: float, ptol: float, out_dir: str):
    """Load an existing member file and check it belongs to this ensemble; return the Packing."""
    from packing.packing import Packing

    try:
        p = Packing.load(path)
    except v.InputError as exc:
        raise v.InputError(f"{exc}; it is not a packing of this ensemble and was not "
                           f"overwritten: remove it or choose another output folder") from None
    if p.scene != scene:
        have = {} if p.scene is None else json.loads(p.scene.to_json())
        a, b = _scene_difference(have, json.loads(scene.to_json()))
        raise _different(f"scene of {os.path.basename(path)}", a, b, out_dir)
    if p.ftol != ftol or p.ptol != ptol:
        raise _different(f"tolerances of {os.path.basename(path)}",
                         f"ftol={p.ftol!r}, ptol={p.ptol!r}", f"ftol={ftol!r}, ptol={ptol!r}",
                         out_dir)
    return p


def _remove_stale_temporaries(out_dir: str, seeds) -> None:
    """Remove temporary files of our own names left by a process killed outright."""
    names = [member_filename(s) for s in seeds] + [MANIFEST]
    prefixes = tuple(".tmp-" + n + "-" for n in names)
    for entry in os.scandir(out_dir):
        if entry.is_file() and entry.name.startswith(prefixes):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(entry.path)


def _member_record(p, name, *, seconds, where, versions) -> dict:
    return dict(file=name, state="made" if p.converged else "failed",
                converged=bool(p.converged), status=p.message, jam_status=p.status.value,
                steps=int(p.steps),
                residual=_finite(p.residual), pressure=_finite(p.pressure), seconds=seconds,
                worker=where, hgrain=None if versions is None else versions["hgrain"],
                finished=_now() if seconds is not None else None, stability=_stability(p))


def _stability(p):
    """The Hessian's numbers of a member (``Stability.summary`` less its wall time), or None
    when it was not judged (non-finite state)."""
    if p.status is JamStatus.NONFINITE:
        return None
    rec = p.stability().summary()
    rec.pop("seconds")
    return rec
