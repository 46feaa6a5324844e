"""``vplnet collect``: real processes (``python -m vplnet collect --source sim``) driven in
headless Chromium through tests/browser.py (a click, a hold, a key), and by POSTs (the token,
the labels); SIGKILL mid-recording leaves a set that loads; a restart continues the set as a
new group; a different window is refused; usage errors are one line."""

import csv
import http.client
import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/browser.py

from browser import Browser
from served import ServedCommand

from vplnet.cli import main
from vplnet.data import load_image_set

CLASSES = "gesture:left,gesture:right,object:cube"
FPS = 30
EVERY = 5


@pytest.fixture(scope="module", autouse=True)
def _simulator():
    sim = pytest.importorskip("vplnet.sim")
    try:
        sim.HandCameraScene(32, 32).close()
    except sim.SimUnavailable as exc:
        pytest.skip(f"no simulator here: {exc}")


class Collect(ServedCommand):
    """A ``vplnet collect --source sim`` process; its URL and token from its stderr."""

    def __init__(self, out, *extra, classes=CLASSES):
        super().__init__(["collect", "--source", "sim", "--out", out, "--classes", classes,
                          "--every", EVERY, "--fps", FPS, *extra])
        self.out = Path(out)

    def post(self, body, *, token=None, origin=None):
        u = urlparse(self.url)
        conn = http.client.HTTPConnection(u.hostname, u.port, timeout=5)
        headers = {"Content-Type": "application/json",
                   "Origin": origin or self.url.rstrip("/")}
        tok = self.token if token is None else token
        if tok:
            headers["X-VPLNet-Token"] = tok
        conn.request("POST", "/input", body=json.dumps(body).encode(), headers=headers)
        r = conn.getresponse()
        data = r.read()
        conn.close()
        return r.status, data

    def click(self, label):
        assert self.post({"action": "press", "label": label})[0] == 200
        assert self.post({"action": "release", "label": label})[0] == 200


def rows(out):
    path = Path(out) / "labels.csv"
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def wait(pred, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def settled(out, quiet=0.6, timeout=10.0):
    """The rows once no new one has come for ``quiet`` seconds."""
    deadline = time.monotonic() + timeout
    last, since = len(rows(out)), time.monotonic()
    while time.monotonic() - since < quiet and time.monotonic() < deadline:
        time.sleep(0.05)
        n = len(rows(out))
        if n != last:
            last, since = n, time.monotonic()
    return rows(out)


def test_click_hold_and_key_in_headless_chromium(tmp_path):
    """A click on a class button adds one PNG and one row with that label and the run's
    group; holding it adds the first frame that shows it and then every 5th frame (never more
    than the frames the hold lasted allow, never two frames in a row); its key does the
    same; the counts and the status line show it."""
    out = tmp_path / "set"
    with Collect(out) as run, Browser(1200, 900) as b:
        b.navigate(run.url)
        b.wait_for("document.getElementById('conn').textContent.startsWith('live')")
        # the first frame shown (its state sets the frame's height: the buttons move)
        b.wait_for("document.getElementById('window').className === ''", timeout=30)
        assert b.evaluate("document.title") == "vplnet collect"
        left = "button.cls[data-label='gesture:left']"
        right = "button.cls[data-label='gesture:right']"
        b.click(left)
        assert wait(lambda: len(rows(out)) == 1), (b.evaluate(
            "document.getElementById('input-error').textContent"), run.lines[-10:])
        got = settled(out)
        assert len(got) == 1
        row = got[0]
        assert (row["gesture"], row["object"], row["stability"], row["group"]) == \
            ("left", "", "", "session-1")
        with Image.open(out / row["file"]) as im:
            assert im.size == (162, 118)
        b.wait_for(f"document.querySelector(\"{left} .count\").textContent === '1'")
        b.wait_for("document.getElementById('status-text').textContent"
                   ".startsWith('saved 1 windows of gesture:left')")

        # hold: mouse down, 1.5 s, mouse up
        t0 = time.monotonic()
        b.mouse_down(right)
        time.sleep(1.5)
        b.mouse_up(right)
        t1 = time.monotonic()
        held = [r for r in settled(out) if r["gesture"] == "right"]
        frames_max = (t1 - t0) * FPS + 2  # the source is paced at FPS frames/s at most
        # at least the first and a 5th frame after it (a loaded machine renders the
        # simulator below 30 frames/s: 3 windows at load 9), at most what the pace allows
        assert 2 <= len(held) <= 1 + frames_max // EVERY, held
        gaps = np.diff([int(r["stamp"]) for r in held]) / 1e9
        assert gaps.min() > 0.8 * EVERY / FPS  # every 5th frame, not every frame
        assert {r["group"] for r in held} == {"session-1"}
        b.wait_for(f"document.querySelector(\"{right} .count\").textContent === "
                   f"'{len(held)}'")

        # the key shown on the right button ("2"), held for 0.7 s
        assert b.evaluate(f"document.querySelector(\"{right} kbd\").textContent") == "2"
        before = len(held)
        b.key_down("2")
        time.sleep(0.7)
        b.key_up("2")
        held = [r for r in settled(out) if r["gesture"] == "right"]
        assert 2 <= len(held) - before <= 1 + int(0.7 * FPS + 2 + 10) // EVERY
        # the object button with its stability row: 'semi-stable' chosen, then a click
        b.click("button.stab[data-label='semi-stable']")
        b.wait_for("document.querySelector(\"button.stab[data-label='semi-stable']\")"
                   ".classList.contains('selected')")
        b.click("button.cls[data-label='object:cube']")
        assert wait(lambda: any(r["object"] == "cube" for r in rows(out)))
        cube = [r for r in settled(out) if r["object"] == "cube"]
        assert [(r["object"], r["stability"]) for r in cube] == [("cube", "semi-stable")]
        assert not b.console, b.console
    data = load_image_set(out)
    assert len(data) == len(rows(out)) and set(data.groups) == {"session-1"}
    assert run.proc.returncode == 128 + signal.SIGTERM
    assert any("interrupted (SIGTERM)" in line for line in run.lines), run.lines


def test_a_post_needs_the_token_and_a_label_of_the_class_list(tmp_path):
    out = tmp_path / "set"
    with Collect(out) as run:
        good = {"action": "press", "label": "gesture:left"}
        assert run.post(good, token="")[0] == 403
        assert run.post(good, token="x" * len(run.token))[0] == 403
        assert run.post(good, origin="http://evil.example")[0] == 403
        status, body = run.post({"action": "press", "label": "gesture:wave"})
        assert status == 400 and b"'gesture:wave' is not one of" in body
        assert run.post({"action": "press", "label": "object:bolt"})[0] == 400
        assert run.post({"action": "stability", "label": "wobbly"})[0] == 400
        time.sleep(0.5)
        assert rows(out) == []  # nothing was recorded
        run.click("gesture:left")
        assert wait(lambda: len(rows(out)) == 1)
        # the background class is offered by default, and is the empty table
        s = json.loads(_get(run.url + "state.json"))
        assert s["counts"] == {"gesture:left": 1, "gesture:right": 0, "gesture:none": 0,
                               "object:cube": 0}
        run.click("gesture:none")
        assert wait(lambda: len(rows(out)) == 2)
    assert [r["gesture"] for r in rows(out)] == ["left", "none"]
    assert any(run.token in line for line in run.lines)
    with Image.open(out / rows(out)[1]["file"]) as im:
        none = np.asarray(im.convert("L"), float)
    with Image.open(out / rows(out)[0]["file"]) as im:
        left = np.asarray(im.convert("L"), float)
    empty = _empty_table()
    assert np.abs(none - empty).mean() < 1 and np.abs(left - empty).mean() > 5


def _empty_table():
    """The simulated camera's empty table (162 x 118), grey as the set's PNGs are read."""
    from vplnet.live._collect_sim import CollectSimSource
    from vplnet.sim import HandCameraScene

    scene = HandCameraScene(162, 118)
    try:
        with CollectSimSource(scene, max_frames=1) as src:
            image = next(iter(src)).image
    finally:
        scene.close()
    return np.asarray(Image.fromarray(image).convert("L"), float)


def test_the_background_class_and_the_settle_time_on_the_command_line(tmp_path, capsys):
    from argparse import Namespace

    from vplnet.cli.collect import _classes

    def classes(text, no_background=False):
        got = _classes(Namespace(classes=text, stability=None, no_background=no_background))
        return got["gesture"], got["object"]

    assert classes("gesture:left,object:cube") == (["left", "none"], ["cube"])
    assert classes("object:cube") == (["none"], ["cube"])
    assert classes("gesture:none,gesture:left") == (["none", "left"], [])
    assert classes("gesture:left,object:cube", True) == (["left"], ["cube"])
    # in the simulator the frames say what they show: no settle time to give
    assert main(["collect", "--source", "sim", "--out", str(tmp_path / "s"),
                 "--settle", "0.5"]) == 2
    err = capsys.readouterr().err
    assert ("--settle applies to a camera, video, folder or ROS source: in the simulator a "
            "press records from the first frame that shows it") in err, err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "s").exists()


def test_a_second_class_while_one_is_held_is_refused_409_and_not_held(tmp_path):
    out = tmp_path / "set"
    with Collect(out) as run:
        assert run.post({"action": "press", "label": "gesture:left"})[0] == 200
        status, body = run.post({"action": "press", "label": "object:cube"})
        assert status == 409 and b"press of 'object:cube' refused by the caller" in body
        s = json.loads(_get(run.url + "state.json"))
        assert s["held"] == ["gesture:left"]
        assert s["status_text"] == ("object:cube not recorded: release gesture:left first "
                                    "(one class at a time)")
        assert run.post({"action": "release", "label": "object:cube"})[0] == 200
        assert run.post({"action": "release", "label": "gesture:left"})[0] == 200
        assert wait(lambda: len(rows(out)) >= 1)
        # the page shows the rate of the frames (--fps 30; over the last 2 s)
        assert wait(lambda: json.loads(_get(run.url + "state.json"))["n"] >= 3 * FPS)
        s = json.loads(_get(run.url + "state.json"))
        assert s["held"] == [] and s["mode"] == "frame"
        assert 0.6 * FPS < s["fps"] < 1.1 * FPS, s["fps"]
    assert {r["gesture"] for r in settled(out)} == {"left"}
    assert not any(r["object"] for r in rows(out))
    assert any("one class at a time" in line for line in run.lines), run.lines


def test_a_killed_run_leaves_a_set_that_loads_and_a_restart_continues_it(tmp_path):
    out = tmp_path / "set"
    run = Collect(out, "--every", "1")
    try:
        assert run.post({"action": "press", "label": "gesture:left"})[0] == 200
        assert wait(lambda: len(rows(out)) >= 15)
        run.proc.send_signal(signal.SIGKILL)  # mid-recording: a capture every frame
        run.proc.wait(10)
    finally:
        run.close()
    assert run.proc.returncode == -signal.SIGKILL
    data = load_image_set(out)  # every listed PNG is decoded (verify=True)
    n = len(data)
    assert n >= 15 and set(data.targets[:, 0]) == {"left"} and set(data.groups) == {"session-1"}
    assert data.windows().shape == (n, 81 * 59)

    # the same set again: continued, as a new group, with the counts of the first session
    with Collect(out) as run:
        assert any(f"({n} windows so far, group session-2" in line for line in run.lines)
        s = json.loads(_get(run.url + "state.json"))
        assert s["counts"]["gesture:left"] == n
        run.click("gesture:right")
        assert wait(lambda: len(rows(out)) == n + 1)
    got = rows(out)
    assert got[-1]["gesture"] == "right" and got[-1]["group"] == "session-2"
    assert [r["group"] for r in got[:n]] == ["session-1"] * n
    assert len(load_image_set(out)) == n + 1

    # a different window on it is refused, naming both; the set is left as it is
    before = (out / "labels.csv").read_bytes()
    r = subprocess.run([sys.executable, "-m", "vplnet", "collect", "--source", "sim",
                        "--out", str(out), "--classes", CLASSES, "--rect", "10,10,100,80"],
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 2, r.stderr
    assert ("--rect 10,10,100,80: the set " in r.stderr
            and "stores windows of 81 x 59 from the whole frame, letterbox, not 81 x 59 "
                "from rect (10, 10, 100, 80) (pixels), letterbox" in r.stderr), r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert (out / "labels.csv").read_bytes() == before


def _get(url):
    u = urlparse(url)
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=5)
    conn.request("GET", u.path)
    data = conn.getresponse().read()
    conn.close()
    return data


# -- in-process: usage errors and a folder source ------------------------------------------
@pytest.fixture
def frames(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(4):
        Image.fromarray(np.full((60, 80), 40 * i, np.uint8)).save(folder / f"f{i}.png")
    return folder


@pytest.mark.parametrize("extra,message", [
    (["--classes", "gesture:left,pose:x"], "--classes: task 'pose' (of pose:x) is not known"),
    (["--classes", 'gesture:le"ft'], "--classes: gesture:le\"ft: label 'le\"ft' should be"),
    (["--classes", "gesture:left,gesture:left"], "--classes: gesture:left given more than"),
    (["--classes", "gesture:left,stability:stable"], "give the stability row with --stability"),
    (["--classes", "gesture:left", "--stability", "stable"], "--stability labels objects"),
    (["--classes", "object:cube", "--stability", "ok,bad,"], None),
    (["--classes", "object:cube", "--stability", "o\x01k"], "--stability: stability:o"),
    (["--seed", "3"], "--seed applies to --source sim only"),
    (["--group", " "], "--group '' should name the session"),
    (["--settle", "-1"], "argument --settle: -1.0 should be >= 0"),
    (["--settle", "inf"], "--settle inf: give a number of seconds such as 0.3"),
    (["--settle", "0", "--no-background"], None),
])
def test_usage_errors_are_one_line_naming_the_option(tmp_path, frames, capsys, extra,
                                                     message):
    code = main(["collect", "--source", f"folder:{frames}", "--out", str(tmp_path / "s"),
                 "--max-frames", "1", *extra])
    err = capsys.readouterr().err
    if message is None:  # a good one: it runs
        assert code == 0, err
        return
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s").exists()


def test_an_output_inside_the_source_folder_or_a_file_is_refused(tmp_path, frames, capsys):
    before = sorted((p.name, p.read_bytes()) for p in frames.iterdir())
    for out, relation in ((frames / "set", "lies inside"), (frames, "is")):
        assert main(["collect", "--source", f"folder:{frames}", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"--out {out} {relation} --source {frames}" in err, err
        assert len(err.strip().splitlines()) == 1
    assert sorted((p.name, p.read_bytes()) for p in frames.iterdir()) == before
    # a set around its source: the source is a folder of the set
    (tmp_path / "s" / "images").mkdir(parents=True)
    Image.fromarray(np.zeros((60, 80), np.uint8)).save(tmp_path / "s" / "images" / "a.png")
    assert main(["collect", "--source", f"folder:{tmp_path / 's' / 'images'}", "--out",
                 str(tmp_path / "s")]) == 2
    assert "contains --source" in capsys.readouterr().err
    assert not (tmp_path / "s" / "labels.csv").exists()
    (tmp_path / "file").write_text("x")
    assert main(["collect", "--source", f"folder:{frames}", "--out",
                 str(tmp_path / "file")]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    assert main(["collect", "--source", "webcam", "--out", str(tmp_path / "s")]) == 2
    assert "--source 'webcam' is not known" in capsys.readouterr().err


def test_a_folder_source_runs_to_its_end_and_a_wide_bind_is_warned_about(tmp_path, frames,
                                                                        capsys):
    out = tmp_path / "s"
    assert main(["collect", "--source", f"folder:{frames}", "--out", str(out),
                 "--bind", "0.0.0.0", "--fps", "100", "--rect", "0,0,40,30"]) == 0
    err = capsys.readouterr().err
    assert "0.0.0.0, not a loopback address" in err
    assert "all 4 images shown; 4 frames, 0 windows captured;" in err
    assert json.loads((out / "window.json").read_text())["rect"] == [0, 0, 40, 30]
    assert rows(out) == []


def test_a_port_in_use_is_a_failed_run_naming_it(tmp_path, frames, capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        assert main(["collect", "--source", f"folder:{frames}", "--out", str(tmp_path / "s"),
                     "--port", str(port)]) == 1
    err = capsys.readouterr().err
    assert f"the live view cannot listen on 127.0.0.1:{port}" in err and "Traceback" not in err


def test_a_rectangle_outside_the_frames_is_a_failed_run_before_any_capture(tmp_path, frames,
                                                                          capsys):
    out = tmp_path / "s"
    assert main(["collect", "--source", f"folder:{frames}", "--out", str(out),
                 "--rect", "0,0,100,100"]) == 1
    err = capsys.readouterr().err
    assert ("frame 0: --rect (0, 0, 100, 100) (pixels) reaches outside the image of 80 x 60 "
            "pixels" in err and "Traceback" not in err), err
    assert rows(out) == []


def test_live_teach_warns_when_the_model_has_no_background_class(monkeypatch):
    """``live --teach`` says in one line that the model has no gesture:none, why it matters
    and how to teach it there; nothing when the model has it (the teaching itself, its
    set and its refit worker, is the teach tests' business: replaced here)."""
    from argparse import Namespace
    from types import SimpleNamespace

    import vplnet.cli.live as live

    monkeypatch.setattr(live, "open_teaching", lambda *a, **k: "teaching")
    said = []

    def teach(gestures, teach_classes):
        args = Namespace(model="hands.npz", teach="hands", teach_classes=teach_classes,
                         teach_every=None, hold_every=None)
        model = SimpleNamespace(gesture_classes_=np.array(gestures, dtype=object))
        said.clear()
        assert live._teaching(args, model, None, said.append) == "teaching"
        return said

    head = ("warning: the model hands.npz has no background class gesture:none (the empty "
            "table or scene, nothing shown): a model without it takes an empty view for one "
            "of its classes, and the robot may move while nothing is shown; collect one here: ")
    assert teach(["left", "right"], "gesture:up") == [
        head + "add gesture:none to --teach-classes and hold it while nothing is shown"]
    assert teach(["left", "right"], "gesture:up, gesture:none") == [
        head + "hold its button while nothing is shown, then refit"]
    assert teach(["left", "none"], None) == []
