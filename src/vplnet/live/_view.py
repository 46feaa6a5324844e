"""The live view in the browser: what the person at the robot watches, and the controls
that ``vplnet collect`` and ``vplnet live --teach`` add to it.

The page (``GET /``, rendered complete on the server so that it is right without
JavaScript) shows the camera frame at a readable size (640 px wide) with the processing
rectangle drawn on it, the window as the model sees it (the normalised window, upscaled),
the decision with its margin and, when rejected, why; a strip of the last few seconds of
decisions (coloured by class, grey where rejected); the commanded motion as an arrow in
the tool frame (x away from the user is up on the page, y to the user's left is left;
z as a marker, a stop as a dot); the robot link, the robot's status and the dead-man; the
frame rate and the latency; the channel outputs as bars.  A frame shown without a loop
(:meth:`LiveView.update_frame`, a collection run) hides what only a loop fills -- the
decision, the margin, the strip, the arrow, the robot, dead-man, phase, centring and
frame-age rows, the latency and the bars -- and shows the frame, the rectangle, the window
and the rate of the frames handed over (the state's ``"mode"`` is ``"frame"``; the page's
body has the class ``frame-mode``).  The page's own script
(``/view.js``, a package data file) then keeps it current from a WebSocket (``/ws``) on
which the server pushes the state as JSON and the frame and the window as binary messages
-- only the latest: a slow browser never queues stale frames.

:meth:`LiveView.update` is what the loop calls after every frame; it only hands over
references (the frame, the window, the decision) and wakes the server, which builds the
state and encodes the images in its own thread (the server is Starlette on uvicorn, in a
thread with its own event loop: :mod:`vplnet.live._web`; ``docs/benchmarks.md`` says why
by measurement).

**Controls** (:class:`Controls`): one button per class with a keyboard key shown on it
(press, hold and release), a second row for the stability of an object, extra action
buttons, and the counts per class and a status line that the caller sets
(:meth:`LiveView.set_counts`, :meth:`LiveView.set_status_text`).  What the person does
reaches the caller as ``on_input(action, label)``, which may refuse a press (it returns
False; the button is not held and the POST is answered 409) -- see :class:`Controls`.

What it exposes and to whom (``docs/security.md``): it listens on 127.0.0.1 unless
``host=`` says otherwise (then a warning through ``log``); every request and the WebSocket
upgrade must name this server in its ``Host`` header (a DNS-rebinding guard: 403
otherwise), the WebSocket upgrade and every POST must come from this server's own
``Origin`` (403); input is a ``POST /input`` of a small JSON body (at most
:data:`MAX_BODY` bytes, 413) carrying the per-run token (:attr:`LiveView.token`, printed
by the caller, embedded in the page) in the ``X-VPLNet-Token`` header, compared in
constant time (403), whose label must be one of the controls' (400).  A view without
controls is read-only: it answers 405 to every method but ``GET`` and ``HEAD`` and closes a
WebSocket that sends anything.  Every response carries a Content-Security-Policy that
allows scripts only from ``/view.js`` (no inline script, no ``eval``, no event-handler
attributes); every text from the model or the caller is written as a text node.
"""

from __future__ import annotations

import hmac
import html
import io
import ipaddress
import json
import math
import secrets
import sys
import threading
import time
import warnings
from collections import deque
from importlib import resources

import numpy as np
from PIL import Image

from ._web import CSP, MAX_BODY, TOKEN_HEADER, WebServer

__all__ = ["COLOURS", "CSP", "MAX_BODY", "STRIP_S", "TOKEN_HEADER", "Controls", "LiveView",
           "arrow_geometry"]

COLOURS = {"gesture": (31, 119, 180), "object": (255, 127, 14), "stability": (148, 103, 189),
           "winner": (44, 160, 44), "rect": (255, 0, 0), "arrow": (23, 190, 207),
           "rejected": (190, 190, 190)}
# the classes in the strip and on the buttons, in order of first appearance (tab10 without
# its red, grey and cyan: those are the rectangle, rejections and the arrow)
PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (188, 189, 34), (0, 0, 128), (128, 64, 0), (0, 128, 128)]
BAR_PX = 200  # width of a bar at channel output 1.0
FRAME_PX = 640  # the frame's width on the page
WINDOW_SCALE = 4  # the window's upscaling on the page
STRIP_S = 5.0  # seconds of decisions in the strip
JPEG_QUALITY = 85

_STATIC = resources.files("vplnet.live") / "static"


def _num(v):
    """A finite number for the page's CSS and SVG (0 for anything else)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return 0
    return round(v, 3) if math.isfinite(v) else 0


def _esc(v):
    return html.escape(str(v), quote=True)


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
        if action not in rows:
            return (f"action {action!r} is not one of {sorted(rows)}")
        if not isinstance(label, str) or label not in rows[action]:
            return (f"label {label!r} is not one of the {action!r} labels "
                    f"({rows[action]})")
        return None

    def to_dict(self):
        return {"classes": list(self.classes), "stability": list(self.stability),
                "buttons": list(self.buttons), "keys": dict(self.keys)}


def _is_loopback(host):
    if str(host).lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(str(host).strip("[]")).is_loopback
    except ValueError:
        return False


def _grey8(a):
    """A frame as uint8 (grey or RGB) for encoding."""
    a = np.asarray(a)
    if a.dtype != np.uint8:
        a = (np.clip(a.astype(np.float64) / (65535.0 if a.dtype == np.uint16 else 1.0), 0, 1)
             * 255 + 0.5).astype(np.uint8)
    if a.ndim == 3:
        a = a[:, :, 0] if a.shape[2] == 1 else a[:, :, :3]
    return np.ascontiguousarray(a)


def _window8(win):
    """The model's window (float, [0, 1], or z-scored) as uint8 grey."""
    w = np.asarray(win, dtype=np.float64)
    if w.ndim != 2:
        w = w.reshape(w.shape[0], -1)
    lo, hi = float(np.nanmin(w)), float(np.nanmax(w))
    if not (lo >= 0 and hi <= 1):  # z-scored: stretched to the range it has
        w = (w - lo) / (hi - lo) if hi > lo else np.zeros_like(w)
    return (np.clip(np.nan_to_num(w), 0, 1) * 255 + 0.5).astype(np.uint8)


def _encode(a, fmt):
    buf = io.BytesIO()
    img = Image.fromarray(a)
    if fmt == "JPEG":
        img.save(buf, format="JPEG", quality=JPEG_QUALITY)
    else:
        img.save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def _command_text(last):
    if last is None:
        return "none"
    if last.is_zero:
        return "stop"
    return "v = (" + ", ".join(f"{v:+.3f}" for v in last.linear) + ") m/s, tool frame"


class LiveView:
    """The browser view; a context manager that serves until it exits.

    Parameters
    ----------
    port : int, default 0
        0 picks a free port; :attr:`url` says which.
    host : str, default "127.0.0.1"
        The address to listen on.  Anything but a loopback address is logged as a warning
        (every machine that reaches it sees the camera, and can send input if it learns
        the token).
    log : callable, optional
        ``log(str)``: the warning above, and one line for a request that failed (at most
        one a second), instead of a traceback.
    controls : Controls, optional
        The buttons (collect, teach); without them the view is read-only.
    on_input : callable, optional
        ``on_input(action, label)``, required with ``controls``: see :class:`Controls`
        for when it is called, on which thread, what it must not do, and how it refuses
        a press (it returns False).
    title : str, default "vplnet live"

    Attributes
    ----------
    token : str or None
        The per-run token that input must carry (``secrets.token_urlsafe(24)``); None for
        a read-only view.  Print it on the terminal for the person who runs it.
    refused : int
        Requests refused for their Host, Origin, token or method (403, 405).
    events : int
        Input events passed to ``on_input``.
    """

    def __init__(self, port=0, host="127.0.0.1", *, log=None, controls=None, on_input=None,
                 title="vplnet live"):
        if isinstance(port, bool) or not isinstance(port, (int, np.integer)) \
                or not 0 <= int(port) <= 65535:
            raise ValueError(f"port={port!r} should be an integer in 0..65535 (0: a free one)")
        if not isinstance(host, str) or not host:
            raise ValueError(f"host={host!r} should be an address such as '127.0.0.1'")
        if controls is not None and not isinstance(controls, Controls):
            raise TypeError(f"controls={controls!r} should be a vplnet.live.Controls")
        if on_input is not None and not callable(on_input):
            raise TypeError(f"on_input={on_input!r} should be callable(action, label)")
        if (controls is None) != (on_input is None):
            raise ValueError("controls= and on_input= go together (got "
                             f"controls={controls!r}, on_input={on_input!r})")
        self.host, self.port = host, int(port)
        self.log = log
        self.controls, self.on_input = controls, on_input
        self.title = str(title)
        self.token = secrets.token_urlsafe(24) if controls is not None else None
        self.refused = 0
        self.events = 0
        self._last_error = 0.0
        self._lock = threading.Lock()  # the caller-set state and the derived-state cache
        self._input_lock = threading.Lock()
        self._snapshot = None  # what update / update_frame / set_state handed over last
        self._version = 0  # of the frame: one more per update
        self._extra = 0  # of what the caller and the controls set: one more per change
        self._strip = deque(maxlen=1200)  # (t_ns, scene or None) of recent decisions
        self._rate = deque(maxlen=64)  # (perf_counter s, loop frames) of states built
        self._frame_times = deque(maxlen=128)  # perf_counter s of update_frame calls
        self._frames = 0  # update_frame calls
        self._cache = (None, None)  # (version, state)
        self._images = {}  # kind -> (version, bytes)
        self._colours = {}
        self._counts = {}
        self._status_text = ""
        self._held = set()
        self._stability = controls.stability[0] if controls and controls.stability else ""
        self._web = None
        for c in (controls.classes if controls else ()):
            self._colour(c)

    @property
    def url(self):
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    # -- serving --------------------------------------------------------------------------
    def __enter__(self):
        if not _is_loopback(self.host):
            msg = (f"view: listening on {self.host}, not a loopback address: every machine "
                   "that can reach it sees the camera" +
                   (" and can send input with the token" if self.controls else ""))
            if self.log is not None:
                self.log(msg)
            else:
                warnings.warn(msg, RuntimeWarning, stacklevel=2)
        self._web = WebServer(self)
        try:
            self.port = self._web.start(self.host, self.port)
        except BaseException:
            self._web = None
            raise
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """Stop serving (idempotent; bounded, also when the server's thread has died)."""
        web, self._web = self._web, None
        if web is not None:
            web.stop()

    def _request_failed(self, exc=None):
        exc = exc if exc is not None else sys.exc_info()[1]
        if isinstance(exc, (BrokenPipeError, ConnectionResetError)):
            return  # the browser went away mid-answer
        now = time.monotonic()
        if self.log is not None and now - self._last_error >= 1.0:
            self._last_error = now
            try:
                self.log(f"view: a request failed ({type(exc).__name__}: {exc})")
            except Exception:  # noqa: BLE001
                pass

    def _wake(self):
        web = self._web
        if web is not None:
            web.wake()

    # -- the checks (called by the server for every request) -----------------------------
    def _names(self):
        names = {"127.0.0.1", "localhost", self.host.lower()}
        if ":" in self.host:  # an IPv6 address is written in brackets
            names.add(f"[{self.host.lower()}]")
        return names

    def host_allowed(self, host):
        """Whether a request's ``Host`` header names this server (DNS-rebinding guard)."""
        if not host:
            return False
        host = host.strip().lower()
        names = self._names()
        allowed = {f"{n}:{self.port}" for n in names if not n.count(":") > 1}
        if self.port == 80:
            allowed |= {n for n in names if not n.count(":") > 1}
        return host in allowed

    def origin_allowed(self, origin):
        """Whether an ``Origin`` header is this server's own page (``http://`` + an allowed
        Host); a missing one is refused (browsers send it on every POST and upgrade)."""
        if not origin or not origin.lower().startswith("http://"):
            return False
        return self.host_allowed(origin[len("http://"):])

    def token_ok(self, token):
        """Whether ``token`` is this run's (constant time; False for a read-only view)."""
        if self.token is None or not isinstance(token, str):
            return False
        return hmac.compare_digest(token.encode("utf-8", "replace"), self.token.encode())

    def handle_input(self, action, label):
        """Validate one event and pass it on (on the server thread): returns ``(status,
        message)``.  Press and release are passed only when they change what is held; a
        press that ``on_input`` refuses (returns False) is not held: 409."""
        problem = self.controls.check(action, label)
        if problem is not None:
            return 400, problem
        with self._input_lock:
            if action == "press" and label in self._held:
                return 200, "already held"
            if action == "release":
                if label not in self._held:
                    return 200, "not held"
                self._held.discard(label)
            elif action == "stability":
                self._stability = label
            self.events += 1
            failed = None
            try:
                answer = self.on_input(action, label)
            except Exception as exc:  # noqa: BLE001 - the caller's bug, not the server's
                answer, failed = None, exc
            refused = action == "press" and failed is None and answer is False
            if action == "press" and not refused:
                self._held.add(label)  # (also when on_input failed: its release follows)
            self.touch()  # after the change: a state built from now on shows it
        if failed is not None:
            self._request_failed(failed)
            return 500, f"on_input({action!r}, {label!r}) failed: {type(failed).__name__}"
        if refused:
            return 409, f"press of {label!r} refused by the caller (not held)"
        return 200, "ok"

    def release_all(self):
        """Release every held button (``("release", label)`` for each): the server calls it
        when the last page goes away."""
        for label in sorted(self._held):
            self.handle_input("release", label)

    # -- what the caller sets --------------------------------------------------------------
    def set_counts(self, counts):
        """Show ``counts`` (dict of label to int: windows per class so far) on the class
        buttons; thread-safe, from any thread."""
        counts = dict(counts)
        known = set(self.controls.classes + self.controls.stability) if self.controls else None
        for k, v in counts.items():
            if known is not None and k not in known:
                raise ValueError(f"set_counts: {k!r} is not one of the classes "
                                 f"({self.controls.classes})")
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"set_counts: counts[{k!r}]={v!r} should be an integer >= 0")
        with self._lock:
            self._counts = {str(k): int(v) for k, v in counts.items()}
            self._extra += 1
        self._wake()

    def set_status_text(self, text):
        """Show ``text`` (one line: "refit running", "saved 12 windows") on the page;
        thread-safe."""
        with self._lock:
            self._status_text = str(text)[:500]
            self._extra += 1
        self._wake()

    @property
    def held(self):
        """The class buttons held now (a set of labels)."""
        with self._input_lock:
            return set(self._held)

    @property
    def stability(self):
        """The stability selected in the second row (``""`` without one)."""
        return self._stability

    # -- what the loop hands over ----------------------------------------------------------
    def update(self, image, loop, decision, age_ns=None, *, window=None):
        """Called by the loop after every processed frame: hands over references only.

        Parameters
        ----------
        image : ndarray
            The frame (not copied: the loop's sources deliver a new array per frame).
        loop : LiveLoop
        decision : Decision
        age_ns : int, optional
            The frame's age (now minus its stamp) where the source has live stamps.
        window : ndarray of shape (height, width), optional
            The window the model was given (``Window.apply`` of the frame), shown upscaled.
        """
        self._strip.append((decision.t_ns, decision.scene))
        self._snapshot = ("loop", image, window, decision, loop, age_ns,
                          loop.robot.last_command, loop.phase, loop.cue,
                          loop.stats.frames, time.perf_counter())
        self._version += 1
        self._wake()

    def update_frame(self, image, *, window=None, rect=None):
        """Show a frame without a decision (a collection run): ``rect`` is the processing
        rectangle ``(x, y, width, height)`` in pixels of ``image``; references only.

        The page then hides what only a loop fills (the decision, the strip, the arrow,
        the robot and dead-man rows, the bars) and shows the rate of these calls (frames a
        second over the last 2 s)."""
        t = time.perf_counter()
        self._frames += 1
        self._frame_times.append(t)
        self._snapshot = ("frame", image, window, rect, self._frames)
        self._version += 1
        self._wake()

    def set_state(self, image, state):
        """Show ``image`` (the frame) with ``state`` (keys as :meth:`state` returns)."""
        with self._lock:
            base = self._state_locked() if self._snapshot is not None else {}
            self._snapshot = ("state", image, None, {**base, **state})
            self._version += 1
        self._wake()

    # -- what the server builds, in its thread ---------------------------------------------
    def _colour(self, name):
        c = self._colours.get(name)
        if c is None:
            c = self._colours[name] = PALETTE[len(self._colours) % len(PALETTE)]
        return c

    def state(self):
        """The page's state as plain JSON values (built on demand, cached per frame)."""
        with self._lock:
            return dict(self._state_locked())

    def touch(self):
        """Mark the state as changed (it is built again when next asked for) and wake the
        pushers: what a tick of the server does so that the ages move on."""
        with self._lock:
            self._extra += 1
        self._wake()

    def state_key(self):
        """What the state depends on: changes with every frame and every change the
        caller or the controls make."""
        return (self._version, self._extra)

    def _state_locked(self):
        key = self.state_key()
        version, state = self._cache
        if version == key and state is not None:
            return state
        snap = self._snapshot
        s = _empty_state()
        if snap is not None and snap[0] == "loop":
            s.update(self._loop_state(snap))
        elif snap is not None and snap[0] == "frame":
            s.update(self._frame_state(snap))
        elif snap is not None:
            s.update(snap[3])
        s.update({"counts": dict(self._counts), "status_text": self._status_text,
                  "held": sorted(self._held), "stability_selected": self._stability,
                  "colours": {k: list(v) for k, v in self._colours.items()},
                  "version": self._version})
        self._cache = (key, s)
        return s

    def _frame_state(self, snap):
        _, image, window, rect, frames = snap
        H, W = np.shape(image)[:2]
        # the rate: update_frame calls per second over the last 2 s (0 once they stop)
        now = time.perf_counter()
        times = [x for x in list(self._frame_times) if now - x <= 2.0]
        fps = ((len(times) - 1) / (times[-1] - times[0])
               if len(times) >= 2 and times[-1] > times[0] else 0.0)
        return {"mode": "frame", "n": int(frames),
                "rect": [_num(v) for v in rect] if rect is not None else [0, 0, W, H],
                "frame_size": [W, H], "label": "", "has_window": window is not None,
                "fps": _num(fps)}

    def _loop_state(self, snap):
        (_, image, window, d, loop, age_ns, last, phase, cue, frames, t_up) = snap
        H, W = image.shape[:2]
        x0, y0, x1, y1 = loop.window.crop_box(H, W)
        names = list(getattr(loop.decider, "channel_names", []))
        best = f"{d.kind}:{d.label}" if d.kind else None
        channels = [{"name": n, "group": n.split(":", 1)[0], "value": float(v),
                     "winner": n == best} for n, v in zip(names, d.channels)]
        for n in names:
            if not n.startswith("stability:"):
                self._colour(n)
        if d.recognised:
            label = f"{d.kind}: {d.label}" + (f" ({d.stability})" if d.stability else "")
        else:
            label = "nothing recognised"
        # the strip: the decisions of the last STRIP_S seconds (frame time)
        strip = []
        for t_ns, scene in list(self._strip):
            ago = (d.t_ns - t_ns) / 1e9
            if 0 <= ago <= STRIP_S:
                strip.append([round(ago, 3), scene])
        # the rate: loop frames per second over the states built in the last 2 s
        now = time.perf_counter()
        if not self._rate or self._rate[-1][1] != frames:
            self._rate.append((t_up, frames))
        old = [r for r in self._rate if t_up - r[0] <= 2.0]
        fps = ((old[-1][1] - old[0][1]) / (old[-1][0] - old[0][0])
               if len(old) >= 2 and old[-1][0] > old[0][0] else float("nan"))
        lat = list(loop.stats.latency_ns.get("total", [])[-30:])
        robot = loop.robot
        status = getattr(robot, "status", None)
        deadman_s = float(getattr(loop.decider, "deadman_s", 0.5))
        stale = now - t_up
        live_last = robot.last_command  # the watchdog may have stopped it since
        if stale > deadman_s:
            dead = (f"no frame for {stale:.1f} s: motion stopped by the dead-man"
                    if live_last is None or live_last.is_zero else
                    f"no frame for {stale:.1f} s; the dead-man stops the motion")
        elif d.active:
            since = loop.decider.time_since_confirmed(d.t_ns)
            dead = (f"armed: {d.active} confirmed {since * 1e3:.0f} ms ago "
                    f"(stops after {deadman_s * 1e3:.0f} ms)")
        else:
            dead = f"idle (nothing active; stops a motion after {deadman_s * 1e3:.0f} ms)"
        motion = None if last is None else {
            "linear": [float(v) for v in last.linear], "zero": bool(last.is_zero),
            "limit": float(getattr(loop.controller, "speed_limit", 0) or 0)}
        return {
            "n": int(d.index), "label": label, "reason": d.reason,
            "recognised": bool(d.recognised), "scene": d.scene,
            "margin": _num(d.margin), "margin_threshold":
            _num(getattr(loop.decider, "margin_threshold", 0)),
            "channels": channels, "cue": cue.text if cue is not None else "",
            "command": _command_text(last), "motion": motion, "phase": phase,
            "rect": [x0, y0, x1 - x0, y1 - y0], "frame_size": [W, H],
            "active": d.active or "", "has_window": window is not None,
            "age": "" if age_ns is None else
            f"{age_ns / 1e6:.0f} ms ({loop.source_dropped_now()} dropped by the source)",
            "strip": strip, "fps": _num(fps),
            "latency_ms": _num(d.latency_ns.get("total", float("nan")) / 1e6),
            "latency_ms_median": _num(np.median(lat) / 1e6) if lat else 0,
            "link": "up" if robot.connected else "down",
            "robot": getattr(robot, "name", type(robot).__name__),
            "robot_status": "" if status is None else json.dumps(status, default=str)[:300],
            "deadman": dead, "deadman_tripped": bool(stale > deadman_s),
            "stale_s": _num(stale)}

    def _image(self, kind):
        """``(version, bytes)`` of the latest frame (``"frame"``: JPEG, ``"png"``: PNG) or
        window (``"window"``: PNG); encoded once per version, in the server's thread."""
        snap, version = self._snapshot, self._version
        cached = self._images.get(kind)
        if cached is not None and cached[0] == version:
            return cached
        if kind == "window":
            win = None if snap is None else snap[2]
            if win is None:
                return version, None
            data = _encode(_window8(win), "PNG")
        else:
            image = np.zeros((240, 320), np.uint8) if snap is None else snap[1]
            a = _grey8(image)
            if kind == "frame":
                step = int(np.ceil(a.shape[1] / (1.5 * FRAME_PX)))
                data = _encode(a[::step, ::step] if step > 1 else a, "JPEG")
            else:
                data = _encode(a, "PNG")
        self._images[kind] = (version, data)
        return version, data

    def frame_png(self):
        """The latest frame, PNG, at its own size."""
        return self._image("png")[1]

    # -- the page ---------------------------------------------------------------------------
    def script(self):
        """``/view.js``: the page's script (a package data file, static for the run)."""
        return (_STATIC / "view.js").read_text(encoding="utf-8")

    def stylesheet(self):
        """``/view.css``."""
        return (_STATIC / "view.css").read_text(encoding="utf-8")

    def config(self):
        """What the page's script needs beyond the state (in a meta tag of the page)."""
        return {"colours": {k: list(v) for k, v in COLOURS.items()}, "bar_px": BAR_PX,
                "strip_s": STRIP_S, "window_scale": WINDOW_SCALE, "frame_px": FRAME_PX,
                "controls": self.controls.to_dict() if self.controls else None}

    def page(self):
        """``GET /``: the page, complete from the server's state (every text escaped)."""
        s = self.state()
        return _render_page(self, s)


def _empty_state():
    return {"mode": "live", "n": 0, "label": "waiting for frames", "reason": "",
            "channels": [], "cue": "", "command": "none", "phase": "", "age": "",
            "rect": [0, 0, 0, 0], "frame_size": [320, 240], "margin": 0,
            "margin_threshold": 0, "recognised": False, "scene": None, "motion": None,
            "strip": [], "fps": 0, "latency_ms": 0, "latency_ms_median": 0, "link": "",
            "robot": "", "robot_status": "", "deadman": "", "deadman_tripped": False,
            "stale_s": 0, "active": "", "has_window": False}


# -- the server-rendered page ----------------------------------------------------------------
def _bars_html(channels):
    out = []
    for c in channels:
        col = COLOURS["winner"] if c.get("winner") else COLOURS.get(c.get("group"),
                                                                     (128, 128, 128))
        w = _num(round(max(0.0, min(1.5, float(c["value"]))) * BAR_PX))
        out.append(f'<div class="row"><span class="name">{_esc(c["name"])}</span>'
                   f'<span class="bar" style="width:{w}px; background:rgb{col}"></span> '
                   f'{float(c["value"]):.2f}</div>')
    return "".join(out)


def _strip_html(s, colours):
    out = []
    for ago, scene in s.get("strip", []):
        col = COLOURS["rejected"] if not scene else tuple(colours.get(scene, (128, 128, 128)))
        left = _num(100 * (1 - float(ago) / STRIP_S))
        out.append(f'<span class="tick" style="left:{left}%; '
                   f'background:rgb({",".join(str(int(c)) for c in col)})"></span>')
    return "".join(out)


def arrow_geometry(motion):
    """The arrow of a tool-frame motion on the page's 120 x 120 dial (centre 0, 0): tool x
    (away from the user) is up, tool y (to the user's left) is left.  Returns ``(x2, y2,
    z, stop)``: the arrow's head, the sign of z (-1, 0, 1), and whether it is a stop (a
    dot)."""
    if not motion or motion.get("zero"):
        return 0.0, 0.0, 0, True
    vx, vy, vz = (float(v) for v in motion["linear"])
    limit = float(motion.get("limit") or 0) or max(abs(vx), abs(vy), abs(vz), 1e-9)
    r = math.hypot(vx, vy)
    z = 0 if abs(vz) <= 1e-12 else (1 if vz > 0 else -1)
    if r <= 1e-12:
        return 0.0, 0.0, z, False
    length = 15 + 35 * min(1.0, r / limit)
    return round(-vy / r * length, 2), round(-vx / r * length, 2), z, False


def _arrow_svg(s):
    x2, y2, z, stop = arrow_geometry(s.get("motion"))
    zt = {1: "\u25b2 z up", -1: "\u25bc z down", 0: ""}[z]
    col = "rgb({},{},{})".format(*COLOURS["arrow"])
    return f"""<svg id="arrow" viewBox="-60 -60 120 120" width="150" height="150"
 xmlns="http://www.w3.org/2000/svg">
<defs><marker id="head" viewBox="0 0 10 10" refX="5" refY="5" markerWidth="4"
 markerHeight="4" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="{col}"/>
</marker></defs>
<circle r="52" class="dial"/><line x1="0" y1="-52" x2="0" y2="52" class="axis"/>
<line x1="-52" y1="0" x2="52" y2="0" class="axis"/>
<text x="0" y="-54" class="axl">x (away)</text><text x="-58" y="3" class="axl axy">y</text>
<line id="arrow-line" x1="0" y1="0" x2="{x2}" y2="{y2}" stroke="{col}" stroke-width="6"
 marker-end="url(#head)"{' visibility="hidden"' if stop else ''}/>
<circle id="arrow-dot" r="7" fill="{col}"{'' if stop else ' visibility="hidden"'}/>
<text id="arrow-z" x="30" y="48" class="axz">{_esc(zt)}</text></svg>"""


def _controls_html(view, s):
    c = view.controls
    if c is None:
        return ""
    counts = s.get("counts", {})

    def button(cls, name, extra=""):
        key = c.keys.get(name, "")
        kbd = f"<kbd>{_esc(key)}</kbd> " if key else ""
        count = (f' <span class="count">{_esc(counts[name])}</span>' if name in counts
                 else ' <span class="count"></span>')
        return (f'<button type="button" class="{cls}{extra}" data-label="{_esc(name)}" '
                f'data-key="{_esc(key)}">{kbd}<span class="bname">{_esc(name)}</span>'
                f'{count if cls == "cls" else ""}</button>')

    colours = view._colours
    rows = ['<div id="controls"><div class="crow" id="classes">']
    for name in c.classes:
        col = colours.get(name, (128, 128, 128))
        rows.append(button("cls", name).replace(
            "<button ", f'<button style="border-left:8px solid rgb{tuple(col)}" ', 1))
    rows.append("</div>")
    if c.stability:
        rows.append('<div class="crow" id="stability">')
        for name in c.stability:
            rows.append(button("stab", name, " selected" if name == s.get(
                "stability_selected") else ""))
        rows.append("</div>")
    if c.buttons:
        rows.append('<div class="crow" id="buttons">')
        rows.extend(button("act", name) for name in c.buttons)
        rows.append("</div>")
    rows.append('<div id="input-error" class="err"></div></div>')
    return "".join(rows)


def _render_page(view, s):
    fw, fh = s["frame_size"]
    fw, fh = max(_num(fw), 1), max(_num(fh), 1)
    rx, ry, rw, rh = (_num(v) for v in s["rect"])
    pct = [100 * rx / fw, 100 * ry / fh, 100 * rw / fw, 100 * rh / fh]
    disp_h = round(FRAME_PX * fh / fw)
    n = _esc(s.get("version", 0))
    token = f'<meta name="vplnet-token" content="{_esc(view.token)}">' if view.token else ""
    margin = float(s.get("margin") or 0)
    thr = float(s.get("margin_threshold") or 0)
    fps = s.get("fps") or 0
    # class live-only: what only a loop fills, hidden in frame mode (body.frame-mode)
    mode = ' class="frame-mode"' if s.get("mode") == "frame" else ""
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{_esc(view.title)}</title>
<meta name="vplnet-config" content="{_esc(json.dumps(view.config()))}">{token}
<link rel="stylesheet" href="/view.css"></head><body{mode}>
<div id="left">
<div id="frame" style="width:{FRAME_PX}px; height:{disp_h}px">
<img id="img" src="/frame.png?n={n}" alt="camera frame" width="{FRAME_PX}" height="{disp_h}">
<div id="rect" style="left:{pct[0]:.3f}%; top:{pct[1]:.3f}%; width:{pct[2]:.3f}%;
 height:{pct[3]:.3f}%"></div></div>
<div id="strip" class="live-only" title="the last {STRIP_S:g} s of decisions">{
_strip_html(s, view._colours)}</div>
<div id="strip-caption" class="caption live-only">decisions of the last {STRIP_S:g} s
 (grey: rejected; newest right)</div>
{_controls_html(view, s)}
<p id="status-text">{_esc(s.get("status_text", ""))}</p>
</div>
<div id="side">
<div id="label" class="live-only {'ok' if s.get('recognised') else 'rej'}">{
_esc(s["label"])}</div>
<div id="margin-line" class="live-only">margin <span id="margin">{margin:.2f}</span>
 (threshold <span id="threshold">{thr:.2f}</span>)
 <span id="reason">{_esc(s["reason"])}</span></div>
<div id="pics"><figure><img id="window" src="/window.png?n={n}" alt="the model's window"
 class="{'' if s.get('has_window') else 'none'}"><figcaption>the window the model sees
 </figcaption></figure>
<figure id="motion" class="live-only">{_arrow_svg(s)}<figcaption>motion, tool frame:
 <span id="command">{_esc(s["command"])}</span></figcaption></figure></div>
<table id="status">
<tr id="row-robot" class="live-only"><th>robot</th><td><span id="robot">{
_esc(s.get("robot", ""))}</span>, link
 <span id="link" class="{_esc(s.get("link", ""))}">{_esc(s.get("link", ""))}</span></td></tr>
<tr id="row-status" class="live-only"><th>status</th><td id="robot-status">{
_esc(s.get("robot_status", ""))}</td></tr>
<tr id="row-deadman" class="live-only"><th>dead-man</th><td id="deadman"
 class="{'trip' if s.get('deadman_tripped') else ''}">
{_esc(s.get("deadman", ""))}</td></tr>
<tr><th>rate</th><td><span id="fps">{float(fps):.1f}</span> frames/s<span
 id="latency-part" class="live-only">, latency
 <span id="latency">{float(s.get("latency_ms") or 0):.2f}</span> ms (median
 <span id="latency-median">{float(s.get("latency_ms_median") or 0):.2f}</span> ms)</span>
</td></tr>
<tr id="row-phase" class="live-only"><th>phase</th><td><span id="phase">{
_esc(s["phase"])}</span>, frame
 <span id="n">{_esc(s["n"])}</span>, active <span id="active">{_esc(s.get("active", ""))}
 </span></td></tr>
<tr id="row-cue" class="live-only"><th>centring</th><td><span id="cue">{
_esc(s["cue"])}</span></td></tr>
<tr id="row-age" class="live-only"><th>frame age</th><td><span id="age">{
_esc(s["age"])}</span></td></tr>
<tr><th>page</th><td id="conn">server-rendered</td></tr>
</table>
<div id="bars" class="live-only">{_bars_html(s["channels"])}</div>
</div>
<script src="/view.js"></script></body></html>
"""
