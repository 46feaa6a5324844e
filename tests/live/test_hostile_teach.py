"""Teaching against a hostile or broken set (issue 22): the refit reads SET/labels.csv
bounded and names the set's file in its errors, a refit that hangs is killed after
``refit_timeout_s`` and the next one runs, ``Teacher.poll`` never waits on a worker, and a
capture the disk refuses is one line naming the file while the run goes on (so is a
``--record`` disk that fills up)."""

import errno
import io
import os
import re
import signal
import time

import pytest
from hostile import probe
from taught import KNOWN, NEW, Frame, copy_of, four_gestures

from vplnet.data import SetAppender, Window, load_image_set
from vplnet.live import (
    ArraySource,
    Decider,
    JsonlRobot,
    LiveLoop,
    LiveLoopError,
    McapRecorder,
    MotionController,
    Teacher,
    _teach,
    refit_on_set,
)
from vplnet.live._teach_view import TeachControls

POLL_S = 0.1  # the most one poll may take (a frame at 30 fps is 33 ms; the dead-man 0.5 s)


@pytest.fixture(scope="module")
def known(tmp_path_factory):
    """A small set of four gestures (59 x 81 frames: the window is the frame), a model
    trained on it, and frames of a fifth gesture to teach."""
    return four_gestures(tmp_path_factory.mktemp("hostile-teach"), 60)


def _copy(known, tmp_path):
    return copy_of(known, tmp_path)


class _Timed:
    """``teacher.poll()``, each call timed."""

    def __init__(self, teacher):
        self.teacher, self.times = teacher, []

    def __call__(self):
        t = time.perf_counter()
        got = self.teacher.poll()
        self.times.append(time.perf_counter() - t)
        return got

    def until_done(self, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            got = self()
            if got is not None or not self.teacher.refitting:
                return got
            time.sleep(0.02)
        raise AssertionError(f"no refit result in {timeout} s: {self.teacher.failures}")


# -- item 5: the refit reads labels.csv bounded --------------------------------------------
def test_the_refit_refuses_a_labels_csv_that_is_dev_zero_or_a_fifo(tmp_path):
    zero, fifo = tmp_path / "zero", tmp_path / "fifo"
    for folder in (zero, fifo):
        folder.mkdir()
    (zero / "labels.csv").symlink_to("/dev/zero")
    os.mkfifo(fifo / "labels.csv")
    code = ("from vplnet.live._refit import _snapshot_labels\n"
            "_snapshot_labels({folder!r}, 1, {out!r})\n")
    got = probe([{"id": name, "code": code.format(folder=str(folder),
                                                  out=str(tmp_path / f"{name}.csv")),
                  "timeout": 20, "unblock": [str(fifo / "labels.csv")]}
                 for name, folder in (("zero", zero), ("fifo", fifo))], memory_mb=1500)
    for name, kind in (("zero", "a character device (a symbolic link to /dev/zero)"),
                       ("fifo", "a FIFO (named pipe)")):
        box = got[name]
        assert not box.get("hung"), f"{name}: the refit's read of labels.csv hung"
        assert box["error"] == (f"ValueError: label file {tmp_path / name / 'labels.csv'} is "
                                f"{kind}, not a regular file; expected a label CSV file"), box
        assert box["seconds"] < 5, box


def test_the_refit_refuses_a_labels_csv_over_the_label_file_bound(tmp_path, monkeypatch):
    from vplnet.live import _refit

    monkeypatch.setattr(_refit, "MAX_LABELS_BYTES", 1000)  # 256 MiB in earnest
    (tmp_path / "set").mkdir()
    (tmp_path / "set" / "labels.csv").write_bytes(b"file,gesture\r\n" + b"x.png,a\r\n" * 200)
    with pytest.raises(ValueError, match=r"^label file .*labels\.csv is 1,814 bytes; expected "
                                         r"a label CSV file of at most 1,000 bytes$"):
        _refit._snapshot_labels(tmp_path / "set", 1, tmp_path / "copy.csv")


def test_the_refit_refuses_a_labels_csv_of_more_lines_than_a_set_holds(tmp_path,
                                                                        monkeypatch):
    from vplnet.live import _refit

    monkeypatch.setattr(_refit, "MAX_LABEL_LINES", 101)  # a million and one in earnest
    (tmp_path / "set").mkdir()
    (tmp_path / "set" / "labels.csv").write_bytes(b"file,gesture\r\n" + b"\r\n" * 200)
    with pytest.raises(ValueError, match=r"^label file .*labels\.csv has 201 lines; at most "
                                         r"100 rows and the header$"):
        _refit._snapshot_labels(tmp_path / "set", 1, tmp_path / "copy.csv")


# -- item 18: refit errors name the set's labels.csv -----------------------------------------
def test_a_refit_error_names_the_sets_labels_csv_and_its_line(tmp_path, known):
    n0, _ = _copy(known, tmp_path)
    labels = tmp_path / "set" / "labels.csv"
    first = labels.read_text(encoding="utf-8").splitlines()[1]
    with open(labels, "a", encoding="utf-8", newline="") as fh:
        fh.write("\r\n" + first + "\r\n")  # a blank line, then row 2 again
    line = n0 + 3  # the header, n0 rows, the blank line
    with pytest.raises(ValueError) as err:
        refit_on_set(tmp_path / "hands.npz", tmp_path / "set", n_rows=n0 + 1,
                     out_path=tmp_path / "hands.teach-001.npz", trained_rows=n0)
    msg = str(err.value)
    assert msg.startswith(f"{labels} line {line} (file 'images/000000.png'): listed twice "
                          "(first at line 2)"), msg
    assert "vplnet-teach-" not in msg


# -- items 5 and 8: a refit that hangs is killed; poll never waits ---------------------------
@pytest.mark.slow
def test_a_refit_past_its_timeout_is_killed_and_the_next_one_runs(tmp_path, known):
    n0, ups = _copy(known, tmp_path)
    logs = []
    with SetAppender(tmp_path / "set", window=Window()) as app, \
            Teacher(tmp_path / "hands.npz", app, every=0, trained_rows=n0, warm_up=False,
                    refit_timeout_s=2.0, log=logs.append) as teacher:
        poll = _Timed(teacher)
        for i, im in enumerate(ups[:6]):
            teacher.frame(Frame(im, i), None, None)
            teacher.label(gesture=NEW)
        teacher.request_refit()
        assert poll() is None and teacher.refitting
        hung = teacher._proc
        os.kill(hung.pid, signal.SIGSTOP)  # a refit that never answers (a hung read)
        t0 = time.monotonic()
        assert poll.until_done(30) is None
        assert 2.0 <= time.monotonic() - t0 < 10
        killed = [m for m in logs if "refit_timeout_s" in m]
        assert killed == [f"teach: the refit on {n0 + 6} windows ran past refit_timeout_s=2 s "
                          "and was killed with its worker (the next refit starts another); "
                          f"teaching goes on with {tmp_path / 'hands.npz'}"], logs
        assert teacher.failures[-1].startswith("the refit on")
        assert not teacher.refitting and teacher.status()["worker"] == "none"
        deadline = time.monotonic() + 10
        while hung.exitcode is None and time.monotonic() < deadline:
            poll()  # reaped by a later poll, never waited for
            time.sleep(0.05)
        assert hung.exitcode == -signal.SIGKILL
        # a later refit starts (another worker), runs and is collected
        teacher.request_refit()
        assert poll() is None and teacher.refitting and teacher._proc is not hung
        teacher.refit_timeout_s = 600.0
        result = poll.until_done(300)
        assert result is not None and result.accepted, (teacher.failures, logs)
        # an accepted refit's lines are logged after the loop has stopped the robot (by
        # load_swap), not by the poll that collects it
        assert not any("refit accepted" in m for m in logs)
        teacher.load_swap(result)
        assert any("refit accepted" in m for m in logs)
        assert teacher.model_path.name == "hands.teach-001.npz"
    assert max(poll.times) < POLL_S, sorted(poll.times)[-5:]


def _lingering_worker(setup, conn):
    """A refit worker that closes its pipe at the job and takes 1.5 s to exit (as a worker
    that fails and tears its interpreter down does), with exit code 3."""
    conn.recv()
    conn.close()
    time.sleep(1.5)
    os._exit(3)


@pytest.mark.slow
def test_poll_never_waits_for_a_worker_that_is_still_exiting(tmp_path, known, monkeypatch):
    n0, ups = _copy(known, tmp_path)
    monkeypatch.setattr(_teach, "_refit_worker", _lingering_worker)
    logs = []
    with SetAppender(tmp_path / "set", window=Window()) as app, \
            Teacher(tmp_path / "hands.npz", app, every=0, trained_rows=n0, warm_up=False,
                    log=logs.append) as teacher:
        poll = _Timed(teacher)
        teacher.frame(Frame(ups[0], 0), None, None)
        teacher.label(gesture=NEW)
        teacher.request_refit()
        assert poll() is None and teacher.refitting
        assert poll.until_done(60) is None
        assert teacher.failures == ["the refit process ended without a result (exit code 3)"]
    assert max(poll.times) < POLL_S, sorted(poll.times)[-5:]


# -- item 17: a full disk names the file, once ------------------------------------------------
def _enospc(*args):
    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.parametrize("where", ["labels.csv", "png"])
def test_a_capture_the_full_disk_refuses_is_one_line_naming_the_file_and_teaching_goes_on(
        tmp_path, known, monkeypatch, where):
    n0, ups = _copy(known, tmp_path)
    labels, images = tmp_path / "set" / "labels.csv", tmp_path / "set" / "images"
    before = sorted(p.name for p in images.iterdir())
    logs = []
    with SetAppender(tmp_path / "set", window=Window()) as app, \
            Teacher(tmp_path / "hands.npz", app, every=0, trained_rows=n0,
                    warm_up=False) as teacher:
        teach = TeachControls(teacher, [f"gesture:{g}" for g in KNOWN + [NEW]],
                              log=logs.append)
        teacher.frame(Frame(ups[0], 0), None, None)
        real_write, real_fsync = os.write, os.fsync
        with monkeypatch.context() as m:
            if where == "labels.csv":  # the row's write on the set's labels.csv
                m.setattr(os, "write", lambda fd, data: _enospc() if fd == app._fd
                          else real_write(fd, data))
                named = labels
            else:  # the PNG's flush to the disk
                m.setattr(os, "fsync", lambda fd: real_fsync(fd) if fd == app._fd
                          else _enospc())
                named = images / f"{n0:06d}.png"
            teach.on_input("press", f"gesture:{NEW}")  # a click: refused, nothing raised
            teach.on_frame(None, None, None)  # the loop's next frame: nothing raised
        assert logs == [f"teach: gesture:{NEW} not labelled: {named} could not be written "
                        "(No space left on device); the capture was not added"]
        assert teach.showing() is None  # the hold ended with the refused capture
        assert app.n_rows == n0 and teacher.labelled == 0
        # the set is as it was (no row, no PNG listed nowhere) and loads
        assert sorted(p.name for p in images.iterdir()) == before
        assert len(load_image_set(tmp_path / "set").targets) == n0
        # the disk has room again: the next capture is added
        teach.on_input("press", f"gesture:{NEW}")
        teach.on_input("release", f"gesture:{NEW}")
        assert app.n_rows == n0 + 1 and teacher.labelled == 1
    assert len(load_image_set(tmp_path / "set").targets) == n0 + 1


def test_a_full_record_disk_is_one_line_naming_the_file_once(tmp_path, trained, held_out,
                                                             monkeypatch):
    real_add, count = McapRecorder._add, {"n": 0}

    def add(self, f, topic, log_time, data):  # the writer thread's write to the bag
        count["n"] += 1
        if count["n"] == 30:
            _enospc()
        return real_add(self, f, topic, log_time, data)

    monkeypatch.setattr(McapRecorder, "_add", add)
    bag = tmp_path / "run.mcap"
    logs = []
    frames = held_out["gesture:left"][:1] * 400
    dec = Decider(trained["model"], calibration=trained["calibration"], deadman_s=5.0)
    with JsonlRobot(stream=io.StringIO()) as robot, McapRecorder(bag) as rec:
        loop = LiveLoop(Window(), ArraySource(frames), robot, dec, MotionController(),
                        recorder=rec, log=logs.append)
        with pytest.raises(LiveLoopError) as err:
            loop.run()
    said = (f"the recorder's writer failed writing {bag} (OSError: [Errno 28] No space left "
            "on device)")
    # (whichever sees it first: the writer thread's exception, or the next hook call)
    where = r"(the thread 'vplnet-recorder'|the recorder) failed \(RecorderError: "
    assert re.fullmatch(where + re.escape(said) + r"\); robot stopped", str(err.value))
    failed = [m for m in logs if "failed" in m]
    assert len(failed) == 1, logs
    assert re.fullmatch(where + re.escape(said) + r"\); stopping the robot", failed[0])
