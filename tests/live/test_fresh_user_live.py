"""A fresh user's rough edges in the live loop (issue 20, item 4): a missing camera is
vplnet's one line (no OpenCV ``[ WARN ...]`` lines before it); the loop's summary counts the
stops the robot was sent, the stop on exit included, in words with the right plural; the
scenario counts an episode as having identified its part only when every judged grasp named
the part on the table."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from vplnet.cli import main
from vplnet.data import Window
from vplnet.io import save_model


@pytest.fixture(scope="module")
def calibrated_model(tmp_path_factory, trained):
    """The synthetic set's model with its calibration beside it (hands.live.json)."""
    root = tmp_path_factory.mktemp("fresh")
    path = root / "hands.npz"
    save_model(trained["model"], path, window=Window())
    trained["calibration"].save(root / "hands.live.json")
    return path


# -- a missing camera: one line on stderr, OpenCV's own logging silenced ------------------


def _no_camera(index):
    """Whether OpenCV sees no camera ``index`` here (the tests need one that is absent)."""
    from vplnet.live import CameraSource

    try:
        with CameraSource(index):
            return False
    except OSError:
        return True


def test_a_missing_camera_is_one_line_of_vplnet_and_no_opencv_warning(calibrated_model,
                                                                      tmp_path):
    pytest.importorskip("cv2")
    if not _no_camera(99):
        pytest.skip("this machine has a camera 99")
    robot = tmp_path / "robot.jsonl"
    r = subprocess.run(
        [sys.executable, "-m", "vplnet", "live", str(calibrated_model), "--source",
         "camera:99", "--robot", f"jsonl:{robot}"],
        check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert "[ WARN" not in r.stderr and "VIDEOIO" not in r.stderr, r.stderr
    assert r.stderr.splitlines() == ["vplnet live: error: cannot open camera 99"], r.stderr
    assert "stop" in robot.read_text()  # the robot is still stopped on this exit


def test_collect_from_a_missing_camera_is_one_line_before_any_view(tmp_path):
    pytest.importorskip("cv2")
    if not _no_camera(99):
        pytest.skip("this machine has a camera 99")
    out = tmp_path / "SET"
    r = subprocess.run(
        [sys.executable, "-m", "vplnet", "collect", "--source", "camera:99", "--out",
         str(out), "--classes", "gesture:left", "--port", "0"],
        check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    # no "collecting into", no view URL or token: the run never started
    assert r.stderr.splitlines() == [
        "vplnet collect: error: --source camera:99: cannot open camera 99"], r.stderr


def test_opening_a_missing_camera_restores_opencvs_log_level():
    cv2 = pytest.importorskip("cv2")
    from vplnet.live import CameraSource

    log = cv2.utils.logging
    before = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_INFO)  # a level of the user's own, not the default
    try:
        with pytest.raises(OSError, match="cannot open camera 98"), CameraSource(98):
            pass
        assert log.getLogLevel() == log.LOG_LEVEL_INFO
    finally:
        log.setLogLevel(before)


# -- the loop's summary: the stops the robot was sent, in words ---------------------------


def test_the_summary_counts_every_stop_in_the_robots_jsonl(calibrated_model, held_out,
                                                           tmp_path, capsys):
    frames = tmp_path / "frames"
    frames.mkdir()
    rng = np.random.default_rng(3)
    seq = ([rng.integers(0, 256, (59, 81), dtype=np.uint8)] + held_out["gesture:left"][:5]
           + [rng.integers(0, 256, (59, 81), dtype=np.uint8) for _ in range(2)])
    for i, f in enumerate(seq):
        Image.fromarray(f).save(frames / f"f{i:02d}.png")
    robot = tmp_path / "robot.jsonl"
    stats_json = tmp_path / "stats.json"
    assert main(["live", str(calibrated_model), "--source", f"folder:{frames}", "--robot",
                 f"jsonl:{robot}", "--stats-json", str(stats_json)]) == 0
    err = capsys.readouterr().err
    sent = [json.loads(line)["type"] for line in robot.read_text().splitlines()]
    stops, twists = sent.count("stop"), sent.count("twist")
    assert twists >= 1 and stops >= 2  # a motion, its stop, and the stop on exit
    assert sent[-2:] == ["stop", "stop"]  # the loop's last stop, then the robot's own
    (summary,) = [line for line in err.splitlines() if " frames/s; " in line]
    assert f"; {twists} motion command{'s' * (twists != 1)}, {stops} stops, 0 dropped; " \
        in summary, summary
    assert summary.startswith(f"vplnet live: {len(seq)} frames (")
    s = json.loads(stats_json.read_text())
    assert s["stops"] == stops and s["motion_commands"] == twists and s["dropped"] == 0


def test_the_summary_says_1_stop_and_2_stops():
    from vplnet.live import LoopStats

    one = LoopStats(frames=1, motion_commands=1, stops=1).summary()
    assert one.startswith("1 frame (0 malformed, 0 rejected) in ")
    assert "; 1 motion command, 1 stop, 0 dropped; " in one
    stats = LoopStats(frames=2, stops=1)
    stats.count_exit_stop()
    assert "; 0 motion commands, 2 stops, 0 dropped; " in stats.summary()
    stats.count_exit_stop(dropped=True)  # the link was down as the robot closed
    assert stats.stops == 3 and stats.dropped == 1
    assert "; 0 motion commands, 3 stops, 1 dropped; " in stats.summary()


# -- the scenario's identification rate: every judged grasp against the true part -------


class _FakeScene:
    """The scene as run_approach uses it, without MuJoCo: it remembers the part placed."""

    def __init__(self, *size):
        self.object, self.base = None, (0.0, 0.0, 0.0, 0.0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def reset(self):
        self.object = None

    def place_object(self, name, x, y, yaw):
        self.object = name

    def set_base(self, x, y, z, yaw=0.0):
        self.base = (x, y, z, yaw)


def _fake_loop(identified):
    """A LiveLoop stand-in whose episode ``k`` identifies ``identified[k](true part)``."""
    from vplnet.live import LoopStats

    episodes = iter(identified)

    class FakeLoop:
        def __init__(self, window, source, robot, decider, controller, **kwargs):
            self.source, self.robot = source, robot
            self.phase, self._moving = "guide", False
            self.stats = LoopStats()

        def run(self):
            part = self.source.scene.object
            objects = next(episodes)(part)
            self.stats.objects = list(objects)
            self.stats.stabilities = ["stable"] * len(objects)
            self.stats.grasps, self.stats.regrasps = len(objects), max(len(objects) - 1, 0)
            self.stats.outcome = "accept" if objects else None
            self.stats.end_reason = "the scenario ended"
            self.robot.stop()
            return self.stats

    return FakeLoop


def test_the_scenario_counts_an_episode_identified_only_when_every_grasp_named_the_part(
        monkeypatch, trained):
    pytest.importorskip("vplnet.sim")
    from vplnet.live import _scenario

    def other(part):
        return "bar" if part != "bar" else "bolt"

    monkeypatch.setattr(_scenario, "HandCameraScene", _FakeScene)
    monkeypatch.setattr(_scenario, "LiveLoop", _fake_loop([
        lambda part: [part, other(part)],  # right first, wrong at the re-grasp: not identified
        lambda part: [part, part],  # identified
        lambda part: [other(part), part],  # wrong first: not identified
        lambda part: [],  # no grasp judged: not identified
    ]))
    report = _scenario.run_approach(trained["model"], Window(), trained["calibration"],
                                    episodes=4, seed=0)
    assert [e["identified"] == [e["object"]] * 2 for e in report.episodes] == \
        [False, True, False, False]
    assert [e["object_ok"] for e in report.episodes] == [False, True, False, False]
    s = report.summary()
    assert s["object_identified_rate"] == 0.25
    assert s["grasps_judged"] == 6 and s["grasps_identified"] == 4
    (line,) = [x for x in report.text().splitlines() if "object identified" in x]
    assert re.search(r"object identified +25 % of episodes \(every judged grasp named the "
                     r"part; 4 of 6 grasps\)$", line), line


@pytest.mark.parametrize("identified, ok", [
    (["bolt"], True), (["bolt", "bolt"], True), (["bolt", "bar"], False),
    (["bar", "bolt"], False), (["bolt", ""], False), ([], False),
])
def test_part_identified_needs_every_judged_grasp_to_name_the_part(identified, ok):
    pytest.importorskip("vplnet.sim")
    from vplnet.live._scenario import part_identified

    assert part_identified("bolt", identified) is ok
