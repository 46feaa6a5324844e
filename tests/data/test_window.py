"""Window: grey conversion, processing rectangle, letterbox / stretch, normalisation, JSON."""

import json

import numpy as np
import pytest
from PIL import Image

from vplnet.data import Window


def half_image():
    """100 x 50 (width x height) uint8: left half black, right half white."""
    a = np.zeros((50, 100), dtype=np.uint8)
    a[:, 50:] = 255
    return a


def test_letterbox_reference_values():
    a = half_image()
    before = a.copy()
    w = Window().apply(a)
    np.testing.assert_array_equal(a, before)  # input unchanged
    assert w.shape == (59, 81) and w.dtype == np.float32
    # scale min(81/100, 59/50) = 0.81 -> 81 x 41 (40.5 rounded half up), rows 9..49
    expected = np.zeros((59, 81), dtype=np.float32)
    expected[9:50, 41:] = 1.0
    expected[9:50, 40] = 0.5  # box filter: column 40 covers source columns 49.4..50.6
    np.testing.assert_allclose(w, expected, atol=1e-6)


def test_stretch_is_box_average_when_halving():
    rng = np.random.default_rng(0)
    a = rng.random((118, 162)).astype(np.float32)
    ref = a.reshape(59, 2, 81, 2).mean(axis=(1, 3))
    np.testing.assert_allclose(Window(fit="stretch").apply(a), ref, atol=1e-6)
    # letterbox of an image with the window's aspect is the same
    np.testing.assert_allclose(Window().apply(a), ref, atol=1e-6)


def test_stretch_fills_the_window():
    w = Window(fit="stretch").apply(np.full((50, 100), 255, dtype=np.uint8))
    np.testing.assert_allclose(w, 1.0, atol=1e-6)


def test_rgb_uint8_matches_pillow_grey_and_float_rgb_agrees():
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    grey = np.asarray(Image.fromarray(rgb).convert("L"))
    win = Window(size=(60, 40))
    np.testing.assert_array_equal(win.apply(rgb), grey.astype(np.float32) / 255)
    rgba = np.dstack([rgb, np.full((40, 60), 7, dtype=np.uint8)])
    np.testing.assert_array_equal(win.apply(rgba), win.apply(rgb))  # alpha ignored
    as_float = win.apply(rgb.astype(np.float64) / 255)
    np.testing.assert_allclose(as_float, win.apply(rgb), atol=1 / 255)  # Pillow rounds to 8 bit
    lum = (rgb.astype(np.float64) / 255) @ [0.299, 0.587, 0.114]
    np.testing.assert_allclose(as_float, lum, atol=1e-6)


def test_fraction_and_pixel_rect_agree():
    rng = np.random.default_rng(2)
    a = rng.integers(0, 256, (200, 300), dtype=np.uint8)
    pixels = Window(rect=(30, 20, 150, 100)).apply(a)
    fractions = Window(rect=(0.1, 0.1, 0.5, 0.5)).apply(a)
    np.testing.assert_array_equal(pixels, fractions)
    np.testing.assert_array_equal(Window(rect=(0.0, 0.0, 1.0, 1.0)).apply(a), Window().apply(a))
    # the crop is what is resampled
    np.testing.assert_array_equal(pixels, Window().apply(a[20:120, 30:180]))


def test_upsampling_small_image():
    a = np.linspace(0, 1, 20 * 30, dtype=np.float32).reshape(20, 30)
    w = Window().apply(a)
    assert w.shape == (59, 81) and w.dtype == np.float32
    assert 0.0 <= w.min() and w.max() <= 1.0


@pytest.mark.parametrize("normalize", [None, "minmax", "zscore"])
def test_normalisation(normalize):
    rng = np.random.default_rng(3)
    a = rng.integers(30, 200, (59, 81), dtype=np.uint8)
    w = Window(normalize=normalize).apply(a)
    assert w.dtype == np.float32
    if normalize is None:
        np.testing.assert_allclose(w, a / 255, atol=1e-6)
    elif normalize == "minmax":
        assert w.min() == 0.0 and w.max() == 1.0
        np.testing.assert_allclose(w, (a - a.min()) / (a.max() - a.min()), atol=1e-6)
    else:
        assert abs(float(w.mean())) < 1e-5 and abs(float(w.std()) - 1) < 1e-4
    flat = Window(normalize=normalize).apply(np.full((59, 81), 0.4))
    if normalize is None:
        np.testing.assert_allclose(flat, 0.4, atol=1e-6)
    else:
        np.testing.assert_array_equal(flat, 0.0)  # a constant window has no contrast


def test_apply_many_shapes_and_rows():
    imgs = [half_image(), np.full((30, 20), 128, dtype=np.uint8), np.zeros((59, 81, 3))]
    win = Window()
    X = win.apply_many(imgs)
    assert X.shape == (3, 4779) and X.dtype == np.float32
    for row, img in zip(X, imgs):
        np.testing.assert_array_equal(row, win.apply(img).ravel())
    assert win.apply_many([]).shape == (0, 4779)
    assert Window(size=(16, 12)).apply_many(np.zeros((5, 24, 32))).shape == (5, 192)


def test_json_round_trip():
    for w in [Window(),
              Window(size=(40, 30), rect=(0.1, 0.0, 0.8, 1.0), fit="stretch", normalize="zscore"),
              Window(rect=(1, 2, 30, 40), normalize="minmax")]:
        d = json.loads(json.dumps(w.to_dict()))
        back = Window.from_dict(d)
        assert back == w and hash(back) == hash(w)
        if w.rect is not None:  # ints stay pixels, floats stay fractions
            assert [type(v) for v in back.rect] == [type(v) for v in w.rect]
    assert Window.from_dict({}) == Window()
    assert Window().to_dict() == {"size": [81, 59], "rect": None, "fit": "letterbox",
                                  "normalize": None}
    with pytest.raises(AttributeError):
        Window().fit = "stretch"  # frozen


@pytest.mark.parametrize("kwargs, match", [
    ({"size": (81,)}, "size"),
    ({"size": (0, 59)}, "size"),
    ({"size": (81.0, 59)}, "size"),
    ({"rect": (0, 0, 10)}, "rect"),
    ({"rect": (0.5, 0.0, 0.6, 1.0)}, "outside"),
    ({"rect": (0.0, 0.0, 2.0, 1.0)}, "fractions"),
    ({"rect": (-1, 0, 10, 10)}, "pixels"),
    ({"rect": (0, 0, float("nan"), 1)}, "finite"),
    ({"fit": "crop"}, "fit"),
    ({"normalize": "l2"}, "normalize"),
])
def test_bad_parameters_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Window(**kwargs)


def test_from_dict_rejects_unknown_and_bad_fields():
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['sise'\]"):
        Window.from_dict({"sise": [81, 59]})
    with pytest.raises(ValueError, match="fit="):
        Window.from_dict({"fit": 3})
    with pytest.raises(ValueError, match="needs a dict"):
        Window.from_dict([81, 59])


@pytest.mark.parametrize("image, match", [
    (np.zeros((10, 10, 2), dtype=np.uint8), "shape"),
    (np.zeros((0, 10), dtype=np.uint8), "empty"),
    (np.full((10, 10), 2.0), r"\[0, 1\]"),
    (np.full((10, 10), np.nan), "NaN"),
    (np.zeros((10, 10), dtype=np.int64), "dtype"),
])
def test_bad_images(image, match):
    with pytest.raises(ValueError, match=match):
        Window().apply(image)


def test_pixel_rect_outside_image():
    with pytest.raises(ValueError, match="outside the image of 50 x 40"):
        Window(rect=(10, 10, 45, 20)).apply(np.zeros((40, 50)))
    with pytest.raises(ValueError, match=r"images\[1\]"):
        Window().apply_many([np.zeros((5, 5)), np.zeros((5, 5, 2))])


def test_pil_images_are_converted_like_files():
    rng = np.random.default_rng(4)
    rgb = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    win = Window(size=(40, 30))
    np.testing.assert_array_equal(win.apply(Image.fromarray(rgb)), win.apply(rgb))
    pal = Image.fromarray(rgb).convert("P")  # palette indices must not be taken as grey
    np.testing.assert_array_equal(win.apply(pal),
                                  np.asarray(pal.convert("L"), dtype=np.float32) / 255)
    with pytest.raises(ValueError, match="not 8 bit"):
        win.apply(Image.fromarray(np.zeros((4, 4), dtype=np.float32)))


@pytest.mark.parametrize("rect", [None, (10, 5, 40, 30), (0, 0, 64, 48), (0.125, 0.1, 0.75, 0.8),
                                  (0.0, 0.0, 1.0, 1.0), (0.999, 0.999, 0.001, 0.001)])
def test_crop_box_is_the_rectangle_apply_cuts(rect):
    """Window.crop_box gives the pixels the window is cut from (read off an index grid
    through the same crop, so a box drawn on a frame is exactly what the model sees)."""
    H, W = 48, 64
    win = Window(rect=rect)
    x0, y0, x1, y1 = win.crop_box(H, W)
    grid = np.arange(H * W).reshape(H, W)
    np.testing.assert_array_equal(win._crop(grid), grid[y0:y1, x0:x1])
    assert 0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H
    if rect is None:
        assert (x0, y0, x1, y1) == (0, 0, W, H)
    elif isinstance(rect[0], int):
        assert (x0, y0, x1 - x0, y1 - y0) == rect


def test_crop_box_refuses_pixels_outside_the_frame():
    with pytest.raises(ValueError, match=r"reaches outside the image of 64 x 48 pixels"):
        Window(rect=(10, 5, 60, 30)).crop_box(48, 64)


def test_crop_box_of_fractions_in_a_camera_frame():
    assert Window(rect=(0.1, 0.2, 0.5, 0.5)).crop_box(480, 640) == (64, 96, 384, 336)
    assert Window().crop_box(48, 64) == (0, 0, 64, 48)
