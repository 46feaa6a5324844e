"""The live view's server stacks, measured: what each adds to the loop, how late a frame
reaches the browser, what it costs in CPU and on disk.

Candidates (each serves the same page state and the same 640 x 480 RGB frames):

* **http.server** -- the view before issue 12 (``git show BASE_REV:src/vplnet/live/_view.py``,
  loaded as a module): the standard library's threading HTTP server; the page polls
  ``/state.json`` and ``/frame.png`` four times a second (its script's rate); its
  ``update`` copies the frame and builds the state in the loop's thread;
* **Starlette + uvicorn** -- :class:`vplnet.live.LiveView` as it is: ``update`` hands over
  references and wakes the server, which builds the state and encodes the frame (JPEG)
  in its own thread and pushes both over a WebSocket (latest only);
* **aiohttp** -- the same view, its :class:`~vplnet.live._web.WebServer` replaced by an
  aiohttp server with the same push loop (``AiohttpServer`` below).

Figures, medians over ``--repeats`` repeats, against baselines measured in the same run:

* **update**: time per ``view.update`` call in the loop's thread (the baseline: a call of
  a function that does nothing), with the server running and one client connected;
* **frame -> client**: from ``update`` to the client holding that frame's bytes, the
  client a separate process (a ``websockets`` client for the push stacks; for
  http.server, a poller at the page's 4 Hz), frames at 30 frames/s for ``--seconds``;
  its clock is ``time.monotonic`` (system-wide on Linux);
* **CPU**: the process's CPU time (the loop's thread that only calls ``update``, plus the
  server) per second of streaming, minus the same stream without a view;
* **install**: the sizes of the installed files (``importlib.metadata``) of each stack's
  packages beyond what vplnet[live] had before (websockets, numpy, pillow), and the time
  to import it (a fresh interpreter, minus ``python -c pass``).

    python benchmarks/bench_view.py [--seconds 4] [--repeats 3]

``--screenshot PATH`` instead takes the picture of ``docs/view.png``: a real
:class:`~vplnet.live.LiveLoop` (a HandCameraClassifier on the built-in synthetic set, a
JSON-lines robot) runs on frames of a second synthetic set (each window enlarged x4 into a
480 x 360 frame, the processing rectangle around it), its view with collection controls
(counts, a held button, a status line), and tests/browser.py's headless Chromium takes it
at 1200 x 800.  The loop's ``view.update`` is given ``window=`` here as ``_loop.py`` will.
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from importlib import metadata
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from vplnet.data import Window
from vplnet.live import LiveView, Twist
from vplnet.live._decision import Decision
from vplnet.live._web import WebServer

BASE_REV = "7e4a3ac"  # the last commit with the http.server view
ROOT = Path(__file__).resolve().parents[1]
FPS = 30

CLIENT = r"""
import json, sys, time
mode, url, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
out, end = [], time.monotonic() + seconds
if mode == "ws":
    from websockets.sync.client import connect
    host = url.split("//")[1].rstrip("/")
    with connect("ws://" + host + "/ws", origin="http://" + host, max_size=None) as ws:
        print("ready", flush=True)
        n = None
        while time.monotonic() < end:
            try:
                m = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(m, str):
                n = json.loads(m).get("n")
            elif m[:1] == b"F" and n is not None:
                out.append((n, time.monotonic()))
else:
    import urllib.request
    print("ready", flush=True)
    while time.monotonic() < end:
        t = time.monotonic()
        s = json.load(urllib.request.urlopen(url + "state.json", timeout=5))
        urllib.request.urlopen(url + "frame.png?n=%s" % s["n"], timeout=5).read()
        out.append((s["n"], time.monotonic()))
        time.sleep(max(0.0, 0.25 - (time.monotonic() - t)))
print(json.dumps(out), flush=True)
"""


def old_view_class():
    src = subprocess.run(["git", "show", f"{BASE_REV}:src/vplnet/live/_view.py"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "old_view.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("old_view", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.LiveView


class AiohttpServer(WebServer):
    """:class:`WebServer`'s contract (start, stop, wake) and push loop, served by aiohttp."""

    def start(self, host, port):
        from aiohttp import web

        sock = socket.socket()
        sock.bind((host, port))
        sock.listen(64)
        sock.setblocking(False)
        port = sock.getsockname()[1]
        view, server = self.view, self

        async def ws_handler(request):
            ws = web.WebSocketResponse(max_msg_size=4096)
            await ws.prepare(request)
            sent = {"state": None, "frame": None}
            last = 0.0
            try:
                await push(ws, sent, last)
            except (ConnectionError, RuntimeError):
                pass  # the client went away
            return ws

        async def push(ws, sent, last):
            while not ws.closed and not server._stopping:
                if sent["state"] == view._version:
                    changed = server._changed
                    try:
                        await asyncio.wait_for(changed.wait(), 0.5)
                    except asyncio.TimeoutError:
                        sent["state"] = None
                rest = last + server.min_interval - time.monotonic()
                if rest > 0:
                    await asyncio.sleep(rest)
                last = time.monotonic()
                ver = view._version
                await ws.send_str(json.dumps(view.state()))
                sent["state"] = ver
                if sent["frame"] != ver:
                    ver_i, data = view._image("frame")
                    await ws.send_bytes(b"F" + data)
                    sent["frame"] = ver_i

        app = web.Application()
        app.router.add_get("/ws", ws_handler)
        ready = threading.Event()

        def serve():
            loop = asyncio.new_event_loop()
            asyncio.set_event_loop(loop)
            self._changed = asyncio.Event()
            runner = web.AppRunner(app, access_log=None)
            loop.run_until_complete(runner.setup())
            loop.run_until_complete(web.SockSite(runner, sock).start())
            self.loop = loop
            ready.set()

            async def wait():
                while not server._stopping:
                    await asyncio.sleep(0.05)
                await runner.cleanup()

            loop.run_until_complete(wait())
            loop.close()

        self._thread = threading.Thread(target=serve, daemon=True, name="aiohttp-view")
        self._thread.start()
        ready.wait(10)
        self._server = SimpleNamespace(should_exit=False)
        return port

    def stop(self):
        self._stopping = True
        self._thread.join(3)


class AiohttpView(LiveView):
    def __enter__(self):
        self._web = AiohttpServer(self)
        self.port = self._web.start(self.host, self.port)
        return self


def fake_loop():
    names = ["gesture:left", "gesture:right", "gesture:come", "gesture:none", "object:cube",
             "stability:stable"]
    stats = SimpleNamespace(frames=0, latency_ns={"total": [1_500_000] * 30})
    decider = SimpleNamespace(channel_names=names, deadman_s=0.5, margin_threshold=0.2,
                              time_since_confirmed=lambda t: 0.05)
    robot = SimpleNamespace(last_command=Twist((0.0, 0.02, 0.0)), connected=True,
                            name="jsonl", status=None)
    return SimpleNamespace(window=Window(rect=(80, 60, 480, 360)), decider=decider,
                           robot=robot, stats=stats, phase="guide", cue=None,
                           controller=SimpleNamespace(speed_limit=0.05),
                           source_dropped_now=lambda: 0)


def decision(i, t_ns):
    return Decision(index=i, t_ns=t_ns, kind="gesture", label="right", stability="",
                    margin=0.4, distance=1.0, error=0.1, recognised=True, reason="",
                    channels=np.array([0.1, 0.9, 0.2, 0.0, 0.1, 0.0]),
                    active="gesture:right", latency_ns={"total": 1_500_000})


def frames(n):
    rng = np.random.default_rng(0)
    base = (rng.random((480, 640, 3)) * 60 + 80).astype(np.uint8)
    out = []
    for i in range(n):
        f = base.copy()
        f[(i * 7) % 400:(i * 7) % 400 + 80, 100:300] = 230  # a moving bright block
        out.append(f)
    return out


def time_updates(view, loop, fr, win, n=2000):
    """Median per-call time of view.update (ns) over 5 blocks of n calls; and of a no-op."""
    def noop(*a, **k):
        pass

    per, base = [], []
    for _ in range(5):
        t0 = time.perf_counter_ns()
        for i in range(n):
            noop(fr, loop, None, age_ns=None)
        base.append((time.perf_counter_ns() - t0) / n)
        d = decision(0, 0)
        t0 = time.perf_counter_ns()
        for i in range(n):
            if win is None:
                view.update(fr, loop, d, age_ns=None)
            else:
                view.update(fr, loop, d, age_ns=None, window=win)
        per.append((time.perf_counter_ns() - t0) / n)
    return float(np.median(per)), float(np.median(base))


def stream(view, mode, seconds, frame_list, win, loop):
    """Frames at FPS into view for `seconds` with one client process; returns (latencies
    ms, CPU s per s)."""
    client = subprocess.Popen([sys.executable, "-c", CLIENT, mode, view.url, str(seconds + 1)],
                              stdout=subprocess.PIPE, text=True)
    assert client.stdout.readline().strip() == "ready"
    sent = {}
    n = int(seconds * FPS)
    c0, w0 = time.process_time(), time.monotonic()
    for i in range(n):
        t = w0 + i / FPS
        time.sleep(max(0.0, t - time.monotonic()))
        loop.stats.frames += 1
        sent[i] = time.monotonic()
        d = decision(i, int(i * 1e9 / FPS))
        if win is None:
            view.update(frame_list[i % len(frame_list)], loop, d, age_ns=None)
        else:
            view.update(frame_list[i % len(frame_list)], loop, d, age_ns=None, window=win)
    cpu = (time.process_time() - c0) / (time.monotonic() - w0)
    got = json.loads(client.stdout.readline())
    client.wait(30)
    seen = {}
    for i, t in got:
        if i in sent and i not in seen:
            seen[i] = (t - sent[i]) * 1e3
    return list(seen.values()), cpu, len(seen) / max(n, 1)


def baseline_cpu(seconds, loop):
    c0, w0 = time.process_time(), time.monotonic()
    for i in range(int(seconds * FPS)):
        time.sleep(max(0.0, w0 + i / FPS - time.monotonic()))
        loop.stats.frames += 1
        decision(i, 0)
    return (time.process_time() - c0) / (time.monotonic() - w0)


def install(dists, have=("websockets", "numpy", "pillow", "idna", "typing-extensions",
                         "typing_extensions")):
    """Bytes on disk of `dists` and their requirements (no extras), minus those in `have`."""
    seen, todo, total = set(), list(dists), 0
    while todo:
        name = todo.pop().lower().replace("_", "-")
        if name in seen or name in have:
            continue
        seen.add(name)
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            continue
        total += sum((f.size or 0) for f in (dist.files or []))
        for req in dist.requires or []:
            if "extra ==" in req:
                continue
            if ";" in req and "python_version" in req and "< \"3.11\"" in req.replace("'", '"'):
                continue
            todo.append(req.split(";")[0].split("[")[0].split("<")[0].split(">")[0]
                        .split("=")[0].split("!")[0].split("~")[0].strip())
    return total, sorted(seen)


def import_s(code, repeats=5):
    def run(c):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", c], check=True)
        return time.perf_counter() - t

    return float(np.median([run(code) for _ in range(repeats)]) -
                 np.median([run("pass") for _ in range(repeats)]))


def screenshot(path):
    sys.path.insert(0, str(ROOT / "tests"))
    from browser import Browser
    from PIL import Image

    from vplnet import HandCameraClassifier
    from vplnet.data import make_hand_camera_set
    from vplnet.live import ArraySource, Controls, Decider, JsonlRobot, LiveLoop, \
        MotionController

    data = make_hand_camera_set(130, 60, random_state=0)
    model = HandCameraClassifier(12, 8, 20, random_state=0).fit(data.X, data.targets)
    test = make_hand_camera_set(60, 30, random_state=1)
    rng = np.random.default_rng(2)
    order = [i for g in ("come", "up", "left", "left", "right") for i in
             np.flatnonzero(test.targets[:, 0] == g)[:3]]
    frames = []
    for i in order:
        big = np.asarray(Image.fromarray(np.round(test.images[i] * 255).astype(np.uint8))
                         .resize((324, 236), Image.Resampling.BILINEAR))
        f = np.clip(rng.normal(112, 6, (360, 480)), 0, 255).astype(np.uint8)
        f[62:298, 78:402] = big
        frames += [f] * 10
    window = Window(rect=(78, 62, 324, 236))
    ctl = Controls(["gesture:left", "gesture:right", "gesture:up", "gesture:come",
                    "gesture:none", "object:cube"], stability=["stable", "semi-stable",
                                                               "unstable"],
                   buttons=["refit now", "save"])
    with LiveView(controls=ctl, on_input=lambda a, l: None) as view:
        update = view.update
        view.update = lambda image, loop, d, age_ns=None: update(
            image, loop, d, age_ns=age_ns, window=window.apply(image))
        view.set_counts({"gesture:left": 24, "gesture:right": 18, "gesture:up": 20,
                         "gesture:come": 9, "gesture:none": 31, "object:cube": 12})
        view.set_status_text("collecting: hold a class button (or its key) to record "
                             "every 3rd frame")

        class Paced(ArraySource):
            def __iter__(self):
                for fr in super().__iter__():
                    time.sleep(1 / 30)
                    yield fr

        with JsonlRobot(stream=open(os.devnull, "w")) as robot, Browser(1200, 800) as b:
            loop = LiveLoop(window, Paced(frames), robot, Decider(model, k=2, n=3),
                            MotionController(), view=view)
            runner = threading.Thread(target=loop.run, daemon=True)
            runner.start()
            b.navigate(view.url)
            b.wait_for("document.getElementById('conn').textContent.startsWith('live')")
            b.mouse_down("button.cls[data-label='gesture:left']")  # held: recording
            time.sleep(len(frames) / 30 * 0.55)
            b.screenshot(path)
            b.mouse_up("button.cls[data-label='gesture:left']")
            runner.join(30)
    print(f"wrote {path}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=4.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--screenshot", metavar="PATH", help="take docs/view.png instead")
    args = p.parse_args(argv)
    if args.screenshot:
        return screenshot(args.screenshot)
    fr = frames(60)
    win = np.random.default_rng(1).random((59, 81)).astype(np.float32)
    OldView = old_view_class()
    stacks = [("http.server (before)", OldView, "poll", None),
              ("Starlette + uvicorn", LiveView, "ws", win),
              ("aiohttp", AiohttpView, "ws", win)]
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores; frames 640 x 480 RGB at "
          f"{FPS} frames/s for {args.seconds:g} s, {args.repeats} repeats, one client process")
    base_cpu = float(np.median([baseline_cpu(args.seconds, fake_loop())
                                for _ in range(args.repeats)]))
    print(f"baseline CPU (the frame loop without a view): {base_cpu * 100:.1f} % of a core")
    rows = []
    for name, cls, mode, w in stacks:
        ups, bases, lat, cpu, got = [], [], [], [], []
        for _ in range(args.repeats):
            loop = fake_loop()
            with cls() as view:
                l_ms, c, frac = stream(view, mode, args.seconds, fr, w, loop)
                u, b = time_updates(view, loop, fr[0], w)
            ups.append(u)
            bases.append(b)
            lat.append(np.median(l_ms) if l_ms else float("nan"))
            cpu.append(c - base_cpu)
            got.append(frac)
        rows.append((name, np.median(ups), np.median(bases), np.median(lat), np.median(cpu),
                     np.median(got)))
    print(f"\n{'stack':24s} {'update us':>10s} {'(no-op us)':>10s} {'frame->client ms':>17s} "
          f"{'frames seen':>12s} {'CPU % core':>11s}")
    for name, u, b, lat, cpu, got in rows:
        print(f"{name:24s} {u / 1e3:10.2f} {b / 1e3:10.3f} {lat:17.1f} {got * 100:11.0f}% "
              f"{cpu * 100:11.1f}")
    ref = rows[0]
    for name, u, b, lat, cpu, got in rows[1:]:
        print(f"{name}: update {ref[1] / u:.1f}x faster than http.server's, frame -> client "
              f"{ref[3] / lat:.1f}x sooner")
    print("\ninstall (beyond numpy, pillow, websockets) and import time:")
    for name, dists, code in (("Starlette + uvicorn", ["starlette", "uvicorn"],
                               "import starlette.applications, uvicorn"),
                              ("aiohttp", ["aiohttp"], "import aiohttp.web")):
        size, names = install(dists)
        print(f"  {name:20s} {size / 1e6:6.2f} MB installed ({', '.join(names)}); import "
              f"{import_s(code) * 1e3:.0f} ms")
    print("  http.server          0 MB (the standard library)")


if __name__ == "__main__":
    main()
