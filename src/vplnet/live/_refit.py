"""The refit of teaching, run in a worker process: fold, score, write if not worse.

:class:`~vplnet.live.Teacher` (``vplnet live MODEL --teach SET``) starts the worker when it
starts (:func:`_refit_worker`: ``spawn``, one BLAS and one numba thread, a lower priority,
so the loop keeps its core); the worker warms up (below) and then serves the teacher's
refits, one after the other, each :func:`refit_on_set`:

1. the set's first ``n_rows`` rows (a snapshot: rows appended meanwhile wait for the next
   refit) are loaded and cut with the model's own window;
2. the **folds**: grouped by the set's ``group`` column (whole sessions held out) when it
   has three groups or more, ``min(n_splits, groups)`` folds (with two, each fold would
   train on one session alone, and the current model, trained on the other, could not be
   refitted on its rows for the comparison); else stratified on the scene label,
   ``min(n_splits, smallest class)`` folds (a class needs two windows);
3. the **candidate** -- ``clone`` of the running model: its own configuration -- is fitted
   on each fold's training rows and predicts the fold's test rows; the **current** model is
   scored on the *same* test rows, fairly.  A model the teacher made was trained on the
   set's first ``trained_rows`` rows (the set only grows): on a test row among those, its
   configuration is refitted on the fold's training rows among those and predicts it; on a
   row it never saw (a later one; every row for ``trained_rows=0``, a model trained
   elsewhere) the current model itself predicts it, out of sample -- what keeping it would
   give.  Rows where that refit cannot be made (the fold holds out every row the model was
   trained on) are left out of both scores.
4. the **score** of each is the fraction of the scored rows whose whole target row
   (gesture, object, stability) is predicted right; the candidate is **accepted when it is
   not worse**: ``score_candidate >= score_current - tolerance`` (default tolerance 0).
   Teaching a new class is not blocked by it: the current model cannot predict a class it
   never saw, while the candidate learns it from the other folds; windows that make the
   candidate worse -- mislabelled ones -- are refused: on the earlier rows the candidate
   is then trained on contradicting labels and the refitted current configuration is not,
   and on the new rows neither predicts labels that contradict the images.
5. an accepted candidate is fitted on all ``n_rows`` rows, its rejection thresholds are
   calibrated on the candidate folds' out-of-fold distances and reconstruction errors
   (:func:`~vplnet.live.calibration_from_values`, as ``vplnet live --calibrate`` does
   out-of-fold), and the model is written atomically beside the old one --
   ``hands.npz`` -> ``hands.teach-001.npz`` (:func:`teach_model_path`, the next free
   number; the old file is kept) with its calibration ``hands.teach-001.live.json`` -- its
   metadata's ``extra["teach"]`` holding the set, the rows, the set's checksum and both
   scores.

The worker sends each :class:`RefitResult` (or its error) back through a pipe and ends
itself when the parent is gone.

**The warm-up.**  A refit runs numba kernels -- the fits' learning rules and the compiled
inference of the candidates' scores -- that the running loop may not have run yet (or only
for other sizes), so a process that meets them at the refit compiles them there: on a fresh
install (numba's cache empty) 27 s of a busy 2-core machine at 200 windows, 36 s at 1,000,
more than the refit itself (issue 20; docs/benchmarks.md); with the cache written, a child
started at the refit still paid its imports (4 to 6 s) and about 3 s loading the kernels
from the cache.  So the worker is started with the teacher, imports once, and first
rehearses a refit of the size the first one will have (:func:`rehearse_refit`: the model's
configuration on synthetic windows of its window and classes), which compiles -- or loads
from numba's cache, where that is written: the same ``NUMBA_CACHE_DIR``, inherited -- every
kernel a refit of that size runs; it works where the cache cannot be written too.  Each
answer says what numba did meanwhile (``RefitResult.jit``,
:class:`~vplnet.nets._warmup.JitActivity`): after the warm-up a refit compiles and loads
nothing.  A refit much larger than the rehearsal can cross a size where a fit takes
another kernel (large data: float32, another rule), which that refit then compiles, once
per worker.
"""

from __future__ import annotations

import contextlib
import csv
import glob
import io
import itertools
import os
import re
import signal
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from sklearn.base import clone
from threadpoolctl import threadpool_limits

from vplnet._files import FileRefused, read_bounded
from vplnet.data import Window, data_checksum, load_image_set
from vplnet.data._imageset import MAX_LABEL_LINES
from vplnet.data._imageset import MAX_LABELS_BYTES
from vplnet.evaluation import make_splitter, scene_labels
from vplnet.io import load_model, model_info, save_model
from vplnet.nets._warmup import JitActivity

from ._decision import calibration_from_values, calibration_path, model_key

__all__ = ["RefitResult", "refit_on_set", "rehearse_refit", "teach_model_path"]

_TEACH = re.compile(r"\.teach-(\d+)\Z")


def teach_model_path(model_path, number):
    """Where the ``number``-th taught model of ``model_path`` goes: ``hands.npz`` (or
    ``hands.teach-004.npz``) -> ``hands.teach-<number:03d>.npz``, beside it."""
    p = Path(model_path)
    stem = _TEACH.sub("", p.stem)
    return p.with_name(f"{stem}.teach-{int(number):03d}{p.suffix}")


def _next_number(model_path):
    p = Path(model_path)
    stem = _TEACH.sub("", p.stem)
    found = [0]
    for q in p.parent.glob(f"{glob.escape(stem)}.teach-*"):
        m = re.match(re.escape(stem) + r"\.teach-(\d+)\.", q.name)
        if m:
            found.append(int(m.group(1)))
    return max(found) + 1


@dataclass(frozen=True)
class RefitResult:
    """What one background refit found (:func:`refit_on_set`).

    Attributes
    ----------
    accepted : bool
        The candidate is not worse than the current model (and was written).
    model_path, calibration_path : str or None
        The new model file and its calibration (None when not accepted).
    n_rows : int
        The set's rows the candidate was fitted and scored on.
    trained_rows : int
        The rows the current model was trained on (0: none of the set).
    score_candidate, score_current : float
        The fraction of the rows whose target row each predicted right, on the same folds.
    protocol : str
        ``"group"`` or ``"stratified"``.
    n_splits : int
    classes : list of str
        The candidate's scene channels (``"gesture:left"``, ...).
    seconds : float
        The refit's wall time in the child (loading the set to writing the file).
    reason : str
        Why it was (not) accepted, in words.
    jit : dict or None
        What numba compiled and loaded during the refit, in the refit worker
        (:meth:`JitActivity.summary <vplnet.nets._warmup.JitActivity.summary>`: ``compiled``,
        ``from_cache``, ``loaded``, ``compile_s``, the kernels' names); None from
        :func:`refit_on_set` called directly.  After the worker's warm-up, ``loaded`` is 0:
        every kernel the refit ran was in memory.
    """

    accepted: bool
    model_path: str | None
    calibration_path: str | None
    n_rows: int
    trained_rows: int
    score_candidate: float
    score_current: float
    protocol: str
    n_splits: int
    classes: list
    seconds: float
    reason: str
    jit: dict | None = None

    def to_dict(self):
        return dict(self.__dict__)



def _snapshot_labels(folder, n_rows, out):
    """The header and first ``n_rows`` rows of ``folder/labels.csv``, written to ``out``
    (rows being appended meanwhile are not read: the file is cut at its last newline).

    The file is read as every label file is (:func:`~vplnet._files.read_bounded`: a regular
    file of at most 256 MiB -- never a FIFO, ``/dev/zero`` or a link to one -- and of at
    most a million rows).  The copy is
    the file's own bytes up to the end of its ``n_rows``-th row, so that its line numbers
    are the set's (:func:`refit_on_set` names the set's file in an error, not the copy).
    """
    labels = Path(folder) / "labels.csv"
    try:
        data = read_bounded(labels, max_bytes=MAX_LABELS_BYTES, expected="a label CSV file")
    except FileRefused as exc:
        raise ValueError(f"label file {labels} "
                         + ("is missing" if exc.kind == "missing" else exc.reason)) from None
    data = data[:data.rfind(b"\n") + 1]
    n_lines = data.count(b"\n")
    if n_lines > MAX_LABEL_LINES:  # (before any line is made an object)
        raise ValueError(f"label file {labels} has {n_lines:,} lines; at most "
                         f"{MAX_LABEL_LINES - 1:,} rows and the header")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise ValueError(f"{labels} line {line}: not UTF-8 text") from None
    lines = list(io.StringIO(text, newline=""))  # the lines as the set's reader counts them
    reader = csv.reader(iter(lines))
    found, end = -1, 0  # rows found (the header first), and the lines they take
    try:
        for row in reader:
            if found < 0 or any(c.strip() for c in row):
                found += 1
                end = reader.line_num
                if found == n_rows:
                    break
    except csv.Error as exc:
        raise ValueError(f"{labels} line {reader.line_num}: {exc}") from None
    if found < n_rows:
        raise ValueError(f"set {folder}: {max(found, 0)} rows, fewer than n_rows={n_rows}")
    Path(out).write_text("".join(lines[:end]), encoding="utf-8", newline="")


def _named(exc, copy, labels):
    """``exc``'s message with the path of the snapshot ``copy`` replaced by the set's own
    ``labels.csv`` (an error of :func:`~vplnet.data.load_image_set` on the copy)."""
    return ValueError(str(exc).replace(str(copy), str(labels)))


def _folds(X, Y, groups, n_splits, random_state):
    if groups is not None and len(set(groups)) >= 3:
        k = min(n_splits, len(set(groups)))
        return "group", make_splitter("group", n_splits=k, groups=groups)
    labels, counts = np.unique(scene_labels(Y).astype(str), return_counts=True)
    k = min(n_splits, int(counts.min()))
    if k < 2:
        few = [str(c) for c, n in zip(labels, counts) if n < 2]
        raise ValueError(f"class(es) {few} have a single window; a refit is scored by "
                         "cross-validation, which needs two windows of every class (label "
                         "another)")
    cv = make_splitter("stratified", n_splits=k, random_state=random_state)
    return "stratified", list(cv.split(X, Y))


def _rate(Y, pred):
    return float(np.mean(np.all(np.asarray(pred, dtype=object).astype(str)
                                == np.asarray(Y, dtype=object).astype(str), axis=1)))


def _compare(current, X, Y, groups, *, trained_rows, n_splits, random_state, max_folds=None):
    """The fair comparison of :func:`refit_on_set` (steps 2 to 4 of the module notes) on the
    windows ``X`` and targets ``Y``: ``(protocol, n_folds, scored, score_candidate,
    score_current, dist, err)`` -- the candidate folds' out-of-fold distances and errors
    for the calibration.  ``max_folds`` runs only the first folds (the warm-up's
    rehearsal, :func:`rehearse_refit`; the scores are then of those folds' rows)."""
    n_rows = len(X)
    protocol, folds = _folds(X, Y, groups, n_splits, random_state)
    n_folds = len(folds)
    pred_c = np.empty(Y.shape, dtype=object)
    pred_b = np.empty(Y.shape, dtype=object)
    scored = np.zeros(n_rows, dtype=bool)
    dist, err = np.zeros(n_rows), np.zeros(n_rows)
    new = np.arange(n_rows) >= trained_rows  # rows the current model never saw
    if new.any():
        pred_b[new] = current.predict(X[new])  # out of sample: as the model is
    for train, test in itertools.islice(folds, max_folds):
        scored[test] = True
        cand = clone(current).fit(X[train], Y[train])
        r, d, e = cand.assess(X[test])
        pred_c[test] = r.table()
        dist[test], err[test] = d, e
        old = test[test < trained_rows]  # rows it was trained on: its configuration,
        if not len(old):                 # refitted on the fold's training rows among them
            continue
        seen = train[train < trained_rows]
        try:
            base = clone(current).fit(X[seen], Y[seen])
            pred_b[old] = base.predict(X[old])
        except ValueError:  # too few of them to fit: these rows compare nothing
            scored[old] = False
    score_c, score_b = _rate(Y[scored], pred_c[scored]), _rate(Y[scored], pred_b[scored])
    return protocol, n_folds, scored, score_c, score_b, dist, err


def refit_on_set(model_path, set_folder, *, n_rows, out_path, trained_rows=0, n_splits=5,
                 tolerance=0.0, random_state=0, quantile=0.99, slack=1.25):
    """Refit the model of ``model_path`` on a set, score it against the model, write it if
    it is not worse (what :class:`~vplnet.live.Teacher` runs in its child process; see the
    module notes for the folds, the fair comparison and the criterion).

    Parameters
    ----------
    model_path : str or path
        The current model file (its configuration, window and, for ``trained_rows=0``, its
        predictions).
    set_folder : str or path
        The set (its ``labels.csv`` rows in order; read, never changed).
    n_rows : int
        Use the set's first ``n_rows`` rows.
    out_path : str or path
        Where an accepted model goes (its calibration beside it,
        :func:`~vplnet.live.calibration_path`).
    trained_rows : int, default 0
        The current model was trained on the set's first ``trained_rows`` rows (0: on none).
    n_splits : int, default 5
    tolerance : float, default 0.0
        Accept when ``score_candidate >= score_current - tolerance``.
    random_state : int, default 0
        The stratified folds' shuffle.
    quantile, slack : float
        Of the calibration (:func:`~vplnet.live.calibrate`).

    Returns
    -------
    RefitResult

    Raises
    ------
    ValueError
        A set that cannot be scored (a class of one window), a model without a window that
        fits, too few rows to fit.
    """
    start = time.perf_counter()
    model_path, folder, out_path = Path(model_path), Path(set_folder), Path(out_path)
    n_rows, trained_rows = int(n_rows), int(trained_rows)
    if not 0 <= trained_rows <= n_rows:
        raise ValueError(f"trained_rows={trained_rows} should be in 0..n_rows={n_rows}")
    current = load_model(model_path)
    info = model_info(model_path)
    window = Window() if info.get("window") is None else Window.from_dict(info["window"])
    with tempfile.TemporaryDirectory(prefix="vplnet-teach-") as tmp:
        labels = Path(tmp) / "labels.csv"
        _snapshot_labels(folder, n_rows, labels)
        try:
            data = load_image_set(folder, labels=labels, verify=False)
        except ValueError as exc:  # its line numbers are the set's: name the set's file
            raise _named(exc, labels, folder / "labels.csv") from None
    X, Y = data.windows(window), data.targets
    protocol, n_folds, scored, score_c, score_b, dist, err = _compare(
        current, X, Y, data.groups, trained_rows=trained_rows, n_splits=n_splits,
        random_state=random_state)
    accepted = score_c >= score_b - tolerance
    reason = (f"candidate {score_c:.3f} {'>=' if accepted else '<'} current {score_b:.3f}"
              + (f" - tolerance {tolerance:g}" if tolerance else "")
              + f" ({protocol} {n_folds}-fold on {int(scored.sum())} of {n_rows} rows)")
    model_file = cal_file = None
    final = None
    if accepted:
        final = clone(current).fit(X, Y)
        cal = calibration_from_values(final, dist, err, quantile=quantile, slack=slack,
                                  score="error")
        cal_file = calibration_path(out_path)
        teach = {"set": str(folder.resolve()), "rows": n_rows,
                 "set_checksum": data_checksum(X, Y), "protocol": protocol,
                 "n_splits": n_folds, "score": score_c, "score_current": score_b,
                 "trained_rows_current": trained_rows, "from_model": str(model_path),
                 "from_model_key": model_key(current)}
        cal.save(cal_file)
        save_model(final, out_path, window=window, data_checksum=teach["set_checksum"],
                   extra={"teach": teach})
        model_file, cal_file = str(out_path), str(cal_file)
    classes = [str(c) for c in (final if final is not None else current).channel_names_
               if not str(c).startswith("stability:")]
    return RefitResult(accepted, model_file, cal_file, n_rows, trained_rows, score_c, score_b,
                       protocol, n_folds, classes, time.perf_counter() - start, reason)


def _synthetic_set(current, n_features, n_rows, n_splits, rng):
    """Windows and targets of the running model's classes, for :func:`rehearse_refit`: every
    class (a gesture; an object with one of the model's stabilities) a random prototype with
    noise, float32 in [0, 1] as a set's windows; ``max(n_rows, n_splits * classes)`` rows, so
    the folds are the set's ``n_splits``."""
    names = [str(c) for c in current.channel_names_]
    stab = [c.split(":", 1)[1] for c in names if c.startswith("stability:")]
    classes = [(c.split(":", 1)[1], "", "") for c in names if c.startswith("gesture:")]
    objects = [c.split(":", 1)[1] for c in names if c.startswith("object:")]
    classes += [("", o, stab[i % len(stab)] if stab else "") for i, o in enumerate(objects)]
    if not classes:
        raise ValueError("the model has no gesture or object class to rehearse a refit with")
    n = max(int(n_rows), n_splits * len(classes), 2 * len(classes))
    label = rng.permutation(np.arange(n) % len(classes))
    protos = rng.uniform(0.1, 0.9, size=(len(classes), n_features)).astype(np.float32)
    X = protos[label] + rng.normal(0, 0.05, size=(n, n_features)).astype(np.float32)
    np.clip(X, 0, 1, out=X)
    Y = np.array([classes[k] for k in label], dtype=object)
    return np.ascontiguousarray(X, dtype=np.float32), Y


def rehearse_refit(model_path, *, n_rows, trained_rows, n_splits=5, random_state=0,
                   quantile=0.99, slack=1.25):
    """What the refit worker runs when it starts: :func:`refit_on_set`'s computation, with
    the running model's configuration, on synthetic windows of its window and classes --
    so that every numba kernel a refit of about ``n_rows`` windows calls is compiled (or
    loaded from numba's cache) before the first refit is asked for.

    The sizes are the refit's (which kernel a fit calls depends on them: small data in
    float64, large data in the windows' float32 and another rule; batches of more than one
    tile of rows in parallel): the first fold of the same protocol (the candidate fitted on
    its training rows and assessing its test rows, the current configuration refitted on
    the first ``trained_rows``'s share of them), the current model predicting the rows it
    never saw, the candidate fitted on all rows and calibrated.  Nothing is written that
    outlives the call; the scores mean nothing.

    Returns
    -------
    dict
        ``n_rows`` (rehearsed), ``seconds``.
    """
    start = time.perf_counter()
    model_path = Path(model_path)
    current = load_model(model_path)
    info = model_info(model_path)
    window = Window() if info.get("window") is None else Window.from_dict(info["window"])
    rng = np.random.default_rng(random_state)
    X, Y = _synthetic_set(current, window.n_features, n_rows, n_splits, rng)
    n = len(X)
    trained_rows = min(int(trained_rows), n - 1)
    _, _, scored, _, _, dist, err = _compare(
        current, X, Y, None, trained_rows=trained_rows, n_splits=n_splits,
        random_state=random_state, max_folds=1)
    final = clone(current).fit(X, Y)
    rows = scored if scored.any() else slice(None)
    cal = calibration_from_values(final, dist[rows], err[rows], quantile=quantile, slack=slack,
                                  score="error")
    with tempfile.TemporaryDirectory(prefix="vplnet-teach-warm-") as tmp:
        out = Path(tmp) / "rehearsal.npz"
        cal.save(calibration_path(out))
        save_model(final, out, window=window, data_checksum=data_checksum(X, Y))
    return {"n_rows": n, "seconds": time.perf_counter() - start}


def _watch_parent(parent_pid):
    def watch():
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)  # the parent is gone: nobody will swap to what this refit makes

    threading.Thread(target=watch, daemon=True, name="vplnet-teach-parent").start()


def _error(exc):
    return {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}


def _refit_worker(setup, conn):
    """The refit worker process (:class:`~vplnet.live.Teacher` starts it with ``spawn``):
    one numba and one BLAS thread, a lower priority, Ctrl-C left to the parent (which ends
    it).  With ``setup["rehearse"]`` it first warms up (:func:`rehearse_refit`) and sends
    ``{"kind": "ready", ...}``; then it serves the jobs sent on ``conn``
    (:func:`refit_on_set`'s arguments; ``None`` ends it), each answered with ``{"kind":
    "result", "ok": ..., "result": ...}`` or the error.  Every answer carries ``jit``: what
    numba compiled and loaded meanwhile (:class:`~vplnet.nets._warmup.JitActivity`), so a
    refit that met a kernel the warm-up had not made ready is seen."""
    try:
        _watch_parent(setup["parent_pid"])
        with contextlib.suppress(OSError, ValueError):
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        with contextlib.suppress(OSError):
            os.nice(setup["nice"])
        numba.set_num_threads(1)
        with threadpool_limits(limits=1):
            if setup.get("rehearse") is not None:
                with JitActivity() as jit:
                    try:
                        rehearse_refit(**setup["rehearse"])
                        msg = {"kind": "ready", "ok": True}
                    except Exception as exc:  # noqa: BLE001 - reported; the worker serves on
                        msg = {"kind": "ready", "ok": False, **_error(exc)}
                conn.send({**msg, "seconds": jit.seconds, "jit": jit.summary()})
            while True:
                try:
                    job = conn.recv()
                except EOFError:
                    break
                if job is None:
                    break
                with JitActivity() as jit:
                    try:
                        msg = {"kind": "result", "ok": True,
                               "result": refit_on_set(**job).to_dict()}
                    except Exception as exc:  # noqa: BLE001 - reported to the parent
                        msg = {"kind": "result", "ok": False, **_error(exc)}
                msg["jit"] = jit.summary()
                if msg["ok"]:
                    msg["result"]["jit"] = msg["jit"]
                conn.send(msg)
    except (EOFError, OSError, BrokenPipeError):
        pass  # the parent closed its end: nothing to answer
    finally:
        conn.close()
