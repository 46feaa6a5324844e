"""``vplnet report``: one HTML (or Markdown + PNG) report of a labelled image set."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from vplnet._atomic import OutputOverlapError, check_not_input
from vplnet._text import printable
from vplnet.cli._common import (
    DEFAULT_N_JOBS,
    FULL_SET,
    PROG,
    QUICK_SET,
    RunError,
    UsageError,
    add_model_options,
    add_protocol_options,
    add_window_options,
    check_protocol,
    classifier,
    counted,
    image_set_inputs,
    load_set_or_synthetic,
    refuse_input_overlap,
)
from vplnet.cli._types import COLUMN_NAMES, columns, n_jobs, positive
from vplnet.data import Window, read_grey_image
from vplnet.report import build_report, check_target, write_report

FRAMES_SHOWN = 6  # source frames drawn with the processing rectangle


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "report",
        help="write an HTML (or Markdown + PNG) report: the paper's figures, recall, "
             "confusions, codebook pictures",
        description=(
            "Cross-validate the VPL (and the baselines) on a labelled image set and write "
            "one report a person can open: the paper's table with the baselines, per-task "
            "and per-class recall, where the errors fall, the confusion matrices, the "
            "reference vectors and local principal components of a VPL fitted on the whole "
            "set (raw windows: as 81 x 59 images; features: as the descriptor draws them, "
            "HOG as orientation glyphs, beside the mean of each cell's windows), its "
            "codebook use, examples of errors and, with --sweep, the results of vplnet "
            "sweep (the paper's Fig. 8). With --rect, --fit, --normalize or a set's "
            "window.json, the report begins with six of the set's frames, the processing "
            "rectangle drawn on them and the window cut from each. With --protocol view, all of "
            "it is of the test windows, and the pictured VPL is the one trained on the "
            "training views."),
    )
    p.add_argument("dataset", metavar="DATASET", nargs="?", default=None,
                   help="the image set's folder (labels.csv, or one subfolder per class); "
                        "omit it for the built-in synthetic set")
    p.add_argument("--synthetic", action="store_true",
                   help=f"report on the built-in synthetic set ({FULL_SET['n_gestures']} "
                        f"gestures + {FULL_SET['n_grasps']} grasps, the paper's size, "
                        "seeded by --seed)")
    p.add_argument("--quick", action="store_true",
                   help=f"with the synthetic set: the small one ({QUICK_SET['n_gestures']} "
                        f"+ {QUICK_SET['n_grasps']})")
    p.add_argument("--layout", choices=("csv", "folders"), default="csv",
                   help="csv: DATASET/labels.csv lists the files and labels; folders: "
                        "DATASET/<class>/<image>, the class being a gesture (default: csv)")
    p.add_argument("--columns", type=columns, default=None, metavar="OURS=CSV,...",
                   help="name the CSV's columns, e.g. gesture=class_name,group=subject "
                        f"(ours: {', '.join(COLUMN_NAMES)})")
    add_window_options(p)
    p.add_argument("--out", required=True, metavar="PATH",
                   help="html: the report file (e.g. report.html); md: a folder for "
                        "report.md and its PNG files")
    p.add_argument("--format", choices=("html", "md"), default="html",
                   help="html: one self-contained file, pictures embedded; md: Markdown + "
                        "PNG files in the folder PATH (default: html)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing non-empty PATH (refused otherwise)")
    add_protocol_options(p, view_note=", and report on the test windows only")
    p.add_argument("--sweep", metavar="RESULTS", default=None,
                   help="a results file of vplnet sweep (CSV or JSON; or a CSV with columns "
                        "model, n_vq, n_pca, n_llm, scene, stability) to show as Fig. 8")
    p.add_argument("--no-baselines", action="store_true",
                   help="leave out the baselines (eigenspace 1-NN, raw-pixel 1-NN, PCA + "
                        "SVM); plain PCA (N_VQ=1), the paper's second row, stays")
    p.add_argument("--max-errors", type=positive, default=24, metavar="N",
                   help="misrecognised windows shown (default: 24)")
    p.add_argument("--n-jobs", type=n_jobs, default=DEFAULT_N_JOBS, metavar="N",
                   help=f"folds fitted in parallel; -1 uses all cores (default: "
                        f"{DEFAULT_N_JOBS})")
    add_model_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    check_protocol(args)
    if args.sweep is not None and not Path(args.sweep).is_file():
        raise UsageError(f"--sweep {args.sweep} does not exist or is not a file")

    try:
        import matplotlib
    except ImportError:
        raise RunError('the report draws its pictures with matplotlib, which is not '
                       'installed; pip install "vplnet[plot]"') from None
    matplotlib.use("Agg")
    md = args.format == "md"  # a folder, replaced whole: not inside an input nor around "."
    refuse_input_overlap("--out", args.out, [("DATASET", args.dataset), ("--sweep", args.sweep)],
                         inside=md)
    if md:  # the current folder is no input: a folder in it is fine, "." or ".." are not
        try:
            check_not_input(args.out, [("the current folder", os.getcwd())], name="--out")
        except OutputOverlapError as exc:
            raise UsageError(f"{str(exc).partition(';')[0]}; a Markdown report is a folder, "
                             "replaced whole: choose a new one (e.g. --out report_md)") from None
    try:  # before the long part: a target that would be refused fails at once
        check_target(args.out, args.format, overwrite=args.overwrite)
    except ValueError as exc:
        raise UsageError(f"--out {exc}") from None
    data = load_set_or_synthetic(args, protocol=args.protocol)
    if args.dataset is not None:
        refuse_input_overlap("--out", args.out, image_set_inputs(data.data), inside=md)
    X, Y, groups, source = data.X, data.targets, data.groups, data.source
    poses = data.poses if args.protocol == "view" else None

    def progress(line):
        print(f"{PROG} report: {line}", file=sys.stderr, flush=True)

    window = data.window
    shown = window is not None and window != Window()
    frames, titles = _frames(data.data, window) if shown else (None, None)
    try:
        report = build_report(
            X, Y, estimator=classifier(args, window), protocol=args.protocol,
            n_splits=args.n_splits, groups=groups, poses=poses, every=args.every,
            random_state=args.seed,
            baselines=not args.no_baselines, sweep=args.sweep, n_jobs=args.n_jobs,
            dataset=source, title=f"vplnet report: {source}",
            max_errors=args.max_errors, callback=progress,
            frames=frames, window=window if shown else None, frame_titles=titles)
    except ValueError as exc:
        raise RunError(f"{source}: {exc}") from None
    try:
        path = write_report(report, args.out, format=args.format, overwrite=args.overwrite)
    except ValueError as exc:
        raise UsageError(f"--out {exc}") from None
    except OSError as exc:
        raise RunError(f"cannot write {args.out}: {exc}") from None

    v = report.vpl
    folds = {"loo": "leave-one-out", "view": "view protocol"}.get(
        args.protocol, f"{args.protocol}, {args.n_splits} folds")
    print(f"{PROG} report: wrote {path} ({args.format}, "
          f"{counted(len(report.figures), 'picture')}, "
          f"{counted(len(report.rows), 'classifier')}; {folds} on {report.summary})")
    for r in report.rows:
        s = r.scores
        stab = "n/a" if s.stability != s.stability else f"{100 * s.stability:.1f} %"
        paper = (f" (paper: {100 * r.paper.scene:.0f} % / {100 * r.paper.stability:.0f} %)"
                 if r.paper else "")
        print(f"  {r.label}: gesture+object {100 * s.scene:.1f} %, stability {stab}{paper}")
    tested = " test" if args.protocol == "view" else ""
    print(f"errors (VPL): {v.scene_errors} of {len(report.y_true)}{tested} "
          f"{'window' if len(report.y_true) == 1 else 'windows'}: "
          f"{counted(v.gesture_errors, 'gesture')} ({v.gesture_as_object} taken for an "
          f"object), {counted(v.object_errors, 'object')} ({v.object_as_gesture} taken for "
          "a gesture)")
    for note in report.notes:
        print(f"note: {printable(note)}")  # notes may name classes
    return 0


def _frames(image_set, window):
    """Up to six of the set's images, evenly spaced, with the box the window cuts from
    each; and their file names."""
    n = len(image_set)
    rows = sorted(set(np.linspace(0, n - 1, min(n, FRAMES_SHOWN)).round().astype(int)))
    frames, titles = [], []
    for i in rows:
        path = image_set.paths[i]
        try:
            image = read_grey_image(path)
            box = window.crop_box(*image.shape[:2])
        except ValueError as exc:  # read before, by the windows: not expected here
            raise RunError(f"{path}: {exc}") from None
        frames.append((image, box))
        titles.append(Path(path).name)
    return frames, titles
