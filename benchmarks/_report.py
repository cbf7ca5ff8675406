"""What every benchmark shares: the header it prints (what ran, where, when, with which
versions), its plain-text tables, and the writing of its figure (``--fig PATH``)."""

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


# ------------------------------------------------------------------------------ figures -----
def add_figure_option(ap, name, default=None, aliases=()):
    """Add ``--fig PATH`` (default ``docs/bench_<name>.png``) and ``--no-fig`` to a parser.

    Parameters
    ----------
    ap : argparse.ArgumentParser
        The benchmark's parser.
    name : str
        Benchmark name, used for the default file name.
    default : str, optional
        Default path instead of ``docs/bench_<name>.png``.
    aliases : tuple of str, optional
        Further option strings for ``--fig`` (e.g. an older ``--out``).

    Notes
    -----
    Both options store into ``args.fig``; an empty string (``--fig ''`` or ``--no-fig``)
    means: draw nothing.
    """
    default = default if default is not None else os.path.join("docs", f"bench_{name}.png")
    group = ap.add_mutually_exclusive_group()
    group.add_argument("--fig", *aliases, dest="fig", default=default, metavar="PATH",
                       help=f"where to write the figure (default {default}; '' for none)")
    group.add_argument("--no-fig", dest="fig", action="store_const", const="",
                       help="print the tables only, draw no figure")


def stamp() -> str:
    """One line for a figure's foot: date, machine and versions of the run that drew it."""
    import numpy

    import hgrain

    return (f"{datetime.date.today().isoformat()} | {cpu_model()}, {os.cpu_count()} CPUs | "
            f"python {platform.python_version()}, numpy {numpy.__version__}, "
            f"hgrain {hgrain.__version__}")


def write_figure(path, draw, *args, **kwargs):
    """Draw a benchmark figure and write it atomically to ``path``; print ``figure: PATH``.

    Call it after the benchmark has printed its tables: a failure here then loses nothing
    that was measured.

    Parameters
    ----------
    path : str or None
        Output file (its format from the extension).  Empty or None: do nothing.  A missing
        parent folder is created.
    draw : callable
        ``draw(plt, *args, **kwargs)`` returning the matplotlib Figure; ``plt`` is
        ``matplotlib.pyplot`` on the non-interactive Agg backend (imported here, lazily).
    *args, **kwargs
        Passed on to ``draw`` (the rows the benchmark measured).

    Returns
    -------
    str or None
        ``path`` once written; None when no figure was asked for.

    Raises
    ------
    SystemExit
        Exit status 1 when the figure could not be drawn or written; the traceback and a
        one-line reason go to stderr and no partial file is left at ``path``.
    """
    if not path:
        return None
    path = os.fspath(path)
    fig = None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from hgrain.commands._common import save_figure

        fig = draw(plt, *args, **kwargs)
        fig.text(0.995, 0.002, stamp(), ha="right", va="bottom", fontsize=6, color="0.45")
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        save_figure(fig, path)
    except Exception as exc:
        import traceback

        traceback.print_exc()
        print(f"figure not written: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(1) from exc
    finally:
        if fig is not None:
            import matplotlib.pyplot as plt

            plt.close(fig)
    print(f"figure: {path}", flush=True)
    return path


def guide(ax, x, exponent, through, label, **style):
    """Draw a power-law guide ``y = y0 (x / x0)^exponent`` through the point ``through``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Log-log axes.
    x : array_like
        Abscissae spanned by the guide (its minimum and maximum are used).
    exponent : float
        Power of the guide.
    through : (float, float)
        The point (x0, y0) the guide passes through, usually the first measured one.
    label : str
        Legend text; it should say that the line is a guide, not a fit.
    **style
        Passed to ``ax.plot`` (default: thin dashed grey).
    """
    import numpy as np

    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x) & (x > 0)]
    if x.size == 0:
        return
    xs = np.geomspace(x.min(), x.max(), 20) if x.min() < x.max() else x[:1]
    x0, y0 = through
    opts = dict(ls="--", lw=1.0, color="0.5")
    opts.update(style)
    ax.plot(xs, y0 * (xs / x0) ** exponent, label=label, **opts)


def no_data(ax, what="no rows measured"):
    """Mark an empty panel (e.g. a table that was skipped by the arguments)."""
    ax.text(0.5, 0.5, what, ha="center", va="center", transform=ax.transAxes, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


def tidy_log(ax, xticks):
    """Major x ticks at ``xticks`` (the N, worker counts or samples measured), labelled as
    plain numbers (integers) or with two significant digits, and no minor ticks between them:
    a log axis over a decade or two otherwise crowds its minor labels."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    ticks = sorted({float(t) for t in xticks})
    if not ticks:
        return
    plain = all(t == int(t) and abs(t) < 1e5 for t in ticks)
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_major_formatter(FuncFormatter(
        lambda v, _pos: f"{int(v)}" if plain else f"{v:.2g}"))
