"""What the live view shows: the state it pushes, the images it encodes, and the page it
renders on the server -- for :class:`vplnet.live.LiveView` (:mod:`vplnet.live._view`),
which holds what was handed over, caches, and serves.

The state (:func:`empty_state`, :func:`loop_state` for a frame the loop processed,
:func:`frame_state` for one shown without a loop) is a dict of plain JSON values: what
``/state`` answers, what the WebSocket pushes, and what :func:`render_page` writes into
the page (``GET /``, complete without JavaScript; every text escaped, numbers made
finite; CSS and SVG only in attributes the Content-Security-Policy allows).  The images
(:func:`encode_image`) are the frame (JPEG, at most 1.5 times its width on the page, or
PNG at its own size) and the model's window (PNG, grey).  The snapshots read here are the
tuples that :meth:`LiveView.update` and :meth:`LiveView.update_frame` hand over:
``("loop", image, window, decision, loop, age_ns, last_command, phase, cue, frames,
t_up)`` and ``("frame", image, window, rect, frames)``.

The colours (:data:`COLOURS`: groups, the winner, the rectangle, the arrow, rejections;
:data:`PALETTE`: one per class, in order of first appearance) and the sizes on the page
(:data:`BAR_PX`, :data:`FRAME_PX`, :data:`WINDOW_SCALE`, :data:`STRIP_S`) are shared with
the page's script through :meth:`LiveView.config`.
"""

from __future__ import annotations

import html
import io
import json
import math
import time

import numpy as np
from PIL import Image

__all__ = ["BAR_PX", "COLOURS", "FRAME_PX", "PALETTE", "STRIP_S", "WINDOW_SCALE",
           "arrow_geometry", "empty_state", "encode_image", "frame_state", "loop_state",
           "render_page"]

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


def _num(v):
    """A finite number for the page's CSS and SVG (0 for anything else)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return 0
    return round(v, 3) if math.isfinite(v) else 0


def _esc(v):
    return html.escape(str(v), quote=True)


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


# -- the state ------------------------------------------------------------------------------
def empty_state():
    """The state before anything is handed over (every key the page reads)."""
    return {"mode": "live", "n": 0, "label": "waiting for frames", "reason": "",
            "channels": [], "cue": "", "command": "none", "phase": "", "age": "",
            "rect": [0, 0, 0, 0], "frame_size": [320, 240], "margin": 0,
            "margin_threshold": 0, "recognised": False, "scene": None, "motion": None,
            "strip": [], "fps": 0, "latency_ms": 0, "latency_ms_median": 0, "link": "",
            "robot": "", "robot_status": "", "deadman": "", "deadman_tripped": False,
            "stale_s": 0, "active": "", "has_window": False}


def frame_state(snap, frame_times):
    """The state of a frame shown without a loop (a ``("frame", ...)`` snapshot);
    ``frame_times`` holds the ``perf_counter`` seconds of the recent update_frame calls."""
    _, image, window, rect, frames = snap
    H, W = np.shape(image)[:2]
    # the rate: update_frame calls per second over the last 2 s (0 once they stop)
    now = time.perf_counter()
    times = [x for x in list(frame_times) if now - x <= 2.0]
    fps = ((len(times) - 1) / (times[-1] - times[0])
           if len(times) >= 2 and times[-1] > times[0] else 0.0)
    return {"mode": "frame", "n": int(frames),
            "rect": [_num(v) for v in rect] if rect is not None else [0, 0, W, H],
            "frame_size": [W, H], "label": "", "has_window": window is not None,
            "fps": _num(fps)}


def loop_state(snap, strip_ticks, rate, colour):
    """The state of a frame the loop processed (a ``("loop", ...)`` snapshot).

    ``strip_ticks`` holds ``(t_ns, scene or None)`` of the recent decisions; ``rate``
    ``(perf_counter s, loop frames)`` of the states built (one is appended here per new
    frame count); ``colour(name)`` gives a channel its colour (a class is given one the
    first time it is seen)."""
    (_, image, window, d, loop, age_ns, last, phase, cue, frames, t_up) = snap
    H, W = image.shape[:2]
    x0, y0, x1, y1 = loop.window.crop_box(H, W)
    names = list(getattr(loop.decider, "channel_names", []))
    best = f"{d.kind}:{d.label}" if d.kind else None
    channels = [{"name": n, "group": n.split(":", 1)[0], "value": float(v),
                 "winner": n == best} for n, v in zip(names, d.channels)]
    for n in names:
        if not n.startswith("stability:"):
            colour(n)
    if d.recognised:
        label = f"{d.kind}: {d.label}" + (f" ({d.stability})" if d.stability else "")
    else:
        label = "nothing recognised"
    # the strip: the decisions of the last STRIP_S seconds (frame time)
    strip = []
    for t_ns, scene in list(strip_ticks):
        ago = (d.t_ns - t_ns) / 1e9
        if 0 <= ago <= STRIP_S:
            strip.append([round(ago, 3), scene])
    # the rate: loop frames per second over the states built in the last 2 s
    now = time.perf_counter()
    if not rate or rate[-1][1] != frames:
        rate.append((t_up, frames))
    old = [r for r in rate if t_up - r[0] <= 2.0]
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


# -- the images -----------------------------------------------------------------------------
def encode_image(kind, snap):
    """The bytes of the frame (``"frame"``: JPEG, at most 1.5 times its width on the page;
    ``"png"``: PNG at its own size) or of the window (``"window"``: PNG; None without one)
    of a snapshot (None: a blank frame)."""
    if kind == "window":
        win = None if snap is None else snap[2]
        if win is None:
            return None
        return _encode(_window8(win), "PNG")
    image = np.zeros((240, 320), np.uint8) if snap is None else snap[1]
    a = _grey8(image)
    if kind == "frame":
        step = int(np.ceil(a.shape[1] / (1.5 * FRAME_PX)))
        return _encode(a[::step, ::step] if step > 1 else a, "JPEG")
    return _encode(a, "PNG")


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


def _controls_html(c, s, colours):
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


def render_page(s, *, title, config, controls, colours, note=""):
    """``GET /``: the page for the state ``s``, complete without JavaScript (every text
    escaped); ``config`` goes into a meta tag for the script, ``controls`` (or None:
    read-only) are drawn as buttons, ``colours`` maps a class to its colour, ``note`` (a
    line above the status line) says why a page has no controls."""
    fw, fh = s["frame_size"]
    fw, fh = max(_num(fw), 1), max(_num(fh), 1)
    rx, ry, rw, rh = (_num(v) for v in s["rect"])
    pct = [100 * rx / fw, 100 * ry / fh, 100 * rw / fw, 100 * rh / fh]
    disp_h = round(FRAME_PX * fh / fw)
    n = _esc(s.get("version", 0))
    margin = float(s.get("margin") or 0)
    thr = float(s.get("margin_threshold") or 0)
    fps = s.get("fps") or 0
    # class live-only: what only a loop fills, hidden in frame mode (body.frame-mode)
    mode = ' class="frame-mode"' if s.get("mode") == "frame" else ""
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{_esc(title)}</title>
<meta name="vplnet-config" content="{_esc(json.dumps(config))}">
<link rel="stylesheet" href="/view.css"></head><body{mode}>
<div id="left">
<div id="frame" style="width:{FRAME_PX}px; height:{disp_h}px">
<img id="img" src="/frame.png?n={n}" alt="camera frame" width="{FRAME_PX}" height="{disp_h}">
<div id="rect" style="left:{pct[0]:.3f}%; top:{pct[1]:.3f}%; width:{pct[2]:.3f}%;
 height:{pct[3]:.3f}%"></div></div>
<div id="strip" class="live-only" title="the last {STRIP_S:g} s of decisions">{
_strip_html(s, colours)}</div>
<div id="strip-caption" class="caption live-only">decisions of the last {STRIP_S:g} s
 (grey: rejected; newest right)</div>
{_controls_html(controls, s, colours)}{
f'<p id="read-only">{_esc(note)}</p>' if note else ""}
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
