"""Every way a live run ends short of SIGKILL leaves a stop as the robot's last command.

Signals are sent to real ``vplnet live`` processes (``python -m vplnet live``) while the
robot is moving, for the JSON-lines robot and for ROS through the loopback rosbridge peer
(a real WebSocket server in this process); exceptions in the source, in the loop's view
update, in the view's server thread and in the dead-man watchdog are raised in-process
through the same command line.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from PIL import Image

from fake_clock import ClockedLines, ClockSource, FakeClock
from rosbridge_server import RosbridgeServer
from vplnet.cli import main
from vplnet.data import Window
from vplnet.io import save_model
from vplnet.live import ArraySource, Decider, JsonlRobot, LiveLoop, LiveView, MotionController
from vplnet.live._loop import LiveLoopError

N_FRAMES = 6000  # links to one "right" frame: seconds of motion, far more than a test needs


@pytest.fixture(scope="module")
def moving(tmp_path_factory, trained, held_out):
    """A model with its calibration and a folder of frames that all say "right"."""
    root = tmp_path_factory.mktemp("signals")
    model = root / "hands.npz"
    save_model(trained["model"], model, window=Window())
    trained["calibration"].save(root / "hands.live.json")
    right = root / "right.png"
    Image.fromarray(held_out["gesture:right"][0]).save(right)
    frames = root / "frames"
    frames.mkdir()
    for i in range(N_FRAMES):
        os.symlink(right, frames / f"f{i:05d}.png")
    return {"root": root, "model": model, "frames": frames}


def _live(moving, robot, *extra):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "vplnet", "live", str(moving["model"]), "--source",
         f"folder:{moving['frames']}", "--robot", robot, *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _wait(predicate, timeout, proc):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        if proc.poll() is not None:
            break
        time.sleep(0.01)
    return predicate()


def _finish(proc, timeout=30):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"vplnet live did not end after the signal: {err[-2000:]}")
    return proc.returncode, out, err


def _jsonl(path):
    if not path.exists():
        return []
    lines = path.read_text().splitlines()
    return [json.loads(x) for x in lines if x.endswith("}")]


SIGNALS = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP]


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_a_signal_stops_the_jsonl_robot(moving, tmp_path, signum):
    out = tmp_path / "cmds.jsonl"
    proc = _live(moving, f"jsonl:{out}")
    assert _wait(lambda: any(x["type"] == "twist" for x in _jsonl(out)), 60, proc), \
        proc.communicate()[1][-2000:]
    proc.send_signal(signum)
    rc, _, err = _finish(proc)
    lines = _jsonl(out)
    assert lines[-1]["type"] == "stop" and lines[-1]["linear"] == [0.0, 0.0, 0.0], lines[-3:]
    assert rc == 128 + signum, err
    name = signal.Signals(signum).name
    assert ("Ctrl-C" if signum == signal.SIGINT else name) in err and "robot stopped" in err
    assert "Traceback" not in err


def test_sigterm_stops_the_robot_on_stdout(moving):
    """The issue's own case: ``--robot jsonl`` (command lines on stdout)."""
    proc = _live(moving, "jsonl")
    first = proc.stdout.readline()
    assert json.loads(first)["type"] in ("stop", "twist")
    seen = [json.loads(first)]
    while seen[-1]["type"] != "twist":
        seen.append(json.loads(proc.stdout.readline()))
    proc.send_signal(signal.SIGTERM)
    rc, out, err = _finish(proc)
    lines = [json.loads(x) for x in out.splitlines() if x.endswith("}")]
    assert lines[-1]["type"] == "stop", lines[-3:]
    assert rc == 143 and "Traceback" not in err


def _ros_twists(srv):
    return [m["msg"]["twist"]["linear"] for _, m in srv.messages("publish", "/vplnet/cmd_vel")]


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_a_signal_stops_the_ros_robot_before_it_closes(moving, signum):
    with RosbridgeServer() as srv:
        proc = _live(moving, f"ros:{srv.url}")
        assert _wait(lambda: any(any(t.values()) for t in _ros_twists(srv)), 60, proc), \
            proc.communicate()[1][-2000:]
        proc.send_signal(signum)
        rc, _, err = _finish(proc)
        # the process is gone: whatever it published has arrived (it waits for the close)
        twists = _ros_twists(srv)
        assert twists[-1] == {"x": 0.0, "y": 0.0, "z": 0.0}, twists[-3:]
        assert any(any(t.values()) for t in twists)
        assert rc == 128 + signum, err
        assert "Traceback" not in err and "dropping connection" not in err


# -- exceptions, in-process through the command line ----------------------------------------
@pytest.fixture(params=["jsonl", "ros"])
def commands(request, tmp_path):
    """``(robot spec, motions())``: the robot for ``--robot`` and, after the run, the
    linear velocities it was sent, in order (the JSON lines, or what the rosbridge peer
    received)."""
    if request.param == "jsonl":
        out = tmp_path / "cmds.jsonl"
        yield f"jsonl:{out}", lambda: [x["linear"] for x in _jsonl(out)
                                       if x["type"] in ("twist", "stop")]
        return
    with RosbridgeServer() as srv:
        yield f"ros:{srv.url}", lambda: [[t["x"], t["y"], t["z"]] for t in _ros_twists(srv)]


def _argv(moving, robot, *extra):
    return ["live", str(moving["model"]), "--source", f"folder:{moving['frames']}",
            "--robot", robot, *extra]


def _moved_then_stopped(motions):
    assert any(any(v) for v in motions), "the robot never moved"
    assert motions[-1] == [0.0, 0.0, 0.0], motions[-3:]


def test_a_failing_source_stops_the_robot(moving, commands, monkeypatch, capsys):
    from vplnet.live import FolderSource

    read = FolderSource._read

    def failing(self):
        if self._i >= 20:
            raise OSError("the camera cable came loose")
        return read(self)

    monkeypatch.setattr(FolderSource, "_read", failing)
    robot, motions = commands
    rc = main(_argv(moving, robot))
    err = capsys.readouterr().err
    _moved_then_stopped(motions())
    assert rc == 1 and "the camera cable came loose" in err and "Traceback" not in err


def test_a_failing_view_update_stops_the_robot(moving, commands, monkeypatch, capsys):
    calls = {"n": 0}

    def update(self, image, loop, decision, **kwargs):
        calls["n"] += 1
        if calls["n"] > 20:
            raise RuntimeError("the view broke")

    monkeypatch.setattr(LiveView, "update", update)
    robot, motions = commands
    rc = main(_argv(moving, robot, "--view", "0"))
    err = capsys.readouterr().err
    _moved_then_stopped(motions())
    assert rc == 1 and "the view broke" in err and "Traceback" not in err


def test_a_dying_view_server_stops_the_robot_and_fails_the_run(moving, commands, monkeypatch,
                                                              capsys):
    import asyncio

    import uvicorn  # the view's server (vplnet.live._web): its serving loop dies

    async def serve(self):
        await asyncio.sleep(0.3)
        raise OSError("the view's socket failed")

    monkeypatch.setattr(uvicorn.Server, "main_loop", serve)
    robot, motions = commands
    result = []  # in a thread: a run that hangs (closing a dead server did) fails the test
    runner = threading.Thread(target=lambda: result.append(
        main(_argv(moving, robot, "--view", "0"))), daemon=True)
    runner.start()
    runner.join(120)
    assert not runner.is_alive(), "vplnet live hung after its view server died"
    rc = result[0]
    err = capsys.readouterr().err
    sent = motions()
    _moved_then_stopped(sent)
    assert len(sent) < N_FRAMES  # it ended early, not at the end of the frames
    assert rc == 1 and "vplnet-view" in err and "the view's socket failed" in err, err
    assert "Traceback" not in err


class _Stuck(ClockSource):
    """Frames that keep the gesture up (1/30 s apart on a fake clock), then a source that
    blocks for ``block_s`` of it: only the dead-man (or a stop from a failing thread) can
    stop the robot meanwhile."""

    def __init__(self, frames, clock, block_s):
        super().__init__(frames, clock)
        self.block_s = block_s
        self.back_at = None  # when the source came back (fake s)

    def _read(self):
        image = super()._read()
        if image is None:
            self.clock.sleep(self.block_s)
            self.back_at = self.clock.monotonic()
        return image


class _BrokenDeadman(Decider):
    """A decider whose dead-man setting breaks the watchdog thread when it first checks a
    moving robot (its first read, for its period, still works)."""

    @property
    def deadman_s(self):
        if threading.current_thread().name == "vplnet-deadman":
            if self._period_read:
                raise RuntimeError("the watchdog tripped")
            self._period_read = True
        return self._deadman_s

    @deadman_s.setter
    def deadman_s(self, value):
        self._deadman_s = value
        self._period_read = False


def test_a_dying_watchdog_stops_the_robot_at_once(trained, held_out):
    clock = FakeClock()
    buf = ClockedLines(clock)
    robot = JsonlRobot(stream=buf)
    frames = held_out["gesture:right"][:1] * 10
    decider = _BrokenDeadman(trained["model"], calibration=trained["calibration"],
                             deadman_s=5.0)
    source = _Stuck(frames, clock, 10.0)
    loop = LiveLoop(Window(), source, robot, decider, MotionController(), clock=clock)
    with robot:
        t0 = time.monotonic()
        with pytest.raises(LiveLoopError, match="the watchdog tripped"):
            loop.run()
    sent = buf.commands()
    assert any(x["type"] == "twist" for _, x in sent) and sent[-1][1]["type"] == "stop"
    # the stop went out when the watchdog died (its first check, 5 / 4 s in), not at the
    # dead-man (5 s) nor when the source came back (10 s after the last frame)
    first_stop = next(t for t, x in sent if x["type"] == "stop")
    assert first_stop == pytest.approx(5.0 / 4, abs=1e-6), sent[:12]
    assert source.back_at == pytest.approx(10 / 30 + 10.0, abs=1e-6)
    assert time.monotonic() - t0 < 5


def test_an_exception_in_any_thread_stops_the_robot(trained, held_out):
    clock = FakeClock()
    buf = ClockedLines(clock)
    robot = JsonlRobot(stream=buf)
    frames = held_out["gesture:right"][:1] * 10
    decider = Decider(trained["model"], calibration=trained["calibration"], deadman_s=5.0)
    source = _Stuck(frames, clock, 10.0)
    loop = LiveLoop(Window(), source, robot, decider, MotionController(), clock=clock)
    started = []

    def helper():
        clock.wait(threading.Event(), 0.2)  # 0.2 s on the loop's clock
        raise ValueError("a helper thread failed")

    def on_frame(loop, frame, d):
        if frame.index == 5:
            started.append(clock.monotonic())
            threading.Thread(target=helper, name="helper").start()
            clock.await_waiters(2)  # the watchdog and the helper: on once both wait

    loop.on_frame = on_frame
    hook = threading.excepthook
    with robot:
        with pytest.raises(LiveLoopError, match="'helper'.*a helper thread failed"):
            loop.run()
    assert threading.excepthook is hook  # restored
    sent = buf.commands()
    assert any(x["type"] == "twist" for _, x in sent) and sent[-1][1]["type"] == "stop"
    stops = [t for t, x in sent if x["type"] == "stop"]
    # at once (0.2 s after frame 5), not after the blocked source (10 s after the last frame)
    assert stops[0] == pytest.approx(started[0] + 0.2, abs=1e-6), sent[:12]
    assert source.back_at == pytest.approx(10 / 30 + 10.0, abs=1e-6)


def test_signals_are_restored_after_the_run(trained, held_out):
    before = {s: signal.getsignal(s) for s in SIGNALS}
    robot = JsonlRobot(stream=__import__("io").StringIO())
    loop = LiveLoop(Window(), ArraySource(held_out["gesture:right"][:3]), robot,
                    Decider(trained["model"], calibration=trained["calibration"]),
                    MotionController())
    with robot:
        loop.run()
    assert {s: signal.getsignal(s) for s in SIGNALS} == before



def _swallowed_signal_frames(frames, after, then_fail=False):
    """The frames, with a SIGTERM whose exception is lost after ``after`` of them: the
    handler's state says so, but nothing was raised -- as when the handler runs inside a
    finaliser, where Python prints the exception and drops it.  ``then_fail``: the next
    read fails instead (what the handler's exception leaves of a read it cut short)."""
    from vplnet.live import _signals

    for i, f in enumerate(frames):
        if i == after:
            _signals._active[0]["signum"] = signal.SIGTERM
            if then_fail:
                raise OSError(9, "Bad file descriptor")
        yield f


@pytest.mark.parametrize("then_fail", [False, True], ids=["swallowed", "source-failed"])
def test_a_signal_whose_exception_was_lost_still_ends_the_run(trained, held_out, then_fail):
    # both seen in CI under load: the run went on with every frame after a SIGHUP, or ended
    # with the source's "Bad file descriptor" instead of the signal
    frames = list(held_out["gesture:right"][:3]) * 20
    buf = __import__("io").StringIO()
    robot = JsonlRobot(stream=buf)
    loop = LiveLoop(Window(), ArraySource(_swallowed_signal_frames(frames, 30, then_fail)),
                    robot, Decider(trained["model"], calibration=trained["calibration"]),
                    MotionController())
    with robot:
        stats = loop.run()
    assert stats.interrupted and stats.signal == "SIGTERM"
    assert stats.frames == 30  # ended at the next frame, not after all 60
    lines = [json.loads(x) for x in buf.getvalue().splitlines()]
    assert lines[-1]["type"] == "stop"
