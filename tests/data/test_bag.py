"""ROS 2 bags (MCAP) on real files: bags written in the tests with the mcap and mcap_ros2
writers (CDR-encoded sensor_msgs/msg/Image of each encoding and CompressedImage JPEG and
PNG), read back by bag_topics / read_bag_frames and made into image sets by
bag_to_image_set; truncated, corrupt and foreign files; each bad case with its message."""

import csv
import os
import re
import sys
import warnings

import numpy as np
import pytest
from mcap.writer import CompressionType
from PIL import Image
from ros_bags import (
    COMPRESSED_TYPE,
    IMAGE_TYPE,
    STRING_TYPE,
    make_frame,
    raw_image,
    write_bag,
)

from vplnet.data import (
    BagTopic,
    TruncatedBagWarning,
    bag_to_image_set,
    bag_topics,
    encode_compressed_image,
    load_image_set,
    read_bag_frames,
)

TOPIC = "/hand/image/compressed"
T0 = 1_700_000_000_000_000_000  # the log time of a bag's first message
SECOND = 1_000_000_000


def png_bag(path, n=36, *, topic=TOPIC, channels=3, chunk_size=1024 * 1024, compression=None,
            extra=()):
    """``n`` PNG CompressedImage frames, one a second from T0 (stamps 1 ms before)."""
    frames = [make_frame(12, 16, channels=channels, seed=i) for i in range(n)]
    msgs = [(topic, COMPRESSED_TYPE,
             encode_compressed_image(f, stamp_ns=T0 + i * SECOND - 10**6), T0 + i * SECOND)
            for i, f in enumerate(frames)]
    write_bag(path, [*extra, *msgs], chunk_size=chunk_size, compression=compression)
    return frames


# -- the acceptance bar ---------------------------------------------------------------------

def test_a_36_frame_png_bag_becomes_an_image_set_load_image_set_reads(tmp_path):
    bag = tmp_path / "bag.mcap"
    frames = png_bag(bag)
    calls = []
    labels = bag_to_image_set(bag, tmp_path / "set2", topic=TOPIC,
                              progress=lambda done, total: calls.append((done, total)))
    assert labels == tmp_path / "set2" / "labels.csv"
    names = sorted(os.listdir(tmp_path / "set2" / "images"))
    assert names == [f"{i:06d}.png" for i in range(36)]
    assert sorted(os.listdir(tmp_path / "set2")) == ["images", "labels.csv"]  # no leftovers
    assert calls == [(i, 36) for i in range(1, 37)]
    with open(labels, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["file", "stamp", "gesture", "object", "stability", "group", "pose"]
    assert [r[0] for r in rows[1:]] == [f"images/{i:06d}.png" for i in range(36)]
    assert [int(r[1]) for r in rows[1:]] == [T0 + i * SECOND - 10**6 for i in range(36)]
    assert all(r[2:] == [""] * 5 for r in rows[1:])
    for i in (0, 35):  # PNG frames come back bit for bit
        with Image.open(tmp_path / "set2" / "images" / f"{i:06d}.png") as im:
            np.testing.assert_array_equal(np.array(im), frames[i])
    data = load_image_set(tmp_path / "set2")  # an unlabelled set: loads, to be labelled
    assert len(data) == 36 and data.files[0] == "images/000000.png"
    assert (data.targets == "").all() and data.class_counts() == {
        "gesture": {}, "object": {}, "stability": {}}
    assert data.windows().shape == (36, 81 * 59)


def test_labels_fill_their_columns_and_the_set_trains_as_labelled(tmp_path):
    bag = tmp_path / "cube.mcap"
    png_bag(bag, 6, channels=1)
    bag_to_image_set(bag, tmp_path / "set", labels={"object": "cube", "stability": "stable",
                                                    "group": "session1", "pose": "90"})
    data = load_image_set(tmp_path / "set")
    assert data.targets.tolist() == [["", "cube", "stable"]] * 6
    assert data.groups.tolist() == ["session1"] * 6 and data.poses.tolist() == [90.0] * 6
    bag_to_image_set(bag, tmp_path / "left", labels={"gesture": "left"})
    assert load_image_set(tmp_path / "left").targets.tolist() == [["left", "", ""]] * 6


@pytest.mark.parametrize("labels, expected", [
    ({"colour": "red"}, ("labels: unknown column 'colour'; expected some of gesture, object, "
                         "stability, group, pose")),
    ({"file": "x.png"}, "labels: unknown column 'file'"),
    ({"object": 3}, "labels: object=3; expected text"),
    ({"pose": "north"}, "labels: pose='north'; expected a finite number"),
    ({"gesture": "left", "object": "cube"}, "labels carries both a gesture"),
    ({"gesture": "left", "stability": "stable"}, "labels is a gesture"),
    ({"stability": "stable"}, "labels has neither a gesture nor an object"),
    ({"group": "a\nb"}, "holds a line break"),
    (["object"], "labels=\\['object'\\]; expected a mapping"),
])
def test_bad_labels_are_refused_before_anything_is_written(tmp_path, labels, expected):
    bag = tmp_path / "bag.mcap"
    png_bag(bag, 2)
    with pytest.raises(ValueError, match=expected):
        bag_to_image_set(bag, tmp_path / "set", labels=labels)
    assert not (tmp_path / "set").exists()


# -- every encoding through real CDR messages ---------------------------------------------------

def test_every_raw_encoding_and_jpeg_read_back_from_a_bag(tmp_path):
    rgb = make_frame(10, 14, channels=3, seed=1)
    grey = make_frame(10, 14, channels=1, seed=2)
    alpha = np.full((10, 14, 1), 200, np.uint8)
    stored = {"mono8": grey, "mono16": grey.astype(np.uint16) * 257, "rgb8": rgb,
              "bgr8": rgb[:, :, ::-1], "rgba8": np.concatenate([rgb, alpha], 2),
              "bgra8": np.concatenate([rgb[:, :, ::-1], alpha], 2)}
    msgs = []
    for k, (encoding, pixels) in enumerate(stored.items()):
        msg = raw_image(pixels, encoding, stamp_ns=T0 + k, padding=k % 3,
                        bigendian=encoding == "mono16")
        msgs.append((f"/raw/{encoding}", IMAGE_TYPE, msg, T0 + k))
    y, x = np.mgrid[0:40, 0:48]
    smooth = np.stack([(3 * x).astype(np.uint8), (4 * y).astype(np.uint8),
                       (x + y).astype(np.uint8)], 2)
    msgs.append(("/jpeg", COMPRESSED_TYPE,
                 encode_compressed_image(smooth, format="jpeg", quality=95), T0 + 10))
    write_bag(tmp_path / "all.mcap", msgs)
    assert bag_topics(tmp_path / "all.mcap") == sorted(
        [BagTopic(f"/raw/{e}", IMAGE_TYPE, 1) for e in stored]
        + [BagTopic("/jpeg", COMPRESSED_TYPE, 1)])
    for k, encoding in enumerate(stored):
        (frame,) = read_bag_frames(tmp_path / "all.mcap", f"/raw/{encoding}")
        assert frame.stamp_ns == T0 + k
        np.testing.assert_array_equal(frame.image, grey if encoding.startswith("mono") else rgb)
    (frame,) = read_bag_frames(tmp_path / "all.mcap", "/jpeg")
    assert frame.image.shape == smooth.shape
    assert np.abs(frame.image.astype(int) - smooth).mean() < 2.5


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.LZ4,
                                         CompressionType.ZSTD])
def test_chunks_of_every_compression_and_size(tmp_path, compression):
    bag = tmp_path / "bag.mcap"
    frames = png_bag(bag, 9, chunk_size=1, compression=compression)  # a chunk per message
    got = list(read_bag_frames(bag))
    assert [f.stamp_ns for f in got] == [T0 + i * SECOND - 10**6 for i in range(9)]
    for f, expected in zip(got, frames):
        np.testing.assert_array_equal(f.image, expected)


def test_a_zero_stamp_is_replaced_by_the_log_time(tmp_path):
    msg = encode_compressed_image(make_frame(4, 4, channels=1), stamp_ns=0)
    write_bag(tmp_path / "b.mcap", [(TOPIC, COMPRESSED_TYPE, msg, T0 + 5)])
    assert [f.stamp_ns for f in read_bag_frames(tmp_path / "b.mcap")] == [T0 + 5]


def test_a_rosbag2_folder_with_one_mcap_file(tmp_path):
    folder = tmp_path / "rosbag2_2026_12_15"
    folder.mkdir()
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    png_bag(folder / "rosbag2_2026_12_15_0.mcap", 3)
    assert bag_topics(folder) == [BagTopic(TOPIC, COMPRESSED_TYPE, 3)]
    assert len(list(read_bag_frames(folder))) == 3
    png_bag(folder / "rosbag2_2026_12_15_1.mcap", 3)
    with pytest.raises(ValueError, match="is a folder; expected a ROS 2 bag \\(an MCAP file\\) "
                                         "or a rosbag2 folder holding one .mcap file \\(found "
                                         "2: rosbag2_2026_12_15_0.mcap, rosbag2_2026_12_15_1"):
        bag_topics(folder)


# -- topics, ranges ------------------------------------------------------------------------------

def test_topics_with_other_topics_in_the_bag(tmp_path):
    bag = tmp_path / "bag.mcap"
    chatter = [("/chatter", STRING_TYPE, {"data": f"{i}"}, T0 + i) for i in range(4)]
    raw = [("/hand/image_raw", IMAGE_TYPE, raw_image(make_frame(4, 4, channels=1), "mono8"),
            T0 + 10 + i) for i in range(5)]
    png_bag(bag, 7, extra=chatter + raw)
    assert bag_topics(bag) == [BagTopic(TOPIC, COMPRESSED_TYPE, 7),
                               BagTopic("/hand/image_raw", IMAGE_TYPE, 5)]
    with pytest.raises(ValueError, match=f"bag {bag}: has 2 image topics, "
                                         f"{TOPIC} \\({COMPRESSED_TYPE}\\), /hand/image_raw "
                                         f"\\({IMAGE_TYPE}\\); choose one with topic="):
        read_bag_frames(bag)
    with pytest.raises(ValueError, match=f"bag {bag}: no image topic '/camera'; its image "
                                         f"topics: {TOPIC} "):
        read_bag_frames(bag, "/camera")
    with pytest.raises(ValueError, match="no image topic '/chatter'; /chatter is "
                                         "std_msgs/msg/String, not an image topic"):
        read_bag_frames(bag, "/chatter")
    assert len(list(read_bag_frames(bag, "/hand/image_raw"))) == 5


def test_a_bag_without_image_topics(tmp_path):
    bag = write_bag(tmp_path / "talk.mcap", [("/chatter", STRING_TYPE, {"data": "hi"}, T0)])
    assert bag_topics(bag) == []
    with pytest.raises(ValueError, match="has no image topic \\(sensor_msgs/msg/Image, "
                                         "sensor_msgs/msg/CompressedImage\\); its topics: "
                                         "/chatter \\(std_msgs/msg/String\\)"):
        read_bag_frames(bag)


def test_start_end_are_seconds_from_the_bags_first_message_and_every_keeps_every_nth(tmp_path):
    bag = tmp_path / "bag.mcap"
    # the bag starts 2 s before the first frame, with a message of another topic
    png_bag(bag, 36, extra=[("/chatter", STRING_TYPE, {"data": "start"}, T0 - 2 * SECOND)])

    def seconds(**kw):
        return [(f.stamp_ns + 10**6 - T0) // SECOND for f in read_bag_frames(bag, **kw)]

    assert seconds() == list(range(36))
    assert seconds(start=12) == list(range(10, 36))  # [start, end): frame i is at i + 2 s
    assert seconds(start=12, end=22) == list(range(10, 20))
    assert seconds(end=2.5) == [0]
    assert seconds(every=10) == [0, 10, 20, 30]
    assert seconds(start=4, end=20, every=5) == [2, 7, 12, 17]
    calls = []
    bag_to_image_set(bag, tmp_path / "set", start=4, end=20, every=5,
                     progress=lambda d, t: calls.append((d, t)))
    assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert len(load_image_set(tmp_path / "set")) == 4


@pytest.mark.parametrize("kw, expected", [
    ({"start": -1}, "start=-1; expected seconds from the bag's first message"),
    ({"end": float("nan")}, "end=nan; expected seconds"),
    ({"start": "1"}, "start='1'; expected seconds"),
    ({"start": True}, "start=True; expected seconds"),
    ({"start": 5, "end": 5}, "end=5.0 is not after start=5.0"),
    ({"every": 0}, "every=0; expected a positive integer"),
    ({"every": 1.5}, "every=1.5; expected a positive integer"),
])
def test_bad_ranges_are_refused(tmp_path, kw, expected):
    bag = tmp_path / "bag.mcap"
    png_bag(bag, 2)
    with pytest.raises(ValueError, match=expected):
        read_bag_frames(bag, **kw)


def test_an_empty_range_writes_nothing(tmp_path):
    bag = tmp_path / "bag.mcap"
    png_bag(bag, 3)
    with pytest.raises(ValueError, match=rf"no frame of {TOPIC} in the range start=100 \(seconds"):
        bag_to_image_set(bag, tmp_path / "set", start=100)
    assert not (tmp_path / "set").exists()


# -- outputs -----------------------------------------------------------------------------------

def test_outputs_refused_and_overwrite(tmp_path):
    bag = tmp_path / "data" / "bag.mcap"
    bag.parent.mkdir()
    png_bag(bag, 3)
    with pytest.raises(ValueError, match="folder is not empty; choose an empty one or pass "
                                         "overwrite=True"):
        bag_to_image_set(bag, tmp_path / "data")
    with pytest.raises(ValueError, match=f"out {tmp_path / 'data'} contains the bag"):
        bag_to_image_set(bag, tmp_path / "data", overwrite=True)
    with pytest.raises(ValueError, match="exists and is not a folder"):
        bag_to_image_set(bag, bag, overwrite=True)
    folder = tmp_path / "rosbag2"  # a rosbag2 folder: no output inside it
    folder.mkdir()
    png_bag(folder / "rosbag2_0.mcap", 2)
    with pytest.raises(ValueError, match=f"out {folder / 'set'} lies inside the bag {folder}"):
        bag_to_image_set(folder, folder / "set")
    out = tmp_path / "set"
    bag_to_image_set(bag, out)
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="folder is not empty"):
        bag_to_image_set(bag, out)
    png_bag(tmp_path / "long.mcap", 5)
    bag_to_image_set(tmp_path / "long.mcap", out, overwrite=True)
    assert sorted(os.listdir(out)) == ["images", "labels.csv", "notes.txt"]
    assert len(os.listdir(out / "images")) == 5 and len(load_image_set(out)) == 5


def test_a_failure_part_way_leaves_the_output_as_it_was(tmp_path):
    bag = tmp_path / "bag.mcap"
    good = [(TOPIC, COMPRESSED_TYPE, encode_compressed_image(make_frame(4, 4, seed=i)),
             T0 + i) for i in range(5)]
    bad = (TOPIC, COMPRESSED_TYPE, {**good[0][2], "data": b"\x89PNG broken"}, T0 + 9)
    write_bag(bag, good + [bad])
    out = tmp_path / "set"
    with pytest.raises(ValueError, match=f"bag {bag} {TOPIC} message 6 \\(log time {T0 + 9}\\) "
                                         "\\(sensor_msgs/CompressedImage\\) data is not a "
                                         "readable PNG image"):
        bag_to_image_set(bag, out)
    assert not out.exists()  # no half-written set, and not the folder it made
    png_bag(tmp_path / "old.mcap", 2)
    bag_to_image_set(tmp_path / "old.mcap", out, overwrite=True)
    before = {p: (out / p).read_bytes() for p in ("labels.csv", "images/000000.png")}
    with pytest.raises(ValueError, match="not a readable PNG image"):
        bag_to_image_set(bag, out, overwrite=True)
    assert sorted(os.listdir(out)) == ["images", "labels.csv"]
    assert sorted(os.listdir(out / "images")) == ["000000.png", "000001.png"]
    assert {p: (out / p).read_bytes() for p in before} == before


# -- truncated, corrupt and foreign files ------------------------------------------------------

def test_a_truncated_bag_gives_its_frames_up_to_the_last_complete_chunk(tmp_path):
    bag = tmp_path / "bag.mcap"
    frames = png_bag(bag, 36, chunk_size=1)  # a chunk per frame, as a recorder flushes
    data = bag.read_bytes()
    counts = []
    for cut in (len(data) - 1, len(data) * 3 // 4, len(data) // 2, len(data) // 5):
        short = tmp_path / f"cut{cut}.mcap"
        short.write_bytes(data[:cut])
        with pytest.warns(TruncatedBagWarning, match=f"bag {short}: ends before its footer"):
            got = list(read_bag_frames(short))
        for f, expected in zip(got, frames):  # a prefix, exact
            np.testing.assert_array_equal(f.image, expected)
        with pytest.warns(TruncatedBagWarning):
            assert bag_topics(short) == ([BagTopic(TOPIC, COMPRESSED_TYPE, len(got))]
                                         if got else [])
        counts.append(len(got))
    assert counts[0] == 36  # only the footer cut off: every frame
    assert counts == sorted(counts, reverse=True) and 0 < counts[3] < counts[1] < 36
    short = tmp_path / f"cut{len(data) // 2}.mcap"
    with pytest.warns(TruncatedBagWarning):
        bag_to_image_set(short, tmp_path / "set")
    assert len(load_image_set(tmp_path / "set")) == counts[2]
    short = tmp_path / "cut200.mcap"  # before the end of the first chunk: nothing to read
    short.write_bytes(data[:200])
    with pytest.warns(TruncatedBagWarning):
        assert bag_topics(short) == []
    with pytest.warns(TruncatedBagWarning), \
            pytest.raises(ValueError, match="has no image topic .*; its topics: none"):
        read_bag_frames(short)


def test_a_complete_bag_with_a_corrupt_chunk_is_an_error(tmp_path):
    bag = tmp_path / "bag.mcap"
    png_bag(bag, 4)
    data = bytearray(bag.read_bytes())
    middle = len(data) // 3
    data[middle:middle + 16] = bytes(16)
    bag.write_bytes(bytes(data))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=f"bag {bag}: is corrupt near byte [0-9,]+: a "
                                             "chunk's CRC does not match its data"):
            bag_topics(bag)


@pytest.mark.parametrize("content, expected", [
    (b"", "is empty; expected a ROS 2 bag \\(an MCAP file\\)"),
    (b"file,gesture\na.png,left\n", "is not an MCAP file \\(it starts with b'file,ges'\\)"),
    (b"#ROSBAG V2.0\n" + bytes(100), "is a ROS 1 bag; convert it to MCAP first"),
    (b"SQLite format 3\x00" + bytes(100), "is a rosbag2 SQLite \\(.db3\\) bag; convert it"),
    (b"\x89MCAP0\r\n", "is corrupt near byte|ends before"),
])
def test_files_that_are_not_bags(tmp_path, content, expected):
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncatedBagWarning)
        try:
            topics = bag_topics(path)
        except ValueError as e:
            assert f"bag {path}: " in str(e)
            assert re.search(expected, str(e)), str(e)
        else:  # only the magic: a recording that wrote nothing yet
            assert content == b"\x89MCAP0\r\n" and topics == []


def test_paths_that_are_not_regular_files(tmp_path):
    with pytest.raises(ValueError, match=f"bag {tmp_path / 'missing.mcap'}: no such file"):
        bag_topics(tmp_path / "missing.mcap")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(ValueError, match="is a folder; expected a ROS 2 bag .* \\(found none\\)"):
        read_bag_frames(tmp_path / "empty_dir")
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="is a FIFO \\(named pipe\\), not a regular file; "
                                         "expected a ROS 2 bag"):
        bag_topics(fifo)


def test_without_the_bag_extra_the_message_says_what_to_install(tmp_path, monkeypatch):
    bag = tmp_path / "bag.mcap"
    png_bag(bag, 1)
    for name in ("mcap", "mcap.records", "mcap.stream_reader", "mcap_ros2",
                 "mcap_ros2.decoder"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(ImportError, match='pip install "vplnet\\[bag\\]"'):
        bag_topics(bag)


def test_a_partly_labelled_set_still_names_its_unlabelled_row(tmp_path):
    bag = tmp_path / "bag.mcap"
    png_bag(bag, 3)
    bag_to_image_set(bag, tmp_path / "set", labels={"object": "cube"})
    labels = tmp_path / "set" / "labels.csv"
    lines = labels.read_text().splitlines()
    lines[2] = lines[2].replace(",cube,", ",,")  # one row left out while labelling
    labels.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=f"{labels} line 3 \\(file 'images/000001.png'\\) has "
                                         "neither a gesture nor an object label"):
        load_image_set(tmp_path / "set")
    assert len(load_image_set(tmp_path / "set", skip_bad=True)) == 2
