"""read_grey_image: the one public image reader, with the bounds every reader applies."""

import os

import numpy as np
import pytest
from PIL import Image

from vplnet.data import IMAGE_SUFFIXES, ImageReadError, read_grey_image


def test_a_colour_image_is_read_as_8_bit_grey(tmp_path):
    rgb = np.zeros((5, 7, 3), dtype=np.uint8)
    rgb[..., 0] = 255  # pure red: Pillow's ITU-R 601-2 luma gives 76
    path = tmp_path / "red.png"
    Image.fromarray(rgb).save(path)
    grey = read_grey_image(path)
    assert grey.shape == (5, 7) and grey.dtype == np.uint8
    np.testing.assert_array_equal(grey, 76)
    assert ".png" in IMAGE_SUFFIXES and ".jpg" in IMAGE_SUFFIXES


def test_a_missing_file_names_the_path_and_why(tmp_path):
    path = tmp_path / "nothing.png"
    with pytest.raises(ImageReadError, match="nothing.png: the file is missing") as err:
        read_grey_image(path)
    assert err.value.path == path and err.value.reason == "the file is missing"


def test_a_file_that_is_no_image_is_an_error_not_a_traceback(tmp_path):
    path = tmp_path / "notes.png"
    path.write_text("not an image")
    with pytest.raises(ImageReadError, match=r"notes.png: not an image Pillow can read "):
        read_grey_image(path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_a_fifo_is_refused_without_blocking(tmp_path):
    path = tmp_path / "frames.png"
    os.mkfifo(path)
    with pytest.raises(ImageReadError, match="frames.png: .*FIFO"):
        read_grey_image(path)


def test_16_bit_images_are_refused_by_name(tmp_path):
    path = tmp_path / "deep.png"
    Image.fromarray(np.full((4, 4), 40000, dtype=np.uint16)).save(path)
    with pytest.raises(ImageReadError, match="not 8 bit per channel"):
        read_grey_image(path)
