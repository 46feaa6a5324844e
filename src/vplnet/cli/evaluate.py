"""``vplnet evaluate``: cross-validated recognition rates on an image set."""

from __future__ import annotations

import time

from vplnet.cli._common import (
    DEFAULT_N_JOBS,
    PROG,
    RunError,
    UsageError,
    add_data_options,
    add_model_options,
    add_protocol_options,
    classifier,
    load_set,
    n_jobs,
    set_summary,
)


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="cross-validate the classifier on a labelled image set",
        description=(
            "Cross-validated predictions of a HandCameraClassifier on a labelled image set "
            "(every window predicted by a model that did not see it), scored as in "
            "Heidemann & Ritter (2003): gesture + object and stability rates, and the "
            "split of the errors."),
    )
    add_data_options(p)
    add_protocol_options(p)
    p.add_argument("--per-class", action="store_true",
                   help="also print the recall of every class")
    p.add_argument("--n-jobs", type=n_jobs, default=DEFAULT_N_JOBS, metavar="N",
                   help=f"folds fitted in parallel; -1 uses all cores (default: "
                        f"{DEFAULT_N_JOBS})")
    add_model_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from vplnet.evaluation import cross_validate_predict, task_report

    if args.protocol == "view" and args.every < 2:
        raise UsageError(f"--every {args.every}: the view protocol needs at least 2 (train "
                         "on every K-th pose, test on the rest)")
    if args.protocol in ("stratified", "group") and args.n_splits < 2:
        raise UsageError(f"--n-splits {args.n_splits}: {args.protocol} needs at least 2")
    image_set, _, X = load_set(args)
    if args.protocol == "group" and image_set.groups is None:
        raise UsageError(f"--protocol group: {args.dataset} has no group column (name it "
                          "with --columns group=<column>)")
    t0 = time.perf_counter()
    Y_true = image_set.targets
    try:
        Y_pred = cross_validate_predict(
            classifier(args), X, image_set.targets, protocol=args.protocol,
            n_splits=args.n_splits, groups=image_set.groups,
            poses=image_set.pose_indices() if args.protocol == "view" else None,
            every=args.every,
            random_state=args.seed if args.protocol == "stratified" else None,
            n_jobs=args.n_jobs)
    except ValueError as exc:
        raise RunError(f"--protocol {args.protocol} on {args.dataset}: {exc}") from None
    if args.protocol == "view":
        Y_pred, test = Y_pred
        Y_true = Y_true[test]
    seconds = time.perf_counter() - t0
    r = task_report(Y_true, Y_pred)
    folds = {"loo": "", "view": f", trained on every {args.every}th pose, tested on "
             f"{len(Y_true)} windows"}.get(args.protocol, f", {args.n_splits} folds")
    print(f"{PROG} evaluate: {args.protocol}{folds} on {args.dataset}: "
          f"{set_summary(image_set)}")
    print(f"HandCameraClassifier(n_vq={args.n_vq}, n_pca={args.n_pca}, n_llm={args.n_llm}, "
          f"solvers={args.solvers}, seed={args.seed})")
    print(f"gesture+object: {100 * r.scene:.1f} % (paper: 91 %)")
    if not (image_set.targets[:, 2] != "").any():
        print("stability: n/a (the set has no stability labels) (paper: 84 %)")
    else:
        stab = "n/a (no object recognised)" if r.stability != r.stability \
            else f"{100 * r.stability:.1f} %"
        print(f"stability: {stab} on {r.n_stability} recognised object windows (paper: 84 %)")
    print(f"errors: {r.scene_errors} of {len(Y_true)} windows: {r.gesture_errors} "
          f"gestures ({r.gesture_as_object} taken for an object), {r.object_errors} objects "
          f"({r.object_as_gesture} taken for a gesture); {r.cross_domain_errors} across "
          "the domains")
    if args.per_class:
        print("recall per class:")
        for label, value in r.recall.items():
            print(f"  {label}: " + ("n/a" if value != value else f"{100 * value:.1f} %"))
    print(f"wall time: {seconds:.1f} s")
    return 0
