"""Descriptors named in one line of text, for the command line and configuration files.

``raw`` | ``hog`` | ``hog:orientations=12,pixels_per_cell=6x6,block_norm=L2`` -- a
descriptor's name (case-insensitive) and, after a colon, its parameters as ``name=value``
pairs: integers, floats, ``AxB`` pairs of integers (``8x8``) and words.  The window shape
comes from the processing window, not from the text.
"""

from __future__ import annotations

import re

from ._base import Raw, WindowDescriptor, check_window_shape
from ._registry import DESCRIPTORS, descriptor_from_dict

__all__ = ["descriptor_param", "describe_descriptor", "parse_descriptor"]

_PAIR = re.compile(r"^(\d+)[xX](\d+)$")
_INT = re.compile(r"^[+-]?\d+$")
_FLOAT = re.compile(r"^[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?$")


def _value(text):
    if m := _PAIR.match(text):
        return [int(m.group(1)), int(m.group(2))]
    if _INT.match(text):
        return int(text)
    if _FLOAT.match(text):
        return float(text)
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    if text.lower() == "none":
        return None
    return text


def _names():
    return {name.lower(): name for name in DESCRIPTORS if not name.startswith("_")}


def parse_descriptor(spec, *, window_shape=(59, 81)):
    """The descriptor that ``spec`` names, for windows of ``window_shape`` (unfitted).

    Parameters
    ----------
    spec : str
        ``NAME`` or ``NAME:param=value,param=value`` (see the module notes); ``raw`` is
        the paper's input.
    window_shape : (int, int), default=(59, 81)
        ``(height, width)`` of the windows; given to every descriptor that takes one.

    Returns
    -------
    descriptor : WindowDescriptor

    Raises
    ------
    ValueError
        An unknown name or parameter, a malformed pair, or a bad value; the message names
        it and lists what is known.

    Examples
    --------
    >>> from vplnet.features import parse_descriptor
    >>> parse_descriptor("raw")
    Raw()
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"descriptor {spec!r} is empty; expected e.g. 'raw' or 'hog'.")
    name, _, rest = spec.strip().partition(":")
    names = _names()
    key = name.strip().lower()
    if key not in names:
        raise ValueError(f"descriptor {name.strip()!r} is not known; expected one of "
                         f"{sorted(names)} (e.g. 'hog:orientations=9,pixels_per_cell=8x8').")
    params = {}
    for part in filter(None, (p.strip() for p in rest.split(","))) if rest.strip() else ():
        k, eq, v = part.partition("=")
        k, v = k.strip(), v.strip()
        if not eq or not k or not v:
            raise ValueError(f"descriptor {spec!r}: {part!r} is not PARAM=VALUE; write e.g. "
                             "'hog:orientations=9,pixels_per_cell=8x8'.")
        if k in params:
            raise ValueError(f"descriptor {spec!r}: parameter {k!r} is given twice.")
        params[k] = _value(v)
    cls = DESCRIPTORS[names[key]]
    if "window_shape" in cls._get_param_names():
        if "window_shape" in params:
            raise ValueError(f"descriptor {spec!r}: window_shape comes from the processing "
                             "window; leave it out.")
        params["window_shape"] = list(check_window_shape(window_shape))
    try:
        return descriptor_from_dict({"name": names[key], "params": params})
    except ValueError as e:
        raise ValueError(f"descriptor {spec!r}: {e}") from None


def descriptor_param(spec, *, window_shape=(59, 81)):
    """The classifiers' ``descriptor`` parameter for a text: :func:`parse_descriptor`'s
    descriptor, or None for ``raw`` (the classifiers' own spelling of the paper's input).

    Raises
    ------
    ValueError
        As :func:`parse_descriptor`.
    """
    d = parse_descriptor(spec, window_shape=window_shape)
    return None if isinstance(d, Raw) else d


def describe_descriptor(descriptor):
    """The one-line text of a descriptor (what :func:`parse_descriptor` reads back).

    ``None`` is ``raw``; ``window_shape`` is left out (it comes from the window).
    """
    if descriptor is None:
        return "raw"
    if not isinstance(descriptor, WindowDescriptor):
        return repr(descriptor)
    d = descriptor.to_dict()
    parts = []
    defaults = type(descriptor)().get_params(deep=False)
    for k, v in d["params"].items():
        if k == "window_shape" or defaults.get(k) == descriptor.get_params(deep=False)[k]:
            continue
        if isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) for x in v):
            v = f"{v[0]}x{v[1]}"
        parts.append(f"{k}={v}")
    return d["name"].lower() + (":" + ",".join(parts) if parts else "")
