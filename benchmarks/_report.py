"""The header every benchmark prints: what ran, where, when, with which versions."""

from __future__ import annotations

import datetime
import os
import platform
import sys


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _module_name() -> str:
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is not None and spec.name:
        return spec.name
    return "benchmarks." + os.path.splitext(os.path.basename(sys.argv[0]))[0]


def header(title: str, **extra) -> str:
    """Lines: title, date, command, machine (CPU, cores, load), versions, then ``extra``."""
    import numba
    import numpy
    import scipy

    import hgrain

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    lines = [
        title,
        f"date      {datetime.datetime.now().isoformat(timespec='seconds')}",
        f"command   python -m {_module_name()} " + " ".join(sys.argv[1:]),
        f"machine   {cpu_model()} | {os.cpu_count()} CPUs ({usable} usable) | "
        f"load {os.getloadavg()[0]:.2f}",
        f"versions  python {platform.python_version()}, numpy {numpy.__version__}, "
        f"scipy {scipy.__version__}, numba {numba.__version__}, hgrain {hgrain.__version__}",
    ]
    lines += [f"{k:<9} {v}" for k, v in extra.items()]
    return "\n".join(lines)


def table(rows, columns) -> str:
    """Plain-text table: ``columns`` is a list of (title, format) pairs, rows lists of values."""
    cells = [[t for t, _ in columns]]
    for r in rows:
        cells.append([("" if x is None else (fmt.format(x) if fmt else str(x)))
                      for x, (_, fmt) in zip(r, columns)])
    w = [max(len(c[k]) for c in cells) for k in range(len(columns))]
    out = ["  ".join(c[k].rjust(w[k]) for k in range(len(columns))) for c in cells]
    out.insert(1, "  ".join("-" * x for x in w))
    return "\n".join(out)
