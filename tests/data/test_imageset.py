"""Labelled image sets: labels.csv, other CSV layouts, class folders, bad input, real data."""

import numpy as np
import pytest
from PIL import Image

from vplnet.data import ImageSet, Window, load_image_set


def write_png(path, value=128, size=(40, 30), mode="L"):
    """A small image of constant grey ``value`` (the colour is grey too)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    colour = {"L": value, "RGB": (value,) * 3, "RGBA": (value,) * 3 + (255,)}[mode]
    Image.new(mode, size, colour).save(path)
    return path


def write_set(tmp_path, csv_text, files=None):
    for name in files or []:
        write_png(tmp_path / name)
    (tmp_path / "labels.csv").write_text(csv_text)
    return tmp_path


GOOD = ("file,gesture,object,stability,group\n"
        "a.png,left,,,anna\n"
        "b.png,right,,,bert\n"
        "c.png,,cube,stable,anna\n"
        "d.png,,bolt,unstable,bert\n")


def test_native_layout(tmp_path):
    write_png(tmp_path / "a.png", 0)
    write_png(tmp_path / "b.png", 255)
    write_png(tmp_path / "c.png", 51, mode="RGB")
    write_png(tmp_path / "d.png", 102, mode="RGBA")
    (tmp_path / "labels.csv").write_text(GOOD)
    s = load_image_set(tmp_path)
    assert isinstance(s, ImageSet) and len(s) == 4 and s.n_skipped == 0
    assert s.files.tolist() == ["a.png", "b.png", "c.png", "d.png"]
    assert s.targets.tolist() == [["left", "", ""], ["right", "", ""],
                                  ["", "cube", "stable"], ["", "bolt", "unstable"]]
    assert s.groups.tolist() == ["anna", "bert", "anna", "bert"]
    assert s.lines.tolist() == [2, 3, 4, 5]
    assert s.class_counts() == {"gesture": {"left": 1, "right": 1},
                                "object": {"bolt": 1, "cube": 1},
                                "stability": {"stable": 1, "unstable": 1}}
    # mixed modes (L, RGB, RGBA) are all converted to grey the same way
    win = Window(size=(20, 15))
    X = s.windows(win)
    assert X.shape == (4, 300) and X.dtype == np.float32
    np.testing.assert_allclose(X.mean(axis=1), [0, 1, 0.2, 0.4], atol=1e-6)
    # batches stream the same rows
    batches = list(s.iter_batches(win, batch_size=3))
    assert [b[0].shape for b in batches] == [(3, 300), (1, 300)]
    np.testing.assert_array_equal(np.vstack([b[0] for b in batches]), X)
    np.testing.assert_array_equal(np.vstack([b[1] for b in batches]), s.targets)
    sub = s.select(s.targets[:, 1] != "")
    assert sub.files.tolist() == ["c.png", "d.png"] and sub.lines.tolist() == [4, 5]


def test_windows_match_window_on_the_pillow_grey_image(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (50, 100, 3), dtype=np.uint8)
    Image.fromarray(rgb).save(tmp_path / "x.png")
    Image.fromarray(rgb).save(tmp_path / "y.jpg", quality=95)
    (tmp_path / "labels.csv").write_text("file,object\nx.png,cube\ny.jpg,cube\n")
    s = load_image_set(tmp_path)
    X = s.windows()
    np.testing.assert_array_equal(X[0], Window().apply(rgb).ravel())  # same preprocessing
    np.testing.assert_allclose(X[1], X[0], atol=0.1)  # JPEG is lossy
    assert s.groups is None


def test_other_csv_layout_by_naming_columns(tmp_path):
    write_set(tmp_path, "path,kind,who,angle\nimg/a.png,five,3,0\nimg/b.png,fist,4,5\n",
              ["img/a.png", "img/b.png"])
    s = load_image_set(tmp_path, columns={"file": "path", "gesture": "kind", "group": "who"})
    assert s.targets[:, 0].tolist() == ["five", "fist"] and s.groups.tolist() == ["3", "4"]
    with pytest.raises(ValueError, match=r"no column\(s\) \['kind2'\]"):
        load_image_set(tmp_path, columns={"file": "path", "gesture": "kind2"})
    with pytest.raises(ValueError, match=r"unknown name\(s\) \['label'\]"):
        load_image_set(tmp_path, columns={"file": "path", "label": "kind"})


def test_folders_layout(tmp_path):
    for cls, n in (("cube", 2), ("bolt", 1)):
        for i in range(n):
            write_png(tmp_path / cls / f"{i}.png")
    (tmp_path / "cube" / "notes.txt").write_text("not an image")
    s = load_image_set(tmp_path, layout="folders", folders_as="object")
    assert s.files.tolist() == ["bolt/0.png", "cube/0.png", "cube/1.png"]
    assert s.targets.tolist() == [["", "bolt", ""], ["", "cube", ""], ["", "cube", ""]]
    (tmp_path / "nut").mkdir()
    with pytest.raises(ValueError, match="class folder 'nut' holds no images"):
        load_image_set(tmp_path, layout="folders")
    s = load_image_set(tmp_path, layout="folders", skip_bad=True)
    assert s.n_skipped == 1 and s.skipped[0].reason == "empty class folder"
    assert s.class_counts()["gesture"] == {"bolt": 1, "cube": 2}


def test_truncated_image(tmp_path):
    write_set(tmp_path, GOOD, ["a.png", "b.png", "c.png", "d.png"])
    rng = np.random.default_rng(0)
    Image.fromarray(rng.integers(0, 256, (60, 80), dtype=np.uint8)).save(tmp_path / "b.png")
    data = (tmp_path / "b.png").read_bytes()
    (tmp_path / "b.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"labels.csv line 3 \(file 'b.png'\): cannot read"):
        load_image_set(tmp_path)
    s = load_image_set(tmp_path, skip_bad=True)
    assert s.files.tolist() == ["a.png", "c.png", "d.png"]
    assert s.n_skipped == 1 and s.skipped[0][:2] == ("b.png", 3)
    # without verification the truncation shows when the window is computed, named as well
    lazy = load_image_set(tmp_path, verify=False)
    with pytest.raises(ValueError, match=r"line 3 \(file 'b.png'\): cannot read"):
        lazy.windows()


def test_missing_file(tmp_path):
    write_set(tmp_path, GOOD, ["a.png", "b.png", "d.png"])
    with pytest.raises(ValueError, match=r"line 4 \(file 'c.png'\): the file is missing"):
        load_image_set(tmp_path)
    s = load_image_set(tmp_path, skip_bad=True)
    assert len(s) == 3 and s.skipped[0] == ("c.png", 4, "the file is missing")


def test_unknown_column(tmp_path):
    write_set(tmp_path, "file,gesture,stabilty\na.png,left,\n", ["a.png"])
    with pytest.raises(ValueError, match=r"line 1: unknown column\(s\) \['stabilty'\]"):
        load_image_set(tmp_path)


def test_gesture_row_with_stability(tmp_path):
    write_set(tmp_path, GOOD.replace("b.png,right,,,", "b.png,right,,stable,"),
              ["a.png", "b.png", "c.png", "d.png"])
    with pytest.raises(ValueError, match=r"line 3 \(file 'b.png'\) is a gesture \('right'\) "
                                         r"but carries a stability \('stable'\)"):
        load_image_set(tmp_path)
    s = load_image_set(tmp_path, skip_bad=True)
    assert s.files.tolist() == ["a.png", "c.png", "d.png"]
    assert "stability applies to objects" in s.skipped[0].reason


def test_gesture_and_object_and_partial_stability(tmp_path):
    write_set(tmp_path, GOOD.replace("a.png,left,,,", "a.png,left,cube,,"),
              ["a.png", "b.png", "c.png", "d.png"])
    with pytest.raises(ValueError, match=r"line 2 \(file 'a.png'\) carries both"):
        load_image_set(tmp_path)
    write_set(tmp_path, GOOD.replace("d.png,,bolt,unstable,", "d.png,,bolt,,"))
    with pytest.raises(ValueError, match=r"line 5 \(file 'd.png'\) is an object \('bolt'\) "
                                         "without a stability label"):
        load_image_set(tmp_path)
    assert load_image_set(tmp_path, skip_bad=True).files.tolist() == ["a.png", "b.png", "c.png"]


def test_other_table_problems(tmp_path):
    write_set(tmp_path, GOOD + "a.png,left,,,anna\n", ["a.png", "b.png", "c.png", "d.png"])
    with pytest.raises(ValueError, match=r"line 6 \(file 'a.png'\): listed twice"):
        load_image_set(tmp_path)
    write_set(tmp_path, GOOD + "e.png,left\n")
    with pytest.raises(ValueError, match="line 6: 2 field"):
        load_image_set(tmp_path)
    write_set(tmp_path, "file,gesture\n")
    with pytest.raises(ValueError, match="no images"):
        load_image_set(tmp_path)
    write_set(tmp_path, "file,gesture\nz.png,left\n")
    with pytest.raises(ValueError, match=r"no images; all 1 entries were skipped as bad, the "
                                         r"first \('z.png', line 2\): the file is missing"):
        load_image_set(tmp_path, skip_bad=True)
    with pytest.raises(ValueError, match="label file .*other.csv is missing"):
        load_image_set(tmp_path, labels="other.csv")
    with pytest.raises(ValueError, match="does not exist"):
        load_image_set(tmp_path / "nowhere")
    write_set(tmp_path, GOOD)
    with pytest.raises(ValueError, match="batch_size=0"):
        next(load_image_set(tmp_path).iter_batches(batch_size=0))


def test_window_problem_names_the_file(tmp_path):
    write_set(tmp_path, GOOD, ["a.png", "b.png", "c.png", "d.png"])  # 40 x 30 images
    with pytest.raises(ValueError, match=r"line 2 \(file 'a.png'\): Window rect=.*outside"):
        load_image_set(tmp_path).windows(Window(rect=(0, 0, 50, 10)))


def test_wide_mode_is_rejected(tmp_path):
    Image.fromarray(np.full((10, 10), 1000, dtype=np.uint16)).save(tmp_path / "a.png")
    (tmp_path / "labels.csv").write_text("file,object\na.png,cube\n")
    with pytest.raises(ValueError, match=r"line 2 \(file 'a.png'\).*not 8 bit"):
        load_image_set(tmp_path)


def test_labels_file_not_changed(tmp_path):
    write_set(tmp_path, GOOD.replace("b.png,right,,,", "b.png,right,,stable,"),
              ["a.png", "b.png", "c.png", "d.png"])
    before = (tmp_path / "labels.csv").read_bytes()
    columns = {"gesture": "gesture"}
    load_image_set(tmp_path, columns=columns, skip_bad=True)
    assert (tmp_path / "labels.csv").read_bytes() == before and columns == {"gesture": "gesture"}


def test_lsa16(lsa16_dir):
    s = load_image_set(lsa16_dir, columns={"gesture": "class_name", "group": "subject"})
    assert len(s) == 800 and s.n_skipped == 0
    counts = s.class_counts()
    assert len(counts["gesture"]) == 16 and set(counts["gesture"].values()) == {50}
    assert counts["object"] == {} and counts["stability"] == {}
    assert sorted(set(s.groups), key=int) == [str(i) for i in range(1, 11)]
    X = s.select(np.arange(0, 800, 40)).windows()
    assert X.shape == (20, 4779) and X.dtype == np.float32
    assert 0.0 <= X.min() and X.max() <= 1.0 and X.std() > 0.05


def test_coil100_a(coil100_a_dir):
    s = load_image_set(coil100_a_dir, columns={"object": "object"}, verify=False)
    assert len(s) == 3498
    counts = s.class_counts()["object"]
    assert sorted(counts, key=int) == [str(i) for i in range(2, 51)]
    X, Y = next(s.iter_batches(Window(), batch_size=64))
    assert X.shape == (64, 4779) and (Y[:, 1] == "2").all()
    # 128 x 128 frames are letterboxed: 59 x 59 in the middle, black columns at the sides
    assert X.reshape(64, 59, 81)[:, :, :11].max() == 0.0


def test_pose_column_and_pose_indices(tmp_path):
    from vplnet.data import write_image_set

    text = ("file,gesture,object,stability,pose\n"
            "a.png,left,,,\n"
            "b.png,left,,,\n"
            "c.png,,cube,,90\n"
            "d.png,,cube,,0\n"
            "e.png,,cube,,45.5\n"
            "f.png,,bolt,,10\n"
            "g.png,,cube,,\n")
    s = load_image_set(write_set(tmp_path, text, [f"{c}.png" for c in "abcdefg"]))
    np.testing.assert_array_equal(s.poses, [np.nan, np.nan, 90, 0, 45.5, 10, np.nan])
    # ranked within each class; images without a pose follow in file order
    assert s.pose_indices().tolist() == [0, 1, 2, 0, 1, 0, 3]
    assert s.select([2, 3]).poses.tolist() == [90.0, 0.0]
    out = write_image_set(s, tmp_path / "copy")
    again = load_image_set(out.parent)
    np.testing.assert_array_equal(again.poses, s.poses)
    assert "pose" in out.read_text().splitlines()[0]


def test_bad_pose_names_the_line(tmp_path):
    text = "file,object,pose\na.png,cube,0\nb.png,cube,left\n"
    root = write_set(tmp_path, text, ["a.png", "b.png"])
    with pytest.raises(ValueError, match=r"line 3 \(file 'b.png'\): pose 'left' is not a "
                                         "number"):
        load_image_set(root)
    s = load_image_set(root, skip_bad=True)
    assert len(s) == 1 and "is not a number" in s.skipped[0].reason


def test_coil100_angles_as_poses(coil100_a_dir):
    s = load_image_set(coil100_a_dir, columns={"object": "object", "pose": "angle_deg"})
    idx = s.pose_indices()
    # views 5 degrees apart (a few missing in this part of COIL-100): the index is the rank
    # of the angle among the object's angles
    for o in np.unique(s.targets[:, 1]):
        rows = s.targets[:, 1] == o
        angles = np.sort(s.poses[rows])
        np.testing.assert_array_equal(idx[rows], np.searchsorted(angles, s.poses[rows]))
    assert idx.max() == 71
