"""ROS image messages to frames and back: ``sensor_msgs/Image`` and ``CompressedImage``.

One decoder for every place a ROS image comes from: the rosbridge JSON of a topic (plain
dicts, ``uint8[]`` data as base64 text), the messages ``mcap_ros2`` decodes from a ROS 2
bag (objects with attributes) and what a recorder wrote.  A message is read through one
small adapter that takes a field from a mapping or an attribute alike.

What a decoded message gives is the frame convention of the live loop's sources and of
:class:`~vplnet.data.Window`: an ``(H, W)`` ``uint8`` grey frame or an ``(H, W, 3)``
``uint8`` RGB frame, with the stamp of ``header.stamp`` in nanoseconds (ROS 2 ``sec`` /
``nanosec`` or ROS 1 ``secs`` / ``nsecs``).

``sensor_msgs/Image``
    Encodings :data:`ROS_IMAGE_ENCODINGS`: ``mono8`` (grey), ``mono16`` (grey, 16 bit,
    ``is_bigendian`` respected), ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` (RGB; the alpha
    channel is dropped).  Rows are ``step`` bytes apart (row padding is skipped) and the
    data must hold exactly ``height * step`` bytes.  ``mono16`` becomes 8 bit by the full
    range, ``round(v / 257)`` (65535 -> 255, and an 8-bit value ``v`` stored as
    ``v * 257`` comes back exactly); there is no per-frame contrast stretch, so that a
    frame maps to the same grey values in training and live.  A sensor that uses only 10
    or 12 of the 16 bits gives dark frames: scale it on the robot side, or use
    ``Window(normalize="minmax")``.  Any other encoding (``16UC1`` depth, Bayer patterns,
    ``yuv422``, ...) is refused by name.
``sensor_msgs/CompressedImage``
    ``format`` containing ``jpeg`` / ``jpg`` or ``png``, as ROS writes it (``"jpeg"``,
    ``"png"``, ``"rgb8; jpeg compressed bgr8"``; an empty format is told by the data's
    own signature), decoded with Pillow: grey images stay grey, colour ones become RGB,
    16-bit grey PNGs are scaled as ``mono16``.  ``compressedDepth`` is refused.

Inputs are bounded as image files are (:func:`~vplnet.data.read_grey_image`): at most
256 MiB of data and Pillow's decompression-bomb limit of pixels (for compressed data from
the header, before decoding).

The encode side, :func:`encode_compressed_image`, makes the fields of a
``CompressedImage`` from a frame: lossless PNG by default, JPEG at a chosen quality.
"""

from __future__ import annotations

import base64
import binascii
import io
import numbers
import warnings
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from PIL import Image

from vplnet.data._images import MAX_IMAGE_BYTES, MAX_IMAGE_PIXELS

__all__ = ["ROS_IMAGE_ENCODINGS", "StampedFrame", "decode_image_message",
           "encode_compressed_image"]

#: The ``sensor_msgs/Image`` encodings :func:`decode_image_message` reads.
ROS_IMAGE_ENCODINGS = ("mono8", "mono16", "rgb8", "bgr8", "rgba8", "bgra8")
# bytes per pixel of each encoding
_PIXEL_BYTES = {"mono8": 1, "mono16": 2, "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}
_MISSING = object()


class StampedFrame(NamedTuple):
    """A frame with its time stamp.

    Attributes
    ----------
    stamp_ns : int
        ``header.stamp`` in nanoseconds since the epoch of the ROS clock.
    image : ndarray of shape (H, W) or (H, W, 3), uint8
        Grey or RGB.
    """

    stamp_ns: int
    image: np.ndarray


def _field(msg, name, what):
    """Field ``name`` of a message given as a mapping (rosbridge JSON) or an object."""
    value = msg.get(name, _MISSING) if isinstance(msg, Mapping) else getattr(msg, name, _MISSING)
    if value is _MISSING:
        raise ValueError(f"{what} has no field {name!r}")
    return value


def _has(msg, name):
    return name in msg if isinstance(msg, Mapping) else hasattr(msg, name)


def _int_field(msg, name, what, *, low=0, high=None):
    value = _field(msg, name, what)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{what} field {name!r} is {value!r}; expected an integer")
    value = int(value)
    if value < low or (high is not None and value > high):
        top = "" if high is None else f" and <= {high}"
        raise ValueError(f"{what} field {name!r} is {value}; expected an integer >= {low}{top}")
    return value


def _stamp_ns(msg, what):
    """``header.stamp`` in nanoseconds: ROS 2 ``sec``/``nanosec`` or ROS 1 ``secs``/``nsecs``."""
    stamp = _field(_field(msg, "header", what), "stamp", f"{what} header")
    where = f"{what} header.stamp"
    if _has(stamp, "sec"):
        sec, nsec = "sec", "nanosec"
    elif _has(stamp, "secs"):
        sec, nsec = "secs", "nsecs"
    else:
        raise ValueError(f"{where} has neither 'sec' (ROS 2) nor 'secs' (ROS 1); expected "
                         "{'sec': ..., 'nanosec': ...} or {'secs': ..., 'nsecs': ...}")
    seconds = _int_field(stamp, sec, where, low=-2**31)
    nanos = _int_field(stamp, nsec, where, high=999_999_999)
    return seconds * 1_000_000_000 + nanos


def _data_bytes(msg, what):
    """The ``data`` field as bytes: bytes-like, base64 text (rosbridge) or a list of ints."""
    data = _field(msg, "data", what)
    if isinstance(data, str):
        if len(data) > (MAX_IMAGE_BYTES + 2) // 3 * 4:
            raise ValueError(f"{what} data is {len(data):,} characters of base64; expected at "
                             f"most {MAX_IMAGE_BYTES:,} bytes of image data")
        try:
            return base64.b64decode(data, validate=True)
        except (binascii.Error, ValueError) as e:
            raise ValueError(f"{what} data is text but not base64 ({e}); expected the "
                             "image bytes (rosbridge sends uint8[] as base64)") from None
    if isinstance(data, (bytes, bytearray, memoryview)):
        data = bytes(data)
    elif isinstance(data, (list, tuple, np.ndarray)):
        arr = np.asarray(data)
        if arr.ndim != 1 or (arr.size and (arr.dtype.kind not in "iu" or arr.min() < 0
                                           or arr.max() > 255)):
            raise ValueError(f"{what} data is not a sequence of bytes (integers 0 to 255)")
        data = arr.astype(np.uint8).tobytes()
    else:
        raise ValueError(f"{what} data is {type(data).__name__}; expected bytes, base64 text "
                         "or a list of integers 0 to 255")
    if len(data) > MAX_IMAGE_BYTES:
        raise ValueError(f"{what} data is {len(data):,} bytes; expected at most "
                         f"{MAX_IMAGE_BYTES:,}")
    return data


def _scale16(values):
    """16-bit grey to 8 bit by the full range: round(v / 257), exact (no ties)."""
    return ((values.astype(np.uint32) + 128) // 257).astype(np.uint8)


def _decode_raw(msg, what):
    encoding = _field(msg, "encoding", what)
    if encoding not in _PIXEL_BYTES:
        raise ValueError(f"{what} encoding {encoding!r} is not supported; expected one of "
                         f"{', '.join(ROS_IMAGE_ENCODINGS)}")
    h = _int_field(msg, "height", what)
    w = _int_field(msg, "width", what)
    step = _int_field(msg, "step", what)
    if h == 0 or w == 0:
        raise ValueError(f"{what} is an empty image ({w} x {h} pixels)")
    if h * w > MAX_IMAGE_PIXELS:
        raise ValueError(f"{what} is {w} x {h} pixels; expected at most {MAX_IMAGE_PIXELS} "
                         "pixels (a camera frame is far smaller)")
    bpp = _PIXEL_BYTES[encoding]
    if step < w * bpp:
        raise ValueError(f"{what} step is {step} bytes; a row of {w} {encoding} pixels needs "
                         f"at least {w * bpp}")
    data = _data_bytes(msg, what)
    if len(data) != h * step:
        raise ValueError(f"{what} data is {len(data):,} bytes; expected height * step = "
                         f"{h} * {step} = {h * step:,}")
    rows = np.frombuffer(data, dtype=np.uint8).reshape(h, step)[:, :w * bpp]
    if encoding == "mono8":
        return rows.copy()
    if encoding == "mono16":
        big = _field(msg, "is_bigendian", what)
        if isinstance(big, bool):
            big = int(big)
        if not isinstance(big, numbers.Integral) or big not in (0, 1):
            raise ValueError(f"{what} field 'is_bigendian' is {big!r}; expected 0 or 1")
        return _scale16(rows.copy().view(">u2" if big else "<u2"))
    pixels = rows.reshape(h, w, bpp)
    order = {"rgb8": [0, 1, 2], "bgr8": [2, 1, 0], "rgba8": [0, 1, 2], "bgra8": [2, 1, 0]}
    return np.ascontiguousarray(pixels[:, :, order[encoding]])


def _compressed_formats(fmt, what):
    """Pillow's formats for the ``format`` field of a CompressedImage."""
    if not isinstance(fmt, str):
        raise ValueError(f"{what} format is {fmt!r}; expected text such as 'jpeg' or 'png'")
    low = fmt.lower()
    if "compresseddepth" in low:
        raise ValueError(f"{what} format {fmt!r} is a compressed depth image; expected a "
                         "camera image compressed as jpeg or png")
    if "jpeg" in low or "jpg" in low:
        return ("JPEG",)
    if "png" in low:
        return ("PNG",)
    if not low.strip():
        return ("JPEG", "PNG")
    raise ValueError(f"{what} format {fmt!r} is not supported; expected a format naming "
                     "jpeg, jpg or png (e.g. 'jpeg', 'png', 'rgb8; jpeg compressed bgr8')")


def _decode_compressed(msg, what):
    formats = _compressed_formats(_field(msg, "format", what), what)
    data = _data_bytes(msg, what)
    kind = " or ".join(formats)
    try:
        with warnings.catch_warnings():  # the size is checked below, with a clear message
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(io.BytesIO(data), formats=list(formats))
    except Image.DecompressionBombError as e:
        raise ValueError(f"{what} holds too large an image ({e})") from None
    except Exception as e:  # noqa: BLE001 -- any decoder failure: say what and why
        raise ValueError(f"{what} data is not a readable {kind} image ({type(e).__name__}: "
                         f"{e})") from None
    with im:
        w, h = im.size
        if w * h > MAX_IMAGE_PIXELS:
            raise ValueError(f"{what} is {w} x {h} pixels; expected at most "
                             f"{MAX_IMAGE_PIXELS} pixels (a camera frame is far smaller)")
        try:
            im.load()
        except Exception as e:  # noqa: BLE001 -- truncated or corrupt data
            raise ValueError(f"{what} data is not a readable {im.format} image "
                             f"({type(e).__name__}: {e})") from None
        mode = im.mode
        if mode == "L":
            return np.array(im, dtype=np.uint8)
        if mode.startswith("I;16"):
            return _scale16(np.array(im).astype(np.uint16))
        if mode in ("1", "LA", "La"):
            return np.array(im.convert("L"), dtype=np.uint8)
        if mode in ("RGB", "RGBA", "RGBa", "RGBX", "P", "PA", "CMYK", "YCbCr", "LAB", "HSV"):
            return np.array(im if mode == "RGB" else im.convert("RGB"), dtype=np.uint8)
        raise ValueError(f"{what} decodes to image mode {mode!r}; expected 8-bit grey or "
                         "colour, or 16-bit grey")


def decode_image_message(msg, *, name="message"):
    """The frame and stamp of a ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage``.

    Parameters
    ----------
    msg : mapping or object
        The message as rosbridge's JSON gives it (a dict; ``data`` as base64 text, bytes or
        a list of ints) or as ``mcap_ros2`` decodes it (fields as attributes).  A message
        with a ``format`` field is a ``CompressedImage``, one with ``encoding`` an
        ``Image``.
    name : str, default "message"
        How the message is named in errors (e.g. ``"bag.mcap /camera message 12"``).

    Returns
    -------
    frame : StampedFrame
        ``stamp_ns`` from ``header.stamp`` (ROS 1 or ROS 2); ``image`` of shape ``(H, W)``
        (mono8, mono16, grey JPEG or PNG) or ``(H, W, 3)`` RGB, ``uint8``.

    Raises
    ------
    ValueError
        A field missing or of the wrong type, an encoding or format that is not supported
        (named, with the supported ones), data of the wrong length (``height * step``),
        undecodable or too large data -- the message names ``name``, the field and the
        value.
    """
    if _has(msg, "format"):
        image = _decode_compressed(msg, f"{name} (sensor_msgs/CompressedImage)")
        return StampedFrame(_stamp_ns(msg, name), image)
    if _has(msg, "encoding"):
        image = _decode_raw(msg, f"{name} (sensor_msgs/Image)")
        return StampedFrame(_stamp_ns(msg, name), image)
    raise ValueError(f"{name} has neither 'format' nor 'encoding'; expected a "
                     "sensor_msgs/CompressedImage or sensor_msgs/Image message")


def _check_frame(image):
    image = np.asarray(image)
    if image.dtype != np.uint8 or not (image.ndim == 2 or (image.ndim == 3
                                                           and image.shape[2] == 3)):
        raise ValueError(f"image has shape {image.shape} and dtype {image.dtype}; expected "
                         "an (H, W) grey or (H, W, 3) RGB frame of uint8")
    if image.size == 0:
        raise ValueError(f"image has shape {image.shape}; expected a non-empty frame")
    return np.ascontiguousarray(image)


def encode_compressed_image(image, *, format="png", quality=90, stamp_ns=0,
                            frame_id="", ros=2):
    """The fields of a ``sensor_msgs/CompressedImage`` holding ``image``.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3), uint8
        A grey or RGB frame (the live loop's convention).
    format : {"png", "jpeg"}, default "png"
        ``"png"`` is lossless (decoding gives ``image`` back bit for bit; written with
        zlib level 1, fast); ``"jpeg"`` is lossy, at ``quality``.
    quality : int, default 90
        JPEG quality, 1 to 95 (Pillow's useful range); ignored for PNG.
    stamp_ns : int, default 0
        ``header.stamp`` in nanoseconds.
    frame_id : str, default ""
        ``header.frame_id``.
    ros : {2, 1}, default 2
        The stamp's field names: ROS 2 ``sec``/``nanosec`` or ROS 1 ``secs``/``nsecs``.

    Returns
    -------
    msg : dict
        ``{"header": {"stamp": {...}, "frame_id": ...}, "format": "png" or "jpeg",
        "data": bytes}`` -- what ``mcap_ros2``'s writer serialises; for rosbridge JSON,
        base64-encode ``data``.

    Raises
    ------
    ValueError
        An image that is not an (H, W) or (H, W, 3) uint8 frame, an unknown format, a bad
        quality or ``ros``.
    """
    image = _check_frame(image)
    if format not in ("png", "jpeg"):
        raise ValueError(f"format={format!r}; expected 'png' (lossless) or 'jpeg'")
    if isinstance(quality, bool) or not isinstance(quality, numbers.Integral) \
            or not 1 <= quality <= 95:
        raise ValueError(f"quality={quality!r}; expected an integer from 1 to 95")
    if ros not in (1, 2) or isinstance(ros, bool):
        raise ValueError(f"ros={ros!r}; expected 2 (sec, nanosec) or 1 (secs, nsecs)")
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, numbers.Integral):
        raise ValueError(f"stamp_ns={stamp_ns!r}; expected an integer (nanoseconds)")
    buf = io.BytesIO()
    im = Image.fromarray(image)
    if format == "png":
        im.save(buf, format="PNG", compress_level=1)
    else:
        im.save(buf, format="JPEG", quality=int(quality))
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    stamp = {"sec": sec, "nanosec": nsec} if ros == 2 else {"secs": sec, "nsecs": nsec}
    return {"header": {"stamp": stamp, "frame_id": str(frame_id)}, "format": format,
            "data": buf.getvalue()}
