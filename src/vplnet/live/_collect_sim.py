"""The simulated palm camera for ``vplnet collect --source sim``: :class:`CollectSimSource`.

Kept apart from :mod:`vplnet.live._collect` so that the collection loop does not import the
simulator (``vplnet.live`` stays importable without it).
"""

from __future__ import annotations

import time

import numpy as np

from vplnet.sim import GESTURE_HEIGHT, GESTURES, INSTRUCTORS, OBJECTS

from ._collect import BACKGROUND, split_label
from ._sources import FrameSource

__all__ = ["CollectSimSource"]


class CollectSimSource(FrameSource):
    """The simulated palm camera for collecting: the scene shows the class being pressed.

    While ``shown()`` names a gesture of the simulator (left, right, come, away, up, down),
    the instructor's hand shows it under the camera (one of the five instructors, a new
    random variation every ``vary_every`` frames); an object of the simulator (cube, bolt,
    bar, nut, rhomb) lies on the table under the camera (a new position and turn every
    ``vary_every`` frames); anything else -- nothing pressed, the background class
    ``gesture:none``, or a class the simulator has no model of -- shows the empty table.
    The simulator cannot show a grip, so an object's stability is only the label the
    person chooses.

    Each frame says what it shows (:attr:`Frame.shows <vplnet.live.Frame>`): the class
    rendered in it, ``"gesture:none"`` for the empty table.  ``shown()`` is asked once per
    frame, before the frame is rendered, so a press is shown from the next frame rendered
    after it on (and the collector captures only frames whose ``shows`` is the held
    class).

    Parameters
    ----------
    scene : vplnet.sim.HandCameraScene
    shown : callable, optional
        ``shown() -> label or None`` (:meth:`Collector.showing`); may be set later as the
        attribute ``shown``.  None: always the empty table.
    vary_every : int, default 6
    seed : int, default 0
    max_frames : int, optional

    fps : float, optional
        Deliver at most this many frames a second, as a camera would (``vplnet live
        --teach --source sim``); None: as fast as they are asked for (a collection run is
        paced by :class:`Collector`'s ``max_fps``).

    Frames are stamped with ``time.perf_counter_ns()``.
    """

    name = "simulated hand camera"

    def __init__(self, scene, *, shown=None, vary_every=6, seed=0, max_frames=None,
                 fps=None):
        if fps is not None and not (isinstance(fps, (int, float)) and not isinstance(fps, bool)
                                    and fps > 0):
            raise ValueError(f"fps={fps!r} should be a number > 0 (or None)")
        super().__init__()
        self.period = None if fps is None else 1.0 / float(fps)
        self._due = None
        self.scene = scene
        self.shown = shown
        self.vary_every = int(vary_every)
        self.rng = np.random.default_rng(seed)
        self.max_frames = max_frames
        self._k = 0
        self._showing = ()  # (label, frame of its last variation)

    @staticmethod
    def known(label):
        """Whether the simulator can show ``label``: a gesture or part it has a model of,
        or the background ``gesture:none`` (the empty table).  Anything else shows the
        empty table, so nothing is captured for it."""
        task, name = split_label(label)
        return (label == BACKGROUND or (task == "gesture" and name in GESTURES)
                or (task == "object" and name in OBJECTS))

    def _shows(self):
        """What the frame just rendered shows: its class, ``"gesture:none"`` for the
        empty table."""
        return (self._showing[0] or BACKGROUND) if self._showing else None

    def _open(self):
        self._empty()

    def _empty(self):
        self.scene.reset()
        self.scene.set_base(0.0, 0.0, GESTURE_HEIGHT, 0.0)
        self._showing = (None, self._k)

    def _read(self):
        if self.period is not None:
            now = time.perf_counter()
            self._due = now if self._due is None else self._due + self.period
            if self._due > now:
                time.sleep(self._due - now)
            else:
                self._due = now  # late: no burst to catch up
        if self.max_frames is not None and self._k >= self.max_frames:
            self.end_reason = f"{self.name}: {self.max_frames} frames"
            return None
        label = self.shown() if self.shown is not None else None
        if label is None or label == BACKGROUND or not self.known(label):
            label = None
        last, since = self._showing
        if label != last or (label is not None and self._k - since >= self.vary_every):
            self._show(label)
        self._k += 1
        return self.scene.render()

    def _show(self, label):
        if label is None:
            self._empty()
            return
        task, name = split_label(label)
        scene, rng = self.scene, self.rng
        scene.reset()
        if task == "gesture":
            scene.show_gesture(name, rng, instructor=int(rng.integers(len(INSTRUCTORS))))
        else:
            scene.place_object(name, float(0.01 + rng.uniform(-0.01, 0.01)),
                               float(0.02 + rng.uniform(-0.01, 0.01)),
                               float(rng.uniform(0.0, 180.0)))
            scene.set_base(0.0, 0.0, 0.2, 0.0)
            scene.step(0.05)
        self._showing = (label, self._k)
