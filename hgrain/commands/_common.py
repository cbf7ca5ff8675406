"""Helpers shared by the subcommands: JSON output and atomic file writes."""

from __future__ import annotations

import json
import math
import sys

import numpy as np


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if math.isfinite(x) else None  # JSON has no NaN/inf: null says "not defined"
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def emit_json(obj) -> None:
    """Print one JSON object on stdout (and nothing else there)."""
    sys.stdout.write(json.dumps(_plain(obj), indent=2, allow_nan=False) + "\n")
    sys.stdout.flush()


def log(*parts) -> None:
    """Human-readable lines go to stderr when --json owns stdout, else stdout."""
    print(*parts, file=sys.stderr)


def save_figure(fig, path) -> None:
    """Write a matplotlib figure atomically (see :func:`packing.atomic.atomic_path`)."""
    import os

    from packing.atomic import atomic_path
    from packing.validation import InputError

    ext = os.path.splitext(os.fspath(path))[1].lstrip(".").lower()
    kinds = fig.canvas.get_supported_filetypes()
    if ext and ext not in kinds:  # no extension: matplotlib's default format
        raise InputError(f"--plot {os.fspath(path)!r}: format {ext!r} is not supported "
                         f"(supported formats: {', '.join(sorted(kinds))})")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
