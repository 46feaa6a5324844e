"""``vplnet evaluate``: cross-validated recognition rates on an image set."""

from __future__ import annotations

import sys
import time

from vplnet._text import printable
from vplnet.cli._common import (
    DEFAULT_N_JOBS,
    PROG,
    RunError,
    UsageError,
    add_data_options,
    add_model_options,
    add_protocol_options,
    add_window_options,
    check_protocol,
    classifier,
    configuration,
    counted,
    load_set,
    set_summary,
    window_text,
)
from vplnet.cli._types import n_jobs, positive
from vplnet.data import Window
from vplnet.evaluation import (
    ResultRow,
    baselines,
    cross_validate_predict,
    format_table,
    nested_cross_validate,
    paper_result_of,
    task_report,
)
from vplnet.evaluation._tune import config_text
from vplnet.features import describe_descriptor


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
    add_window_options(p)
    add_protocol_options(p)
    p.add_argument("--per-class", action="store_true",
                   help="also print the recall of every class")
    p.add_argument("--baselines", action="store_true",
                   help="also run the baselines on the same features and the same folds "
                        "(plain PCA = N_VQ 1, eigenspace 1-NN, 1-NN, PCA + RBF-SVM, linear "
                        "SVM, RBF-SVM) and print them in one table beside the VPL")
    p.add_argument("--tune", action="store_true",
                   help="choose the configuration by nested cross-validation: in every "
                        "outer fold, an inner search over features x N_VQ x N_PCA x LLM x "
                        "cell assignment on the training part alone; prints the outer "
                        "(honest) rates and the configurations chosen (not with --protocol "
                        "loo; try --protocol stratified --n-splits 10)")
    p.add_argument("--inner-splits", type=positive, default=3, metavar="K",
                   help="folds of the inner search of --tune (default: 3)")
    p.add_argument("--n-jobs", type=n_jobs, default=DEFAULT_N_JOBS, metavar="N",
                   help=f"folds fitted in parallel; -1 uses all cores (default: "
                        f"{DEFAULT_N_JOBS})")
    add_model_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    check_protocol(args)
    if args.tune and args.protocol == "loo":
        raise UsageError("--tune with --protocol loo would run one inner search per window; "
                         "use --protocol stratified --n-splits 10, or group")
    if args.tune and args.inner_splits < 2:
        raise UsageError(f"--inner-splits {args.inner_splits}: needs at least 2")
    image_set, window, X = load_set(args)
    if args.protocol == "group" and image_set.groups is None:
        raise UsageError(f"--protocol group: {args.dataset} has no group column (name it "
                         "with --columns group=<column>)")
    clf = classifier(args, window)
    folds = {"loo": "", "view": f", trained on every {args.every}th pose"}.get(
        args.protocol, f", {args.n_splits} folds")
    print(printable(f"{PROG} evaluate: {args.protocol}{folds} on {args.dataset}: "
                    f"{set_summary(image_set)}"))
    if args.tune:
        print("configuration: chosen in every outer fold by an inner "
              f"{args.inner_splits}-fold search (see below)")
    else:
        print(f"configuration: {configuration(clf, args.preset)}")
    if window != Window():
        print(f"window: {window_text(window)}")
    sys.stdout.flush()
    protocol = dict(protocol=args.protocol, n_splits=args.n_splits, groups=image_set.groups,
                    poses=image_set.pose_indices() if args.protocol == "view" else None,
                    every=args.every,
                    random_state=args.seed if args.protocol == "stratified" else None)
    t0 = time.perf_counter()
    Y_true = image_set.targets
    if args.tune:
        Y_pred, test, tuned = _tune(clf, X, Y_true, protocol, args, window)
    else:
        Y_pred, test = _predict(clf, X, Y_true, protocol, args)
        tuned = None
    if test is not None:
        Y_true = Y_true[test]
    seconds = time.perf_counter() - t0
    r = task_report(Y_true, Y_pred)
    if args.protocol == "view":
        print(f"tested on {counted(len(Y_true), 'window')}")
    print(f"gesture+object: {100 * r.scene:.1f} % (paper: 91 %)")
    if not (image_set.targets[:, 2] != "").any():
        print("stability: n/a (the set has no stability labels) (paper: 84 %)")
    else:
        stab = "n/a (no object recognised)" if r.stability != r.stability \
            else f"{100 * r.stability:.1f} %"
        print(f"stability: {stab} on {r.n_stability} recognised object windows (paper: 84 %)")
    print(f"errors: {r.scene_errors} of {len(Y_true)} "
          f"{'window' if len(Y_true) == 1 else 'windows'}: "
          f"{counted(r.gesture_errors, 'gesture')} ({r.gesture_as_object} taken for an "
          f"object), {counted(r.object_errors, 'object')} ({r.object_as_gesture} taken for "
          f"a gesture); {r.cross_domain_errors} across the domains")
    if tuned is not None:
        print(f"configurations chosen by the inner search ({tuned.n_configurations} "
              f"searched per fold; outer folds that chose each):")
        for text, count in tuned.choices():
            print(f"  {count} x {text}")
    if args.per_class:
        print("recall per class:")
        for label, value in r.recall.items():
            print(f"  {printable(label)}: "  # class names may hold terminal escapes
                  + ("n/a" if value != value else f"{100 * value:.1f} %"))
    if args.baselines:
        _baselines(clf, X, image_set.targets, protocol, args, (Y_true, Y_pred), seconds,
                   tuned)
    print(f"wall time: {time.perf_counter() - t0:.1f} s")
    return 0


def _predict(estimator, X, Y, protocol, args):
    """``(Y_pred, test rows or None)`` of one estimator under the protocol."""
    try:
        out = cross_validate_predict(estimator, X, Y, n_jobs=args.n_jobs, **protocol)
    except ValueError as exc:
        raise RunError(f"--protocol {args.protocol} on {args.dataset}: {exc}") from None
    return out if args.protocol == "view" else (out, None)


def _tune(estimator, X, Y, protocol, args, window):
    def progress(k, n, chosen):
        print(f"{PROG} evaluate: outer fold {k}/{n}: chose {config_text(chosen)}",
              file=sys.stderr, flush=True)

    kw = dict(protocol)
    kw["random_state"] = args.seed
    try:
        res = nested_cross_validate(estimator, X, Y, inner_splits=args.inner_splits,
                                    n_jobs=args.n_jobs, window_shape=window.shape,
                                    callback=progress, **kw)
    except ValueError as exc:
        raise RunError(f"--tune on {args.dataset}: {exc}") from None
    test = res.test_index if args.protocol == "view" else None
    return res.Y_pred, test, res


def _baselines(clf, X, Y, protocol, args, vpl_pred, vpl_seconds, tuned):
    """The baselines on the VPL's features and folds, one table with the VPL's row."""
    if tuned is None:
        label, descriptor, vpl = "VPL", clf.descriptor, clf
    else:  # the descriptor most outer folds chose; plain PCA from the same search
        texts = [describe_descriptor(c.get("descriptor", clf.descriptor))
                 for c in tuned.chosen]
        best = max(set(texts), key=texts.count)
        descriptor = tuned.chosen[texts.index(best)].get("descriptor", clf.descriptor)
        label, vpl = "VPL (tuned)", None
    # the paper's figures beside the rows of its configurations (the VPL of --preset paper,
    # and then its N_VQ = 1); format_table leaves the columns out when no row has them
    rows = [ResultRow.from_predictions(label, *vpl_pred, estimator=vpl, seconds=vpl_seconds,
                                       paper=paper_result_of(vpl))]
    for name, est in baselines(args.seed, descriptor=descriptor, vpl=vpl).items():
        print(f"{PROG} evaluate: baseline {name} ...", file=sys.stderr, flush=True)
        t = time.perf_counter()
        Y_pred, test = _predict(est, X, Y, protocol, args)
        rows.append(ResultRow.from_predictions(name, Y if test is None else Y[test], Y_pred,
                                               model="baseline", paper=paper_result_of(est),
                                               seconds=time.perf_counter() - t))
    print()
    print(f"baselines on the same features ({describe_descriptor(descriptor)}) and the same "
          "folds:")
    print(format_table(rows))
