"""ROS image messages to frames (vplnet.data.decode_image_message) and back
(encode_compressed_image): every encoding, both stamp styles, both message forms (rosbridge
dicts and attribute objects), and each bad case with its message."""

import base64
import io
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image
from ros_bags import header, make_frame, raw_image

from vplnet.data import (
    ROS_IMAGE_ENCODINGS,
    StampedFrame,
    Window,
    decode_image_message,
    encode_compressed_image,
)

STAMP = 1_700_000_123_456_789_012


def as_object(msg):
    """The message as attribute objects, the form mcap_ros2's decoder gives."""
    if isinstance(msg, dict):
        return SimpleNamespace(**{k: as_object(v) for k, v in msg.items()})
    return msg


def _rgb_in(encoding, rgb):
    """The channel values of the RGB frame ``rgb`` as ``encoding`` stores them."""
    alpha = np.full(rgb.shape[:2] + (1,), 77, dtype=np.uint8)
    return {"rgb8": rgb, "bgr8": rgb[:, :, ::-1],
            "rgba8": np.concatenate([rgb, alpha], axis=2),
            "bgra8": np.concatenate([rgb[:, :, ::-1], alpha], axis=2)}[encoding]


@pytest.mark.parametrize("form", [dict, as_object])
@pytest.mark.parametrize("padding", [0, 3])
@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8"])
def test_colour_encodings_give_the_rgb_frame_exactly(encoding, padding, form):
    rgb = make_frame(7, 9, channels=3, seed=1)
    msg = raw_image(_rgb_in(encoding, rgb), encoding, stamp_ns=STAMP, padding=padding)
    frame = decode_image_message(form(msg))
    assert isinstance(frame, StampedFrame)
    assert frame.stamp_ns == STAMP
    assert frame.image.dtype == np.uint8 and frame.image.shape == (7, 9, 3)
    np.testing.assert_array_equal(frame.image, rgb)


@pytest.mark.parametrize("form", [dict, as_object])
@pytest.mark.parametrize("padding", [0, 5])
def test_mono8_gives_the_grey_frame_exactly(padding, form):
    grey = make_frame(6, 11, channels=1, seed=2)
    frame = decode_image_message(form(raw_image(grey, "mono8", stamp_ns=5, padding=padding)))
    assert frame.image.shape == (6, 11) and frame.image.dtype == np.uint8
    np.testing.assert_array_equal(frame.image, grey)


@pytest.mark.parametrize("bigendian", [False, True])
@pytest.mark.parametrize("padding", [0, 2])
def test_mono16_is_scaled_by_1_over_257_in_either_byte_order(bigendian, padding):
    grey = make_frame(5, 8, channels=1, seed=3)
    wide = grey.astype(np.uint16) * 257  # an 8-bit value stored as 16 bit comes back exactly
    frame = decode_image_message(raw_image(wide, "mono16", padding=padding,
                                           bigendian=bigendian))
    np.testing.assert_array_equal(frame.image, grey)
    values = np.array([[0, 128, 129, 385, 386, 65400, 65535, 1000]], dtype=np.uint16)
    frame = decode_image_message(raw_image(values, "mono16", bigendian=bigendian))
    np.testing.assert_array_equal(frame.image, np.rint(values / 257).astype(np.uint8))
    assert frame.image.tolist() == [[0, 0, 1, 1, 2, 254, 255, 4]]


def test_the_frame_is_what_window_consumes():
    rgb = make_frame(59, 81, seed=4)
    frame = decode_image_message(raw_image(rgb[:, :, ::-1], "bgr8"))
    np.testing.assert_array_equal(Window().apply(frame.image), Window().apply(rgb))


@pytest.mark.parametrize("ros", [1, 2])
@pytest.mark.parametrize("form", [dict, as_object])
def test_stamps_of_ros1_and_ros2_headers(ros, form):
    msg = raw_image(make_frame(2, 2, channels=1), "mono8", stamp_ns=STAMP, ros=ros)
    stamp = msg["header"]["stamp"]
    assert set(stamp) == ({"sec", "nanosec"} if ros == 2 else {"secs", "nsecs"})
    assert decode_image_message(form(msg)).stamp_ns == STAMP
    compressed = encode_compressed_image(make_frame(2, 2, channels=1), stamp_ns=STAMP, ros=ros)
    assert compressed["header"]["stamp"] == stamp
    assert decode_image_message(form(compressed)).stamp_ns == STAMP


def test_data_as_base64_text_and_as_a_list_of_ints():
    grey = make_frame(3, 4, channels=1, seed=5)
    msg = raw_image(grey, "mono8")
    raw = msg["data"]
    for data in (base64.b64encode(raw).decode("ascii"), list(raw), bytearray(raw),
                 memoryview(raw), np.frombuffer(raw, dtype=np.uint8)):
        np.testing.assert_array_equal(decode_image_message({**msg, "data": data}).image, grey)
    png = encode_compressed_image(grey)
    text = {**png, "data": base64.b64encode(png["data"]).decode("ascii")}
    np.testing.assert_array_equal(decode_image_message(text).image, grey)


@pytest.mark.parametrize("image", [make_frame(13, 17, channels=1, seed=6),
                                   make_frame(13, 17, channels=3, seed=7)])
def test_png_round_trip_is_bit_exact(image):
    msg = encode_compressed_image(image, stamp_ns=STAMP, frame_id="hand")
    assert msg["format"] == "png" and msg["header"]["frame_id"] == "hand"
    assert isinstance(msg["data"], bytes) and msg["data"].startswith(b"\x89PNG")
    frame = decode_image_message(msg)
    assert frame.stamp_ns == STAMP
    assert frame.image.shape == image.shape and frame.image.dtype == np.uint8
    np.testing.assert_array_equal(frame.image, image)


def _smooth(channels):
    y, x = np.mgrid[0:48, 0:64]
    grey = (2 * x + y).astype(np.uint8)
    return grey if channels == 1 else np.stack([grey, 255 - grey, (x * 3).astype(np.uint8)], 2)


@pytest.mark.parametrize("channels", [1, 3])
def test_jpeg_round_trip_within_a_tolerance(channels):
    image = _smooth(channels)
    msg = encode_compressed_image(image, format="jpeg", quality=95)
    assert msg["format"] == "jpeg" and msg["data"].startswith(b"\xff\xd8")
    decoded = decode_image_message(msg).image
    assert decoded.shape == image.shape
    error = np.abs(decoded.astype(int) - image.astype(int))
    assert error.mean() < 2.5 and error.max() < 40
    low = decode_image_message(encode_compressed_image(image, format="jpeg", quality=10))
    assert len(encode_compressed_image(image, format="jpeg", quality=10)["data"]) \
        < len(msg["data"])
    assert np.abs(low.image.astype(int) - image.astype(int)).mean() >= error.mean()


@pytest.mark.parametrize("fmt", ["jpeg", "jpg", "JPEG", "rgb8; jpeg compressed bgr8",
                                 "bgr8; jpeg compressed bgr8", ""])
def test_the_format_strings_ros_writes_for_jpeg(fmt):
    image = _smooth(3)
    msg = {**encode_compressed_image(image, format="jpeg", quality=95), "format": fmt}
    assert np.abs(decode_image_message(msg).image.astype(int) - image).mean() < 2.5


@pytest.mark.parametrize("fmt", ["png", "rgb8; png compressed rgb8", "mono8; png compressed",
                                 ""])
def test_the_format_strings_ros_writes_for_png(fmt):
    image = make_frame(5, 6, channels=3, seed=8)
    msg = {**encode_compressed_image(image), "format": fmt}
    np.testing.assert_array_equal(decode_image_message(msg).image, image)


def _png(im):
    buf = io.BytesIO()
    im.save(buf, format="PNG")
    return buf.getvalue()


def test_other_png_modes_become_grey_or_rgb():
    grey = make_frame(4, 5, channels=1, seed=9)
    wide = Image.fromarray(grey.astype(np.uint16) * 257)
    assert wide.mode.startswith("I;16")
    msg = {"header": header(0), "format": "png", "data": _png(wide)}
    np.testing.assert_array_equal(decode_image_message(msg).image, grey)
    rgba = make_frame(4, 5, channels=4, seed=10)
    msg["data"] = _png(Image.fromarray(rgba))
    np.testing.assert_array_equal(decode_image_message(msg).image, rgba[:, :, :3])
    msg["data"] = _png(Image.fromarray(grey).convert("P"))
    assert decode_image_message(msg).image.shape == (4, 5, 3)
    msg["data"] = _png(Image.fromarray(np.stack([grey, grey], 2), mode="LA"))
    np.testing.assert_array_equal(decode_image_message(msg).image, grey)


# -- bad messages, each with its message ------------------------------------------------------

def test_an_unsupported_encoding_is_refused_by_name():
    msg = raw_image(make_frame(2, 4, channels=1), "mono8")
    for encoding in ("yuv422", "16UC1", "bayer_rggb8", "32FC1"):
        with pytest.raises(ValueError, match=rf"cam \(sensor_msgs/Image\) encoding "
                           rf"'{encoding}' is not supported; expected one of mono8, mono16, "
                           "rgb8, bgr8, rgba8, bgra8"):
            decode_image_message({**msg, "encoding": encoding}, name="cam")
    assert ROS_IMAGE_ENCODINGS == ("mono8", "mono16", "rgb8", "bgr8", "rgba8", "bgra8")


def test_data_of_the_wrong_length_is_refused():
    msg = raw_image(make_frame(3, 4, channels=3), "rgb8", padding=2)  # step 14
    with pytest.raises(ValueError, match=r"data is 41 bytes; expected height \* step = "
                                         r"3 \* 14 = 42"):
        decode_image_message({**msg, "data": msg["data"][:-1]})
    with pytest.raises(ValueError, match="data is 43 bytes; expected"):
        decode_image_message({**msg, "data": msg["data"] + b"x"})
    with pytest.raises(ValueError, match="step is 11 bytes; a row of 4 rgb8 pixels needs at "
                                         "least 12"):
        decode_image_message({**msg, "step": 11})


@pytest.mark.parametrize("field, value, expected", [
    ("height", -1, "field 'height' is -1; expected an integer >= 0"),
    ("width", 2.5, "field 'width' is 2.5; expected an integer"),
    ("step", True, "field 'step' is True; expected an integer"),
    ("height", 0, r"is an empty image \(4 x 0 pixels\)"),
    ("is_bigendian", 2, "field 'is_bigendian' is 2; expected 0 or 1"),
    ("data", 3.0, "data is float; expected bytes, base64 text or a list of integers"),
    ("data", [1, 300], r"data is not a sequence of bytes \(integers 0 to 255\)"),
    ("data", "not base64!", "data is text but not base64"),
])
def test_bad_fields_are_named(field, value, expected):
    msg = raw_image(make_frame(2, 4, channels=1, dtype=np.uint16), "mono16")
    with pytest.raises(ValueError, match=expected):
        decode_image_message({**msg, field: value})


def test_missing_fields_and_unknown_messages():
    msg = raw_image(make_frame(2, 2, channels=1), "mono8")
    del msg["step"]
    with pytest.raises(ValueError, match=r"message \(sensor_msgs/Image\) has no field 'step'"):
        decode_image_message(msg)
    with pytest.raises(ValueError, match="m has neither 'format' nor 'encoding'; expected a "
                                         "sensor_msgs/CompressedImage or sensor_msgs/Image"):
        decode_image_message({"data": b""}, name="m")
    png = encode_compressed_image(make_frame(2, 2, channels=1))
    with pytest.raises(ValueError, match="message has no field 'header'"):
        decode_image_message({"format": "png", "data": png["data"]})
    with pytest.raises(ValueError, match=r"header.stamp has neither 'sec' \(ROS 2\) nor "
                                         r"'secs' \(ROS 1\)"):
        decode_image_message({**png, "header": {"stamp": {"s": 1}}})
    with pytest.raises(ValueError, match="header.stamp field 'nanosec' is 1000000000; "
                                         "expected an integer >= 0 and <= 999999999"):
        decode_image_message({**png, "header": {"stamp": {"sec": 1, "nanosec": 10**9}}})


def test_too_many_pixels_are_refused_before_decoding():
    msg = raw_image(make_frame(1, 1, channels=1), "mono8")
    with pytest.raises(ValueError, match="is 10000 x 10000 pixels; expected at most"):
        decode_image_message({**msg, "height": 10000, "width": 10000, "step": 10000})
    big = Image.new("1", (9500, 9500))  # 90 M pixels: over Pillow's limit, a small file
    png = {"header": header(0), "format": "png", "data": _png(big)}
    with pytest.raises(ValueError, match="is 9500 x 9500 pixels; expected at most"):
        decode_image_message(png)


def test_bad_compressed_images_are_refused():
    png = encode_compressed_image(make_frame(8, 8, channels=3))
    jpeg = encode_compressed_image(_smooth(3), format="jpeg")
    with pytest.raises(ValueError, match=r"format 'webp' is not supported; expected a format "
                                         "naming jpeg, jpg or png"):
        decode_image_message({**png, "format": "webp"})
    with pytest.raises(ValueError, match="format '16UC1; compressedDepth png' is a compressed "
                                         "depth image"):
        decode_image_message({**png, "format": "16UC1; compressedDepth png"})
    with pytest.raises(ValueError, match="format is 3; expected text"):
        decode_image_message({**png, "format": 3})
    with pytest.raises(ValueError, match="data is not a readable JPEG image"):
        decode_image_message({**png, "format": "jpeg"})  # PNG data said to be JPEG
    with pytest.raises(ValueError, match="data is not a readable PNG image"):
        decode_image_message({**png, "data": png["data"][:40]})
    with pytest.raises(ValueError, match="data is not a readable JPEG image"):
        decode_image_message({**jpeg, "data": jpeg["data"][:200]})
    with pytest.raises(ValueError, match="data is not a readable JPEG or PNG image"):
        decode_image_message({**png, "format": "", "data": b"GIF89a" + bytes(40)})


def test_encode_refuses_what_is_not_a_frame():
    with pytest.raises(ValueError, match=r"image has shape \(4, 4, 4\) and dtype uint8; "
                                         r"expected an \(H, W\) grey or \(H, W, 3\) RGB"):
        encode_compressed_image(np.zeros((4, 4, 4), np.uint8))
    with pytest.raises(ValueError, match="dtype float64"):
        encode_compressed_image(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="expected a non-empty frame"):
        encode_compressed_image(np.zeros((0, 4), np.uint8))
    with pytest.raises(ValueError, match="format='webp'; expected 'png'"):
        encode_compressed_image(np.zeros((4, 4), np.uint8), format="webp")
    with pytest.raises(ValueError, match="quality=0; expected an integer from 1 to 95"):
        encode_compressed_image(np.zeros((4, 4), np.uint8), format="jpeg", quality=0)
    with pytest.raises(ValueError, match="ros=3; expected 2"):
        encode_compressed_image(np.zeros((4, 4), np.uint8), ros=3)
    with pytest.raises(ValueError, match="stamp_ns=1.5; expected an integer"):
        encode_compressed_image(np.zeros((4, 4), np.uint8), stamp_ns=1.5)


@settings(max_examples=150, deadline=None)
@given(data=st.binary(max_size=300), fmt=st.sampled_from(["png", "jpeg", ""]),
       prefix=st.sampled_from([b"", b"\x89PNG\r\n\x1a\n", b"\xff\xd8\xff"]))
def test_any_bytes_either_decode_or_raise_a_value_error(data, fmt, prefix):
    msg = {"header": header(0), "format": fmt, "data": prefix + data}
    try:
        frame = decode_image_message(msg)
    except ValueError:
        return
    assert frame.image.dtype == np.uint8 and frame.image.ndim in (2, 3)
