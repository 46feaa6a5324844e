"""The teaching controls of ``vplnet live --teach``: the view's buttons label the live frames.

:class:`TeachControls` joins a :class:`~vplnet.live.Teacher` to a :class:`~vplnet.live.LiveView`:

* one button (and key) per class -- the model's gesture and object classes and those to be
  taught -- and, with object classes, the stability row;
* a **click** labels the frame the loop processed last (also one the model got wrong or
  rejected: "this was *left*"), at once, from the view's thread
  (:meth:`Teacher.label <vplnet.live.Teacher.label>` is safe there);
* **holding** a button goes on labelling every ``hold_every``-th processed frame while it
  is held (from the loop's thread, after the frame's command has left);
* the **refit** button asks for a refit now (:meth:`Teacher.request_refit`); the teacher
  also starts one after every ``every`` new windows;
* the counts per class (the set's rows, earlier sessions included) and a status line (what
  was labelled, a refit running, the last refit's scores and whether it was swapped in).

With ``--source sim`` the simulated instructor shows the class being held (as in
``vplnet collect``): :meth:`showing` is what :class:`CollectSimSource` asks.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from vplnet.data import SetAppender, parse_class_list

from ._collect import class_counts, split_label
from ._teach import Teacher
from ._view import Controls

__all__ = ["TeachControls", "open_teaching"]

_STATUS_EVERY_S = 0.5


def open_teaching(model_path, model, set_folder, *, window, extra_classes=(), every=20,
                  hold_every=5, trained_rows=None, log=None):
    """Everything a teaching run needs, opened: the set, the :class:`Teacher`, the buttons.

    Parameters
    ----------
    model_path : str or path
        The running model's file (taught models are written beside it).
    model : HandCameraClassifier
        The running model (its ``channel_names_`` give the buttons).
    set_folder : str or path
        The set the labels go to: created, or continued (:class:`~vplnet.data.SetAppender`;
        its window must be ``window``).
    window : Window
        The model's window.
    extra_classes : iterable of str
        Classes to teach beside the model's gesture and object classes (``"gesture:up"``).
    every, trained_rows, log
        Of :class:`Teacher`.
    hold_every
        Of :class:`TeachControls`.

    Returns
    -------
    TeachControls
        Its ``teacher`` and ``teacher.appender`` are open: :meth:`TeachControls.close`
        closes both.

    Raises
    ------
    ValueError
        A bad class (``extra_classes: ...``), a folder that is no set or holds another
        window (``set_folder: ...``), a bad ``every`` or ``hold_every``.
    """
    names = list(model.channel_names_)
    own = [c for c in names if c.split(":", 1)[0] in ("gesture", "object")]
    classes = list(dict.fromkeys(own + [str(c).strip() for c in extra_classes
                                        if str(c).strip()]))
    stability = [c.split(":", 1)[1] for c in names if c.startswith("stability:")]
    try:
        parsed = parse_class_list(classes + [f"stability:{s}" for s in stability])
    except ValueError as exc:
        raise ValueError(f"extra_classes: {exc}") from None
    if not parsed["object"]:
        stability = []
    elif not stability:
        stability = list(parsed["stability"])
    folder = Path(set_folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"set_folder: {folder} is not a folder")
    if not folder.parent.is_dir():
        raise ValueError(f"set_folder: the folder {folder.parent} does not exist")
    try:
        appender = SetAppender(folder, window=window, classes=parsed)
    except ValueError as exc:
        raise ValueError(f"set_folder: {exc}") from None
    teacher = None
    try:
        teacher = Teacher(model_path, appender, every=every, trained_rows=trained_rows,
                          log=log)
        return TeachControls(teacher, classes, stability=stability, hold_every=hold_every,
                             log=log)
    except BaseException:
        if teacher is not None:
            teacher.close()  # its refit worker, started and warming up
        appender.close()
        raise


class TeachControls:
    """The buttons of a teaching run and what they do (see the module).

    Parameters
    ----------
    teacher : Teacher
    classes : list of str
        The class buttons (``"gesture:left"``, ``"object:cube"``); each must be a class the
        teacher's set accepts.
    stability : list of str, default ()
        The stability row (with object classes): the stability an object label carries.
    hold_every : int, default 5
        While a button is held, every ``hold_every``-th processed frame is labelled.
    log : callable, optional

    Attributes
    ----------
    controls : Controls
        For ``LiveView(controls=..., on_input=teach.on_input)``.
    counts : dict of str to int
    labelled : int
        Frames labelled in this run.
    """

    def __init__(self, teacher, classes, *, stability=(), hold_every=5, log=None):
        if isinstance(hold_every, bool) or not isinstance(hold_every, int) or hold_every < 1:
            raise ValueError(f"hold_every={hold_every!r} should be an integer >= 1")
        self.teacher = teacher
        self.controls = Controls(list(classes), stability=list(stability), buttons=["refit"])
        self.hold_every = hold_every
        self._log = log
        self.counts = class_counts(teacher.appender, self.controls.classes)
        self.labelled = 0
        self.view = None
        self._lock = threading.Lock()
        self._held = None  # (label, stability, processed frames since its last label)
        self._stability = self.controls.stability[0] if self.controls.stability else ""
        self._status_t = 0.0
        self._said = ""

    def close(self):
        """End a running refit and close the set (idempotent)."""
        try:
            self.teacher.close()
        finally:
            self.teacher.appender.close()

    def attach(self, view):
        """Show the counts and the first status line on ``view`` (entered)."""
        self.view = view
        view.set_counts(self.counts)
        self._say(f"click a class to label the frame shown (hold: every "
                  f"{self.hold_every}th frame); refit after every {self.teacher.every} new "
                  f"windows or on 'refit'; {self.teacher.appender.n_rows} windows in "
                  f"{self.teacher.appender.folder}")

    def log(self, msg):
        if self._log is not None:
            try:
                self._log(msg)
            except Exception:  # noqa: BLE001, S110 - a log that cannot be written stops nothing
                pass

    def _say(self, text):
        self._said = text
        if self.view is not None:
            self.view.set_status_text(text)

    # -- the view's thread -----------------------------------------------------------------
    def on_input(self, action, label):
        """The view's callback: label on a press, stop on a release, refit on 'refit'."""
        if action == "stability":
            with self._lock:
                self._stability = label
        elif action == "button" and label == "refit":
            self.teacher.request_refit()
            self._say("refit asked for: it starts with the next frame")
        elif action == "press":
            stab = self._stability if label.startswith("object:") else ""
            with self._lock:
                self._held = (label, stab, 0)
            self._label(label, stab)
        elif action == "release":
            with self._lock:
                if self._held is not None and self._held[0] == label:
                    self._held = None

    def showing(self):
        """The class held now, or None (what the simulated instructor shows)."""
        with self._lock:
            return None if self._held is None else self._held[0]

    def _label(self, label, stability):
        task, name = split_label(label)
        try:
            row = self.teacher.label(stability=stability, **{task: name})
        except LookupError:
            self._say(f"{label}: no frame to label yet")
            return
        except ValueError as exc:
            with self._lock:
                self._held = None
            self._say(f"{label} not labelled: {exc}")
            self.log(f"teach: {label} not labelled: {exc}")
            return
        with self._lock:
            self.labelled += 1
            self.counts[label] = self.counts.get(label, 0) + 1
            counts = dict(self.counts)
        if self.view is not None:
            self.view.set_counts(counts)
        self._say(f"labelled {label}{' (' + stability + ')' if stability else ''} -> "
                  f"{row.file}; {self.teacher.appender.n_rows} windows in the set")

    # -- the loop's thread -----------------------------------------------------------------
    def on_frame(self, loop, frame, decision):
        """``LiveLoop(on_frame=...)``: label while held; refresh the status line.  Never
        ends the run (returns False)."""
        todo = None
        with self._lock:
            if self._held is not None:
                label, stab, since = self._held
                since += 1
                if since >= self.hold_every:
                    todo, since = (label, stab), 0
                self._held = (label, stab, since)
        if todo is not None:
            self._label(*todo)
        now = time.monotonic()
        if now - self._status_t >= _STATUS_EVERY_S:
            self._status_t = now
            self._refresh_status(loop)
        return False

    def _refresh_status(self, loop):
        s = self.teacher.status()
        if s["refitting"] and s.get("worker") == "warming up":
            self._say(f"refit of {s['rows']} windows asked for: it starts when the refit "
                      "worker has warmed up (compiling its kernels once, in the background)")
        elif s["refitting"]:
            self._say(f"refit running on {s['rows']} windows ({s['labelled']} labelled in "
                      f"this run); the robot is stopped while a model is swapped in")
        elif s["last"] is not None and s["refits"]:
            last = s["last"]
            verdict = ("swapped in" if last.get("accepted") else "kept the old model")
            self._say(f"last refit: candidate {last.get('score_candidate', 0):.3f} vs current "
                      f"{last.get('score_current', 0):.3f} -> {verdict}; model "
                      f"{s['model_file']}; {loop.stats.swaps} swaps")
