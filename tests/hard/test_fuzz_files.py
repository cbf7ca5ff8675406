"""Deterministic fuzzing of every file loader: truncated files, flipped bytes, members replaced by
wrong dtypes or shapes, a newer format version, an empty file, a folder instead of a file.

Contract (docs/README.md, "Bad input"): the library answers every bad file
with :class:`packing.InputError` naming the file; the command line exits with status 2 and one
stderr line, never a traceback; and a corrupt file is never loaded silently: when a corruption
lands where it does not matter (a zip timestamp, padding) and the load succeeds, the loaded
packing must be *equal* to the original (positions, radii, box and metadata, bitwise).

Everything is seeded, so a failure reproduces.  ``xfail(strict=True)`` marks real bugs (reason
given); remove the marker once the bug is fixed.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import zipfile

import numpy as np
import pytest

import entropy
import packing
from packing import InputError
from packing.io import VERSION, read_npz, write_npz
from tests.hard.test_bad_input import bug, check_refused, run_cli_forked

N_FLIPS = 300        # seeded single-bit flips per file
N_TRUNCATIONS = 250  # truncation offsets per file (spread over the file, plus the last bytes)


# ------------------------------------------------------------------------------------------------
# the files
# ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """A small jammed packing (32 disks, walls: wall loads and a scene in the metadata) saved as
    the master copy; (packing, path, bytes)."""
    d = tmp_path_factory.mktemp("fuzz")
    p = packing.jam(packing.Scene(n=32, pressure=1e-3, seed=7, boundary="walls"))
    path = d / "good.npz"
    p.save(path)
    return packing.Packing.load(path), path, path.read_bytes()


def same_packing(a, b) -> bool:
    return (a.positions.tobytes() == b.positions.tobytes()
            and a.radii.tobytes() == b.radii.tobytes()
            and tuple(a.box) == tuple(b.box) and a.boundary == b.boundary
            and json.dumps(a.meta(), sort_keys=True) == json.dumps(b.meta(), sort_keys=True))


def load_outcome(path, ref):
    """'input_error', 'same' (loaded and equal), 'DIFFERENT' (loaded but not equal) or the
    name of any other exception type."""
    try:
        q = packing.Packing.load(path)
    except InputError as exc:
        msg = str(exc)
        assert "\n" not in msg and str(path) in msg, msg
        return "input_error"
    except Exception as exc:  # noqa: BLE001 -- the point is to see what escapes
        return type(exc).__name__
    return "same" if same_packing(q, ref) else "DIFFERENT"


def truncation_offsets(n):
    step = max(1, n // N_TRUNCATIONS)
    return sorted(set(range(0, n, step)) | {n - 1, n - 2, n - 4, n - 22, n - 23})


def flips(raw, seed=20240601):
    rng = np.random.default_rng(seed)
    for _ in range(N_FLIPS):
        b = bytearray(raw)
        i = int(rng.integers(len(b)))
        b[i] ^= 1 << int(rng.integers(8))
        yield i, bytes(b)


def zip_layout(raw):
    """(offset of the first member's data, its compressed size, the central directory start)."""
    import io

    with zipfile.ZipFile(io.BytesIO(raw)) as zf:
        info = zf.infolist()[0]
        start_dir = zf.start_dir
    h = info.header_offset
    name_len, extra_len = struct.unpack("<HH", raw[h + 26:h + 30])
    return h + 30 + name_len + extra_len, info.compress_size, start_dir


def corrupt(raw, where, value=None, xor=None):
    b = bytearray(raw)
    if xor is not None:
        b[where] ^= xor
    else:
        b[where] = value
    return bytes(b)


def structural_corruptions(raw):
    """Named corruptions at structural places of the zip (robust to the file's content)."""
    data, csize, cdir = zip_layout(raw)
    return {
        # deflate block type 3 (reserved): zlib raises 'invalid block type'
        "deflate block type": corrupt(raw, data, value=raw[data] | 0b110),
        # a byte in the middle of the compressed stream
        "deflate middle": corrupt(raw, data + csize // 2, xor=0xFF),
        # compression method 8 (deflate) -> 9 (deflate64) in the local header
        "compression method": corrupt(raw, 8, xor=0x01),
        # the CRC of the first member in the central directory
        "central CRC": corrupt(raw, cdir + 16, xor=0x01),
        # the local header's modification time: harmless, must load equal
        "local mtime": corrupt(raw, 10, xor=0x01),
        # the zip's end-of-central-directory signature
        "end signature": corrupt(raw, len(raw) - 22, xor=0xFF),
    }


# ------------------------------------------------------------------------------------------------
# Packing.load: truncations and flips
# ------------------------------------------------------------------------------------------------

def test_truncated_files(original, tmp_path):
    ref, _, raw = original
    path = tmp_path / "cut.npz"
    seen = {}
    for off in truncation_offsets(len(raw)):
        path.write_bytes(raw[:off])
        out = load_outcome(path, ref)
        seen.setdefault(out, []).append(off)
    # a truncated zip loses its central directory: nothing can load
    assert set(seen) == {"input_error"}, {k: v[:5] for k, v in seen.items()}


def test_flipped_bytes_never_load_a_corrupt_packing(original, tmp_path):
    ref, _, raw = original
    path = tmp_path / "flip.npz"
    seen = {}
    for i, b in flips(raw):
        path.write_bytes(b)
        seen.setdefault(load_outcome(path, ref), []).append(i)
    assert "DIFFERENT" not in seen, seen["DIFFERENT"][:10]
    # a flip in the zip structure or the compressed data is detected; one in a field zipfile
    # does not read (timestamps, the local header's copy of sizes) loads equal.  Both happen:
    assert seen.get("input_error") and seen.get("same"), sorted(seen)


def test_flipped_bytes_raise_input_error(original, tmp_path):
    ref, _, raw = original
    path = tmp_path / "flip.npz"
    other = {}
    for i, b in flips(raw):
        path.write_bytes(b)
        out = load_outcome(path, ref)
        if out not in ("input_error", "same"):
            other.setdefault(out, []).append(i)
    assert not other, {k: v[:5] for k, v in other.items()}


STRUCTURAL_BUGS = {}  # both fixed: read_npz maps zlib.error and NotImplementedError


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=() if n not in STRUCTURAL_BUGS else bug(STRUCTURAL_BUGS[n]))
    for n in ("deflate block type", "deflate middle", "compression method", "central CRC",
              "local mtime", "end signature")])
def test_structural_corruption(original, tmp_path, name):
    ref, _, raw = original
    b = structural_corruptions(raw)[name]
    path = tmp_path / "s.npz"
    path.write_bytes(b)
    out = load_outcome(path, ref)
    if name == "local mtime":
        assert out == "same"
    elif name == "compression method":
        # the local header's method field: zipfile trusts the central directory, so the file
        # may still read correctly; what must never happen is a raw exception or a wrong packing
        assert out in ("input_error", "same"), out
    else:
        assert out == "input_error", out


# ------------------------------------------------------------------------------------------------
# Packing.load: members with wrong values, dtypes or shapes
# ------------------------------------------------------------------------------------------------


def _variants(base):
    meta = json.loads(str(base["meta"]))

    def arrays(**kw):
        d = dict(base)
        d.update(kw)
        return d

    def metas(**kw):
        m = dict(meta)
        m.update(kw)
        return arrays(meta=np.array(json.dumps(m)))

    pos = base["positions"]
    return {
        # (arrays, xfail reason or None)
        "newer version": (arrays(version=np.array(VERSION + 1)), None),
        "version text": (arrays(version=np.array("one")), None),
        "version matrix": (arrays(version=np.ones((2, 2))), None),
        "version 1.7": (arrays(version=np.array(1.7)), None),
        "version -3": (arrays(version=np.array(-3)), None),
        "no format tag": ({k: v for k, v in base.items() if k != "format"}, None),
        "other format": (arrays(format=np.array("other")), None),
        "format int": (arrays(format=np.array(3)), None),
        "no positions": ({k: v for k, v in base.items() if k != "positions"}, None),
        "no meta": ({k: v for k, v in base.items() if k != "meta"}, None),
        "positions text": (arrays(positions=np.array([["a", "b"]] * len(pos))), None),
        "positions 3 columns": (arrays(positions=np.zeros((len(pos), 3))), None),
        "positions transposed": (arrays(positions=np.ascontiguousarray(pos.T)), None),
        "positions nan": (arrays(positions=np.where(np.eye(len(pos), 2) > 0, np.nan, pos)), None),
        "positions complex": (arrays(positions=pos + 1j), None),
        "positions outside walls": (arrays(positions=pos + 100.0), None),
        "radii short": (arrays(radii=base["radii"][:5]), None),
        "radii negative": (arrays(radii=-base["radii"]), None),
        "radii float32 zero": (arrays(radii=np.zeros(len(pos), np.float32)), None),
        "box 3": (arrays(box=np.ones(3)), None),
        "box zero": (arrays(box=np.zeros(2)), None),
        "one disk": (arrays(positions=pos[:1], radii=base["radii"][:1]), None),
        "meta not JSON": (arrays(meta=np.array("{oops")), None),
        "meta number": (arrays(meta=np.array(5)), None),
        "meta bytes": (arrays(meta=np.array(b"\xff\xfe")), None),
        "boundary unknown": (metas(boundary="torus"), None),
        "contact law unknown": (metas(contact_law="linear"), None),
        "scene not object": (metas(scene=[1]), None),
        "scene bad n": (metas(scene=dict(meta["scene"], n="x")), None),
        "scene unknown field": (metas(scene=dict(meta["scene"], colour=1)), None),
        "scene n mismatch": (metas(scene=dict(meta["scene"], n=len(pos) - 1)), None),
        "scene boundary mismatch": (metas(scene=dict(meta["scene"], boundary="periodic")), None),
        "steps text": (metas(steps="many"), None),
        "pressure text": (metas(pressure="high"), None),
        "pressure list": (metas(pressure=[1, 2]), None),
        "ftol text": (metas(ftol="x"), None),
        "wall_loads text": (metas(wall_loads="abc"), None),
        "wall_loads ragged": (metas(wall_loads=[[1], [2, 3]]), None),
        "converged text": (metas(converged="no"), None),
    }


@pytest.fixture(scope="module")
def base_arrays(original):
    return read_npz(original[1])


VARIANT_NAMES = list(_variants({"meta": np.array(json.dumps({"scene": {}})),
                                "positions": np.zeros((2, 2)), "radii": np.ones(2)}))


def _variant_params():
    dummy = _variants({"meta": np.array(json.dumps({"scene": {}})), "positions": np.zeros((2, 2)),
                       "radii": np.ones(2)})
    return [pytest.param(n, id=n, marks=() if dummy[n][1] is None else bug(dummy[n][1]))
            for n in dummy]


@pytest.mark.filterwarnings("ignore::numpy.exceptions.ComplexWarning")
@pytest.mark.parametrize("name", _variant_params())
def test_member_corruption(original, base_arrays, tmp_path, name):
    ref = original[0]
    arrays, _ = _variants(base_arrays)[name]
    path = tmp_path / "m.npz"
    write_npz(path, arrays)
    assert load_outcome(path, ref) == "input_error"


def test_member_int_positions_are_a_lossless_cast(original, base_arrays, tmp_path):
    """Integer positions (a program writing a lattice) are a legitimate, lossless cast: they
    load, as float64, equal to the integers (shown so the refusal cases above are not read as
    'any other dtype must fail')."""
    arrays = dict(base_arrays, positions=np.round(base_arrays["positions"]).astype(np.int64))
    path = tmp_path / "i.npz"
    write_npz(path, arrays)
    q = packing.Packing.load(path)
    assert q.positions.dtype == np.float64
    np.testing.assert_array_equal(q.positions, arrays["positions"])


@pytest.mark.parametrize("kind", ["empty", "folder", "missing", "text", "zip without npy",
                                  "pickled member",
                                  pytest.param("npy not npz")])
def test_not_a_packing_file(tmp_path, kind):
    path = tmp_path / "x.npz"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "folder":
        path.mkdir()
    elif kind == "text":
        path.write_text("positions: 1 2 3\n")
    elif kind == "zip without npy":
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("readme.txt", "hello")
    elif kind == "pickled member":
        np.savez(path, positions=np.array([{"a": 1}], dtype=object))
    elif kind == "npy not npz":
        np.save(tmp_path / "x.npy", np.zeros((3, 2)))
        os.replace(tmp_path / "x.npy", path)
    with pytest.raises(InputError, match="x.npz"):
        packing.Packing.load(path)


# ------------------------------------------------------------------------------------------------
# iter_packings
# ------------------------------------------------------------------------------------------------

def test_iter_packings_names_the_corrupt_member(original, tmp_path):
    ref, good, raw = original
    shutil.copy(good, tmp_path / "packing-000000.npz")
    (tmp_path / "packing-000001.npz").write_bytes(raw[: len(raw) // 2])
    shutil.copy(good, tmp_path / "packing-000002.npz")
    (tmp_path / ".tmp-packing-000003.npz-x.npz").write_bytes(b"partial")  # hidden: skipped
    it = packing.iter_packings(tmp_path)
    assert same_packing(next(it), ref)
    with pytest.raises(InputError, match="packing-000001"):
        next(it)


def test_iter_packings_every_truncation_and_flip(original, tmp_path):
    """Every corrupted file streamed through iter_packings: InputError or an equal packing."""
    ref, _, raw = original
    cases = [raw[:off] for off in truncation_offsets(len(raw))[::10]]
    cases += [b for _, b in flips(raw, seed=99)][:60]
    bad = {}
    for k, b in enumerate(cases):
        (tmp_path / "p.npz").write_bytes(b)
        try:
            out = [q for q in packing.iter_packings([tmp_path / "p.npz"])]
            assert len(out) == 1 and same_packing(out[0], ref), k
        except InputError:
            pass
        except Exception as exc:  # noqa: BLE001
            bad.setdefault(type(exc).__name__, []).append(k)
    # nothing but InputError escapes: read_npz maps zlib.error and NotImplementedError (the two
    # raw escapes this list once admitted) to InputError naming the file
    assert bad == {}, bad


# ------------------------------------------------------------------------------------------------
# RecursionResult.load
# ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def recursion_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    res = entropy.solve_recursion(samples=1000, max_iter=2, bins=40, seed=3, keep=200)
    path = d / "r.npz"
    res.save(path)
    return res, path, path.read_bytes()


def test_recursion_result_round_trip(recursion_file):
    res, path, _ = recursion_file
    q = entropy.RecursionResult.load(path)
    for name in ("p", "p_err", "edges", "forces", "weights", "g", "distance"):
        assert np.asarray(getattr(q, name)).tobytes() == np.asarray(getattr(res, name)).tobytes()
    assert q.summary() == res.summary()


@pytest.mark.parametrize("kind, raw_exc", [
    ("missing", "FileNotFoundError"), ("empty", "EOFError/ValueError"),
    ("folder", "IsADirectoryError"), ("truncated", "BadZipFile"),
    ("flipped", "BadZipFile/zlib.error"),
    ("member missing", "KeyError"), ("packing file", "KeyError"),
    ("wrong dtype", "ValueError on str->float"), ("newer version", "loads silently"),
])
def test_recursion_result_bad_files(recursion_file, original, tmp_path, kind, raw_exc):
    """Each kind of bad file must give InputError (``raw_exc``: what escaped before
    RecursionResult.load validated its files)."""
    res, path, raw = recursion_file
    bad = tmp_path / "bad.npz"
    if kind == "empty":
        bad.write_bytes(b"")
    elif kind == "folder":
        bad.mkdir()
    elif kind == "truncated":
        bad.write_bytes(raw[: len(raw) // 2])
    elif kind == "flipped":
        data, csize, _ = zip_layout(raw)
        bad.write_bytes(corrupt(raw, data + csize // 2, xor=0xFF))
    elif kind in ("member missing", "wrong dtype", "newer version"):
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        if kind == "member missing":
            del d["p"]
        elif kind == "wrong dtype":
            d["mean"] = np.array("not a number")
        else:
            d["version"] = np.array(99)
            d["format"] = np.array("hgrain-recursion")
        np.savez(bad, **d)
    elif kind == "packing file":
        shutil.copy(original[1], bad)
    with pytest.raises(InputError):
        entropy.RecursionResult.load(bad)


# ------------------------------------------------------------------------------------------------
# the command line on corrupted files
# ------------------------------------------------------------------------------------------------

#: (file case, xfail reason or None) -- the CLI must answer each with exit 2 and one line
CLI_FILE_BUGS = {}  # fixed in packing.io (see the library cases above)
CLI_FILE_CASES = ["truncated 10", "truncated half", "truncated -10", "deflate block type",
                  "deflate middle", "central CRC", "empty", "folder",
                  "text", "newer version", "steps text", "pressure list", "npy not npz"]
#: the commands that read packing files; {f} is the corrupted file, {g} a good one
CLI_READERS = {
    "forces": ["forces", "{f}"],
    "layers": ["layers", "{f}"],
    "stats": ["stats", "{f}", "{g}"],
    "htheorem": ["htheorem", "{f}", "{g}", "--recursion-samples", "0"],
    "recursion": ["recursion", "--fabric", "{f}", "--samples", "1000", "--max-iter", "1"],
}
#: every file through forces; a spread of them through the other readers
CLI_MATRIX = ([("forces", c) for c in CLI_FILE_CASES]
              + [(r, c) for r in ("layers", "stats", "htheorem", "recursion")
                 for c in ("truncated half", "deflate block type", "empty", "folder",
                           "newer version")])


def _cli_file(kind, original, base, d):
    _, good, raw = original
    path = d / f"{kind.replace(' ', '_')}.npz"
    if kind.startswith("truncated"):
        off = {"truncated 10": 10, "truncated half": len(raw) // 2,
               "truncated -10": len(raw) - 10}[kind]
        path.write_bytes(raw[:off])
    elif kind in ("deflate block type", "deflate middle", "compression method", "central CRC"):
        path.write_bytes(structural_corruptions(raw)[kind])
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "folder":
        path.mkdir()
    elif kind == "text":
        path.write_text("not a packing\n")
    elif kind == "npy not npz":
        np.save(d / "plain.npy", np.zeros((3, 2)))
        os.replace(d / "plain.npy", path)
    else:
        write_npz(path, _variants(base)[kind][0])
    return path


@pytest.fixture(scope="module")
def cli_fuzz_results(original, base_arrays, tmp_path_factory):
    d = tmp_path_factory.mktemp("clifuzz")
    files = {k: _cli_file(k, original, base_arrays, d) for k in CLI_FILE_CASES}
    from tests.hard.test_bad_input import _htheorem_available

    have_ht = _htheorem_available()
    cases, keys = [], []
    for reader, kind in CLI_MATRIX:
        if reader == "htheorem" and not have_ht:
            continue
        o = d / f"run-{len(cases):03d}"
        o.mkdir()
        args = [a.replace("{f}", str(files[kind])).replace("{g}", str(original[1]))
                for a in CLI_READERS[reader]]
        cases.append((args, o))
        keys.append((reader, kind))
    results = run_cli_forked(cases, d)
    return {k: (a, o, r) for k, (a, o), r in zip(keys, cases, results)}


def _cli_params():
    out = []
    for reader, kind in CLI_MATRIX:
        marks = () if kind not in CLI_FILE_BUGS else bug(CLI_FILE_BUGS[kind])
        out.append(pytest.param(reader, kind, id=f"{reader}-{kind}", marks=marks))
    return out


@pytest.mark.parametrize("reader, kind", _cli_params())
def test_cli_corrupted_file(cli_fuzz_results, reader, kind):
    if (reader, kind) not in cli_fuzz_results:
        pytest.skip("hgrain htheorem is not part of this build")
    args, o, res = cli_fuzz_results[(reader, kind)]
    check_refused(res, args, folder=o)
    assert os.listdir(o) == []


def test_fuzz_counts(original):
    """The numbers in the report: corrupted files tried per run of this module."""
    _, _, raw = original
    n_trunc = len(truncation_offsets(len(raw)))
    n_lib = (n_trunc + 2 * N_FLIPS + 6 + len(VARIANT_NAMES) + 1 + 7 + 2
             + len(truncation_offsets(len(raw))[::10]) + 60 + 9)
    n_cli = len(CLI_MATRIX)
    assert n_trunc >= 200 and n_lib >= 900 and n_cli >= 30, (n_trunc, n_lib, n_cli)
