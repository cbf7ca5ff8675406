"""Ensembles: many packings of one scene from many seeds (docs/README.md, "Interfaces").

:func:`ensemble` jams ``scene.replace(seed=s)`` for every seed ``s`` through any
:class:`concurrent.futures.Executor` and writes one file per packing into a folder::

    out_dir/
        manifest.json            what was made and how (rewritten atomically after each packing)
        packing-000000.npz       seed 0 (``Packing.save``; deterministic bytes)
        packing-000001.npz       ...

Design decisions
----------------
* **Workers compute, the caller writes.**  A task jams one seed and returns the
  :class:`~packing.Packing` (a few tens of kB); the calling process saves it with
  ``Packing.save`` (atomic: temporary name, then rename) and updates the manifest.  So workers need
  no shared file system (a dask cluster may have none), there is a single writer of the folder, and
  an interrupted run (Ctrl-C, SIGTERM handled as an interrupt, a worker lost) never leaves a partial
  file.  A temporary file left by a process killed outright (SIGKILL) is removed by the next run.
* **Resumable.**  A seed whose file exists is not jammed again when the file loads with
  :meth:`Packing.load` and its scene and tolerances equal the requested ones.  A file that does not
  load, or belongs to another scene or other tolerances, is an error (the folder holds something
  else: choose another folder); it is never overwritten.  The manifest, when present, must describe
  the same ensemble (scene apart from the seed, ``ftol``, ``ptol``).
* **Failures.**  A packing that does not converge is still written (``converged=False``, its
  status and message inside the file: a step cap, a stall, or a jam that met its
  tolerances but is not a jammed packing, e.g. not rigid below the double-precision floor's
  pressure, :mod:`packing.convergence`), marked ``failed`` in the manifest and reported in
  :attr:`EnsembleResult.failed`; it does not count as made.  The same seed with the same code and
  tolerances fails the same way again (jamming is deterministic), so a later run retries it only
  with ``retry_failed=True`` (useful with a larger ``max_steps`` or ``stall_steps``, which are
  recorded but are not part of the ensemble's identity).  An exception raised while jamming one
  seed is reported for that seed and leaves no file; the other seeds go on, and a later run tries
  that seed again.  A worker process that dies (killed, out of memory) fails the seeds the pool
  held at that moment in the same way, and the default pool is restarted for the rest.
* **Default executor.**  Local processes (``spawn`` start method; one worker per usable core,
  at most one per seed to jam).  hgrain's numba kernels are serial, so a worker needs one thread;
  ``NUMBA_NUM_THREADS=1`` is set for the workers all the same, and ``OMP_NUM_THREADS``,
  ``OPENBLAS_NUM_THREADS`` and ``MKL_NUM_THREADS`` are set to cores // workers (at least 1)
  where the caller has not set them, so the machine is not oversubscribed.  On a
  dask.distributed cluster pass
  ``client.get_executor()``; dask's nanny already sets the BLAS and OpenMP variables to 1 (its
  ``distributed.nanny.pre-spawn-environ``; add ``NUMBA_NUM_THREADS: 1`` there, or to the workers'
  environment), and workers started with ``--nthreads 1`` (one process per core) match the local
  layout.  The workers need hgrain installed: a task is ``packing.executors._jam_member``.
* **Bitwise reproducible.**  A file depends only on the scene, the seed and the tolerances, never
  on the executor, the number of workers, the order of completion or an interruption.

:func:`packing.io.iter_packings` (re-exported here and as ``packing.iter_packings``) streams
packings from files and folders, one at a time, for analysis.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import json
import os
import time
import warnings
from concurrent.futures.process import BrokenProcessPool
from typing import Iterable

from packing import validation as v
from packing.atomic import atomic_path
from packing.fire import resolve_integrator
from packing.io import _json_safe
from packing.scene import Scene
from packing.manifest import (MANIFEST, MANIFEST_FORMAT, MANIFEST_VERSION,
                              member_filename, _versions, _now, _scene_record,
                              _read_manifest, _check_member, _remove_stale_temporaries,
                              _member_record)
from packing.executors import (_QUEUE_PER_WORKER, _jam_member, _stop_local_pool, usable_cores,
                               local_executor, worker_environment)

_JAM_DEFAULTS = dict(ptol=1e-4, max_steps=5_000_000, stall_steps=None)



@dataclasses.dataclass(frozen=True)
class Failure:
    """One ensemble member that is not a good packing after this call.

    Attributes
    ----------
    seed : int
    kind : {"not converged", "error"}
        ``not converged``: jammed but did not meet the tolerances (the file exists with
        ``converged=False``); ``error``: an exception while jamming (no file).
    reason : str
        The packing's ``status``, or the exception's type and message.
    file : str or None
        The file written for it (``not converged``), else None.
    retried : bool
        False when the failure is an earlier run's, taken from its file without jamming again
        (pass ``retry_failed=True`` to retry).
    """

    seed: int
    kind: str
    reason: str
    file: str | None = None
    retried: bool = True


@dataclasses.dataclass(frozen=True)
class EnsembleResult:
    """What one call of :func:`ensemble` did.

    Attributes
    ----------
    out_dir : str
        The folder.
    manifest : str
        Path of its ``manifest.json``.
    made : tuple of int
        Seeds jammed in this call that converged (file written).
    skipped : tuple of int
        Seeds whose valid, converged file was already there (not jammed again).
    failed : tuple of Failure
        Seeds that are not good packings after this call, with the reason.
    seconds : float
        Wall time of the call.
    workers : int or None
        Worker processes of the default executor (None for an executor passed in).
    executor : str
        Type name of the executor used.
    """

    out_dir: str
    manifest: str
    made: tuple
    skipped: tuple
    failed: tuple
    seconds: float
    workers: int | None
    executor: str

    @property
    def ok(self) -> bool:
        """True when every requested seed has a good packing."""
        return not self.failed

    def files(self) -> list[str]:
        """Paths of the converged packings (made or skipped), in seed order."""
        seeds = sorted(self.made + self.skipped)
        return [os.path.join(self.out_dir, member_filename(s)) for s in seeds]

    def summary(self) -> dict:
        """Plain-dict summary (the ``hgrain ensemble --json`` fields)."""
        return dict(
            out_dir=self.out_dir, manifest=self.manifest, made=list(self.made),
            skipped=list(self.skipped),
            failed=[dict(seed=f.seed, kind=f.kind, reason=f.reason, file=f.file,
                         retried=f.retried) for f in self.failed],
            n_made=len(self.made), n_skipped=len(self.skipped), n_failed=len(self.failed),
            seconds=self.seconds, workers=self.workers, executor=self.executor,
        )









def _check_seeds(seeds) -> list[int]:
    if isinstance(seeds, (str, bytes)):
        raise v.InputError(f"seeds must be an iterable of integers, got {seeds!r}")
    try:
        seeds = list(seeds)
    except TypeError:
        raise v.InputError(f"seeds must be an iterable of integers, got {seeds!r}") from None
    if not seeds:
        raise v.InputError("seeds must hold at least one seed, got none")
    out, seen = [], set()
    for k, s in enumerate(seeds):
        s = v.integer(f"seeds[{k}]", s, minimum=0, maximum=2**63 - 1)
        if s in seen:
            raise v.InputError(f"seeds must be distinct, got {s} twice")
        seen.add(s)
        out.append(s)
    return out













# -- the ensemble ---------------------------------------------------------------------------
def ensemble(scene: Scene, seeds: Iterable[int], out_dir, *, executor: cf.Executor | None = None,
             workers: int | None = None, progress: bool = True, ftol: float | None = None,
             ptol: float = _JAM_DEFAULTS["ptol"], max_steps: int = _JAM_DEFAULTS["max_steps"],
             stall_steps: int | None = _JAM_DEFAULTS["stall_steps"],
             retry_failed: bool = False, integrator: str | None = None) -> EnsembleResult:
    """Jam ``scene`` once per seed and write one packing file per seed into ``out_dir``.

    Parameters
    ----------
    scene : Scene
        The scene of every member; its own ``seed`` is ignored (member ``s`` is
        ``scene.replace(seed=s)``).
    seeds : iterable of int
        Distinct seeds in [0, 2**63 − 1].
    out_dir : str or path
        The ensemble folder.  Created if missing (its parent must exist).  A folder with a
        manifest or member files of another scene or other tolerances is refused.
    executor : concurrent.futures.Executor, optional
        Where the jams run: e.g. ``dask.distributed.Client(...).get_executor()``, or a
        ``ThreadPoolExecutor`` (the kernels release the GIL).  Left open after the call.  Default:
        a pool of ``workers`` local processes, shut down after the call.
    workers : int, optional
        Processes of the default pool (default: the usable cores; never more than the seeds to
        jam).  Only without ``executor``.
    progress : bool
        A tqdm bar over the members on stderr.
    ftol, ptol, max_steps, stall_steps
        As in :func:`packing.jam` (``ftol`` default :func:`packing.protocols.default_ftol` of the
        scene, fixed once for the whole ensemble).  ``ftol`` and ``ptol`` are part of the
        ensemble's identity; ``max_steps`` and ``stall_steps`` are recorded per member.
    retry_failed : bool
        Jam again the seeds whose file exists with ``converged=False`` (default: report them as
        failed without jamming).
    integrator : {"verlet", "euler"}, optional
        FIRE's form, as in :func:`packing.jam` (default there: ``"verlet"``, ``"euler"`` under
        bisection); the form used is recorded per run in the manifest.  It changes the
        trajectory, not the ensemble: members jammed with either are draws of the same one.

    Returns
    -------
    EnsembleResult
        ``made``, ``skipped``, ``failed`` (with reasons), ``seconds``.

    Warns
    -----
    FloorWarning
        Once, before any work, as :func:`packing.jam` would (p_t below the lowest pressure
        double precision resolves at this N, or an ``ftol`` below the floor); the members then
        do not warn again.

    Raises
    ------
    InputError
        Bad arguments, or a folder that holds another ensemble or a file that is not a packing of
        this one (nothing is overwritten).
    KeyboardInterrupt
        Passed on after the queued work is cancelled and the manifest records the interruption;
        the files written so far are complete and a later call resumes from them.

    Notes
    -----
    The manifest (``manifest.json``, JSON) holds ``scene`` (without its seed), ``tolerances``,
    ``seeds`` (all seeds requested so far), ``members`` (per seed: file, state ``made`` or
    ``failed``, status (the message), jam_status (the :class:`JamStatus` value), steps,
    residual, pressure, jam seconds, worker, hgrain version, time) and
    ``errors`` (per seed, the last exception), and ``runs`` (per call: start, end, seconds,
    executor, workers, counts, whether interrupted, versions, max_steps, stall_steps).  It is
    rewritten atomically after each completed packing.
    """
    from packing.convergence import FloorWarning, floor_warnings
    from packing.protocols import resolved_tolerances

    t0 = time.perf_counter()
    if not isinstance(scene, Scene):
        raise v.InputError(f"scene must be a packing.Scene, got {type(scene).__name__}")
    seeds = _check_seeds(seeds)
    ftol, ftol_given, stall_steps = resolved_tolerances(scene, ftol, ptol, max_steps,
                                                        stall_steps)
    ftol, ptol = float(ftol), float(ptol)
    _check_executor(executor, workers, retry_failed)
    integrator = resolve_integrator(integrator, scene.protocol)
    for msg in floor_warnings(scene, ftol, ftol_given=ftol_given, ptol=ptol):  # once
        warnings.warn(msg, FloorWarning, stacklevel=2)
    out_dir, manifest_path = _prepare_folder(out_dir, seeds)
    man = _open_manifest(manifest_path, out_dir, scene, seeds, ftol, ptol)
    versions = _versions()
    skipped, failed, todo = _inventory(man, scene, seeds, out_dir, ftol, ptol, retry_failed)
    own = executor is None
    n_workers = min(workers or usable_cores(), max(1, len(todo))) if own else None
    run = dict(started=_now(), executor=("ProcessPoolExecutor (spawn)" if own
                                         else type(executor).__name__),
               workers=n_workers, requested=len(seeds), to_jam=len(todo),
               max_steps=max_steps, stall_steps=stall_steps, retry_failed=retry_failed,
               integrator=integrator, versions=versions, interrupted=False, finished=None)
    if own:
        run["pool_restarts"] = 0
        run["threads"] = dict(NUMBA_NUM_THREADS=1,
                              other=max(1, usable_cores() // max(1, n_workers)))
    man["runs"].append(run)
    book = _Book(man, run, manifest_path, skipped, failed, versions, t0)
    book.write()
    options = dict(ftol=ftol, ptol=ptol, max_steps=max_steps, stall_steps=stall_steps,
                   integrator=integrator)
    _jam_all(scene, todo, options, executor, n_workers, out_dir, book,
             progress=progress, total=len(seeds))
    run["finished"] = _now()
    book.write()
    failed.sort(key=lambda f: f.seed)
    return EnsembleResult(
        out_dir=out_dir, manifest=manifest_path, made=tuple(sorted(book.made)),
        skipped=tuple(skipped), failed=tuple(failed), seconds=time.perf_counter() - t0,
        workers=n_workers, executor=run["executor"])


def _check_executor(executor, workers, retry_failed) -> None:
    """Refuse an executor that is not one, workers beside it, or a non-boolean retry_failed."""
    if executor is not None and not isinstance(executor, cf.Executor):
        raise v.InputError(f"executor must be a concurrent.futures.Executor, got "
                           f"{type(executor).__name__}")
    if executor is not None and workers is not None:
        raise v.InputError("workers sets the size of the default local pool; pass either "
                           "executor or workers, not both")
    if workers is not None:
        v.integer("workers", workers, minimum=1)
    if not isinstance(retry_failed, bool):
        raise v.InputError(f"retry_failed must be True or False, got {retry_failed!r}")


def _prepare_folder(out_dir, seeds):
    """(out_dir, manifest path): the folder made if missing (its parent must exist), the
    temporaries of a killed earlier run removed."""
    out_dir = os.fspath(out_dir)
    parent = os.path.dirname(os.path.abspath(out_dir))
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise v.InputError(f"output folder {out_dir!r} exists and is not a folder")
    if not os.path.isdir(parent):
        raise v.InputError(f"the folder {parent!r} that should hold {out_dir!r} does not exist")
    os.makedirs(out_dir, exist_ok=True)
    _remove_stale_temporaries(out_dir, seeds)
    return out_dir, os.path.join(out_dir, MANIFEST)


def _open_manifest(manifest_path, out_dir, scene, seeds, ftol, ptol) -> dict:
    """The folder's manifest (checked against this scene and tolerances), or a new one; the
    seeds asked for now added."""
    scene_rec = _scene_record(scene)
    if os.path.exists(manifest_path):
        man = _read_manifest(manifest_path, out_dir, scene_rec, ftol, ptol)
    else:
        man = dict(format=MANIFEST_FORMAT, version=MANIFEST_VERSION, scene=scene_rec,
                   tolerances=dict(ftol=ftol, ptol=ptol), seeds=[], members={}, errors={},
                   runs=[], created=_now())
    man.setdefault("errors", {})
    man["seeds"] = sorted(set(man["seeds"]) | set(seeds))
    return man


def _inventory(man, scene, seeds, out_dir, ftol, ptol, retry_failed):
    """(skipped, failed, todo): what the folder holds already, every file checked before any
    work; records rebuilt from files the manifest does not know."""
    skipped, failed, todo = [], [], []
    for s in seeds:
        name = member_filename(s)
        path = os.path.join(out_dir, name)
        if not os.path.exists(path):
            todo.append(s)
            continue
        p = _check_member(path, scene.replace(seed=s), ftol, ptol, out_dir)
        if man["members"].get(str(s)) is None:  # manifest lost or made elsewhere
            man["members"][str(s)] = _member_record(p, name, seconds=None, where=None,
                                                    versions=None)
        if p.converged:
            skipped.append(s)
        elif retry_failed:
            todo.append(s)
        else:
            failed.append(Failure(seed=s, kind="not converged", file=path, retried=False,
                                  reason=f"not converged in an earlier run ({p.message}); "
                                         f"retry with retry_failed=True / --retry-failed"))
    return skipped, failed, todo


class _Book:
    """The run's bookkeeping: the manifest, this run's record, and the members made, skipped
    and failed so far; :meth:`write` rewrites the manifest atomically."""

    def __init__(self, man, run, path, skipped, failed, versions, t0):
        self.man, self.run, self.path = man, run, path
        self.made, self.skipped, self.failed = [], skipped, failed
        self.versions, self.t0 = versions, t0

    def write(self) -> None:
        self.run.update(made=len(self.made), skipped=len(self.skipped), failed=len(self.failed))
        self.run["seconds"] = time.perf_counter() - self.t0
        with atomic_path(self.path) as tmp:
            with open(tmp, "w") as fh:
                json.dump(_json_safe(self.man), fh, indent=1, sort_keys=True)
                fh.write("\n")


def _jam_all(scene, todo, options, executor, n_workers, out_dir, book, *, progress, total):
    """Jam the seeds of ``todo`` on the executor (or a local pool of ``n_workers``), each
    result saved and the manifest rewritten as it comes; on an interrupt the queued work is
    cancelled and the manifest records it before the exception goes on."""
    own = executor is None
    run = book.run
    env = worker_environment(n_workers) if own else contextlib.nullcontext()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, initial=len(book.skipped) + len(book.failed), unit="packing",
                   desc=f"ensemble N={scene.n}", dynamic_ncols=True)
    pool = None
    pending: dict = {}
    try:
        with env:
            pool = local_executor(n_workers) if (own and todo) else executor
            queue = list(todo)
            limit = _QUEUE_PER_WORKER * n_workers if own else len(queue)
            while queue or pending:
                while queue and len(pending) < limit:
                    s = queue.pop(0)
                    try:
                        fut = pool.submit(_jam_member, scene.replace(seed=s), options)
                    except BrokenProcessPool:
                        if not own:
                            raise
                        # a worker died (killed, out of memory): the seeds it held are reported
                        # as errors; go on with a fresh pool
                        _stop_local_pool(pool)
                        pool = local_executor(n_workers)
                        run["pool_restarts"] += 1
                        fut = pool.submit(_jam_member, scene.replace(seed=s), options)
                    pending[fut] = s
                done, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: pending[f]):
                    s = pending.pop(fut)
                    _collect(fut, s, out_dir, book.man, book.made, book.failed, book.versions)
                    book.write()
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix_str(f"failed={len(book.failed)}", refresh=False)
    except BaseException:
        run["interrupted"] = True
        for fut in pending:
            fut.cancel()
        if own and pool is not None:
            _stop_local_pool(pool)
        with contextlib.suppress(BaseException):
            run["finished"] = _now()
            book.write()
        raise
    finally:
        if bar is not None:
            bar.close()
    if own and pool is not None:
        pool.shutdown(wait=True)



def _collect(fut, seed, out_dir, man, made, failed, versions) -> None:
    """Save one finished member (or record its failure) in the caller's process."""
    name = member_filename(seed)
    path = os.path.join(out_dir, name)
    try:
        packing, error, where = fut.result()
    except (Exception, cf.CancelledError) as exc:  # the task failed: a lost worker, a cancel
        msg = str(exc).splitlines()[0] if str(exc) else ""
        packing, error, where = None, f"{type(exc).__name__}: {msg}".rstrip(": "), None
    if packing is None:
        man["errors"][str(seed)] = dict(reason=error, worker=where, finished=_now())
        failed.append(Failure(seed=seed, kind="error", reason=error))
        return
    packing.save(path)
    man["errors"].pop(str(seed), None)
    man["members"][str(seed)] = _member_record(packing, name, seconds=float(packing.seconds),
                                               where=where, versions=versions)
    if packing.converged:
        made.append(seed)
    else:
        failed.append(Failure(seed=seed, kind="not converged", reason=packing.message, file=path))
