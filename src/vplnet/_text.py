"""Text for a terminal: what vplnet prints of names it did not choose (class names, file
names, fields of a model file) goes through :func:`printable`, so that an escape sequence
in a label cannot recolour, move or rewrite the user's terminal, and a newline in a name
cannot forge an output line."""

from __future__ import annotations

__all__ = ["printable"]

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(ch):
    if ch in _NAMED:
        return _NAMED[ch]
    o = ord(ch)
    if o < 0x100:
        return f"\\x{o:02x}"
    if o < 0x10000:
        return f"\\u{o:04x}"
    return f"\\U{o:08x}"


def printable(text) -> str:
    """``str(text)`` with every character that is not printable escaped.

    Control characters (C0, DEL, C1: ESC, BEL, backspace, carriage return, newline, ...),
    format characters such as the bidirectional overrides (U+202E), separators other than
    the ASCII space, and lone surrogates (undecodable bytes of a file name) become
    ``\\xNN``, ``\\uNNNN`` or ``\\n`` / ``\\r`` / ``\\t``; everything that
    :meth:`str.isprintable` accepts (letters of any script, punctuation, the space) is kept.

    Examples
    --------
    >>> from vplnet._text import printable
    >>> printable("cube\\x1b[2J")
    'cube\\\\x1b[2J'
    >>> printable("Würfel")
    'Würfel'
    """
    s = str(text)
    if s.isprintable():
        return s
    return "".join(ch if ch.isprintable() else _escape(ch) for ch in s)
