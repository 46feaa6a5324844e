"""ROS 2 bags (MCAP): their image topics, their frames, and image sets made from them.

A ROS 2 bag recorded with ``ros2 bag record -s mcap`` (the default storage since ROS 2
Iron) is a folder with one ``.mcap`` file, or the file alone; either is accepted.  The
messages are read with the ``mcap`` and ``mcap-ros2-support`` libraries (the ``bag`` extra:
``pip install "vplnet[bag]"``), CDR-encoded with a ``ros2msg`` schema; the image topics are
those of ``sensor_msgs/msg/Image`` and ``sensor_msgs/msg/CompressedImage``, decoded by
:func:`~vplnet.data.decode_image_message`.

Reading
    The file is read from the start to the end, record by record, in the order it was
    written (the recording order), never as a whole: a regular file only (never a FIFO or
    a device), each record at most 512 MiB and each chunk at most 512 MiB once
    decompressed (checked while decompressing, so a lying header cannot fill the memory),
    chunk CRCs checked.  A chunk's records are walked one at a time from their opcode +
    length framing, and a chunk of more than 1,000,000 records is refused, naming the
    file and the chunk's offset: a chunk of mcap's default size (768 KiB for rosbag2, 1 MiB
    for the Python writer) holds at most 33,825, while 16 million one-byte messages fit in
    47 KB of zstd.  A file that is not an MCAP file says what it is instead (a ROS 1
    bag, a rosbag2 SQLite ``.db3`` file).
Truncated bags
    A file that does not end with the MCAP magic -- a recorder killed mid-way, a copy cut
    short -- is read up to its last complete record: every frame of the chunks that were
    written completely comes out, the incomplete last chunk is dropped, and a
    :class:`TruncatedBagWarning` says so.  A complete file with a bad record in it (a CRC
    mismatch, a record that cannot be parsed) is an error naming the file.
Time
    ``start`` and ``end`` are seconds from the bag's first message (the smallest log time
    of any message, of any topic), selecting frames logged in ``[start, end)``; the stamp
    of a frame is its ``header.stamp`` (the camera's time), or its log time where the
    stamp is zero (a driver that leaves it unset).
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import numbers
import os
import shutil
import struct
import tempfile
import warnings
import zlib
from array import array
from pathlib import Path
from typing import NamedTuple

from PIL import Image

from vplnet._atomic import check_not_input
from vplnet._files import FileRefused, open_regular
from vplnet.data._mix import install_set_files
from vplnet.data._ros_images import StampedFrame, decode_image_message
from vplnet.data._set_window import WINDOW_FILE, window_file_text
from vplnet.nets import parse_targets

__all__ = ["BagTopic", "TruncatedBagWarning", "bag_to_image_set", "bag_topics",
           "read_bag_frames"]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
LABEL_COLUMNS = ("gesture", "object", "stability", "group", "pose")
_MAGIC = b"\x89MCAP0\r\n"
_MAX_BAG_BYTES = 2**44  # a regular file of any real size: memory is bounded per record
_MAX_RECORD_BYTES = 512 * 2**20  # one record (a chunk, or a message outside chunks)
_MAX_CHUNK_BYTES = 512 * 2**20  # one chunk, decompressed
# Records in one chunk: a 1 MiB chunk (mcap's default; rosbag2 writes 768 KiB) holds at most
# 33,825 (31-byte empty messages); 16 million of them fit in 47 KB of zstd.
_MAX_CHUNK_RECORDS = 1_000_000
_FRAME = struct.Struct("<BQ")  # a record's opcode and length
_MESSAGE_HEAD = struct.Struct("<H4xQ8x")  # channel id, (sequence), log time, (publish time)
_SCHEMA, _CHANNEL, _MESSAGE = 0x03, 0x04, 0x05
_EXPECTED = "a ROS 2 bag (an MCAP file)"


class BagTopic(NamedTuple):
    """An image topic of a bag.

    Attributes
    ----------
    topic : str
        E.g. ``"/hand/image/compressed"``.
    type : str
        ``"sensor_msgs/msg/Image"`` or ``"sensor_msgs/msg/CompressedImage"``.
    count : int
        Its messages in the bag (in the readable part of a truncated bag).
    """

    topic: str
    type: str
    count: int


class TruncatedBagWarning(UserWarning):
    """A bag that ends before its footer (a recording that did not finish): it is read up
    to its last complete record."""


def _mcap():
    try:
        from mcap import records, stream_reader
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        raise ImportError('reading ROS 2 bags needs the mcap libraries; install them with '
                          'pip install "vplnet[bag]"') from None
    return records, stream_reader, DecoderFactory


def _bag_file(path):
    """The MCAP file of ``path``: the file itself, or the one ``.mcap`` of a bag folder."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix == ".mcap" and p.is_file())
        if len(files) != 1:
            found = f"{len(files)}: {', '.join(p.name for p in files)}" if files else "none"
            raise ValueError(f"bag {path}: is a folder; expected {_EXPECTED} or a rosbag2 "
                             f"folder holding one .mcap file (found {found})")
        return files[0]
    return path


def _not_mcap(path, head):
    if head.startswith(b"#ROSBAG"):
        what = "a ROS 1 bag; convert it to MCAP first (mcap convert IN.bag OUT.mcap)"
    elif head.startswith(b"SQLite format 3"):
        what = ("a rosbag2 SQLite (.db3) bag; convert it to MCAP first (ros2 bag convert, "
                "with storage_id: mcap)")
    elif not head:
        what = "empty"
    else:
        what = f"not an MCAP file (it starts with {head[:8]!r})"
    return ValueError(f"bag {path}: is {what}; expected {_EXPECTED}")


def _decompress(chunk):
    """A chunk's records as bytes, decompressed with the bound and the CRC checked (the
    caller names the file)."""
    size = chunk.uncompressed_size
    if size > _MAX_CHUNK_BYTES:
        raise ValueError(f"a chunk of {size:,} bytes; expected at most "
                         f"{_MAX_CHUNK_BYTES:,} (a corrupt file?)")
    if chunk.compression == "":
        data = chunk.data
    elif chunk.compression == "zstd":
        import zstandard

        parts, got = [], 0
        with zstandard.ZstdDecompressor().stream_reader(chunk.data) as reader:
            while got <= size:
                part = reader.read(size + 1 - got)
                if not part:
                    break
                parts.append(part)
                got += len(part)
        data = b"".join(parts)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size + 1)
    else:
        raise ValueError(f"a chunk compressed with {chunk.compression!r}; "
                         "expected zstd, lz4 or none")
    if len(data) != size:
        raise ValueError(f"a chunk decompresses to {len(data):,} bytes, not the "
                         f"{size:,} its header says")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("a chunk's CRC does not match its data")
    return data


class _TooManyRecords(ValueError):
    """A chunk of more records than ``_MAX_CHUNK_RECORDS`` (refused in a truncated bag too)."""


class _Bag:
    """One pass over a bag's messages, in file order, with its schemas and channels."""

    def __init__(self, path, *, warn=True):
        self.shown = path
        self.warn = warn
        self.path = _bag_file(path)
        self.truncated = False
        self.channels = {}  # id -> Channel
        self.schemas = {}  # id -> Schema

    def messages(self):
        """Yield ``(channel, log_time, data)`` for every message, in the order of the file."""
        records, stream_reader, _ = _mcap()
        try:
            fh = open_regular(self.path, max_bytes=_MAX_BAG_BYTES, expected=_EXPECTED)
        except FileRefused as e:
            raise ValueError(f"bag {self.shown}: {e.reason}") from None
        with fh:
            head = fh.read(len(_MAGIC))
            if head != _MAGIC:
                raise _not_mcap(self.shown, head + fh.read(8))
            fh.seek(-len(_MAGIC), os.SEEK_END)
            complete = fh.tell() > len(_MAGIC) and fh.read(len(_MAGIC)) == _MAGIC
            fh.seek(0)
            reader = stream_reader.StreamReader(fh, emit_chunks=True,
                                                record_size_limit=_MAX_RECORD_BYTES)
            it = reader.records
            while True:
                at = fh.tell() or len(_MAGIC)  # where the next record starts
                try:
                    record = next(it)
                    inner = (iter([record]) if not isinstance(record, records.Chunk) else
                             self._chunk_records(records, record, at))
                    rec = next(inner, None)
                except StopIteration:
                    record, inner, rec = None, iter(()), None
                except _TooManyRecords as e:
                    raise ValueError(f"bag {self.shown}: {e}") from None
                except Exception as e:  # noqa: BLE001 -- any parse failure: where and why
                    if not complete:
                        self._truncated()
                        return
                    detail = str(e) or type(e).__name__
                    raise ValueError(f"bag {self.shown}: is corrupt near byte "
                                     f"{fh.tell():,}: {detail}") from None
                while rec is not None:
                    if type(rec) is tuple:  # a message in a chunk: (channel id, time, data)
                        channel = self.channels.get(rec[0])
                        if channel is None:
                            raise ValueError(f"bag {self.shown}: a message of channel "
                                             f"{rec[0]}, which no record defines")
                        yield channel, rec[1], rec[2]
                    elif isinstance(rec, records.Message):
                        channel = self.channels.get(rec.channel_id)
                        if channel is None:
                            raise ValueError(f"bag {self.shown}: a message of channel "
                                             f"{rec.channel_id}, which no record defines")
                        yield channel, rec.log_time, rec.data
                    elif isinstance(rec, records.Schema):
                        self.schemas[rec.id] = rec
                    elif isinstance(rec, records.Channel):
                        self.channels[rec.id] = rec
                    try:
                        rec = next(inner, None)
                    except Exception as e:  # noqa: BLE001 -- a bad record in a chunk
                        if not complete:
                            self._truncated()
                            return
                        raise ValueError(f"bag {self.shown}: is corrupt in the chunk at "
                                         f"byte {at:,}: {e}") from None
                if record is None or isinstance(record, records.Footer):
                    if not complete:
                        self._truncated()
                    return

    def _truncated(self):
        self.truncated = True
        if self.warn:
            warnings.warn(TruncatedBagWarning(
                f"bag {self.shown}: ends before its footer (a recording that did not "
                "finish?); read up to its last complete record"), stacklevel=5)

    @staticmethod
    def _chunk_records(records, chunk, offset):
        """The schemas, channels and messages of a chunk, one at a time (never a list of
        them all: a small chunk of millions of tiny records would fill the memory): its
        records are counted first, from their opcode + length framing, and a chunk of more
        than ``_MAX_CHUNK_RECORDS`` is refused, naming its byte ``offset`` in the file."""
        data = _decompress(chunk)
        end, n, pos = len(data), 0, 0
        while pos < end:
            if pos + 9 > end:
                raise ValueError(f"a chunk's record at byte {pos:,} of its data is cut off")
            n += 1
            if n > _MAX_CHUNK_RECORDS:
                raise _TooManyRecords(
                    f"the chunk at byte {offset:,} holds more than {_MAX_CHUNK_RECORDS:,} "
                    "records; expected at most that many (a corrupt or hostile file? a "
                    "bag of many tiny messages can be rewritten with smaller chunks)")
            pos += 9 + _FRAME.unpack_from(data, pos)[1]
        if pos != end:
            raise ValueError(f"a chunk's last record runs {pos - end:,} bytes past its data")
        pos, head, message, least = 0, _MESSAGE_HEAD.unpack_from, _MESSAGE, _MESSAGE_HEAD.size
        while pos < end:
            opcode, length = _FRAME.unpack_from(data, pos)
            pos += 9
            if opcode == message:
                if length < least:
                    raise ValueError(f"a message record of {length} bytes; expected at "
                                     f"least {least}")
                channel_id, log_time = head(data, pos)
                yield channel_id, log_time, data[pos + least:pos + length]
            elif opcode in (_SCHEMA, _CHANNEL):
                from mcap.data_stream import ReadDataStream

                stream = ReadDataStream(io.BytesIO(data[pos:pos + length]))
                kind = records.Schema if opcode == _SCHEMA else records.Channel
                yield kind.read(stream)
            pos += length  # any other record (unknown to a chunk) is skipped, as mcap does

    def type_of(self, channel):
        """The message type of ``channel`` (its schema's name), or ``""``."""
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema is not None else ""

    def is_image(self, channel):
        schema = self.schemas.get(channel.schema_id)
        return (schema is not None and schema.name in IMAGE_TYPES
                and schema.encoding == "ros2msg" and channel.message_encoding == "cdr")


class _Survey(NamedTuple):
    topics: dict  # topic -> (type, array of log times) of the image topics
    others: dict  # topic -> type of the other topics
    first: int | None  # the smallest log time of any message


def _survey(path):
    bag = _Bag(path)
    topics, others, first = {}, {}, None
    last = times = None
    for channel, log_time, _ in bag.messages():
        if first is None or log_time < first:
            first = log_time
        if channel is not last:  # messages of one channel come in runs: look it up once
            last, times = channel, None
            if bag.is_image(channel):
                times = topics.setdefault(channel.topic, (bag.type_of(channel), array("q")))[1]
            else:
                others.setdefault(channel.topic, bag.type_of(channel) or "(no schema)")
        if times is not None:
            times.append(log_time)
    return _Survey(topics, others, first)


def bag_topics(path):
    """The image topics of a ROS 2 bag.

    Parameters
    ----------
    path : str or path-like
        An MCAP file, or a rosbag2 folder holding one.

    Returns
    -------
    topics : list of BagTopic
        ``(topic, type, count)`` of every ``sensor_msgs/msg/Image`` and
        ``sensor_msgs/msg/CompressedImage`` topic, sorted by topic; empty when the bag has
        none.

    Raises
    ------
    ValueError
        Not a regular file, not an MCAP file, a corrupt bag -- naming the file.
    ImportError
        Without the ``bag`` extra.
    """
    survey = _survey(path)
    return [BagTopic(t, ty, len(times)) for t, (ty, times) in sorted(survey.topics.items())]


def _list(topics):
    return ", ".join(f"{t} ({ty})" for t, ty in sorted(topics.items())) or "none"


def _choose_topic(path, survey, topic):
    images = {t: ty for t, (ty, _) in survey.topics.items()}
    if topic is None:
        if len(images) == 1:
            return next(iter(images))
        if not images:
            raise ValueError(f"bag {path}: has no image topic ({', '.join(IMAGE_TYPES)}); "
                             f"its topics: {_list(survey.others)}")
        raise ValueError(f"bag {path}: has {len(images)} image topics, {_list(images)}; "
                         "choose one with topic=")
    if topic not in images:
        other = (f"; {topic} is {survey.others[topic]}, not an image topic"
                 if topic in survey.others else "")
        raise ValueError(f"bag {path}: no image topic {topic!r}{other}; its image topics: "
                         f"{_list(images)}")
    return topic


def _seconds(value, name):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(value) or value < 0:
        raise ValueError(f"{name}={value!r}; expected seconds from the bag's first message "
                         "(a number >= 0) or None")
    return float(value)


def _check_range(start, end, every):
    start, end = _seconds(start, "start"), _seconds(end, "end")
    if start is not None and end is not None and end <= start:
        raise ValueError(f"end={end!r} is not after start={start!r}; expected start < end "
                         "(seconds from the bag's first message)")
    if isinstance(every, bool) or not isinstance(every, numbers.Integral) or every < 1:
        raise ValueError(f"every={every!r}; expected a positive integer (1 keeps every frame)")
    return start, end, int(every)


def _window_ns(survey, start, end):
    """The log-time range ``[lo, hi)`` selected by ``start`` / ``end`` (None: open)."""
    t0 = survey.first or 0
    lo = None if start is None else t0 + round(start * 1e9)
    hi = None if end is None else t0 + round(end * 1e9)
    return lo, hi


def _selected(times, lo, hi, every):
    """How many of ``times`` lie in ``[lo, hi)``, counting every ``every``-th."""
    n = sum(1 for t in times if (lo is None or t >= lo) and (hi is None or t < hi))
    return (n + every - 1) // every


class _Plan(NamedTuple):
    path: object
    topic: str
    lo: int | None
    hi: int | None
    every: int
    total: int


def _plan(path, topic, start, end, every):
    start, end, every = _check_range(start, end, every)
    survey = _survey(path)
    topic = _choose_topic(path, survey, topic)
    lo, hi = _window_ns(survey, start, end)
    total = _selected(survey.topics[topic][1], lo, hi, every)
    return _Plan(path, topic, lo, hi, every, total)


def _frames(plan):
    _, _, DecoderFactory = _mcap()
    factory = DecoderFactory()
    bag = _Bag(plan.path, warn=False)  # the survey has warned
    k = 0
    for channel, log_time, data in bag.messages():
        if channel.topic != plan.topic or not bag.is_image(channel):
            continue
        if (plan.lo is not None and log_time < plan.lo) or \
                (plan.hi is not None and log_time >= plan.hi):
            continue
        k += 1
        if (k - 1) % plan.every:
            continue
        name = f"bag {plan.path} {plan.topic} message {k} (log time {log_time})"
        try:
            decoded = factory.decoder_for(channel.message_encoding,
                                          bag.schemas[channel.schema_id])(data)
        except Exception as e:  # noqa: BLE001 -- a bad CDR message or schema
            raise ValueError(f"{name}: cannot be decoded as {bag.type_of(channel)} "
                             f"({type(e).__name__}: {e})") from None
        frame = decode_image_message(decoded, name=name)
        stamp = frame.stamp_ns or log_time
        yield StampedFrame(stamp, frame.image)


def read_bag_frames(path, topic=None, *, start=None, end=None, every=1):
    """The frames of an image topic of a ROS 2 bag, in the order they were recorded.

    The bag, the topic and the arguments are checked when this is called (one pass over
    the bag, without decoding frames); the frames are then decoded one at a time as the
    iterator is advanced.

    Parameters
    ----------
    path : str or path-like
        An MCAP file, or a rosbag2 folder holding one.
    topic : str, optional
        A ``sensor_msgs/msg/Image`` or ``sensor_msgs/msg/CompressedImage`` topic; by
        default the bag's one image topic.
    start, end : float, optional
        Seconds from the bag's first message (of any topic): the frames logged in
        ``[start, end)``; ``None`` is the bag's start / end.
    every : int, default 1
        Keep every ``every``-th frame of the range (the first, the ``every + 1``-th, ...).

    Returns
    -------
    frames : iterator of StampedFrame
        ``(stamp_ns, image)``: ``header.stamp`` in nanoseconds (the log time where the
        stamp is zero), and an ``(H, W)`` grey or ``(H, W, 3)`` RGB ``uint8`` frame.

    Raises
    ------
    ValueError
        The bag is not a regular file, not an MCAP file or corrupt; ``topic=None`` and the
        bag has no image topic or several (named); ``topic`` is not an image topic of the
        bag (its image topics listed); bad ``start`` / ``end`` / ``every``.  While
        iterating: a message that cannot be decoded, named with its topic and index.
    ImportError
        Without the ``bag`` extra.

    Warns
    -----
    TruncatedBagWarning
        The bag ends before its footer; its frames up to the last complete chunk are read.
    """
    return _frames(_plan(path, topic, start, end, every))


def _check_labels(labels):
    """``labels`` as a dict of column -> str, checked against the columns and row rules."""
    if labels is None:
        return {}
    if not hasattr(labels, "items"):
        raise ValueError(f"labels={labels!r}; expected a mapping of column to value, e.g. "
                         "{'object': 'cube'}")
    out = {}
    for key, value in labels.items():
        if key not in LABEL_COLUMNS:
            raise ValueError(f"labels: unknown column {key!r}; expected some of "
                             f"{', '.join(LABEL_COLUMNS)}")
        if not isinstance(value, str):
            raise ValueError(f"labels: {key}={value!r}; expected text")
        if any(c in value for c in "\r\n"):
            raise ValueError(f"labels: {key}={value!r} holds a line break")
        out[key] = value.strip()
    if out.get("pose"):
        try:
            ok = math.isfinite(float(out["pose"]))
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(f"labels: pose={out['pose']!r}; expected a finite number (an "
                             "angle, a frame index)")
    row = [[out.get("gesture", ""), out.get("object", ""), out.get("stability", "")]]
    if any(row[0]):
        try:
            parse_targets(row, name="labels")
        except ValueError as e:
            raise ValueError(str(e).replace("labels row 0", "labels").replace(
                " (1 such row(s))", "")) from None
    return out


def bag_to_image_set(bag, out, *, topic=None, every=1, start=None, end=None, labels=None,
                     overwrite=False, progress=None, window=None):
    """Write the frames of a bag's image topic as an image set (PNGs and ``labels.csv``).

    The set is ``out/images/000000.png``, ``000001.png``, ... (grey or RGB, lossless) and
    ``out/labels.csv`` with the columns ``file``, ``stamp`` (the frame's stamp in
    nanoseconds), ``gesture``, ``object``, ``stability``, ``group`` and ``pose``: empty,
    to be filled in, except the columns given in ``labels`` (the same value on every row:
    one bag per object or gesture is how people record).  :func:`load_image_set` reads
    it; without a gesture or object label it is an unlabelled set.

    Parameters
    ----------
    bag : str or path-like
        An MCAP file, or a rosbag2 folder holding one.
    out : str or path-like
        The set's folder; created if missing.  A non-empty folder is refused unless
        ``overwrite=True`` (then ``images/`` and ``labels.csv`` are replaced); a folder
        that is, contains or lies inside the bag is refused.
    topic, every, start, end
        As :func:`read_bag_frames`.
    labels : mapping, optional
        Column -> value for every row, columns among ``gesture``, ``object``,
        ``stability``, ``group``, ``pose`` (e.g. ``{"object": "cube", "stability":
        "stable", "group": "session1"}``); checked against the label rules first.
    overwrite : bool, default False
    progress : callable, optional
        Called as ``progress(done, total)`` after each frame written.
    window : Window, optional
        The window the frames are to be cut with (the processing rectangle around the
        gripper), stored as ``out/window.json`` (:func:`read_set_window`) and installed
        with ``labels.csv``; the frames are written whole.  None: the set stores none (an
        old ``window.json`` is removed).

    Returns
    -------
    labels_path : pathlib.Path

    Raises
    ------
    ValueError
        Everything :func:`read_bag_frames` raises; bad ``labels``; a refused ``out``; no
        frame in the range -- checked before anything is written.

    Warns
    -----
    TruncatedBagWarning
        The bag ends before its footer; the frames up to its last complete chunk are
        written.

    Notes
    -----
    Atomic as :func:`write_image_set`: the PNGs go to a temporary folder in ``out`` and
    ``labels.csv`` to a temporary file; only when every frame is written are they moved
    into place (the old ``images/`` aside first, deleted last).  A failure part-way leaves
    ``out`` as it was (a folder this call created is removed again).
    """
    labels = _check_labels(labels)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out {out}: exists and is not a folder")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise ValueError(f"out {out}: folder is not empty; choose an empty one or pass "
                         "overwrite=True")
    check_not_input(out, [("the bag", bag)], name="out", inside=True)
    plan = _plan(bag, topic, start, end, every)
    if plan.total == 0:
        bounds = ", ".join(f"{k}={v!r}" for k, v in (("start", start), ("end", end))
                           if v is not None)
        where = (f"in the range {bounds} (seconds from the bag's first message)" if bounds
                 else "in the bag")
        raise ValueError(f"bag {bag}: no frame of {plan.topic} {where}")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    staged = Path(tempfile.mkdtemp(prefix=".images.", suffix=".tmp", dir=out))
    done = False
    try:
        rows = []
        for i, frame in enumerate(_frames(plan)):
            name = f"{i:06d}.png"
            Image.fromarray(frame.image).save(staged / name, format="PNG")
            rows.append((f"images/{name}", str(frame.stamp_ns)))
            if progress is not None:
                progress(i + 1, plan.total)
        labels_path = install_set_files(out, {
            WINDOW_FILE: None if window is None else window_file_text(window),
            "labels.csv": _labels_csv(rows, labels)}, staged)
        done = True
    finally:
        shutil.rmtree(staged, ignore_errors=True)
        if created and not done:
            with contextlib.suppress(OSError):  # the folder this call made, if still empty
                out.rmdir()
    return labels_path


def _labels_csv(rows, labels):
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["file", "stamp", *LABEL_COLUMNS])
    fill = [labels.get(c, "") for c in LABEL_COLUMNS]
    for file, stamp in rows:
        w.writerow([file, stamp, *fill])
    return buf.getvalue()

