"""``vplnet live``: hand-camera frames to end-effector commands."""

from __future__ import annotations

import argparse
import contextlib
import json
import re
import signal
import sys
from pathlib import Path

from vplnet._atomic import OutputOverlapError, check_distinct_outputs, write_text_atomically
from vplnet._files import file_sha256
from vplnet._text import log_line
from vplnet.cli._common import (
    PRESET_NAMES,
    PROG,
    RunError,
    UsageError,
    add_window_options,
    check_features,
    check_model_window,
    classifier,
    image_set_inputs,
    load_hand_camera_model,
    open_source_option,
    refuse_input_overlap,
    reword,
    window_options_given,
)
from vplnet.cli._types import (
    columns,
    count,
    jpeg_quality,
    non_negative_float,
    port,
    positive,
    positive_float,
    seed,
)
from vplnet.cli.collect import SIM_SIZE
from vplnet.data import Window, load_image_set
from vplnet.live import (
    CentringSearch,
    Decider,
    GraspConfig,
    LiveLoop,
    LiveLoopError,
    LiveView,
    McapRecorder,
    McapSource,
    MotionController,
    RecorderError,
    RobotConnectionError,
    StabilityPolicy,
    Workspace,
    calibrate_and_save,
    calibration_file,
    load_calibration,
    open_robot,
    open_teaching,
)
from vplnet.live._collect import BACKGROUND, background_warning
from vplnet.live._collect_sim import CollectSimSource
from vplnet.live._recorder import MIN_FREE_BYTES
from vplnet.live._rosbag2 import SplitMcapSource, bag_files
from vplnet.live._scenario import run_approach, train_scenario_model
from vplnet.live._signals import Terminated, stop_on_signals
from vplnet.sim import CONDITION_PRESETS, HandCameraScene, SimUnavailable, parse_conditions

_HELP_SOURCE = ("camera:INDEX | video:PATH | folder:PATH | ros:ws://HOST:PORT/TOPIC (a "
                "sensor_msgs/CompressedImage topic if it ends in /compressed, else "
                "sensor_msgs/Image; latest frame only) | mcap:FILE[:TOPIC] (a ROS 2 bag: its "
                "one image topic, or a vplnet recording's frames) | sim")
_HELP_ROBOT = "jsonl | jsonl:PATH | ros:ws://HOST:PORT | sim"


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "live",
        help="run the live loop: camera frames -> recognition -> robot commands",
        description=(
            "Read frames from a camera, a video, an image folder, a ROS image topic "
            "(through rosbridge), a ROS 2 bag or the simulator, cut each "
            "to the model's window exactly as in training, recognise it (rejecting what the "
            "model does not know), smooth over frames and send end-effector commands to a "
            "robot: tool-frame twists for gestures, a grasp for a recognised object, then "
            "accept, re-grasp or abort by the judged stability.  The robot is always "
            "stopped on exit: end of input, an error in any thread, Ctrl-C, SIGTERM or "
            "SIGHUP (exit 128 + the signal's number).  Nothing can stop it after SIGKILL or "
            "a power cut: configure the robot side's command timeout (docs/security.md).  "
            "--record keeps the run as a ROS 2 bag (frames, windows, decisions, commands); "
            "--source mcap:RUN.mcap replays it."),
    )
    # "--workspace -0.1,-0.1,0,0.1,0.1,0.2": an argument that starts with '-' and a digit
    # is a value, not an option (as argparse does itself from Python 3.13; no option of
    # live looks like a number)
    p._negative_number_matcher = re.compile(r"^-\.?\d")
    p.add_argument("model", metavar="MODEL", nargs="?", default=None,
                   help="the model file (.npz, from 'vplnet train'); with --scenario it may "
                        "be left out (a model is trained on simulated frames)")
    p.add_argument("--source", default=None, metavar="SPEC", help=_HELP_SOURCE)
    p.add_argument("--robot", default="jsonl", metavar="SPEC",
                   help=f"{_HELP_ROBOT} (default: jsonl, command lines on stdout)")
    p.add_argument("--view", nargs="?", const=0, default=None, type=port, metavar="PORT",
                   help="serve a live view on http://127.0.0.1:PORT/ (PORT omitted or 0: a "
                        "free port, printed)")
    p.add_argument("--max-frames", type=positive, default=None, metavar="N",
                   help="stop after N frames")
    p.add_argument("--as-fast-as-possible", action="store_true",
                   help="with --source mcap:...: deliver the bag's frames as fast as the loop "
                        "takes them (default: at the recorded speed)")
    t = p.add_argument_group("teaching")
    t.add_argument("--teach", default=None, metavar="SET",
                   help="teach while running: the view (on a free port unless --view PORT) "
                        "gets one button and key per class; a click labels the frame the "
                        "loop processed last into SET (an image set, created or continued), "
                        "holding labels every --hold-every-th frame; after every "
                        "--teach-every new windows (or on the 'refit' button) a background "
                        "process refits the model's configuration on SET, scores it by "
                        "cross-validation against the running model and, if it is not worse, "
                        "the loop swaps to it with the robot held stopped (written beside "
                        "MODEL as MODEL.teach-NNN.npz; MODEL is kept)")
    t.add_argument("--teach-every", type=count, default=None, metavar="K",
                   help="refit after every K new windows (default: 20; 0: only on the "
                        "'refit' button)")
    t.add_argument("--teach-classes", default=None, metavar="TASK:LABEL,...",
                   help="classes to teach beside the model's own (gesture:up,object:nut)")
    t.add_argument("--hold-every", type=positive, default=None, metavar="N",
                   help="while a class button is held, label every N-th frame (default: 5)")
    p.add_argument("--bind", default=None, metavar="HOST",
                   help="the address the view listens on (default: 127.0.0.1, this machine "
                        "only; anything else is warned about: every machine that reaches it "
                        "sees the camera)")
    rec = p.add_argument_group("recording")
    rec.add_argument("--record", default=None, metavar="RUN.mcap",
                     help="record the run as a ROS 2 bag (MCAP): the frames (lossless PNG), "
                          "the windows, every decision and command, the robot's status and "
                          "the configuration; written as it goes, so a killed run leaves a "
                          "file readable up to its last chunk; an existing file is refused")
    rec.add_argument("--record-jpeg", type=jpeg_quality, default=None, metavar="Q",
                     help="store the recorded frames as JPEG at quality Q (1-95; smaller, "
                          "lossy: a replay is then not exact)")
    rec.add_argument("--record-overwrite", action="store_true",
                     help="replace an existing --record file")
    rec.add_argument("--record-max-size", type=_bytes, default=None, metavar="BYTES",
                     help="split the recording as 'ros2 bag record --max-bag-size' does: "
                          "--record names a new folder RUN, written as rosbag2 lays a bag "
                          "out (RUN/RUN_0.mcap, RUN_1.mcap, ... and RUN/metadata.yaml), a new "
                          "file started before the frame that would take one past BYTES "
                          "(500M, 2G: powers of 1000; 512MiB, 2GiB: of 1024); each file "
                          "reads alone, --source mcap:RUN replays them all in order")
    rec.add_argument("--record-max-duration", type=_seconds, default=None, metavar="SECONDS",
                     help="split the recording (as --record-max-size) once a file spans "
                          "SECONDS ('ros2 bag record --max-bag-duration')")
    rec.add_argument("--record-min-free", type=_bytes, default=None, metavar="BYTES",
                     help="stop recording (not the run: the robot goes on as without "
                          "--record) once the disk has less than BYTES free, checked as "
                          f"every chunk is written (default: {MIN_FREE_BYTES // 10**6}M); the "
                          "file is finished and one line names it")
    g = p.add_argument_group("recognition")
    g.add_argument("--calibration", default=None, metavar="FILE",
                   help="rejection thresholds (JSON); default MODEL with .live.json")
    add_window_options(g, model=True)
    g.add_argument("--calibrate", default=None, metavar="DATASET",
                   help="learn the rejection thresholds from the model's training set "
                        "(labels.csv layout), out-of-fold, and save them beside MODEL")
    g.add_argument("--columns", type=columns, default=None, metavar="OURS=CSV,...",
                   help="column names of --calibrate's labels.csv (as for 'vplnet train')")
    g.add_argument("--no-reject-unknown", action="store_true",
                   help="run without the distance / reconstruction-error rejection")
    g.add_argument("--margin", type=non_negative_float, default=0.2, metavar="M",
                   help="reject frames whose margin is below M (default: 0.2)")
    g.add_argument("--agree", type=positive, nargs=2, default=(3, 5), metavar=("K", "N"),
                   help="K of the last N frames must agree before the command changes "
                        "(default: 3 5)")
    g.add_argument("--deadman", type=positive_float, default=0.5, metavar="S",
                   help="stop when no frame confirmed the gesture for S seconds "
                        "(default: 0.5)")
    g.add_argument("--centring", action="store_true",
                   help="print a hand-centring cue when no gesture is recognised")
    g.add_argument("--beep", action="store_true",
                   help="with --centring: ring the terminal bell when the hand is off centre")
    m = p.add_argument_group("motion")
    m.add_argument("--mode", choices=("velocity", "step"), default="velocity",
                   help="velocity: move at --speed while a gesture is shown; step: --step "
                        "metres per frame (default: velocity)")
    m.add_argument("--speed", type=positive_float, default=0.02, metavar="M_S",
                   help="m/s (default: 0.02)")
    m.add_argument("--step", type=positive_float, default=0.005, metavar="M",
                   help="metres per command in step mode (default: 0.005)")
    m.add_argument("--speed-limit", type=positive_float, default=0.05, metavar="M_S",
                   help="no command faster than this (default: 0.05)")
    m.add_argument("--workspace", default=None, metavar="X0,Y0,Z0,X1,Y1,Z1",
                   help="keep the tool inside this box (metres, from the start position; "
                        "negative values as they are: --workspace -0.1,-0.1,0,0.1,0.1,0.2); "
                        "every twist and every grasp pose is cut to it")
    m.add_argument("--grasps", default=None, metavar="FILE",
                   help="grasp poses per object type (JSON: {\"cube\": {\"offset\": [dx, dy, "
                        "dz], \"yaw_deg\": 0, \"descend\": 0.05}, ..., \"default\": ...}); "
                        "a pose beyond 1 m, or one that cannot fit --workspace, is refused; "
                        "without it, objects are not grasped")
    m.add_argument("--max-regrasps", type=int, default=2, metavar="N",
                   help="re-grasps before a grasp is aborted (default: 2)")
    r = p.add_argument_group("ROS (--robot ros:...)")
    r.add_argument("--ros-topic", default="/vplnet/cmd_vel", metavar="TOPIC",
                   help="geometry_msgs/TwistStamped topic (default: /vplnet/cmd_vel)")
    r.add_argument("--ros-frame", default="tool0", metavar="FRAME_ID",
                   help="header.frame_id of the twists (default: tool0)")
    r.add_argument("--ros-status-topic", default="/vplnet/status", metavar="TOPIC",
                   help="status topic to subscribe to (std_msgs/String; default: "
                        "/vplnet/status)")
    r.add_argument("--ros2", action="store_true", help="ROS 2 time stamps (sec, nanosec)")
    r.add_argument("--ros-timeout", type=positive_float, default=5.0, metavar="S",
                   help="seconds to wait for the first connection (default: 5)")
    r.add_argument("--ros-frame-timeout", type=positive_float, default=3.0, metavar="S",
                   help="with --source ros:...: fail the run (robot stopped) when no frame "
                        "came for S seconds (default: 3)")
    s = p.add_argument_group("simulation")
    s.add_argument("--scenario", choices=("approach",), default=None,
                   help="approach: a scripted instructor guides the hand to an off-centre "
                        "object, which is then grasped (needs --source sim --robot sim)")
    s.add_argument("--episodes", type=positive, default=10, metavar="N",
                   help="episodes of the scenario (default: 10)")
    s.add_argument("--seed", type=seed, default=0, metavar="N",
                   help="seed of the scenario (default: 0)")
    s.add_argument("--preset", choices=PRESET_NAMES, default="recommended",
                   help="the configuration of the model the scenario trains without a "
                        "MODEL (see vplnet train --help). recommended: 95 %% of 20 episodes "
                        "reach their object in the paper's conditions, 100 %% under dim "
                        "light, 0 and 1 motions in a wrong direction; paper: 100 %% and "
                        "100 %%, 42 of 1,699 and 56 of 1,675 motions in a wrong direction; "
                        "neither works "
                        "under a spotlight or on a checkered table (seed 0; docs/sim.md) "
                        "(default: recommended)")
    s.add_argument("--conditions", nargs="+", default=None, metavar="SPEC",
                   help="with --scenario: the background and light of the scene the episodes "
                        "run in, as vplnet sim generate --conditions takes them (a preset: "
                        + ", ".join(CONDITION_PRESETS) + "; or key=value,... after an "
                        "optional preset: table=0..1, texture=none|checker|grain, "
                        "light=SCALE, lights=1..4, spot=0|1, shadows=0|1, jitter=SD); "
                        "several SPECs run the episodes under each in turn, the model "
                        "trained once, in the paper's conditions (default: paper)")
    s.add_argument("--train-conditions", nargs="+", default=None, metavar="SPEC",
                   help="with --scenario and no MODEL: render the model's training frames "
                        "under each SPEC in turn (as --conditions takes them), shared out "
                        "evenly, so that it has seen those lights and backgrounds "
                        "(default: paper)")
    p.add_argument("--features", default=None, metavar="SPEC",
                   help="with a MODEL: refuse it unless it was trained on these features "
                        "(raw, hog[:PARAM=VALUE,...]); with --scenario and no MODEL: the "
                        "features of the model it trains (default: the preset's)")
    p.add_argument("--stats-json", default=None, metavar="PATH",
                   help="also write the run's figures as JSON (atomically)")
    p.set_defaults(func=run)


def _load(args):
    model, window = load_hand_camera_model(args.model, "live")
    check_features(model, args.features, window, "live")
    check_model_window(args, window, args.model, "live")
    return model, window


def _calibration(args, model, window):
    """The calibration the options ask for (None with --no-reject-unknown): learnt from
    --calibrate's set and saved (to --calibration, else beside MODEL), or read from there."""
    if args.no_reject_unknown:
        if args.calibrate or args.calibration:
            raise UsageError("--no-reject-unknown contradicts --calibrate / --calibration")
        print(f"{PROG} live: warning: --no-reject-unknown: windows unlike the training data "
              "are not rejected", file=sys.stderr)
        return None
    if args.calibrate:
        if not Path(args.calibrate).is_dir():
            raise UsageError(f"--calibrate {args.calibrate} does not exist or is not a folder")
        try:
            data = load_image_set(args.calibrate, columns=args.columns)
        except ValueError as exc:
            raise RunError(f"--calibrate {args.calibrate}: {exc}") from None
        calibrate_inputs = image_set_inputs(data, "--calibrate")
        for option, path in _outputs(args):
            refuse_input_overlap(option, path, _inputs_against(option, calibrate_inputs))
        try:
            X = data.windows(window)
            cal, out = calibrate_and_save(model, X, data.targets, model_path=args.model,
                                          path=args.calibration)
        except ValueError as exc:
            raise RunError(f"--calibrate {args.calibrate}: {exc}") from None
        print(f"{PROG} live: calibration from {len(X)} windows (out-of-fold): distance "
              f"<= {cal.distance_threshold:.3g}, reconstruction error <= "
              f"{cal.error_threshold:.3g}; saved to {out}", file=sys.stderr)
        return cal
    try:
        return load_calibration(model, model_path=args.model, path=args.calibration)
    except FileNotFoundError:
        path = calibration_file(args.model, args.calibration)
        if args.calibration:
            raise UsageError(f"--calibration {path} does not exist") from None
        raise UsageError(
            f"no calibration for {args.model} ({path} does not exist): run once with "
            "--calibrate DATASET (the model's training set), or give --calibration FILE, "
            "or --no-reject-unknown") from None
    except ValueError as exc:
        raise RunError(str(exc)) from None


def _robot(args, log=None):
    kwargs = {}
    if args.robot.startswith("ros:"):
        kwargs = {"topic": args.ros_topic, "frame_id": args.ros_frame,
                  "status_topic": args.ros_status_topic or None, "ros2": args.ros2,
                  "connect_timeout": args.ros_timeout, "log": log}
    try:
        return open_robot(args.robot, **kwargs)
    except ValueError as exc:
        raise UsageError(reword(exc, "spec", "--robot")) from None


def _source(args, log):
    """The source of ``--source`` with the options that apply to it."""
    kwargs = {}
    if args.source.startswith("ros:"):
        kwargs = {"frame_timeout": args.ros_frame_timeout, "connect_timeout": args.ros_timeout,
                  "log": log}
    elif args.source.startswith("mcap:"):
        kwargs = {"realtime": not args.as_fast_as_possible}
        split = _split_source(args.source, kwargs["realtime"])
        if split is not None:
            if split.warning:
                log(f"warning: {split.warning}")
            return split
    return open_source_option(args.source, log, **kwargs)


def _recorder(args, source):
    """The ``--record`` recorder (None without it), its path checked against the inputs."""
    if not args.record:
        return None
    config = {"model_file": None if args.model is None else str(args.model),
              "model_sha256": (None if args.model is None
                               else file_sha256(args.model, expected="a model file")),
              "source_spec": args.source, "robot_spec": args.robot}
    if args.scenario is not None:
        config["scenario"] = {"name": args.scenario, "episodes": args.episodes,
                              "seed": args.seed}
    try:
        return McapRecorder(args.record, image_format="png" if args.record_jpeg is None
                            else "jpeg", jpeg_quality=args.record_jpeg or 90,
                            overwrite=args.record_overwrite, inputs=_inputs(args, source),
                            config=config, max_bytes=args.record_max_size,
                            max_duration_s=args.record_max_duration,
                            min_free_bytes=(MIN_FREE_BYTES if args.record_min_free is None
                                            else args.record_min_free), log=_safe_log)
    except (ValueError, FileExistsError) as exc:
        raise UsageError(reword(exc, "path", "--record")) from None


def _recorded(args, recorder):
    """The line that says where the run was recorded."""
    n = sum(recorder.messages.values())
    if not recorder.split:
        where = args.record
    else:
        k = len(recorder.files)
        where = f"{args.record}/ ({k} file{'s' if k != 1 else ''} and metadata.yaml)"
    return (f"recorded to {where} ({n} messages)"
            + ("; the recording stopped early (the disk ran low)" if recorder.stopped else ""))


def _split_source(spec, realtime):
    """``--source mcap:FOLDER[:TOPIC]`` where FOLDER is a split recording (a rosbag2 folder
    of several files): all of them in order; None for any other spec."""
    arg = spec[len("mcap:"):]
    path, topic = arg, None
    cut = arg.rfind(":/")
    if cut > 0:
        path, topic = arg[:cut], arg[cut + 1:]
    if not Path(path).is_dir():
        return None
    try:
        if len(bag_files(path)) < 2:
            return None  # one file: the bag source reads it
        return SplitMcapSource(path, topic, realtime=realtime)
    except ValueError as exc:
        raise UsageError(f"--source {spec}: {exc}") from None
    except ImportError as exc:
        raise RunError(str(exc)) from None


_UNITS = {"": 1, "B": 1, **{u: 1000**(i + 1) for i, u in enumerate("KMGT")},
          **{u + "B": 1000**(i + 1) for i, u in enumerate("KMGT")},
          **{u + "IB": 1024**(i + 1) for i, u in enumerate("KMGT")}}


def _bytes(text):
    """``--record-max-size`` / ``--record-min-free``: bytes, with K M G T (powers of 1000)
    or KiB MiB GiB TiB (of 1024) after the number."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([A-Za-z]*)\s*", str(text))
    unit = m.group(2).upper() if m else None
    if unit not in _UNITS:
        raise argparse.ArgumentTypeError(f"{text!r} is not a size; expected bytes, e.g. "
                                         "500000000, 500M, 2G or 512MiB")
    n = float(m.group(1)) * _UNITS[unit]
    if n != int(n):
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of bytes")
    return int(n)


def _seconds(text):
    """``--record-max-duration``: a positive number of seconds."""
    try:
        v = float(text)
    except ValueError:
        v = None
    if v is None or not 0 < v < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number of seconds "
                                         "(e.g. 600 for ten minutes)")
    return v


def _controller(args):
    ws = None
    if args.workspace:
        try:
            ws = Workspace.parse(args.workspace)
        except ValueError as exc:
            raise UsageError(f"--workspace: {exc}") from None
    try:
        return MotionController(mode=args.mode, speed=args.speed, step=args.step,
                                speed_limit=args.speed_limit, workspace=ws)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _write_json(path, obj):
    write_text_atomically(path, json.dumps(obj, indent=1) + "\n")


def _inputs(args, source=None):
    """``(label, path)`` of what a live run reads (for the outputs' check)."""
    items = [("MODEL", args.model), ("--grasps", args.grasps)]
    if args.calibrate:
        items += [("--calibrate", args.calibrate),
                  ("--calibrate's labels", Path(args.calibrate) / "labels.csv")]
    elif args.calibration:
        items.append(("--calibration", args.calibration))
    kind, _, arg = (args.source or "").partition(":")
    if kind in ("video", "folder") and arg:
        items.append(("--source", arg))
    if kind == "mcap" and arg:  # mcap:FILE[:TOPIC], FILE a bag or a rosbag2 folder
        items.append(("--source", arg[:arg.rfind(":/")] if arg.rfind(":/") > 0 else arg))
    if isinstance(source, McapSource):
        items.append(("--source", source.path))
    items += [("a frame of --source", f) for f in getattr(source, "files", ())]
    return items


def _outputs(args):
    """``(option, path)`` of what a live run writes."""
    out = []
    if args.robot.startswith("jsonl:") and args.robot[6:]:
        out.append(("--robot jsonl:", args.robot[6:]))
    if args.stats_json:
        out.append(("--stats-json", args.stats_json))
    if args.calibrate and args.model:
        out.append(("the calibration", calibration_file(args.model, args.calibration)))
    if args.record:
        out.append(("--record", args.record))
    if args.teach:
        out.append(("--teach", args.teach))
    return out


def _check_outputs(args, source=None):
    """No output is, contains or lies inside an input, nor is (or lies inside) another
    output -- all checked before any output is opened.  Before the source is open (no
    ``source``), an output inside the source's folder is refused again once it is, then
    with its frames known ("is a frame of --source" says more), except the outputs
    written before then (the calibration, --teach's set)."""
    inputs = _inputs(args, source)
    outputs = _outputs(args)
    for option, path in outputs:
        against = _inputs_against(option, inputs)
        if source is None and option not in ("the calibration", "--teach"):
            refuse_input_overlap(option, path, against)
            against = [x for x in against if x[0] != "--source"]
        refuse_input_overlap(option, path, against, inside=True)
    try:
        check_distinct_outputs(outputs)
    except OutputOverlapError as exc:
        raise UsageError(str(exc)) from None


def _inputs_against(option, inputs):
    """The inputs ``option``'s output may not be or contain: all, but ``--teach`` may go on
    with the ``--calibrate`` set (read whole before the first frame; teaching appends)."""
    return [x for x in inputs if option != "--teach" or not re.search(r"--calibrate\b", x[0])]


def _safe_log(msg):
    try:  # escaped: class names from a model or a set may hold terminal escapes
        print(f"{PROG} live: {log_line(msg)}", file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr gone (a closed terminal after SIGHUP)
        pass


def run(args) -> int:
    """Every way out of a run short of SIGKILL stops the robot: SIGINT / SIGTERM / SIGHUP
    raise in the main thread from here on (exit 128 + the signal's number)."""
    with stop_on_signals():
        try:
            return _run(args)
        except Terminated as exc:
            _safe_log(f"interrupted ({exc.signame}); robot stopped")
            return exc.exit_code


def _run(args) -> int:
    if args.stats_json is not None and not Path(args.stats_json).parent.is_dir():
        raise UsageError(f"--stats-json {args.stats_json}: the folder "
                         f"{Path(args.stats_json).parent} does not exist")
    if args.beep and not args.centring:
        raise UsageError("--beep needs --centring")
    k, n = args.agree
    if not (k <= n and 2 * k > n):
        raise UsageError(f"--agree {k} {n}: need K <= N and 2K > N")
    if args.max_regrasps < 0:
        raise UsageError(f"--max-regrasps {args.max_regrasps} should be >= 0")
    if (args.record_jpeg is not None or args.record_overwrite) and not args.record:
        raise UsageError("--record-jpeg / --record-overwrite need --record RUN.mcap")
    splits = args.record_max_size is not None or args.record_max_duration is not None
    if (splits or args.record_min_free is not None) and not args.record:
        raise UsageError("--record-max-size / --record-max-duration / --record-min-free "
                         "need --record")
    if splits and args.record:
        if args.record_overwrite:
            raise UsageError("--record-overwrite with --record-max-size / "
                             "--record-max-duration: a split recording is a new folder, "
                             "never written over")
        if args.record.endswith(".mcap"):
            stem = args.record[:-len(".mcap")]
            raise UsageError(f"--record {args.record} with --record-max-size / "
                             "--record-max-duration: a split recording is a rosbag2 folder; "
                             f"name the folder (--record {stem}: {Path(stem).name}_0.mcap, "
                             f"{Path(stem).name}_1.mcap, ... and metadata.yaml in it)")
        if Path(args.record).exists() or Path(args.record).is_symlink():
            raise UsageError(f"--record {args.record} exists; a split recording is written "
                             "into a new folder: choose a new name")
    if args.as_fast_as_possible and not (args.source or "").startswith("mcap:"):
        raise UsageError("--as-fast-as-possible needs --source mcap:FILE")
    if args.record and not splits:
        if Path(args.record).is_dir():
            raise UsageError(f"--record {args.record} is a folder; expected an .mcap file")
        if not Path(args.record).parent.is_dir():
            raise UsageError(f"--record {args.record}: the folder "
                             f"{Path(args.record).parent} does not exist")
        if (Path(args.record).exists() or Path(args.record).is_symlink()) \
                and not args.record_overwrite:
            raise UsageError(f"--record {args.record} exists; choose a new file or add "
                             "--record-overwrite")
    if args.teach is None:
        for name in ("teach_every", "teach_classes", "hold_every"):
            if getattr(args, name) is not None:
                raise UsageError(f"--{name.replace('_', '-')} needs --teach SET")
    elif args.scenario is not None:
        raise UsageError("--teach runs with a MODEL and --source (not --scenario)")
    if args.bind is not None and args.view is None and args.teach is None:
        raise UsageError("--bind is the view's address: it needs --view or --teach")
    if args.train_conditions is not None and (args.scenario is None
                                              or args.model is not None):
        raise UsageError("--train-conditions sets the scene of the model --scenario approach "
                         "trains (without a MODEL)")
    if args.conditions is not None and args.scenario is None:
        raise UsageError("--conditions sets the scene of --scenario approach (the simulator's "
                         "background and light); it needs --scenario")
    _check_outputs(args)
    if args.scenario is not None:
        return _run_scenario(args)
    if args.model is None:
        raise UsageError("MODEL is required (except with --scenario)")
    if args.source is None:
        raise UsageError(f"--source is required: {_HELP_SOURCE}")
    if (args.source == "sim" and args.teach is None) or args.robot == "sim":
        raise UsageError("--source sim / --robot sim run with --scenario approach (and "
                         "--source sim with --teach: the simulated instructor shows the "
                         "class held)")

    model, window = _load(args)
    cal = _calibration(args, model, window)
    teaching = _teaching(args, model, window, _safe_log) if args.teach else None
    try:
        return _run_live(args, model, window, cal, teaching)
    finally:
        if teaching is not None:
            teaching.close()


def _run_live(args, model, window, cal, teaching) -> int:
    k, n = args.agree
    if args.source == "sim":
        source = _teach_sim_source(teaching)
    else:
        source = _source(args, _safe_log)
    _check_outputs(args, source)
    grasps = None
    if args.grasps:
        if not Path(args.grasps).is_file():
            raise UsageError(f"--grasps {args.grasps} does not exist")
        try:
            grasps = GraspConfig.load(args.grasps)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    controller = _controller(args)
    try:
        controller.check_grasps(grasps)
    except ValueError as exc:
        raise UsageError(f"--grasps: {exc}") from None
    decider = Decider(model, calibration=cal, margin_threshold=args.margin, k=k, n=n,
                      deadman_s=args.deadman)
    log = _safe_log
    recorder = _recorder(args, source)
    robot = _robot(args, log)
    view = _view(args, log, teaching)
    try:
        with robot:
            if view is not None:
                view.__enter__()
                log(f"view on {view.url}" + ("" if view.token is None else
                                             f" (this run's token: {view.token})"))
                if teaching is not None:
                    teaching.attach(view)
            loop = LiveLoop(window, source, robot, decider, controller, grasp_config=grasps,
                            stability_policy=StabilityPolicy(max_regrasps=args.max_regrasps),
                            centring=CentringSearch(model, window) if args.centring else None,
                            beep=args.beep, view=view, log=log, max_frames=args.max_frames,
                            recorder=recorder,
                            teacher=None if teaching is None else teaching.teacher,
                            on_frame=None if teaching is None else teaching.on_frame)
            with recorder if recorder is not None else contextlib.nullcontext():
                stats = loop.run()
            if recorder is not None:
                log(_recorded(args, recorder))
            dropped = robot.dropped
        # the robot's own stop as it closed, after the loop's last: the summary counts it
        stats.count_exit_stop(dropped=robot.dropped > dropped)
    except (RobotConnectionError, LiveLoopError, ImportError, OSError) as exc:
        raise RunError(str(exc)) from None
    finally:
        if view is not None:
            view.close()
        if args.source == "sim":
            source.scene.close()
    end_reason = reword(stats.end_reason, "max_frames", "--max-frames")  # options' words
    log(f"{end_reason}; robot stopped")
    log(stats.summary())
    if teaching is not None:
        t = teaching.teacher
        log(f"teach: {teaching.labelled} windows labelled into {args.teach} "
            f"({t.appender.n_rows} in all); {len(t.results)} refits "
            f"({sum(r.accepted for r in t.results)} accepted, {len(t.failures)} failed), "
            f"{stats.swaps} swapped in; the model now: {t.model_path}")
    if args.stats_json:
        _write_json(args.stats_json, {**stats.to_dict(), "end_reason": end_reason})
    if stats.interrupted:
        return 128 + getattr(signal, stats.signal or "SIGINT", signal.SIGINT)
    return 0


def _teaching(args, model, window, log):
    """The ``--teach`` run's set, teacher and buttons (open: the caller closes them)."""
    try:
        teaching = open_teaching(
            args.model, model, args.teach, window=window,
            extra_classes=(args.teach_classes or "").split(","),
            every=20 if args.teach_every is None else args.teach_every,
            hold_every=args.hold_every or 5,
            log=log)
    except ValueError as exc:  # (the library's messages begin with its parameter's name)
        msg = re.sub(r"^extra_classes:", "--teach-classes:", str(exc))
        raise UsageError(re.sub(r"^set_folder:", f"--teach {args.teach}:", msg)) from None
    # issue 21: one line when the model has no background class, and how to teach it
    listed = BACKGROUND in [c.strip() for c in (args.teach_classes or "").split(",")]
    warning = background_warning(
        model.gesture_classes_, f"the model {args.model}",
        how=("here: hold its button while nothing is shown, then refit" if listed else
             f"here: add {BACKGROUND} to --teach-classes and hold it while nothing is shown"))
    if warning is not None:
        log(f"warning: {warning}")
    return teaching


def _teach_sim_source(teaching):
    try:
        scene = HandCameraScene(*SIM_SIZE)
    except SimUnavailable as exc:
        raise RunError(f"--source sim: {exc}") from None
    return CollectSimSource(scene, shown=teaching.showing, fps=30.0)


def _view(args, log, teaching):
    """The live view of ``--view`` / ``--teach`` (None without either)."""
    if args.view is None and teaching is None:
        return None
    host = args.bind or "127.0.0.1"
    try:
        if teaching is None:
            return LiveView(args.view, host, log=log)
        return LiveView(args.view or 0, host, log=log, controls=teaching.controls,
                        on_input=teaching.on_input, title="vplnet live --teach")
    except ValueError as exc:
        raise UsageError(f"--bind {host}: {exc}") from None


def _scenario_conditions(args, option="--conditions"):
    """``--conditions``' (or ``--train-conditions``') SPECs, each checked by the simulator's
    own parser (before training)."""
    given = args.conditions if option == "--conditions" else args.train_conditions
    specs = given or ["paper"]
    for spec in specs:
        try:
            parse_conditions(spec)
        except ValueError as exc:
            raise UsageError(f"{option} {spec!r}: {exc}") from None
    if len(set(specs)) < len(specs):
        raise UsageError(f"{option} {' '.join(specs)}: a SPEC is given twice")
    return specs


def _run_scenario(args) -> int:
    if args.source not in (None, "sim") or args.robot not in ("sim", "jsonl"):
        raise UsageError("--scenario approach runs on the simulator: --source sim --robot sim")
    log = _safe_log
    specs = _scenario_conditions(args)
    trained_in = _scenario_conditions(args, "--train-conditions")
    reports = []
    try:
        if args.model is None:
            if window_options_given(args):
                raise UsageError("--rect / --fit / --normalize check a MODEL's window; the "
                                 "scenario trains its model on the simulator's whole "
                                 "frames, z-scored")
            log("training a model on simulated frames (no MODEL given)")
            estimator = classifier(args, Window(normalize="zscore"))
            model, window, cal = train_scenario_model(
                seed=args.seed, log=log, estimator=estimator,
                train_conditions=None if args.train_conditions is None else trained_in)
        else:
            model, window = _load(args)
            cal = _calibration(args, model, window)
        recorder = _recorder(args, None)
        view = _view(args, log, None)
        try:
            if view is not None:
                view.__enter__()
                log(f"view on {view.url}")
            with recorder if recorder is not None else contextlib.nullcontext():
                for spec in specs:
                    if len(specs) > 1:
                        log(f"conditions {spec}: {args.episodes} episodes")
                    reports.append(run_approach(
                        model, window, cal, episodes=args.episodes, seed=args.seed, view=view,
                        log=log, max_regrasps=args.max_regrasps, recorder=recorder,
                        conditions=spec))
            if recorder is not None:
                log(_recorded(args, recorder))
        finally:
            if view is not None:
                view.close()
    except SimUnavailable as exc:
        raise RunError(str(exc)) from None
    except (LiveLoopError, RecorderError, ImportError, OSError) as exc:
        raise RunError(str(exc)) from None
    for report in reports:
        print(f"approach scenario, {report.n} episodes (seed {args.seed}, conditions "
              f"{report.conditions}):")
        print(report.text())
    if len(reports) > 1:
        print(_conditions_table(reports))
    if args.stats_json:
        runs = [{"conditions": r.conditions,
                 "train_conditions": None if args.model is not None else trained_in,
                 "summary": r.summary(), "episodes": r.episodes} for r in reports]
        # one run: its figures at the top, as before; several: one entry per SPEC
        _write_json(args.stats_json, runs[0] if len(runs) == 1 else {"conditions": runs})
    return 0


def _conditions_table(reports):
    """The scenario under each conditions SPEC, one line each (what docs/sim.md shows)."""
    head = (f"  {'conditions':<22}{'success':>8}{'wrong':>7}{'no gesture':>11}"
            f"{'identified':>11}{'motions':>9}")
    rows = ["by conditions:", head]
    for r in reports:
        s = r.summary()
        rows.append(f"  {r.conditions:<22}{100 * s['success_rate']:>7.0f}%"
                    f"{s['motions_wrong_direction']:>7}{s['motions_without_gesture']:>11}"
                    f"{100 * s['object_identified_rate']:>10.0f}%{s['motions']:>9}")
    return "\n".join(rows)
