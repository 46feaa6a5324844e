"""Teaching while running, the loop's side: label frames into a set, start refits, swap.

``vplnet live MODEL --teach SET``: the buttons of the live view label the frame the loop
processed last (also one the model got wrong or rejected), which is appended to ``SET``
(:class:`~vplnet.data.SetAppender`).  After every ``every`` new windows, or when asked, the
:class:`Teacher` starts a **refit** in a separate process -- the set's rows so far, a
candidate fitted and scored against the running model on the same folds, written beside it
when it is not worse (:func:`~vplnet.live.refit_on_set`; the folds, the fair comparison and
the criterion are described in :mod:`vplnet.live._refit`).

The refit's fair comparison needs the set's rows the running model was trained on
(``trained_rows``).  Unless told, the teacher works it out when it starts: a model it taught
records them (``extra["teach"]``, for this very set); else a model whose stored data
checksum (``vplnet train SET``) is that of the whole set, as it is now, was trained on all
its rows; else none (a model trained elsewhere; or on this set before rows were appended:
the checksum covers the whole set, so an appended row makes it differ, and the model's
predictions on its own training rows then count as out of sample -- in its favour, so a
candidate is only swapped in more reluctantly, never more readily).

The refits run in one worker process, started with the teacher (``spawn``, one thread,
niced), which first warms up -- rehearses a refit on synthetic windows, compiling the numba
kernels a refit runs (:mod:`vplnet.live._refit`) -- so that the first refit, and every
other, compiles nothing at the press; it then serves refit after refit.  A worker that dies
is replaced at the next refit (which then loads its kernels itself).

The loop polls (:meth:`Teacher.poll`, never blocking: it only reads what the worker has
already sent, and learns that a worker is gone without waiting for it to exit -- a worker
still exiting is reaped at a later poll) and, for an accepted refit, stops the robot, then
logs the refit, loads the file with the normal loader (:func:`~vplnet.io.load_model`, which
verifies it) and swaps (:meth:`LiveLoop.swap_model <vplnet.live.LiveLoop.swap_model>`;
:meth:`Teacher.load_swap`).  A refit that fails -- an exception in the child, the child
killed, a refit that runs past ``refit_timeout_s`` (its worker is then killed and the next
refit starts another) -- is logged in one line and teaching goes on with the old model.

Threading: :meth:`Teacher.label`, :meth:`Teacher.request_refit` and :meth:`Teacher.status`
may be called from any thread (a web server's); :meth:`Teacher.frame`, :meth:`Teacher.poll`
and :meth:`Teacher.load_swap` from the loop's thread; :meth:`Teacher.close` once, at the end
(it ends the worker, a running refit with it, within ``close_timeout_s``).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from vplnet.data import SetAppender, Window, data_checksum, load_image_set
from vplnet.io import load_model, model_info

from ._decision import Calibration
from ._refit import RefitResult, _next_number, _refit_worker, teach_model_path

__all__ = ["ModelSwap", "Teacher"]

#: How long a worker whose pipe closed may take to exit before its refit is reported
#: failed without its exit code (and the worker killed): polls meanwhile never wait for it.
_EXIT_GRACE_S = 5.0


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
        The set's first rows the running model was trained on.  Default: worked out from
        the model file, in this order: the ``rows`` of its ``extra["teach"]`` when it was
        taught on this very set; all the set's rows when its stored ``data_checksum``
        (``vplnet train SET``) is that of the whole set as it is now (the set must be
        unchanged since: after one appended row it is not); else 0 (a model trained
        elsewhere; its predictions on the set are then out of sample).  What was found
        is logged.
    n_splits, tolerance, random_state, quantile, slack
        Of :func:`~vplnet.live.refit_on_set`.
    log : callable, optional
        ``log(str)`` for what the teacher does (a refit started, accepted, refused,
        failed).
    nice : int, default 10
        The child's priority offset (``os.nice``).
    close_timeout_s : float, default 2.0
        :meth:`close` waits this long for a child it has told to end, then kills it.
    refit_timeout_s : float or None, default 600.0
        A refit still running this many seconds after the worker could start it (the job
        sent, and the worker's warm-up done) is killed with its worker (said in one line;
        the next refit starts another worker).  The default is about six times the
        slowest refit measured (5,000 windows on a busy 2-core machine, 96 s warm, 127 s
        without a warm-up: docs/benchmarks.md) -- a refit is a set's rows read back and
        eleven fits, so one that runs ten minutes is stuck (a set file that never ends,
        a hung disk) rather than slow.  None: no limit.
    warm_up : bool or int, default True
        Start the refit worker now and let it warm up: rehearse a refit of ``appender.n_rows
        + every`` windows (``every`` 0: + 20; an int: of that many) on synthetic ones,
        compiling the numba kernels a refit of that size runs, so that the first refit
        compiles nothing; the worker's report is ``warm_up_report`` (logged).  False (or
        0): the worker is started by the first refit, which then compiles (or loads from
        numba's cache) what it runs.

    Attributes
    ----------
    trained_rows : int
        The set's first rows the current model was trained on.
    trained_rows_from : str
        How they were found: ``"given"`` (the ``trained_rows`` argument), ``"teach
        metadata"``, ``"data checksum"``, ``"none"`` (0: neither), ``"refit"`` (after a
        swap, :meth:`load_swap`: the rows of the accepted refit).
    model_path : Path
        The current model's file.
    results : list of RefitResult
        Every refit's result, in order.
    failures : list of str
        Every failed refit's message.
    warm_up_report : dict or None
        The worker's warm-up, once it has reported (:meth:`poll` and :meth:`wait_ready`
        receive it): ``ok``, ``seconds``, ``error`` and ``jit`` -- what numba compiled and
        loaded from its cache meanwhile (:meth:`JitActivity.summary
        <vplnet.nets._warmup.JitActivity.summary>`).  Each refit's own is ``RefitResult.jit``.

    Raises
    ------
    TypeError
        ``appender`` is not a :class:`~vplnet.data.SetAppender`.
    ValueError
        A bad ``every``, ``tolerance``, ``trained_rows`` or ``refit_timeout_s``; a set of
        another window than the model's; a set that cannot be read for the data checksum
        comparison.

    Notes
    -----
    The worker is started with the ``spawn`` method (never ``fork``: the loop has threads),
    so the main module must be importable without side effects (``if __name__ ==
    "__main__":``), as for any ``multiprocessing`` program.
    """

    def __init__(self, model_path, appender, *, every=20, trained_rows=None, n_splits=5,
                 tolerance=0.0, random_state=0, quantile=0.99, slack=1.25, log=None,
                 nice=10, close_timeout_s=2.0, refit_timeout_s=600.0, warm_up=True):
        if not isinstance(appender, SetAppender):
            raise TypeError(f"appender={appender!r}; expected a vplnet.data.SetAppender")
        if isinstance(every, bool) or not isinstance(every, int) or every < 0:
            raise ValueError(f"every={every!r} should be an integer >= 0 (0: refit only "
                             "when asked)")
        if not (isinstance(tolerance, (int, float)) and 0 <= tolerance < 1):
            raise ValueError(f"tolerance={tolerance!r} should be in [0, 1)")
        if refit_timeout_s is not None and (
                isinstance(refit_timeout_s, bool)
                or not isinstance(refit_timeout_s, (int, float))
                or not 0 < refit_timeout_s < float("inf")):
            raise ValueError(f"refit_timeout_s={refit_timeout_s!r} should be a number of "
                             "seconds > 0 (or None: no limit)")
        self.refit_timeout_s = None if refit_timeout_s is None else float(refit_timeout_s)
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
        if trained_rows is None:
            self.trained_rows, self.trained_rows_from = self._find_trained_rows(info)
        else:
            self.trained_rows, self.trained_rows_from = int(trained_rows), "given"
        if not 0 <= self.trained_rows <= appender.n_rows:
            raise ValueError(f"trained_rows={self.trained_rows} should be in 0..{appender.n_rows} "
                             f"(the rows of set {appender.folder})")
        self._lock = threading.Lock()
        self._last = None  # (image, index, t_ns, decision) of the frame the loop processed
        self._new = 0  # windows labelled since the last refit started
        self._asked = False
        self._proc = self._conn = None  # the refit worker and our end of its pipe
        self._job = None  # the job sent to it, until its answer is collected
        self._answer = None  # the job's answer, received, not yet collected by poll()
        self._started = None
        self._closed = False
        self.results = []  # every RefitResult, in order
        self.failures = []  # every failed refit's message
        self.labelled = 0
        self.warm_up_report = None  # the worker's warm-up report, once it has sent it
        self._lost_proc = None  # a worker found gone (its pipe closed), maybe still exiting
        self._lost_t = None
        self._reaping = []  # workers killed or gone, not yet reaped (never waited for)
        self._rehearsing = False  # the worker has not reported its warm-up yet
        self._clock = None  # when the job's refit could start (for refit_timeout_s)
        self._deferred_logs = []  # an accepted refit's lines: logged after the robot's stop
        self._spawned = None
        self._job_rows = 0
        if isinstance(warm_up, bool) or warm_up is None:
            rehearse = (appender.n_rows + (every or 20)) if warm_up else 0
        elif isinstance(warm_up, int) and warm_up >= 0:
            rehearse = warm_up
        else:
            raise ValueError(f"warm_up={warm_up!r} should be True, False or a number of "
                             "windows >= 0")
        if rehearse:
            n = int(rehearse)
            self._spawn(rehearse={"model_path": str(self.model_path), "n_rows": n,
                                  "trained_rows": min(self.trained_rows, n),
                                  "n_splits": self._options["n_splits"],
                                  "random_state": self._options["random_state"],
                                  "quantile": self._options["quantile"],
                                  "slack": self._options["slack"]})

    def _find_trained_rows(self, info):
        """``(rows, how)``: the set's first rows the model of ``info`` was trained on, and
        how that was found (see ``trained_rows``), logged."""
        n, folder = self.appender.n_rows, self.appender.folder
        teach = (info.get("extra") or {}).get("teach") or {}
        if teach:
            try:
                same = Path(teach.get("set", "")).resolve() == folder.resolve()
                rows = int(teach.get("rows", 0))
            except (TypeError, ValueError, OSError):
                same = False
            if same and 0 <= rows <= n:
                self.log(f"teach: MODEL was taught on the first {rows} windows of {folder} "
                         "(its teach metadata)")
                return rows, "teach metadata"
        stored = info.get("data_checksum")
        if not stored:
            self.log(f"teach: MODEL records no data checksum: its predictions on {folder} "
                     "count as out of sample")
            return 0, "none"
        if n == 0:
            self.log(f"teach: {folder} is empty: MODEL was trained on none of its windows")
            return 0, "none"
        try:
            data = load_image_set(folder)
        except ValueError as exc:
            raise ValueError(f"the set {folder} cannot be read to compare it with MODEL's "
                             f"data checksum: {exc}") from None
        if data_checksum(data.windows(self.window), data.targets) == stored:
            self.log(f"teach: MODEL was trained on the {n} windows of {folder} (its data "
                     "checksum is the set's)")
            return n, "data checksum"
        self.log(f"teach: MODEL was not trained on {folder} (its data checksum differs): its "
                 "predictions on the set count as out of sample")
        return 0, "none"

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
            ``results`` / ``failures``).  An accepted refit's own lines are logged by
            :meth:`load_swap` (after the loop has stopped the robot: a log can wait on its
            terminal), or by the next poll.
        """
        if self._closed:
            return None
        self._flush_logs()
        self._reap()
        self._pump()
        if self._job is not None:
            got = self._collect()
            if got is None and self._job is not None:
                self._check_timeout()
            return got
        with self._lock:
            due = (self._asked or (self.every and self._new >= self.every))
            n_rows = self.appender.n_rows
            if due and n_rows > self.trained_rows:
                self._asked, self._new = False, 0
            else:
                return None
        self._start(n_rows)
        return None

    def _spawn(self, rehearse=None):
        """Start the refit worker (``spawn``; warming up first with ``rehearse``).  Returns
        whether it started; a failure is logged."""
        ctx = multiprocessing.get_context("spawn")
        ours, theirs = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=_refit_worker, args=(
            {"parent_pid": os.getpid(), "nice": self._nice, "rehearse": rehearse}, theirs),
            name="vplnet-teach-refit", daemon=True)
        try:
            proc.start()
        except Exception as exc:  # noqa: BLE001 - teaching goes on with the old model
            ours.close()
            theirs.close()
            self.log(f"teach: the refit worker could not be started ({type(exc).__name__}: "
                     f"{exc})")
            return False
        theirs.close()  # the worker's end: EOF here once it is gone
        self._proc, self._conn, self._spawned = proc, ours, time.perf_counter()
        self._rehearsing = rehearse is not None
        if rehearse is not None:
            self.log(f"teach: refit worker started; it warms up on {rehearse['n_rows']} "
                     "synthetic windows of the model's configuration (the first refit then "
                     "compiles nothing)")
        return True

    def _pump(self, timeout_s=0.0):
        """Receive what the worker sent (its warm-up report, the job's answer) without
        blocking (or up to ``timeout_s`` for the first message); notice a worker gone."""
        conn = self._conn
        if conn is None:
            return
        try:
            while conn.poll(timeout_s):
                timeout_s = 0.0
                msg = conn.recv()
                if msg.get("kind") == "ready":
                    self._ready(msg)
                elif self._job is not None:
                    self._answer = msg
        except (EOFError, OSError):
            self._lost()
            return
        if self._proc is not None and not self._proc.is_alive():
            with contextlib.suppress(EOFError, OSError):
                while conn.poll():  # what it sent before it ended
                    msg = conn.recv()
                    if msg.get("kind") == "ready":
                        self._ready(msg)
                    elif self._job is not None:
                        self._answer = msg
            self._lost()

    def _ready(self, msg):
        self._rehearsing = False
        if self._job is not None and self._clock is None:
            self._clock = time.perf_counter()  # the worker starts the job now
        jit = msg.get("jit") or {}
        seconds = float(msg.get("seconds", 0.0))
        self.warm_up_report = {"ok": bool(msg.get("ok")), "seconds": seconds, "jit": jit,
                               "error": msg.get("error")}
        what = (f"numba: {jit.get('compiled', 0)} kernels compiled in "
                f"{jit.get('compile_s', 0.0):.1f} s, {jit.get('from_cache', 0)} loaded from "
                "its cache")
        if msg.get("ok"):
            self.log(f"teach: refit worker warmed up in {seconds:.1f} s ({what})")
        else:
            self.log(f"teach: the refit worker's warm-up failed ({msg.get('error')}; {what}); "
                     "it serves refits all the same, the first compiling what is left")

    def _lost(self):
        """The worker is gone (killed, crashed, its pipe closed): forget it, never waiting
        for it (one still exiting is reaped at a later poll); a job in flight fails in
        :meth:`_collect`, the next refit starts another worker."""
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        self._rehearsing = False
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()
        if proc is not None:
            self._lost_proc, self._lost_t = proc, time.perf_counter()
            self._reaping.append(proc)
            code = proc.exitcode  # (a poll, WNOHANG: None while it is still exiting)
            if self._job is None and not self._closed:
                self.log("teach: the refit worker ended ("
                         + (f"exit code {code}" if code is not None else "its pipe closed")
                         + "); the next refit starts another")

    def _reap(self):
        """Reap the workers that have exited since (never waiting)."""
        for proc in list(self._reaping):
            with contextlib.suppress(Exception):
                if proc.is_alive():  # (a poll, WNOHANG: reaps one that has exited)
                    continue
            self._reaping.remove(proc)

    def _check_timeout(self):
        """Kill a refit that has run past ``refit_timeout_s`` (its worker with it)."""
        limit, clock = self.refit_timeout_s, self._clock
        if limit is None or clock is None or time.perf_counter() - clock <= limit:
            return
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        self._rehearsing = False
        if proc is not None:
            with contextlib.suppress(Exception):
                proc.kill()  # SIGKILL; reaped at a later poll, never waited for here
            self._reaping.append(proc)
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()
        self._job = self._answer = self._clock = None
        self._failed(f"the refit on {self._job_rows} windows ran past refit_timeout_s="
                     f"{limit:g} s and was killed with its worker (the next refit starts "
                     "another)")

    def _flush_logs(self):
        logs, self._deferred_logs = self._deferred_logs, []
        for msg in logs:
            self.log(msg)

    def _start(self, n_rows):
        out = teach_model_path(self._base_path, _next_number(self._base_path))
        job = {"model_path": str(self.model_path), "set_folder": str(self.appender.folder),
               "n_rows": n_rows, "out_path": str(out), "trained_rows": self.trained_rows,
               **self._options}
        if self._proc is None and not self._spawn():
            self._failed("the refit could not be started (no refit worker)")
            return
        try:
            self._conn.send(job)
        except (OSError, ValueError) as exc:
            self._lost()
            self._failed(f"the refit could not be started ({type(exc).__name__}: {exc})")
            return
        self._job, self._answer, self._job_rows = job, None, n_rows
        self._started = time.perf_counter()
        # the timeout runs from when the worker can start the job: now, or once warmed up
        self._clock = None if self._rehearsing else self._started
        self.log(f"teach: refit on {n_rows} windows of {self.appender.folder} started "
                 f"(current model trained on {self.trained_rows} of them)")

    def _collect(self):
        msg = self._answer
        if msg is None:
            if self._proc is not None:
                return None  # still running
            lost = self._lost_proc
            code = None if lost is None else lost.exitcode  # (WNOHANG)
            if code is None and lost is not None:
                if time.perf_counter() - self._lost_t < _EXIT_GRACE_S:
                    return None  # its pipe closed, it is still exiting: its code later
                with contextlib.suppress(Exception):
                    lost.kill()
            self._job = self._clock = None
            self._failed("the refit process ended without a result ("
                         + (f"exit code {code}" if code is not None else
                            f"still running {_EXIT_GRACE_S:g} s after it closed its pipe; "
                            "killed") + ")")
            return None
        self._job = self._answer = self._clock = None
        if not msg["ok"]:
            self._failed(f"the refit failed ({msg['error']})")
            return None
        result = RefitResult(**msg["result"])
        self.results.append(result)
        jit = result.jit or {}
        lines = []
        if jit.get("loaded"):
            names = ", ".join(k.rsplit(".", 1)[-1] for k in jit.get("kernels_loaded", []))
            lines.append(f"teach: the refit needed {jit['loaded']} numba kernels its worker "
                         f"did not hold yet ({jit.get('compiled', 0)} compiled in "
                         f"{jit.get('compile_s', 0):.1f} s, the rest from numba's cache): "
                         f"{names}")
        if not result.accepted:
            for line in lines:
                self.log(line)
            self.log(f"teach: refit not swapped in: {result.reason}")
            return None
        # logged once the loop has stopped the robot (load_swap), or at the next poll
        lines.append(f"teach: refit accepted: {result.reason}; {result.model_path}")
        self._deferred_logs.extend(lines)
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
        self._flush_logs()  # the refit's own lines, now that the loop has stopped the robot
        model = load_model(result.model_path)
        info = model_info(result.model_path)
        window = Window() if info.get("window") is None else Window.from_dict(info["window"])
        if window != self.window:
            raise ValueError(f"{result.model_path}: window {window.to_dict()} is not the "
                             f"running model's {self.window.to_dict()}")
        cal = Calibration.load(result.calibration_path, model)
        previous = self.model_path
        self.model_path, self.trained_rows = Path(result.model_path), result.n_rows
        self.trained_rows_from = "refit"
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
            Bad labels (naming them), the teacher is closed, or the disk refused the
            capture (full, read-only: naming the file, ``SET/labels.csv`` or the PNG; the
            set is as it was and a later label may succeed).
        """
        with self._lock:
            last = self._last
        if self._closed:
            raise ValueError("the teacher is closed")
        if last is None:
            raise LookupError("no frame to label yet: the loop has processed none")
        image, index, _, _ = last
        try:
            row = self.appender.append(image, gesture=gesture, object=object,
                                       stability=stability)
        except OSError as exc:  # a full disk: this capture is refused, teaching goes on
            raise ValueError(str(exc)) from None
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
        ``model_file``, ``trained_rows``, ``refits``, ``failures``, ``last`` (the last
        :class:`RefitResult` as a dict, or None) and ``worker`` (``"warming up"``,
        ``"ready"`` or ``"none"``: not started, or gone)."""
        with self._lock:
            last = self.results[-1] if self.results else None
            return {"set": str(self.appender.folder), "rows": self.appender.n_rows,
                    "frame_index": None if self._last is None else int(self._last[1]),
                    "labelled": self.labelled, "new_since_refit": self._new,
                    "every": self.every, "refitting": self._job is not None,
                    "worker": ("none" if self._proc is None else "ready"
                               if self.warm_up_report is not None else "warming up"),
                    "model_file": str(self.model_path), "trained_rows": self.trained_rows,
                    "refits": len(self.results), "failures": len(self.failures),
                    "last": None if last is None else last.to_dict()}

    @property
    def refitting(self):
        """Whether a refit is running (asked of the worker, its result not yet collected by
        :meth:`poll`)."""
        return self._job is not None

    # -- the end ---------------------------------------------------------------------------
    def close(self):
        """End the refit worker -- a running refit with it (killed after
        ``close_timeout_s``); idempotent.  The set is not closed (its owner does that)."""
        self._closed = True
        self._flush_logs()
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        for gone in self._reaping:  # workers killed or gone, not yet reaped
            with contextlib.suppress(Exception):
                gone.kill()
                gone.join(self.close_timeout_s)
        self._reaping = []
        if proc is None:
            return
        with contextlib.suppress(Exception):
            conn.send(None)  # an idle worker ends at once
        with contextlib.suppress(Exception):
            proc.join(0.05 if self._job is None else 0)
        if proc.is_alive():
            with contextlib.suppress(Exception):
                proc.terminate()
                proc.join(self.close_timeout_s)
        if proc.is_alive():
            with contextlib.suppress(Exception):
                proc.kill()
                proc.join(self.close_timeout_s)
        with contextlib.suppress(Exception):
            conn.close()

    def wait(self, timeout_s):
        """Block until a running refit ends (or ``timeout_s``); for scripts and tests --
        the loop polls instead.  Returns whether none is running any more (its result, if
        any, is then collected by the next :meth:`poll`)."""
        deadline = time.monotonic() + timeout_s
        while self._job is not None and self._answer is None and self._proc is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._pump(min(left, 0.5))
        return True

    def wait_ready(self, timeout_s):
        """Block until the refit worker has warmed up (or ``timeout_s``); for scripts,
        tests and benchmarks.  Returns the warm-up report (``warm_up_report``) or None."""
        deadline = time.monotonic() + timeout_s
        while self.warm_up_report is None and self._proc is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self._pump(min(left, 0.5))
        return self.warm_up_report

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
