"""The README's "teach in the simulator" flow, before anything is taught (issue 21): collect a
set in the simulator by holding buttons (``vplnet collect --source sim``: left, right, cube
and the background class gesture:none it offers by default), ``vplnet train`` it with the
defaults, and run ``vplnet live MODEL --source sim --calibrate SET --teach SET`` while
nothing is held: the simulated camera shows the empty table, and the robot gets no twist.

The issue's measurement: the empty table recognised as 'left' with margin 1.00 and 1,962
left twists sent while nothing was held (the first capture of the 'left' hold was the empty
table, and the set had no 'nothing shown' class).  The same without gesture:none in the
set: the rejection keeps the robot still on its own (item 1)."""

import json

import pytest

from vplnet.cli import main
from vplnet.data import SetAppender, Window, load_image_set
from vplnet.live import Collector

HELD = 14  # frames each button is held (every 2nd captured: 7 windows a class)


@pytest.fixture(scope="module")
def scene():
    sim = pytest.importorskip("vplnet.sim")
    try:
        s = sim.HandCameraScene(162, 118)
    except sim.SimUnavailable as exc:
        pytest.skip(f"no simulator here: {exc}")
    yield s
    s.close()


def collect(root, scene, classes):
    """A collection run in the simulator, each class held for HELD frames in turn, the
    presses coming as a person's do: between a render and the collector's look at it."""
    from vplnet.live._collect_sim import CollectSimSource

    script = {}
    for i, label in enumerate(classes):
        script.setdefault(2 + i * (HELD + 2), []).append(("press", label))
        script.setdefault(2 + i * (HELD + 2) + HELD, []).append(("release", label))

    class Source(CollectSimSource):
        def _read(inner):
            k = inner._k
            img = super()._read()
            for action, label in script.get(k, ()):
                inner.collector.on_input(action, label)
            return img

    src = Source(scene, vary_every=1, seed=5, max_frames=4 + len(classes) * (HELD + 2))
    with SetAppender(root, window=Window(), classes=list(classes)) as app:
        c = Collector(src, app, every=2)
        src.shown, src.collector = c.showing, c
        stats = c.run()
    assert not stats.refused
    return load_image_set(root)


def live_while_nothing_is_held(tmp_path, set_folder, model):
    robot = tmp_path / "robot.jsonl"
    assert main(["live", str(model), "--source", "sim", "--calibrate", str(set_folder),
                 "--teach", str(set_folder), "--teach-classes", "gesture:up",
                 "--robot", f"jsonl:{robot}", "--max-frames", "90"]) == 0
    lines = [json.loads(line) for line in robot.read_text().splitlines()]
    return [m for m in lines if m.get("type") == "twist"], lines


@pytest.mark.parametrize("background", [True, False], ids=["with-none", "without-none"])
def test_the_empty_table_sends_no_twist_before_anything_is_taught(tmp_path, scene,
                                                                  background, capsys):
    classes = ["gesture:left", "gesture:right", "object:cube"]
    if background:
        classes.append("gesture:none")
    data = collect(tmp_path / "hands", scene, classes)
    counts = {}
    for g, o in data.targets[:, :2]:
        counts[g or o] = counts.get(g or o, 0) + 1
    assert counts == {c.split(":")[1]: HELD // 2 for c in classes}, counts
    model = tmp_path / "hands.npz"
    assert main(["train", str(tmp_path / "hands"), "--out", str(model)]) == 0
    capsys.readouterr()
    twists, lines = live_while_nothing_is_held(tmp_path, tmp_path / "hands", model)
    assert lines, "the robot got no message at all"
    assert twists == [], twists[:3]
    out = capsys.readouterr()
    if not background:  # the teach run says the model has no background class
        assert "has no background class gesture:none" in out.out + out.err
