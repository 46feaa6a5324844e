"""Combining labelled image sets into one, and writing a set as a folder + labels.csv."""

import contextlib
import csv
import dataclasses
import io
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from vplnet._atomic import check_not_input, process_umask
from vplnet.data._imageset import ImageSet
from vplnet.data._set_window import WINDOW_FILE, window_file_text
from vplnet.nets._tasks import scene_labels


def mix_image_sets(sets, *, per_class=None, random_state=None):
    """One labelled set from several, e.g. LSA16 handshapes as gestures plus COIL objects.

    The paper-like mixed domain of ``../shared/data/README.md``: choose the classes of each
    part with :meth:`ImageSet.select`, then mix.  Files keep pointing at their original
    images (absolute paths); nothing is copied or changed.

    Parameters
    ----------
    sets : sequence of ImageSet
    per_class : int, optional
        Keep at most this many images of every scene class (gesture or object), drawn
        without replacement with ``random_state`` and kept in their original order.
    random_state : int or None

    Returns
    -------
    mixed : ImageSet
        ``groups`` is ``None`` when no part has groups; otherwise a part without groups
        gets ``"set<i>"`` as the group of its images.

    Raises
    ------
    ValueError
        No sets, ``per_class < 1``, or a mixed table that breaks the target rules (e.g.
        only some object rows with a stability label), naming the problem.
    """
    sets = list(sets)
    if not sets:
        raise ValueError("mix_image_sets: sets is empty; give at least one ImageSet.")
    if per_class is not None and (int(per_class) != per_class or per_class < 1):
        raise ValueError(f"per_class={per_class!r} should be a positive integer or None.")
    files = np.concatenate([np.array([str(p.resolve()) for p in s.paths], dtype=object)
                            for s in sets])
    targets = np.concatenate([s.targets for s in sets])
    any_groups = any(s.groups is not None for s in sets)
    groups = None
    if any_groups:
        groups = np.concatenate([
            s.groups.astype(object) if s.groups is not None
            else np.full(len(s), f"set{i}", dtype=object) for i, s in enumerate(sets)])
    poses = None
    if any(s.poses is not None for s in sets):
        poses = np.concatenate([s.poses if s.poses is not None else np.full(len(s), np.nan)
                                for s in sets])
    # validates the mixed table too: the target rules must hold across the parts
    scene = scene_labels(targets, name="the mixed table")
    keep = np.arange(len(files))
    if per_class is not None:
        rng = np.random.default_rng(random_state)
        chosen = []
        for label in sorted(set(scene)):
            idx = np.flatnonzero(scene == label)
            if len(idx) > per_class:
                idx = np.sort(rng.choice(idx, size=int(per_class), replace=False))
            chosen.append(idx)
        keep = np.sort(np.concatenate(chosen))
    return ImageSet(root=Path("/"), files=files[keep], targets=targets[keep],
                    groups=None if groups is None else groups[keep],
                    lines=np.zeros(len(keep), dtype=int), labels_path=None,
                    poses=None if poses is None else poses[keep])


def group_by_views(image_set, n_groups):
    """The set with its images grouped by ``n_groups`` contiguous ranges of their views.

    For sets with no session or person to group by (e.g. COIL-100's turntable views), the
    grouped protocol can still hold out what a model has not seen: a range of views.  The
    pose indices of each class (:meth:`ImageSet.pose_indices`) are cut into ``n_groups``
    equal ranges; the group of an image is ``"views <k>/<n_groups>"``.

    Parameters
    ----------
    image_set : ImageSet
    n_groups : int
        At least 2.

    Returns
    -------
    ImageSet
        A copy with ``groups`` replaced.

    Raises
    ------
    ValueError
        ``n_groups < 2``, or a class with fewer images than ``n_groups``.
    """
    if isinstance(n_groups, bool) or int(n_groups) != n_groups or n_groups < 2:
        raise ValueError(f"n_groups={n_groups!r} should be an integer >= 2.")
    n_groups = int(n_groups)
    idx = image_set.pose_indices()
    scene = scene_labels(image_set.targets)
    groups = np.empty(len(image_set), dtype=object)
    for label in np.unique(scene):
        rows = np.flatnonzero(scene == label)
        n = int(idx[rows].max()) + 1
        if n < n_groups:
            raise ValueError(f"class {label!r} has {n} views, fewer than n_groups={n_groups}.")
        groups[rows] = [f"views {k + 1}/{n_groups}" for k in idx[rows] * n_groups // n]
    return dataclasses.replace(image_set, groups=groups)


def write_image_set(image_set, folder, *, copy=False, overwrite=False, window=None):
    """Write ``image_set`` as ``folder/labels.csv`` (+ the images with ``copy=True``).

    Parameters
    ----------
    image_set : ImageSet
    folder : str or path
        Created if missing.  An existing non-empty folder is refused unless
        ``overwrite=True`` (then only ``labels.csv`` and ``images/`` are replaced).  A
        folder that is or contains one of the set's images or its label file is refused.
    copy : bool, default False
        Copy the images into ``folder/images/`` (the set is then self-contained);
        otherwise ``labels.csv`` refers to the original files by relative path.
    window : Window, optional
        The window the set's images are cut with, stored as ``folder/window.json``
        (:func:`read_set_window`), installed with ``labels.csv``; None: the set stores
        none (an old ``window.json`` is removed).

    Returns
    -------
    labels_path : pathlib.Path

    Notes
    -----
    Nothing is removed before the new output is complete: the images are copied into a
    temporary folder next to ``folder/images``, ``labels.csv`` is written to a temporary
    file, and only then is the old ``images/`` moved aside, the new one renamed into place,
    ``labels.csv`` replaced and the old images deleted.  A failed write leaves the old
    output as it was; the input images are never changed.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{folder}: exists and is not a folder.")
    if folder.exists() and any(folder.iterdir()) and not overwrite:
        raise ValueError(f"{folder}: folder is not empty; choose an empty one or pass "
                         "overwrite=True.")
    paths = [p.resolve() for p in image_set.paths]
    check_not_input(folder, [("the set's labels", image_set.labels_path),
                             *(("an image of the set", p) for p in paths)], name="folder")
    folder.mkdir(parents=True, exist_ok=True)
    folder_abs = folder.resolve()
    staged = None
    try:
        if copy:
            staged = Path(tempfile.mkdtemp(prefix=".images.", suffix=".tmp", dir=folder))
            names = []
            for i, p in enumerate(paths):
                name = f"{i:06d}_{p.name}"
                shutil.copy2(p, staged / name)
                names.append(f"images/{name}")
        else:
            names = [os.path.relpath(p, folder_abs) for p in paths]
        return install_set_files(folder, {
            WINDOW_FILE: None if window is None else window_file_text(window),
            "labels.csv": _labels_text(image_set, names)}, staged)
    finally:
        if staged is not None:
            shutil.rmtree(staged, ignore_errors=True)


def install_set_files(folder, files, staged_images=None):
    """Put a set's new files (and a new ``images/``) in place in ``folder``, all or none.

    Every new file is written and flushed to a temporary file in ``folder`` first; then the
    old ``images/`` is moved aside and ``staged_images`` renamed to ``images/``, and the
    files are replaced one by one in the order given (each old one kept as a hard link
    until the end).  When a step fails, ``folder`` is left as it was: the old files and
    images are put back, the new images moved back to ``staged_images`` (which the caller
    removes).

    Parameters
    ----------
    folder : pathlib.Path
        An existing folder.
    files : dict of str to (str or None)
        File name in ``folder`` -> its new text, or None to remove the file (e.g. an old
        set's ``window.json``); ``labels.csv`` last, so that the set is whole once it is
        replaced.
    staged_images : pathlib.Path, optional
        A complete new ``images/`` folder inside ``folder``; None keeps ``images/``.

    Returns
    -------
    labels_path : pathlib.Path
        ``folder/labels.csv``.
    """
    images = folder / "images"
    tmps = {}
    old = None
    done = []  # (name, had an old one) of what was changed, in order
    restored = True
    try:
        for name, text in files.items():
            if text is not None:
                tmps[name] = _write_tmp(folder / name, text)
        old = Path(tempfile.mkdtemp(prefix=".set.old.", suffix=".tmp", dir=folder))
        if staged_images is not None:
            os.chmod(staged_images, 0o777 & ~process_umask())  # mkdtemp made it 0700
            if os.path.lexists(images):
                os.rename(images, old / "images")
                done.append(("old images", True))
            os.rename(staged_images, images)
            done.append(("new images", False))
        for name, text in files.items():
            target = folder / name
            had = os.path.lexists(target)
            if had:  # the old file stays reachable (a hard link) until the end
                os.link(target, old / name, follow_symlinks=False)
            if text is not None:
                os.replace(tmps[name], target)
                del tmps[name]
            elif had:
                os.unlink(target)
            else:
                continue
            done.append((name, had))
    except BaseException:
        try:
            for name, had in reversed(done):
                if name == "new images":
                    os.rename(images, staged_images)
                elif name == "old images":
                    os.rename(old / "images", images)
                elif had:
                    os.replace(old / name, folder / name)
                else:
                    os.unlink(folder / name)
        except OSError:
            restored = False  # could not: keep the old ones where they are, never delete them
        raise
    finally:
        if old is not None and restored:
            shutil.rmtree(old, ignore_errors=True)
        for tmp in tmps.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return folder / "labels.csv"


def _labels_text(image_set, names):
    """``labels.csv`` of ``image_set`` with ``names`` as its file column."""
    header = ["file", "gesture", "object", "stability"]
    if image_set.groups is not None:
        header.append("group")
    if image_set.poses is not None:
        header.append("pose")
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(header)
    for i, name in enumerate(names):
        row = [name, *image_set.targets[i]]
        if image_set.groups is not None:
            row.append(image_set.groups[i])
        if image_set.poses is not None:
            p = image_set.poses[i]
            row.append("" if np.isnan(p) else f"{p:g}")
        w.writerow(row)
    return buf.getvalue()


def _write_tmp(path, text):
    """``text`` written and flushed to a temporary file next to ``path`` (returned; the
    caller renames it), with the mode a plain open gives."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~process_umask())
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return Path(tmp)
