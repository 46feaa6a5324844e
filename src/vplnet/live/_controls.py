"""The controls of the live view: the buttons that ``vplnet collect`` and ``vplnet live
--teach`` add to a :class:`vplnet.live.LiveView` (:mod:`vplnet.live._view`), with their keys,
and the check of the events they send.

:class:`Controls` only declares them (validated names, one key each) and checks an event
against them; the view holds what is pressed and selected and calls ``on_input``, and
:mod:`vplnet.live._page` draws them.
"""

from __future__ import annotations

__all__ = ["Controls"]


def _names(value, what):
    if isinstance(value, str):
        raise TypeError(f"{what}={value!r} should be a list of names, not one string")
    try:
        names = list(value)
    except TypeError:
        raise TypeError(f"{what}={value!r} should be a list of names") from None
    for n in names:
        if not isinstance(n, str) or not n.strip() or len(n) > 200:
            raise ValueError(f"{what}: {n!r} is not a name (a non-empty string of at most "
                             "200 characters)")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{what}: {dup} given more than once")
    return names


_AUTO_KEYS = "1234567890qwertyuiopasdfghjklzxcvbnm"


class Controls:
    """The buttons a :class:`LiveView` shows, and the events they send.

    Parameters
    ----------
    classes : list of str
        One button per class (``"gesture:left"``, ``"object:cube"``, ...), each with a
        key.  Pressing it (mouse, touch or key) sends ``("press", label)``, releasing it
        ``("release", label)``: "hold to record" is the time between the two.
    stability : list of str, default ()
        A second row of buttons, one of which is selected at a time (``"stable"``,
        ``"semi-stable"``, ``"unstable"``): a click sends ``("stability", name)`` and
        the page shows it selected (:attr:`LiveView.stability`).
    buttons : list of str, default ()
        Action buttons (``"refit"``): a click sends ``("button", name)``.
    keys : dict of str to str, optional
        The key of a class, stability or button name: one character, case-insensitive.
        Classes without one get the first free of ``1 2 ... 9 0 q w e r t ...``.

    Notes
    -----
    **The event callback** ``on_input(action, label)`` of :class:`LiveView` is called on
    the view's server thread (its event loop), once per change, in the order the person
    made them: a held button gives exactly one ``"press"`` and one ``"release"``, also when
    the page loses the focus, is hidden or closed while the button is held (the release
    comes then).  ``action`` is ``"press"``, ``"release"``, ``"stability"`` or
    ``"button"``; ``label`` one of the names above (validated against them before the
    call).  It must be quick (it holds up the page's pushes and every other request: hand
    work such as a refit to a thread of your own) and thread-safe (it runs beside the
    loop's thread).  An exception in it answers the POST with 500, is logged through the
    view's ``log`` and does not stop the server.

    **Refusing a press.**  ``on_input("press", label)`` may return ``False`` to refuse
    the press (the caller's rule: "one class at a time"); any other value, None included,
    accepts it.  A refused press is not held (:attr:`LiveView.held`; no ``"release"``
    follows it), the POST is answered 409 ("refused by the caller") and the page shows the
    button not held; say why with :meth:`LiveView.set_status_text` before returning (the
    page's status line).  Pressing it again is passed on again.  The return value of the
    other actions is ignored.
    """

    def __init__(self, classes, *, stability=(), buttons=(), keys=None):
        self.classes = _names(classes, "classes")
        if not self.classes:
            raise ValueError("classes=[] should name at least one class")
        self.stability = _names(stability, "stability")
        self.buttons = _names(buttons, "buttons")
        everything = self.classes + self.stability + self.buttons
        keys = dict(keys or {})
        for name, key in keys.items():
            if name not in everything:
                raise ValueError(f"keys: {name!r} is not one of the classes, stability or "
                                 f"buttons ({everything})")
            if not isinstance(key, str) or len(key) != 1 or not key.isprintable() \
                    or key.isspace():
                raise ValueError(f"keys[{name!r}]={key!r} should be one printable character")
        keys = {n: k.lower() for n, k in keys.items()}
        taken = list(keys.values())
        dup = sorted({k for k in taken if taken.count(k) > 1})
        if dup:
            raise ValueError(f"keys: {dup} given to more than one name")
        free = iter(k for k in _AUTO_KEYS if k not in taken)
        for c in self.classes:
            if c not in keys:
                keys[c] = next(free, "")
        self.keys = {n: keys[n] for n in everything if keys.get(n)}

    def check(self, action, label):
        """The error message for an event that is not one of these controls' (or None)."""
        rows = {"press": self.classes, "release": self.classes,
                "stability": self.stability, "button": self.buttons}
        if not isinstance(action, str) or action not in rows:  # (a dict is unhashable)
            return (f"action {action!r} is not one of {sorted(rows)}")
        if not isinstance(label, str) or label not in rows[action]:
            return (f"label {label!r} is not one of the {action!r} labels "
                    f"({rows[action]})")
        return None

    def to_dict(self):
        return {"classes": list(self.classes), "stability": list(self.stability),
                "buttons": list(self.buttons), "keys": dict(self.keys)}
