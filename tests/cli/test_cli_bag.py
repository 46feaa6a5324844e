"""`vplnet data from-bag` and `vplnet data topics` on real files: ROS 2 bags written in the
tests with the mcap and mcap_ros2 writers (CDR-encoded sensor_msgs/msg/CompressedImage PNG
frames and sensor_msgs/msg/Image), made into image sets through `vplnet.cli.main`, labelled
with --label, trained on with `vplnet train`; every refused value with its message."""

import csv
import json
import os

import numpy as np
import pytest
from PIL import Image
from ros_bags import COMPRESSED_TYPE, IMAGE_TYPE, STRING_TYPE, make_frame, raw_image, write_bag

from vplnet.cli import main
from vplnet.data import Window, encode_compressed_image, load_image_set
from vplnet.io import model_info

pytest.importorskip("mcap_ros2")

TOPIC = "/hand/image/compressed"
T0 = 1_700_000_000_000_000_000
SECOND = 1_000_000_000


def scene_frame(kind, i, height=48, width=64):
    """A frame of one of two scenes: ``"bar"`` (a bright vertical bar) or ``"blob"`` (a
    bright square), shifted a little with ``i``, on deterministic noise."""
    rng = np.random.default_rng(1000 + i)
    f = rng.integers(0, 60, size=(height, width, 3)).astype(np.uint8)
    s = i % 4
    if kind == "bar":
        f[4:height - 4, 20 + s:30 + s] = 230
    else:
        f[14 + s:34 + s, 24:44] = 230
    return f


def png_bag(path, n=36, *, topic=TOPIC, kind="bar", extra=(), frames=None):
    """``n`` PNG CompressedImage frames on ``topic``, one a second from T0."""
    frames = frames if frames is not None else [scene_frame(kind, i) for i in range(n)]
    msgs = [(topic, COMPRESSED_TYPE,
             encode_compressed_image(f, stamp_ns=T0 + i * SECOND - 10**6), T0 + i * SECOND)
            for i, f in enumerate(frames)]
    write_bag(path, [*extra, *msgs])
    return frames


def read_labels(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# -- the acceptance bar ---------------------------------------------------------------------

def test_a_36_frame_png_bag_becomes_a_set_of_36_images_and_a_labels_csv(tmp_path, capsys,
                                                                         monkeypatch):
    monkeypatch.chdir(tmp_path)
    frames = png_bag(tmp_path / "bag.mcap")
    code = main(["data", "from-bag", "bag.mcap", "--topic", TOPIC, "--out", "set2"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    names = sorted(os.listdir(tmp_path / "set2" / "images"))
    assert names == [f"{i:06d}.png" for i in range(36)]
    rows = read_labels(tmp_path / "set2" / "labels.csv")
    assert len(rows) == 36
    assert list(rows[0]) == ["file", "stamp", "gesture", "object", "stability", "group",
                             "pose"]
    assert rows[5]["file"] == "images/000005.png"
    assert rows[5]["stamp"] == str(T0 + 5 * SECOND - 10**6)
    assert all(r["gesture"] == r["object"] == "" for r in rows)
    for i in (0, 17, 35):  # lossless
        got = np.asarray(Image.open(tmp_path / "set2" / "images" / f"{i:06d}.png"))
        np.testing.assert_array_equal(got, frames[i])
    line = captured.out.strip()
    assert line == (f"wrote 36 images of {TOPIC} from bag.mcap to set2 "
                    f"({os.path.join('set2', 'labels.csv')}: label columns empty, to be "
                    "filled in)")
    assert not (tmp_path / "set2" / "window.json").exists()
    # the progress bar is on stderr, and ends at 36 of 36
    assert "vplnet data from-bag" in captured.err and "36/36" in captured.err


def test_from_bag_sets_labelled_with_label_train_and_predict(tmp_path, capsys):
    png_bag(tmp_path / "left.mcap", 24, kind="bar")
    png_bag(tmp_path / "cube.mcap", 24, kind="blob")
    assert main(["data", "from-bag", str(tmp_path / "left.mcap"), "--out",
                 str(tmp_path / "left"), "--label", "gesture=left", "--label",
                 "group=session1", "--quiet"]) == 0
    out = capsys.readouterr()
    assert out.err == ""  # --quiet: no bar
    assert "labels gesture=left, group=session1" in out.out
    assert main(["data", "from-bag", str(tmp_path / "cube.mcap"), "--topic", TOPIC,
                 "--out", str(tmp_path / "cube"), "--label", "object=cube",
                 "--label", "stability=stable", "--quiet"]) == 0
    rows = read_labels(tmp_path / "cube" / "labels.csv")
    assert {(r["object"], r["stability"], r["gesture"]) for r in rows} == \
        {("cube", "stable", "")}
    capsys.readouterr()
    assert main(["data", "mix", "--gestures", str(tmp_path / "left"), "--objects",
                 str(tmp_path / "cube"), "--out", str(tmp_path / "mix")]) == 0
    capsys.readouterr()
    model = tmp_path / "m.npz"
    assert main(["train", str(tmp_path / "mix"), "--out", str(model), "--preset", "paper",
                 "--n-vq", "2", "--n-pca", "3", "--n-llm", "2"]) == 0
    assert "48 windows: 24 gestures (1 class), 24 objects (1 class" \
        in capsys.readouterr().out
    assert main(["predict", str(model), str(tmp_path / "left" / "images" / "000003.png"),
                 ]) == 0
    assert "gesture left" in capsys.readouterr().out


def test_a_set_of_one_bag_is_labelled_and_train_asks_for_a_second_class(tmp_path, capsys):
    # one bag per class, the labels of the set filled with --label: the set is read as
    # labelled; on its own it is one class, which train refuses (issue 20), naming it and
    # the mix that makes a set to train on
    png_bag(tmp_path / "bag.mcap", 36)
    assert main(["data", "from-bag", str(tmp_path / "bag.mcap"), "--out",
                 str(tmp_path / "set2"), "--label", "gesture=left", "--quiet"]) == 0
    s = load_image_set(tmp_path / "set2")
    assert s.class_counts()["gesture"] == {"left": 36}
    capsys.readouterr()
    code = main(["train", str(tmp_path / "set2"), "--out", str(tmp_path / "m.npz"),
                 "--preset", "paper", "--n-vq", "2", "--n-pca", "3", "--n-llm", "2"])
    captured = capsys.readouterr()
    assert code == 1, captured.err
    assert (f"DATASET {tmp_path / 'set2'} (read as --layout csv) yields 1 class, gesture "
            "'left' (36 windows)") in captured.err
    assert "vplnet data mix" in captured.err and len(captured.err.strip().splitlines()) == 1
    assert not (tmp_path / "m.npz").exists()


# -- topics ---------------------------------------------------------------------------------

def two_topic_bag(path):
    other = [("/chatter", STRING_TYPE, {"data": "hello"}, T0)]
    raw = [("/hand/image_raw", IMAGE_TYPE,
            raw_image(make_frame(12, 16, channels=1, seed=i), "mono8",
                      stamp_ns=T0 + i * SECOND), T0 + i * SECOND) for i in range(3)]
    png_bag(path, 5, extra=[*other, *raw])


def test_without_topic_the_bag_s_one_image_topic_is_taken(tmp_path, capsys):
    png_bag(tmp_path / "b.mcap", 4, extra=[("/chatter", STRING_TYPE, {"data": "x"}, T0)])
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out",
                 str(tmp_path / "s"), "--quiet"]) == 0
    assert f"wrote 4 images of {TOPIC}" in capsys.readouterr().out


def test_without_topic_several_image_topics_are_listed(tmp_path, capsys):
    two_topic_bag(tmp_path / "b.mcap")
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out",
                 str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"vplnet data: error: BAG {tmp_path / 'b.mcap'} has 2 image topics: "
                   f"{TOPIC} (sensor_msgs/msg/CompressedImage, 5 messages), "
                   "/hand/image_raw (sensor_msgs/msg/Image, 3 messages); choose one with "
                   "--topic")
    assert not (tmp_path / "s").exists()
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--topic",
                 "/hand/image_raw", "--out", str(tmp_path / "s"), "--quiet"]) == 0
    assert "wrote 3 images of /hand/image_raw" in capsys.readouterr().out


def test_a_bag_without_image_topics(tmp_path, capsys):
    write_bag(tmp_path / "b.mcap", [("/chatter", STRING_TYPE, {"data": "x"}, T0)])
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out",
                 str(tmp_path / "s")]) == 2
    assert capsys.readouterr().err.strip() == (
        f"vplnet data: error: BAG {tmp_path / 'b.mcap'} has no image topic "
        "(sensor_msgs/msg/Image or CompressedImage)")
    assert main(["data", "topics", str(tmp_path / "b.mcap")]) == 0
    assert capsys.readouterr().out.strip() == (
        f"{tmp_path / 'b.mcap'}: no image topic (sensor_msgs/msg/Image or CompressedImage)")


def test_data_topics_lists_the_image_topics(tmp_path, capsys):
    two_topic_bag(tmp_path / "b.mcap")
    assert main(["data", "topics", str(tmp_path / "b.mcap")]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"{TOPIC}  sensor_msgs/msg/CompressedImage  5 messages",
        "/hand/image_raw  sensor_msgs/msg/Image  3 messages"]


def test_a_topic_that_is_not_an_image_topic_is_refused_with_the_library_s_words(tmp_path,
                                                                                capsys):
    two_topic_bag(tmp_path / "b.mcap")
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--topic", "/chatter",
                 "--out", str(tmp_path / "s")]) == 1
    err = capsys.readouterr().err
    assert "no image topic '/chatter'; /chatter is std_msgs/msg/String, not an image " \
           "topic; its image topics:" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


# -- the range, the labels, the outputs -----------------------------------------------------

def test_every_start_and_end_select_frames(tmp_path, capsys):
    png_bag(tmp_path / "b.mcap", 36)
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out", str(tmp_path / "s"),
                 "--start", "10", "--end", "20", "--every", "3", "--quiet"]) == 0
    assert "wrote 4 images" in capsys.readouterr().out
    stamps = [int(r["stamp"]) for r in read_labels(tmp_path / "s" / "labels.csv")]
    assert stamps == [T0 + k * SECOND - 10**6 for k in (10, 13, 16, 19)]


@pytest.mark.parametrize("argv, message", [
    (["--every", "0"], "argument --every: 0 should be a positive integer"),
    (["--every", "x"], "argument --every: 'x' is not an integer"),
    (["--start", "-1"], "argument --start: -1.0 should be >= 0"),
    (["--end", "soon"], "argument --end: 'soon' is not a number"),
    (["--start", "5", "--end", "5"],
     "--end 5 is not after --start 5; expected START < END (seconds from the bag's first "
     "message)"),
    (["--label", "object"], "argument --label: 'object' is not COLUMN=VALUE; write e.g. "
                            "object=cube or gesture=left"),
    (["--label", "colour=red"], "argument --label: 'colour' is not a label column; expected "
                                "one of gesture, object, stability, group, pose"),
    (["--label", "object="], "argument --label: 'object=' gives object no value; write e.g. "
                             "object=cube (leave --label out for an empty column, to be "
                             "filled in)"),
    (["--label", "object=cube", "--label", "object=ball"],
     "--label object= is given twice ('cube' and 'ball'); give each column once"),
])
def test_bad_values_are_bad_usage_naming_the_flag(tmp_path, capsys, argv, message):
    png_bag(tmp_path / "b.mcap", 3)
    code = main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out", str(tmp_path / "s"),
                 *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err, err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("label, message", [
    ("stability=stable", "--label has neither a gesture nor an object label"),
    ("gesture=left --label object=cube",
     "--label carries both a gesture ('left') and an object ('cube'); a window shows either "
     "a gesture or an object in the grip"),
    ("pose=left", "--label pose='left'; expected a finite number (an angle, a frame "
                  "index)"),
])
def test_the_library_s_label_rules_in_the_options_words(tmp_path, capsys, label, message):
    png_bag(tmp_path / "b.mcap", 3)
    code = main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out", str(tmp_path / "s"),
                 *(a for part in label.split(" --label ") for a in ("--label", part))])
    err = capsys.readouterr().err
    assert code == 1
    assert len(err.strip().splitlines()) == 1 and "labels" not in err, err
    assert message in err, err


def test_a_range_without_frames_and_a_refused_out(tmp_path, capsys):
    png_bag(tmp_path / "b.mcap", 3)
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out", str(tmp_path / "s"),
                 "--start", "100"]) == 1
    err = capsys.readouterr().err
    assert f"no frame of {TOPIC} in the range --start 100.0 (seconds" in err
    assert "None" not in err
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("x")
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out",
                 str(tmp_path / "full")]) == 2  # an output refused for its place
    assert (f"--out {tmp_path / 'full'}: folder is not empty; choose an empty one or pass "
            "--overwrite") in capsys.readouterr().err
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out",
                 str(tmp_path / "full"), "--overwrite", "--quiet"]) == 0
    assert len(read_labels(tmp_path / "full" / "labels.csv")) == 3
    (tmp_path / "file").write_text("x")
    assert main(["data", "from-bag", str(tmp_path / "b.mcap"), "--out",
                 str(tmp_path / "file")]) == 2
    assert f"--out {tmp_path / 'file'}: exists and is not a folder" in capsys.readouterr().err


def test_a_missing_bag_a_foreign_file_and_out_over_the_bag(tmp_path, capsys):
    assert main(["data", "from-bag", str(tmp_path / "nope.mcap"), "--out",
                 str(tmp_path / "s")]) == 2
    assert f"BAG {tmp_path / 'nope.mcap'} does not exist" in capsys.readouterr().err
    (tmp_path / "x.mcap").write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    assert main(["data", "from-bag", str(tmp_path / "x.mcap"), "--topic", TOPIC, "--out",
                 str(tmp_path / "s")]) == 1
    err = capsys.readouterr().err
    assert "a ROS 1 bag; convert it to MCAP first" in err and "Traceback" not in err
    folder = tmp_path / "rosbag"
    folder.mkdir()
    png_bag(folder / "rosbag_0.mcap", 2)
    assert main(["data", "from-bag", str(folder), "--out", str(folder / "set")]) == 2
    assert "--out" in capsys.readouterr().err
    assert not (folder / "set").exists()


def test_a_truncated_bag_warns_in_one_line_and_writes_its_complete_chunks(tmp_path, capsys):
    frames = [scene_frame("bar", i) for i in range(30)]
    msgs = [(TOPIC, COMPRESSED_TYPE, encode_compressed_image(f, stamp_ns=T0 + i * SECOND),
             T0 + i * SECOND) for i, f in enumerate(frames)]
    write_bag(tmp_path / "full.mcap", msgs, chunk_size=4096)
    data = (tmp_path / "full.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[:len(data) * 2 // 3])
    code = main(["data", "from-bag", str(tmp_path / "cut.mcap"), "--topic", TOPIC, "--out",
                 str(tmp_path / "s"), "--quiet"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    warnings = [line for line in captured.err.splitlines() if "warning" in line]
    assert len(warnings) == 1, captured.err
    assert warnings[0].startswith("vplnet data: warning: ")
    assert "TruncatedBagWarning" not in warnings[0]
    n = len(read_labels(tmp_path / "s" / "labels.csv"))
    assert 0 < n < 30
    assert f"wrote {n} images" in captured.out


# -- --rect, --fit and --normalize: stored with the set -------------------------------------

def _second_class(labels):
    """Relabel the second half of a bag set's rows ``gesture=right``."""
    rows = read_labels(labels)
    for r in rows[len(rows) // 2:]:
        r["gesture"] = "right"
    with open(labels, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def test_rect_is_stored_with_the_set_and_train_cuts_with_it(tmp_path, capsys):
    png_bag(tmp_path / "bag.mcap", 12)
    assert main(["data", "from-bag", str(tmp_path / "bag.mcap"), "--out",
                 str(tmp_path / "set"), "--label", "gesture=left", "--rect", "8,4,48,40",
                 "--fit", "stretch", "--quiet"]) == 0
    out = capsys.readouterr().out
    window_file = tmp_path / "set" / "window.json"
    assert f"; {window_file}: 81 x 59 from rect (8, 4, 48, 40) (pixels), stretch)" in out
    stored = json.loads(window_file.read_text())
    want = Window(rect=(8, 4, 48, 40), fit="stretch")
    assert Window.from_dict(stored) == want
    # the frames are written whole
    assert Image.open(tmp_path / "set" / "images" / "000000.png").size == (64, 48)
    _second_class(tmp_path / "set" / "labels.csv")  # a one-class set is not trained on
    assert main(["train", str(tmp_path / "set"), "--out", str(tmp_path / "m.npz"),
                 "--preset", "paper", "--n-vq", "2", "--n-pca", "3", "--n-llm", "2"]) == 0
    assert "(cut as 81 x 59 from rect (8, 4, 48, 40) (pixels), stretch)" \
        in capsys.readouterr().out
    assert Window.from_dict(model_info(tmp_path / "m.npz")["window"]) == want
    # a flag given to train overrides the stored window field by field
    assert main(["train", str(tmp_path / "set"), "--out", str(tmp_path / "m2.npz"),
                 "--preset", "paper", "--n-vq", "2", "--n-pca", "3", "--n-llm", "2",
                 "--fit", "letterbox"]) == 0
    assert Window.from_dict(model_info(tmp_path / "m2.npz")["window"]) == \
        Window(rect=(8, 4, 48, 40), fit="letterbox")


def test_overwrite_without_rect_removes_the_old_window(tmp_path, capsys):
    png_bag(tmp_path / "bag.mcap", 3)
    assert main(["data", "from-bag", str(tmp_path / "bag.mcap"), "--out",
                 str(tmp_path / "set"), "--rect", "0.1,0.1,0.8,0.8", "--quiet"]) == 0
    assert Window.from_dict(json.loads((tmp_path / "set" / "window.json").read_text())) == \
        Window(rect=(0.1, 0.1, 0.8, 0.8))
    assert main(["data", "from-bag", str(tmp_path / "bag.mcap"), "--out",
                 str(tmp_path / "set"), "--overwrite", "--quiet"]) == 0
    assert not (tmp_path / "set" / "window.json").exists()


def test_a_pixel_rect_outside_the_frames_is_refused_before_writing(tmp_path, capsys):
    png_bag(tmp_path / "bag.mcap", 3)
    assert main(["data", "from-bag", str(tmp_path / "bag.mcap"), "--out",
                 str(tmp_path / "set"), "--rect", "40,0,32,48"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"vplnet data: error: --rect 40,0,32,48 reaches outside the 64 x 48 frames of "
        f"{TOPIC} (x + w = 72, y + h = 48); choose a rectangle inside them, or give it as "
        "fractions (e.g. 0.1,0.1,0.8,0.8)")
    assert not (tmp_path / "set").exists()


def test_data_mix_passes_on_the_window_its_inputs_share_and_refuses_different_ones(
        tmp_path, capsys):
    png_bag(tmp_path / "left.mcap", 12, kind="bar")
    png_bag(tmp_path / "cube.mcap", 12, kind="blob")
    for name, label in (("left", "gesture=left"), ("cube", "object=cube")):
        assert main(["data", "from-bag", str(tmp_path / f"{name}.mcap"), "--out",
                     str(tmp_path / name), "--label", label, "--rect", "0.1,0.0,0.8,1.0",
                     "--quiet"]) == 0
    capsys.readouterr()
    assert main(["data", "mix", "--gestures", str(tmp_path / "left"), "--objects",
                 str(tmp_path / "cube"), "--out", str(tmp_path / "mix")]) == 0
    window = Window(rect=(0.1, 0.0, 0.8, 1.0))
    assert f"; {tmp_path / 'mix' / 'window.json'}: 81 x 59 from rect (0.1, 0, 0.8, 1) " \
           "(fractions of the frame), letterbox" in capsys.readouterr().out
    assert Window.from_dict(json.loads((tmp_path / "mix" / "window.json").read_text())) == \
        window
    assert main(["train", str(tmp_path / "mix"), "--out", str(tmp_path / "m.npz"),
                 "--preset", "paper", "--n-vq", "2", "--n-pca", "3", "--n-llm", "2"]) == 0
    assert Window.from_dict(model_info(tmp_path / "m.npz")["window"]) == window
    capsys.readouterr()
    # another window on one input: refused, before anything is written
    assert main(["data", "from-bag", str(tmp_path / "cube.mcap"), "--out",
                 str(tmp_path / "cube"), "--label", "object=cube", "--overwrite",
                 "--quiet"]) == 0
    capsys.readouterr()
    assert main(["data", "mix", "--gestures", str(tmp_path / "left"), "--objects",
                 str(tmp_path / "cube"), "--out", str(tmp_path / "mix2")]) == 2
    assert capsys.readouterr().err.strip() == (
        f"vplnet data: error: the inputs store different windows (--gestures "
        f"{tmp_path / 'left'}: 81 x 59 from rect (0.1, 0, 0.8, 1) (fractions of the frame), "
        f"letterbox; --objects {tmp_path / 'cube'}: no window.json); the images of one set "
        "are cut with one window: make the sets with the same --rect, --fit and --normalize")
    assert not (tmp_path / "mix2").exists()
