"""Atomic file writes: a temporary file next to the target, renamed over it when complete.

A base module (below ``nets``, ``data``, ``io`` and everything else that writes files).

Every output file of vplnet (model files, results, reports, labels, plots, calibrations) is
written this way, so that an interrupted or failed write never leaves a half-written file
and an existing file is replaced in one step.

:func:`check_not_input` is the one rule every writer applies first: an output path that is,
contains (or, for a folder output, lies inside) one of the run's inputs is refused, so that
no command can write over, delete or add to what it reads.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path

__all__ = ["OutputOverlapError", "atomic_path", "check_distinct_outputs", "check_not_input",
           "process_umask", "write_bytes_atomically", "write_text_atomically"]


def process_umask():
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
        os.chmod(tmp, 0o666 & ~process_umask())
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


class OutputOverlapError(ValueError):
    """An output path that is, contains or lies inside one of the run's inputs."""


def _real(path):
    """The absolute path with every symbolic link of its existing part resolved."""
    return Path(os.path.realpath(os.path.abspath(os.fspath(path))))


class _Resolver:
    """``realpath`` for many files in few folders: each folder resolved once, each file
    with one ``lstat`` (and its links followed)."""

    def __init__(self):
        self._dirs = {}

    def folder(self, path):
        real = self._dirs.get(path)
        if real is None:
            real = self._dirs[path] = str(_real(path))
        return real

    def __call__(self, path, depth=0):
        """The resolved path, as a string."""
        path = os.fspath(path)
        head, tail = os.path.split(path)
        if tail in ("", ".", ".."):
            return str(_real(path))
        full = os.path.join(self.folder(head or "."), tail)
        if depth < 40 and os.path.islink(full):
            return self(os.path.join(os.path.dirname(full), os.readlink(full)), depth + 1)
        return full


def check_not_input(output, inputs, *, name="output", inside=False):
    """Refuse an output path that would change an input; call it before any work is done.

    The output is refused when it *is* an input (the same file or folder, also through a
    symbolic link) or *contains* one (an input lies below the output folder, which would be
    replaced or deleted), and with ``inside=True`` also when it lies *inside* an input
    folder (for outputs that are folders of files, which would add to the input).

    Parameters
    ----------
    output : str or path-like
        The file or folder to be written.
    inputs : iterable of (str, path-like) or path-like
        What the run reads: ``(label, path)`` pairs (the label names the input in the
        message, e.g. ``"DATASET"`` or ``"--objects"``), or bare paths; None is skipped.
    name : str, default "output"
        The output's name in the message (e.g. ``"--out"``).
    inside : bool, default False
        Also refuse an output inside an input folder.

    Raises
    ------
    OutputOverlapError
        One line naming the output, the input and the relation.
    """
    out = _real(output)
    exists = os.path.lexists(os.fspath(output)) or out.exists()
    if not exists and not inside:
        return  # a path that does not exist can neither be nor hold an input
    out_st = out.stat() if out.exists() else None
    out_is_dir = out_st is not None and stat.S_ISDIR(out_st.st_mode)
    ancestors = {str(a) for a in out.parents}
    out, below = str(out), os.path.join(str(out), "")
    real_of = _Resolver()
    within = None  # the first input folder the output lies inside (with ``inside``)
    for item in inputs:
        label, path = item if isinstance(item, tuple) else ("the input", item)
        if path is None:
            continue
        shown = f"{label} {os.fspath(path)}" if label != "the input" \
            else f"the input {os.fspath(path)}"
        if not out_is_dir:  # one stat: the same file, or a folder the output may lie in
            try:
                st = os.stat(path)
            except (OSError, ValueError):
                continue  # not there: nothing to overwrite (its reader will say so)
            if out_st is not None and (st.st_dev, st.st_ino) == (out_st.st_dev,
                                                                 out_st.st_ino):
                raise OutputOverlapError(
                    f"{name} {output} is {shown}; refusing to write over an input (choose "
                    "a path outside the inputs)")
            if not (inside and stat.S_ISDIR(st.st_mode)):
                continue
        real = real_of(path)
        if exists and real == out:
            raise OutputOverlapError(
                f"{name} {output} is {shown}; refusing to write over an input (choose a "
                "path outside the inputs)")
        if out_is_dir and real.startswith(below):
            raise OutputOverlapError(
                f"{name} {output} contains {shown}; refusing to replace a folder that holds "
                "an input (choose a path outside the inputs)")
        if inside and within is None and real in ancestors and os.path.isdir(real):
            within = shown  # said after the loop: an input it *is* is the likelier mistake
    if within is not None:
        raise OutputOverlapError(
            f"{name} {output} lies inside {within}; refusing to write into an input "
            "folder (choose a folder outside the inputs)")


def check_distinct_outputs(outputs):
    """Refuse two outputs of one run that are one path (also through a symbolic or hard
    link, existing or not yet) or of which one lies inside the other; call it before any
    output is opened.

    Parameters
    ----------
    outputs : iterable of (str, path-like)
        ``(option, path)`` of every output of the run (e.g. ``("--record", "run.mcap")``);
        a None path is skipped.

    Raises
    ------
    OutputOverlapError
        One line naming both options and their paths.
    """
    seen = []  # (option, path, resolved, (dev, ino) or None)
    for option, path in outputs:
        if path is None:
            continue
        real = str(_real(path))
        try:
            st = os.stat(path)
            key = (st.st_dev, st.st_ino)
        except (OSError, ValueError):
            key = None
        for other, other_path, other_real, other_key in seen:
            if real == other_real or (key is not None and key == other_key):
                raise OutputOverlapError(
                    f"{option} {os.fspath(path)} is also {other} {os.fspath(other_path)}; "
                    "two outputs of one run cannot be one file (choose another path for "
                    "one of them)")
            for a, pa, ra, b, pb, rb in ((option, path, real, other, other_path, other_real),
                                         (other, other_path, other_real, option, path, real)):
                if ra.startswith(os.path.join(rb, "")):
                    raise OutputOverlapError(
                        f"{a} {os.fspath(pa)} lies inside {b} {os.fspath(pb)}; two outputs "
                        "of one run cannot be a folder and a file in it (choose another "
                        "path for one of them)")
        seen.append((option, path, real, key))
