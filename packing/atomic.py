"""Atomic file writes: a file is written under a temporary name in its own folder and renamed
into place, so an interrupted write leaves either the old file or the new one, never a partial
one.  Every writer in hgrain (packings, results, figures, reports) goes through here."""

from __future__ import annotations

import contextlib
import os
import tempfile


@contextlib.contextmanager
def atomic_path(path, suffix=None):
    """Yield a temporary path next to ``path``; on success rename it to ``path``.

    On any exception (KeyboardInterrupt included) the temporary file is removed and ``path`` is
    untouched.  ``suffix`` defaults to the extension of ``path`` (some writers, e.g. numpy's
    ``savez`` or matplotlib's ``savefig``, choose their format from it).
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise OSError(f"cannot write {path!r}: folder {folder!r} does not exist")
    if suffix is None:
        suffix = os.path.splitext(path)[1]
    umask = os.umask(0)
    os.umask(umask)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-" + os.path.basename(path) + "-", suffix=suffix,
                               dir=folder)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file ordinary permissions
    try:
        yield tmp
        with open(tmp, "rb+") as fh:  # flush to disk before the rename makes it visible
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
