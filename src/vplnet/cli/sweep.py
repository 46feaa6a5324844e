"""``vplnet sweep``: the paper's Fig. 8 parameter sweep (and any other grid), with baselines."""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

from vplnet._files import FileRefused, read_bounded
from vplnet.cli._common import (
    DEFAULT_N_JOBS,
    FULL_SET,
    PRESET_NAMES,
    PROG,
    PROTOCOLS,
    QUICK_SET,
    SOLVERS,
    RunError,
    UsageError,
    add_window_options,
    check_protocol,
    classifier,
    configuration,
    counted,
    image_set_inputs,
    load_set_or_synthetic,
    refuse_input_overlap,
    scheduler_address,
    window_text,
)
from vplnet.cli._types import COLUMN_NAMES, columns, int_list, n_jobs, positive, seconds, seed
from vplnet.data import Window
from vplnet.evaluation import check_writable, sweep
from vplnet.plots import SAVE_SUFFIXES, SweepDisplay

# option -> default; None in the parser means "not given", so a --config file can fill it
_DEFAULTS = {
    "n_vq": "1-14", "n_pca": "4,6,8,12", "n_llm": "20", "protocol": "loo", "n_splits": 5,
    "every": 4,
    "baselines": True, "n_jobs": DEFAULT_N_JOBS, "scheduler": None, "connect_timeout": 10.0,
    "plot": None, "metric": "scene", "solvers": "exact", "seed": 0, "out": None,
    "preset": "recommended", "features": None, "llm_mode": None, "cell_assignment": None,
    "rect": None, "fit": None, "normalize": None,
}
_METRICS = ("scene", "stability", "gesture", "object")


_MAX_CONFIG_BYTES = 2**20  # --config


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="the paper's Fig. 8 sweep: rates over N_VQ x N_PCA, with baselines",
        description=(
            "Cross-validate the HandCameraClassifier for every configuration of a grid "
            "(default: the paper's Fig. 8, N_VQ = 1-14 x N_PCA = 4,6,8,12, N_LLM = 20) and "
            "the baselines (plain PCA = N_VQ 1, eigenspace 1-NN, raw-pixel 1-NN, PCA + SVM), "
            "in parallel with joblib or on a Dask cluster; write the rows to --out (CSV, or "
            "JSON for a .json name) after every configuration, so that an interrupted sweep "
            "resumes from it; print the table and optionally draw Fig. 8."),
        epilog=("Without DATASET (or with --synthetic) the built-in synthetic set is swept. "
                "--config FILE (JSON or TOML) may give any of: "
                + ", ".join(sorted(_DEFAULTS)) + "; options on the command line win."),
    )
    _add_options(p)
    p.set_defaults(func=run)


def _add_options(p) -> None:
    """The options of ``vplnet sweep``, for its parser and for a --config file's values."""
    p.add_argument("dataset", metavar="DATASET", nargs="?", default=None,
                   help="the image set's folder (labels.csv, or one subfolder per class); "
                        "omit it for the built-in synthetic set")
    p.add_argument("--layout", choices=("csv", "folders"), default="csv",
                   help="csv: DATASET/labels.csv; folders: DATASET/<class>/<image> "
                        "(default: csv)")
    p.add_argument("--columns", type=columns, default=None, metavar="OURS=CSV,...",
                   help="name the CSV's columns, e.g. gesture=class_name,group=subject "
                        f"(ours: {', '.join(COLUMN_NAMES)})")
    add_window_options(p)
    p.add_argument("--synthetic", action="store_true",
                   help=f"sweep the built-in synthetic set ({FULL_SET['n_gestures']} gestures "
                        f"+ {FULL_SET['n_grasps']} grasps, seeded by --seed)")
    p.add_argument("--quick", action="store_true",
                   help=f"with the synthetic set: the small one ({QUICK_SET['n_gestures']} + "
                        f"{QUICK_SET['n_grasps']})")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="results file, CSV (or JSON if it ends in .json); resumed if it "
                        "exists (required, here or in --config)")
    p.add_argument("--n-vq", type=int_list, default=None, metavar="LIST",
                   help="N_VQ values: a range 1-14, a list 1,2,4 or both (default: 1-14)")
    p.add_argument("--n-pca", type=int_list, default=None, metavar="LIST",
                   help="N_PCA values (default: 4,6,8,12)")
    p.add_argument("--n-llm", type=int_list, default=None, metavar="LIST",
                   help="N_LLM values (default: 20)")
    p.add_argument("--protocol", choices=PROTOCOLS, default=None,
                   help="loo: leave-one-out (the paper's); stratified: k-fold stratified on "
                        "the scene; group: k-fold holding out whole groups; view: train on "
                        "every K-th pose of each class (--every; the pose column, else file "
                        "order), test on the rest (default: loo)")
    p.add_argument("--every", type=positive, default=None, metavar="K",
                   help="the view protocol trains on every K-th pose (default: 4)")
    p.add_argument("--n-splits", type=positive, default=None, metavar="K",
                   help="folds of stratified and group (default: 5)")
    p.add_argument("--baselines", action=argparse.BooleanOptionalAction, default=None,
                   help="also run plain PCA (N_VQ=1), eigenspace 1-NN, raw-pixel 1-NN and "
                        "PCA + SVM (default: yes)")
    p.add_argument("--n-jobs", type=n_jobs, default=None, metavar="N",
                   help=f"joblib workers for the fits; -1 uses all cores (default: "
                        f"{DEFAULT_N_JOBS})")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the fits on this Dask distributed scheduler instead "
                        '(pip install "vplnet[dask]")')
    p.add_argument("--connect-timeout", type=seconds, default=None, metavar="S",
                   help="seconds to wait for the scheduler (default: 10)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="draw Fig. 8 (rate against N_VQ, one curve per N_PCA) to FILE "
                        "(.png, .svg or .pdf)")
    p.add_argument("--metric", choices=_METRICS, default=None,
                   help="rate of the plot and of the best row: scene (gesture + object, "
                        "the paper's Fig. 8), stability, gesture, object (default: scene)")
    p.add_argument("--solvers", choices=tuple(SOLVERS), default=None,
                   help="exact: SVD PCA and least-squares LLM; paper: Sanger's rule and "
                        "online LLM (default: exact)")
    p.add_argument("--preset", choices=PRESET_NAMES, default=None,
                   help="the swept classifier's other settings (features, LLM, cell "
                        "assignment): recommended (HOG features) or paper (raw windows); "
                        "the grid sets N_VQ, N_PCA and N_LLM (default: recommended)")
    p.add_argument("--features", default=None, metavar="SPEC",
                   help="the descriptor before the VQ, for the VPL and every baseline: raw "
                        "or hog[:PARAM=VALUE,...] (default: the preset's)")
    p.add_argument("--llm-mode", choices=("wta", "soft"), default=None,
                   help="the LLM of every configuration (default: the preset's)")
    p.add_argument("--cell-assignment", choices=("nearest", "reconstruction", "soft"),
                   default=None,
                   help="how a window picks its cell (default: the preset's)")
    p.add_argument("--seed", type=seed, default=None, metavar="N",
                   help="seed of the classifiers, the stratified shuffle and the synthetic "
                        "set (default: 0)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="JSON or TOML file with options (see below)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace --out even if it holds a sweep of other data or protocol")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


class _ConfigParser(argparse.ArgumentParser):
    """The sweep's options parsed from a --config file's values: a bad value is bad usage
    naming the file."""

    def __init__(self, path):
        super().__init__(prog=f"{PROG} sweep --config", add_help=False)
        self.path = path
        _add_options(self)

    def error(self, message):
        raise UsageError(f"--config {self.path}: {message}")


def _read_config(path) -> dict:
    """The table of options in a JSON or TOML file."""
    p = Path(path)
    if not p.is_file():
        raise UsageError(f"--config {path} does not exist or is not a file")
    try:
        raw = read_bounded(p, max_bytes=_MAX_CONFIG_BYTES, expected="a JSON or TOML file")
    except FileRefused as exc:
        raise UsageError(f"--config {path} {exc.reason}") from None
    try:
        if p.suffix.lower() == ".toml":
            data = tomllib.loads(raw.decode("utf-8"))
        else:
            data = json.loads(raw.decode("utf-8"))
    except RecursionError:
        raise UsageError(f"--config {path}: nests too many levels deep for a table of "
                         "options") from None
    except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError, TOMLDecodeError
        raise UsageError(f"--config {path}: not valid {p.suffix.lstrip('.').upper() or 'JSON'}"
                         f": {exc}") from None
    if not isinstance(data, dict):
        raise UsageError(f"--config {path}: expected a table of options, got "
                         f"{type(data).__name__}")
    return data


def _config_argv(path, data) -> list:
    """A --config file's table as the command-line arguments that say the same
    (``n_vq = [1, 2]`` -> ``--n-vq=1,2``; ``baselines = false`` -> ``--no-baselines``)."""
    argv = []
    for key, value in data.items():
        name = str(key).replace("-", "_")
        if name not in _DEFAULTS:
            raise UsageError(f"--config {path}: unknown option {key!r}; expected some of "
                             f"{', '.join(sorted(_DEFAULTS))}")
        flag = "--" + name.replace("_", "-")
        if value is None:
            continue
        if name == "baselines":
            if not isinstance(value, bool):
                raise UsageError(f"--config {path}: {key}: {value!r} should be true or false")
            argv.append(flag if value else "--no-baselines")
        elif name in ("n_vq", "n_pca", "n_llm") and isinstance(value, list):
            argv.append(f"{flag}={','.join(str(v) for v in value)}")
        elif isinstance(value, (str, int, float)) and not isinstance(value, bool):
            argv.append(f"{flag}={value}")
        else:
            raise UsageError(f"--config {path}: {key}: {value!r} should be a string or a "
                             "number")
    return argv


def _resolve(args) -> None:
    """Fill the options not given on the command line from --config (parsed by the same
    options as the command line), then the defaults."""
    given = {}
    if args.config:
        parser = _ConfigParser(args.config)
        given = vars(parser.parse_args(_config_argv(args.config, _read_config(args.config))))
    for name, default in _DEFAULTS.items():
        if getattr(args, name) is None:
            value = given.get(name)
            if value is None:
                value = int_list(default) if name in ("n_vq", "n_pca", "n_llm") else default
            setattr(args, name, value)


def _check_out(option, path, suffixes=None) -> None:
    if suffixes is not None and Path(path).suffix.lower() not in suffixes:
        raise UsageError(f"{option} {path}: expected a file name ending in "
                         f"{', '.join(suffixes)}")
    try:
        check_writable(path)
    except ValueError as exc:
        raise UsageError(f"{option}: {exc}") from None


def _window(X, window=None):
    """The processing window of the swept windows (the DATASET's, see ``load_set``; the
    default one for the synthetic set, whose windows are of the same size)."""
    w = Window() if window is None else window
    if X.shape[1] != w.n_features:
        raise UsageError(f"the swept windows have {X.shape[1]} pixels, not the "
                         f"{w.n_features} of the {w.size[0]} x {w.size[1]} window")
    return w


def _save_plot(result, path, metric) -> None:
    import matplotlib

    matplotlib.use("Agg")
    try:
        disp = SweepDisplay.from_results(result, metric=metric)
    except ValueError as exc:
        raise RunError(f"--plot {path}: {exc}") from None
    disp.save(path, dpi=120, close=True)


def _check_usage(args) -> None:
    """Bad usage, found before any work: the outputs, the protocol options, the scheduler."""
    if args.out is None:
        raise UsageError("--out FILE is required (the results file; also resumes an "
                         "interrupted sweep)")
    inputs = [("DATASET", args.dataset), ("--config", args.config)]
    refuse_input_overlap("--out", args.out, inputs)
    refuse_input_overlap("--plot", args.plot, [*inputs, ("--out", args.out)])
    _check_out("--out", args.out)
    if args.plot is not None:
        _check_out("--plot", args.plot, SAVE_SUFFIXES)
    check_protocol(args)
    if args.scheduler is not None:
        scheduler_address(args.scheduler)


def run(args) -> int:
    _resolve(args)
    _check_usage(args)
    data = load_set_or_synthetic(args, protocol=args.protocol)
    if args.dataset is not None:
        for option in ("--out", "--plot"):
            refuse_input_overlap(option, getattr(args, option[2:]),
                                 image_set_inputs(data.data))
    X, Y, groups, poses, name, summary = (data.X, data.targets, data.groups, data.poses,
                                          data.name, data.summary)

    # the preset and options; the grid sets N_VQ, N_PCA and N_LLM
    base = classifier(argparse.Namespace(**{**vars(args), "n_vq": None, "n_pca": None,
                                            "n_llm": None}), _window(X, data.window))

    grid = {"n_vq": args.n_vq, "n_pca": args.n_pca, "n_llm": args.n_llm}
    where = (f"Dask scheduler {args.scheduler}" if args.scheduler
             else f"{counted(args.n_jobs, 'joblib worker')}")
    folds = {"loo": "", "view": f" (every {args.every}th pose trained)"}.get(
        args.protocol, f" ({args.n_splits} folds)")
    if not args.quiet:
        print(f"{PROG} sweep: {summary}", file=sys.stderr)
        if data.window is not None and data.window != Window():
            print(f"{PROG} sweep: window: {window_text(data.window)}", file=sys.stderr)
        print(f"{PROG} sweep: N_VQ {_spell(args.n_vq)} x N_PCA {_spell(args.n_pca)} x "
              f"N_LLM {_spell(args.n_llm)}{' + baselines' if args.baselines else ''}, "
              f"{args.protocol}{folds}, solvers {args.solvers}, seed {args.seed}, on {where}; "
              f"results in {args.out}", file=sys.stderr, flush=True)
        print(f"{PROG} sweep: every configuration: {configuration(base, args.preset)} "
              "(N_VQ, N_PCA, N_LLM from the grid)", file=sys.stderr, flush=True)

    def progress(p):
        print(f"{PROG} sweep: {p}", file=sys.stderr, flush=True)

    try:
        result = sweep(
            X, Y, grid=grid,
            estimator=base,
            protocol=args.protocol, n_splits=args.n_splits, groups=groups,
            poses=poses if args.protocol == "view" else None, every=args.every,
            baselines=args.baselines, n_jobs=args.n_jobs, scheduler=args.scheduler,
            connect_timeout=args.connect_timeout, results=args.out,
            overwrite=args.overwrite, callback=None if args.quiet else progress,
            random_state=args.seed, data_name=name)
    except KeyboardInterrupt:
        print(f"{PROG} sweep: interrupted; the finished configurations are in {args.out}: "
              "run the same command again to resume", file=sys.stderr)
        raise
    except (ConnectionError, ImportError) as exc:
        raise RunError(f"--scheduler: {exc}") from None
    except (ValueError, OSError) as exc:  # the library names parameters; we, options
        raise RunError(str(exc).replace("overwrite=True", "--overwrite")) from None

    print(f"{PROG} sweep: {args.protocol}{folds} on {summary}")
    _print_result(result, args, where)
    return 0


def _print_result(result, args, where) -> None:
    """The table, the best configuration, what was computed, and the files written."""
    print(result.format_table(metric=args.metric))
    best = result.best(args.metric)
    if best is not None:
        print(f"* best VPL configuration by {args.metric}: N_VQ={best.n_vq}, "
              f"N_PCA={best.n_pca}, N_LLM={best.n_llm}")
    resumed = len(result.rows) - result.computed
    print(f"{counted(result.computed, 'configuration')} computed"
          + (f", {resumed} taken from {args.out}" if resumed else "")
          + f"; wall time {result.wall_seconds:.1f} s on {where}")
    print(f"wrote {args.out}")
    if args.plot is not None:
        _save_plot(result, args.plot, args.metric)
        print(f"wrote {args.plot}")


def _spell(values) -> str:
    v = list(values)
    if len(v) > 2 and v == list(range(v[0], v[-1] + 1)):
        return f"{v[0]}-{v[-1]}"
    return ",".join(str(x) for x in v)
