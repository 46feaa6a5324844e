"""An image set's stored window: ``SET/window.json``, the processing rectangle, fit and
normalisation its frames are cut with (written by ``vplnet data from-bag --rect``; read by
the commands that load the set)."""

from __future__ import annotations

import json
from pathlib import Path

from vplnet._atomic import write_text_atomically
from vplnet._files import FileRefused, read_bounded
from vplnet.data._window import Window

__all__ = ["WINDOW_FILE", "read_set_window", "write_set_window"]

WINDOW_FILE = "window.json"
_MAX_WINDOW_FILE_BYTES = 64 * 1024
#: The most pixels a stored window may have (width x height): every window of the set is
#: this many features, as float64 (8 MiB a window at the bound; the paper's is 81 x 59).
MAX_WINDOW_PIXELS = 1 << 20


def read_set_window(folder):
    """The window stored with an image set, or None where it stores none.

    Parameters
    ----------
    folder : str or path-like
        The set's folder; its ``window.json`` (a regular file of at most 64 KiB) holds
        :meth:`Window.to_dict`'s JSON, whose ``size`` is at most :data:`MAX_WINDOW_PIXELS`
        pixels.

    Returns
    -------
    window : Window or None

    Raises
    ------
    ValueError
        A window file that cannot be read or does not hold a window; the message names the
        file.
    """
    path = Path(folder) / WINDOW_FILE
    if not path.exists() and not path.is_symlink():
        return None
    try:
        raw = read_bounded(path, max_bytes=_MAX_WINDOW_FILE_BYTES,
                           expected="a JSON window file")
        window = Window.from_dict(json.loads(raw.decode("utf-8")))
    except FileRefused as exc:
        raise ValueError(f"{path} {exc.reason}") from None
    except RecursionError:
        raise ValueError(f"{path}: nests too many levels deep for a window") from None
    except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError, a bad field
        raise ValueError(f"{path}: not a window file ({exc}); expected the JSON of "
                         "Window.to_dict(), e.g. {\"rect\": [80, 40, 480, 400], \"fit\": "
                         "\"letterbox\"}") from None
    w, h = window.size
    if w * h > MAX_WINDOW_PIXELS:
        raise ValueError(f"{path}: size {[w, h]} is {w * h:,} pixels a window; at most "
                         f"{MAX_WINDOW_PIXELS:,} (width x height; every window is that many "
                         "features, e.g. [81, 59])")
    return window


def window_file_text(window):
    """The text of ``window.json`` for ``window``: :meth:`Window.to_dict` as JSON."""
    return json.dumps(window.to_dict()) + "\n"


def write_set_window(folder, window):
    """Store ``window`` with the image set in ``folder`` (atomically), or, with None,
    remove a stored one (an old set's window is not the new set's).

    Returns
    -------
    path : pathlib.Path
        ``folder/window.json``.
    """
    path = Path(folder) / WINDOW_FILE
    if window is not None:
        write_text_atomically(path, window_file_text(window))
    elif path.is_file() or path.is_symlink():
        path.unlink()
    return path
