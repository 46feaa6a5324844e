"""The MCAP source on ROS 2 bags written in the tests (the mcap and mcap_ros2 writers, real
CDR messages): every frame in order with its stamp as ``t_ns``, a chosen topic, recorded
speed and as fast as possible, truncated and foreign files, and ``vplnet live`` on a bag."""

import json
import time

import numpy as np
import pytest
from PIL import Image
from ros_bags import (
    COMPRESSED_TYPE,
    IMAGE_TYPE,
    STRING_TYPE,
    make_frame,
    raw_image,
    write_bag,
)

from vplnet.cli import main
from vplnet.data import Window, encode_compressed_image
from vplnet.io import save_model
from vplnet.live import McapSource, open_source

T0 = 1_700_000_000_000_000_000
MS = 1_000_000


def _bag(path, frames, *, topic="/hand/image/compressed", gap_ms=20, fmt="png", extra=()):
    msgs = list(extra)
    for i, f in enumerate(frames):
        stamp = T0 + i * gap_ms * MS
        if fmt == "mono8":
            msg, ty = raw_image(f, "mono8", stamp_ns=stamp), IMAGE_TYPE
        else:
            msg, ty = encode_compressed_image(f, format=fmt, stamp_ns=stamp), COMPRESSED_TYPE
        msgs.append((topic, ty, msg, stamp + MS))
    write_bag(path, msgs, chunk_size=4096)
    return path


def test_every_frame_in_order_with_its_stamp(tmp_path):
    frames = [make_frame(12, 16, channels=3, seed=i) for i in range(7)]
    bag = _bag(tmp_path / "b.mcap", frames)
    with McapSource(bag, realtime=False) as src:
        got = list(src)
    assert src.topic == "/hand/image/compressed" and src.warning is None
    assert len(got) == 7 and src.end_reason == f"bag {bag} /hand/image/compressed: all 7 " \
                                               "frames shown"
    for g, f in zip(got, frames):
        np.testing.assert_array_equal(g.image, f)  # PNG: exact
    assert [g.t_ns for g in got] == [T0 + i * 20 * MS for i in range(7)]
    assert [g.index for g in got] == list(range(7))
    assert all(g.stamp_ns is None for g in got)  # recorded stamps are no live stamps


def test_raw_frames_and_a_chosen_topic(tmp_path):
    grey = [make_frame(10, 12, channels=1, seed=i) for i in range(3)]
    other = [("/other/image/compressed", COMPRESSED_TYPE,
              encode_compressed_image(make_frame(4, 4, channels=1), stamp_ns=T0), T0),
             ("/notes", STRING_TYPE, {"data": "hello"}, T0)]
    bag = _bag(tmp_path / "b.mcap", grey, topic="/hand/image_raw", fmt="mono8", extra=other)
    with pytest.raises(ValueError, match=r"has 2 image topics, /hand/image_raw "
                                         r"\(sensor_msgs/msg/Image\), /other/image/compressed"):
        McapSource(bag)
    src = open_source(f"mcap:{bag}:/hand/image_raw", realtime=False)
    with src:
        got = [f.image for f in src]
    assert src.topic == "/hand/image_raw" and len(got) == 3
    for g, f in zip(got, grey):
        np.testing.assert_array_equal(g, f)
    with pytest.raises(ValueError, match=r"no image topic '/notes'; /notes is "
                                         r"std_msgs/msg/String"):
        open_source(f"mcap:{bag}:/notes")


def test_recorded_speed_and_as_fast_as_possible(tmp_path):
    bag = _bag(tmp_path / "b.mcap", [make_frame(8, 8, channels=1, seed=i) for i in range(6)],
               gap_ms=40)
    for realtime, lo, hi in ((True, 0.19, 2.0), (False, 0.0, 0.15)):
        with McapSource(bag, realtime=realtime) as src:
            t0 = time.perf_counter()
            n = sum(1 for _ in src)
            took = time.perf_counter() - t0
        assert n == 6 and lo <= took < hi, (realtime, took)


def test_a_truncated_bag_is_read_to_its_last_chunk_with_a_warning(tmp_path):
    bag = _bag(tmp_path / "b.mcap", [make_frame(32, 32, channels=3, seed=i) for i in range(30)])
    data = bag.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) // 2])
    with McapSource(cut, realtime=False) as src:
        n = sum(1 for _ in src)
    assert 0 < n < 30 and "ends before its footer" in src.warning


def test_missing_and_foreign_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        open_source(f"mcap:{tmp_path / 'none.mcap'}")
    foreign = tmp_path / "x.mcap"
    foreign.write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    with pytest.raises(ValueError, match="is a ROS 1 bag"):
        open_source(f"mcap:{foreign}")


@pytest.fixture
def model_files(tmp_path, trained):
    model = tmp_path / "hands.npz"
    save_model(trained["model"], model, window=Window())
    trained["calibration"].save(tmp_path / "hands.live.json")
    return model


def test_vplnet_live_on_a_bag(tmp_path, model_files, held_out, capsys):
    rights = held_out["gesture:right"][:6]
    bag = _bag(tmp_path / "b.mcap", rights, fmt="mono8", topic="/hand/image_raw")
    out = tmp_path / "cmds.jsonl"
    rc = main(["live", str(model_files), "--source", f"mcap:{bag}", "--robot", f"jsonl:{out}",
               "--as-fast-as-possible"])
    err = capsys.readouterr().err
    assert rc == 0, err
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert [x["linear"] for x in lines if x["type"] == "twist"] == [[0.0, -0.02, 0.0]] * 4
    assert lines[-1]["type"] == "stop" and "all 6 frames shown; robot stopped" in err
    # the bag is an input: no output may be it
    rc = main(["live", str(model_files), "--source", f"mcap:{bag}", "--robot", f"jsonl:{bag}"])
    err = capsys.readouterr().err
    assert rc == 2 and "is --source" in err, err
    rc = main(["live", str(model_files), "--source", f"folder:{tmp_path}",
               "--as-fast-as-possible"])
    assert rc == 2 and "--as-fast-as-possible needs --source mcap:FILE" in \
        capsys.readouterr().err


def test_a_bag_of_pngs_written_as_files_replays_as_they_read(tmp_path):
    """The same frames through a bag and through files: the same pixels."""
    frames = [make_frame(20, 24, channels=3, seed=i) for i in range(3)]
    bag = _bag(tmp_path / "b.mcap", frames)
    with McapSource(bag, realtime=False) as src:
        got = [f.image for f in src]
    for i, f in enumerate(frames):
        Image.fromarray(f).save(tmp_path / f"{i}.png")
        np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / f"{i}.png")), got[i])
