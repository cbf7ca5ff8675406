"""Where an ensemble's jams run: the worker task and the default local executor.

The task (:func:`_jam_member`, top level so that it pickles) jams one seed in a worker and
returns the packing or the error as text; :func:`local_executor` is the default pool of spawned
processes, started inside :func:`worker_environment` so that the workers use one numba thread
and share the BLAS/OpenMP threads (module docstring of :mod:`packing.ensembles`).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os
import socket

from packing import validation as v
from packing.scene import Scene


#: how many tasks a local pool holds per worker (queued + running): enough to keep every worker
#: busy, few enough that an interrupt cancels the rest at once
_QUEUE_PER_WORKER = 2


def _jam_member(scene: Scene, options: dict):
    """Jam one scene in a worker.  Returns ``(packing, None, where)`` or ``(None, error, where)``.

    Exceptions are turned into a message here so that one that cannot be pickled (or a traceback
    the caller cannot import) still reaches the caller as text.
    """
    from packing.protocols import jam

    where = f"{socket.gethostname()}:{os.getpid()}"
    try:  # warn=False: the caller warned once, before the work
        return jam(scene, progress=False, warn=False, **options), None, where
    except Exception as exc:  # reported per seed by the caller; the others go on
        msg = str(exc).splitlines()[0] if str(exc) else ""
        return None, f"{type(exc).__name__}: {msg}".rstrip(": "), where


def _warm_up():
    """A no-op task (benchmarks use it to start the workers before timing)."""
    import packing.protocols  # noqa: F401  (imports numba and the kernels' module)

    return os.getpid()


def usable_cores() -> int:
    """The CPUs this process may run on (its affinity where the system reports one), >= 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def _worker_environment(threads: int):
    """Set the thread variables the spawned workers inherit; restore them afterwards."""
    wanted = {"NUMBA_NUM_THREADS": "1"}
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        if name not in os.environ:
            wanted[name] = str(threads)
    saved = {k: os.environ.get(k) for k in wanted}
    os.environ.update(wanted)
    try:
        yield
    finally:
        for k, old in saved.items():
            if old is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = old


def local_executor(workers: int | None = None) -> cf.ProcessPoolExecutor:
    """The default executor: ``workers`` spawned processes (default: the usable cores).

    Create it inside :func:`worker_environment` (as :func:`ensemble` does) for the thread settings
    described in the module docstring to reach the workers.
    """
    import multiprocessing

    if workers is None:
        workers = usable_cores()
    v.integer("workers", workers, minimum=1)
    return cf.ProcessPoolExecutor(max_workers=workers,
                                  mp_context=multiprocessing.get_context("spawn"))


def worker_environment(workers: int):
    """Context manager: the environment under which :func:`local_executor` workers start."""
    return _worker_environment(max(1, usable_cores() // max(1, workers)))


def _stop_local_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel what is queued and end the running workers at once (after an interrupt)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.join(5)
