"""Reading one image file: the one reader of image sets, ``vplnet predict`` and the live
folder source, with the bounds of what an image may be (docs/security.md)."""

from __future__ import annotations

import warnings

import numpy as np
from PIL import Image

from vplnet._files import FileRefused, open_regular

IMAGE_SUFFIXES = frozenset(
    {".png", ".jpg", ".jpeg", ".bmp", ".gif", ".tif", ".tiff", ".pgm", ".ppm", ".pbm",
     ".pnm", ".webp"})
WIDE_MODES = ("I", "F")  # Pillow's modes of more than 8 bits per channel

# Bounds of one image (see docs/security.md, "Files vplnet reads"); they also hold for the
# images decoded from ROS messages (vplnet.data._ros_images).
MAX_IMAGE_BYTES = 256 * 2**20  # one image file
MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS or 89_478_485  # Pillow's bomb limit, ~ 9459^2
READABLE = "PNG, JPEG, BMP, GIF, TIFF, PNM or WebP"  # what IMAGE_SUFFIXES name

# What a file that is no image often is instead, by its first bytes (for the message).
_MAGIC = (
    (b"%PDF", "a PDF document"),
    (b"PK\x03\x04", "a ZIP archive (a .npz model file is one)"),
    (b"\x1f\x8b", "a gzip file"),
    (b"\x93NUMPY", "a numpy .npy array"),
    (b"\x89MCAP", "an MCAP file (a ROS 2 bag: read it with vplnet data from-bag)"),
    (b"\x89HDF", "an HDF5 file"),
    (b"\x1aE\xdf\xa3", "a Matroska / WebM video"),
    (b"SQLite format 3\x00", "an SQLite database (a ROS 2 .db3 bag?)"),
)


class NotAnImage(ValueError):
    """A file Pillow cannot identify as an image; the message says what it seems to be."""


def _what_it_is(head):
    """What a file starting with the bytes ``head`` seems to be, in words."""
    if not head:
        return "it is empty (0 bytes)"
    for magic, kind in _MAGIC:
        if head.startswith(magic):
            return f"it is {kind}"
    if head[4:8] == b"ftyp":
        brand = head[8:12].decode("ascii", "replace")
        return f"it is an ISO media file (MP4 / QuickTime / HEIF, brand {brand!r})"
    if head[:4] == b"RIFF" and head[8:12] != b"WEBP":
        return f"it is a RIFF file ({head[8:12].decode('ascii', 'replace')!r}: audio or video)"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:  # perhaps cut in the middle of a character
        try:
            text = head[:-3].decode("utf-8")
        except UnicodeDecodeError:
            text = None
    if text is not None and text.strip() and all(c.isprintable() or c in "\t\r\n"
                                                 for c in text):
        return f"it is text, starting {head[:24]!r}"
    return f"it starts with {head[:16]!r}"


def read_grey(path):
    """Decode one image file to an 8-bit grey array of shape (H, W); OSError/ValueError if bad.

    The one image reader of vplnet (image sets, ``vplnet predict``, the live folder
    source): a regular file of at most ``MAX_IMAGE_BYTES`` (never a FIFO or a device,
    :class:`~vplnet._files.FileRefused` otherwise), at most ``MAX_IMAGE_PIXELS``
    pixels (checked from the header, before decoding), 8 bits per channel.
    """
    with open_regular(path, max_bytes=MAX_IMAGE_BYTES, expected="an image file") as f:
        with warnings.catch_warnings():  # the size is checked below, with a clear message
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            try:
                im = Image.open(f)
            except Image.UnidentifiedImageError:  # Pillow's message names only the fd
                f.seek(0)
                raise NotAnImage(f"not an image Pillow can read (expected {READABLE}); "
                                 f"{_what_it_is(f.read(64))}") from None
        with im:
            w, h = im.size
            if w * h > MAX_IMAGE_PIXELS:
                raise ValueError(f"the image is {w} x {h} pixels; expected at most "
                                 f"{MAX_IMAGE_PIXELS} pixels (a camera frame is far "
                                 "smaller)")
            im.load()
            if im.mode in WIDE_MODES or im.mode.startswith("I;"):
                raise ValueError(
                    f"image mode {im.mode!r} is not 8 bit per channel; expected L, RGB, "
                    "RGBA, P, LA, 1 or CMYK (convert 16-bit or float images to 8 bit first)")
            grey = im if im.mode == "L" else im.convert("L")
            return np.array(grey, dtype=np.uint8)


def decode_error(e):
    """Why one image could not be read, in words (the reader's exception ``e``)."""
    if isinstance(e, FileNotFoundError) or getattr(e, "kind", None) == "missing":
        return "the file is missing"
    if isinstance(e, FileRefused):
        return e.reason
    if isinstance(e, NotAnImage):
        return str(e)
    return f"cannot read the image ({type(e).__name__}: {e})"


class ImageReadError(ValueError):
    """An image file that cannot be read: missing, refused (not a regular file, too large)
    or not decodable.  The message is ``"<path>: <reason>"``; ``path`` and ``reason`` are
    attributes."""

    def __init__(self, path, reason):
        self.path, self.reason = path, reason
        super().__init__(f"{path}: {reason}")


def read_grey_image(path):
    """Read one image file as the 8-bit grey array the windows are cut from.

    The image reader of image sets, ``vplnet predict`` and the live folder source: a regular
    file (never a FIFO or a device) of at most 256 MiB, at most Pillow's decompression-bomb
    limit of pixels (checked from the header, before decoding), 8 bits per channel; colour
    images are converted to grey.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    image : ndarray of shape (height, width), uint8

    Raises
    ------
    ImageReadError
        The file is missing, refused or not an image of 8 bits per channel; the message
        names the file and why.
    """
    try:
        return read_grey(path)
    except Exception as e:  # noqa: BLE001 -- any decoder failure: name the file and why
        raise ImageReadError(path, decode_error(e)) from None
