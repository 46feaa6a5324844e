"""Every live run recorded: frames, windows, decisions, commands and status as a ROS 2 bag.

:class:`McapRecorder` writes ROS 2 messages (CDR, with their ``ros2msg`` definitions) into
an MCAP file with ``mcap_ros2``'s writer (the ``bag`` extra), so a recording opens in
Foxglove, plays with ``ros2 bag play`` and is read back by
:func:`~vplnet.data.read_bag_frames` and :class:`~vplnet.live.McapSource`.

Topics of a recording
    ``/vplnet/config`` (``std_msgs/msg/String``)
        Once, first: the run's configuration as JSON (``format``
        ``"vplnet-live-recording"``, ``version``, the topics, the window, the model's key
        and channels, the thresholds, the smoothing, the controller, the source and the
        robot, and what the caller adds: ``vplnet live`` adds the model file's sha256).
    ``/vplnet/camera/compressed`` (``sensor_msgs/msg/CompressedImage``)
        Every frame, lossless PNG by default (a replay sees the frames bit for bit), or
        JPEG at a chosen quality.  ``header.stamp`` is the frame's ``t_ns`` moved by one
        offset for the whole run onto the clock of the recording (ns since the epoch), so
        the gaps between stamps are the gaps the loop decided on.
    ``/vplnet/window`` (``sensor_msgs/msg/Image``, encoding ``32FC1``)
        The window as the model saw it (float32, row-major; exact), same stamp.
    ``/vplnet/decision`` (``std_msgs/msg/String``)
        Each frame's decision as JSON: ``index``, ``stamp_ns`` (the frame's stamp above),
        ``kind``, ``label``, ``stability``, ``margin``, ``distance``, ``error``
        (numbers, or null where not measured), ``recognised``, ``reason`` (why rejected,
        ``""`` if not), ``active`` (the smoothed scene, ``"gesture:left"`` or null),
        ``active_stability``, ``phase`` (``guide`` / ``judge`` / ``hold``), ``age_ms`` (the
        frame's age where the source has live stamps, else null) and ``latency_ms``
        (per stage).
    ``/vplnet/commands`` (``geometry_msgs/msg/TwistStamped``)
        Every twist the loop sent, stops (zero twists) included; ``header.frame_id`` is
        the twist's frame (``tool``), ``header.stamp`` the time it was sent.  Not the
        robot's own command topic: ``ros2 bag play`` of a recording moves no robot unless
        it is remapped on purpose.
    ``/vplnet/grasp`` (``std_msgs/msg/String``)
        Grasp and release actions as JSON (as :class:`~vplnet.live.RosRobot` sends them),
        with ``sent``.
    ``/vplnet/run_status`` (``std_msgs/msg/String``)
        Events as JSON, each with ``event`` and ``t_ns``: ``"link"`` (``connected``),
        ``"robot status"`` (``status``: the robot's last status message, when it
        changes), ``"command dropped"``, ``"dead-man stop"``, ``"end"`` (``end_reason``
        and the run's figures, :meth:`~vplnet.live.LoopStats.to_dict`).

How it is written
    The loop's thread only hands each message over: the frame (a copy), the window's
    bytes, the decision's fields; a writer thread (``vplnet-recorder``) encodes the frames
    (PNG or JPEG), serialises the messages (CDR, :mod:`vplnet.live._cdr`) and writes them
    with ``mcap``'s writer, in the order they were handed over, each with the log time of
    its hand-over.  The queue holds at most ``queue_size`` messages: a writer that falls
    behind holds the loop up (a recording misses nothing), and the time the loop waited is
    counted (:attr:`McapRecorder.stalls`, :attr:`McapRecorder.stalled_s`).

Crash safety
    The chunk in progress is closed and written to the file (not synced to the disk) when
    it holds ``chunk_bytes`` or is ``flush_s`` old (checked by the writer thread at least
    every ``flush_s``, also while no message comes); the configuration is written at once.
    A run killed mid-way (SIGKILL, a crash) leaves an MCAP file without its footer that
    :func:`~vplnet.data.read_bag_frames` reads up to the last complete chunk (with a
    :class:`~vplnet.data.TruncatedBagWarning`): at most ``flush_s`` seconds (or
    ``chunk_bytes``) of the run, and the messages still queued, are lost.  A power cut may
    lose what the operating system had not written yet.

Split recordings
    With ``max_bytes`` and / or ``max_duration_s`` (``vplnet live --record-max-size`` /
    ``--record-max-duration``, as ``ros2 bag record --max-bag-size`` / ``--max-bag-duration``)
    ``path`` is a new folder written as rosbag2 lays a bag out: ``RUN/RUN_0.mcap``,
    ``RUN_1.mcap``, ... and ``RUN/metadata.yaml`` (:mod:`vplnet.live._rosbag2`, rewritten at
    every new file, so a killed run's folder lists every file it began).  A new file starts
    before the frame that would take the file past ``max_bytes`` (the chunk in progress
    counted uncompressed, with room for the file's summary: a file stays under the limit
    unless one frame alone is larger) or once the file spans ``max_duration_s`` (log time);
    so a frame, its window and its decision stay in one file.  Every file is complete (its
    summary and footer written when the next begins), reads alone and starts with the run's
    configuration (repeated, as a latched topic would be); ``--source mcap:RUN`` replays them
    all in order.  The writer's index of a file is freed with it, so a split recording keeps
    the same memory however long it runs (one unsplit file keeps an index entry per chunk in
    memory until it is finished: about 440 bytes per chunk, measured with ``mcap`` 1.6 --
    at 30 frames/s of 640 x 480 PNG frames, two to four chunks a second, 40-150 MB a day).
A disk that runs low
    Before every split and as every chunk is written, the free space of the recording's disk
    is checked (``shutil.disk_usage``): under ``min_free_bytes`` (default
    :data:`MIN_FREE_BYTES`, 100 MB) the recording stops -- the file is finished (a
    ``"recording stopped"`` event is its last message), one line naming it goes to ``log``,
    :attr:`McapRecorder.stopped` says so, and every later hook call records nothing -- while
    the run goes on as without a recorder (the robot's safety is not the recording's).  A
    disk already under the margin refuses to start (``open`` raises ``OSError``).  A write
    that fails all the same (another process filled the disk) is a failing writer thread, as
    below.

Several runs, one recording
    ``start(config)`` may come again (the ``approach`` scenario runs one loop per episode
    into one recording): the configuration is recorded the first time; every later start
    is a ``"run"`` event on ``/vplnet/run_status`` (with ``run``, its number from 1, and
    ``config`` where it differs from the first), and the frames' stamps go on from the last
    one (a source's clock may begin again at 0), so the stamps of a recording only ever
    increase.

The hook in :class:`~vplnet.live.LiveLoop` (``recorder=``) is any object with the methods
``start(config)``, ``frame(frame, window)``, ``decision(decision, phase, age_ns)``,
``command(twist, sent, t_ns)``, ``action(message, sent)`` and ``status(event)``; the loop calls
them from its own thread (``command`` also from the dead-man watchdog's: they must be
thread-safe) after the command of a frame has left, never before.  A recorder that
raises ends the run as a failing thread does: the robot is stopped at once, no motion is
sent after it, and :meth:`~vplnet.live.LiveLoop.run` raises
:class:`~vplnet.live.LiveLoopError` naming the recorder.  When the writer thread of a
:class:`McapRecorder` fails (a full disk, say), its exception ends that thread -- which
the loop catches as it catches any failing thread, stopping the robot at once -- and every
later call of the hook raises :class:`RecorderError`.
"""

from __future__ import annotations

import errno
import json
import math
import numbers
import os
import queue
import shutil
import threading
import time
from pathlib import Path

import numpy as np

from vplnet._atomic import check_not_input
from vplnet._version import __version__
from vplnet.data import encode_compressed_image

from . import _cdr
from ._rosbag2 import write_metadata

__all__ = ["MIN_FREE_BYTES", "RECORDING_TOPICS", "McapRecorder", "RecorderError"]

_FORMAT = "vplnet-live-recording"
_VERSION = 1

#: What a recording holds: topic -> ROS 2 message type.
RECORDING_TOPICS = {
    "/vplnet/config": "std_msgs/msg/String",
    "/vplnet/camera/compressed": "sensor_msgs/msg/CompressedImage",
    "/vplnet/window": "sensor_msgs/msg/Image",
    "/vplnet/decision": "std_msgs/msg/String",
    "/vplnet/commands": "geometry_msgs/msg/TwistStamped",
    "/vplnet/grasp": "std_msgs/msg/String",
    "/vplnet/run_status": "std_msgs/msg/String",
}
CONFIG, FRAMES, WINDOW, DECISION, COMMANDS, GRASP, STATUS = RECORDING_TOPICS

_SEP = "=" * 80 + "\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
_MSGDEFS = {
    "std_msgs/msg/String": "string data\n",
    "sensor_msgs/msg/CompressedImage": (
        "std_msgs/Header header\nstring format\nuint8[] data\n"
        + _SEP + _HEADER + _SEP + _TIME),
    "sensor_msgs/msg/Image": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data\n" + _SEP + _HEADER + _SEP + _TIME),
    "geometry_msgs/msg/TwistStamped": (
        "std_msgs/Header header\ngeometry_msgs/Twist twist\n" + _SEP + _HEADER + _SEP + _TIME
        + _SEP + "MSG: geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\n"
        "geometry_msgs/Vector3 angular\n" + _SEP
        + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"),
}
_CLOSE_S = 30.0  # how long close() waits for the writer thread to drain its queue
#: The free space a recording leaves on its disk (bytes): under it, the recording stops.
MIN_FREE_BYTES = 100 * 10**6
_SUMMARY_BYTES = 16 * 1024  # room kept for a file's summary and footer (beside its chunks)


def _mb(n):
    return f"{n / 1e6:,.1f} MB"


class _File:
    """One file of a recording being written: its writer, channels and counts."""

    def __init__(self, path, fh, writer, schemas):
        self.path, self.fh, self.writer, self.schemas = path, fh, writer, schemas
        self.channels = {}
        self.topics = {}
        self.first = self.last = None
        self.messages = 0

    def count(self, topic, log_time):
        self.topics[topic] = self.topics.get(topic, 0) + 1
        self.messages += 1
        if self.first is None:
            self.first = log_time
        self.last = log_time if self.last is None else max(self.last, log_time)

    def info(self):
        """What metadata.yaml says of the file."""
        return {"path": self.path.name, "first_ns": self.first, "last_ns": self.last,
                "messages": self.messages, "topics": dict(self.topics)}


class RecorderError(RuntimeError):
    """The recorder's writer thread failed (its cause chained); the recording ends there."""


def _mcap_writer():
    try:
        from mcap.writer import CompressionType, Writer
    except ImportError:
        raise ImportError('recording a live run needs the mcap libraries; install them with '
                          'pip install "vplnet[bag]"') from None
    return Writer, CompressionType


def _json_value(v):
    """``v`` as plain JSON: numpy scalars as numbers, non-finite floats as null."""
    if isinstance(v, dict):
        return {str(k): _json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_value(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, numbers.Real):
        return float(v) if math.isfinite(v) else None
    if v is None or isinstance(v, str):
        return v
    return str(v)


def _eight_bit(image):
    """A frame as an (H, W) or (H, W, 3) uint8 image for the frames topic (the sources'
    frames are that already; others are converted as the view shows them), or None for
    one that is no image at all (a malformed frame the loop skipped)."""
    if not isinstance(image, np.ndarray) or image.size == 0 or image.dtype.kind not in "uif" \
            or not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (1, 3, 4))):
        return None
    a = image
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim == 3 and a.shape[2] == 4:
        a = a[:, :, :3]
    if a.dtype == np.uint16:
        a = ((a.astype(np.uint32) + 128) // 257).astype(np.uint8)
    elif a.dtype != np.uint8:
        a = (np.clip(a.astype(np.float64), 0, 1) * 255 + 0.5).astype(np.uint8)
    return np.ascontiguousarray(a)


def _positive_int(name, v):
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
        raise ValueError(f"{name}={v!r}; expected a positive integer")
    return int(v)


class McapRecorder:
    """A live run's recording: a ROS 2 bag (MCAP) written as the run goes.

    A context manager (the file is opened on enter, finished on exit); the hook of
    :class:`~vplnet.live.LiveLoop` (``recorder=``).  The topics and the JSON fields are
    in the module's documentation (:data:`RECORDING_TOPICS`), as is how it is written (a
    writer thread) and what a crash loses.

    Parameters
    ----------
    path : str or path-like
        The ``.mcap`` file to write.
    image_format : {"png", "jpeg"}, default "png"
        How frames are stored: ``"png"`` is lossless (a replay is exact), ``"jpeg"``
        smaller and lossy.
    jpeg_quality : int, default 90
        1 to 95, with ``image_format="jpeg"``.
    record_window : bool, default True
        Also store each window as the model saw it (``/vplnet/window``).
    overwrite : bool, default False
        Replace an existing file; without it, an existing ``path`` is refused.
    inputs : iterable of (str, path-like), optional
        What the run reads (the model, the source's bag or folder, ...): ``path`` must
        be none of them (:func:`vplnet._atomic.check_not_input`).
    config : dict, optional
        Added to the configuration recorded at the start (e.g. the model file's sha256).
    chunk_bytes : int, default 262144
        A chunk is closed and written once it holds this many bytes ...
    flush_s : float, default 0.5
        ... or is this many seconds old.
    compression : {"zstd", "lz4", "none"}, default "zstd"
        Of the chunks.
    queue_size : int, default 64
        Messages handed over and not yet written, at most (a frame is one message, its
        window another); a full queue holds the loop up.
    max_bytes : int, optional
        Split the recording (see the module): ``path`` is then a new folder, each file at
        most about this size.
    max_duration_s : float, optional
        Split the recording once a file spans this many seconds.
    min_free_bytes : int, default MIN_FREE_BYTES
        Stop recording (not the run) once the disk has less free.
    log : callable, optional
        ``log(str)``: the line that says the recording stopped.

    Raises
    ------
    ValueError
        A bad parameter; ``path`` an input of the run (``OutputOverlapError``).
    FileExistsError
        ``path`` exists and ``overwrite`` is False (also when it appears between the
        check and the opening).
    ImportError
        Without the ``bag`` extra (on enter).

    Attributes
    ----------
    messages : dict of str to int
        Messages written per topic.
    skipped : int
        Frames that were no image at all (malformed frames the loop skipped: not an array,
        a shape no image has); their decisions are recorded, the frames not.
    stalls : int
        Hand-overs that found the queue full and waited for the writer ...
    stalled_s : float
        ... and for how long in all (seconds).
    files : list of Path
        The recording's files, in order (``[path]`` unsplit).
    stopped : str or None
        Why the recording stopped before the run ended (a low disk), else None.
    """

    def __init__(self, path, *, image_format="png", jpeg_quality=90, record_window=True,
                 overwrite=False, inputs=(), config=None, chunk_bytes=256 * 1024,
                 flush_s=0.5, compression="zstd", queue_size=64, max_bytes=None,
                 max_duration_s=None, min_free_bytes=MIN_FREE_BYTES, log=None):
        if image_format not in ("png", "jpeg"):
            raise ValueError(f"image_format={image_format!r}; expected 'png' (lossless) or "
                             "'jpeg'")
        if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, numbers.Integral) \
                or not 1 <= jpeg_quality <= 95:
            raise ValueError(f"jpeg_quality={jpeg_quality!r}; expected an integer from 1 to 95")
        chunk_bytes = _positive_int("chunk_bytes", chunk_bytes)
        queue_size = _positive_int("queue_size", queue_size)
        if isinstance(flush_s, bool) or not isinstance(flush_s, numbers.Real) \
                or not flush_s > 0:
            raise ValueError(f"flush_s={flush_s!r}; expected a positive number of seconds")
        if compression not in ("zstd", "lz4", "none"):
            raise ValueError(f"compression={compression!r}; expected 'zstd', 'lz4' or 'none'")
        if config is not None and not isinstance(config, dict):
            raise ValueError(f"config={config!r}; expected a dict (added to the recorded "
                             "configuration)")
        if max_bytes is not None:
            max_bytes = _positive_int("max_bytes", max_bytes)
        if max_duration_s is not None and (
                isinstance(max_duration_s, bool) or not isinstance(max_duration_s, numbers.Real)
                or not 0 < max_duration_s < math.inf):
            raise ValueError(f"max_duration_s={max_duration_s!r}; expected a positive number "
                             "of seconds")
        if isinstance(min_free_bytes, bool) or not isinstance(min_free_bytes, numbers.Integral) \
                or min_free_bytes < 0:
            raise ValueError(f"min_free_bytes={min_free_bytes!r}; expected a number of bytes "
                             ">= 0")
        self.path = Path(path)
        self.image_format, self.jpeg_quality = image_format, int(jpeg_quality)
        self.record_window = bool(record_window)
        self.overwrite = bool(overwrite)
        self.extra_config = dict(config or {})
        self.chunk_bytes, self.flush_s = chunk_bytes, float(flush_s)
        self.compression = compression
        self.queue_size = queue_size
        self.max_bytes = max_bytes
        self.max_duration_s = None if max_duration_s is None else float(max_duration_s)
        self.min_free_bytes = int(min_free_bytes)
        self.split = max_bytes is not None or max_duration_s is not None
        self._log = log or (lambda msg: None)
        if self.split:
            if self.overwrite:
                raise ValueError(f"overwrite=True with max_bytes / max_duration_s: a split "
                                 f"recording is a new folder; {str(self.path)!r} is never "
                                 "written over")
            if self.path.suffix == ".mcap":
                raise ValueError(f"path={str(self.path)!r}: a split recording is a rosbag2 "
                                 f"folder, not an .mcap file; name the folder (e.g. "
                                 f"{str(self.path.with_suffix(''))!r}: "
                                 f"{self.path.stem}/{self.path.stem}_0.mcap, "
                                 f"{self.path.stem}_1.mcap, ..., metadata.yaml)")
            if self.path.exists() or self.path.is_symlink():
                raise FileExistsError(f"path={str(self.path)!r} exists; a split recording "
                                      "is written into a new folder: choose a new name")
        else:
            if self.path.is_dir():
                raise ValueError(f"path={str(self.path)!r} is a folder; expected an .mcap "
                                 "file to write")
            if (self.path.exists() or self.path.is_symlink()) and not self.overwrite:
                raise FileExistsError(f"path={str(self.path)!r} exists; choose a new file or "
                                      "pass overwrite=True")
        check_not_input(self.path, list(inputs), name="path")
        self.messages = {t: 0 for t in RECORDING_TOPICS}
        self.skipped = 0
        self.stalls, self.stalled_s = 0, 0.0
        self.runs = 0
        self.files = []  # every file of the recording, in order (one without a split)
        self.stopped = None  # why the recording stopped before the run ended (a low disk)
        self._lock = threading.RLock()  # the hand-over side: stamps, run count, queue
        self._open = False
        self._file = None  # the file being written (the writer thread's once started)
        self._done_files = []  # what metadata.yaml says of the files finished
        self._config_data = None  # the configuration's message, repeated in every file
        self._queue = None
        self._thread = None
        self._error = None
        self._error_text = None
        self._first_config = None
        self._offset = None
        self._last_stamp = None

    # -- file -----------------------------------------------------------------------------
    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def open(self):
        """Create the file (the folder and its first file, split), write the MCAP header
        and start the writer thread (idempotent).

        Raises
        ------
        OSError
            The disk has less than ``min_free_bytes`` free (nothing is created).
        FileExistsError
            ``path`` appeared since the recorder was made.
        """
        with self._lock:
            if self._open:
                return
            _mcap_writer()
            free = self._free_bytes()
            if free is not None and free < self.min_free_bytes:
                raise OSError(errno.ENOSPC, f"recorder {self.path}: {_mb(free)} free on its "
                              f"disk, under the {_mb(self.min_free_bytes)} margin "
                              "(min_free_bytes); free some space or record elsewhere")
            if self.split:
                try:
                    os.mkdir(self.path)
                except FileExistsError:
                    raise FileExistsError(f"path={str(self.path)!r} exists; a split "
                                          "recording is written into a new folder: choose "
                                          "a new name") from None
            self.files, self._done_files = [], []
            self.stopped = None
            self._file = self._new_file(0)
            self._write_metadata()
            self._error = None
            self._error_text = None
            self._queue = queue.Queue(self.queue_size)
            self._thread = threading.Thread(target=self._write_loop, daemon=True,
                                            name="vplnet-recorder")
            self._open = True
            self._thread.start()

    def _file_path(self, index):
        if not self.split:
            return self.path
        return self.path / f"{self.path.name}_{index}.mcap"

    def _new_file(self, index):
        """Create file ``index`` and write its header and schemas."""
        Writer, CompressionType = _mcap_writer()
        path = self._file_path(index)
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if self.overwrite else os.O_EXCL)
        try:
            fd = os.open(path, flags, 0o666)
        except FileExistsError:
            raise FileExistsError(f"path={str(path)!r} exists; choose a new file or "
                                  "pass overwrite=True") from None
        fh = os.fdopen(fd, "wb")
        kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}[self.compression]
        # the writer's own chunk limit is a backstop: chunks are closed by the write loop
        writer = Writer(fh, chunk_size=4 * self.chunk_bytes, compression=kind)
        writer.start(profile="ros2", library=f"vplnet {__version__}")
        schemas = {ty: writer.register_schema(ty, "ros2msg", _MSGDEFS[ty].encode())
                   for ty in dict.fromkeys(RECORDING_TOPICS.values())}
        self.files.append(path)
        return _File(path, fh, writer, schemas)

    def _finish_file(self, f):
        """Write ``f``'s summary and footer and close it."""
        try:
            f.writer.finish()
        finally:
            f.fh.close()
        self._done_files.append(f.info())

    def _write_metadata(self):
        """The folder's ``metadata.yaml`` (split recordings), replaced at once: the files
        finished and the one being written."""
        if not self.split:
            return
        files = list(self._done_files)
        if self._file is not None:
            files.append(self._file.info())
        write_metadata(self.path, files, RECORDING_TOPICS)

    def _free_bytes(self):
        """Free bytes on the recording's disk (None where it cannot be told)."""
        where = self.path if self.split and self.path.is_dir() else self.path.parent
        try:
            return shutil.disk_usage(where).free
        except OSError:
            return None

    def close(self):
        """Write what is queued, finish the file (its summary and footer) and close it
        (idempotent; bounded: a writer that cannot drain its queue within 30 s is left).

        Raises
        ------
        RecorderError
            The writer thread did not finish in time (the file is closed without its
            footer: it reads as a killed run's does).
        """
        with self._lock:
            if not self._open:
                return
            thread, q = self._thread, self._queue
            self._open = False
            self._thread = self._queue = None
        try:
            if thread is not None and thread.is_alive():
                try:
                    q.put(None, timeout=_CLOSE_S)
                except queue.Full:
                    pass
                thread.join(_CLOSE_S)
                if thread.is_alive():
                    raise RecorderError(f"recorder {self.path}: the writer did not finish "
                                        f"within {_CLOSE_S:g} s; the file ends at its last "
                                        "chunk")
            f, self._file = self._file, None
            if f is not None:
                self._finish_file(f)
        finally:
            f = self._file
            if f is not None and not (thread is not None and thread.is_alive()):
                self._file = None
                f.fh.close()
        self._write_metadata()

    # -- the writer thread ----------------------------------------------------------------
    def _write_loop(self):
        q = self._queue
        pending, chunks, last_flush = 0, 0, time.monotonic()
        try:
            while True:
                try:
                    item = q.get(timeout=self.flush_s / 2)
                except queue.Empty:
                    item = ()
                try:
                    if item is None:
                        if pending and self._file is not None:
                            self._file.writer.flush()
                        return
                    f = self._file
                    if f is None:  # the recording stopped (a low disk): nothing more
                        continue
                    if item:
                        topic, log_time, make, args, now = item
                        if make is not None:  # (None: a flush only)
                            data = make(*args)
                            if topic == CONFIG:
                                self._config_data = data
                            if self._split_due(f, topic, log_time, len(data), pending,
                                               chunks):
                                if pending:
                                    f.writer.flush()
                                pending, chunks = 0, 0
                                f = self._split(f, log_time)
                                if f is None:
                                    continue
                            self._add(f, topic, log_time, data)
                            pending += len(data)
                        if now:
                            f.writer.flush()
                            pending, last_flush = 0, time.monotonic()
                            chunks += 1
                            if self._disk_low(f):
                                pending = 0
                            continue
                    if pending and (pending >= self.chunk_bytes
                                    or time.monotonic() - last_flush >= self.flush_s):
                        f.writer.flush()
                        pending, last_flush = 0, time.monotonic()
                        chunks += 1
                        if self._disk_low(f):
                            pending = 0
                    elif not pending:
                        last_flush = time.monotonic()
                finally:
                    if item != ():
                        q.task_done()
        except BaseException as exc:
            f = self._file
            # the file it was writing (a full disk: which disk), in the one line every later
            # hook call repeats
            self._error_text = (f"the recorder's writer failed writing "
                                f"{f.path if f is not None else self.path} "
                                f"({type(exc).__name__}: {exc})")
            self._error = exc
            while True:  # whoever waits on the queue (a sync, a full put) goes on
                try:
                    q.get_nowait()
                    q.task_done()
                except queue.Empty:
                    break
            raise RecorderError(self._error_text) from exc

    def _add(self, f, topic, log_time, data):
        channel = f.channels.get(topic)
        if channel is None:
            channel = f.writer.register_channel(topic, "cdr",
                                                f.schemas[RECORDING_TOPICS[topic]])
            f.channels[topic] = channel
        f.writer.add_message(channel, log_time=log_time, data=data, publish_time=log_time)
        f.count(topic, log_time)
        self.messages[topic] += 1

    def _split_due(self, f, topic, log_time, size, pending, chunks):
        """Whether a new file starts before this message: a frame (so that a frame, its
        window and its decision stay in one file), the file holding one already, and the
        file's size with it (the chunk in progress counted uncompressed, and room for the
        file's summary) past ``max_bytes``, or its time span at ``max_duration_s``."""
        if not self.split or topic != FRAMES or not f.topics.get(FRAMES):
            return False
        if self.max_bytes is not None and (f.fh.tell() + pending + size
                                           + _SUMMARY_BYTES + 200 * chunks > self.max_bytes):
            return True
        return (self.max_duration_s is not None
                and log_time - f.first >= self.max_duration_s * 1e9)

    def _split(self, f, log_time):
        """Finish ``f``, check the disk and start the next file with the run's
        configuration (None: the disk is low, the recording stopped)."""
        self._finish_file(f)
        self._file = None
        free = self._free_bytes()
        if free is not None and free < self.min_free_bytes:
            self._stop_recording(free, f.path)
            return None
        f = self._new_file(len(self.files))
        self._file = f
        if self._config_data is not None:
            self._add(f, CONFIG, log_time, self._config_data)
            f.writer.flush()
        self._write_metadata()
        return f

    def _disk_low(self, f):
        """After a chunk was written: stop the recording if the disk is low (True then)."""
        free = self._free_bytes()
        if free is None or free >= self.min_free_bytes:
            return False
        event = {"t_ns": time.time_ns(), "event": "recording stopped",
                 "reason": "disk low", "free_bytes": free,
                 "min_free_bytes": self.min_free_bytes}
        self._add(f, STATUS, time.time_ns(),
                  _cdr.string(json.dumps(event, separators=(",", ":"))))
        self._file = None
        self._finish_file(f)
        self._stop_recording(free, f.path)
        return True

    def _stop_recording(self, free, path):
        self.stopped = (f"recording stopped: {_mb(free)} free on the disk of {path} (under "
                        f"the {_mb(self.min_free_bytes)} margin); {path} is complete up to "
                        "here, the run goes on unrecorded")
        self._write_metadata()
        try:
            self._log(self.stopped)
        except Exception:  # noqa: BLE001, S110 - a log that cannot be written stops nothing
            pass

    def _put(self, topic, make, *args, now=False, log_time=None):
        """Hand a message over to the writer thread: ``make(*args)`` gives its CDR bytes."""
        with self._lock:
            if self._error is not None:
                raise RecorderError(self._error_text)
            if not self._open:
                raise ValueError(f"recorder {self.path}: not open (use it as a context "
                                 "manager, or call open())")
            if self.stopped is not None:
                return  # a low disk stopped the recording; the run goes on
            q = self._queue
        item = (topic, time.time_ns() if log_time is None else int(log_time), make, args, now)
        try:
            q.put_nowait(item)
        except queue.Full:
            t = time.perf_counter()
            while True:
                if self._error is not None:
                    raise RecorderError(self._error_text)
                try:
                    q.put(item, timeout=0.1)
                    break
                except queue.Full:
                    continue
            self.stalls += 1
            self.stalled_s += time.perf_counter() - t

    def _json(self, topic, obj, now=False):
        self._put(topic, _cdr.string, json.dumps(_json_value(obj), separators=(",", ":")),
                  now=now)

    def flush(self):
        """Wait until everything handed over is written, and close the chunk in progress."""
        with self._lock:
            q = self._queue
        if q is None:
            return
        self._put(STATUS, None, now=True)
        q.join()
        if self._error is not None:
            raise RecorderError(self._error_text)

    # -- the loop's hook ------------------------------------------------------------------
    def start(self, config):
        """Record the run's configuration (the first time; see the module for later runs),
        written to the file at once."""
        self.open()
        config = {**dict(config or {}), **self.extra_config}
        with self._lock:
            self.runs += 1
            run = self.runs
            self._offset = None  # the new run's clock is put after the last stamp
        if run == 1:
            self._first_config = config
            self._json(CONFIG, {"format": _FORMAT, "version": _VERSION,
                                "vplnet": __version__, "topics": RECORDING_TOPICS,
                                "image_format": self.image_format,
                                "jpeg_quality": self.jpeg_quality
                                if self.image_format == "jpeg" else None, **config}, now=True)
        else:
            event = {"event": "run", "run": run}
            changed = {k: v for k, v in config.items() if self._first_config.get(k) != v}
            if changed:
                event["config"] = changed
            self.status(event)
        self.flush()

    def stamp(self, frame):
        """The recorded stamp of ``frame``: its ``t_ns`` on the recording's clock."""
        with self._lock:
            if self._offset is None:
                base = time.time_ns()
                if self._last_stamp is not None:
                    base = max(base, self._last_stamp + 1)
                self._offset = base - int(frame.t_ns)
            stamp = int(frame.t_ns) + self._offset
            if self._last_stamp is None or stamp > self._last_stamp:
                self._last_stamp = stamp
            return stamp

    def frame(self, frame, window=None):
        """Record a frame (and its window, if any) as the loop received it."""
        stamp = self.stamp(frame)
        image = _eight_bit(frame.image)
        if image is None:
            with self._lock:
                self.skipped += 1
        else:
            if image is frame.image or not image.flags.owndata:
                image = image.copy()  # the source may reuse its buffer
            self._put(FRAMES, self._encode_frame, image, stamp)
        if window is not None and self.record_window:
            w = np.ascontiguousarray(window, dtype="<f4")
            w = w.reshape(w.shape[0], -1) if w.ndim >= 2 else w.reshape(1, -1)
            self._put(WINDOW, _cdr.image, stamp, "vplnet_window", w.shape[0], w.shape[1],
                      "32FC1", 0, 4 * w.shape[1], w.tobytes())

    def _encode_frame(self, image, stamp):
        msg = encode_compressed_image(image, format=self.image_format,
                                      quality=self.jpeg_quality)
        return _cdr.compressed_image(stamp, "hand_camera", msg["format"], msg["data"])

    def decision(self, decision, phase="", age_ns=None):
        """Record a frame's decision (JSON, see the module)."""
        with self._lock:
            stamp = None if self._offset is None else int(decision.t_ns) + self._offset
        self._json(DECISION, {
            "index": decision.index, "stamp_ns": stamp, "kind": decision.kind,
            "label": decision.label, "stability": decision.stability,
            "margin": decision.margin, "distance": decision.distance,
            "error": decision.error, "recognised": decision.recognised,
            "reason": decision.reason, "active": decision.active,
            "active_stability": decision.active_stability, "phase": phase,
            "age_ms": None if age_ns is None else age_ns / 1e6,
            "latency_ms": {k: v / 1e6 for k, v in decision.latency_ns.items()}})

    def command(self, twist, sent=True, t_ns=None):
        """Record a twist the loop sent (a stop is a zero twist) at ``t_ns`` (ns since the
        epoch; default now)."""
        t_ns = time.time_ns() if t_ns is None else int(t_ns)
        self._put(COMMANDS, _cdr.twist_stamped, t_ns, str(twist.frame),
                  tuple(float(v) for v in twist.linear), tuple(float(v) for v in twist.angular))
        if not sent:
            self.status({"event": "command dropped", "stop": twist.is_zero})

    def action(self, message, sent=True):
        """Record a grasp or release action."""
        self._json(GRASP, {**message, "sent": bool(sent)})

    def status(self, event):
        """Record a status event (a dict with ``event``; ``t_ns`` is added); the run's end
        closes the chunk at once."""
        self._json(STATUS, {"t_ns": time.time_ns(), **event}, now=event.get("event") == "end")
