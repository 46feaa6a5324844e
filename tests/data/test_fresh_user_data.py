"""A fresh user's rough edges in reading image sets (issue 20, item 4): a file that is no
image, posing as ``x.png`` in a set, is named by its path and said what it is and what was
expected -- never Pillow's ``<_io.BufferedReader name=3>``."""

import numpy as np
import pytest
from PIL import Image

from vplnet.cli import main
from vplnet.data import ImageReadError, load_image_set, read_grey_image


def _set_with_a_text_file(root):
    (root / "images").mkdir(parents=True)
    rng = np.random.default_rng(0)
    for name in ("a.png", "b.png"):
        Image.fromarray(rng.integers(0, 256, (60, 80), dtype=np.uint8)).save(
            root / "images" / name)
    (root / "images" / "x.png").write_text("hello, these are my notes\n")
    (root / "labels.csv").write_text(
        "file,gesture\nimages/a.png,left\nimages/b.png,right\nimages/x.png,left\n")
    return root


def _check_message(message, path):
    assert "BufferedReader" not in message and "name=3" not in message
    assert "UnidentifiedImageError" not in message
    assert str(path) in message  # the file, by its path
    assert "not an image Pillow can read (expected PNG, JPEG" in message  # what was expected
    assert "it is text, starting b'hello, these are" in message  # what it is


def test_train_names_a_text_file_posing_as_png_by_its_path(tmp_path, capsys):
    root = _set_with_a_text_file(tmp_path / "SET")
    assert main(["train", str(root), "--out", str(tmp_path / "m.npz")]) == 1
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "Traceback" not in captured.out + captured.err
    assert len(err.splitlines()) == 1
    assert f"{root / 'labels.csv'} line 4 (file 'images/x.png')" in err
    _check_message(err, root / "images" / "x.png")
    assert not (tmp_path / "m.npz").exists()


def test_windows_of_an_unverified_set_name_the_text_file(tmp_path):
    root = _set_with_a_text_file(tmp_path / "SET")
    data = load_image_set(root, verify=False)  # only checks that the files exist
    with pytest.raises(ValueError) as err:
        data.windows()
    _check_message(str(err.value), root / "images" / "x.png")
    with pytest.raises(ValueError) as err:
        list(data.iter_batches(batch_size=2))
    _check_message(str(err.value), root / "images" / "x.png")


def test_skip_bad_lists_the_text_file_with_what_it_is(tmp_path):
    root = _set_with_a_text_file(tmp_path / "SET")
    data = load_image_set(root, skip_bad=True)
    assert len(data) == 2
    (skipped,) = data.skipped
    assert skipped.file == "images/x.png" and skipped.line == 4
    assert skipped.reason.startswith("not an image Pillow can read (expected PNG, JPEG")
    assert "it is text" in skipped.reason


@pytest.mark.parametrize("content, kind", [
    (b"", "it is empty (0 bytes)"),
    (b"%PDF-1.7\n%\xe2\xe3\xcf\xd3\n", "it is a PDF document"),
    (b"PK\x03\x04\x14\x00\x00\x00", "it is a ZIP archive"),
    (b"\x89MCAP0\r\n", "it is an MCAP file (a ROS 2 bag: read it with vplnet data from-bag)"),
    (b"\x00\x00\x00\x18ftypmp42\x00\x00\x00\x00", "it is an ISO media file (MP4"),
    (b"\x00\x01\x02\x03\xfe\xff\x80\x81", r"it starts with b'\x00\x01\x02\x03"),
])
def test_the_reader_says_what_a_non_image_file_is(tmp_path, content, kind):
    path = tmp_path / "frame.png"
    path.write_bytes(content)
    with pytest.raises(ImageReadError) as err:
        read_grey_image(path)
    assert err.value.path == path
    assert str(err.value).startswith(f"{path}: not an image Pillow can read (expected PNG, ")
    assert kind in err.value.reason
    assert "BufferedReader" not in str(err.value)
