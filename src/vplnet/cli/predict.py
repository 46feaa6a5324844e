"""``vplnet predict``: recognise image files with a model file."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from vplnet._text import printable
from vplnet.cli._common import (
    PROG,
    RunError,
    UsageError,
    add_window_options,
    check_features,
    check_model_window,
    counted,
    load_hand_camera_model,
    refuse_input_overlap,
    write_csv_atomically,
)
from vplnet.data import IMAGE_SUFFIXES, ImageReadError, read_grey_image


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "predict",
        help="recognise image files with a model file",
        description=(
            "Load a model written by 'vplnet train', cut every image to the window stored "
            "in the model and print its kind (gesture / object), label, stability and "
            "margin (best minus second-best scene channel). --rect, --fit and --normalize "
            "are checks: one that differs from the model's window is refused, since the "
            "model only knows windows cut the way it was trained."),
    )
    p.add_argument("model", metavar="MODEL", help="the model file (.npz)")
    p.add_argument("--features", default=None, metavar="SPEC",
                   help="refuse the model unless it was trained on these features (raw, "
                        "hog[:PARAM=VALUE,...]); the model's own descriptor is always used")
    add_window_options(p, model=True)
    p.add_argument("images", metavar="IMAGE_OR_FOLDER",
                   help="an image file, or a folder whose image files are all predicted")
    p.add_argument("--csv", metavar="OUT", default=None,
                   help="also write the results as CSV (file,kind,label,stability,margin)")
    p.set_defaults(func=run)


def _image_files(target):
    target = Path(target)
    if target.is_file():
        return [target]
    if target.is_dir():
        files = sorted(p for p in target.iterdir() if p.is_file()
                       and not p.name.startswith(".") and p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise RunError(f"{target} holds no image files")
        return files
    if target.exists():  # a FIFO, a device (or a link to one): never opened
        raise UsageError(f"IMAGE_OR_FOLDER {target} is not a regular file or a folder")
    raise UsageError(f"IMAGE_OR_FOLDER {target} does not exist")


def run(args) -> int:
    if not Path(args.model).is_file():
        raise UsageError(f"MODEL {args.model} does not exist or is not a file")
    if args.csv is not None and not Path(args.csv).parent.is_dir():
        raise UsageError(f"--csv {args.csv}: the folder {Path(args.csv).parent} does not "
                         "exist")
    files = _image_files(args.images)
    refuse_input_overlap("--csv", args.csv, [("MODEL", args.model),
                                             ("IMAGE_OR_FOLDER", args.images),
                                             *(("the image", f) for f in files)])
    model, window = load_hand_camera_model(args.model, "predict")
    check_features(model, args.features, window, "predict")
    check_model_window(args, window, args.model, "predict")
    X = np.empty((len(files), window.n_features), dtype=np.float32)
    for i, f in enumerate(files):
        try:
            image = read_grey_image(f)
        except ImageReadError as exc:
            raise RunError(str(exc)) from None
        except Exception as exc:  # noqa: BLE001 -- a decoder's failure
            why = f"cannot read the image ({type(exc).__name__}: {exc})"
            raise RunError(f"{f}: {why}") from None
        try:
            X[i] = window.apply(image).ravel()
        except ValueError as exc:  # the model's rectangle outside a smaller image
            raise RunError(f"{f}: the model's window does not fit this image: "
                           f"{str(exc).replace('Window rect=', 'rect=')}") from None
    result = model.recognise(X)
    rows = []
    for f, kind, label, stab, margin in zip(files, result.kind, result.label,
                                            result.stability, result.margin):
        rows.append([str(f), str(kind), str(label), str(stab), f"{float(margin):.6g}"])
        # file names and class names are not ours: no raw terminal escapes
        print(printable(f"{f}: {kind} {label}" + (f", {stab}" if stab else "")
                        + f" (margin {float(margin):.3f})"))
    if args.csv is not None:
        try:
            write_csv_atomically(args.csv, ["file", "kind", "label", "stability", "margin"], rows)
        except OSError as exc:
            raise RunError(f"cannot write --csv {args.csv}: {exc}") from None
        print(f"{PROG} predict: {counted(len(rows), 'row')} written to {printable(args.csv)}",
              file=sys.stderr)
    return 0
