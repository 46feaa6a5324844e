"""Take ``docs/collect.png``: the page of a real ``vplnet collect --source sim`` run.

::

    .venv/bin/python docs/make_collect_png.py [PATH]     # default docs/collect.png

A ``vplnet collect`` process (the simulated hand camera, three gestures and two parts, a
processing rectangle, a new set in a temporary folder) is driven in headless Chromium
through tests/browser.py with real mouse events: a few windows of each class are recorded,
then the picture is taken while ``gesture:left`` is held (the simulated instructor shows
it, and the windows are being recorded), once the page is in frame mode (no decision strip,
motion dial or robot table: a collection run has no loop) and shows the frames' rate.  Needs the ``sim`` and ``live`` extras and
Chromium; not a test (it rewrites the picture).
"""

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from browser import Browser

CLASSES = "gesture:left,gesture:right,gesture:up,object:cube,object:bolt"


def main(path=ROOT / "docs" / "collect.png"):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "hands"
        proc = subprocess.Popen(
            [sys.executable, "-m", "vplnet", "collect", "--source", "sim", "--out", str(out),
             "--classes", CLASSES, "--rect", "0.1,0.05,0.8,0.9", "--sim-size", "324x236",
             "--every", "5", "--seed", "3"],
            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        lines = []
        threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True).start()
        try:
            deadline = time.monotonic() + 60
            while not any("view on " in x for x in lines):
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise SystemExit(f"vplnet collect did not start: {lines}")
                time.sleep(0.05)
            url = next(x for x in lines if "view on " in x).split("view on ")[1].split()[0]
            with Browser(1200, 690) as b:
                b.navigate(url)
                b.wait_for("document.getElementById('conn').textContent.startsWith('live')")

                def hold(label, seconds):
                    sel = f"button.cls[data-label='{label}']"
                    b.mouse_down(sel)
                    time.sleep(seconds)
                    b.mouse_up(sel)
                    time.sleep(0.3)

                hold("gesture:right", 0.8)
                hold("gesture:up", 0.5)
                b.click("button.stab[data-label='semi-stable']")
                hold("object:cube", 0.6)
                b.click("button.stab[data-label='stable']")
                hold("object:bolt", 0.4)
                hold("gesture:left", 1.0)
                sel = "button.cls[data-label='gesture:left']"
                b.mouse_down(sel)
                time.sleep(0.9)
                b.wait_for("document.body.classList.contains('frame-mode') && "
                           "Number(document.getElementById('fps').textContent) > 0")
                b.screenshot(path)
                b.mouse_up(sel)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(20)
    print(f"wrote {path}")


if __name__ == "__main__":
    main(*sys.argv[1:])
