"""``vplnet train``: fit on a labelled image set, write a model file."""

from __future__ import annotations

import time

from vplnet.cli._common import (
    RunError,
    add_data_options,
    add_model_options,
    classifier,
    load_set,
    set_summary,
)


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "train",
        help="fit the classifier on a labelled image set and write a model file",
        description=(
            "Read a labelled image set, cut every image to the default 81 x 59 window "
            "(letterbox), fit a HandCameraClassifier (gesture, object and grasp stability "
            "on one VPL) and write it with its window and the data's checksum to MODEL."),
    )
    add_data_options(p)
    p.add_argument("--out", required=True, metavar="MODEL",
                   help="the model file to write (.npz; replaced atomically)")
    add_model_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from vplnet.io import data_checksum, save_model

    image_set, window, X = load_set(args)
    clf = classifier(args)
    t0 = time.perf_counter()
    try:
        clf.fit(X, image_set.targets)
    except ValueError as exc:
        raise RunError(f"cannot fit {args.dataset}: {exc}") from None
    seconds = time.perf_counter() - t0
    checksum = data_checksum(X, image_set.targets)
    try:
        path = save_model(clf, args.out, window=window, data_checksum=checksum)
    except (ValueError, OSError) as exc:
        raise RunError(f"cannot write {args.out}: {exc}") from None
    w, h = window.size
    print(f"trained HandCameraClassifier(n_vq={args.n_vq}, n_pca={args.n_pca}, "
          f"n_llm={args.n_llm}, solvers={args.solvers}, seed={args.seed}) on "
          f"{set_summary(image_set)}, {w} x {h} pixels each, from {args.dataset}; "
          f"{clf.n_cells_} cells; training took {seconds:.2f} s; model written to {path}.")
    return 0
