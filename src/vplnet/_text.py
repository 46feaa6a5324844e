"""Text for a terminal: what vplnet prints of names it did not choose (class names, file
names, fields of a model file) goes through :func:`printable`, so that an escape sequence
in a label cannot recolour, move or rewrite the user's terminal, and a newline in a name
cannot forge an output line."""

from __future__ import annotations

__all__ = ["log_line", "printable"]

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


def log_line(text) -> str:
    """:func:`printable` of ``text``, but for one BEL (``"\\a"``) at its end, which is kept:
    the one control character vplnet writes on purpose (``vplnet live --beep``'s centring
    cue).  What a command's log writes to the terminal goes through it, so a class name
    from a model or a set (``ri\\u202eght\\x9b[2J``) is shown escaped.

    Examples
    --------
    >>> from vplnet._text import log_line
    >>> log_line("teach: frame 3 labelled gesture:ri\\u202eght")
    'teach: frame 3 labelled gesture:ri\\\\u202eght'
    >>> log_line("centring: move left\\a") == "centring: move left\\a"
    True
    """
    s = str(text)
    bell = s.endswith("\a")
    return printable(s[:-1] if bell else s) + ("\a" if bell else "")
