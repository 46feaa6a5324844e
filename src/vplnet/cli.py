"""The ``vplnet`` command line: a thin layer that parses, calls the library and prints.

Each subcommand is one ``_add_<name>(subparsers)`` function that declares its arguments and
sets ``func`` to a ``_run_<name>(args) -> int``; heavy imports happen inside the run
function, so ``vplnet --help`` stays fast.  Exit codes: 0 success, 1 a failed run, 2 bad
usage (argparse's convention), 130 interrupted.  A failed run prints one line; set the
environment variable ``VPLNET_TRACEBACK=1`` to see the traceback instead.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

__all__ = ["main"]

_PROG = "vplnet"

# The demo's set sizes: the paper's 130 gestures + 60 grasps, or a small one for tests.
_FULL_SET = {"n_gestures": 130, "n_grasps": 60}
_QUICK_SET = {"n_gestures": 36, "n_grasps": 30}
# Two workers: on the 2-core development machine the full demo took 25.0 s with 2 and
# 25.4 s with 1 (the quick one 5.0 s and 6.1 s); the rates are the same for any value.
_DEFAULT_N_JOBS = 2


class _UsageError(Exception):
    """A mistake in the command line found after parsing (exit code 2)."""


class _RunError(Exception):
    """A run that failed for a reason the message says in full (exit code 1)."""


def _seed(text: str) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an integer; give a seed such as 0") from None
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"{value} should be in [0, 2**32)")
    return value


def _n_jobs(text: str) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an integer; give a number of processes, or -1 for all "
            "cores") from None
    if value == 0 or value < -1:
        raise argparse.ArgumentTypeError(
            f"{value} should be a positive number of processes, or -1 for all cores")
    return value


# ----------------------------------------------------------------------------------------
# vplnet demo


def _add_demo(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="leave-one-out on a built-in synthetic set, next to the paper's table",
        description=(
            "Generate the built-in synthetic hand-camera set (130 gesture and 60 grasp "
            "windows of 81 x 59 pixels, made in code, no download), run leave-one-out for "
            "the VPL classifier (N_VQ=12, N_PCA=8, N_LLM=20) and for plain PCA (N_VQ=1), "
            "and print the recognition rates next to Heidemann & Ritter (2003): "
            "VPL 91 % / 84 %, plain PCA 86 % / 78 % (gesture + object / stability)."),
    )
    p.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seed of the synthetic set and of the classifiers (default: 0)")
    p.add_argument("--n-jobs", type=_n_jobs, default=_DEFAULT_N_JOBS, metavar="N",
                   help=("leave-one-out folds fitted in parallel (one BLAS thread each); -1 "
                         "uses all cores; the rates do not depend on it "
                         f"(default: {_DEFAULT_N_JOBS})"))
    p.add_argument("--quick", action="store_true",
                   help=(f"a small set ({_QUICK_SET['n_gestures']} gestures, "
                         f"{_QUICK_SET['n_grasps']} grasps) for a fast check; its rates "
                         "are not comparable with the paper's"))
    p.set_defaults(func=_run_demo)


def _run_demo(args) -> int:
    import numpy as np
    import sklearn

    from vplnet._version import __version__
    from vplnet.data import make_hand_camera_set
    from vplnet.evaluation import format_table, paper_table

    sizes = _QUICK_SET if args.quick else _FULL_SET
    t0 = time.perf_counter()
    data = make_hand_camera_set(**sizes, random_state=args.seed)
    t_data = time.perf_counter() - t0
    n, (height, width) = len(data), data.images.shape[1:]

    def progress(label, n_fits):
        print(f"{_PROG} demo: leave-one-out for {label} ({n_fits} fits) ...",
              file=sys.stderr, flush=True)

    rows = paper_table(data.X, data.targets, n_jobs=args.n_jobs, random_state=args.seed,
                       callback=progress)
    wall = time.perf_counter() - t0

    print(f"vplnet {__version__} demo: leave-one-out on the built-in synthetic hand-camera "
          f"set{' (--quick)' if args.quick else ''}")
    print(f"{n} windows of {width} x {height} pixels: {sizes['n_gestures']} gestures "
          f"(6 classes), {sizes['n_grasps']} grasps (5 objects x stable / semi-stable / "
          f"unstable); seed {args.seed}")
    print()
    print(format_table(rows))
    print()
    print("gesture+object: windows whose gesture or object is recognised; stability: on the "
          "object windows recognised as an object;")
    print("gestures, objects: windows of each domain recognised (the paper: errors mostly on "
          "gestures).")
    print("paper: Heidemann & Ritter (2003), leave-one-out on 130 gesture and 60 object "
          "camera images; ours are synthetic, so compare the pattern, not the decimals.")
    if args.quick:
        print(f"note: --quick uses {n} windows; run without --quick for the paper's 190.")
    print()
    print("configuration:")
    for r in rows:
        params = ", ".join(f"{k}={v!r}" for k, v in sorted(r.params.items()))
        print(f"  {r.label}: HandCameraClassifier({params})")
    print(f"  data: make_hand_camera_set(n_gestures={sizes['n_gestures']}, "
          f"n_grasps={sizes['n_grasps']}, random_state={args.seed}), made in {t_data:.2f} s")
    print(f"  protocol: sklearn LeaveOneOut + cross_val_predict, n_jobs={args.n_jobs}, "
          f"one BLAS thread per fold ({os.cpu_count()} CPUs)")
    print(f"  versions: vplnet {__version__}, numpy {np.__version__}, scikit-learn "
          f"{sklearn.__version__}, Python {sys.version.split()[0]}")
    print(f"wall time: {wall:.1f} s")
    return 0


# ----------------------------------------------------------------------------------------
# vplnet inspect


def _add_inspect(subparsers) -> None:
    p = subparsers.add_parser(
        "inspect",
        help="print what a model file holds (metadata only; the file is not changed)",
        description=(
            "Print the metadata of a model file written by vplnet.io.save_model: format and "
            "vplnet version, the estimator and its parameters, the input size and "
            "processing window, the channels, the cells and the training data's checksum. "
            "Only the metadata is read; no arrays are loaded and no code is executed."),
    )
    p.add_argument("model", metavar="MODEL", help="the model file (.npz)")
    p.set_defaults(func=_run_inspect)


def _run_inspect(args) -> int:
    from vplnet.io import ModelFileError, model_info

    try:
        info = model_info(args.model)
    except ModelFileError as exc:
        print(f"{_PROG} inspect: error: {exc}", file=sys.stderr)
        return 1
    params = ", ".join(f"{k}={v!r}" for k, v in sorted(info.get("params", {}).items()))
    print(f"{info['path']}: vplnet model, format {info['format']} version "
          f"{info['format_version']}, written by vplnet {info.get('vplnet_version', '?')} "
          f"on {info.get('created', '?')} ({info['file_size']:,} bytes)")
    print(f"estimator: {info['estimator']}({params})")
    window = info.get("window")
    if window is None:
        wtext = "no window stored"
    else:
        w, h = window["size"]
        wtext = (f"window {w} x {h} pixels, rect {window['rect']}, fit {window['fit']}, "
                 f"normalize {window['normalize']}")
    print(f"input: {info.get('n_features_in')} features; {wtext}")
    channels = info.get("channels") or {}
    names = channels.get("names") or []
    groups = channels.get("groups")
    if groups:
        parts = [f"{g} ({len(v)}): {', '.join(v) if v else '-'}" for g, v in groups.items()]
        print(f"channels: {len(names)}; " + "; ".join(parts))
    else:
        print(f"classes ({len(names)}): {', '.join(names)}")
    print(f"cells: {info.get('n_cells')} (of n_vq={info.get('params', {}).get('n_vq')}), "
          f"{info.get('n_training_windows')} training windows")
    print(f"data checksum: {info.get('data_checksum') or 'not stored'}")
    return 0


# ----------------------------------------------------------------------------------------
# shared by train / evaluate: the data set and the model options

_SOLVERS = {"exact": {"pca_solver": "exact", "llm_solver": "lstsq"},
            "paper": {"pca_solver": "gha", "llm_solver": "online"}}
# vplnet.evaluation.PROTOCOLS, spelt out so that the parser imports no scikit-learn
_PROTOCOLS = ("loo", "stratified", "group", "view")
_COLUMN_NAMES = ("file", "gesture", "object", "stability", "group")


def _positive(text: str) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} should be a positive integer")
    return value


def _columns(text: str) -> dict:
    """``gesture=class_name,group=subject`` -> ``{"gesture": "class_name", ...}``."""
    out = {}
    for part in text.split(","):
        ours, eq, theirs = part.partition("=")
        ours, theirs = ours.strip(), theirs.strip()
        if not eq or not ours or not theirs:
            raise argparse.ArgumentTypeError(
                f"{part.strip()!r} is not OURS=CSV_COLUMN; write e.g. "
                "gesture=class_name,group=subject")
        if ours not in _COLUMN_NAMES:
            raise argparse.ArgumentTypeError(
                f"{ours!r} is not one of {', '.join(_COLUMN_NAMES)}")
        if ours in out:
            raise argparse.ArgumentTypeError(f"{ours!r} is named twice")
        out[ours] = theirs
    return out


def _add_data_options(p) -> None:
    p.add_argument("dataset", metavar="DATASET",
                   help="the image set's folder (labels.csv, or one subfolder per class)")
    p.add_argument("--layout", choices=("csv", "folders"), default="csv",
                   help="csv: DATASET/labels.csv lists the files and labels; folders: "
                        "DATASET/<class>/<image>, the class being a gesture (default: csv)")
    p.add_argument("--columns", type=_columns, default=None, metavar="OURS=CSV,...",
                   help="name the CSV's columns, e.g. gesture=class_name,group=subject "
                        f"(ours: {', '.join(_COLUMN_NAMES)})")


def _add_model_options(p) -> None:
    p.add_argument("--n-vq", type=_positive, default=12, metavar="N",
                   help="cells of the vector quantiser (default: 12)")
    p.add_argument("--n-pca", type=_positive, default=8, metavar="N",
                   help="principal components per cell (default: 8)")
    p.add_argument("--n-llm", type=_positive, default=20, metavar="N",
                   help="LLM nodes per cell (default: 20)")
    p.add_argument("--solvers", choices=tuple(_SOLVERS), default="exact",
                   help="exact: SVD PCA and least-squares LLM; paper: Sanger's rule and "
                        "online LLM training, as in the paper (default: exact)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seed of the classifier (default: 0)")


def _load_set(args):
    """The image set and its windows; a missing folder is bad usage, a bad set a failed run."""
    from pathlib import Path

    from vplnet.data import Window, load_image_set

    if not Path(args.dataset).is_dir():
        raise _UsageError(f"DATASET {args.dataset} does not exist or is not a folder")
    if args.layout == "folders" and args.columns is not None:
        raise _UsageError("--columns applies to --layout csv only")
    try:
        image_set = load_image_set(args.dataset, columns=args.columns, layout=args.layout)
        window = Window()
        X = image_set.windows(window)
    except ValueError as exc:
        raise _RunError(str(exc)) from None
    return image_set, window, X


def _classifier(args):
    from vplnet import HandCameraClassifier

    return HandCameraClassifier(n_vq=args.n_vq, n_pca=args.n_pca, n_llm=args.n_llm,
                                random_state=args.seed, **_SOLVERS[args.solvers])


def _set_summary(image_set) -> str:
    counts = image_set.class_counts()
    n_g = sum(counts["gesture"].values())
    n_o = sum(counts["object"].values())
    return (f"{len(image_set)} windows: {n_g} gestures ({len(counts['gesture'])} classes), "
            f"{n_o} objects ({len(counts['object'])} classes, {len(counts['stability'])} "
            "stability classes)")


# ----------------------------------------------------------------------------------------
# vplnet train


def _add_train(subparsers) -> None:
    p = subparsers.add_parser(
        "train",
        help="fit the classifier on a labelled image set and write a model file",
        description=(
            "Read a labelled image set, cut every image to the default 81 x 59 window "
            "(letterbox), fit a HandCameraClassifier (gesture, object and grasp stability "
            "on one VPL) and write it with its window and the data's checksum to MODEL."),
    )
    _add_data_options(p)
    p.add_argument("--out", required=True, metavar="MODEL",
                   help="the model file to write (.npz; replaced atomically)")
    _add_model_options(p)
    p.set_defaults(func=_run_train)


def _run_train(args) -> int:
    from vplnet.io import data_checksum, save_model

    image_set, window, X = _load_set(args)
    clf = _classifier(args)
    t0 = time.perf_counter()
    try:
        clf.fit(X, image_set.targets)
    except ValueError as exc:
        raise _RunError(f"cannot fit {args.dataset}: {exc}") from None
    seconds = time.perf_counter() - t0
    checksum = data_checksum(X, image_set.targets)
    try:
        path = save_model(clf, args.out, window=window, data_checksum=checksum)
    except (ValueError, OSError) as exc:
        raise _RunError(f"cannot write {args.out}: {exc}") from None
    w, h = window.size
    print(f"trained HandCameraClassifier(n_vq={args.n_vq}, n_pca={args.n_pca}, "
          f"n_llm={args.n_llm}, solvers={args.solvers}, seed={args.seed}) on "
          f"{_set_summary(image_set)}, {w} x {h} pixels each, from {args.dataset}; "
          f"{clf.n_cells_} cells; training took {seconds:.2f} s; model written to {path}.")
    return 0


# ----------------------------------------------------------------------------------------
# vplnet evaluate


def _add_evaluate(subparsers) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="cross-validate the classifier on a labelled image set",
        description=(
            "Cross-validated predictions of a HandCameraClassifier on a labelled image set "
            "(every window predicted by a model that did not see it), scored as in "
            "Heidemann & Ritter (2003): gesture + object and stability rates, and the "
            "split of the errors."),
    )
    _add_data_options(p)
    p.add_argument("--protocol", choices=_PROTOCOLS, default="loo",
                   help="loo: leave-one-out (the paper's); stratified: k-fold stratified "
                        "on the scene; group: k-fold holding out whole groups (needs a "
                        "group column); view (needs pose indices, which image sets do not "
                        "carry) (default: loo)")
    p.add_argument("--n-splits", type=_positive, default=5, metavar="K",
                   help="folds of stratified and group (default: 5)")
    p.add_argument("--n-jobs", type=_n_jobs, default=_DEFAULT_N_JOBS, metavar="N",
                   help=f"folds fitted in parallel; -1 uses all cores (default: "
                        f"{_DEFAULT_N_JOBS})")
    _add_model_options(p)
    p.set_defaults(func=_run_evaluate)


def _run_evaluate(args) -> int:
    from vplnet.evaluation import cross_validate_predict, task_report

    if args.protocol == "view":
        raise _UsageError("--protocol view needs pose indices, which an image set does not "
                          "carry; use loo, stratified or group")
    if args.protocol in ("stratified", "group") and args.n_splits < 2:
        raise _UsageError(f"--n-splits {args.n_splits}: {args.protocol} needs at least 2")
    image_set, _, X = _load_set(args)
    if args.protocol == "group" and image_set.groups is None:
        raise _UsageError(f"--protocol group: {args.dataset} has no group column (name it "
                          "with --columns group=<column>)")
    t0 = time.perf_counter()
    try:
        Y_pred = cross_validate_predict(
            _classifier(args), X, image_set.targets, protocol=args.protocol,
            n_splits=args.n_splits, groups=image_set.groups,
            random_state=args.seed if args.protocol == "stratified" else None,
            n_jobs=args.n_jobs)
    except ValueError as exc:
        raise _RunError(f"--protocol {args.protocol} on {args.dataset}: {exc}") from None
    seconds = time.perf_counter() - t0
    r = task_report(image_set.targets, Y_pred)
    folds = "" if args.protocol == "loo" else f", {args.n_splits} folds"
    print(f"{_PROG} evaluate: {args.protocol}{folds} on {args.dataset}: "
          f"{_set_summary(image_set)}")
    print(f"HandCameraClassifier(n_vq={args.n_vq}, n_pca={args.n_pca}, n_llm={args.n_llm}, "
          f"solvers={args.solvers}, seed={args.seed})")
    print(f"gesture+object: {100 * r.scene:.1f} % (paper: 91 %)")
    if not (image_set.targets[:, 2] != "").any():
        print("stability: n/a (the set has no stability labels) (paper: 84 %)")
    else:
        stab = "n/a (no object recognised)" if r.stability != r.stability \
            else f"{100 * r.stability:.1f} %"
        print(f"stability: {stab} on {r.n_stability} recognised object windows (paper: 84 %)")
    print(f"errors: {r.scene_errors} of {len(image_set)} windows: {r.gesture_errors} "
          f"gestures ({r.gesture_as_object} taken for an object), {r.object_errors} objects "
          f"({r.object_as_gesture} taken for a gesture); {r.cross_domain_errors} across "
          "the domains")
    print(f"wall time: {seconds:.1f} s")
    return 0


# ----------------------------------------------------------------------------------------
# vplnet predict


def _add_predict(subparsers) -> None:
    p = subparsers.add_parser(
        "predict",
        help="recognise image files with a model file",
        description=(
            "Load a model written by 'vplnet train', cut every image to the window stored "
            "in the model and print its kind (gesture / object), label, stability and "
            "margin (best minus second-best scene channel)."),
    )
    p.add_argument("model", metavar="MODEL", help="the model file (.npz)")
    p.add_argument("images", metavar="IMAGE_OR_FOLDER",
                   help="an image file, or a folder whose image files are all predicted")
    p.add_argument("--csv", metavar="OUT", default=None,
                   help="also write the results as CSV (file,kind,label,stability,margin)")
    p.set_defaults(func=_run_predict)


def _image_files(target):
    from pathlib import Path

    from vplnet.data._imageset import _IMAGE_SUFFIXES

    target = Path(target)
    if target.is_file():
        return [target]
    if target.is_dir():
        files = sorted(p for p in target.iterdir() if p.is_file()
                       and not p.name.startswith(".") and p.suffix.lower() in _IMAGE_SUFFIXES)
        if not files:
            raise _RunError(f"{target} holds no image files")
        return files
    raise _UsageError(f"IMAGE_OR_FOLDER {target} does not exist")


def _write_csv_atomically(path, rows) -> None:
    import csv
    import tempfile
    from pathlib import Path

    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                               dir=path.parent if str(path.parent) else ".")
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(["file", "kind", "label", "stability", "margin"])
            writer.writerows(rows)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _run_predict(args) -> int:
    from pathlib import Path

    import numpy as np

    from vplnet.data import Window
    from vplnet.data._imageset import _read_grey
    from vplnet.io import ModelFileError, load_model, model_info

    if not Path(args.model).is_file():
        raise _UsageError(f"MODEL {args.model} does not exist or is not a file")
    if args.csv is not None and not Path(args.csv).parent.is_dir():
        raise _UsageError(f"--csv {args.csv}: the folder {Path(args.csv).parent} does not "
                          "exist")
    files = _image_files(args.images)
    try:
        info = model_info(args.model)
        model = load_model(args.model)
    except ModelFileError as exc:
        raise _RunError(str(exc)) from None
    if not hasattr(model, "recognise"):
        raise _RunError(f"{args.model} holds a {type(model).__name__}; predict needs a "
                        "HandCameraClassifier model (from 'vplnet train')")
    if info.get("window") is None:
        print(f"{_PROG} predict: note: {args.model} stores no window; using the default "
              "81 x 59 letterbox", file=sys.stderr)
        window = Window()
    else:
        try:
            window = Window.from_dict(info["window"])
        except ValueError as exc:
            raise _RunError(f"{args.model}: bad window: {exc}") from None
    X = np.empty((len(files), window.n_features), dtype=np.float32)
    for i, f in enumerate(files):
        try:
            X[i] = window.apply(_read_grey(f)).ravel()
        except Exception as exc:  # noqa: BLE001 -- any decoder failure: name the file
            raise _RunError(f"{f}: cannot read the image ({type(exc).__name__}: {exc})"
                            ) from None
    result = model.recognise(X)
    rows = []
    for f, kind, label, stab, margin in zip(files, result.kind, result.label,
                                            result.stability, result.margin):
        rows.append([str(f), str(kind), str(label), str(stab), f"{float(margin):.6g}"])
        print(f"{f}: {kind} {label}" + (f", {stab}" if stab else "")
              + f" (margin {float(margin):.3f})")
    if args.csv is not None:
        try:
            _write_csv_atomically(args.csv, rows)
        except OSError as exc:
            raise _RunError(f"cannot write --csv {args.csv}: {exc}") from None
        print(f"{_PROG} predict: {len(rows)} rows written to {args.csv}", file=sys.stderr)
    return 0


# ----------------------------------------------------------------------------------------
# the entry point


# ----------------------------------------------------------------------------------------
# vplnet data mix


def _classes(text: str) -> list:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r} names no class; write e.g. five,fist,V")
    return names


def _add_data(subparsers) -> None:
    p = subparsers.add_parser("data", help="labelled image sets: mix several into one")
    sub = p.add_subparsers(title="data commands", dest="data_command", metavar="DATA_COMMAND",
                           required=True)
    m = sub.add_parser(
        "mix",
        help="combine a gesture set and an object set into one (the paper-like domain)",
        description=(
            "Combine chosen classes of a gesture image set (e.g. LSA16 handshapes) and of an "
            "object image set (e.g. COIL-100 objects) into one labelled set, subsampled per "
            "class with a seed, written as OUT/labels.csv referring to the original images "
            "(or with --copy, the images copied into OUT/images). The inputs are not changed."),
    )
    for kind in ("gesture", "object"):
        m.add_argument(f"--{kind}s", metavar="DIR", default=None,
                       help=f"the {kind} set's folder (labels.csv)")
        m.add_argument(f"--{kind}-columns", type=_columns, default=None, metavar="OURS=CSV,...",
                       help=f"name the {kind} set's CSV columns, e.g. "
                            + ("gesture=class_name,group=subject" if kind == "gesture"
                               else "object=object"))
        m.add_argument(f"--{kind}-classes", type=_classes, default=None, metavar="A,B,...",
                       help=f"the {kind} classes to keep (default: all)")
    m.add_argument("--per-class", type=_positive, default=None, metavar="N",
                   help="at most N images per class (default: all)")
    m.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seed of the per-class subsampling (default: 0)")
    m.add_argument("--out", required=True, metavar="OUT", help="the folder to write")
    m.add_argument("--copy", action="store_true", help="copy the images into OUT/images")
    m.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty OUT (replacing labels.csv and images/)")
    m.set_defaults(func=_run_data_mix)


def _run_data_mix(args) -> int:
    from pathlib import Path

    import numpy as np

    from vplnet.data import load_image_set, mix_image_sets, write_image_set

    if args.gestures is None and args.objects is None:
        raise _UsageError("give --gestures DIR and/or --objects DIR")
    parts = []
    for kind, column in (("gesture", 0), ("object", 1)):
        folder = getattr(args, f"{kind}s")
        if folder is None:
            continue
        if not Path(folder).is_dir():
            raise _UsageError(f"--{kind}s {folder} does not exist or is not a folder")
        try:
            part = load_image_set(folder, columns=getattr(args, f"{kind}_columns"))
        except ValueError as exc:
            raise _RunError(str(exc)) from None
        wanted = getattr(args, f"{kind}_classes")
        if wanted is not None:
            have = set(part.targets[:, column]) - {""}
            missing = sorted(set(wanted) - have)
            if missing:
                raise _UsageError(f"--{kind}-classes: {missing} not in {folder} "
                                  f"(it has {sorted(have)})")
            part = part.select(np.isin(part.targets[:, column], wanted))
        parts.append(part)
    try:
        mixed = mix_image_sets(parts, per_class=args.per_class, random_state=args.seed)
        labels = write_image_set(mixed, args.out, copy=args.copy, overwrite=args.overwrite)
    except (ValueError, OSError) as exc:
        raise _RunError(str(exc)) from None
    print(f"wrote {labels}: {_set_summary(mixed)}"
          + (" (images copied)" if args.copy else " (referring to the original images)"))
    return 0


def _build_parser() -> argparse.ArgumentParser:
    from vplnet._version import __version__

    parser = argparse.ArgumentParser(
        prog=_PROG,
        description=("View-based recognition for a robot hand camera: the VPL classifier "
                     "of Heidemann & Ritter (2003)."),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND",
                                       required=True)
    _add_demo(subparsers)
    _add_inspect(subparsers)
    _add_train(subparsers)
    _add_evaluate(subparsers)
    _add_predict(subparsers)
    _add_data(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``vplnet`` command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit code: 0 success, 1 the run failed, 2 bad usage, 130 interrupted.
    """
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help / --version (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args.func(args))
    except _UsageError as exc:
        print(f"{_PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except _RunError as exc:
        print(f"{_PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{_PROG} {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a failed run: one line, no traceback unless asked for
        if os.environ.get("VPLNET_TRACEBACK"):
            raise
        print(f"{_PROG} {args.command}: error: {type(exc).__name__}: {exc} "
              "(set VPLNET_TRACEBACK=1 for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
