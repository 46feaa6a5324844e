"""The ROS image source against the loopback rosbridge peer (a real WebSocket server):
real encoded frames of every encoding (CompressedImage JPEG and PNG, Image mono8, mono16,
rgb8, bgr8, rgba8, bgra8; ROS 1 and ROS 2 stamps) as rosbridge sends them (base64 data),
the latest frame only, a dropped connection mid-stream, a topic that never publishes, and
the command line."""

import base64
import io
import json
import threading
import time

import numpy as np
import pytest
from ros_bags import make_frame, raw_image
from rosbridge_server import RosbridgeServer, free_port

from vplnet.cli import main
from vplnet.data import Window, encode_compressed_image
from vplnet.io import save_model
from vplnet.live import (
    Decider,
    FrameTimeoutError,
    JsonlRobot,
    LiveLoop,
    MotionController,
    RosImageSource,
    open_source,
)
from vplnet.live._ros_source import topic_type

STAMP = 1_700_000_123_456_789_000


def _wire(msg):
    """A message as rosbridge's JSON carries it: uint8[] data as base64 text."""
    return {**msg, "data": base64.b64encode(bytes(msg["data"])).decode("ascii")}


def _compressed(image, fmt, *, stamp_ns=STAMP, ros=2):
    return _wire(encode_compressed_image(image, format=fmt, quality=95, stamp_ns=stamp_ns,
                                         ros=ros))


def _subscribed(srv, topic):
    return srv.wait_for(lambda: srv.subscriptions.get(topic))


def _open(srv, topic, **kw):
    src = RosImageSource(srv.url, topic, frame_timeout=kw.pop("frame_timeout", 5.0), **kw)
    src.__enter__()
    assert _subscribed(srv, topic)
    return src


RGB = make_frame(24, 32, channels=3, seed=1)
GREY = make_frame(24, 32, channels=1, seed=2)
_y, _x = np.mgrid[0:24, 0:32]
SMOOTH = np.dstack([_x * 7, _y * 9, 100 + _x + _y]).astype(np.uint8)  # JPEG keeps it closely
CASES = {
    "jpeg": (lambda: _compressed(SMOOTH, "jpeg"), SMOOTH, 12),
    "png": (lambda: _compressed(RGB, "png"), RGB, 0),
    "png-grey-ros1": (lambda: _compressed(GREY, "png", ros=1), GREY, 0),
    "mono8": (lambda: _wire(raw_image(GREY, "mono8", stamp_ns=STAMP)), GREY, 0),
    "mono16": (lambda: _wire(raw_image(GREY.astype(np.uint16) * 257, "mono16",
                                       stamp_ns=STAMP, bigendian=True)), GREY, 0),
    "rgb8": (lambda: _wire(raw_image(RGB, "rgb8", stamp_ns=STAMP, padding=3)), RGB, 0),
    "bgr8-ros1": (lambda: _wire(raw_image(RGB[:, :, ::-1], "bgr8", stamp_ns=STAMP, ros=1)),
                  RGB, 0),
    "rgba8": (lambda: _wire(raw_image(np.dstack([RGB, np.full(RGB.shape[:2], 7, np.uint8)]),
                                      "rgba8", stamp_ns=STAMP)), RGB, 0),
    "bgra8": (lambda: _wire(raw_image(np.dstack([RGB[:, :, ::-1],
                                                 np.zeros(RGB.shape[:2], np.uint8)]),
                                      "bgra8", stamp_ns=STAMP)), RGB, 0),
}


def test_every_encoding_arrives_decoded_with_its_stamp():
    with RosbridgeServer() as srv:
        for name, (make, expect, tol) in CASES.items():
            topic = "/hand/image/compressed" if name.startswith(("jpeg", "png")) \
                else "/hand/image_raw"
            src = _open(srv, topic)
            try:
                srv.publish(topic, make())
                frame = next(iter(src))
            finally:
                src.close()
            assert srv.wait_for(lambda t=topic: not srv.subscriptions.get(t))
            assert frame.image.shape == expect.shape, name
            diff = np.abs(frame.image.astype(int) - expect.astype(int))
            assert diff.max() <= tol, (name, diff.max())
            assert frame.stamp_ns == STAMP, name
        # the type each subscription asked for, from the topic's name
        subs = {m["topic"]: m["type"] for _, m in srv.messages("subscribe")}
        assert subs == {"/hand/image/compressed": "sensor_msgs/CompressedImage",
                        "/hand/image_raw": "sensor_msgs/Image"}
        assert all(m.get("queue_length") == 1 for _, m in srv.messages("subscribe"))


def test_a_zero_stamp_is_the_receive_time():
    with RosbridgeServer() as srv:
        with _open(srv, "/cam/compressed") as src:
            t0 = time.time_ns()
            srv.publish("/cam/compressed", _compressed(GREY, "png", stamp_ns=0))
            frame = next(iter(src))
        assert t0 <= frame.stamp_ns <= time.time_ns()


def test_only_the_latest_frame_is_delivered_and_the_rest_counted():
    with RosbridgeServer() as srv:
        with _open(srv, "/cam/compressed") as src:
            for i in range(5):
                srv.publish("/cam/compressed",
                            _compressed(make_frame(8, 8, channels=1, seed=i), "png",
                                        stamp_ns=STAMP + i))
            assert srv.wait_for(lambda: src.received == 5)
            it = iter(src)
            frame = next(it)
            assert frame.stamp_ns == STAMP + 4 and src.dropped == 4
            np.testing.assert_array_equal(frame.image, make_frame(8, 8, channels=1, seed=4))


def test_a_dropped_connection_reconnects_and_frames_resume():
    notes = []
    with RosbridgeServer() as srv:
        with _open(srv, "/cam/compressed", reconnect_initial=0.1, log=notes.append) as src:
            it = iter(src)
            srv.publish("/cam/compressed", _compressed(GREY, "png", stamp_ns=STAMP))
            assert next(it).stamp_ns == STAMP
            srv.drop(refuse_s=0.4)  # down, and refused for 0.4 s
            assert srv.wait_for(lambda: not src.connected, 3)
            assert srv.wait_for(lambda: src.connected, 10), "no reconnection"
            assert _subscribed(srv, "/cam/compressed")
            srv.publish("/cam/compressed", _compressed(RGB, "png", stamp_ns=STAMP + 1))
            frame = next(it)
        assert frame.stamp_ns == STAMP + 1 and frame.image.shape == RGB.shape
        assert src.disconnects == 1 and src.reconnects == 1
        # subscribed on each connection
        assert [c for c, _ in srv.messages("subscribe", "/cam/compressed")] == [1, 2]
    assert any("link lost" in n for n in notes) and any("link back" in n for n in notes)


def _loop(trained, source, buf, **kw):
    decider = Decider(trained["model"], calibration=trained["calibration"],
                      deadman_s=kw.pop("deadman_s", 0.2))
    return LiveLoop(Window(), source, JsonlRobot(stream=buf), decider, MotionController(),
                    **kw)


def test_a_topic_that_stops_is_a_clear_error_and_the_robot_stops(trained, held_out):
    right = held_out["gesture:right"][0]
    buf = io.StringIO()
    with RosbridgeServer() as srv:
        src = RosImageSource(srv.url, "/hand/image_raw", frame_timeout=0.6)
        logs = []
        loop = _loop(trained, src, buf, log=logs.append)
        published = []

        def camera():  # 12 frames at 30 frames/s, then nothing
            assert _subscribed(srv, "/hand/image_raw")
            for i in range(12):
                srv.publish("/hand/image_raw", _wire(raw_image(right, "mono8",
                                                               stamp_ns=time.time_ns())))
                published.append(i)
                time.sleep(1 / 30)

        threading.Thread(target=camera, daemon=True).start()
        t0 = time.monotonic()
        with loop.robot:
            with pytest.raises(FrameTimeoutError,
                               match=r"no frame on /hand/image_raw \(sensor_msgs/Image\) for "
                                     r"0.6 s after frame \d+$"):
                loop.run()
        assert time.monotonic() - t0 < 5
    lines = [json.loads(x) for x in buf.getvalue().splitlines()]
    types = [x["type"] for x in lines]
    assert "twist" in types and types[-1] == "stop", types
    # the dead-man (0.2 s) stopped the motion before the frame timeout (0.6 s) ended the run
    assert any(m.startswith("dead-man") for m in logs), logs
    assert loop.stats.frames >= 3 and len(loop.stats.frame_age_ns) == loop.stats.frames
    assert all(0 <= a < 5e9 for a in loop.stats.frame_age_ns)


def test_a_topic_that_never_publishes_fails_after_the_timeout(trained):
    buf = io.StringIO()
    with RosbridgeServer() as srv:
        src = RosImageSource(srv.url, "/hand/image/compressed", frame_timeout=0.3)
        loop = _loop(trained, src, buf)
        with loop.robot:
            with pytest.raises(FrameTimeoutError, match=r"no frame on /hand/image/compressed "
                                                        r"\(sensor_msgs/CompressedImage\) "
                                                        r"within 0.3 s of subscribing"):
                loop.run()
    assert {json.loads(x)["type"] for x in buf.getvalue().splitlines()} == {"stop"}


def test_an_unsupported_encoding_is_refused_by_name():
    with RosbridgeServer() as srv:
        with _open(srv, "/depth") as src:
            msg = _wire(raw_image(GREY, "mono8", stamp_ns=STAMP))
            srv.publish("/depth", {**msg, "encoding": "16UC1"})
            with pytest.raises(OSError, match="encoding '16UC1' is not supported"):
                next(iter(src))


def test_specs_urls_and_an_unreachable_server():
    assert topic_type("/a/image/compressed") == "sensor_msgs/CompressedImage"
    assert topic_type("/a/image_raw") == topic_type("/compressed_x") == "sensor_msgs/Image"
    src = open_source("ros:ws://127.0.0.1:9090/hand/image/compressed", frame_timeout=1.0)
    assert (src.url, src.topic, src.msg_type) == ("ws://127.0.0.1:9090",
                                                  "/hand/image/compressed",
                                                  "sensor_msgs/CompressedImage")
    for spec in ("ros:ws://127.0.0.1:9090", "ros:ws://127.0.0.1:9090/", "ros:http://x:1/t"):
        with pytest.raises(ValueError, match=rf"^spec={spec!r}: expected "
                                             r"ros:ws://HOST:PORT/TOPIC"):
            open_source(spec)
    with pytest.raises(ValueError, match="msg_type='std_msgs/String'"):
        RosImageSource("ws://127.0.0.1:9090", "/t", msg_type="std_msgs/String")
    with pytest.raises(ValueError, match="frame_timeout=0"):
        RosImageSource("ws://127.0.0.1:9090", "/t", frame_timeout=0)
    port = free_port()
    with pytest.raises(ConnectionError, match=f"ws://127.0.0.1:{port} within 0.5 s"):
        RosImageSource(f"ws://127.0.0.1:{port}", "/t", connect_timeout=0.5).__enter__()


def test_the_command_line_fails_in_one_line_and_the_robot_stays_still(tmp_path, trained,
                                                                     capsys):
    model = tmp_path / "hands.npz"
    save_model(trained["model"], model, window=Window())
    trained["calibration"].save(tmp_path / "hands.live.json")
    out = tmp_path / "cmds.jsonl"
    with RosbridgeServer() as srv:
        rc = main(["live", str(model), "--source", f"ros:{srv.url}/hand/image/compressed",
                   "--robot", f"jsonl:{out}", "--ros-frame-timeout", "0.3"])
    err = capsys.readouterr().err
    assert rc == 1 and "no frame on /hand/image/compressed" in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert {json.loads(x)["type"] for x in out.read_text().splitlines()} == {"stop"}
    rc = main(["live", str(model), "--source", "ros:ws://127.0.0.1:9090"])
    err = capsys.readouterr().err
    assert rc == 2 and "--source 'ros:ws://127.0.0.1:9090': expected ros:ws://HOST:PORT/TOPIC" \
        in err, err


def test_the_frame_age_is_in_the_view_and_the_stats(trained, held_out):
    from vplnet.live import LiveView

    left = held_out["gesture:left"][0]
    buf = io.StringIO()
    with RosbridgeServer() as srv, LiveView() as view:
        src = RosImageSource(srv.url, "/hand/image_raw", frame_timeout=0.4)
        loop = _loop(trained, src, buf, view=view, max_frames=3)

        def camera():
            assert _subscribed(srv, "/hand/image_raw")
            for _ in range(3):  # stamped 50 ms before they are sent
                srv.publish("/hand/image_raw", _wire(raw_image(
                    left, "mono8", stamp_ns=time.time_ns() - 50_000_000)))
                time.sleep(0.05)

        threading.Thread(target=camera, daemon=True).start()
        with loop.robot:
            stats = loop.run()
        state = view.state()
        page = view.page()
    assert stats.frames == 3 and len(stats.frame_age_ns) == 3
    assert all(50e6 <= a < 2e9 for a in stats.frame_age_ns)
    d = stats.to_dict()
    assert d["frame_age_ms_median"] >= 50 and d["source_dropped"] == src.dropped
    assert state["age"].endswith(f" ms ({src.dropped} dropped by the source)"), state["age"]
    assert int(state["age"].split()[0]) >= 50 and '<span id="age">' in page
    assert "frame age median" in stats.summary()


def test_a_topic_named_close_does_not_drop_the_image_link():
    """Issue 22, item 3 (the source side): a peer publishing on 'close' or 'ready' is not
    the link going down; the frames after it are delivered, on the one connection."""
    with RosbridgeServer() as srv:
        src = _open(srv, "/hand/image/compressed")
        try:
            for m in ({"op": "publish", "topic": "close", "msg": {}},
                      {"op": "publish", "topic": "ready", "msg": {}},
                      {"op": "call_service", "service": "close", "id": "x"}):
                srv.send_raw(json.dumps(m))
            srv.publish("/hand/image/compressed", _compressed(RGB, "png"))
            frame = next(iter(src))
            assert np.array_equal(frame.image, RGB)
            assert src.disconnects == 0 and srv.connections == 1
        finally:
            src.__exit__(None, None, None)
