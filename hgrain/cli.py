"""``hgrain`` command line: argparse subcommands, thin.

Each subcommand lives in ``hgrain/commands/<name>.py`` and defines ``register(subparsers)`` (adds
its parser and sets ``func``).  Errors a user can cause (bad values, bad files: the library's
``InputError`` and ``OSError``) are printed as one line ``hgrain <command>: error: ...`` on stderr
with exit status 2, never a traceback; any other exception is a bug and keeps its traceback.
Warnings (e.g. ``packing.FloorWarning`` before a jam below the double-precision floor) are printed
as one line ``hgrain <command>: warning: ...`` on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hgrain import __version__

# Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ["pack", "refine", "forces", "stats", "layers", "htheorem", "recursion", "ensemble",
            "demo", "criticality"]


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line (no usage dump) with exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hgrain", description="hgrain: jammed disk packings, contact forces from "
                     "geometry, and a layer-by-layer test of the granular H theorem.")
    parser.add_argument("--version", action="version", version=f"hgrain {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"hgrain.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"hgrain.commands.{name}":
                continue  # that subcommand is not part of this build
            raise
        module.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    import warnings

    from packing.validation import InputError

    def one_line(message, category, filename, lineno, file=None, line=None):
        text = str(message).splitlines()[0] if str(message) else category.__name__
        print(f"hgrain {args.command}: warning: {text}", file=sys.stderr, flush=True)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line  # restored when the block ends
            return int(args.func(args) or 0)
    except (InputError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"hgrain {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hgrain {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
