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
# the entry point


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
