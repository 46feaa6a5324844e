"""Atomic file writes: a temporary file next to the target, renamed over it when complete.

Every output file of vplnet (model files, results, reports, labels, plots, calibrations) is
written this way, so that an interrupted or failed write never leaves a half-written file
and an existing file is replaced in one step.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["atomic_path", "write_bytes_atomically", "write_text_atomically"]


def _umask():
    """The process umask, read without changing it where the platform allows."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # elsewhere: set and restore at once
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path, *, suffix=".tmp"):
    """A temporary path next to ``path`` that replaces ``path`` when the block succeeds.

    The temporary file gets the mode a plain ``open`` would give (``mkstemp`` makes it
    0600); when the block raises, it is removed and ``path`` is left as it was.

    Parameters
    ----------
    path : str or path-like
        The file to write.
    suffix : str, default ".tmp"
        Suffix of the temporary file (e.g. ``".png"`` for writers that go by it).

    Yields
    ------
    tmp : pathlib.Path
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix,
                               dir=path.parent if str(path.parent) else ".")
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_bytes_atomically(path, data):
    """Write ``data`` to ``path`` atomically, flushed to disk before the rename."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    return Path(path)


def write_text_atomically(path, text):
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically."""
    return write_bytes_atomically(path, text.encode("utf-8"))
