"""Hostile peers and files on the new surfaces (issue 22): the set being appended to
replaced or truncated under the appender, a torn middle line in a set to continue, and the
other file-level items (each test names its item)."""

import csv
import os

import numpy as np
import pytest
from hostile import bounded

from vplnet.data import SetAppender, Window, load_image_set

WIN = Window((16, 12))


def frame(v=100):
    return np.full((24, 32), v, np.uint8)


def listed(root):
    with open(root / "labels.csv", newline="", encoding="utf-8") as fh:
        return [r["file"] for r in csv.DictReader(fh)]


# -- item 2: labels.csv replaced or truncated during collect / live --teach ----------------
def test_a_labels_csv_renamed_over_refuses_every_later_capture(tmp_path):
    root = tmp_path / "set"
    with SetAppender(root, window=WIN) as app:
        for _ in range(3):
            app.append(frame(), gesture="left")
        # an editor's save: a copy written beside it and renamed over it
        copy = root / "labels.csv.tmp"
        copy.write_bytes((root / "labels.csv").read_bytes())
        os.replace(copy, root / "labels.csv")
        pngs = sorted(p.name for p in (root / "images").iterdir())
        for _ in range(2):
            with pytest.raises(ValueError, match=r"labels\.csv was replaced by another file "
                                                 r"since this session opened it.*the capture "
                                                 r"was not added"):
                app.append(frame(), gesture="left")
        assert sorted(p.name for p in (root / "images").iterdir()) == pngs  # no orphan PNG
        assert app.n_rows == 3
    assert len(listed(root)) == 3 and len(load_image_set(root, verify=False)) == 3


def test_a_labels_csv_deleted_or_truncated_refuses_the_capture(tmp_path):
    root = tmp_path / "set"
    with SetAppender(root, window=WIN) as app:
        app.append(frame(), gesture="left")
        app.append(frame(), gesture="left")
        size = (root / "labels.csv").stat().st_size
        os.truncate(root / "labels.csv", size - 5)  # in place: the last row torn
        with pytest.raises(ValueError, match=rf"changed size since this session last wrote "
                                             rf"it \({size - 5} bytes, expected {size}"):
            app.append(frame(), gesture="left")
        # another program appending a row of its own: also refused (the size moved)
        with open(root / "labels.csv", "ab") as fh:
            fh.write(b"\r\n")
        with pytest.raises(ValueError, match="changed size"):
            app.append(frame(), gesture="left")
    with SetAppender(tmp_path / "b", window=WIN) as app:
        app.append(frame(), gesture="left")
        (tmp_path / "b" / "labels.csv").unlink()
        with pytest.raises(ValueError, match="was deleted or renamed since this session"):
            app.append(frame(), gesture="left")


def test_appends_by_this_appender_alone_keep_passing_the_check(tmp_path):
    root = tmp_path / "set"
    with SetAppender(root, window=WIN) as app:
        for i in range(20):
            app.append(frame(i), gesture="left" if i % 2 else "right")
    with SetAppender(root, window=WIN) as app:  # continued: its size is read again
        app.append(frame(), object="cube")
    assert len(load_image_set(root, verify=False)) == 21


# -- item 21: continuing a set with a torn middle line ------------------------------------
def test_continuing_a_set_with_a_torn_middle_line_is_refused_naming_the_line(tmp_path):
    root = tmp_path / "set"
    with SetAppender(root, window=WIN) as app:
        for _ in range(3):
            app.append(frame(), gesture="left")
    lines = (root / "labels.csv").read_bytes().split(b"\r\n")
    lines[2] = lines[2][:12]  # the second row cut short, the third still after it
    (root / "labels.csv").write_bytes(b"\r\n".join(lines))
    with pytest.raises(ValueError, match=r"labels\.csv line 3: 1 cells, expected 6 .*"
                                         r"cannot continue the set"):
        SetAppender(root, window=WIN)


# -- item 11: window.json size unbounded ----------------------------------------------------
def test_a_window_json_with_a_huge_size_is_refused_naming_the_file_and_field(tmp_path):
    import json

    from vplnet.data import read_set_window
    from vplnet.data._set_window import MAX_WINDOW_PIXELS

    root = tmp_path / "set"
    with SetAppender(root, window=WIN) as app:
        app.append(frame(), gesture="left")
    (root / "window.json").write_text(json.dumps({"size": [30000, 30000]}))
    with bounded(2, 50):
        with pytest.raises(ValueError, match=r"window\.json: size \[30000, 30000\] is "
                                             r"900,000,000 pixels a window; at most "
                                             r"1,048,576"):
            read_set_window(root)
    (root / "window.json").write_text(json.dumps({"size": [1024, 1024]}))
    assert read_set_window(root).size == (1024, 1024) and 1024 * 1024 == MAX_WINDOW_PIXELS


# -- items 12 and 13: a labels.csv header of many columns, a file of millions of rows -------
def test_a_header_of_many_columns_is_checked_in_linear_time_and_named_briefly(tmp_path):
    root = tmp_path / "set"
    root.mkdir()
    cols = ["file", "gesture"] + [f"c{i}" for i in range(100_000)]
    (root / "labels.csv").write_text(",".join(cols) + "\n")
    with bounded(5, 400):
        with pytest.raises(ValueError) as e:
            load_image_set(root, verify=False)
    msg = str(e.value)
    assert "unknown column(s) ['c0', 'c1'," in msg and "and 99,990 more" in msg
    assert len(msg) < 600, len(msg)
    (root / "labels.csv").write_text(",".join(["file", "gesture"] + ["x"] * 100_000) + "\n")
    with bounded(5, 400), pytest.raises(ValueError, match=r"duplicate column\(s\) \['x'\]"):
        load_image_set(root, verify=False)


def test_a_labels_csv_of_millions_of_rows_is_refused_before_parsing(tmp_path):
    from vplnet.data._imageset import MAX_LABEL_LINES

    root = tmp_path / "set"
    root.mkdir()
    (root / "labels.csv").write_bytes(b"file,gesture\n" + b"a,b\n" * MAX_LABEL_LINES)
    with bounded(3, 60):
        with pytest.raises(ValueError, match=rf"label file {root / 'labels.csv'} has "
                                             rf"{MAX_LABEL_LINES + 1:,} lines; at most "
                                             rf"{MAX_LABEL_LINES - 1:,} rows"):
            load_image_set(root, verify=False)


def test_an_interrupt_during_the_rows_fsync_keeps_the_png_the_row_lists(tmp_path,
                                                                         monkeypatch):
    """SIGINT / SIGTERM (a KeyboardInterrupt or the handler's exception) can land in the
    row's fsync, after the row is written: the PNG it lists stays, so the set still loads
    (the cleanup of a refused capture removed it on any exception: 'labels.csv line 17
    (file images/000015.png): the file is missing' after a killed collect run)."""
    root = tmp_path / "set"
    with SetAppender(root, window=WIN) as app:
        app.append(frame(), gesture="left")
        real_fsync = os.fsync

        def interrupted(fd):
            if fd == app._fd:
                raise KeyboardInterrupt
            return real_fsync(fd)

        with monkeypatch.context() as m:
            m.setattr(os, "fsync", interrupted)
            with pytest.raises(KeyboardInterrupt):
                app.append(frame(), gesture="right")
    data = load_image_set(root)
    assert list(data.targets[:, 0]) == ["left", "right"]


@pytest.mark.parametrize("label", ["ri\u202eght", "le\x9bft", "u\u2028p", "a\u200bb"])
def test_a_set_refuses_a_class_label_that_is_not_printable_text(tmp_path, label):
    """Item 15: the set's own rule (SetAppender's classes and labels, which
    ``live --teach-classes`` goes through) refuses what collect --classes refuses."""
    with pytest.raises(ValueError, match=r"label .* has U\+[0-9A-F]{4}, not a printable "
                                         r"character"):
        SetAppender(tmp_path / "set", window=WIN, classes=[f"gesture:{label}"])
    with SetAppender(tmp_path / "ok", window=WIN, classes=["gesture:Ärger links"]) as app:
        app.append(frame(), gesture="Ärger links")
        with pytest.raises(ValueError, match=r"has U\+"):
            app.append(frame(), object=label)


def test_live_teach_classes_with_a_bidi_override_is_one_line(tmp_path, capsys):
    from vplnet import HandCameraClassifier
    from vplnet.cli import main
    from vplnet.data import make_hand_camera_set
    from vplnet.io import save_model

    data = make_hand_camera_set(30, 0, random_state=0)
    model = HandCameraClassifier(2, 4, 3, random_state=0).fit(data.X, data.targets)
    save_model(model, tmp_path / "m.npz")
    with SetAppender(tmp_path / "set", window=Window(), classes=["gesture:left"]) as app:
        app.append(frame(), gesture="left")
    assert main(["live", str(tmp_path / "m.npz"), "--source", "sim", "--teach",
                 str(tmp_path / "set"), "--teach-classes", "gesture:ri\u202eght",
                 "--no-reject-unknown", "--robot", "jsonl:" + str(tmp_path / "r.jsonl")]) == 2
    err = capsys.readouterr().err
    assert "--teach-classes" in err and "U+202E" in err and "Traceback" not in err, err
    assert "\u202e" not in err
