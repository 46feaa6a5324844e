"""Robots: one interface for where the commands go.

A :class:`Robot` is a context manager whose ``__exit__`` always sends a stop (also after an
exception or Ctrl-C), then closes.  Commands are tool-frame :class:`~vplnet.live.Twist`
velocities (:meth:`Robot.send`), :meth:`Robot.stop`, and the grasp actions
:meth:`Robot.grasp` / :meth:`Robot.release`.

* :class:`JsonlRobot` -- one JSON object per line on stdout or a file, for any other robot.
* :class:`RosRobot` -- ROS through rosbridge (v2 protocol) with ``roslibpy``: publishes
  ``geometry_msgs/TwistStamped`` on a configurable topic with a configurable ``frame_id``,
  grasp actions as JSON in ``std_msgs/String`` on a second topic, and subscribes to a status
  topic.  When the connection drops it stops at once (no command is sent, or queued, while
  disconnected: each is dropped and counted), roslibpy reconnects with exponential back-off,
  and the first message after a reconnect is a zero twist -- a command issued before or during
  the outage is never replayed.  (The robot side should still stop on its own when twists
  stop arriving, e.g. a ``twist_mux`` timeout: nothing can reach it while the link is down,
  nor after a SIGKILL or a power cut; see ``docs/security.md``.)  On exit the stop is
  written to the socket before the connection is closed (:meth:`RosRobot.close` waits for
  it, at most ``close_timeout`` seconds).  A status message that is not a JSON object is
  ignored with one note; with ``log``, what roslibpy and autobahn log while the robot is
  open goes there as one line per message, never a traceback.
* ``SimRobot`` (the MuJoCo scene) is in :mod:`vplnet.live._sim`.
"""

from __future__ import annotations

import json
import logging
import sys
import threading
import time
from collections.abc import Mapping
from urllib.parse import urlparse

from ._commands import STOP, Twist

#: The most bytes of one rosbridge WebSocket message (and frame) the ROS link takes: an
#: image message's data is bounded at 256 MiB (``vplnet.data.MAX_IMAGE_BYTES``), which
#: rosbridge sends as base64 (4/3 as many bytes), plus 1 MiB for the rest of the JSON.
#: autobahn closes the connection (1009) on a bigger one, before it is held whole.
MAX_ROS_MESSAGE = (256 << 20) * 4 // 3 + (1 << 20)

__all__ = ["JsonlRobot", "Robot", "RobotConnectionError", "RosRobot", "open_robot"]


class RobotConnectionError(ConnectionError):
    """The robot cannot be reached (the message says where and for how long it was tried)."""


class Robot:
    """Base class: a context manager that always stops the motion on exit.

    Attributes
    ----------
    commands_sent : int
        Motion commands (twists, stops included) that left this process.
    dropped : int
        Commands dropped because the robot was not connected.
    last_command : Twist or None
    """

    name = "robot"

    def __init__(self):
        self.commands_sent = 0
        self.dropped = 0
        self.last_command = None
        self.grasps = 0
        self._listeners = []

    # -- context manager --------------------------------------------------------------
    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc):
        try:
            self.stop()
        finally:
            self.close()
        return False

    # -- interface ----------------------------------------------------------------------
    def connect(self):
        """Open the connection (idempotent)."""

    def close(self):
        """Close the connection (idempotent); no stop is sent (``__exit__`` sends it)."""

    @property
    def connected(self):
        return True

    def send(self, twist, dt=None):
        """Command a tool-frame velocity; returns False when it was dropped."""
        if not isinstance(twist, Twist):
            raise TypeError(f"send needs a Twist; got {type(twist).__name__}")
        ok = self._send(twist, dt)
        if ok:
            self.commands_sent += 1
            self.last_command = twist
        else:
            self.dropped += 1
        return ok

    def stop(self):
        """Command zero velocity."""
        return self.send(STOP)

    def grasp(self, obj, pose):
        """Approach ``obj`` with ``pose`` (:class:`~vplnet.live.GraspPose`), lower and close."""
        self.grasps += 1
        return self._action({"type": "grasp", "object": obj, "pose": pose.to_dict()})

    def release(self):
        """Open the hand and lift back to the approach height."""
        return self._action({"type": "release"})

    def on_connection_change(self, callback):
        """Call ``callback(connected: bool)`` when the link goes down or comes back."""
        self._listeners.append(callback)

    def _notify(self, connected):
        for cb in list(self._listeners):
            try:
                cb(connected)
            except Exception:  # a listener must not break the transport thread
                pass

    def _send(self, twist, dt):  # pragma: no cover - abstract
        raise NotImplementedError

    def _action(self, message):  # pragma: no cover - abstract
        raise NotImplementedError


class JsonlRobot(Robot):
    """Commands as JSON lines on stdout or in a file.

    Each line is one object: ``{"seq": 1, "t": <unix time>, "type": "twist", "frame": "tool",
    "linear": [vx, vy, vz], "angular": [wx, wy, wz], "dt": <s or null>}``, ``"type": "stop"``
    for a zero twist, ``"type": "grasp"`` (``object``, ``pose``) or ``"type": "release"``.
    Every line is written whole and flushed at once.

    Parameters
    ----------
    path : str, path-like or None
        A file (created or truncated) or None for stdout.
    stream : text stream, optional
        Write here instead (tests).
    """

    def __init__(self, path=None, *, stream=None):
        super().__init__()
        self.path = path
        self._stream = stream
        self._own = False
        self._seq = 0
        self.name = f"jsonl {path}" if path else "jsonl (stdout)"

    def connect(self):
        if self._stream is None:
            if self.path:
                self._stream = open(self.path, "w", encoding="utf-8")
                self._own = True
            else:
                self._stream = sys.stdout

    def close(self):
        if self._own and self._stream is not None:
            self._stream.close()
        if self._own:
            self._stream = None
            self._own = False

    def _write(self, obj):
        if self._stream is None:
            self.connect()
        self._seq += 1
        line = json.dumps({"seq": self._seq, "t": round(time.time(), 6), **obj})
        self._stream.write(line + "\n")
        self._stream.flush()
        return True

    def _send(self, twist, dt):
        kind = "stop" if twist.is_zero else "twist"
        return self._write({"type": kind, **twist.to_dict(),
                            "dt": None if dt is None else round(float(dt), 6)})

    def _action(self, message):
        return self._write(message)


class _TransportLog(logging.Handler):
    """What roslibpy and autobahn log, as one line per message to ``sink`` (no tracebacks;
    the same line at most once per 10 s; autobahn's "dropping connection" lines, which
    the robot's own link messages replace, not at all)."""

    LOGGERS = ("roslibpy", "autobahn", "txaio")

    def __init__(self, sink):
        super().__init__(logging.WARNING)
        self.sink = sink
        self._last = {}
        self._saved = None

    def emit(self, record):
        try:
            text = record.getMessage().strip().splitlines()
            text = text[0] if text else ""
            if "dropping connection" in text:
                return
            if record.exc_info and record.exc_info[1] is not None:
                e = record.exc_info[1]
                text = f"{text} ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})"
            now = time.monotonic()
            if now - self._last.get(text, -1e9) < 10.0:
                return
            self._last[text] = now
            self.sink(f"rosbridge: {text}")
        except Exception:  # noqa: BLE001 - a log line must never break the transport
            pass

    @classmethod
    def install_once(cls, sink):
        """A handler for ``sink``, installed, or None where one is installed already (the
        ROS robot and the ROS image source of one run share the transport's loggers)."""
        if any(isinstance(h, cls) for h in logging.getLogger(cls.LOGGERS[0]).handlers):
            return None
        handler = cls(sink)
        handler.install()
        return handler

    def install(self):
        self._saved = []
        for name in self.LOGGERS:
            lg = logging.getLogger(name)
            self._saved.append((lg, lg.propagate))
            lg.addHandler(self)
            lg.propagate = False

    def remove(self):
        for lg, propagate in self._saved or ():
            lg.removeHandler(self)
            lg.propagate = propagate
        self._saved = None


def _roslibpy():
    try:
        import roslibpy
    except ImportError:  # pragma: no cover - the live extra installs it
        raise ImportError('the ROS robot needs roslibpy; install it with pip install '
                          '"vplnet[live]"') from None
    return roslibpy


def open_rosbridge(url, protocols, *, reconnect_initial, reconnect_max, on_ready=None,
                   on_close=None):
    """A roslibpy ``Ros`` client of the rosbridge server at ``url`` (asyncio transport),
    connecting, that reconnects with back-off from ``reconnect_initial`` to
    ``reconnect_max`` seconds (doubling).  Every connection attempt's protocol is appended
    to the list ``protocols``, so that closing can abort the ones still pending (a
    handshake that never finishes would otherwise time out later, and say so).

    ``on_ready(proto)`` and ``on_close(proto)`` are called when a connection opens and
    when it is lost -- from the factory's own callbacks, never through roslibpy's event
    emitter: that emitter also carries every incoming topic and service by its name, so a
    peer publishing on a topic named ``close`` (or ``ready``) would fire a listener of that
    event.  A connection that opened before the hooks were in place is announced by the
    caller (``ros.factory.on_ready``); ``on_ready`` must accept the same one twice.  Every
    WebSocket message (and frame) is at most :data:`MAX_ROS_MESSAGE` bytes: a bigger one
    closes the connection (1009) before it is kept whole in memory."""
    def configure(f):
        make = f.protocol
        f.protocol = lambda: protocols.append(make()) or protocols[-1]
        f.initialDelay, f.maxDelay, f.factor = reconnect_initial, reconnect_max, 2.0
        f.setProtocolOptions(maxMessagePayloadSize=MAX_ROS_MESSAGE,
                             maxFramePayloadSize=MAX_ROS_MESSAGE)
        ready, lost = f.ready, f.connection_lost

        def hooked_ready(proto):
            ready(proto)
            if on_ready is not None:
                on_ready(proto)

        def hooked_lost(proto):
            if on_close is not None:
                try:
                    on_close(proto)
                except Exception:  # noqa: BLE001 - the reconnection must still be scheduled
                    pass
            lost(proto)

        f.ready, f.connection_lost = hooked_ready, hooked_lost

    return _configured_ros(url, configure)


def _configured_ros(url, configure):
    """``roslibpy.Ros(url)`` (asyncio transport) with ``configure(factory)`` run before its
    first connection: ``Ros.__init__`` schedules the connection itself, on the transport's
    own loop thread, so a factory set up after it raced the first protocol (made without
    the payload limits and the hooks, about one run in two of the payload-bound tests)."""
    base = _roslibpy().Ros

    class _Ros(base):
        def connect(self):
            if configure is not None and not getattr(self, "_configured", False):
                self._configured = True
                configure(self.factory)
            super().connect()

    return _Ros(url, transport="asyncio")


def abort_pending(ros, protocols):
    """Drop every connection attempt of ``ros`` in ``protocols`` (those
    :func:`open_rosbridge` collected) that is not closed yet: no late handshake timeout, no
    reconnection."""
    loop = getattr(getattr(ros.factory, "manager", None), "loop", None)
    if loop is None:
        return
    for proto in protocols:
        t = getattr(proto, "transport", None)
        if t is not None and not t.is_closing() and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(t.abort)
            except RuntimeError:  # the loop has stopped
                pass


class RosRobot(Robot):
    """ROS through rosbridge: ``geometry_msgs/TwistStamped`` out, a status topic in.

    Parameters
    ----------
    url : str
        The rosbridge server, ``ws://HOST:PORT`` (or ``wss://``).
    topic : str, default "/vplnet/cmd_vel"
        Where the twists go.
    frame_id : str, default "tool0"
        ``header.frame_id`` of every twist (the tool frame's name on the robot).
    status_topic : str or None, default "/vplnet/status"
        Subscribed; the last message is in :attr:`status`.
    status_type : str, default "std_msgs/String"
    grasp_topic : str, default "/vplnet/grasp"
        Grasp and release actions, as JSON in ``std_msgs/String``.
    ros2 : bool, default False
        Stamp as ROS 2 (``sec``/``nanosec``) instead of ROS 1 (``secs``/``nsecs``, ``seq``).
    connect_timeout : float, default 5
        Seconds :meth:`connect` waits for the first connection.
    reconnect_initial, reconnect_max : float, default 0.5 and 10
        Back-off of the reconnection attempts (seconds; the delay grows by a factor 2).
    close_timeout : float, default 2
        Seconds :meth:`close` waits for what was sent (the stop on exit) to leave the
        socket and for the server to acknowledge the close.
    log : callable, optional
        ``log(str)``: one-line notes (a bad status message; with it, roslibpy's and
        autobahn's log records while the robot is open, as one line each).

    Attributes
    ----------
    status : dict or None
        The last message on the status topic.
    disconnects, reconnects : int
    """

    def __init__(self, url, *, topic="/vplnet/cmd_vel", frame_id="tool0",
                 status_topic="/vplnet/status", status_type="std_msgs/String",
                 grasp_topic="/vplnet/grasp", ros2=False, connect_timeout=5.0,
                 reconnect_initial=0.5, reconnect_max=10.0, close_timeout=2.0, log=None):
        super().__init__()
        u = urlparse(str(url))
        if u.scheme not in ("ws", "wss") or not u.hostname or u.port is None:
            raise ValueError(f"rosbridge url {url!r} should be ws://HOST:PORT (e.g. "
                             "ws://127.0.0.1:9090)")
        for name, t in (("topic", topic), ("grasp_topic", grasp_topic)):
            if not isinstance(t, str) or not t.startswith("/"):
                raise ValueError(f"{name}={t!r} should be a ROS topic name starting with '/'")
        self.url = str(url)
        self.topic, self.frame_id = topic, str(frame_id)
        self.status_topic, self.status_type = status_topic, status_type
        self.grasp_topic = grasp_topic
        self.ros2 = bool(ros2)
        self.connect_timeout = float(connect_timeout)
        self.reconnect_initial, self.reconnect_max = float(reconnect_initial), float(reconnect_max)
        self.close_timeout = float(close_timeout)
        self._log = log
        self._transport_log = None
        self._bad_status = 0
        self.name = f"ros {self.url}"
        self.status = None
        self.disconnects = 0
        self.reconnects = 0
        self._ros = None
        self._proto = None
        self._lock = threading.RLock()  # re-entrant: see LiveLoop._send_lock
        self._ready = threading.Event()
        self._link_closed = threading.Event()
        self._seq = 0
        self._last_proto = None
        self._protocols = []

    # -- connection -----------------------------------------------------------------------
    @property
    def connected(self):
        return self._proto is not None

    def connect(self):
        if self._ros is not None:
            return
        roslibpy = _roslibpy()
        self._msg = roslibpy.Message
        if self._log is not None and self._transport_log is None:
            self._transport_log = _TransportLog.install_once(self._note)
        self._link_closed.clear()
        ros = open_rosbridge(self.url, self._protocols, reconnect_initial=self.reconnect_initial,
                             reconnect_max=self.reconnect_max, on_ready=self._on_ready,
                             on_close=self._on_close)
        self._ros = ros
        if self.status_topic:
            ros.on(self.status_topic, self._on_status)
        # in case it connected before the listener was added (a distinct callable: roslibpy's
        # emitter keys listeners by function, so the same one again would replace the first)
        ros.factory.on_ready(lambda proto: self._on_ready(proto))
        if not self._ready.wait(self.connect_timeout):
            self.close()
            raise RobotConnectionError(
                f"cannot reach the rosbridge server at {self.url} within "
                f"{self.connect_timeout:g} s; is rosbridge_websocket running there?")

    def _on_ready(self, proto):
        with self._lock:
            if proto is self._last_proto:
                return proto  # the same connection, announced twice
            self._last_proto = proto
            first = not self._ready.is_set()
            send = proto.send_ros_message
            send(self._msg({"op": "advertise", "id": f"advertise:{self.topic}",
                            "topic": self.topic, "type": "geometry_msgs/TwistStamped"}))
            send(self._msg({"op": "advertise", "id": f"advertise:{self.grasp_topic}",
                            "topic": self.grasp_topic, "type": "std_msgs/String"}))
            if self.status_topic:
                send(self._msg({"op": "subscribe", "id": f"subscribe:{self.status_topic}",
                                "topic": self.status_topic, "type": self.status_type}))
            # the first message on the command topic of every connection: stand still
            send(self._publish_msg(self.topic, self._twist_msg(STOP)))
            self._proto = proto
            if not first:
                self.reconnects += 1
        self._ready.set()
        if not first:
            self._notify(True)
        return proto

    def _on_close(self, proto):
        self._link_closed.set()
        with self._lock:
            if proto is not self._last_proto:
                return  # not the connection in use (an attempt that never opened)
            was = self._proto is not None
            self._proto = None
        if was:
            self.disconnects += 1
            self._notify(False)

    def _note(self, msg):
        if self._log is not None:
            try:
                self._log(msg)
            except Exception:  # noqa: BLE001 - never break the transport thread
                pass

    def _on_status(self, msg):
        if isinstance(msg, Mapping):
            self.status = dict(msg)
            return
        self._bad_status += 1
        if self._bad_status == 1:
            self._note(f"status message on {self.status_topic} is not a JSON object (got "
                       f"{type(msg).__name__}); ignored, and any more like it")

    def _drain(self, proto):
        """Wait until everything sent so far has been written to the socket."""
        try:
            loop = self._ros.factory.manager.loop
        except AttributeError:
            return False
        if loop is None or loop.is_closed():
            return False
        done = threading.Event()
        end = time.monotonic() + self.close_timeout

        def check():  # runs on the transport's loop, after every send queued before it
            t = getattr(proto, "transport", None)
            if t is None or t.is_closing() or t.get_write_buffer_size() == 0 \
                    or time.monotonic() > end:
                done.set()
            else:
                loop.call_later(0.005, check)

        try:
            loop.call_soon_threadsafe(check)
        except RuntimeError:  # the loop has stopped
            return False
        return done.wait(self.close_timeout)

    def _shutdown(self, wait=False):
        ros, self._ros = self._ros, None
        if ros is None:
            return
        ros.factory._stop = True  # no more reconnection attempts (roslibpy has no public call)
        closed = self._link_closed  # set by the factory's own callback (not by a topic)
        try:
            if ros.is_connected:
                closed.clear()
                ros.close()
                if wait:  # the server has the close frame (and all before it)
                    closed.wait(self.close_timeout)
        except Exception:  # noqa: BLE001 - closing must not fail the exit
            pass
        protocols, self._protocols = self._protocols, []
        abort_pending(ros, protocols)

    def close(self):
        """Close the connection after what was sent has left (the stop on exit)."""
        with self._lock:
            proto, self._proto = self._proto, None
        try:
            if proto is not None:
                self._drain(proto)
            self._shutdown(wait=proto is not None)
        finally:
            if self._transport_log is not None:
                self._transport_log.remove()
                self._transport_log = None

    # -- messages -------------------------------------------------------------------------
    def _publish_msg(self, topic, msg):
        self._seq += 1
        return self._msg({"op": "publish", "id": f"publish:{topic}:{self._seq}",
                          "topic": topic, "msg": msg})

    def _twist_msg(self, twist):
        t = time.time()
        secs, nsecs = int(t), int((t - int(t)) * 1e9)
        stamp = ({"sec": secs, "nanosec": nsecs} if self.ros2
                 else {"secs": secs, "nsecs": nsecs})
        header = {"stamp": stamp, "frame_id": self.frame_id}
        if not self.ros2:
            header["seq"] = self._seq
        lx, ly, lz = (float(v) for v in twist.linear)
        ax, ay, az = (float(v) for v in twist.angular)
        return {"header": header, "twist": {"linear": {"x": lx, "y": ly, "z": lz},
                                            "angular": {"x": ax, "y": ay, "z": az}}}

    def _publish(self, topic, msg):
        with self._lock:
            proto = self._proto
            if proto is None:
                return False  # dropped, never queued: no replay after a reconnect
            proto.send_ros_message(self._publish_msg(topic, msg))
        return True

    def _send(self, twist, dt):
        return self._publish(self.topic, self._twist_msg(twist))

    def _action(self, message):
        return self._publish(self.grasp_topic, {"data": json.dumps(message)})


def open_robot(spec, **kwargs):
    """A robot from a command-line spec: ``jsonl``, ``jsonl:PATH``, ``ros:ws://HOST:PORT``.

    ``sim`` is handled by the caller (it needs the scene).
    """
    kind, _, arg = str(spec).partition(":")
    if kind == "jsonl":
        return JsonlRobot(arg or None)
    if kind == "ros" and arg:
        return RosRobot(arg, **kwargs)
    raise ValueError(f"spec={spec!r} is not known; expected jsonl, jsonl:PATH, "
                     "ros:ws://HOST:PORT or sim")
