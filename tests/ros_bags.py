"""ROS 2 messages and bags for the tests: the message definitions, raw and compressed image
messages built from frames, and MCAP bags written with the ``mcap`` and ``mcap_ros2``
writers (real CDR-encoded messages, as ``ros2 bag record -s mcap`` writes them).

Reused by the tests of the ROS image source, the MCAP source, ``vplnet data from-bag`` and
the recorder.
"""

from __future__ import annotations

import numpy as np

_SEPARATOR = "=" * 80

TIME_MSGDEF = "int32 sec\nuint32 nanosec\n"
HEADER_MSGDEF = "builtin_interfaces/Time stamp\nstring frame_id\n"
_IMAGE_FIELDS = ("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
                 "uint8 is_bigendian\nuint32 step\nuint8[] data\n")
_COMPRESSED_FIELDS = "std_msgs/Header header\nstring format\nuint8[] data\n"


def _msgdef(fields):
    """A ROS 2 message definition with its dependencies appended, as rosbag2 stores it."""
    return (f"{fields}{_SEPARATOR}\nMSG: std_msgs/Header\n{HEADER_MSGDEF}"
            f"{_SEPARATOR}\nMSG: builtin_interfaces/Time\n{TIME_MSGDEF}")


IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
IMAGE_MSGDEF = _msgdef(_IMAGE_FIELDS)
COMPRESSED_MSGDEF = _msgdef(_COMPRESSED_FIELDS)
STRING_TYPE = "std_msgs/msg/String"
STRING_MSGDEF = "string data\n"

_CHANNELS = {"mono8": 1, "mono16": 1, "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}


def header(stamp_ns, *, ros=2, frame_id="hand_camera"):
    """A ``std_msgs/Header`` as a dict: ROS 2 ``sec``/``nanosec`` or ROS 1 ``secs``/``nsecs``."""
    sec, nsec = divmod(int(stamp_ns), 10**9)
    stamp = {"sec": sec, "nanosec": nsec} if ros == 2 else {"secs": sec, "nsecs": nsec}
    return {"stamp": stamp, "frame_id": frame_id}


def make_frame(height=24, width=32, *, channels=3, seed=0, dtype=np.uint8):
    """A deterministic random frame: ``(H, W)`` for ``channels=1``, else ``(H, W, channels)``."""
    rng = np.random.default_rng(seed)
    high = 65536 if dtype == np.uint16 else 256
    shape = (height, width) if channels == 1 else (height, width, channels)
    return rng.integers(0, high, size=shape).astype(dtype)


def raw_image(pixels, encoding, *, stamp_ns=0, ros=2, padding=0, bigendian=False):
    """A ``sensor_msgs/Image`` dict holding ``pixels`` as they are in ``encoding``.

    ``pixels`` are the channel values in the encoding's order (BGR for bgr8, uint16 for
    mono16); ``padding`` bytes of junk end every row (``step`` says so), and mono16 is
    written big-endian with ``bigendian=True``.
    """
    pixels = np.asarray(pixels)
    h, w = pixels.shape[:2]
    if encoding == "mono16":
        row = pixels.astype(">u2" if bigendian else "<u2").reshape(h, -1).view(np.uint8)
    else:
        row = pixels.astype(np.uint8).reshape(h, -1)
    if padding:
        row = np.concatenate([row, np.full((h, padding), 0xAB, dtype=np.uint8)], axis=1)
    return {"header": header(stamp_ns, ros=ros), "height": h, "width": w,
            "encoding": encoding, "is_bigendian": int(bigendian), "step": row.shape[1],
            "data": row.tobytes()}


def write_bag(path, messages, *, chunk_size=1024 * 1024, compression=None):
    """Write ``messages`` into the MCAP file ``path`` with ``mcap_ros2``'s writer.

    Parameters
    ----------
    messages : iterable of (topic, type, message dict, log_time_ns)
        ``type``: ``IMAGE_TYPE``, ``COMPRESSED_TYPE`` or ``STRING_TYPE``.
    chunk_size : int
    compression : mcap.writer.CompressionType, optional
        Default zstd (as ``mcap_ros2`` writes).
    """
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    msgdefs = {IMAGE_TYPE: IMAGE_MSGDEF, COMPRESSED_TYPE: COMPRESSED_MSGDEF,
               STRING_TYPE: STRING_MSGDEF}
    with open(path, "wb") as fh:
        writer = Writer(fh, chunk_size=chunk_size,
                        compression=CompressionType.ZSTD if compression is None else compression)
        schemas = {}
        for topic, type_, message, log_time in messages:
            if type_ not in schemas:
                schemas[type_] = writer.register_msgdef(type_, msgdefs[type_])
            writer.write_message(topic, schemas[type_], message, log_time=int(log_time))
        writer.finish()
    return path
