"""Neighbour lists and race-free pair grouping of the ``packing`` kernels.

Conventions as in :mod:`packing._kernels` (reduced positions s in [0, 1)², radii).
Neighbour-list rows are (i, j, n_x, n_y): the pair of disk i with the image of disk j shifted by
(n_x L_x, n_y L_y).  Explicit image shifts make tiny periodic boxes (a disk touching several
images of a neighbour, or its own image) exact rather than a minimum-image approximation.
:func:`group_pairs` sorts the list into groups that concurrent threads may sum without touching
the same disk.
"""

from __future__ import annotations

import math

import numpy as np

from packing.jit import njit
from packing._kernels_slots import N_SLAB_MAX


@njit
def build_neighbors(s, L, rad, periodic, skin, nl):
    """Fill ``nl`` (cap, 4) with every pair whose surfaces are closer than ``skin``.

    Returns the number of rows written, or −(rows needed) if ``nl`` is too small.
    Periodic boxes with at least 3 cells per side use a cell list (O(N)); smaller periodic
    boxes enumerate all images explicitly (O(N²), only for tiny systems).  ``s`` must already
    be wrapped into [0, 1) when periodic.
    """
    n = s.shape[0]
    cap = nl.shape[0]
    rmax = 0.0
    for i in range(n):
        if rad[i] > rmax:
            rmax = rad[i]
    rcut = 2.0 * rmax + skin
    count = 0
    ncx = int(L[0] // rcut)
    ncy = int(L[1] // rcut)
    if periodic and (ncx < 3 or ncy < 3):
        kx = int(math.ceil(rcut / L[0])) + 1
        ky = int(math.ceil(rcut / L[1])) + 1
        for i in range(n):
            for j in range(i, n):
                cut = rad[i] + rad[j] + skin
                for nx in range(-kx, kx + 1):
                    for ny in range(-ky, ky + 1):
                        if i == j and (nx < 0 or (nx == 0 and ny <= 0)):
                            continue
                        dx = (s[j, 0] + nx - s[i, 0]) * L[0]
                        dy = (s[j, 1] + ny - s[i, 1]) * L[1]
                        if dx * dx + dy * dy < cut * cut:
                            if count < cap:
                                nl[count, 0] = i
                                nl[count, 1] = j
                                nl[count, 2] = nx
                                nl[count, 3] = ny
                            count += 1
        return count if count <= cap else -count
    if ncx < 1:
        ncx = 1
    if ncy < 1:
        ncy = 1
    head = -np.ones(ncx * ncy, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = int(s[i, 0] * ncx)
        cy = int(s[i, 1] * ncy)
        cx = min(max(cx, 0), ncx - 1)
        cy = min(max(cy, 0), ncy - 1)
        c = cx * ncy + cy
        cell_of[i] = c
        nxt[i] = head[c]
        head[c] = i
    for i in range(n):
        cx = cell_of[i] // ncy
        cy = cell_of[i] % ncy
        for ox in range(-1, 2):
            rx = cx + ox
            if periodic:
                wx = rx % ncx
                sx = (rx - wx) // ncx
            else:
                if rx < 0 or rx >= ncx:
                    continue
                wx = rx
                sx = 0
            for oy in range(-1, 2):
                ry = cy + oy
                if periodic:
                    wy = ry % ncy
                    sy = (ry - wy) // ncy
                else:
                    if ry < 0 or ry >= ncy:
                        continue
                    wy = ry
                    sy = 0
                j = head[wx * ncy + wy]
                while j >= 0:
                    if j > i:
                        dx = (s[j, 0] + sx - s[i, 0]) * L[0]
                        dy = (s[j, 1] + sy - s[i, 1]) * L[1]
                        cut = rad[i] + rad[j] + skin
                        if dx * dx + dy * dy < cut * cut:
                            if count < cap:
                                nl[count, 0] = i
                                nl[count, 1] = j
                                nl[count, 2] = sx
                                nl[count, 3] = sy
                            count += 1
                    j = nxt[j]
    return count if count <= cap else -count


@njit
def group_pairs(s, L, rad, nl, count, skin, pi, pj, px, py, gstart, slab_of):
    """Copy neighbour-list rows into the pair loop's compact form, sorted into race-free groups.

    ``pi``, ``pj`` (uint32) are the disks and ``px``, ``py`` (float64) the image shifts.
    Unsigned indices spare the loop numba's negative-index wraparound test on every load and
    store (with the float shifts, about 20 % off a force evaluation at N = 1024 and 4096).

    Groups: the box is cut into K slabs along x (K even, 4 <= K <= N_SLAB_MAX, each at least
    one cutoff wide and holding about 256 disks or more; K = 1 in small systems), by the disks'
    positions now (``slab_of``).  Group k < K holds the pairs inside slab k, group K + m the
    pairs across the boundary of slabs 2m and 2m + 1, group K + K/2 + m those across 2m + 1 and
    2m + 2 (mod K), group 2K the rest (pairs spanning more than one boundary).  Groups of one
    phase (inside; even boundaries; odd boundaries) touch disjoint sets of disks, so they can be
    summed concurrently; within a group the rows keep the neighbour-list order.  K depends only
    on N, the box and the radii, never on the thread count.  Returns K; ``gstart[g]:gstart[g +
    1]`` are the rows of group g.
    """
    n = s.shape[0]
    rmax = 0.0
    for i in range(n):
        if rad[i] > rmax:
            rmax = rad[i]
    K = int(L[0] // (2.0 * rmax + skin))
    kmax = min(N_SLAB_MAX, n // 256)  # slabs of >= 256 disks: fewer, longer loops at small N
    if K > kmax:
        K = kmax
    K -= K % 2
    if K < 4:
        K = 1
    for i in range(n):
        c = int(s[i, 0] * K)
        slab_of[i] = min(max(c, 0), K - 1)
    ng = 2 * K + 1
    gstart[:] = 0
    for k in range(count):
        g = _group_of(slab_of[nl[k, 0]], slab_of[nl[k, 1]], K)
        gstart[g + 1] += 1
    for g in range(ng):
        gstart[g + 1] += gstart[g]
    for g in range(ng + 1, gstart.shape[0]):
        gstart[g] = gstart[ng]
    fill = gstart[:ng].copy()
    for k in range(count):
        g = _group_of(slab_of[nl[k, 0]], slab_of[nl[k, 1]], K)
        r = fill[g]
        fill[g] += 1
        pi[r] = nl[k, 0]
        pj[r] = nl[k, 1]
        px[r] = nl[k, 2]
        py[r] = nl[k, 3]
    return K


@njit
def _group_of(a, b, K):
    if a == b:
        return a
    if (b - a) % K == 1:
        lo = a
    elif (a - b) % K == 1:
        lo = b
    else:
        return 2 * K
    if lo % 2 == 0:
        return K + lo // 2
    return K + K // 2 + lo // 2
