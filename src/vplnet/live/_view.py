"""A live view in the browser: a small HTTP server on 127.0.0.1 (standard library only).

``GET /`` is a page with the camera frame and the processing rectangle drawn over it, the
current class (or "nothing recognised" and why), the channel outputs as bars, the centring
cue, the last command and the loop's phase; the page is rendered complete on the server (so
it is right without JavaScript) and then polls ``GET /state.json`` and reloads
``GET /frame.png`` four times a second.  Bars: gesture channels blue, object channels
orange, stability channels purple, the winning scene channel green; the rectangle is red.
The frame is PNG-encoded when the page asks for it, in the server's thread, not in the loop.

What it exposes and to whom (see ``docs/security.md``): the view is **read-only** -- it
answers ``GET`` and ``HEAD`` of four fixed paths, ignores query strings and refuses every
other method (405), so it takes no input and has no per-run token.  It listens on
127.0.0.1 only by default and answers only requests whose ``Host`` header is
``127.0.0.1:PORT``, ``localhost:PORT`` or the bound ``HOST:PORT`` (403 otherwise), so a web
page elsewhere cannot read the camera frames through DNS rebinding.  Every response carries
a Content-Security-Policy that allows scripts only from the view's own ``/view.js`` (no
inline script, no ``eval``, no event-handler attributes) and no framing; the script writes
class names and every other text from the model as text nodes, never as HTML.
"""

from __future__ import annotations

import html
import io
import json
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
from PIL import Image

__all__ = ["LiveView", "COLOURS"]

COLOURS = {"gesture": (31, 119, 180), "object": (255, 127, 14), "stability": (148, 103, 189),
           "winner": (44, 160, 44), "rect": (255, 0, 0)}
BAR_PX = 200  # width of a bar at channel output 1.0

# Scripts only from the view itself (no inline script, no eval, no inline event handlers),
# fetches and images only from it, styles from it and inline (the server-rendered page
# positions the rectangle and sizes the bars with style attributes), no framing, no forms.
CSP = ("default-src 'none'; script-src 'self'; connect-src 'self'; img-src 'self'; "
       "style-src 'self' 'unsafe-inline'; base-uri 'none'; form-action 'none'; "
       "frame-ancestors 'none'")

_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>vplnet live</title>
<style>
body {{ font-family: sans-serif; margin: 10px; background: #fff; color: #222; }}
#frame {{ position: relative; display: inline-block; vertical-align: top; }}
#frame img {{ display: block; width: {fw}px; height: {fh}px; image-rendering: pixelated; }}
#rect {{ position: absolute; border: 3px solid rgb{rect}; box-sizing: border-box; }}
#side {{ display: inline-block; vertical-align: top; margin-left: 16px; width: 420px; }}
#label {{ font-size: 28px; font-weight: bold; margin-bottom: 6px; }}
.row {{ height: 16px; margin: 3px 0; white-space: nowrap; font-size: 12px; }}
.name {{ display: inline-block; width: 140px; }}
.bar {{ display: inline-block; height: 14px; vertical-align: middle; }}
</style></head><body>
<div id="frame"><img id="img" src="/frame.png?n={n}" alt="frame">
<div id="rect" style="left:{rx}px; top:{ry}px; width:{rw}px; height:{rh}px"></div></div>
<div id="side"><div id="label">{label}</div><div id="reason">{reason}</div>
<div id="bars">{bars}</div>
<p>centring: <span id="cue">{cue}</span></p>
<p>last command: <span id="command">{command}</span></p>
<p>phase: <span id="phase">{phase}</span>, frame <span id="n">{n}</span></p>
<p>frame age: <span id="age">{age}</span></p></div>
<script src="/view.js"></script></body></html>
"""

# Static for the run (the colours and the bar scale only); every text from the model or the
# loop goes into the page as a text node (textContent), never as HTML.
_SCRIPT = """"use strict";
const C = {colours};
function bars(s) {{
  const box = document.createDocumentFragment();
  for (const c of s.channels) {{
    const col = c.winner ? C.winner : C[c.group];
    const w = Math.max(0, Math.min(1.5, Number(c.value))) * {bar_px};
    const row = document.createElement('div');
    row.className = 'row';
    const name = document.createElement('span');
    name.className = 'name';
    name.textContent = String(c.name);
    const bar = document.createElement('span');
    bar.className = 'bar';
    bar.style.width = w.toFixed(0) + 'px';
    if (col) bar.style.background = 'rgb(' + col.map(Number).join(',') + ')';
    row.append(name, bar, document.createTextNode(' ' + Number(c.value).toFixed(2)));
    box.append(row);
  }}
  return box;
}}
function px(v) {{ return Number(v) + 'px'; }}
async function poll() {{
  try {{
    const s = await (await fetch('/state.json', {{cache: 'no-store'}})).json();
    for (const k of ['label', 'reason', 'cue', 'command', 'phase', 'n', 'age'])
      document.getElementById(k).textContent = String(s[k]);
    document.getElementById('bars').replaceChildren(bars(s));
    const r = document.getElementById('rect');
    r.style.left = px(s.rect[0]); r.style.top = px(s.rect[1]);
    r.style.width = px(s.rect[2]); r.style.height = px(s.rect[3]);
    document.getElementById('img').src = '/frame.png?n=' + encodeURIComponent(s.n);
  }} catch (e) {{}}
}}
setInterval(poll, 250);
"""


def _num(v):
    """A number for the page's CSS (0 for anything else)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return 0
    return int(v) if np.isfinite(v) else 0


def _bars_html(channels):
    out = []
    for c in channels:
        col = COLOURS["winner"] if c["winner"] else COLOURS.get(c["group"], (128, 128, 128))
        w = _num(round(max(0.0, min(1.5, float(c["value"]))) * BAR_PX))
        out.append(f'<div class="row"><span class="name">{html.escape(c["name"])}</span>'
                   f'<span class="bar" style="width:{w}px; background:rgb{col}"></span> '
                   f'{c["value"]:.2f}</div>')
    return "".join(out)


class LiveView:
    """The browser view; a context manager that serves until it exits.

    Parameters
    ----------
    port : int, default 0
        0 picks a free port; :attr:`url` says which.
    host : str, default "127.0.0.1"
        Only the local machine by default.
    log : callable, optional
        ``log(str)``: one line for a request that failed (at most one a second), instead
        of the standard library's traceback.

    Attributes
    ----------
    refused : int
        Requests refused for their Host header or method (403, 405).
    """

    def __init__(self, port=0, host="127.0.0.1", *, log=None):
        self.host, self.port = host, int(port)
        self.log = log
        self.refused = 0
        self._last_error = 0.0
        self._lock = threading.Lock()
        self._image = None
        self._state = {"n": 0, "label": "waiting for frames", "reason": "", "channels": [],
                       "cue": "", "command": "none", "phase": "", "age": "",
                       "rect": [0, 0, 0, 0],
                       "frame_size": [320, 240]}
        self._server = None
        self._thread = None

    @property
    def url(self):
        return f"http://{self.host}:{self.port}/"

    def __enter__(self):
        view = self

        class Handler(BaseHTTPRequestHandler):
            server_version = "vplnet-view"
            sys_version = ""

            def log_message(self, *args):  # quiet
                pass

            def _headers(self, kind, length):
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(length))
                self.send_header("Cache-Control", "no-store")
                self.send_header("Content-Security-Policy", CSP)
                self.send_header("X-Content-Type-Options", "nosniff")
                self.send_header("X-Frame-Options", "DENY")
                self.send_header("Referrer-Policy", "no-referrer")
                self.send_header("Cross-Origin-Resource-Policy", "same-origin")

            def _refuse(self, code, text, extra=()):
                view.refused += code != 404
                body = (text + "\n").encode()
                self.send_response(code)
                for k, v in extra:
                    self.send_header(k, v)
                self._headers("text/plain; charset=utf-8", len(body))
                self.end_headers()
                if self.command != "HEAD":
                    self.wfile.write(body)

            def _answer(self, head):
                if not view.host_allowed(self.headers.get("Host")):
                    self._refuse(403, "vplnet view: this Host is not served (use "
                                      f"http://127.0.0.1:{view.port}/)")
                    return
                path = self.path.split("?", 1)[0]
                if path == "/":
                    body, kind = view.page().encode("utf-8"), "text/html; charset=utf-8"
                elif path == "/view.js":
                    body, kind = view.script().encode("utf-8"), "text/javascript; charset=utf-8"
                elif path == "/state.json":
                    body, kind = json.dumps(view.state()).encode(), "application/json"
                elif path == "/frame.png":
                    body, kind = view.frame_png(), "image/png"
                else:
                    self._refuse(404, "vplnet view: not found")
                    return
                self.send_response(200)
                self._headers(kind, len(body))
                self.end_headers()
                if not head:
                    self.wfile.write(body)

            def do_GET(self):
                self._answer(head=False)

            def do_HEAD(self):
                self._answer(head=True)

            def _no_input(self):
                # read-only: no method that carries input is served (and none is read)
                self.close_connection = True
                if not view.host_allowed(self.headers.get("Host")):
                    self._refuse(403, "vplnet view: this Host is not served")
                    return
                self._refuse(405, "vplnet view: read-only (GET and HEAD only)",
                             [("Allow", "GET, HEAD")])

            do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _no_input

        class Server(ThreadingHTTPServer):
            daemon_threads = True

            def handle_error(self, request, client_address):
                view._request_failed()

        self._server = Server((self.host, self.port), Handler)
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(target=self._serve, daemon=True, name="vplnet-view")
        self._thread.start()
        return self

    def _serve(self):
        """The server thread's body (an exception here ends the thread; a
        :class:`~vplnet.live.LiveLoop` running then stops the robot and fails the run)."""
        self._server.serve_forever()

    def _request_failed(self):
        exc = sys.exc_info()[1]
        if isinstance(exc, (BrokenPipeError, ConnectionResetError)):
            return  # the browser went away mid-answer
        now = time.monotonic()
        if self.log is not None and now - self._last_error >= 1.0:
            self._last_error = now
            try:
                self.log(f"view: a request failed ({type(exc).__name__}: {exc})")
            except Exception:  # noqa: BLE001
                pass

    def host_allowed(self, host):
        """Whether a request's ``Host`` header names this server (DNS-rebinding guard)."""
        if not host:
            return False
        host = host.strip().lower()
        names = {"127.0.0.1", "localhost", str(self.host).lower()}
        if ":" in str(self.host):  # an IPv6 address is written in brackets
            names.add(f"[{str(self.host).lower()}]")
        allowed = {f"{n}:{self.port}" for n in names}
        if self.port == 80:
            allowed |= names
        return host in allowed

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """Stop serving (idempotent; bounded, also when the server's thread has died)."""
        server, self._server = self._server, None
        if server is None:
            return
        if self._thread is not None and self._thread.is_alive():
            # shutdown() waits for serve_forever to return, for ever if it never ran
            stopper = threading.Thread(target=server.shutdown, daemon=True,
                                       name="vplnet-view-close")
            stopper.start()
            stopper.join(2.0)
        server.server_close()

    # -- state ----------------------------------------------------------------------------
    def set_state(self, image, state):
        """Show ``image`` (the frame) with ``state`` (keys as :meth:`state` returns)."""
        with self._lock:
            self._image = image
            self._state = {**self._state, **state}

    def update(self, image, loop, decision, age_ns=None):
        """Called by the loop after every processed frame; ``age_ns``: the frame's age
        (now minus its stamp) where the source has live stamps (a ROS topic)."""
        names = decision and loop.decider.channel_names
        H, W = image.shape[:2]
        x0, y0, x1, y1 = loop.window.crop_box(H, W)
        best = None
        if decision.kind:
            best = f"{decision.kind}:{decision.label}"
        channels = [{"name": n, "group": n.split(":", 1)[0], "value": float(v),
                     "winner": n == best} for n, v in zip(names, decision.channels)]
        if decision.recognised:
            label = f"{decision.kind}: {decision.label}"
            if decision.stability:
                label += f" ({decision.stability})"
        else:
            label = "nothing recognised"
        last = loop.robot.last_command
        command = "none" if last is None else (
            "stop" if last.is_zero else
            "v = (" + ", ".join(f"{v:+.3f}" for v in last.linear) + ") m/s, tool frame")
        self.set_state(np.array(image, copy=True), {
            "n": int(decision.index), "label": label, "reason": decision.reason,
            "channels": channels, "cue": loop.cue.text if loop.cue is not None else "",
            "command": command, "phase": loop.phase, "rect": [x0, y0, x1 - x0, y1 - y0],
            "frame_size": [W, H], "active": decision.active or "",
            "age": "" if age_ns is None else
            f"{age_ns / 1e6:.0f} ms ({loop.source_dropped_now()} dropped by the source)"})

    def state(self):
        with self._lock:
            return dict(self._state)

    def frame_png(self):
        with self._lock:
            image = self._image
        if image is None:
            image = np.zeros((240, 320), dtype=np.uint8)
        a = np.asarray(image)
        if a.dtype != np.uint8:
            a = (np.clip(a.astype(np.float64) / (65535.0 if a.dtype == np.uint16 else 1.0), 0, 1)
                 * 255 + 0.5).astype(np.uint8)
        if a.ndim == 3 and a.shape[2] == 1:
            a = a[:, :, 0]
        buf = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(a[:, :, :3] if a.ndim == 3 else a)).save(
            buf, format="PNG", compress_level=1)
        return buf.getvalue()

    def script(self):
        """``/view.js``: the page's polling script (static for the run)."""
        colours = json.dumps({k: list(v) for k, v in COLOURS.items()})
        return _SCRIPT.format(colours=colours, bar_px=BAR_PX)

    def page(self):
        s = self.state()
        fw, fh = s["frame_size"]
        rx, ry, rw, rh = s["rect"]
        return _PAGE.format(
            fw=_num(fw), fh=_num(fh), rect=COLOURS["rect"], rx=_num(rx), ry=_num(ry),
            rw=_num(rw), rh=_num(rh), n=html.escape(str(s["n"]), quote=True),
            label=html.escape(s["label"]), reason=html.escape(s["reason"]),
            bars=_bars_html(s["channels"]), cue=html.escape(s["cue"]),
            command=html.escape(s["command"]), phase=html.escape(s["phase"]),
            age=html.escape(s["age"]))
