"""``vplnet collect``: collect a labelled image set in the browser, from a camera."""

from __future__ import annotations

import math
import signal
import sys
from pathlib import Path

from vplnet._text import printable
from vplnet.cli._common import (
    PROG,
    RunError,
    UsageError,
    add_window_options,
    open_source_option,
    refuse_input_overlap,
    reword,
    stored_window,
    window_flags,
    window_message,
    window_of,
    window_text,
)
from vplnet.cli._types import frame_size, non_negative_float, port, positive, positive_float, seed
from vplnet.data import SetAppender, parse_class_list
from vplnet.live import CollectError, Collector, LiveView, McapSource
from vplnet.live._collect import BACKGROUND, DEFAULT_SETTLE_S
from vplnet.live._collect_sim import CollectSimSource
from vplnet.live._signals import Terminated, stop_on_signals
from vplnet.sim import GESTURES, HandCameraScene, SimUnavailable

DEFAULT_CLASSES = ",".join(f"gesture:{g}" for g in GESTURES)
DEFAULT_STABILITY = "stable,semi-stable,unstable"
SIM_SIZE = (162, 118)
PACED = ("sim", "video", "folder")  # sources read as fast as they are asked for
_HELP_SOURCE = ("camera:INDEX | video:PATH | folder:PATH | ros:ws://HOST:PORT/TOPIC | "
                "mcap:FILE[:TOPIC] (as for 'vplnet live') | sim (the simulated hand camera: "
                "while a class is held, the simulated instructor shows it -- a gesture of "
                f"{', '.join(GESTURES)}, or a part on the table, cube, bolt, bar, nut or "
                f"rhomb; {BACKGROUND} and nothing held: the empty table; a class it has no "
                "model of is not recorded)")


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "collect",
        help="collect a labelled image set in the browser: hold a class button to record",
        description=(
            "Show a camera in the browser with the processing rectangle and the window as a "
            "model would see it, one button (and one key) per class and the windows per "
            f"class so far, the background class {BACKGROUND} (nothing shown) among them "
            "unless --no-background.  While a class button is held, the first frame that "
            "shows it (at a camera: the first one --settle seconds after the press; in the "
            "simulator: the first the instructor shows it in) and then every N-th frame "
            "(--every) are appended to the set SET: the whole frame "
            "as a PNG and one labels.csv row (file, gesture, object, stability, group, "
            "stamp), each made durable before the next, earlier rows never rewritten, so a "
            "killed run loses at most the frame being written.  An object's capture carries "
            "the stability selected in the second row of buttons.  Every run is one group "
            "(session-1, session-2, ...; --group names it), for 'vplnet evaluate --protocol "
            "group'.  Starting on an existing set continues it with the set's own window; "
            "a --rect, --fit or --normalize that differs from it is refused.  The page is "
            "served on 127.0.0.1 (--bind: another address, with a warning); input is a POST "
            "that carries the per-run token printed here (and embedded in the page)."),
    )
    p.add_argument("--source", required=True, metavar="SPEC", help=_HELP_SOURCE)
    p.add_argument("--out", required=True, metavar="SET",
                   help="the image set to create or continue (a folder)")
    p.add_argument("--classes", default=DEFAULT_CLASSES, metavar="TASK:LABEL,...",
                   help="the class buttons, e.g. gesture:left,gesture:right,object:cube "
                        "(tasks gesture and object; labels of printable text without "
                        "commas or quotes) (default: the six gestures, "
                        f"{DEFAULT_CLASSES}); {BACKGROUND} is added unless --no-background")
    p.add_argument("--no-background", action="store_true",
                   help=f"no {BACKGROUND} button: the background class (the empty table or "
                        "scene, nothing shown), which a model needs to keep the robot still "
                        "when nothing is shown; 'vplnet train' warns about a set without it")
    p.add_argument("--stability", default=None, metavar="NAME,...",
                   help="the second row of buttons, the stability an object capture carries "
                        "(the first is selected at the start); only with an object class "
                        f"(default: {DEFAULT_STABILITY})")
    p.add_argument("--every", type=positive, default=5, metavar="N",
                   help="while a class is held, record every N-th frame (default: 5)")
    p.add_argument("--settle", type=non_negative_float, default=None, metavar="S",
                   help="a press records from S seconds after it on, the time it takes to "
                        "show what was pressed (a click: the first frame after S); the page's "
                        f"status line says when it is settling (default: {DEFAULT_SETTLE_S:g}; "
                        "0: the frame after the press; not with --source sim, whose frames "
                        "say what they show)")
    p.add_argument("--group", default=None, metavar="NAME",
                   help="the group column of this run's rows (default: session-K, one more "
                        "than the set's highest)")
    add_window_options(p)
    p.add_argument("--port", type=port, default=0, metavar="PORT",
                   help="the page's port (default: 0, a free one, printed)")
    p.add_argument("--bind", default="127.0.0.1", metavar="HOST",
                   help="the address to serve the page on (default: 127.0.0.1; any other "
                        "is warned about: every machine that reaches it sees the camera)")
    p.add_argument("--max-frames", type=positive, default=None, metavar="N",
                   help="stop after N frames")
    p.add_argument("--fps", type=positive_float, default=None, metavar="F",
                   help="read at most F frames a second (default: 30 for sim, video and "
                        "folder sources; a camera's, topic's or bag's own rate otherwise)")
    s = p.add_argument_group("--source sim")
    s.add_argument("--sim-size", type=frame_size, default=None, metavar="WxH",
                   help="the simulated camera's frame size (default: 162x118)")
    s.add_argument("--seed", type=seed, default=None, metavar="N",
                   help="seed of the simulated instructor's variations (default: 0)")
    p.set_defaults(func=run)


def _log(msg):
    try:  # escaped: the labels of a set being continued may hold terminal escapes
        print(f"{PROG} collect: {printable(msg)}", file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr gone (a closed terminal after SIGHUP)
        pass


def _classes(args):
    """The set's classes (parse_class_list's dict) from --classes and --stability."""
    entries = [e.strip() for e in args.classes.split(",") if e.strip()]
    if not entries:
        raise UsageError(f"--classes {args.classes!r} names no class; write e.g. "
                         "gesture:left,gesture:right,object:cube")
    if not args.no_background and BACKGROUND not in entries:
        entries.append(BACKGROUND)
    stab = [e for e in entries if e.partition(":")[0].strip() == "stability"]
    if stab:
        raise UsageError(f"--classes: {', '.join(stab)}: give the stability row with "
                         "--stability NAME,...")
    dup = sorted({e for e in entries if entries.count(e) > 1})
    if dup:
        raise UsageError(f"--classes: {', '.join(dup)} given more than once")
    has_objects = any(e.startswith("object:") for e in entries)
    if args.stability is not None and not has_objects:
        raise UsageError("--stability labels objects: give an object class in --classes "
                         "(e.g. object:cube)")
    stability = []
    if has_objects:
        stability = [s.strip() for s in (args.stability or DEFAULT_STABILITY).split(",")
                     if s.strip()]
        if not stability:
            raise UsageError(f"--stability {args.stability!r} names no stability; write e.g. "
                             f"{DEFAULT_STABILITY}")
    try:
        parsed = parse_class_list(entries + [f"stability:{s}" for s in stability])
    except ValueError as exc:
        msg = str(exc).removeprefix("classes: ")
        raise UsageError(f"--{'stability' if 'stability:' in msg else 'classes'}: {msg}"
                         ) from None
    # beyond the set's own rule (no C0 control, DEL, comma or quote): a label is shown on
    # the terminal and the page, so C1 controls (U+009B: a terminal's CSI), bidirectional
    # overrides (U+202E), line and paragraph separators (U+2028) are refused too
    for option, task, names in (("--classes", "gesture", parsed["gesture"]),
                                ("--classes", "object", parsed["object"]),
                                ("--stability", "stability", parsed["stability"])):
        for name in names:
            bad = next((ch for ch in name if not ch.isprintable()), None)
            if bad is not None:
                raise UsageError(f"{option}: {task}:{name}: label {name!r} has U+{ord(bad):04X}, "
                                 "not a printable character (no control, format or "
                                 "separator characters but the space)")
    return parsed


def _window(args):
    """The set's window: an existing set's own (options that differ are refused), else
    the options' (the whole frame, letterbox, no normalisation by default)."""
    out = Path(args.out)
    if not (out / "labels.csv").exists():
        return window_of(args)
    stored = stored_window(out)
    if stored is None:
        raise UsageError(f"--out {out}: the set stores no window.json, so the window its "
                         "frames are cut with is not known; collect into a new set")
    want = window_of(args, stored)
    if want != stored:
        raise UsageError(f"{window_flags(args)}: the set {out} stores windows of {window_text(stored)}, "
                         f"not {window_text(want)}; continue it with its own window (leave "
                         "these options out) or collect into a new set")
    return want


def _inputs(args, source):
    kind, _, arg = args.source.partition(":")
    items = []
    if kind in ("video", "folder") and arg:
        items.append(("--source", arg))
    if isinstance(source, McapSource):
        items.append(("--source", source.path))
    return items


def _source(args):
    if args.source == "sim":
        try:
            scene = HandCameraScene(*(args.sim_size or SIM_SIZE))
        except SimUnavailable as exc:
            raise RunError(f"--source sim: {exc}") from None
        return CollectSimSource(scene, seed=args.seed or 0)
    kwargs = {}
    if args.source.startswith("ros:"):
        kwargs = {"log": _log}
    return open_source_option(args.source, _log, **kwargs)


def run(args) -> int:
    """SIGINT / SIGTERM / SIGHUP end the run cleanly (the view, the source and the set
    closed; exit 128 + the signal's number)."""
    with stop_on_signals():
        try:
            return _run(args)
        except Terminated as exc:
            _log(f"interrupted ({exc.signame})")
            return exc.exit_code


def _run(args) -> int:
    classes = _classes(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a folder")
    if args.group is not None and not args.group.strip():
        raise UsageError("--group '' should name the session")
    window = _window(args)
    kind = args.source.partition(":")[0]
    for name in ("sim_size", "seed"):
        if kind != "sim" and getattr(args, name) is not None:
            raise UsageError(f"--{name.replace('_', '-')} applies to --source sim only")
    if args.settle is not None and not math.isfinite(args.settle):
        raise UsageError(f"--settle {args.settle:g}: give a number of seconds such as "
                         f"{DEFAULT_SETTLE_S:g}")
    if kind == "sim" and args.settle is not None:
        raise UsageError("--settle applies to a camera, video, folder or ROS source: in the "
                         "simulator a press records from the first frame that shows it")
    # what the source reads is checked before anything is opened
    refuse_input_overlap("--out", out, _inputs(args, None), inside=True)
    try:
        appender = SetAppender(out, window=window, classes=classes, group=args.group)
    except ValueError as exc:
        raise UsageError(f"--out: {exc}") from None
    view = source = None
    try:
        source = _source(args)
        refuse_input_overlap("--out", out, _inputs(args, source), inside=True)
        try:  # a camera that is not there is said before the view starts, in one line
            source.__enter__()
        except OSError as exc:
            raise RunError(f"--source {args.source}: {exc}") from None
        fps = args.fps if args.fps is not None else (30.0 if kind in PACED else None)
        settle = DEFAULT_SETTLE_S if args.settle is None else args.settle
        collector = Collector(source, appender, every=args.every, settle=settle,
                              max_frames=args.max_frames, max_fps=fps, log=_log)
        if isinstance(source, CollectSimSource):
            source.shown = collector.showing
            odd = [c for c in collector.classes if not source.known(c)]
            if odd:
                _log(f"note: the simulator has no model of {', '.join(odd)}; while held it "
                     "shows the empty table, so nothing is recorded for "
                     + ("them" if len(odd) > 1 else "it"))
        view = LiveView(args.port, args.bind, log=_log, controls=collector.controls,
                        on_input=collector.on_input, title="vplnet collect")
        try:
            view.__enter__()
        except (OSError, RuntimeError) as exc:
            raise RunError(str(exc)) from None
        _log(f"collecting into {out} ({appender.n_rows} windows so far, group "
             f"{appender.group}; window {window_text(window)})")
        _log(f"view on {view.url}  (token {view.token})")
        try:
            stats = collector.run(view)
        except CollectError as exc:
            raise RunError(window_message(exc)) from None
        except OSError as exc:
            raise RunError(f"--out {out}: {exc}") from None
    finally:
        if view is not None:
            view.close()
        if source is not None:
            source.close()
            scene = getattr(source, "scene", None)
            if scene is not None:
                scene.close()
        appender.close()
    _log(f"{reword(stats.end_reason, 'max_frames', '--max-frames')}; {stats.summary()}; "
         f"{appender.n_rows} windows in {out}")
    if stats.interrupted:
        return 128 + getattr(signal, stats.signal or "SIGINT", signal.SIGINT)
    return 0

