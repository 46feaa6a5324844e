"""Labelled image sets: a folder of images plus a label table.

The native layout is a folder with ``labels.csv``::

    file,gesture,object,stability,group
    img/0001.png,left,,,anna
    img/0002.png,,cube,stable,anna

``file`` is relative to the folder; ``gesture``, ``object``, ``stability`` follow the rules of
:func:`vplnet.parse_targets` (a row is a gesture *or* an object; stability only on object rows,
for all object rows or none) and are empty where a task does not apply; the optional
``group`` says who or which session took the image (for grouped cross-validation), and the
optional ``pose`` is a number giving the view (a turntable angle, a frame index: for the view
protocol, which trains on every k-th pose), and ``stamp`` (a frame's time in nanoseconds,
from a bag) is accepted and not read.  A table with no label at all is an unlabelled set
(to be labelled; see :func:`load_image_set`).  Other
CSV layouts are read by naming their columns (``columns={"gesture": "class_name", "group":
"subject"}``), and a class-per-subfolder layout with ``layout="folders"``.

Every image is read with Pillow (``Image.open`` then ``load()``, which catches truncated
files) and converted to 8-bit grey with ``convert("L")`` (ITU-R 601-2 luma, alpha and palette
transparency ignored), so a set that mixes grey, RGB, RGBA and palette files is read
consistently.  Modes that ``convert("L")`` would clip (16/32-bit integer ``I``/``I;16`` and
float ``F``) are rejected as bad images.

Inputs are bounded (``docs/security.md``): ``labels.csv`` and every image must be regular
files (a FIFO, a device or a folder, also behind a symbolic link, is refused without being
opened), ``labels.csv`` at most 256 MiB of UTF-8, an image at most 256 MiB and Pillow's
``MAX_IMAGE_PIXELS`` pixels (from its header, before decoding).  The same reader serves
``vplnet predict`` and the live loop's folder source.

Windows are computed lazily: :meth:`ImageSet.windows` decodes the files when called, and
:meth:`ImageSet.iter_batches` streams ``(X_chunk, Y_chunk)`` batches for sets that do not fit
in memory.
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from vplnet._files import FileRefused, check_regular, read_bounded
from vplnet.nets._tasks import TASKS, parse_targets, scene_labels

from ._images import (
    IMAGE_SUFFIXES,
    MAX_IMAGE_BYTES,
    decode_error,
    read_grey,
)
from ._window import Window

_OUR_COLUMNS = ("file",) + TASKS + ("group", "pose")
# columns of the project's own sets that are known but not read unless named with columns=
# (``outcome``: a simulated grasp's physical outcome, vplnet.sim; read it as the stability
# target with columns={"stability": "outcome"}; ``stamp``: a frame's time stamp in
# nanoseconds, in the sets vplnet.data.bag_to_image_set writes)
_KNOWN_EXTRA_COLUMNS = ("outcome", "stamp")
# Bounds of what an image set may hold (see docs/security.md, "Files vplnet reads").
MAX_LABELS_BYTES = 256 * 2**20  # labels.csv
#: The most lines a labels.csv may have (its rows and header; counted before parsing, so
#: that a 170 MB file of tiny rows is refused at once instead of parsed into gigabytes).
MAX_LABEL_LINES = 1_000_001
_SHOWN = 10  # column names shown in a refusal


def _names_text(names):
    """A list of column names for a message: the first few, then how many more."""
    names = list(names)
    if len(names) <= _SHOWN:
        return str(names)
    return f"{names[:_SHOWN]} and {len(names) - _SHOWN:,} more"


class SkippedImage(NamedTuple):
    """One entry that ``skip_bad=True`` left out: the file, its CSV line (0: none), why."""

    file: str
    line: int
    reason: str


def _where(labels_path, line, file):
    if labels_path is not None and line:
        return f"{labels_path} line {line} (file {file!r})"
    return f"file {file!r}"


@dataclass(frozen=True, eq=False)
class ImageSet:
    """A labelled image set: files, their targets and groups; windows on demand.

    Attributes
    ----------
    root : pathlib.Path
        The folder that ``files`` are relative to.
    files : ndarray of shape (n_images,) of str
        Image paths as listed (relative to ``root`` unless absolute).
    targets : ndarray of shape (n_images, 3) of object
        Columns gesture, object, stability; ``""`` where a task does not apply (a target
        table for :class:`~vplnet.HandCameraClassifier`).
    groups : ndarray of shape (n_images,) of str, or None
        Who or which session took each image; ``None`` without a group column.
    poses : ndarray of shape (n_images,) of float, or None
        The view of each image (e.g. a turntable angle); NaN where the cell is empty,
        ``None`` without a pose column.  See :meth:`pose_indices`.
    lines : ndarray of shape (n_images,) of int
        The CSV line of each image (the header is line 1); 0 for the folders layout.
    labels_path : pathlib.Path or None
        The label CSV, ``None`` for the folders layout.
    skipped : tuple of SkippedImage
        What ``skip_bad=True`` left out, with the reason.
    """

    root: Path
    files: np.ndarray
    targets: np.ndarray
    groups: np.ndarray | None = None
    lines: np.ndarray | None = None
    poses: np.ndarray | None = None
    labels_path: Path | None = None
    skipped: tuple = field(default=())

    def __len__(self):
        return len(self.files)

    @property
    def paths(self):
        """Full paths of the images, a list of :class:`pathlib.Path`."""
        return [self.root / f for f in self.files]

    @property
    def n_skipped(self):
        """How many entries ``skip_bad=True`` left out."""
        return len(self.skipped)

    def class_counts(self):
        """Images per label and task.

        Returns
        -------
        counts : dict of str to dict of str to int
            ``{"gesture": {"left": 12, ...}, "object": {...}, "stability": {...}}``, labels
            sorted; a task without labels maps to ``{}``.
        """
        return {task: dict(sorted(Counter(c for c in self.targets[:, j] if c != "").items()))
                for j, task in enumerate(TASKS)}

    def select(self, index):
        """A subset as a new :class:`ImageSet` (``index``: boolean mask or integer indices)."""
        index = np.asarray(index)
        if index.dtype == np.bool_ and index.shape != (len(self),):
            raise ValueError(f"select: boolean mask has shape {index.shape}; expected "
                             f"({len(self)},).")
        lines = self.lines if self.lines is not None else np.zeros(len(self), dtype=int)
        return ImageSet(root=self.root, files=self.files[index], targets=self.targets[index],
                        groups=None if self.groups is None else self.groups[index],
                        lines=lines[index], labels_path=self.labels_path,
                        skipped=self.skipped,
                        poses=None if self.poses is None else self.poses[index])

    def pose_indices(self):
        """The pose index of every image within its scene class, for the view protocol.

        Within each scene class (a gesture or an object), the distinct ``poses`` values
        are ranked from 0 in increasing order (COIL-100's angles 0, 5, ..., 355 become
        0 ... 71), so ``index % k == 0`` picks every k-th view of each object.  Images
        without a pose (no pose column, or an empty cell) are numbered in file order
        within their class after the ranked ones.

        Returns
        -------
        indices : ndarray of shape (n_images,) of int
        """
        scene = scene_labels(self.targets)
        poses = np.full(len(self), np.nan) if self.poses is None else self.poses
        out = np.empty(len(self), dtype=int)
        for label in np.unique(scene):
            idx = np.flatnonzero(scene == label)
            p = poses[idx]
            has = ~np.isnan(p)
            values = np.unique(p[has])
            out[idx[has]] = np.searchsorted(values, p[has])
            out[idx[~has]] = len(values) + np.arange(int((~has).sum()))
        return out

    def _window_row(self, i, window):
        file = self.files[i]
        line = int(self.lines[i]) if self.lines is not None else 0
        try:
            grey = read_grey(self.root / file)
        except Exception as e:  # noqa: BLE001 -- any decoder failure is a bad image
            raise ValueError(f"{_where(self.labels_path, line, file)}: {decode_error(e)} "
                             f"({self.root / file}).") from None
        try:
            return window.apply(grey).ravel()
        except ValueError as e:
            raise ValueError(f"{_where(self.labels_path, line, file)}: {e}") from None

    def windows(self, window=None):
        """Decode every image and apply ``window``.

        Parameters
        ----------
        window : Window, optional
            The preprocessing; default ``Window()`` (81 x 59, letterbox).

        Returns
        -------
        X : ndarray of shape (n_images, width * height), float32
            Row ``i`` is the window of ``files[i]``.

        Raises
        ------
        ValueError
            An image that cannot be read (named with its CSV line).
        """
        window = Window() if window is None else window
        X = np.empty((len(self), window.n_features), dtype=np.float32)
        for i in range(len(self)):
            X[i] = self._window_row(i, window)
        return X

    def iter_batches(self, window=None, batch_size=256):
        """Stream the set in chunks, for sets too large to hold as one matrix.

        Parameters
        ----------
        window : Window, optional
            Default ``Window()``.
        batch_size : int, default 256

        Yields
        ------
        X_chunk : ndarray of shape (b, width * height), float32
        Y_chunk : ndarray of shape (b, 3) of object
            The matching rows of ``targets``; ``b <= batch_size`` (only the last is smaller).
        """
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) \
                or batch_size < 1:
            raise ValueError(f"batch_size={batch_size!r}; expected a positive integer.")
        window = Window() if window is None else window
        for start in range(0, len(self), int(batch_size)):
            stop = min(len(self), start + int(batch_size))
            X = np.empty((stop - start, window.n_features), dtype=np.float32)
            for k, i in enumerate(range(start, stop)):
                X[k] = self._window_row(i, window)
            yield X, self.targets[start:stop].copy()


def _check_columns(columns, header, labels_path):
    if columns is None:
        known = set(_OUR_COLUMNS + _KNOWN_EXTRA_COLUMNS)
        unknown = [c for c in header if c not in known]
        if unknown:
            raise ValueError(
                f"{labels_path} line 1: unknown column(s) {_names_text(unknown)}; expected "
                "some of "
                f"{list(_OUR_COLUMNS)} (name other layouts' columns with columns=, e.g. "
                "columns={'gesture': 'class_name'}).")
        mapping = {k: k for k in _OUR_COLUMNS if k in header}
    else:
        if not hasattr(columns, "items"):
            raise ValueError(f"columns={columns!r}; expected a mapping of our names "
                             f"{list(_OUR_COLUMNS)} to CSV column names.")
        bad = sorted(str(k) for k in columns if k not in _OUR_COLUMNS)
        if bad:
            raise ValueError(f"columns: unknown name(s) {bad}; expected some of "
                             f"{list(_OUR_COLUMNS)} as keys, CSV column names as values.")
        mapping = {k: k for k in _OUR_COLUMNS if k in header}
        mapping.update({k: str(v) for k, v in columns.items()})
        missing = sorted(v for v in mapping.values() if v not in header)
        if missing:
            raise ValueError(f"{labels_path} line 1: no column(s) {missing}; the CSV has "
                             f"{_names_text(header)}.")
        used = list(mapping.values())
        twice = sorted({v for v in used if used.count(v) > 1})
        if twice:
            raise ValueError(f"columns: CSV column(s) {twice} mapped to more than one of our "
                             f"names ({mapping}).")
    if "file" not in mapping:
        raise ValueError(f"{labels_path} line 1: no 'file' column; the CSV has "
                         f"{_names_text(header)} "
                         "(name it with columns={'file': ...}).")
    if not any(t in mapping for t in TASKS):
        raise ValueError(f"{labels_path} line 1: no label column; expected one of "
                         f"{list(TASKS)} (or name them with columns=); the CSV has "
                         f"{_names_text(header)}.")
    return mapping


def _read_csv(labels_path, columns):
    try:  # a regular file of bounded size: never a FIFO, /dev/zero or a link to one
        data = read_bounded(labels_path, max_bytes=MAX_LABELS_BYTES,
                            expected="a label CSV file")
    except FileRefused as e:
        if e.kind == "missing":
            raise ValueError(f"label file {labels_path} is missing.") from None
        raise ValueError(f"label file {labels_path} {e.reason}.") from None
    lines = data.count(b"\n") + (not data.endswith(b"\n"))
    if lines > MAX_LABEL_LINES:
        raise ValueError(f"label file {labels_path} has {lines:,} lines; at most "
                         f"{MAX_LABEL_LINES - 1:,} rows and the header (a set holds every "
                         "row in memory; split it into several sets)")
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]  # the UTF-8 byte order mark some editors write
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:  # the line of the bad byte, not of the decoder's chunk
        before = data[:e.start]
        line = len(before.splitlines()) + (not before or before.endswith((b"\n", b"\r")))
        column = e.start - max(before.rfind(b"\n"), before.rfind(b"\r"))
        raise ValueError(f"{labels_path} line {line}: not UTF-8 text (byte "
                         f"0x{data[e.start]:02x} at column {column}); save the file as "
                         "UTF-8.") from None
    fh = io.StringIO(text, newline="")
    with fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"label file {labels_path} is empty; expected a header line "
                             f"with columns {list(_OUR_COLUMNS)}.") from None
        except csv.Error as e:
            raise ValueError(f"{labels_path} line 1: not a readable CSV ({e}).") from None
        counted = Counter(header)  # (not header.count per column: quadratic)
        dup = sorted(h for h, n in counted.items() if n > 1)
        if dup:
            raise ValueError(f"{labels_path} line 1: duplicate column(s) {_names_text(dup)}.")
        mapping = _check_columns(columns, header, labels_path)
        index = {k: header.index(v) for k, v in mapping.items()}
        rows = []
        try:
            for rec in reader:
                line = reader.line_num
                if not any(c.strip() for c in rec):
                    continue  # blank line
                if len(rec) != len(header):
                    raise ValueError(f"{labels_path} line {line}: {len(rec)} field(s), but the "
                                     f"header has {len(header)}.")
                rows.append((line, {k: rec[j].strip() for k, j in index.items()}))
        except csv.Error as e:
            raise ValueError(f"{labels_path} line {max(reader.line_num, 1)}: not a readable "
                             f"CSV ({e}).") from None
    return rows, "group" in mapping, "pose" in mapping


def _pose_value(text, where):
    """A pose cell as a float (NaN when empty)."""
    if not text:
        return np.nan
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: pose {text!r} is not a number; expected e.g. an angle "
                         "in degrees or a frame index.") from None
    if not np.isfinite(value):
        raise ValueError(f"{where}: pose {text!r} is not a finite number.")
    return value


def _row_problem(g, o, s, where):
    """parse_targets' row rules for one row, as a message naming ``where``; None if fine."""
    name = "__row__"
    try:
        parse_targets(np.array([[g, o, s]], dtype=object), name=name)
    except ValueError as e:
        msg = str(e).replace(f"{name} row 0", where, 1).replace(" (1 such row(s))", "")
        return msg.replace(name, where)
    return None


def _folder_entries(folder, folders_as):
    """``(rows, empty class folders, class folders whose names are not UTF-8)``."""
    rows, empty, not_text = [], [], []
    subdirs = sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not subdirs:
        raise ValueError(f"{folder}: no class subfolders; layout='folders' expects "
                         "<folder>/<class>/<image files>.")
    for d in subdirs:
        try:  # the class name is saved in the model (UTF-8 JSON): refuse it now, not then
            d.name.encode("utf-8")
        except UnicodeEncodeError:
            not_text.append(d)
            continue
        files = sorted(p for p in d.iterdir() if p.is_file() and not p.name.startswith(".")
                       and p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            empty.append(d)
        for p in files:
            label = {"file": p.relative_to(folder).as_posix(), "gesture": "", "object": "",
                     "stability": ""}
            label[folders_as] = d.name
            rows.append((0, label))
    return rows, empty, not_text


def load_image_set(folder, *, labels="labels.csv", columns=None, layout="csv",
                   folders_as="gesture", skip_bad=False, verify=True):
    """Read a labelled image set.

    Parameters
    ----------
    folder : str or path
        The set's folder; image paths are relative to it.
    labels : str or path, default "labels.csv"
        The label CSV, relative to ``folder`` (or absolute); ignored for
        ``layout="folders"``.
    columns : mapping, optional
        Our names (``file``, ``gesture``, ``object``, ``stability``, ``group``, ``pose``) to
        the CSV's column names, e.g. ``{"gesture": "class_name", "group": "subject"}`` or
        ``{"object": "object", "pose": "angle_deg"}``.  Unnamed ones
        are taken from a CSV column of the same name if there is one, and other CSV columns
        are ignored.  Without ``columns`` every CSV column must be one of ours (so a typo
        such as ``stabilty`` is an error, not silently dropped), or ``outcome`` (the
        physical outcome of a simulated grasp, ignored; ``{"stability": "outcome"}`` reads
        it as the stability target instead of ``stability``).
    layout : {"csv", "folders"}, default "csv"
        ``"folders"``: ``<folder>/<class>/<image>``, one subfolder per class, the class
        being the subfolder name; images are files with a usual image suffix (png, jpg,
        jpeg, bmp, gif, tif, tiff, pgm, ppm, pbm, pnm, webp); others are ignored.
    folders_as : {"gesture", "object"}, default "gesture"
        Which task the subfolder names label (``layout="folders"`` only).
    skip_bad : bool, default False
        Leave out bad entries (a missing or unreadable image, a row that breaks the label
        rules, an empty class folder) instead of raising; they are listed in
        ``ImageSet.skipped``.
    verify : bool, default True
        Decode every image once now (catches truncated and unreadable files, so that
        ``skip_bad`` can leave them out).  ``False`` only checks that the files exist, for
        huge sets; an unreadable image then raises when its window is computed.

    Returns
    -------
    image_set : ImageSet
        A label table in which no row has a gesture, object or stability label (what
        :func:`~vplnet.data.bag_to_image_set` writes without ``labels``, to be filled in)
        gives an *unlabelled* set: every target ``""``, for viewing, predicting or
        labelling, not for training (``fit`` refuses it).  In a table with labels, a row
        without one is an error naming its line.

    Raises
    ------
    ValueError
        A bad label file (missing, unknown column, a row breaking the rules of
        :func:`vplnet.parse_targets`), a listed file that is missing or unreadable, a file
        listed twice, an empty class folder, or no images at all -- each naming the file and
        CSV line.  With ``skip_bad=True`` only problems of the whole table raise.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"image set folder {folder} does not exist or is not a folder.")
    if layout not in ("csv", "folders"):
        raise ValueError(f"layout={layout!r}; expected 'csv' or 'folders'.")
    skipped = []

    def bad(file, line, reason, message):
        if not skip_bad:
            raise ValueError(message)
        skipped.append(SkippedImage(file, line, reason))

    if layout == "folders":
        if folders_as not in ("gesture", "object"):
            raise ValueError(f"folders_as={folders_as!r}; expected 'gesture' or 'object'.")
        labels_path = None
        rows, empty, not_text = _folder_entries(folder, folders_as)
        has_group = has_pose = False
        for d in not_text:
            name = os.fsencode(d.name)
            bad(d.name + "/", 0, f"class folder name {name!r} is not valid UTF-8",
                f"{folder}: class folder {name!r} is not valid UTF-8; a class name must be "
                "text (it is stored in the model file): rename the folder.")
        for d in empty:
            bad(d.name + "/", 0, "empty class folder",
                f"{d}: class folder {d.name!r} holds no images; remove it or add images.")
    else:
        labels_path = Path(labels) if Path(labels).is_absolute() else folder / labels
        rows, has_group, has_pose = _read_csv(labels_path, columns)

    # a table without a single label (a set taken from a bag, to be labelled) is read as an
    # unlabelled set; in a labelled one, a row without a label is a mistake
    unlabelled = bool(rows) and not any(rec.get(t, "") for _, rec in rows for t in TASKS)
    kept, seen = [], {}
    for line, rec in rows:
        file = rec["file"]
        where = _where(labels_path, line, file)
        if not file:
            bad(file, line, "empty file name",
                f"{labels_path} line {line}: the file cell is empty.")
            continue
        if file in seen:
            bad(file, line, f"listed twice (first at line {seen[file]})",
                f"{where}: listed twice (first at line {seen[file]}).")
            continue
        seen[file] = line
        g, o, s = (rec.get(t, "") for t in TASKS)
        problem = None if unlabelled else _row_problem(g, o, s, where)
        if problem is not None:
            bad(file, line, problem.replace(where, "label row").strip(), problem)
            continue
        try:
            pose = _pose_value(rec.get("pose", ""), where)
        except ValueError as e:
            bad(file, line, str(e).replace(where + ": ", ""), str(e))
            continue
        path = folder / file
        try:  # a regular file, within the bound (a folder, FIFO or device says so)
            check_regular(path, expected="an image file", max_bytes=MAX_IMAGE_BYTES)
        except FileRefused as e:
            if e.kind == "missing":
                bad(file, line, "the file is missing", f"{where}: the file is missing ({path}).")
            else:
                bad(file, line, e.reason, f"{where}: {e.reason}.")
            continue
        if verify:
            try:
                read_grey(path)
            except Exception as e:  # noqa: BLE001 -- any decoder failure is a bad image
                bad(file, line, decode_error(e), f"{where}: {decode_error(e)} ({path}).")
                continue
        kept.append((line, file, (g, o, s), rec.get("group", ""), pose))

    # The whole-table rule (stability on all object rows or none), with the line named.
    while True:
        table = np.array([k[2] for k in kept], dtype=object).reshape(len(kept), 3)
        if unlabelled:
            break
        try:
            parse_targets(table, name="labels")
            break
        except ValueError as e:
            m = re.match(r"labels row (\d+) ", str(e))
            if m is None or not kept:
                raise ValueError(f"{labels_path or folder}: {e}") from None
            i = int(m.group(1))
            line, file = kept[i][0], kept[i][1]
            reason = str(e)[m.end():]
            bad(file, line, reason, f"{_where(labels_path, line, file)} {reason}")
            del kept[i]
    if not kept:
        raise ValueError(
            f"{labels_path or folder}: no images"
            + (f"; all {len(skipped)} entries were skipped as bad, the first "
               f"({skipped[0].file!r}, line {skipped[0].line}): {skipped[0].reason}"
               if skipped else "."))
    return ImageSet(
        root=folder,
        files=np.array([k[1] for k in kept], dtype=object),
        targets=table,
        groups=np.array([k[3] for k in kept], dtype=object) if has_group else None,
        lines=np.array([k[0] for k in kept], dtype=int),
        labels_path=labels_path,
        skipped=tuple(skipped),
        poses=np.array([k[4] for k in kept], dtype=float) if has_pose else None,
    )
