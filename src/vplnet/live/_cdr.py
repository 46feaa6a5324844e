"""CDR serialisation of the four ROS 2 message types a recording holds.

A recording (:class:`~vplnet.live.McapRecorder`) is written with ``mcap``'s own writer, whose
``flush()`` closes the chunk in progress (what keeps a killed run readable to its last
chunk); ``mcap_ros2``'s writer wraps it without exposing that.  So the messages are
serialised here: little-endian CDR (XCDR1, ``CDR_LE``: the 4-byte encapsulation header
``00 01 00 00``, every primitive aligned to its size counted from the end of that header),
as ROS 2's default middleware and ``mcap_ros2``'s decoder read it.  The types are fixed:
``std_msgs/msg/String``, ``sensor_msgs/msg/CompressedImage``, ``sensor_msgs/msg/Image`` and
``geometry_msgs/msg/TwistStamped``; the tests read every one back with ``mcap_ros2``'s
decoder.
"""

from __future__ import annotations

import struct

__all__ = ["compressed_image", "image", "string", "twist_stamped"]

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little-endian


class _Buffer:
    def __init__(self):
        self.parts = [_ENCAPSULATION]
        self.n = 0  # bytes after the encapsulation header (what alignment counts)

    def _put(self, b):
        self.parts.append(b)
        self.n += len(b)

    def _align(self, size):
        pad = -self.n % size
        if pad:
            self._put(b"\x00" * pad)

    def u8(self, v):
        self._put(struct.pack("<B", v))

    def i32(self, v):
        self._align(4)
        self._put(struct.pack("<i", v))

    def u32(self, v):
        self._align(4)
        self._put(struct.pack("<I", v))

    def f64s(self, *vs):
        self._align(8)
        self._put(struct.pack(f"<{len(vs)}d", *vs))

    def string(self, s):
        b = str(s).encode("utf-8")
        self.u32(len(b) + 1)
        self._put(b + b"\x00")

    def octets(self, b):
        self.u32(len(b))
        self._put(bytes(b))

    def header(self, sec, nanosec, frame_id):
        self.i32(sec)
        self.u32(nanosec)
        self.string(frame_id)

    def value(self):
        return b"".join(self.parts)


def _stamp(stamp_ns):
    return divmod(int(stamp_ns), 1_000_000_000)


def string(data: str) -> bytes:
    """``std_msgs/msg/String``."""
    b = _Buffer()
    b.string(data)
    return b.value()


def compressed_image(stamp_ns: int, frame_id: str, format: str, data: bytes) -> bytes:
    """``sensor_msgs/msg/CompressedImage``."""
    b = _Buffer()
    b.header(*_stamp(stamp_ns), frame_id)
    b.string(format)
    b.octets(data)
    return b.value()


def image(stamp_ns: int, frame_id: str, height: int, width: int, encoding: str,
          is_bigendian: int, step: int, data: bytes) -> bytes:
    """``sensor_msgs/msg/Image``."""
    b = _Buffer()
    b.header(*_stamp(stamp_ns), frame_id)
    b.u32(height)
    b.u32(width)
    b.string(encoding)
    b.u8(is_bigendian)
    b.u32(step)
    b.octets(data)
    return b.value()


def twist_stamped(stamp_ns: int, frame_id: str, linear, angular) -> bytes:
    """``geometry_msgs/msg/TwistStamped``: ``linear`` and ``angular`` as (x, y, z)."""
    b = _Buffer()
    b.header(*_stamp(stamp_ns), frame_id)
    b.f64s(*(float(v) for v in linear), *(float(v) for v in angular))
    return b.value()
