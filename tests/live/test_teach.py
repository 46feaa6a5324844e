"""Teaching while running: the refit and its criterion, the background Teacher, the swap in
the loop (robot stopped, history reset, recorded), end to end without a browser."""

import io
import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from vplnet import HandCameraClassifier
from vplnet.cli import main
from vplnet.data import (
    SetAppender,
    Window,
    data_checksum,
    load_image_set,
    make_hand_camera_set,
)
from vplnet.io import load_model, model_info, save_model
from vplnet.live import (
    ArraySource,
    Calibration,
    Decider,
    JsonlRobot,
    LiveLoop,
    MotionController,
    Teacher,
    calibrate,
    calibration_path,
    refit_on_set,
    teach_model_path,
)

KNOWN = ["left", "right", "come", "away"]
NEW = "up"


def _frames(seed, n, gestures):
    d = make_hand_camera_set(n, 0, random_state=seed)
    keep = np.isin(d.targets[:, 0], gestures)
    return np.round(d.images[keep] * 255).astype(np.uint8), d.targets[keep, 0]


@pytest.fixture(scope="module")
def frames():
    """Synthetic frames (59 x 81: the window is the frame) by gesture, from three seeds."""
    return {seed: _frames(seed, 120, KNOWN + [NEW]) for seed in (0, 1, 2)}


def _known_set(folder, frames, seed=0):
    """A set of the four known gestures (session-1) and a model trained on it, saved."""
    f, g = frames[seed]
    with SetAppender(folder / "set", window=Window()) as app:
        for im, lab in zip(f, g):
            if lab in KNOWN:
                app.append(im, gesture=lab)
        n = app.n_rows
    data = load_image_set(folder / "set")
    X = data.windows(Window())
    model = HandCameraClassifier(12, 8, 20, random_state=0).fit(X, data.targets)
    save_model(model, folder / "hands.npz", window=Window())
    return model, n, X, data.targets


def _append(folder, images, labels, group=None):
    with SetAppender(folder / "set", window=Window(), group=group) as app:
        for im, lab in zip(images, labels):
            app.append(im, gesture=lab)
        return app.n_rows


# -- the refit and its criterion -------------------------------------------------------------
def test_teaching_a_new_class_is_accepted_and_written_beside_the_old_model(tmp_path, frames):
    _, n0, _, _ = _known_set(tmp_path, frames)
    old = (tmp_path / "hands.npz").read_bytes()
    f, g = frames[1]
    n = _append(tmp_path, f[g == NEW][:12], [NEW] * 12, group="session-1")
    out = teach_model_path(tmp_path / "hands.npz", 1)
    assert out.name == "hands.teach-001.npz"
    r = refit_on_set(tmp_path / "hands.npz", tmp_path / "set", n_rows=n, out_path=out,
                     trained_rows=n0)
    assert r.accepted and r.protocol == "stratified" and r.n_rows == n == n0 + 12
    # the current model cannot predict the new class: 12 rows of n wrong at least
    assert r.score_current <= 1 - 12 / n + 1e-9 < r.score_candidate
    assert f"gesture:{NEW}" in r.classes and r.model_path == str(out)
    assert (tmp_path / "hands.npz").read_bytes() == old  # the old model is kept
    new = load_model(out)
    assert f"gesture:{NEW}" in list(new.channel_names_)
    teach = model_info(out)["extra"]["teach"]
    assert teach["rows"] == n and teach["score"] == r.score_candidate
    assert teach["score_current"] == r.score_current
    assert model_info(out)["data_checksum"] == teach["set_checksum"]
    cal = Calibration.load(calibration_path(out), new)  # tied to the new model
    assert cal.n_windows == n
    # the new model recognises held-out frames of the new class
    f2, g2 = frames[2]
    up = new.predict(Window().apply_many(f2[g2 == NEW]))[:, 0]
    assert np.mean(up == NEW) > 0.6  # from 12 windows; the old model: never
    assert teach_model_path(out, 2).name == "hands.teach-002.npz"


def test_mislabelled_windows_that_make_it_worse_are_not_swapped_in(tmp_path, frames):
    _, n0, _, _ = _known_set(tmp_path, frames)
    f, g = frames[1]
    rng = np.random.default_rng(0)
    keep = np.isin(g, KNOWN)
    wrong = [rng.choice([c for c in KNOWN if c != lab]) for lab in g[keep]]  # all wrong
    n = _append(tmp_path, f[keep], wrong, group="session-1")
    out = tmp_path / "hands.teach-001.npz"
    r = refit_on_set(tmp_path / "hands.npz", tmp_path / "set", n_rows=n, out_path=out,
                     trained_rows=n0)
    assert not r.accepted and r.score_candidate < r.score_current
    assert r.model_path is None and not out.exists()
    assert not calibration_path(out).exists()
    # the same windows with their right labels are accepted (not worse)
    tmp2 = tmp_path / "clean"
    tmp2.mkdir()
    _, n0b, _, _ = _known_set(tmp2, frames)
    n2 = _append(tmp2, f[keep], g[keep], group="session-1")
    r2 = refit_on_set(tmp2 / "hands.npz", tmp2 / "set", n_rows=n2,
                      out_path=tmp2 / "hands.teach-001.npz", trained_rows=n0b)
    assert r2.accepted, r2.reason


def test_the_comparison_is_fair_for_rows_the_current_model_was_trained_on(tmp_path, frames):
    """On rows the model was trained on, its configuration is refitted per fold: with all
    the set's rows its training rows, candidate and current are the same fits and tie
    (accepted); told it saw none (trained_rows=0), the current model is scored on its own
    predictions of every row -- here in sample, the model's own training rate."""
    model, n0, X, Y = _known_set(tmp_path, frames)
    r = refit_on_set(tmp_path / "hands.npz", tmp_path / "set", n_rows=n0, trained_rows=n0,
                     out_path=tmp_path / "same.npz")
    assert r.accepted and r.score_candidate == r.score_current
    r0 = refit_on_set(tmp_path / "hands.npz", tmp_path / "set", n_rows=n0, trained_rows=0,
                      out_path=tmp_path / "in_sample.npz")
    assert r0.score_current == np.mean(np.all(model.predict(X) == Y, axis=1))
    assert r0.score_candidate == r.score_candidate  # the same folds, the same candidate


def test_a_refit_needs_two_windows_of_every_class(tmp_path, frames):
    _known_set(tmp_path, frames)
    f, g = frames[1]
    n = _append(tmp_path, f[g == NEW][:1], [NEW], group="session-1")
    with pytest.raises(ValueError, match=r"class\(es\) \['gesture:up'\] have a single window"):
        refit_on_set(tmp_path / "hands.npz", tmp_path / "set", n_rows=n,
                     out_path=tmp_path / "x.npz")


def test_three_sessions_are_folded_by_group(tmp_path, frames):
    _, n0, _, _ = _known_set(tmp_path, frames)
    f, g = frames[1]
    keep = np.isin(g, KNOWN)
    _append(tmp_path, f[keep][:30], g[keep][:30])
    n = _append(tmp_path, f[keep][30:60], g[keep][30:60])
    r = refit_on_set(tmp_path / "hands.npz", tmp_path / "set", n_rows=n, trained_rows=n0,
                     out_path=tmp_path / "g.npz")
    assert r.protocol == "group" and r.n_splits == 3


# -- the background Teacher ------------------------------------------------------------------
class _Frame:
    def __init__(self, image, index):
        self.image, self.index, self.t_ns = image, index, index * 33_000_000


def _wait_result(teacher, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = teacher.poll()
        if got is not None or not teacher.refitting:
            return got
        time.sleep(0.05)
    raise AssertionError("no refit result in time")


@pytest.mark.slow
def test_the_teacher_labels_from_another_thread_and_refits_in_a_child(tmp_path, frames):
    _, n0, _, _ = _known_set(tmp_path, frames)
    f, g = frames[1]
    ups = f[g == NEW][:10]
    logs = []
    with SetAppender(tmp_path / "set", window=Window()) as app, \
            Teacher(tmp_path / "hands.npz", app, every=10, trained_rows=n0,
                    log=logs.append) as teacher:
        assert app.group == "session-2"
        with pytest.raises(LookupError, match="no frame to label yet"):
            teacher.label(gesture=NEW)
        for i, im in enumerate(ups):
            teacher.frame(_Frame(im, i), None, None)  # the loop's thread
            t = threading.Thread(target=teacher.label, kwargs={"gesture": NEW})
            t.start()  # a button's thread
            t.join()
            assert teacher.status()["frame_index"] == i
        with pytest.raises(ValueError, match="not one of|exactly one"):
            teacher.label(gesture="up", object="cube")
        assert teacher.status()["new_since_refit"] == 10
        assert teacher.poll() is None and teacher.refitting  # started, not blocking
        result = _wait_result(teacher)
        assert result is not None and result.accepted, (teacher.failures, logs)
        swap = teacher.load_swap(result)
        assert f"gesture:{NEW}" in list(swap.model.channel_names_)
        assert swap.calibration.model_key == Calibration.load(
            calibration_path(result.model_path)).model_key
        assert teacher.trained_rows == n0 + 10
        assert teacher.model_path.name == "hands.teach-001.npz"
        assert teacher.status()["refits"] == 1 and not teacher.refitting
    data = load_image_set(tmp_path / "set")
    assert (data.targets[:, 0] == NEW).sum() == 10
    assert any("refit accepted" in m for m in logs)


@pytest.mark.slow
def test_a_killed_or_failing_refit_is_logged_and_teaching_goes_on(tmp_path, frames):
    _, n0, _, _ = _known_set(tmp_path, frames)
    f, g = frames[1]
    logs = []
    with SetAppender(tmp_path / "set", window=Window()) as app, \
            Teacher(tmp_path / "hands.npz", app, every=0, trained_rows=n0,
                    log=logs.append) as teacher:
        teacher.frame(_Frame(f[g == NEW][0], 0), None, None)
        teacher.label(gesture=NEW)  # a class of one window: the child raises
        teacher.request_refit()
        assert teacher.poll() is None
        assert _wait_result(teacher) is None
        assert "single window" in teacher.failures[-1]
        teacher.frame(_Frame(f[g == NEW][1], 1), None, None)
        teacher.label(gesture=NEW)
        teacher.request_refit()
        teacher.poll()
        os.kill(teacher._proc.pid, signal.SIGKILL)
        assert _wait_result(teacher) is None
        assert "ended without a result (exit code -9)" in teacher.failures[-1]
        assert teacher.model_path.name == "hands.npz"  # the old model goes on
        # close() is bounded and kills a running child
        teacher.request_refit()
        teacher.poll()
        proc = teacher._proc
        t = time.monotonic()
        teacher.close()
        assert time.monotonic() - t < 2 * teacher.close_timeout_s + 1
        assert not proc.is_alive()
    assert sum("teaching goes on with" in m for m in logs) == 2


def test_a_teacher_refuses_a_set_of_another_window(tmp_path, frames):
    _known_set(tmp_path, frames)
    with SetAppender(tmp_path / "other", window=Window(rect=(0, 0, 40, 30))) as app:
        with pytest.raises(ValueError, match=r"cuts window .* but the set .* holds window"):
            Teacher(tmp_path / "hands.npz", app)
        with pytest.raises(ValueError, match=r"every=-1 should be an integer >= 0"):
            Teacher(tmp_path / "hands.npz", app, every=-1)


# -- which rows the running model was trained on --------------------------------------------
def test_a_model_trained_by_vplnet_train_was_trained_on_every_row_of_the_unchanged_set(
        tmp_path, frames, capsys):
    """``vplnet train SET`` stores the set's data checksum: a teacher on that very set finds
    every row (and logs it); after one more row the checksum of the whole set differs and
    it finds none -- the set must be as it was at training (the checksum cannot tell which
    rows of a grown set the model saw; counting none scores the model on its own training
    rows, in its favour: a candidate is swapped in more reluctantly, never more readily)."""
    _, n0, _, _ = _known_set(tmp_path, frames)
    model = tmp_path / "trained.npz"
    assert main(["train", str(tmp_path / "set"), "--out", str(model), "--preset", "paper"]) == 0
    f, g = frames[1]
    logs = []
    with SetAppender(tmp_path / "set", window=Window()) as app:
        with Teacher(model, app, log=logs.append, warm_up=False) as teacher:
            assert (teacher.trained_rows, teacher.trained_rows_from) == (n0, "data checksum")
        assert f"MODEL was trained on the {n0} windows of {tmp_path / 'set'}" in logs[-1]
        app.append(f[g == NEW][0], gesture=NEW)
        with Teacher(model, app, log=logs.append, warm_up=False) as teacher:
            assert (teacher.trained_rows, teacher.trained_rows_from) == (0, "none")
        assert "was not trained on" in logs[-1] and "data checksum differs" in logs[-1]


def test_trained_rows_come_from_teach_metadata_else_the_checksum_else_none(tmp_path, frames):
    model, n0, X, Y = _known_set(tmp_path, frames)  # hands.npz: saved without a checksum
    f, g = frames[1]
    folder = tmp_path / "set"
    summed = tmp_path / "summed.npz"
    save_model(model, summed, window=Window(), data_checksum=data_checksum(X, Y))
    taught = tmp_path / "hands.teach-001.npz"
    elsewhere = tmp_path / "elsewhere.teach-001.npz"
    for path, teach_set in ((taught, folder), (elsewhere, tmp_path / "other")):
        save_model(model, path, window=Window(), data_checksum=data_checksum(X, Y),
                   extra={"teach": {"set": str(teach_set.resolve()), "rows": n0}})

    logs = []

    def found(path, **kw):
        with Teacher(path, app, log=logs.append, warm_up=False, **kw) as teacher:
            return teacher.trained_rows, teacher.trained_rows_from

    with SetAppender(folder, window=Window()) as app:
        assert found(tmp_path / "hands.npz") == (0, "none")
        assert "MODEL records no data checksum" in logs[-1]
        assert found(summed) == (n0, "data checksum")
        assert found(summed, trained_rows=3) == (3, "given")
        assert found(taught) == (n0, "teach metadata")
        assert f"taught on the first {n0} windows of {folder}" in logs[-1]
        assert found(elsewhere) == (n0, "data checksum")  # another set's: the checksum decides
        app.append(f[g == NEW][0], gesture=NEW)
        assert found(summed) == (0, "none")
        assert found(elsewhere) == (0, "none")
        assert found(taught) == (n0, "teach metadata")  # its rows: the set only grows


# -- the swap in the loop --------------------------------------------------------------------
class _Recorder:
    """The recorder hooks, kept in order."""

    def __init__(self):
        self.events = []

    def start(self, config):
        self.events.append(("start", config))

    def frame(self, frame, window):
        pass

    def decision(self, d, phase, age):
        self.events.append(("decision", d))

    def command(self, twist, sent, t_ns):
        self.events.append(("command", (twist.is_zero, t_ns)))

    def action(self, message, sent):
        pass

    def status(self, event):
        self.events.append(("status", event))


def test_swap_model_stops_resets_and_refuses_another_models_calibration(tmp_path, frames):
    model, _, X, Y = _known_set(tmp_path, frames)
    cal = calibrate(model, X, Y)
    other = HandCameraClassifier(6, 4, 4, random_state=1).fit(X, Y)
    dec = Decider(model, calibration=cal)
    with pytest.raises(ValueError, match="calibration was made for another model"):
        dec.swap_model(other, cal)
    assert dec.model is model
    buf = io.StringIO()
    rec = _Recorder()
    with JsonlRobot(stream=buf) as robot:
        loop = LiveLoop(Window(), ArraySource([]), robot, dec, MotionController(),
                        recorder=rec)
        assert not loop.swap_model(other, cal, {"model_file": "x"})  # refused, logged
        assert loop.swap_model(other, None, {"model_file": "y.npz", "score": 0.9,
                                             "previous_score": 0.8})
    assert dec.model is other and dec.calibration is None and dec.active is None
    assert loop.stats.swaps == 1 and loop.stats.to_dict()["swaps"] == 1
    lines = [json.loads(x) for x in buf.getvalue().splitlines()]
    assert [x["type"] for x in lines][:2] == ["stop", "stop"]  # a stop before each attempt
    events = [e for k, e in rec.events if k == "status"]
    assert events[0]["event"] == "model swap refused"
    assert events[1]["event"] == "model swap" and events[1]["model_file"] == "y.npz"
    assert events[1]["channels"] == list(other.channel_names_)


@pytest.mark.slow
def test_teaching_a_fifth_gesture_in_the_running_loop(tmp_path, frames):
    """The acceptance test without a browser: a model of four gestures; frames of a fifth
    labelled from another thread as a button would; the loop swaps; its decisions after
    the swap include the new class; the robot got a stop at the swap and no motion while
    it lasted; the decisions before it are the old model's, after it the new one's."""
    model, n0, X, Y = _known_set(tmp_path, frames)
    cal = calibrate(model, X, Y)
    f1, g1 = frames[1]
    f2, g2 = frames[2]
    teach, test_up = f1[g1 == NEW], f2[g2 == NEW]
    test_left = f2[g2 == "left"]
    state = {"loop": None, "swapped_at": None}

    def source():
        k = 0
        deadline = time.monotonic() + 120
        while state["loop"] is None or state["loop"].stats.swaps == 0:
            if time.monotonic() > deadline:
                return
            yield teach[k % len(teach)]  # the instructor shows the new gesture
            k += 1
            time.sleep(0.01)
        state["swapped_at"] = k
        yield from list(test_left[:4]) + [im for im in test_up[:8] for _ in range(3)]

    buf = io.StringIO()
    rec = _Recorder()
    done = threading.Event()
    with SetAppender(tmp_path / "set", window=Window()) as app, \
            Teacher(tmp_path / "hands.npz", app, every=12, trained_rows=n0) as teacher:

        def button():  # a web server's thread: label each new frame once, 12 of them
            seen = None
            while not done.is_set() and teacher.labelled < 12:
                i = teacher.status()["frame_index"]
                if i is not None and i != seen:
                    teacher.label(gesture=NEW)
                    seen = i
                time.sleep(0.005)

        labeller = threading.Thread(target=button, daemon=True)
        labeller.start()
        dec = Decider(model, calibration=cal, k=3, n=5, deadman_s=5.0)
        with JsonlRobot(stream=buf) as robot:
            loop = LiveLoop(Window(), ArraySource(source()), robot, dec,
                            MotionController(speed=0.02), recorder=rec, teacher=teacher)
            state["loop"] = loop
            stats = loop.run()
        done.set()
        labeller.join(5)
    assert stats.swaps == 1, teacher.failures
    swap = next(e for k, e in rec.events if k == "status" and e["event"] == "model swap")
    assert swap["model_file"].endswith("hands.teach-001.npz")
    assert f"gesture:{NEW}" in swap["channels"] and swap["score"] > swap["previous_score"]
    # the decisions: the old model's channels before the swap, the new one's after
    order = [(k, e) for k, e in rec.events if k in ("decision", "status")]
    at = order.index(("status", swap))
    before = [e for k, e in order[:at] if k == "decision"]
    after = [e for k, e in order[at:] if k == "decision"]
    assert all(len(d.channels) == len(model.channel_names_) for d in before)
    assert all(len(d.channels) == len(swap["channels"]) for d in after)
    assert not any(d.label == NEW for d in before)
    assert sum(d.recognised and d.label == NEW for d in after) >= 12
    assert any(d.active == f"gesture:{NEW}" for d in after)
    # the robot's command stream: a stop inside the swap, no motion while it lasted
    lines = [json.loads(x) for x in buf.getvalue().splitlines()]
    inside = [x for x in lines
              if swap["stop_ns"] / 1e9 - 1e-6 <= x["t"] <= swap["swapped_ns"] / 1e9 + 1e-6]
    assert inside and inside[0]["type"] == "stop"
    assert all(x["type"] == "stop" for x in inside)
    assert stats.gestures_commanded.get(NEW, 0) > 0  # the new gesture moves the robot
    # the set holds the labelled frames; the old model file is kept beside the new one
    assert (load_image_set(tmp_path / "set").targets[:, 0] == NEW).sum() == 12
    assert (tmp_path / "hands.npz").exists() and (tmp_path / "hands.teach-001.npz").exists()
