"""``vplnet inspect``: what a model file holds."""

from __future__ import annotations

import os
import sys

from vplnet._text import printable
from vplnet.cli._common import PROG, UsageError
from vplnet.data import Window
from vplnet.io import ModelFileError, model_info


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "inspect",
        help="print what a model file holds (metadata only; the file is not changed)",
        description=(
            "Print the metadata of a model file written by vplnet.io.save_model: format and "
            "vplnet version, the estimator and its parameters, the input size and "
            "processing window, the channels, the cells and the training data's checksum. "
            "Only the metadata is read; no arrays are loaded and no code is executed."),
    )
    p.add_argument("model", metavar="MODEL", help="the model file (.npz)")
    p.set_defaults(func=run)


def run(args) -> int:
    if not os.path.lexists(args.model):  # a missing path is bad usage, as for every command
        raise UsageError(f"MODEL {args.model} does not exist")
    try:
        info = model_info(args.model)
        lines = _lines(info)  # all of them first: a bad field gives no partial output
    except ModelFileError as exc:
        print(f"{PROG} inspect: error: {printable(exc)}", file=sys.stderr)
        return 1
    for line in lines:
        print(printable(line))  # names from the file may hold terminal escapes
    return 0


_MISSING = object()


def _get(info, key, kinds, what, default=_MISSING, within=None):
    """``info[key]`` if it is one of ``kinds`` (or ``default`` when missing); else a
    ModelFileError naming the field."""

    v = info.get(key, _MISSING) if isinstance(info, dict) else _MISSING
    if v is _MISSING and default is not _MISSING:
        return default
    ok = isinstance(v, kinds) and not (isinstance(v, bool) and bool not in kinds)
    if not ok:
        name = f"{within}.{key}" if within else key
        raise ModelFileError(info.get("path", "?") if within is None else within.path,
                             f"field {name!r} is {_short(v)}; expected {what}.")
    return v


class _Within(str):
    """A field's dotted name that also carries the file's path, for messages."""

    def __new__(cls, name, path):
        obj = super().__new__(cls, name)
        obj.path = path
        return obj


def _short(v):
    return "missing" if v is _MISSING else (repr(v) if len(repr(v)) <= 80
                                            else repr(v)[:77] + "...")


def _str_list(info, key, within):
    v = _get(info, key, (list,), "a list of names", [], within)
    if not all(isinstance(x, str) for x in v):
        raise ModelFileError(within.path, f"field '{within}.{key}' is {_short(v)}; expected "
                                          "a list of names (strings).")
    return v


def _lines(info):
    """The lines ``vplnet inspect`` prints, each field's type checked first."""
    path = info["path"]
    text = (str,)
    num = (int,)
    params = _get(info, "params", (dict,), "a JSON object of parameters", {})
    version = _get(info, "vplnet_version", text, "a version string", "?")
    created = _get(info, "created", text, "a date and time", "?")
    lines = [f"{path}: vplnet model, format {info['format']} version "
             f"{info['format_version']}, written by vplnet {version} on {created} "
             f"({info['file_size']:,} bytes)",
             f"estimator: {info['estimator']}("
             + ", ".join(f"{k}={v!r}" for k, v in sorted(params.items())) + ")"]
    if info.get("window") is None:
        wtext = "no window stored"
    else:  # model_info has checked it: a Window's dict (missing keys take the defaults)
        window = Window.from_dict(info["window"])
        (w, h), rect = window.size, None if window.rect is None else list(window.rect)
        wtext = (f"window {w} x {h} pixels, rect {rect}, fit {window.fit}, "
                 f"normalize {window.normalize}")
    n_in = _get(info, "n_features_in", num, "the number of input features", "?")
    lines.append(f"input: {n_in} features; {wtext}")
    desc = _get(info, "descriptor", (dict, type(None)), "null or a JSON object with the "
                "descriptor's name and parameters", None)
    if isinstance(desc, dict):
        where = _Within("descriptor", path)
        name = _get(desc, "name", text, "the descriptor's name", "?", where)
        dp = _get(desc, "params", (dict, type(None)), "a JSON object of parameters", None,
                  where) or {}
        n_out = _get(info, "n_descriptor_features", num, "the number of features the nets "
                     "see", "?")
        lines.append(f"descriptor: {name}("
                     + ", ".join(f"{k}={v!r}" for k, v in sorted(dp.items()))
                     + f") -> {n_out} features")
    else:
        lines.append("descriptor: none (the nets see the raw windows, as in the paper)")
    channels = _get(info, "channels", (dict, type(None)), "a JSON object with the channel "
                    "names and groups", None) or {}
    where = _Within("channels", path)
    names = _str_list(channels, "names", where)
    groups = _get(channels, "groups", (dict, type(None)), "null or a JSON object of "
                  "channel groups", None, where)
    if groups:
        parts = []
        for g in groups:
            v = _str_list(groups, g, _Within("channels.groups", path))
            parts.append(f"{g} ({len(v)}): {', '.join(v) if v else '-'}")
        lines.append(f"channels: {len(names)}; " + "; ".join(parts))
    else:
        lines.append(f"classes ({len(names)}): {', '.join(names)}")
    n_cells = _get(info, "n_cells", num, "the number of cells", "?")
    n_train = _get(info, "n_training_windows", num, "the number of training windows", "?")
    lines.append(f"cells: {n_cells} (of n_vq={params.get('n_vq')}), {n_train} training "
                 "windows")
    checksum = _get(info, "data_checksum", (str, type(None)), "a sha256 hex digest or null",
                    None)
    lines.append(f"data checksum: {checksum or 'not stored'}")
    return lines
