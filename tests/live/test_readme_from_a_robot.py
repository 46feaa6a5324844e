"""The README's "From a robot" section, run as written: every ``vplnet`` line of it, in
order, with the robot's peers replaced as the other tests replace them -- the bags that
``ros2 bag record`` would write made with ``tests/ros_bags.py`` (rosbag2 folders holding one
.mcap), the live ROS camera topic by a bag of a session (``mcap:``) and the ROS robot by
JSON lines.  A line that fails as written (``vplnet live`` without a calibration, a set
the section never makes) fails here."""

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from ros_bags import COMPRESSED_TYPE, write_bag

from vplnet.cli import main

pytest.importorskip("mcap_ros2")

README = Path(__file__).resolve().parents[2] / "README.md"
TOPIC = "/hand/image/compressed"
T0 = 1_700_000_000_000_000_000
# what stands in for the robot's peers (nothing else in a line is changed)
PEERS = {f"ros:ws://HOST:9090{TOPIC}": "mcap:session.mcap",
         "ros:ws://HOST:9090": "jsonl:run.jsonl"}


def section_commands():
    """The ``vplnet`` commands of the section's shell block, as argument lists, in order."""
    text = README.read_text(encoding="utf-8")
    section = re.search(r"^## From a robot\n(.*?)^## ", text, re.DOTALL | re.MULTILINE).group(1)
    block = re.search(r"```bash\n(.*?)```", section, re.DOTALL).group(1)
    commands = []
    for line in block.splitlines():
        words = shlex.split(line, comments=True)
        while words:
            cut = words.index("&&") if "&&" in words else len(words)
            commands.append(words[:cut])
            words = words[cut + 1:]
    return commands


def _frame(kind, i, rng):
    """A 640 x 480 hand-camera frame: coarse noise, with a bright bar (the 'left' gesture)
    or a bright square (the cube) inside the README's rectangle 80,40,480,400."""
    f = np.kron(rng.integers(0, 60, size=(30, 40, 1)), np.ones((16, 16, 3))).astype(np.uint8)
    s = (i % 4) * 4
    if kind == "bar":
        f[80:380, 250 + s:330 + s] = 230
    elif kind == "blob":
        f[160 + s:320 + s, 240:400] = 230
    return f


def _bag(path, kinds, period_ns, seed):
    from vplnet.data import encode_compressed_image

    rng = np.random.default_rng(seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bag(path, [(TOPIC, COMPRESSED_TYPE,
                      encode_compressed_image(_frame(k, i, rng), stamp_ns=T0 + i * period_ns),
                      T0 + i * period_ns) for i, k in enumerate(kinds)])


def _commands(path):
    return [(c["type"], c["linear"], c["angular"])
            for c in map(json.loads, path.read_text().splitlines())
            if c["type"] in ("twist", "stop")]


def _bag_kind(name, vplnet):
    """What the bag ``name`` shows, from the labels its ``vplnet data from-bag`` line gives
    it: a gesture (the bar) or an object (the square)."""
    for argv in vplnet:
        if argv[1:3] == ["data", "from-bag"] and name in argv:
            labels = [argv[i + 1] for i, a in enumerate(argv) if a == "--label"]
            return "bar" if any(x.startswith("gesture=") for x in labels) else "blob"
    return "blob"


@pytest.mark.slow  # about 35 s: two bags made into sets, a model trained, two runs
def test_the_from_a_robot_section_runs_as_written(tmp_path, monkeypatch, capsys):
    commands = section_commands()
    vplnet = [c for c in commands if c[0] == "vplnet"]
    records = [c for c in commands if c[:3] == ["ros2", "bag", "record"]]
    assert len(vplnet) + len(records) == len(commands), commands  # nothing else to stand in for
    lives = [c for c in vplnet if c[1] == "live"]
    assert any(PEERS.keys() & set(c) for c in lives), lives  # the run on the robot
    assert any("mcap:run.mcap" in c for c in lives), lives  # and its replay
    monkeypatch.chdir(tmp_path)
    # what each `ros2 bag record -o NAME` line leaves: a folder NAME holding NAME_0.mcap
    for seed, argv in enumerate(records):
        name = argv[argv.index("-o") + 1]
        _bag(tmp_path / name / f"{name}_0.mcap", [_bag_kind(name, vplnet)] * 30, 10**9, seed)
    # the robot's camera during the run: nothing, the gesture, nothing, the cube, nothing
    _bag(tmp_path / "session.mcap", ["none"] * 5 + ["bar"] * 15 + ["none"] * 5
         + ["blob"] * 10 + ["none"] * 5, 10**9 // 30, seed=99)
    for argv in vplnet:
        argv = [PEERS.get(a, a) for a in argv[1:]]
        assert not any(a.startswith("ros:") for a in argv), argv  # every peer replaced
        code = main(argv)
        captured = capsys.readouterr()
        assert code == 0, f"vplnet {shlex.join(argv)}: exit {code}\n{captured.err}"
        assert "Traceback" not in captured.out + captured.err
    # the first run calibrated the model beside it and recorded; the replay used both
    assert (tmp_path / "hand.live.json").is_file() and (tmp_path / "run.mcap").is_file()
    run, replay = _commands(tmp_path / "run.jsonl"), _commands(tmp_path / "replay.jsonl")
    assert any(kind == "twist" for kind, _, _ in run)  # the gesture moved the robot
    assert replay == run  # "replayed with the same decisions"
