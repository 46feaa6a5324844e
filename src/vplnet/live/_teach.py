"""Teaching while running: label frames into a set, refit in the background, swap if not worse.

``vplnet live MODEL --teach SET``: the buttons of the live view label the frame the loop
processed last (also one the model got wrong or rejected), which is appended to ``SET``
(:class:`~vplnet.data.SetAppender`).  After every ``every`` new windows, or when asked, a
**refit** runs in a separate process (``spawn``, one BLAS and one numba thread, a lower
priority: the loop keeps its core), :func:`refit_on_set`:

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
   elsewhere, such as the one the run started with) the current model itself predicts it,
   out of sample -- what keeping it would give.  Rows where that refit cannot be made (the
   fold holds out every row the model was trained on) are left out of both scores.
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
   ``hands.npz`` -> ``hands.teach-001.npz`` (the next free number; the old file is kept)
   with its calibration ``hands.teach-001.live.json`` -- its metadata's ``extra["teach"]``
   holding the set, the rows, the set's checksum and both scores.

The loop polls (:meth:`Teacher.poll`, never blocking) and, for an accepted refit, stops the
robot, loads the file with the normal loader (:func:`~vplnet.io.load_model`, which verifies
it) and swaps (:meth:`LiveLoop.swap_model <vplnet.live.LiveLoop.swap_model>`).  A refit that
fails -- an exception in the child, the child killed -- is logged and teaching goes on with
the old model.

Threading: :meth:`Teacher.label`, :meth:`Teacher.request_refit` and :meth:`Teacher.status`
may be called from any thread (a web server's); :meth:`Teacher.frame`, :meth:`Teacher.poll`
and :meth:`Teacher.load_swap` from the loop's thread; :meth:`Teacher.close` once, at the end
(it kills a running refit, within ``close_timeout_s``).
"""

from __future__ import annotations

import contextlib
import csv
import glob
import io
import multiprocessing
import os
import re
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np
from sklearn.base import clone
from threadpoolctl import threadpool_limits

from vplnet.data import SetAppender, Window, data_checksum, load_image_set
from vplnet.evaluation import make_splitter, scene_labels
from vplnet.io import load_model, model_info, save_model

from ._decision import (
    Calibration,
    calibration_from_values,
    calibration_path,
    model_key,
)

__all__ = ["ModelSwap", "RefitResult", "Teacher", "refit_on_set", "teach_model_path"]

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

    def to_dict(self):
        return dict(self.__dict__)


@dataclass
class ModelSwap:
    """A loaded, verified model to swap in (:meth:`Teacher.load_swap`).

    Attributes
    ----------
    model : HandCameraClassifier
    calibration : Calibration
    result : RefitResult
    info : dict
        What the loop logs and records with the swap (JSON values).
    """

    model: object
    calibration: Calibration
    result: RefitResult
    info: dict = field(default_factory=dict)


def _snapshot_labels(folder, n_rows, out):
    """The header and first ``n_rows`` rows of ``folder/labels.csv``, written to ``out``
    (rows being appended meanwhile are not read: the file is cut at its last newline)."""
    data = (Path(folder) / "labels.csv").read_bytes()
    data = data[:data.rfind(b"\n") + 1]
    rows = list(csv.reader(io.StringIO(data.decode("utf-8-sig"), newline="")))
    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    if len(body) < n_rows:
        raise ValueError(f"set {folder}: {len(body)} rows, fewer than n_rows={n_rows}")
    buf = io.StringIO(newline="")
    csv.writer(buf, lineterminator="\r\n").writerows([rows[0], *body[:n_rows]])
    Path(out).write_text(buf.getvalue(), encoding="utf-8", newline="")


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


def refit_on_set(model_path, set_folder, *, n_rows, out_path, trained_rows=0, n_splits=5,
                 tolerance=0.0, random_state=0, quantile=0.99, slack=1.25):
    """Refit the model of ``model_path`` on a set, score it against the model, write it if
    it is not worse (what :class:`Teacher` runs in its child process; see the module notes
    for the folds, the fair comparison and the criterion).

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
        data = load_image_set(folder, labels=labels, verify=False)
    X, Y = data.windows(window), data.targets
    groups = data.groups
    protocol, folds = _folds(X, Y, groups, n_splits, random_state)
    pred_c = np.empty(Y.shape, dtype=object)
    pred_b = np.empty(Y.shape, dtype=object)
    scored = np.ones(n_rows, dtype=bool)
    dist, err = np.empty(n_rows), np.empty(n_rows)
    new = np.arange(n_rows) >= trained_rows  # rows the current model never saw
    if new.any():
        pred_b[new] = current.predict(X[new])  # out of sample: as the model is
    for train, test in folds:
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
    accepted = score_c >= score_b - tolerance
    reason = (f"candidate {score_c:.3f} {'>=' if accepted else '<'} current {score_b:.3f}"
              + (f" - tolerance {tolerance:g}" if tolerance else "")
              + f" ({protocol} {len(folds)}-fold on {int(scored.sum())} of {n_rows} rows)")
    model_file = cal_file = None
    final = None
    if accepted:
        final = clone(current).fit(X, Y)
        cal = calibration_from_values(final, dist, err, quantile=quantile, slack=slack)
        cal_file = calibration_path(out_path)
        teach = {"set": str(folder.resolve()), "rows": n_rows,
                 "set_checksum": data_checksum(X, Y), "protocol": protocol,
                 "n_splits": len(folds), "score": score_c, "score_current": score_b,
                 "trained_rows_current": trained_rows, "from_model": str(model_path),
                 "from_model_key": model_key(current)}
        cal.save(cal_file)
        save_model(final, out_path, window=window, data_checksum=teach["set_checksum"],
                   extra={"teach": teach})
        model_file, cal_file = str(out_path), str(cal_file)
    classes = [str(c) for c in (final if final is not None else current).channel_names_
               if not str(c).startswith("stability:")]
    return RefitResult(accepted, model_file, cal_file, n_rows, trained_rows, score_c, score_b,
                       protocol, len(folds), classes, time.perf_counter() - start, reason)


def _watch_parent(parent_pid):
    def watch():
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)  # the parent is gone: nobody will swap to what this refit makes

    threading.Thread(target=watch, daemon=True, name="vplnet-teach-parent").start()


def _refit_child(job, conn):
    """The child process: one numba and one BLAS thread, a lower priority; the result (or
    the error) goes back through ``conn``."""
    try:
        _watch_parent(job.pop("parent_pid"))
        with contextlib.suppress(OSError):
            os.nice(job.pop("nice"))
        numba.set_num_threads(1)
        with threadpool_limits(limits=1):
            result = refit_on_set(**job)
        conn.send({"ok": True, "result": result.to_dict()})
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which logs it
        conn.send({"ok": False, "error": f"{type(exc).__name__}: {exc}",
                   "traceback": traceback.format_exc()})
    finally:
        conn.close()


class Teacher:
    """Label frames of the running loop into a set; refit in the background; hand the loop
    a model that is not worse.

    Parameters
    ----------
    model_path : str or path
        The running model's file.  Its window must be the set's (``appender.window``).
    appender : SetAppender
        The set the labels go to (open; the caller closes it).
    every : int, default 20
        Start a refit after this many new windows (0: only when asked,
        :meth:`request_refit`).
    trained_rows : int, optional
        The set's first rows the running model was trained on.  Default: the ``rows`` of
        the model file's ``extra["teach"]`` when it was taught on this very set, else 0 (a
        model trained elsewhere; its predictions on the set are then out of sample).
    n_splits, tolerance, random_state, quantile, slack
        Of :func:`refit_on_set`.
    log : callable, optional
        ``log(str)`` for what the teacher does (a refit started, accepted, refused,
        failed).
    nice : int, default 10
        The child's priority offset (``os.nice``).
    close_timeout_s : float, default 2.0
        :meth:`close` waits this long for a child it has told to end, then kills it.

    Notes
    -----
    The child is started with the ``spawn`` method (never ``fork``: the loop has threads),
    so the main module must be importable without side effects (``if __name__ ==
    "__main__":``), as for any ``multiprocessing`` program.
    """

    def __init__(self, model_path, appender, *, every=20, trained_rows=None, n_splits=5,
                 tolerance=0.0, random_state=0, quantile=0.99, slack=1.25, log=None,
                 nice=10, close_timeout_s=2.0):
        if not isinstance(appender, SetAppender):
            raise TypeError(f"appender={appender!r}; expected a vplnet.data.SetAppender")
        if isinstance(every, bool) or not isinstance(every, int) or every < 0:
            raise ValueError(f"every={every!r} should be an integer >= 0 (0: refit only "
                             "when asked)")
        if not (isinstance(tolerance, (int, float)) and 0 <= tolerance < 1):
            raise ValueError(f"tolerance={tolerance!r} should be in [0, 1)")
        self.model_path = Path(model_path)
        info = model_info(self.model_path)
        window = Window() if info.get("window") is None else Window.from_dict(info["window"])
        if window != appender.window:
            raise ValueError(f"model {self.model_path} cuts window {window.to_dict()}, but the "
                             f"set {appender.folder} holds window {appender.window.to_dict()}; "
                             "teach into a set of the model's own window")
        self.window = window
        self.appender = appender
        self.every = every
        self._options = {"n_splits": int(n_splits), "tolerance": float(tolerance),
                         "random_state": random_state, "quantile": float(quantile),
                         "slack": float(slack)}
        self._base_path = self.model_path
        self._log = log or (lambda msg: None)
        self._nice = int(nice)
        self.close_timeout_s = float(close_timeout_s)
        self.trained_rows = (self._trained_rows_of(info) if trained_rows is None
                             else int(trained_rows))
        if not 0 <= self.trained_rows <= appender.n_rows:
            raise ValueError(f"trained_rows={self.trained_rows} should be in 0..{appender.n_rows} "
                             f"(the rows of set {appender.folder})")
        self._lock = threading.Lock()
        self._last = None  # (image, index, t_ns, decision) of the frame the loop processed
        self._new = 0  # windows labelled since the last refit started
        self._asked = False
        self._proc = self._conn = None
        self._job = None
        self._started = None
        self._closed = False
        self.results = []  # every RefitResult, in order
        self.failures = []  # every failed refit's message
        self.labelled = 0

    def _trained_rows_of(self, info):
        teach = (info.get("extra") or {}).get("teach") or {}
        try:
            same = Path(teach.get("set", "")).resolve() == self.appender.folder.resolve()
            rows = int(teach.get("rows", 0))
        except (TypeError, ValueError, OSError):
            return 0
        return rows if same and 0 <= rows <= self.appender.n_rows else 0

    def log(self, msg):
        try:
            self._log(msg)
        except Exception:  # noqa: BLE001, S110 - a log that cannot be written stops nothing
            pass

    # -- the loop's thread -----------------------------------------------------------------
    def frame(self, frame, window, decision):
        """The frame the loop processed last (with its window and decision): what
        :meth:`label` labels.  Called by the loop for every processed frame."""
        with self._lock:
            self._last = (frame.image, frame.index, frame.t_ns, decision)

    def poll(self):
        """Start a refit when one is due; collect one that ended.  Never blocks.

        Returns
        -------
        RefitResult or None
            An *accepted* refit, to load (:meth:`load_swap`) while the robot is stopped;
            None otherwise (a refused or failed refit is logged and recorded in
            ``results`` / ``failures``).
        """
        if self._closed:
            return None
        if self._proc is not None:
            return self._collect()
        with self._lock:
            due = (self._asked or (self.every and self._new >= self.every))
            n_rows = self.appender.n_rows
            if due and n_rows > self.trained_rows:
                self._asked, self._new = False, 0
            else:
                return None
        self._start(n_rows)
        return None

    def _start(self, n_rows):
        out = teach_model_path(self._base_path, _next_number(self._base_path))
        job = {"model_path": str(self.model_path), "set_folder": str(self.appender.folder),
               "n_rows": n_rows, "out_path": str(out), "trained_rows": self.trained_rows,
               **self._options}
        ctx = multiprocessing.get_context("spawn")
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_refit_child, args=(
            {**job, "parent_pid": os.getpid(), "nice": self._nice}, send),
            name="vplnet-teach-refit", daemon=True)
        try:
            proc.start()
        except Exception as exc:  # noqa: BLE001 - teaching goes on with the old model
            recv.close()
            send.close()
            self._failed(f"the refit could not be started ({type(exc).__name__}: {exc})")
            return
        send.close()  # the child's end: EOF here once the child is gone
        self._proc, self._conn, self._job = proc, recv, job
        self._started = time.perf_counter()
        self.log(f"teach: refit on {n_rows} windows of {self.appender.folder} started "
                 f"(current model trained on {self.trained_rows} of them)")

    def _collect(self):
        msg = None
        try:
            if not self._conn.poll():
                if self._proc.is_alive():
                    return None
                msg = self._conn.recv() if self._conn.poll() else None
            else:
                msg = self._conn.recv()
        except (EOFError, OSError):
            msg = None
        proc, self._proc = self._proc, None
        self._conn.close()
        if msg is None:
            proc.join(1.0)
            self._failed(f"the refit process ended without a result (exit code "
                         f"{proc.exitcode})")
            return None
        proc.join(5.0)
        if not msg["ok"]:
            self._failed(f"the refit failed ({msg['error']})")
            return None
        result = RefitResult(**msg["result"])
        self.results.append(result)
        if not result.accepted:
            self.log(f"teach: refit not swapped in: {result.reason}")
            return None
        self.log(f"teach: refit accepted: {result.reason}; {result.model_path}")
        return result

    def _failed(self, message):
        self.failures.append(message)
        self.log(f"teach: {message}; teaching goes on with {self.model_path}")

    def load_swap(self, result):
        """Load an accepted refit's model and calibration with the normal loaders (which
        verify them) and make it the teacher's current model.

        Returns
        -------
        ModelSwap

        Raises
        ------
        ValueError
            The file does not load (:class:`~vplnet.io.ModelFileError`), its window is not
            the set's, or its calibration is another model's; the teacher keeps the old
            model.
        """
        model = load_model(result.model_path)
        info = model_info(result.model_path)
        window = Window() if info.get("window") is None else Window.from_dict(info["window"])
        if window != self.window:
            raise ValueError(f"{result.model_path}: window {window.to_dict()} is not the "
                             f"running model's {self.window.to_dict()}")
        cal = Calibration.load(result.calibration_path, model)
        previous = self.model_path
        self.model_path, self.trained_rows = Path(result.model_path), result.n_rows
        return ModelSwap(model, cal, result, {
            "model_file": result.model_path, "previous_model_file": str(previous),
            "rows": result.n_rows, "score": result.score_candidate,
            "previous_score": result.score_current, "protocol": result.protocol,
            "n_splits": result.n_splits, "refit_s": result.seconds})

    # -- any thread ------------------------------------------------------------------------
    def label(self, *, gesture="", object="", stability=""):
        """Append the frame the loop processed last to the set, with these labels.

        Safe from any thread (a web button's).  The labels are checked by the set
        (:meth:`~vplnet.data.SetAppender.append`).

        Returns
        -------
        AppendedRow

        Raises
        ------
        LookupError
            No frame processed yet.
        ValueError
            Bad labels (naming them), or the teacher is closed.
        """
        with self._lock:
            last = self._last
        if self._closed:
            raise ValueError("the teacher is closed")
        if last is None:
            raise LookupError("no frame to label yet: the loop has processed none")
        image, index, _, _ = last
        row = self.appender.append(image, gesture=gesture, object=object,
                                   stability=stability)
        with self._lock:
            self._new += 1
            self.labelled += 1
        self.log(f"teach: frame {index} labelled "
                 f"{'gesture:' + row.gesture if row.gesture else 'object:' + row.object}"
                 f"{' ' + row.stability if row.stability else ''} -> {row.file}")
        return row

    def request_refit(self):
        """Ask for a refit at the next :meth:`poll` (safe from any thread); one already
        running is not interrupted (this one follows it)."""
        with self._lock:
            self._asked = True

    def status(self):
        """What the teacher is doing, as plain values (safe from any thread; for a view):
        ``set``, ``rows``, ``frame_index`` (the frame :meth:`label` would label, None before
        the first), ``labelled``, ``new_since_refit``, ``every``, ``refitting``,
        ``model_file``, ``trained_rows``, ``refits``, ``failures`` and ``last`` (the last
        :class:`RefitResult` as a dict, or None)."""
        with self._lock:
            last = self.results[-1] if self.results else None
            return {"set": str(self.appender.folder), "rows": self.appender.n_rows,
                    "frame_index": None if self._last is None else int(self._last[1]),
                    "labelled": self.labelled, "new_since_refit": self._new,
                    "every": self.every, "refitting": self._proc is not None,
                    "model_file": str(self.model_path), "trained_rows": self.trained_rows,
                    "refits": len(self.results), "failures": len(self.failures),
                    "last": None if last is None else last.to_dict()}

    @property
    def refitting(self):
        """Whether a refit process is running."""
        return self._proc is not None

    # -- the end ---------------------------------------------------------------------------
    def close(self):
        """End a running refit (killed after ``close_timeout_s``); idempotent.  The set is
        not closed (its owner does that)."""
        self._closed = True
        proc, self._proc = self._proc, None
        if proc is None:
            return
        with contextlib.suppress(Exception):
            proc.terminate()
            proc.join(self.close_timeout_s)
        if proc.is_alive():
            with contextlib.suppress(Exception):
                proc.kill()
                proc.join(self.close_timeout_s)
        with contextlib.suppress(Exception):
            self._conn.close()

    def wait(self, timeout_s):
        """Block until a running refit ends (or ``timeout_s``); for scripts and tests --
        the loop polls instead.  Returns whether none is running any more."""
        proc = self._proc
        if proc is None:
            return True
        proc.join(timeout_s)
        return not proc.is_alive()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
