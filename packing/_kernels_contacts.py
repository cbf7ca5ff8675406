"""Contacts and rattlers of the ``packing`` kernels (docs/physics.md §4).

:func:`contact_list` picks the contacts out of a neighbour list (and the disk–wall contacts),
:func:`rattler_mask` marks the rattlers iteratively.
"""

from __future__ import annotations

import math

import numpy as np

from packing.jit import njit


@njit
def contact_list(s, L, rad, periodic, gap, nl, count):
    """Contacts among neighbour-list rows: pairs with d < r_i + r_j + gap, and disk–wall
    contacts (walls only) with distance to the wall < r_i + gap/2.

    Returns (a, b, shift, normal, dist) with a, b the disks (b = −1 − w for wall w = 0..3:
    left, right, bottom, top), shift (m, 2) the image of b, normal (m, 2) the unit vector from
    a towards b (towards the wall), dist the centre distance (centre–wall distance for walls).
    """
    m = 0
    sel = np.empty(count, dtype=np.int64)
    for k in range(count):
        i = nl[k, 0]
        j = nl[k, 1]
        dx = (s[j, 0] + nl[k, 2] - s[i, 0]) * L[0]
        dy = (s[j, 1] + nl[k, 3] - s[i, 1]) * L[1]
        cut = rad[i] + rad[j] + gap
        if dx * dx + dy * dy < cut * cut:
            sel[m] = k
            m += 1
    nw = 0
    n = s.shape[0]
    if not periodic:
        for i in range(n):
            for w in range(4):
                h = _wall_distance(s, L, i, w)
                if h < rad[i] + 0.5 * gap:
                    nw += 1
    a = np.empty(m + nw, dtype=np.int64)
    b = np.empty(m + nw, dtype=np.int64)
    shift = np.zeros((m + nw, 2), dtype=np.int64)
    normal = np.empty((m + nw, 2))
    dist = np.empty(m + nw)
    for c in range(m):
        k = sel[c]
        i = nl[k, 0]
        j = nl[k, 1]
        dx = (s[j, 0] + nl[k, 2] - s[i, 0]) * L[0]
        dy = (s[j, 1] + nl[k, 3] - s[i, 1]) * L[1]
        d = math.sqrt(dx * dx + dy * dy)
        a[c] = i
        b[c] = j
        shift[c, 0] = nl[k, 2]
        shift[c, 1] = nl[k, 3]
        if d > 0.0:
            normal[c, 0] = dx / d
            normal[c, 1] = dy / d
        else:
            normal[c, 0] = 1.0
            normal[c, 1] = 0.0
        dist[c] = d
    c = m
    if not periodic:
        for i in range(n):
            for w in range(4):
                h = _wall_distance(s, L, i, w)
                if h < rad[i] + 0.5 * gap:
                    a[c] = i
                    b[c] = -1 - w
                    normal[c, 0] = -1.0 if w == 0 else (1.0 if w == 1 else 0.0)
                    normal[c, 1] = -1.0 if w == 2 else (1.0 if w == 3 else 0.0)
                    dist[c] = h
                    c += 1
    return a, b, shift, normal, dist


@njit
def _wall_distance(s, L, i, w):
    if w == 0:
        return s[i, 0] * L[0]
    if w == 1:
        return L[0] - s[i, 0] * L[0]
    if w == 2:
        return s[i, 1] * L[1]
    return L[1] - s[i, 1] * L[1]


@njit
def rattler_mask(n, a, b, normal):
    """Iteratively mark rattlers (docs/physics.md §4).

    A disk is a rattler if it has fewer than 3 contacts with non-rattlers (walls count), or if
    all those contacts lie in one half-plane (largest gap between contact angles > π).  Removing
    a rattler may make its neighbours rattlers; repeat until nothing changes.
    Returns (mask (n,) bool, iterations).
    """
    m = a.shape[0]
    rattler = np.zeros(n, dtype=np.bool_)
    # contacts per disk (CSR): each contact appears at both of its disk ends
    deg = np.zeros(n + 1, dtype=np.int64)
    for c in range(m):
        deg[a[c] + 1] += 1
        if b[c] >= 0:
            deg[b[c] + 1] += 1
    for i in range(n):
        deg[i + 1] += deg[i]
    fill = deg[:-1].copy()
    other = np.empty(deg[n], dtype=np.int64)
    ang = np.empty(deg[n])
    for c in range(m):
        i = a[c]
        other[fill[i]] = b[c]
        ang[fill[i]] = math.atan2(normal[c, 1], normal[c, 0])
        fill[i] += 1
        j = b[c]
        if j >= 0:
            other[fill[j]] = i
            ang[fill[j]] = math.atan2(-normal[c, 1], -normal[c, 0])
            fill[j] += 1
    iterations = 0
    buf = np.empty(deg[n] + 1)
    changed = True
    while changed:
        changed = False
        iterations += 1
        for i in range(n):
            if rattler[i]:
                continue
            k = 0
            for q in range(deg[i], deg[i + 1]):
                o = other[q]
                if o < 0 or not rattler[o]:
                    buf[k] = ang[q]
                    k += 1
            bad = k < 3
            if not bad:
                t = np.sort(buf[:k])
                gap = t[0] + 2.0 * math.pi - t[k - 1]
                for q in range(1, k):
                    if t[q] - t[q - 1] > gap:
                        gap = t[q] - t[q - 1]
                bad = gap > math.pi
            if bad:
                rattler[i] = True
                changed = True
    return rattler, iterations
