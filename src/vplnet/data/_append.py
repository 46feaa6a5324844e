"""An image set that grows one capture at a time and survives a crash: :class:`SetAppender`.

What ``vplnet collect`` and ``vplnet live --teach`` write.  The set is the native layout of
:func:`~vplnet.data.load_image_set` -- ``SET/labels.csv`` with the columns ``file, gesture,
object, stability, group, stamp``, the images in ``SET/images/``, and the window the
frames are cut with in ``SET/window.json`` -- and every capture is made durable in two
steps, each atomic:

1. the frame is written as a PNG to a hidden temporary file in ``SET/images/``, flushed to
   disk (``fsync``) and given its final name with :func:`os.link`, which fails rather than
   replace an existing file (so no capture ever overwrites another, even from a second
   process);
2. ONE complete ``labels.csv`` line is written with a single ``write`` on a descriptor
   opened with ``O_APPEND`` and flushed to disk.  Earlier rows are never rewritten.

So a process killed at any moment leaves a set that loads: a PNG without its row (the frame
being written) is not listed and so not read, a hidden temporary file is not an image of the
set, and the one thing a kill can tear -- the last line, cut short by a power cut or a full
disk -- is cut off when the set is opened again (the only change to an earlier file, and
only to a line that was never complete).  The header and ``window.json`` of a new set are
written atomically before the first row.

Opening an existing set continues it: the same columns (a set written by another tool may
have more; they are left empty), a new ``group`` for the session (``session-<k>``, one more
than the highest so far) unless one is given, and the same window -- a set whose
``window.json`` differs from the requested window is refused, naming both.  One process at a
time: the set's ``labels.csv`` is locked (``flock``) while it is open.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import os
import re
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from vplnet._atomic import process_umask, write_text_atomically
from vplnet.nets._tasks import STABILITY_ORDER, TASKS

from ._set_window import WINDOW_FILE, read_set_window, window_file_text
from ._window import Window

__all__ = ["AppendedRow", "SetAppender", "parse_class_list"]

#: The columns of a set that :class:`SetAppender` creates, in order.
APPEND_COLUMNS = ("file", "gesture", "object", "stability", "group", "stamp")
_REQUIRED = ("file", "gesture", "object", "stability", "group")
_KNOWN = APPEND_COLUMNS + ("pose", "outcome")
_LABELS = "labels.csv"
_IMAGES = "images"
_TMP_PREFIX = ".capture."
_SESSION = re.compile(r"session-(\d+)\Z")
_NAME = re.compile(r"(\d+)\.png\Z")
_BAD_LABEL = re.compile(r"[\x00-\x1f\x7f,\"]")


@dataclass(frozen=True)
class AppendedRow:
    """One capture that :meth:`SetAppender.append` made durable.

    Attributes
    ----------
    row : int
        Its index among the set's rows (0-based, in file order: what ``load_image_set``
        returns as row ``row``).
    file : str
        Its ``file`` cell, e.g. ``"images/000042.png"`` (relative to the set).
    gesture, object, stability, group : str
        Its labels (``""`` where a task does not apply) and session.
    stamp : int
        Its ``stamp`` cell (ns since the epoch, or the frame's own stamp).
    """

    row: int
    file: str
    gesture: str
    object: str
    stability: str
    group: str
    stamp: int


def parse_class_list(classes):
    """The classes a set may hold, as ``{"gesture": [...], "object": [...], "stability": [...]}``.

    Parameters
    ----------
    classes : mapping or iterable of str
        A mapping of task -> labels, or scene names as the command line writes them
        (``["gesture:left", "object:cube", "stability:stable"]``).  Without stability
        labels, an object row takes any of stable, semi-stable, unstable.

    Returns
    -------
    dict of str to list of str

    Raises
    ------
    ValueError
        An entry that is not ``TASK:LABEL`` with a task of gesture, object, stability, or a
        label with a comma, quote or control character; naming the entry.
    """
    out = {t: [] for t in TASKS}
    if hasattr(classes, "items"):
        items = [(str(t), str(v)) for t, vs in classes.items() for v in vs]
    else:
        if isinstance(classes, str):
            raise ValueError(f"classes={classes!r}; expected a list of TASK:LABEL entries "
                             "(e.g. ['gesture:left', 'object:cube']) or a mapping")
        items = []
        for entry in classes:
            task, sep, label = str(entry).partition(":")
            if not sep:
                raise ValueError(f"classes: {entry!r} is not TASK:LABEL; expected e.g. "
                                 "'gesture:left', 'object:cube' or 'stability:stable'")
            items.append((task.strip(), label.strip()))
    for task, label in items:
        if task not in TASKS:
            raise ValueError(f"classes: task {task!r} (of {task}:{label}) is not known; "
                             f"expected one of {list(TASKS)}")
        _check_label_text(label, f"classes: {task}:{label}")
        if label not in out[task]:
            out[task].append(label)
    if not out["gesture"] and not out["object"]:
        raise ValueError(f"classes={classes!r} names no gesture and no object")
    if not out["stability"] and out["object"]:
        out["stability"] = list(STABILITY_ORDER)
    return out


def _check_label_text(label, where):
    if not label or _BAD_LABEL.search(label) or label != label.strip():
        raise ValueError(f"{where}: label {label!r} should be non-empty text without "
                         "commas, quotes, control characters or surrounding blanks")
    odd = next((ch for ch in label if not ch.isprintable()), None)
    if odd is not None:  # U+009B (a terminal's CSI), U+202E (bidi override), U+2028, ...
        raise ValueError(f"{where}: label {label!r} has U+{ord(odd):04X}, not a printable "
                         "character; expected letters, digits, blanks and punctuation (a "
                         "label reaches terminals, pages and CSV files)")


def _png_bytes(image):
    """The frame as PNG bytes, 8 bits per channel (what the set's reader takes)."""
    a = np.asarray(image)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8) * 255
    elif a.dtype == np.uint16:
        a = ((a.astype(np.uint32) + 128) // 257).astype(np.uint8)
    elif a.dtype.kind == "f":
        if not np.isfinite(a).all() or a.min() < 0 or a.max() > 1:
            raise ValueError("image: a float frame should hold values in [0, 1]")
        a = np.round(a * 255).astype(np.uint8)
    elif a.dtype != np.uint8:
        raise ValueError(f"image: dtype {a.dtype}; expected uint8, uint16, bool or float "
                         "in [0, 1]")
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (3, 4))):
        raise ValueError(f"image: shape {a.shape}; expected (H, W), (H, W, 3) or (H, W, 4)")
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(a)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


class _CaptureNotWritten(OSError):
    """A capture the disk refused (full, read-only, failing): its ``str`` is one line naming
    the file (``SET/labels.csv`` or the capture's PNG), the cause and that the capture was
    not added; ``errno`` is the cause's."""

    def __init__(self, path, cause):
        super().__init__(cause.errno, cause.strerror or str(cause), str(path))
        self.message = (f"{path} could not be written ({cause.strerror or cause}); the "
                        "capture was not added")

    def __str__(self):
        return self.message


def _fsync_dir(folder):
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class SetAppender:
    """Open (or create) an image set to append captures to, one durable row at a time.

    Parameters
    ----------
    folder : str or path
        The set.  Created when missing (or empty); an existing set (a ``labels.csv``) is
        continued.  A folder with other files but no ``labels.csv`` is refused.
    window : Window
        The window the set's frames are cut with.  A new set stores it as
        ``window.json``; an existing set must store the same one (refused otherwise,
        naming both: a model trained on the set cuts frames its way).
    classes : mapping or iterable of str, optional
        The labels a capture may carry (:func:`parse_class_list`: e.g.
        ``["gesture:left", "gesture:right", "object:cube"]``); a label outside them is
        refused.  ``None`` accepts any label.
    group : str, optional
        The session's ``group`` cell; default ``"session-<k>"``, one more than the highest
        ``session-<j>`` of the set (``session-1`` for a new set).

    Attributes
    ----------
    folder : pathlib.Path
    window : Window
    group : str
    classes : dict or None
    n_rows : int
        Rows of the set, earlier sessions included.
    n_appended : int
        Rows this appender added.

    Notes
    -----
    :meth:`append` may be called from any thread (a lock orders them).  The set's
    ``labels.csv`` is locked with ``flock`` until :meth:`close`: a second appender of the
    same set, in this process or another, is refused.
    """

    def __init__(self, folder, *, window, classes=None, group=None):
        if not isinstance(window, Window):
            raise TypeError(f"window={window!r}; expected a vplnet.data.Window")
        self.folder = Path(folder)
        self.window = window
        self.classes = None if classes is None else parse_class_list(classes)
        self._lock = threading.Lock()
        self._fd = None
        self.n_appended = 0
        labels = self.folder / _LABELS
        if self.folder.exists() and not self.folder.is_dir():
            raise ValueError(f"set {self.folder}: exists and is not a folder")
        new = not labels.exists()
        # (images/ and window.json alone: a creation cut short before its header)
        if new and self.folder.is_dir() and any(
                p.name not in (_IMAGES, WINDOW_FILE) for p in self.folder.iterdir()):
            raise ValueError(f"set {self.folder}: the folder holds files but no {_LABELS}; "
                             "give an empty or new folder, or an image set to continue")
        if new:
            self._create()
        self._open(labels)
        try:
            self._read_existing(labels)
            if not new:
                self._check_window()
            if group is not None:
                _check_label_text(str(group), "group")
                self.group = str(group)
            else:
                used = [int(m.group(1)) for g in self._groups if (m := _SESSION.match(g))]
                self.group = f"session-{max(used, default=0) + 1}"
            self._clean_temporaries()
        except BaseException:
            self.close()
            raise

    # -- opening ---------------------------------------------------------------------------
    def _create(self):
        (self.folder / _IMAGES).mkdir(parents=True, exist_ok=True)
        write_text_atomically(self.folder / WINDOW_FILE, window_file_text(self.window))
        # the header last: a set exists once its labels.csv does
        write_text_atomically(self.folder / _LABELS, ",".join(APPEND_COLUMNS) + "\r\n")
        _fsync_dir(self.folder)

    def _check_window(self):
        stored = read_set_window(self.folder)
        if stored != self.window:
            shown = ("no window.json (the whole frame unless told otherwise)" if stored is None
                     else f"window {stored.to_dict()}")
            raise ValueError(
                f"set {self.folder} stores {shown}, but window {self.window.to_dict()} was "
                "requested; continue it with its own window (or collect into a new set)")

    def _open(self, labels):
        if labels.is_symlink() or not labels.is_file():
            raise ValueError(f"set {self.folder}: {_LABELS} is not a regular file")
        fd = os.open(labels, os.O_RDWR | os.O_APPEND | getattr(os, "O_CLOEXEC", 0))
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise ValueError(f"set {self.folder} is open for appending elsewhere (its "
                             f"{_LABELS} is locked); close that first") from None
        self._fd = fd

    def _read_existing(self, labels):
        data = b""
        while chunk := os.pread(self._fd, 1 << 20, len(data)):
            data += chunk
        if data and not data.endswith(b"\n"):
            # a line torn by a crash (never complete, so never a row): cut it off
            keep = data.rfind(b"\n") + 1
            os.ftruncate(self._fd, keep)
            os.fsync(self._fd)
            data = data[:keep]
        self._size = len(data)
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise ValueError(f"{labels}: not UTF-8 text; cannot continue the set") from None
        reader = csv.reader(io.StringIO(text, newline=""))
        rows, lines = [], []
        try:
            for r in reader:
                rows.append(r)
                lines.append(reader.line_num)
        except csv.Error as exc:
            raise ValueError(f"{labels} line {reader.line_num}: {exc}; cannot continue the "
                             "set (repair the line first)") from None
        if not rows:
            raise ValueError(f"{labels}: empty (no header); cannot continue the set")
        header = [h.strip() for h in rows[0]]
        missing = [c for c in _REQUIRED if c not in header]
        unknown = [c for c in header if c not in _KNOWN]
        if missing or unknown or len(set(header)) != len(header):
            raise ValueError(
                f"{labels} line 1: columns {header}; a set to append to has the columns "
                f"{list(APPEND_COLUMNS)} (stamp, pose and outcome optional)"
                + (f"; missing {missing}" if missing else "")
                + (f"; unknown {unknown}" if unknown else ""))
        self._header = header
        for r, line in zip(rows[1:], lines[1:]):
            if any(c.strip() for c in r) and len(r) != len(header):
                # a torn or foreign line in the middle: load_image_set refuses the set, so
                # no capture may be added behind it
                raise ValueError(
                    f"{labels} line {line}: {len(r)} cells, expected {len(header)} (the "
                    f"header's {header}); cannot continue the set (repair or remove the line "
                    "first)")
        body = [r for r in rows[1:] if any(c.strip() for c in r)]
        col = {c: header.index(c) for c in header}
        self._groups = {r[col["group"]].strip() for r in body if len(r) == len(header)}
        self._files = {r[col["file"]].strip() for r in body if len(r) == len(header)}
        objects = [r for r in body if len(r) == len(header) and r[col["object"]].strip()]
        # the set's rule for object rows (all with a stability or none): kept when continued
        self._object_stability = (bool(objects[0][col["stability"]].strip())
                                  if objects else None)
        self.n_rows = len(body)
        numbers = [int(m.group(1)) for f in self._files
                   if (m := _NAME.match(Path(f).name))]
        self._next = max(numbers, default=-1) + 1

    def _clean_temporaries(self):
        """Remove the hidden temporary PNGs a killed capture left (never a listed file)."""
        images = self.folder / _IMAGES
        images.mkdir(exist_ok=True)
        for p in images.iterdir():
            if p.name.startswith(_TMP_PREFIX):
                with contextlib.suppress(OSError):
                    p.unlink()

    # -- appending -------------------------------------------------------------------------
    def _labels(self, gesture, object, stability):
        g, o, s = (str(v or "").strip() for v in (gesture, object, stability))
        if bool(g) == bool(o):
            raise ValueError(f"gesture={g!r}, object={o!r}: a capture is a gesture or an "
                             "object (exactly one)")
        if g and s:
            raise ValueError(f"stability={s!r} on gesture {g!r}: stability labels objects "
                             "only")
        for task, v in (("gesture", g), ("object", o), ("stability", s)):
            if not v:
                continue
            _check_label_text(v, task)
            if self.classes is not None and v not in self.classes[task]:
                raise ValueError(f"{task}={v!r} is not one of this set's classes "
                                 f"{self.classes[task]}")
        if o and self._object_stability is not None and bool(s) != self._object_stability:
            raise ValueError(
                f"object {o!r} " + (f"without a stability: the set's object rows carry one "
                                    f"(give stability=, one of {list(STABILITY_ORDER)})"
                                    if self._object_stability else
                                    f"with stability={s!r}: the set's object rows carry none"))
        return g, o, s

    def append(self, image, *, gesture="", object="", stability="", stamp=None):
        """Write one capture: its PNG, then its ``labels.csv`` row (both durable).

        Parameters
        ----------
        image : ndarray of shape (H, W), (H, W, 3) or (H, W, 4)
            The whole frame (the window cuts it when the set is read); ``uint8``, or
            ``uint16``, ``bool`` or float in [0, 1] (stored as 8 bits per channel).  The
            window must fit it.
        gesture, object, stability : str
            Exactly one of gesture and object; stability only with an object (and with
            every object when the set's object rows carry one).
        stamp : int, optional
            The frame's time in ns (default: now, since the epoch).

        Returns
        -------
        AppendedRow

        Raises
        ------
        ValueError
            Bad labels (naming the label and the classes), a frame the window does not
            fit, a bad frame, or an appender that is closed.
        OSError
            The disk refused a write (full, read-only, failing): one line naming the file
            it refused (``SET/labels.csv`` or the capture's PNG) and the cause; the set is
            left as it was before the capture (a row it could not make durable is cut off,
            its PNG removed), and the appender goes on (a later capture may succeed).
        """
        g, o, s = self._labels(gesture, object, stability)
        try:  # a frame the set's window cannot cut is refused now, not when it is read
            self.window.apply(image)
        except ValueError as exc:
            raise ValueError(f"image: {exc} (the set's window is "
                             f"{self.window.to_dict()})") from None
        png = _png_bytes(image)
        stamp = time.time_ns() if stamp is None else int(stamp)
        with self._lock:
            if self._fd is None:
                raise ValueError(f"set {self.folder}: the appender is closed")
            self._check_still_ours()
            file = self._write_png(png)
            try:
                written = self._write_row(file, g, o, s, stamp)
            except OSError:  # the row cut off: the PNG is listed nowhere, not part of the set
                with contextlib.suppress(OSError):
                    os.unlink(self.folder / file)
                raise
            # (an interrupt -- SIGINT, SIGTERM -- may land after the row is written: the PNG
            # then stays, the row it is listed in may be on the disk)
            row = AppendedRow(self.n_rows, file, g, o, s, self.group, stamp)
            self._size += written
            self.n_rows += 1
            self.n_appended += 1
            self._files.add(file)
            if o and self._object_stability is None:
                self._object_stability = bool(s)
        return row

    def _write_row(self, file, g, o, s, stamp):
        """Append the capture's ``labels.csv`` line and make it durable (or cut it off)."""
        labels = self.folder / _LABELS
        cells = {"file": file, "gesture": g, "object": o, "stability": s,
                 "group": self.group, "stamp": str(stamp)}
        buf = io.StringIO(newline="")
        csv.writer(buf, lineterminator="\r\n").writerow(
            [cells.get(c, "") for c in self._header])
        line = buf.getvalue().encode("utf-8")
        try:
            written = os.write(self._fd, line)  # one write on O_APPEND: all or nothing
        except OSError as exc:
            raise _CaptureNotWritten(labels, exc) from None
        if written != len(line):
            # a short write (a full disk): cut it off, so that the set keeps loading
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, self._size)
            raise OSError(f"{labels}: only {written} of {len(line)} bytes of the row were "
                          "written (disk full?); the capture was not added")
        try:
            os.fsync(self._fd)
        except OSError as exc:
            # the row may not be on the disk: cut it off (the capture is not added)
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, self._size)
            raise _CaptureNotWritten(labels, exc) from None
        return written

    def _check_still_ours(self):
        """Refuse to append when ``SET/labels.csv`` is no longer the file this appender
        holds open (renamed over or deleted: a row would go to an unlinked file and be
        lost) or its size is not the one last written (truncated or written by another
        program: a row would be glued to a torn line)."""
        labels = self.folder / _LABELS
        held = os.fstat(self._fd)
        why = None
        try:
            now = os.stat(labels, follow_symlinks=False)
        except FileNotFoundError:
            why = "was deleted or renamed since this session opened it"
        except OSError as exc:
            why = f"cannot be checked ({exc.strerror or exc})"
        else:
            if (now.st_dev, now.st_ino) != (held.st_dev, held.st_ino):
                why = ("was replaced by another file since this session opened it (an "
                       "editor or a sync tool renamed a copy over it)")
        if why is None and held.st_size != self._size:
            why = (f"changed size since this session last wrote it ({held.st_size} bytes, "
                   f"expected {self._size}: truncated or written by another program)")
        if why is not None:
            raise ValueError(f"{labels} {why}; the capture was not added -- check the set and "
                             "start again to continue it")

    def _write_png(self, png):
        images = self.folder / _IMAGES
        try:
            fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=".png", dir=images)
        except OSError as exc:
            raise _CaptureNotWritten(self._png_name(), exc) from None
        try:
            try:
                os.fchmod(fd, 0o666 & ~process_umask())
                with os.fdopen(fd, "wb") as fh:
                    fh.write(png)
                    fh.flush()
                    os.fsync(fh.fileno())
            except OSError as exc:
                raise _CaptureNotWritten(self._png_name(), exc) from None
            while True:
                name = f"{self._next:06d}.png"
                self._next += 1
                if f"{_IMAGES}/{name}" in self._files:
                    continue
                try:  # link, never replace: a name that exists (an orphan) is skipped
                    os.link(tmp, images / name)
                    break
                except FileExistsError:
                    continue
                except OSError as exc:
                    raise _CaptureNotWritten(images / name, exc) from None
        finally:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        _fsync_dir(images)
        return f"{_IMAGES}/{name}"

    def _png_name(self):
        """The PNG the capture being written would be (for a message: the name is taken
        when it is linked)."""
        n = self._next
        while f"{_IMAGES}/{n:06d}.png" in self._files:
            n += 1
        return self.folder / _IMAGES / f"{n:06d}.png"

    # -- closing ---------------------------------------------------------------------------
    def close(self):
        """Release the set (its lock); idempotent.  Every appended row is already on disk."""
        with self._lock:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None

    @property
    def closed(self):
        return self._fd is None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return (f"SetAppender({str(self.folder)!r}, group={self.group!r}, "
                f"n_rows={self.n_rows})")
