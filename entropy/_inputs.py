"""Reading an ensemble argument: packings, files, folders, networks or force solutions."""

from __future__ import annotations

import itertools

from packing import iter_items


def first_and_rest(items):
    """(first item, iterator over all items, the first included): paths read as packings by
    :func:`packing.iter_items`, other objects as they are."""
    stream = iter_items(items)
    first = next(stream)
    return first, itertools.chain([first], stream)
