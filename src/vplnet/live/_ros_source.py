"""Frames from ROS: an image topic through rosbridge, and a ROS 2 bag (MCAP).

* :class:`RosImageSource` -- ``--source ros:ws://HOST:PORT/TOPIC``: subscribes through
  rosbridge (v2 protocol, with ``roslibpy``, as :class:`~vplnet.live.RosRobot` does) to a
  ``sensor_msgs/CompressedImage`` (JPEG, PNG) or ``sensor_msgs/Image`` topic (the encodings
  of :data:`~vplnet.data.ROS_IMAGE_ENCODINGS`), ROS 1 or ROS 2 stamps, decoded by
  :func:`~vplnet.data.decode_image_message`.

  The type comes from the topic's name, as ``image_transport`` names topics: a topic
  ending in ``/compressed`` is a ``CompressedImage``, any other an ``Image``
  (``msg_type=`` overrides it).  Asking rosapi instead would need the rosapi node next
  to rosbridge (often not launched) and one more round trip that can hang; a wrong
  type is no silent failure either way: no frame comes, and the frame timeout says so,
  naming the type it subscribed with.

  **Latest frame only**: messages are kept in a slot of one; a message that arrives
  before the loop took the one before it replaces it (:attr:`~RosImageSource.dropped`
  counts them), so a slow model always works on the newest frame, never on a queue of
  stale ones (rosbridge is also asked for ``queue_length: 1``).  A message is decoded
  when the loop takes it, not when it arrives.  Each frame's ``stamp_ns`` is its
  ``header.stamp`` (its receive time where the stamp is zero), from which the loop
  measures the frame's age.

  **No frame within** ``frame_timeout`` seconds (of connecting, or of the frame before)
  ends the source with :class:`FrameTimeoutError`, naming the topic and its type; the
  loop's dead-man watchdog has stopped any motion long before (``deadman_s``), and the
  loop's end sends the final stop.  **A dropped connection** is reconnected with
  exponential back-off (``reconnect_initial`` to ``reconnect_max`` seconds) and the
  subscription renewed; frames resume on the new connection (a frame older than the
  drop is never delivered after it: the slot is emptied when the link goes down).
* :class:`McapSource` -- ``--source mcap:FILE`` or ``mcap:FILE:TOPIC``: the frames of a
  bag's image topic (:func:`~vplnet.data.read_bag_frames`), by default its one image
  topic or, in a vplnet recording (:class:`~vplnet.live.McapRecorder`), its frames
  topic; paced at the recorded speed (by the gaps between the frames' stamps) or as fast
  as possible.  A frame's ``t_ns`` is its recorded stamp, so that a replay decides on
  the same gaps between frames as the recorded run did.
"""

from __future__ import annotations

import threading
import time
import warnings
from pathlib import Path
from urllib.parse import urlparse

from vplnet.data import (
    TruncatedBagWarning,
    bag_topics,
    decode_image_message,
    read_bag_frames,
)

from ._robots import _roslibpy, _TransportLog, abort_pending, open_rosbridge
from ._sources import CameraSource, FolderSource, FrameSource, StampedReplay, VideoSource

__all__ = ["FRAMES_TOPIC", "FrameTimeoutError", "McapSource", "RosImageSource", "open_source"]

#: The frames topic of a vplnet recording (:class:`~vplnet.live.McapRecorder`).
FRAMES_TOPIC = "/vplnet/camera/compressed"

_TYPES = ("sensor_msgs/CompressedImage", "sensor_msgs/Image")


class FrameTimeoutError(TimeoutError):
    """No frame came from a live source within its timeout (the message says which topic,
    of which type, and for how long)."""


def topic_type(topic):
    """The message type of an image topic by its name: ``.../compressed`` ->
    ``sensor_msgs/CompressedImage``, anything else ``sensor_msgs/Image``."""
    return _TYPES[0] if topic.rstrip("/").endswith("/compressed") else _TYPES[1]


def _positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ValueError(f"{name}={value!r}; expected a positive number of seconds")
    return float(value)


class RosImageSource(FrameSource):
    """The latest frame of a ROS image topic, through rosbridge.

    Parameters
    ----------
    url : str
        The rosbridge server, ``ws://HOST:PORT`` (or ``wss://``).
    topic : str
        The image topic, e.g. ``"/hand/image_raw"`` or ``"/hand/image/compressed"``.
    msg_type : str, optional
        ``"sensor_msgs/CompressedImage"`` or ``"sensor_msgs/Image"``; by default from the
        topic's name (:func:`topic_type`).
    frame_timeout : float, default 3
        Seconds without a frame (after connecting, or after the frame before) that end the
        source with :class:`FrameTimeoutError`.
    connect_timeout : float, default 5
        Seconds :meth:`open` waits for the first connection (then ``ConnectionError``).
    reconnect_initial, reconnect_max : float, default 0.25 and 2
        Back-off of the reconnection attempts (seconds; the delay doubles).
    log : callable, optional
        ``log(str)``: the link going down and coming back, and roslibpy's own warnings, one
        line each.

    Attributes
    ----------
    received, dropped : int
        Messages received; messages replaced by a newer one before the loop took them.
    disconnects, reconnects : int
    """

    def __init__(self, url, topic, *, msg_type=None, frame_timeout=3.0, connect_timeout=5.0,
                 reconnect_initial=0.25, reconnect_max=2.0, log=None):
        super().__init__()
        u = urlparse(str(url))
        if u.scheme not in ("ws", "wss") or not u.hostname or u.port is None:
            raise ValueError(f"url={url!r}; expected ws://HOST:PORT (e.g. ws://127.0.0.1:9090)")
        if not isinstance(topic, str) or not topic.startswith("/") or topic.rstrip("/") == "":
            raise ValueError(f"topic={topic!r}; expected a ROS topic name starting with '/'")
        msg_type = topic_type(topic) if msg_type is None else msg_type
        if msg_type not in _TYPES:
            raise ValueError(f"msg_type={msg_type!r}; expected one of {', '.join(_TYPES)}")
        self.url, self.topic, self.msg_type = str(url), topic, msg_type
        self.frame_timeout = _positive("frame_timeout", frame_timeout)
        self.connect_timeout = _positive("connect_timeout", connect_timeout)
        self.reconnect_initial = _positive("reconnect_initial", reconnect_initial)
        self.reconnect_max = _positive("reconnect_max", reconnect_max)
        self._log = log
        self.name = f"ros {self.url}{topic}"
        self.received = self.dropped = 0
        self.disconnects = self.reconnects = 0
        self._cond = threading.Condition()
        self._pending = None  # (message, receive time ns since the epoch)
        self._stamp_ns = None
        self._ros = None
        self._proto = None
        self._last_proto = None
        self._protocols = []
        self._ready = threading.Event()
        self._transport_log = None
        self._down_since = None

    @property
    def connected(self):
        return self._proto is not None

    def _note(self, msg):
        if self._log is not None:
            try:
                self._log(msg)
            except Exception:  # noqa: BLE001 - never break the transport thread
                pass

    # -- connection -----------------------------------------------------------------------
    def _open(self):
        roslibpy = _roslibpy()
        self._msg = roslibpy.Message
        if self._log is not None:
            self._transport_log = _TransportLog.install_once(self._note)
        ros = open_rosbridge(self.url, self._protocols, reconnect_initial=self.reconnect_initial,
                             reconnect_max=self.reconnect_max, on_ready=self._on_ready,
                             on_close=self._on_close)
        self._ros = ros
        ros.on(self.topic, self._on_message)
        ros.factory.on_ready(lambda proto: self._on_ready(proto))
        if not self._ready.wait(self.connect_timeout):
            self._close()
            raise ConnectionError(f"{self.name}: cannot reach the rosbridge server at "
                                  f"{self.url} within {self.connect_timeout:g} s; is "
                                  "rosbridge_websocket running there?")
        self._last_frame_at = time.monotonic()

    def _on_ready(self, proto):
        with self._cond:
            if proto is self._last_proto:
                return proto
            self._last_proto = proto
            first = not self._ready.is_set()
            proto.send_ros_message(self._msg({
                "op": "subscribe", "id": f"subscribe:{self.topic}", "topic": self.topic,
                "type": self.msg_type, "queue_length": 1}))
            self._proto = proto
            if not first:
                self.reconnects += 1
                self._down_since = None
        self._ready.set()
        if not first:
            self._note(f"{self.name}: link back, subscribed again")
        return proto

    def _on_close(self, proto):
        with self._cond:
            was = self._proto is not None
            self._proto = None
            self._pending = None  # nothing from before the drop is delivered after it
        if was:
            self.disconnects += 1
            self._down_since = time.monotonic()
            self._note(f"{self.name}: link lost, reconnecting")

    def _on_message(self, msg):
        t = time.time_ns()
        with self._cond:
            if self._pending is not None:
                self.dropped += 1
            self._pending = (msg, t)
            self.received += 1
            self._cond.notify_all()

    def _close(self):
        ros, self._ros = self._ros, None
        self._proto = None
        try:
            if ros is not None:
                ros.factory._stop = True  # no more reconnection attempts
                try:
                    if ros.is_connected:
                        ros.close()
                except Exception:  # noqa: BLE001 - closing must not fail the exit
                    pass
                protocols, self._protocols = self._protocols, []
                abort_pending(ros, protocols)
        finally:
            if self._transport_log is not None:
                self._transport_log.remove()
                self._transport_log = None

    # -- frames ---------------------------------------------------------------------------
    def _timeout_error(self):
        what = f"{self.topic} ({self.msg_type})"
        if self.frames_read == 0:
            text = (f"{self.name}: no frame on {what} within {self.frame_timeout:g} s of "
                    "subscribing; is a camera publishing there, with that type? (ros2 topic "
                    f"info {self.topic})")
        else:
            text = (f"{self.name}: no frame on {what} for {self.frame_timeout:g} s after "
                    f"frame {self.frames_read}")
        if self._down_since is not None:
            text += (f"; the link to {self.url} is down since "
                     f"{time.monotonic() - self._down_since:.1f} s (reconnecting)")
        return FrameTimeoutError(text)

    def _read(self):
        deadline = self._last_frame_at + self.frame_timeout
        with self._cond:
            while self._pending is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise self._timeout_error()
                self._cond.wait(min(left, 0.05))
            msg, received = self._pending
            self._pending = None
            n = self.received
        self._last_frame_at = time.monotonic()
        try:
            frame = decode_image_message(msg, name=f"{self.name} message {n}")
        except ValueError as exc:
            raise OSError(str(exc)) from None
        self._stamp_ns = frame.stamp_ns or received
        return frame.image

    def _stamp(self):
        return self._stamp_ns


class McapSource(StampedReplay):
    """The frames of a ROS 2 bag's image topic, at the recorded speed or as fast as possible.

    The bag and the topic are checked when the source is made (one pass over the bag);
    frames are decoded one at a time as they are delivered.

    Parameters
    ----------
    path : str or path-like
        An MCAP file, or a rosbag2 folder holding one.
    topic : str, optional
        Its image topic; by default the bag's one image topic or, where there are several
        and one is :data:`FRAMES_TOPIC` (a vplnet recording), that one.
    realtime : bool, default True
        Deliver each frame when its stamp's gap to the first frame's has passed (the
        recorded speed); False: as fast as the loop takes them.

    Raises
    ------
    ValueError
        What :func:`~vplnet.data.read_bag_frames` raises (not a bag, no image topic or
        several, an unknown topic), naming the file.  While iterating, a frame that cannot
        be decoded is an ``OSError`` naming the topic and message.

    Attributes
    ----------
    topic : str
    warning : str or None
        The bag ends before its footer (a recording that did not finish): its frames up to
        the last complete chunk are delivered, and this says so.
    """

    def __init__(self, path, topic=None, *, realtime=True):
        super().__init__()
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"bag {self.path} does not exist")
        self.realtime = bool(realtime)
        self.warning = None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", TruncatedBagWarning)
            if topic is None:
                names = [t.topic for t in bag_topics(self.path)]
                if len(names) == 1:
                    topic = names[0]
                elif FRAMES_TOPIC in names:
                    topic = FRAMES_TOPIC
            self._frames = read_bag_frames(self.path, topic)
        for w in caught:
            if issubclass(w.category, TruncatedBagWarning):
                self.warning = str(w.message)
        self.topic = topic
        self.name = f"bag {self.path} {self.topic}"
        self._t_ns = 0
        self._first = None


SOURCE_SPECS = ("camera:INDEX", "video:PATH", "folder:PATH", "ros:ws://HOST:PORT/TOPIC",
                "mcap:FILE", "mcap:FILE:TOPIC", "sim")


def open_source(spec, **kwargs):
    """A source from a command-line spec.

    ``camera:INDEX`` (:class:`~vplnet.live.CameraSource`; ``width``, ``height``),
    ``video:PATH``, ``folder:PATH``, ``ros:ws://HOST:PORT/TOPIC`` (:class:`RosImageSource`;
    its keyword arguments), ``mcap:FILE`` or ``mcap:FILE:TOPIC`` (:class:`McapSource`;
    ``realtime``).  ``sim`` is handled by the caller (it needs the scene).

    Parameters
    ----------
    spec : str
    **kwargs
        Passed to the source's class.

    Raises
    ------
    ValueError
        An unknown kind, a bad index, a ROS spec without a topic, a bad bag; naming the
        spec (``spec=...``) and what is expected.
    FileNotFoundError
        A video, folder or bag that does not exist.
    """
    kind, _, arg = str(spec).partition(":")
    if kind == "camera":
        try:
            index = int(arg or "0", 10)
        except ValueError:
            raise ValueError(f"spec={spec!r}: camera index {arg!r} is not an integer; "
                             "write camera:0") from None
        return CameraSource(index, **kwargs)
    if kind == "video" and arg:
        return VideoSource(arg)
    if kind == "folder" and arg:
        return FolderSource(arg)
    if kind == "ros" and arg:
        u = urlparse(arg)
        if u.scheme not in ("ws", "wss") or not u.hostname or u.port is None \
                or u.path.strip("/") == "":
            raise ValueError(f"spec={spec!r}: expected ros:ws://HOST:PORT/TOPIC (e.g. "
                             "ros:ws://robot:9090/hand/image/compressed)")
        return RosImageSource(f"{u.scheme}://{u.netloc}", u.path, **kwargs)
    if kind == "mcap" and arg:
        path, topic = arg, None
        cut = arg.rfind(":/")
        if cut > 0:
            path, topic = arg[:cut], arg[cut + 1:]
        return McapSource(path, topic, **kwargs)
    raise ValueError(f"spec={spec!r} is not known; expected {', '.join(SOURCE_SPECS[:-1])} "
                     f"or {SOURCE_SPECS[-1]}")
