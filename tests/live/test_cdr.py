"""The recorder's CDR serialiser, read back by mcap_ros2's decoder (the reference): every
message type, with frame ids and strings of every length modulo the alignment."""

import io

import numpy as np
import pytest

from vplnet.live import _cdr
from vplnet.live._recorder import _MSGDEFS

pytest.importorskip("mcap_ros2")


def _decode(type_name, data):
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from mcap_ros2.decoder import DecoderFactory

    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile="ros2")
    sid = w.register_schema(type_name, "ros2msg", _MSGDEFS[type_name].encode())
    cid = w.register_channel("/t", "cdr", sid)
    w.add_message(cid, log_time=1, data=data, publish_time=1)
    w.finish()
    buf.seek(0)
    (msg,) = [m for _, _, _, m in make_reader(buf, decoder_factories=[DecoderFactory()])
              .iter_decoded_messages()]
    return msg


IDS = ["", "a", "ab", "abc", "abcd", "hand_camera", "tøøl", "x" * 9]


@pytest.mark.parametrize("frame_id", IDS)
def test_every_type_reads_back_field_for_field(frame_id):
    stamp = 1_734_000_000 * 10**9 + 123_456_789
    m = _decode("std_msgs/msg/String", _cdr.string(frame_id + "{\"k\": 1}"))
    assert m.data == frame_id + "{\"k\": 1}"
    payload = bytes(range(256)) * 3 + b"\x01" * len(frame_id)
    for fmt in ("png", "jpeg", "j"):
        m = _decode("sensor_msgs/msg/CompressedImage",
                    _cdr.compressed_image(stamp, frame_id, fmt, payload))
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1_734_000_000, 123_456_789)
        assert m.header.frame_id == frame_id and m.format == fmt and bytes(m.data) == payload
    w = np.arange(7 * 5, dtype="<f4").reshape(7, 5)
    for enc in ("32FC1", "mono8", "rgb8x"):
        m = _decode("sensor_msgs/msg/Image",
                    _cdr.image(stamp, frame_id, 7, 5, enc, 1, 20, w.tobytes()))
        assert (m.height, m.width, m.encoding, m.is_bigendian, m.step) == (7, 5, enc, 1, 20)
        assert m.header.frame_id == frame_id
        np.testing.assert_array_equal(np.frombuffer(bytes(m.data), "<f4").reshape(7, 5), w)
    m = _decode("geometry_msgs/msg/TwistStamped",
                _cdr.twist_stamped(stamp, frame_id, (0.1, -2.5, 3e-9), (0.0, -0.0, 1e300)))
    assert m.header.frame_id == frame_id and m.header.stamp.nanosec == 123_456_789
    t = m.twist
    assert (t.linear.x, t.linear.y, t.linear.z) == (0.1, -2.5, 3e-9)
    assert (t.angular.x, t.angular.y, t.angular.z) == (0.0, -0.0, 1e300)


def test_a_stamp_before_the_epoch_keeps_its_sign():
    m = _decode("sensor_msgs/msg/CompressedImage", _cdr.compressed_image(-1, "", "png", b""))
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (-1, 999_999_999)
