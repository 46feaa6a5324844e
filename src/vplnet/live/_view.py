"""A live view in the browser: a small HTTP server on 127.0.0.1 (standard library only).

``GET /`` is a page with the camera frame and the processing rectangle drawn over it, the
current class (or "nothing recognised" and why), the channel outputs as bars, the centring
cue, the last command and the loop's phase; the page is rendered complete on the server (so
it is right without JavaScript) and then polls ``GET /state.json`` and reloads
``GET /frame.png`` four times a second.  Bars: gesture channels blue, object channels
orange, stability channels purple, the winning scene channel green; the rectangle is red.
The frame is PNG-encoded when the page asks for it, in the server's thread, not in the loop.
"""

from __future__ import annotations

import html
import io
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

__all__ = ["LiveView", "COLOURS"]

COLOURS = {"gesture": (31, 119, 180), "object": (255, 127, 14), "stability": (148, 103, 189),
           "winner": (44, 160, 44), "rect": (255, 0, 0)}
BAR_PX = 200  # width of a bar at channel output 1.0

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
<p>phase: <span id="phase">{phase}</span>, frame <span id="n">{n}</span></p></div>
<script>
const C = {colours};
function bars(s) {{
  return s.channels.map(function (c) {{
    const col = c.winner ? C.winner : C[c.group];
    const w = Math.max(0, Math.min(1.5, c.value)) * {bar_px};
    return '<div class="row"><span class="name">' + c.name + '</span><span class="bar" '
      + 'style="width:' + w.toFixed(0) + 'px; background:rgb(' + col.join(',') + ')"></span> '
      + c.value.toFixed(2) + '</div>';
  }}).join('');
}}
async function poll() {{
  try {{
    const s = await (await fetch('/state.json')).json();
    document.getElementById('label').textContent = s.label;
    document.getElementById('reason').textContent = s.reason;
    document.getElementById('bars').innerHTML = bars(s);
    document.getElementById('cue').textContent = s.cue;
    document.getElementById('command').textContent = s.command;
    document.getElementById('phase').textContent = s.phase;
    document.getElementById('n').textContent = s.n;
    const r = document.getElementById('rect');
    r.style.left = s.rect[0] + 'px'; r.style.top = s.rect[1] + 'px';
    r.style.width = s.rect[2] + 'px'; r.style.height = s.rect[3] + 'px';
    document.getElementById('img').src = '/frame.png?n=' + s.n;
  }} catch (e) {{}}
}}
setInterval(poll, 250);
</script></body></html>
"""


def _bars_html(channels):
    out = []
    for c in channels:
        col = COLOURS["winner"] if c["winner"] else COLOURS[c["group"]]
        w = int(round(max(0.0, min(1.5, c["value"])) * BAR_PX))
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
    """

    def __init__(self, port=0, host="127.0.0.1"):
        self.host, self.port = host, int(port)
        self._lock = threading.Lock()
        self._image = None
        self._state = {"n": 0, "label": "waiting for frames", "reason": "", "channels": [],
                       "cue": "", "command": "none", "phase": "", "rect": [0, 0, 0, 0],
                       "frame_size": [320, 240]}
        self._server = None
        self._thread = None

    @property
    def url(self):
        return f"http://{self.host}:{self.port}/"

    def __enter__(self):
        view = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # quiet
                pass

            def do_GET(self):
                path = self.path.split("?", 1)[0]
                if path == "/":
                    body, kind = view.page().encode("utf-8"), "text/html; charset=utf-8"
                elif path == "/state.json":
                    body, kind = json.dumps(view.state()).encode(), "application/json"
                elif path == "/frame.png":
                    body, kind = view.frame_png(), "image/png"
                else:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

        self._server = ThreadingHTTPServer((self.host, self.port), Handler)
        self._server.daemon_threads = True
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True,
                                        name="vplnet-view")
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None

    # -- state ----------------------------------------------------------------------------
    def set_state(self, image, state):
        """Show ``image`` (the frame) with ``state`` (keys as :meth:`state` returns)."""
        with self._lock:
            self._image = image
            self._state = {**self._state, **state}

    def update(self, image, loop, decision):
        """Called by the loop after every processed frame."""
        from ._centring import crop_box

        names = decision and loop.decider.channel_names
        H, W = image.shape[:2]
        x0, y0, x1, y1 = crop_box(loop.window, H, W)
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
            "frame_size": [W, H], "active": decision.active or ""})

    def state(self):
        with self._lock:
            return dict(self._state)

    def frame_png(self):
        from PIL import Image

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

    def page(self):
        s = self.state()
        fw, fh = s["frame_size"]
        rx, ry, rw, rh = s["rect"]
        colours = json.dumps({k: list(v) for k, v in COLOURS.items()})
        return _PAGE.format(
            fw=fw, fh=fh, rect=COLOURS["rect"], rx=rx, ry=ry, rw=rw, rh=rh, n=s["n"],
            label=html.escape(s["label"]), reason=html.escape(s["reason"]),
            bars=_bars_html(s["channels"]), cue=html.escape(s["cue"]),
            command=html.escape(s["command"]), phase=html.escape(s["phase"]),
            colours=colours, bar_px=BAR_PX)
