"""Hostile ROS 2 bags (issue 22, item 6): a small MCAP file whose one zstd chunk holds
millions of tiny messages.  mcap's ``breakup_chunk`` built a list of every record of a
chunk at once (a 47 KB file of 16 million one-byte messages: 4.2 GB and 96 s, twice in
``vplnet live`` before its first frame); the chunk is now walked record by record and a
chunk of more than a million records is refused, naming the file, the chunk's offset and
the bound.  The bags are written by hand (record by record, as the MCAP spec lays them
out), so that the hostile ones are cheap to make."""

import struct
import time
import zlib

import pytest
from hostile import bounded

from vplnet.cli import main
from vplnet.data import bag_topics
from vplnet.data._bag import _MAX_CHUNK_RECORDS

pytest.importorskip("mcap_ros2")
zstandard = pytest.importorskip("zstandard")

MAGIC = b"\x89MCAP0\r\n"
TOPIC = "/hand/image/compressed"
TYPE = "sensor_msgs/msg/CompressedImage"


def record(opcode, body):
    return struct.pack("<BQ", opcode, len(body)) + body


def string(text):
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def message(log_time, data=b"x", channel=1):
    return record(0x05, struct.pack("<HIQQ", channel, 0, log_time, log_time) + data)


SCHEMA = record(0x03, struct.pack("<H", 1) + string(TYPE) + string("ros2msg")
                + struct.pack("<I", 0))
CHANNEL = record(0x04, struct.pack("<HH", 1, 1) + string(TOPIC) + string("cdr")
                 + struct.pack("<I", 0))
HEADER = record(0x01, string("ros2") + string("hand-written"))


def chunk(inner, *, compress=True):
    data = zstandard.ZstdCompressor(level=3).compress(inner) if compress else inner
    body = (struct.pack("<QQQI", 0, 0, len(inner), zlib.crc32(inner))
            + string("zstd" if compress else "") + struct.pack("<Q", len(data)) + data)
    return record(0x06, body)


def write_mcap(path, inner, *, compress=True):
    """An MCAP file of one chunk holding ``inner`` (the chunk's records), no summary."""
    path.write_bytes(MAGIC + HEADER + chunk(inner, compress=compress)
                     + record(0x0F, struct.pack("<I", 0))
                     + record(0x02, struct.pack("<QQI", 0, 0, 0)) + MAGIC)
    return path


def tiny_messages(n):
    """The records of a chunk of ``n`` one-byte messages (all at one log time, so that they
    compress to almost nothing: 2 million of them are 64 MB, about 6 KB of zstd)."""
    return SCHEMA + CHANNEL + message(1_000) * n


CHUNK_AT = len(MAGIC) + len(HEADER)  # the byte offset of the one chunk


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """A bag of 2 million one-byte messages in one zstd chunk: ~6 KB on disk."""
    path = write_mcap(tmp_path_factory.mktemp("bags") / "hostile.mcap", tiny_messages(2_000_000))
    assert path.stat().st_size < 20_000
    return path


def refusal(path):
    return (f"bag {path}: the chunk at byte {CHUNK_AT:,} holds more than "
            f"{_MAX_CHUNK_RECORDS:,} records; expected at most that many")


def test_a_chunk_of_two_million_tiny_messages_is_refused_in_bounded_memory(hostile):
    # 61 MiB measured (the chunk decompressed); before: a list of 2 million records as well
    with bounded(30, 100):  # tracemalloc slows every allocation: the time is checked below
        with pytest.raises(ValueError) as err:
            bag_topics(hostile)
    assert str(err.value).startswith(refusal(hostile)), err.value
    assert "\n" not in str(err.value)


def test_the_refusal_is_quick_in_the_readers_and_the_live_source(hostile):
    """bag_topics, read_bag_frames and McapSource (``live --source mcap:``) each refuse it
    within seconds (0.5 s measured on a shared 2-core machine; before: 10 s and more)."""
    from vplnet.data import read_bag_frames
    from vplnet.live import McapSource

    for read in (bag_topics, read_bag_frames, McapSource):
        t0 = time.perf_counter()
        with pytest.raises(ValueError) as err:
            read(hostile)
        assert time.perf_counter() - t0 < 3, read
        assert str(err.value).startswith(refusal(hostile)), err.value


@pytest.mark.parametrize("argv", [["data", "topics", "{bag}"],
                                  ["data", "from-bag", "{bag}", "--out", "{out}"]])
def test_the_cli_says_it_in_one_line_and_writes_nothing(hostile, tmp_path, capsys, argv):
    out = tmp_path / "set"
    rc = main([a.format(bag=hostile, out=out) for a in argv])
    err = capsys.readouterr().err
    assert rc == 1, err  # a bad bag fails the run, as a corrupt one does
    assert refusal(hostile) in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_a_chunk_of_many_messages_within_the_bound_is_walked_one_at_a_time(tmp_path):
    """100,000 messages (3.1 MB decompressed): counted in bounded memory -- not a list of
    100,000 records -- and time."""
    bag = write_mcap(tmp_path / "many.mcap", tiny_messages(100_000))
    with bounded(30, 10):  # about 4 MB; before: about 20 MB (40 MB measured at 200,000)
        topics = bag_topics(bag)
    assert [tuple(t) for t in topics] == [(TOPIC, TYPE, 100_000)]
    t0 = time.perf_counter()
    assert bag_topics(bag) == topics
    assert time.perf_counter() - t0 < 3  # 0.15 s measured


def test_the_bound_itself_is_accepted(tmp_path):
    """Exactly ``_MAX_CHUNK_RECORDS`` records (schema and channel included) is read."""
    bag = write_mcap(tmp_path / "edge.mcap", tiny_messages(_MAX_CHUNK_RECORDS - 2))
    assert bag_topics(bag)[0].count == _MAX_CHUNK_RECORDS - 2
    bag = write_mcap(tmp_path / "over.mcap", tiny_messages(_MAX_CHUNK_RECORDS - 1))
    with pytest.raises(ValueError, match="holds more than 1,000,000 records"):
        bag_topics(bag)


@pytest.mark.parametrize("inner, expected", [
    (SCHEMA + CHANNEL + message(5)[:-3], r"a chunk.s last record runs 3 bytes past its data"),
    (SCHEMA + CHANNEL + b"\x05\x00\x00", r"a chunk's record at byte [0-9,]+ of its data is "
                                         r"cut off"),
    (SCHEMA + CHANNEL + record(0x05, b"\x01\x00"), r"a message record of 2 bytes; expected "
                                                   r"at least 22"),
])
def test_a_chunk_with_a_bad_record_framing_is_corrupt(tmp_path, inner, expected):
    bag = write_mcap(tmp_path / "bad.mcap", inner, compress=False)
    with pytest.raises(ValueError, match=rf"bag {bag}: is corrupt .*{expected}"):
        bag_topics(bag)


def test_a_hand_written_bag_reads_as_the_mcap_writers_do(tmp_path):
    """The hand-written layout is a real bag: other records in a chunk are skipped."""
    inner = SCHEMA + CHANNEL + message(7) + record(0x42, b"ignored") + message(9)
    bag = write_mcap(tmp_path / "ok.mcap", inner)
    assert [tuple(t) for t in bag_topics(bag)] == [(TOPIC, TYPE, 2)]
