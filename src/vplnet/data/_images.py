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
            im = Image.open(f)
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
    if isinstance(e, FileNotFoundError) or getattr(e, "kind", None) == "missing":
        return "the file is missing"
    if isinstance(e, FileRefused):
        return e.reason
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
