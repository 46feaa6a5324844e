"""The live view: its state and frames over HTTP and the WebSocket, its page in headless
Chromium (the frame at a readable size with the rectangle, the window, the strip, the
arrow, the bars), the Host check, the read-only refusals and the CSP."""

import http.client
import io
import json
import sys
import time
import urllib.request
from pathlib import Path
from types import SimpleNamespace
from urllib.parse import urlparse

import numpy as np
import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/browser.py

from browser import Browser  # noqa: E402
from vplnet.data import Window  # noqa: E402
from vplnet.live import Decision, LiveView, Twist  # noqa: E402
from vplnet.live._view import BAR_PX, COLOURS, arrow_geometry  # noqa: E402

NAMES = ["gesture:left", "gesture:right", "gesture:come", "object:cube", "stability:stable"]


def _state():
    channels = [("gesture:left", 0.10), ("gesture:right", 0.95), ("gesture:come", 0.30),
                ("object:cube", 0.55), ("stability:stable", 0.40)]
    return {"n": 7, "label": "gesture: right", "reason": "", "cue": "hand centred",
            "command": "v = (+0.000, -0.020, +0.000) m/s, tool frame", "phase": "guide",
            "rect": [40, 30, 240, 180], "frame_size": [320, 240],
            "channels": [{"name": n, "group": n.split(":")[0], "value": v,
                          "winner": n == "gesture:right"} for n, v in channels]}


def fake_loop(command=(0.0, 0.02, 0.0), names=NAMES):
    """What the view reads of a LiveLoop, with a 320 x 240 frame's rectangle at 40, 30."""
    stats = SimpleNamespace(frames=0, latency_ns={"total": [2_000_000] * 10})
    decider = SimpleNamespace(channel_names=list(names), deadman_s=0.5,
                              margin_threshold=0.2, time_since_confirmed=lambda t: 0.04)
    robot = SimpleNamespace(last_command=None if command is None else Twist(command),
                            connected=True, name="jsonl", status={"mode": "ready"})
    return SimpleNamespace(window=Window(rect=(40, 30, 240, 180)), decider=decider,
                           robot=robot, stats=stats, phase="guide", cue=None,
                           controller=SimpleNamespace(speed_limit=0.05),
                           source_dropped_now=lambda: 0)


def decision(i, scene="gesture:right", fps=30, margin=0.6, reason=""):
    kind, label = scene.split(":") if scene else ("gesture", "left")
    values = np.array([0.1, 0.9, 0.3, 0.55, 0.4]) if scene else np.full(5, 0.3)
    return Decision(index=i, t_ns=int(i * 1e9 / fps), kind=kind, label=label, stability="",
                    margin=margin, distance=1.0, error=0.1, recognised=bool(scene),
                    reason=reason, channels=values, active=scene or None,
                    latency_ns={"total": 1_800_000})


def feed(view, loop, n=60, frame=None, window=None, pattern=("gesture:right",)):
    """``n`` decisions 1/30 s apart (the scenes cycling through ``pattern``; None: a
    rejection)."""
    frame = np.full((240, 320), 90, np.uint8) if frame is None else frame
    for i in range(n):
        loop.stats.frames += 1
        scene = pattern[(i // 10) % len(pattern)]
        d = decision(i, scene, reason="" if scene else "low margin 0.05 < 0.2",
                     margin=0.6 if scene else 0.05)
        if window is None:
            view.update(frame, loop, d)
        else:
            view.update(frame, loop, d, window=window)


def request(url, method="GET", host=None, headers=None, body=None):
    u = urlparse(url)
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=5)
    h = dict(headers or {})
    if host is not None:
        h["Host"] = host  # a Host header given replaces http.client's own
    if body is None and method == "POST":
        body = b"x"
    path = (u.path or "/") + (f"?{u.query}" if u.query else "")
    conn.request(method, path, body=body, headers=h)
    r = conn.getresponse()
    data = r.read()
    conn.close()
    return r.status, dict(r.getheaders()), data


# -- HTTP and WebSocket ---------------------------------------------------------------------
def test_state_and_frame_over_http():
    frame = np.zeros((240, 320, 3), np.uint8)
    frame[..., 1] = 128
    with LiveView() as view:
        view.set_state(frame, _state())
        with urllib.request.urlopen(view.base_url + "state.json", timeout=5) as r:
            s = json.load(r)
        assert s["label"] == "gesture: right" and s["rect"] == [40, 30, 240, 180]
        with urllib.request.urlopen(view.base_url + "frame.png", timeout=5) as r:
            img = np.asarray(Image.open(io.BytesIO(r.read())))
        np.testing.assert_array_equal(img, frame)
        with urllib.request.urlopen(view.url, timeout=5) as r:
            page = r.read().decode()
        assert "gesture: right" in page and "hand centred" in page
        assert view.url.startswith("http://127.0.0.1:") and view.port > 0


def test_the_loop_state_is_built_from_references():
    """update() keeps the frame and the decision by reference (nothing copied or encoded
    in the loop's thread); the state says the class, margin, rectangle, motion, link."""
    loop = fake_loop()
    frame = np.full((240, 320), 90, np.uint8)
    win = np.linspace(0, 1, 59 * 81, dtype=np.float32).reshape(59, 81)
    with LiveView() as view:
        feed(view, loop, 40, frame=frame, window=win, pattern=("gesture:right", None))
        assert view._snapshot[1] is frame and view._snapshot[2] is win
        s = view.state()
        assert s["n"] == 39 and s["rect"] == [40, 30, 240, 180] and s["frame_size"] == [320, 240]
        assert s["label"] == "nothing recognised" and s["reason"].startswith("low margin")
        assert s["margin"] == 0.05 and s["margin_threshold"] == 0.2
        assert s["motion"] == {"linear": [0.0, 0.02, 0.0], "zero": False, "limit": 0.05}
        assert s["link"] == "up" and s["robot_status"] == '{"mode": "ready"}'
        assert s["deadman"].startswith("idle")
        # the strip: 40 decisions 1/30 s apart, all within 5 s: right x 20, rejected x 20
        scenes = [sc for _, sc in s["strip"]]
        assert len(scenes) == 40 and scenes.count("gesture:right") == 20 \
            and scenes.count(None) == 20
        assert s["colours"]["gesture:right"] != s["colours"]["gesture:left"]
        # the window as the model sees it: its PNG is the window, scaled to 0..255
        with urllib.request.urlopen(view.base_url + "window.png", timeout=5) as r:
            w = np.asarray(Image.open(io.BytesIO(r.read())))
        np.testing.assert_array_equal(w, (win * 255 + 0.5).astype(np.uint8))
        time.sleep(0.6)  # no frame for more than the dead-man time: the page says so
        view.touch()  # the state is built once per frame (or tick); no frame came
        s = view.state()
        assert s["deadman_tripped"] and "no frame for" in s["deadman"], s["deadman"]


def test_state_and_frames_are_pushed_over_the_websocket_latest_only():
    from websockets.sync.client import connect

    loop = fake_loop()
    frame = np.zeros((240, 320, 3), np.uint8)
    with LiveView() as view:
        host = f"127.0.0.1:{view.port}"
        with connect(f"ws://{host}/ws", origin=f"http://{host}") as ws:
            first = json.loads(ws.recv(timeout=5))
            assert first["label"] == "waiting for frames"
            frame[..., 0] = 200
            win = np.full((59, 81), 0.5, np.float32)
            view.update(frame, loop, decision(3), window=win)
            got = {}
            deadline = time.monotonic() + 5
            while len(got) < 3 and time.monotonic() < deadline:
                m = ws.recv(timeout=5)
                if isinstance(m, str):
                    got["state"] = json.loads(m)
                else:
                    got[m[:1]] = m[1:]
            assert got["state"]["n"] == 3 and got["state"]["label"] == "gesture: right"
            img = np.asarray(Image.open(io.BytesIO(got[b"F"])))  # JPEG: near, not equal
            assert img.shape == (240, 320, 3) and abs(img[..., 0].mean() - 200) < 3
            assert np.asarray(Image.open(io.BytesIO(got[b"W"]))).shape == (59, 81)
            # a client that reads nothing while 100 frames come: it is then sent the
            # latest, not a queue of the old ones
            for i in range(4, 104):
                view.update(frame, loop, decision(i))
            time.sleep(0.3)
            states = []
            deadline = time.monotonic() + 2
            while time.monotonic() < deadline:
                try:
                    m = ws.recv(timeout=0.3)
                except TimeoutError:
                    break
                if isinstance(m, str):
                    states.append(json.loads(m)["n"])
            assert states and states[-1] == 103 and len(states) <= 4, states
            # the read-only view takes no input on the WebSocket either: it closes it
            ws.send("press")
            with pytest.raises(Exception):
                for _ in range(10):
                    ws.recv(timeout=2)


def test_the_websocket_needs_this_host_and_origin():
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    with LiveView() as view:
        host = f"127.0.0.1:{view.port}"
        for origin in (f"http://evil.example:{view.port}", "null", None,
                       f"https://{host}", f"http://127.0.0.1:{view.port + 1}"):
            with pytest.raises(InvalidStatus) as e:
                with connect(f"ws://{host}/ws", origin=origin) as ws:
                    ws.recv(timeout=2)
            assert e.value.response.status_code == 403, origin
        # the right Origin from a rebound name: the Host check refuses the upgrade
        upgrade = {"Upgrade": "websocket", "Connection": "Upgrade",
                   "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
                   "Sec-WebSocket-Version": "13", "Origin": f"http://{host}"}
        status, _, _ = request(view.base_url + "ws", host=f"evil.example:{view.port}",
                               headers=upgrade)
        assert status == 403
        status, _, _ = request(view.base_url + "ws", host=host, headers=upgrade)
        assert status == 101  # the same request with this Host: upgraded
        assert view.refused == 6


# -- the page in headless Chromium ---------------------------------------------------------
def _mask(img, colour, tol=12):
    return np.abs(img - np.array(colour)).sum(axis=2) <= tol


def _crop(img, r, pad=0):
    x0, y0 = int(round(r["x"])) - pad, int(round(r["y"])) - pad
    return img[max(y0, 0):int(round(r["y"] + r["height"])) + pad,
               max(x0, 0):int(round(r["x"] + r["width"])) + pad]


def test_the_page_in_headless_chromium(tmp_path):
    """At 1200 x 800: the frame >= 480 px wide with the rectangle where the window cuts
    it, the window upscaled, the strip coloured by class and grey where rejected, the
    arrow pointing the commanded way, the bars, and the state kept current over the
    WebSocket (the page says so)."""
    loop = fake_loop(command=(0.0, 0.02, 0.0))  # tool +y: to the user's left
    frame = np.full((240, 320, 3), 90, np.uint8)
    win = np.zeros((59, 81), np.float32)
    win[:, 40:] = 1.0  # the window: black left half, white right half
    with LiveView() as view, Browser(1200, 800) as b:
        feed(view, loop, 60, frame=frame, window=win, pattern=("gesture:right", None))
        b.navigate(view.url)
        b.wait_for("document.getElementById('conn').textContent.startsWith('live')")
        b.wait_for("document.getElementById('img').src.startsWith('blob:')")
        b.wait_for("document.getElementById('n').textContent === '59'")
        time.sleep(0.3)
        shot = np.asarray(Image.open(io.BytesIO(b.screenshot(tmp_path / "view.png")))
                          .convert("RGB")).astype(int)
        fr, rect, wr, strip = (b.rect(s) for s in ("#img", "#rect", "#window", "#strip"))
        assert fr["width"] >= 480 and abs(fr["height"] / fr["width"] - 0.75) < 0.01
        scale = fr["width"] / 320
        assert abs(rect["x"] - fr["x"] - 40 * scale) <= 1 and abs(rect["width"] - 240 * scale) <= 1
        assert abs(rect["y"] - fr["y"] - 30 * scale) <= 1 and abs(rect["height"] - 180 * scale) <= 1
        # the rectangle is drawn in red, at that size, over the grey frame
        ys, xs = np.nonzero(_mask(_crop(shot, fr), COLOURS["rect"], tol=30))
        assert abs((xs.max() - xs.min() + 1) - 240 * scale) <= 2
        assert abs((ys.max() - ys.min() + 1) - 180 * scale) <= 2
        inside = _crop(shot, fr)[ys.min() + 10:ys.max() - 10, xs.min() + 10:xs.max() - 10]
        assert np.abs(inside - 90).max() <= 6  # JPEG
        # the window, upscaled x4: black then white halves
        assert wr["width"] >= 320 and wr["height"] >= 230
        w = _crop(shot, wr)
        assert w[:, : w.shape[1] // 3].max() < 30 and w[:, -w.shape[1] // 3:].min() > 225
        # the strip: the class's colour and the rejections' grey, newest on the right
        s = _crop(shot, strip)[4:-4]
        right = view.state()["colours"]["gesture:right"]
        assert _mask(s, right).sum() > 50 and _mask(s, COLOURS["rejected"]).sum() > 50
        # the arrow: tool +y (the user's left) points left on the page
        a = b.rect("#arrow")
        ays, axs = np.nonzero(_mask(_crop(shot, a), COLOURS["arrow"], tol=30))
        assert len(axs) > 50 and axs.min() < a["width"] * 0.2 and axs.max() < a["width"] * 0.6
        assert abs(ays.mean() - a["height"] / 2) < a["height"] * 0.1
        assert b.evaluate("document.getElementById('arrow-dot').getAttribute('visibility')") \
            == "hidden"
        # the bars: the last frame (rejected, all channels 0.3) has its raw best in green
        green = _mask(_crop(shot, b.rect("#bars")), COLOURS["winner"], tol=6)
        assert abs(np.flatnonzero(green.any(axis=0)).size - round(0.3 * BAR_PX)) <= 2
        # the texts, current
        assert b.evaluate("document.getElementById('link').textContent") == "up"
        assert b.evaluate("document.getElementById('label').textContent") == \
            "nothing recognised"
        assert float(b.evaluate("document.getElementById('latency').textContent")) == 1.8
        # a stop: the dot
        loop.robot.last_command = Twist()
        feed(view, loop, 1, frame=frame)
        b.wait_for("document.getElementById('arrow-dot').getAttribute('visibility')"
                   " === 'visible'")
        assert not b.console, b.console


def test_arrow_geometry_in_the_tool_frame():
    assert arrow_geometry(None)[3] and arrow_geometry({"zero": True, "linear": [0] * 3})[3]
    x, y, z, stop = arrow_geometry({"linear": [0.05, 0, 0], "zero": False, "limit": 0.05})
    assert (x, y, z, stop) == (0, -50, 0, False)  # x away from the user: up
    x, y, z, _ = arrow_geometry({"linear": [0, -0.05, 0.01], "zero": False, "limit": 0.05})
    assert (x, y, z) == (50, 0, 1)  # -y: the user's right, on the right; z up
    assert arrow_geometry({"linear": [0, 0, -0.01], "zero": False, "limit": 0.05})[:3] == \
        (0, 0, -1)


# -- hostile input and other origins ------------------------------------------------------
XSS = '<img src=x onerror="document.title=\'PWNED\';fetch(\'/pwned\')">'


def test_a_class_name_with_markup_is_text_in_headless_chromium():
    """A label trained into a model is shown as text: no element, no script, on the
    server-rendered page nor after the script has redrawn it from the WebSocket."""
    names = ["gesture:left", f"gesture:{XSS}", "object:cube", "stability:stable",
             "gesture:come"]
    loop = fake_loop(names=names)
    with LiveView() as view, Browser() as b:
        d = decision(5, f"gesture:{XSS}")
        loop.cue = SimpleNamespace(text=XSS)
        view.update(np.full((240, 320), 90, np.uint8), loop, d)
        b.navigate(view.url)
        html0 = b.evaluate("document.documentElement.outerHTML")
        b.wait_for("document.getElementById('conn').textContent.startsWith('live')")
        b.wait_for("document.getElementById('n').textContent === '5'")
        dom = b.evaluate("document.documentElement.outerHTML")
        assert b.evaluate("document.title") == "vplnet live"
        assert b.evaluate("document.querySelectorAll('img').length") == 2  # frame, window
        assert b.evaluate("document.getElementById('label').textContent") == f"gesture: {XSS}"
        assert b.evaluate("document.getElementById('cue').textContent") == XSS
        for page in (html0, dom):
            assert "<img src=x" not in page and '<img src="x"' not in page
            assert page.count("&lt;img src=x onerror=") >= 3, page
        assert 'class="name">gesture:&lt;img' in dom  # the bars, redrawn by the script


def test_only_local_host_headers_are_served():
    """DNS rebinding: a page of attacker.example that resolves to 127.0.0.1 sends its own
    name as Host and is refused; the local names are served."""
    with LiveView() as view:
        view.set_state(np.zeros((240, 320), np.uint8), _state())
        for path in ("", "frame.png", "state.json", "view.js"):
            status, _, body = request(view.base_url + path, host=f"attacker.example:{view.port}")
            assert status == 403 and b"PNG" not in body and b"gesture" not in body, path
        assert request(view.base_url + "frame.png", host="attacker.example")[0] == 403
        assert request(view.base_url + "frame.png", host=f"127.0.0.1:{view.port + 1}")[0] == 403
        assert request(view.base_url + "frame.png", host="")[0] == 403
        for host in (f"127.0.0.1:{view.port}", f"localhost:{view.port}",
                     f"LOCALHOST:{view.port}"):
            status, headers, body = request(view.base_url + "frame.png", host=host)
            assert status == 200 and body.startswith(b"\x89PNG"), host
        assert view.refused == 7


def test_the_view_is_read_only_and_sends_a_strict_csp():
    with LiveView() as view:
        assert view.token is None
        status, headers, _ = request(view.url)
        csp = headers["content-security-policy"]
        script_src = csp.split("script-src")[1].split(";")[0]
        assert status == 200 and script_src.strip() == "'self'" and \
            "frame-ancestors 'none'" in csp and "default-src 'none'" in csp
        assert headers["x-content-type-options"] == "nosniff"
        status, headers, body = request(view.base_url + "view.js")
        assert status == 200 and headers["content-type"].startswith("text/javascript")
        assert b"innerHTML" not in body and b"textContent" in body and b"eval(" not in body
        _, _, page = request(view.url)
        assert b"<script>" not in page and b'<script src="/view.js"></script>' in page
        assert b" onclick=" not in page and b" onload=" not in page
        assert b"vplnet-token" not in page
        for path in ("state.json", "input", ""):
            for method in ("POST", "PUT", "DELETE"):
                status, headers, _ = request(view.base_url + path, method=method)
                assert status == 405 and headers["allow"] == "GET, HEAD", (path, method)
        # with the right Origin and JSON too: read-only
        status, _, _ = request(view.base_url + "input", "POST", headers={
            "Origin": view.base_url.rstrip("/"), "Content-Type": "application/json",
            "X-VPLNet-Token": "x"}, body=b'{"action": "press", "label": "a"}')
        assert status == 405
        assert request(view.base_url + "state.json", method="HEAD")[0] == 200
        assert request(view.base_url + "nothing-here")[0] == 404


# -- a frame without a loop (update_frame: vplnet collect) -----------------------------------
LIVE_ONLY = ["#label", "#margin-line", "#strip", "#strip-caption", "#motion", "#arrow",
             "#row-robot", "#row-status", "#row-deadman", "#row-phase", "#row-cue",
             "#row-age", "#latency-part", "#bars"]
SHOWN = ["#img", "#rect", "#window", "#fps", "#status-text"]


def _visible(b, selector):
    """Whether ``selector`` is rendered (itself and every ancestor: computed display and
    visibility), with a box on the page."""
    return b.evaluate(f"""(() => {{
        const e = document.querySelector({json.dumps(selector)});
        if (!e) return null;
        for (let a = e; a; a = a.parentElement) {{
            const c = getComputedStyle(a);
            if (c.display === 'none' || c.visibility === 'hidden') return false;
        }}
        return e.getClientRects().length > 0; }})()""")


def _frames(view, n, period, rect=(40, 30, 240, 180)):
    frame = np.full((240, 320), 90, np.uint8)
    win = np.zeros((59, 81), np.float32)
    for _ in range(n):
        view.update_frame(frame, window=win, rect=rect)
        time.sleep(period)


def test_a_frame_without_a_loop_shows_its_rate_and_hides_what_only_a_loop_fills(tmp_path):
    """update_frame (a collection run): the state's mode is "frame" and its rate that of
    the calls (frames 1/50 s apart: at most 50 a second); the page, server-rendered and
    kept current by the script, hides the decision, margin, strip, arrow, robot, dead-man,
    phase, centring and frame-age rows, the latency and the bars, and shows the frame, the
    rectangle, the window and the rate.  A loop's frame afterwards shows them again."""
    with LiveView() as view, Browser(1200, 800) as b:
        win = np.zeros((59, 81), np.float32)
        feed(view, fake_loop(), 5, window=win)  # a loop first: the page shows everything
        b.navigate(view.url)
        b.wait_for("document.getElementById('conn').textContent.startsWith('live')")
        b.wait_for("document.getElementById('n').textContent === '4'")
        assert [_visible(b, s) for s in LIVE_ONLY + SHOWN] == [True] * len(LIVE_ONLY + SHOWN)
        # then frames only: the script hides the loop's parts
        _frames(view, 40, 0.02)
        s = view.state()
        assert s["mode"] == "frame" and s["n"] == 40 and s["rect"] == [40, 30, 240, 180]
        assert 20 <= s["fps"] <= 50.5, s["fps"]
        b.wait_for("document.body.classList.contains('frame-mode')")
        b.wait_for("Number(document.getElementById('fps').textContent) > 20")
        assert {s: _visible(b, s) for s in LIVE_ONLY} == dict.fromkeys(LIVE_ONLY, False)
        assert {s: _visible(b, s) for s in SHOWN} == dict.fromkeys(SHOWN, True)
        assert b.evaluate("getComputedStyle(document.getElementById('strip')).display") \
            == "none"
        # the page as the server renders it: the same, before any script ran
        _, _, page = request(view.url)
        page = page.decode()
        assert '<body class="frame-mode">' in page
        assert 'id="label" class="live-only' in page and 'id="bars" class="live-only"' in page
        b.navigate(view.url)
        assert b.evaluate("document.body.className") == "frame-mode"
        assert not any(_visible(b, s) for s in LIVE_ONLY)
        fps = float(b.evaluate("document.getElementById('fps').textContent"))
        assert fps > 0, fps
        shot = np.asarray(Image.open(io.BytesIO(b.screenshot(tmp_path / "frame.png")))
                          .convert("RGB")).astype(int)
        fr = b.rect("#img")  # the rectangle, red, where the window cuts the frame
        _, xs = np.nonzero(_mask(_crop(shot, fr), COLOURS["rect"], tol=30))
        assert abs((xs.max() - xs.min() + 1) - 240 * fr["width"] / 320) <= 2
        # no frame for over 2 s: the rate says so (the idle tick rebuilds the state)
        time.sleep(2.2)
        view.touch()
        assert view.state()["fps"] == 0
        b.wait_for("document.getElementById('fps').textContent === '0.0'", timeout=5)
        # and a loop again: everything is back
        feed(view, fake_loop(), 3)
        b.wait_for("!document.body.classList.contains('frame-mode')")
        assert all(_visible(b, s) for s in LIVE_ONLY)
        assert b.evaluate("document.getElementById('label').className") == "live-only ok"
        assert not b.console, b.console
