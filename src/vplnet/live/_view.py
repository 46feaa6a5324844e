"""The live view in the browser: what the person at the robot watches, and the controls
that ``vplnet collect`` and ``vplnet live --teach`` add to it.

This module holds :class:`LiveView`: what the loop hands over, what the caller sets, the
input from the controls and the checks of every request, and the serving's lifecycle.
The state it pushes, the encoded images and the server-rendered page are built in
:mod:`vplnet.live._page`; the buttons are declared in :mod:`vplnet.live._controls`
(:class:`Controls`, importable from here); the server is :mod:`vplnet.live._web`.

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
otherwise; with a wildcard bind, ``0.0.0.0`` or ``::``, any IP address and this machine's
name are served), the WebSocket upgrade and every POST must come from this server's own
``Origin`` (403).  With controls, the per-run token (:attr:`LiveView.token`) goes to the
person, never to the page: :attr:`LiveView.url` (what the caller prints) carries it as
``?token=``; opening it sets an HttpOnly, SameSite=Strict login cookie and redirects to
``/``.  A page fetched without the cookie is read-only (no controls); input is a
``POST /input`` of a small JSON body (at most :data:`MAX_BODY` bytes, 413) with the cookie
or the token in the ``X-VPLNet-Token`` header (scripts), compared in constant time (403),
whose label must be one of the controls' (400).  A view without controls is read-only:
it answers 405 to every method but ``GET`` and ``HEAD`` and closes a WebSocket that sends
anything.  Every response carries a Content-Security-Policy that allows scripts only from
``/view.js`` (no inline script, no ``eval``, no event-handler attributes); every text from
the model or the caller is written as a text node.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
import socket
import sys
import threading
import time
import warnings
from collections import deque
from importlib import resources

import numpy as np

from ._controls import Controls
from ._page import (
    BAR_PX,
    COLOURS,
    FRAME_PX,
    PALETTE,
    STRIP_S,
    WINDOW_SCALE,
    arrow_geometry,
    empty_state,
    encode_image,
    frame_state,
    loop_state,
    render_page,
)
from ._web import CSP, MAX_BODY, TOKEN_HEADER, TOKEN_QUERY, WebServer

__all__ = ["COLOURS", "CSP", "MAX_BODY", "STRIP_S", "TOKEN_HEADER", "Controls", "LiveView",
           "arrow_geometry"]

_STATIC = resources.files("vplnet.live") / "static"


_WILDCARDS = ("0.0.0.0", "::", "")


def _split_host(host):
    """``(name, port)`` of a Host header (``name`` None when malformed); the port is ""
    when absent."""
    if host.startswith("["):
        end = host.find("]")
        if end < 0:
            return None, ""
        name, rest = host[:end + 1], host[end + 1:]
    else:
        name, _, rest = host.partition(":")
        rest = ":" + rest if _ else ""
    if rest and not (rest.startswith(":") and rest[1:].isascii() and rest[1:].isdigit()):
        return None, ""
    return (name or None), rest[1:]


def _is_ip(name):
    try:
        ipaddress.ip_address(name[1:-1] if name.startswith("[") else name)
    except ValueError:
        return False
    return name.startswith("[") == (":" in name)


def _cookie(header, name):
    """The value of cookie ``name`` in a ``Cookie`` header (None without it)."""
    for part in str(header).split(";"):
        k, eq, v = part.strip().partition("=")
        if eq and k == name:
            return v
    return None


def _is_loopback(host):
    if str(host).lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(str(host).strip("[]")).is_loopback
    except ValueError:
        return False



class LiveView:
    """The browser view; a context manager that serves until it exits.

    Parameters
    ----------
    port : int, default 0
        0 picks a free port; :attr:`url` says which.
    host : str, default "127.0.0.1"
        The address to listen on.  Anything but a loopback address is logged as a warning
        (every machine that reaches it sees the camera, and can send input if it learns
        the token); ``"0.0.0.0"`` / ``"::"`` listen on every address.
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
        a read-only view.  Print :attr:`url` (which carries it) on the terminal for the
        person who runs it; it is never in the page.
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
    def base_url(self):
        """``http://HOST:PORT/``: the view's address (a wildcard bind is reached on the
        loopback address here; from elsewhere, on this machine's address)."""
        host = {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(self.host, self.host)
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/"

    @property
    def url(self):
        """The URL to give the person at the robot: :attr:`base_url`, with controls
        followed by ``?token=TOKEN`` -- opening it logs that browser in (an HttpOnly,
        SameSite=Strict cookie) and redirects to ``/``; the page never carries the token."""
        if self.token is None:
            return self.base_url
        return f"{self.base_url}?{TOKEN_QUERY}={self.token}"

    @property
    def cookie_name(self):
        """The login cookie's name: one per port (a browser's cookies for 127.0.0.1 are
        shared by every port)."""
        return f"vplnet-{self.port}"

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

    def _request_failed(self, exc=None, what="a request failed"):
        """One log line ``view: WHAT (Error: message)``, at most one a second."""
        exc = exc if exc is not None else sys.exc_info()[1]
        if isinstance(exc, (BrokenPipeError, ConnectionResetError)):
            return  # the browser went away mid-answer
        now = time.monotonic()
        if self.log is not None and now - self._last_error >= 1.0:
            self._last_error = now
            try:
                self.log(f"view: {what} ({type(exc).__name__}: {exc})")
            except Exception:  # noqa: BLE001
                pass

    def _wake(self):
        web = self._web
        if web is not None:
            web.wake()

    # -- the checks (called by the server for every request) -----------------------------
    def _names(self):
        """The host names (no port) a request may name: the loopback names, the bound
        address; with a wildcard bind (``0.0.0.0``, ``::``), also this machine's name and
        any IP address (an IP literal cannot be a rebound name)."""
        names = {"127.0.0.1", "localhost", "[::1]"}
        h = self.host.lower()
        names.add(f"[{h}]" if ":" in h else h)
        if h in _WILDCARDS:
            names.add(socket.gethostname().lower())
        return names

    def host_allowed(self, host):
        """Whether a request's ``Host`` header names this server (DNS-rebinding guard):
        one of :meth:`_names` (or, with a wildcard bind, an IP address) and this port."""
        if not host:
            return False
        name, port = _split_host(host.strip().lower())
        if name is None or port != str(self.port) and not (port == "" and self.port == 80):
            return False
        if name in self._names():
            return True
        return self.host.lower() in _WILDCARDS and _is_ip(name)

    def origin_allowed(self, origin):
        """Whether an ``Origin`` header is this server's own page (``http://`` + an allowed
        Host); a missing one is refused (browsers send it on every POST and upgrade)."""
        if not origin or not origin.lower().startswith("http://"):
            return False
        return self.host_allowed(origin[len("http://"):])

    def authorised(self, headers):
        """Whether a request (its headers: a dict of lower-case names) carries this run's
        token: the login cookie (:attr:`cookie_name`) or the ``X-VPLNet-Token`` header
        (scripts).  Always False for a read-only view."""
        if self.token is None:
            return False
        if self.token_ok(headers.get(TOKEN_HEADER.lower())):
            return True
        return self.token_ok(_cookie(headers.get("cookie", ""), self.cookie_name))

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
        s = empty_state()
        if snap is not None and snap[0] == "loop":
            s.update(loop_state(snap, self._strip, self._rate, self._colour))
        elif snap is not None and snap[0] == "frame":
            s.update(frame_state(snap, self._frame_times))
        elif snap is not None:
            s.update(snap[3])
        s.update({"counts": dict(self._counts), "status_text": self._status_text,
                  "held": sorted(self._held), "stability_selected": self._stability,
                  "colours": {k: list(v) for k, v in self._colours.items()},
                  "version": self._version})
        self._cache = (key, s)
        return s

    def _image(self, kind):
        """``(version, bytes)`` of the latest frame (``"frame"``: JPEG, ``"png"``: PNG) or
        window (``"window"``: PNG); encoded once per version, in the server's thread."""
        snap, version = self._snapshot, self._version
        cached = self._images.get(kind)
        if cached is not None and cached[0] == version:
            return cached
        data = encode_image(kind, snap)
        if data is None:  # no window
            return version, None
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

    def config(self, controls=True):
        """What the page's script needs beyond the state (in a meta tag of the page);
        ``controls`` False: the read-only page's (no controls)."""
        return {"colours": {k: list(v) for k, v in COLOURS.items()}, "bar_px": BAR_PX,
                "strip_s": STRIP_S, "window_scale": WINDOW_SCALE, "frame_px": FRAME_PX,
                "controls": self.controls.to_dict() if self.controls and controls else None}

    def page(self, authorised=False):
        """``GET /``: the page, complete from the server's state (every text escaped); the
        controls only for a browser that is ``authorised`` (logged in with the token), a
        read-only page otherwise.  The token itself is never in it."""
        s = self.state()
        show = self.controls is not None and authorised
        note = ("" if show or self.controls is None else
                "read-only: to use the controls, open the URL printed on the terminal "
                "(it carries this run's token)")
        return render_page(s, title=self.title, config=self.config(show),
                           controls=self.controls if show else None, colours=self._colours,
                           note=note)
