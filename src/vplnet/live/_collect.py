"""Collecting a labelled image set from a camera: :class:`Collector` (``vplnet collect``).

The loop reads a source, cuts every frame with the set's window (what a model trained on
the set will see), shows both in a :class:`~vplnet.live.LiveView` (``update_frame``: the
frame with the processing rectangle, and the window) and, while a class button of the view
is held, appends every ``every``-th frame to the set with that label
(:class:`~vplnet.data.SetAppender`: one PNG and one ``labels.csv`` row per capture, each
durable before the next).

**What a press records.**  The frame that comes *after* the press is captured (so a click,
press and release quicker than one frame, still records exactly one window), then, while
the button is held, every ``every``-th frame after it: a hold over ``F`` frames records
``1 + (F - 1) // every`` windows.  One class at a time: a press while another class is held
is refused (a status line says so; the frames would carry two labels): its
:meth:`Collector.on_input` returns False, so the view does not hold that button (its POST is
answered 409).  A hold records one label: an object's stability is the one selected in the
view's second row *when the button was pressed* (the view selects the row's first entry at
the start, so an object capture always carries one; a set whose earlier object rows carry
none refuses it, which is shown as a status line and ends that hold).  Gesture captures never carry a stability.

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

__all__ = ["CollectError", "CollectStats", "Collector", "split_label"]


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


class Collector:
    """The collection loop: source -> window -> view; held class -> the set.

    Parameters
    ----------
    source : FrameSource
    appender : SetAppender
        The set to append to (its ``window`` cuts the frames; its ``classes`` are the
        buttons).  The caller opens and closes it.
    every : int, default 5
        While a class is held, every ``every``-th frame is captured (after the first, which
        is the frame after the press).
    max_frames : int, optional
        End after this many frames.
    max_fps : float, optional
        Read at most this many frames a second (for a video, a folder or the simulator,
        which would otherwise be read as fast as they come); None: as the source delivers.
    log : callable, optional
        ``log(str)``: refused presses, failed captures.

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

    def __init__(self, source, appender, *, every=5, max_frames=None, max_fps=None,
                 log=None):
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
        self.source, self.appender = source, appender
        self.window = appender.window
        self.every, self.max_frames = int(every), max_frames
        self.max_fps = None if max_fps is None else float(max_fps)
        self.log = log
        cls = appender.classes
        self.classes = [f"gesture:{g}" for g in cls["gesture"]] + \
                       [f"object:{o}" for o in cls["object"]]
        self.stability = list(cls["stability"]) if cls["object"] else []
        self.controls = Controls(self.classes, stability=self.stability)
        self.stats = CollectStats(captures={c: 0 for c in self.classes})
        self.counts = class_counts(appender, self.classes)
        self.view = None
        self._lock = threading.Lock()
        self._held = None  # (label, stability, frames since its last capture or None)
        self._pending = []  # presses released before their frame came: (label, stability)
        self._selected = self.stability[0] if self.stability else ""
        self._status = ""


    # -- the view's side (any thread) ------------------------------------------------------
    def on_input(self, action, label):
        """A press, release or stability choice (the :class:`Controls` callback).

        Returns False for a press refused while another class is held (the view then
        does not hold it: see :class:`Controls`), None otherwise."""
        with self._lock:
            if action == "stability":
                self._selected = label
            elif action == "press":
                if self._held is not None:
                    why = (f"{label} not recorded: release {self._held[0]} first (one class "
                           "at a time)")
                    self.stats.refused.append(why)
                    self._say(why, warn=True)
                    return False
                self._held = (label, self._selected if label.startswith("object:") else "",
                              None)
            elif action == "release" and self._held is not None and self._held[0] == label:
                if self._held[2] is None:  # its first frame has not come yet
                    self._pending.append(self._held[:2])
                self._held = None

    def showing(self):
        """The class held now (or pressed and not yet captured), or None: what
        :class:`~vplnet.live._collect_sim.CollectSimSource` shows."""
        with self._lock:
            if self._pending:  # a click whose frame is the next one
                return self._pending[0][0]
            return self._held[0] if self._held is not None else None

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
        self._say(f"hold a class button (or its key) to record: the next frame, then "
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
        todo = []
        with self._lock:
            todo.extend(self._pending)
            self._pending.clear()
            if self._held is not None and not (todo and self._held[2] is None):
                # (a click's frame comes first: a press right after it waits a frame)
                label, stab, since = self._held
                if since is None or since + 1 >= self.every:
                    todo.append((label, stab))
                    since = 0
                else:
                    since += 1
                self._held = (label, stab, since)
        for label, stab in todo:
            self._capture(image, label, stab, frame.stamp_ns)

    def _capture(self, image, label, stability, stamp):
        task, name = split_label(label)
        try:
            row = self.appender.append(image, stamp=stamp, stability=stability,
                                       **{task: name})
        except ValueError as exc:
            with self._lock:  # this hold cannot be recorded: end it
                if self._held is not None and self._held[0] == label:
                    self._held = None
            why = f"{label} not recorded: {exc}"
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
