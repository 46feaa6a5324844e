"""Reading the files a user gives: regular files only, with a size bound, never blocking.

A base module (below ``data``, ``io`` and every other reader).

Every reader of vplnet (model files, label files, images, sweep results and configs, the
live loop's calibration and grasp files) opens its input through :func:`open_regular` or
:func:`read_bounded`, so that a FIFO does not hang the process, ``/dev/zero`` (or a
symbolic link to it) does not fill the memory, and a file larger than the reader's bound
is refused before it is read:

1. ``os.stat`` the path (following symbolic links) and refuse anything but a regular file
   -- no device or FIFO is ever opened, since opening some devices has effects of its own;
2. open it with ``O_NONBLOCK`` (a FIFO swapped in after the check cannot block the open)
   and ``fstat`` the open descriptor: it must be the same regular file;
3. refuse it when it is larger than the bound; :func:`read_bounded` also reads at most
   the bound plus one byte, so a file that grows while it is read is refused too.
"""

from __future__ import annotations

import hashlib
import os
import stat

__all__ = ["FileRefused", "check_regular", "file_sha256", "open_regular", "read_bounded"]

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


class FileRefused(OSError):
    """A path that vplnet will not read; ``reason`` says why, without the path.

    Attributes
    ----------
    path : str
    kind : {"missing", "folder", "special", "large", "unreadable"}
    reason : str
        E.g. ``"is a FIFO (named pipe), not a regular file; expected a label CSV file"``.
    """

    def __init__(self, path, kind, reason):
        self.path, self.kind, self.reason = str(path), kind, reason
        super().__init__(f"{path}: {reason}")


def _kind_of(mode):
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def _link_note(path):
    try:
        if os.path.islink(path):
            return f" (a symbolic link to {os.path.realpath(path)})"
    except (OSError, ValueError):
        pass
    return ""


def check_regular(path, *, expected="a regular file", max_bytes=None, st=None):
    """The ``os.stat`` result of ``path`` if it is a regular file within ``max_bytes``;
    else raise :class:`FileRefused`."""
    path = os.fspath(path)
    if st is None:
        try:
            st = os.stat(path)
        except FileNotFoundError:
            raise FileRefused(path, "missing", "no such file") from None
        except (OSError, ValueError) as e:  # ValueError: a NUL in the path
            raise FileRefused(path, "unreadable",
                              f"cannot be read ({getattr(e, 'strerror', None) or e})") from None
    if stat.S_ISDIR(st.st_mode):
        raise FileRefused(path, "folder", f"is a folder{_link_note(path)}; expected {expected}")
    if not stat.S_ISREG(st.st_mode):
        raise FileRefused(path, "special", f"is {_kind_of(st.st_mode)}{_link_note(path)}, "
                                           f"not a regular file; expected {expected}")
    if max_bytes is not None and st.st_size > max_bytes:
        raise FileRefused(path, "large", f"is {st.st_size:,} bytes; expected {expected} of "
                                         f"at most {max_bytes:,} bytes")
    return st


def open_regular(path, *, max_bytes, expected="a regular file"):
    """Open ``path`` for reading in binary mode if it is a regular file of at most
    ``max_bytes``.

    Parameters
    ----------
    path : str or path-like
    max_bytes : int
        The largest size accepted.
    expected : str
        What the file should be, for the message (e.g. ``"a vplnet model file"``).

    Returns
    -------
    file : binary file object, positioned at the start

    Raises
    ------
    FileRefused
        The path is missing, a folder, a FIFO, a device or a socket (also behind a
        symbolic link), larger than ``max_bytes``, or cannot be opened.
    """
    path = os.fspath(path)
    check_regular(path, expected=expected, max_bytes=max_bytes)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) \
        | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise FileRefused(path, "missing", "no such file") from None
    except OSError as e:
        raise FileRefused(path, "unreadable", f"cannot be read ({e.strerror or e})") from None
    try:
        # what was opened may not be what was checked (the path changed in between)
        check_regular(path, expected=expected, max_bytes=max_bytes, st=os.fstat(fd))
        if flags & getattr(os, "O_NONBLOCK", 0):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bounded(path, *, max_bytes, expected="a regular file"):
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them.

    Raises
    ------
    FileRefused
        As :func:`open_regular`; also a file that grew beyond ``max_bytes`` while read.
    """
    with open_regular(path, max_bytes=max_bytes, expected=expected) as f:
        try:  # the size fstat gives in one read (read(n) allocates n bytes at once),
            # then whatever the file grew by, in chunks, to one byte past the bound
            size = os.fstat(f.fileno()).st_size
            chunks = [f.read(size)]
            total = len(chunks[0])
            while total <= max_bytes:
                part = f.read(min(1 << 20, max_bytes + 1 - total))
                if not part:
                    break
                chunks.append(part)
                total += len(part)
        except OSError as e:
            raise FileRefused(path, "unreadable",
                              f"cannot be read ({e.strerror or e})") from None
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise FileRefused(path, "large", f"grew beyond {max_bytes:,} bytes while it was "
                                         f"read; expected {expected} of at most that")
    return data


def file_sha256(path, *, max_bytes=1 << 34, expected="a regular file"):
    """The sha256 hex digest of the regular file ``path`` (read in 1 MiB blocks, at most
    ``max_bytes``: :func:`open_regular`)."""
    h = hashlib.sha256()
    with open_regular(path, max_bytes=max_bytes, expected=expected) as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
