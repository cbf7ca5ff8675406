"""Reading an ensemble argument: packings, files, folders, networks or force solutions."""

from __future__ import annotations

from packing.validation import InputError


def first_and_rest(items):
    """(first item as a Packing or network, iterator over all items) without consuming them."""
    import itertools

    from packing.io import iter_packings

    if isinstance(items, (str, bytes)) or hasattr(items, "__fspath__"):
        items = [items]  # one file or folder
    if not isinstance(items, (list, tuple)):
        try:
            items = list(items)
        except TypeError:
            raise InputError(f"packings must be an iterable of packings, files or folders, got "
                             f"{type(items).__name__}") from None
    if len(items) == 0:
        raise InputError("this check needs at least one packing, got none")
    if all(isinstance(x, (str, bytes)) or hasattr(x, "__fspath__") for x in items):
        stream = iter_packings(items)
        first = next(stream)
        return first, itertools.chain([first], stream)
    return items[0], iter(items)
