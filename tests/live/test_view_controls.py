"""The view's controls (collect, teach): buttons pressed and held with real mouse and key
events in headless Chromium reach the caller as events; every POST is checked (token,
Host, Origin, label, size); and the server's life: start errors, bounded close, a dying
server thread stopping the robot."""

import asyncio
import io
import json
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/browser.py

from browser import Browser  # noqa: E402
from test_view import decision, fake_loop, feed, request  # noqa: E402
from vplnet.data import Window  # noqa: E402
from vplnet.live import (ArraySource, Controls, Decider, JsonlRobot, LiveLoop,  # noqa: E402
                         LiveLoopError, LiveView, MotionController)

CLASSES = ["gesture:left", "gesture:right", "object:cube"]
XSS = '<img src=x onerror="document.title=\'PWNED\'">'


def controls(**kw):
    return Controls(CLASSES, stability=["stable", "semi-stable", "unstable"],
                    buttons=["refit"], **kw)


class Events:
    """An on_input that records (action, label, thread name)."""

    def __init__(self):
        self.got = []
        self.lock = threading.Lock()

    def __call__(self, action, label):
        with self.lock:
            self.got.append((action, label, threading.current_thread().name))

    def pairs(self):
        with self.lock:
            return [(a, b) for a, b, _ in self.got]


def login(view):
    """The headers of a logged-in browser (the cookie that the printed URL sets)."""
    return {"Cookie": f"{view.cookie_name}={view.token}"}


def post(view, body, *, token=None, origin=None, host=None, ctype="application/json"):
    headers = {"Content-Type": ctype}
    headers["Origin"] = origin if origin is not None else view.base_url.rstrip("/")
    tok = view.token if token is None else token
    if tok:
        headers["X-VPLNet-Token"] = tok
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    return request(view.base_url + "input", "POST", host=host, headers=headers, body=data)


# -- the API ---------------------------------------------------------------------------------
def test_controls_validate_their_names_and_keys():
    c = controls(keys={"refit": "r"})
    assert c.keys == {"gesture:left": "1", "gesture:right": "2", "object:cube": "3",
                      "refit": "r"}
    with pytest.raises(ValueError, match=r"classes: \['a'\] given more than once"):
        Controls(["a", "a"])
    with pytest.raises(ValueError, match="classes=\\[\\] should name at least one"):
        Controls([])
    with pytest.raises(TypeError, match="should be a list of names, not one string"):
        Controls("gesture:left")
    with pytest.raises(ValueError, match=r"keys\['a'\]='ab' should be one printable"):
        Controls(["a"], keys={"a": "ab"})
    with pytest.raises(ValueError, match=r"keys: 'z' is not one of"):
        Controls(["a"], keys={"z": "1"})
    with pytest.raises(ValueError, match=r"keys: \['x'\] given to more than one name"):
        Controls(["a", "b"], keys={"a": "x", "b": "X"})
    assert c.check("press", "gesture:left") is None
    assert "not one of the 'press' labels" in c.check("press", "gesture:up")
    assert "not one of the 'stability' labels" in c.check("stability", "gesture:left")
    assert "action 'jump'" in c.check("jump", "gesture:left")


def test_view_arguments_are_checked():
    with pytest.raises(ValueError, match="controls= and on_input= go together"):
        LiveView(controls=controls())
    with pytest.raises(ValueError, match="port=70000 should be an integer in 0..65535"):
        LiveView(70000)
    with pytest.raises(TypeError, match="controls=.* should be a vplnet.live.Controls"):
        LiveView(controls=["a"], on_input=print)
    view = LiveView(controls=controls(), on_input=Events())
    assert isinstance(view.token, str) and len(view.token) >= 32
    assert LiveView(controls=controls(), on_input=Events()).token != view.token


def test_a_port_in_use_is_a_clear_error_naming_host_and_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(OSError, match=f"the live view cannot listen on 127.0.0.1:{port}"):
            with LiveView(port):
                pass


def test_a_non_loopback_bind_is_warned_about():
    logs = []
    with LiveView(host="0.0.0.0", log=logs.append) as view:
        assert view.port > 0
    assert logs and "0.0.0.0, not a loopback address" in logs[0]
    with pytest.warns(RuntimeWarning, match="not a loopback address"):
        with LiveView(host="0.0.0.0"):
            pass
    logs.clear()
    with LiveView(host="127.0.0.1", log=logs.append):
        pass
    assert logs == []


def test_close_is_bounded_with_a_client_connected():
    from websockets.sync.client import connect

    view = LiveView().__enter__()
    host = f"127.0.0.1:{view.port}"
    ws = connect(f"ws://{host}/ws", origin=f"http://{host}").__enter__()
    ws.recv(timeout=5)
    t = time.monotonic()
    view.close()
    assert time.monotonic() - t < 3.5
    view.close()  # idempotent
    with pytest.raises(OSError):
        request(view.url)


# -- POST /input -------------------------------------------------------------------------
def test_input_is_checked_token_host_origin_label_size():
    ev = Events()
    with LiveView(controls=controls(), on_input=ev) as view:
        good = {"action": "press", "label": "gesture:left"}
        assert post(view, good, token="")[0] == 403  # no token
        assert post(view, good, token="x" * len(view.token))[0] == 403  # a wrong one
        assert post(view, good, token=view.token[:-1])[0] == 403
        assert post(view, good, origin=f"http://evil.example:{view.port}")[0] == 403
        assert post(view, good, origin="null")[0] == 403
        assert post(view, good, host=f"evil.example:{view.port}")[0] == 403
        assert ev.pairs() == [] and view.refused == 6
        status, _, body = post(view, {"action": "press", "label": "gesture:up"})
        assert status == 400 and b"label 'gesture:up' is not one of the 'press' labels" in body
        status, _, body = post(view, {"action": "press", "label": XSS})
        assert status == 400 and body.startswith(b"vplnet view: label")
        assert post(view, {"action": "fly", "label": "gesture:left"})[0] == 400
        assert post(view, b"not json")[0] == 400
        assert post(view, {"label": "gesture:left"})[0] == 400
        assert post(view, good, ctype="text/plain")[0] == 415
        status, _, body = post(view, {"action": "press", "label": "x" * 2000})
        assert status == 413 and b"over 1024 bytes" in body
        assert ev.pairs() == []
        # and the right one, with GET on /input refused
        status, headers, _ = post(view, good)
        assert status == 200 and "content-security-policy" in headers
        assert request(view.base_url + "input")[0] == 405
        assert post(view, good)[0] == 200  # pressed twice: passed on once
        assert post(view, {"action": "release", "label": "gesture:left"})[0] == 200
        assert post(view, {"action": "stability", "label": "unstable"})[0] == 200
        assert post(view, {"action": "button", "label": "refit"})[0] == 200
        assert view.stability == "unstable" and view.held == set()
    assert ev.pairs() == [("press", "gesture:left"), ("release", "gesture:left"),
                          ("stability", "unstable"), ("button", "refit")]
    assert {t for *_, t in ev.got} == {"vplnet-view"}  # on the server's thread


def test_a_failing_callback_answers_500_and_the_server_goes_on():
    logs = []

    def broken(action, label):
        raise KeyError("the caller's bug")

    with LiveView(controls=controls(), on_input=broken, log=logs.append) as view:
        status, _, body = post(view, {"action": "button", "label": "refit"})
        assert status == 500 and b"on_input('button', 'refit') failed: KeyError" in body
        assert request(view.base_url + "state.json")[0] == 200
    assert any("the caller's bug" in m for m in logs)


def test_counts_and_status_text_are_validated_and_shown():
    with LiveView(controls=controls(), on_input=Events()) as view:
        view.set_counts({"gesture:left": 3, "object:cube": 12})
        view.set_status_text(f"refit running {XSS}")
        with pytest.raises(ValueError, match="set_counts: 'gesture:up' is not one of"):
            view.set_counts({"gesture:up": 1})
        with pytest.raises(ValueError, match=r"counts\['gesture:left'\]=-1 should be"):
            view.set_counts({"gesture:left": -1})
        s = view.state()
        assert s["counts"] == {"gesture:left": 3, "object:cube": 12}
        page = request(view.base_url, headers=login(view))[2].decode()
        assert '<span class="count">12</span>' in page and "refit running &lt;img" in page
        assert view.token not in page and "vplnet-token" not in page


# -- in the browser ----------------------------------------------------------------------------
def _wait(pred, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def test_buttons_and_keys_in_headless_chromium(tmp_path):
    """Real mouse and key events (CDP): a click gives press then release, a hold keeps
    the class held until the button is let go, a key does the same; stability and action
    buttons; counts the caller sets appear; losing the focus releases a held key."""
    ev = Events()
    names = [XSS if c == "object:cube" else c for c in CLASSES]
    c = Controls(names, stability=["stable", "unstable"], buttons=["refit"],
                 keys={"refit": "r", "unstable": "u"})
    with LiveView(controls=c, on_input=ev) as view, Browser(1200, 800) as b:
        feed(view, fake_loop(), 5)
        b.navigate(view.url)
        b.wait_for("document.getElementById('conn').textContent.startsWith('live')")
        left = "button.cls[data-label='gesture:left']"
        b.mouse_down(left)
        assert _wait(lambda: ev.pairs() == [("press", "gesture:left")]), ev.pairs()
        time.sleep(0.4)  # held: nothing more is sent
        assert ev.pairs() == [("press", "gesture:left")] and view.held == {"gesture:left"}
        b.wait_for(f"document.querySelector(\"{left}\").classList.contains('held')")
        b.mouse_up(left)
        assert _wait(lambda: len(ev.pairs()) == 2)
        assert ev.pairs()[1] == ("release", "gesture:left") and view.held == set()
        # the key shown on the button: "2" for gesture:right
        assert b.evaluate("document.querySelector(\"button[data-label='gesture:right'] kbd\")"
                          ".textContent") == "2"
        b.key_down("2")
        assert _wait(lambda: len(ev.pairs()) == 3)
        b.key_down("2")  # the browser's auto-repeat would be repeat=true; a second real
        time.sleep(0.2)  # keydown while held is not a second press either
        b.key_up("2")
        assert _wait(lambda: len(ev.pairs()) == 4)
        assert ev.pairs()[2:] == [("press", "gesture:right"), ("release", "gesture:right")]
        # the markup class: its button is text, and it works
        assert b.evaluate("document.title") == "vplnet live"
        b.click("#classes button:nth-child(3)")
        assert _wait(lambda: len(ev.pairs()) == 6)
        assert ev.pairs()[4:] == [("press", XSS), ("release", XSS)]
        b.click("button.stab[data-label='unstable']")
        b.key_down("r")
        b.key_up("r")
        assert _wait(lambda: len(ev.pairs()) == 8)
        assert ev.pairs()[6:] == [("stability", "unstable"), ("button", "refit")]
        b.wait_for("document.querySelector(\"button.stab[data-label='unstable']\")"
                   ".classList.contains('selected')")
        # counts from the caller appear on the buttons
        view.set_counts({"gesture:left": 7})
        b.wait_for("document.querySelector(\"button[data-label='gesture:left'] .count\")"
                   ".textContent === '7'")
        # held, then the page loses the focus: released, never stuck
        b.key_down("1")
        assert _wait(lambda: len(ev.pairs()) == 9)
        b.evaluate("window.dispatchEvent(new Event('blur')); true")
        assert _wait(lambda: len(ev.pairs()) == 10)
        assert ev.pairs()[8:] == [("press", "gesture:left"), ("release", "gesture:left")]
        # held, then the page goes away: the server releases it
        b.mouse_down(left)
        assert _wait(lambda: len(ev.pairs()) == 11)
        b.navigate("about:blank")
        assert _wait(lambda: len(ev.pairs()) == 12)
        assert ev.pairs()[10:] == [("press", "gesture:left"), ("release", "gesture:left")]
        assert not b.console, b.console


def test_the_core_imports_without_the_servers_packages():
    """Starlette and uvicorn are the [live] extra: vplnet.live imports without them, and a
    view that starts says what to install."""
    import subprocess

    code = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("starlette", "uvicorn"):
            raise ImportError(f"No module named {name!r}")
sys.meta_path.insert(0, Block())
import vplnet, vplnet.live
from vplnet.live import LiveView
try:
    LiveView().__enter__()
except ImportError as exc:
    print("refused:", exc)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "refused: the live view needs Starlette and uvicorn" in r.stdout
    assert "pip install 'vplnet[live]'" in r.stdout


# -- a dying server stops the robot -------------------------------------------------------
def test_a_dying_view_server_stops_the_robot(trained, held_out, monkeypatch):
    """The view's server thread dies while the robot moves: the failing thread stops the
    robot, the loop ends before its next frame, and run() raises naming the thread."""
    import uvicorn

    async def dies(self):
        await asyncio.sleep(0.3)
        raise OSError("the view's socket failed")

    monkeypatch.setattr(uvicorn.Server, "main_loop", dies)
    left = held_out["gesture:left"]
    frames = [left[i % len(left)] for i in range(3000)]

    class Slow(ArraySource):
        def __iter__(self):
            for f in super().__iter__():
                time.sleep(0.002)
                yield f

    buf = io.StringIO()
    with JsonlRobot(stream=buf) as robot, LiveView() as view:
        loop = LiveLoop(Window(), Slow(frames), robot, Decider(trained["model"], k=2, n=3),
                        MotionController(), view=view)
        with pytest.raises(LiveLoopError, match="vplnet-view.*the view's socket failed"):
            loop.run()
    lines = [json.loads(x) for x in buf.getvalue().splitlines()]
    assert any(x["type"] == "twist" for x in lines) and lines[-1]["type"] == "stop"
    assert loop.stats.frames < len(frames)


# -- a press the caller refuses ---------------------------------------------------------------
class OneAtATime(Events):
    """An on_input that refuses a press while another class is held (as Collector)."""

    def __init__(self, view=None):
        super().__init__()
        self.view, self.holding = view, None

    def __call__(self, action, label):
        super().__call__(action, label)
        if action == "press":
            if self.holding is not None:
                self.view.set_status_text(f"{label} refused: release {self.holding} first")
                return False
            self.holding = label
        elif action == "release" and label == self.holding:
            self.holding = None
        return None


def test_a_refused_press_is_not_held_409():
    ev = OneAtATime()
    with LiveView(controls=controls(), on_input=ev) as view:
        ev.view = view
        assert post(view, {"action": "press", "label": "gesture:left"})[0] == 200
        status, _, body = post(view, {"action": "press", "label": "gesture:right"})
        assert status == 409 and body == (b"vplnet view: press of 'gesture:right' refused "
                                          b"by the caller (not held)\n")
        assert view.held == {"gesture:left"} and view.state()["held"] == ["gesture:left"]
        assert view.state()["status_text"] == "gesture:right refused: release gesture:left first"
        # its release is not passed on (it was never held); pressed again it is asked again
        assert post(view, {"action": "release", "label": "gesture:right"})[0] == 200
        assert post(view, {"action": "release", "label": "gesture:left"})[0] == 200
        assert post(view, {"action": "press", "label": "gesture:right"})[0] == 200
        assert view.held == {"gesture:right"}
    assert ev.pairs() == [("press", "gesture:left"), ("press", "gesture:right"),
                          ("release", "gesture:left"), ("press", "gesture:right")]


def test_a_refused_press_is_shown_not_held_in_headless_chromium():
    """A second class pressed (mouse) while one is held (key): the caller refuses it, the
    page shows that button not held while the mouse stays down, the 409 and the caller's
    status line; letting it go sends nothing; the held one is still held."""
    ev = OneAtATime()
    with LiveView(controls=controls(), on_input=ev) as view, Browser(1200, 800) as b:
        ev.view = view
        feed(view, fake_loop(), 5)
        b.navigate(view.url)
        b.wait_for("document.getElementById('conn').textContent.startsWith('live')")
        right = "button.cls[data-label='gesture:right']"
        b.key_down("1")  # gesture:left, held
        assert _wait(lambda: view.held == {"gesture:left"})
        b.mouse_down(right)
        assert _wait(lambda: len(ev.pairs()) == 2), ev.pairs()
        b.wait_for("document.getElementById('input-error').textContent.startsWith('409')")
        b.wait_for("document.getElementById('status-text').textContent === "
                   "'gesture:right refused: release gesture:left first'")
        time.sleep(0.3)  # pushes of the state come and go: still not held
        assert b.evaluate(f"document.querySelector(\"{right}\").classList.contains('held')") \
            is False
        assert b.evaluate("document.querySelector(\"button.cls[data-label='gesture:left']\")"
                          ".classList.contains('held')") is True
        assert view.held == {"gesture:left"}
        b.mouse_up(right)
        time.sleep(0.3)
        assert ev.pairs() == [("press", "gesture:left"), ("press", "gesture:right")]
        b.key_up("1")
        assert _wait(lambda: view.held == set())
        b.click(right)  # nothing held now: accepted, then released
        assert _wait(lambda: len(ev.pairs()) == 5)
        assert ev.pairs()[2:] == [("release", "gesture:left"), ("press", "gesture:right"),
                                  ("release", "gesture:right")]
        b.wait_for("document.getElementById('input-error').textContent === ''")
        assert not b.console, b.console
