"""Ensembles (packing.ensemble, hgrain ensemble) and streaming (packing.iter_packings).

Every comparison of files here is bitwise (``bytes ==``), with no tolerance: a packing file
depends only on the scene, the seed and the tolerances (serial kernels, deterministic npz
writer), so any difference between executors, worker counts, interrupted and uninterrupted runs
is a bug.  The reference files are made in this process with ``jam`` + ``save`` during the test
session (never stored), so the tests stay valid while the kernels change.
"""

from __future__ import annotations

import concurrent.futures as cf
import gc
import json
import os
import signal
import subprocess
import sys
import time
import weakref

import pytest

import packing
from packing import InputError, Scene
from packing.executors import local_executor
from packing.manifest import MANIFEST, member_filename

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = Scene(n=64, pressure=1e-3)
SEEDS = list(range(8))


def _files(folder):
    return sorted(n for n in os.listdir(folder) if n.endswith(".npz") and n[0] != ".")


def _temporaries(folder):
    return [n for n in os.listdir(folder) if n.startswith(".tmp-")]


def _bytes(folder, seeds):
    out = {}
    for s in seeds:
        with open(os.path.join(folder, member_filename(s)), "rb") as fh:
            out[s] = fh.read()
    return out


def _reference(scene, seeds, folder, **opts):
    """Bytes and step counts of ``jam`` + ``save`` in this process, per seed."""
    os.makedirs(folder, exist_ok=True)
    steps = {}
    for s in seeds:
        p = packing.jam(scene.replace(seed=s), **opts)
        assert p.converged, (s, p.message)
        p.save(os.path.join(folder, member_filename(s)))
        steps[s] = p.steps
    return _bytes(folder, seeds), steps


@pytest.fixture(scope="module")
def reference_dir(tmp_path_factory):
    folder = str(tmp_path_factory.mktemp("reference"))
    return folder, _reference(SCENE, SEEDS, folder)


@pytest.fixture(scope="module")
def reference(reference_dir):
    return reference_dir[1]


class InterruptAfter(cf.Executor):
    """Runs tasks on ``inner``; the (k+1)-th submitted task 'receives Ctrl-C' once the first k
    have finished (its future raises KeyboardInterrupt), like an interrupt midway through."""

    def __init__(self, inner, k):
        self.inner, self.k, self.count, self.first = inner, k, 0, []

    def submit(self, fn, *args, **kwargs):
        self.count += 1
        if self.count <= self.k:
            fut = self.inner.submit(fn, *args, **kwargs)
            self.first.append(fut)
            return fut
        if self.count == self.k + 1:
            trap = cf.Future()
            first = list(self.first)

            def fire(_):
                if all(f.done() for f in first) and not trap.done():
                    trap.set_exception(KeyboardInterrupt())

            for f in first:
                f.add_done_callback(fire)
            return trap
        return self.inner.submit(fn, *args, **kwargs)


class FailingSeed(cf.ThreadPoolExecutor):
    """A thread pool whose task for one seed raises inside the worker (e.g. bad input)."""

    def __init__(self, seed, *a, **kw):
        super().__init__(*a, **kw)
        self.bad = seed

    def submit(self, fn, scene, *args, **kwargs):
        if scene.seed == self.bad:
            return super().submit(_raise_input_error, scene)
        return super().submit(fn, scene, *args, **kwargs)


def _raise_input_error(scene):
    raise InputError(f"simulated bad input for seed {scene.seed}")


# -- local processes -----------------------------------------------------------------------
def test_two_workers_match_in_process_jams_and_manifest(reference, tmp_path):
    ref, steps = reference
    out = tmp_path / "ens"
    r = packing.ensemble(SCENE, SEEDS, out, workers=2, progress=False)
    assert r.made == tuple(SEEDS) and r.skipped == () and r.failed == () and r.ok
    assert r.workers == 2 and "ProcessPool" in r.executor
    assert _bytes(out, SEEDS) == ref
    assert _files(out) == [member_filename(s) for s in SEEDS] and not _temporaries(out)
    man = json.loads((out / MANIFEST).read_text())
    assert man["format"] == "hgrain-ensemble" and man["seeds"] == SEEDS
    assert man["scene"] == {k: v for k, v in json.loads(SCENE.to_json()).items() if k != "seed"}
    assert man["tolerances"] == {"ftol": packing.protocols.default_ftol(SCENE), "ptol": 1e-4}
    assert set(man["members"]) == {str(s) for s in SEEDS}
    for s in SEEDS:
        m = man["members"][str(s)]
        assert m["state"] == "made" and m["converged"] and m["steps"] == steps[s]
        assert m["seconds"] > 0 and m["file"] == member_filename(s)
        # the Hessian's numbers of the member (packing.hessian), its wall time left out
        assert m["stability"]["status"] == "stable" and m["stability"]["n_negative"] == 0
        assert m["stability"]["lowest"] > 0 and "seconds" not in m["stability"]
    [run] = man["runs"]
    assert run["made"] == 8 and run["workers"] == 2 and not run["interrupted"]
    assert run["threads"]["NUMBA_NUM_THREADS"] == 1 and run["versions"]["numba"]
    # the workers ran in other processes, and the caller's environment was restored
    pids = {man["members"][str(s)]["worker"].rsplit(":", 1)[1] for s in SEEDS}
    assert str(os.getpid()) not in pids and len(pids) <= 2
    # a second call finds everything and jams nothing
    r2 = packing.ensemble(SCENE, SEEDS, out, workers=2, progress=False)
    assert r2.skipped == tuple(SEEDS) and r2.made == () and r2.workers == 1
    assert _bytes(out, SEEDS) == ref


def test_interrupted_midway_then_resumed_is_bitwise_an_uninterrupted_run(reference_dir,
                                                                        tmp_path):
    ref_dir, (ref, _) = reference_dir
    out = tmp_path / "ens"
    with local_executor(2) as pool:
        with pytest.raises(KeyboardInterrupt):
            packing.ensemble(SCENE, SEEDS, out, executor=InterruptAfter(pool, 3),
                             progress=False)
    have = _files(out)
    assert member_filename(3) not in have and 3 <= len(have) < 8
    assert not _temporaries(out)
    for name in have:  # what is there is complete and valid
        assert packing.Packing.load(out / name).converged
    man = json.loads((out / MANIFEST).read_text())
    assert man["runs"][-1]["interrupted"] and man["runs"][-1]["made"] == len(have)
    r = packing.ensemble(SCENE, SEEDS, out, workers=2, progress=False)
    assert sorted(r.made + r.skipped) == SEEDS and len(r.skipped) == len(have) and r.ok
    assert _bytes(out, SEEDS) == ref and not _temporaries(out)
    man = json.loads((out / MANIFEST).read_text())
    assert [x["interrupted"] for x in man["runs"]] == [True, False]
    # same files -> same statistics, exactly
    def stats(folder):
        return [(p.scene.seed, p.phi, p.pressure, p.n_contacts, p.n_rattlers)
                for p in packing.iter_packings(folder)]

    assert stats(out) == stats(ref_dir) and len(stats(out)) == 8


def test_sigterm_midway_then_resume_from_the_command_line(tmp_path):
    """A real interruption: ``hgrain ensemble`` in a subprocess, SIGTERM once files appear."""
    # ~0.2 s per packing: after 3 files appear, seconds of work remain to interrupt
    _interrupt_and_resume(tmp_path, Scene(n=256, pressure=1e-3), count=24, after=3,
                          sig=signal.SIGTERM)


def _interrupt_and_resume(tmp_path, scene, *, count, after, sig):
    out = tmp_path / "ens"
    cmd = [sys.executable, "-m", "hgrain", "ensemble", "--count", str(count), "--n",
           str(scene.n), "--pressure", repr(scene.pressure), "--workers", "2", "--out", str(out),
           "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    while proc.poll() is None and not (out.is_dir() and len(_files(out)) >= after):
        time.sleep(0.01)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err.decode()
    assert b"interrupted" in err
    have = _files(out)
    assert after <= len(have) < count and not _temporaries(out)
    man = json.loads((out / MANIFEST).read_text())
    assert man["runs"][-1]["interrupted"]
    for name in have:  # what is there is complete and valid
        assert packing.Packing.load(out / name).converged
    # the workers did not outlive the interrupt
    alive = {int(m["worker"].rsplit(":", 1)[1]) for m in man["members"].values()}
    deadline = time.monotonic() + 10
    while alive and time.monotonic() < deadline:
        alive = {p for p in alive if _alive(p)}
        time.sleep(0.05)
    assert not alive
    before = _bytes(out, [int(n[len("packing-"):-len(".npz")]) for n in have])

    res = subprocess.run(cmd + ["--json"], cwd=ROOT, capture_output=True, timeout=7200)
    assert res.returncode == 0, res.stderr.decode()
    summary = json.loads(res.stdout)  # stdout is exactly one JSON object
    assert summary["n_made"] + summary["n_skipped"] == count and summary["failed"] == []
    assert summary["skipped"] == sorted(before)
    assert _files(out) == [member_filename(s) for s in range(count)] and not _temporaries(out)
    assert sum(p.converged for p in packing.iter_packings(out)) == count
    assert _bytes(out, before) == before  # resuming never rewrote a finished file
    # bitwise against in-process jams: one seed from before the interrupt, two made after it
    made = summary["made"]
    check = [min(before), made[0], made[-1]]
    ref, _ = _reference(scene, check, str(tmp_path / "ref"))
    assert _bytes(out, check) == ref


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie (not yet reaped by a parent that has exited) counts as ended
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True


# -- dask ----------------------------------------------------------------------------------
def test_dask_local_cluster_gives_bitwise_the_same_files(reference, tmp_path, capsys):
    distributed = pytest.importorskip("dask.distributed")
    from hgrain.cli import main

    ref, _ = reference
    out = tmp_path / "ens"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        r = packing.ensemble(SCENE, SEEDS, out, executor=client.get_executor(),
                             progress=False)
        worker_pids = set(client.run(os.getpid).values())
        # the command line on the same cluster (--scheduler), seeds 4..7 only
        rc = main(["ensemble", "--count", "4", "--first-seed", "4", "--n", "64", "--pressure",
                   "1e-3", "--scheduler", cluster.scheduler_address, "--no-progress", "--json",
                   "--out", str(tmp_path / "cli")])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["made"] == [4, 5, 6, 7] and summary["executor"] == "ClientExecutor"
    assert _bytes(tmp_path / "cli", range(4, 8)) == {s: ref[s] for s in range(4, 8)}
    assert r.made == tuple(SEEDS) and r.ok and r.workers is None
    assert _bytes(out, SEEDS) == ref
    man = json.loads((out / MANIFEST).read_text())
    used = {int(m["worker"].rsplit(":", 1)[1]) for m in man["members"].values()}
    assert used <= worker_pids and os.getpid() not in used


# -- failures ------------------------------------------------------------------------------
def test_unconverged_members_are_written_reported_and_retried_only_on_request(reference,
                                                                              tmp_path):
    ref, steps = reference
    seeds = SEEDS[:4]
    cap = sorted(steps[s] for s in seeds)[1]  # the two or three seeds needing more steps fail
    fail = [s for s in seeds if steps[s] > cap]
    assert 1 <= len(fail) <= 3
    out = tmp_path / "ens"
    with cf.ThreadPoolExecutor(2) as pool:
        r = packing.ensemble(SCENE, seeds, out, executor=pool, progress=False, max_steps=cap)
        assert sorted(r.made) == [s for s in seeds if s not in fail]
        assert [f.seed for f in r.failed] == fail and not r.ok
        for f in r.failed:
            assert f.kind == "not converged" and f.reason == "step cap reached" and f.retried
            p = packing.Packing.load(f.file)
            assert not p.converged and p.message == "step cap reached"
        man = json.loads((out / MANIFEST).read_text())
        assert {s for s, m in man["members"].items() if m["state"] == "failed"} \
            == {str(s) for s in fail}
        kept = _bytes(out, fail)
        # resume without the option: reported again, not jammed, files untouched
        r2 = packing.ensemble(SCENE, seeds, out, executor=pool, progress=False)
        assert r2.made == () and [f.seed for f in r2.failed] == fail
        assert all(not f.retried and "retry_failed" in f.reason for f in r2.failed)
        assert _bytes(out, fail) == kept
        # with it (and the default step cap) they converge, bitwise as in-process jams
        r3 = packing.ensemble(SCENE, seeds, out, executor=pool, progress=False,
                              retry_failed=True)
    assert sorted(r3.made) == fail and r3.ok
    assert _bytes(out, seeds) == {s: ref[s] for s in seeds}
    man = json.loads((out / MANIFEST).read_text())
    assert all(m["state"] == "made" for m in man["members"].values())


def test_members_below_the_floor_count_as_failed_and_retry(tmp_path):
    # N = 64 at p = 1e-12, below its predicted limit ~2e-12: jams meet their raised ftol but
    # are not jammed packings (not rigid); the manifest must count them as failed, with the
    # enum, and --retry-failed must jam them again (deterministically failing the same way)
    import warnings

    scene = Scene(n=64, pressure=1e-12)
    seeds = [0, 1, 2]
    out = tmp_path / "ens"
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        with cf.ThreadPoolExecutor(2) as pool:
            r = packing.ensemble(scene, seeds, out, executor=pool, progress=False)
    floor = [w for w in got if issubclass(w.category, packing.FloorWarning)]
    assert len(floor) == 1 and "below the lowest pressure" in str(floor[0].message)  # once
    bad = sorted(f.seed for f in r.failed)
    assert bad and sorted(bad + list(r.made)) == seeds
    man = json.loads((out / MANIFEST).read_text())
    for s in seeds:
        p = packing.Packing.load(out / member_filename(s))
        m = man["members"][str(s)]
        assert m["jam_status"] == p.status.value and m["status"] == p.message
        assert (m["state"] == "made") == p.converged == (s in r.made)
        if not p.converged:
            f = next(f for f in r.failed if f.seed == s)
            assert f.kind == "not converged" and f.reason == p.message
            assert p.status in (packing.JamStatus.NOT_RIGID, packing.JamStatus.RESIDUAL)
    assert man["runs"][-1]["failed"] == len(bad)
    kept = _bytes(out, bad)
    with warnings.catch_warnings(), cf.ThreadPoolExecutor(1) as pool:
        warnings.simplefilter("ignore", packing.FloorWarning)
        r2 = packing.ensemble(scene, seeds, out, executor=pool, progress=False,
                              retry_failed=True)
    assert sorted(f.seed for f in r2.failed) == bad and all(f.retried for f in r2.failed)
    assert _bytes(out, bad) == kept  # jammed again: bitwise the same verdict and file
    # from the command line: failed members reported one line each, exit status 1
    proc = subprocess.run([sys.executable, "-m", "hgrain", "ensemble", "--n", "64",
                           "--pressure", "1e-12", "--count", "3", "--out", str(out),
                           "--retry-failed", "--workers", "1", "--no-progress"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith("hgrain ensemble: warning: p_t = 1e-12 is below")
    assert all(line.startswith("hgrain ensemble: ") for line in lines)
    assert sum("not converged: not rigid" in line or "not converged: residual" in line
               for line in lines) == len(bad)


def test_worker_exception_is_reported_per_seed_and_the_rest_go_on(reference, tmp_path):
    ref, _ = reference
    seeds = SEEDS[:4]
    out = tmp_path / "ens"
    with FailingSeed(2, max_workers=2) as pool:
        r = packing.ensemble(SCENE, seeds, out, executor=pool, progress=False)
    assert sorted(r.made) == [0, 1, 3]
    [f] = r.failed
    assert (f.seed, f.kind, f.file) == (2, "error", None)
    assert f.reason == "InputError: simulated bad input for seed 2"
    assert member_filename(2) not in _files(out)
    man = json.loads((out / MANIFEST).read_text())
    assert man["errors"]["2"]["reason"] == f.reason and "2" not in man["members"]
    with cf.ThreadPoolExecutor(2) as pool:  # a later run tries the seed again
        r2 = packing.ensemble(SCENE, seeds, out, executor=pool, progress=False)
    assert r2.made == (2,) and r2.ok and _bytes(out, seeds) == {s: ref[s] for s in seeds}
    assert json.loads((out / MANIFEST).read_text())["errors"] == {}


class KillerPool(cf.ProcessPoolExecutor):
    """A local pool whose task for one seed kills its worker process (like the OOM killer)."""

    victim = None

    def submit(self, fn, *args, **kwargs):
        if fn.__name__ == "_jam_member" and args[0].seed == KillerPool.victim:
            KillerPool.victim = None  # only once: the restarted pool is a healthy one
            return super().submit(os._exit, 3)
        return super().submit(fn, *args, **kwargs)


def test_a_dead_worker_fails_its_seeds_and_the_pool_is_restarted(reference, tmp_path,
                                                                  monkeypatch):
    import multiprocessing

    ref, _ = reference
    mod = sys.modules["packing.ensembles"]
    KillerPool.victim = 1
    monkeypatch.setattr(mod, "local_executor", lambda w: KillerPool(
        max_workers=w, mp_context=multiprocessing.get_context("spawn")))
    out = tmp_path / "ens"
    r = packing.ensemble(SCENE, SEEDS, out, workers=2, progress=False)
    lost = [f.seed for f in r.failed]
    assert 1 in lost and all(f.kind == "error" and "BrokenProcessPool" in f.reason
                             for f in r.failed)
    assert sorted(r.made + tuple(lost)) == SEEDS and set(range(4, 8)) <= set(r.made)
    assert json.loads((out / MANIFEST).read_text())["runs"][-1]["pool_restarts"] == 1
    r2 = packing.ensemble(SCENE, SEEDS, out, workers=2, progress=False)
    assert sorted(r2.made) == lost and r2.ok and _bytes(out, SEEDS) == ref


# -- resumability checks -------------------------------------------------------------------
def test_a_folder_of_another_ensemble_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "ens"
    with cf.ThreadPoolExecutor(1) as pool:
        packing.ensemble(SCENE, [0, 1], out, executor=pool, progress=False)
        kept = _bytes(out, [0, 1])
        manifest = (out / MANIFEST).read_bytes()
        with pytest.raises(InputError, match=r"holds a different ensemble \(scene: the folder "
                                             r"has pressure=0.001, requested pressure=0.002"):
            packing.ensemble(SCENE.replace(pressure=2e-3), [0, 1, 2], out, executor=pool)
        with pytest.raises(InputError, match="different ensemble.*ftol=1e-06"):
            packing.ensemble(SCENE, [0, 1, 2], out, executor=pool, ftol=1e-6)
        assert (out / MANIFEST).read_bytes() == manifest
        # without the manifest, each member file is checked against its seed's scene
        (out / MANIFEST).unlink()
        with pytest.raises(InputError, match="scene of packing-000000.npz.*n=64.*n=65"):
            packing.ensemble(SCENE.replace(n=65), [0], out, executor=pool)
        # a file that is not a packing is never overwritten
        (out / member_filename(2)).write_bytes(b"not a packing")
        with pytest.raises(InputError, match="packing-000002.npz.*not overwritten"):
            packing.ensemble(SCENE, [0, 1, 2], out, executor=pool)
        assert (out / member_filename(2)).read_bytes() == b"not a packing"
        (out / member_filename(2)).unlink()
        # a temporary left by a process killed outright (SIGKILL) is removed; the manifest is
        # rebuilt from the files
        (out / (".tmp-" + member_filename(1) + "-x1y2z3.npz")).write_bytes(b"partial")
        r = packing.ensemble(SCENE, [0, 1, 2], out, executor=pool, progress=False)
    assert r.skipped == (0, 1) and r.made == (2,) and not _temporaries(out)
    assert _bytes(out, [0, 1]) == kept
    man = json.loads((out / MANIFEST).read_text())
    assert set(man["members"]) == {"0", "1", "2"} and man["members"]["0"]["seconds"] is None


def test_bad_arguments_raise_input_error(tmp_path):
    with pytest.raises(InputError, match=r"seeds must be distinct, got 3 twice"):
        packing.ensemble(SCENE, [1, 3, 3], tmp_path / "a")
    with pytest.raises(InputError, match=r"seeds\[1\] must be >= 0, got -1"):
        packing.ensemble(SCENE, [0, -1], tmp_path / "a")
    with pytest.raises(InputError, match="at least one seed"):
        packing.ensemble(SCENE, [], tmp_path / "a")
    with pytest.raises(InputError, match="seeds must be an iterable of integers"):
        packing.ensemble(SCENE, 5, tmp_path / "a")
    with pytest.raises(InputError, match="scene must be a packing.Scene"):
        packing.ensemble({"n": 64}, [0], tmp_path / "a")
    with pytest.raises(InputError, match="executor must be a concurrent.futures.Executor"):
        packing.ensemble(SCENE, [0], tmp_path / "a", executor="local")
    with pytest.raises(InputError, match="either executor or workers"):
        packing.ensemble(SCENE, [0], tmp_path / "a", executor=cf.ThreadPoolExecutor(1),
                         workers=2)
    with pytest.raises(InputError, match="workers must be >= 1, got 0"):
        packing.ensemble(SCENE, [0], tmp_path / "a", workers=0)
    with pytest.raises(InputError, match="ftol must be < 1"):
        packing.ensemble(SCENE, [0], tmp_path / "a", ftol=2.0)
    with pytest.raises(InputError, match="does not exist"):
        packing.ensemble(SCENE, [0], tmp_path / "no" / "such")
    assert not (tmp_path / "a").exists()  # nothing is created before the checks pass


def test_command_line_errors_are_one_line_exit_2(tmp_path, capsys):
    from hgrain.cli import main

    assert main(["ensemble", "--count", "2", "--n", "64", "--seed", "4",
                 "--out", str(tmp_path / "e")]) == 2
    assert "takes --first-seed" in capsys.readouterr().err
    assert main(["ensemble", "--count", "0", "--out", str(tmp_path / "e")]) == 2
    assert "--count must be >= 1, got 0" in capsys.readouterr().err
    assert main(["ensemble", "--count", "2", "--workers", "2", "--scheduler", "tcp://x:1",
                 "--out", str(tmp_path / "e")]) == 2
    assert "--workers is for local processes" in capsys.readouterr().err
    assert main(["ensemble", "--count", "2", "--pressure", "-1",
                 "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pressure must be > 0" in err
    assert not (tmp_path / "e").exists()


# -- streaming -----------------------------------------------------------------------------
def test_iter_packings_files_and_folders_sorted_without_manifest(reference, tmp_path):
    ref, _ = reference
    out = tmp_path / "ens"
    out.mkdir()
    for s in (5, 0, 3):
        (out / member_filename(s)).write_bytes(ref[s])
    (out / MANIFEST).write_text("{}")
    (out / ".tmp-packing-000007.npz-abc.npz").write_bytes(b"partial")
    single = tmp_path / "single.npz"
    single.write_bytes(ref[1])
    it = packing.iter_packings([out, str(single)])
    assert iter(it) is it and not isinstance(it, (list, tuple))
    assert [p.scene.seed for p in it] == [0, 3, 5, 1]
    assert [p.scene.seed for p in packing.iter_packings(single)] == [1]


def test_iter_items_reads_paths_and_passes_objects_in_order(reference, tmp_path):
    ref, _ = reference
    out = tmp_path / "ens"
    out.mkdir()
    for s in (4, 2):
        (out / member_filename(s)).write_bytes(ref[s])
    single = tmp_path / "single.npz"
    single.write_bytes(ref[6])
    obj = packing.Packing.load(single)
    pair = ("network", "forces")  # passed on unread: the caller's converter judges it
    got = list(packing.iter_items([single, out, obj, pair]))
    assert [p.scene.seed for p in got[:4]] == [6, 2, 4, 6]
    assert got[3] is obj and got[4] is pair and len(got) == 5
    # one path, a folder, and a generator read lazily
    assert [p.scene.seed for p in packing.iter_items(out)] == [2, 4]
    assert [p.scene.seed for p in packing.iter_items(x for x in [out, single])] == [2, 4, 6]
    # a missing path in a list fails at the call, before anything is read
    with pytest.raises(packing.InputError, match="'nope.npz' does not exist"):
        packing.iter_items([single, "nope.npz"])


def test_iter_packings_holds_one_packing_at_a_time(reference, tmp_path):
    ref, _ = reference
    for s in SEEDS:
        (tmp_path / member_filename(s)).write_bytes(ref[s])
    it = packing.iter_packings(tmp_path)
    refs = []
    for p in it:
        refs.append(weakref.ref(p))
        del p
        gc.collect()
        # only the packing just yielded may be alive: the generator keeps none of the earlier
        assert sum(r() is not None for r in refs[:-1]) == 0
    assert len(refs) == 8


def test_iter_packings_errors_and_converged_only(reference, tmp_path):
    ref, _ = reference
    with pytest.raises(InputError, match="'.*nowhere.npz' does not exist"):
        packing.iter_packings([tmp_path / "nowhere.npz"])  # at the call, before iterating
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="holds no .npz packing files"):
        packing.iter_packings(empty)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / member_filename(0)).write_bytes(ref[0])
    (bad / member_filename(1)).write_bytes(b"garbage")
    it = packing.iter_packings(bad)
    assert next(it).scene.seed == 0
    with pytest.raises(InputError, match="packing-000001.npz' is not a readable .npz"):
        next(it)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    p = packing.jam(SCENE.replace(seed=0), max_steps=50)
    assert not p.converged
    p.save(mixed / member_filename(0))
    (mixed / member_filename(1)).write_bytes(ref[1])
    assert [q.converged for q in packing.iter_packings(mixed)] == [False, True]
    assert [q.scene.seed for q in packing.iter_packings(mixed, converged_only=True)] == [1]


# -- the full-size run ---------------------------------------------------------------
@pytest.mark.slow
def test_200_packings_of_1024_disks_interrupted_and_resumed(tmp_path):
    """The issue's run: 200 x N=1024 at p=1e-4 (~3 s each, ~5 min on 2 cores), SIGINT after 20."""
    _interrupt_and_resume(tmp_path, Scene(n=1024, pressure=1e-4), count=200, after=20,
                          sig=signal.SIGINT)


def test_a_folder_of_an_older_format_keeps_its_contact_law(tmp_path):
    # a manifest of version 1 and member files of format 1 were written when "harmonic" named
    # the law now called "harmonic_scaled": the folder is that ensemble, not the default law's
    from tests.test_packing_law import as_format1

    scaled = SCENE.replace(contact_law="harmonic_scaled")
    out = tmp_path / "ens"
    with cf.ThreadPoolExecutor(1) as pool:
        packing.ensemble(scaled, [0, 1], out, executor=pool, progress=False)
        man = json.loads((out / MANIFEST).read_text())
        man["version"] = 1
        man["scene"]["contact_law"] = "harmonic"
        (out / MANIFEST).write_text(json.dumps(man))
        for s in (0, 1):
            path = out / member_filename(s)
            as_format1(path, path)
        kept = _bytes(out, [0, 1])
        with pytest.raises(InputError, match=r"different ensemble \(scene: the folder has "
                                             r"contact_law='harmonic_scaled', requested "
                                             r"contact_law='harmonic'"):
            packing.ensemble(SCENE, [0, 1, 2], out, executor=pool, progress=False)
        r = packing.ensemble(scaled, [0, 1, 2], out, executor=pool, progress=False)
    assert r.skipped == (0, 1) and r.made == (2,)
    assert _bytes(out, [0, 1]) == kept  # the old members are left as they are
    man = json.loads((out / MANIFEST).read_text())
    assert man["version"] == 2 and man["scene"]["contact_law"] == "harmonic_scaled"
    assert packing.Packing.load(out / member_filename(0)).contact_law == "harmonic_scaled"
