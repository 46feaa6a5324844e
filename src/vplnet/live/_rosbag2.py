"""Split recordings as rosbag2 lays them out: a folder, its files and its ``metadata.yaml``.

``ros2 bag record -o RUN --max-bag-size BYTES`` (or ``--max-bag-duration SECONDS``) writes
a folder ``RUN/`` holding ``RUN_0.mcap``, ``RUN_1.mcap``, ... and a ``metadata.yaml``
(``rosbag2_bagfile_information``) that lists them in order (``relative_file_paths``, and
per file its start, duration and message count).  :class:`~vplnet.live.McapRecorder` with
``max_bytes`` / ``max_duration_s`` writes the same layout (:func:`write_metadata`, replaced
at every new file, so a killed run's folder lists every file it began); :func:`bag_files`
reads the order back (from ``metadata.yaml``, or from the files' numbers where there is
none) and :class:`SplitMcapSource` replays all of the files in order as one source
(``vplnet live --source mcap:RUN/``).  Each file is a complete MCAP file that reads alone.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import warnings
from pathlib import Path

from vplnet.data import TruncatedBagWarning, bag_topics, read_bag_frames

from ._sources import StampedReplay

__all__ = ["METADATA", "SplitMcapSource", "bag_files", "write_metadata"]

METADATA = "metadata.yaml"
_FRAMES_TOPIC = "/vplnet/camera/compressed"  # (the recorder's; as live.FRAMES_TOPIC)
_NUMBERED = re.compile(r"_(\d+)\.mcap$")


def _q(text):
    """A YAML double-quoted scalar (JSON's string syntax is YAML's)."""
    return json.dumps(str(text))


def write_metadata(folder, files, topics):
    """Write ``folder/metadata.yaml`` (rosbag2's format, version 5, storage ``mcap``) at
    once (a temporary file replaced).

    Parameters
    ----------
    folder : path-like
    files : list of dict
        Per file, in order: ``path`` (its name in the folder), ``first_ns`` / ``last_ns``
        (its first and last log times, or None), ``messages`` and ``topics`` (topic ->
        messages).
    topics : dict of str to str
        Every topic and its message type.
    """
    folder = Path(folder)
    firsts = [f["first_ns"] for f in files if f["first_ns"] is not None]
    lasts = [f["last_ns"] for f in files if f["last_ns"] is not None]
    start = min(firsts) if firsts else 0
    counts = {}
    for f in files:
        for t, n in f["topics"].items():
            counts[t] = counts.get(t, 0) + n
    lines = ["rosbag2_bagfile_information:", "  version: 5", "  storage_identifier: mcap",
             "  duration:", f"    nanoseconds: {(max(lasts) - start) if lasts else 0}",
             "  starting_time:", f"    nanoseconds_since_epoch: {start}",
             f"  message_count: {sum(f['messages'] for f in files)}",
             "  topics_with_message_count:"]
    for topic, ty in topics.items():
        lines += ["    - topic_metadata:", f"        name: {_q(topic)}",
                  f"        type: {_q(ty)}", "        serialization_format: cdr",
                  '        offered_qos_profiles: ""',
                  f"      message_count: {counts.get(topic, 0)}"]
    lines += ['  compression_format: ""', '  compression_mode: ""', "  relative_file_paths:"]
    lines += [f"    - {_q(f['path'])}" for f in files]
    lines.append("  files:")
    for f in files:
        first = f["first_ns"] or 0
        lines += [f"    - path: {_q(f['path'])}", "      starting_time:",
                  f"        nanoseconds_since_epoch: {first}", "      duration:",
                  f"        nanoseconds: {(f['last_ns'] - first) if f['last_ns'] else 0}",
                  f"      message_count: {f['messages']}"]
    text = "\n".join(lines) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=".metadata.", suffix=".yaml", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, folder / METADATA)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _listed(meta):
    """The ``relative_file_paths`` of a rosbag2 ``metadata.yaml`` (its text), in order."""
    out, inside, indent = [], False, None
    for line in meta.splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        depth = len(line) - len(line.lstrip())
        if not inside:
            if line.strip() == "relative_file_paths:":
                inside, indent = True, depth
            continue
        item = line.strip()
        if depth < indent or (depth == indent and not item.startswith("- ")):
            break
        if not item.startswith("- "):
            break
        name = item[2:].strip()
        if name[:1] in "\"'":
            try:
                name = json.loads(name) if name[0] == '"' else name[1:-1].replace("''", "'")
            except ValueError:
                raise ValueError(f"cannot read the entry {item!r}") from None
        out.append(name)
    return out


def bag_files(folder):
    """The MCAP files of a rosbag2 folder, in their order.

    From ``metadata.yaml``'s ``relative_file_paths`` where it lists any (each a plain name
    of a file in the folder), else the folder's ``.mcap`` files in the order of their
    numbers (``RUN_0.mcap``, ``RUN_1.mcap``, ..., ``RUN_10.mcap``), then by name.

    Raises
    ------
    ValueError
        ``metadata.yaml`` lists a path outside the folder or a file that is missing, or the
        folder holds no ``.mcap`` file -- naming the folder and the entry.
    """
    folder = Path(folder)
    meta = folder / METADATA
    names = []
    if meta.is_file():
        try:
            names = _listed(meta.read_text(encoding="utf-8", errors="replace")[:1_000_000])
        except ValueError as exc:
            raise ValueError(f"bag {folder}: {METADATA}: {exc}") from None
    if names:
        files = []
        for name in names:
            if not name or "/" in name or "\\" in name or name in (".", ".."):
                raise ValueError(f"bag {folder}: {METADATA} lists {name!r}; expected the "
                                 "name of a file in the folder")
            p = folder / name
            if not p.is_file():
                raise ValueError(f"bag {folder}: {METADATA} lists {name}, which is not a "
                                 "file in the folder (a recording copied in part?)")
            files.append(p)
        return files
    files = [p for p in folder.iterdir() if p.suffix == ".mcap" and p.is_file()]
    if not files:
        raise ValueError(f"bag {folder}: a folder without .mcap files; expected a rosbag2 "
                         "folder (its .mcap files and metadata.yaml)")

    def key(p):
        m = _NUMBERED.search(p.name)
        return (0, int(m.group(1)), p.name) if m else (1, 0, p.name)

    return sorted(files, key=key)


class SplitMcapSource(StampedReplay):
    """The frames of a split recording (a rosbag2 folder of several MCAP files), file after
    file in the folder's order (:func:`bag_files`), at the recorded speed or as fast as
    possible -- as :class:`~vplnet.live.McapSource` delivers one file's.

    Every file is checked when the source is made (one pass over each); the topic is the
    first file's one image topic or, among several, the recording's frames
    (``/vplnet/camera/compressed``).

    Parameters
    ----------
    folder : path-like
    topic : str, optional
    realtime : bool, default True

    Attributes
    ----------
    files : list of Path
    warning : str or None
        A file ends before its footer (the last one of a killed run): its frames up to its
        last complete chunk are delivered, and this says so.
    """

    def __init__(self, folder, topic=None, *, realtime=True):
        super().__init__()
        self.path = Path(folder)
        if not self.path.exists():
            raise FileNotFoundError(f"bag {self.path} does not exist")
        self.files = bag_files(self.path)
        self.realtime = bool(realtime)
        self.warning = None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", TruncatedBagWarning)
            if topic is None:
                names = [t.topic for t in bag_topics(self.files[0])]
                if len(names) == 1:
                    topic = names[0]
                elif _FRAMES_TOPIC in names:
                    topic = _FRAMES_TOPIC
            for f in self.files:
                read_bag_frames(f, topic)  # every file checked now: the topic is in each
        for w in caught:
            if issubclass(w.category, TruncatedBagWarning):
                self.warning = str(w.message)
        self.topic = topic
        self.name = f"bag {self.path} {self.topic}"
        self._frames = self._all_frames()
        self._t_ns = 0
        self._first = None

    def _all_frames(self):
        for f in self.files:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", TruncatedBagWarning)  # (said at the start)
                yield from read_bag_frames(f, self.topic)

    def _all_shown(self):
        return f"{self.name}: all {self.frames_read} frames shown ({len(self.files)} files)"
