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

Crash safety
    The file is written as it goes: the chunk in progress is closed and written to the
    file (not synced to the disk) when it holds ``chunk_bytes`` or is ``flush_s`` old,
    at the end of a frame's messages; the configuration is written at once.  A run
    killed mid-way (SIGKILL, a crash) leaves an MCAP file without its footer that
    :func:`~vplnet.data.read_bag_frames` reads up to the last complete chunk (with a
    :class:`~vplnet.data.TruncatedBagWarning`): at most ``flush_s`` seconds, or
    ``chunk_bytes``, of the run are lost.  A power cut may lose what the operating system
    had not written yet.

The hook in :class:`~vplnet.live.LiveLoop` (``recorder=``) is any object with the methods
``start(config)``, ``frame(frame, window)``, ``decision(decision, phase, age_ns)``,
``command(twist, sent, t_ns)``, ``action(message, sent)`` and ``status(event)``; the loop calls
them from its own thread (``command`` also from the dead-man watchdog's: they must be
thread-safe) after the command of a frame has left, never before.  A recorder that
raises ends the run as a failing thread does: the robot is stopped at once, no motion is
sent after it, and :meth:`~vplnet.live.LiveLoop.run` raises
:class:`~vplnet.live.LiveLoopError` naming the recorder.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import threading
import time
from pathlib import Path

import numpy as np

from vplnet._atomic import check_not_input
from vplnet._version import __version__
from vplnet.data import encode_compressed_image

__all__ = ["RECORDING_TOPICS", "McapRecorder"]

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


def _mcap_writer():
    try:
        from mcap.writer import CompressionType
        from mcap_ros2.writer import Writer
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


def _header(stamp_ns, frame_id):
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": str(frame_id)}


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


class McapRecorder:
    """A live run's recording: a ROS 2 bag (MCAP) written as the run goes.

    A context manager (the file is opened on enter, finished on exit); the hook of
    :class:`~vplnet.live.LiveLoop` (``recorder=``).  The topics and the JSON fields are
    in the module's documentation (:data:`RECORDING_TOPICS`).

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
        ... or is this many seconds old (checked after every frame's messages).
    compression : {"zstd", "lz4", "none"}, default "zstd"
        Of the chunks.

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
    """

    def __init__(self, path, *, image_format="png", jpeg_quality=90, record_window=True,
                 overwrite=False, inputs=(), config=None, chunk_bytes=256 * 1024,
                 flush_s=0.5, compression="zstd"):
        if image_format not in ("png", "jpeg"):
            raise ValueError(f"image_format={image_format!r}; expected 'png' (lossless) or "
                             "'jpeg'")
        if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, numbers.Integral) \
                or not 1 <= jpeg_quality <= 95:
            raise ValueError(f"jpeg_quality={jpeg_quality!r}; expected an integer from 1 to 95")
        if isinstance(chunk_bytes, bool) or not isinstance(chunk_bytes, numbers.Integral) \
                or chunk_bytes < 1:
            raise ValueError(f"chunk_bytes={chunk_bytes!r}; expected a positive integer")
        if isinstance(flush_s, bool) or not isinstance(flush_s, numbers.Real) \
                or not flush_s > 0:
            raise ValueError(f"flush_s={flush_s!r}; expected a positive number of seconds")
        if compression not in ("zstd", "lz4", "none"):
            raise ValueError(f"compression={compression!r}; expected 'zstd', 'lz4' or 'none'")
        if config is not None and not isinstance(config, dict):
            raise ValueError(f"config={config!r}; expected a dict (added to the recorded "
                             "configuration)")
        self.path = Path(path)
        self.image_format, self.jpeg_quality = image_format, int(jpeg_quality)
        self.record_window = bool(record_window)
        self.overwrite = bool(overwrite)
        self.extra_config = dict(config or {})
        self.chunk_bytes, self.flush_s = int(chunk_bytes), float(flush_s)
        self.compression = compression
        if self.path.is_dir():
            raise ValueError(f"path={str(self.path)!r} is a folder; expected an .mcap file "
                             "to write")
        if (self.path.exists() or self.path.is_symlink()) and not self.overwrite:
            raise FileExistsError(f"path={str(self.path)!r} exists; choose a new file or pass "
                                  "overwrite=True")
        check_not_input(self.path, list(inputs), name="path")
        self.messages = {t: 0 for t in RECORDING_TOPICS}
        self.skipped = 0
        self._lock = threading.RLock()
        self._writer = None
        self._fh = None
        self._offset = None
        self._pending = 0
        self._last_flush = time.monotonic()

    # -- file -----------------------------------------------------------------------------
    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def open(self):
        """Create the file and write the message definitions (idempotent)."""
        with self._lock:
            if self._writer is not None:
                return
            Writer, CompressionType = _mcap_writer()
            flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if self.overwrite else os.O_EXCL)
            try:
                fd = os.open(self.path, flags, 0o666)
            except FileExistsError:
                raise FileExistsError(f"path={str(self.path)!r} exists; choose a new file or "
                                      "pass overwrite=True") from None
            self._fh = os.fdopen(fd, "wb")
            kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                    "none": CompressionType.NONE}[self.compression]
            # the writer's own chunk limit is a backstop: chunks are closed by _maybe_flush
            self._writer = Writer(self._fh, chunk_size=4 * self.chunk_bytes, compression=kind)
            self._mcap = getattr(self._writer, "_writer", None)  # mcap's Writer: flush()
            self._schemas = {ty: self._writer.register_msgdef(ty, _MSGDEFS[ty])
                             for ty in dict.fromkeys(RECORDING_TOPICS.values())}

    def close(self):
        """Finish the file (its summary and footer) and close it (idempotent)."""
        with self._lock:
            writer, self._writer = self._writer, None
            fh, self._fh = self._fh, None
            try:
                if writer is not None:
                    writer.finish()
            finally:
                if fh is not None:
                    fh.close()

    def _write(self, topic, msg, log_time=None):
        with self._lock:
            if self._writer is None:
                raise ValueError(f"recorder {self.path}: not open (use it as a context "
                                 "manager, or call open())")
            t = time.time_ns() if log_time is None else int(log_time)
            self._writer.write_message(topic, self._schemas[RECORDING_TOPICS[topic]], msg,
                                       log_time=t, publish_time=t)
            self.messages[topic] += 1
            data = msg.get("data", b"")
            self._pending += len(data) + 64

    def _json(self, topic, obj):
        self._write(topic, {"data": json.dumps(_json_value(obj), separators=(",", ":"))})

    def flush(self):
        """Close the chunk in progress and write it to the file."""
        with self._lock:
            if self._writer is None:
                return
            if self._mcap is not None and hasattr(self._mcap, "flush"):
                self._mcap.flush()
            else:  # pragma: no cover - an mcap_ros2 without its mcap writer
                self._fh.flush()
            self._pending = 0
            self._last_flush = time.monotonic()

    def _maybe_flush(self):
        if self._pending >= self.chunk_bytes or \
                time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    # -- the loop's hook ------------------------------------------------------------------
    def start(self, config):
        """Record the run's configuration (once, before the first frame), at once."""
        with self._lock:
            self.open()
            self._json(CONFIG, {"format": _FORMAT, "version": _VERSION,
                                "vplnet": __version__, "topics": RECORDING_TOPICS,
                                "image_format": self.image_format,
                                "jpeg_quality": self.jpeg_quality
                                if self.image_format == "jpeg" else None,
                                **dict(config or {}), **self.extra_config})
            self.flush()

    def stamp(self, frame):
        """The recorded stamp of ``frame``: its ``t_ns`` on the recording's clock."""
        with self._lock:
            if self._offset is None:
                self._offset = time.time_ns() - int(frame.t_ns)
            return int(frame.t_ns) + self._offset

    def frame(self, frame, window=None):
        """Record a frame (and its window, if any) as the loop received it."""
        with self._lock:
            stamp = self.stamp(frame)
            image = _eight_bit(frame.image)
            if image is None:
                self.skipped += 1
            else:
                self._write(FRAMES, encode_compressed_image(
                    image, format=self.image_format, quality=self.jpeg_quality,
                    stamp_ns=stamp, frame_id="hand_camera"))
            if window is not None and self.record_window:
                w = np.ascontiguousarray(window, dtype="<f4")
                w = w.reshape(w.shape[0], -1) if w.ndim >= 2 else w.reshape(1, -1)
                self._write(WINDOW, {"header": _header(stamp, "vplnet_window"),
                                     "height": w.shape[0], "width": w.shape[1],
                                     "encoding": "32FC1", "is_bigendian": 0,
                                     "step": 4 * w.shape[1], "data": w.tobytes()})

    def decision(self, decision, phase="", age_ns=None):
        """Record a frame's decision (JSON, see the module), then close the chunk if due."""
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
            self._maybe_flush()

    def command(self, twist, sent=True, t_ns=None):
        """Record a twist the loop sent (a stop is a zero twist) at ``t_ns`` (ns since the
        epoch; default now)."""
        t_ns = time.time_ns() if t_ns is None else int(t_ns)
        with self._lock:
            lx, ly, lz = (float(v) for v in twist.linear)
            ax, ay, az = (float(v) for v in twist.angular)
            self._write(COMMANDS, {"header": _header(t_ns, twist.frame),
                                   "twist": {"linear": {"x": lx, "y": ly, "z": lz},
                                             "angular": {"x": ax, "y": ay, "z": az}}})
            if not sent:
                self.status({"event": "command dropped", "stop": twist.is_zero})

    def action(self, message, sent=True):
        """Record a grasp or release action."""
        self._json(GRASP, {**message, "sent": bool(sent)})

    def status(self, event):
        """Record a status event (a dict with ``event``; ``t_ns`` is added)."""
        with self._lock:
            self._json(STATUS, {"t_ns": time.time_ns(), **event})
            if event.get("event") == "end":
                self.flush()
