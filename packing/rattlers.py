"""The rattler rule of a packing: which disks the backbone holds (docs/physics.md §4, Eq. 4.1;
§4.1, Eq. 4.5).

One rule, chosen by the scene:

* **No body force** (``gravity == 0``): a disk is held when it has at least 3 contacts with held
  disks or walls and their directions leave no open half-plane empty (largest gap between contact
  angles <= π).  Only then can compressive contact forces balance on it with a non-zero force.
  This is the numba kernel ``packing._kernels.rattler_mask``, called by
  :func:`packing.find_contacts`.
* **Gravity g > 0 along −y** (walled scenes): a disk is held when a non-negative set of its
  contact forces balances its weight m g = π r² g (unit areal density, the weight the minimiser
  applies), i.e. when Σ_k f_k (−n_k) = m g ŷ has a solution with f_k >= 0, n_k the unit normal
  from the disk towards contact partner k: −ŷ lies in the cone spanned by the n_k.  A disk
  resting in the pocket of two disks below it is held with 2 contacts, one in a corner (floor and
  side wall) too; one with all its contacts above its centre, or squeezed between two exactly
  level neighbours, is not.  In 2D the cone test is: some n_k points straight down, or there are
  contacts on both sides, n_x > 0 and n_x < 0, whose smallest slopes s₊ = min n_y/n_x and
  s₋ = min n_y/(−n_x) add to s₊ + s₋ < 0 (then two of them hold the weight with positive
  forces).  One more condition: not all contacts may lie along y (n_x = 0 for every contact, e.g.
  a disk on the floor with nothing else): such a disk balances its weight but slides sideways
  freely, its x balance row is empty and the equilibrium matrix singular, so it counts as a
  rattler.  Generically (no exactly vertical or opposite normals) a disk held by the zero-load
  rule is held here too, and the gravity backbone contains the zero-load one.

In both cases removing a rattler can free its neighbours, so the rule is applied until nothing
changes; the result does not depend on the order (the held set is the largest set in which every
disk passes the test against the others, walls always held).
"""

from __future__ import annotations

import numpy as np


def _incidence(n, a, b, normal):
    """Contact ends grouped by disk: (start (n+1,), other, nx, ny) with ``other`` the partner
    (−1 − w for wall w) and (nx, ny) the unit normal from the disk towards it."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    normal = np.asarray(normal, dtype=float)
    pair = b >= 0
    disk = np.concatenate([a, b[pair]])
    other = np.concatenate([b, a[pair]])
    nrm = np.concatenate([normal, -normal[pair]])
    order = np.argsort(disk, kind="stable")
    start = np.searchsorted(disk[order], np.arange(n + 1))
    nrm = nrm[order]
    return start, other[order], nrm[:, 0].copy(), nrm[:, 1].copy()


def holds_weight(nx, ny) -> bool:
    """Can compressive forces on contacts with unit normals (nx, ny) (from the disk towards its
    partners) balance a weight along −y, without a sideways floppy mode?  (Module docstring.)

    Parameters
    ----------
    nx, ny : ndarray, shape (k,)

    Returns
    -------
    bool
    """
    side = nx != 0.0
    if not np.any(side):
        return False  # no contact, or all along y: empty x row
    if np.any(~side & (ny < 0.0)):
        return True   # a contact straight below carries the weight alone
    right = nx > 0.0
    left = nx < 0.0
    if not (np.any(right) and np.any(left)):
        return False
    s_plus = float(np.min(ny[right] / nx[right]))
    s_minus = float(np.min(ny[left] / -nx[left]))
    return s_plus + s_minus < 0.0


def gravity_rattlers(n, a, b, normal) -> np.ndarray:
    """Rattlers of a packing under gravity along −y (module docstring; docs/physics.md Eq. 4.5).

    Parameters
    ----------
    n : int
        Number of disks.
    a, b : array_like of int, shape (m,)
        The bodies of each contact as in :class:`packing.Contacts` (b = −1 − w for wall w).
    normal : array_like, shape (m, 2)
        Unit normal from a towards b (towards the wall for wall contacts).

    Returns
    -------
    ndarray of bool, shape (n,)
        True for disks whose weight no non-negative set of contact forces with held disks and
        walls balances (:func:`holds_weight`), removed iteratively until nothing changes.
    """
    start, other, nx, ny = _incidence(int(n), a, b, normal)
    rattler = np.zeros(int(n), dtype=bool)
    todo = list(range(int(n)))
    queued = np.ones(int(n), dtype=bool)
    while todo:  # worklist: a disk is looked at again only when a partner of it was removed
        i = todo.pop()
        queued[i] = False
        if rattler[i]:
            continue
        o = other[start[i]:start[i + 1]]
        held_partner = (o < 0) | ~rattler[np.maximum(o, 0)]
        sl = slice(start[i], start[i + 1])
        if holds_weight(nx[sl][held_partner], ny[sl][held_partner]):
            continue
        rattler[i] = True
        for k in o[(o >= 0) & ~queued[np.maximum(o, 0)]]:
            if not rattler[k]:
                queued[k] = True
                todo.append(int(k))
    return rattler
