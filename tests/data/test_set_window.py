"""vplnet.data.read_set_window / write_set_window: the window an image set stores."""

import pytest

from vplnet.data import WINDOW_FILE, Window, read_set_window, write_set_window


def test_a_stored_window_reads_back_and_none_removes_it(tmp_path):
    assert read_set_window(tmp_path) is None
    w = Window(rect=(0.125, 0.1, 0.75, 0.8), fit="stretch", normalize="zscore")
    path = write_set_window(tmp_path, w)
    assert path == tmp_path / WINDOW_FILE
    assert read_set_window(tmp_path) == w
    pixels = Window(rect=(80, 40, 480, 400))
    write_set_window(tmp_path, pixels)
    assert read_set_window(tmp_path) == pixels
    assert isinstance(read_set_window(tmp_path).rect[0], int)  # pixels stay pixels
    write_set_window(tmp_path, None)
    assert not path.exists() and read_set_window(tmp_path) is None
    write_set_window(tmp_path, None)  # nothing to remove: no error


@pytest.mark.parametrize("content, message", [
    ("{not json", "not a window file"),
    ('{"rect": [1, 2, 3]}', "not a window file"),
    ('{"colour": "red"}', r"unknown field\(s\) \['colour'\]"),
    ("[" * 100_000 + "]" * 100_000, "window"),
])
def test_a_bad_window_file_is_named(tmp_path, content, message):
    (tmp_path / WINDOW_FILE).write_text(content)
    with pytest.raises(ValueError, match=message) as info:
        read_set_window(tmp_path)
    assert str(tmp_path / WINDOW_FILE) in str(info.value)


def test_a_window_file_that_is_not_a_regular_file_is_refused(tmp_path):
    (tmp_path / WINDOW_FILE).mkdir()
    with pytest.raises(ValueError, match=str(tmp_path / WINDOW_FILE)):
        read_set_window(tmp_path)
