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

    if importlib.util.find_spec("benchmarks") is None:
        raise InputError("benchmarks/ is not importable: run hgrain bench from the root of an "
                         "hgrain source checkout")
    import benchmarks

    names = sorted(m.name for m in __import__("pkgutil").iter_modules(benchmarks.__path__)
                   if not m.name.startswith("_"))
    if args.name not in names:
        raise InputError(f"benchmark must be one of {', '.join(names)}, got {args.name!r}")
    module = importlib.import_module(f"benchmarks.{args.name}")
    module.main(args.args)
    return 0
