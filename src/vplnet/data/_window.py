"""The processing window: from a camera frame to the VPL's input vector.

Heidemann & Ritter (2003) classify the grey values of a "processing rectangle" covering most
of the hand-camera image, sub-sampled to 81 x 59 pixels, so a window is a vector in R^4779.
:class:`Window` is that preprocessing as a small, frozen, JSON-serialisable object, so that
training, ``predict`` and a live loop use exactly the same steps:

1. **grey**: a 2-D array is taken as grey; an ``(H, W, 3)`` RGB or ``(H, W, 4)`` RGBA array
   is converted with the ITU-R 601-2 luma weights (``L = 0.299 R + 0.587 G + 0.114 B``,
   alpha ignored) -- for ``uint8`` input through Pillow's ``convert("L")``, exactly as image
   files are read by :func:`~vplnet.data.load_image_set`;
2. **scale**: ``uint8`` / ``uint16`` are divided by 255 / 65535; float input must already be
   in [0, 1];
3. **crop** to the processing rectangle ``rect`` (the whole frame when ``None``);
4. **fit** into ``size``: ``"letterbox"`` keeps the aspect ratio and centres the scaled crop
   on black (0.0); ``"stretch"`` scales width and height independently;
5. **resample** with Pillow on float32 data (no 8-bit rounding): the ``BOX`` filter (the
   area average of the covered source pixels) when the crop is reduced in both directions,
   else ``BILINEAR`` (Pillow's filters widen their support when reducing, so they
   anti-alias);
6. **normalise** (optional, over the whole window): ``"zscore"`` (zero mean, unit standard
   deviation; a constant window becomes all zeros) or ``"minmax"`` (stretched to [0, 1]; a
   constant window becomes all zeros).

The result is float32 in [0, 1] (any real value with ``normalize="zscore"``), of shape
``(height, width)``; :meth:`Window.apply_many` flattens windows row by row into the rows of
``X``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

import numpy as np
from PIL import Image

_FITS = ("letterbox", "stretch")
_NORMALIZE = (None, "zscore", "minmax")
_LUMA = np.array([0.299, 0.587, 0.114])


def _round_half_up(v):
    return int(math.floor(v + 0.5))


def _check_size(size):
    if isinstance(size, (str, bytes)) or not hasattr(size, "__len__") or len(size) != 2:
        raise ValueError(
            f"Window size={size!r} is not a pair; expected (width, height) in pixels, "
            "e.g. (81, 59).")
    out = []
    for v in size:
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
            raise ValueError(
                f"Window size={tuple(size)!r} must be two positive integers (width, height); "
                f"got {v!r}.")
        out.append(int(v))
    return tuple(out)


def _check_rect(rect):
    if rect is None:
        return None
    if isinstance(rect, (str, bytes)) or not hasattr(rect, "__len__") or len(rect) != 4:
        raise ValueError(
            f"Window rect={rect!r} is not (x, y, w, h); expected four integers (pixels) or "
            "four floats in [0, 1] (fractions of the frame), or None for the whole frame.")
    vals = tuple(rect)
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise ValueError(
                f"Window rect={vals!r}: {v!r} is not a finite number; expected (x, y, w, h).")
    if all(isinstance(v, numbers.Integral) for v in vals):
        x, y, w, h = (int(v) for v in vals)
        if x < 0 or y < 0 or w < 1 or h < 1:
            raise ValueError(
                f"Window rect={vals!r} in pixels needs x, y >= 0 and w, h >= 1.")
        return (x, y, w, h)
    x, y, w, h = (float(v) for v in vals)
    if not (0 <= x <= 1 and 0 <= y <= 1 and 0 < w <= 1 and 0 < h <= 1):
        raise ValueError(
            f"Window rect={vals!r} in fractions of the frame needs 0 <= x, y <= 1 and "
            "0 < w, h <= 1 (integers for pixels: all four values must be ints).")
    if x + w > 1 + 1e-9 or y + h > 1 + 1e-9:
        raise ValueError(
            f"Window rect={vals!r} reaches outside the frame (x + w = {x + w:g}, "
            f"y + h = {y + h:g}); fractions must satisfy x + w <= 1 and y + h <= 1.")
    return (x, y, w, h)


@dataclass(frozen=True)
class Window:
    """The processing rectangle, grey conversion, fit and sub-sampling of one frame.

    Parameters
    ----------
    size : (int, int), default (81, 59)
        Output ``(width, height)`` in pixels; windows are arrays of shape ``(height, width)``
        and vectors of length ``width * height`` (4779 for the paper's 81 x 59).
    rect : (x, y, w, h) or None, default None
        The processing rectangle: four ``int`` in pixels of the frame, or four ``float`` in
        [0, 1] as fractions of the frame width / height (then pixel edges are rounded half
        up: columns ``round(x * W)`` to ``round((x + w) * W)``).  ``None`` is the whole
        frame.  Note that ``(0, 0, 1, 1)`` (ints) is one pixel; ``(0.0, 0.0, 1.0, 1.0)`` is
        the whole frame.
    fit : {"letterbox", "stretch"}, default "letterbox"
        ``"letterbox"`` keeps the aspect ratio and pads with black (0.0), centred;
        ``"stretch"`` fills the window, distorting the aspect ratio.
    normalize : {None, "zscore", "minmax"}, default None
        Optional per-window normalisation after resampling (see the module notes).

    Examples
    --------
    >>> import numpy as np
    >>> from vplnet.data import Window
    >>> w = Window()
    >>> w.apply(np.full((50, 100), 255, dtype=np.uint8)).shape
    (59, 81)
    >>> Window.from_dict(w.to_dict()) == w
    True
    """

    size: tuple = (81, 59)
    rect: tuple | None = None
    fit: str = "letterbox"
    normalize: str | None = None

    def __post_init__(self):
        object.__setattr__(self, "size", _check_size(self.size))
        object.__setattr__(self, "rect", _check_rect(self.rect))
        if not isinstance(self.fit, str) or self.fit not in _FITS:
            raise ValueError(f"Window fit={self.fit!r} is not known; expected one of {_FITS}.")
        if self.normalize is not None and (
                not isinstance(self.normalize, str) or self.normalize not in _NORMALIZE):
            raise ValueError(
                f"Window normalize={self.normalize!r} is not known; expected one of "
                f"{list(_NORMALIZE)}.")

    @property
    def shape(self):
        """``(height, width)`` of one window."""
        return (self.size[1], self.size[0])

    @property
    def n_features(self):
        """Length of one flattened window, ``width * height``."""
        return self.size[0] * self.size[1]

    # -- serialisation ------------------------------------------------------------------
    def to_dict(self):
        """The window as a JSON-compatible dict (lists, str, None), for model files.

        Returns
        -------
        d : dict
            Keys ``size``, ``rect``, ``fit``, ``normalize``.
        """
        return {"size": list(self.size), "rect": None if self.rect is None else list(self.rect),
                "fit": self.fit, "normalize": self.normalize}

    @classmethod
    def from_dict(cls, d):
        """Rebuild a window from :meth:`to_dict` output (e.g. after ``json.loads``).

        Parameters
        ----------
        d : mapping
            Keys among ``size``, ``rect``, ``fit``, ``normalize``; missing keys take the
            defaults.

        Raises
        ------
        ValueError
            ``d`` is not a mapping, has an unknown key, or a field value is invalid.
        """
        if not hasattr(d, "keys"):
            raise ValueError(f"Window.from_dict needs a dict; got {type(d).__name__}.")
        known = [f.name for f in fields(cls)]
        unknown = sorted(str(k) for k in d.keys() if k not in known)
        if unknown:
            raise ValueError(f"Window.from_dict: unknown field(s) {unknown}; expected some of "
                             f"{known}.")
        kwargs = dict(d)
        for key in ("size", "rect"):
            if isinstance(kwargs.get(key), list):
                kwargs[key] = tuple(kwargs[key])
        return cls(**kwargs)

    # -- processing -----------------------------------------------------------------------
    def _grey(self, image):
        if isinstance(image, Image.Image):  # as files are read: Pillow's 8-bit grey
            if image.mode in ("I", "F") or image.mode.startswith("I;"):
                raise ValueError(f"PIL image mode {image.mode!r} is not 8 bit per channel; "
                                 "pass it as a numpy array (uint16 or float in [0, 1]).")
            image = image if image.mode == "L" else image.convert("L")
        a = np.asarray(image)
        if a.ndim == 3 and a.shape[2] == 1:
            a = a[:, :, 0]
        if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (3, 4))):
            raise ValueError(
                f"image has shape {a.shape}; expected (H, W) grey, (H, W, 3) RGB or "
                "(H, W, 4) RGBA.")
        if a.shape[0] < 1 or a.shape[1] < 1:
            raise ValueError(f"image has shape {a.shape}; it is empty.")
        if a.dtype == np.uint8:
            if a.ndim == 3:
                a = np.asarray(Image.fromarray(np.ascontiguousarray(a[:, :, :3])).convert("L"))
            return a.astype(np.float32) / np.float32(255)
        if a.dtype == np.uint16:
            g = a.astype(np.float64) / 65535.0
        elif a.dtype == np.bool_:
            g = a.astype(np.float64)
        elif np.issubdtype(a.dtype, np.floating):
            g = a.astype(np.float64)
            if not np.isfinite(g).all():
                raise ValueError("image has NaN or infinite values; expected floats in [0, 1].")
            lo, hi = float(g.min()), float(g.max())
            if lo < 0 or hi > 1:
                raise ValueError(
                    f"float image has values in [{lo:g}, {hi:g}]; expected [0, 1] (divide "
                    "8-bit data by 255, or pass it as uint8).")
        else:
            raise ValueError(
                f"image has dtype {a.dtype}; expected uint8, uint16, bool or float in [0, 1] "
                "(e.g. convert 8-bit integer data with .astype(np.uint8)).")
        if g.ndim == 3:
            g = g[:, :, :3] @ _LUMA
        return g.astype(np.float32)

    def crop_box(self, height, width):
        """The processing rectangle in a ``height`` x ``width`` frame, in whole pixels.

        Parameters
        ----------
        height, width : int
            The frame's size.

        Returns
        -------
        (x0, y0, x1, y1) : tuple of int
            The columns ``x0:x1`` and rows ``y0:y1`` that :meth:`apply` cuts (the whole
            frame without a ``rect``; fractions rounded half up, at least one pixel).

        Raises
        ------
        ValueError
            A ``rect`` in pixels that reaches outside the frame.
        """
        H, W = int(height), int(width)
        if self.rect is None:
            return 0, 0, W, H
        if all(isinstance(v, int) for v in self.rect):
            x, y, w, h = self.rect
            if x + w > W or y + h > H:
                raise ValueError(
                    f"Window rect={self.rect} (pixels) reaches outside the image of "
                    f"{W} x {H} pixels (width x height).")
            return x, y, x + w, y + h
        fx, fy, fw, fh = self.rect
        x0, y0 = _round_half_up(fx * W), _round_half_up(fy * H)
        x1 = min(W, max(x0 + 1, _round_half_up((fx + fw) * W)))
        y1 = min(H, max(y0 + 1, _round_half_up((fy + fh) * H)))
        return min(x0, x1 - 1), min(y0, y1 - 1), x1, y1

    def _crop(self, g):
        x0, y0, x1, y1 = self.crop_box(*g.shape)
        return g[y0:y1, x0:x1]

    def apply(self, image):
        """One frame to one window.

        Parameters
        ----------
        image : array-like of shape (H, W), (H, W, 3) or (H, W, 4), or PIL.Image.Image
            Grey, RGB or RGBA; ``uint8``, ``uint16``, ``bool`` or float in [0, 1].  A PIL
            image (any 8-bit mode, palette included) is converted with ``convert("L")``.
            It is not changed.

        Returns
        -------
        window : ndarray of shape (height, width), float32
            In [0, 1] unless ``normalize="zscore"``.

        Raises
        ------
        ValueError
            Bad shape, dtype or value range, or a pixel ``rect`` outside the image.
        """
        g = self._crop(self._grey(image))
        h, w = g.shape
        out_w, out_h = self.size
        if self.fit == "stretch":
            nw, nh = out_w, out_h
        else:
            s = min(out_w / w, out_h / h)
            nw = min(out_w, max(1, _round_half_up(w * s)))
            nh = min(out_h, max(1, _round_half_up(h * s)))
        if (nw, nh) == (w, h):
            scaled = g
        else:
            resample = (Image.Resampling.BOX if nw <= w and nh <= h
                        else Image.Resampling.BILINEAR)
            scaled = np.asarray(
                Image.fromarray(np.ascontiguousarray(g, dtype=np.float32)).resize(
                    (nw, nh), resample=resample), dtype=np.float32)
        if (nw, nh) == (out_w, out_h):
            out = np.array(scaled, dtype=np.float32)
        else:
            out = np.zeros((out_h, out_w), dtype=np.float32)
            x0, y0 = (out_w - nw) // 2, (out_h - nh) // 2
            out[y0:y0 + nh, x0:x0 + nw] = scaled
        np.clip(out, 0.0, 1.0, out=out)
        if self.normalize == "zscore":
            mean, std = float(out.mean(dtype=np.float64)), float(out.std(dtype=np.float64))
            out = ((out - mean) / std).astype(np.float32) if std > 0 else np.zeros_like(out)
        elif self.normalize == "minmax":
            lo, hi = float(out.min()), float(out.max())
            out = ((out - lo) / (hi - lo)).astype(np.float32) if hi > lo else np.zeros_like(out)
        return out

    def apply_many(self, images):
        """Several frames to the rows of a window matrix.

        Parameters
        ----------
        images : iterable of array-like, or ndarray of shape (n, H, W) or (n, H, W, C)
            Frames as accepted by :meth:`apply`; they may differ in size.

        Returns
        -------
        X : ndarray of shape (n, width * height), float32
            Row ``i`` is ``apply(images[i]).ravel()``.
        """
        rows = []
        for i, image in enumerate(images):
            try:
                rows.append(self.apply(image).ravel())
            except ValueError as e:
                raise ValueError(f"images[{i}]: {e}") from None
        if not rows:
            return np.zeros((0, self.n_features), dtype=np.float32)
        return np.stack(rows)
