"""``hgrain bench NAME [ARGS...]``: run ``benchmarks/NAME.py`` (from the repository root)."""

from __future__ import annotations

import importlib
import importlib.util


def register(sub) -> None:
    p = sub.add_parser("bench", help="run a benchmark from benchmarks/ (repository checkout)")
    p.add_argument("name", help="benchmark name, e.g. fire, forces, recursion, layers, ensemble")
    p.add_argument("args", nargs="*", help="arguments passed to the benchmark (after --)")
    p.set_defaults(func=run)


def run(args) -> int:
    from packing import InputError

    import os
    import sys

    # The console script does not put the working directory on sys.path (python -m does):
    # from the root of a checkout, make its benchmarks/ importable.
    if (importlib.util.find_spec("benchmarks") is None
            and os.path.isfile(os.path.join(os.getcwd(), "benchmarks", "__init__.py"))):
        sys.path.insert(0, os.getcwd())
    if importlib.util.find_spec("benchmarks") is None:
        raise InputError("benchmarks/ is not importable: run hgrain bench from the root of an "
                         "hgrain source checkout")
    import benchmarks

    names = sorted(m.name for m in __import__("pkgutil").iter_modules(benchmarks.__path__)
                   if not m.name.startswith("_"))
    if args.name not in names:
        raise InputError(f"benchmark must be one of {', '.join(names)}, got {args.name!r}")
    import contextlib
    import io

    module = importlib.import_module(f"benchmarks.{args.name}")
    # A benchmark's own argparse prints a usage block on bad arguments: keep its last line only.
    # Benchmarks report on stdout, so holding stderr back until the end loses nothing.
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            module.main(args.args)
    except SystemExit as exc:
        if exc.code not in (0, None):
            lines = [x for x in err.getvalue().splitlines() if x.strip()]
            raise InputError(f"benchmark {args.name}: " +
                             (lines[-1] if lines else f"exit status {exc.code}")) from None
    sys.stderr.write(err.getvalue())
    return 0
