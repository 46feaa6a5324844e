"""The argument types of the subcommands: each takes an option's text and returns its value,
or raises :class:`argparse.ArgumentTypeError` with a message naming the bad value and the
expected form (argparse prefixes it with the option)."""

from __future__ import annotations

import argparse
import math

__all__ = ["COLUMN_NAMES", "MAX_LIST_VALUES", "class_names", "columns", "count", "frame_size",
           "int_list", "jpeg_quality", "n_jobs", "non_negative_float", "port", "positive",
           "positive_float", "rect", "seconds", "seed"]


# The integer and number options take ASCII text only: Python's int() and float() also
# take digit-group underscores ("1_0" is 10) and the digits of every script (full-width
# "\uff11" is 1), so a typo or a pasted look-alike would pass as another value.
def _to_int(text) -> int:
    """``int(text, 10)`` of ASCII digits only (no underscores); ValueError otherwise."""
    t = str(text)
    if not t.isascii() or "_" in t:
        raise ValueError(f"{text!r} is not written in ASCII digits")
    return int(t, 10)


def _to_float(text) -> float:
    """``float(text)`` of ASCII text only (no underscores); ValueError otherwise."""
    t = str(text)
    if not t.isascii() or "_" in t:
        raise ValueError(f"{text!r} is not written in ASCII digits")
    return float(t)


def _integer(text: str, hint: str = "") -> int:
    try:
        return _to_int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer{hint}") from None


def _number(text: str, what: str = "a number") -> float:
    try:
        return _to_float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None


def seed(text: str) -> int:
    """A seed: an integer in [0, 2**32)."""
    value = _integer(text, "; give a seed such as 0")
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"{value} should be in [0, 2**32)")
    return value


def n_jobs(text: str) -> int:
    """A number of processes: a positive integer, or -1 for all cores."""
    value = _integer(text, "; give a number of processes, or -1 for all cores")
    if value == 0 or value < -1:
        raise argparse.ArgumentTypeError(
            f"{value} should be a positive number of processes, or -1 for all cores")
    return value


def positive(text: str) -> int:
    """A positive integer."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} should be a positive integer")
    return value


def jpeg_quality(text: str) -> int:
    """A JPEG quality: an integer from 1 to 95 (Pillow's useful range)."""
    value = positive(text)
    if value > 95:
        raise argparse.ArgumentTypeError(f"{value} should be from 1 to 95")
    return value


def count(text: str) -> int:
    """A count that may be zero: an integer >= 0."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} should be 0 or more")
    return value


def positive_float(text: str) -> float:
    """A number > 0."""
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{value} should be > 0")
    return value


def non_negative_float(text: str) -> float:
    """A number >= 0."""
    value = _number(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{value} should be >= 0")
    return value


def seconds(text: str) -> float:
    """A positive number of seconds."""
    value = _number(text, "a number of seconds")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{value} should be a positive number of seconds")
    return value


def port(text: str) -> int:
    """A TCP port in [0, 65535] (0: any free port)."""
    try:
        value = _to_int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= value < 65536:
        raise argparse.ArgumentTypeError(
            f"{value} should be in [0, 65535] (0: any free port)")
    return value


def frame_size(text: str) -> tuple:
    """``"162x118"`` -> ``(162, 118)``: width and height in [32, 1024]."""
    w, x, h = text.lower().partition("x")
    try:
        size = (_to_int(w), _to_int(h))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not WIDTHxHEIGHT; write e.g. 162x118") from None
    if not x or not all(32 <= v <= 1024 for v in size):
        raise argparse.ArgumentTypeError(
            f"{text!r}: width and height should be in [32, 1024], e.g. 162x118")
    return size


def class_names(text: str) -> list:
    """``"five,fist,V"`` -> ``["five", "fist", "V"]`` (at least one name)."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r} names no class; write e.g. five,fist,V")
    return names


MAX_LIST_VALUES = 1000  # values of one grid option: a longer sweep would not end


def int_list(text: str) -> list:
    """``"1-14"``, ``"4,6,8,12"`` or ``"1-4,8"`` -> a list of distinct positive ints, in
    the order first given; at most ``MAX_LIST_VALUES`` of them (checked before a range is
    expanded; de-duplicated in linear time)."""
    out = {}  # an ordered set
    for part in str(text).split(","):
        part = part.strip()
        lo, dash, hi = part.partition("-")
        try:
            first = _to_int(lo)
            last = _to_int(hi) if dash else first
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{part!r} is not an integer or a range; write e.g. 1-14 or 4,6,8,12") from None
        if last < first:
            raise argparse.ArgumentTypeError(
                f"range {part!r} is empty (it runs downwards); write e.g. 1-14")
        if first < 1:
            raise argparse.ArgumentTypeError(f"{first} in {text!r} should be a positive "
                                             "integer")
        if last - first + 1 > MAX_LIST_VALUES:
            raise argparse.ArgumentTypeError(
                f"range {part!r} has {last - first + 1} values; expected at most "
                f"{MAX_LIST_VALUES} per option")
        out.update(dict.fromkeys(range(first, last + 1)))
        if len(out) > MAX_LIST_VALUES:
            raise argparse.ArgumentTypeError(
                f"{text[:40]!r}{'...' if len(text) > 40 else ''} has more than "
                f"{MAX_LIST_VALUES} distinct values; expected at most {MAX_LIST_VALUES} "
                "per option")
    return list(out)


COLUMN_NAMES = ("file", "gesture", "object", "stability", "group", "pose")


def columns(text: str) -> dict:
    """``gesture=class_name,group=subject`` -> ``{"gesture": "class_name", ...}``."""
    out = {}
    for part in text.split(","):
        ours, eq, theirs = part.partition("=")
        ours, theirs = ours.strip(), theirs.strip()
        if not eq or not ours or not theirs:
            raise argparse.ArgumentTypeError(
                f"{part.strip()!r} is not OURS=CSV_COLUMN; write e.g. "
                "gesture=class_name,group=subject")
        if ours not in COLUMN_NAMES:
            raise argparse.ArgumentTypeError(
                f"{ours!r} is not one of {', '.join(COLUMN_NAMES)}")
        if ours in out:
            raise argparse.ArgumentTypeError(f"{ours!r} is named twice")
        out[ours] = theirs
    return out


_RECT_FORM = ("X,Y,W,H: four whole pixels (e.g. 80,40,480,400) or four fractions of the "
              "frame, each written with a dot (e.g. 0.125,0.1,0.75,0.8)")


def rect(text: str) -> tuple:
    """``--rect X,Y,W,H``: the processing rectangle, left, top, width and height.

    Pixels when all four values are whole numbers without a dot (``80,40,480,400``: ints,
    x, y >= 0 and w, h >= 1); fractions of the frame's width and height when all four are
    written with a dot (``0.125,0.1,0.75,0.8``: floats in [0, 1], w, h > 0, x + w <= 1 and
    y + h <= 1).  A mix of the two is refused, so ``0,0,1,1`` (one pixel) and
    ``0.0,0.0,1.0,1.0`` (the whole frame) cannot be confused.  Returns the tuple that
    :class:`vplnet.data.Window` takes as ``rect``.
    """
    parts = [t.strip() for t in str(text).split(",")]
    if len(parts) != 4 or not all(parts):
        raise argparse.ArgumentTypeError(f"{text!r} is not {_RECT_FORM}")
    dotted = ["." in t for t in parts]
    if any(dotted) and not all(dotted):
        raise argparse.ArgumentTypeError(
            f"{text!r} mixes pixels and fractions; write all four values with a dot for "
            "fractions of the frame (e.g. 0.0,0.1,0.8,0.9) or all four as whole pixels "
            "(e.g. 0,48,512,384)")
    if all(dotted):
        values = []
        for t in parts:
            try:
                v = _to_float(t)
            except ValueError:
                v = math.nan
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise argparse.ArgumentTypeError(
                    f"{text!r}: {t!r} is not a fraction in [0, 1]; fractions of the frame "
                    "are in [0, 1] (whole pixels are written without a dot)")
            values.append(v)
        x, y, w, h = values
        if w == 0 or h == 0:
            raise argparse.ArgumentTypeError(
                f"{text!r}: the width and height should be > 0")
        if x + w > 1 + 1e-9 or y + h > 1 + 1e-9:
            raise argparse.ArgumentTypeError(
                f"{text!r} reaches outside the frame (x + w = {x + w:g}, y + h = {y + h:g}); "
                "fractions need x + w <= 1 and y + h <= 1")
        return (x, y, w, h)
    values = []
    for t in parts:
        try:
            values.append(_to_int(t))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r}: {t!r} is not a whole number of pixels; expected "
                f"{_RECT_FORM}") from None
    x, y, w, h = values
    if x < 0 or y < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: x and y should be >= 0 (pixels from "
                                         "the frame's left and top edges)")
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: the width and height should be at "
                                         "least 1 pixel")
    return (x, y, w, h)
