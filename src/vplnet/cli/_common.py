"""What the subcommands share: the errors that set the exit code, the argument types, the
data set and model options, the loader of a DATASET or the synthetic set, and small output
helpers."""

from __future__ import annotations

import argparse
import csv
import io
import os
import re
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

from vplnet._atomic import OutputOverlapError, check_not_input, write_text_atomically
from vplnet._presets import PRESETS, preset_params
from vplnet._text import printable
from vplnet.cli._types import COLUMN_NAMES, columns, positive, rect, seed
from vplnet.data import (
    WINDOW_FILE,
    ImageSet,
    SyntheticSet,
    Window,
    load_image_set,
    make_hand_camera_set,
    read_set_window,
)
from vplnet.evaluation import PROTOCOLS, ProtocolError, make_splitter
from vplnet.features import describe_descriptor, descriptor_param
from vplnet.io import ModelFileError, load_model, model_info
from vplnet.live import open_source
from vplnet.nets import HandCameraClassifier

__all__ = [
    "DEFAULT_N_JOBS", "FITS", "FULL_SET", "NORMALIZE", "PRESET_NAMES", "PROG", "PROTOCOLS",
    "QUICK_SET", "SCHEDULER_SCHEMES", "SOLVERS", "LoadedSet", "Parser", "RunError",
    "UsageError", "add_data_options", "add_model_options", "add_protocol_options",
    "add_window_options", "check_classes", "check_features", "check_model_window",
    "check_output_file", "check_output_folder", "classifier", "configuration", "counted",
    "image_set_inputs", "load_hand_camera_model", "load_set", "load_set_or_synthetic",
    "model_params", "open_source_option", "refuse_input_overlap", "reword",
    "scheduler_address", "set_summary", "stored_window",
    "window_flags", "window_message", "window_of", "window_options_given", "window_text",
    "write_csv_atomically",
]

PROG = "vplnet"

# The demo's set sizes: the paper's 130 gestures + 60 grasps, or a small one for tests.
FULL_SET = {"n_gestures": 130, "n_grasps": 60}
QUICK_SET = {"n_gestures": 36, "n_grasps": 30}
# Two leave-one-out workers by default; the rates do not depend on the value.
DEFAULT_N_JOBS = 2


class UsageError(Exception):
    """A mistake in the command line found after parsing (exit code 2)."""


class RunError(Exception):
    """A run that failed for a reason the message says in full (exit code 1)."""


class Parser(argparse.ArgumentParser):
    """The parser of ``vplnet`` and of every subcommand (``add_subparsers`` makes its
    subparsers of the parser's own class): a mistake argparse finds is one line, ``vplnet
    COMMAND: error: argument --n-vq: 0 should be a positive integer (see vplnet COMMAND
    --help)``, exit 2 -- not the usage block first."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {printable(message)} (see {self.prog} --help)\n")

    def parse_args(self, args=None, namespace=None):
        # argparse reports unknown arguments from the top parser ("vplnet: error: ..."):
        # here they are the command's, which the user typed them after
        args, extras = self.parse_known_args(args, namespace)
        if extras:
            self._command_parser(args).error(f"unrecognized arguments: {' '.join(extras)}")
        return args

    def _command_parser(self, args):
        """The (sub)parser of the command ``args`` were parsed for (``vplnet data mix``'s
        for ``data mix``)."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                sub = action.choices.get(getattr(args, action.dest, None))
                if isinstance(sub, Parser):
                    return sub._command_parser(args)
        return self


def counted(n, noun, plural=None) -> str:
    """``n`` and ``noun``, plural unless ``n`` is 1: ``counted(1, "class")`` -> ``"1 class"``,
    ``counted(2, "class")`` -> ``"2 classes"`` (``plural``: an irregular plural)."""
    if n == 1:
        return f"1 {noun}"
    if plural is None:
        plural = noun + ("es" if noun.endswith(("s", "sh", "ch", "x")) else "s")
    return f"{n} {plural}"


# Dask's schemes (distributed.comm): the address is checked before a Client is made, since
# a Client that fails to start hangs in its own shutdown and then prints a traceback
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def scheduler_address(text: str) -> str:
    """``--scheduler``: a Dask address ``SCHEME://HOST[:PORT]`` (tcp, tls, ws, wss, ucx);
    raises :class:`UsageError` (it is checked after parsing)."""
    scheme, sep, rest = str(text).partition("://")
    if not sep or scheme not in SCHEDULER_SCHEMES or not rest or "/" in rest:
        raise UsageError(f"--scheduler {text}: expected an address such as "
                         f"tcp://HOST:PORT (a Dask scheduler; schemes "
                         f"{', '.join(SCHEDULER_SCHEMES)})")
    return text


SOLVERS = {"exact": {"pca_solver": "auto", "llm_solver": "lstsq"},
            "paper": {"pca_solver": "gha", "llm_solver": "online"}}


def add_data_options(p) -> None:
    p.add_argument("dataset", metavar="DATASET",
                   help="the image set's folder (labels.csv, or one subfolder per class)")
    p.add_argument("--layout", choices=("csv", "folders"), default="csv",
                   help="csv: DATASET/labels.csv lists the files and labels; folders: "
                        "DATASET/<class>/<image>, the class being a gesture (default: csv)")
    p.add_argument("--columns", type=columns, default=None, metavar="OURS=CSV,...",
                   help="name the CSV's columns, e.g. gesture=class_name,group=subject "
                        f"(ours: {', '.join(COLUMN_NAMES)})")


# ----------------------------------------------------------------------------------------
# the processing window: --rect, --fit, --normalize

FITS = ("letterbox", "stretch")  # Window.fit
NORMALIZE = ("zscore", "minmax", "none")  # Window.normalize; none: None
def add_window_options(p, *, model=False, stored=False) -> None:
    """``--rect``, ``--fit`` and ``--normalize``: how every image is cut to the 81 x 59
    window (each left out: the set's stored window's, else the default's).  With
    ``model`` (predict), they are checks against the model file's window; with ``stored``
    (data from-bag), they are stored with the set as its ``window.json``."""
    if model:
        default = ("a check: the model's own window is always used, and a MODEL trained "
                   "on another is refused (default: no check)")
        default_fit = default_norm = default
    elif stored:
        default = (f"stored with the set as SET/{WINDOW_FILE}, the frames written whole; "
                   "default: none stored")
        default_fit = default_norm = default
    else:
        default = f"default: the set's {WINDOW_FILE}, else the whole frame"
        default_fit = f"default: the set's {WINDOW_FILE}, else letterbox"
        default_norm = f"default: the set's {WINDOW_FILE}, else none"
    p.add_argument("--rect", type=rect, default=None, metavar="X,Y,W,H",
                   help="the processing rectangle cut from every image before it is scaled "
                        "to the 81 x 59 window: left, top, width, height in whole pixels "
                        "(80,40,480,400), or as fractions of the frame when all four are "
                        f"written with a dot (0.125,0.1,0.75,0.8) ({default})")
    p.add_argument("--fit", choices=FITS, default=None,
                   help="letterbox: scale the rectangle keeping its aspect ratio, centred "
                        f"on black; stretch: fill the window ({default_fit})")
    p.add_argument("--normalize", choices=NORMALIZE, default=None,
                   help="per-window normalisation after scaling: zscore (zero mean, unit "
                        "deviation), minmax (stretched to [0, 1]) or none "
                        f"({default_norm})")


def window_options_given(args) -> dict:
    """The :class:`Window` fields that ``--rect``, ``--fit`` and ``--normalize`` give
    (those left out are absent)."""
    given = {}
    if getattr(args, "rect", None) is not None:
        given["rect"] = args.rect
    if getattr(args, "fit", None) is not None:
        given["fit"] = args.fit
    if getattr(args, "normalize", None) is not None:
        given["normalize"] = None if args.normalize == "none" else args.normalize
    return given


def window_of(args, base=None) -> Window:
    """The window the options ask for: ``base`` (default: ``Window()``), with the fields
    that ``--rect``, ``--fit`` and ``--normalize`` give replaced."""
    base = Window() if base is None else base
    given = window_options_given(args)
    if not given:
        return base
    return Window(**{**base.to_dict(), "size": base.size, **given})


def window_text(window) -> str:
    """A window in words: ``"rect (80, 40, 480, 400) (pixels), letterbox"``."""
    if window.rect is None:
        where = "the whole frame"
    else:
        unit = "pixels" if all(isinstance(v, int) for v in window.rect) \
            else "fractions of the frame"
        where = f"rect ({', '.join(f'{v:g}' for v in window.rect)}) ({unit})"
    norm = "" if window.normalize is None else f", normalize {window.normalize}"
    return f"{window.size[0]} x {window.size[1]} from {where}, {window.fit}{norm}"


def window_message(message) -> str:
    """A Window message in the options' words (``Window rect=`` -> ``--rect``)."""
    return re.sub(r"\bWindow (rect|fit|normalize)=", lambda m: f"--{m.group(1)} ",
                  str(message))


def window_flags(args) -> str:
    """The ``--rect`` / ``--fit`` / ``--normalize`` given, as written: ``"--rect 10,10,40,30
    --fit stretch"``."""
    given = window_options_given(args)
    return " ".join(f"--{k} {getattr(args, k)}" if k != "rect"
                    else f"--rect {','.join(f'{v:g}' for v in args.rect)}"
                    for k in ("rect", "fit", "normalize") if k in given)


def check_model_window(args, window, path, command) -> None:
    """Refuse ``--rect`` / ``--fit`` / ``--normalize`` that differ from the window stored in
    the model file ``path``: ``command`` cuts frames as the model was trained on (given and
    equal, they pass: a check, as ``--features`` is)."""
    given = window_options_given(args)
    if not given:
        return
    want = window_of(args, window)
    if want == window:
        return
    raise UsageError(f"{window_flags(args)}: the model {path} was trained on windows of "
                     f"{window_text(window)}; {command} cuts frames as the model was "
                     "trained (leave these options out, or train a model with them)")


PRESET_NAMES = ("recommended", "paper")  # vplnet._presets.PRESETS


def add_model_options(p, *, grid=False) -> None:
    """The classifier's options: a preset and what overrides it (``grid``: the sweep, whose
    N_VQ / N_PCA / N_LLM are lists of its own)."""
    rec, pap = PRESETS["recommended"], PRESETS["paper"]
    p.add_argument("--preset", choices=PRESET_NAMES, default="recommended",
                   help=f"recommended: the configuration that won across the test beds "
                        f"(features {rec['descriptor']}, N_VQ={rec['n_vq']}, "
                        f"N_PCA={rec['n_pca']}, N_LLM={rec['n_llm']}, {rec['llm_mode']} LLM, "
                        f"cells by {rec['cell_assignment']}; docs/benchmarks.md); paper: "
                        f"Heidemann & Ritter's (raw grey windows, N_VQ={pap['n_vq']}, "
                        f"N_PCA={pap['n_pca']}, N_LLM={pap['n_llm']}, winner-take-all LLM, "
                        "nearest reference vector). The options below override it "
                        "(default: recommended)")
    p.add_argument("--features", default=None, metavar="SPEC",
                   help="the descriptor before the VQ: raw (the grey values, as in the "
                        "paper), hog (gradient-orientation histograms), with parameters as "
                        "in hog:orientations=9,pixels_per_cell=8x8,cells_per_block=2x2,"
                        "block_norm=L2-Hys (default: the preset's)")
    if not grid:
        p.add_argument("--n-vq", type=positive, default=None, metavar="N",
                       help="cells of the vector quantiser (default: the preset's)")
        p.add_argument("--n-pca", type=positive, default=None, metavar="N",
                       help="principal components per cell (default: the preset's)")
        p.add_argument("--n-llm", type=positive, default=None, metavar="N",
                       help="LLM nodes per cell (default: the preset's)")
    p.add_argument("--solvers", choices=tuple(SOLVERS), default=None,
                   help="exact: PCA by SVD (randomized SVD for cells of thousands of "
                        "windows) and least-squares LLM; paper: Sanger's rule and "
                        "online LLM training, as in the paper; the nets are the same up to "
                        "convergence (default: exact)")
    p.add_argument("--llm-mode", choices=("wta", "soft"), default=None,
                   help="wta: each LLM node answers for its own region (the paper's "
                        "reading); soft: soft-max blend of the nodes (default: the preset's)")
    p.add_argument("--cell-assignment", choices=("nearest", "reconstruction", "soft"),
                   default=None,
                   help="nearest: a window's cell is its best-match reference vector (the "
                        "paper); reconstruction: the cell whose PCA net reconstructs it best; "
                        "soft: every cell's expert, weighted by how well the cell "
                        "reconstructs the window (both beyond the paper) (default: the "
                        "preset's)")
    p.add_argument("--train-shifts", type=int, default=0, metavar="S",
                   help="also train on every window shifted by 1..S pixels up, down, left "
                        "and right (beyond the paper; see docs/benchmarks.md) (default: 0)")
    if not grid:
        p.add_argument("--seed", type=seed, default=0, metavar="N",
                       help="seed of the classifier (default: 0)")


def stored_window(folder):
    """The window an image set stores (:func:`vplnet.data.read_set_window`), or None; a
    bad window file is a failed run."""
    try:
        return read_set_window(folder)
    except ValueError as exc:
        raise RunError(str(exc)) from None


def load_set(args, *, windows=True):
    """The image set, its window and (with ``windows``) the windows as one matrix (else
    None); a missing folder is bad usage, a bad set a failed run.

    The window is the set's stored one (``DATASET/window.json``, see
    :func:`vplnet.data.read_set_window`) or the default, with the fields ``--rect``, ``--fit`` and
    ``--normalize`` give replaced (:func:`window_of`).  A set that gives the classifier
    fewer than two classes is refused before its windows are cut (:func:`check_classes`)."""
    if not Path(args.dataset).is_dir():
        raise UsageError(_not_a_set(args.dataset, getattr(args, "command", None)))
    if args.layout == "folders" and args.columns is not None:
        raise UsageError("--columns applies to --layout csv only")
    window = window_of(args, stored_window(args.dataset))
    try:
        image_set = load_image_set(args.dataset, columns=args.columns, layout=args.layout)
    except ValueError as exc:
        raise RunError(window_message(exc)) from None
    check_classes(image_set, args.dataset, args.layout)
    try:
        X = image_set.windows(window) if windows else None
    except ValueError as exc:
        raise RunError(window_message(exc)) from None
    return image_set, window, X


_SET_FORM = "a set's folder (images + labels.csv, or one subfolder of images per class)"


def _not_a_set(path, command=None) -> str:
    """Why DATASET ``path``, not a folder, is not a set: missing, a model file (it says
    which command takes one), a label file (its folder is the set) or another file."""
    p = Path(path)
    takes = f"{command} takes {_SET_FORM}" if command else f"expected {_SET_FORM}"
    if not p.is_file():  # missing, or a FIFO, a device, a broken link
        return f"DATASET {path} does not exist or is not a folder"
    try:
        model_info(p)
    except (ModelFileError, OSError, ValueError):
        pass
    else:
        use = (f"vplnet inspect {path} says what the model is" if command == "train" else
               f"to run the model on images use vplnet predict {path} IMAGES")
        return f"DATASET {path} is a model file, not a set: {takes}; {use}"
    if p.suffix.lower() == ".csv":
        return (f"DATASET {path} is a label file, not a set: give the set's folder "
                f"({p.parent}), the one that holds it")
    return f"DATASET {path} is a file, not a set: {takes}"


def check_classes(image_set, dataset, layout="csv") -> None:
    """Refuse (a failed run) a set that gives the classifier fewer than two classes to
    tell apart -- its gestures and objects together, the scene it recognises: a one-class
    model says the same of every window.  The message names the set, the layout, what was
    found and, where the other layout fits the folder, that layout."""
    counts = image_set.class_counts()
    scene = [(task, label, n) for task in ("gesture", "object")
             for label, n in counts[task].items()]
    if len(scene) >= 2:
        return
    read = f"DATASET {dataset} (read as --layout {layout})"
    if not scene:
        raise RunError(f"{read} has no gesture or object label on any of its "
                       f"{counted(len(image_set), 'image')}: fill in the gesture or object "
                       "column of its labels.csv (or make it with vplnet data from-bag "
                       "--label gesture=NAME)")
    task, label, n = scene[0]
    found = (f"{read} yields 1 class, {task} {printable(repr(label))} "
             f"({counted(n, 'window')}); the classifier needs at least 2 gesture or object "
             "classes to tell apart")
    folder = Path(dataset)
    if layout == "folders" and (folder / "labels.csv").is_file():
        hint = (f"the folder has labels.csv, so its subfolder {printable(repr(label))} was "
                "taken for a class: use --layout csv (with --columns for other column names)")
    elif layout == "csv" and _class_folders(folder) >= 2:
        hint = (f"the folder has {_class_folders(folder)} subfolders: if they are the "
                "classes, use --layout folders")
    else:
        hint = ("mix it with sets of other classes: vplnet data mix --gestures SET "
                "--objects SET ... --out MIX")
    raise RunError(f"{found}; {hint}")


def _class_folders(folder) -> int:
    """The subfolders of ``folder`` (not hidden), as ``--layout folders`` would take them."""
    try:
        return sum(1 for d in folder.iterdir() if d.is_dir() and not d.name.startswith("."))
    except OSError:
        return 0


def check_output_file(option, path) -> None:
    """Bad usage, before any work, when the output file ``path`` of ``option`` cannot be
    made there: a folder in its place, or a folder to hold it that does not exist."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise UsageError(f"{option} {path} is a folder; expected a file path")
    if not parent.is_dir():
        raise UsageError(f"{option} {path}: cannot write there: the folder {parent} does "
                         "not exist")


def check_output_folder(option, path, overwrite=False) -> None:
    """Bad usage, before any work, when the output folder ``path`` of ``option`` is
    refused for its place: something else than a folder there, or a folder that is not
    empty without ``--overwrite``."""
    p = Path(path)
    if os.path.lexists(p) and not p.is_dir():
        raise UsageError(f"{option} {path}: exists and is not a folder")
    if not overwrite and p.is_dir() and any(p.iterdir()):
        raise UsageError(f"{option} {path}: folder is not empty; choose an empty one or "
                         "pass --overwrite")


class LoadedSet(NamedTuple):
    """What :func:`load_set_or_synthetic` returns.

    Attributes
    ----------
    X : ndarray of shape (n_windows, n_features), dtype float32
        The windows.
    targets : ndarray of shape (n_windows, 3), dtype object
        The target table (gesture, object, stability).
    groups : ndarray of shape (n_windows,), or None
        The group column; None for the synthetic set or a DATASET without one.
    poses : ndarray of shape (n_windows,) of int, or None
        :meth:`ImageSet.pose_indices` of a DATASET; None for the synthetic set.
    data : ImageSet or SyntheticSet
        The set itself.
    name : str
        A short name for results files: the DATASET folder's name, or ``"synthetic set,
        seed S"``.
    source : str
        The set for a title: DATASET as given, or ``"built-in synthetic set (N gestures, M
        grasps, seed S)"``.
    summary : str
        One line for the log: ``"DATASET: <counts>"``, or ``"the synthetic set (N gestures
        + M grasps, seed S)"``.
    window : Window or None
        The window the DATASET's images were cut to (see :func:`load_set`); None for the
        synthetic set, whose windows are made as they are.
    """

    X: np.ndarray
    targets: np.ndarray
    groups: np.ndarray | None
    poses: np.ndarray | None
    data: ImageSet | SyntheticSet
    name: str
    source: str
    summary: str
    window: Window | None = None


def load_set_or_synthetic(args, *, protocol=None) -> LoadedSet:
    """The set a command runs on: DATASET when given, else the built-in synthetic set.

    ``args`` may carry ``dataset`` (None or absent: the synthetic set), ``layout``,
    ``columns``, ``quick`` (the small synthetic set), ``synthetic`` (asks for the synthetic
    set explicitly) and ``seed`` (of the synthetic set).  With ``protocol``, a set that the
    protocol cannot split (``group`` without groups, ``view`` without poses) is refused.

    Raises
    ------
    UsageError
        For DATASET with ``--synthetic`` or ``--quick``; ``--layout``, ``--columns``,
        ``--rect``, ``--fit`` or ``--normalize`` with the synthetic set; a DATASET that is not a folder; a protocol the set cannot
        be split by.
    RunError
        For a DATASET that cannot be read.
    """
    dataset = getattr(args, "dataset", None)
    if dataset is None:
        if getattr(args, "columns", None) is not None or getattr(args, "layout", "csv") != "csv":
            raise UsageError("--layout and --columns apply to a DATASET, not to the synthetic "
                             "set")
        if protocol == "view":
            raise UsageError("--protocol view: the synthetic set has no poses; use loo or "
                             "stratified, or give a DATASET with a pose column")
        if protocol == "group":
            raise UsageError("--protocol group: the synthetic set has no groups; use loo or "
                             "stratified")
        if window_options_given(args):
            raise UsageError("--rect, --fit and --normalize apply to a DATASET's images, "
                             "not to the synthetic set (its windows are made as they are)")
        sizes = QUICK_SET if getattr(args, "quick", False) else FULL_SET
        random_state = getattr(args, "seed", 0)
        data = make_hand_camera_set(**sizes, random_state=random_state)
        g, o = sizes["n_gestures"], sizes["n_grasps"]
        return LoadedSet(
            data.X, data.targets, None, None, data,
            name=f"synthetic set, seed {random_state}",
            source=f"built-in synthetic set ({g} gestures, {o} grasps, seed {random_state})",
            summary=f"the synthetic set ({g} gestures + {o} grasps, seed {random_state})")
    if getattr(args, "synthetic", False):
        raise UsageError(f"give DATASET ({dataset}) or --synthetic, not both")
    if getattr(args, "quick", False):
        raise UsageError("--quick applies to the built-in synthetic set, not to a DATASET")
    image_set, window, X = load_set(args)
    if protocol == "group" and image_set.groups is None:
        raise UsageError(f"--protocol group: {dataset} has no group column (name it with "
                         "--columns group=<column>)")
    return LoadedSet(
        X, image_set.targets, image_set.groups, image_set.pose_indices(), image_set,
        name=Path(dataset).name or str(dataset), source=str(dataset),
        summary=f"{dataset}: {set_summary(image_set)}", window=window)


def model_params(args, window=None) -> dict:
    """The HandCameraClassifier parameters that the options ask for: the preset's, then
    the options given; the descriptor and ``window_shape`` made for ``window``."""
    window = Window() if window is None else window
    shifts = getattr(args, "train_shifts", 0)
    if shifts < 0:
        raise UsageError(f"--train-shifts {shifts}: expected 0 or a positive number of pixels")
    params = preset_params(getattr(args, "preset", None) or "recommended",
                           window_shape=window.shape)
    if getattr(args, "features", None) is not None:
        try:
            params["descriptor"] = descriptor_param(args.features, window_shape=window.shape)
        except ValueError as exc:
            raise UsageError(f"--features {args.features}: {exc}") from None
    for name in ("n_vq", "n_pca", "n_llm", "llm_mode", "cell_assignment"):
        if getattr(args, name, None) is not None:
            params[name] = getattr(args, name)
    params.update(SOLVERS[getattr(args, "solvers", None) or "exact"])
    params.update(train_shifts=shifts, window_shape=window.shape,
                  random_state=getattr(args, "seed", 0))
    return params


def classifier(args, window=None):
    """The HandCameraClassifier of the model options (see :func:`model_params`)."""
    return HandCameraClassifier(**model_params(args, window))


def configuration(clf, preset=None) -> str:
    """One line naming a classifier's configuration, for the first lines of a run."""
    p = clf.get_params(deep=False)
    solvers = next((k for k, v in SOLVERS.items()
                    if all(p[a] == b for a, b in v.items())), "custom")
    extra = f", train_shifts={p['train_shifts']}" if p["train_shifts"] else ""
    return (f"HandCameraClassifier{f' (preset {preset})' if preset else ''}: features "
            f"{describe_descriptor(p['descriptor'])}, N_VQ={p['n_vq']}, N_PCA={p['n_pca']}, "
            f"N_LLM={p['n_llm']}, {p['llm_mode']} LLM, cells by {p['cell_assignment']}, "
            f"{solvers} solvers{extra}, seed {p['random_state']}")


def set_summary(image_set) -> str:
    """``"66 windows: 36 gestures (6 classes), 30 objects (5 classes, 3 stability
    classes)"``, singular where a count is 1."""
    counts = image_set.class_counts()
    n_g = sum(counts["gesture"].values())
    n_o = sum(counts["object"].values())
    return (f"{counted(len(image_set), 'window')}: {counted(n_g, 'gesture')} "
            f"({counted(len(counts['gesture']), 'class')}), {counted(n_o, 'object')} "
            f"({counted(len(counts['object']), 'class')}, "
            f"{counted(len(counts['stability']), 'stability class')})")


def write_csv_atomically(path, header, rows) -> None:
    """Write ``header`` and ``rows`` to ``path`` through a temporary file and a rename."""
    buf = io.StringIO(newline="")
    writer = csv.writer(buf)
    writer.writerow(header)
    writer.writerows(rows)
    write_text_atomically(path, buf.getvalue())


def check_features(model, features, window, command):
    """Refuse a model whose descriptor is not the one ``--features`` names (None: any)."""
    if features is None:
        return
    try:
        want = descriptor_param(features, window_shape=window.shape)
    except ValueError as exc:
        raise UsageError(f"--features {features}: {exc}") from None
    have = describe_descriptor(getattr(model, "descriptor_", None))
    if describe_descriptor(want) != have:
        raise UsageError(f"--features {features}: the model was trained on features "
                         f"{have}; {command} takes the model's own descriptor (leave "
                         "--features out, or train a model on these features)")


def load_hand_camera_model(path, command):
    """``(model, window)`` of a HandCameraClassifier model file, for ``command``'s messages.

    A missing file is bad usage; a bad file, or a model of another estimator, a failed run.
    A model file without a stored window gets the default 81 x 59 letterbox, with a note.
    """
    if not Path(path).is_file():
        raise UsageError(f"MODEL {path} does not exist or is not a file")
    try:
        info = model_info(path)
        model = load_model(path)
    except ModelFileError as exc:
        raise RunError(str(exc)) from None
    if not hasattr(model, "recognise"):
        raise RunError(f"{path} holds a {type(model).__name__}; {command} needs a "
                       "HandCameraClassifier model (from 'vplnet train')")
    if info.get("window") is None:
        print(f"{PROG} {command}: note: {path} stores no window; using the default 81 x 59 "
              "letterbox", file=sys.stderr)
        return model, Window()
    try:
        return model, Window.from_dict(info["window"])
    except ValueError as exc:
        raise RunError(f"{path}: bad window: {exc}") from None


def add_protocol_options(p, *, view_note="") -> None:
    """``--protocol``, ``--n-splits`` and ``--every`` of evaluate and report."""
    p.add_argument("--protocol", choices=PROTOCOLS, default="loo",
                   help="loo: leave-one-out (the paper's); stratified: k-fold stratified on "
                        "the scene; group: k-fold holding out whole groups (needs a group "
                        "column); view: train on every K-th pose of each class (--every), "
                        f"test on the others{view_note} (needs a pose column, e.g. --columns "
                        "pose=angle_deg; without one, file order within the class is the "
                        "pose) (default: loo)")
    p.add_argument("--n-splits", type=positive, default=5, metavar="K",
                   help="folds of stratified and group (default: 5)")
    p.add_argument("--every", type=positive, default=4, metavar="K",
                   help="the view protocol trains on every K-th pose (default: 4)")


def check_protocol(args, groups=None, poses=None) -> None:
    """Bad usage where :func:`vplnet.evaluation.make_splitter` refuses ``--n-splits`` or
    ``--every`` for ``--protocol`` (the library's rule, in the options' terms).  What the
    set lacks (groups, poses) is left to the loader and the run."""
    try:
        make_splitter(args.protocol, n_splits=args.n_splits, groups=groups, poses=poses,
                      every=args.every)
    except ProtocolError as exc:
        if exc.parameter == "n_splits":
            raise UsageError(f"--n-splits {args.n_splits}: {args.protocol} needs at least "
                             f"{exc.minimum}") from None
        if exc.parameter == "every":
            raise UsageError(f"--every {args.every}: the view protocol needs at least "
                             f"{exc.minimum} (train on every K-th pose, test on the "
                             "rest)") from None


def reword(message, parameter, option) -> str:
    """A library message in the command line's words: its first ``parameter=VALUE`` written
    as ``option VALUE`` (``"spec='webcam' is not known"`` -> ``"--source 'webcam' is not
    known"``).  The library's messages name its parameters; the CLI, its flags."""
    return re.sub(rf"(?<![\w.]){re.escape(parameter)}=", f"{option} ", str(message), count=1)


def refuse_input_overlap(option, path, inputs, *, inside=False) -> None:
    """Bad usage when the output ``path`` of ``option`` is, contains (or with ``inside``,
    lies inside) one of ``inputs`` (``(label, path)`` pairs): see
    :func:`vplnet._atomic.check_not_input`.  Every command that writes calls it for
    every output before doing any work."""
    if path is None:
        return
    try:
        check_not_input(path, inputs, name=option, inside=inside)
    except OutputOverlapError as exc:
        raise UsageError(str(exc)) from None


def image_set_inputs(image_set, label="DATASET"):
    """The ``(label, path)`` inputs of a loaded image set: its label file and its images."""
    out = [] if image_set.labels_path is None else [(f"{label}'s labels", image_set.labels_path)]
    return out + [(f"an image of {label}", p) for p in image_set.paths]


def open_source_option(spec, warn, /, **kwargs):
    """``--source SPEC`` (:func:`vplnet.live.open_source` with ``kwargs``, e.g. a ROS
    source's ``log``), its mistakes in the option's words (a usage error; a missing extra: a
    failed run); a source's warning (a video of unknown frame rate, say) goes to
    ``warn``."""
    try:
        source = open_source(spec, **kwargs)
    except (ValueError, FileNotFoundError) as exc:
        raise UsageError(reword(exc, "spec", "--source")) from None
    except ImportError as exc:
        raise RunError(str(exc)) from None
    if getattr(source, "warning", None):
        warn(f"warning: {source.warning}")
    return source
