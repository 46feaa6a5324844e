"""Collecting a labelled image set from a camera: :class:`Collector` (``vplnet collect``).

The loop reads a source, cuts every frame with the set's window (what a model trained on
the set will see), shows both in a :class:`~vplnet.live.LiveView` (``update_frame``: the
frame with the processing rectangle, and the window) and, while a class button of the view
is held, appends every ``every``-th frame to the set with that label
(:class:`~vplnet.data.SetAppender`: one PNG and one ``labels.csv`` row per capture, each
durable before the next).

**What a press records.**  Only frames that show the class.  Where the source knows what
each frame shows (:attr:`Frame.shows <vplnet.live.Frame>`: the simulated instructor of
:class:`~vplnet.live._collect_sim.CollectSimSource`), the first capture of a press is the
first frame whose ``shows`` is the held class -- never the empty table rendered before the
instructor showed it -- and a frame rendered after the press that shows something else
(a class the simulator has no model of) ends the hold with a status line, nothing recorded.
At any other source (a camera, a video, a topic), where a person needs a moment to show
what they pressed, the first capture is the first frame read ``settle`` seconds (default
0.3; 0: the frame after the press) or more after the press; the status line says the
hold is settling, then what each capture saved.  After the first capture, every
``every``-th frame while the button is held: a hold over ``F`` frames after its first
capture records ``1 + (F - 1) // every`` windows.  A click -- press and release before the
first capture, even quicker than a frame -- records exactly one window, the first one a
hold would have recorded (its class stays shown by the simulated instructor until then);
pressing the same class again before that frame makes it a hold again.

**One class at a time.**  A press while another class is held, or while another click
still waits for its window, is refused (a status line says so; the frames would carry two
labels): its :meth:`Collector.on_input` returns False, so the view does not hold that
button (its POST is answered 409).  A hold records one label: an object's stability is the
one selected in the view's second row *when the button was pressed* (the view selects the
row's first entry at the start, so an object capture always carries one; a set whose
earlier object rows carry none refuses it, which is shown as a status line and ends that
hold).  Gesture captures never carry a stability.

**The background class** ``gesture:none`` (:data:`BACKGROUND`: the empty table or scene,
nothing shown) is a class like any other in the set and the model;
:class:`~vplnet.live.Decider` treats the gesture ``none`` as idle, so a model that knows
it keeps the robot still when nothing is shown.  ``vplnet collect`` offers it unless
``--no-background``.

**Counts** (on the class buttons): the set's rows per class, earlier sessions included;
the status line says what the last capture was.  The run ends at the source's end, after
``max_frames`` frames, or on Ctrl-C / SIGTERM / SIGHUP (inside
:func:`~vplnet.live._signals.stop_on_signals`: :class:`KeyboardInterrupt` ends
:meth:`Collector.run` with ``stats.interrupted``); the source is always closed.  A killed
process loses at most the capture being written (see :class:`~vplnet.data.SetAppender`).

:class:`~vplnet.live._collect_sim.CollectSimSource` is the simulated hand camera for
collecting (``vplnet collect --source sim``): the simulated instructor shows what is
pressed.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from vplnet.data import SetAppender, load_image_set

from ._sources import FrameSource
from ._view import Controls

__all__ = ["BACKGROUND", "DEFAULT_SETTLE_S", "CollectError", "CollectStats", "Collector",
           "background_warning", "split_label"]

BACKGROUND = "gesture:none"
"""The background class: the empty table or scene, nothing shown (idle for ``Decider``)."""

DEFAULT_SETTLE_S = 0.3
"""Seconds from a press to its first capture at a source that does not say what its frames
show (a camera): the time a person takes to show what they pressed."""


class CollectError(RuntimeError):
    """A collection run that cannot go on (a frame the set's window does not fit)."""


@dataclass
class CollectStats:
    """What a :meth:`Collector.run` did.

    Attributes
    ----------
    frames : int
        Frames read from the source.
    captures : dict of str to int
        Windows appended this run, per class (``"gesture:left"``).
    refused : list of str
        Why presses were refused (one entry each, in order).
    end_reason : str
        Why the run ended, in words.
    interrupted : bool
        Ended by Ctrl-C or a signal (``signal``: its name, e.g. ``"SIGTERM"``).
    """

    frames: int = 0
    captures: dict = field(default_factory=dict)
    refused: list = field(default_factory=list)
    end_reason: str = ""
    interrupted: bool = False
    signal: str | None = None

    @property
    def n_captures(self):
        return sum(self.captures.values())

    def summary(self):
        per = ", ".join(f"{k} {v}" for k, v in self.captures.items() if v)
        return (f"{self.frames} frames, {self.n_captures} windows captured"
                + (f" ({per})" if per else ""))


def background_warning(gestures, what, *, how=None):
    """The one line that says ``what`` (a set, a model) has no background class
    :data:`BACKGROUND` among its ``gestures`` (labels, ``"left"``), why it matters and how
    to collect one (``how``: the words after "collect one", a default naming ``vplnet
    collect``); None when it has one."""
    if "none" in {str(g) for g in gestures}:
        return None
    how = how or background_how("SET")
    return (f"{what} has no background class {BACKGROUND} (the empty table or scene, nothing "
            "shown): a model without it takes an empty view for one of its classes, and the "
            f"robot may move while nothing is shown; collect one {how}")


def background_how(out):
    """How to collect the background class into the set ``out``, in words."""
    return (f"with 'vplnet collect --source ... --out {out} --classes {BACKGROUND},...' "
            "while nothing is shown (collect offers it unless --no-background)")


def split_label(label):
    """``"gesture:left"`` -> ``("gesture", "left")``."""
    task, _, name = str(label).partition(":")
    return task, name


def class_counts(appender, classes):
    """The windows per class (``"gesture:left"``, ``"object:cube"``) the set of
    ``appender`` holds, earlier sessions included: the counts on the buttons."""
    held = (load_image_set(appender.folder, verify=False).class_counts()
            if appender.n_rows else {})
    return {c: held.get(split_label(c)[0], {}).get(split_label(c)[1], 0) for c in classes}


@dataclass
class _Hold:
    """A press being recorded (the collector's lock guards it)."""

    label: str
    stability: str
    pressed: float  # the collector's clock at the press (s)
    frame: int  # frames read before the press
    released: bool = False  # a click: released before its first capture
    since: int | None = None  # frames since its last capture; None before the first
    said: bool = False  # its waiting status line shown


class Collector:
    """The collection loop: source -> window -> view; held class -> the set.

    Parameters
    ----------
    source : FrameSource
    appender : SetAppender
        The set to append to (its ``window`` cuts the frames; its ``classes`` are the
        buttons).  The caller opens and closes it.
    every : int, default 5
        While a class is held, every ``every``-th frame is captured after the first
        capture.
    settle : float, default 0.3
        Seconds from a press to its first capture at a source whose frames do not say what
        they show (a camera; see the module's notes); 0: the frame after the press.  A
        source that says what each frame shows (the simulator) is captured on the frames
        that show the class instead.
    max_frames : int, optional
        End after this many frames.
    max_fps : float, optional
        Read at most this many frames a second (for a video, a folder or the simulator,
        which would otherwise be read as fast as they come); None: as the source delivers.
    log : callable, optional
        ``log(str)``: refused presses, failed captures (a capture that fails -- the set
        changed under it, a full disk, no file descriptor left -- ends its hold with a
        status line and this log line; the run goes on).
    clock : callable, optional
        ``clock() -> seconds``, monotonic, for the settle time (default
        :func:`time.perf_counter`; a test's fake clock).

    Attributes
    ----------
    controls : Controls
        The view's buttons: one per class of the set (``"gesture:left"``,
        ``"object:cube"``), and the stability row when there are object classes.
    stats : CollectStats
    counts : dict of str to int
        The set's windows per class (earlier sessions included).

    Notes
    -----
    :meth:`on_input` is the view's callback (``LiveView(controls=collector.controls,
    on_input=collector.on_input)``), called on the view's thread; it only records the
    event.  The captures are written by :meth:`run`'s thread.  Without a view,
    :meth:`on_input` may be called directly (a test, another front end).
    """

    def __init__(self, source, appender, *, every=5, settle=DEFAULT_SETTLE_S, max_frames=None,
                 max_fps=None, log=None, clock=None):
        if not isinstance(source, FrameSource):
            raise TypeError(f"source: a {type(source).__name__}; expected a "
                            "vplnet.live.FrameSource")
        if not isinstance(appender, SetAppender):
            raise TypeError(f"appender: a {type(appender).__name__}; expected a "
                            "vplnet.data.SetAppender")
        if appender.classes is None:
            raise ValueError("appender: open the SetAppender with classes= (the buttons)")
        for name, v, lo in (("every", every, 1), ("max_frames", max_frames, 1)):
            if v is None and name == "max_frames":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name}={v!r} should be an integer >= {lo}")
        if max_fps is not None and not (isinstance(max_fps, (int, float))
                                        and not isinstance(max_fps, bool) and max_fps > 0):
            raise ValueError(f"max_fps={max_fps!r} should be a number > 0 (or None)")
        if not (isinstance(settle, (int, float)) and not isinstance(settle, bool)
                and 0 <= settle < float("inf")):
            raise ValueError(f"settle={settle!r} should be a number of seconds >= 0")
        self.source, self.appender = source, appender
        self.window = appender.window
        self.every, self.max_frames = int(every), max_frames
        self.settle = float(settle)
        self.max_fps = None if max_fps is None else float(max_fps)
        self.log = log
        self._clock = time.perf_counter if clock is None else clock
        cls = appender.classes
        self.classes = [f"gesture:{g}" for g in cls["gesture"]] + \
                       [f"object:{o}" for o in cls["object"]]
        self.stability = list(cls["stability"]) if cls["object"] else []
        self.controls = Controls(self.classes, stability=self.stability)
        self.stats = CollectStats(captures={c: 0 for c in self.classes})
        self.counts = class_counts(appender, self.classes)
        self.view = None
        self._lock = threading.Lock()
        self._hold = None  # the press being recorded (_Hold) or None
        self._selected = self.stability[0] if self.stability else ""
        self._status = ""

    @property
    def source_shows(self):
        """Whether the source says what each frame shows (``Frame.shows``; the simulator):
        captures follow it, not the settle time."""
        return type(self.source)._shows is not FrameSource._shows

    # -- the view's side (any thread) ------------------------------------------------------
    def on_input(self, action, label):
        """A press, release or stability choice (the :class:`Controls` callback).

        Returns False for a press refused while another class is held or a click of
        another class still waits for its window (the view then does not hold it: see
        :class:`Controls`), None otherwise."""
        why = None
        with self._lock:
            h = self._hold
            if action == "stability":
                self._selected = label
            elif action == "press":
                if h is not None and h.label == label:
                    h.released = False  # pressed again before its click's window: a hold
                elif h is not None:
                    why = (f"{label} not recorded: "
                           + (f"{h.label} waits for its window" if h.released else
                              f"release {h.label} first") + " (one class at a time)")
                    self.stats.refused.append(why)
                else:
                    self._hold = _Hold(label, self._selected if label.startswith("object:")
                                       else "", self._clock(), self.stats.frames)
            elif action == "release" and h is not None and h.label == label:
                if h.since is None:  # its first capture has not come yet: a click
                    h.released = True
                else:
                    self._hold = None
        if why is not None:
            self._say(why, warn=True)
            return False
        return None

    def showing(self):
        """The class held now (or clicked and not yet captured), or None: what
        :class:`~vplnet.live._collect_sim.CollectSimSource` shows."""
        with self._lock:
            return None if self._hold is None else self._hold.label

    def _say(self, text, *, warn=False):
        self._status = text
        if self.view is not None:
            self.view.set_status_text(text)
        if warn and self.log is not None:
            self.log(text)

    # -- the loop ---------------------------------------------------------------------------
    def run(self, view=None):
        """Read the source to its end (or ``max_frames``, or Ctrl-C); returns the stats.

        ``view``: a :class:`LiveView` made with :attr:`controls` and :meth:`on_input`
        (entered by the caller), or None.
        """
        self.view = view
        if view is not None:
            view.set_counts(self.counts)
        first = ("the first frame that shows it" if self.source_shows else
                 "the frame after the press" if self.settle == 0 else
                 f"the first frame {self.settle:g} s after the press (time to show it)")
        self._say(f"hold a class button (or its key) to record: {first}, then "
                  f"{_every(self.every)} while held; {self.appender.n_rows} windows in "
                  f"{self.appender.folder}")
        period = None if self.max_fps is None else 1.0 / self.max_fps
        next_t = time.perf_counter()
        try:
            with self.source:
                for frame in self.source:
                    self.stats.frames += 1
                    self._frame(frame)
                    if self.max_frames is not None and self.stats.frames >= self.max_frames:
                        self.stats.end_reason = f"max_frames={self.max_frames} reached"
                        break
                    if period is not None:
                        next_t += period
                        rest = next_t - time.perf_counter()
                        if rest > 0:
                            time.sleep(rest)
                        else:
                            next_t = time.perf_counter()
                else:
                    self.stats.end_reason = self.source.end_reason or "the source ended"
        except KeyboardInterrupt as exc:
            self.stats.interrupted = True
            self.stats.signal = getattr(exc, "signame", "SIGINT")
            self.stats.end_reason = f"interrupted ({self.stats.signal})"
        return self.stats

    def _frame(self, frame):
        image = frame.image
        try:
            win = self.window.apply(image)
            H, W = np.shape(image)[:2]
            x0, y0, x1, y1 = self.window.crop_box(H, W)
        except ValueError as exc:
            raise CollectError(f"{self.source.name}: frame {frame.index}: "
                               f"{str(exc).rstrip('.')} (the set's window: "
                               f"{self.window.to_dict()})") from None
        if self.view is not None:
            self.view.update_frame(image, window=win, rect=(x0, y0, x1 - x0, y1 - y0))
        todo = say = None
        warn = False
        shows = getattr(frame, "shows", None)
        with self._lock:
            h = self._hold
            if h is not None:
                if shows is not None:  # the source says what the frame shows
                    ready = shows == h.label
                    if not ready and self.stats.frames >= h.frame + 2:
                        # rendered after the press, and not showing it: it cannot be shown
                        self._hold = None
                        say = (f"{h.label} not recorded: the frames of the {self.source.name} "
                               f"show {shows}, not {h.label}")
                        self.stats.refused.append(say)
                        warn = True
                    elif not ready and not h.said:
                        h.said = True
                        say = f"{h.label}: waiting for a frame that shows it"
                else:
                    ready = self._clock() - h.pressed >= self.settle
                    if not ready and not h.said:
                        h.said = True
                        say = (f"{h.label}: settling -- the first window {self.settle:g} s "
                               f"after the press, then {_every(self.every)} while held")
                if ready and self._hold is h:
                    if h.since is None or h.since + 1 >= self.every:
                        todo, h.since = (h.label, h.stability), 0
                    else:
                        h.since += 1
                    if h.released:  # a click: its one window
                        self._hold = None
        if say is not None:
            self._say(say, warn=warn)
        if todo is not None:
            self._capture(image, *todo, frame.stamp_ns)

    def _capture(self, image, label, stability, stamp):
        task, name = split_label(label)
        try:
            row = self.appender.append(image, stamp=stamp, stability=stability,
                                       **{task: name})
        except (ValueError, OSError) as exc:
            # refused (a bad frame, the set changed under it) or the disk or the process
            # refused a write (full, out of file descriptors): this hold cannot be
            # recorded; end it, say so, and go on with the run
            with self._lock:
                if self._hold is not None and self._hold.label == label:
                    self._hold = None
            why = f"{label} not recorded: {exc}"
            if isinstance(exc, OSError) and not exc.filename \
                    and str(self.appender.folder) not in why:
                why += f" (writing to the set {self.appender.folder})"
            self.stats.refused.append(why)
            self._say(why, warn=True)
            return
        self.stats.captures[label] += 1
        self.counts[label] += 1
        if self.view is not None:
            self.view.set_counts(self.counts)
        self._say(f"saved {self.stats.captures[label]} windows of {label}"
                  + (f" ({stability})" if stability else "")
                  + f" this session -> {row.file}; {self.appender.n_rows} windows in the set")


def _every(n):
    """``"every frame"``, ``"every 2nd frame"``, ``"every 5th frame"``."""
    if n == 1:
        return "every frame"
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"every {n}{suffix} frame"
