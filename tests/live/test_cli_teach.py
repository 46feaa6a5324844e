"""``vplnet live MODEL --source sim --teach SET``: a real process taught a fifth gesture
through its page in headless Chromium (tests/browser.py): the model trained on four gestures
of the simulator, the browser holds the new class's button (the simulated instructor shows
it; every 2nd frame is labelled into the set), asks for a refit, and the loop swaps to the
refitted model with the robot stopped; after the swap the loop's decisions include the new
class, and the recording shows only stops between the swap's start and end."""

import json
import signal
import sys
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/browser.py

from browser import Browser
from served import ServedCommand

from vplnet.cli import main
from vplnet.data import SetAppender, TruncatedBagWarning, Window, load_image_set

FOUR = ("left", "right", "come", "away")


@pytest.fixture(scope="module")
def four_gestures(tmp_path_factory):
    """A set of 4 x 24 simulated gesture frames (a fresh variation every frame) and the
    paper's model trained on it by ``vplnet train`` (its data checksum is the set's)."""
    sim = pytest.importorskip("vplnet.sim")
    from vplnet.live._collect_sim import CollectSimSource

    try:
        scene = sim.HandCameraScene(162, 118)
    except sim.SimUnavailable as exc:
        pytest.skip(f"no simulator here: {exc}")
    root = tmp_path_factory.mktemp("teach")
    shown = {"label": None}
    with scene, SetAppender(root / "set", window=Window(),
                            classes=[f"gesture:{g}" for g in FOUR]) as app:
        src = CollectSimSource(scene, shown=lambda: shown["label"], vary_every=1, seed=3)
        with src:
            frames = iter(src)
            for g in FOUR:
                shown["label"] = f"gesture:{g}"
                for _ in range(24):
                    app.append(next(frames).image, gesture=g)
    model = root / "four.npz"
    assert main(["train", str(root / "set"), "--out", str(model), "--preset", "paper"]) == 0
    return root, model


def _recording(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncatedBagWarning)
        return [(c.topic, m) for _, c, _, m in make_reader(
            fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]


@pytest.mark.slow
def test_a_fifth_gesture_taught_through_the_page_is_recognised_after_the_swap(
        four_gestures, tmp_path):
    root, model = four_gestures
    teach_set = tmp_path / "set"
    # the set the model was trained on, continued by teaching (a copy: the fixture's stays)
    import shutil

    shutil.copytree(root / "set", teach_set)
    run_mcap, cmds = tmp_path / "run.mcap", tmp_path / "cmds.jsonl"
    live = ServedCommand(["live", model, "--source", "sim", "--teach", teach_set,
                          "--teach-classes", "gesture:up", "--teach-every", "0",
                          "--hold-every", "2", "--calibrate", teach_set,
                          "--robot", f"jsonl:{cmds}", "--record", run_mcap, "--view", "0"],
                         start_s=90)
    try:
        assert any(f"MODEL was trained on the 96 windows of {teach_set}" in x
                   for x in live.lines), live.lines
        with Browser(1200, 900) as b:
            b.navigate(live.url)
            b.wait_for("document.getElementById('conn').textContent.startsWith('live')")
            up = "button.cls[data-label='gesture:up']"
            assert b.evaluate("document.querySelectorAll('button.cls').length") == 5
            # hold "up" until 15 frames are labelled: the instructor shows it, every 2nd
            # frame is labelled (not a fixed time: the simulator's frame rate varies)
            b.mouse_down(up)
            b.wait_for(f"Number(document.querySelector(\"{up} .count\").textContent) >= 15",
                       timeout=60)
            b.mouse_up(up)
            b.click("button.act[data-label='refit']")
            live.wait_line("teach: refit accepted", 120)
            live.wait_line("swapped", 30)
            # shown again after the swap until the new model recognises it (its decision
            # is recorded; the recording is checked below)
            b.mouse_down(up)
            b.wait_for("fetch('/state.json').then(r => r.json())"
                       ".then(s => s.scene === 'gesture:up')", timeout=60)
            b.mouse_up(up)
            assert not b.console, b.console
    finally:
        rc = live.close()
    assert rc == 128 + signal.SIGTERM, live.lines[-20:]

    taught = model.with_name("four.teach-001.npz")
    assert taught.is_file() and model.is_file()  # the old file is kept
    data = load_image_set(teach_set)
    assert sum(g == "up" for g, _, _ in data.targets) >= 15
    assert set(data.groups) == {"session-1", "session-2"}

    msgs = _recording(run_mcap)
    status = [json.loads(m.data) for t, m in msgs if t == "/vplnet/run_status"]
    (swap,) = [e for e in status if e["event"] == "model swap"]
    assert "gesture:up" in swap["channels"] and swap["model_file"] == str(taught)
    assert swap["score"] >= swap["previous_score"]
    decisions = [json.loads(m.data) for t, m in msgs if t == "/vplnet/decision"]
    after = [d for d in decisions if d["stamp_ns"] is not None
             and d["stamp_ns"] > swap["swapped_ns"]]
    assert any(d["kind"] == "gesture" and d["label"] == "up" and d["recognised"]
               for d in after), [(d["label"], d["reason"]) for d in after][-40:]
    before = [d for d in decisions if d["stamp_ns"] is not None
              and d["stamp_ns"] < swap["stop_ns"]]
    assert not any(d["label"] == "up" for d in before)  # the old model had no "up"
    # the robot: a stop at the swap, and nothing but stops while it lasted
    commands = [(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                 (m.twist.linear.x, m.twist.linear.y, m.twist.linear.z))
                for t, m in msgs if t == "/vplnet/commands"]
    during = [v for t, v in commands if swap["stop_ns"] <= t <= swap["swapped_ns"]]
    assert during and all(v == (0.0, 0.0, 0.0) for v in during), during
