"""``hgrain ensemble``: jam many packings of one scene (seeds first … first+count−1) into a folder.

One file per packing, written atomically; resumable (run the same command again and only the
missing seeds are jammed); a manifest records what was made and how.  See :mod:`packing.ensembles`.
"""

from __future__ import annotations

import argparse
import signal

from hgrain.commands._common import emit_json, log
from hgrain.commands.pack import add_scene_arguments, jam_options, scene_from_args


def register(sub) -> None:
    p = sub.add_parser("ensemble", help="jam many packings (one per seed) into a folder, "
                                        "resumably, on local processes or a dask cluster")
    add_scene_arguments(p)
    # an ensemble takes --first-seed; --seed is hidden from --help and refused with a hint
    p.set_defaults(seed=None)
    for action in p._actions:
        if action.dest == "seed":
            action.help = argparse.SUPPRESS
    p.add_argument("--count", type=int, required=True, help="number of packings (seeds)")
    p.add_argument("--first-seed", type=int, default=0,
                   help="first seed (default 0): seeds first … first+count-1")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="ensemble folder (created if missing; its parent must exist)")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: the usable cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on a dask.distributed cluster (e.g. tcp://host:8786; needs the "
                        "dask extra) instead of local processes")
    p.add_argument("--retry-failed", action="store_true",
                   help="jam again seeds whose earlier file did not converge")
    p.add_argument("--max-steps", type=int, default=None, help="FIRE step cap per packing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _dask_executor(address):
    from packing import InputError

    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs the optional dask extra: "
                         "pip install 'hgrain[dask]'") from None
    try:
        client = Client(address, timeout="30s")
    except (OSError, TimeoutError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"cannot reach the dask scheduler {address!r}: {msg}") from None
    return client


def run(args) -> int:
    import packing
    from packing import InputError

    if args.seed is not None:
        raise InputError(f"hgrain ensemble takes --first-seed (seeds first … first+count-1), "
                         f"not --seed (got --seed {args.seed})")
    if args.count < 1:
        raise InputError(f"--count must be >= 1, got {args.count}")
    if args.first_seed < 0 or args.first_seed + args.count - 1 > 2**63 - 1:
        raise InputError(f"--first-seed must be >= 0 with first+count-1 <= 2**63-1, got "
                         f"{args.first_seed}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise InputError("--workers is for local processes; with --scheduler the cluster's "
                         "workers are used (give one of them)")
    args.seed = 0
    scene = scene_from_args(args)  # validates every scene option before any work
    opts = jam_options(args)
    if args.max_steps is not None:
        opts["max_steps"] = args.max_steps
    seeds = range(args.first_seed, args.first_seed + args.count)

    # SIGTERM (a batch system's stop) behaves like Ctrl-C: queued work is cancelled, the
    # manifest records the interruption and no partial file stays behind.
    old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
    client = None
    try:
        executor = None
        if args.scheduler:
            client = _dask_executor(args.scheduler)
            executor = client.get_executor()
        result = packing.ensemble(scene, seeds, args.out, executor=executor,
                                  workers=args.workers, progress=not args.no_progress,
                                  retry_failed=args.retry_failed, **opts)
    finally:
        signal.signal(signal.SIGTERM, old_term)
        if client is not None:
            client.close()

    if args.json:
        emit_json(result.summary())
    else:
        print(f"made {len(result.made)}, skipped {len(result.skipped)} (already there), "
              f"failed {len(result.failed)} of {args.count} in {result.seconds:.1f} s "
              f"-> {result.out_dir}")
    for f in result.failed:
        log(f"hgrain ensemble: seed {f.seed} {f.kind}: {f.reason}")
    return 0 if result.ok else 1
