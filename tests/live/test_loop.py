"""Sources and the loop: video and folder sources, malformed frames, commands, grasps, Ctrl-C."""

import io
import json

import numpy as np
import pytest

from fake_clock import ClockedLines, ClockSource, FakeClock
from vplnet.data import Window
from vplnet.live import (ArraySource, Decider, FolderSource, GraspConfig, JsonlRobot, LiveLoop,
                         LiveLoopError, MotionController, StabilityPolicy, VideoSource,
                         open_source)


def _loop(trained, frames, buf, **kw):
    dec = Decider(trained["model"], calibration=trained["calibration"], k=3, n=5,
                  deadman_s=kw.pop("deadman_s", 5.0))
    robot = JsonlRobot(stream=buf)
    clock = kw.get("clock")
    source = ArraySource(frames) if clock is None else ClockSource(frames, clock)
    with robot:
        loop = LiveLoop(Window(), source, robot, dec, MotionController(speed=0.02), **kw)
        stats = loop.run()
    return loop, stats, [json.loads(x) for x in buf.getvalue().splitlines()]


def test_video_source_ends_cleanly(tmp_path):
    cv2 = pytest.importorskip("cv2")
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    rng = np.random.default_rng(0)
    for i in range(7):
        frame = np.zeros((48, 64, 3), np.uint8)
        frame[:, :, 2] = 200  # red in BGR
        frame[10:20, 5 * i:5 * i + 10] = rng.integers(0, 255, 3)
        writer.write(frame)
    writer.release()
    with VideoSource(path) as src:
        frames = list(src)
    assert len(frames) == 7 and src.end_reason == f"video {path} ended after 7 frames"
    assert frames[0].image.shape == (48, 64, 3) and frames[0].image.dtype == np.uint8
    assert frames[0].image[40, 40, 0] > 180 and frames[0].image[40, 40, 2] < 60  # BGR -> RGB
    assert [f.index for f in frames] == list(range(7))
    assert all(b.t_ns >= a.t_ns for a, b in zip(frames, frames[1:]))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        VideoSource(tmp_path / "missing.avi")
    with pytest.raises(ValueError, match="camera:INDEX, video:PATH"):
        open_source("webcam")


def test_a_bad_source_spec_names_the_parameter():
    with pytest.raises(ValueError, match=r"^spec='webcam' is not known; expected "
                                         r"camera:INDEX, video:PATH, folder:PATH, "
                                         r"ros:ws://HOST:PORT/TOPIC, mcap:FILE, "
                                         r"mcap:FILE:TOPIC or sim$"):
        open_source("webcam")
    with pytest.raises(ValueError, match=r"^spec='camera:x': camera index 'x' is not an "
                                         r"integer; write camera:0$"):
        open_source("camera:x")


def test_folder_source_reads_as_the_image_sets_do(lsa16_dir):
    from PIL import Image

    files = sorted((lsa16_dir / "images").iterdir())[:5] if (lsa16_dir / "images").is_dir() \
        else None
    if not files:
        pytest.skip("lsa16 has no images/ folder")
    src = FolderSource(files[0].parent)
    w = Window()
    with src:
        got = [w.apply(f.image) for _, f in zip(range(5), src)]
    for f, g in zip(sorted(src.files)[:5], got):
        with Image.open(f) as im:
            expect = w.apply(im.convert("L"))
        np.testing.assert_array_equal(g, expect)


def test_gestures_become_commands_and_nothing_means_no_motion(trained, held_out):
    left, away = held_out["gesture:left"], held_out["gesture:away"]
    rng = np.random.default_rng(3)
    noise = [rng.integers(0, 256, (59, 81), dtype=np.uint8) for _ in range(6)]
    frames = noise[:3] + left[:6] + noise[3:6] + away[:5]
    buf = io.StringIO()
    loop, stats, lines = _loop(trained, frames, buf)
    kinds = [(x["type"], tuple(x["linear"])) for x in lines]
    moving = [k for k in kinds if k[0] == "twist"]
    # left needs 3 of 5 frames: frames 3-5 vote, motion from frame 5 to 8 (4 twists +y);
    # then 3 nothing-frames -> one stop; away from its third frame on (3 twists +x)
    assert [v for _, v in moving] == [(0, 0.02, 0)] * 4 + [(0.02, 0, 0)] * 3
    assert kinds[:4] == [("twist", (0, 0.02, 0))] * 4 and kinds[4][0] == "stop"
    assert kinds[-1] == ("stop", (0, 0, 0))  # the end of the source stops the robot
    assert stats.rejected == 6 and stats.frames == len(frames)
    assert stats.end_reason == "recorded frames ended after 17 frames"
    assert len(stats.latency_ns["total"]) == 17


def test_max_frames_ends_the_run_naming_the_parameter(trained, held_out):
    buf = io.StringIO()
    _, stats, lines = _loop(trained, held_out["gesture:left"][:8], buf, max_frames=3)
    assert stats.frames == 3 and stats.end_reason == "max_frames=3 reached"
    assert lines[-1]["type"] == "stop"


def test_stats_to_dict_holds_every_figure_as_json():
    from collections import Counter

    from vplnet.live import LoopStats

    stats = LoopStats(frames=9, processed=7, malformed=2, rejected=3, motion_commands=4,
                      stops=2, dropped=1, grasps=2, regrasps=1, outcome="accept",
                      stabilities=["unstable", "stable"], objects=["cube", "cube"],
                      end_reason="max_frames=9 reached", interrupted=True, signal="SIGTERM",
                      latency_ns={"preprocess": [1_000_000, 3_000_000], "classify": [],
                                  "command": [2_000_000], "total": [4_000_000, 6_000_000]},
                      wall_s=3.0, gestures_commanded=Counter({"left": 3, "away": 1}))
    d = stats.to_dict()
    assert json.loads(json.dumps(d)) == json.loads(json.dumps(d))  # plain JSON values
    # every field of LoopStats, the latencies as median and p90 per stage, and fps
    fields = set(LoopStats.__dataclass_fields__) - {"latency_ns", "frame_age_ns", "latency",
                                                    "frame_age"}
    assert set(d) == fields | {"fps", "latency_ms_median", "latency_ms_p90",
                               "latency_ms_mean", "latency_ms_max",
                               "frame_age_ms_median", "frame_age_ms_p90"}
    assert {k: d[k] for k in fields - {"gestures_commanded"}} == \
        {k: getattr(stats, k) for k in fields - {"gestures_commanded"}}
    assert d["gestures_commanded"] == {"away": 1, "left": 3}
    assert type(d["gestures_commanded"]) is dict and d["fps"] == 3.0
    assert d["latency_ms_median"]["preprocess"] == 2.0 and d["latency_ms_median"]["total"] == 5.0
    assert d["latency_ms_p90"]["total"] == pytest.approx(5.8)
    assert np.isnan(d["latency_ms_median"]["classify"])
    assert d["latency_ms_mean"]["total"] == 5.0 and d["latency_ms_max"]["preprocess"] == 3.0
    assert np.isnan(d["latency_ms_max"]["classify"])
    # what vplnet live --stats-json wrote before to_dict existed: every key is still there
    assert {"frames", "processed", "malformed", "rejected", "motion_commands", "stops",
            "dropped", "grasps", "regrasps", "outcome", "stabilities", "end_reason",
            "interrupted", "signal", "wall_s", "fps", "latency_ms_median",
            "latency_ms_p90"} <= set(d)
    d["stabilities"].append("x")
    assert stats.stabilities == ["unstable", "stable"]  # a copy


def test_malformed_frames_are_skipped_and_counted(trained, held_out):
    left = held_out["gesture:left"]
    frames = [left[0], np.zeros((10, 10), np.uint8), left[1], "not a frame",
              left[2].astype(np.int64), np.full((59, 81), 2.0), left[3]]
    buf = io.StringIO()
    logs = []
    _, stats, lines = _loop(trained, frames, buf, log=logs.append)
    assert stats.malformed == 4 and stats.processed == 3 and stats.frames == 7
    assert sum("skipped" in m for m in logs) == 3  # the first three are logged
    assert "differs from the first frame's (59, 81)" in logs[0]
    # malformed frames vote "nothing": 3 lefts never come within 3 of 5 frames' agreement
    assert all(x["type"] == "stop" for x in lines)


def test_a_rectangle_outside_the_frames_ends_the_run_with_the_robot_stopped(trained,
                                                                          held_out):
    # the model's window cuts (100, 0, 81, 59) from frames of 81 x 59: no frame of the
    # source can fit it, so the run ends at the first one, naming both sizes
    left = held_out["gesture:left"]
    dec = Decider(trained["model"], calibration=trained["calibration"], k=3, n=5)
    buf = io.StringIO()
    with JsonlRobot(stream=buf) as robot:
        loop = LiveLoop(Window(rect=(100, 0, 81, 59)), ArraySource(list(left[:5])), robot,
                        dec, MotionController(speed=0.02))
        with pytest.raises(LiveLoopError, match=r"the model's window does not fit the "
                           r"frames of .* \(81 x 59 pixels\): rect=\(100, 0, 81, 59\)"):
            loop.run()
    lines = [json.loads(x) for x in buf.getvalue().splitlines()]
    assert lines and all(x["type"] == "stop" for x in lines)
    assert loop.stats.frames == 1 and loop.stats.processed == 0


def test_object_is_grasped_judged_and_regrasped(trained, held_out):
    by = {}
    for f, o, s in held_out["stability"]:
        by.setdefault((o, s), []).append(f)
    obj = next(o for (o, s) in by if s == "unstable" and (o, "stable") in by)
    unstable, stable = by[(obj, "unstable")], by[(obj, "stable")]
    frames = [stable[0]] * 3 + [unstable[0]] * 5 + [stable[0]] * 5 + [stable[0]] * 2
    cfg = GraspConfig.from_dict({"default": {"descend": 0.05}})
    buf = io.StringIO()
    loop, stats, lines = _loop(trained, frames, buf, grasp_config=cfg, judge_frames=5,
                               stability_policy=StabilityPolicy(max_regrasps=2))
    types = [x["type"] for x in lines]
    assert types[:3] == ["grasp", "release", "grasp"] and set(types[3:]) == {"stop"}, types
    assert lines[0]["object"] == obj
    assert stats.stabilities == ["unstable", "stable"] and stats.regrasps == 1
    assert stats.outcome == "accept" and loop.phase == "hold"


def test_ctrl_c_stops_the_robot(trained, held_out):
    left = held_out["gesture:left"]

    def frames():
        yield from left[:5]
        raise KeyboardInterrupt

    buf = io.StringIO()
    _, stats, lines = _loop(trained, frames(), buf)
    assert stats.interrupted and stats.end_reason == "interrupted (Ctrl-C)"
    types = [x["type"] for x in lines]
    last_twist = max(i for i, t in enumerate(types) if t == "twist")
    assert last_twist >= 2 and types[last_twist + 1:] and set(types[last_twist + 1:]) == {"stop"}


def test_deadman_watchdog_stops_when_frames_stop_arriving(trained, held_out):
    # on a fake clock (frames 1/30 s apart): a hang shorter than the dead-man leaves the
    # motion alone, a longer one is stopped at the watchdog's first check past deadman_s
    left = held_out["gesture:left"]
    clock = FakeClock()
    deadman, period = 0.2, 0.2 / 4  # the watchdog checks every deadman_s / 4

    def frames():
        yield from left[:5]
        clock.sleep(0.15)  # the camera hangs, not for long
        yield from left[5:6]
        clock.sleep(0.6)  # the camera hangs
        yield from left[6:7]

    buf = ClockedLines(clock)
    logs = []
    _, stats, _ = _loop(trained, frames(), buf, deadman_s=deadman, clock=clock,
                        log=lambda m: logs.append((clock.monotonic(), m)))
    sent = buf.commands()
    types = [x["type"] for _, x in sent]
    # moving from frame 2 (3 of 5); the short hang: no stop, frame 5 moves on; the long
    # one: the watchdog stops the robot during the hang, before the next frame
    assert types[:5] == ["twist"] * 4 + ["stop"], types
    (t_moved, _), (t_stop, _) = sent[3], sent[4]
    assert deadman < t_stop - t_moved <= deadman + period + 1e-6, (t_moved, t_stop)
    dead = [(t, m) for t, m in logs if m.startswith("dead-man")]
    assert len(dead) == 1 and dead[0][0] == t_stop
    assert stats.frames == 7 and len(sent) > 5 and types[-1] == "stop"
    assert all(t > t_stop for t, _ in sent[5:])  # the last frame came after the stop


def test_deadman_watchdog_stops_on_the_real_clock(trained, held_out):
    """The safety path as it runs: real time, real sleeps, the real watchdog thread."""
    import time

    left = held_out["gesture:left"]

    def frames():
        yield from left[:5]
        time.sleep(0.6)  # the camera hangs
        yield from left[5:6]

    buf = io.StringIO()
    logs = []
    _, _, lines = _loop(trained, frames(), buf, deadman_s=0.2, log=logs.append)
    types = [x["type"] for x in lines]
    # moving after frame 3; the watchdog stops it during the hang, before the next frame
    assert types[:3] == ["twist", "twist", "twist"] and types[3] == "stop"
    assert any(m.startswith("dead-man") for m in logs)


def test_the_loop_feeds_the_view(trained, held_out):
    from vplnet.live import CentringSearch, LiveView

    left = held_out["gesture:left"]
    buf = io.StringIO()
    with LiveView() as view:
        _loop(trained, left[:4], buf, view=view,
              centring=CentringSearch(trained["model"], Window()), centring_every=1)
        s = view.state()
    assert s["n"] == 3 and s["label"] == "gesture: left" and s["rect"] == [0, 0, 81, 59]
    names = [c["name"] for c in s["channels"]]
    assert names == list(trained["model"].channel_names_)
    winners = [c["name"] for c in s["channels"] if c["winner"]]
    assert winners == ["gesture:left"]
    assert s["command"] == "v = (+0.000, +0.020, +0.000) m/s, tool frame"
    assert s["cue"]  # the centring search ran while nothing was active (the first frames)


def test_link_events_between_two_frames_are_bounded(trained):
    """A link that flaps while no frame comes (a stalled camera) keeps the last 64 changes,
    the latest last: the loop's memory does not grow with the flapping (issue 25)."""
    robot = JsonlRobot(stream=io.StringIO())
    loop = LiveLoop(Window(), ArraySource([]), robot, Decider(trained["model"]),
                    MotionController())
    for i in range(10_001):
        robot._notify(i % 2 == 1)
    assert len(loop._link_events) == 64 and loop._link_events[-1] is False
