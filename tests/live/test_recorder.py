"""Recording a live run (McapRecorder through LiveLoop's hook, and vplnet live --record):
what a recording holds, read back with mcap_ros2's reader; a replay of it with the same
model gives the same decisions and commands; a SIGKILLed run leaves a file readable up to
its last chunk; a failing recorder stops the robot and fails the run; refused paths."""

import io
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
from PIL import Image

from vplnet.cli import main
from vplnet.data import (
    TruncatedBagWarning,
    Window,
    decode_image_message,
    read_bag_frames,
)
from vplnet.io import save_model
from vplnet.live import (
    RECORDING_TOPICS,
    ArraySource,
    Decider,
    JsonlRobot,
    LiveLoop,
    LiveLoopError,
    McapRecorder,
    MotionController,
)


def _messages(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [(c.topic, s.name, m) for s, c, _, m in reader.iter_decoded_messages(
            log_time_order=False)]


def _json(msgs, topic):
    return [json.loads(m.data) for t, _, m in msgs if t == topic]


def _frames(held_out, n_noise=3):
    rng = np.random.default_rng(4)
    noise = [rng.integers(0, 256, (59, 81), dtype=np.uint8) for _ in range(2 * n_noise)]
    return (noise[:n_noise] + held_out["gesture:left"][:6] + noise[n_noise:]
            + held_out["gesture:away"][:5])


def _run(trained, source, *, recorder=None, **kw):
    buf = io.StringIO()
    decisions = []
    dec = Decider(trained["model"], calibration=trained["calibration"], deadman_s=5.0)
    with JsonlRobot(stream=buf) as robot:
        loop = LiveLoop(Window(), source, robot, dec, MotionController(speed=0.02),
                        recorder=recorder, on_frame=lambda lp, f, d: decisions.append(d), **kw)
        if recorder is not None:
            with recorder:
                loop.run()
        else:
            loop.run()
    return loop, decisions, [json.loads(x) for x in buf.getvalue().splitlines()]


def test_a_recording_holds_config_frames_windows_decisions_commands_and_status(
        tmp_path, trained, held_out):
    path = tmp_path / "run.mcap"
    frames = _frames(held_out)
    loop, decisions, lines = _run(trained, ArraySource(frames),
                                  recorder=McapRecorder(path, config={"model_sha256": "ab"}))
    msgs = _messages(path)
    types = {t: ty for t, ty, _ in msgs}
    # every topic with its ROS 2 type (no grasp in this run)
    assert types == {t: ty for t, ty in RECORDING_TOPICS.items() if t != "/vplnet/grasp"}
    assert msgs[0][0] == "/vplnet/config"
    (config,) = _json(msgs, "/vplnet/config")
    assert config["format"] == "vplnet-live-recording" and config["version"] == 1
    assert config["model_sha256"] == "ab" and config["image_format"] == "png"
    assert config["calibration"]["distance_threshold"] == \
        trained["calibration"].distance_threshold
    assert config["model_key"] == trained["calibration"].model_key
    # the margin the decider used: the calibration's (issue 21), not a constant
    calibrated = Decider(trained["model"], calibration=trained["calibration"])
    assert config["margin_threshold"] == calibrated.margin_threshold
    assert (config["k"], config["n"]) == (3, 5)
    assert config["window"] == Window().to_dict() and config["source"] == "recorded frames"
    # frames: PNG, exact; windows: 32FC1, exactly the model's input
    imgs = [m for t, _, m in msgs if t == "/vplnet/camera/compressed"]
    wins = [m for t, _, m in msgs if t == "/vplnet/window"]
    assert len(imgs) == len(wins) == len(frames)
    stamps = []
    for f, im, w in zip(frames, imgs, wins):
        got = decode_image_message(im)
        np.testing.assert_array_equal(got.image, f)
        assert im.format == "png" and w.encoding == "32FC1" and (w.height, w.width) == (59, 81)
        np.testing.assert_array_equal(np.frombuffer(bytes(w.data), "<f4").reshape(59, 81),
                                      Window().apply(f))
        assert w.header.stamp.sec == im.header.stamp.sec
        stamps.append(got.stamp_ns)
    assert abs(stamps[0] - time.time_ns()) < 60e9  # on the epoch clock
    # decisions: one per frame, as the loop decided them
    rec = _json(msgs, "/vplnet/decision")
    assert [(r["index"], r["kind"], r["label"], r["recognised"], r["reason"], r["active"])
            for r in rec] == [(d.index, d.kind, d.label, d.recognised, d.reason, d.active)
                              for d in decisions]
    assert [r["stamp_ns"] for r in rec] == stamps
    assert all(r["margin"] == d.margin and r["phase"] == "guide" and r["age_ms"] is None
               for r, d in zip(rec, decisions))
    assert set(rec[0]["latency_ms"]) == {"preprocess", "classify", "command", "total"}
    # commands: every twist and stop the robot was sent by the loop, in order
    cmds = [m for t, _, m in msgs if t == "/vplnet/commands"]
    sent = [x for x in lines if x["type"] in ("twist", "stop")][:len(cmds)]
    assert [[c.twist.linear.x, c.twist.linear.y, c.twist.linear.z] for c in cmds] == \
        [x["linear"] for x in sent]
    assert all(c.header.frame_id == "tool" for c in cmds)
    assert len(cmds) == loop.stats.motion_commands + loop.stats.stops
    status = _json(msgs, "/vplnet/run_status")
    assert status[-1]["event"] == "end" and status[-1]["stats"]["frames"] == len(frames)


def test_jpeg_frames_at_a_quality(tmp_path, trained, held_out):
    path = tmp_path / "run.mcap"
    frames = held_out["gesture:left"][:3]
    _run(trained, ArraySource(frames),
         recorder=McapRecorder(path, image_format="jpeg", jpeg_quality=80,
                               record_window=False))
    msgs = _messages(path)
    imgs = [m for t, _, m in msgs if t == "/vplnet/camera/compressed"]
    assert [m.format for m in imgs] == ["jpeg"] * 3
    assert not [1 for t, _, _ in msgs if t == "/vplnet/window"]
    assert _json(msgs, "/vplnet/config")[0]["jpeg_quality"] == 80


@pytest.fixture
def files(tmp_path, trained, held_out):
    model = tmp_path / "hands.npz"
    save_model(trained["model"], model, window=Window())
    trained["calibration"].save(tmp_path / "hands.live.json")
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, f in enumerate(_frames(held_out)):
        Image.fromarray(f).save(folder / f"f{i:03d}.png")
    return {"model": model, "frames": folder, "root": tmp_path}


def _streams(path):
    """The decisions (without times) and the commands of a recording."""
    msgs = _messages(path)
    keep = ("index", "kind", "label", "stability", "margin", "distance", "error",
            "recognised", "reason", "active", "active_stability", "phase")
    decisions = [{k: r[k] for k in keep} for r in _json(msgs, "/vplnet/decision")]
    commands = [(m.twist.linear.x, m.twist.linear.y, m.twist.linear.z)
                for t, _, m in msgs if t == "/vplnet/commands"]
    return decisions, commands


def test_a_replay_gives_the_same_decisions_and_commands(files, capsys):
    run, replay = files["root"] / "run.mcap", files["root"] / "replay.mcap"
    a, b = files["root"] / "a.jsonl", files["root"] / "b.jsonl"
    argv = ["live", str(files["model"])]
    assert main([*argv, "--source", f"folder:{files['frames']}", "--robot", f"jsonl:{a}",
                 "--record", str(run)]) == 0, capsys.readouterr().err
    assert main([*argv, "--source", f"mcap:{run}", "--as-fast-as-possible", "--robot",
                 f"jsonl:{b}", "--record", str(replay)]) == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert f"bag {run} /vplnet/camera/compressed: all 17 frames shown" in err, err
    decisions, commands = _streams(run)
    assert len(decisions) == 17 and any(x != (0, 0, 0) for x in commands)
    assert _streams(replay) == (decisions, commands)
    lines = [[(x["type"], x["linear"]) for x in map(json.loads, p.read_text().splitlines())]
             for p in (a, b)]
    assert lines[0] == lines[1]


def test_recording_paths_are_checked(files, tmp_path, trained, held_out, capsys):
    run = tmp_path / "run.mcap"
    run.write_bytes(b"old")
    with pytest.raises(FileExistsError, match=r"path='.*run.mcap' exists; choose a new file "
                                              r"or pass overwrite=True"):
        McapRecorder(run)
    _run(trained, ArraySource(held_out["gesture:left"][:2]),
         recorder=McapRecorder(run, overwrite=True))
    assert run.read_bytes()[:8] == b"\x89MCAP0\r\n"
    with pytest.raises(ValueError, match="is MODEL"):
        McapRecorder(files["model"], overwrite=True, inputs=[("MODEL", files["model"])])
    with pytest.raises(ValueError, match="image_format='gif'"):
        McapRecorder(tmp_path / "x.mcap", image_format="gif")
    argv = ["live", str(files["model"]), "--source", f"folder:{files['frames']}"]
    cases = [(["--record", str(run)], "exists; choose a new file or add --record-overwrite"),
             (["--record", str(files["model"]), "--record-overwrite"], "is MODEL"),
             (["--record", str(files["frames"] / "f000.png"), "--record-overwrite"],
              "is a frame of --source"),
             (["--record-jpeg", "80"], "need --record RUN.mcap"),
             (["--record", str(tmp_path / "r.mcap"), "--record-jpeg", "99"], "1 to 95")]
    for extra, message in cases:
        rc = main([*argv, *extra])
        err = capsys.readouterr().err
        assert rc == 2 and message in err and "Traceback" not in err, (extra, err)
    # the bag a run replays is an input too
    rc = main(["live", str(files["model"]), "--source", f"mcap:{run}", "--record", str(run),
               "--record-overwrite"])
    err = capsys.readouterr().err
    assert rc == 2 and "is --source" in err, err


class _Failing(McapRecorder):
    def __init__(self, *a, fail_at, **kw):
        super().__init__(*a, **kw)
        self.fail_at = fail_at

    def decision(self, decision, phase="", age_ns=None):
        if decision.index == self.fail_at:
            raise OSError(28, "No space left on device")
        super().decision(decision, phase, age_ns)


def test_a_failing_recorder_stops_the_robot_and_fails_the_run(tmp_path, trained, held_out):
    frames = held_out["gesture:left"][:1] * 40
    rec = _Failing(tmp_path / "run.mcap", fail_at=10)
    buf = io.StringIO()
    dec = Decider(trained["model"], calibration=trained["calibration"], deadman_s=5.0)
    with JsonlRobot(stream=buf) as robot:
        loop = LiveLoop(Window(), ArraySource(frames), robot, dec, MotionController(),
                        recorder=rec)
        with rec:
            with pytest.raises(LiveLoopError, match=r"^the recorder failed \(OSError: \[Errno "
                                                    r"28\] No space left on device\); robot "
                                                    r"stopped$"):
                loop.run()
    types = [json.loads(x)["type"] for x in buf.getvalue().splitlines()]
    # moving until frame 10's decision could not be recorded; stops only from then on
    assert types[:9] == ["twist"] * 9 and set(types[9:]) == {"stop"}, types
    assert loop.stats.frames == 11
    # what was recorded before the failure is a readable bag
    got = list(read_bag_frames(tmp_path / "run.mcap", "/vplnet/camera/compressed"))
    assert len(got) == 11


def test_a_failing_recorder_in_the_command_line_is_one_line(files, monkeypatch, capsys):
    def fail(self, decision, phase="", age_ns=None):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(McapRecorder, "decision", fail)
    out = files["root"] / "cmds.jsonl"
    rc = main(["live", str(files["model"]), "--source", f"folder:{files['frames']}",
               "--robot", f"jsonl:{out}", "--record", str(files["root"] / "run.mcap")])
    err = capsys.readouterr().err
    # the note when it failed, then the run's one error line
    assert rc == 1 and err.strip().splitlines()[-1] == (
        "vplnet live: error: the recorder failed (OSError: [Errno 28] No space left on "
        "device); robot stopped") and "Traceback" not in err, err
    assert {json.loads(x)["type"] for x in out.read_text().splitlines()} == {"stop"}


def test_a_sigkilled_run_leaves_a_bag_readable_to_its_last_chunk(tmp_path, trained, held_out):
    model = tmp_path / "hands.npz"
    save_model(trained["model"], model, window=Window())
    trained["calibration"].save(tmp_path / "hands.live.json")
    right = tmp_path / "right.png"
    frame = held_out["gesture:right"][0]
    Image.fromarray(frame).save(right)
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(3000):
        os.symlink(right, folder / f"f{i:05d}.png")
    run = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "vplnet", "live", str(model), "--source",
                             f"folder:{folder}", "--robot", "jsonl:" + str(tmp_path / "c.jsonl"),
                             "--record", str(run)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and proc.poll() is None:
            if run.exists() and run.stat().st_size > 600_000:  # a few chunks written
                break
            time.sleep(0.02)
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    size = run.stat().st_size
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frames = list(read_bag_frames(run, "/vplnet/camera/compressed"))
    assert any(issubclass(w.category, TruncatedBagWarning) for w in caught)
    assert 10 < len(frames) < 3000, (len(frames), size)
    assert all(np.array_equal(f.image, frame) for f in frames)


def test_a_recorder_that_fails_at_the_start_opens_no_source(tmp_path, trained, held_out):
    class Broken(McapRecorder):
        def start(self, config):
            raise OSError("read-only file system")

    opened = []

    class Watched(ArraySource):
        def _open(self):
            opened.append(True)
            super()._open()

    rec = Broken(tmp_path / "run.mcap")
    buf = io.StringIO()
    dec = Decider(trained["model"], calibration=trained["calibration"])
    with JsonlRobot(stream=buf) as robot:
        loop = LiveLoop(Window(), Watched(held_out["gesture:left"][:5]), robot, dec,
                        MotionController(), recorder=rec)
        with rec, pytest.raises(LiveLoopError, match=r"^the recorder failed \(OSError: "
                                                     r"read-only file system\); robot stopped"):
            loop.run()
    assert not opened and loop.stats.frames == 0
    assert {json.loads(x)["type"] for x in buf.getvalue().splitlines()} == {"stop"}


def test_malformed_frames_are_recorded_where_they_are_images(tmp_path, trained, held_out):
    left = held_out["gesture:left"]
    frames = [left[0], np.zeros((10, 10), np.uint8), "not a frame", np.zeros((4, 4, 2)),
              left[1]]
    rec = McapRecorder(tmp_path / "run.mcap")
    loop, _, _ = _run(trained, ArraySource(frames), recorder=rec)
    assert loop.stats.malformed == 3 and rec.skipped == 2
    msgs = _messages(tmp_path / "run.mcap")
    imgs = [decode_image_message(m).image for t, _, m in msgs
            if t == "/vplnet/camera/compressed"]
    assert [i.shape for i in imgs] == [(59, 81), (10, 10), (59, 81)]
    rec_d = _json(msgs, "/vplnet/decision")
    assert [r["reason"] for r in rec_d][1:4] == ["malformed frame"] * 3
    assert rec_d[1]["distance"] is None  # NaN as null


class _SimClockSource(ArraySource):
    """Frames on a clock of their own that begins at 0 in every run (as the simulator's)."""

    def _timestamp(self):
        return self.frames_read * 33_000_000


def test_runs_into_one_recording_keep_its_stamps_increasing(tmp_path, trained, held_out):
    # the approach scenario runs one loop per episode into one recording: the
    # configuration once, a "run" event per later run, and stamps that go on
    path = tmp_path / "runs.mcap"
    rec = McapRecorder(path)
    frames = held_out["gesture:left"][:6]
    dec = Decider(trained["model"], calibration=trained["calibration"], deadman_s=5.0)
    with rec, JsonlRobot(stream=io.StringIO()) as robot:
        for _ in range(3):
            LiveLoop(Window(), _SimClockSource(frames), robot, dec,
                     MotionController(speed=0.02), recorder=rec).run()
    msgs = _messages(path)
    assert len(_json(msgs, "/vplnet/config")) == 1
    runs = [e for e in _json(msgs, "/vplnet/run_status") if e["event"] == "run"]
    assert [e["run"] for e in runs] == [2, 3] and all("config" not in e for e in runs)
    assert sum(e["event"] == "end" for e in _json(msgs, "/vplnet/run_status")) == 3
    stamps = [decode_image_message(m).stamp_ns for t, _, m in msgs
              if t == "/vplnet/camera/compressed"]
    assert len(stamps) == 18 and all(b > a for a, b in itertools.pairwise(stamps))
    # within a run, the gaps are the source's own (33 ms)
    assert all(b - a == 33_000_000 for a, b in itertools.pairwise(stamps[:6]))
    assert rec.runs == 3


class _FailingWriter(McapRecorder):
    """A recorder whose writer thread fails at the n-th frame it encodes."""

    def __init__(self, *a, fail_at, **kw):
        super().__init__(*a, **kw)
        self.fail_at, self.encoded = fail_at, 0

    def _encode_frame(self, image, stamp):
        self.encoded += 1
        if self.encoded == self.fail_at:
            raise OSError(28, "No space left on device")
        return super()._encode_frame(image, stamp)


def test_a_failing_writer_thread_stops_the_robot_and_fails_the_run(tmp_path, trained,
                                                                   held_out):
    frames = held_out["gesture:left"][:1] * 200
    rec = _FailingWriter(tmp_path / "run.mcap", fail_at=10)
    buf = io.StringIO()
    dec = Decider(trained["model"], calibration=trained["calibration"], deadman_s=5.0)
    with JsonlRobot(stream=buf) as robot:
        loop = LiveLoop(Window(), ArraySource(frames), robot, dec, MotionController(),
                        recorder=rec)
        with rec, pytest.raises(LiveLoopError, match=r"vplnet-recorder.*No space left on "
                                                     r"device\)+; robot stopped$"):
            loop.run()
    types = [json.loads(x)["type"] for x in buf.getvalue().splitlines()]
    # the loop ended soon after the writer failed, and from then on only stops were sent
    assert loop.stats.frames < 200 and types[-1] == "stop"
    first_stop = types.index("stop")
    assert set(types[first_stop:]) == {"stop"}
    # what the writer wrote before it failed reads back
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncatedBagWarning)
        assert len(list(read_bag_frames(tmp_path / "run.mcap", "/vplnet/camera/compressed"))) \
            == 9


def test_a_writer_that_falls_behind_holds_the_loop_up_and_misses_nothing(tmp_path, trained,
                                                                        held_out):
    class Slow(McapRecorder):
        def _encode_frame(self, image, stamp):
            time.sleep(0.01)
            return super()._encode_frame(image, stamp)

    frames = held_out["gesture:left"][:6] * 5
    rec = Slow(tmp_path / "run.mcap", queue_size=2)
    loop, _, _ = _run(trained, ArraySource(frames), recorder=rec)
    assert rec.stalls > 0 and rec.stalled_s > 0
    assert rec.messages["/vplnet/camera/compressed"] == len(frames) == loop.stats.frames
    got = list(read_bag_frames(tmp_path / "run.mcap", "/vplnet/camera/compressed"))
    assert all(np.array_equal(g.image, f) for g, f in zip(got, frames)) and len(got) == 30


# -- split recordings (issue 25) -------------------------------------------------------------
def _bag_frames(path):
    with warnings.catch_warnings():
        warnings.simplefilter("error", TruncatedBagWarning)  # every file is complete
        return list(read_bag_frames(path, "/vplnet/camera/compressed"))


def test_a_split_recording_replays_frame_for_frame_like_an_unsplit_one(files, capsys):
    from vplnet.live._rosbag2 import bag_files

    root = files["root"]
    argv = ["live", str(files["model"]), "--source", f"folder:{files['frames']}"]
    whole, split = root / "whole.mcap", root / "split"
    assert main([*argv, "--robot", f"jsonl:{root / 'a.jsonl'}", "--record", str(whole)]) == 0
    assert main([*argv, "--robot", f"jsonl:{root / 'b.jsonl'}", "--record", str(split),
                 "--record-max-size", "60K"]) == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    parts = bag_files(split)
    assert [p.name for p in parts] == [f"split_{i}.mcap" for i in range(len(parts))]
    assert len(parts) >= 4 and f"recorded to {split}/ ({len(parts)} files and metadata.yaml" \
        in err
    assert all(p.stat().st_size <= 60_000 for p in parts)
    # each file reads alone, starts with the run's configuration, and together they are the
    # unsplit recording's frames, windows and decisions, in order
    one = _bag_frames(whole)
    assert [len(_bag_frames(p)) for p in parts] and \
        sum(len(_bag_frames(p)) for p in parts) == len(one) == 17
    got = [f for p in parts for f in _bag_frames(p)]
    assert all(np.array_equal(a.image, b.image) for a, b in zip(got, one))
    msgs = [_messages(p) for p in parts]
    assert all(m[0][0] == "/vplnet/config" for m in msgs)
    assert [d["index"] for m in msgs for d in _json(m, "/vplnet/decision")] == list(range(17))
    meta = (split / "metadata.yaml").read_text()
    assert "storage_identifier: mcap" in meta and "relative_file_paths:" in meta
    assert meta.count("- path: ") == len(parts)
    # replayed through --source mcap:FOLDER: the same frames, decisions and commands as a
    # replay of the unsplit file
    for name, src in (("r1", whole), ("r2", split)):
        assert main(["live", str(files["model"]), "--source", f"mcap:{src}",
                     "--as-fast-as-possible", "--robot", f"jsonl:{root / (name + '.jsonl')}",
                     "--record", str(root / f"{name}.mcap")]) == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert f"bag {split} /vplnet/camera/compressed: all 17 frames shown ({len(parts)} files)" \
        in err, err
    assert _streams(root / "r1.mcap") == _streams(root / "r2.mcap") == _streams(whole)
    r1, r2 = _bag_frames(root / "r1.mcap"), _bag_frames(root / "r2.mcap")
    assert len(r1) == len(r2) == 17 and all(np.array_equal(a.image, b.image)
                                            for a, b in zip(r1, r2))
    lines = [(root / f"{n}.jsonl").read_text().splitlines() for n in ("r1", "r2")]
    strip = [[{k: v for k, v in json.loads(x).items() if k not in ("t", "seq", "dt")}
              for x in ls] for ls in lines]  # (dt: the two recorded runs' own frame gaps)
    assert strip[0] == strip[1] and len(strip[0]) > 5


def test_a_recording_splits_by_duration(tmp_path, trained, held_out):
    frames = held_out["gesture:left"][:1] * 24
    rec = McapRecorder(tmp_path / "run", max_duration_s=0.1)
    dec = Decider(trained["model"], calibration=trained["calibration"], deadman_s=5.0)
    with JsonlRobot(stream=io.StringIO()) as robot, rec:
        LiveLoop(Window(), ArraySource(frames), robot, dec, MotionController(), recorder=rec,
                 on_frame=lambda lp, f, d: time.sleep(0.02)).run()
    assert 3 <= len(rec.files) <= 8, rec.files
    spans = []
    for p in rec.files:
        got = _bag_frames(p)
        stamps = [f.stamp_ns for f in got]
        spans.append((stamps[-1] - stamps[0]) / 1e9)
    assert sum(len(_bag_frames(p)) for p in rec.files) == 24
    assert max(spans) < 0.1 + 0.06  # a file spans 0.1 s, give or take a frame's time


def test_a_low_disk_stops_the_recording_not_the_run(tmp_path, trained, held_out, monkeypatch):
    from vplnet.live import _recorder

    real = shutil.disk_usage
    calls = {"n": 0}

    def disk_usage(path):
        calls["n"] += 1
        u = real(path)
        # plenty at the start, then the disk fills up under the margin
        free = 10**12 if calls["n"] <= 3 else 50 * 10**6
        return type(u)(u.total, u.total - free, free)

    monkeypatch.setattr(_recorder.shutil, "disk_usage", disk_usage)
    frames = held_out["gesture:left"][:6] * 20
    said = []
    rec = McapRecorder(tmp_path / "run.mcap", chunk_bytes=20_000, log=said.append)
    loop, decisions, lines = _run(trained, ArraySource(frames), recorder=rec)
    assert loop.stats.frames == len(frames) == len(decisions)  # the run went on
    assert loop.stats.end_reason == "recorded frames ended after 120 frames"
    assert lines[-1]["type"] == "stop"
    assert said == [rec.stopped] and said[0].startswith("recording stopped: 50.0 MB free on "
                                                         f"the disk of {tmp_path / 'run.mcap'}")
    assert "under the 100.0 MB margin" in said[0] and "the run goes on unrecorded" in said[0]
    got = _bag_frames(tmp_path / "run.mcap")  # complete (its footer written), read alone
    assert 0 < len(got) < len(frames)
    status = _json(_messages(tmp_path / "run.mcap"), "/vplnet/run_status")
    assert status[-1]["event"] == "recording stopped" and status[-1]["free_bytes"] == 50 * 10**6


def test_a_disk_already_low_refuses_to_start(files, monkeypatch, capsys):
    from vplnet.live import _recorder

    monkeypatch.setattr(_recorder.shutil, "disk_usage",
                        lambda p: shutil._ntuple_diskusage(10**9, 10**9 - 5, 5))
    run = files["root"] / "run.mcap"
    assert main(["live", str(files["model"]), "--source", f"folder:{files['frames']}",
                 "--robot", f"jsonl:{files['root'] / 'a.jsonl'}", "--record", str(run),
                 "--record-min-free", "1G"]) == 1
    err = capsys.readouterr().err
    assert f"recorder {run}: 0.0 MB free on its disk, under the 1,000.0 MB margin" in err
    assert not run.exists()


@pytest.mark.parametrize(("extra", "message"), [
    (["--record-max-size", "1M"], ("--record-max-size / --record-max-duration / "
                                   "--record-min-free need --record")),
    (["--record", "{root}/r.mcap", "--record-max-size", "1M"],
     "a split recording is a rosbag2 folder; name the folder (--record {root}/r: r_0.mcap"),
    (["--record", "{root}/r", "--record-max-duration", "10", "--record-overwrite"],
     "--record-overwrite with --record-max-size / --record-max-duration"),
    (["--record", "{root}/frames", "--record-max-size", "1M"],
     "--record {root}/frames exists; a split recording is written into a new folder"),
    (["--record", "{root}/r", "--record-max-size", "5Q"],
     "'5Q' is not a size; expected bytes, e.g. 500000000, 500M, 2G or 512MiB"),
    (["--record", "{root}/r", "--record-max-duration", "-3"],
     "'-3' is not a positive number of seconds"),
])
def test_split_options_are_checked(files, capsys, extra, message):
    root = str(files["root"])
    argv = ["live", str(files["model"]), "--source", f"folder:{files['frames']}",
            *[x.format(root=root) for x in extra]]
    assert main(argv) == 2
    assert message.format(root=root) in capsys.readouterr().err
    assert not (files["root"] / "r").exists()


def test_the_order_of_a_rosbag2_folder(tmp_path):
    from vplnet.live._rosbag2 import bag_files

    for i in (0, 1, 2, 10, 11):
        (tmp_path / f"b_{i}.mcap").write_bytes(b"")
    assert [p.name for p in bag_files(tmp_path)] == [f"b_{i}.mcap" for i in (0, 1, 2, 10, 11)]
    (tmp_path / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 5\n  relative_file_paths:\n"
        "    - b_2.mcap\n    - 'b_0.mcap'\n    - \"b_1.mcap\"\n  files:\n    - path: b_2.mcap\n")
    assert [p.name for p in bag_files(tmp_path)] == ["b_2.mcap", "b_0.mcap", "b_1.mcap"]
    (tmp_path / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  relative_file_paths:\n    - ../b_0.mcap\n")
    with pytest.raises(ValueError, match=r"metadata.yaml lists '\.\./b_0\.mcap'; expected the "
                                         r"name of a file in the folder"):
        bag_files(tmp_path)
    (tmp_path / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  relative_file_paths:\n    - b_7.mcap\n")
    with pytest.raises(ValueError, match=r"lists b_7\.mcap, which is not a file in the folder"):
        bag_files(tmp_path)
