"""Decompression in double-double: rigid packings below the double-precision floor, and exactly
isostatic ones, with what they cost.

``python -m benchmarks.decompression [--sizes 256 1024 4096] [--seeds 1 2 3] [--start 1e-7]
[--to 1e-9 1e-10 1e-11 1e-12] [--iso-sizes 256 1024] [--iso-seeds 1 ... 10] [--iso-to 1e-9]
[--iso-mixtures bidisperse polydisperse] [--boundary periodic]
[--fig docs/bench_decompression.png]``

Part 1, the floor moved: for each (N, seed) a packing jammed by FIRE at ``--start`` (periodic,
or with ``--boundary walls`` between walls whose two pistons each rung moves)
(default law and protocol), then :func:`packing.decompress` down the pressures of ``--to`` in
turn, each from the last: the verdict of the decompressed packing (the jam's verdict, on
contacts found in double-double), its excess, max|F|/⟨f⟩ in double-double, |p/p_t − 1|, the
contacts opened on the way and the seconds, beside the double-precision floor (3.7) FIRE would
sit on at that pressure.

Part 2, exactly isostatic packings: ``decompress(..., isostatic=True)`` from the same start to
``--iso-to`` and on until the network has excess 0, for the bidisperse mixture and a
polydisperse one over the same diameters (``--iso-mixtures``): how many seeds get there, at
which pressure, with how many contacts opened, how the others end, and for those that keep
contacts in excess, the states of self-stress beyond the load's: their size in contacts and
whether they lie on disks of one radius (a patch of the triangular crystal, whose equal
distances make its constraints degenerate, holds a self-stress of its own at any pressure).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from benchmarks._report import add_figure_option, header, table, write_figure

#: the polydisperse mixture of part 2: diameters uniform on [1, 1.4], the bidisperse range
SPREAD = 0.2


def _jam(n, p, seed, dispersity="bidisperse", boundary="periodic"):
    import packing

    t0 = time.perf_counter()
    kw = dict(spread=SPREAD) if dispersity == "polydisperse" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", packing.FloorWarning)
        pk = packing.jam(packing.Scene(n=n, pressure=p, seed=seed, dispersity=dispersity,
                                       boundary=boundary, **kw))
    return pk, time.perf_counter() - t0


def _floor_rows(n, seed, start, targets, boundary="periodic"):
    """Part 1 for one (N, seed): one row per target pressure."""
    import packing
    from packing.convergence import double_precision_floor

    pk, t_jam = _jam(n, start, seed, boundary=boundary)
    rows, here = [], pk
    for p_t in sorted(targets, reverse=True):
        if not here.converged:
            break
        d = packing.decompress(here, p_t)
        q = d.packing
        fire_floor = double_precision_floor(tuple(q.box), float(np.mean(q.law_forces()[
            q.contacts.backbone])))
        if not d.converged:          # the packing came back unchanged: say so, go no lower
            rows.append([n, seed, pk.status.value, t_jam, p_t, d.status.value, "-", "-",
                         np.nan, np.nan, int(d.opened.sum()), d.seconds, np.nan])
            break
        rows.append([n, seed, pk.status.value, t_jam, p_t, d.status.value, q.status.value,
                     q.excess, d.residual, abs(q.pressure / p_t - 1.0), int(d.opened.sum()),
                     d.seconds, fire_floor])
        here = q
    return rows


def _iso_row(n, seed, start, to, dispersity, boundary="periodic"):
    import packing

    pk, t_jam = _jam(n, start, seed, dispersity, boundary)
    if not pk.converged:
        return [dispersity, n, seed, pk.status.value, pk.excess, "-", np.nan, np.nan, 0, "-",
                0, np.nan, ""]
    d = packing.decompress(pk, to, isostatic=True)
    q = d.packing if d.converged or d.status.value == "not_isostatic" else pk
    end = float(d.pressures[-1]) if d.pressures.size else np.nan
    return [dispersity, n, seed, pk.status.value, pk.excess, d.status.value, end,
            int(d.excess[-1]) if d.excess.size else np.nan, int(d.opened.sum()),
            q.status.value if q is not pk else "-",
            localized_self_stresses(q) if d.status.value == "not_isostatic" else "-", d.seconds,
            d.detail[:60]]


def localized_self_stresses(p) -> str:
    """The states of self-stress of a packing's backbone beyond the one that carries its
    load, each as its support (contacts with a force above 1e-8 of its largest) and whether
    those contacts all join disks of one radius: "12 equal" is a hexagon of equal disks.

    The null space of the equilibrium matrix (2N' × N_c, unit normals) at fixed box has
    dimension excess + 1 in a periodic box, excess + 2 between walls (a disk–wall contact
    is a column at its disk alone; the walls carry two loads, σ_xx and σ_yy).  With two states
    the sparsest combination is found exactly (one vanishing at each contact in turn); with
    more, a reduced echelon basis (pivoted QR) is reported.  The widest states (the loads)
    are left out.
    """
    import scipy.linalg as sl

    c = p.contacts
    bb = np.asarray(c.backbone) & (np.asarray(c.a) != np.asarray(c.b))
    a, b, nrm = np.asarray(c.a)[bb], np.asarray(c.b)[bb], np.asarray(c.normal)[bb]
    live = np.flatnonzero(~np.asarray(c.rattler))
    idx = np.full(p.n, -1)
    idx[live] = np.arange(live.size)
    cols = np.arange(a.size)
    pair = b >= 0
    A = np.zeros((2 * live.size, a.size))
    for u in range(2):
        np.add.at(A, (2 * idx[a] + u, cols), -nrm[:, u])
        np.add.at(A, (2 * idx[b[pair]] + u, cols[pair]), nrm[pair, u])
    loads = 1 if p.boundary == "periodic" else 2
    null = sl.null_space(A, rcond=1e-10)
    if null.shape[1] <= loads:
        return "-"
    if null.shape[1] == 2:
        combos = null @ np.stack([null[:, 1], -null[:, 0]])      # column k vanishes at k
    else:
        _, _, piv = sl.qr(null.T, pivoting=True)
        combos = null @ np.linalg.inv(null[piv[:null.shape[1]]])
    big = np.abs(combos) > 1e-8 * np.abs(combos).max(axis=0)
    size = big.sum(axis=0)
    keep = [int(np.argmin(size))] if null.shape[1] == 2 else \
        [k for k in np.argsort(size)[:-loads]]
    r = np.asarray(p.radii)
    out = []
    for k in keep:
        on = big[:, k] & pair
        equal = bool(np.all(r[a[on]] == r[b[on]]))
        out.append(f"{int(size[k])}{' equal' if equal else ''}")
    return ", ".join(out)


FLOOR_COLUMNS = [("N", "{}"), ("seed", "{}"), ("jam", "{}"), ("jam s", "{:.1f}"),
                 ("p_t", "{:g}"), ("decompress", "{}"), ("verdict", "{}"), ("excess", "{}"),
                 ("max|F|/<f> dd", "{:.2g}"), ("|p/p_t-1|", "{:.1e}"), ("opened", "{}"),
                 ("s", "{:.2f}"), ("FIRE floor (3.7)", "{:.1e}")]
ISO_COLUMNS = [("mixture", "{}"), ("N", "{}"), ("seed", "{}"), ("jam", "{}"),
               ("excess at start", "{}"), ("decompress", "{}"), ("p at end", "{:.3g}"),
               ("excess", "{}"), ("opened", "{}"), ("verdict", "{}"),
               ("localized self-stresses", "{}"), ("s", "{:.2f}"), ("why not", "{}")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 1024, 4096])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--start", type=float, default=1e-7)
    ap.add_argument("--to", type=float, nargs="+", default=[1e-9, 1e-10, 1e-11, 1e-12])
    ap.add_argument("--iso-sizes", type=int, nargs="*", default=[256, 1024])
    ap.add_argument("--iso-seeds", type=int, nargs="+", default=list(range(1, 11)))
    ap.add_argument("--iso-to", type=float, default=1e-9)
    ap.add_argument("--iso-mixtures", nargs="+", default=["bidisperse", "polydisperse"],
                    choices=["bidisperse", "polydisperse"])
    ap.add_argument("--boundary", choices=("periodic", "walls"), default="periodic",
                    help="periodic (default), or walls with both pistons moved to each rung")
    add_figure_option(ap, "decompression")
    args = ap.parse_args(argv)
    print(header("hgrain: decompression in double-double",
                 runs=f"N {args.sizes}, seeds {args.seeds}, start {args.start:g}, to "
                      f"{args.to}; isostatic N {args.iso_sizes}, seeds {args.iso_seeds}, "
                      f"to {args.iso_to:g}, {args.boundary}"), flush=True)
    rows = []
    for n in args.sizes:
        for seed in args.seeds:
            got = _floor_rows(n, seed, args.start, args.to, args.boundary)
            rows += got
            print(f"  N = {n}, seed {seed}: " + ", ".join(
                f"{r[4]:g} {r[6]} ({r[8]:.1g})" for r in got), flush=True)
    iso = []
    for mix in args.iso_mixtures:
        for n in args.iso_sizes:
            for seed in args.iso_seeds:
                iso.append(_iso_row(n, seed, args.start, args.iso_to, mix, args.boundary))
                print(f"  isostatic {mix} N = {n}, seed {seed}: {iso[-1][5]} {iso[-1][9]}",
                      flush=True)
    print()
    print("the floor moved (each row decompressed from the one above):")
    print(table(rows, FLOOR_COLUMNS))
    if iso:
        print()
        print(f"exactly isostatic (decompress(..., isostatic=True) from p = {args.start:g}):")
        print(table(iso, ISO_COLUMNS))
        for mix in args.iso_mixtures:
            for n in args.iso_sizes:
                mine = [r for r in iso if r[0] == mix and r[1] == n]
                ok = sum(r[5] == "isostatic" and r[9] == "converged" for r in mine)
                stuck = [r for r in mine if r[5] == "not_isostatic"]
                equal = sum(r[10] != "-" and r[10].count("equal") == r[7] for r in stuck)
                print(f"{mix} N = {n}: {ok} of {len(mine)} seeds isostatic and converged; "
                      f"{len(stuck)} kept contacts in excess down to the lowest pressure, "
                      f"{equal} of them with one localized self-stress on equal disks per "
                      f"contact in excess")
    figure(args.fig, rows)


def figure(path, rows):
    """Write the decompressed packings' residual against pressure, beside FIRE's floor.

    Parameters
    ----------
    path : str
        Output file; empty: nothing is drawn.
    rows : list of list
        Part 1's rows (``FLOOR_COLUMNS``).
    """
    return write_figure(path, _draw, rows)


def _draw(plt, rows):
    fig, ax = plt.subplots(figsize=(5.4, 3.8))
    sizes = sorted({r[0] for r in rows})
    for k, n in enumerate(sizes):
        mine = [r for r in rows if r[0] == n]
        ok = [r for r in mine if r[6] == "converged"]
        bad = [r for r in mine if r[6] != "converged"]
        ax.loglog([r[4] for r in ok], [r[8] for r in ok], "o", ms=4, color=f"C{k}",
                  label=f"N = {n}, decompressed, converged")
        if bad:
            ax.loglog([r[4] for r in bad], [r[8] for r in bad], "x", ms=6, color=f"C{k}",
                      label=f"N = {n}, not converged")
        fl = sorted({(r[4], r[12]) for r in mine})
        ax.loglog([f[0] for f in fl], [f[1] for f in fl], "--", color=f"C{k}", lw=1,
                  label=f"N = {n}, double-precision floor (3.7)")
    ax.set_xlabel("pressure p_t")
    ax.set_ylabel("max|F| / <f>")
    ax.invert_xaxis()
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    ax.set_title("decompression in double-double at the contact network", fontsize=9)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()
