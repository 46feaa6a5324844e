"""A headless Chromium for tests, driven over the DevTools Protocol (CDP).

::

    from browser import Browser

    with Browser() as b:                       # 1200 x 800, a fresh profile
        b.navigate(view.url)
        b.wait_for("document.querySelector('#conn').textContent.startsWith('live')")
        b.mouse_down("button[data-label='gesture:left']")   # a real mouse event
        b.mouse_up("button[data-label='gesture:left']")
        b.key_down("1"); b.key_up("1")
        png = b.screenshot("shot.png")

The browser is started with ``--remote-debugging-port=0`` and a temporary profile; the
port is read from the profile's ``DevToolsActivePort``, and the page target is driven
through a synchronous WebSocket client (``websockets.sync``).  Mouse and key events are
dispatched with ``Input.dispatchMouseEvent`` / ``Input.dispatchKeyEvent``, so the page
sees trusted ``pointerdown`` / ``keydown`` events as from a person.  The browser is always
killed (its process group) and its profile removed on exit, also after a failure.

:func:`chromium` finds the binary, or skips the test with a clear message (fails it where
``VPLNET_REQUIRE_DATA=1``, as CI sets).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"


def chromium():
    """The Chromium binary; skips (or, with ``VPLNET_REQUIRE_DATA=1``, fails) without one."""
    path = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    if path is None:
        message = (f"chromium not found at {CHROMIUM} (Debian package 'chromium'; .ci/run "
                   "installs it)")
        if os.environ.get("VPLNET_REQUIRE_DATA") == "1":
            pytest.fail(message + " and VPLNET_REQUIRE_DATA=1")
        pytest.skip(message)
    return path


class CDPError(RuntimeError):
    """A DevTools command failed (the message has the method and Chromium's error)."""


class Browser:
    """Headless Chromium with one page, driven over CDP; a context manager.

    Parameters
    ----------
    width, height : int, default 1200, 800
        The page's viewport (CSS pixels, device scale factor 1).
    timeout : float, default 30
        Seconds to wait for the browser to start and for each command.
    """

    def __init__(self, width=1200, height=800, *, timeout=30.0):
        self.width, self.height, self.timeout = int(width), int(height), float(timeout)
        self.proc = None
        self.profile = None
        self.ws = None
        self.events = []  # CDP events received (method, params), in order
        self._id = 0
        self.console = []  # console messages and exceptions of the page

    # -- lifetime ---------------------------------------------------------------------------
    def __enter__(self):
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _start(self):
        from websockets.sync.client import connect

        binary = chromium()
        self.profile = tempfile.mkdtemp(prefix="vplnet-chromium-")
        cmd = [binary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--no-default-browser-check",
               "--disable-background-networking", "--disable-component-update",
               "--disable-sync", "--hide-scrollbars", "--mute-audio",
               "--disable-features=Translate,MediaRouter",
               f"--window-size={self.width},{self.height}",
               f"--user-data-dir={self.profile}", "--remote-debugging-port=0",
               "about:blank"]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, start_new_session=True)
        port_file = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + self.timeout
        while not (port_file.exists() and port_file.read_text().count("\n") >= 1):
            if self.proc.poll() is not None:
                raise RuntimeError("chromium exited at start: "
                                   + self.proc.stderr.read().decode(errors="replace")[-2000:])
            if time.monotonic() > deadline:
                raise RuntimeError(f"chromium did not open its DevTools port in "
                                   f"{self.timeout:g} s")
            time.sleep(0.05)
        port = int(port_file.read_text().splitlines()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list",
                                    timeout=self.timeout) as r:
            targets = json.load(r)
        page = next(t for t in targets if t.get("type") == "page")
        self._connection = connect(page["webSocketDebuggerUrl"], max_size=None,
                                   open_timeout=self.timeout)
        self.ws = self._connection.__enter__()
        self.send("Page.enable")
        self.send("Runtime.enable")
        self.send("Emulation.setDeviceMetricsOverride", width=self.width,
                  height=self.height, deviceScaleFactor=1, mobile=False)

    def close(self):
        """Kill the browser (its whole process group) and remove its profile."""
        if self.ws is not None:
            try:
                self._connection.__exit__(None, None, None)
            except Exception:  # noqa: BLE001
                pass
            self.ws = None
        if self.proc is not None:
            if self.proc.poll() is None:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                pass
            if self.proc.stderr is not None:
                self.proc.stderr.close()
            self.proc = None
        if self.profile is not None:
            shutil.rmtree(self.profile, ignore_errors=True)
            self.profile = None

    # -- the protocol -----------------------------------------------------------------------
    def send(self, method, **params):
        """Send one command and wait for its result (events meanwhile go to
        :attr:`events`)."""
        self._id += 1
        mine = self._id
        self.ws.send(json.dumps({"id": mine, "method": method, "params": params}))
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise CDPError(f"{method}: no answer in {self.timeout:g} s")
            msg = json.loads(self.ws.recv(timeout=left))
            if msg.get("id") == mine:
                if "error" in msg:
                    raise CDPError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self._event(msg)

    def _event(self, msg):
        self.events.append((msg["method"], msg.get("params", {})))
        if msg["method"] == "Runtime.consoleAPICalled":
            self.console.append(" ".join(str(a.get("value", a.get("description", "")))
                                         for a in msg["params"].get("args", [])))
        elif msg["method"] == "Runtime.exceptionThrown":
            self.console.append("exception: " + json.dumps(
                msg["params"].get("exceptionDetails", {}))[:500])

    def wait_event(self, method, timeout=None):
        """Wait for the next CDP event ``method`` (one already received counts)."""
        for i, (m, p) in enumerate(self.events):
            if m == method:
                del self.events[: i + 1]
                return p
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise CDPError(f"no {method} event in {timeout or self.timeout:g} s")
            msg = json.loads(self.ws.recv(timeout=left))
            if msg.get("method") == method:
                return msg.get("params", {})
            if "method" in msg:
                self._event(msg)

    # -- the page ---------------------------------------------------------------------------
    def navigate(self, url):
        """Open ``url`` and wait for its load event (a served command's ``run.url`` opens
        its ``.login``: the printed URL that logs the browser in; tests/served.py)."""
        url = getattr(url, "login", url)
        self.events.clear()
        result = self.send("Page.navigate", url=url)
        if result.get("errorText"):
            raise CDPError(f"navigate {url}: {result['errorText']}")
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression):
        """The value of a JavaScript expression in the page (promises awaited)."""
        r = self.send("Runtime.evaluate", expression=expression, returnByValue=True,
                      awaitPromise=True)
        if "exceptionDetails" in r:
            raise CDPError(f"evaluate {expression!r}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def wait_for(self, expression, timeout=10.0, interval=0.05):
        """Poll ``expression`` until it is truthy; returns its value."""
        deadline = time.monotonic() + timeout
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise AssertionError(f"{expression!r} still {value!r} after {timeout:g} s; "
                                     f"console: {self.console[-5:]}")
            time.sleep(interval)

    def rect(self, selector):
        """``{x, y, width, height}`` of the first element matching ``selector`` (CSS px)."""
        r = self.evaluate(f"(() => {{ const e = document.querySelector({json.dumps(selector)});"
                          " if (!e) return null; const r = e.getBoundingClientRect();"
                          " return {x: r.x, y: r.y, width: r.width, height: r.height}; })()")
        if r is None:
            raise AssertionError(f"no element matches {selector!r}")
        return r

    def _centre(self, selector, timeout=10.0):
        """The centre of ``selector`` once the layout has settled there: the same rectangle
        twice in a row, and the element (or one inside it) is what a pointer at that point
        hits.  A page whose first state moves its parts (the frame's height, the window
        shown) would otherwise take a press computed before the move somewhere else."""
        deadline = time.monotonic() + timeout
        prev = None
        while True:
            r = self.rect(selector)
            x, y = r["x"] + r["width"] / 2, r["y"] + r["height"] / 2
            hit = self.evaluate(
                f"(() => {{ const e = document.querySelector({json.dumps(selector)});"
                f" const h = document.elementFromPoint({x}, {y});"
                " return !!(e && h && e.contains(h)); })()")
            if hit and r == prev:
                return x, y
            if time.monotonic() > deadline:
                raise AssertionError(f"{selector!r} not settled under the pointer after "
                                     f"{timeout:g} s (rect {r}, hit {hit})")
            prev = r
            time.sleep(0.05)

    def mouse_move(self, x, y):
        self.send("Input.dispatchMouseEvent", type="mouseMoved", x=x, y=y, button="none")

    def mouse_down(self, selector):
        """Press the left button over the centre of ``selector``."""
        x, y = self._centre(selector)
        self.mouse_move(x, y)
        self.send("Input.dispatchMouseEvent", type="mousePressed", x=x, y=y, button="left",
                  buttons=1, clickCount=1)

    def mouse_up(self, selector):
        """Release the left button over the centre of ``selector``."""
        x, y = self._centre(selector)
        self.send("Input.dispatchMouseEvent", type="mouseReleased", x=x, y=y,
                  button="left", buttons=0, clickCount=1)

    def click(self, selector):
        self.mouse_down(selector)
        self.mouse_up(selector)

    @staticmethod
    def _key(key):
        if len(key) != 1:
            raise ValueError(f"key={key!r}: one character (a letter, a digit, a sign)")
        code = (f"Digit{key}" if key.isdigit() else f"Key{key.upper()}" if key.isalpha()
                else "")
        vk = ord(key.upper()) if key.isalnum() else 0
        return {"key": key, "code": code, "windowsVirtualKeyCode": vk,
                "nativeVirtualKeyCode": vk}

    def key_down(self, key):
        """Press ``key`` (one character) as the keyboard does (keyDown with its text)."""
        self.send("Input.dispatchKeyEvent", type="keyDown", text=key, unmodifiedText=key,
                  **self._key(key))

    def key_up(self, key):
        self.send("Input.dispatchKeyEvent", type="keyUp", **self._key(key))

    def screenshot(self, path=None):
        """A PNG of the viewport (bytes; also written to ``path`` if given)."""
        data = base64.b64decode(self.send("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            Path(path).write_bytes(data)
        return data
