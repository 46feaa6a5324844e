"""``vplnet train``: fit on a labelled image set, write a model file."""

from __future__ import annotations

import contextlib
import sys
import time

from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted
from tqdm import tqdm

from vplnet.cli._common import (
    PROG,
    RunError,
    add_data_options,
    add_model_options,
    add_window_options,
    check_output_file,
    classifier,
    configuration,
    counted,
    image_set_inputs,
    load_set,
    refuse_input_overlap,
    set_summary,
    window_text,
)
from vplnet.cli._types import positive
from vplnet.data import Window, data_checksum
from vplnet.io import save_model
from vplnet.live._collect import background_how, background_warning


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "train",
        help="fit the classifier on a labelled image set and write a model file",
        description=(
            "Read a labelled image set, cut every image to the 81 x 59 window (the whole "
            "frame, letterbox, unless --rect, --fit, --normalize or the set's window.json "
            "say otherwise), fit a HandCameraClassifier (gesture, object and grasp "
            "stability on one VPL) and write it with its window and the data's checksum "
            "to MODEL: 'vplnet predict' and 'vplnet live' cut frames with that window."),
    )
    add_data_options(p)
    add_window_options(p)
    p.add_argument("--out", required=True, metavar="MODEL",
                   help="the model file to write (.npz; replaced atomically)")
    add_model_options(p)
    p.add_argument("--stream", action="store_true",
                   help="train batch by batch (partial_fit) instead of holding every window "
                        "in memory: for sets larger than memory; the first --buffer windows "
                        "are fitted as without --stream, the rest train the LLM experts")
    p.add_argument("--batch-size", type=positive, default=1000, metavar="N",
                   help="windows per batch with --stream (default: 1000)")
    p.add_argument("--buffer", type=positive, default=2000, metavar="N",
                   help="windows of the warm start with --stream (default: 2000)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar on stderr (with --stream)")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="the classifier reports the progress of its stages (verbose=1)")
    p.set_defaults(func=run)


def run(args) -> int:
    refuse_input_overlap("--out", args.out, [("DATASET", args.dataset)])
    check_output_file("--out", args.out)
    image_set, window, X = load_set(args, windows=not args.stream)
    refuse_input_overlap("--out", args.out, image_set_inputs(image_set))
    clf = classifier(args, window)
    if args.verbose:
        clf.set_params(verbose=1)
    t0 = time.perf_counter()
    try:
        if args.stream:
            checksum = _stream(clf, image_set, window, args)
        else:
            clf.fit(X, image_set.targets)
            checksum = data_checksum(X, image_set.targets)
    except ValueError as exc:
        raise RunError(f"cannot fit {args.dataset}: {exc}") from None
    seconds = time.perf_counter() - t0
    rate = len(image_set) / max(seconds, 1e-9)
    try:
        path = save_model(clf, args.out, window=window, data_checksum=checksum)
    except (ValueError, OSError) as exc:
        raise RunError(f"cannot write {args.out}: {exc}") from None
    # after the fit (a run that fails says only why): the one line about the background
    warning = background_warning(image_set.class_counts()["gesture"], args.dataset,
                                 how=background_how(args.dataset))
    if warning is not None:
        print(f"{PROG} train: warning: {warning}", file=sys.stderr, flush=True)
    w, h = window.size
    cut = "" if window == Window() else f" (cut as {window_text(window)})"
    print(f"trained {configuration(clf, args.preset)} on {set_summary(image_set)}, {w} x {h} pixels each{cut}, from {args.dataset}; "
          f"{counted(clf.n_cells_, 'cell')}; training took {seconds:.2f} s, {rate:,.0f} windows/s"
          + (f" (streamed in batches of {args.batch_size}, warm start {args.buffer})"
             if args.stream else "") + f"; model written to {path}.")
    return 0


def _stream(clf, image_set, window, args):
    """partial_fit over the set's batches, with a progress bar over the windows on stderr
    (none with --quiet); the data checksum of all of them."""

    clf.set_params(partial_fit_buffer=args.buffer)
    classes = {t: sorted(set(image_set.targets[:, k]) - {""})
               for k, t in enumerate(("gesture", "object", "stability"))}
    n = len(image_set)
    bar = tqdm(total=n, desc=f"{PROG} train", unit=" windows", file=sys.stderr,
               disable=args.quiet, dynamic_ncols=True,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} windows "
                          "[{elapsed}<{remaining}, {rate_fmt}]")

    def blocks():
        for Xb, Yb in image_set.iter_batches(window, batch_size=args.batch_size):
            clf.partial_fit(Xb, Yb, classes=classes)
            bar.update(len(Xb))
            yield Xb

    with bar, contextlib.redirect_stdout(_AboveTheBar(bar, sys.stdout)):
        checksum = data_checksum(blocks(), image_set.targets, n_rows=n)
        # a set within the buffer: its warm start is fitted here (partial_fit leaves it to
        # the first use), inside the timed training and its errors
        try:
            check_is_fitted(clf)
        except NotFittedError:
            raise ValueError(f"its {n} windows are fewer than n_vq={clf.n_vq}: every "
                             "reference vector needs training windows; lower --n-vq or add "
                             "windows.") from None
    return checksum


class _AboveTheBar:
    """stdout while the progress bar (stderr) runs: whole lines, written with the bar
    cleared and drawn again after them, so --verbose's lines do not run into it."""

    def __init__(self, bar, out):
        self.bar, self.out, self.part = bar, out, ""

    def write(self, s):
        self.part += s
        if "\n" in self.part:
            lines, _, self.part = self.part.rpartition("\n")
            self.bar.clear()
            self.out.write(lines + "\n")
            self.out.flush()
            self.bar.refresh()
        return len(s)

    def flush(self):
        if self.part:
            self.out.write(self.part)
            self.part = ""
        self.out.flush()
