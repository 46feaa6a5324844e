"""``vplnet data``: labelled image sets (``mix``), and image sets from ROS 2 bags
(``from-bag``, ``topics``)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vplnet._text import printable
from vplnet.cli._common import (
    PROG,
    RunError,
    UsageError,
    add_window_options,
    check_output_folder,
    counted,
    image_set_inputs,
    refuse_input_overlap,
    reword,
    set_summary,
    stored_window,
    window_of,
    window_options_given,
    window_text,
)
from vplnet.cli._types import class_names, columns, non_negative_float, positive, seed
from vplnet.data import (
    WINDOW_FILE,
    bag_to_image_set,
    bag_topics,
    group_by_views,
    load_image_set,
    mix_image_sets,
    read_bag_frames,
    write_image_set,
)

# the label columns of a set from a bag (vplnet.data.bag_to_image_set's labels)
LABEL_COLUMNS = ("gesture", "object", "stability", "group", "pose")


def label(text: str) -> tuple:
    """``--label COLUMN=VALUE`` -> ``(column, value)``; the column among
    :data:`LABEL_COLUMNS`, the value not empty."""
    column, eq, value = str(text).partition("=")
    column, value = column.strip(), value.strip()
    if not eq or not column:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not COLUMN=VALUE; write e.g. object=cube or gesture=left")
    if column not in LABEL_COLUMNS:
        raise argparse.ArgumentTypeError(
            f"{column!r} is not a label column; expected one of {', '.join(LABEL_COLUMNS)}")
    if not value:
        raise argparse.ArgumentTypeError(
            f"{text!r} gives {column} no value; write e.g. {column}=cube (leave --label "
            "out for an empty column, to be filled in)")
    return column, value


def add(subparsers) -> None:
    p = subparsers.add_parser("data", help="labelled image sets: mix several into one, "
                                           "make one from a ROS 2 bag")
    sub = p.add_subparsers(title="data commands", dest="data_command", metavar="DATA_COMMAND",
                           required=True)
    _add_from_bag(sub)
    t = sub.add_parser(
        "topics", help="list the image topics of a ROS 2 bag",
        description="List the sensor_msgs/msg/Image and sensor_msgs/msg/CompressedImage "
                    "topics of a ROS 2 bag (an MCAP file, or a rosbag2 folder holding one), "
                    "with their message types and counts.")
    t.add_argument("bag", metavar="BAG", help="the bag: an .mcap file or a rosbag2 folder")
    t.set_defaults(func=run_topics)
    m = sub.add_parser(
        "mix",
        help="combine gesture sets and object sets into one (the paper-like domain)",
        description=(
            "Combine chosen classes of gesture image sets (e.g. LSA16 handshapes, or one set "
            "per gesture from 'vplnet data from-bag') and of object image sets (e.g. COIL-100 "
            "objects, or one set per object) into one labelled set, subsampled per class "
            "with a seed, written as OUT/labels.csv referring to the original images (or "
            "with --copy, the images copied into OUT/images). --gestures and --objects may "
            "each be given several times: every row of every set is in the mix; "
            "--gesture-columns, --gesture-classes and --gesture-group-by-views (and the "
            "--object-... ones) apply to each set of their kind. The inputs are not "
            "changed: an OUT that is, contains or lies inside an input is refused, and the old "
            "OUT/images and labels.csv are replaced only once the new ones are complete. "
            "Inputs that store a window (window.json, from 'vplnet data from-bag --rect') "
            "pass it on to OUT when they all store the same one, and are refused when they "
            "differ."),
    )
    for kind in ("gesture", "object"):
        m.add_argument(f"--{kind}s", metavar="DIR", action="append", default=None,
                       help=f"a {kind} set's folder (labels.csv); repeat it for several "
                            f"sets (e.g. one per {kind})")
        m.add_argument(f"--{kind}-columns", type=columns, default=None, metavar="OURS=CSV,...",
                       help=f"name the {kind} set's CSV columns, e.g. "
                            + ("gesture=class_name,group=subject" if kind == "gesture"
                               else "object=object"))
        m.add_argument(f"--{kind}-classes", type=class_names, default=None, metavar="A,B,...",
                       help=f"the {kind} classes to keep (default: all)")
        m.add_argument(f"--{kind}-group-by-views", type=positive, default=None, metavar="K",
                       help=f"group the {kind} images by K contiguous ranges of their views "
                            "(the pose column, else file order), for the grouped protocol "
                            "when the set names no person or session")
    m.add_argument("--per-class", type=positive, default=None, metavar="N",
                   help="at most N images per class (default: all)")
    m.add_argument("--seed", type=seed, default=0, metavar="N",
                   help="seed of the per-class subsampling (default: 0)")
    m.add_argument("--out", required=True, metavar="OUT", help="the folder to write")
    m.add_argument("--copy", action="store_true", help="copy the images into OUT/images")
    m.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty OUT (replacing labels.csv and images/)")
    m.set_defaults(func=run)


def _mix_inputs(args):
    """``(kind, option, folder)`` of every set to mix, in the order given: the gesture
    sets, then the object sets; a folder given twice for one kind is bad usage."""
    out = []
    for kind in ("gesture", "object"):
        seen = {}
        for folder in getattr(args, f"{kind}s") or ():
            key = os.path.realpath(folder)
            if key in seen:
                raise UsageError(f"--{kind}s {folder} is given twice (also as --{kind}s "
                                 f"{seen[key]}); give each set once")
            seen[key] = folder
            out.append((kind, f"--{kind}s", folder))
    return out


def run(args) -> int:
    if args.gestures is None and args.objects is None:
        raise UsageError("give --gestures DIR and/or --objects DIR")
    sets = _mix_inputs(args)
    inputs = [(option, folder) for _, option, folder in sets]
    refuse_input_overlap("--out", args.out, inputs, inside=True)
    check_output_folder("--out", args.out, args.overwrite)
    for _, option, folder in sets:
        if not Path(folder).is_dir():
            raise UsageError(f"{option} {folder} does not exist or is not a folder")
    parts = []
    for kind, option, folder in sets:
        try:
            parts.append(load_image_set(folder, columns=getattr(args, f"{kind}_columns")))
        except ValueError as exc:
            raise RunError(str(exc)) from None
    parts = _keep_classes(args, sets, parts)
    for i, (kind, _, _) in enumerate(sets):
        k = getattr(args, f"{kind}_group_by_views")
        if k is not None:
            try:
                parts[i] = group_by_views(parts[i], k)
            except ValueError as exc:
                raise UsageError(f"--{kind}-group-by-views {k}: {exc}") from None
    for (_, option, _), part in zip(sets, parts):
        refuse_input_overlap("--out", args.out, image_set_inputs(part, option), inside=True)
    window = _mixed_window(sets)
    try:
        mixed = mix_image_sets(parts, per_class=args.per_class, random_state=args.seed)
        labels = write_image_set(mixed, args.out, copy=args.copy, overwrite=args.overwrite,
                                 window=window)
    except (ValueError, OSError) as exc:
        raise RunError(str(exc)) from None
    window_path = Path(args.out) / WINDOW_FILE
    print(f"wrote {labels}: {set_summary(mixed)}"
          + (" (images copied)" if args.copy else " (referring to the original images)")
          + (f"; {window_path}: {window_text(window)}" if window is not None else ""))
    return 0


def _keep_classes(args, sets, parts):
    """The parts with only the rows of ``--gesture-classes`` / ``--object-classes`` (where
    given).  A class that no set of its kind has is bad usage, naming what they have; so
    is a set of the kind left with none of them (of several sets, each may hold some)."""
    parts = list(parts)
    for kind, column in (("gesture", 0), ("object", 1)):
        wanted = getattr(args, f"{kind}_classes")
        mine = [i for i, (k, _, _) in enumerate(sets) if k == kind]
        if wanted is None or not mine:
            continue
        have = [set(parts[i].targets[:, column]) - {""} for i in mine]
        missing = sorted(set(wanted) - set().union(*have))
        if missing:
            where = (f"{sets[mine[0]][2]} (it has" if len(mine) == 1 else
                     f"any of {', '.join(sets[i][2] for i in mine)} (they have")
            raise UsageError(f"--{kind}-classes: {missing} not in {where} "
                             f"{sorted(set().union(*have))})")
        for i, h in zip(mine, have):
            if not h & set(wanted):
                raise UsageError(f"--{kind}-classes: --{kind}s {sets[i][2]} has none of "
                                 f"{sorted(set(wanted))} (it has {sorted(h)}); leave the set "
                                 "out, or name one of its classes too")
            parts[i] = parts[i].select(np.isin(parts[i].targets[:, column], wanted))
    return parts


def _mixed_window(sets):
    """The window the mixed inputs store (their ``window.json``), when they all store the
    same one; None when none stores one; bad usage when they differ."""
    stored = [(f"{option} {folder}", stored_window(folder)) for _, option, folder in sets]
    windows = {w for _, w in stored}
    if windows == {None}:
        return None
    if len(windows) == 1:
        return windows.pop()
    said = "; ".join(f"{name}: {'no ' + WINDOW_FILE if w is None else window_text(w)}"
                     for name, w in stored)
    raise UsageError(f"the inputs store different windows ({said}); the images of one set "
                     f"are cut with one window: make the sets with the same --rect, --fit "
                     "and --normalize")


def _add_from_bag(sub) -> None:
    b = sub.add_parser(
        "from-bag",
        help="write the frames of a ROS 2 bag's image topic as an image set",
        description=(
            "Write the frames of an image topic of a ROS 2 bag (sensor_msgs/msg/Image or "
            "CompressedImage, in an .mcap file or a rosbag2 folder holding one) as an image "
            "set: SET/images/000000.png, ... (lossless) and SET/labels.csv with the columns "
            "file, stamp (the frame's header stamp in nanoseconds), gesture, object, "
            "stability, group and pose -- empty, to be filled in, except those given with "
            "--label (one bag per object or gesture is how people record). Written "
            "atomically: a failure leaves SET as it was. A bag cut short (a recorder killed "
            "mid-way) is read to its last complete chunk, with a warning."),
        epilog=(
            "--rect, --fit and --normalize are stored with the set, as SET/window.json: "
            "the frames are written whole, and 'vplnet train', 'evaluate', 'sweep' and "
            "'report' on SET cut them with that window (their own --rect, --fit, "
            "--normalize override it field by field); 'vplnet train' stores it in the "
            "model, so 'vplnet live' cuts the robot's full frames the same way. Without "
            "them no window.json is written (and --overwrite removes an old one)."),
    )
    b.add_argument("bag", metavar="BAG", help="the bag: an .mcap file or a rosbag2 folder")
    b.add_argument("--topic", default=None, metavar="TOPIC",
                   help="the image topic, e.g. /hand/image/compressed (default: the bag's "
                        "one image topic; 'vplnet data topics BAG' lists them)")
    b.add_argument("--out", required=True, metavar="SET",
                   help="the set's folder; created if missing, refused if not empty "
                        "(unless --overwrite)")
    b.add_argument("--every", type=positive, default=1, metavar="N",
                   help="keep every N-th frame of the range (default: 1, every frame)")
    b.add_argument("--start", type=non_negative_float, default=None, metavar="S",
                   help="first second to keep, from the bag's first message (default: its "
                        "start)")
    b.add_argument("--end", type=non_negative_float, default=None, metavar="S",
                   help="keep the frames logged before this second, from the bag's first "
                        "message (default: its end)")
    b.add_argument("--label", type=label, action="append", default=None,
                   metavar="COLUMN=VALUE",
                   help="fill a label column on every row, e.g. --label object=cube --label "
                        f"stability=stable; repeatable; columns: {', '.join(LABEL_COLUMNS)}")
    b.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty SET (replacing labels.csv, images/ and "
                        "window.json)")
    add_window_options(b, stored=True)
    b.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    b.set_defaults(func=run_from_bag)


def _bag_message(message) -> str:
    """A message of vplnet.data's bag functions in the options' words."""
    text = str(message).replace("overwrite=True", "--overwrite")
    text = text.replace("choose one with topic=", "choose one with --topic")
    if text.startswith("out "):
        text = "--out " + text[4:]
    for parameter in ("start", "end", "every", "topic", "labels"):
        text = reword(text, parameter, f"--{parameter}")
    if text.startswith("labels: "):  # labels: pose='left'; expected ...
        return "--label " + text[len("labels: "):]
    if text.startswith("labels "):  # the target rules, of the one row they fill
        return "--label " + text[len("labels "):]
    return text


def _check_bag(path) -> None:
    if not os.path.lexists(path):
        raise UsageError(f"BAG {path} does not exist")
    if not (Path(path).is_file() or Path(path).is_dir()):
        raise UsageError(f"BAG {path} is not a regular file or a folder")


def _list_topics(topics) -> str:
    return ", ".join(f"{t.topic} ({t.type}, {counted(t.count, 'message')})" for t in topics)


def _choose_topic(bag) -> str:
    """The bag's one image topic; bad usage when it has none or several (listed)."""
    try:
        topics = bag_topics(bag)
    except ImportError as exc:
        raise RunError(str(exc)) from None
    except ValueError as exc:
        raise RunError(_bag_message(exc)) from None
    if len(topics) == 1:
        return topics[0].topic
    if not topics:
        raise UsageError(f"BAG {bag} has no image topic (sensor_msgs/msg/Image or "
                         "CompressedImage)")
    raise UsageError(f"BAG {bag} has {len(topics)} image topics: {_list_topics(topics)}; "
                     "choose one with --topic")


def _check_window(args, bag, topic):
    """The window of --rect / --fit / --normalize (None: none given); a pixel --rect is
    tried on the topic's first frame, before anything is written."""
    if not window_options_given(args):
        return None
    window = window_of(args)
    if window.rect is not None and all(isinstance(v, int) for v in window.rect):
        try:
            first = next(iter(read_bag_frames(bag, topic, start=args.start, end=args.end,
                                              every=args.every)), None)
        except ImportError as exc:
            raise RunError(str(exc)) from None
        except ValueError as exc:
            raise RunError(_bag_message(exc)) from None
        if first is not None:
            h, w = first.image.shape[:2]
            x, y, rw, rh = window.rect
            if x + rw > w or y + rh > h:
                raise UsageError(
                    f"--rect {x},{y},{rw},{rh} reaches outside the {w} x {h} frames of "
                    f"{topic} (x + w = {x + rw}, y + h = {y + rh}); choose a rectangle "
                    "inside them, or give it as fractions (e.g. 0.1,0.1,0.8,0.8)")
    return window


def run_from_bag(args) -> int:
    _check_bag(args.bag)
    if args.start is not None and args.end is not None and args.end <= args.start:
        raise UsageError(f"--end {args.end:g} is not after --start {args.start:g}; expected "
                         "START < END (seconds from the bag's first message)")
    labels = {}
    for column, value in args.label or ():
        if column in labels and labels[column] != value:
            raise UsageError(f"--label {column}= is given twice ({labels[column]!r} and "
                             f"{value!r}); give each column once")
        labels[column] = value
    refuse_input_overlap("--out", args.out, [("BAG", args.bag)], inside=True)
    check_output_folder("--out", args.out, args.overwrite)
    topic = args.topic if args.topic is not None else _choose_topic(args.bag)
    window = _check_window(args, args.bag, topic)
    bar = None
    written = 0

    def progress(done, total):
        nonlocal bar, written
        if bar is None:
            bar = tqdm(total=total, desc=f"{PROG} data from-bag", unit=" frames",
                       file=sys.stderr, disable=args.quiet, dynamic_ncols=True,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} "
                                  "frames [{elapsed}<{remaining}, {rate_fmt}]")
        bar.update(done - written)
        written = done

    try:
        labels_path = bag_to_image_set(args.bag, args.out, topic=topic, every=args.every,
                                       start=args.start, end=args.end, labels=labels,
                                       overwrite=args.overwrite, progress=progress,
                                       window=window)
    except ImportError as exc:
        raise RunError(str(exc)) from None
    except (ValueError, OSError) as exc:
        raise RunError(_bag_message(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    window_path = Path(args.out) / WINDOW_FILE
    given = ", ".join(f"{k}={v}" for k, v in labels.items())
    print(printable(
        f"wrote {counted(written, 'image')} of {topic} from {args.bag} to {args.out} "
        f"({labels_path}: "
        + (f"labels {given}" if given else "label columns empty, to be filled in")
        + (f"; {window_path}: {window_text(window)}" if window is not None else "") + ")"))
    return 0


def run_topics(args) -> int:
    _check_bag(args.bag)
    try:
        topics = bag_topics(args.bag)
    except ImportError as exc:
        raise RunError(str(exc)) from None
    except ValueError as exc:
        raise RunError(_bag_message(exc)) from None
    if not topics:
        print(printable(f"{args.bag}: no image topic (sensor_msgs/msg/Image or "
                        "CompressedImage)"))
        return 0
    for t in topics:
        print(printable(f"{t.topic}  {t.type}  {counted(t.count, 'message')}"))
    return 0
