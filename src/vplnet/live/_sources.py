"""Frame sources: a camera, a video file, an image folder, recorded arrays (and the simulator).

Every source is a context manager and an iterator of :class:`Frame` (the image, a
monotonic timestamp in nanoseconds and a running index).  Iteration ends when the source
has no more frames; :attr:`FrameSource.end_reason` then says why, in words ("the video
ended after 120 frames", "the camera stopped delivering frames"), so a loop can stop
cleanly with a message.  The ROS sources (an image topic, a bag) are in
:mod:`vplnet.live._ros_source`, with :func:`~vplnet.live.open_source`, which makes any
source from a command-line spec.

Colour frames are delivered as RGB ``uint8`` arrays of shape ``(H, W, 3)`` (OpenCV's BGR is
converted); image files are read as :func:`~vplnet.data.load_image_set` reads them (Pillow,
``convert("L")``), so a model sees live exactly what it saw in training once the model's
:class:`~vplnet.data.Window` is applied.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import numpy as np

from vplnet.data import ImageReadError, read_grey_image

__all__ = ["ArraySource", "CameraSource", "Frame", "FolderSource", "FrameSource",
           "VideoSource"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".gif")


class Frame(NamedTuple):
    """One frame of a source.

    Attributes
    ----------
    image : ndarray
    t_ns : int
        When the frame was delivered: ``time.perf_counter_ns()``, the simulator's clock,
        or a bag's recorded stamp (:class:`~vplnet.live.McapSource`); decisions and
        commands use the gaps between frames' ``t_ns``.
    index : int
        A running index.
    stamp_ns : int or None
        Where the source is a live stream with its own time (a ROS topic): the camera's
        ``header.stamp`` in ns since the epoch (its receive time where the stamp is
        zero), from which the loop measures the frame's age; None otherwise.
    shows : str or None
        What the frame shows, where the source knows it (the simulated instructor of
        ``vplnet collect --source sim``: ``"gesture:left"``, ``"object:cube"``, or
        ``"gesture:none"`` for the empty table); None for a camera, a video, a topic.
        :class:`~vplnet.live.Collector` captures a held class only on frames that show it.
    """

    image: np.ndarray
    t_ns: int
    index: int
    stamp_ns: int | None = None
    shows: str | None = None


def _cv2():
    try:
        import cv2
    except ImportError:  # pragma: no cover - the live extra installs it
        raise ImportError(
            'camera and video sources need OpenCV; install it with pip install "vplnet[live]"'
        ) from None
    return cv2


@contextmanager
def _opencv_silenced(cv2):
    """OpenCV's own logging off for the block, its level restored after.

    Opening a camera that is not there makes OpenCV's backends print ``[ WARN ...]`` lines
    on stderr (V4L2's "can't open camera by index", FFmpeg's "should be configured with
    libavdevice") before vplnet can say "cannot open camera 0" in its one line; the level
    is process-wide, so the previous one is put back however the block ends.
    """
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    if log is None:  # an OpenCV without the logging module: nothing to silence
        yield
        return
    previous = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        log.setLogLevel(previous)


class FrameSource:
    """Base class: a context manager and an iterator of :class:`Frame`.

    Subclasses implement ``_open()``, ``_read()`` (the next image, or ``None`` at the end;
    they set ``end_reason`` then) and ``_close()``.

    Attributes
    ----------
    name : str
        What the source is, for messages.
    frames_read : int
        Frames delivered so far.
    end_reason : str or None
        Why the iteration ended; ``None`` while it runs.
    """

    name = "source"

    def __init__(self):
        self.frames_read = 0
        self.end_reason = None
        self._is_open = False

    def __enter__(self):
        if not self._is_open:
            self._open()
            self._is_open = True
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """Release the device or file (idempotent)."""
        if self._is_open:
            self._is_open = False
            self._close()

    def __iter__(self):
        if not self._is_open:
            self.__enter__()
        while True:
            image = self._read()
            if image is None:
                if self.end_reason is None:
                    self.end_reason = f"{self.name} ended after {self.frames_read} frames"
                return
            frame = Frame(image, self._timestamp(), self.frames_read, self._stamp(),
                          self._shows())
            self.frames_read += 1
            yield frame

    # -- to implement -----------------------------------------------------------------
    def _timestamp(self):
        """The frame's time stamp (ns): ``time.perf_counter_ns()``; the simulator's clock
        for :class:`~vplnet.live._sim.SimSource`."""
        return time.perf_counter_ns()

    def _stamp(self):
        """The frame's own stamp (ns since the epoch) where the source has one that is
        live (a ROS topic), else None."""
        return None

    def _shows(self):
        """What the image ``_read`` returned last shows (``"gesture:left"``), where the
        source knows it (the simulated instructor); None otherwise."""
        return None

    def _open(self):
        pass

    def _read(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _close(self):
        pass


class ArraySource(FrameSource):
    """Frames from a sequence of arrays (recorded sequences, tests, benchmarks).

    Parameters
    ----------
    frames : iterable of ndarray
        Delivered as they are (a malformed one is the loop's business, not the source's).
    name : str, default "recorded frames"
    """

    def __init__(self, frames, *, name="recorded frames"):
        super().__init__()
        self._frames = frames
        self._it = None
        self.name = name

    def _open(self):
        self._it = iter(self._frames)

    def _read(self):
        try:
            return next(self._it)
        except StopIteration:
            return None


class _OpenCVSource(FrameSource):
    def __init__(self):
        super().__init__()
        self._cap = None

    def _capture(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _open(self):
        cv2 = _cv2()
        with _opencv_silenced(cv2):  # vplnet's own message says what failed, in one line
            self._cap = self._capture()
            opened = self._cap.isOpened()
            if not opened:
                self._cap.release()
                self._cap = None
        if not opened:
            raise OSError(f"cannot open {self.name}")
        self._cvt = cv2.cvtColor
        self._bgr2rgb = cv2.COLOR_BGR2RGB

    def _read(self):
        ok, image = self._cap.read()
        if not ok or image is None:
            self.end_reason = self._end_message()
            return None
        if image.ndim == 3 and image.shape[2] == 3:
            image = self._cvt(image, self._bgr2rgb)
        return image

    def _end_message(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _close(self):
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class CameraSource(_OpenCVSource):
    """A camera through OpenCV's ``VideoCapture(index)``.

    Parameters
    ----------
    index : int
        The camera's device index (0 for the first).
    width, height : int, optional
        Ask the driver for this frame size.
    """

    def __init__(self, index=0, *, width=None, height=None):
        super().__init__()
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            raise ValueError(f"camera index={index!r} should be a non-negative integer")
        self.index = index
        self.width, self.height = width, height
        self.name = f"camera {index}"

    def _capture(self):
        cv2 = _cv2()
        cap = cv2.VideoCapture(self.index)
        if self.width:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        if self.height:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        return cap

    def _end_message(self):
        return f"{self.name} stopped delivering frames after {self.frames_read} frames"


class VideoSource(_OpenCVSource):
    """A video file through OpenCV.

    Parameters
    ----------
    path : str or path-like
    """

    def __init__(self, path):
        super().__init__()
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"video {self.path} does not exist or is not a file")
        self.name = f"video {self.path}"

    def _capture(self):
        return _cv2().VideoCapture(str(self.path))

    def _end_message(self):
        return f"{self.name} ended after {self.frames_read} frames"


class FolderSource(FrameSource):
    """The images of a folder, in file-name order, read as the image sets are read.

    Parameters
    ----------
    path : str or path-like
        A folder of image files (``.png``, ``.jpg``, ...); other files are ignored.
    """

    def __init__(self, path):
        super().__init__()
        self.path = Path(path)
        if not self.path.is_dir():
            raise FileNotFoundError(f"image folder {self.path} does not exist or is not a folder")
        self.files = sorted(p for p in self.path.iterdir()
                            if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise ValueError(f"image folder {self.path} has no image files "
                             f"(expected one of {', '.join(IMAGE_SUFFIXES)})")
        self.name = f"image folder {self.path}"
        self._i = 0

    def _read(self):
        # the image sets' reader: the same checks (regular files, bounds, 8 bit) and grey
        if self._i >= len(self.files):
            self.end_reason = f"{self.name}: all {len(self.files)} images shown"
            return None
        path = self.files[self._i]
        self._i += 1
        try:
            return read_grey_image(path)
        except ImageReadError as e:
            raise OSError(f"{self.name}: {e}") from None


class StampedReplay(FrameSource):
    """A replay of stamped frames (a bag's or a split recording's): the next frame of
    ``self._frames`` (an iterator of frames with ``image`` and ``stamp_ns``), at the
    recorded pace when ``self.realtime``, stamped with its recorded stamp.  A subclass sets
    ``_frames``, ``realtime`` and ``_first = None``, and says in :meth:`_all_shown` how the
    replay ended."""

    def _all_shown(self):
        return f"{self.name}: all {self.frames_read} frames shown"

    def _read(self):
        try:
            frame = next(self._frames)
        except StopIteration:
            self.end_reason = self._all_shown()
            return None
        except ValueError as exc:  # a bag found corrupt as it is read
            raise OSError(str(exc)) from None
        if self._first is None:
            self._first = (frame.stamp_ns, time.perf_counter_ns())
        elif self.realtime:
            due = self._first[1] + (frame.stamp_ns - self._first[0])
            wait = (due - time.perf_counter_ns()) / 1e9
            if wait > 0:
                time.sleep(wait)
        self._t_ns = frame.stamp_ns
        return frame.image

    def _timestamp(self):
        return self._t_ns

