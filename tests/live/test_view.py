"""The live view in headless Chromium: a screenshot shows the bars, the rectangle, the class."""

import json
import os
import shutil
import subprocess
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from vplnet.live import LiveView
from vplnet.live._view import BAR_PX, COLOURS

CHROMIUM = "/usr/bin/chromium"


def _chromium():
    path = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    if path is None:
        message = (f"chromium not found at {CHROMIUM} (Debian package 'chromium'; .ci/run "
                   "installs it)")
        if os.environ.get("VPLNET_REQUIRE_DATA") == "1":
            pytest.fail(message + " and VPLNET_REQUIRE_DATA=1")
        pytest.skip(message)
    return path


def _state():
    channels = [("gesture:left", 0.10), ("gesture:right", 0.95), ("gesture:come", 0.30),
                ("object:cube", 0.55), ("stability:stable", 0.40)]
    return {"n": 7, "label": "gesture: right", "reason": "", "cue": "hand centred",
            "command": "v = (+0.000, -0.020, +0.000) m/s, tool frame", "phase": "guide",
            "rect": [40, 30, 240, 180], "frame_size": [320, 240],
            "channels": [{"name": n, "group": n.split(":")[0], "value": v,
                          "winner": n == "gesture:right"} for n, v in channels]}


def _runs(mask):
    """Lengths of the horizontal runs of True per row (longest per row)."""
    best = []
    for row in mask:
        idx = np.flatnonzero(row)
        best.append(0 if len(idx) == 0 else len(idx))
    return np.array(best)


def test_state_and_frame_over_http():
    frame = np.zeros((240, 320, 3), np.uint8)
    frame[..., 1] = 128
    with LiveView() as view:
        view.set_state(frame, _state())
        with urllib.request.urlopen(view.url + "state.json", timeout=5) as r:
            s = json.load(r)
        assert s["label"] == "gesture: right" and s["rect"] == [40, 30, 240, 180]
        with urllib.request.urlopen(view.url + "frame.png", timeout=5) as r:
            from PIL import Image
            import io

            img = np.asarray(Image.open(io.BytesIO(r.read())))
        np.testing.assert_array_equal(img, frame)
        with urllib.request.urlopen(view.url, timeout=5) as r:
            page = r.read().decode()
        assert "gesture: right" in page and "hand centred" in page
        assert view.url.startswith("http://127.0.0.1:") and view.port > 0


def test_screenshot_in_headless_chromium(tmp_path):
    chromium = _chromium()
    frame = np.full((240, 320), 90, np.uint8)
    with LiveView() as view:
        view.set_state(frame, _state())
        shot = tmp_path / "view.png"
        cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--hide-scrollbars",
               f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}",
               "--window-size=1000,600", "--virtual-time-budget=1500", view.url]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert shot.exists(), res.stderr[-2000:]
    from PIL import Image

    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)

    def mask(colour):
        return (np.abs(img - np.array(colour)).sum(axis=2) <= 6)

    # the winning channel's bar: green, 0.95 * BAR_PX wide
    green = mask(COLOURS["winner"])
    assert green.sum() > 100, "no winning-channel bar in the screenshot"
    assert abs(_runs(green).max() - round(0.95 * BAR_PX)) <= 2
    # the other gesture bars blue: the longest is come's 0.30 * BAR_PX
    blue = mask(COLOURS["gesture"])
    assert abs(_runs(blue).max() - round(0.30 * BAR_PX)) <= 2
    assert abs(_runs(mask(COLOURS["object"])).max() - round(0.55 * BAR_PX)) <= 2
    # the processing rectangle: red, 240 x 180, with the grey frame inside it
    ys, xs = np.nonzero(mask(COLOURS["rect"]))
    assert abs((xs.max() - xs.min() + 1) - 240) <= 1 and abs((ys.max() - ys.min() + 1) - 180) <= 1
    inside = img[ys.min() + 10:ys.max() - 10, xs.min() + 10:xs.max() - 10]
    assert np.abs(inside - 90).max() <= 2
    # bars are right of the frame
    assert np.nonzero(green)[1].min() > xs.max()


# -- hostile input and other origins ------------------------------------------------------
XSS = '<img src=x onerror="document.title=\'PWNED\';fetch(\'/pwned\')">'


def _hostile_state():
    s = _state()
    s["label"] = f"gesture: {XSS}"
    s["cue"] = XSS
    s["channels"] = [{**c, "name": XSS if i == 1 else c["name"]}
                     for i, c in enumerate(s["channels"])]
    return s


def test_a_class_name_with_markup_is_text_in_headless_chromium(tmp_path):
    """A label trained into a model is shown as text: no element, no script, on the
    server-rendered page nor after the polling script has redrawn it."""
    chromium = _chromium()
    with LiveView() as view:
        view.set_state(np.full((240, 320), 90, np.uint8), _hostile_state())
        cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
               "--disable-background-networking", "--disable-component-update",
               "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}",
               "--virtual-time-budget=2500", "--dump-dom", view.url]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr[-2000:]
    dom = res.stdout
    # the handler never ran (it would have renamed the page) and no element was made
    assert "<title>vplnet live</title>" in dom and "<title>PWNED" not in dom, dom[:300]
    assert '<img src="x"' not in dom and "<img src=x" not in dom
    # the text is there, as text (escaped in the serialised DOM), in the redrawn bars too
    assert dom.count("&lt;img src=x onerror=") >= 3, dom
    assert 'class="name">&lt;img' in dom


def _get(url, host=None, method="GET"):
    import http.client
    from urllib.parse import urlparse

    u = urlparse(url)
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=5)
    headers = {} if host is None else {"Host": host}
    conn.request(method, u.path or "/", body=b"x" if method == "POST" else None,
                 headers=headers)  # a Host header given replaces http.client's own
    r = conn.getresponse()
    body = r.read()
    conn.close()
    return r.status, dict(r.getheaders()), body


def test_only_local_host_headers_are_served(tmp_path):
    """DNS rebinding: a page of attacker.example that resolves to 127.0.0.1 sends its own
    name as Host and is refused; the local names are served."""
    with LiveView() as view:
        view.set_state(np.zeros((240, 320), np.uint8), _state())
        for path in ("", "frame.png", "state.json", "view.js"):
            status, _, body = _get(view.url + path, host=f"attacker.example:{view.port}")
            assert status == 403 and b"PNG" not in body and b"gesture" not in body, path
        assert _get(view.url + "frame.png", host="attacker.example")[0] == 403
        assert _get(view.url + "frame.png", host=f"127.0.0.1:{view.port + 1}")[0] == 403
        assert _get(view.url + "frame.png", host="")[0] == 403
        for host in (f"127.0.0.1:{view.port}", f"localhost:{view.port}",
                     f"LOCALHOST:{view.port}"):
            status, headers, body = _get(view.url + "frame.png", host=host)
            assert status == 200 and body.startswith(b"\x89PNG"), host
        assert view.refused == 7


def test_the_view_is_read_only_and_sends_a_strict_csp():
    with LiveView() as view:
        status, headers, _ = _get(view.url)
        csp = headers["Content-Security-Policy"]
        assert status == 200 and "script-src 'self'" in csp and "unsafe-inline" not in \
            csp.split("script-src")[1].split(";")[0] and "frame-ancestors 'none'" in csp
        assert headers["X-Content-Type-Options"] == "nosniff"
        status, headers, body = _get(view.url + "view.js")
        assert status == 200 and headers["Content-Type"].startswith("text/javascript")
        assert b"innerHTML" not in body and b"textContent" in body
        _, _, page = _get(view.url)
        assert b"<script>" not in page and b'<script src="/view.js"></script>' in page
        for method in ("POST", "PUT", "DELETE"):
            status, headers, _ = _get(view.url + "state.json", method=method)
            assert status == 405 and headers["Allow"] == "GET, HEAD", method
        assert _get(view.url + "state.json", method="HEAD")[0] == 200
