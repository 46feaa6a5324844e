"""The appendable image set (SetAppender): durable rows, crashes, continuing, refusals."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from vplnet.data import (
    SetAppender,
    Window,
    load_image_set,
    parse_class_list,
    read_set_window,
)

CLASSES = ["gesture:left", "gesture:right", "object:cube", "object:bolt"]


def _frame(rng, shape=(48, 64)):
    return rng.integers(0, 256, size=shape, dtype=np.uint8)


def _labels(i):
    if i % 3 == 2:
        return {"object": ("cube", "bolt")[i % 2], "stability": ("stable", "unstable")[i % 2]}
    return {"gesture": ("left", "right")[i % 2]}


def test_hundreds_of_appends_load_as_they_were_appended(tmp_path):
    rng = np.random.default_rng(0)
    window = Window(rect=(8, 4, 48, 40))
    frames, rows = [], []
    with SetAppender(tmp_path / "set", window=window, classes=CLASSES) as app:
        assert app.group == "session-1" and app.n_rows == 0
        for i in range(300):
            frames.append(_frame(rng))
            rows.append(app.append(frames[-1], stamp=1000 + i, **_labels(i)))
    assert [r.row for r in rows] == list(range(300))
    assert len({r.file for r in rows}) == 300
    data = load_image_set(tmp_path / "set")
    assert list(data.files) == [r.file for r in rows]
    expect = np.array([[r.gesture, r.object, r.stability] for r in rows], dtype=object)
    np.testing.assert_array_equal(data.targets, expect)
    assert set(data.groups) == {"session-1"}
    assert read_set_window(tmp_path / "set") == window
    # the stored frames are the frames, bit for bit (so their windows are the loop's)
    np.testing.assert_array_equal(data.windows(window), window.apply_many(frames))
    text = (tmp_path / "set" / "labels.csv").read_text()
    assert text.splitlines()[0] == "file,gesture,object,stability,group,stamp"
    assert text.splitlines()[1] == f"{rows[0].file},left,,,session-1,1000"


def test_a_float_or_rgb_frame_is_stored_as_8_bit(tmp_path):
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, size=(30, 40, 3), dtype=np.uint8)
    grey = rng.random((30, 40)).astype(np.float32)
    with SetAppender(tmp_path / "s", window=Window()) as app:
        app.append(rgb, gesture="a")
        app.append(grey, gesture="b")
    X = load_image_set(tmp_path / "s").windows(Window())
    np.testing.assert_allclose(X[0], Window().apply(rgb).ravel(), atol=1 / 255)
    np.testing.assert_allclose(X[1], Window().apply(grey).ravel(), atol=1 / 255)


def test_continuing_a_set_adds_a_session_and_keeps_earlier_rows(tmp_path):
    rng = np.random.default_rng(2)
    w = Window()
    with SetAppender(tmp_path / "s", window=w) as app:
        first = [app.append(_frame(rng), **_labels(i)) for i in range(5)]
    before = (tmp_path / "s" / "labels.csv").read_bytes()
    with SetAppender(tmp_path / "s", window=w) as app:
        assert app.group == "session-2" and app.n_rows == 5
        more = [app.append(_frame(rng), **_labels(i)) for i in range(4)]
    after = (tmp_path / "s" / "labels.csv").read_bytes()
    assert after.startswith(before)  # earlier rows never rewritten
    assert [r.row for r in more] == [5, 6, 7, 8]
    assert not {r.file for r in first} & {r.file for r in more}
    data = load_image_set(tmp_path / "s")
    assert list(data.groups) == ["session-1"] * 5 + ["session-2"] * 4
    with SetAppender(tmp_path / "s", window=w, group="anna") as app:
        assert app.group == "anna"


def test_a_window_mismatch_is_refused_naming_both(tmp_path):
    with SetAppender(tmp_path / "s", window=Window(rect=(0, 0, 40, 30))) as app:
        app.append(np.zeros((30, 40), np.uint8), gesture="left")
        with pytest.raises(ValueError, match=r"^image: .*rect.*the set's window is"):
            app.append(np.zeros((20, 20), np.uint8), gesture="left")  # the rect lies outside
        assert app.n_rows == 1
    with pytest.raises(ValueError, match=r"stores window \{.*'rect': \[0, 0, 40, 30\].*"
                                         r"but window \{.*'rect': \[0, 0, 20, 30\].* was "
                                         r"requested"):
        SetAppender(tmp_path / "s", window=Window(rect=(0, 0, 20, 30)))
    (tmp_path / "s" / "window.json").unlink()
    with pytest.raises(ValueError, match="stores no window.json"):
        SetAppender(tmp_path / "s", window=Window())


def test_bad_labels_are_refused_naming_them(tmp_path):
    frame = np.zeros((30, 40), np.uint8)
    with SetAppender(tmp_path / "s", window=Window(), classes=CLASSES) as app:
        with pytest.raises(ValueError, match=r"gesture='up' is not one of this set's classes "
                                             r"\['left', 'right'\]"):
            app.append(frame, gesture="up")
        with pytest.raises(ValueError, match="exactly one"):
            app.append(frame, gesture="left", object="cube")
        with pytest.raises(ValueError, match="exactly one"):
            app.append(frame)
        with pytest.raises(ValueError, match="stability labels objects only"):
            app.append(frame, gesture="left", stability="stable")
        with pytest.raises(ValueError, match=r"stability='wobbly' is not one of"):
            app.append(frame, object="cube", stability="wobbly")
        app.append(frame, object="cube", stability="stable")
        # the set's rule: every object row with a stability, once one has one
        with pytest.raises(ValueError, match="without a stability"):
            app.append(frame, object="bolt")
        with pytest.raises(ValueError, match=r"^image: image has shape \(2, 2, 2\)"):
            app.append(np.zeros((2, 2, 2), np.uint8), gesture="left")
        assert app.n_rows == 1
    with pytest.raises(ValueError, match=r"task 'gest' .* is not known"):
        parse_class_list(["gest:left"])
    with pytest.raises(ValueError, match="not TASK:LABEL"):
        parse_class_list(["left"])
    with pytest.raises(ValueError, match="without commas"):
        parse_class_list(["gesture:a,b"])
    assert load_image_set(tmp_path / "s").targets.tolist() == [["", "cube", "stable"]]


def test_a_second_appender_and_foreign_folders_are_refused(tmp_path):
    with SetAppender(tmp_path / "s", window=Window()), \
            pytest.raises(ValueError, match="open for appending elsewhere"):
        SetAppender(tmp_path / "s", window=Window())
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="holds files but no labels.csv"):
        SetAppender(tmp_path / "other", window=Window())
    (tmp_path / "csv").mkdir()
    (tmp_path / "csv" / "labels.csv").write_text("file,class_name\n")
    with pytest.raises(ValueError, match=r"missing \['gesture', 'object', 'stability', "
                                         r"'group'\]; unknown \['class_name'\]"):
        SetAppender(tmp_path / "csv", window=Window())


def test_a_torn_last_line_is_cut_and_orphans_are_harmless(tmp_path):
    rng = np.random.default_rng(3)
    with SetAppender(tmp_path / "s", window=Window()) as app:
        rows = [app.append(_frame(rng), gesture="left") for _ in range(3)]
    labels = tmp_path / "s" / "labels.csv"
    with open(labels, "ab") as fh:  # what a power cut mid-write leaves
        fh.write(b"images/000003.png,lef")
    (tmp_path / "s" / "images" / "000003.png").write_bytes(b"\x89PNG half")  # its PNG
    (tmp_path / "s" / "images" / ".capture.abc.png").write_bytes(b"tmp")
    with pytest.raises(ValueError):
        load_image_set(tmp_path / "s")  # torn: the strict reader refuses it ...
    with SetAppender(tmp_path / "s", window=Window()) as app:  # ... opening cuts it off
        assert app.n_rows == 3
        new = app.append(_frame(rng), gesture="right")
    assert new.file not in {r.file for r in rows} | {"images/000003.png"}
    assert not (tmp_path / "s" / "images" / ".capture.abc.png").exists()
    data = load_image_set(tmp_path / "s")
    assert data.targets[:, 0].tolist() == ["left"] * 3 + ["right"]


_WRITER = textwrap.dedent("""
    import sys, numpy as np
    from vplnet.data import SetAppender, Window
    rng = np.random.default_rng(int(sys.argv[2]))
    with SetAppender(sys.argv[1], window=Window(rect=(4, 4, 56, 40))) as app:
        print("open", app.n_rows, flush=True)
        i = 0
        while True:
            app.append(rng.integers(0, 256, (48, 64), dtype=np.uint8),
                       **({"gesture": "left"} if i % 2 else {"object": "cube",
                                                          "stability": "stable"}))
            i += 1
""")


@pytest.mark.slow
@pytest.mark.parametrize("run", range(4))
def test_a_set_killed_while_appending_still_loads(tmp_path, run):
    """SIGKILL at a random moment of an append loop, twice into the same set: it loads, and
    every row names a PNG that decodes; the second run continued the first."""
    folder = tmp_path / "set"
    counts = []
    for attempt in range(2):
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(folder), str(run)],
                                stdout=subprocess.PIPE, text=True)
        try:
            line = proc.stdout.readline()
            assert line.startswith("open"), line
            counts.append(int(line.split()[1]))
            time.sleep(0.2 + 0.13 * run + 0.05 * attempt)
            os.kill(proc.pid, signal.SIGKILL)
        finally:
            proc.wait(10)
            proc.stdout.close()
        assert proc.returncode == -signal.SIGKILL
        data = load_image_set(folder)  # verify=True decodes every listed PNG
        assert len(data) > counts[-1]
        assert (data.targets[:, 0] != "").sum() + (data.targets[:, 1] != "").sum() == len(data)
    assert counts[0] == 0 and counts[1] > 0
    assert set(load_image_set(folder).groups) == {"session-1", "session-2"}
